//! The PPO update, top to bottom, in CleanRL's style.
//!
//! Phases: (1) normalise advantages over the whole rollout; (2) draw one permutation for
//! the update; (3) for every epoch and minibatch: gather the minibatch, run the networks,
//! adapt the learning rate from the KL to the acting policy, build the clipped surrogate,
//! the clipped (and clamped) value loss and the entropy bonus, backpropagate, clip the
//! global gradient norm and take an Adam step.

use std::path::Path;

use locowm_nn::{Adam, NnError, Rng, RngExt, TensorFile, clip_grad_norm, kl_diag};

use crate::config::{PpoConfig, Schedule};
use crate::gae::normalize;
use crate::storage::RolloutStorage;
use crate::traits::ActorCritic;

/// Means over one update's minibatch steps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// Value loss (before the coefficient).
    pub value_loss: f32,
    /// Clipped surrogate loss.
    pub surrogate: f32,
    /// Entropy of the action distribution.
    pub entropy: f32,
    /// KL(old ‖ new), averaged over minibatches.
    pub kl: f32,
    /// Learning rate after the update.
    pub learning_rate: f32,
    /// Mean σ after the update.
    pub action_std: f32,
    /// Mean global gradient norm before clipping.
    pub grad_norm: f32,
    /// Fraction of samples whose ratio was clipped.
    pub clip_fraction: f32,
}

/// PPO's optimiser state: the learning rate and one Adam per parameter group (per-element
/// Adam is separable, so this equals one Adam over all groups).
#[derive(Debug)]
pub struct Ppo {
    /// Hyperparameters.
    pub cfg: PpoConfig,
    /// Current learning rate (moved by the adaptive schedule).
    pub learning_rate: f32,
    optimizers: Vec<Adam>,
    scratch: Scratch,
}

#[derive(Debug, Default)]
struct Scratch {
    perm: Vec<usize>,
    obs: Vec<f32>,
    critic_obs: Vec<f32>,
    actions: Vec<f32>,
    old_mean: Vec<f32>,
    old_logp: Vec<f32>,
    old_value: Vec<f32>,
    adv: Vec<f32>,
    ret: Vec<f32>,
    old_std: Vec<f32>,
    mean: Vec<f32>,
    value: Vec<f32>,
    logp: Vec<f32>,
    coef: Vec<f32>,
    dmean: Vec<f32>,
    dvalue: Vec<f32>,
    dstd: Vec<f32>,
    std: Vec<f32>,
}

impl Ppo {
    /// Creates the optimiser state for `ac`'s parameter groups.
    pub fn new(cfg: PpoConfig, ac: &mut impl ActorCritic) -> Self {
        let optimizers = ac.param_groups().iter().map(|(p, _)| Adam::new(p.len())).collect();
        Self {
            learning_rate: cfg.learning_rate,
            cfg,
            optimizers,
            scratch: Scratch::default(),
        }
    }

    /// Sets the learning rate of the linear schedule for the update after `done` of `total`
    /// iterations: `learning_rate × (1 − done / total)`. A no-op under the other schedules, so a
    /// loop may call it whatever the schedule; `done ≥ total` leaves the rate unchanged.
    pub fn anneal(&mut self, done: u64, total: u64) {
        if self.cfg.schedule == Schedule::Linear && done < total {
            self.learning_rate = linear_learning_rate(self.cfg.learning_rate, done, total);
        }
    }

