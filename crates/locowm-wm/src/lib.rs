//! locowm-wm: the action-conditioned world model of LocoWM.
//!
//! It owns the [`SubstatePredictor`] interface — (observation o_t, base action a_b) → the
//! forecast ẑ_{t+1..t+H}, H × 9 values (body angular velocity × 0.25, world-frame base
//! acceleration × 0.25, projected gravity) — the MLP [`WorldModel`] that implements it, and
//! the masked-target rule for training it from rollouts ([`forecast_masks`]).
//!
//! It also trains it ([`WorldModelTrainer`]: masked MSE from rollouts, its own Adam, so no
//! gradient reaches the policy), measures it ([`r_squared`]), and converts a 9-vector into
//! pitch, roll, their rates and world acceleration with the paper's appendix-A formulas
//! ([`SubstateReading::from_substate`]).
//!
//! It depends on locowm-nn only: never on the simulator, so another crate can load the
//! weights and predict with this crate as its only locowm dependency.
#![warn(missing_docs)]

mod substate;
mod train;

pub use substate::SubstateReading;
pub use train::{RolloutTargets, WorldModelTrainer, r_squared, r_squared_pooled, recon_targets, rollout_targets};

use std::path::Path;

use locowm_nn::{EmpiricalNormalizer, FirstLayerSplit, Mlp, MlpWorkspace, NnError};

/// Values per forecast step: angular velocity (3), acceleration (3), projected gravity (3).
pub const SUBSTATE_DIM: usize = 9;

/// Predicts the next `H` substates from an observation and the base action.
pub trait SubstatePredictor {
    /// Forecast horizon H.
    fn horizon(&self) -> usize;
    /// Observation width.
    fn obs_dim(&self) -> usize;
    /// Action width.
    fn action_dim(&self) -> usize;
    /// Writes `batch × H × 9` forecasts (row-major, step-major within a row) for the rows
    /// of `obs` (`batch × obs_dim`) and `base_action` (`batch × action_dim`).
    fn predict(&mut self, obs: &[f32], base_action: &[f32], batch: usize, out: &mut [f32]);
    /// Splits the batch-1 pass by when its inputs are known (deployment's latency path, see
    /// `locowm_nn::FirstLayerSplit`): `late_obs` lists the observation entries that arrive
    /// with a step (the base action always does). Returns whether the predictor splits: false
    /// by default, or for an entry outside the observation; then [`SubstatePredictor::prime`]
    /// does nothing and [`SubstatePredictor::predict_primed`] is `predict` on one row.
    fn enable_priming(&mut self, _late_obs: &[usize]) -> bool {
        false
    }
    /// Precomputes what the next [`SubstatePredictor::predict_primed`] reads from the known
    /// entries of `next_obs` (its late entries are ignored).
    fn prime(&mut self, _next_obs: &[f32]) {}
    /// One row's forecast, reusing the primed part when the observation's known entries are
    /// the primed ones (else computing it whole).
    fn predict_primed(&mut self, obs: &[f32], base_action: &[f32], out: &mut [f32]) {
        self.predict(obs, base_action, 1, out);
    }
    /// With priming enabled, the primed predictions that computed their first layer whole
    /// (`locowm_nn::FirstLayerSplit::misses`); `None` when the predictor has no split.
    fn prime_misses(&self) -> Option<u64> {
        None
    }
}

/// The MLP world model `(obs ‖ action) → H·9`. Saved as an `Mlp` file (loadable into
/// `torch.nn.Sequential`) with the observation width in the file's metadata.
///
/// Optionally the input row is first normalised by running statistics
/// ([`WorldModel::with_input_normalization`], rsl_rl's `EmpiricalNormalization`:
/// `(x − mean) / (std + 0.01)`), merged from every rollout the model trains on
/// ([`WorldModel::observe`]) and saved with the weights as the tensors `input_norm.mean` and
/// `input_norm.var` (such a file loads into torch with `strict=False`, and the caller
/// normalises). The reference model has none.
#[derive(Clone, Debug)]
pub struct WorldModel {
    /// The network; input `obs_dim + action_dim`, output `H·9`.
    pub net: Mlp,
    obs_dim: usize,
    horizon: usize,
    input_norm: Option<EmpiricalNormalizer>,
    input: Vec<f32>,
    ws: MlpWorkspace,
    jac_ws: Option<locowm_nn::JacobianWorkspace>,
    jac_rows_ws: Option<(usize, locowm_nn::JacobianWorkspace)>,
    /// The first layer split for primed batch-1 passes ([`SubstatePredictor::enable_priming`]).
    split: Option<FirstLayerSplit>,
}

