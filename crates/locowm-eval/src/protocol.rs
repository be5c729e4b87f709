//! The two evaluation protocols of the paper (appendix B.8) as the authors' `eval.py` runs
//! them (reference §2.4, §9.4, §9.5, §11): terrain leveling on the 16 evaluation lanes and
//! payload success on the success track. Any [`Controller`] can be evaluated; trials are
//! environments of one vectorised simulator, stepped in parallel, from a fixed seed.

use locowm_adapter::Controller;
use locowm_sim::commands::CommandProfile;
use locowm_sim::terrain::TerrainGrid;
use locowm_sim::{EnvConfig, Go2wVecEnv, PayloadConfig, Randomization, RobotModel, Task, TerrainChoice};
use locowm_spec::{ACTIONS, POLICY_OBS};
use serde::{Deserialize, Serialize};

use crate::metrics::{Running, roll_pitch};

/// Terrain types of the evaluation grids, in column order (column c is type c / 4).
pub const TERRAINS: [&str; 4] = ["Slope", "Bump", "Rough", "Bridge"];
/// Tiers of the evaluation grids, percent (column c is tier c mod 4).
pub const TIERS: [u32; 4] = [25, 50, 75, 100];
/// Conditions: 4 terrains × 4 tiers.
pub const CONDITIONS: usize = 16;

/// Terrain type and tier of evaluation condition `c` (a terrain column).
pub fn condition(c: usize) -> (&'static str, u32) {
    (TERRAINS[c / 4], TIERS[c % 4])
}

/// Settings shared by both protocols.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalOptions {
    /// Trials per condition.
    pub trials: usize,
    /// Seed of the whole evaluation.
    pub seed: u64,
    /// Target forward speed, m/s.
    pub speed: f32,
    /// Linear ramp to `speed`, s.
    pub ramp_s: f32,
    /// The acceleration suite's profiles and timing.
    #[serde(default)]
    pub accel: crate::accel::AccelSettings,
    /// The push suite's grid and timing (its own trials per cell).
    #[serde(default)]
    pub push: crate::push::PushSettings,
    /// Replay files of chosen trials (`eval --record`); not part of the results.
    #[serde(skip)]
    pub record: Option<crate::record::RecordOptions>,
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            trials: 16,
            seed: 1,
            speed: 1.0,
            ramp_s: 2.5,
            accel: crate::accel::AccelSettings::default(),
            push: crate::push::PushSettings::default(),
            record: None,
        }
    }
}

/// Timing of the terrain-leveling protocol: ramp, settle, then the measurement window.
pub const LEVELING_SETTLE_S: f32 = 0.5;
/// Measurement window of terrain leveling, s.
pub const LEVELING_MEASURE_S: f32 = 15.0;
/// The relief under the height scan above which a terrain feature counts as present, m.
pub const FEATURE_RELIEF_M: f32 = 0.015;
/// Success: forward travel from the spawn point, m.
pub const SUCCESS_DISTANCE_M: f32 = 5.0;
/// Success trial time limit, s.
pub const SUCCESS_TIMEOUT_S: f32 = 15.0;
/// Payload checks of terrain leveling start at this control step (reference §2.3).
pub(crate) const TIP_CHECK_FROM_STEP: usize = 10;
/// A success-track environment gives up after this many drops during the ramp.
pub const MAX_RAMP_RETRIES: u32 = 20;
/// A success-track trial is off its lane when its base reaches the feature band more than this
/// sideways from its spawn point: half the wheel track at q0, rounded down (the URDF's hip and
/// thigh offsets, 0.0465 + 0.0955 = 0.142 m; a test checks it against the model). On the
/// one-sided bridge, whose edge runs along the lane's centre line, a robot that far off arrives
/// with the wheels of both sides on one half: it meets a full step or none, not the one-sided
/// one. Measured at the band's start, so a robot that slides off the step inside the band (as
/// the bridge's lateral load pushes it) still counts as on its lane. The paper's success rate
/// does not look at this; the tables report it beside the rate (docs/decisions.md, "Success
/// track: off lane").
pub const OFF_LANE_M: f32 = 0.14;

