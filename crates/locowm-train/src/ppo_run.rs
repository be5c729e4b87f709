//! The PPO run loop every training stage shares: iterate, log, stop at the first non-finite
//! number, checkpoint as one unit, select the best policy by a validation drive, draw the
//! learning curve, and resume. What a stage trains besides the policy (Stage 1's substate
//! models) and which files its checkpoints hold come in through [`StageHooks`].

use std::path::{Path, PathBuf};

use locowm_adapter::Controller;
use locowm_adapter::checkpoint::{Manifest, Selection};
use locowm_eval::protocol::{CurriculumStart, EvalOptions, run_flat, run_task_return};
use locowm_ppo::{ActorCritic, Checkpoint, IterationLog, OnPolicyRunner};
use locowm_sim::RobotModel;

use crate::error::{IoContext, TrainError};
use crate::log::{Cell, CsvLog, LogTable, write_log_mcap};
use crate::profile::{SelectConfig, SelectRule};
use crate::progress::Progress;
use crate::run_dir::{BEST, CHECKPOINT, RunDir, git_revision};
use crate::sim_env::{SimEnv, SimStepInfo};

/// The log columns that measure wall-clock time: the only ones in which a killed and resumed
/// run may differ from an uninterrupted one of the same seed and thread count (issue 19).
pub const WALL_CLOCK_COLUMNS: [&str; 4] = ["collect_s", "learn_s", "samples_per_s", "wm_s"];

/// The log columns every PPO run writes, before a stage's own. The last three are the
/// curricula after each rollout: the mean command level of vx and ωz (0.1–1) and the mean
/// terrain row as a fraction of the top row (0–1).
pub const PPO_COLUMNS: [&str; 18] = [
    "iteration",
    "env_steps",
    "mean_return",
    "mean_length",
    "episodes",
    "value_loss",
    "surrogate",
    "entropy",
    "kl",
    "learning_rate",
    "action_std",
    "collect_s",
    "learn_s",
    "samples_per_s",
    "nonfinite_resets",
    "cmd_level_x",
    "cmd_level_yaw",
    "terrain_level",
];

/// The columns `validation.csv` adds under `rule = "task-return"`: the deterministic task
/// return with the curricula at their start and at their top (NaN where not measured).
pub const TASK_RETURN_COLUMNS: [&str; 2] = ["task_return_start", "task_return_top"];

/// The name of the runner's state file inside `checkpoint/` (with `.env` and
/// `.episodes.json` beside it).
pub const STATE_FILE: &str = "checkpoint.safetensors";
/// The runner's files inside `checkpoint/`.
pub const STATE_FILES: [&str; 3] = ["checkpoint.safetensors", "checkpoint.env", "checkpoint.episodes.json"];

/// What a stage adds to the shared loop.
pub trait StageHooks<A: ActorCritic> {
    /// Log columns after [`PPO_COLUMNS`].
    fn columns(&self) -> Vec<&'static str>;
    /// Called after every environment step of a rollout.
    fn on_step(&mut self, t: usize, info: &SimStepInfo);
    /// Called after the PPO update of each iteration: the stage's own training.
    fn after_update(&mut self, runner: &mut OnPolicyRunner<SimEnv, A>) -> Result<StageStep, TrainError>;
    /// Writes the policy and the stage's files into a checkpoint directory (`state`: the
    /// resume state's directory, else a `best/` export); returns their names, to be hashed.
    fn write_files(
        &self,
        runner: &OnPolicyRunner<SimEnv, A>,
        dir: &Path,
        state: bool,
    ) -> Result<Vec<String>, TrainError>;
    /// Restores the stage's state from the checkpoint directory `dir` (a resume).
    fn resume(&mut self, dir: &Path) -> Result<(), TrainError>;
    /// The policy's mean action as a controller, for the validation drives.
    fn controller(&self, runner: &OnPolicyRunner<SimEnv, A>) -> Box<dyn Controller + Send>;
    /// A line for the person watching, after each checkpoint.
    fn checkpoint_line(&self, runner: &OnPolicyRunner<SimEnv, A>, log: &IterationLog) -> String;
}

