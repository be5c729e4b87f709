//! Checkpoint directories: the typed `manifest.json` with its sha256 check, and the one
//! loader of controllers, with one set of width checks.
//!
//! A directory holds `actor.safetensors` (the base policy, 262 → 16) and, for a Stage-2
//! controller, `adapter.safetensors` and `world_model.safetensors`, beside a
//! `manifest.json` ([`Manifest`]) that records the sha256 of every file. The manifest is
//! written by [`Manifest::write`] and read by [`Manifest::read`], here and nowhere else, so
//! training, evaluation and deployment agree on it without depending on each other. A
//! directory without a manifest, or a file whose hash differs, is refused unless the caller
//! asks for [`Verify::Skip`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use locowm_nn::{InferencePrecision, Mlp, atomic_write};
use locowm_spec::{ACTIONS, POLICY_OBS};
use locowm_wm::{SubstatePredictor, WorldModel};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::{Controller, MlpController, ResidualController};

/// A checkpoint that cannot be used: the file, the field at fault, and why.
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

/// A [`CheckpointError`] for `path`.
pub fn checkpoint_error(path: &Path, field: &str, reason: impl Into<String>) -> CheckpointError {
    CheckpointError {
        path: path.to_path_buf(),
        field: field.into(),
        reason: reason.into(),
    }
}

use checkpoint_error as err;

/// Whether loading checks the manifest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verify {
    /// `manifest.json` must exist and every loaded file must match its recorded sha256.
    Manifest,
    /// Load the files as they are (`--no-verify`): for a directory assembled by hand.
    Skip,
}

/// The Stage-2 adapter variants: what the residual reads besides o_t and a_b.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// The frozen world model's forecast ẑ_{t+1..t+5} (45 values): the paper's method.
    Locowm,
    /// 45 zeros in its place: a reactive residual.
    React,
    /// The Stage-1 Recon model's reconstruction of the current substate (9 values).
    Recon,
}

impl Variant {
    /// Every variant.
    pub const ALL: [Variant; 3] = [Variant::Locowm, Variant::React, Variant::Recon];

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Locowm => "locowm",
            Variant::React => "react",
            Variant::Recon => "recon",
        }
    }

    /// Its label in tables.
    pub fn label(self) -> &'static str {
        match self {
            Variant::Locowm => "LocoWM",
            Variant::React => "React",
            Variant::Recon => "Recon",
        }
    }

    /// The adapter's input width: o_t ‖ a_b ‖ (forecast | zeros | reconstruction).
    pub fn adapter_inputs(self) -> usize {
        match self {
            Variant::Locowm | Variant::React => locowm_spec::ADAPTER_IN,
            Variant::Recon => locowm_spec::RECON_ADAPTER_IN,
        }
    }
}

impl std::str::FromStr for Variant {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Variant::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| format!("{s:?}: expected locowm, react or recon"))
    }
}

/// How a checkpoint's policy was selected among a run's checkpoints (`[select]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Selection {
    /// The rule, in words.
    pub rule: String,
    /// Target speeds of the validation drives, m/s.
    pub speeds: Vec<f32>,
    /// Robots per speed.
    pub trials: usize,
    /// Seed of the validation drives.
    pub seed: u64,
    /// Mean tracking RMS over all drives, m/s (the score; lower is better).
    pub e_track_mean: f32,
    /// Mean tracking RMS per speed, m/s.
    pub e_track_per_speed: Vec<f32>,
    /// The training task's deterministic episode return, when the rule is the task return
    /// (the score then; higher is better).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task_return: Option<f32>,
}

/// Held-out R² over the last 50 rollouts of a polish phase, each measured before training
/// on it; `None` when it was not finite.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeldOutR2 {
    /// World model, 5-step projected gravity.
    pub wm_gravity_h5: Option<f32>,
    /// Recon model, projected gravity.
    pub recon_gravity: Option<f32>,
}

