//! `cargo xtask train-stage1`: PPO on the Go2-W simulator, with a run directory, CSV log,
//! atomic checkpoints with a sha256 manifest, and resume.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use locowm_eval::sim_env::SimEnv;
use locowm_nn::{DiagGaussian, MlpConfig, Rng, SeedableRng, atomic_write};
use locowm_ppo::{MlpActorCritic, OnPolicyRunner, PpoConfig, mix_seed};
use locowm_sim::{EnvConfig, Go2wVecEnv, RobotModel, default_urdf};
use locowm_wm::{SubstatePredictor, WorldModel, WorldModelTrainer, r_squared_pooled, recon_targets, rollout_targets};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::Flags;

/// `[run]` section of a training profile.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunConfig {
    num_envs: usize,
    iterations: u64,
    save_every: u64,
    seed: u64,
    #[serde(default = "hidden")]
    actor_hidden: Vec<usize>,
    #[serde(default = "hidden")]
    critic_hidden: Vec<usize>,
    #[serde(default = "one")]
    init_std: f32,
}

/// `[wm]` section: how the world model and the Recon model learn during Stage 1. The defaults
/// are the paper's: the plain masked MSE, 5 epochs × 4 minibatches on the current rollout.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct WmConfig {
    /// Weight each of the 9 substate components by 1 / its running variance (mean weight 1),
    /// so the raw acceleration does not drown the gravity and rate terms (docs/decisions.md).
    #[serde(default)]
    pub(crate) balance: bool,
    /// Normalise both models' input (observation ‖ action) by running statistics merged from
    /// every rollout they train on (docs/decisions.md, "World-model input normalisation").
    /// The reference has none.
    #[serde(default)]
    pub(crate) normalize_input: bool,
    /// Rollouts kept for training: 1 = the current rollout only (the paper).
    #[serde(default = "one_usize")]
    pub(crate) replay: usize,
    #[serde(default = "five")]
    pub(crate) epochs: usize,
    #[serde(default = "four")]
    pub(crate) minibatches: usize,
    /// After the last iteration, the selected policy's world model and Recon model train on
    /// rollouts of that frozen policy, phase after phase (none = off, the paper; needs
    /// `[select]`; docs/decisions.md, "World model polish inside Stage 1").
    #[serde(default)]
    pub(crate) polish: Vec<PolishPhase>,
}

/// One `[[wm.polish]]` phase: `iterations` fresh rollouts of the frozen selected policy.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PolishPhase {
    pub(crate) iterations: u64,
    /// Std of the Gaussian noise added to the policy's mean action (0 = mean actions).
    #[serde(default = "polish_noise")]
    pub(crate) action_noise: f32,
    /// Learning rate at the phase's first rollout …
    #[serde(default = "polish_lr")]
    pub(crate) lr_start: f32,
    /// … and at its last, linearly in between.
    #[serde(default = "polish_lr")]
    pub(crate) lr_end: f32,
    /// Rollouts kept as the training set in this phase (default: `wm.replay`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) replay: Option<usize>,
    /// Epochs over the training set per rollout in this phase (default: `wm.epochs`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) epochs: Option<usize>,
    /// Minibatches per epoch in this phase (default: `wm.minibatches`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) minibatches: Option<usize>,
    /// Start from a new environment every this many rollouts (default: one for the phase).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) restart_every: Option<u64>,
    /// End the phase with the weights averaged over its last this many rollouts (default: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) average_last: Option<u64>,
}

impl PolishPhase {
    /// (replay, epochs, minibatches) of this phase, the `[wm]` values where it sets none.
    pub(crate) fn schedule(&self, w: &WmConfig) -> (usize, usize, usize) {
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
pub(crate) struct SelectConfig {
    /// Target speeds of the validation drives, m/s (each a 2.5 s ramp, 15 s measured).
    #[serde(default)]
    pub(crate) speeds: Vec<f32>,
    /// Robots per speed.
    #[serde(default = "four")]
    pub(crate) trials: usize,
    /// Seed of the validation drives (the evaluation suites use seed 1).
    #[serde(default = "validation_seed")]
    pub(crate) seed: u64,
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

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct Profile {
    run: RunConfig,
    #[serde(default)]
    pub(crate) env: EnvConfig,
    #[serde(default)]
    pub(crate) ppo: PpoConfig,
    #[serde(default)]
    pub(crate) wm: WmConfig,
    #[serde(default)]
    pub(crate) select: SelectConfig,
}

pub(crate) fn load_profile(path: &Path) -> Result<Profile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let p: Profile = toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e))?;
    let origin = path.display().to_string();
    p.env.validate(&origin)?;
    p.ppo.validate(&origin)?;
    if p.run.num_envs == 0 || p.run.save_every == 0 {
        bail!("{origin}: run.num_envs and run.save_every must be at least 1");
    }
    if p.run.num_envs * p.ppo.steps_per_env < p.ppo.minibatches {
        bail!("{origin}: ppo.minibatches exceeds the rollout size");
    }
    let w = &p.wm;
    if !(1..=64).contains(&w.replay) {
        bail!("{origin}: wm.replay must be 1..=64 rollouts, got {}", w.replay);
    }
    if w.epochs == 0 || w.minibatches == 0 {
        bail!("{origin}: wm.epochs and wm.minibatches must be at least 1");
    }
    if p.run.num_envs * p.ppo.steps_per_env < w.minibatches {
        bail!("{origin}: wm.minibatches exceeds the rollout size");
    }
    for (k, ph) in w.polish.iter().enumerate() {
        let f = |name: &str| format!("{origin}: wm.polish[{k}].{name}");
        if ph.iterations == 0 {
            bail!("{} must be at least 1", f("iterations"));
        }
        if !(ph.action_noise.is_finite() && (0.0..=2.0).contains(&ph.action_noise)) {
            bail!("{} must be in [0, 2], got {}", f("action_noise"), ph.action_noise);
        }
        for (name, v) in [("lr_start", ph.lr_start), ("lr_end", ph.lr_end)] {
            if !(v.is_finite() && v > 0.0 && v <= 1e-2) {
                bail!("{} must be in (0, 0.01], got {v}", f(name));
            }
        }
        if ph.restart_every == Some(0) {
            bail!("{} must be at least 1 rollout", f("restart_every"));
        }
        if ph.average_last.is_some_and(|k| k == 0 || k > ph.iterations) {
            bail!(
                "{} must be 1..={} (the phase's rollouts)",
                f("average_last"),
                ph.iterations
            );
        }
        let (replay, epochs, minibatches) = ph.schedule(w);
        if !(1..=64).contains(&replay) {
            bail!("{} must be 1..=64 rollouts, got {replay}", f("replay"));
        }
        if epochs == 0 {
            bail!("{} must be at least 1", f("epochs"));
        }
        if minibatches == 0 || p.run.num_envs * p.ppo.steps_per_env < minibatches {
            bail!(
                "{} must be 1..={} (the rollout size), got {minibatches}",
                f("minibatches"),
                p.run.num_envs * p.ppo.steps_per_env
            );
        }
    }
    if !w.polish.is_empty() && p.select.speeds.is_empty() {
        bail!("{origin}: wm.polish needs [select]: the polish trains the selected policy's models");
    }
    let sel = &p.select;
    if let Some(v) = sel
        .speeds
        .iter()
        .find(|v| !(v.is_finite() && v.abs() <= 3.0 && **v != 0.0))
    {
        bail!("{origin}: select.speeds: {v} is not a speed in [−3, 3] m/s other than 0");
    }
    if !sel.speeds.is_empty() && !(1..=256).contains(&sel.trials) {
        bail!("{origin}: select.trials must be 1..=256, got {}", sel.trials);
    }
    Ok(p)
}

