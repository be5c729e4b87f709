//! locowm-train: training runs as a library.
//!
//! It owns what every training stage shares — the run directory ([`run_dir`]: lock, record,
//! checkpoints swapped in whole, repair after a crash), the log ([`log`]: `log.csv`, its MCAP
//! mirror), the learning-curve figure ([`curve`]), the PPO loop with non-finite checks,
//! checkpoint selection and resume ([`ppo_run`]) — and Stage 1 built on it ([`stage1`]: the
//! base policy with the world model and the Recon model, [`replay`], the world-model
//! [`polish`], its held-out measure [`wm_eval`]). Rollouts of a frozen controller go through
//! [`rollout`], on the simulator seen as a PPO environment ([`sim_env`]). Stage 2 ([`stage2`]:
//! the residual adapter, React and Recon) runs on the same loop with its composed actor-critic,
//! and so does End-to-End ([`e2e`]).
//!
//! It uses locowm-eval for the flat-ground validation drives that select a checkpoint; the
//! evaluation crate knows nothing of training. The command line lives in xtask, which only
//! parses flags, shows progress ([`progress::Progress`]) and calls in here. Start reading at
//! [`stage1::train_stage1`], then [`ppo_run::run_ppo`].
#![warn(missing_docs)]

pub mod curve;
pub mod e2e;
mod error;
pub mod log;
pub mod polish;
pub mod ppo_run;
pub mod profile;
pub mod progress;
pub mod replay;
pub mod rollout;
pub mod run_dir;
pub mod sim_env;
pub mod stage1;
pub mod stage2;
pub mod wm_eval;
pub mod wmqp;

pub use error::TrainError;
pub use profile::Profile;
pub use progress::{Progress, Quiet};
pub use stage1::{Stage1, Stage1Options, Stage1Outcome, train_stage1};
