//! `cargo xtask eval --suite terrain|success --controller <dir> [--controller <label>=<dir> …]
//! [--trials N] [--seed S] --out <dir>`: runs a protocol of locowm-eval on one or more
//! controllers and writes metrics.json, metrics.csv, table.md and table.tex.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use locowm_eval::checkpoint::load_controller;
use locowm_eval::protocol::{EvalOptions, run_flat, run_leveling, run_success};
use locowm_eval::report::{
    MethodTrials, Report, flat_csv, flat_latex, flat_markdown, leveling_csv, leveling_latex, leveling_markdown,
    leveling_rows, success_csv, success_latex, success_markdown, success_rows,
};
use locowm_nn::atomic_write;
use locowm_sim::{RobotModel, default_urdf};
use serde::Serialize;

use crate::Flags;

/// A `--controller` argument: `<dir>` or `<label>=<dir>`.
fn parse_controller(arg: &str) -> (Option<String>, PathBuf) {
    match arg.split_once('=') {
        Some((label, dir)) if !label.is_empty() && !dir.is_empty() => (Some(label.to_string()), PathBuf::from(dir)),
        _ => (None, PathBuf::from(arg)),
    }
}

fn bar(total: u64, label: &str) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(total);
    b.set_style(
        indicatif::ProgressStyle::with_template("{msg:>16} {bar:30} {pos}/{len}  {elapsed_precise}<{eta_precise}")
            .expect("static template"),
    );
    b.set_message(label.to_string());
    b
}

fn write_all<T: Serialize>(
    out: &Path,
    report: &Report<T>,
    rows: serde_json::Value,
    csv: &str,
    md: &str,
    tex: &str,
) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let json = serde_json::json!({"report": report, "aggregate": rows});
    atomic_write(
        &out.join("metrics.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    atomic_write(&out.join("metrics.csv"), csv.as_bytes())?;
    atomic_write(&out.join("table.md"), md.as_bytes())?;
    atomic_write(&out.join("table.tex"), tex.as_bytes())?;
    Ok(())
}

/// The signature shared by the protocols.
type Protocol<T> = fn(
    &mut dyn locowm_adapter::Controller,
    RobotModel,
    &EvalOptions,
    &mut dyn FnMut(usize, usize),
) -> std::result::Result<Vec<T>, String>;

/// Runs `protocol` on every loaded controller, one progress bar each.
fn run_methods<T>(
    loaded: &mut [locowm_eval::checkpoint::LoadedController],
    model: &RobotModel,
    opts: &EvalOptions,
    protocol: Protocol<T>,
) -> Result<Vec<MethodTrials<T>>> {
    let mut methods = Vec::new();
    for c in loaded {
        let b = bar(0, &c.label);
        let trials = protocol(c.controller.as_mut(), model.clone(), opts, &mut |done, total| {
            b.set_length(total as u64);
            b.set_position(done as u64);
        })
        .map_err(|e| anyhow::anyhow!("{}: {e}", c.dir.display()))?;
        b.finish();
        methods.push(MethodTrials {
            label: c.label.clone(),
            checkpoint: c.dir.display().to_string(),
            trials,
        });
    }
    Ok(methods)
}

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let suite = flags.value("--suite")?.context("--suite terrain|success is required")?;
    if !["terrain", "success", "flat"].contains(&suite.as_str()) {
        bail!("--suite {suite:?}: expected terrain, success or flat");
    }
    let mut controllers = Vec::new();
    while let Some(c) = flags.value("--controller")? {
        controllers.push(parse_controller(&c));
    }
    if controllers.is_empty() {
        bail!("--controller <checkpoint dir> is required (repeat it, or use <label>=<dir>, to compare methods)");
    }
    let defaults = EvalOptions::default();
    let trials: usize = flags.parsed("--trials")?.unwrap_or(defaults.trials);
    if trials == 0 {
        bail!("--trials must be at least 1");
    }
    let seed: u64 = flags.parsed("--seed")?.unwrap_or(defaults.seed);
    let out = PathBuf::from(flags.value("--out")?.context("--out <dir> is required")?);
    flags.finish()?;
    let opts = EvalOptions {
        trials,
        seed,
        ..defaults
    };
    // Load every checkpoint before running anything, so a bad one fails fast.
    let mut loaded = Vec::new();
    for (label, dir) in &controllers {
        let mut c = load_controller(dir)?;
        if let Some(l) = label {
            c.label = l.clone();
        }
        loaded.push(c);
    }
    let model = RobotModel::load(&default_urdf())?;
    let t0 = Instant::now();
    if suite == "terrain" || suite == "flat" {
        let protocol: Protocol<_> = if suite == "flat" { run_flat } else { run_leveling };
        let methods = run_methods(&mut loaded, &model, &opts, protocol)?;
        let report = Report {
            suite,
            options: opts,
            wall_s: t0.elapsed().as_secs_f32(),
            methods,
        };
        if report.suite == "flat" {
            let md = flat_markdown(&report);
            write_all(
                &out,
                &report,
                serde_json::json!({}),
                &flat_csv(&report),
                &md,
                &flat_latex(&report),
            )?;
            println!("{md}");
        } else {
            let (per_terrain, per_condition) = leveling_rows(&report);
            let md = leveling_markdown(&report);
            write_all(
                &out,
                &report,
                serde_json::json!({"per_terrain": per_terrain, "per_condition": per_condition}),
                &leveling_csv(&report),
                &md,
                &leveling_latex(&report),
            )?;
            println!("{md}");
        }
    } else {
        let methods = run_methods(&mut loaded, &model, &opts, run_success)?;
        let report = Report {
            suite,
            options: opts,
            wall_s: t0.elapsed().as_secs_f32(),
            methods,
        };
        let md = success_markdown(&report);
        write_all(
            &out,
            &report,
            serde_json::json!({"per_terrain": success_rows(&report)}),
            &success_csv(&report),
            &md,
            &success_latex(&report),
        )?;
        println!("{md}");
    }
    eprintln!(
        "wrote {}/metrics.json, metrics.csv, table.md, table.tex in {:.1} s",
        out.display(),
        t0.elapsed().as_secs_f32()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controller_arguments() {
        assert_eq!(parse_controller("runs/a"), (None, PathBuf::from("runs/a")));
        assert_eq!(
            parse_controller("Base Policy=runs/a"),
            (Some("Base Policy".into()), PathBuf::from("runs/a"))
        );
        assert_eq!(parse_controller("=x"), (None, PathBuf::from("=x")));
    }

    #[test]
    fn bad_arguments_are_errors() {
        let e = |a: &[&str]| crate::error_of(run, a);
        assert!(e(&[]).contains("--suite"));
        assert!(e(&["--suite", "moon"]).contains("expected terrain, success or flat"));
        assert!(e(&["--suite", "terrain"]).contains("--controller"));
        assert!(e(&["--suite", "terrain", "--controller", "x", "--trials", "0", "--out", "o"]).contains("at least 1"));
        assert!(
            e(&[
                "--suite",
                "terrain",
                "--controller",
                "x",
                "--trials",
                "many",
                "--out",
                "o"
            ])
            .contains("--trials")
        );
        let missing = e(&["--suite", "terrain", "--controller", "/no/such/ckpt", "--out", "o"]);
        assert!(
            missing.contains("/no/such/ckpt") && missing.contains("actor.safetensors"),
            "{missing}"
        );
        assert!(e(&["--suite", "terrain", "--controller", "x", "--out", "o", "--bogus"]).contains("--bogus"));
    }
}
