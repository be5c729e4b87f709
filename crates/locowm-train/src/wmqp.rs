//! A WM-QP checkpoint (issue 21): the frozen Stage-1 actor and world model, copied byte for
//! byte, and `wmqp.toml` — the profile's weights and budgets plus what the robot fixes (the
//! joint limits in raw action units, the control period) — under a manifest, written as one
//! unit.

use std::path::{Path, PathBuf};

use locowm_adapter::checkpoint::{CheckpointDir, Manifest, Planner, Verify, WMQP_FILE};
use locowm_adapter::wmqp::{WmQpFile, WmQpSettings};
use locowm_sim::{Actuation, EnvConfig, RobotModel};
use locowm_spec::{ACTIONS, JOINTS, LEG_ACTION_SCALE, WHEEL_ACTION_SCALE};
use serde::Deserialize;

use crate::error::{IoContext, TrainError};

/// The `[wmqp]` section of a profile (`configs/wmqp.toml`): what is tuned. The joint limits
/// and the control period come from the robot and the simulator.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WmQpConfig {
    /// `w_k` per forecast step.
    pub weights: Vec<f64>,
    /// λ.
    pub lambda: f64,
    /// μ.
    pub mu: f64,
    /// Largest |δ| per action.
    pub bound: f64,
    /// Frames of command history the commanded acceleration is taken over.
    pub accel_frames: usize,
    /// Clip of the commanded acceleration, m/s².
    pub accel_max: f64,
    /// clarabel's time budget per QP, s.
    pub time_limit_s: f64,
    /// clarabel's iteration budget per QP.
    pub max_iter: u32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileFile {
    wmqp: WmQpConfig,
}

impl WmQpConfig {
    /// Reads `path`; errors name the file and the field.
    pub fn from_toml_file(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).at(path)?;
        let f: ProfileFile = toml::from_str(&text).map_err(|e| TrainError::Config {
            origin: path.display().to_string(),
            field: "wmqp".into(),
            reason: e.to_string(),
        })?;
        Ok(f.wmqp)
    }

    /// The full settings for `model`.
    pub fn settings(&self, model: &RobotModel) -> WmQpSettings {
        let (action_lower, action_upper) = action_limits(model);
        WmQpSettings {
            weights: self.weights.clone(),
            lambda: self.lambda,
            mu: self.mu,
            bound: self.bound,
            action_lower,
            action_upper,
            // the f32 period as its shortest decimal (0.02, not 0.019999999552965164)
            control_dt: EnvConfig::default()
                .control_dt()
                .to_string()
                .parse()
                .expect("a float prints as a float"),
            accel_frames: self.accel_frames,
            accel_max: self.accel_max,
            time_limit_s: self.time_limit_s,
            max_iter: self.max_iter,
        }
    }
}

/// The joint limits in raw action units: legs `(limit − q0) / 0.25`, wheels ± their velocity
/// limit / 10 (the simulator's action scales, locowm-spec).
pub fn action_limits(model: &RobotModel) -> (Vec<f64>, Vec<f64>) {
    let q0 = Actuation::default().q0;
    let (mut lo, mut hi) = (vec![0.0; ACTIONS], vec![0.0; ACTIONS]);
    for (k, name) in JOINTS.iter().enumerate() {
        let j = model
            .robot
            .joints
            .iter()
            .find(|j| &j.name == name)
            .expect("RobotModel::load checked every actuated joint");
        if k < 12 {
            let s = f64::from(LEG_ACTION_SCALE);
            lo[k] = (j.limit.lower - f64::from(q0[k])) / s;
            hi[k] = (j.limit.upper - f64::from(q0[k])) / s;
        } else {
            let v = j.limit.velocity / f64::from(WHEEL_ACTION_SCALE);
            (lo[k], hi[k]) = (-v, v);
        }
    }
    (lo, hi)
}

/// Writes the WM-QP checkpoint for the Stage-1 checkpoint `stage1` into `out` (replacing it
/// as one unit: built in `<out>.new`, renamed into place).
pub fn make_wmqp(stage1: &Path, cfg: &WmQpConfig, model: &RobotModel, out: &Path) -> Result<PathBuf, TrainError> {
    let ck = CheckpointDir::open(stage1, Verify::Manifest)?;
    let src = ck.manifest.clone().unwrap_or_default();
    let settings = cfg.settings(model);
    settings
        .validate(locowm_spec::HORIZON)
        .map_err(|e| TrainError::Config {
            origin: "wmqp profile".into(),
            field: format!("wmqp.{}", e.field),
            reason: e.reason,
        })?;
    // both load and fit before anything is written
    ck.actor()?;
    ck.substate_model("world_model.safetensors")?;
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "wmqp".into());
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).at(parent)?;
    let new = parent.join(format!("{name}.new"));
    let old = parent.join(format!("{name}.old"));
    for d in [&new, &old] {
        if d.exists() {
            std::fs::remove_dir_all(d).at(d)?;
        }
    }
    std::fs::create_dir_all(&new).at(&new)?;
    for f in ["actor.safetensors", "world_model.safetensors"] {
        let from = ck.file(f)?;
        let bytes = std::fs::read(&from).at(&from)?;
        locowm_nn::atomic_write(&new.join(f), &bytes).at(&new.join(f))?;
    }
    let toml = toml::to_string(&WmQpFile { wmqp: settings }).map_err(|e| TrainError::run_dir(&new, e.to_string()))?;
    let header = format!(
        "# WM-QP settings (cargo xtask make-wmqp, issue 21): the profile's weights and budgets; the\n# joint limits in raw action units and the control period from the robot and the simulator.\n# Frozen Stage-1 models from {}.\n",
        stage1.display()
    );
    locowm_nn::atomic_write(&new.join(WMQP_FILE), format!("{header}{toml}").as_bytes()).at(&new.join(WMQP_FILE))?;
    let mut manifest = Manifest {
        method: Some("WM-QP".into()),
        iteration: src.iteration,
        env_steps: src.env_steps,
        actor: src.actor.clone(),
        git_revision: Some(crate::run_dir::git_revision()),
        stage1_run: Some(stage1.display().to_string()),
        planner: Some(Planner::WmQp),
        ..Manifest::default()
    };
    manifest.write(&new, &["actor.safetensors", "world_model.safetensors", WMQP_FILE])?;
    if out.exists() {
        std::fs::rename(out, &old).at(out)?;
    }
    std::fs::rename(&new, out).at(&new)?;
    if old.exists() {
        std::fs::remove_dir_all(&old).at(&old)?;
    }
    Ok(out.to_path_buf())
}
