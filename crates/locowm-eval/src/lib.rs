//! locowm-eval: how every claim in locowm is measured.
//!
//! - [`metrics`]: the per-trial metrics of the paper's appendix B.8, tested on synthetic
//!   signals against hand-computed values.
//! - [`protocol`]: terrain leveling on the 16 evaluation lanes and payload success on the
//!   success track, for any [`locowm_adapter::Controller`].
//! - [`report`]: aggregation and the tables (Markdown, LaTeX booktabs like the paper's
//!   Table 1, CSV; JSON through serde).
//! - [`checkpoint`]: loading a controller from a checkpoint directory, verified against its
//!   manifest.
//! - [`sim_env`]: the glue that lets PPO train on the simulator. This is the lowest crate
//!   that knows both, so it lives here.
#![warn(missing_docs)]

pub mod checkpoint;
pub mod metrics;
pub mod protocol;
pub mod report;
pub mod sim_env;
