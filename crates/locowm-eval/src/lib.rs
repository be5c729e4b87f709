//! locowm-eval: how every claim in locowm is measured.
//!
//! - [`metrics`]: the per-trial metrics of the paper's appendix B.8, tested on synthetic
//!   signals against hand-computed values.
//! - [`protocol`]: terrain leveling on the 16 evaluation lanes and payload success on the
//!   success track, for any [`locowm_adapter::Controller`].
//! - [`accel`]: acceleration compensation (step and triangle speed profiles, tilt against the
//!   ideal tilt), and [`push`]: push recovery over a direction × force grid.
//! - [`deploy_sim`]: the deploy runtime against the simulator, raw sensor frames only.
//! - [`figures`]: the suites' figures in plotters (PNG and SVG) with a bundled font.
//! - [`record`]: replay files of chosen trials for Foxglove (MCAP: transforms, scene, state).
//! - [`report`]: aggregation and the tables (Markdown, LaTeX booktabs like the paper's
//!   Table 1, CSV; JSON through serde).
//! - [`suite`]: one suite on several controllers, written out (JSON, CSV, Markdown, LaTeX).
//! - [`checkpoint`]: loading a controller from a checkpoint directory, verified against its
//!   manifest (re-exported from `locowm_adapter::checkpoint`, the one loader).
//!
//! It knows nothing of training: PPO and the simulator's PPO interface live in locowm-train.
#![warn(missing_docs)]

pub use locowm_adapter::checkpoint;
pub mod accel;
pub mod deploy_sim;
pub mod figures;
pub mod metrics;
pub mod protocol;
pub mod push;
pub mod record;
pub mod report;
pub mod suite;