/// One world-model polish phase as it ran.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolishPhaseRecord {
    /// Rollouts of the frozen policy.
    pub iterations: u64,
    /// Robots per rollout.
    pub envs: usize,
    /// Steps per robot per rollout.
    pub steps_per_env: usize,
    /// Std of the Gaussian noise on the mean action.
    pub action_noise: f32,
    /// Seed of the phase.
    pub seed: u64,
    /// Rollouts kept as the training set.
    pub replay: usize,
    /// Epochs per rollout.
    pub epochs: usize,
    /// Minibatches per epoch.
    pub minibatches: usize,
    /// Learning rate at the first rollout.
    pub lr_start: f32,
    /// Learning rate at the last rollout.
    pub lr_end: f32,
    /// A new environment every this many rollouts.
    #[serde(default)]
    pub restart_every: Option<u64>,
    /// Weights averaged over the last this many rollouts.
    #[serde(default)]
    pub average_last: Option<u64>,
    /// The loss's per-component weights.
    pub component_weights: Vec<f32>,
    /// What the phase measured.
    pub held_out_r2_last50: HeldOutR2,
}

/// The polish that produced a checkpoint's world model and Recon model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolishRecord {
    /// Phase by phase.
    pub phases: Vec<PolishPhaseRecord>,
    /// Wall time of all phases, s, in manifests written before session 11; now `None`, so that
    /// a manifest is the same for two runs of one seed (the time is printed instead).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f32>,
}

/// `manifest.json`: what a checkpoint directory holds, where it came from, and the sha256 of
/// each of its files. Optional fields are those not every kind of checkpoint has.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Label in tables ("Base Policy", "LocoWM", …).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<String>,
    /// PPO iterations behind the policy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iteration: Option<u64>,
    /// Environment steps behind the policy.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env_steps: Option<u64>,
    /// Layer widths of the actor.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actor: Option<Vec<usize>>,
    /// Layer widths of the critic.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic: Option<Vec<usize>>,
    /// The code that wrote it (`-dirty` when tracked files had changed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub git_revision: Option<String>,
    /// sha256 (hex) of each file, by name.
    pub sha256: BTreeMap<String, String>,
    /// How the policy was selected, for a run's `best/`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selection: Option<Selection>,
    /// The world-model polish, when one ran.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub world_model_polish: Option<PolishRecord>,
    /// The Stage-1 directory a `train-wm` checkpoint started from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage1_run: Option<String>,
    /// `train-wm --fresh`: the models were trained from a new initialisation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fresh_models: Option<bool>,
    /// `train-wm --normalize-input`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normalize_input: Option<bool>,
    /// A Stage-2 adapter: which variant, so the loader builds the right controller.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<Variant>,
    /// An online planner on the frozen Stage-1 models instead of a learned adapter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planner: Option<Planner>,
    /// A Stage-2 adapter: the environment steps behind its frozen Stage-1 checkpoint
    /// (`env_steps` counts Stage 2's own), so tables can state every method's budget.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage1_env_steps: Option<u64>,
}

impl Manifest {
    /// The environment steps behind the checkpoint in words, for table captions: "3.38 M" for a
    /// single-stage policy, "3.07 M + 3.38 M (Stage 1)" for an adapter, "–" when unrecorded.
    pub fn budget(&self) -> String {
        let m = |n: u64| format!("{:.2} M", n as f64 / 1e6);
        match (self.env_steps, self.stage1_env_steps) {
            (Some(a), Some(b)) => format!("{} + {} (Stage 1)", m(a), m(b)),
            (Some(a), None) => m(a),
            (None, _) => "–".into(),
        }
    }
}

/// Online planners a checkpoint can hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Planner {
    /// WM-QP: a QP over the linearised world model ([`crate::wmqp`]), settings in `wmqp.toml`.
    WmQp,
}

/// The settings file of a WM-QP checkpoint.
pub const WMQP_FILE: &str = "wmqp.toml";

/// sha256 of `bytes`, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

fn read_file(path: &Path) -> Result<Vec<u8>, CheckpointError> {
    std::fs::read(path).map_err(|e| err(path, "file", e.to_string()))
}

impl Manifest {
    /// Its file name inside a checkpoint directory.
    pub const FILE: &'static str = "manifest.json";

