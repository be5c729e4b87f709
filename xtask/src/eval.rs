//! `cargo xtask eval --suite terrain|success|flat|accel|push --controller <dir> [--controller
//! <label>=<dir> …] [--trials N] [--seed S] [--hold-s S] [--period-s S] [--push-trials N]
//! [--push-directions N] [--push-duration-s S] [--push-forces F,F,…] [--record <dir>
//! [--record-trials K]] [--no-verify] --out <dir>`:
//! one suite of locowm-eval on one or more controllers (`locowm_eval::suite::run_suite`),
//! writing metrics.json, metrics.csv, table.md and table.tex (and, for accel and push, the
//! figures as PNG and SVG); `--record` adds a Foxglove replay (MCAP) of the first K trials
//! (default 1) of every condition and method.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use locowm_eval::checkpoint::{LoadedController, Verify, load_controller_with};
use locowm_eval::protocol::{CurriculumStart, EvalOptions, MAX_TRIALS};
use locowm_eval::report::Suite;
use locowm_eval::suite::run_suite;
use locowm_nn::InferencePrecision;
use locowm_sim::{RobotModel, default_urdf};

use crate::Flags;

/// A `--controller` argument: `<dir>` or `<label>=<dir>`.
fn parse_controller(arg: &str) -> (Option<String>, PathBuf) {
    match arg.split_once('=') {
        Some((label, dir)) if !label.is_empty() && !dir.is_empty() => (Some(label.to_string()), PathBuf::from(dir)),
        _ => (None, PathBuf::from(arg)),
    }
}

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let suite: Suite = flags
        .value("--suite")?
        .context("--suite terrain|success|flat|accel|push is required")?
        .parse()
        .map_err(|e| anyhow::anyhow!("--suite {e}"))?;
    let mut controllers = Vec::new();
    while let Some(c) = flags.value("--controller")? {
        controllers.push(parse_controller(&c));
    }
    if controllers.is_empty() {
        bail!("--controller <checkpoint dir> is required (repeat it, or use <label>=<dir>, to compare methods)");
    }
    let defaults = EvalOptions::default();
    let trials: usize = flags.parsed("--trials")?.unwrap_or(defaults.trials);
    if !(1..=MAX_TRIALS).contains(&trials) {
        bail!("--trials must be 1..={MAX_TRIALS}, got {trials}");
    }
    let seed: u64 = flags.parsed("--seed")?.unwrap_or(defaults.seed);
    let mut accel = defaults.accel.clone();
    if let Some(v) = flags.parsed("--hold-s")? {
        accel.hold_s = v;
    }
    if let Some(v) = flags.parsed("--period-s")? {
        accel.period_s = v;
    }
    let mut push = defaults.push.clone();
    if let Some(v) = flags.parsed("--push-trials")? {
        push.trials = v;
    }
    if let Some(v) = flags.parsed("--push-directions")? {
        push.directions = v;
    }
    if let Some(v) = flags.parsed("--push-duration-s")? {
        push.duration_s = v;
    }
    if let Some(list) = flags.value("--push-forces")? {
        push.forces_n = list
            .split(',')
            .map(|f| {
                f.trim()
                    .parse::<f32>()
                    .with_context(|| format!("--push-forces: {f:?} is not a number"))
            })
            .collect::<Result<_>>()?;
    }
    accel.validate().context("the accel options (--hold-s, --period-s)")?;
    push.validate()
        .context("the push options (--push-trials, --push-directions, --push-duration-s, --push-forces)")?;
    let record_dir = flags.value("--record")?.map(PathBuf::from);
    let record_trials: Option<usize> = flags.parsed("--record-trials")?;
    let record = match (record_dir, record_trials) {
        (None, Some(_)) => bail!("--record-trials only applies with --record <dir>"),
        (None, None) => None,
        (Some(dir), k) => {
            let trials = k.unwrap_or(1);
            if !(1..=16).contains(&trials) {
                bail!("--record-trials must be 1..=16 (each is one file per condition and method), got {trials}");
            }
            Some(locowm_eval::record::RecordOptions {
                dir,
                trials,
                label: String::new(),
            })
        }
    };
    let verify = if flags.switch("--no-verify") {
        Verify::Skip
    } else {
        Verify::Manifest
    };
    let out = PathBuf::from(flags.value("--out")?.context("--out <dir> is required")?);
    flags.finish()?;
    let opts = EvalOptions {
        trials,
        seed,
        accel,
        push,
        record,
        ..defaults
    };
    let mut loaded = load_all(&controllers, verify)?;
    let md = evaluate(suite, &mut loaded, &opts, &out)?;
    println!("{md}");
    Ok(())
}