/// What a stage's own training reported for one iteration.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageStep {
    /// Its log cells, in [`StageHooks::columns`] order.
    pub cells: Vec<Cell>,
    /// Named numbers (losses, a non-finite parameter) that must be finite, or the run stops.
    pub finite: Vec<(&'static str, f32)>,
}

/// The loop's settings.
#[derive(Clone, Debug)]
pub struct LoopSettings {
    /// Iterations in all.
    pub iterations: u64,
    /// A checkpoint every this many iterations, and after the last.
    pub save_every: u64,
    /// Checkpoint selection (`speeds` empty: none).
    pub select: SelectConfig,
    /// The profile as TOML, copied into every checkpoint directory.
    pub config_toml: String,
    /// What the manifests record besides the files (method, widths, revision are filled in).
    pub manifest: Manifest,
    /// Cut the run short as a kill would (fault injection for the resume tests); `None` runs
    /// to the end.
    pub stop_after: Option<Interrupt>,
}

/// Where a run is cut short as a `kill -9` would cut it, for the kill-and-resume tests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interrupt {
    /// After this many iterations in this process, between two iterations, with nothing more
    /// written.
    AfterIterations(u64),
    /// In the checkpoint write at this iteration: the state files are in `checkpoint.new/`,
    /// its manifest is not, and nothing else is written (what a kill during the write leaves).
    InCheckpointWrite(u64),
}

impl From<u64> for Interrupt {
    fn from(n: u64) -> Self {
        Self::AfterIterations(n)
    }
}

/// How the loop ended.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopOutcome {
    /// Iterations done.
    pub iterations: u64,
    /// Environment steps done.
    pub env_steps: u64,
    /// `Some` when `stop_after` cut the run short.
    pub stopped_at: Option<u64>,
    /// The selected policy's directory, if one passed the validation.
    pub best: Option<PathBuf>,
}

/// Result of one validation pass of a policy.
#[derive(Clone, Debug, PartialEq)]
pub struct Validation {
    /// Mean tracking RMS over all drives, m/s.
    pub score: f32,
    /// Drives that fell.
    pub falls: usize,
    /// Mean tracking RMS per speed.
    pub per_speed: Vec<f32>,
}

/// Flat-ground drives at each of `sel.speeds` with the controller's actions (the paper's
/// ramp, 2.5 s, then 15 s measured).
pub fn validate(ctl: &mut dyn Controller, model: &RobotModel, sel: &SelectConfig) -> Result<Validation, TrainError> {
    let (mut all, mut per_speed, mut falls) = (Vec::new(), Vec::new(), 0);
    for &speed in &sel.speeds {
        let opts = EvalOptions {
            trials: sel.trials,
            seed: sel.seed,
            speed,
            ramp_s: 2.5,
            ..EvalOptions::default()
        };
        let trials = run_flat(ctl, model.clone(), &opts, &mut |_, _| {})?;
        falls += trials.iter().filter(|t| t.fell).count();
        let e: Vec<f32> = trials.iter().map(|t| t.e_track).collect();
        per_speed.push(e.iter().sum::<f32>() / e.len() as f32);
        all.extend(e);
    }
    Ok(Validation {
        score: all.iter().sum::<f32>() / all.len().max(1) as f32,
        falls,
        per_speed,
    })
}

/// The flat-tracking rule `best/` is kept by, in words (recorded in its manifest).
pub const SELECTION_RULE: &str =
    "lowest mean flat-ground tracking RMS over select.speeds with no fall, checked at every checkpoint";
/// The task-return rule, in words.
pub const TASK_RETURN_RULE: &str = "highest deterministic training-task return of the mean policy \
     (select.task_robots robots × select.task_steps steps from select.seed, curricula at select.task_curriculum), \
     checked every select.every iterations";

