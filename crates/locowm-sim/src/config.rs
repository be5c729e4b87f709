//! Environment configuration: plain structs with LocoWM's defaults, loadable from TOML with
//! unknown keys rejected and reward weights keyed by term name.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::rewards::{LOCOMOTION_WEIGHTS, RewardTerm, TRANSPORT_WEIGHTS};

/// Which task the environment poses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Task {
    /// Stage 1: velocity tracking (critic 452, locomotion rewards and terminations).
    Locomotion,
    /// Stage 2 / end-to-end: tracking plus gravity-direction tracking (critic 488).
    Transport,
}

/// Terrain to build.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerrainChoice {
    /// One flat 8 m tile.
    Flat,
    /// The stage-1 training grid (reference §9.2).
    Stage1,
    /// One row of the hardest stage-1 rough tiles (4 Perlin, 4 random): benchmarks, tests.
    Rough,
    /// The 16 evaluation lanes (4 types × 4 tiers); env i drives lane i mod 16.
    EvalLanes,
    /// The 12 m payload success track, same 16 conditions.
    SuccessTrack,
    /// The transport (Stage-2) training grid with speed bumps (reference §9.3).
    Transport,
    /// A diagnostic, not the paper's: the stage-1 grid with a quarter of its columns
    /// one-sided steps (0 … 0.25 m × difficulty). It asks whether a base policy in this
    /// simulator can learn to stay up astride the evaluation bridge when it trains on one.
    Stage1Bridge,
    /// A diagnostic, not the paper's: the stage-1 grid's 200 tiles all the evaluation's
    /// one-sided bridge at the 50 % tier (a 0.125 m step) and no terrain curriculum. It asks
    /// whether a base policy here can learn to stay up astride that step when it trains on
    /// nothing else.
    BridgeDrill,
}

/// Domain randomisation switches (reference §10). Each is on in training by default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Randomization {
    /// Reset yaw uniform in (−π, π); otherwise yaw 0.
    pub reset_yaw: bool,
    /// Reset base velocities (ranges of reference §10).
    pub reset_velocity: bool,
    /// Scale reset joint positions by U(0.95, 1.05) (locomotion only; hips stay 0).
    pub reset_joint_scale: bool,
    /// Constant external wrench on the base per episode: force U(±10) N, torque U(±10) N·m.
    pub external_wrench: bool,
    /// Multiply Kp and Kd by log-uniform(0.8, 1.2) at reset.
    pub actuator_gains: bool,
    /// Velocity pushes every U(6, 10) s: vx U(±0.5), vy U(±0.3) m/s.
    pub pushes: bool,
    /// Actuator delay of 0–3 physics steps drawn at reset (0 when off).
    pub actuator_delay: bool,
    /// Uniform observation noise on the policy observation.
    pub observation_noise: bool,
    /// Startup: base mass + U(−1, 2) kg (inertia scaled with it).
    pub base_mass: bool,
    /// Startup: base COM offset U(±0.05) m per axis.
    pub base_com: bool,
    /// Startup: every link's inertia diagonal × U(0.5, 1.5) per element.
    pub body_inertia: bool,
    /// Startup: wheel friction U(0.4, 2.0) (the dynamic coefficient, ≤ the static draw),
    /// restitution U(0, 0.5).
    pub wheel_material: bool,
}

impl Default for Randomization {
    fn default() -> Self {
        Self {
            reset_yaw: true,
            reset_velocity: true,
            reset_joint_scale: true,
            external_wrench: true,
            actuator_gains: true,
            pushes: true,
            actuator_delay: true,
            observation_noise: true,
            base_mass: true,
            base_com: true,
            body_inertia: true,
            wheel_material: true,
        }
    }
}

impl Randomization {
    /// Whether any startup (once per `reset(seed)`) variation is on.
    pub fn any_startup(&self) -> bool {
        self.base_mass || self.base_com || self.body_inertia || self.wheel_material
    }

    /// Evaluation: everything off except actuator delay and observation noise (reference §10).
    pub fn eval() -> Self {
        Self {
            reset_yaw: false,
            reset_velocity: false,
            reset_joint_scale: false,
            external_wrench: false,
            actuator_gains: false,
            pushes: false,
            actuator_delay: true,
            observation_noise: true,
            base_mass: false,
            base_com: false,
            body_inertia: false,
            wheel_material: false,
        }
    }

    /// Everything off: a deterministic, noise-free environment (tests).
    pub fn none() -> Self {
        Self {
            actuator_delay: false,
            observation_noise: false,
            ..Self::eval()
        }
    }
}

