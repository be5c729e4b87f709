//! Where the binary finds the project's files: relative paths are read from the current
//! directory when they exist there, else from the workspace root (`locowm_sim::workspace_root`),
//! and the root used is said once.

use std::path::{Path, PathBuf};

use anyhow::Result;

/// The workspace root, announced on stderr the first time it is asked for.
pub(crate) fn root() -> PathBuf {
    static ROOT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    ROOT.get_or_init(|| {
        let (root, how) = locowm_sim::workspace_root();
        eprintln!("workspace root {} (from {how})", root.display());
        root
    })
    .clone()
}

/// `path` as given when it exists or is absolute, else under the workspace root when it
/// exists there; otherwise `path` unchanged, for the error that follows to name it.
pub(crate) fn resolve(path: &Path) -> Result<PathBuf> {
    if path.exists() || path.is_absolute() {
        return Ok(path.to_path_buf());
    }
    let under = root().join(path);
    Ok(if under.exists() { under } else { path.to_path_buf() })
}
