//! locowm-eval: how every claim in locowm is measured.
//!
//! It owns the per-trial metrics of the paper's appendix B.8 ([`metrics`]) and will own
//! the terrain-leveling and payload-success protocols and the paper-style tables (issue 7).
//! It is also the lowest crate that knows both the simulator and PPO, so it holds the glue
//! that lets PPO train on the simulator ([`sim_env::SimEnv`]).
//! What exists today: the metric functions, tested on synthetic signals, and that glue.
#![warn(missing_docs)]

pub mod metrics;
pub mod sim_env;