    /// One PPO update on a filled rollout whose advantages and returns are computed.
    pub fn update(&mut self, ac: &mut impl ActorCritic, st: &mut RolloutStorage, rng: &mut Rng) -> UpdateStats {
        let cfg = self.cfg.clone();
        let (od, cd, ad) = (st.obs_dim, st.critic_obs_dim, st.action_dim);

        // 1. Normalise advantages once over the whole rollout.
        if cfg.normalize_advantage {
            normalize(&mut st.advantages);
        }

        // 2. One permutation per update, reused by every epoch (rsl_rl).
        let mb = st.batch() / cfg.minibatches;
        assert!(
            mb > 0,
            "rollout of {} samples is smaller than {} minibatches",
            st.batch(),
            cfg.minibatches
        );
        let s = &mut self.scratch;
        s.perm.clear();
        s.perm.extend(0..mb * cfg.minibatches);
        for i in (1..s.perm.len()).rev() {
            let j = rng.random_range(0..=i);
            s.perm.swap(i, j);
        }
        resize(&mut s.obs, mb * od);
        resize(&mut s.critic_obs, mb * cd);
        for v in [
            &mut s.actions,
            &mut s.old_mean,
            &mut s.old_std,
            &mut s.mean,
            &mut s.dmean,
        ] {
            resize(v, mb * ad);
        }
        for v in [
            &mut s.old_logp,
            &mut s.old_value,
            &mut s.adv,
            &mut s.ret,
            &mut s.value,
            &mut s.logp,
            &mut s.coef,
            &mut s.dvalue,
        ] {
            resize(v, mb);
        }
        resize(&mut s.dstd, ad);
        resize(&mut s.std, ad);

        let mut stats = UpdateStats::default();
        let mut n_updates = 0usize;
        let mut clipped = 0usize;
        for _epoch in 0..cfg.epochs {
            for m in 0..cfg.minibatches {
                let s = &mut self.scratch;
                // 3a. Gather the minibatch.
                for (r, &i) in s.perm[m * mb..(m + 1) * mb].iter().enumerate() {
                    let t = i / st.envs;
                    s.obs[r * od..(r + 1) * od].copy_from_slice(&st.obs[i * od..(i + 1) * od]);
                    s.critic_obs[r * cd..(r + 1) * cd].copy_from_slice(&st.critic_obs[i * cd..(i + 1) * cd]);
                    s.actions[r * ad..(r + 1) * ad].copy_from_slice(&st.actions[i * ad..(i + 1) * ad]);
                    s.old_mean[r * ad..(r + 1) * ad].copy_from_slice(&st.means[i * ad..(i + 1) * ad]);
                    s.old_std[r * ad..(r + 1) * ad].copy_from_slice(&st.stds[t * ad..(t + 1) * ad]);
                    s.old_logp[r] = st.logp[i];
                    s.old_value[r] = st.values[i];
                    s.adv[r] = st.advantages[i];
                    s.ret[r] = st.returns[i];
                }

                // 3b. Forward the current networks.
                let (mean, value) = ac.forward_train(&s.obs, &s.critic_obs, mb);
                s.mean.copy_from_slice(mean);
                s.value.copy_from_slice(value);
                let g = ac.gaussian();
                g.std_into(&mut s.std);

                // 3c. Adaptive learning rate from KL(acting policy ‖ current policy).
                let mut kl = 0.0f64;
                for r in 0..mb {
                    let row = r * ad..(r + 1) * ad;
                    kl += kl_diag(&s.old_mean[row.clone()], &s.old_std[row.clone()], &s.mean[row], &s.std) as f64;
                }
                let kl = (kl / mb as f64) as f32;
                if cfg.schedule == Schedule::Adaptive {
                    self.learning_rate = adapt_learning_rate(self.learning_rate, kl, &cfg);
                }

                // 3d. Clipped surrogate: mean of max(−A·r, −A·clip(r)); coef = ∂L/∂log π.
                g.log_prob(&s.mean, &s.actions, &mut s.logp);
                let mut surrogate = 0.0f64;
                for r in 0..mb {
                    let (loss, d, was_clipped) = surrogate_term(s.adv[r], s.logp[r], s.old_logp[r], &cfg);
                    surrogate += loss as f64;
                    clipped += was_clipped as usize;
                    s.coef[r] = d / mb as f32;
                }
                let surrogate = (surrogate / mb as f64) as f32;

                // 3e. Value loss: clamp (LocoWM), then clipped: mean of max((v−R)², (v_c−R)²).
                let mut value_loss = 0.0f64;
                for r in 0..mb {
                    let (loss, dv) = value_term(s.value[r], s.old_value[r], s.ret[r], &cfg);
                    value_loss += loss as f64;
                    s.dvalue[r] = cfg.value_coef * dv / mb as f32;
                }
                let value_loss = (value_loss / mb as f64) as f32;

                // 3f. Entropy bonus (state-independent σ) and the Gaussian's backward.
                let entropy = g.entropy();
                s.dstd.fill(0.0);
                g.log_prob_backward(&s.mean, &s.actions, &s.coef, &mut s.dmean, &mut s.dstd);
                g.entropy_backward(-cfg.entropy_coef, &mut s.dstd);

                // 3g. Backpropagate, clip the global norm, step.
                ac.backward(&s.dmean, &s.dvalue, &s.dstd);
                let mut groups = ac.param_groups();
                let mut grads: Vec<&mut [f32]> = groups.iter_mut().map(|(_, g)| &mut **g).collect();
                let norm = clip_grad_norm(&mut grads, cfg.max_grad_norm);
                for ((p, g), opt) in groups.iter_mut().zip(&mut self.optimizers) {
                    opt.step(p, g, self.learning_rate);
                }

                stats.value_loss += value_loss;
                stats.surrogate += surrogate;
                stats.entropy += entropy;
                stats.kl += kl;
                stats.grad_norm += norm;
                n_updates += 1;
            }
        }
        let n = n_updates as f32;
        stats.value_loss /= n;
        stats.surrogate /= n;
        stats.entropy /= n;
        stats.kl /= n;
        stats.grad_norm /= n;
        stats.learning_rate = self.learning_rate;
        stats.clip_fraction = clipped as f32 / (n * mb as f32);
        let g = ac.gaussian();
        stats.action_std = (0..g.dim()).map(|i| g.std_at(i)).sum::<f32>() / g.dim() as f32;
        stats
    }

