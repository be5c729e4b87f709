//! `cargo xtask train-stage1 [--config FILE] [--out DIR] [--resume] [--iterations N] [--seed N]`:
//! Stage 1 through `locowm_train::train_stage1`.

use std::path::PathBuf;

use anyhow::Result;
use locowm_train::{Profile, Stage1Options, train_stage1};

use crate::Flags;
use crate::progress::Bars;

/// The profile the main job trains with.
pub(crate) const QUICK_PROFILE: &str = "configs/stage1-quick.toml";

/// `--iterations N` and `--seed N`: the profile's `[run] iterations` and `seed`, replaced for one
/// run and written into its `config.toml` like any profile value; a resume may change the
/// iterations and refuses another seed, naming the field.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Overrides {
    pub iterations: Option<u64>,
    pub seed: Option<u64>,
}

impl Overrides {
    fn parse(flags: &mut Flags) -> Result<Self> {
        Ok(Self {
            iterations: flags.parsed("--iterations")?,
            seed: flags.parsed("--seed")?,
        })
    }

    fn apply(self, iterations: &mut u64, seed: &mut u64) {
        if let Some(n) = self.iterations {
            *iterations = n;
        }
        if let Some(s) = self.seed {
            *seed = s;
        }
    }
}

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let config = PathBuf::from(flags.value("--config")?.unwrap_or_else(|| QUICK_PROFILE.into()));
    let out = flags.value("--out")?.map(PathBuf::from);
    let resume = flags.switch("--resume");
    let overrides = Overrides::parse(&mut flags)?;
    flags.finish()?;
    let config = crate::paths::resolve(&config)?;
    let out = out.unwrap_or_else(|| {
        let stem = config.file_stem().map(|s| s.to_string_lossy().to_string());
        PathBuf::from("runs").join(stem.unwrap_or_default())
    });
    train(&config, &out, resume, overrides)?;
    Ok(())
}

/// The profile at `config` (with the overrides applied) and the options of a run in `out`.
fn stage1_inputs(
    config: &std::path::Path,
    out: &std::path::Path,
    resume: bool,
    overrides: Overrides,
) -> Result<(Profile, Stage1Options)> {
    let mut profile = Profile::from_toml_file(config)?;
    overrides.apply(&mut profile.run.iterations, &mut profile.run.seed);
    let opts = Stage1Options {
        out: out.to_path_buf(),
        resume,
        command: std::env::args().collect(),
        stop_after: None,
    };
    Ok((profile, opts))
}

/// Trains (or resumes) the Stage-1 run `out` from the profile `config`; returns the selected
/// policy's directory (the run's `best/`, else its last checkpoint).
pub(crate) fn train(
    config: &std::path::Path,
    out: &std::path::Path,
    resume: bool,
    overrides: Overrides,
) -> Result<PathBuf> {
    let (profile, opts) = stage1_inputs(config, out, resume, overrides)?;
    let done = train_stage1(&profile, &opts, &mut Bars::default())?;
    eprintln!(
        "done: {} iterations, {} env steps; checkpoint {}",
        done.run.iterations,
        done.run.env_steps,
        done.checkpoint.display()
    );
    Ok(done.run.best.unwrap_or(done.checkpoint))
}

/// `cargo xtask learning-curve --run <dir>`: redraws `<dir>/learning_curve.png|svg` from its
/// `log.csv` (and `validation.csv`, when there is one), e.g. for a run of an older revision.
pub(crate) fn curve(args: &[String]) -> Result<()> {
    use locowm_train::log::LogTable;
    let mut flags = Flags::new(args);
    let dir = PathBuf::from(
        flags
            .value("--run")?
            .ok_or_else(|| anyhow::anyhow!("--run <dir> is required"))?,
    );
    flags.finish()?;
    let table = LogTable::read(&dir.join("log.csv"))?;
    let val = dir.join("validation.csv");
    let validation = if val.is_file() {
        Some(LogTable::read(&val)?)
    } else {
        None
    };
    let stem = dir.join("learning_curve");
    locowm_train::curve::learning_curve(&table, validation.as_ref(), &stem)?;
    eprintln!("wrote {}.png and .svg", stem.display());
    Ok(())
}

/// The Stage-2 profile the main job trains with.
pub(crate) const STAGE2_QUICK: &str = "configs/stage2-quick.toml";

/// `cargo xtask train-stage2 --variant locowm|react|recon [--stage1 DIR] [--config FILE]
/// [--out DIR] [--resume] [--iterations N] [--seed S]`: a residual adapter on a frozen Stage-1
/// checkpoint, through `locowm_train::stage2::train_stage2`.
pub(crate) fn stage2(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let variant: locowm_adapter::checkpoint::Variant = flags
        .value("--variant")?
        .ok_or_else(|| anyhow::anyhow!("--variant locowm|react|recon is required"))?
        .parse()
        .map_err(|e| anyhow::anyhow!("--variant {e}"))?;
    let stage1 = PathBuf::from(
        flags
            .value("--stage1")?
            .unwrap_or_else(|| "assets/checkpoints/stage1".into()),
    );
    let config = PathBuf::from(flags.value("--config")?.unwrap_or_else(|| STAGE2_QUICK.into()));
    let out = flags.value("--out")?.map(PathBuf::from);
    let resume = flags.switch("--resume");
    let overrides = Overrides::parse(&mut flags)?;
    flags.finish()?;
    let out = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("stage2-{}", variant.name())));
    train_variant(
        variant,
        &crate::paths::resolve(&stage1)?,
        &crate::paths::resolve(&config)?,
        &out,
        resume,
        overrides,
    )?;
    Ok(())
}

