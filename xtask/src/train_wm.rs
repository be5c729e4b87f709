//! `cargo xtask train-wm --run <dir> --out <dir> [--iterations N] [--envs N] [--action-noise STD]
//! [--seed S] [--balance] [--replay K] [--epochs E] [--minibatches M] [--lr-end LR]
//! [--restart-every K] [--average-last K] [--fresh [--normalize-input]]`: continues training a Stage-1 run's world model and Recon
//! model (or, with `--fresh`, new ones of the same shape, initialised from `--seed`, so two
//! recipes can be compared on the same frozen policy) on fresh rollouts of its *frozen* base
//! policy, acting with its mean action plus optional Gaussian noise. Stage 2 queries the world
//! model with mean actions, while Stage 1 trains it on the exploration-noised actions of a
//! policy that is still learning; this phase trains it on the distribution it will be used on
//! (docs/decisions.md, "World model polish"). Writes a new checkpoint directory: the actor and
//! config copied, both models updated, a sha256 manifest. `train-stage1` runs the same phase
//! on its selected policy when the profile has `[[wm.polish]]` phases.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use locowm_nn::{Parallelism, Rng, SeedableRng, atomic_write, standard_normal};
use locowm_ppo::mix_seed;
use locowm_sim::{Go2wVecEnv, RobotModel, default_urdf};
use locowm_wm::{SubstatePredictor, WorldModelTrainer, r_squared_pooled, recon_targets, rollout_targets};

use crate::Flags;

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let dir = PathBuf::from(flags.value("--run")?.context("--run <stage-1 run dir> is required")?);
    let out = PathBuf::from(
        flags
            .value("--out")?
            .context("--out <new checkpoint dir> is required")?,
    );
    let iterations: u64 = flags.parsed("--iterations")?.unwrap_or(300);
    let envs: usize = flags.parsed("--envs")?.unwrap_or(64);
    let noise: f32 = flags.parsed("--action-noise")?.unwrap_or(0.1);
    let seed: u64 = flags.parsed("--seed")?.unwrap_or(77);
    let balance = flags.switch("--balance");
    let replay: usize = flags.parsed("--replay")?.unwrap_or(1);
    let epochs: usize = flags.parsed("--epochs")?.unwrap_or(5);
    let minibatches: usize = flags.parsed("--minibatches")?.unwrap_or(4);
    let lr_end: Option<f32> = flags.parsed("--lr-end")?;
    let restart_every: Option<u64> = flags.parsed("--restart-every")?;
    let average_last: Option<u64> = flags.parsed("--average-last")?;
    let fresh = flags.switch("--fresh");
    let normalize = flags.switch("--normalize-input");
    flags.finish()?;
    if normalize && !fresh {
        bail!("--normalize-input needs --fresh: a trained model cannot take an input normaliser");
    }
    if envs == 0 || iterations == 0 || !(noise >= 0.0 && noise.is_finite()) {
        bail!("--envs and --iterations must be ≥ 1 and --action-noise a non-negative number");
    }
    if !(1..=64).contains(&replay) || epochs == 0 || minibatches == 0 {
        bail!("--replay must be 1..=64, --epochs and --minibatches at least 1");
    }
    if lr_end.is_some_and(|v| !(v.is_finite() && v > 0.0 && v <= 1e-2)) {
        bail!("--lr-end must be in (0, 0.01]");
    }
    if restart_every == Some(0) {
        bail!("--restart-every must be at least 1 rollout");
    }
    if average_last.is_some_and(|k| k == 0 || k > iterations) {
        bail!("--average-last must be 1..=--iterations rollouts");
    }
    if out == dir {
        bail!("--out must differ from --run: the Stage-1 checkpoint stays as it was");
    }
    let crate::train::Stage1 {
        profile,
        actor,
        world_model: mut wm,
        mut recon,
    } = crate::train::load_stage1(&dir)?;
    if fresh {
        let new = |h: usize, s: u64| {
            let m =
                locowm_wm::WorldModel::init(wm.model.obs_dim(), wm.model.action_dim(), &[512, 256, 128], h, seed ^ s);
            WorldModelTrainer::new(if normalize { m.with_input_normalization() } else { m })
        };
        (wm, recon) = (new(wm.model.horizon(), 0x3A), new(1, 0x3B));
    }
    if balance {
        // the run's running statistics if it kept them, else the first polish rollout's
        let stats = dir.join("wm_balance.json");
        if stats.exists() {
            let s: crate::train::SubstateStats = serde_json::from_str(&std::fs::read_to_string(&stats)?)
                .with_context(|| format!("{}: not a substate-statistics file", stats.display()))?;
            wm.component_weights = s.weights();
            recon.component_weights = s.weights();
        }
    }
    let cfg = PolishConfig {
        iterations,
        envs,
        steps: profile.ppo.steps_per_env,
        noise,
        seed,
        replay,
        epochs,
        minibatches,
        lr_start: wm.learning_rate,
        lr_end: lr_end.unwrap_or(wm.learning_rate),
        restart_every,
        average_last,
        weights_from_first_rollout: balance && !dir.join("wm_balance.json").exists(),
    };
    let bar = locowm_ppo::progress_bar(iterations, 0);
    let report = polish(
        &actor,
        &profile.env,
        &mut wm,
        &mut recon,
        &cfg,
        |m| crate::train::say(&bar, m),
        |i| bar.set_position(i),
    )?;
    bar.finish();
    std::fs::create_dir_all(&out)?;
    for f in ["actor.safetensors", "config.toml"] {
        atomic_write(&out.join(f), &std::fs::read(dir.join(f))?)?;
    }
    wm.save(&out.join("world_model.safetensors"))?;
    recon.save(&out.join("recon_model.safetensors"))?;
    let files = crate::train::sha256_files(&out, &crate::train::STAGE1_FILES)?;
    let manifest = serde_json::json!({
        "method": "Base Policy",
        "stage1_run": dir.display().to_string(),
        "fresh_models": fresh, "normalize_input": normalize,
        "world_model_polish": cfg.describe(&wm, &report),
        "sha256": files,
    });
    atomic_write(
        &out.join("manifest.json"),
        serde_json::to_string_pretty(&manifest)?.as_bytes(),
    )?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// Settings of one world-model polish phase.