/// One terrain-leveling trial, measured over its gated steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LevelingTrial {
    /// Condition (terrain column).
    pub condition: usize,
    /// Gated (measured, feature-present, alive) steps; the trial is valid when > 0.
    pub gated_steps: u32,
    /// Pitch error RMS, peak, mean |·|, degrees (target: horizontal).
    pub pitch_deg: [f32; 3],
    /// Roll error RMS, peak, mean |·|, degrees.
    pub roll_deg: [f32; 3],
    /// World-frame vertical base acceleration |a_z|: mean and peak, m/s² (the paper's metric).
    pub az: [f32; 2],
    /// World-frame vertical base velocity |v_z|: mean and peak, m/s (the authors' code).
    pub vz: [f32; 2],
    /// RMS of v_x − v_cmd in the base frame, m/s.
    pub e_track: f32,
    /// Mean of v_x − v_cmd (negative: the robot drives slower than commanded), m/s.
    #[serde(default = "nan")]
    pub e_track_mean: f32,
    /// Largest slide of the payload on the platform (base-frame xy) since the first measured
    /// step, m (untipped trials only, else NaN).
    pub slide_m: f32,
    /// The payload stayed upright and on the platform for the whole trial.
    pub success: bool,
    /// When it tipped, s after the start (NaN if it did not).
    pub tipped_at_s: f32,
    /// The base or a hip touched the ground at some point.
    pub fell: bool,
    /// Gated steps on which the base was more than [`OFF_LANE_M`] sideways from its lane's
    /// centre line (its spawn point); `None` in results written before it was measured. On the
    /// bridge lanes such a step's wheels no longer straddle the edge, so it measures a full step
    /// or flat ground beside the edge rather than the one-sided bridge; the feature gate still
    /// counts it, since the height scan reaches about 0.5 m to each side.
    #[serde(default)]
    pub off_lane_steps: Option<u32>,
}

impl LevelingTrial {
    /// Fraction of the gated steps on the lane (`None` when not measured or nothing was gated).
    pub fn on_lane_fraction(&self) -> Option<f32> {
        let off = self.off_lane_steps?;
        (self.gated_steps > 0).then(|| 1.0 - off as f32 / self.gated_steps as f32)
    }
}

/// Outcome of one success-track trial.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SuccessOutcome {
    /// Travelled the distance with the payload above the base.
    Success,
    /// The payload fell below the base after the ramp.
    Drop,
    /// Neither within the time limit.
    Timeout,
    /// Every attempt lost the payload during the ramp ([`MAX_RAMP_RETRIES`]); not counted.
    Uncounted,
}

/// One success-track trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuccessTrial {
    /// Condition (terrain column).
    pub condition: usize,
    /// How it ended.
    pub outcome: SuccessOutcome,
    /// Drops during the ramp before this trial (retried, excluded from the rate).
    pub ramp_drops: u32,
    /// Forward travel when it ended, m.
    pub distance_m: f32,
    /// The base or a hip touched the ground during the counted attempt.
    pub fell: bool,
    /// Sideways offset of the base from its spawn point when it first reached the success
    /// track's feature band (2.0 m ahead), m; NaN where the attempt never reached it. Above
    /// [`OFF_LANE_M`] the trial arrived off its lane.
    #[serde(default = "nan")]
    pub entry_lateral_m: f32,
}

impl SuccessTrial {
    /// Whether the base arrived at the feature band more than [`OFF_LANE_M`] sideways off.
    pub fn off_lane(&self) -> bool {
        self.entry_lateral_m > OFF_LANE_M
    }
}

pub(crate) fn eval_env(terrain: TerrainChoice, episode_s: f32, model: RobotModel, n: usize) -> Go2wVecEnv {
    let cfg = EnvConfig {
        // Transport: no contact terminations (reference §8.4); the payload is on.
        task: Task::Transport,
        terrain,
        episode_s,
        randomization: Randomization::eval(),
        payload: Some(PayloadConfig::default()),
        random_initial_episode_length: false,
        ..EnvConfig::default()
    };
    Go2wVecEnv::new(cfg, model, n)
}

/// Most trials one protocol runs per condition (each trial is a robot with its own world).
pub const MAX_TRIALS: usize = 256;