impl WorldModel {
    /// Wraps a network whose input is `obs_dim + action_dim` wide and whose output is a
    /// multiple of 9.
    pub fn new(net: Mlp, obs_dim: usize) -> Result<Self, NnError> {
        let out = net.output_dim();
        if !out.is_multiple_of(SUBSTATE_DIM) || net.input_dim() <= obs_dim {
            return Err(NnError::Config {
                what: "world model".into(),
                reason: format!(
                    "network {:?} cannot map obs_dim {obs_dim} + actions to H × {SUBSTATE_DIM}",
                    net.sizes()
                ),
            });
        }
        Ok(Self {
            ws: net.workspace(1),
            horizon: out / SUBSTATE_DIM,
            obs_dim,
            input_norm: None,
            input: Vec::new(),
            jac_ws: None,
            jac_rows_ws: None,
            split: None,
            net,
        })
    }

    /// The same model with a fresh input normaliser (mean 0, variance 1, nothing merged yet:
    /// the identity up to the 0.01 added to the std until [`WorldModel::observe`] runs).
    pub fn with_input_normalization(mut self) -> Self {
        self.input_norm = Some(EmpiricalNormalizer::new(self.net.input_dim()));
        self
    }

    /// The input normaliser, if the model has one.
    pub fn input_normalizer(&self) -> Option<&EmpiricalNormalizer> {
        self.input_norm.as_ref()
    }

    /// Merges the `batch` rows of (`obs` ‖ `base_action`) into the input normaliser's
    /// statistics; does nothing for a model without one.
    pub fn observe(&mut self, obs: &[f32], base_action: &[f32], batch: usize) {
        if self.input_norm.is_none() {
            return;
        }
        self.fill_input(obs, base_action, batch);
        if let Some(n) = &mut self.input_norm {
            n.update(&self.input[..batch * self.net.input_dim()]);
        }
    }

    /// One row's forecast `ẑ(o, a)` (`H·9`) and its Jacobian with respect to the action,
    /// `∂ẑ/∂a` (`H·9 × action_dim`, row-major), by forward mode through the network (and the
    /// input normaliser's per-column scale, when there is one). Allocation-free after the
    /// first call.
    ///
    /// # Panics
    /// On shapes that do not match the model.
    pub fn forecast_jacobian(&mut self, obs: &[f32], action: &[f32], forecast: &mut [f32], jac: &mut [f32]) {
        use crate::SubstatePredictor;
        let (od, ad) = (self.obs_dim, self.action_dim());
        self.fill_input(obs, action, 1);
        if let Some(n) = &self.input_norm {
            n.apply(&mut self.input);
        }
        let ws = self.jac_ws.get_or_insert_with(|| self.net.jacobian_workspace(ad));
        self.net.input_jacobian(&self.input, od, ws, forecast, jac);
        if let Some(n) = &self.input_norm {
            for c in 0..ad {
                let scale = 1.0 / (n.var[od + c].sqrt() + n.eps);
                for r in 0..forecast.len() {
                    jac[r * ad + c] *= scale;
                }
            }
        }
    }

