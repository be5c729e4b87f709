//! locowm-sim: the Go2-W payload-transport simulator on rapier.
//!
//! It owns the robot model (`assets/go2w.urdf`, loaded and merged in [`urdf`]), the rapier
//! world with its motors ([`World`]), the terrains ([`terrain`]), the payload, the domain
//! randomisation, and the vectorised environment [`Go2wVecEnv`] with its observations,
//! rewards ([`rewards`]), commands ([`commands`]) and terminations. It knows nothing of
//! neural networks, PPO or plotting: locowm-train adapts it to `locowm_ppo::VecEnv` one
//! layer up. The widths it shares with the learning side come from locowm-spec. Start
//! reading at [`World::new`], then [`Go2wVecEnv::step`].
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
    ACTIONS, BaseKinematics, CRITIC_OBS_LOCOMOTION, CRITIC_OBS_TRANSPORT, CurriculumState, FinishedEpisode, Go2wVecEnv,
    HISTORY, IDEAL_GRAVITY_DEAD_BAND, IDEAL_GRAVITY_GAIN, POLICY_OBS, PushEvent, SCAN_POINTS, StepInfo, StepOutput,
    VecEnvState, WM_TARGET, lowpass_alpha,
};
pub use world::{
    Actuation, Ground, LegPd, LinkInfo, LinkShape, PLATFORM_TOP_Z, PayloadConfig, PayloadRanges, PayloadStatus,
    PhysicalVariation, PhysicsConfig, RobotModel, WheelShape, World, WorldState, motor_damping,
};

/// rapier's pose, rotation and vector types, as the simulator's API returns them.
pub use rapier3d::math::{Pose, Rotation, Vector};

/// The shared widths, scales and orders (locowm-spec).
pub use locowm_spec as spec;
pub use locowm_spec::JOINTS;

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
    /// A saved simulator state that does not fit this simulator (another robot or terrain).
    #[error("simulator state: {0}")]
    State(String),
}

/// The workspace root whose `assets/` the binaries read, and how it was found: the
/// `LOCOWM_ROOT` environment variable, else the first folder at or above the current
/// directory that holds `assets/go2w.urdf`, else the checkout this crate was built from.
/// A copied or installed binary therefore reads the checkout it is run in, not the one it
/// was compiled in.
pub fn workspace_root() -> (PathBuf, &'static str) {
    if let Some(root) = std::env::var_os("LOCOWM_ROOT") {
        return (PathBuf::from(root), "the LOCOWM_ROOT environment variable");
    }
    if let Ok(cwd) = std::env::current_dir()
        && let Some(root) = cwd.ancestors().find(|d| d.join("assets/go2w.urdf").is_file())
    {
        return (root.to_path_buf(), "the current directory");
    }
    (
        PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../..")),
        "the checkout this binary was built from",
    )
}

/// Path of the cleaned Go2-W URDF shipped in `assets/`, under [`workspace_root`].
pub fn default_urdf() -> PathBuf {
    workspace_root().0.join("assets/go2w.urdf")
}
