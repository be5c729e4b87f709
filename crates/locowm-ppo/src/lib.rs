//! locowm-ppo: proximal policy optimisation with rsl_rl parity.
//!
//! It owns the learning-side interfaces — [`VecEnv`] (actor and critic observations,
//! rewards, `terminated` and `truncated` kept apart, typed [`StepInfo`]), [`Policy`] and
//! [`ActorCritic`] — plus rollout storage, GAE, the PPO update and the on-policy runner with
//! checkpoint and resume. It also ships gymnasium's Pendulum-v1 ([`pendulum`]) as the
//! standard task that proves the algorithm.
//!
//! It knows nothing of robots: the Go2-W simulator is adapted to [`VecEnv`] one layer up
//! (locowm-train), where the adapter's composite actor implements [`ActorCritic`] too. Start reading at [`Ppo::update`] (`ppo.rs`, one file top to bottom), then
//! [`OnPolicyRunner::iterate`].
#![warn(missing_docs)]

mod config;
mod gae;
mod mlp_ac;
pub mod pendulum;
mod ppo;
mod runner;
mod storage;
mod traits;

pub use config::{PpoConfig, Schedule};
pub use gae::{bootstrap_truncations, compute_gae, normalize as normalize_advantages};
pub use mlp_ac::MlpActorCritic;
pub use ppo::{Ppo, UpdateStats, adapt_learning_rate, linear_learning_rate, surrogate_term, value_term};
pub use runner::{Checkpoint, EnvSnapshot, IterationLog, OnPolicyRunner, mix_seed};
pub use storage::RolloutStorage;
pub use traits::{ActorCritic, EnvSpec, Policy, StepInfo, TermSum, Transition, VecEnv};

/// Errors of this crate.
#[derive(Debug, thiserror::Error)]
pub enum PpoError {
    /// A configuration file or value is invalid.
    #[error("{origin}: {reason}")]
    Config {
        /// The file (or other source) of the configuration.
        origin: String,
        /// What is wrong, naming the field.
        reason: String,
    },
}

/// An environment snapshot that does not fit the environment it is restored into.
#[derive(Debug, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct SnapshotError {
    /// The part of the snapshot at fault.
    pub field: String,
    /// What was expected and what was found.
    pub reason: String,
}