pub(crate) struct PolishConfig {
    pub(crate) iterations: u64,
    pub(crate) envs: usize,
    pub(crate) steps: usize,
    /// Std of the Gaussian noise on the frozen policy's mean action.
    pub(crate) noise: f32,
    pub(crate) seed: u64,
    /// Rollouts kept as the training set.
    pub(crate) replay: usize,
    pub(crate) epochs: usize,
    pub(crate) minibatches: usize,
    /// Learning rate at the first rollout and at the last, linearly in between.
    pub(crate) lr_start: f32,
    pub(crate) lr_end: f32,
    /// Start from a new environment (curriculum, episodes, pushes all from scratch, a seed of
    /// its own) every this many rollouts; `None` keeps one environment for the whole phase.
    pub(crate) restart_every: Option<u64>,
    /// Finish with both models' weights averaged uniformly over the states after each of the
    /// phase's last this many rollouts (stochastic weight averaging); `None` keeps the last.
    pub(crate) average_last: Option<u64>,
    /// Set both models' component weights to 1 / variance of the first polish rollout.
    pub(crate) weights_from_first_rollout: bool,
}

/// Held-out R² over the last 50 polish rollouts, each measured before training on it.
pub(crate) struct PolishReport {
    pub(crate) wm_gravity_h5: f32,
    pub(crate) recon_gravity: f32,
}

impl PolishConfig {
    pub(crate) fn describe(&self, wm: &WorldModelTrainer, r: &PolishReport) -> serde_json::Value {
        serde_json::json!({"iterations": self.iterations, "envs": self.envs, "steps_per_env": self.steps,
            "action_noise": self.noise, "seed": self.seed, "replay": self.replay, "epochs": self.epochs,
            "minibatches": self.minibatches, "lr_start": self.lr_start, "lr_end": self.lr_end, "restart_every": self.restart_every,
            "average_last": self.average_last,
            "component_weights": wm.component_weights.to_vec(),
            "held_out_r2_last50": {"wm_gravity_h5": r.wm_gravity_h5, "recon_gravity": r.recon_gravity}})
    }
}

