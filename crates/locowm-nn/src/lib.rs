//! locowm-nn: the neural-network layer of locowm.
//!
//! It owns dense ELU networks ([`Mlp`]) with hand-written backpropagation on faer matrix
//! products, the Adam optimiser with global gradient-norm clipping ([`Adam`],
//! [`clip_grad_norm`]), a diagonal Gaussian head with a state-independent σ
//! ([`DiagGaussian`]), rsl_rl's running observation normaliser ([`EmpiricalNormalizer`]) and
//! safetensors files laid out like a PyTorch `nn.Sequential` state dict ([`TensorFile`]).
//!
//! It knows nothing of robots, environments or PPO: those live in locowm-sim and
//! locowm-ppo. faer is a private detail; callers pass row-major `&[f32]` batches and a
//! [`Parallelism`]. Start reading at [`Mlp::forward`] and [`Mlp::backward`].
//!
//! Invariants: everything is f32; a forward or backward pass with a reused
//! [`MlpWorkspace`] allocates nothing of its own; [`Mlp::forward_one`] is single-threaded
//! and allocation-free; results do not depend on the thread count of elementwise work.
#![warn(missing_docs)]

mod activation;
mod adam;
mod checkpoint;
mod error;
mod gaussian;
mod matvec;
mod mlp;
mod normalizer;
mod par;
mod split;

pub use activation::{elu, elu_in_place, exp_fast};
pub use adam::{Adam, clip_grad_norm, grad_norm};
pub use checkpoint::{FORMAT_VERSION, Tensor, TensorFile, atomic_write, check_meta};
pub use error::NnError;
pub use gaussian::{DiagGaussian, StdParam, kl_diag, standard_normal};
pub use matvec::{f16_bits, f16_to_f32};
pub use mlp::{InferencePrecision, JacobianWorkspace, Mlp, MlpConfig, MlpWorkspace};
pub use normalizer::EmpiricalNormalizer;
pub use par::Parallelism;
pub use split::FirstLayerSplit;

/// The seeded RNG used across locowm (PCG-64 MCG: fast, small state, reproducible).
pub type Rng = rand_pcg::Pcg64Mcg;
pub use rand::{Rng as RngExt, SeedableRng};