/// Why a protocol cannot run.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EvalError {
    /// The controller does not map the policy observation to the actions.
    #[error("controller: expected {POLICY_OBS}→{ACTIONS} (policy observation → actions), got {obs}→{actions}")]
    ControllerWidth {
        /// Its observation width.
        obs: usize,
        /// Its action width.
        actions: usize,
    },
    /// `trials` is out of range.
    #[error("trials: must be 1..={MAX_TRIALS} per condition, got {0}")]
    Trials(usize),
    /// The controller produced a non-finite action.
    #[error("controller: non-finite action {value} for trial {trial} at control step {step}; no result is reported")]
    NonFiniteAction {
        /// The robot (trial) index.
        trial: usize,
        /// The control step.
        step: usize,
        /// The value.
        value: f32,
    },
    /// A replay file could not be written.
    #[error("recording: {0}")]
    Record(String),
    /// A speed or ramp that is not a finite number in range.
    #[error("{field}: {value} is out of range ({range})")]
    Option {
        /// `speed` or `ramp_s`.
        field: &'static str,
        /// The value given.
        value: f32,
        /// What is allowed.
        range: &'static str,
    },
}

/// A terrain column as a file-name tag (`slope-1`, `bridge-4`).
pub(crate) fn condition_tag(c: usize) -> String {
    let (t, tier) = condition(c);
    format!("{}-{tier}", t.to_lowercase())
}

impl From<crate::record::RecordError> for EvalError {
    fn from(e: crate::record::RecordError) -> Self {
        EvalError::Record(e.to_string())
    }
}

/// A controller that emits NaN or ±∞ is broken, not lucky: the simulator would read such an
/// action as zero and the trial could pass, so the protocol stops instead (issue 19, item 4).
pub(crate) fn check_actions(actions: &[f32], step: usize) -> Result<(), EvalError> {
    match actions.iter().position(|a| !a.is_finite()) {
        None => Ok(()),
        Some(i) => Err(EvalError::NonFiniteAction {
            trial: i / ACTIONS,
            step,
            value: actions[i],
        }),
    }
}

pub(crate) fn check(c: &dyn Controller, opts: &EvalOptions) -> Result<(), EvalError> {
    if c.obs_dim() != POLICY_OBS || c.action_dim() != ACTIONS {
        return Err(EvalError::ControllerWidth {
            obs: c.obs_dim(),
            actions: c.action_dim(),
        });
    }
    if !(1..=MAX_TRIALS).contains(&opts.trials) {
        return Err(EvalError::Trials(opts.trials));
    }
    if !(opts.speed.is_finite() && opts.speed.abs() <= 3.0) {
        return Err(EvalError::Option {
            field: "speed",
            value: opts.speed,
            range: "[−3, 3] m/s",
        });
    }
    if !(opts.ramp_s.is_finite() && (0.0..=30.0).contains(&opts.ramp_s)) {
        return Err(EvalError::Option {
            field: "ramp_s",
            value: opts.ramp_s,
            range: "[0, 30] s",
        });
    }
    Ok(())
}

