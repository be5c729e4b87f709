//! Sim in the loop for the deploy runtime (issue 20): the simulator as a robot that reports raw
//! sensor frames and takes the runtime's output, so only what a real robot would exchange
//! crosses the boundary.

use std::path::Path;

use locowm_deploy::{Fault, Runtime, SensorFrame, TickOutput};
use locowm_sim::commands::CommandProfile;
use locowm_sim::{EnvConfig, Go2wVecEnv, PayloadConfig, Randomization, RobotModel, Task, TerrainChoice};
use serde::Deserialize;

/// A sim-in-the-loop scenario (`deploy-sim --scenario FILE`): where, how long, and the
/// command the robot is given.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeployScenario {
    /// Terrain.
    pub terrain: TerrainChoice,
    /// Duration, s.
    pub seconds: f32,
    /// Seed of the episode.
    #[serde(default)]
    pub seed: u64,
    /// The payload on the platform.
    #[serde(default)]
    pub payload: bool,
    /// The command profile (the scripted profiles of the evaluation).
    pub command: CommandProfile,
}

impl Default for DeployScenario {
    /// 10 s on flat ground with the payload, a 2.5 s ramp to 1 m/s.
    fn default() -> Self {
        Self {
            terrain: TerrainChoice::Flat,
            seconds: 10.0,
            seed: 1,
            payload: true,
            command: CommandProfile::Ramp { vx: 1.0, ramp_s: 2.5 },
        }
    }
}

impl DeployScenario {
    /// Reads and checks `path`; errors name the file and the field.
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let s: Self = toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        if !(s.seconds.is_finite() && s.seconds > 0.0 && s.seconds <= 600.0) {
            return Err(format!(
                "{}: seconds: {} must be in (0, 600]",
                path.display(),
                s.seconds
            ));
        }
        Ok(s)
    }

    /// The simulator for it: one robot, the evaluation's randomisation without observation
    /// noise (the runtime sees clean sensors), no contact terminations (transport).
    pub fn env(&self, model: RobotModel) -> Go2wVecEnv {
        let cfg = EnvConfig {
            task: Task::Transport,
            terrain: self.terrain,
            episode_s: self.seconds + 1.0,
            randomization: Randomization {
                observation_noise: false,
                ..Randomization::eval()
            },
            payload: self.payload.then(PayloadConfig::default),
            random_initial_episode_length: false,
            ..EnvConfig::default()
        };
        let mut env = Go2wVecEnv::new(cfg, model, 1);
        env.set_command_profile(Some(self.command.clone()));
        env.reset(self.seed);
        env
    }
}

/// What a robot exchanges with the runtime each tick.
pub trait RobotIo {
    /// This tick's sensor frame, or `None` when no message arrived.
    fn read(&mut self) -> Option<SensorFrame>;
    /// Applies the runtime's output; returns true when the robot's episode ended (the runtime
    /// starts over).
    fn write(&mut self, out: &TickOutput) -> bool;
}

/// Robot 0 of a vectorised simulator as a [`RobotIo`]. The simulator runs the same action
/// path (locowm-spec's `ActionPath`) as the runtime, so it takes the raw action; the runtime's
/// targets are what a real robot's joint controllers would take.
#[derive(Debug)]
pub struct SimRobot {
    /// The simulator (its robot 0 is driven, any others hold still).
    pub env: Go2wVecEnv,
    actions: Vec<f32>,
}

impl SimRobot {
    /// Drives robot 0 of `env`.
    pub fn new(env: Go2wVecEnv) -> Self {
        let actions = vec![0.0; env.num_envs() * 16];
        Self { env, actions }
    }
}

impl RobotIo for SimRobot {
    fn read(&mut self) -> Option<SensorFrame> {
        let r = self.env.readings(0);
        let (q, qd) = self.env.joint_state(0);
        Some(SensorFrame {
            command: r.command,
            ang_vel: r.ang_vel,
            gravity: Some(r.gravity),
            orientation_xyzw: self.env.base_kinematics(0).orientation_xyzw,
            q,
            qd,
        })
    }

