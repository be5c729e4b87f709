//! locowm-eval: how every claim in locowm is measured.
//!
//! It owns the per-trial metrics of the paper's appendix B.8 ([`metrics`]) and will own
//! the terrain-leveling and payload-success protocols and the paper-style tables (issue 7).
//! It evaluates anything that implements `locowm_adapter::Controller` on the simulator.
//! What exists today: the metric functions, tested on synthetic signals.
#![warn(missing_docs)]

pub mod metrics;
