//! `cargo xtask`: the project's automation, one binary with subcommands. It is flags,
//! progress bars and calls: the work is done in the library crates (locowm-train,
//! locowm-eval, …).
//!
//! The alias in `.cargo/config.toml` builds it in the release profile, so the main job builds
//! the workspace once and its numbers come from optimised code; `ci` then runs the tests in
//! the dev profile.

mod bench;
mod check;
mod ci;
mod deploy;
mod eval;
mod paths;
mod progress;
mod reproduce;
mod rollout;
mod train;
mod train_wm;
mod wm_eval;
mod wmqp;

/// rapier allocates inside every physics substep; mimalloc's per-thread heaps keep that
/// from serialising the parallel environments.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

use anyhow::{Result, bail};

const HELP: &str = "\
cargo xtask <command> [options]

commands:
  ci                  cargo fmt --check, cargo clippy -D warnings, cargo test (what CI runs)
  bench sim [--json] [--steps N]
                      control steps/s (physics, observations and rewards) for 1 env on 1
                      thread and 64 envs on all threads, on flat and rough terrain
  bench nn [--json] [--torch PYTHON]
                      MLP forward / training throughput (actor 262-512-256-128-16, critic
                      488-512-256-128-1) on 1 and 2 threads; with --torch, the PyTorch peer
                      measured in the same run and the ratio
  bench ppo [--json] [--seeds N] [--steps N]
                      PPO on Pendulum-v1: deterministic 50-episode return after 200k steps
                      for seeds 0..3, and wall time
  bench wmqp [--json] [--stage1 DIR] [--steps N]
                      per-step latency of the base policy, LocoWM, the forecast Jacobian and
                      WM-QP, batch 1
  bench deploy [--json] [--stage1 DIR] [--ticks N] [--torch PYTHON] [--case NAME-PART]
                      latency of one full deploy tick (p50, p99, max), batch 1: Base, LocoWM
                      with f32 and half weights, WM-QP; with --torch, PyTorch eager on the same
                      three networks in the same run
  check-figures [--update]
                      re-runs the cheap figures of docs/results.md (Pendulum, 5 seeds; the
                      committed base policy's flat drive) and fails when one drifts from
                      docs/figures.json
  train-stage1 [--config configs/stage1-<profile>.toml] [--out runs/<name>] [--resume]
             [--iterations N] [--seed S]
                      Stage 1: PPO base policy on the Go2-W simulator, with the world model
                      (H = 5) and the Recon model trained on the same rollouts; run directory
                      with config, git revision, CSV and MCAP logs, the learning curve (PNG,
                      SVG), checkpoint/ and best/ each swapped in whole with a sha256 manifest
  train-stage2 --variant locowm|react|recon [--stage1 <dir>] [--config configs/stage2-<profile>.toml]
             [--out runs/<name>] [--resume] [--iterations N] [--seed S]
                      Stage 2: a zero-initialised residual adapter on the frozen Stage-1 base
                      policy (and world model, zeros, or Recon model), PPO on the transport task;
                      the same run directory, logs and checkpoints as Stage 1
  train-e2e [--config configs/e2e-<profile>.toml] [--out runs/<name>] [--resume] [--iterations N]
            [--seed S]
                      End-to-End: one policy trained from scratch on the transport task (the
                      Stage-1 and Stage-2 budgets combined in the quick profile)
  task-return --controller <dir> [--controller <label>=<dir> ...] [--config FILE] [--robots N]
              [--steps N] [--seed S] [--curriculum start|top] [--precision f32|f16|int8]
                      each controller's deterministic return on a profile's training task
                      (default the Stage-2 transport task): an adapter against its base policy;
                      --curriculum top starts at the full command ranges on random terrain
                      rows (default: where training starts, level 0.1 on the easiest row);
                      --precision runs every network row by row on the batch-1 path with
                      half or 8-bit weights, as deployment would
  learning-curve --run <dir>
                      redraws a run's learning_curve.png|svg from its log.csv (and
                      validation.csv), in Rust with a bundled font
  eval --suite terrain|success|flat|accel|push --controller <dir> [--controller <label>=<dir> ...]
       [--trials N] [--seed S] [--hold-s S] [--period-s S] [--push-trials N]
       [--push-directions N] [--push-duration-s S] [--push-forces F,F,...] [--record <dir>
       [--record-trials K]] [--no-verify] --out <dir>
                      terrain leveling (16 evaluation lanes), payload success (success
                      track), the flat-ground ramp drive, acceleration compensation (speed
                      steps and a triangle wave) or push recovery (directions x forces), for
                      each controller; writes metrics.json, metrics.csv, table.md, a LaTeX
                      booktabs table.tex, and for accel/push the figures (PNG and SVG);
                      --record adds one Foxglove MCAP replay per recorded trial (the first K,
                      default 1, of every condition): link transforms, scene, state
  deploy-sim --controller <dir> [--scenario FILE] [--ticks N] [--record FILE.mcap] [--precision f32|f16|int8] [--prime]
                      the deploy runtime (observation from raw sensor frames, the action
                      path, the watchdog) against the simulator at 50 Hz; a scenario TOML
                      gives terrain, seconds, seed, payload and the command profile;
                      --record writes the flight recorder's MCAP
  make-wmqp [--stage1 assets/checkpoints/stage1] [--config configs/wmqp.toml] [--out assets/checkpoints/wmqp]
                      the WM-QP baseline's checkpoint: the Stage-1 actor and world model
                      (copied, sha256 in the manifest) and wmqp.toml (the profile's QP
                      weights and budgets, the joint limits from the URDF)
  reproduce-tables [--trials N] [--out results] [--train [--profile scale|quick]]
                      every eval suite (terrain, success, flat, accel, push) on every committed checkpoint
                      in assets/checkpoints/ (one column per method); --train first trains (or
                      resumes), from configs/{stage1,stage2,e2e}-<profile>.toml (default scale,
                      the committed checkpoints' profiles; End-to-End's budget is checked to be
                      Stage 1's plus Stage 2's), Stage 1 in runs/reproduce-stage1, End-to-End in
                      runs/reproduce-e2e, and React, Recon and LocoWM on that Stage-1 policy in
                      runs/reproduce-<variant>, and evaluates those instead
  train-wm --run <dir> --out <dir> [--iterations N] [--envs N] [--action-noise STD] [--replay K] [--epochs E] [--minibatches M] [--lr-end LR] [--seed S] [--balance] [--fresh [--normalize-input]]
                      continue training a Stage-1 run's world model and Recon model on fresh
                      rollouts of its frozen base policy (mean action + noise); new checkpoint
  eval-wm --run <dir> [--envs N] [--steps N] [--seed S] [--action-noise STD] [--dump FILE]
                      the frozen world model and Recon model of a Stage-1 run on fresh
                      rollouts of its base policy: R² per forecast step and substate group
  rollout --scenario <file.toml> --out <file.mcap>
                      one scripted Go2-W rollout (open-loop joint targets or a policy) logged to
                      MCAP: base pose/velocity/acceleration, joints, torques, wheel forces, payload
  help                this text
