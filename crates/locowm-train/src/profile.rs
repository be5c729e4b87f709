//! The Stage-1 training profile (`configs/stage1-<name>.toml`): `[run]`, `[env]`, `[ppo]`,
//! `[wm]` and `[select]`, parsed with unknown keys refused and every range checked up front,
//! so a bad value fails at load time with the file and field, not an hour into training.

use std::path::Path;

use locowm_eval::protocol::CurriculumStart;
use locowm_ppo::PpoConfig;
use locowm_sim::EnvConfig;
use serde::{Deserialize, Serialize};

use crate::error::{IoContext, TrainError};

/// Upper bound of `run.num_envs` (memory: each robot owns a rapier world).
pub const MAX_ENVS: usize = 4096;
/// Upper bound of `run.iterations`.
pub const MAX_ITERATIONS: u64 = 10_000_000;

/// `[run]` section of a training profile.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Robots stepped together.
    pub num_envs: usize,
    /// PPO iterations.
    pub iterations: u64,
    /// A checkpoint every this many iterations (and after the last).
    pub save_every: u64,
    /// Seed of everything.
    pub seed: u64,
    /// Hidden widths of the actor.
    #[serde(default = "hidden")]
    pub actor_hidden: Vec<usize>,
    /// Hidden widths of the critic.
    #[serde(default = "hidden")]
    pub critic_hidden: Vec<usize>,
    /// Initial action std.
    #[serde(default = "one")]
    pub init_std: f32,
}

/// `[wm]` section: how the world model and the Recon model learn during Stage 1. The defaults
/// are the paper's: the plain masked MSE, 5 epochs × 4 minibatches on the current rollout.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WmConfig {
    /// Weight each of the 9 substate components by 1 / its running variance (mean weight 1),
    /// so the raw acceleration does not drown the gravity and rate terms (docs/decisions.md).
    #[serde(default)]
    pub balance: bool,
    /// Normalise both models' input (observation ‖ action) by running statistics merged from
    /// every rollout they train on (docs/decisions.md, "World-model input normalisation").
    /// The reference has none.
    #[serde(default)]
    pub normalize_input: bool,
    /// Rollouts kept for training: 1 = the current rollout only (the paper).
    #[serde(default = "one_usize")]
    pub replay: usize,
    /// Epochs over the training set per rollout.
    #[serde(default = "five")]
    pub epochs: usize,
    /// Minibatches per epoch.
    #[serde(default = "four")]
    pub minibatches: usize,
    /// After the last iteration, the selected policy's world model and Recon model train on
    /// rollouts of that frozen policy, phase after phase (none = off, the paper; needs
    /// `[select]`; docs/decisions.md, "World model polish inside Stage 1").
    #[serde(default)]
    pub polish: Vec<PolishPhase>,
}

/// One `[[wm.polish]]` phase: `iterations` fresh rollouts of the frozen selected policy.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolishPhase {
    /// Rollouts in this phase.
    pub iterations: u64,
    /// Std of the Gaussian noise added to the policy's mean action (0 = mean actions).
    #[serde(default = "polish_noise")]
    pub action_noise: f32,
    /// Learning rate at the phase's first rollout …
    #[serde(default = "polish_lr")]
    pub lr_start: f32,
    /// … and at its last, linearly in between.
    #[serde(default = "polish_lr")]
    pub lr_end: f32,
    /// Rollouts kept as the training set in this phase (default: `wm.replay`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<usize>,
    /// Epochs over the training set per rollout in this phase (default: `wm.epochs`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epochs: Option<usize>,
    /// Minibatches per epoch in this phase (default: `wm.minibatches`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub minibatches: Option<usize>,
    /// Start from a new environment every this many rollouts (default: one for the phase).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restart_every: Option<u64>,
    /// End the phase with the weights averaged over its last this many rollouts (default: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub average_last: Option<u64>,
}

impl PolishPhase {
    /// (replay, epochs, minibatches) of this phase, the `[wm]` values where it sets none.
    pub fn schedule(&self, w: &WmConfig) -> (usize, usize, usize) {
        (
            self.replay.unwrap_or(w.replay),
            self.epochs.unwrap_or(w.epochs),
            self.minibatches.unwrap_or(w.minibatches),
        )
    }
}

