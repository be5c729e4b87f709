//! Stage 1: the PPO base policy, with the world model (H = 5) and the Recon model trained on
//! the same rollouts, then (with `[[wm.polish]]`) the selected policy's models polished on
//! rollouts of that frozen policy and measured on held-out ones.
//!
//! [`train_stage1`] is the whole stage as one call; the loop itself is the shared
//! [`crate::ppo_run::run_ppo`], and Stage 1's part of it is [`Stage1Hooks`].

use std::path::{Path, PathBuf};

use locowm_adapter::checkpoint::{CheckpointDir, Manifest, PolishRecord, Verify};
use locowm_adapter::{Controller, MlpController};
use locowm_nn::{DiagGaussian, Mlp, MlpConfig, Rng, SeedableRng};
use locowm_ppo::{IterationLog, MlpActorCritic, OnPolicyRunner, mix_seed};
use locowm_sim::{Go2wVecEnv, RobotModel};
use locowm_spec::{ACTIONS, HORIZON, POLICY_OBS, SUBSTATE};
use locowm_wm::{SubstatePredictor, WorldModel, WorldModelTrainer, r_squared_pooled, recon_targets, rollout_targets};

use crate::error::{IoContext, TrainError};
use crate::polish::{PolishConfig, polish};
use crate::ppo_run::{LoopOutcome, LoopSettings, STATE_FILE, StageHooks, StageStep, run_ppo};
use crate::profile::Profile;
use crate::progress::Progress;
use crate::replay::{Replay, SubstateStats};
use crate::run_dir::{BEST, CHECKPOINT, RunDir, git_revision, start_run, write};
use crate::sim_env::{SimEnv, SimStepInfo};
use crate::wm_eval::{WmEvalOptions, WmEvalReport, evaluate_world_models};

/// The substate-model files of a Stage-1 checkpoint directory (with the actor).
pub const STAGE1_FILES: [&str; 5] = [
    "actor.safetensors",
    "world_model.safetensors",
    "world_model.adam.safetensors",
    "recon_model.safetensors",
    "recon_model.adam.safetensors",
];

/// The balanced loss's running statistics inside a checkpoint directory.
const BALANCE_FILE: &str = "wm_balance.json";
/// The world-model replay rings in a training checkpoint (with `wm.replay` > 1).
const REPLAY_FILE: &str = "wm_replay.safetensors";

/// A Stage-1 run or checkpoint directory, loaded: its profile, the base policy and both
/// substate models with their optimiser state, width-checked.
#[derive(Debug)]
pub struct Stage1 {
    /// The profile it was trained with (`config.toml`).
    pub profile: Profile,
    /// The base policy, 262 → 16.
    pub actor: Mlp,
    /// The world model, H = 5.
    pub world_model: WorldModelTrainer,
    /// The Recon model, H = 1.
    pub recon: WorldModelTrainer,
    /// Its manifest.
    pub manifest: Option<Manifest>,
}

impl Stage1 {
    /// Loads `dir` (`assets/checkpoints/stage1`, a run's `best/` or `checkpoint/`).
    pub fn load(dir: &Path, verify: Verify) -> Result<Self, TrainError> {
        let ck = CheckpointDir::open(dir, verify)?;
        let profile = Profile::from_toml_file(&dir.join("config.toml"))?;
        let actor = ck.actor()?;
        let model = |f: &str| -> Result<WorldModelTrainer, TrainError> {
            let mut t = WorldModelTrainer::new(ck.substate_model(f)?);
            t.load(&ck.file(f)?)?;
            Ok(t)
        };
        let world_model = model("world_model.safetensors")?;
        let recon = model("recon_model.safetensors")?;
        Ok(Self {
            profile,
            actor,
            world_model,
            recon,
            manifest: ck.manifest,
        })
    }
}

