//! `cargo xtask check-figures [--update]`: re-runs the cheap figures of docs/results.md —
//! PPO on Pendulum (5 seeds) and the flat-ground drive of the committed base policy — and
//! fails when one differs from `docs/figures.json`, the record of what they were, with the
//! command and revision that produced it. `--update` rewrites the record from this run.

use anyhow::{Context, Result, bail};
use locowm_eval::checkpoint::Verify;
use locowm_eval::protocol::EvalOptions;
use locowm_eval::report::Suite;
use serde::{Deserialize, Serialize};

use crate::Flags;

/// `docs/figures.json`.
#[derive(Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Figures {
    /// The revision the record was taken at.
    revision: String,
    pendulum: PendulumFigures,
    flat: FlatFigures,
}

#[derive(Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PendulumFigures {
    command: String,
    env_steps: u64,
    /// Deterministic 50-episode return per seed 0.., as docs/results.md prints it (0.1).
    returns: Vec<String>,
}

#[derive(Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct FlatFigures {
    command: String,
    /// The Markdown table `eval --suite flat` prints.
    table: String,
}

const RECORD: &str = "docs/figures.json";
const PENDULUM_STEPS: u64 = 200_000;
const SEEDS: u64 = 5;

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let update = flags.switch("--update");
    flags.finish()?;
    let root = crate::paths::root();
    let mut returns = Vec::new();
    for seed in 0..SEEDS {
        let (r, _) = locowm_bench::pendulum_return(seed, PENDULUM_STEPS, &mut crate::progress::iterations_bar())?;
        eprintln!("pendulum seed {seed}: {r:.1}");
        returns.push(format!("{r:.1}"));
    }
    let ckpt = root.join("assets/checkpoints/stage1");
    let mut loaded = crate::eval::load_all(&[(Some("Base Policy".into()), ckpt)], Verify::Manifest)?;
    let out = std::env::temp_dir().join(format!("locowm-check-figures-{}", std::process::id()));
    let table = crate::eval::evaluate(Suite::Flat, &mut loaded, &EvalOptions::default(), &out)?;
    let _ = std::fs::remove_dir_all(&out);
    let now = Figures {
        revision: locowm_train::run_dir::git_revision(),
        pendulum: PendulumFigures {
            command: format!("cargo xtask bench ppo --seeds {SEEDS}"),
            env_steps: PENDULUM_STEPS,
            returns,
        },
        flat: FlatFigures {
            command: "cargo xtask eval --suite flat --controller 'Base Policy=assets/checkpoints/stage1' --trials 16 --out <dir>".into(),
            table,
        },
    };
    let path = root.join(RECORD);
    if update {
        locowm_nn::atomic_write(&path, serde_json::to_string_pretty(&now)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
        return Ok(());
    }
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let was: Figures =
        serde_json::from_str(&text).with_context(|| format!("{}: not a figures record", path.display()))?;
    let mut drift = Vec::new();
    if was.pendulum.returns != now.pendulum.returns {
        drift.push(format!(
            "pendulum returns: recorded {:?} (revision {}), now {:?}",
            was.pendulum.returns, was.revision, now.pendulum.returns
        ));
    }
    if was.flat.table != now.flat.table {
        drift.push(format!(
            "flat-ground table: recorded (revision {})\n{}\nnow\n{}",
            was.revision, was.flat.table, now.flat.table
        ));
    }
    if !drift.is_empty() {
        bail!(
            "{} figure(s) of {} no longer reproduce:\n{}\n(re-measure, update docs/results.md, then `cargo xtask check-figures --update`)",
            drift.len(),
            path.display(),
            drift.join("\n")
        );
    }
    eprintln!(
        "every figure in {} reproduces (recorded at {})",
        path.display(),
        was.revision
    );
    Ok(())
}
