//! The world-model polish: the substate models of a frozen policy trained further on fresh
//! rollouts of that policy, acting with its mean action plus optional noise. Stage 2 queries
//! the world model with mean actions, while Stage 1 trains it on the exploration-noised
//! actions of a policy that is still learning; the polish trains it on the distribution it
//! will be used on (docs/decisions.md, "World model polish").

use locowm_adapter::Controller;
use locowm_adapter::checkpoint::{HeldOutR2, PolishPhaseRecord};
use locowm_nn::{Rng, SeedableRng};
use locowm_ppo::{VecEnv, mix_seed};
use locowm_sim::{EnvConfig, Go2wVecEnv, RobotModel};
use locowm_spec::{ACTIONS, POLICY_OBS};
use locowm_wm::{SubstatePredictor, WorldModelTrainer, r_squared_pooled, recon_targets, rollout_targets};

use crate::progress::Progress;
use crate::replay::{Replay, SubstateStats};
use crate::rollout::{Recorded, roll_out};
use crate::sim_env::SimEnv;

/// Settings of one polish phase.
#[derive(Clone, Debug, PartialEq)]
pub struct PolishConfig {
    /// Rollouts.
    pub iterations: u64,
    /// Robots per rollout.
    pub envs: usize,
    /// Steps per robot per rollout.
    pub steps: usize,
    /// Std of the Gaussian noise on the frozen policy's mean action.
    pub noise: f32,
    /// Seed of the environments and the noise.
    pub seed: u64,
    /// Rollouts kept as the training set.
    pub replay: usize,
    /// Epochs over the training set per rollout.
    pub epochs: usize,
    /// Minibatches per epoch.
    pub minibatches: usize,
    /// Learning rate at the first rollout …
    pub lr_start: f32,
    /// … and at the last, linearly in between.
    pub lr_end: f32,
    /// Start from a new environment (curriculum, episodes, pushes all from scratch, a seed of
    /// its own) every this many rollouts; `None` keeps one environment for the whole phase.
    pub restart_every: Option<u64>,
    /// Finish with both models' weights averaged uniformly over the states after each of the
    /// phase's last this many rollouts (stochastic weight averaging); `None` keeps the last.
    pub average_last: Option<u64>,
    /// Set both models' component weights to 1 / variance of the first polish rollout.
    pub weights_from_first_rollout: bool,
}

/// Held-out R² over the last 50 polish rollouts, each measured before training on it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolishReport {
    /// World model, last forecast step, projected gravity.
    pub wm_gravity_h5: f32,
    /// Recon model, projected gravity.
    pub recon_gravity: f32,
}

impl PolishConfig {
    /// The manifest's record of this phase as it ran.
    pub fn record(&self, wm: &WorldModelTrainer, r: &PolishReport) -> PolishPhaseRecord {
        let finite = |v: f32| v.is_finite().then_some(v);
        PolishPhaseRecord {
            iterations: self.iterations,
            envs: self.envs,
            steps_per_env: self.steps,
            action_noise: self.noise,
            seed: self.seed,
            replay: self.replay,
            epochs: self.epochs,
            minibatches: self.minibatches,
            lr_start: self.lr_start,
            lr_end: self.lr_end,
            restart_every: self.restart_every,
            average_last: self.average_last,
            component_weights: wm.component_weights.to_vec(),
            held_out_r2_last50: HeldOutR2 {
                wm_gravity_h5: finite(r.wm_gravity_h5),
                recon_gravity: finite(r.recon_gravity),
            },
        }
    }
}

/// Trains `wm` and `recon` on `cfg.iterations` fresh rollouts of the frozen `policy` (its
/// actions + noise) in `env_cfg`'s environment, `cfg.replay` rollouts at a time, with the
/// learning rate going linearly from `cfg.lr_start` to `cfg.lr_end`, restarting the
/// environment every `cfg.restart_every` rollouts and averaging the weights over the last
/// `cfg.average_last` if set. The held-out figures are the unaveraged model's. The models
/// only read stored numbers, so the policy is untouched.
pub fn polish(
    policy: &mut dyn Controller,
    robot: &RobotModel,
    env_cfg: &EnvConfig,
    wm: &mut WorldModelTrainer,
    recon: &mut WorldModelTrainer,
    cfg: &PolishConfig,
    progress: &mut dyn Progress,
) -> PolishReport {
    let (envs, seed) = (cfg.envs, cfg.seed);
    let (od, ad) = (POLICY_OBS, ACTIONS);
    let new_env = |s: u64| {
        let mut e = SimEnv::new(Go2wVecEnv::new(env_cfg.clone(), robot.clone(), envs));
        e.reset(s);
        e
    };
    let mut env = new_env(seed);
    let mut rec = Recorded::new(envs, cfg.steps);
    let n = rec.len();
    let h = wm.model.horizon();
    let mut pred = vec![0.0f32; n * h * 9];
    let mut replay = Replay::new(cfg.replay, n, h);
    let mut rng = Rng::seed_from_u64(seed ^ 0xA11CE);
    let (mut r2_wm, mut r2_recon) = (Vec::new(), Vec::new());
    let (mut avg_wm, mut avg_recon) = (Vec::new(), Vec::new());
    for it in 0..cfg.iterations {
        if it > 0 && cfg.restart_every.is_some_and(|k| it % k == 0) {
            env = new_env(mix_seed(seed ^ 0x5E5E7, it));
        }
        roll_out(&mut env, policy, cfg.noise, &mut rng, &mut rec);
        let (obs, act) = (&rec.obs, &rec.actions);
        let targets = rollout_targets(&rec.substate, &rec.done, envs, h);
        let rt = recon_targets(&rec.substate, envs);
        if cfg.weights_from_first_rollout && it == 0 {
            let mut stats = SubstateStats::default();
            stats.push_rows(&rec.substate);
            let w = stats.weights();
            wm.component_weights = w;
            recon.component_weights = w;
            progress.say(&format!("component weights {w:.3?}"));
        }
        // held out: this rollout, before training on it
        wm.model.predict(obs, act, n, &mut pred);
        r2_wm.push(r_squared_pooled(&pred, &targets, h - 1..h, 6..9));
        recon.model.predict(obs, act, n, &mut pred[..n * 9]);
        r2_recon.push(r_squared_pooled(&pred[..n * 9], &rt, 0..1, 6..9));
        wm.model.observe(obs, act, n);
        recon.model.observe(obs, act, n);
        replay.push(obs, act, &targets, &rt);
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
        progress.advance(it + 1, "");
        if (it + 1) % 50 == 0 || it + 1 == cfg.iterations {
            progress.say(&format!(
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
        progress.say(&format!("weights averaged over the last {k} rollouts"));
    }
    PolishReport {
        wm_gravity_h5: last50(&r2_wm),
        recon_gravity: last50(&r2_recon),
    }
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
    fn last50_skips_non_finite_values() {
        let mut v: Vec<f32> = (0..60).map(|i| i as f32).collect();
        v[59] = f32::NAN;
        // 10..59 finite: mean of 10..=58
        assert_eq!(last50(&v), (10..59).sum::<i32>() as f32 / 49.0);
    }
}