/// How to run Stage 1.
#[derive(Clone, Debug)]
pub struct Stage1Options {
    /// The run directory.
    pub out: PathBuf,
    /// Continue the run in `out` instead of starting one.
    pub resume: bool,
    /// The command line, for `run.json`.
    pub command: Vec<String>,
    /// Cut the run short as a kill would (the resume tests' fault injection).
    pub stop_after: Option<crate::ppo_run::Interrupt>,
}

/// What a Stage-1 run produced.
#[derive(Clone, Debug)]
pub struct Stage1Outcome {
    /// The PPO loop's end.
    pub run: LoopOutcome,
    /// The resume state.
    pub checkpoint: PathBuf,
    /// The held-out measure of the polished models, when the polish ran.
    pub wm_eval: Option<WmEvalReport>,
}

/// Stage 1's part of the shared loop: the substate models learn from every rollout.
#[derive(Debug)]
pub struct Stage1Hooks {
    profile: Profile,
    wm: WorldModelTrainer,
    recon: WorldModelTrainer,
    stats: SubstateStats,
    replay: Replay,
    recorded: Vec<f32>,
    pred: Vec<f32>,
    last: [f32; 4],
}

/// Stage 1's log columns after the PPO ones.
pub const STAGE1_COLUMNS: [&str; 5] = ["wm_loss", "recon_loss", "wm_r2_gravity_h5", "recon_r2_gravity", "wm_s"];

impl Stage1Hooks {
    /// Fresh substate models for `profile`.
    pub fn new(profile: &Profile) -> Self {
        let seed = profile.run.seed;
        let new_model = |h: usize, s: u64| {
            let m = WorldModel::init(POLICY_OBS, ACTIONS, &[512, 256, 128], h, seed ^ s);
            WorldModelTrainer::new(if profile.wm.normalize_input {
                m.with_input_normalization()
            } else {
                m
            })
        };
        let (n, steps) = (profile.run.num_envs, profile.ppo.steps_per_env);
        Self {
            wm: new_model(HORIZON, 0x3A),
            recon: new_model(1, 0x3B),
            stats: SubstateStats::default(),
            replay: Replay::new(profile.wm.replay, steps * n, HORIZON),
            recorded: vec![0.0; steps * n * SUBSTATE],
            pred: Vec::new(),
            last: [0.0; 4],
            profile: profile.clone(),
        }
    }
}

