//! `cargo xtask reproduce-tables [--trials N] [--out DIR] [--train [--config FILE]]`: every
//! evaluation suite on every committed checkpoint under `assets/checkpoints/`, or, with
//! `--train`, on a Stage-1 run trained (or resumed) first.

use std::path::PathBuf;

use anyhow::{Result, bail};
use locowm_eval::checkpoint::Verify;
use locowm_eval::protocol::EvalOptions;
use locowm_eval::report::Suite;

use crate::Flags;

/// Methods in table order, with the checkpoint directory each is committed under.
const METHODS: [(&str, &str); 6] = [
    ("Base Policy", "stage1"),
    ("End-to-End", "e2e"),
    ("React", "react"),
    ("Recon", "recon"),
    ("LocoWM", "locowm"),
    ("WM-QP", "wmqp"),
];

/// The run directory `--train` trains in (and resumes).
const TRAIN_RUN: &str = "runs/reproduce-stage1";

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let trials: usize = flags.parsed("--trials")?.unwrap_or(16);
    let out = PathBuf::from(flags.value("--out")?.unwrap_or_else(|| "results".into()));
    let train = flags.switch("--train");
    let config = flags.value("--config")?.map(PathBuf::from);
    flags.finish()?;
    if config.is_some() && !train {
        bail!("--config only applies with --train");
    }
    let mut dirs: Vec<(Option<String>, PathBuf)> = Vec::new();
    if train {
        let config = crate::paths::resolve(&config.unwrap_or_else(|| crate::train::QUICK_PROFILE.into()))?;
        let run_dir = PathBuf::from(TRAIN_RUN);
        let resume = run_dir.join("checkpoint").is_dir();
        if resume {
            eprintln!("resuming the Stage-1 run in {}", run_dir.display());
        }
        let best = crate::train::train(&config, &run_dir, resume, None)?;
        dirs.push((Some("Base Policy".into()), best));
    }
    let root = crate::paths::root().join("assets/checkpoints");
    let mut missing = Vec::new();
    for (label, sub) in METHODS {
        if train && label == "Base Policy" {
            continue;
        }
        let d = root.join(sub);
        if d.join("actor.safetensors").exists() {
            dirs.push((Some(label.into()), d));
        } else {
            missing.push(label);
        }
    }
    if dirs.is_empty() {
        bail!(
            "no checkpoints under {} (expected e.g. stage1/actor.safetensors); train one with --train",
            root.display()
        );
    }
    if !missing.is_empty() {
        eprintln!(
            "not evaluated (no checkpoint under {} yet): {}",
            root.display(),
            missing.join(", ")
        );
    }
    let mut loaded = crate::eval::load_all(&dirs, Verify::Manifest)?;
    let opts = EvalOptions {
        trials,
        ..EvalOptions::default()
    };
    for suite in Suite::ALL {
        eprintln!("== suite {suite}");
        let md = crate::eval::evaluate(suite, &mut loaded, &opts, &out.join(suite.name()))?;
        println!("{md}");
    }
    eprintln!(
        "tables: {0}/terrain/table.md|tex, {0}/success/table.md|tex, {0}/flat/table.md|tex",
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_are_checked() {
        let e = |a: &[&str]| crate::error_of(run, a);
        assert!(e(&["--config", "x.toml"]).contains("only applies with --train"));
        assert!(e(&["--trials", "lots"]).contains("--trials"));
        assert!(e(&["--frobnicate"]).contains("--frobnicate"));
    }
}
