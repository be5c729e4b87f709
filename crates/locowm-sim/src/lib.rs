//! locowm-sim: the Go2-W payload-transport simulator on rapier.
//!
//! It owns the robot model (`assets/go2w.urdf`, loaded and merged in [`urdf`]), the rapier
//! world with its motors ([`World`]), and — still to come (issue 3) — terrains, payload,
//! randomisation, observations, rewards and terminations as a vectorised environment. It
//! knows nothing of neural networks, PPO or plotting: a learning crate adapts it to
//! `locowm_ppo::VecEnv` one layer up. Start reading at [`World::new`].
#![warn(missing_docs)]

use std::path::PathBuf;

pub mod commands;
pub mod config;
mod env;
pub mod rewards;
pub mod terrain;
pub mod urdf;
mod world;

pub use config::{EnvConfig, Randomization, Task, TerrainChoice};
pub use env::{
    ACTIONS, BaseKinematics, CRITIC_OBS_LOCOMOTION, CRITIC_OBS_TRANSPORT, FinishedEpisode, Go2wVecEnv, HISTORY,
    POLICY_OBS, PushEvent, SCAN_POINTS, StepInfo, StepOutput, WM_TARGET, lowpass_alpha,
};
pub use world::{
    Actuation, Ground, PLATFORM_TOP_Z, PayloadConfig, PayloadRanges, PayloadStatus, PhysicalVariation, PhysicsConfig,
    RobotModel, WheelShape, World,
};

/// The 16 actuated joints in the order used by actions, joint observations and torques:
/// the 12 leg joints leg-major (FR, FL, RR, RL; hip, thigh, calf), then the 4 wheels in the
/// same leg order. See docs/decisions.md, "Joint order".
#[rustfmt::skip]
pub const JOINTS: [&str; 16] = [
    "FR_hip_joint", "FR_thigh_joint", "FR_calf_joint",
    "FL_hip_joint", "FL_thigh_joint", "FL_calf_joint",
    "RR_hip_joint", "RR_thigh_joint", "RR_calf_joint",
    "RL_hip_joint", "RL_thigh_joint", "RL_calf_joint",
    "FR_foot_joint", "FL_foot_joint", "RR_foot_joint", "RL_foot_joint",
];

/// Errors of the simulator's loaders.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The robot description is unreadable or inconsistent.
    #[error("{}: {field}: {reason}", path.display())]
    Urdf {
        /// The file.
        path: PathBuf,
        /// The element at fault.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

/// Path of the cleaned Go2-W URDF shipped in `assets/`.
pub fn default_urdf() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/go2w.urdf"))
}