impl StageHooks<MlpActorCritic> for Stage1Hooks {
    fn columns(&self) -> Vec<&'static str> {
        STAGE1_COLUMNS.to_vec()
    }

    fn on_step(&mut self, t: usize, info: &SimStepInfo) {
        let w = info.wm_target.len();
        self.recorded[t * w..(t + 1) * w].copy_from_slice(&info.wm_target);
    }

    fn after_update(&mut self, runner: &mut OnPolicyRunner<SimEnv, MlpActorCritic>) -> Result<StageStep, TrainError> {
        let t0 = std::time::Instant::now();
        let n = self.profile.run.num_envs;
        let (wm, recon) = (&mut self.wm, &mut self.recon);
        let st = &runner.storage;
        let batch = st.batch();
        let targets = rollout_targets(&self.recorded, &st.dones, n, HORIZON);
        let recon_t = recon_targets(&self.recorded, n);
        // R² on this rollout before training on it: data the models have not seen.
        self.pred.resize(batch * HORIZON * SUBSTATE, 0.0);
        wm.model.predict(&st.obs, &st.actions, batch, &mut self.pred);
        let r2_wm = r_squared_pooled(&self.pred, &targets, HORIZON - 1..HORIZON, 6..9);
        self.pred.resize(batch * SUBSTATE, 0.0);
        recon.model.predict(&st.obs, &st.actions, batch, &mut self.pred);
        let r2_recon = r_squared_pooled(&self.pred, &recon_t, 0..1, 6..9);
        let w = &self.profile.wm;
        if w.balance {
            self.stats.push_rows(&self.recorded);
            wm.component_weights = self.stats.weights();
            recon.component_weights = wm.component_weights;
        }
        wm.model.observe(&st.obs, &st.actions, batch);
        recon.model.observe(&st.obs, &st.actions, batch);
        self.replay.push(&st.obs, &st.actions, &targets, &recon_t);
        let m = self.replay.len();
        let (obs_r, act_r) = (&self.replay.obs[..m * POLICY_OBS], &self.replay.actions[..m * ACTIONS]);
        let mut wrng = Rng::seed_from_u64(mix_seed(self.profile.run.seed ^ 0x77, runner.iteration));
        let wm_loss = wm.train(obs_r, act_r, &self.replay.wm, w.epochs, w.minibatches, &mut wrng);
        let recon_loss = recon.train(obs_r, act_r, &self.replay.recon, w.epochs, w.minibatches, &mut wrng);
        self.last = [wm_loss, recon_loss, r2_wm, r2_recon];
        let cells: Vec<crate::log::Cell> = vec![
            wm_loss.into(),
            recon_loss.into(),
            r2_wm.into(),
            r2_recon.into(),
            t0.elapsed().as_secs_f32().into(),
        ];
        let mut finite = vec![("world model loss", wm_loss), ("Recon model loss", recon_loss)];
        for (name, net) in [
            ("world model parameters", &wm.model.net),
            ("Recon model parameters", &recon.model.net),
        ] {
            if let Some(v) = net.params().iter().find(|v| !v.is_finite()) {
                finite.push((name, *v));
            }
        }
        Ok(StageStep { cells, finite })
    }

    fn write_files(
        &self,
        runner: &OnPolicyRunner<SimEnv, MlpActorCritic>,
        dir: &Path,
        state: bool,
    ) -> Result<Vec<String>, TrainError> {
        runner.ac.actor.save(&dir.join("actor.safetensors"))?;
        self.wm.save(&dir.join("world_model.safetensors"))?;
        self.recon.save(&dir.join("recon_model.safetensors"))?;
        let mut files: Vec<String> = STAGE1_FILES.iter().map(|s| s.to_string()).collect();
        if state {
            write(&dir.join("config.toml"), self.profile.to_toml().as_bytes())?;
            files.push("config.toml".into());
            if self.profile.wm.balance {
                let text = serde_json::to_string(&self.stats).expect("statistics serialise");
                write(&dir.join(BALANCE_FILE), text.as_bytes())?;
                files.push(BALANCE_FILE.into());
            }
            if self.profile.wm.replay > 1 {
                self.replay.save(&dir.join(REPLAY_FILE))?;
                files.push(REPLAY_FILE.into());
            }
        }
        Ok(files)
    }

    fn resume(&mut self, dir: &Path) -> Result<(), TrainError> {
        self.wm.load(&dir.join("world_model.safetensors"))?;
        self.recon.load(&dir.join("recon_model.safetensors"))?;
        let stats = dir.join(BALANCE_FILE);
        if self.profile.wm.balance {
            let text = std::fs::read_to_string(&stats).at(&stats)?;
            self.stats = serde_json::from_str(&text)
                .map_err(|e| TrainError::run_dir(&stats, format!("not a substate-statistics file: {e}")))?;
        }
        if self.profile.wm.replay > 1 {
            self.replay.load(&dir.join(REPLAY_FILE))?;
        }
        Ok(())
    }

    fn controller(&self, runner: &OnPolicyRunner<SimEnv, MlpActorCritic>) -> Box<dyn Controller + Send> {
        Box::new(MlpController::new(runner.ac.actor.clone()))
    }

    fn checkpoint_line(&self, runner: &OnPolicyRunner<SimEnv, MlpActorCritic>, log: &IterationLog) -> String {
        let [wm_loss, _, r2_wm, r2_recon] = self.last;
        format!(
            "iteration {}: mean return {:.3}, length {:.0}; world model loss {wm_loss:.5}, held-out R² of \
             5-step gravity {r2_wm:.3}; Recon R² {r2_recon:.3}",
            runner.iteration, log.mean_return, log.mean_length
        )
    }
}

