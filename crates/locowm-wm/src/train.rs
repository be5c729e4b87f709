//! Training the world model on PPO rollouts: targets, masks, masked MSE, R².

use locowm_nn::{Adam, MlpWorkspace, Parallelism, Rng, RngExt, clip_grad_norm};

use crate::{SUBSTATE_DIM, WorldModel};

/// H-step targets and their validity for every `(step, env)` of a rollout, laid out like
/// the rollout (`steps × envs`, row-major by step), each with `H × 9` values.
#[derive(Clone, Debug, PartialEq)]
pub struct RolloutTargets {
    /// Forecast horizon.
    pub horizon: usize,
    /// `steps·envs × H × 9`.
    pub targets: Vec<f32>,
    /// `steps·envs × H`.
    pub mask: Vec<bool>,
}

/// Targets for the H-step model: offset k of sample (t, e) is the substate recorded after
/// step t+k (`recorded[(t+k)·envs + e]`), valid iff none of `done[t..=t+k]` is set and
/// `t + k < steps` — chunks never cross an episode end nor the rollout boundary.
pub fn rollout_targets(recorded: &[f32], done: &[bool], envs: usize, horizon: usize) -> RolloutTargets {
    let steps = done.len() / envs;
    assert_eq!(recorded.len(), done.len() * SUBSTATE_DIM);
    let n = steps * envs;
    let mut targets = vec![0.0; n * horizon * SUBSTATE_DIM];
    let mut mask = vec![false; n * horizon];
    for t in 0..steps {
        for e in 0..envs {
            let i = t * envs + e;
            for k in 0..horizon {
                let tk = t + k;
                if tk >= steps || done[tk * envs + e] {
                    break;
                }
                mask[i * horizon + k] = true;
                let src = &recorded[(tk * envs + e) * SUBSTATE_DIM..][..SUBSTATE_DIM];
                targets[(i * horizon + k) * SUBSTATE_DIM..][..SUBSTATE_DIM].copy_from_slice(src);
            }
        }
    }
    RolloutTargets { horizon, targets, mask }
}

/// Targets for the Recon model (H = 1, the *current* substate): the target of o_t is the
/// substate recorded after step t−1, which after a reset is the new episode's first state;
/// t = 0 of every rollout is masked. Dones are not needed.
pub fn recon_targets(recorded: &[f32], envs: usize) -> RolloutTargets {
    let n = recorded.len() / SUBSTATE_DIM;
    let mut targets = vec![0.0; n * SUBSTATE_DIM];
    let mut mask = vec![false; n];
    for i in envs..n {
        mask[i] = true;
        targets[i * SUBSTATE_DIM..][..SUBSTATE_DIM]
            .copy_from_slice(&recorded[(i - envs) * SUBSTATE_DIM..][..SUBSTATE_DIM]);
    }
    RolloutTargets {
        horizon: 1,
        targets,
        mask,
    }
}

/// A world model with its own optimiser. Training reads observations and actions as plain
/// numbers, so no gradient can flow back into whatever produced them.
#[derive(Debug)]
pub struct WorldModelTrainer {
    /// The model being trained.
    pub model: WorldModel,
    /// Its optimiser (lr 1e-3 by default).
    pub adam: Adam,
    /// Learning rate.
    pub learning_rate: f32,
    /// Global gradient-norm clip.
    pub max_grad_norm: f32,
    /// Weight of each of the 9 substate components in the loss (all 1: the paper's plain
    /// masked MSE on the scaled targets).
    pub component_weights: [f32; SUBSTATE_DIM],
    grads: Vec<f32>,
    ws: MlpWorkspace,
    input: Vec<f32>,
    target: Vec<f32>,
    mask: Vec<bool>,
    dout: Vec<f32>,
    perm: Vec<usize>,
}

impl WorldModelTrainer {
    /// Adam (lr 1e-3), grad-norm clip 1 (reference §4).
    pub fn new(model: WorldModel) -> Self {
        let n = model.net.params().len();
        Self {
            ws: model.net.workspace(1),
            model,
            adam: Adam::new(n),
            learning_rate: 1e-3,
            max_grad_norm: 1.0,
            component_weights: [1.0; SUBSTATE_DIM],
            grads: vec![0.0; n],
            input: Vec::new(),
            target: Vec::new(),
            mask: Vec::new(),
            dout: Vec::new(),
            perm: Vec::new(),
        }
    }