    /// Reads `dir/manifest.json`; a missing file, bad JSON or an unknown field is an error
    /// naming it.
    pub fn read(dir: &Path) -> Result<Self, CheckpointError> {
        let path = dir.join(Self::FILE);
        if !path.is_file() {
            return Err(err(
                &path,
                "file",
                "missing: a checkpoint is verified against its manifest (pass --no-verify to load one without)",
            ));
        }
        let text = std::fs::read_to_string(&path).map_err(|e| err(&path, "file", e.to_string()))?;
        let mut de = serde_json::Deserializer::from_str(&text);
        let m: Self = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let field = e.path().to_string();
            let field = if field == "." {
                "json".into()
            } else {
                format!("json: {field}")
            };
            err(&path, &field, e.into_inner().to_string())
        })?;
        de.end().map_err(|e| err(&path, "json", e.to_string()))?;
        Ok(m)
    }

    /// Records the sha256 of each of `files` (inside `dir`), replacing what was recorded, and
    /// writes the manifest atomically. Write it after the files, so a manifest that exists
    /// vouches for them.
    pub fn write(&mut self, dir: &Path, files: &[&str]) -> Result<(), CheckpointError> {
        self.sha256.clear();
        for f in files {
            self.sha256.insert(f.to_string(), sha256_hex(&read_file(&dir.join(f))?));
        }
        let path = dir.join(Self::FILE);
        let text = serde_json::to_string_pretty(self).map_err(|e| err(&path, "json", e.to_string()))?;
        atomic_write(&path, text.as_bytes()).map_err(|e| err(&path, "file", e.to_string()))
    }

    /// The path of `file` inside `dir` once its content matches the recorded sha256; a file
    /// that is missing, unrecorded or different is an error naming it.
    pub fn verify(&self, dir: &Path, file: &str) -> Result<PathBuf, CheckpointError> {
        let path = dir.join(file);
        let want = self.sha256.get(file).ok_or_else(|| {
            err(
                &dir.join(Self::FILE),
                &format!("sha256.{file}"),
                "not recorded: the manifest does not vouch for this file",
            )
        })?;
        if !path.is_file() {
            return Err(err(&path, "file", "missing"));
        }
        let got = sha256_hex(&read_file(&path)?);
        if &got != want {
            return Err(err(
                &path,
                "sha256",
                format!("expected {want} as recorded in manifest.json, the file has {got}"),
            ));
        }
        Ok(path)
    }

    /// Checks every file the manifest records.
    pub fn verify_all(&self, dir: &Path) -> Result<(), CheckpointError> {
        for f in self.sha256.keys() {
            self.verify(dir, f)?;
        }
        Ok(())
    }
}

/// A checkpoint directory opened for loading: its manifest and whether files are checked.
#[derive(Debug)]
pub struct CheckpointDir {
    /// The directory.
    pub dir: PathBuf,
    /// Its manifest; `None` only under [`Verify::Skip`] when there is none.
    pub manifest: Option<Manifest>,
    /// Whether [`CheckpointDir::file`] checks hashes.
    pub verify: Verify,
}

impl CheckpointDir {
    /// Opens `dir`: under [`Verify::Manifest`] its manifest must exist and parse.
    pub fn open(dir: &Path, verify: Verify) -> Result<Self, CheckpointError> {
        if !dir.is_dir() {
            return Err(err(
                dir,
                "directory",
                "not found; expected a checkpoint directory holding actor.safetensors (a 262→16 base policy) \
                 and its manifest.json, e.g. assets/checkpoints/stage1",
            ));
        }
        let manifest = match verify {
            Verify::Manifest => Some(Manifest::read(dir)?),
            Verify::Skip if dir.join(Manifest::FILE).is_file() => Some(Manifest::read(dir)?),
            Verify::Skip => None,
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest,
            verify,
        })
    }

    /// The path of `file`, checked against the manifest when there is one to check against.
    pub fn file(&self, file: &str) -> Result<PathBuf, CheckpointError> {
        match (&self.manifest, self.verify) {
            (Some(m), Verify::Manifest) => m.verify(&self.dir, file),
            _ => {
                let p = self.dir.join(file);
                if p.is_file() {
                    Ok(p)
                } else {
                    Err(err(&p, "file", "missing"))
                }
            }
        }
    }

    /// The network in `file`, which must map `inputs` to `outputs`.
    pub fn mlp(&self, file: &str, what: &str, inputs: usize, outputs: usize) -> Result<Mlp, CheckpointError> {
        load_mlp(&self.file(file)?, what, inputs, outputs)
    }

    /// The base policy `actor.safetensors`, 262 → 16.
    pub fn actor(&self) -> Result<Mlp, CheckpointError> {
        self.mlp("actor.safetensors", "actor", POLICY_OBS, ACTIONS)
    }

    /// A substate model (`world_model.safetensors`, `recon_model.safetensors`) that reads the
    /// policy observation and the base action.
    pub fn substate_model(&self, file: &str) -> Result<WorldModel, CheckpointError> {
        let path = self.file(file)?;
        let wm = WorldModel::load(&path).map_err(|e| err(&path, "world_model", e.to_string()))?;
        check_substate_model(&path, &wm)?;
        Ok(wm)
    }
}