/// The base policy's actor-critic for `profile`, initialised from its seed.
pub fn stage1_actor_critic(profile: &Profile, critic_dim: usize) -> MlpActorCritic {
    let r = &profile.run;
    let mut rng = Rng::seed_from_u64(r.seed ^ 0xAC);
    let actor: Vec<usize> = std::iter::once(POLICY_OBS)
        .chain(r.actor_hidden.iter().copied())
        .chain([ACTIONS])
        .collect();
    let critic: Vec<usize> = std::iter::once(critic_dim)
        .chain(r.critic_hidden.iter().copied())
        .chain([1])
        .collect();
    MlpActorCritic::new(
        &MlpConfig::new(&actor),
        &MlpConfig::new(&critic),
        DiagGaussian::with_std(ACTIONS, r.init_std),
        &mut rng,
    )
}

/// Trains (or, with `opts.resume`, continues) Stage 1 of `profile` in `opts.out`: the PPO
/// loop with its substate models, checkpoints, selection and learning curve, then the
/// world-model polish of the selected policy and its held-out measure.
pub fn train_stage1(
    profile: &Profile,
    opts: &Stage1Options,
    progress: &mut dyn Progress,
) -> Result<Stage1Outcome, TrainError> {
    profile.validate("the profile")?;
    let dir = start_run(&opts.out, opts.resume, &profile.to_toml(), &opts.command, |saved| {
        Ok(Profile::from_toml_file(saved)?.differs_from(profile))
    })?;
    let ckpt = dir.path(CHECKPOINT);
    let model = RobotModel::load(&locowm_sim::default_urdf())?;
    let env = SimEnv::new(Go2wVecEnv::new(
        profile.env.clone(),
        model.clone(),
        profile.run.num_envs,
    ));
    let critic_dim = env.inner.critic_dim();
    let ac = stage1_actor_critic(profile, critic_dim);
    let mut runner = OnPolicyRunner::new(env, ac, profile.ppo.clone(), profile.run.seed);
    let mut hooks = Stage1Hooks::new(profile);
    if opts.resume {
        runner.resume(&ckpt.join(STATE_FILE))?;
        hooks.resume(&ckpt)?;
        progress.say(&format!("resumed {} at iteration {}", ckpt.display(), runner.iteration));
    }
    let widths = |m: &Mlp| m.sizes().to_vec();
    let settings = LoopSettings {
        iterations: profile.run.iterations,
        save_every: profile.run.save_every,
        select: profile.select.clone(),
        config_toml: profile.to_toml(),
        manifest: Manifest {
            actor: Some(widths(&runner.ac.actor)),
            critic: Some(widths(&runner.ac.critic)),
            ..Manifest::default()
        },
        stop_after: opts.stop_after,
    };
    let run = run_ppo(&dir, &mut runner, &mut hooks, &settings, &model, progress)?;
    let mut wm_eval = None;
    if run.stopped_at.is_none() && !profile.wm.polish.is_empty() {
        let weights = profile.wm.balance.then(|| hooks.stats.weights());
        wm_eval = polish_best(&dir, profile, &model, weights, progress)?;
    }
    Ok(Stage1Outcome {
        run,
        checkpoint: ckpt,
        wm_eval,
    })
}