    /// `epochs × minibatches` masked-MSE steps over a rollout (a fresh permutation each
    /// epoch). `obs` is `n × obs_dim`, `actions` `n × action_dim`. Returns the mean loss
    /// over the steps taken; a non-finite loss skips its step.
    #[allow(clippy::too_many_arguments)]
    pub fn train(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        t: &RolloutTargets,
        epochs: usize,
        minibatches: usize,
        rng: &mut Rng,
    ) -> f32 {
        use crate::SubstatePredictor;
        let (od, ad) = (self.model.obs_dim(), self.model.action_dim());
        let n = obs.len() / od;
        let out = t.horizon * SUBSTATE_DIM;
        assert_eq!(self.model.net.output_dim(), out, "targets' horizon vs model");
        let mb = n / minibatches.max(1);
        if mb == 0 {
            return f32::NAN;
        }
        if self.ws.capacity() < mb {
            self.ws = self.model.net.workspace(mb);
        }
        self.input.resize(mb * (od + ad), 0.0);
        self.target.resize(mb * out, 0.0);
        self.mask.resize(mb * t.horizon, false);
        self.dout.resize(mb * out, 0.0);
        let par = Parallelism::from_pool();
        let (mut total, mut count) = (0.0f64, 0usize);
        for _ in 0..epochs {
            self.perm.clear();
            self.perm.extend(0..n);
            for i in (1..n).rev() {
                let j = rng.random_range(0..=i);
                self.perm.swap(i, j);
            }
            for m in 0..minibatches {
                for (r, &i) in self.perm[m * mb..(m + 1) * mb].iter().enumerate() {
                    let row = &mut self.input[r * (od + ad)..(r + 1) * (od + ad)];
                    row[..od].copy_from_slice(&obs[i * od..(i + 1) * od]);
                    row[od..].copy_from_slice(&actions[i * ad..(i + 1) * ad]);
                    self.target[r * out..(r + 1) * out].copy_from_slice(&t.targets[i * out..(i + 1) * out]);
                    self.mask[r * t.horizon..(r + 1) * t.horizon]
                        .copy_from_slice(&t.mask[i * t.horizon..(i + 1) * t.horizon]);
                }
                let valid = self.mask.iter().filter(|&&v| v).count();
                if valid == 0 {
                    continue;
                }
                self.model.normalize_rows(&mut self.input);
                let pred = self.model.net.forward(&self.input, mb, &mut self.ws, par);
                let denom = (valid * SUBSTATE_DIM) as f32;
                let mut loss = 0.0f64;
                for r in 0..mb * t.horizon {
                    let span = r * SUBSTATE_DIM..(r + 1) * SUBSTATE_DIM;
                    if self.mask[r] {
                        for (c, j) in span.enumerate() {
                            let (e, w) = (pred[j] - self.target[j], self.component_weights[c]);
                            loss += (w * e * e) as f64;
                            self.dout[j] = 2.0 * w * e / denom;
                        }
                    } else {
                        self.dout[span].fill(0.0);
                    }
                }
                let loss = (loss / denom as f64) as f32;
                if !loss.is_finite() {
                    continue;
                }
                self.model
                    .net
                    .backward(&self.input, mb, &mut self.ws, &self.dout, &mut self.grads, None, par);
                clip_grad_norm(&mut [&mut self.grads], self.max_grad_norm);
                self.adam
                    .step(self.model.net.params_mut(), &self.grads, self.learning_rate);
                total += loss as f64;
                count += 1;
            }
        }
        if count == 0 {
            f32::NAN
        } else {
            (total / count as f64) as f32
        }
    }
}

impl WorldModelTrainer {
    /// Saves the model ([`WorldModel::save`]) to `path` and the optimiser state to
    /// `path` with extension `adam.safetensors`, both atomically.
    pub fn save(&self, path: &std::path::Path) -> Result<(), locowm_nn::NnError> {
        self.model.save(path)?;
        let (m, v, t) = self.adam.state();
        let mut f = locowm_nn::TensorFile::default();
        f.insert("m", &[m.len()], m);
        f.insert("v", &[v.len()], v);
        f.metadata.insert("t".into(), t.to_string());
        f.metadata
            .insert("learning_rate".into(), format!("{:?}", self.learning_rate));
        f.save(&path.with_extension("adam.safetensors"))
    }