/// Loads every checkpoint before running anything, so a bad one fails fast.
pub(crate) fn load_all(controllers: &[(Option<String>, PathBuf)], verify: Verify) -> Result<Vec<LoadedController>> {
    load_all_with(controllers, verify, InferencePrecision::F32)
}

/// [`load_all`] with the networks' batch-1 passes in `precision`.
pub(crate) fn load_all_with(
    controllers: &[(Option<String>, PathBuf)],
    verify: Verify,
    precision: InferencePrecision,
) -> Result<Vec<LoadedController>> {
    let mut loaded = Vec::new();
    for (label, dir) in controllers {
        let mut c = load_controller_with(dir, verify, precision)?;
        if let Some(l) = label {
            c.label = l.clone();
        }
        loaded.push(c);
    }
    Ok(loaded)
}

/// Runs `suite` on `loaded` with a progress bar per method; returns the Markdown table.
pub(crate) fn evaluate(
    suite: Suite,
    loaded: &mut [LoadedController],
    opts: &EvalOptions,
    out: &Path,
) -> Result<String> {
    let model = RobotModel::load(&default_urdf())?;
    let mut bar: Option<(String, indicatif::ProgressBar)> = None;
    let done = run_suite(suite, loaded, &model, opts, out, &mut |label, done, total| {
        if bar.as_ref().is_none_or(|(l, _)| l != label) {
            if let Some((_, b)) = bar.take() {
                b.finish();
            }
            bar = Some((label.to_string(), crate::progress::bar(total as u64, 0, label)));
        }
        if let Some((_, b)) = &bar {
            b.set_position(done as u64);
        }
    })?;
    if let Some((_, b)) = bar {
        b.finish();
    }
    eprintln!(
        "wrote {}/metrics.json, metrics.csv, table.md, table.tex in {:.1} s",
        out.display(),
        done.wall_s
    );
    Ok(done.markdown)
}

/// `cargo xtask task-return --controller <dir> [--controller <label>=<dir> …] [--config
/// FILE] [--robots N] [--steps N] [--seed S] [--curriculum start|top] [--precision f32|f16|int8]`: each
/// controller's deterministic return on the training task of a profile (default: Stage 2's
/// transport task, `configs/stage2-quick.toml`), so an adapter can be compared with its base
/// policy on the task it was trained on, with the curricula where training starts them
/// (default) or at their top.
pub(crate) fn task_return(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let mut controllers = Vec::new();
    while let Some(c) = flags.value("--controller")? {
        controllers.push(parse_controller(&c));
    }
    if controllers.is_empty() {
        bail!("--controller <checkpoint dir> is required");
    }
    let config = PathBuf::from(
        flags
            .value("--config")?
            .unwrap_or_else(|| crate::train::STAGE2_QUICK.into()),
    );
    let robots: usize = flags.parsed("--robots")?.unwrap_or(64);
    let steps: usize = flags.parsed("--steps")?.unwrap_or(1000);
    let seed: u64 = flags.parsed("--seed")?.unwrap_or(7);
    let curriculum = match flags.value("--curriculum")? {
        None => CurriculumStart::Start,
        Some(s) => {
            CurriculumStart::from_name(&s).with_context(|| format!("--curriculum {s}: expected start or top"))?
        }
    };
    let precision = precision_flag(&mut flags)?;
    flags.finish()?;
    if !(1..=MAX_TRIALS).contains(&robots) || !(1..=100_000).contains(&steps) {
        bail!("--robots must be 1..={MAX_TRIALS} and --steps 1..=100000");
    }
    let env = locowm_train::stage2::Stage2Profile::from_toml_file(&crate::paths::resolve(&config)?)?.env;
    let mut loaded = load_all_with(&controllers, Verify::Manifest, precision)?;
    let model = RobotModel::load(&default_urdf())?;
    println!("| Method | reward / step | episodes | episode return |\n|---|---:|---:|---:|");
    for c in &mut loaded {
        let b = crate::progress::bar(steps as u64, 0, &c.label);
        let r = locowm_eval::protocol::run_task_return(
            c.controller.as_mut(),
            model.clone(),
            &env,
            curriculum,
            robots,
            steps,
            seed,
            &mut |d, _| b.set_position(d as u64),
        )
        .map_err(|e| anyhow::anyhow!("{}: {e}", c.dir.display()))?;
        b.finish_and_clear();
        println!(
            "| {} | {:.4} | {} | {:.2} |",
            c.label, r.reward_per_step, r.episodes, r.episode_return
        );
    }
    eprintln!(
        "{robots} robots × {steps} steps, seed {seed}, task of {} with the curricula at their {}, {} weights",
        config.display(),
        curriculum.name(),
        precision.name()
    );
    Ok(())
}