    /// [`WorldModel::forecast_jacobian`] for the forecast rows `rows` only, by reverse mode
    /// (`rows.len() × action_dim`): WM-QP needs the 10 projected-gravity x/y rows of 45,
    /// fewer adjoints than the 16 forward tangents. Allocation-free after the first call with
    /// as many rows.
    ///
    /// # Panics
    /// On shapes that do not match the model.
    pub fn forecast_jacobian_rows(
        &mut self,
        obs: &[f32],
        action: &[f32],
        rows: &[usize],
        forecast: &mut [f32],
        jac: &mut [f32],
    ) {
        use crate::SubstatePredictor;
        let (od, ad) = (self.obs_dim, self.action_dim());
        self.fill_input(obs, action, 1);
        if let Some(n) = &self.input_norm {
            n.apply(&mut self.input);
        }
        if self.jac_rows_ws.as_ref().is_none_or(|(m, _)| *m < rows.len()) {
            self.jac_rows_ws = Some((rows.len(), self.net.jacobian_workspace_rows(ad, rows.len())));
        }
        let (_, ws) = self.jac_rows_ws.as_mut().expect("set above");
        self.net.input_jacobian_rows(&self.input, rows, od, ws, forecast, jac);
        if let Some(n) = &self.input_norm {
            for c in 0..ad {
                let scale = 1.0 / (n.var[od + c].sqrt() + n.eps);
                for r in 0..rows.len() {
                    jac[r * ad + c] *= scale;
                }
            }
        }
    }

    /// Normalises rows of the network's input in place (nothing without a normaliser).
    pub(crate) fn normalize_rows(&self, rows: &mut [f32]) {
        if let Some(n) = &self.input_norm {
            n.apply(rows);
        }
    }

    /// `self.input` = the rows of (`obs` ‖ `base_action`).
    fn fill_input(&mut self, obs: &[f32], base_action: &[f32], batch: usize) {
        use crate::SubstatePredictor;
        let (od, ad) = (self.obs_dim, self.action_dim());
        assert_eq!(obs.len(), batch * od, "world model: obs shape");
        assert_eq!(base_action.len(), batch * ad, "world model: action shape");
        self.input.resize(batch * (od + ad), 0.0);
        for r in 0..batch {
            let row = &mut self.input[r * (od + ad)..(r + 1) * (od + ad)];
            row[..od].copy_from_slice(&obs[r * od..(r + 1) * od]);
            row[od..].copy_from_slice(&base_action[r * ad..(r + 1) * ad]);
        }
    }

    /// A freshly initialised model `(obs_dim + action_dim) → hidden… → horizon·9` with
    /// PyTorch's default initialisation from `seed` (LocoWM: hidden [512, 256, 128], H = 5).
    pub fn init(obs_dim: usize, action_dim: usize, hidden: &[usize], horizon: usize, seed: u64) -> Self {
        use locowm_nn::SeedableRng;
        let mut sizes = vec![obs_dim + action_dim];
        sizes.extend(hidden);
        sizes.push(horizon * SUBSTATE_DIM);
        let net = Mlp::new(
            &locowm_nn::MlpConfig::new(&sizes),
            &mut locowm_nn::Rng::seed_from_u64(seed),
        );
        Self::new(net, obs_dim).expect("sizes are consistent by construction")
    }

    /// Loads a world model saved by [`WorldModel::save`].
    pub fn load(path: &Path) -> Result<Self, NnError> {
        let mut f = locowm_nn::TensorFile::load(path)?;
        let bad = |field: &str, reason: String| NnError::Checkpoint {
            path: path.to_path_buf(),
            field: field.into(),
            reason,
        };
        let od = f.meta(path, "obs_dim")?;
        let obs_dim = od
            .parse()
            .map_err(|_| bad("obs_dim", format!("not an integer: {od:?}")))?;
        let net = Mlp::take_from(path, &mut f)?;
        let d = net.input_dim();
        let mut model = Self::new(net, obs_dim).map_err(|e| bad("architecture", e.to_string()))?;
        if f.metadata.keys().any(|k| k.starts_with("input_norm.")) {
            let count = f.meta(path, "input_norm.count")?;
            let count = count
                .parse()
                .map_err(|_| bad("input_norm.count", format!("not an integer: {count:?}")))?;
            let eps = f.meta(path, "input_norm.eps")?;
            let eps: f32 = eps
                .parse()
                .ok()
                .filter(|e: &f32| e.is_finite() && *e > 0.0)
                .ok_or_else(|| bad("input_norm.eps", format!("not a positive number: {eps:?}")))?;
            let mean = f.take(path, "input_norm.mean", &[d])?;
            let var = f.take(path, "input_norm.var", &[d])?;
            if let Some(i) = mean.iter().position(|m| !m.is_finite()) {
                return Err(bad("input_norm.mean", format!("entry {i} is {}", mean[i])));
            }
            if let Some(i) = var.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err(bad(
                    "input_norm.var",
                    format!("entry {i} is {}, not a variance", var[i]),
                ));
            }
            model.input_norm = Some(EmpiricalNormalizer {
                mean,
                var,
                count,
                eps,
                until: None,
            });
        }
        f.expect_empty(path)?;
        Ok(model)
    }

    /// Saves the network with its observation width and horizon in the metadata.
    pub fn save(&self, path: &Path) -> Result<(), NnError> {
        let mut f = locowm_nn::TensorFile {
            metadata: self.net.metadata(),
            ..Default::default()
        };
        f.metadata.insert("obs_dim".into(), self.obs_dim.to_string());
        f.metadata.insert("horizon".into(), self.horizon.to_string());
        f.metadata.insert(
            "substate".into(),
            "ang_vel_b*0.25,lin_acc_w*0.25,projected_gravity_b".into(),
        );
        self.net.write_tensors("", &mut f);
        if let Some(n) = &self.input_norm {
            let d = n.mean.len();
            f.insert("input_norm.mean", &[d], &n.mean);
            f.insert("input_norm.var", &[d], &n.var);
            f.metadata.insert("input_norm.count".into(), n.count.to_string());
            f.metadata.insert("input_norm.eps".into(), format!("{:?}", n.eps));
        }
        f.save(path)
    }
}