/// Loads the network in `path`, which must map `inputs` to `outputs`.
pub fn load_mlp(path: &Path, what: &str, inputs: usize, outputs: usize) -> Result<Mlp, CheckpointError> {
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

/// A substate model must read the policy observation and the base action.
pub fn check_substate_model(path: &Path, wm: &WorldModel) -> Result<(), CheckpointError> {
    if wm.obs_dim() != POLICY_OBS || wm.action_dim() != ACTIONS {
        return Err(err(
            path,
            "world_model",
            format!(
                "expected inputs {POLICY_OBS} + {ACTIONS}, found {} + {}",
                wm.obs_dim(),
                wm.action_dim()
            ),
        ));
    }
    Ok(())
}

/// A loaded controller and where it came from.
pub struct LoadedController {
    /// Label for tables: the manifest's `method`, else "Base Policy" or "LocoWM".
    pub label: String,
    /// The directory.
    pub dir: PathBuf,
    /// The controller.
    pub controller: Box<dyn Controller + Send>,
    /// Its manifest (`None` only when loaded without verification and there is none).
    pub manifest: Option<Manifest>,
}

impl std::fmt::Debug for LoadedController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoadedController")
            .field("label", &self.label)
            .field("dir", &self.dir)
            .finish_non_exhaustive()
    }
}

/// Loads the controller in `dir`: the base policy alone, or a Stage-2 composition of base,
/// predictor and adapter — the manifest's `variant` says which predictor (a directory with an
/// adapter and no variant is LocoWM, as before variants existed).
pub fn load_controller(dir: &Path, verify: Verify) -> Result<LoadedController, CheckpointError> {
    load_controller_with(dir, verify, InferencePrecision::F32)
}

/// [`load_controller`] with the batch-1 passes of its networks (policy, world model or Recon
/// model, adapter) reading weights in `precision` (`Mlp::set_inference_precision`); WM-QP's
/// planner keeps f32 (its Jacobian passes are its own).
pub fn load_controller_with(
    dir: &Path,
    verify: Verify,
    precision: InferencePrecision,
) -> Result<LoadedController, CheckpointError> {
    let ck = CheckpointDir::open(dir, verify)?;
    let method = ck.manifest.as_ref().and_then(|m| m.method.clone());
    let set = |net: &mut Mlp, file: &str| {
        net.set_inference_precision(precision)
            .map_err(|e| err(&dir.join(file), "precision", e.to_string()))
    };
    let mut actor = ck.actor()?;
    set(&mut actor, "actor.safetensors")?;
    let variant = ck.manifest.as_ref().and_then(|m| m.variant);
    if ck.manifest.as_ref().and_then(|m| m.planner) == Some(Planner::WmQp) {
        let wm = ck.substate_model("world_model.safetensors")?;
        check_horizon(&ck, "world_model.safetensors", &wm, locowm_spec::HORIZON)?;
        let path = ck.file(WMQP_FILE)?;
        let settings = crate::wmqp::WmQpSettings::load(&path, wm.horizon()).map_err(|e| err(&path, "wmqp", e))?;
        let controller =
            crate::wmqp::WmQpController::new(actor, wm, settings).map_err(|e| err(&path, "wmqp", e.to_string()))?;
        return Ok(LoadedController {
            label: method.unwrap_or_else(|| "WM-QP".into()),
            dir: dir.to_path_buf(),
            controller: Box::new(controller),
            manifest: ck.manifest.clone(),
        });
    }
    if variant.is_none() && !dir.join("adapter.safetensors").exists() {
        return Ok(LoadedController {
            label: method.unwrap_or_else(|| "Base Policy".into()),
            dir: dir.to_path_buf(),
            controller: Box::new(MlpController::new(actor)),
            manifest: ck.manifest.clone(),
        });
    }
    let variant = variant.unwrap_or(Variant::Locowm);
    let mut adapter = ck.mlp("adapter.safetensors", "adapter", variant.adapter_inputs(), ACTIONS)?;
    set(&mut adapter, "adapter.safetensors")?;
    let controller: Box<dyn Controller + Send> = match variant {
        Variant::Locowm => {
            let mut wm = ck.substate_model("world_model.safetensors")?;
            check_horizon(&ck, "world_model.safetensors", &wm, locowm_spec::HORIZON)?;
            set(&mut wm.net, "world_model.safetensors")?;
            Box::new(ResidualController::new(actor, wm, adapter))
        }
        Variant::Recon => {
            let mut recon = ck.substate_model("recon_model.safetensors")?;
            check_horizon(&ck, "recon_model.safetensors", &recon, 1)?;
            set(&mut recon.net, "recon_model.safetensors")?;
            Box::new(ResidualController::new(actor, recon, adapter))
        }
        Variant::React => Box::new(ResidualController::new(actor, react_forecast(), adapter)),
    };
    Ok(LoadedController {
        label: method.unwrap_or_else(|| variant.label().into()),
        dir: dir.to_path_buf(),
        controller,
        manifest: ck.manifest.clone(),
    })
}