    /// Restores what [`WorldModelTrainer::save`] wrote into a trainer of the same shape.
    pub fn load(&mut self, path: &std::path::Path) -> Result<(), locowm_nn::NnError> {
        let model = WorldModel::load(path)?;
        if model.net.sizes() != self.model.net.sizes() {
            return Err(locowm_nn::NnError::Checkpoint {
                path: path.to_path_buf(),
                field: "architecture".into(),
                reason: format!("{:?}, expected {:?}", model.net.sizes(), self.model.net.sizes()),
            });
        }
        let ap = path.with_extension("adam.safetensors");
        let mut f = locowm_nn::TensorFile::load(&ap)?;
        let n = self.grads.len();
        let m = f.take(&ap, "m", &[n])?;
        let v = f.take(&ap, "v", &[n])?;
        let ts = f.meta(&ap, "t")?;
        let t = ts.parse().map_err(|_| locowm_nn::NnError::Checkpoint {
            path: ap.clone(),
            field: "t".into(),
            reason: format!("not an integer: {ts:?}"),
        })?;
        self.adam.set_state(&m, &v, t);
        self.model = model;
        Ok(())
    }
}

/// `(Σ(y − ŷ)², Σ(y − ȳ)², count)` of component `c` over the valid entries at `offsets`.
fn squared_sums(pred: &[f32], t: &RolloutTargets, offsets: &std::ops::Range<usize>, c: usize) -> (f64, f64, usize) {
    let h = t.horizon;
    let idx = |i: usize, o: usize| (i * h + o) * SUBSTATE_DIM + c;
    let valid = || {
        (0..t.mask.len() / h)
            .flat_map(move |i| offsets.clone().map(move |o| (i, o)))
            .filter(|&(i, o)| t.mask[i * h + o])
    };
    let (mut s, mut k) = (0.0f64, 0usize);
    for (i, o) in valid() {
        s += t.targets[idx(i, o)] as f64;
        k += 1;
    }
    if k == 0 {
        return (0.0, 0.0, 0);
    }
    let mean = s / k as f64;
    let (mut res, mut tot) = (0.0f64, 0.0f64);
    for (i, o) in valid() {
        let j = idx(i, o);
        res += ((t.targets[j] - pred[j]) as f64).powi(2);
        tot += (t.targets[j] as f64 - mean).powi(2);
    }
    (res, tot, k)
}

/// Coefficient of determination per substate component over valid entries:
/// `1 − Σ(y − ŷ)² / Σ(y − ȳ)²`, for each of the 9 components pooled over the horizon
/// offsets selected by `offsets` (e.g. `4..5` for the 5-step-ahead forecast). NaN where a
/// component has fewer than two valid entries or no variance.
pub fn r_squared(pred: &[f32], t: &RolloutTargets, offsets: std::ops::Range<usize>) -> [f32; SUBSTATE_DIM] {
    std::array::from_fn(|c| {
        let (res, tot, k) = squared_sums(pred, t, &offsets, c);
        if k < 2 || tot <= 0.0 {
            f32::NAN
        } else {
            (1.0 - res / tot) as f32
        }
    })
}

/// Variance-weighted R² of several components together (`1 − ΣΣres / ΣΣtot` over the
/// components in `comps`), which stays meaningful when one component barely varies (the
/// vertical gravity component of an upright robot).
pub fn r_squared_pooled(
    pred: &[f32],
    t: &RolloutTargets,
    offsets: std::ops::Range<usize>,
    comps: std::ops::Range<usize>,
) -> f32 {
    let (mut res, mut tot) = (0.0f64, 0.0f64);
    for c in comps {
        let (r, s, _) = squared_sums(pred, t, &offsets, c);
        res += r;
        tot += s;
    }
    if tot > 0.0 { (1.0 - res / tot) as f32 } else { f32::NAN }
}

#[cfg(test)]
mod tests {
    use super::*;
    use locowm_nn::{Mlp, MlpConfig, SeedableRng};

    /// One env, dones [0,1,0,0], H = 3 (the reference's unit case), with the values placed.
    #[test]
    fn rollout_targets_by_hand() {
        let recorded: Vec<f32> = (0..4).flat_map(|t| [t as f32; 9]).collect();
        let t = rollout_targets(&recorded, &[false, true, false, false], 1, 3);
        assert_eq!(
            t.mask,
            [
                true, false, false, false, false, false, true, true, false, true, false, false
            ]
        );
        // sample t=2, offset 1 → recorded after step 3
        assert_eq!(t.targets[(2 * 3 + 1) * 9], 3.0);
        assert_eq!(t.targets[0], 0.0);
    }