/// The world-model polish of `best/` (`[[wm.polish]]`): the selected policy's models trained
/// further on rollouts of that frozen policy, phase after phase, swapped in as a new `best/`,
/// then measured on held-out rollouts (`best/wm_eval.json`). A `best/` whose manifest
/// already records a polish is left as it is, so a resume after the phase does nothing more;
/// a polish interrupted before its swap starts again from the unpolished `best/`.
fn polish_best(
    dir: &RunDir,
    profile: &Profile,
    model: &RobotModel,
    weights: Option<[f32; 9]>,
    progress: &mut dyn Progress,
) -> Result<Option<WmEvalReport>, TrainError> {
    let best = dir.path(BEST);
    if !best.join(Manifest::FILE).is_file() {
        progress.say(&format!(
            "world-model polish skipped: no {} (no checkpoint passed the validation without a fall)",
            best.display()
        ));
        return Ok(None);
    }
    let Stage1 {
        actor,
        world_model: mut wm,
        mut recon,
        manifest,
        ..
    } = Stage1::load(&best, Verify::Manifest)?;
    let manifest = manifest.expect("verified");
    if manifest.world_model_polish.is_some() {
        progress.say(&format!("{} already holds the polished world model", best.display()));
        return Ok(None);
    }
    if let Some(w) = weights {
        wm.component_weights = w;
        recon.component_weights = w;
    }
    let w = &profile.wm;
    let t0 = std::time::Instant::now();
    let mut phases = Vec::new();
    let mut policy = MlpController::new(actor.clone());
    for (k, ph) in w.polish.iter().enumerate() {
        let (replay, epochs, minibatches) = ph.schedule(w);
        let cfg = PolishConfig {
            iterations: ph.iterations,
            envs: profile.run.num_envs,
            steps: profile.ppo.steps_per_env,
            noise: ph.action_noise,
            seed: profile.run.seed ^ 0x9011_5400 ^ k as u64,
            replay,
            epochs,
            minibatches,
            lr_start: ph.lr_start,
            lr_end: ph.lr_end,
            restart_every: ph.restart_every,
            average_last: ph.average_last,
            weights_from_first_rollout: false,
        };
        progress.say(&format!(
            "world-model polish, phase {}/{}: {} rollouts of the selected policy (iteration {}), action noise {}",
            k + 1,
            w.polish.len(),
            cfg.iterations,
            manifest.iteration.unwrap_or(0),
            cfg.noise
        ));
        progress.begin("polish rollouts", cfg.iterations, 0);
        let report = polish(&mut policy, model, &profile.env, &mut wm, &mut recon, &cfg, progress);
        progress.end();
        phases.push(cfg.record(&wm, &report));
    }
    // no wall time in the manifest: two runs of one seed and thread count write the same
    // manifest (issue 19); the person watching is told instead
    progress.say(&format!("world-model polish: {:.1} s", t0.elapsed().as_secs_f32()));
    let record = PolishRecord { phases, wall_s: None };
    dir.commit(BEST, |d| {
        write(&d.join("config.toml"), profile.to_toml().as_bytes())?;
        actor.save(&d.join("actor.safetensors"))?;
        wm.save(&d.join("world_model.safetensors"))?;
        recon.save(&d.join("recon_model.safetensors"))?;
        let m = Manifest {
            world_model_polish: Some(record),
            ..manifest.clone()
        };
        Ok((m, STAGE1_FILES.iter().map(|s| s.to_string()).collect()))
    })?;
    let opts = WmEvalOptions {
        envs: profile.run.num_envs,
        ..WmEvalOptions::default()
    };
    let stage1 = Stage1::load(&best, Verify::Manifest)?;
    let (report, _) = evaluate_world_models(&stage1, model, &opts);
    progress.say(&report.table());
    report.write(&best.join("wm_eval.json"))?;
    Ok(Some(report))
}

/// `train-wm`: the substate models of a Stage-1 directory trained further (or, with
/// `fresh`, new ones of the same shape from `seed`, so two recipes can be compared on the
/// same frozen policy) on fresh rollouts of its frozen base policy.
#[derive(Clone, Debug)]
pub struct RetrainOptions {
    /// The Stage-1 directory (left as it is).
    pub stage1: PathBuf,
    /// The new checkpoint directory.
    pub out: PathBuf,
    /// The phase: rollouts, robots, noise, schedule. `steps` is taken from the run's profile
    /// when 0; `lr_start` from the model and `lr_end` from `lr_start` when not finite.
    pub polish: PolishConfig,
    /// Weight the loss by 1 / variance: the run's statistics if it kept them, else those of
    /// the first rollout.
    pub balance: bool,
    /// New models instead of the trained ones.
    pub fresh: bool,
    /// With `fresh`: give them an input normaliser.
    pub normalize_input: bool,
}