impl Default for WmConfig {
    fn default() -> Self {
        Self {
            balance: false,
            normalize_input: false,
            replay: 1,
            epochs: 5,
            minibatches: 4,
            polish: Vec::new(),
        }
    }
}

fn polish_noise() -> f32 {
    0.1
}
fn polish_lr() -> f32 {
    1e-3
}

/// `[select]` section: keep the best base policy by a flat-ground tracking validation run at
/// every checkpoint (`<out>/best/`). Empty `speeds` turns it off.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SelectConfig {
    /// Target speeds of the validation drives, m/s (each a 2.5 s ramp, 15 s measured).
    #[serde(default)]
    pub speeds: Vec<f32>,
    /// Robots per speed.
    #[serde(default = "four")]
    pub trials: usize,
    /// Seed of the validation drives (the evaluation suites use seed 1).
    #[serde(default = "validation_seed")]
    pub seed: u64,
    /// Also keep the deployable policy of every checkpoint whose iteration is a multiple of
    /// this (itself a multiple of `run.save_every`) under `snapshots/it<NNNN>/`,
    /// manifest-verified like `best/`, for a selection made after the run (`cargo xtask
    /// task-return`). `None` (the default) keeps none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub keep_every: Option<u64>,
    /// What `best/` keeps: the flat-ground tracking (the default) or the training task's return.
    #[serde(default, skip_serializing_if = "SelectRule::is_default")]
    pub rule: SelectRule,
    /// `rule = "task-return"`: robots and control steps of the deterministic return, from
    /// `seed` (the flat-ground validation is still drawn and logged at every checkpoint).
    #[serde(default = "task_robots", skip_serializing_if = "is_task_robots")]
    pub task_robots: usize,
    /// See `task_robots`.
    #[serde(default = "task_steps", skip_serializing_if = "is_task_steps")]
    pub task_steps: usize,
    /// `rule = "task-return"`: measured at the checkpoints whose iteration is a multiple of
    /// this (and the last); `None`: every checkpoint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<u64>,
    /// `rule = "task-return"`: where the measured task starts its curricula. `start` (the
    /// default): where training starts (command level 0.1, the easiest terrain row); `top`:
    /// the full command ranges on random rows, where a long run settles. Both are measured and
    /// logged in `validation.csv`; this picks the one `best/` is kept by.
    #[serde(default, skip_serializing_if = "is_start")]
    pub task_curriculum: CurriculumStart,
}

/// Serde's `skip_serializing_if` for a [`CurriculumStart`] field: the default is not written, so
/// older run directories resume (`select.task_curriculum` and Stage 2's `run.curriculum`).
pub(crate) fn is_start(c: &CurriculumStart) -> bool {
    *c == CurriculumStart::Start
}

/// The score `best/` is kept by.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SelectRule {
    /// Lowest mean flat-ground tracking RMS over `speeds`, no fall (Stage 1's rule).
    #[default]
    FlatTracking,
    /// Highest deterministic return of the mean policy on the run's own training task
    /// (`task_robots` × `task_steps` from `seed`), as `cargo xtask task-return` measures it:
    /// Stage 2's objective, which flat tracking is not.
    TaskReturn,
}

impl SelectRule {
    fn is_default(&self) -> bool {
        *self == Self::FlatTracking
    }
}

fn task_robots() -> usize {
    64
}
fn is_task_robots(n: &usize) -> bool {
    *n == task_robots()
}
fn task_steps() -> usize {
    1000
}
fn is_task_steps(n: &usize) -> bool {
    *n == task_steps()
}

fn one_usize() -> usize {
    1
}
fn five() -> usize {
    5
}
fn four() -> usize {
    4
}
fn validation_seed() -> u64 {
    9001
}

fn hidden() -> Vec<usize> {
    vec![512, 256, 128]
}
fn one() -> f32 {
    1.0
}

/// A Stage-1 training profile.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    /// `[run]`: sizes, iterations, seed.
    pub run: RunConfig,
    /// `[env]`: the simulator.
    #[serde(default)]
    pub env: EnvConfig,
    /// `[ppo]`: the PPO update.
    #[serde(default)]
    pub ppo: PpoConfig,
    /// `[wm]`: the substate models.
    #[serde(default)]
    pub wm: WmConfig,
    /// `[select]`: checkpoint selection.
    #[serde(default)]
    pub select: SelectConfig,
}