";

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(cmd) = args.first() else {
        print!("{HELP}");
        return Ok(());
    };
    let rest = &args[1..];
    if !matches!(cmd.as_str(), "ci" | "help" | "--help" | "-h") {
        // say once which checkout's assets/ this binary reads
        paths::root();
    }
    match cmd.as_str() {
        "ci" => ci::run(rest),
        "bench" => bench::run(rest),
        "check-figures" => check::run(rest),
        "learning-curve" => train::curve(rest),
        "train-stage2" => train::stage2(rest),
        "train-e2e" => train::e2e(rest),
        "task-return" => eval::task_return(rest),
        "train-stage1" => train::run(rest),
        "eval" => eval::run(rest),
        "make-wmqp" => wmqp::run(rest),
        "deploy-sim" => deploy::run(rest),
        "reproduce-tables" => reproduce::run(rest),
        "train-wm" => train_wm::run(rest),
        "eval-wm" => wm_eval::run(rest),
        "rollout" => rollout::run(rest),
        "help" | "--help" | "-h" => {
            print!("{HELP}");
            Ok(())
        }
        other => bail!("unknown command {other:?}; run `cargo xtask` for the list"),
    }
}

/// The error message of a subcommand run with `args` (tests of argument checking).
#[cfg(test)]
pub(crate) fn error_of(run: fn(&[String]) -> Result<()>, args: &[&str]) -> String {
    let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    match run(&args) {
        Ok(()) => panic!("{args:?} was accepted"),
        Err(e) => format!("{e:#}"),
    }
}

/// A tiny flag parser: `--name value` and boolean `--name`; anything unknown is an error.
pub(crate) struct Flags {
    args: Vec<String>,
}

impl Flags {
    pub(crate) fn new(args: &[String]) -> Self {
        Self { args: args.to_vec() }
    }
    pub(crate) fn switch(&mut self, name: &str) -> bool {
        if let Some(i) = self.args.iter().position(|a| a == name) {
            self.args.remove(i);
            true
        } else {
            false
        }
    }
    pub(crate) fn value(&mut self, name: &str) -> Result<Option<String>> {
        let Some(i) = self.args.iter().position(|a| a == name) else {
            return Ok(None);
        };
        if i + 1 >= self.args.len() {
            bail!("{name} needs a value");
        }
        let v = self.args.remove(i + 1);
        self.args.remove(i);
        Ok(Some(v))
    }
    pub(crate) fn parsed<T: std::str::FromStr>(&mut self, name: &str) -> Result<Option<T>>
    where
        T::Err: std::fmt::Display,
    {
        match self.value(name)? {
            None => Ok(None),
            Some(v) => v.parse().map(Some).map_err(|e| anyhow::anyhow!("{name} {v:?}: {e}")),
        }
    }
    pub(crate) fn finish(self) -> Result<()> {
        if let Some(a) = self.args.first() {
            bail!("unexpected argument {a:?}; run `cargo xtask` for usage");
        }
        Ok(())
    }
}