/// Terrain leveling: `trials` robots per condition on the evaluation lanes, all starting at
/// their lane's tile centre with yaw 0; a ramp to `speed`, a settle, then 15 s measured on
/// the steps where a terrain feature lies under the height scan. `progress(done, total)` is
/// called once per control step.
pub fn run_leveling(
    controller: &mut dyn Controller,
    model: RobotModel,
    opts: &EvalOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<LevelingTrial>, EvalError> {
    run_drive(controller, model, opts, TerrainChoice::EvalLanes, CONDITIONS, progress)
}

/// The same ramp-and-hold drive on flat ground, `trials` robots, every step after the
/// settle measured (no feature gate): the Stage-1 acceptance check of issue 6. Trials
/// report condition 0.
pub fn run_flat(
    controller: &mut dyn Controller,
    model: RobotModel,
    opts: &EvalOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<LevelingTrial>, EvalError> {
    run_drive(controller, model, opts, TerrainChoice::Flat, 1, progress)
}

fn run_drive(
    controller: &mut dyn Controller,
    model: RobotModel,
    opts: &EvalOptions,
    terrain: TerrainChoice,
    conditions: usize,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<LevelingTrial>, EvalError> {
    check(controller, opts)?;
    let gated = terrain != TerrainChoice::Flat;
    let n = conditions * opts.trials;
    let mut env = eval_env(terrain, 60.0, model, n);
    let dt = env.config().control_dt();
    env.set_command_profile(Some(CommandProfile::Ramp {
        vx: opts.speed,
        ramp_s: opts.ramp_s,
    }));
    env.reset(opts.seed);
    let suite = if gated { "terrain" } else { "flat" };
    let mut rec = crate::record::Recording::start(opts.record.as_ref(), suite, &env, |i| {
        if gated {
            condition_tag(env.column(i))
        } else {
            "flat".into()
        }
    })?;
    let warmup = ((opts.ramp_s + LEVELING_SETTLE_S) / dt).round() as usize;
    let total = warmup + (LEVELING_MEASURE_S / dt).round() as usize;
    let mut actions = vec![0.0f32; n * locowm_sim::ACTIONS];
    let mut alive = vec![true; n];
    let mut tipped = vec![false; n];
    let mut tipped_at = vec![f32::NAN; n];
    let mut fell = vec![false; n];
    let mut acc = vec![[Running::default(); 5]; n]; // pitch, roll, a_z, v_z, e_track
    let mut slide_ref: Vec<Option<[f32; 2]>> = vec![None; n];
    let mut slide = vec![0.0f32; n];
    let mut off_lane = vec![0u32; n];
    let (mut done, mut tip_now) = (vec![false; n], vec![false; n]);
    for step in 0..total {
        controller.act(env.observations().0, n, &mut actions);
        check_actions(&actions, step)?;
        let out = env.step(&actions);
        for i in 0..n {
            done[i] = out.terminated[i] || out.truncated[i];
            tip_now[i] = out.info.payload_tipped[i];
        }
        rec.capture(&out);
        rec.step(&env, (step + 1) as f32 * dt)?;
        for i in 0..n {
            if !alive[i] {
                continue;
            }
            if done[i] {
                alive[i] = false;
                continue;
            }
            if step + 1 >= TIP_CHECK_FROM_STEP && tip_now[i] && !tipped[i] {
                tipped[i] = true;
                tipped_at[i] = (step + 1) as f32 * dt;
            }
            fell[i] |= env.fallen(i);
            if step < warmup || (gated && env.scan_relief(i) <= FEATURE_RELIEF_M) {
                continue;
            }
            let k = env.base_kinematics(i);
            let (roll, pitch) = roll_pitch(k.orientation_xyzw);
            let cmd = env.command(i)[0];
            let a = &mut acc[i];
            a[0].push(pitch.to_degrees());
            a[1].push(roll.to_degrees());
            a[2].push(k.linear_acceleration[2]);
            a[3].push(k.linear_velocity[2]);
            a[4].push(k.linear_velocity_body[0] - cmd);
            if (k.position[1] - env.origin(i)[1]).abs() > OFF_LANE_M {
                off_lane[i] += 1;
            }
            if !tipped[i]
                && let Some(p) = env.payload_status(i)
            {
                let xy = payload_xy_in_base(&k, p.pose.translation.to_array());
                let r = *slide_ref[i].get_or_insert(xy);
                slide[i] = slide[i].max(((xy[0] - r[0]).powi(2) + (xy[1] - r[1]).powi(2)).sqrt());
            }
        }
        progress(step + 1, total);
    }
    rec.finish()?;
    Ok((0..n)
        .map(|i| {
            let a = &acc[i];
            let s3 = |r: &Running| r.stats().map_or([f32::NAN; 3], |s| [s.rms, s.peak, s.mean_abs]);
            let s2 = |r: &Running| r.stats().map_or([f32::NAN; 2], |s| [s.mean_abs, s.peak]);
            LevelingTrial {
                condition: if gated { env.column(i) } else { 0 },
                gated_steps: a[0].count(),
                pitch_deg: s3(&a[0]),
                roll_deg: s3(&a[1]),
                az: s2(&a[2]),
                vz: s2(&a[3]),
                e_track: a[4].stats().map_or(f32::NAN, |s| s.rms),
                e_track_mean: a[4].stats().map_or(f32::NAN, |s| s.mean),
                slide_m: if tipped[i] || a[0].count() == 0 {
                    f32::NAN
                } else {
                    slide[i]
                },
                success: !tipped[i],
                tipped_at_s: tipped_at[i],
                fell: fell[i],
                off_lane_steps: Some(off_lane[i]),
            }
        })
        .collect())
}

fn nan() -> f32 {
    f32::NAN
}

pub(crate) fn payload_xy_in_base(k: &locowm_sim::BaseKinematics, p: [f32; 3]) -> [f32; 2] {
    // rotate (p − base) by the inverse base rotation: v' = v + 2w(u×v)' … done explicitly
    let [x, y, z, w] = k.orientation_xyzw;
    let (qx, qy, qz) = (-x, -y, -z);
    let v = [p[0] - k.position[0], p[1] - k.position[1], p[2] - k.position[2]];
    let t = [
        2.0 * (qy * v[2] - qz * v[1]),
        2.0 * (qz * v[0] - qx * v[2]),
        2.0 * (qx * v[1] - qy * v[0]),
    ];
    [
        v[0] + w * t[0] + (qy * t[2] - qz * t[1]),
        v[1] + w * t[1] + (qz * t[0] - qx * t[2]),
    ]
}

/// Payload success: `trials` robots per condition on the success track, each driving until
/// one counted trial ends — success (5 m of travel with the payload above the base), a drop
/// after the ramp, or the 15 s time-out. A drop during the ramp resets the robot and is
/// retried, up to [`MAX_RAMP_RETRIES`] times.
pub fn run_success(
    controller: &mut dyn Controller,
    model: RobotModel,
    opts: &EvalOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<SuccessTrial>, EvalError> {
    check(controller, opts)?;
    let n = CONDITIONS * opts.trials;
    let mut env = eval_env(TerrainChoice::SuccessTrack, SUCCESS_TIMEOUT_S, model, n);
    let dt = env.config().control_dt();
    env.set_command_profile(Some(CommandProfile::Ramp {
        vx: opts.speed,
        ramp_s: opts.ramp_s,
    }));
    env.reset(opts.seed);
    let ramp_steps = (opts.ramp_s / dt).round() as u32;
    let episode = (SUCCESS_TIMEOUT_S / dt).round() as usize;
    let max_steps = episode * (MAX_RAMP_RETRIES as usize + 1);
    let mut actions = vec![0.0f32; n * locowm_sim::ACTIONS];
    let mut result: Vec<Option<SuccessTrial>> = vec![None; n];
    let mut ramp_drops = vec![0u32; n];
    let mut fell = vec![false; n];
    let (mut timed_out, mut dropped) = (vec![false; n], vec![false; n]);
    let band = TerrainGrid::success_track()
        .feature_band
        .expect("the success track has a feature band");
    let mut entry_lateral = vec![f32::NAN; n];
    let mut remaining = n;
    let mut step = 0;
    let mut rec =
        crate::record::Recording::start(opts.record.as_ref(), "success", &env, |i| condition_tag(env.column(i)))?;
    while remaining > 0 && step < max_steps {
        controller.act(env.observations().0, n, &mut actions);
        check_actions(&actions, step)?;
        let out = env.step(&actions);
        for i in 0..n {
            timed_out[i] = out.terminated[i] || out.truncated[i];
            dropped[i] = out.info.payload_dropped[i];
        }
        rec.capture(&out);
        rec.step(&env, (step + 1) as f32 * dt)?;
        for i in 0..n {
            if result[i].is_some() {
                continue;
            }
            fell[i] |= env.fallen(i);
            let k = env.base_kinematics(i);
            let distance = k.position[0] - env.origin(i)[0];
            if entry_lateral[i].is_nan() && distance >= band.0 {
                entry_lateral[i] = (k.position[1] - env.origin(i)[1]).abs();
            }
            let above = env
                .payload_status(i)
                .is_some_and(|p| p.pose.translation.z >= k.position[2]);
            let outcome = if timed_out[i] {
                // The state read now is the next episode's; the time-out is the outcome.
                Some(SuccessOutcome::Timeout)
            } else if distance > SUCCESS_DISTANCE_M && above {
                Some(SuccessOutcome::Success)
            } else if dropped[i] && env.episode_step(i) < ramp_steps {
                ramp_drops[i] += 1;
                if ramp_drops[i] > MAX_RAMP_RETRIES {
                    Some(SuccessOutcome::Uncounted)
                } else {
                    fell[i] = false;
                    entry_lateral[i] = f32::NAN;
                    env.reset_env(i);
                    None
                }
            } else if dropped[i] {
                Some(SuccessOutcome::Drop)
            } else {
                None
            };
            if let Some(outcome) = outcome {
                result[i] = Some(SuccessTrial {
                    condition: env.column(i),
                    outcome,
                    ramp_drops: ramp_drops[i],
                    distance_m: distance,
                    fell: fell[i],
                    entry_lateral_m: entry_lateral[i],
                });
            }
            if result[i].is_some() {
                remaining -= 1;
            }
        }
        step += 1;
        progress(n - remaining, n);
    }
    rec.finish()?;
    Ok(result
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            r.unwrap_or(SuccessTrial {
                condition: env.column(i),
                outcome: SuccessOutcome::Uncounted,
                ramp_drops: ramp_drops[i],
                distance_m: f32::NAN,
                fell: fell[i],
                entry_lateral_m: entry_lateral[i],
            })
        })
        .collect())
}

/// Where a task-return measurement puts the training task's curricula (command ranges and
/// terrain rows) at its start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CurriculumStart {
    /// Where training starts: command level 0.1 (|vx| ≤ 0.1 m/s in transport) on the easiest
    /// terrain row. One 20 s episode per robot mostly stays there.
    #[default]
    Start,
    /// Where a long run settles: the full command ranges and a random terrain row per robot
    /// ([`Go2wVecEnv::set_curriculum_top`]).
    Top,
}

impl CurriculumStart {
    /// The name used in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Start => "start",
            Self::Top => "top",
        }
    }

    /// Parses [`Self::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "start" => Some(Self::Start),
            "top" => Some(Self::Top),
            _ => None,
        }
    }
}