impl Profile {
    /// Reads and checks a profile file.
    pub fn from_toml_file(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).at(path)?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and checks a profile; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, TrainError> {
        let p: Profile = parse_toml(text, origin)?;
        p.validate(origin)?;
        Ok(p)
    }

    /// The profile as TOML (what `config.toml` holds).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a profile serialises")
    }

    /// Checks every range and the sections against each other.
    pub fn validate(&self, origin: &str) -> Result<(), TrainError> {
        let bad = |field: String, reason: String| Err(TrainError::config(origin, field, reason));
        self.env
            .validate(origin)
            .map_err(|e| TrainError::config(origin, format!("env.{}", e.field), e.reason))?;
        self.ppo.validate(origin)?;
        let r = &self.run;
        let hidden = [
            ("run.actor_hidden", &r.actor_hidden[..]),
            ("run.critic_hidden", &r.critic_hidden[..]),
        ];
        let rollout = check_run(
            origin,
            r.num_envs,
            r.iterations,
            r.save_every,
            r.init_std,
            &hidden,
            &self.ppo,
        )?;
        let w = &self.wm;
        if !(1..=64).contains(&w.replay) {
            return bad("wm.replay".into(), format!("must be 1..=64 rollouts, got {}", w.replay));
        }
        if !(1..=1000).contains(&w.epochs) {
            return bad("wm.epochs".into(), format!("must be 1..=1000, got {}", w.epochs));
        }
        if w.minibatches == 0 || rollout < w.minibatches {
            return bad(
                "wm.minibatches".into(),
                format!("must be 1..={rollout} (the rollout size), got {}", w.minibatches),
            );
        }
        for (k, ph) in w.polish.iter().enumerate() {
            let f = |name: &str| format!("wm.polish[{k}].{name}");
            if !(1..=MAX_ITERATIONS).contains(&ph.iterations) {
                return bad(f("iterations"), format!("must be 1..={MAX_ITERATIONS}"));
            }
            if !(ph.action_noise.is_finite() && (0.0..=2.0).contains(&ph.action_noise)) {
                return bad(f("action_noise"), format!("must be in [0, 2], got {}", ph.action_noise));
            }
            for (name, v) in [("lr_start", ph.lr_start), ("lr_end", ph.lr_end)] {
                if !(v.is_finite() && v > 0.0 && v <= 1e-2) {
                    return bad(f(name), format!("must be in (0, 0.01], got {v}"));
                }
            }
            if ph.restart_every == Some(0) {
                return bad(f("restart_every"), "must be at least 1 rollout".into());
            }
            if ph.average_last.is_some_and(|k| k == 0 || k > ph.iterations) {
                return bad(
                    f("average_last"),
                    format!("must be 1..={} (the phase's rollouts)", ph.iterations),
                );
            }
            let (replay, epochs, minibatches) = ph.schedule(w);
            if !(1..=64).contains(&replay) {
                return bad(f("replay"), format!("must be 1..=64 rollouts, got {replay}"));
            }
            if !(1..=1000).contains(&epochs) {
                return bad(f("epochs"), format!("must be 1..=1000, got {epochs}"));
            }
            if minibatches == 0 || rollout < minibatches {
                return bad(
                    f("minibatches"),
                    format!("must be 1..={rollout} (the rollout size), got {minibatches}"),
                );
            }
        }
        if !w.polish.is_empty() && self.select.speeds.is_empty() {
            return bad(
                "wm.polish".into(),
                "needs [select]: the polish trains the selected policy's models".into(),
            );
        }
        check_select(origin, &self.select, self.run.save_every)?;
        Ok(())
    }

    /// The first field in which `other` differs from this profile, ignoring
    /// `run.iterations` (a resume may extend a run); `None` when they agree.
    pub fn differs_from(&self, other: &Profile) -> Option<String> {
        let (mut a, mut b) = (self.clone(), other.clone());
        a.run.iterations = 0;
        b.run.iterations = 0;
        let to_value = |p: &Profile| toml::Value::try_from(p).expect("a profile serialises");
        first_difference(&to_value(&a), &to_value(&b), String::new())
    }
}

/// A profile parsed from TOML, unknown keys refused by its type; the error names `origin`.
pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(text: &str, origin: &str) -> Result<T, TrainError> {
    toml::from_str(text).map_err(|e| TrainError::config(origin, "toml", e.to_string()))
}

