//! Errors of this crate. Hot paths assert instead; these are for configs and files.

use std::path::PathBuf;

/// Everything that can go wrong outside a hot path.
#[derive(Debug, thiserror::Error)]
pub enum NnError {
    /// A network or optimiser configuration is inconsistent.
    #[error("{what}: {reason}")]
    Config {
        /// Which network or setting.
        what: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A weights file could not be read, written or understood.
    #[error("{}: {field}: {reason}", path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// The tensor or metadata key at fault (or `file`).
        field: String,
        /// What was expected, and what was found.
        reason: String,
    },
}

impl NnError {
    pub(crate) fn ckpt(path: &std::path::Path, field: &str, reason: impl Into<String>) -> Self {
        Self::Checkpoint {
            path: path.to_path_buf(),
            field: field.to_string(),
            reason: reason.into(),
        }
    }
}