/// Everything an environment needs, with LocoWM's numbers as defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Task.
    pub task: Task,
    /// Terrain.
    pub terrain: TerrainChoice,
    /// Physics step, s.
    pub physics_dt: f32,
    /// Physics steps per control step.
    pub decimation: usize,
    /// rapier substeps per physics step.
    pub solver_iterations: usize,
    /// Wheel collision shape.
    pub wheel_shape: crate::WheelShape,
    /// Speculative-contact margin, m (see `PhysicsConfig::prediction_distance`).
    pub prediction_distance: f32,
    /// Friction in rapier's biased pass (see `PhysicsConfig::friction_in_bias_pass`).
    pub friction_in_bias_pass: bool,
    /// PGS iterations per solver iteration (see `PhysicsConfig::pgs_iterations`).
    pub pgs_iterations: usize,
    /// How the legs' PD law is discretised (`"explicit_spring"`, the default, or `"implicit"`,
    /// the checkpoints' before session 33; see [`crate::LegPd`]).
    pub leg_pd: crate::LegPd,
    /// Episode length, s.
    pub episode_s: f32,
    /// Randomisation switches.
    pub randomization: Randomization,
    /// Reward weights by term name; missing names take the task's default weight, unknown
    /// names are a load error.
    pub rewards: BTreeMap<String, f32>,
    /// The unsecured payload on the platform (`[payload]` present = on). Off in training
    /// by default, as in the authors' code; on in evaluation.
    pub payload: Option<crate::PayloadConfig>,
    /// Spread initial episode counters uniformly over the episode (rsl_rl's "random
    /// initial episode length"), so resets do not happen in lockstep.
    pub random_initial_episode_length: bool,
    /// What `track_gravity_exp` compares (docs/decisions.md, "Gravity tracking").
    pub track_gravity: TrackGravity,
}

/// The gravity-tracking reward's comparison.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackGravity {
    /// The paper's intent: the ideal (effective) gravity in the base frame should point
    /// straight down the base's −z, i.e. its x/y vanish: the platform's normal aligns with the
    /// effective gravity, leaning into the acceleration.
    #[default]
    Effective,
    /// The authors' code: the body-frame gravity against the body-frame ideal gravity, both
    /// rotated by the same base rotation, so the term barely depends on the tilt.
    ReferenceCode,
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            task: Task::Locomotion,
            terrain: TerrainChoice::Stage1,
            physics_dt: 0.005,
            decimation: 4,
            solver_iterations: 1,
            wheel_shape: crate::WheelShape::Cylinder,
            prediction_distance: 0.005,
            friction_in_bias_pass: false,
            pgs_iterations: 2,
            leg_pd: crate::LegPd::ExplicitSpring,
            episode_s: 20.0,
            randomization: Randomization::default(),
            rewards: BTreeMap::new(),
            payload: None,
            random_initial_episode_length: true,
            track_gravity: TrackGravity::Effective,
        }
    }
}

/// A configuration error, naming the file and the field.
#[derive(Debug, thiserror::Error)]
#[error("{origin}: {field}: {reason}")]
pub struct ConfigError {
    /// File or other source.
    pub origin: String,
    /// The offending key.
    pub field: String,
    /// What is wrong.
    pub reason: String,
}

/// The field a TOML error's span points into: the key (with its table) when the span lies in a
/// `key = value` line's value (a bad value: an unknown variant, a wrong type), else the spanned
/// text itself (an unknown key is its own span).
fn span_field(text: &str, span: std::ops::Range<usize>) -> String {
    let start = span.start.min(text.len());
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[start..].find('\n').map_or(text.len(), |i| start + i);
    let line = &text[line_start..line_end];
    match line.split_once('=') {
        Some((key, _)) if start >= line_start + key.len() => {
            let key = key.trim();
            let table = text[..line_start]
                .lines()
                .rev()
                .map(str::trim)
                .find(|l| l.starts_with('['));
            match table.map(|t| t.trim_matches(|c| c == '[' || c == ']').trim()) {
                Some(t) if !t.is_empty() => format!("{t}.{key}"),
                _ => key.to_string(),
            }
        }
        _ => text.get(span).unwrap_or_default().to_string(),
    }
}

