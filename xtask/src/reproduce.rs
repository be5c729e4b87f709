//! `cargo xtask reproduce-tables [--trials N] [--out DIR] [--train [--profile NAME]]`: every
//! evaluation suite on every committed checkpoint under `assets/checkpoints/`, or, with
//! `--train`, on runs trained (or resumed) first from `configs/{stage1,stage2,e2e}-NAME.toml`
//! (default `scale`, the committed checkpoints' profiles): Stage 1, WM-QP on it
//! (`configs/wmqp.toml`), End-to-End (its budget checked to be Stage 1's plus Stage 2's), then
//! React, Recon and LocoWM on that Stage-1 run's selected policy.

use std::path::PathBuf;

use anyhow::{Result, bail};
use locowm_eval::checkpoint::{Variant, Verify};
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

/// The profile family `--train` uses by default: the committed checkpoints'.
const DEFAULT_PROFILE: &str = "scale";

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let trials: usize = flags.parsed("--trials")?.unwrap_or(16);
    let out = PathBuf::from(flags.value("--out")?.unwrap_or_else(|| "results".into()));
    let train = flags.switch("--train");
    let profile = flags.value("--profile")?;
    flags.finish()?;
    if profile.is_some() && !train {
        bail!("--profile only applies with --train");
    }
    let mut dirs: Vec<(Option<String>, PathBuf)> = Vec::new();
    let mut trained: Vec<&str> = Vec::new();
    if train {
        // every run resumes when its checkpoint exists, so rerunning after an interruption
        // continues where it stopped
        let resume = |d: &PathBuf| {
            let r = d.join("checkpoint").is_dir();
            if r {
                eprintln!("resuming the run in {}", d.display());
            }
            r
        };
        let name = profile.unwrap_or_else(|| DEFAULT_PROFILE.into());
        let file = |stage: &str| crate::paths::resolve(std::path::Path::new(&format!("configs/{stage}-{name}.toml")));
        let (config, s2_config, e2e_config) = (file("stage1")?, file("stage2")?, file("e2e")?);
        // refuse a family whose End-to-End budget is not Stage 1's plus Stage 2's before
        // anything trains
        locowm_train::e2e::check_budget(
            &locowm_train::Profile::from_toml_file(&config)?,
            &locowm_train::stage2::Stage2Profile::from_toml_file(&s2_config)?,
            &locowm_train::Profile::from_toml_file(&e2e_config)?,
            &e2e_config.display().to_string(),
        )?;
        let run_dir = PathBuf::from(TRAIN_RUN);
        let base = crate::train::train(&config, &run_dir, resume(&run_dir), Default::default())?;
        dirs.push((Some("Base Policy".into()), base.clone()));
        trained.push("Base Policy");
        let e2e = PathBuf::from("runs/reproduce-e2e");
        dirs.push((
            Some("End-to-End".into()),
            crate::train::train_e2e_run(&e2e_config, &e2e, resume(&e2e), Default::default())?,
        ));
        trained.push("End-to-End");
        let wmqp = crate::wmqp::make(
            &base,
            std::path::Path::new(crate::wmqp::WMQP_PROFILE),
            std::path::Path::new("runs/reproduce-wmqp"),
        )?;
        dirs.push((Some("WM-QP".into()), wmqp));
        trained.push("WM-QP");
        for v in [Variant::React, Variant::Recon, Variant::Locowm] {
            let d = PathBuf::from(format!("runs/reproduce-{}", v.name()));
            let best = crate::train::train_variant(v, &base, &s2_config, &d, resume(&d), Default::default())?;
            dirs.push((Some(v.label().into()), best));
            trained.push(v.label());
        }
    }
    let root = crate::paths::root().join("assets/checkpoints");
    let mut missing = Vec::new();
    for (label, sub) in METHODS {
        if trained.contains(&label) {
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
        "tables: {0}/<suite>/table.md|tex for {1}; figures: {0}/accel/accel-*.png|svg, {0}/push/push-*.png|svg",
        out.display(),
        Suite::ALL.map(|s| s.name()).join(", ")
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_are_checked() {
        let e = |a: &[&str]| crate::error_of(run, a);
        assert!(e(&["--profile", "scale"]).contains("only applies with --train"));
        assert!(e(&["--train", "--profile", "nosuch"]).contains("configs/stage1-nosuch.toml"));
        // the smoke family's End-to-End budget does not add up: refused before training
        assert!(e(&["--train", "--profile", "smoke"]).contains("e2e-smoke.toml"));
        assert!(e(&["--trials", "lots"]).contains("--trials"));
        assert!(e(&["--frobnicate"]).contains("--frobnicate"));
    }
}
