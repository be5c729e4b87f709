//! `cargo xtask eval-wm --run <dir> [--envs N] [--steps N] [--seed S] [--action-noise STD]
//! [--dump <file.safetensors>]`: the held-out measure of a Stage-1 directory's world model
//! and Recon model (`locowm_train::wm_eval`). Prints R² per forecast step and substate group
//! and writes `<dir>/wm_eval.json`; `--dump` also writes every sample for analysis outside.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use locowm_adapter::checkpoint::Verify;
use locowm_sim::{RobotModel, default_urdf};
use locowm_train::Stage1;
use locowm_train::wm_eval::{WmEvalOptions, evaluate_world_models};

use crate::Flags;

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let dir = PathBuf::from(
        flags
            .value("--run")?
            .context("--run <stage-1 run or checkpoint dir> is required")?,
    );
    let d = WmEvalOptions::default();
    let opts = WmEvalOptions {
        envs: flags.parsed("--envs")?.unwrap_or(d.envs),
        steps: flags.parsed("--steps")?.unwrap_or(d.steps),
        seed: flags.parsed("--seed")?.unwrap_or(d.seed),
        action_noise: flags.parsed("--action-noise")?.unwrap_or(d.action_noise),
    };
    let dump = flags.value("--dump")?.map(PathBuf::from);
    flags.finish()?;
    if !(1..=4096).contains(&opts.envs) || !(10..=100_000).contains(&opts.steps) {
        bail!("--envs must be 1..=4096 and --steps 10..=100000");
    }
    if !(0.0..=2.0).contains(&opts.action_noise) {
        bail!("--action-noise must be a number in [0, 2]");
    }
    let stage1 = Stage1::load(&dir, Verify::Manifest)?;
    let (report, samples) = evaluate_world_models(&stage1, &RobotModel::load(&default_urdf())?, &opts);
    println!("{}", report.table());
    if let Some(path) = dump {
        samples
            .to_tensor_file(opts.seed)
            .save(&path)
            .with_context(|| format!("--dump: writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    let path = dir.join("wm_eval.json");
    report.write(&path)?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_arguments_are_errors() {
        let e = |a: &[&str]| crate::error_of(run, a);
        assert!(e(&[]).contains("--run"));
        assert!(e(&["--run", "a", "--steps", "3"]).contains("--steps"));
        assert!(e(&["--run", "a", "--envs", "100000000"]).contains("--envs"));
        assert!(e(&["--run", "/no/such/run"]).contains("/no/such/run"));
    }
}