/// A Stage-1 run (or checkpoint) directory: its training profile, base policy and the two
/// substate models, width-checked.
pub(crate) struct Stage1 {
    pub(crate) profile: Profile,
    pub(crate) actor: locowm_nn::Mlp,
    pub(crate) world_model: WorldModelTrainer,
    pub(crate) recon: WorldModelTrainer,
}

pub(crate) fn load_stage1(dir: &Path) -> Result<Stage1> {
    let profile = load_profile(&dir.join("config.toml"))?;
    let (actor, world_model, recon) = load_stage1_models(dir)?;
    Ok(Stage1 {
        profile,
        actor,
        world_model,
        recon,
    })
}

/// The base policy and the two substate models of a Stage-1 directory, width-checked.
fn load_stage1_models(dir: &Path) -> Result<(locowm_nn::Mlp, WorldModelTrainer, WorldModelTrainer)> {
    let actor = locowm_nn::Mlp::load(&dir.join("actor.safetensors"))?;
    let (od, ad) = (locowm_sim::POLICY_OBS, locowm_sim::ACTIONS);
    if actor.input_dim() != od || actor.output_dim() != ad {
        bail!("{}: actor.safetensors: expected a {od}→{ad} network", dir.display());
    }
    let mut models = Vec::new();
    for f in ["world_model.safetensors", "recon_model.safetensors"] {
        let path = dir.join(f);
        let mut t = WorldModelTrainer::new(WorldModel::load(&path)?);
        t.load(&path)?;
        if t.model.obs_dim() != od || t.model.action_dim() != ad {
            bail!("{}: expected inputs {od} + {ad}", path.display());
        }
        models.push(t);
    }
    let recon = models.pop().expect("two models");
    let world_model = models.pop().expect("two models");
    Ok((actor, world_model, recon))
}

/// The files of a Stage-1 checkpoint directory that a manifest lists (the resume state aside).
pub(crate) const STAGE1_FILES: [&str; 5] = [
    "actor.safetensors",
    "world_model.safetensors",
    "world_model.adam.safetensors",
    "recon_model.safetensors",
    "recon_model.adam.safetensors",
];

/// `{file: sha256}` of `files` inside `dir`, for a manifest.
pub(crate) fn sha256_files(dir: &Path, files: &[&str]) -> Result<serde_json::Map<String, serde_json::Value>> {
    let mut m = serde_json::Map::new();
    for f in files {
        let path = dir.join(f);
        let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        m.insert(f.to_string(), sha256_hex(&bytes).into());
    }
    Ok(m)
}

pub(crate) fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Prints a line above the progress bar, or to stderr when the bar is hidden (no terminal).
pub(crate) fn say(bar: &indicatif::ProgressBar, m: String) {
    if bar.is_hidden() {
        eprintln!("{m}")
    } else {
        bar.println(m)
    }
}

