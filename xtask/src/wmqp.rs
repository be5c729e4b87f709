//! `cargo xtask make-wmqp [--stage1 <dir>] [--config FILE] [--out <dir>]`: the WM-QP
//! checkpoint on a Stage-1 checkpoint (`locowm_train::wmqp::make_wmqp`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use locowm_sim::{RobotModel, default_urdf};

use crate::Flags;

/// The default WM-QP profile.
pub(crate) const WMQP_PROFILE: &str = "configs/wmqp.toml";

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let stage1 = PathBuf::from(
        flags
            .value("--stage1")?
            .unwrap_or_else(|| "assets/checkpoints/stage1".into()),
    );
    let config = PathBuf::from(flags.value("--config")?.unwrap_or_else(|| WMQP_PROFILE.into()));
    let out = PathBuf::from(
        flags
            .value("--out")?
            .unwrap_or_else(|| "assets/checkpoints/wmqp".into()),
    );
    flags.finish()?;
    let dir = make(&stage1, &config, &out)?;
    eprintln!("wrote {} (WM-QP on {})", dir.display(), stage1.display());
    Ok(())
}

/// Builds the checkpoint; used by `reproduce-tables --train` too.
pub(crate) fn make(stage1: &std::path::Path, config: &std::path::Path, out: &std::path::Path) -> Result<PathBuf> {
    let config = crate::paths::resolve(config)?;
    let cfg = locowm_train::wmqp::WmQpConfig::from_toml_file(&config)?;
    let model = RobotModel::load(&default_urdf())?;
    locowm_train::wmqp::make_wmqp(stage1, &cfg, &model, out)
        .with_context(|| format!("make-wmqp --stage1 {}", stage1.display()))
}
