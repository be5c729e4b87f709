//! A training run's directory: locked while a run uses it, recorded (config, revision,
//! command line), and holding checkpoints that are each one atomic unit.
//!
//! ```text
//! runs/<name>/
//!   .lock                 held (flock) by the process that trains in it
//!   config.toml           the profile, as run
//!   run.json              revision and command line of the first start ([`RunRecord`])
//!   resume-<k>.json       the same for every resume
//!   log.csv, log.mcap     one row / message per iteration
//!   learning_curve.png|svg
//!   checkpoint/           the resume state: files + manifest.json, swapped in whole
//!   best/                 the selected policy (`[select]`), swapped in whole
//! ```
//!
//! A checkpoint directory is written as `<name>.new/` (files first, `manifest.json` last),
//! then swapped in by renames: `<name>` → `<name>.old`, `<name>.new` → `<name>`, and
//! `<name>.old` removed. [`RunDir::open`] finishes or undoes a swap that a crash interrupted,
//! so a run is never resumed from a torn checkpoint, and it verifies every hash before a
//! resume.

use std::fs::File;
use std::path::{Path, PathBuf};

use locowm_adapter::checkpoint::Manifest;
use locowm_nn::atomic_write;
use serde::{Deserialize, Serialize};

use crate::error::{IoContext, TrainError};

/// Where a run was started from: written once per start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    /// `git rev-parse HEAD` at the start (`-dirty` with changed tracked files).
    pub git_revision: String,
    /// The command line.
    pub command: Vec<String>,
    /// Whether this start resumed a checkpoint.
    pub resumed: bool,
}

/// Whether a run starts in an empty directory or continues the one there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// The directory must not hold a run yet.
    Fresh,
    /// The directory must hold a checkpoint to continue from.
    Resume,
}

/// An open, locked run directory.
#[derive(Debug)]
pub struct RunDir {
    /// The directory.
    pub root: PathBuf,
    _lock: File,
}

/// The checkpoint of the resume state inside a run directory.
pub const CHECKPOINT: &str = "checkpoint";
/// The selected policy inside a run directory.
pub const BEST: &str = "best";

impl RunDir {
    /// Creates (fresh) or opens (resume) `root`, takes its lock, and repairs an interrupted
    /// checkpoint swap. Another process holding the lock, a fresh start over an existing run
    /// and a resume without a checkpoint are errors naming the directory.
    pub fn open(root: &Path, start: Start) -> Result<Self, TrainError> {
        if start == Start::Resume && !root.is_dir() {
            return Err(TrainError::run_dir(root, "--resume: no run directory here"));
        }
        std::fs::create_dir_all(root).at(root)?;
        let lock_path = root.join(".lock");
        let lock = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&lock_path)
            .at(&lock_path)?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(TrainError::run_dir(
                    root,
                    "another process is training in this directory (its .lock is held); wait for it or choose another --out",
                ));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(e).at(&lock_path),
        }
        let dir = Self {
            root: root.to_path_buf(),
            _lock: lock,
        };
        for name in [CHECKPOINT, BEST] {
            dir.repair(name)?;
        }
        let has_checkpoint = dir.path(CHECKPOINT).is_dir();
        match start {
            Start::Fresh if has_checkpoint => Err(TrainError::run_dir(
                root,
                "already holds a run; pass --resume to continue it or choose another --out",
            )),
            Start::Fresh if dir.path("log.csv").exists() => Err(TrainError::run_dir(
                root,
                "holds the log of a run that stopped before its first checkpoint; remove the directory or choose another --out",
            )),
            Start::Resume if !dir.path(CHECKPOINT).join(Manifest::FILE).is_file() => Err(TrainError::run_dir(
                &dir.path(CHECKPOINT),
                "--resume: no complete checkpoint to continue from",
            )),
            _ => Ok(dir),
        }
    }

    /// `root/name`.
    pub fn path(&self, name: &str) -> PathBuf {
        self.root.join(name)
    }

    /// Writes the profile as run and this start's [`RunRecord`] (`run.json`, or
    /// `resume-<k>.json` for the k-th resume).
    pub fn record_start(&self, config_toml: &str, record: &RunRecord) -> Result<(), TrainError> {
        write(&self.path("config.toml"), config_toml.as_bytes())?;
        let name = if record.resumed {
            let k = (1..)
                .find(|k| !self.path(&format!("resume-{k}.json")).exists())
                .expect("a free name");
            format!("resume-{k}.json")
        } else {
            "run.json".into()
        };
        let text = serde_json::to_string_pretty(record).expect("a record serialises");
        write(&self.path(&name), text.as_bytes())
    }

    /// Writes the checkpoint directory `name` as one unit: `fill` writes the files into an
    /// empty `name.new/` and returns the manifest with the files to hash, which is written
    /// last; then the directory is swapped in by renames.
    pub fn commit(
        &self,
        name: &str,
        fill: impl FnOnce(&Path) -> Result<(Manifest, Vec<String>), TrainError>,
    ) -> Result<(), TrainError> {
        let (new, old, fin) = self.swap_paths(name);
        for d in [&new, &old] {
            if d.exists() {
                std::fs::remove_dir_all(d).at(d)?;
            }
        }
        std::fs::create_dir_all(&new).at(&new)?;
        let (mut manifest, files) = fill(&new)?;
        let names: Vec<&str> = files.iter().map(String::as_str).collect();
        manifest.write(&new, &names)?;
        sync_dir(&new)?;
        if fin.exists() {
            std::fs::rename(&fin, &old).at(&fin)?;
        }
        std::fs::rename(&new, &fin).at(&new)?;
        sync_dir(&self.root)?;
        if old.exists() {
            std::fs::remove_dir_all(&old).at(&old)?;
        }
        Ok(())
    }

    /// Finishes or undoes an interrupted [`RunDir::commit`] of `name`.
    fn repair(&self, name: &str) -> Result<(), TrainError> {
        let (new, old, fin) = self.swap_paths(name);
        if !fin.exists() {
            // crashed between the two renames: the new set is complete if its manifest
            // verifies, else the old one comes back
            let complete = Manifest::read(&new).and_then(|m| m.verify_all(&new)).is_ok();
            if new.exists() && complete {
                std::fs::rename(&new, &fin).at(&new)?;
            } else if old.exists() {
                std::fs::rename(&old, &fin).at(&old)?;
            }
        }
        for d in [&new, &old] {
            if d.exists() {
                std::fs::remove_dir_all(d).at(d)?;
            }
        }
        Ok(())
    }

    fn swap_paths(&self, name: &str) -> (PathBuf, PathBuf, PathBuf) {
        (
            self.path(&format!("{name}.new")),
            self.path(&format!("{name}.old")),
            self.path(name),
        )
    }
}