/// The `[run]` checks every stage shares (robots, iterations, checkpoints, widths, initial σ,
/// minibatches against the rollout); returns the rollout size.
pub(crate) fn check_run(
    origin: &str,
    num_envs: usize,
    iterations: u64,
    save_every: u64,
    init_std: f32,
    hidden: &[(&str, &[usize])],
    ppo: &PpoConfig,
) -> Result<usize, TrainError> {
    let bad = |field: &str, reason: String| Err(TrainError::config(origin, field, reason));
    if !(1..=MAX_ENVS).contains(&num_envs) {
        return bad("run.num_envs", format!("must be 1..={MAX_ENVS}, got {num_envs}"));
    }
    if !(1..=MAX_ITERATIONS).contains(&iterations) {
        return bad(
            "run.iterations",
            format!("must be 1..={MAX_ITERATIONS}, got {iterations}"),
        );
    }
    if save_every == 0 {
        return bad("run.save_every", "must be at least 1".into());
    }
    for (name, h) in hidden {
        if h.is_empty() || h.len() > 8 || h.iter().any(|&w| !(1..=4096).contains(&w)) {
            return bad(name, format!("1 to 8 widths, each 1..=4096, got {h:?}"));
        }
    }
    if !(init_std.is_finite() && init_std > 0.0 && init_std <= 5.0) {
        return bad("run.init_std", format!("must be in (0, 5], got {init_std}"));
    }
    let rollout = num_envs * ppo.steps_per_env;
    if rollout < ppo.minibatches {
        return bad(
            "ppo.minibatches",
            format!("{} exceeds the rollout size {rollout}", ppo.minibatches),
        );
    }
    Ok(rollout)
}

/// The `[select]` checks.
pub(crate) fn check_select(origin: &str, sel: &SelectConfig, save_every: u64) -> Result<(), TrainError> {
    if let Some(v) = sel
        .speeds
        .iter()
        .find(|v| !(v.is_finite() && v.abs() <= 3.0 && **v != 0.0))
    {
        return Err(TrainError::config(
            origin,
            "select.speeds",
            format!("{v} is not a speed in [−3, 3] m/s other than 0"),
        ));
    }
    // both act at checkpoints, so they must fall on them
    let on_checkpoints = |field: &str, every: Option<u64>| match every {
        Some(k) if k == 0 || !k.is_multiple_of(save_every) => Err(TrainError::config(
            origin,
            field,
            format!("must be a positive multiple of run.save_every ({save_every}), got {k}"),
        )),
        _ => Ok(()),
    };
    on_checkpoints("select.keep_every", sel.keep_every)?;
    if sel.rule == SelectRule::TaskReturn {
        if sel.speeds.is_empty() {
            return Err(TrainError::config(
                origin,
                "select.speeds",
                "rule = \"task-return\" still logs the flat validation: give its speeds".to_string(),
            ));
        }
        if !(1..=4096).contains(&sel.task_robots) {
            let reason = format!("must be 1..=4096, got {}", sel.task_robots);
            return Err(TrainError::config(origin, "select.task_robots", reason));
        }
        if !(1..=100_000).contains(&sel.task_steps) {
            let reason = format!("must be 1..=100000, got {}", sel.task_steps);
            return Err(TrainError::config(origin, "select.task_steps", reason));
        }
        on_checkpoints("select.every", sel.every)?;
    }
    if !sel.speeds.is_empty() && !(1..=256).contains(&sel.trials) {
        return Err(TrainError::config(
            origin,
            "select.trials",
            format!("must be 1..=256, got {}", sel.trials),
        ));
    }
    Ok(())
}