impl EnvConfig {
    /// Parses TOML; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| ConfigError {
            origin: origin.into(),
            field: e.span().map(|s| span_field(text, s)).unwrap_or_default(),
            reason: e.message().to_string(),
        })?;
        cfg.validate(origin)?;
        Ok(cfg)
    }

    /// Reads and parses a TOML file.
    pub fn from_toml_file(path: &Path) -> Result<Self, ConfigError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            origin: origin.clone(),
            field: "file".into(),
            reason: e.to_string(),
        })?;
        Self::from_toml_str(&text, &origin)
    }

    /// Checks values and reward names.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |field: &str, reason: &str| {
            Err(ConfigError {
                origin: origin.into(),
                field: field.into(),
                reason: reason.into(),
            })
        };
        if !(self.physics_dt > 0.0 && self.physics_dt <= 0.05) {
            return bad("physics_dt", "must be in (0, 0.05] s");
        }
        if self.decimation == 0 {
            return bad("decimation", "must be at least 1");
        }
        if (self.control_dt() - locowm_spec::CONTROL_DT).abs() > 1e-6 {
            return bad(
                "decimation",
                &format!(
                    "physics_dt × decimation is {} s, not the 50 Hz control period {} s",
                    self.control_dt(),
                    locowm_spec::CONTROL_DT
                ),
            );
        }
        if self.solver_iterations == 0 {
            return bad("solver_iterations", "must be at least 1");
        }
        if !(1..=16).contains(&self.pgs_iterations) {
            return bad("pgs_iterations", "must be in 1..=16");
        }
        if !(self.prediction_distance > 0.0 && self.prediction_distance < 0.1) {
            return bad("prediction_distance", "must be in (0, 0.1) m");
        }
        if !(self.episode_s > 0.0) {
            return bad("episode_s", "must be positive");
        }
        if let Some(p) = &self.payload {
            for (field, v) in [
                ("radius", p.radius),
                ("height", p.height),
                ("mass", p.mass),
                ("friction", p.friction),
            ] {
                if !(v > 0.0 && v.is_finite()) {
                    return bad(&format!("payload.{field}"), "must be a positive number");
                }
            }
            for (field, r) in p.randomize.named() {
                if let Some([lo, hi]) = r
                    && !(lo > 0.0 && lo <= hi && hi.is_finite())
                {
                    return bad(
                        &format!("payload.randomize.{field}"),
                        "must be [lo, hi] with 0 < lo <= hi",
                    );
                }
            }
        }
        for (name, w) in &self.rewards {
            if RewardTerm::from_name(name).is_none() {
                return bad(&format!("rewards.{name}"), "unknown reward term");
            }
            if !w.is_finite() {
                return bad(&format!("rewards.{name}"), "weight must be a finite number");
            }
        }
        Ok(())
    }

    /// The weight of every term for this task: the task's default table overridden by
    /// [`EnvConfig::rewards`]. Terms absent from the task's table have weight 0.
    pub fn reward_weights(&self) -> Vec<(RewardTerm, f32)> {
        let table = match self.task {
            Task::Locomotion => LOCOMOTION_WEIGHTS,
            Task::Transport => TRANSPORT_WEIGHTS,
        };
        RewardTerm::ALL
            .iter()
            .map(|&t| {
                let default = table.iter().find(|(k, _)| *k == t).map_or(0.0, |(_, w)| *w);
                (t, self.rewards.get(t.name()).copied().unwrap_or(default))
            })
            .collect()
    }

    /// The coarse stepping option (issue 22): 2 physics steps of 10 ms per control step, with
    /// 4 PGS iterations instead of 2 (with 2, the 15 s stance, the ω·r drive and the push
    /// recovery checks fail at 10 ms), and a speculative-contact margin of 0.01 m, one step's
    /// travel at 1 m/s as the default's 0.005 m is at 5 ms (with 0.005 m at 10 ms the wheels
    /// stall on the rough tiles: 0.236 and 0.049 m/s where MuJoCo rolls at 0.613 and 0.593,
    /// session 29). About twice the control steps/s of the default 4 × 5 ms; never the default
    /// (docs/results.md, "Simulator against MuJoCo"; docs/decisions.md, "Coarse stepping").
    /// The actuator delay is drawn in whole 10 ms steps, 0–10 ms.
    pub fn coarse_stepping(self) -> Self {
        Self {
            physics_dt: 0.01,
            decimation: 2,
            pgs_iterations: 4,
            prediction_distance: 0.01,
            ..self
        }
    }

    /// Actuator delays drawn at reset: whole physics steps `0..n` covering at most
    /// [`locowm_spec::MAX_ACTUATOR_DELAY_S`] (0–3 steps at 5 ms, 0–1 at 10 ms). The delay line
    /// holds 4 targets, so below a 5 ms step the delay is cut to 3 steps (under 15 ms).
    pub fn actuator_delay_choices(&self) -> usize {
        ((locowm_spec::MAX_ACTUATOR_DELAY_S / self.physics_dt + 1e-4).floor() as usize + 1).min(4)
    }

    /// The world's physics settings from these.
    pub fn physics(&self) -> crate::PhysicsConfig {
        crate::PhysicsConfig {
            dt: self.physics_dt,
            solver_iterations: self.solver_iterations,
            wheel_shape: self.wheel_shape,
            prediction_distance: self.prediction_distance,
            friction_in_bias_pass: self.friction_in_bias_pass,
            pgs_iterations: self.pgs_iterations,
            leg_pd: self.leg_pd,
            ..Default::default()
        }
    }

    /// Control step, s.
    pub fn control_dt(&self) -> f32 {
        self.physics_dt * self.decimation as f32
    }

    /// Control steps per episode.
    pub fn episode_steps(&self) -> u32 {
        (self.episode_s / self.control_dt()).round() as u32
    }
}