/// Runs [`RetrainOptions`] and writes the new checkpoint (actor and config copied, both
/// models updated, a manifest recording the phase).
pub fn retrain_world_models(opts: &RetrainOptions, progress: &mut dyn Progress) -> Result<PathBuf, TrainError> {
    let flag = |f: &str, why: &str| Err(TrainError::config("train-wm", f, why));
    if opts.normalize_input && !opts.fresh {
        return flag(
            "--normalize-input",
            "needs --fresh: a trained model cannot take an input normaliser",
        );
    }
    if opts.out == opts.stage1 {
        return flag(
            "--out",
            "must differ from --run: the Stage-1 checkpoint stays as it was",
        );
    }
    let Stage1 {
        profile,
        actor,
        world_model: mut wm,
        mut recon,
        ..
    } = Stage1::load(&opts.stage1, Verify::Manifest)?;
    let mut cfg = opts.polish.clone();
    if opts.fresh {
        let new = |h: usize, s: u64| {
            let m = WorldModel::init(POLICY_OBS, ACTIONS, &[512, 256, 128], h, cfg.seed ^ s);
            WorldModelTrainer::new(if opts.normalize_input {
                m.with_input_normalization()
            } else {
                m
            })
        };
        (wm, recon) = (new(wm.model.horizon(), 0x3A), new(1, 0x3B));
    }
    let stats_path = opts.stage1.join(BALANCE_FILE);
    if opts.balance && stats_path.is_file() {
        let text = std::fs::read_to_string(&stats_path).at(&stats_path)?;
        let s: SubstateStats = serde_json::from_str(&text)
            .map_err(|e| TrainError::run_dir(&stats_path, format!("not a substate-statistics file: {e}")))?;
        wm.component_weights = s.weights();
        recon.component_weights = s.weights();
    }
    if cfg.steps == 0 {
        cfg.steps = profile.ppo.steps_per_env;
    }
    if !cfg.lr_start.is_finite() {
        cfg.lr_start = wm.learning_rate;
    }
    if !cfg.lr_end.is_finite() {
        cfg.lr_end = cfg.lr_start;
    }
    cfg.weights_from_first_rollout = opts.balance && !stats_path.is_file();
    let model = RobotModel::load(&locowm_sim::default_urdf())?;
    progress.begin("polish rollouts", cfg.iterations, 0);
    let mut policy = MlpController::new(actor.clone());
    let report = polish(&mut policy, &model, &profile.env, &mut wm, &mut recon, &cfg, progress);
    progress.end();
    std::fs::create_dir_all(&opts.out).at(&opts.out)?;
    write(&opts.out.join("config.toml"), profile.to_toml().as_bytes())?;
    actor.save(&opts.out.join("actor.safetensors"))?;
    wm.save(&opts.out.join("world_model.safetensors"))?;
    recon.save(&opts.out.join("recon_model.safetensors"))?;
    let mut manifest = Manifest {
        method: Some("Base Policy".into()),
        stage1_run: Some(opts.stage1.display().to_string()),
        fresh_models: Some(opts.fresh),
        normalize_input: Some(opts.normalize_input),
        git_revision: Some(git_revision()),
        world_model_polish: Some(PolishRecord {
            phases: vec![cfg.record(&wm, &report)],
            wall_s: None,
        }),
        ..Manifest::default()
    };
    manifest.write(&opts.out, &STAGE1_FILES)?;
    Ok(opts.out.clone())
}