impl SubstatePredictor for WorldModel {
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn action_dim(&self) -> usize {
        self.net.input_dim() - self.obs_dim
    }
    fn predict(&mut self, obs: &[f32], base_action: &[f32], batch: usize, out: &mut [f32]) {
        self.fill_input(obs, base_action, batch);
        if let Some(n) = &self.input_norm {
            n.apply(&mut self.input);
        }
        if self.net.inference_precision() != locowm_nn::InferencePrecision::F32 {
            // half or 8-bit weights, row by row on the batch-1 path, as
            // `locowm_adapter::MlpController` takes them
            self.net.forward_one_rows(&self.input, batch, &mut self.ws, out);
            return;
        }
        if self.ws.capacity() < batch {
            self.ws = self.net.workspace(batch);
        }
        let par = locowm_nn::Parallelism::from_pool();
        out.copy_from_slice(self.net.forward(&self.input, batch, &mut self.ws, par));
    }
    fn enable_priming(&mut self, late_obs: &[usize]) -> bool {
        let (od, ad) = (self.obs_dim, self.action_dim());
        if late_obs.iter().any(|&i| i >= od) {
            return false;
        }
        let late: Vec<usize> = late_obs.iter().copied().chain(od..od + ad).collect();
        self.split = self.net.split_first_layer(&late).ok();
        self.split.is_some()
    }
    fn prime(&mut self, next_obs: &[f32]) {
        let Some(split) = self.split.as_mut() else { return };
        let od = self.obs_dim;
        assert_eq!(next_obs.len(), od, "world model: obs shape");
        self.input.resize(self.net.input_dim(), 0.0);
        self.input[..od].copy_from_slice(next_obs);
        self.input[od..].fill(0.0);
        if let Some(n) = &self.input_norm {
            n.apply(&mut self.input);
        }
        self.net.prime_one(split, &self.input);
    }
    fn prime_misses(&self) -> Option<u64> {
        self.split.as_ref().map(FirstLayerSplit::misses)
    }
    fn predict_primed(&mut self, obs: &[f32], base_action: &[f32], out: &mut [f32]) {
        if self.split.is_none() {
            return self.predict(obs, base_action, 1, out);
        }
        self.fill_input(obs, base_action, 1);
        if let Some(n) = &self.input_norm {
            n.apply(&mut self.input);
        }
        let split = self.split.as_mut().expect("checked above");
        out.copy_from_slice(self.net.finish_one(split, &self.input, &mut self.ws));
    }
}