/// Trains `wm` and `recon` on `cfg.iterations` fresh rollouts of the frozen `actor` (mean
/// action + noise) in `env_cfg`'s environment, `cfg.replay` rollouts at a time, with the
/// learning rate going linearly from `cfg.lr_start` to `cfg.lr_end`, restarting the environment
/// every `cfg.restart_every` rollouts and averaging the weights over the last `cfg.average_last`
/// if set. The held-out figures are the unaveraged model's. The models only read
/// stored numbers, so the actor is untouched.
#[allow(clippy::too_many_arguments)]
pub(crate) fn polish(
    actor: &locowm_nn::Mlp,
    env_cfg: &locowm_sim::EnvConfig,
    wm: &mut WorldModelTrainer,
    recon: &mut WorldModelTrainer,
    cfg: &PolishConfig,
    mut say: impl FnMut(String),
    mut progress: impl FnMut(u64),
) -> Result<PolishReport> {
    let (envs, steps, seed) = (cfg.envs, cfg.steps, cfg.seed);
    let (od, ad) = (locowm_sim::POLICY_OBS, locowm_sim::ACTIONS);
    let robot = RobotModel::load(&default_urdf())?;
    let mut env = Go2wVecEnv::new(env_cfg.clone(), robot.clone(), envs);
    env.reset(seed);
    let n = steps * envs;
    let (mut obs, mut act) = (vec![0.0f32; n * od], vec![0.0f32; n * ad]);
    let (mut recorded, mut done) = (vec![0.0f32; n * 9], vec![false; n]);
    let h = wm.model.horizon();
    let mut pred = vec![0.0f32; n * h * 9];
    let mut replay = crate::train::Replay::new(cfg.replay, n, h);
    let mut ws = actor.workspace(envs);
    let mut rng = Rng::seed_from_u64(seed ^ 0xA11CE);
    let (mut r2_wm, mut r2_recon) = (Vec::new(), Vec::new());
    let (mut avg_wm, mut avg_recon) = (Vec::new(), Vec::new());
    for it in 0..cfg.iterations {
        if it > 0 && cfg.restart_every.is_some_and(|k| it % k == 0) {
            env = Go2wVecEnv::new(env_cfg.clone(), robot.clone(), envs);
            env.reset(mix_seed(seed ^ 0x5E5E7, it));
        }
        for t in 0..steps {
            let o = &mut obs[t * envs * od..(t + 1) * envs * od];
            o.copy_from_slice(env.observations().0);
            let a = &mut act[t * envs * ad..(t + 1) * envs * ad];
            a.copy_from_slice(actor.forward(o, envs, &mut ws, Parallelism::from_pool()));
            if cfg.noise > 0.0 {
                a.iter_mut().for_each(|v| *v += cfg.noise * standard_normal(&mut rng));
            }
            let out = env.step(a);
            recorded[t * envs * 9..(t + 1) * envs * 9].copy_from_slice(&out.info.wm_target);
            for e in 0..envs {
                done[t * envs + e] = out.terminated[e] || out.truncated[e];
            }
        }
        let targets = rollout_targets(&recorded, &done, envs, h);
        let rt = recon_targets(&recorded, envs);
        if cfg.weights_from_first_rollout && it == 0 {
            let mut stats = crate::train::SubstateStats::default();
            stats.push_rows(&recorded);
            let w = stats.weights();
            wm.component_weights = w;
            recon.component_weights = w;
            say(format!("component weights {w:.3?}"));
        }
        // held out: this rollout, before training on it
        wm.model.predict(&obs, &act, n, &mut pred);
        r2_wm.push(r_squared_pooled(&pred, &targets, h - 1..h, 6..9));
        recon.model.predict(&obs, &act, n, &mut pred[..n * 9]);
        r2_recon.push(r_squared_pooled(&pred[..n * 9], &rt, 0..1, 6..9));
        wm.model.observe(&obs, &act, n);
        recon.model.observe(&obs, &act, n);
        replay.push(&obs, &act, &targets, &rt);
        let frac = if cfg.iterations > 1 {
            it as f32 / (cfg.iterations - 1) as f32
        } else {
            1.0
        };
        wm.learning_rate = cfg.lr_start + (cfg.lr_end - cfg.lr_start) * frac;
        recon.learning_rate = wm.learning_rate;
        let m = replay.len();
        let (o, a) = (&replay.obs[..m * od], &replay.actions[..m * ad]);
        let mut wrng = Rng::seed_from_u64(mix_seed(seed ^ 0x78, it));
        wm.train(o, a, &replay.wm, cfg.epochs, cfg.minibatches, &mut wrng);
        recon.train(o, a, &replay.recon, cfg.epochs, cfg.minibatches, &mut wrng);
        if let Some(k) = cfg.average_last.filter(|&k| it + k >= cfg.iterations) {
            // the c-th averaged state, c = 1..=k
            let c = (it + k + 1 - cfg.iterations) as f32;
            running_mean(&mut avg_wm, wm.model.net.params(), c);
            running_mean(&mut avg_recon, recon.model.net.params(), c);
        }
        progress(it + 1);
        if (it + 1) % 50 == 0 || it + 1 == cfg.iterations {
            say(format!(
                "polish rollout {}: held-out R², last 50 rollouts: {h}-step gravity {:.3}, Recon gravity {:.3} (lr {:.2e})",
                it + 1,
                last50(&r2_wm),
                last50(&r2_recon),
                wm.learning_rate
            ));
        }
    }
    if let Some(k) = cfg.average_last {
        wm.model.net.params_mut().copy_from_slice(&avg_wm);
        recon.model.net.params_mut().copy_from_slice(&avg_recon);
        say(format!("weights averaged over the last {k} rollouts"));
    }
    Ok(PolishReport {
        wm_gravity_h5: last50(&r2_wm),
        recon_gravity: last50(&r2_recon),
    })
}