/// Opens `out` for a training run — fresh, or resumed from its verified `checkpoint/` — and
/// records the start. On a resume, `differs(saved_config)` names the first field in which the
/// profile given differs from the run's `config.toml`; such a resume is refused, naming it,
/// before anything is written.
pub fn start_run(
    out: &Path,
    resume: bool,
    config_toml: &str,
    command: &[String],
    differs: impl FnOnce(&Path) -> Result<Option<String>, TrainError>,
) -> Result<RunDir, TrainError> {
    let dir = RunDir::open(out, if resume { Start::Resume } else { Start::Fresh })?;
    if resume {
        let ckpt = dir.path(CHECKPOINT);
        Manifest::read(&ckpt)?.verify_all(&ckpt)?;
        let saved = dir.path("config.toml");
        if let Some(field) = differs(&saved)? {
            return Err(TrainError::config(
                saved.display().to_string(),
                field,
                "differs from the profile given to --resume; a resumed run keeps its profile (only run.iterations may change)",
            ));
        }
    }
    let record = RunRecord {
        git_revision: git_revision(),
        command: command.to_vec(),
        resumed: resume,
    };
    dir.record_start(config_toml, &record)?;
    Ok(dir)
}

/// [`atomic_write`] with the path in the error.
pub fn write(path: &Path, bytes: &[u8]) -> Result<(), TrainError> {
    atomic_write(path, bytes).at(path)
}

/// Makes the renames inside `dir` durable.
fn sync_dir(dir: &Path) -> Result<(), TrainError> {
    File::open(dir).and_then(|f| f.sync_all()).at(dir)
}

/// The revision of the checkout when this process first asked (the run's start), so every
/// manifest of a run names the code that runs, not whatever was committed since; `-dirty`
/// when tracked files differ from it, `unknown` outside a git checkout.
pub fn git_revision() -> String {
    static REVISION: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    REVISION
        .get_or_init(|| {
            let git = |args: &[&str]| {
                std::process::Command::new("git")
                    .args(args)
                    .output()
                    .ok()
                    .filter(|o| o.status.success())
            };
            match git(&["rev-parse", "HEAD"]) {
                Some(o) => {
                    let rev = String::from_utf8_lossy(&o.stdout).trim().to_string();
                    let dirty =
                        git(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.stdout.is_empty());
                    if dirty { format!("{rev}-dirty") } else { rev }
                }
                None => "unknown".into(),
            }
        })
        .clone()
}