/// The path of the first value in which two TOML trees differ.
pub(crate) fn first_difference(a: &toml::Value, b: &toml::Value, at: String) -> Option<String> {
    match (a, b) {
        (toml::Value::Table(x), toml::Value::Table(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let path = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => first_difference(u, v, path),
                    _ => Some(path),
                }
            })
        }
        (toml::Value::Array(x), toml::Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (u, v))| first_difference(u, v, format!("{at}[{i}]"))),
        _ => (a != b).then_some(at),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = "[run]\nnum_envs = 4\niterations = 1\nsave_every = 1\nseed = 0\n";

    fn error(extra: &str) -> String {
        match Profile::from_toml_str(&format!("{BASE}{extra}"), "p.toml") {
            Ok(_) => panic!("{extra:?} was accepted"),
            Err(e) => e.to_string(),
        }
    }

    fn check(extra: &str, want: &str) {
        let e = error(extra);
        assert!(e.contains(want) && e.contains("p.toml"), "{extra:?}: {e}");
    }

    #[test]
    fn bad_wm_and_select_sections_name_the_field() {
        check("[wm]\nreplay = 0\n", "wm.replay");
        check("[wm]\nepochs = 0\n", "wm.epochs");
        check("[wm]\nbalanced = true\n", "balanced");
        check("[wm]\nnormalize_input = 1\n", "expected a boolean");
        check("[select]\nspeeds = [1.0, 0.0]\n", "select.speeds");
        check("[select]\nspeeds = [1.0]\ntrials = 0\n", "select.trials");
        check("[select]\nkeep_every = 0\n", "select.keep_every");
        check("[select]\nrule = \"task-return\"\n", "select.speeds");
        check("[select]\nrule = \"best\"\n", "unknown variant");
        check("[select]\ntask_curriculum = \"middle\"\n", "unknown variant");
        check("[select]\ntask_curriculum = 1\n", "task_curriculum");
        let top = format!("{BASE}[select]\nspeeds = [1.0]\nrule = \"task-return\"\ntask_curriculum = \"top\"\n");
        let p = Profile::from_toml_str(&top, "p.toml").unwrap();
        assert_eq!(p.select.task_curriculum, CurriculumStart::Top);
        assert_eq!(
            Profile::from_toml_str(BASE, "p.toml").unwrap().select.task_curriculum,
            CurriculumStart::Start
        );
        check(
            "[select]\nspeeds = [1.0]\nrule = \"task-return\"\ntask_steps = 0\n",
            "select.task_steps",
        );
        check(
            "[select]\nspeeds = [1.0]\nrule = \"task-return\"\ntask_robots = 0\n",
            "select.task_robots",
        );
        check(
            "[select]\nspeeds = [1.0]\nrule = \"task-return\"\nevery = 0\n",
            "select.every",
        );
        let text = BASE.replace("save_every = 1", "save_every = 4") + "[select]\nkeep_every = 6\n";
        let e = Profile::from_toml_str(&text, "p.toml").unwrap_err().to_string();
        assert!(
            e.contains("select.keep_every") && e.contains("multiple of run.save_every (4)"),
            "{e}"
        );
        check("[[wm.polish]]\niterations = 5\n", "needs [select]");
        check("[[wm.polish]]\niterations = 0\n", "wm.polish[0].iterations");
        check(
            "[[wm.polish]]\niterations = 5\naction_noise = -0.1\n",
            "wm.polish[0].action_noise",
        );
        check(
            "[[wm.polish]]\niterations = 5\n[[wm.polish]]\niterations = 5\nlr_end = 0.0\n",
            "wm.polish[1].lr_end",
        );
        check("[[wm.polish]]\niterations = 5\nnoise = 0.1\n", "noise");
        check("[[wm.polish]]\niterations = 5\nreplay = 65\n", "wm.polish[0].replay");
        check("[[wm.polish]]\niterations = 5\nepochs = 0\n", "wm.polish[0].epochs");
        check(
            "[[wm.polish]]\niterations = 5\nrestart_every = 0\n",
            "wm.polish[0].restart_every",
        );
        check(
            "[[wm.polish]]\niterations = 5\naverage_last = 6\n",
            "wm.polish[0].average_last",
        );
        check(
            "[[wm.polish]]\niterations = 5\nminibatches = 0\n",
            "wm.polish[0].minibatches",
        );
        let p = Profile::from_toml_str(&format!("{BASE}[wm]\nbalance = true\nreplay = 4\n"), "ok.toml").unwrap();
        assert!(p.wm.balance && p.wm.replay == 4 && p.wm.epochs == 5 && p.select.speeds.is_empty());
        assert!(!p.wm.normalize_input, "the reference has no input normalisation");
        assert!(p.wm.polish.is_empty());
    }

    /// Issue 19, item 8: values that used to exit 0, clamp, panic, abort or pin the learning
    /// rate are refused up front, naming the field.
    #[test]
    fn issue_19_silent_or_panicking_values_are_refused() {
        let run = |k: &str, v: &str| BASE.replace(&format!("{k} = "), &format!("{k} = {v} #"));
        for (text, want) in [
            (run("iterations", "0"), "run.iterations"),
            (run("num_envs", "100000000"), "run.num_envs"),
            (format!("{BASE}init_std = 0.0\n"), "run.init_std"),
            (format!("{BASE}init_std = -1.0\n"), "run.init_std"),
            (format!("{BASE}init_std = nan\n"), "run.init_std"),
            (format!("{BASE}actor_hidden = [0]\n"), "run.actor_hidden"),
            (format!("{BASE}critic_hidden = []\n"), "run.critic_hidden"),
            (format!("{BASE}[ppo]\nentropy_coef = nan\n"), "entropy_coef"),
            (format!("{BASE}[ppo]\nvalue_coef = inf\n"), "value_coef"),
            (format!("{BASE}[ppo]\nlearning_rate = 1e30\n"), "learning_rate"),
            (format!("{BASE}[ppo]\nlr_factor = nan\n"), "lr_factor"),
            (format!("{BASE}[ppo]\ndesired_kl = -0.01\n"), "desired_kl"),
            (format!("{BASE}[ppo]\ngamma = nan\n"), "gamma"),
        ] {
            let e = match Profile::from_toml_str(&text, "p.toml") {
                Ok(_) => panic!("accepted:\n{text}"),
                Err(e) => e.to_string(),
            };
            assert!(e.contains(want) && e.contains("p.toml"), "{want}: {e}");
        }
    }

    /// Property-style: a thousand mutations of the smoke profile (numbers replaced by
    /// out-of-range or non-finite ones, keys renamed, lines dropped or doubled, bytes cut)
    /// either load or fail with the file's name; none panics.
    #[test]
    fn mutated_profiles_never_panic() {
        let text = include_str!("../../../configs/stage1-smoke.toml");
        let lines: Vec<&str> = text.lines().collect();
        let values = [
            "0",
            "-1",
            "nan",
            "inf",
            "-inf",
            "1e30",
            "1e-30",
            "\"x\"",
            "[]",
            "[0]",
            "true",
            "18446744073709551615",
        ];
        let mut rng = <locowm_nn::Rng as locowm_nn::SeedableRng>::seed_from_u64(0x2545_F491_4F6C_DD1Du64);
        let mut next = |n: usize| locowm_nn::RngExt::random_range(&mut rng, 0..n.max(1));
        let (mut ok, mut refused) = (0, 0);
        for _ in 0..1000 {
            let mut m: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
            for _ in 0..1 + next(3) {
                let i = next(m.len());
                match next(5) {
                    0 => {
                        if let Some((k, _)) = m[i].split_once(" = ") {
                            m[i] = format!("{k} = {}", values[next(values.len())]);
                        }
                    }
                    1 => m[i] = m[i].replacen('_', "", 1),
                    2 => {
                        m.remove(i);
                    }
                    3 => {
                        let l = m[i].clone();
                        m.insert(i, l);
                    }
                    _ => {
                        let cut = next(m[i].len() + 1);
                        m[i] = m[i].chars().take(cut).collect();
                    }
                }
            }
            let mutated = m.join("\n");
            match std::panic::catch_unwind(|| Profile::from_toml_str(&mutated, "mutated.toml")) {
                Ok(Ok(_)) => ok += 1,
                Ok(Err(e)) => {
                    assert!(e.to_string().starts_with("mutated.toml"), "{e}");
                    refused += 1
                }
                Err(_) => panic!("a mutated profile panicked:\n{mutated}"),
            }
        }
        assert!(refused > 300 && ok > 10, "{refused} refused, {ok} accepted");
    }

    #[test]
    fn a_difference_is_named_by_its_path() {
        let a = Profile::from_toml_str(BASE, "a").unwrap();
        let mut b = a.clone();
        b.run.iterations = 99;
        assert_eq!(a.differs_from(&b), None, "the iteration count may change");
        b.ppo.gamma = 0.5;
        assert_eq!(a.differs_from(&b).as_deref(), Some("ppo.gamma"));
        let mut c = a.clone();
        c.run.actor_hidden.push(8);
        assert_eq!(a.differs_from(&c).as_deref(), Some("run.actor_hidden"));
    }
}