    #[test]
    fn recon_targets_shift_by_one_step() {
        let recorded: Vec<f32> = (0..6).flat_map(|i| [i as f32; 9]).collect(); // 3 steps × 2 envs
        let t = recon_targets(&recorded, 2);
        assert_eq!(t.mask, [false, false, true, true, true, true]);
        assert_eq!(
            t.targets[2 * 9],
            0.0,
            "o at (t=1, e=0) targets the record of (t=0, e=0)"
        );
        assert_eq!(t.targets[5 * 9], 3.0);
    }

    /// Component weights scale each component's squared error: with zero targets the first
    /// step's loss is Σ_c w_c·p_c² / (9·rows), p the prediction before the step.
    #[test]
    fn component_weights_scale_the_loss() {
        let mut rng = Rng::seed_from_u64(3);
        let (od, ad, n) = (4usize, 2usize, 8usize);
        let obs: Vec<f32> = (0..n * od).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let act: Vec<f32> = (0..n * ad).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let t = RolloutTargets {
            horizon: 1,
            targets: vec![0.0; n * 9],
            mask: vec![true; n],
        };
        let net = Mlp::new(&MlpConfig::new(&[od + ad, 8, 9]), &mut rng);
        let mut model = WorldModel::new(net, od).unwrap();
        let mut pred = vec![0.0f32; n * 9];
        use crate::SubstatePredictor;
        model.predict(&obs, &act, n, &mut pred);
        let w: [f32; 9] = [2.0, 0.0, 1.0, 0.5, 0.0, 3.0, 1.0, 1.0, 0.25];
        let want: f64 = pred
            .chunks(9)
            .map(|p| p.iter().zip(&w).map(|(x, w)| (w * x * x) as f64).sum::<f64>())
            .sum::<f64>()
            / (9 * n) as f64;
        let mut tr = WorldModelTrainer::new(model);
        tr.component_weights = w;
        let loss = tr.train(&obs, &act, &t, 1, 1, &mut Rng::seed_from_u64(0));
        assert!((loss as f64 - want).abs() < 1e-5 * want.max(1e-3), "{loss} vs {want}");
    }

    /// A learnable map (targets a linear function of the inputs) drives the loss down and R²
    /// up; masked entries never move the loss.
    #[test]
    fn training_reduces_the_masked_loss() {
        let mut rng = Rng::seed_from_u64(0);
        let (od, ad, n) = (6usize, 2usize, 512usize);
        let obs: Vec<f32> = (0..n * od).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let act: Vec<f32> = (0..n * ad).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let mut recorded = vec![0.0f32; n * 9];
        for i in 0..n {
            for c in 0..9 {
                recorded[i * 9 + c] = 0.5 * obs[i * od + c % od] - 0.3 * act[i * ad + c % ad];
            }
        }
        // the H = 1 "forecast" of sample i is its own record (one step per env, 1 env each)
        let t = rollout_targets(&recorded, &vec![false; n], n, 1);
        let net = Mlp::new(&MlpConfig::new(&[od + ad, 32, 9]), &mut rng);
        let mut tr = WorldModelTrainer::new(WorldModel::new(net, od).unwrap());
        let first = tr.train(&obs, &act, &t, 1, 4, &mut rng);
        let mut last = first;
        for _ in 0..60 {
            last = tr.train(&obs, &act, &t, 1, 4, &mut rng);
        }
        assert!(last < 0.2 * first, "loss {first} -> {last}");
        let mut pred = vec![0.0f32; n * 9];
        use crate::SubstatePredictor;
        tr.model.predict(&obs, &act, n, &mut pred);
        let r2 = r_squared(&pred, &t, 0..1);
        assert!(r2.iter().all(|&r| r > 0.9), "{r2:?}");
        let pooled = r_squared_pooled(&pred, &t, 0..1, 6..9);
        assert!(pooled > 0.9, "{pooled}");
        // a constant predictor at the mean has R² 0, by hand
        let mean: Vec<f32> = (0..9)
            .map(|c| (0..n).map(|i| t.targets[i * 9 + c]).sum::<f32>() / n as f32)
            .collect();
        let flat: Vec<f32> = (0..n).flat_map(|_| mean.clone()).collect();
        assert!(r_squared_pooled(&flat, &t, 0..1, 0..9).abs() < 1e-4);
    }
}
