//! Sim in the loop for the deploy runtime (issue 20): the simulator as a robot
//! ([`locowm_deploy::RobotIo`]) that reports raw sensor frames and takes the runtime's joint
//! targets, so only what a real robot would exchange crosses the boundary; and the scenarios
//! `deploy-sim` runs.

use std::path::Path;

use locowm_deploy::{RobotIo, SensorFrame, TickOutput};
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

/// Robot 0 of a vectorised simulator as a [`RobotIo`]: it reports raw sensor readings and
/// takes the runtime's joint targets (leg positions, wheel velocities) into its actuator delay
/// line and PD motors ([`Go2wVecEnv::step_targets`]), as a real robot's joint controllers would.
#[derive(Debug)]
pub struct SimRobot {
    /// The simulator (its robot 0 is driven, any others hold q0 with their wheels braked).
    pub env: Go2wVecEnv,
    targets: Vec<f32>,
}

impl SimRobot {
    /// Drives robot 0 of `env`.
    pub fn new(env: Go2wVecEnv) -> Self {
        let targets = (0..env.num_envs()).flat_map(|_| locowm_spec::DEFAULT_POSE).collect();
        Self { env, targets }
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
        self.targets[..12].copy_from_slice(&out.leg_targets);
        self.targets[12..16].copy_from_slice(&out.wheel_velocity);
        let o = self.env.step_targets(&self.targets);
        o.terminated[0] || o.truncated[0]
    }
}