/// The revision of the checkout when this process first asked (the run's start), so every
/// manifest of a run names the code that runs, not whatever was committed since.
fn git_revision() -> String {
    static REVISION: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    REVISION
        .get_or_init(|| {
            std::process::Command::new("git")
                .args(["rev-parse", "HEAD"])
                .output()
                .ok()
                .filter(|o| o.status.success())
                .map(|o| {
                    let rev = String::from_utf8_lossy(&o.stdout).trim().to_string();
                    // tracked files changed since that commit: say so
                    let dirty = std::process::Command::new("git")
                        .args(["status", "--porcelain", "--untracked-files=no"])
                        .output()
                        .ok()
                        .is_some_and(|s| s.status.success() && !s.stdout.is_empty());
                    if dirty { format!("{rev}-dirty") } else { rev }
                })
                .unwrap_or_else(|| "unknown".into())
        })
        .clone()
}

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let config = PathBuf::from(
        flags
            .value("--config")?
            .unwrap_or_else(|| "configs/stage1-quick.toml".into()),
    );
    let out = flags.value("--out")?.map(PathBuf::from);
    let resume = flags.switch("--resume");
    let iterations: Option<u64> = flags.parsed("--iterations")?;
    flags.finish()?;
    let mut profile = load_profile(&config)?;
    if let Some(n) = iterations {
        profile.run.iterations = n;
    }
    let out = out.unwrap_or_else(|| {
        PathBuf::from("runs").join(
            config
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default(),
        )
    });
    let ckpt = out.join("checkpoint.safetensors");
    if resume && !ckpt.exists() {
        bail!("--resume: no checkpoint at {}", ckpt.display());
    }
    if !resume && ckpt.exists() {
        bail!(
            "{} already holds a run; pass --resume to continue it or choose another --out",
            out.display()
        );
    }
    if resume {
        // before anything in the run directory is rewritten
        for f in ["world_model.safetensors", "recon_model.safetensors"] {
            let p = out.join(f);
            let has = WorldModel::load(&p)?.input_normalizer().is_some();
            if has != profile.wm.normalize_input {
                bail!(
                    "{}: input_norm: the file {} an input normaliser but {} has wm.normalize_input = {}",
                    p.display(),
                    if has { "has" } else { "has no" },
                    config.display(),
                    profile.wm.normalize_input
                );
            }
        }
    }
    std::fs::create_dir_all(&out)?;
    atomic_write(&out.join("config.toml"), toml::to_string(&profile)?.as_bytes())?;
    let cmdline: Vec<String> = std::env::args().collect();
    let meta = serde_json::json!({"git_revision": git_revision(), "command": cmdline, "resumed": resume});
    atomic_write(
        &out.join(if resume { "resume.json" } else { "run.json" }),
        serde_json::to_string_pretty(&meta)?.as_bytes(),
    )?;

    let model = RobotModel::load(&default_urdf())?;
    let env = SimEnv::new(Go2wVecEnv::new(
        profile.env.clone(),
        model.clone(),
        profile.run.num_envs,
    ));
    let critic_dim = env.inner.critic_dim();
    let mut rng = Rng::seed_from_u64(profile.run.seed ^ 0xAC);
    let mut actor = vec![262];
    actor.extend(&profile.run.actor_hidden);
    actor.push(16);
    let mut critic = vec![critic_dim];
    critic.extend(&profile.run.critic_hidden);
    critic.push(1);
    let ac = MlpActorCritic::new(
        &MlpConfig::new(&actor),
        &MlpConfig::new(&critic),
        DiagGaussian::with_std(16, profile.run.init_std),
        &mut rng,
    );
    let mut runner = OnPolicyRunner::new(env, ac, profile.ppo.clone(), profile.run.seed);
    // The world model (H = 5) and the Recon model (H = 1) learn from the same rollouts with
    // their own optimisers; they only read the stored numbers, so no gradient reaches PPO.
    let seed = profile.run.seed;
    let new_model = |h: usize, s: u64| {
        let m = WorldModel::init(262, 16, &[512, 256, 128], h, seed ^ s);
        WorldModelTrainer::new(if profile.wm.normalize_input {
            m.with_input_normalization()
        } else {
            m
        })
    };
    let (mut wm, mut recon) = (new_model(5, 0x3A), new_model(1, 0x3B));
    let (wm_path, recon_path) = (out.join("world_model.safetensors"), out.join("recon_model.safetensors"));
    if resume {
        runner.resume(&ckpt)?;
        wm.load(&wm_path)?;
        recon.load(&recon_path)?;
        eprintln!("resumed {} at iteration {}", ckpt.display(), runner.iteration);
    }
    let (n, steps) = (profile.run.num_envs, profile.ppo.steps_per_env);
    let mut recorded = vec![0.0f32; steps * n * 9];
    let mut pred: Vec<f32> = Vec::new();
    let wcfg = profile.wm.clone();
    let mut replay = Replay::new(wcfg.replay, steps * n, wm.model.horizon());
    let stats_path = out.join("wm_balance.json");
    let mut stats = if resume && stats_path.exists() {
        let text = std::fs::read_to_string(&stats_path)?;
        serde_json::from_str(&text)
            .with_context(|| format!("{}: not a substate-statistics file", stats_path.display()))?
    } else {
        SubstateStats::default()
    };
    let csv_path = out.join("log.csv");
    let val_path = out.join("validation.csv");
    if resume {
        // Rows written after the last checkpoint belong to iterations that will run again.
        truncate_log(&csv_path, runner.iteration)?;
        truncate_log(&val_path, runner.iteration)?;
    }
    let mut best = if resume { best_score(&out.join("best"))? } else { None };
    let mut csv = std::fs::OpenOptions::new().create(true).append(true).open(&csv_path)?;
    if csv.metadata()?.len() == 0 {
        writeln!(
            csv,
            "iteration,env_steps,mean_return,mean_length,episodes,value_loss,surrogate,entropy,kl,learning_rate,action_std,collect_s,learn_s,samples_per_s,nonfinite_resets,wm_loss,recon_loss,wm_r2_gravity_h5,recon_r2_gravity,wm_s"
        )?;
    }
    let bar = locowm_ppo::progress_bar(profile.run.iterations, runner.iteration);
    while runner.iteration < profile.run.iterations {
        let log = runner.iterate_with(|t, info| {
            recorded[t * n * 9..(t + 1) * n * 9].copy_from_slice(&info.wm_target);
        });
        let t_wm = std::time::Instant::now();
        let st = &runner.storage;
        let batch = st.batch();
        let targets = rollout_targets(&recorded, &st.dones, n, 5);
        let recon_t = recon_targets(&recorded, n);
        // R² on this rollout before training on it: data the models have not seen.
        pred.resize(batch * 45, 0.0);
        wm.model.predict(&st.obs, &st.actions, batch, &mut pred);
        let r2_wm = r_squared_pooled(&pred, &targets, 4..5, 6..9);
        pred.resize(batch * 9, 0.0);
        recon.model.predict(&st.obs, &st.actions, batch, &mut pred);
        let r2_recon = r_squared_pooled(&pred, &recon_t, 0..1, 6..9);
        if wcfg.balance {
            stats.push_rows(&recorded);
            wm.component_weights = stats.weights();
            recon.component_weights = wm.component_weights;
        }
        wm.model.observe(&st.obs, &st.actions, batch);
        recon.model.observe(&st.obs, &st.actions, batch);
        replay.push(&st.obs, &st.actions, &targets, &recon_t);
        let m = replay.len();
        let (obs_r, act_r) = (&replay.obs[..m * OD], &replay.actions[..m * AD]);
        let mut wrng = Rng::seed_from_u64(mix_seed(seed ^ 0x77, runner.iteration));
        let wm_loss = wm.train(obs_r, act_r, &replay.wm, wcfg.epochs, wcfg.minibatches, &mut wrng);
        let recon_loss = recon.train(obs_r, act_r, &replay.recon, wcfg.epochs, wcfg.minibatches, &mut wrng);
        let wm_s = t_wm.elapsed().as_secs_f32();
        let u = &log.update;
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            log.iteration,
            log.env_steps,
            log.mean_return,
            log.mean_length,
            log.episodes,
            u.value_loss,
            u.surrogate,
            u.entropy,
            u.kl,
            u.learning_rate,
            u.action_std,
            log.collect_s,
            log.learn_s,
            log.samples_per_s,
            log.nonfinite_resets,
            wm_loss,
            recon_loss,
            r2_wm,
            r2_recon,
            wm_s
        )?;
        bar.set_position(runner.iteration);
        bar.set_message(log.summary());
        if runner.iteration % profile.run.save_every == 0 || runner.iteration == profile.run.iterations {
            csv.flush()?;
            write_log_mcap(&csv_path, &out.join("log.mcap"))?;
            runner.save(&ckpt)?;
            runner.ac.actor.save(&out.join("actor.safetensors"))?;
            wm.save(&wm_path)?;
            recon.save(&recon_path)?;
            if wcfg.balance {
                atomic_write(&stats_path, serde_json::to_string(&stats)?.as_bytes())?;
            }
            let mut names = vec!["checkpoint.safetensors", "checkpoint.env", "checkpoint.episodes.json"];
            names.extend(STAGE1_FILES);
            let files = sha256_files(&out, &names)?;
            let manifest = serde_json::json!({
                "iteration": runner.iteration, "env_steps": runner.env_steps, "sha256": files,
                "actor": actor, "critic": critic, "git_revision": git_revision(),
            });
            atomic_write(
                &out.join("manifest.json"),
                serde_json::to_string_pretty(&manifest)?.as_bytes(),
            )?;
            let say = |m: String| crate::train::say(&bar, m);
            say(format!(
                "iteration {}: mean return {:.3}, length {:.0}; world model loss {wm_loss:.5}, held-out R² of \
                 5-step gravity {r2_wm:.3}; Recon R² {r2_recon:.3}",
                runner.iteration, log.mean_return, log.mean_length
            ));
            say(log.term_table());
            if !profile.select.speeds.is_empty() {
                let v = validate(&runner.ac.actor, &model, &profile.select)?;
                append_validation(&val_path, runner.iteration, &v)?;
                let better = v.falls == 0 && v.score.is_finite() && best.is_none_or(|b| v.score < b);
                say(format!(
                    "validation (flat, speeds {:?}): tracking RMS {:.3} m/s, {} fall(s){}",
                    profile.select.speeds,
                    v.score,
                    v.falls,
                    if better { " — new best, written to best/" } else { "" }
                ));
                if better {
                    export_best(&out, &profile, &runner, &wm, &recon, &actor, &critic, &v)?;
                    best = Some(v.score);
                }
            }
        }
    }
    bar.finish();
    if !profile.wm.polish.is_empty() {
        polish_best(&out, &profile, wcfg.balance.then(|| stats.weights()))?;
    }
    eprintln!(
        "done: {} iterations, {} env steps; checkpoint {}",
        runner.iteration,
        runner.env_steps,
        ckpt.display()
    );
    Ok(())
}