/// Validity masks for H-step targets over a `steps`-long rollout of one environment:
/// `mask[t·H + k]` is true iff none of `done[t..=t+k]` is set and `t + k < steps`, so a
/// target never crosses an episode end nor the rollout boundary (see [`rollout_targets`]).
pub fn forecast_masks(done: &[bool], horizon: usize) -> Vec<bool> {
    rollout_targets(&vec![0.0; done.len() * SUBSTATE_DIM], done, 1, horizon).mask
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference's unit case: dones [0,1,0,0], H = 3.
    #[test]
    fn masks_match_the_reference_case() {
        let m = forecast_masks(&[false, true, false, false], 3);
        let rows: Vec<&[bool]> = m.chunks(3).collect();
        assert_eq!(rows[0], [true, false, false]);
        assert_eq!(rows[1], [false, false, false]);
        assert_eq!(rows[2], [true, true, false]);
        assert_eq!(rows[3], [true, false, false]);
    }

    /// A one-layer model 3 → 9 whose output c is input c mod 3 (weights 1) plus bias c/10.
    fn pass_through(with_norm: bool) -> WorldModel {
        let mut params = vec![0.0f32; 9 * 3 + 9];
        for c in 0..9 {
            params[c * 3 + c % 3] = 1.0;
            params[27 + c] = c as f32 / 10.0;
        }
        let m = WorldModel::new(Mlp::from_params(&[3, 9], params).unwrap(), 2).unwrap();
        if with_norm { m.with_input_normalization() } else { m }
    }

    /// rows (1, 2 | 3) and (3, 6 | 9): mean (2, 4, 6), biased variance (1, 4, 9); the
    /// normalised row is (x − mean) / (std + 0.01).
    #[test]
    fn input_normalisation_by_hand() {
        let (obs, act) = ([1.0f32, 2.0, 3.0, 6.0], [3.0f32, 9.0]);
        let mut m = pass_through(true);
        m.observe(&obs, &act, 2);
        let n = m.input_normalizer().unwrap();
        assert_eq!(
            (n.mean.as_slice(), n.var.as_slice(), n.count),
            (&[2.0, 4.0, 6.0][..], &[1.0, 4.0, 9.0][..], 2)
        );
        let mut out = [0.0f32; 18];
        m.predict(&obs, &act, 2, &mut out);
        let want = [
            -1.0 / 1.01,
            -2.0 / 2.01,
            -3.0 / 3.01,
            1.0 / 1.01,
            2.0 / 2.01,
            3.0 / 3.01,
        ];
        for r in 0..2 {
            for c in 0..9 {
                let w = want[r * 3 + c % 3] + c as f32 / 10.0;
                assert!(
                    (out[r * 9 + c] - w).abs() < 1e-6,
                    "row {r} comp {c}: {} vs {w}",
                    out[r * 9 + c]
                );
            }
        }
        // without a normaliser, observe changes nothing and predict sees the raw input
        let mut raw = pass_through(false);
        raw.observe(&obs, &act, 2);
        assert!(raw.input_normalizer().is_none());
        raw.predict(&obs, &act, 2, &mut out);
        assert_eq!(out[9..12], [3.0, 6.1, 9.2]);
    }

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("locowm-wm-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join("wm.safetensors")
    }

    #[test]
    fn the_normaliser_is_saved_and_checked_on_load() {
        let mut m = pass_through(true);
        m.observe(&[1.0, 2.0, 3.0, 6.0], &[3.0, 9.0], 2);
        let p = tmp("norm");
        m.save(&p).unwrap();
        let mut back = WorldModel::load(&p).unwrap();
        assert_eq!(back.input_normalizer(), m.input_normalizer());
        let (mut a, mut b) = ([0.0f32; 9], [0.0f32; 9]);
        m.predict(&[0.5, 0.5], &[0.5], 1, &mut a);
        back.predict(&[0.5, 0.5], &[0.5], 1, &mut b);
        assert_eq!(a, b);
        // a model without one stays without one
        pass_through(false).save(&p).unwrap();
        assert!(WorldModel::load(&p).unwrap().input_normalizer().is_none());
        // bad fields are errors naming them
        let broken = |edit: &dyn Fn(&mut locowm_nn::TensorFile)| {
            m.save(&p).unwrap();
            let mut f = locowm_nn::TensorFile::load(&p).unwrap();
            edit(&mut f);
            f.save(&p).unwrap();
            WorldModel::load(&p).unwrap_err().to_string()
        };
        let e = broken(&|f| {
            f.metadata.insert("input_norm.count".into(), "two".into());
        });
        assert!(e.contains("input_norm.count") && e.contains("wm.safetensors"), "{e}");
        let e = broken(&|f| {
            f.metadata.insert("input_norm.eps".into(), "-1".into());
        });
        assert!(e.contains("input_norm.eps"), "{e}");
        let e = broken(&|f| f.insert("input_norm.var", &[3], &[1.0, -4.0, 9.0]));
        assert!(e.contains("input_norm.var") && e.contains("entry 1"), "{e}");
        let e = broken(&|f| f.insert("input_norm.mean", &[2], &[0.0, 0.0]));
        assert!(e.contains("input_norm.mean") && e.contains("shape"), "{e}");
        let e = broken(&|f| {
            f.metadata.remove("input_norm.count");
        });
        assert!(e.contains("input_norm.count"), "tensors without their count: {e}");
        let e = broken(&|f| {
            f.metadata.remove("input_norm.count");
            f.tensors.remove("input_norm.mean");
            f.tensors.remove("input_norm.var");
        });
        assert!(
            e.contains("input_norm.count"),
            "an eps alone is not a file without a normaliser: {e}"
        );
        let _ = std::fs::remove_dir_all(p.parent().unwrap());
    }

    /// Training a normalised model is training the bare network on normalised inputs: the
    /// same steps give the same weights.
    #[test]
    fn training_sees_the_normalised_input() {
        use locowm_nn::RngExt as _;
        use locowm_nn::{MlpConfig, Rng, SeedableRng};
        let mut rng = Rng::seed_from_u64(5);
        let (od, ad, n) = (3usize, 2usize, 64usize);
        let obs: Vec<f32> = (0..n * od).map(|_| rng.random_range(-2.0f32..5.0)).collect();
        let act: Vec<f32> = (0..n * ad).map(|_| rng.random_range(-0.1f32..0.1)).collect();
        let recorded: Vec<f32> = (0..n * 9).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let t = crate::rollout_targets(&recorded, &vec![false; n], n, 1);
        let net = Mlp::new(&MlpConfig::new(&[od + ad, 16, 9]), &mut rng);
        let init = net.params().to_vec();
        let mut normed = WorldModel::new(net.clone(), od).unwrap().with_input_normalization();
        normed.observe(&obs, &act, n);
        let mut rows: Vec<f32> = (0..n)
            .flat_map(|r| {
                obs[r * od..][..od]
                    .iter()
                    .chain(&act[r * ad..][..ad])
                    .copied()
                    .collect::<Vec<_>>()
            })
            .collect();
        normed.input_normalizer().unwrap().apply(&mut rows);
        let (nobs, nact): (Vec<f32>, Vec<f32>) = {
            let (mut o, mut a) = (Vec::new(), Vec::new());
            for r in rows.chunks(od + ad) {
                o.extend_from_slice(&r[..od]);
                a.extend_from_slice(&r[od..]);
            }
            (o, a)
        };
        let mut a = crate::WorldModelTrainer::new(normed);
        let mut b = crate::WorldModelTrainer::new(WorldModel::new(net, od).unwrap());
        a.train(&obs, &act, &t, 2, 4, &mut Rng::seed_from_u64(9));
        b.train(&nobs, &nact, &t, 2, 4, &mut Rng::seed_from_u64(9));
        assert_eq!(a.model.net.params(), b.model.net.params());
        assert_ne!(a.model.net.params(), init.as_slice(), "the steps moved the weights");
    }

    #[test]
    fn rejects_a_network_of_the_wrong_shape() {
        use locowm_nn::{MlpConfig, Rng, SeedableRng};
        let net = Mlp::new(&MlpConfig::new(&[10, 8, 10]), &mut Rng::seed_from_u64(0));
        assert!(WorldModel::new(net, 6).is_err());
        let net = Mlp::new(&MlpConfig::new(&[10, 8, 18]), &mut Rng::seed_from_u64(0));
        let wm = WorldModel::new(net, 6).unwrap();
        assert_eq!((wm.horizon(), wm.action_dim()), (2, 4));
    }
}
