//! `cargo xtask train-wm --run <dir> --out <dir> [--iterations N] [--envs N] [--action-noise STD]
//! [--seed S] [--balance] [--replay K] [--epochs E] [--minibatches M] [--lr-end LR]
//! [--restart-every K] [--average-last K] [--fresh [--normalize-input]]`: a Stage-1
//! directory's world model and Recon model trained further on rollouts of its frozen base
//! policy (`locowm_train::stage1::retrain_world_models`; docs/decisions.md, "World model
//! polish"). Writes a new checkpoint directory.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use locowm_train::polish::PolishConfig;
use locowm_train::stage1::{RetrainOptions, retrain_world_models};

use crate::Flags;
use crate::progress::Bars;

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let stage1 = PathBuf::from(flags.value("--run")?.context("--run <stage-1 run dir> is required")?);
    let out = PathBuf::from(
        flags
            .value("--out")?
            .context("--out <new checkpoint dir> is required")?,
    );
    let iterations: u64 = flags.parsed("--iterations")?.unwrap_or(300);
    let envs: usize = flags.parsed("--envs")?.unwrap_or(64);
    let noise: f32 = flags.parsed("--action-noise")?.unwrap_or(0.1);
    let seed: u64 = flags.parsed("--seed")?.unwrap_or(77);
    let balance = flags.switch("--balance");
    let replay: usize = flags.parsed("--replay")?.unwrap_or(1);
    let epochs: usize = flags.parsed("--epochs")?.unwrap_or(5);
    let minibatches: usize = flags.parsed("--minibatches")?.unwrap_or(4);
    let lr_end: Option<f32> = flags.parsed("--lr-end")?;
    let restart_every: Option<u64> = flags.parsed("--restart-every")?;
    let average_last: Option<u64> = flags.parsed("--average-last")?;
    let fresh = flags.switch("--fresh");
    let normalize_input = flags.switch("--normalize-input");
    flags.finish()?;
    let in_range = (1..=4096).contains(&envs) && (1..=1_000_000).contains(&iterations) && (0.0..=2.0).contains(&noise);
    if !in_range {
        bail!("--envs must be 1..=4096, --iterations 1..=1000000 and --action-noise a number in [0, 2]");
    }
    if !(1..=64).contains(&replay) || epochs == 0 || minibatches == 0 {
        bail!("--replay must be 1..=64, --epochs and --minibatches at least 1");
    }
    if lr_end.is_some_and(|v| !(v.is_finite() && v > 0.0 && v <= 1e-2)) {
        bail!("--lr-end must be in (0, 0.01]");
    }
    if restart_every == Some(0) {
        bail!("--restart-every must be at least 1 rollout");
    }
    if average_last.is_some_and(|k| k == 0 || k > iterations) {
        bail!("--average-last must be 1..=--iterations rollouts");
    }
    let opts = RetrainOptions {
        stage1,
        out,
        polish: PolishConfig {
            iterations,
            envs,
            steps: 0, // the run's
            noise,
            seed,
            replay,
            epochs,
            minibatches,
            lr_start: f32::NAN, // the model's
            lr_end: lr_end.unwrap_or(f32::NAN),
            restart_every,
            average_last,
            weights_from_first_rollout: false,
        },
        balance,
        fresh,
        normalize_input,
    };
    let out = retrain_world_models(&opts, &mut Bars::default())?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_arguments_are_errors() {
        let e = |a: &[&str]| crate::error_of(run, a);
        assert!(e(&[]).contains("--run"));
        assert!(e(&["--run", "a"]).contains("--out"));
        assert!(e(&["--run", "a", "--out", "a"]).contains("must differ"));
        assert!(e(&["--run", "a", "--out", "b", "--action-noise", "-1"]).contains("--action-noise"));
        assert!(e(&["--run", "a", "--out", "b", "--replay", "0"]).contains("--replay"));
        assert!(e(&["--run", "a", "--out", "b", "--lr-end", "1"]).contains("--lr-end"));
        assert!(e(&["--run", "a", "--out", "b", "--restart-every", "0"]).contains("--restart-every"));
        let long = ["--run", "a", "--out", "b", "--iterations", "5", "--average-last", "6"];
        assert!(e(&long).contains("--average-last"));
        assert!(e(&["--run", "a", "--out", "b", "--normalize-input"]).contains("needs --fresh"));
        assert!(e(&["--run", "/no/such/run", "--out", "b"]).contains("/no/such/run"));
    }
}