/// Running mean and variance of the 9 substate components (Welford), for the balanced loss.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct SubstateStats {
    count: f64,
    mean: [f64; 9],
    m2: [f64; 9],
}

impl SubstateStats {
    /// Adds every 9-value row of `rows`.
    pub(crate) fn push_rows(&mut self, rows: &[f32]) {
        for r in rows.chunks_exact(9) {
            self.count += 1.0;
            for (c, &x) in r.iter().enumerate() {
                let x = x as f64;
                let d = x - self.mean[c];
                self.mean[c] += d / self.count;
                self.m2[c] += d * (x - self.mean[c]);
            }
        }
    }

    /// `1 / var` per component (population variance), scaled to mean 1; all 1 before data.
    pub(crate) fn weights(&self) -> [f32; 9] {
        if self.count == 0.0 {
            return [1.0; 9];
        }
        let inv: [f64; 9] = std::array::from_fn(|c| 1.0 / (self.m2[c] / self.count).max(1e-8));
        let m = inv.iter().sum::<f64>() / 9.0;
        std::array::from_fn(|c| (inv[c] / m) as f32)
    }
}

/// Policy observation and action widths (what the replay stores per sample).
pub(crate) const OD: usize = locowm_sim::POLICY_OBS;
pub(crate) const AD: usize = locowm_sim::ACTIONS;