/// Trains (or resumes) one Stage-2 variant in `out`, the profile's `[run]` values replaced by
/// `overrides`; returns its selected policy's directory (`best/`, else the last checkpoint).
pub(crate) fn train_variant(
    variant: locowm_adapter::checkpoint::Variant,
    stage1: &std::path::Path,
    config: &std::path::Path,
    out: &std::path::Path,
    resume: bool,
    overrides: Overrides,
) -> Result<PathBuf> {
    use locowm_train::stage2::{Stage2Options, Stage2Profile, Stage2Section, train_stage2};
    let mut profile = Stage2Profile::from_toml_file(config)?;
    overrides.apply(&mut profile.run.iterations, &mut profile.run.seed);
    profile.stage2 = Some(Stage2Section {
        variant,
        stage1: stage1.to_path_buf(),
    });
    let opts = Stage2Options {
        out: out.to_path_buf(),
        resume,
        command: std::env::args().collect(),
        stop_after: None,
    };
    let done = train_stage2(&profile, &opts, &mut Bars::default())?;
    eprintln!(
        "done: {} iterations, {} env steps in {}",
        done.iterations,
        done.env_steps,
        out.display()
    );
    Ok(done.best.unwrap_or_else(|| out.join("checkpoint")))
}

/// `cargo xtask train-e2e [--config FILE] [--out DIR] [--resume] [--iterations N] [--seed N]`: the
/// End-to-End baseline through `locowm_train::e2e::train_e2e`.
pub(crate) fn e2e(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let config = PathBuf::from(
        flags
            .value("--config")?
            .unwrap_or_else(|| "configs/e2e-quick.toml".into()),
    );
    let out = PathBuf::from(flags.value("--out")?.unwrap_or_else(|| "runs/e2e".into()));
    let resume = flags.switch("--resume");
    let overrides = Overrides::parse(&mut flags)?;
    flags.finish()?;
    train_e2e_run(&crate::paths::resolve(&config)?, &out, resume, overrides)?;
    Ok(())
}

/// Trains (or resumes) End-to-End in `out`; returns its selected policy's directory.
pub(crate) fn train_e2e_run(
    config: &std::path::Path,
    out: &std::path::Path,
    resume: bool,
    overrides: Overrides,
) -> Result<PathBuf> {
    let (profile, opts) = stage1_inputs(config, out, resume, overrides)?;
    let done = locowm_train::e2e::train_e2e(&profile, &opts, &mut Bars::default())?;
    eprintln!(
        "done: {} iterations, {} env steps in {}",
        done.iterations,
        done.env_steps,
        out.display()
    );
    Ok(done.best.unwrap_or_else(|| out.join("checkpoint")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_arguments_are_errors() {
        let e = |a: &[&str]| crate::error_of(run, a);
        assert!(e(&["--config"]).contains("--config needs a value"));
        assert!(e(&["--iterations", "x"]).contains("--iterations"));
        assert!(e(&["--seed", "-1"]).contains("--seed"));
        assert!(e(&["--config", "/no/such.toml"]).contains("/no/such.toml"));
        assert!(e(&["--frobnicate"]).contains("--frobnicate"));
        assert!(crate::error_of(curve, &[]).contains("--run"));
        assert!(crate::error_of(e2e, &["--config", "/no/such.toml"]).contains("/no/such.toml"));
        let s2 = |a: &[&str]| crate::error_of(stage2, a);
        assert!(s2(&[]).contains("--variant"));
        assert!(s2(&["--variant", "wm"]).contains("expected locowm, react or recon"));
        assert!(s2(&["--variant", "react", "--config", "/no/such.toml"]).contains("/no/such.toml"));
        assert!(crate::error_of(curve, &["--run", "/no/such/run"]).contains("/no/such/run/log.csv"));
    }

    #[test]
    fn overrides_replace_the_profiles_run_values_and_nothing_else() {
        let config = crate::paths::resolve(std::path::Path::new("configs/stage1-smoke.toml")).unwrap();
        let file = Profile::from_toml_file(&config).unwrap();
        let out = std::path::Path::new("runs/unused");
        let (same, _) = stage1_inputs(&config, out, false, Overrides::default()).unwrap();
        assert_eq!(
            (same.run.iterations, same.run.seed),
            (file.run.iterations, file.run.seed)
        );
        let (seed, iterations) = (file.run.seed + 1, file.run.iterations + 2);
        let set = Overrides {
            iterations: Some(iterations),
            seed: Some(seed),
        };
        let (got, _) = stage1_inputs(&config, out, false, set).unwrap();
        assert_eq!((got.run.iterations, got.run.seed), (iterations, seed));
        // a resume compares everything but the iteration count: another seed is named
        assert_eq!(file.differs_from(&got).as_deref(), Some("run.seed"));
    }
}