/// `avg` ← the mean of `c` states given the mean of the first `c − 1` (`avg` starts empty).
fn running_mean(avg: &mut Vec<f32>, x: &[f32], c: f32) {
    if avg.is_empty() {
        avg.extend_from_slice(x);
        return;
    }
    for (a, &v) in avg.iter_mut().zip(x) {
        *a += (v - *a) / c;
    }
}

/// Mean of the finite values among the last 50.
fn last50(v: &[f32]) -> f32 {
    let tail: Vec<f32> = v[v.len().saturating_sub(50)..]
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    tail.iter().sum::<f32>() / tail.len().max(1) as f32
}

#[cfg(test)]
mod tests {
    #[test]
    fn inverse_variance_weights_by_hand() {
        assert_eq!(crate::train::SubstateStats::default().weights(), [1.0; 9]);
        // component 0 alternates ±1 (var 1), component 1 ±2 (var 4), the rest ±1
        let mut rec = Vec::new();
        for k in 0..4 {
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            rec.extend([s, 2.0 * s, s, s, s, s, s, s, s]);
        }
        let mut stats = crate::train::SubstateStats::default();
        stats.push_rows(&rec[..18]);
        stats.push_rows(&rec[18..]);
        let w = stats.weights();
        // 1/var = [1, 0.25, 1 ×7], mean 8.25/9
        let m = 8.25 / 9.0;
        assert!((w[0] - 1.0 / m).abs() < 1e-5 && (w[1] - 0.25 / m).abs() < 1e-5, "{w:?}");
    }

    use super::*;

    #[test]
    fn running_mean_by_hand() {
        let mut avg = Vec::new();
        for (c, x) in [[1.0f32, -2.0], [3.0, 0.0], [5.0, 8.0]].iter().enumerate() {
            running_mean(&mut avg, x, (c + 1) as f32);
        }
        assert_eq!(avg, [3.0, 2.0]);
    }

    #[test]
    fn bad_arguments_are_errors() {
        let e = |a: &[&str]| crate::error_of(run, a);
        assert!(e(&[]).contains("--run"));
        assert!(e(&["--run", "a"]).contains("--out"));
        assert!(e(&["--run", "a", "--out", "a"]).contains("must differ"));
        assert!(e(&["--run", "a", "--out", "b", "--action-noise", "-1"]).contains("non-negative"));
        assert!(e(&["--run", "a", "--out", "b", "--replay", "0"]).contains("--replay"));
        assert!(e(&["--run", "a", "--out", "b", "--lr-end", "1"]).contains("--lr-end"));
        assert!(e(&["--run", "a", "--out", "b", "--restart-every", "0"]).contains("--restart-every"));
        let long = ["--run", "a", "--out", "b", "--iterations", "5", "--average-last", "6"];
        assert!(e(&long).contains("--average-last"));
        assert!(e(&["--run", "a", "--out", "b", "--normalize-input"]).contains("needs --fresh"));
        assert!(e(&["--run", "/no/such/run", "--out", "b"]).contains("/no/such/run/config.toml"));
    }
}