/// `--precision f32|f16|int8` (default f32): what the networks' batch-1 passes read.
pub(crate) fn precision_flag(flags: &mut Flags) -> Result<InferencePrecision> {
    match flags.value("--precision")? {
        None => Ok(InferencePrecision::F32),
        Some(s) => {
            InferencePrecision::from_name(&s).with_context(|| format!("--precision {s}: expected f32, f16 or int8"))
        }
    }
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
        assert!(e(&["--suite", "moon"]).contains("expected terrain, success, flat, accel or push"));
        let tr = crate::error_of(task_return, &["--controller", "x", "--precision", "f8"]);
        assert!(tr.contains("--precision f8: expected f32, f16 or int8"), "{tr}");
        let push = |extra: &[&str]| {
            let mut a = vec!["--suite", "push", "--controller", "x", "--out", "o"];
            a.extend_from_slice(extra);
            e(&a)
        };
        assert!(push(&["--push-forces", "100,oops"]).contains("--push-forces"));
        let desc = push(&["--push-forces", "300,200"]);
        assert!(desc.contains("push.forces_n") && desc.contains("ascending"), "{desc}");
        assert!(push(&["--push-duration-s", "nan"]).contains("push.duration_s"));
        assert!(push(&["--hold-s", "inf"]).contains("accel.hold_s"));
        assert!(e(&["--suite", "terrain"]).contains("--controller"));
        let zero = ["--suite", "terrain", "--controller", "x", "--trials", "0", "--out", "o"];
        assert!(e(&zero).contains("--trials must be 1..=256"));
        let huge = [
            "--suite",
            "terrain",
            "--controller",
            "x",
            "--trials",
            "100000000",
            "--out",
            "o",
        ];
        assert!(e(&huge).contains("--trials must be 1..=256"));
        let many = [
            "--suite",
            "terrain",
            "--controller",
            "x",
            "--trials",
            "many",
            "--out",
            "o",
        ];
        assert!(e(&many).contains("--trials"));
        let missing = e(&["--suite", "terrain", "--controller", "/no/such/ckpt", "--out", "o"]);
        assert!(
            missing.contains("/no/such/ckpt") && missing.contains("actor.safetensors"),
            "{missing}"
        );
        assert!(e(&["--suite", "terrain", "--controller", "x", "--out", "o", "--bogus"]).contains("--bogus"));
        let t = |a: &[&str]| crate::error_of(task_return, a);
        assert!(t(&[]).contains("--controller"));
        assert!(t(&["--controller", "x", "--robots", "0"]).contains("--robots"));
        assert!(t(&["--controller", "x", "--config", "/no/such.toml"]).contains("/no/such.toml"));
    }
}