    fn write(&mut self, out: &TickOutput) -> bool {
        self.actions[..16].copy_from_slice(&out.action);
        let o = self.env.step(&self.actions);
        o.terminated[0] || o.truncated[0]
    }
}

/// What a sim-in-the-loop run did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DeploySimReport {
    /// Ticks run.
    pub ticks: usize,
    /// The raw action of every tick.
    pub actions: Vec<[f32; 16]>,
    /// Episodes that ended.
    pub episodes: usize,
    /// Ticks the watchdog held the robot, by fault.
    pub faults: Vec<(Fault, usize)>,
}

/// Runs `runtime` against `robot` for `ticks` ticks, each tick into `recorder` when given.
pub fn run_deploy_sim(
    runtime: &mut Runtime,
    robot: &mut dyn RobotIo,
    ticks: usize,
    mut recorder: Option<&mut locowm_deploy::Recorder>,
) -> DeploySimReport {
    let mut report = DeploySimReport::default();
    for tick in 0..ticks {
        let frame = robot.read();
        let out = runtime.tick(frame.as_ref());
        if let Some(r) = recorder.as_deref_mut() {
            let mut observation = [0.0f32; 262];
            observation.copy_from_slice(runtime.observation());
            r.record(locowm_deploy::TickRecord {
                tick: tick as u64,
                frame,
                fresh: frame.is_some(),
                observation,
                out,
                parts: runtime.trace().as_ref().and_then(locowm_deploy::TickParts::from_trace),
            });
        }
        if let Some(f) = out.fault {
            match report.faults.iter_mut().find(|(g, _)| *g == f) {
                Some((_, n)) => *n += 1,
                None => report.faults.push((f, 1)),
            }
        }
        report.actions.push(out.action);
        if robot.write(&out) {
            runtime.reset();
            report.episodes += 1;
        }
        report.ticks += 1;
    }
    report
}
/// The sensor frames `runtime` meets driving `robot` for `ticks` ticks (episodes restarted as
/// they end), to replay through other runtimes: the latency benchmark's input.
pub fn record_frames(runtime: &mut Runtime, robot: &mut dyn RobotIo, ticks: usize) -> Vec<SensorFrame> {
    let mut frames = Vec::with_capacity(ticks);
    for _ in 0..ticks {
        let Some(f) = robot.read() else { continue };
        let out = runtime.tick(Some(&f));
        frames.push(f);
        if robot.write(&out) {
            runtime.reset();
        }
    }
    frames
}

/// The largest |difference| between two runtimes' raw actions over the same frames (both reset
/// first): e.g. half against f32 weights.
pub fn max_action_difference(a: &mut Runtime, b: &mut Runtime, frames: &[SensorFrame]) -> f32 {
    a.reset();
    b.reset();
    let mut worst = 0.0f32;
    for f in frames {
        let (x, y) = (a.tick(Some(f)), b.tick(Some(f)));
        for (p, q) in x.action.iter().zip(&y.action) {
            worst = worst.max((p - q).abs());
        }
    }
    worst
}

/// One tick's latency percentiles, µs.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TickLatency {
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// Slowest tick.
    pub max_us: f64,
}

/// Times `runtime.tick` on each frame (after 20 warm-up ticks and a reset), batch 1 on the
/// calling thread.
///
/// # Panics
/// If `frames` is empty.
pub fn tick_latency(runtime: &mut Runtime, frames: &[SensorFrame]) -> TickLatency {
    assert!(!frames.is_empty(), "no frames to time");
    for f in frames.iter().take(20) {
        runtime.tick(Some(f));
    }
    runtime.reset();
    let mut t: Vec<f64> = frames
        .iter()
        .map(|f| {
            let t0 = std::time::Instant::now();
            std::hint::black_box(runtime.tick(Some(f)));
            t0.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    t.sort_by(f64::total_cmp);
    let at = |q: f64| t[((t.len() - 1) as f64 * q).round() as usize];
    TickLatency {
        p50_us: at(0.5),
        p99_us: at(0.99),
        max_us: t[t.len() - 1],
    }
}