impl SelectRule {
    /// The rule in words, as manifests record it.
    pub fn words(self) -> &'static str {
        match self {
            Self::FlatTracking => SELECTION_RULE,
            Self::TaskReturn => TASK_RETURN_RULE,
        }
    }

    /// Whether `score` beats `best` (tracking RMS: lower; return: higher).
    pub fn better(self, score: f32, best: f32) -> bool {
        match self {
            Self::FlatTracking => score < best,
            Self::TaskReturn => score > best,
        }
    }
}

/// Runs `runner` to `settings.iterations` in `dir`, resuming its log if the runner was
/// resumed (its `iteration` > 0).
pub fn run_ppo<A: ActorCritic + Checkpoint>(
    dir: &RunDir,
    runner: &mut OnPolicyRunner<SimEnv, A>,
    hooks: &mut dyn StageHooks<A>,
    settings: &LoopSettings,
    model: &RobotModel,
    progress: &mut dyn Progress,
) -> Result<LoopOutcome, TrainError> {
    let resumed = runner.iteration > 0;
    let extra = hooks.columns();
    let mut header: Vec<&str> = PPO_COLUMNS.to_vec();
    header.extend(&extra);
    let keep = resumed.then_some(runner.iteration);
    let mut csv = CsvLog::open(&dir.path("log.csv"), &header, keep)?;
    let sel = &settings.select;
    let val_cols: Vec<String> = (0..sel.speeds.len()).map(|k| format!("e_track_speed{k}")).collect();
    let mut val_header = vec!["iteration", "e_track_mean", "falls"];
    val_header.extend(val_cols.iter().map(String::as_str));
    let task_rule = sel.rule == SelectRule::TaskReturn;
    if task_rule {
        val_header.extend(TASK_RETURN_COLUMNS);
    }
    // validation rows carry the iteration count of their checkpoint
    let mut val = if sel.speeds.is_empty() {
        None
    } else {
        Some(CsvLog::open(
            &dir.path("validation.csv"),
            &val_header,
            keep.map(|n| n + 1),
        )?)
    };
    let mut best = if resumed {
        best_score(&dir.path(BEST), settings.select.rule)?
    } else {
        None
    };
    let started = runner.iteration;
    progress.begin("iterations", settings.iterations, runner.iteration);
    while runner.iteration < settings.iterations {
        if let Some(Interrupt::AfterIterations(k)) = settings.stop_after
            && runner.iteration - started >= k
        {
            progress.end();
            return Ok(outcome(dir, runner, Some(runner.iteration), best.is_some()));
        }
        // a function of the iteration alone, so a resumed run takes the same rates
        runner.ppo.anneal(runner.iteration, settings.iterations);
        let log = runner.iterate_with(|t, info| hooks.on_step(t, info));
        let step = hooks.after_update(runner)?;
        check_finite(runner, &log, &step.finite)?;
        let u = &log.update;
        let mut row: Vec<Cell> = vec![
            log.iteration.into(),
            log.env_steps.into(),
            log.mean_return.into(),
            log.mean_length.into(),
            log.episodes.into(),
            u.value_loss.into(),
            u.surrogate.into(),
            u.entropy.into(),
            u.kl.into(),
            u.learning_rate.into(),
            u.action_std.into(),
            log.collect_s.into(),
            log.learn_s.into(),
            log.samples_per_s.into(),
            log.nonfinite_resets.into(),
        ];
        // the curricula after the rollout: a falling return at a rising difficulty is no slide
        let c = runner.env.inner.curriculum();
        let terrain_level = if c.terrain_rows > 1 {
            c.terrain_row / (c.terrain_rows - 1) as f32
        } else {
            0.0
        };
        row.extend([
            Cell::from(c.command_level[0]),
            c.command_level[2].into(),
            terrain_level.into(),
        ]);
        row.extend(step.cells);
        csv.append(&row)?;
        progress.advance(runner.iteration, &log.summary());
        if !runner.iteration.is_multiple_of(settings.save_every) && runner.iteration != settings.iterations {
            continue;
        }
        csv.flush()?;
        let table = LogTable::read(csv.path())?;
        write_log_mcap(&table, &dir.path("log.mcap"))?;
        let at = runner.iteration;
        let mut fill = |d: &Path| {
            runner.save(&d.join(STATE_FILE))?;
            let mut files: Vec<String> = STATE_FILES.iter().map(|s| s.to_string()).collect();
            files.extend(hooks.write_files(runner, d, true)?);
            Ok((manifest(settings, runner, None), files))
        };
        if settings.stop_after == Some(Interrupt::InCheckpointWrite(at)) {
            let new = dir.path(&format!("{CHECKPOINT}.new"));
            std::fs::create_dir_all(&new).at(&new)?;
            fill(&new)?;
            progress.end();
            return Ok(outcome(dir, runner, Some(runner.iteration), best.is_some()));
        }
        dir.commit(CHECKPOINT, fill)?;
        if sel.keep_every.is_some_and(|k| runner.iteration.is_multiple_of(k)) {
            let name = snapshot_name(runner.iteration);
            dir.commit(&name, |d| {
                crate::run_dir::write(&d.join("config.toml"), settings.config_toml.as_bytes())?;
                let files = hooks.write_files(runner, d, false)?;
                Ok((manifest(settings, runner, None), files))
            })?;
        }
        progress.say(&hooks.checkpoint_line(runner, &log));
        progress.say(&log.term_table());
        if let Some(val) = val.as_mut() {
            let v = validate(hooks.controller(runner).as_mut(), model, sel)?;
            let mut row: Vec<Cell> = vec![runner.iteration.into(), v.score.into(), v.falls.into()];
            row.extend(v.per_speed.iter().map(|&e| Cell::from(e)));
            progress.say(&format!(
                "validation (flat, speeds {:?}): tracking RMS {:.3} m/s, {} fall(s)",
                sel.speeds, v.score, v.falls,
            ));
            // the task return from both curriculum states, when due (NaN cells otherwise)
            let due = task_rule
                && (sel.every.is_none_or(|k| runner.iteration.is_multiple_of(k))
                    || runner.iteration == settings.iterations);
            let mut returns = [f32::NAN; 2];
            if due {
                for (k, start) in [CurriculumStart::Start, CurriculumStart::Top].into_iter().enumerate() {
                    let r = run_task_return(
                        hooks.controller(runner).as_mut(),
                        model.clone(),
                        runner.env.inner.config(),
                        start,
                        sel.task_robots,
                        sel.task_steps,
                        sel.seed,
                        &mut |_, _| {},
                    )?;
                    progress.say(&format!(
                        "task return, curricula at their {} ({} robots × {} steps, seed {}): {:.3} over {} episodes",
                        start.name(),
                        sel.task_robots,
                        sel.task_steps,
                        sel.seed,
                        r.episode_return,
                        r.episodes
                    ));
                    returns[k] = r.episode_return;
                }
            }
            if task_rule {
                row.extend(returns.map(Cell::from));
            }
            val.append(&row)?;
            val.flush()?;
            // the rule's score at this checkpoint, if it is measured here; a NaN never passes
            let score = match sel.rule {
                SelectRule::FlatTracking => (v.falls == 0).then_some(v.score),
                SelectRule::TaskReturn => due.then_some(match sel.task_curriculum {
                    CurriculumStart::Start => returns[0],
                    CurriculumStart::Top => returns[1],
                }),
            }
            .filter(|s| s.is_finite());
            let better = score.is_some_and(|s| best.is_none_or(|b| sel.rule.better(s, b)));
            if let (true, Some(s)) = (better, score) {
                progress.say("new best, written to best/");
                let selection = Selection {
                    rule: sel.rule.words().into(),
                    speeds: sel.speeds.clone(),
                    trials: sel.trials,
                    seed: sel.seed,
                    e_track_mean: v.score,
                    e_track_per_speed: v.per_speed.clone(),
                    task_return: (sel.rule == SelectRule::TaskReturn).then_some(s),
                };
                dir.commit(BEST, |d| {
                    crate::run_dir::write(&d.join("config.toml"), settings.config_toml.as_bytes())?;
                    let files = hooks.write_files(runner, d, false)?;
                    Ok((manifest(settings, runner, Some(selection)), files))
                })?;
                best = Some(s);
            }
        }
        let validation = val.as_ref().map(|v| LogTable::read(v.path())).transpose()?;
        crate::curve::learning_curve(&table, validation.as_ref(), &dir.path("learning_curve"))?;
    }
    progress.end();
    Ok(outcome(dir, runner, None, best.is_some()))
}