/// A controller's return on a training task, measured with its deterministic actions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskReturn {
    /// Where the curricula started.
    pub curriculum: CurriculumStart,
    /// Robots.
    pub robots: usize,
    /// Control steps per robot.
    pub steps: usize,
    /// Seed.
    pub seed: u64,
    /// Mean reward per robot and step (every step counted, finished episodes or not).
    pub reward_per_step: f32,
    /// Episodes that ended within the run.
    pub episodes: usize,
    /// Mean return of those episodes (NaN when none ended).
    pub episode_return: f32,
}

/// The return of `controller` on the task `cfg` describes (e.g. Stage 2's transport
/// training task): `robots` robots for `steps` control steps from `seed`, the controller's
/// own (mean) actions, the task's rewards as PPO sees them, with the curricula starting at
/// `curriculum`. Compares a Stage-2 adapter with its base policy on the task it was trained
/// on.
#[allow(clippy::too_many_arguments)]
pub fn run_task_return(
    controller: &mut dyn Controller,
    model: RobotModel,
    cfg: &EnvConfig,
    curriculum: CurriculumStart,
    robots: usize,
    steps: usize,
    seed: u64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<TaskReturn, EvalError> {
    let opts = EvalOptions {
        trials: robots,
        ..EvalOptions::default()
    };
    check(controller, &opts)?;
    let mut env = Go2wVecEnv::new(cfg.clone(), model, robots);
    if curriculum == CurriculumStart::Top {
        env.set_curriculum_top(seed);
    }
    env.reset(seed);
    let mut actions = vec![0.0f32; robots * ACTIONS];
    let (mut total, mut running) = (0.0f64, vec![0.0f64; robots]);
    let mut finished = Vec::new();
    for step in 0..steps {
        controller.act(env.observations().0, robots, &mut actions);
        check_actions(&actions, step)?;
        let out = env.step(&actions);
        for i in 0..robots {
            let r = f64::from(out.reward[i]);
            total += r;
            running[i] += r;
            if out.terminated[i] || out.truncated[i] {
                finished.push(running[i]);
                running[i] = 0.0;
            }
        }
        progress(step + 1, steps);
    }
    let episodes = finished.len();
    Ok(TaskReturn {
        curriculum,
        robots,
        steps,
        seed,
        reward_per_step: (total / (robots * steps).max(1) as f64) as f32,
        episodes,
        episode_return: if episodes == 0 {
            f32::NAN
        } else {
            (finished.iter().sum::<f64>() / episodes as f64) as f32
        },
    })
}
