//! Loading a controller from a checkpoint directory, with every mismatch reported as an
//! error that says what was expected.
//!
//! A directory holds `actor.safetensors` (the base policy, 262 → 16) and, for a Stage-2
//! controller, `adapter.safetensors` and `world_model.safetensors`. When `manifest.json`
//! is present (every training run writes one), the sha256 of each file loaded must match it.

use std::path::{Path, PathBuf};

use locowm_adapter::{Controller, MlpController, ResidualController};
use locowm_nn::Mlp;
use locowm_wm::WorldModel;
use sha2::{Digest, Sha256};

/// A checkpoint that cannot be evaluated.
#[derive(Debug, thiserror::Error)]
#[error("{}: {field}: {reason}", path.display())]
pub struct CheckpointError {
    /// The file or directory.
    pub path: PathBuf,
    /// What in it is at fault.
    pub field: String,
    /// What was expected and what was found.
    pub reason: String,
}

fn err(path: &Path, field: &str, reason: impl Into<String>) -> CheckpointError {
    CheckpointError {
        path: path.to_path_buf(),
        field: field.into(),
        reason: reason.into(),
    }
}

/// A loaded controller and where it came from.
pub struct LoadedController {
    /// Label for tables: the manifest's `method`, else "Base Policy" or "LocoWM".
    pub label: String,
    /// The directory.
    pub dir: PathBuf,
    /// The controller.
    pub controller: Box<dyn Controller + Send>,
}

impl std::fmt::Debug for LoadedController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedController")
            .field("label", &self.label)
            .field("dir", &self.dir)
            .finish_non_exhaustive()
    }
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Checks `file` (inside `dir`) against the manifest's recorded sha256, if it records one.
fn verify(dir: &Path, manifest: Option<&serde_json::Value>, file: &str) -> Result<PathBuf, CheckpointError> {
    let path = dir.join(file);
    if !path.is_file() {
        return Err(err(&path, "file", "missing"));
    }
    if let Some(want) = manifest.and_then(|m| m.get("sha256")).and_then(|s| s.get(file)) {
        let want = want.as_str().ok_or_else(|| {
            err(
                &dir.join("manifest.json"),
                &format!("sha256.{file}"),
                "expected a hex string",
            )
        })?;
        let bytes = std::fs::read(&path).map_err(|e| err(&path, "file", e.to_string()))?;
        let got = sha256_hex(&bytes);
        if got != want {
            return Err(err(
                &path,
                "sha256",
                format!("expected {want} as recorded in manifest.json, the file has {got}"),
            ));
        }
    }
    Ok(path)
}

fn load_mlp(path: &Path, what: &str, inputs: usize, outputs: usize) -> Result<Mlp, CheckpointError> {
    let m = Mlp::load(path).map_err(|e| err(path, what, e.to_string()))?;
    if m.input_dim() != inputs || m.output_dim() != outputs {
        return Err(err(
            path,
            what,
            format!(
                "expected a {inputs}→{outputs} network, found {}→{} (sizes {:?})",
                m.input_dim(),
                m.output_dim(),
                m.sizes()
            ),
        ));
    }
    Ok(m)
}

/// Loads the controller in `dir`: the base policy alone, or base + world model + adapter.
pub fn load_controller(dir: &Path) -> Result<LoadedController, CheckpointError> {
    if !dir.is_dir() {
        return Err(err(
            dir,
            "directory",
            "not found; expected a checkpoint directory holding actor.safetensors (a 262→16 base policy) \
             and its manifest.json, e.g. assets/checkpoints/stage1",
        ));
    }
    let manifest_path = dir.join("manifest.json");
    let manifest: Option<serde_json::Value> = if manifest_path.is_file() {
        let text = std::fs::read_to_string(&manifest_path).map_err(|e| err(&manifest_path, "file", e.to_string()))?;
        Some(serde_json::from_str(&text).map_err(|e| err(&manifest_path, "json", e.to_string()))?)
    } else {
        None
    };
    let method = match manifest.as_ref().and_then(|m| m.get("method")) {
        None => None,
        Some(v) => Some(
            v.as_str()
                .ok_or_else(|| err(&manifest_path, "method", "expected a string"))?
                .to_string(),
        ),
    };
    let (obs, act) = (locowm_sim::POLICY_OBS, locowm_sim::ACTIONS);
    let actor = load_mlp(&verify(dir, manifest.as_ref(), "actor.safetensors")?, "actor", obs, act)?;
    if !dir.join("adapter.safetensors").exists() {
        return Ok(LoadedController {
            label: method.unwrap_or_else(|| "Base Policy".into()),
            dir: dir.to_path_buf(),
            controller: Box::new(MlpController::new(actor)),
        });
    }
    let wm_path = verify(dir, manifest.as_ref(), "world_model.safetensors")?;
    let wm = WorldModel::load(&wm_path).map_err(|e| err(&wm_path, "world_model", e.to_string()))?;
    use locowm_wm::SubstatePredictor;
    if wm.obs_dim() != obs || wm.action_dim() != act {
        return Err(err(
            &wm_path,
            "world_model",
            format!(
                "expected inputs {obs} + {act}, found {} + {}",
                wm.obs_dim(),
                wm.action_dim()
            ),
        ));
    }
    let fd = wm.horizon() * locowm_wm::SUBSTATE_DIM;
    let adapter = load_mlp(
        &verify(dir, manifest.as_ref(), "adapter.safetensors")?,
        "adapter",
        obs + act + fd,
        act,
    )?;
    Ok(LoadedController {
        label: method.unwrap_or_else(|| "LocoWM".into()),
        dir: dir.to_path_buf(),
        controller: Box::new(ResidualController::new(actor, wm, adapter)),
    })
}