/// The last `slots` rollouts of observations, actions and both models' targets, in
/// preallocated rings (filled in order, so the first `len()` samples are the valid ones).
pub(crate) struct Replay {
    slots: usize,
    per: usize,
    filled: usize,
    next: usize,
    pub(crate) obs: Vec<f32>,
    pub(crate) actions: Vec<f32>,
    pub(crate) wm: locowm_wm::RolloutTargets,
    pub(crate) recon: locowm_wm::RolloutTargets,
}

impl Replay {
    pub(crate) fn new(slots: usize, per: usize, horizon: usize) -> Self {
        let m = slots * per;
        let t = |h: usize| locowm_wm::RolloutTargets {
            horizon: h,
            targets: vec![0.0; m * h * 9],
            mask: vec![false; m * h],
        };
        Self {
            slots,
            per,
            filled: 0,
            next: 0,
            obs: vec![0.0; m * OD],
            actions: vec![0.0; m * AD],
            wm: t(horizon),
            recon: t(1),
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.filled * self.per
    }

    pub(crate) fn push(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        wm: &locowm_wm::RolloutTargets,
        recon: &locowm_wm::RolloutTargets,
    ) {
        let (k, p) = (self.next, self.per);
        self.obs[k * p * OD..(k + 1) * p * OD].copy_from_slice(&obs[..p * OD]);
        self.actions[k * p * AD..(k + 1) * p * AD].copy_from_slice(&actions[..p * AD]);
        for (dst, src) in [(&mut self.wm, wm), (&mut self.recon, recon)] {
            let h = dst.horizon;
            dst.targets[k * p * h * 9..(k + 1) * p * h * 9].copy_from_slice(&src.targets);
            dst.mask[k * p * h..(k + 1) * p * h].copy_from_slice(&src.mask);
        }
        self.next = (k + 1) % self.slots;
        self.filled = (self.filled + 1).min(self.slots);
    }
}

/// Result of one validation pass of a base policy.
struct Validation {
    /// Mean tracking RMS over all drives, m/s.
    score: f32,
    falls: usize,
    /// Mean tracking RMS per speed.
    per_speed: Vec<f32>,
}

/// Flat-ground drives at each `select.speeds` with the actor's mean action.
fn validate(actor: &locowm_nn::Mlp, model: &RobotModel, sel: &SelectConfig) -> Result<Validation> {
    let mut ctl = locowm_adapter::MlpController::new(actor.clone());
    let (mut all, mut per_speed, mut falls) = (Vec::new(), Vec::new(), 0);
    for &speed in &sel.speeds {
        let opts = locowm_eval::protocol::EvalOptions {
            trials: sel.trials,
            seed: sel.seed,
            speed,
            ramp_s: 2.5,
        };
        let trials = locowm_eval::protocol::run_flat(&mut ctl, model.clone(), &opts, &mut |_, _| {})
            .map_err(|e| anyhow::anyhow!("validation: {e}"))?;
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

fn append_validation(path: &Path, iteration: u64, v: &Validation) -> Result<()> {
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path)?;
    if f.metadata()?.len() == 0 {
        let cols: Vec<String> = (0..v.per_speed.len()).map(|k| format!("e_track_speed{k}")).collect();
        writeln!(f, "iteration,e_track_mean,falls,{}", cols.join(","))?;
    }
    let cols: Vec<String> = v.per_speed.iter().map(|e| e.to_string()).collect();
    writeln!(f, "{iteration},{},{},{}", v.score, v.falls, cols.join(","))?;
    Ok(())
}

/// The validation score recorded in `dir/manifest.json`, if a best export exists.
fn best_score(dir: &Path) -> Result<Option<f32>> {
    let path = dir.join("manifest.json");
    if !path.exists() {
        return Ok(None);
    }
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path)?)
        .with_context(|| format!("{}: not JSON", path.display()))?;
    let s = v
        .pointer("/selection/e_track_mean")
        .and_then(|x| x.as_f64())
        .with_context(|| format!("{}: field selection.e_track_mean missing", path.display()))?;
    Ok(Some(s as f32))
}

/// Writes the current actor and both substate models as a Stage-1 checkpoint directory
/// `out/best/` (config, sha256 manifest with the selection figures). The set is written to
/// `best.new/` first and swapped in by renames, so a crash never leaves a mixed `best/`.
#[allow(clippy::too_many_arguments)]
fn export_best(
    out: &Path,
    profile: &Profile,
    runner: &OnPolicyRunner<SimEnv, MlpActorCritic>,
    wm: &WorldModelTrainer,
    recon: &WorldModelTrainer,
    actor: &[usize],
    critic: &[usize],
    v: &Validation,
) -> Result<()> {
    let (dir, old) = (out.join("best.new"), out.join("best.old"));
    for d in [&dir, &old] {
        if d.exists() {
            std::fs::remove_dir_all(d)?;
        }
    }
    std::fs::create_dir_all(&dir)?;
    atomic_write(&dir.join("config.toml"), toml::to_string(profile)?.as_bytes())?;
    runner.ac.actor.save(&dir.join("actor.safetensors"))?;
    wm.save(&dir.join("world_model.safetensors"))?;
    recon.save(&dir.join("recon_model.safetensors"))?;
    let files = sha256_files(&dir, &STAGE1_FILES)?;
    let manifest = serde_json::json!({
        "iteration": runner.iteration, "env_steps": runner.env_steps, "sha256": files,
        "actor": actor, "critic": critic, "git_revision": git_revision(),
        "selection": {"rule": "lowest mean flat-ground tracking RMS over select.speeds with no fall, checked at every checkpoint",
                      "speeds": profile.select.speeds, "trials": profile.select.trials, "seed": profile.select.seed,
                      "e_track_mean": v.score, "e_track_per_speed": v.per_speed},
    });
    atomic_write(
        &dir.join("manifest.json"),
        serde_json::to_string_pretty(&manifest)?.as_bytes(),
    )?;
    swap_in_best(out)
}

