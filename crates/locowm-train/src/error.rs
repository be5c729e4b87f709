//! The errors of training runs: every one names the file, field or iteration at fault.

use std::path::{Path, PathBuf};

/// Everything that can stop a training run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A profile or option is out of range or inconsistent.
    #[error("{origin}: {field}: {reason}")]
    Config {
        /// The file (or flag) it came from.
        origin: String,
        /// The field, e.g. `run.num_envs` or `wm.polish[1].lr_end`.
        field: String,
        /// What was expected and what was found.
        reason: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The run directory cannot be used as asked (held by another run, not a run, torn).
    #[error("{}: {reason}", path.display())]
    RunDir {
        /// The directory or file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A weights or state file is unreadable or does not fit.
    #[error(transparent)]
    Nn(#[from] locowm_nn::NnError),
    /// A checkpoint directory does not verify.
    #[error(transparent)]
    Checkpoint(#[from] locowm_adapter::checkpoint::CheckpointError),
    /// The PPO configuration is invalid.
    #[error(transparent)]
    Ppo(#[from] locowm_ppo::PpoError),
    /// The simulator's robot is invalid.
    #[error(transparent)]
    Sim(#[from] locowm_sim::SimError),
    /// The simulator's configuration is invalid.
    #[error(transparent)]
    Env(#[from] locowm_sim::config::ConfigError),
    /// An evaluation (the selection's validation drives) could not run.
    #[error("validation: {0}")]
    Eval(#[from] locowm_eval::protocol::EvalError),
    /// A loss, statistic or parameter went NaN or infinite.
    #[error(
        "iteration {iteration}: {term} is not finite ({value}); training stopped, the last checkpoint is left as it was"
    )]
    NonFinite {
        /// The iteration (0-based, as in log.csv) that produced it.
        iteration: u64,
        /// Which loss, statistic or parameter group.
        term: String,
        /// The value.
        value: f32,
    },
}

impl TrainError {
    /// A [`TrainError::Config`].
    pub fn config(origin: impl Into<String>, field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Config {
            origin: origin.into(),
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// A [`TrainError::RunDir`].
    pub fn run_dir(path: &Path, reason: impl Into<String>) -> Self {
        Self::RunDir {
            path: path.to_path_buf(),
            reason: reason.into(),
        }
    }
}

/// Attaches the path to an I/O error.
pub(crate) trait IoContext<T> {
    fn at(self, path: &Path) -> Result<T, TrainError>;
}

impl<T> IoContext<T> for std::io::Result<T> {
    fn at(self, path: &Path) -> Result<T, TrainError> {
        self.map_err(|source| TrainError::Io {
            path: path.to_path_buf(),
            source,
        })
    }
}
