//! locowm-sim: the Go2-W payload-transport simulator on rapier.
//!
//! It will own the robot model (`assets/go2w.urdf`), actuation, terrains, payload,
//! randomisation, observations, rewards and terminations, stepped as a vectorised
//! environment (issue 3). It knows nothing of neural networks, PPO or plotting: a learning
//! crate adapts it to `locowm_ppo::VecEnv` one layer up.
//!
//! What exists today: the joint order shared by actions and observations ([`JOINTS`]).
#![warn(missing_docs)]

/// The 16 actuated joints in the order used by actions, joint observations and torques:
/// the 12 leg joints leg-major (FR, FL, RR, RL; hip, thigh, calf), then the 4 wheels in the
/// same leg order. See docs/decisions.md, "Joint order".
pub const JOINTS: [&str; 16] = [
    "FR_hip_joint",
    "FR_thigh_joint",
    "FR_calf_joint",
    "FL_hip_joint",
    "FL_thigh_joint",
    "FL_calf_joint",
    "RR_hip_joint",
    "RR_thigh_joint",
    "RR_calf_joint",
    "RL_hip_joint",
    "RL_thigh_joint",
    "RL_calf_joint",
    "FR_foot_joint",
    "FL_foot_joint",
    "RR_foot_joint",
    "RL_foot_joint",
];