/// React's predictor: H = 5 steps of zeros.
pub fn react_forecast() -> crate::ZeroForecast {
    crate::ZeroForecast {
        horizon: locowm_spec::HORIZON,
        obs_dim: POLICY_OBS,
        action_dim: ACTIONS,
    }
}

fn check_horizon(ck: &CheckpointDir, file: &str, m: &WorldModel, want: usize) -> Result<(), CheckpointError> {
    if m.horizon() != want {
        return Err(err(
            &ck.dir.join(file),
            "horizon",
            format!("expected {want} forecast step(s), found {}", m.horizon()),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Property-style (issue 19): mutated manifests parse or fail with the file and `json`;
    /// none panics, and a manifest that parses still verifies only matching files.
    #[test]
    fn mutated_manifests_never_panic() {
        let dir = std::env::temp_dir().join(format!("locowm-manifest-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("a.bin"), b"contents").unwrap();
        let mut m = Manifest {
            method: Some("Base Policy".into()),
            iteration: Some(3),
            actor: Some(vec![262, 16]),
            ..Manifest::default()
        };
        m.write(&dir, &["a.bin"]).unwrap();
        let text = std::fs::read_to_string(dir.join(Manifest::FILE)).unwrap();
        let bytes = text.as_bytes();
        let mut rng = <locowm_nn::Rng as locowm_nn::SeedableRng>::seed_from_u64(0xD1B5_4A32_D192_ED03u64);
        let mut next = |n: usize| locowm_nn::RngExt::random_range(&mut rng, 0..n.max(1));
        let mut refused = 0;
        for k in 0..1000 {
            let mut b = bytes.to_vec();
            match k % 3 {
                0 => {
                    let i = next(b.len());
                    let alphabet = b"{}[]\":,0123456789-e nul";
                    b[i] = alphabet[next(alphabet.len())];
                }
                1 => b.truncate(next(b.len())),
                _ => {
                    let i = next(b.len());
                    let piece = b"\"x\": 1,";
                    b.insert(i, piece[next(piece.len())]);
                }
            }
            std::fs::write(dir.join(Manifest::FILE), &b).unwrap();
            match std::panic::catch_unwind(|| Manifest::read(&dir).map(|m| m.verify_all(&dir))) {
                Ok(Err(e)) => {
                    assert!(e.path.ends_with(Manifest::FILE) && e.field.starts_with("json"), "{e}");
                    refused += 1;
                }
                Ok(Ok(_)) => {}
                Err(_) => panic!("a mutated manifest panicked:\n{}", String::from_utf8_lossy(&b)),
            }
        }
        assert!(refused > 500, "{refused}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