/// The run-directory name of the policy kept at `iteration` by `select.keep_every`.
pub fn snapshot_name(iteration: u64) -> String {
    format!("snapshots/it{iteration:04}")
}

fn outcome<A: ActorCritic>(
    dir: &RunDir,
    runner: &OnPolicyRunner<SimEnv, A>,
    stopped_at: Option<u64>,
    has_best: bool,
) -> LoopOutcome {
    LoopOutcome {
        iterations: runner.iteration,
        env_steps: runner.env_steps,
        stopped_at,
        best: (has_best || dir.path(BEST).join(Manifest::FILE).is_file()).then(|| dir.path(BEST)),
    }
}

fn manifest<A: ActorCritic>(
    settings: &LoopSettings,
    runner: &OnPolicyRunner<SimEnv, A>,
    selection: Option<Selection>,
) -> Manifest {
    Manifest {
        iteration: Some(runner.iteration),
        env_steps: Some(runner.env_steps),
        git_revision: Some(git_revision()),
        selection,
        ..settings.manifest.clone()
    }
}

/// Stops the run at the first non-finite loss, statistic or parameter, naming it.
fn check_finite<A: ActorCritic>(
    runner: &mut OnPolicyRunner<SimEnv, A>,
    log: &IterationLog,
    extra: &[(&'static str, f32)],
) -> Result<(), TrainError> {
    let u = &log.update;
    let stats = [
        ("value_loss", u.value_loss),
        ("surrogate", u.surrogate),
        ("entropy", u.entropy),
        ("kl", u.kl),
        ("learning_rate", u.learning_rate),
        ("action_std", u.action_std),
    ];
    let iteration = log.iteration;
    for (term, value) in stats.iter().chain(extra) {
        if !value.is_finite() {
            return Err(TrainError::NonFinite {
                iteration,
                term: term.to_string(),
                value: *value,
            });
        }
    }
    for (k, (params, _)) in runner.ac.param_groups().into_iter().enumerate() {
        if let Some(v) = params.iter().find(|v| !v.is_finite()) {
            return Err(TrainError::NonFinite {
                iteration,
                term: format!("trainable parameter group {k}"),
                value: *v,
            });
        }
    }
    Ok(())
}

/// The validation score recorded in `dir/manifest.json`, if a selected policy exists.
pub fn best_score(dir: &Path, rule: SelectRule) -> Result<Option<f32>, TrainError> {
    if !dir.join(Manifest::FILE).is_file() {
        return Ok(None);
    }
    let m = Manifest::read(dir)?;
    let file = dir.join(Manifest::FILE);
    let s = m
        .selection
        .ok_or_else(|| TrainError::run_dir(&file, "selection: missing in a best/ manifest"))?;
    match rule {
        SelectRule::FlatTracking => Ok(Some(s.e_track_mean)),
        SelectRule::TaskReturn => s.task_return.map(Some).ok_or_else(|| {
            TrainError::run_dir(&file, "selection.task_return: missing, but select.rule is task-return")
        }),
    }
}