/// Replaces `out/best/` by the complete set in `out/best.new/`, by renames.
fn swap_in_best(out: &Path) -> Result<()> {
    let (dir, old, fin) = (out.join("best.new"), out.join("best.old"), out.join("best"));
    if fin.exists() {
        std::fs::rename(&fin, &old)?;
    }
    std::fs::rename(&dir, &fin)?;
    if old.exists() {
        std::fs::remove_dir_all(&old)?;
    }
    Ok(())
}

/// The world-model polish of `out/best/` (`[[wm.polish]]`): the selected policy's models
/// trained further on rollouts of that frozen policy, phase after phase, written to `best.new/` and
/// swapped in, then measured by `eval-wm` on held-out rollouts. A `best/` whose manifest
/// already records a polish is left as it is, so `--resume` after the phase does nothing
/// more; a polish interrupted before its swap starts again from the unpolished `best/`.
fn polish_best(out: &Path, profile: &Profile, weights: Option<[f32; 9]>) -> Result<()> {
    let best = out.join("best");
    let manifest_path = best.join("manifest.json");
    if !manifest_path.exists() {
        eprintln!(
            "world-model polish skipped: no {} (no checkpoint passed the validation without a fall)",
            best.display()
        );
        return Ok(());
    }
    let text = std::fs::read_to_string(&manifest_path)
        .with_context(|| format!("wm.polish: reading {}", manifest_path.display()))?;
    let mut manifest: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: not JSON", manifest_path.display()))?;
    if manifest.get("world_model_polish").is_some() {
        eprintln!("{} already holds the polished world model", best.display());
        return Ok(());
    }
    // best/ may hold the profile as it was when it was exported; the polished set carries the
    // run's profile (with the phases that produced it)
    let (actor, mut wm, mut recon) = load_stage1_models(&best)?;
    if let Some(w) = weights {
        wm.component_weights = w;
        recon.component_weights = w;
    }
    let w = &profile.wm;
    let t0 = std::time::Instant::now();
    let mut phases = Vec::new();
    for (k, ph) in w.polish.iter().enumerate() {
        let (replay, epochs, minibatches) = ph.schedule(w);
        let cfg = crate::train_wm::PolishConfig {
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
        eprintln!(
            "world-model polish, phase {}/{}: {} rollouts of the selected policy (iteration {}), action noise {}",
            k + 1,
            w.polish.len(),
            cfg.iterations,
            manifest["iteration"],
            cfg.noise
        );
        let bar = locowm_ppo::progress_bar(cfg.iterations, 0);
        let report = crate::train_wm::polish(
            &actor,
            &profile.env,
            &mut wm,
            &mut recon,
            &cfg,
            |m| say(&bar, m),
            |i| bar.set_position(i),
        )?;
        bar.finish();
        phases.push(cfg.describe(&wm, &report));
    }
    let dir = out.join("best.new");
    for d in [&dir, &out.join("best.old")] {
        if d.exists() {
            std::fs::remove_dir_all(d)?;
        }
    }
    std::fs::create_dir_all(&dir)?;
    atomic_write(&dir.join("config.toml"), toml::to_string(profile)?.as_bytes())?;
    atomic_write(
        &dir.join("actor.safetensors"),
        &std::fs::read(best.join("actor.safetensors"))?,
    )?;
    wm.save(&dir.join("world_model.safetensors"))?;
    recon.save(&dir.join("recon_model.safetensors"))?;
    manifest["world_model_polish"] = serde_json::json!({"phases": phases, "wall_s": t0.elapsed().as_secs_f32()});
    manifest["sha256"] = sha256_files(&dir, &STAGE1_FILES)?.into();
    atomic_write(
        &dir.join("manifest.json"),
        serde_json::to_string_pretty(&manifest)?.as_bytes(),
    )?;
    swap_in_best(out)?;
    let envs = profile.run.num_envs.to_string();
    crate::wm_eval::run(&["--run".into(), best.display().to_string(), "--envs".into(), envs])
}

/// Keeps the CSV header and the rows of iterations `1..=iteration`; written atomically.
fn truncate_log(csv_path: &Path, iteration: u64) -> Result<()> {
    let Ok(text) = std::fs::read_to_string(csv_path) else {
        return Ok(());
    };
    let mut kept = String::new();
    for (k, line) in text.lines().enumerate() {
        let it: Option<u64> = line.split(',').next().and_then(|f| f.parse().ok());
        if k == 0 || it.is_some_and(|i| i <= iteration) {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    atomic_write(csv_path, kept.as_bytes())?;
    Ok(())
}

/// Re-exports the whole CSV training log as MCAP (topic `/locowm/train`, one JSON message per
/// iteration, log time = iteration seconds), so Foxglove and the Python `mcap` reader can plot
/// it. Regenerated from the CSV at each checkpoint, which keeps it consistent across resumes.
pub(crate) fn write_log_mcap(csv_path: &Path, out: &Path) -> Result<usize> {
    let text = std::fs::read_to_string(csv_path).with_context(|| format!("reading {}", csv_path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .with_context(|| format!("{}: empty log", csv_path.display()))?
        .split(',')
        .collect();
    let props: serde_json::Map<String, serde_json::Value> = header
        .iter()
        .map(|h| (h.to_string(), serde_json::json!({"type": "number"})))
        .collect();
    let schema = serde_json::json!({"title": "locowm.TrainIteration", "type": "object", "properties": props});
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new().compression(None).create(&mut buf)?;
    let sid = w.add_schema("locowm.TrainIteration", "jsonschema", schema.to_string().as_bytes())?;
    let cid = w.add_channel(sid, "/locowm/train", "json", &std::collections::BTreeMap::new())?;
    let mut n = 0;
    for (row, line) in lines.enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        if fields.len() != header.len() {
            bail!(
                "{}: row {}: {} fields, header has {}",
                csv_path.display(),
                row + 2,
                fields.len(),
                header.len()
            );
        }
        let mut msg = serde_json::Map::new();
        for (h, f) in header.iter().zip(&fields) {
            let v: f64 = f
                .parse()
                .with_context(|| format!("{}: row {}: field {h}: not a number", csv_path.display(), row + 2))?;
            msg.insert(h.to_string(), serde_json::json!(v));
        }
        let it = msg
            .get("iteration")
            .and_then(|v| v.as_f64())
            .unwrap_or(row as f64 + 1.0);
        let ns = (it * 1e9) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: row as u32,
                log_time: ns,
                publish_time: ns,
            },
            serde_json::Value::Object(msg).to_string().as_bytes(),
        )?;
        n += 1;
    }
    w.finish()?;
    drop(w);
    atomic_write(out, buf.get_ref())?;
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The smoke profile learns: the mean return of the last five iterations beats the first
    /// five, and an interrupted run resumes to the same iteration count.
    #[test]
    fn smoke_profile_return_rises() {
        let dir = std::env::temp_dir().join(format!("locowm-smoke-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let cfg = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/stage1-smoke.toml");
        let args = |extra: &[&str]| {
            let mut a: Vec<String> = ["--config", cfg, "--out", dir.to_str().unwrap()]
                .iter()
                .map(|s| s.to_string())
                .collect();
            a.extend(extra.iter().map(|s| s.to_string()));
            a
        };
        run(&args(&["--iterations", "40"])).unwrap();
        run(&args(&["--resume"])).unwrap();
        let text = std::fs::read_to_string(dir.join("log.csv")).unwrap();
        let returns: Vec<f32> = text
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
            .collect();
        assert_eq!(returns.len(), 60, "one row per iteration across the resume");
        // iterations before the first finished episode log NaN
        let finite: Vec<f32> = returns.iter().copied().filter(|r| r.is_finite()).collect();
        let first: f32 = finite[..5].iter().sum::<f32>() / 5.0;
        let last: f32 = finite[finite.len() - 5..].iter().sum::<f32>() / 5.0;
        assert!(
            last > first + 0.2,
            "mean return did not rise: first five {first}, last five {last}, all {returns:?}"
        );
        assert!(dir.join("log.mcap").exists() && dir.join("manifest.json").exists());
        // one validation row per checkpoint (20, 40, then 60 after the resume), and a best/
        // export that loads as a Stage-1 checkpoint and names its selection
        let val = std::fs::read_to_string(dir.join("validation.csv")).unwrap();
        let its: Vec<&str> = val.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect();
        assert_eq!(its, ["20", "40", "60"], "{val}");
        let best = load_stage1(&dir.join("best")).unwrap();
        assert_eq!(best.world_model.model.horizon(), 5);
        let score = best_score(&dir.join("best")).unwrap().unwrap();
        assert!(score.is_finite() && score >= 0.0);
        assert!(dir.join("wm_balance.json").exists());
        // the world-model polish ran on best/ and was measured
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("best/manifest.json")).unwrap()).unwrap();
        let phases = &m["world_model_polish"]["phases"];
        assert_eq!(phases[0]["iterations"], 3, "{m}");
        assert_eq!(phases[1]["iterations"], 2, "{m}");
        assert_eq!(phases[1]["action_noise"], 0.0, "{m}");
        assert!(phases[1]["held_out_r2_last50"]["wm_gravity_h5"].is_number(), "{m}");
        assert!(dir.join("best/wm_eval.json").exists());
        // the input normaliser merged every training rollout (60 × 16 × 24 samples) and the
        // polish's (5 × 16 × 24)
        let best = load_stage1(&dir.join("best")).unwrap();
        let norm = best
            .world_model
            .model
            .input_normalizer()
            .expect("normalize_input = true");
        let it = m["iteration"].as_u64().expect("best/manifest.json names its iteration");
        assert_eq!(norm.count, (it + 5) * 16 * 24, "{m}");
        // resuming with a profile that disagrees with the files is an error naming them
        let other = dir.join("no-norm.toml");
        let text = std::fs::read_to_string(cfg)
            .unwrap()
            .replace("normalize_input = true", "normalize_input = false");
        std::fs::write(&other, text).unwrap();
        let e = format!(
            "{:#}",
            run(&[
                "--config".into(),
                other.display().to_string(),
                "--out".into(),
                dir.display().to_string(),
                "--resume".into(),
                "--iterations".into(),
                "61".into()
            ])
            .unwrap_err()
        );
        assert!(e.contains("input_norm") && e.contains("world_model.safetensors"), "{e}");
        let kept = std::fs::read_to_string(dir.join("config.toml")).unwrap();
        assert!(
            kept.contains("normalize_input = true"),
            "a refused resume rewrote config.toml: {kept}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn resume_truncates_the_log_and_mcap_mirrors_it() {
        let dir = std::env::temp_dir().join(format!("locowm-trainlog-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let csv = dir.join("log.csv");
        std::fs::write(&csv, "iteration,mean_return\n1,0.5\n2,0.75\n3,1.5\n").unwrap();
        truncate_log(&csv, 2).unwrap();
        assert_eq!(
            std::fs::read_to_string(&csv).unwrap(),
            "iteration,mean_return\n1,0.5\n2,0.75\n"
        );
        let mcap_path = dir.join("log.mcap");
        assert_eq!(write_log_mcap(&csv, &mcap_path).unwrap(), 2);
        let bytes = std::fs::read(&mcap_path).unwrap();
        let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .collect::<Result<Vec<_>, _>>()
            .unwrap();
        assert_eq!(msgs.len(), 2);
        assert_eq!(msgs[1].channel.topic, "/locowm/train");
        assert_eq!(msgs[1].log_time, 2_000_000_000);
        let v: serde_json::Value = serde_json::from_slice(&msgs[1].data).unwrap();
        assert_eq!(v["mean_return"], 0.75);
        std::fs::write(&csv, "iteration,mean_return\n1,abc\n").unwrap();
        let e = write_log_mcap(&csv, &mcap_path).unwrap_err().to_string();
        assert!(e.contains("mean_return"), "{e}");
    }

    #[test]
    fn substate_stats_weights_by_hand_and_in_chunks() {
        // component 0 alternates ±1 (var 1), component 1 ±2 (var 4), the rest 3 ± 1 (var 1)
        let mut rows = Vec::new();
        for k in 0..6 {
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            rows.extend([
                s,
                2.0 * s,
                3.0 + s,
                3.0 + s,
                3.0 + s,
                3.0 + s,
                3.0 + s,
                3.0 + s,
                3.0 + s,
            ]);
        }
        let mut all = SubstateStats::default();
        all.push_rows(&rows);
        let mut parts = SubstateStats::default();
        parts.push_rows(&rows[..9]);
        parts.push_rows(&rows[9..]);
        let (a, b) = (all.weights(), parts.weights());
        let m = 8.25 / 9.0; // mean of 1/var = [1, 0.25, 1 × 7]
        assert!((a[0] - 1.0 / m).abs() < 1e-5 && (a[1] - 0.25 / m).abs() < 1e-5, "{a:?}");
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-6));
        // it survives the JSON round trip the run directory uses
        let back: SubstateStats = serde_json::from_str(&serde_json::to_string(&all).unwrap()).unwrap();
        assert_eq!(back, all);
    }

    #[test]
    fn replay_keeps_the_last_rollouts() {
        let per = 3;
        let mut r = Replay::new(2, per, 1);
        let rollout = |v: f32| {
            let t = locowm_wm::RolloutTargets {
                horizon: 1,
                targets: vec![v; per * 9],
                mask: vec![true; per],
            };
            (vec![v; per * 262], vec![v; per * 16], t)
        };
        let (o, a, t) = rollout(1.0);
        r.push(&o, &a, &t, &t);
        assert_eq!(r.len(), per);
        let (o, a, t) = rollout(2.0);
        r.push(&o, &a, &t, &t);
        let (o, a, t) = rollout(3.0);
        r.push(&o, &a, &t, &t); // overwrites the oldest (1.0)
        assert_eq!(r.len(), 2 * per);
        let mut seen: Vec<f32> = r.obs[..r.len() * 262].iter().step_by(262).copied().collect();
        seen.dedup();
        assert_eq!(seen, vec![3.0, 2.0]);
        assert!(r.wm.targets.iter().all(|&v| v == 2.0 || v == 3.0) && r.recon.mask.iter().all(|&m| m));
    }

    #[test]
    fn bad_wm_and_select_sections_name_the_field() {
        let dir = std::env::temp_dir().join(format!("locowm-profile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let base = "[run]\nnum_envs = 4\niterations = 1\nsave_every = 1\nseed = 0\n";
        let check = |extra: &str, want: &str| {
            let p = dir.join("p.toml");
            std::fs::write(&p, format!("{base}{extra}")).unwrap();
            let e = format!("{:#}", load_profile(&p).unwrap_err());
            assert!(e.contains(want) && e.contains("p.toml"), "{extra:?}: {e}");
        };
        check("[wm]\nreplay = 0\n", "wm.replay");
        check("[wm]\nepochs = 0\n", "wm.epochs");
        check("[wm]\nbalanced = true\n", "balanced");
        check("[wm]\nnormalize_input = 1\n", "expected a boolean");
        check("[select]\nspeeds = [1.0, 0.0]\n", "select.speeds");
        check("[select]\nspeeds = [1.0]\ntrials = 0\n", "select.trials");
        check("[[wm.polish]]\niterations = 5\n", "wm.polish needs [select]");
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
        let p = dir.join("ok.toml");
        std::fs::write(&p, format!("{base}[wm]\nbalance = true\nreplay = 4\n")).unwrap();
        let prof = load_profile(&p).unwrap();
        assert!(prof.wm.balance && prof.wm.replay == 4 && prof.wm.epochs == 5 && prof.select.speeds.is_empty());
        assert!(!prof.wm.normalize_input, "the reference has no input normalisation");
        assert!(prof.wm.polish.is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