    /// Adds the optimiser state (moments, step counts, learning rate) to a checkpoint.
    pub fn write_state(&self, f: &mut TensorFile) {
        f.metadata
            .insert("ppo.learning_rate".into(), format!("{:?}", self.learning_rate));
        for (k, opt) in self.optimizers.iter().enumerate() {
            let (m, v, t) = opt.state();
            f.insert(format!("optim.{k}.m"), &[m.len()], m);
            f.insert(format!("optim.{k}.v"), &[v.len()], v);
            f.metadata.insert(format!("optim.{k}.t"), t.to_string());
        }
    }

    /// Restores what [`Ppo::write_state`] wrote.
    pub fn read_state(&mut self, path: &Path, f: &mut TensorFile) -> Result<(), NnError> {
        let lr = f.meta(path, "ppo.learning_rate")?;
        self.learning_rate = lr.parse().map_err(|_| ckpt(path, "ppo.learning_rate", lr))?;
        for (k, opt) in self.optimizers.iter_mut().enumerate() {
            let n = opt.state().0.len();
            let m = f.take(path, &format!("optim.{k}.m"), &[n])?;
            let v = f.take(path, &format!("optim.{k}.v"), &[n])?;
            let key = format!("optim.{k}.t");
            let ts = f.meta(path, &key)?;
            let t = ts.parse().map_err(|_| ckpt(path, &key, ts))?;
            opt.set_state(&m, &v, t);
        }
        Ok(())
    }
}

/// The linear schedule's rate for the update after `done` of `total` iterations:
/// `lr × (total − done) / total`, zero from `done ≥ total` on, and `lr` for a run of no iterations.
pub fn linear_learning_rate(lr: f32, done: u64, total: u64) -> f32 {
    if total == 0 {
        return lr;
    }
    (lr as f64 * total.saturating_sub(done) as f64 / total as f64) as f32
}

/// rsl_rl's adaptive rule: divide by `lr_factor` if KL > 2·target, multiply if
/// 0 < KL < target/2, within `[lr_min, lr_max]`.
pub fn adapt_learning_rate(lr: f32, kl: f32, cfg: &PpoConfig) -> f32 {
    if kl > 2.0 * cfg.desired_kl {
        (lr / cfg.lr_factor).max(cfg.lr_min)
    } else if kl > 0.0 && kl < 0.5 * cfg.desired_kl {
        (lr * cfg.lr_factor).min(cfg.lr_max)
    } else {
        lr
    }
}

/// One sample of the clipped surrogate `max(−A·r, −A·clip(r, 1±ε))` with
/// `r = exp(clamp(log π − log π_old))`. Returns `(loss, ∂loss/∂log π, ratio was clipped)`.
pub fn surrogate_term(adv: f32, logp: f32, old_logp: f32, cfg: &PpoConfig) -> (f32, f32, bool) {
    let raw = logp - old_logp;
    let ratio = raw.clamp(-cfg.log_ratio_clamp, cfg.log_ratio_clamp).exp();
    let ratio_c = ratio.clamp(1.0 - cfg.clip, 1.0 + cfg.clip);
    let (unclipped, clipped) = (-adv * ratio, -adv * ratio_c);
    // Where the clipped term is the larger one the ratio is clipped and the gradient is
    // zero; elsewhere both branches have gradient −A·r (and zero past the log clamp).
    let d = if unclipped >= clipped && raw.abs() < cfg.log_ratio_clamp {
        -adv * ratio
    } else {
        0.0
    };
    (unclipped.max(clipped), d, ratio_c != ratio)
}

/// One sample of the value loss: values and return first clamped to `value_clamp` (if set),
/// then `max((v − R)², (v_old + clip(v − v_old, ±ε) − R)²)` (or the plain square).
/// Returns `(loss, ∂loss/∂v)`.
pub fn value_term(v_raw: f32, v_old: f32, ret: f32, cfg: &PpoConfig) -> (f32, f32) {
    let (clamp, dclamp) = match cfg.value_clamp {
        Some([lo, hi]) => (v_raw.clamp(lo, hi), if (lo..=hi).contains(&v_raw) { 1.0 } else { 0.0 }),
        None => (v_raw, 1.0),
    };
    let c = |x: f32| cfg.value_clamp.map_or(x, |[lo, hi]| x.clamp(lo, hi));
    let (v, v_old, ret) = (clamp, c(v_old), c(ret));
    if !cfg.clipped_value_loss {
        return ((v - ret).powi(2), 2.0 * (v - ret) * dclamp);
    }
    let diff = v - v_old;
    let v_c = v_old + diff.clamp(-cfg.clip, cfg.clip);
    let (l1, l2) = ((v - ret).powi(2), (v_c - ret).powi(2));
    if l1 >= l2 {
        (l1, 2.0 * (v - ret) * dclamp)
    } else if diff.abs() <= cfg.clip {
        (l2, 2.0 * (v_c - ret) * dclamp)
    } else {
        (l2, 0.0)
    }
}

fn ckpt(path: &Path, field: &str, got: &str) -> NnError {
    NnError::Checkpoint {
        path: path.to_path_buf(),
        field: field.into(),
        reason: format!("cannot parse {got:?}"),
    }
}

fn resize(v: &mut Vec<f32>, n: usize) {
    v.resize(n, 0.0);
}
