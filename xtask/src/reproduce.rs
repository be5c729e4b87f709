//! `cargo xtask reproduce-tables [--trials N] [--out DIR] [--train [--config FILE]]`: every
//! evaluation suite on every committed checkpoint under `assets/checkpoints/`, or, with
//! `--train`, on a Stage-1 run trained (or resumed) first.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};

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

fn checkpoints_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/checkpoints")
}

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let trials: usize = flags.parsed("--trials")?.unwrap_or(16);
    let out = PathBuf::from(flags.value("--out")?.unwrap_or_else(|| "results".into()));
    let train = flags.switch("--train");
    let config = flags.value("--config")?;
    flags.finish()?;
    if config.is_some() && !train {
        bail!("--config only applies with --train");
    }
    let mut dirs: Vec<(String, PathBuf)> = Vec::new();
    if train {
        let config = config.unwrap_or_else(|| "configs/stage1-quick.toml".into());
        let run_dir = PathBuf::from("runs/reproduce-stage1");
        let mut targs = vec![
            "--config".to_string(),
            config,
            "--out".into(),
            run_dir.display().to_string(),
        ];
        if run_dir.join("checkpoint.safetensors").exists() {
            eprintln!("resuming the Stage-1 run in {}", run_dir.display());
            targs.push("--resume".into());
        }
        crate::train::run(&targs)?;
        // with `[select]` in the profile the run keeps its selected policy in best/
        let best = run_dir.join("best");
        let chosen = if best.join("actor.safetensors").exists() {
            best
        } else {
            run_dir
        };
        dirs.push(("Base Policy".into(), chosen));
    }
    let root = checkpoints_root();
    let mut missing = Vec::new();
    for (label, sub) in METHODS {
        if train && label == "Base Policy" {
            continue;
        }
        let d = root.join(sub);
        if d.join("actor.safetensors").exists() {
            dirs.push((label.into(), d));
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
    for suite in ["terrain", "success", "flat"] {
        let mut eargs = vec!["--suite".to_string(), suite.into()];
        for (label, d) in &dirs {
            eargs.push("--controller".into());
            eargs.push(format!("{label}={}", d.display()));
        }
        eargs.extend([
            "--trials".into(),
            trials.to_string(),
            "--out".into(),
            out.join(suite).display().to_string(),
        ]);
        eprintln!("== suite {suite}");
        crate::eval::run(&eargs)?;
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
