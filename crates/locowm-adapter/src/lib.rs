//! locowm-adapter: Stage 2 of LocoWM, the residual adapter and the controller that
//! composes it.
//!
//! It owns the [`Controller`] interface (one batched, deterministic `act` from the policy
//! observation, which is all evaluation and deployment need) and [`ResidualController`],
//! which composes a frozen base policy π_b, a [`SubstatePredictor`] f and an adapter π_r
//! into `a = a_b + π_r(o, a_b, f(o, a_b))`.
//!
//! [`checkpoint`] is the one place a checkpoint directory is read: the typed, sha256-checked
//! [`checkpoint::Manifest`] and [`checkpoint::load_controller`] with its width checks, shared
//! by training, evaluation and deployment.
//!
//! It depends on locowm-nn, locowm-wm and locowm-spec; it knows nothing of the simulator or
//! of training (the adapter's PPO training is locowm-train's; [`wmqp`] is the WM-QP baseline).
#![warn(missing_docs)]

pub mod checkpoint;
pub mod wmqp;

use locowm_nn::{FirstLayerSplit, InferencePrecision, Mlp, MlpWorkspace, Parallelism};
use locowm_wm::SubstatePredictor;

/// Batched deterministic control: observations in, actions out.
pub trait Controller {
    /// Observation width.
    fn obs_dim(&self) -> usize;
    /// Action width.
    fn action_dim(&self) -> usize;
    /// Writes `batch × action_dim` actions for the rows of `obs`.
    fn act(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]);
    /// Named event counts since it was built (e.g. WM-QP's fallbacks), for evaluation
    /// reports; none by default.
    fn counters(&self) -> Vec<(&'static str, u64)> {
        Vec::new()
    }
    /// Forgets any state carried from step to step (a protocol starts with it, so a controller
    /// evaluated after another suite acts as a freshly loaded one); stateless by default.
    fn reset(&mut self) {}
    /// What the last [`Controller::act`] computed on the way for row `row` of its batch — the
    /// base action, the forecast the correction read and the correction — for flight recorders
    /// and traces; `None` for a controller without parts (a bare policy) or a row it did not act
    /// on.
    fn trace(&self, _row: usize) -> Option<Trace<'_>> {
        None
    }
    /// Splits batch-1 steps by when their inputs are known — deployment's latency path:
    /// `late` lists the observation entries that arrive with a step's frame; the others are
    /// known a step earlier and handed to [`Controller::prime`] between steps, so the step
    /// itself only computes what depends on the late entries. Returns whether the controller
    /// splits (false by default; then `prime` does nothing and `act_primed` is `act`). Call it
    /// after setting the networks' inference precision.
    fn enable_priming(&mut self, _late: &[usize]) -> bool {
        false
    }
    /// Precomputes what the next [`Controller::act_primed`] reads from the known entries of
    /// `next_obs` (its late entries are ignored).
    fn prime(&mut self, _next_obs: &[f32]) {}
    /// One batch-1 step on the whole observation through the primed parts (each recomputed
    /// when the observation's known entries are not the primed ones): `act`'s action up to
    /// the rounding of the first layers' split sums.
    fn act_primed(&mut self, obs: &[f32], action: &mut [f32]) {
        self.act(obs, 1, action);
    }
}

/// One row of a composed controller's last step, as [`Controller::trace`] gives it: the
/// executed action is `base_action + correction`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trace<'a> {
    /// The frozen base policy's mean action a_b.
    pub base_action: &'a [f32],
    /// What the correction read besides o and a_b: the world model's H × 9 forecast, React's
    /// zeros, Recon's 9-value reconstruction.
    pub forecast: &'a [f32],
    /// The correction: the adapter's residual a_r, or WM-QP's δ.
    pub correction: &'a [f32],
}

/// Row `row` of `batch`-row buffers as a [`Trace`] (`None` past the last row).
pub(crate) fn trace_row<'a>(
    base: &'a [f32],
    forecast: &'a [f32],
    correction: &'a [f32],
    row: usize,
    batch: usize,
) -> Option<Trace<'a>> {
    if row >= batch {
        return None;
    }
    let (ad, fd) = (base.len() / batch, forecast.len() / batch);
    Some(Trace {
        base_action: &base[row * ad..(row + 1) * ad],
        forecast: &forecast[row * fd..(row + 1) * fd],
        correction: &correction[row * ad..(row + 1) * ad],
    })
}

/// A bare base policy (its actor's mean) is a controller.
#[derive(Clone, Debug)]
pub struct MlpController {
    /// The actor network.
    pub net: Mlp,
    ws: MlpWorkspace,
    split: Option<FirstLayerSplit>,
}

impl MlpController {
    /// Wraps an actor network.
    pub fn new(net: Mlp) -> Self {
        Self {
            ws: net.workspace(1),
            net,
            split: None,
        }
    }

    /// Its first layer's split, when priming is enabled.
    pub fn split(&self) -> Option<&FirstLayerSplit> {
        self.split.as_ref()
    }
}

impl Controller for MlpController {
    fn obs_dim(&self) -> usize {
        self.net.input_dim()
    }
    fn action_dim(&self) -> usize {
        self.net.output_dim()
    }
    fn act(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]) {
        if self.net.inference_precision() != InferencePrecision::F32 {
            // half or 8-bit weights (`Mlp::set_inference_precision`, deployment): the packed
            // batch-1 kernel, row by row
            self.net.forward_one_rows(obs, batch, &mut self.ws, actions);
            return;
        }
        if self.ws.capacity() < batch {
            self.ws = self.net.workspace(batch);
        }
        actions.copy_from_slice(self.net.forward(obs, batch, &mut self.ws, Parallelism::from_pool()));
    }
    fn enable_priming(&mut self, late: &[usize]) -> bool {
        self.split = self.net.split_first_layer(late).ok();
        self.split.is_some()
    }
    /// With priming enabled, `prime_misses`: steps that computed their first layer whole.
    fn counters(&self) -> Vec<(&'static str, u64)> {
        self.split.iter().map(|s| ("prime_misses", s.misses())).collect()
    }
    fn prime(&mut self, next_obs: &[f32]) {
        if let Some(s) = self.split.as_mut() {
            self.net.prime_one(s, next_obs);
        }
    }
    fn act_primed(&mut self, obs: &[f32], action: &mut [f32]) {
        match self.split.as_mut() {
            Some(s) => action.copy_from_slice(self.net.finish_one(s, obs, &mut self.ws)),
            None => self.act(obs, 1, action),
        }
    }
}

/// The adapter's input rows `[o ‖ a_b ‖ ẑ]` for `batch` rows of the observation, the base
/// action and the forecast (or zeros, or the reconstruction): the one definition of the layout,
/// shared by the evaluated controller and the trained one.
///
/// # Panics
/// If `out` is not `batch × (o + a + z)` wide for the three inputs' widths.
pub fn adapter_input(obs: &[f32], base_action: &[f32], forecast: &[f32], batch: usize, out: &mut [f32]) {
    let (od, ad, fd) = (
        obs.len() / batch.max(1),
        base_action.len() / batch.max(1),
        forecast.len() / batch.max(1),
    );
    let w = od + ad + fd;
    assert_eq!(out.len(), batch * w, "adapter input buffer");
    for r in 0..batch {
        let row = &mut out[r * w..(r + 1) * w];
        row[..od].copy_from_slice(&obs[r * od..(r + 1) * od]);
        row[od..od + ad].copy_from_slice(&base_action[r * ad..(r + 1) * ad]);
        row[od + ad..].copy_from_slice(&forecast[r * fd..(r + 1) * fd]);
    }
}

/// `a = a_b + π_r([o, a_b, ẑ])` with ẑ = f(o, a_b) flattened (H·9 values).
#[derive(Debug)]
pub struct ResidualController<W: SubstatePredictor> {
    /// Frozen base policy.
    pub base: MlpController,
    /// Frozen world model (or a variant that feeds zeros or a reconstruction).
    pub predictor: W,
    /// Residual network; input `obs + action + H·9`, output `action`.
    pub adapter: MlpController,
    base_action: Vec<f32>,
    forecast: Vec<f32>,
    input: Vec<f32>,
    residual: Vec<f32>,
    /// Rows of the last `act`.
    batch: usize,
}

impl<W: SubstatePredictor> ResidualController<W> {
    /// Composes the three parts.
    ///
    /// # Panics
    /// If their widths do not fit together.
    pub fn new(base: Mlp, predictor: W, adapter: Mlp) -> Self {
        let (od, ad) = (base.input_dim(), base.output_dim());
        let fd = predictor.horizon() * locowm_wm::SUBSTATE_DIM;
        assert_eq!(predictor.obs_dim(), od, "predictor obs width vs base policy");
        assert_eq!(predictor.action_dim(), ad, "predictor action width vs base policy");
        assert_eq!(adapter.input_dim(), od + ad + fd, "adapter input width");
        assert_eq!(adapter.output_dim(), ad, "adapter output width");
        Self {
            base: MlpController::new(base),
            predictor,
            adapter: MlpController::new(adapter),
            base_action: Vec::new(),
            forecast: Vec::new(),
            input: Vec::new(),
            residual: Vec::new(),
            batch: 0,
        }
    }
}

impl<W: SubstatePredictor> Controller for ResidualController<W> {
    fn obs_dim(&self) -> usize {
        self.base.obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.base.action_dim()
    }
    fn act(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]) {
        let (od, ad) = (self.obs_dim(), self.action_dim());
        let fd = self.predictor.horizon() * locowm_wm::SUBSTATE_DIM;
        self.base_action.resize(batch * ad, 0.0);
        self.forecast.resize(batch * fd, 0.0);
        self.residual.resize(batch * ad, 0.0);
        self.input.resize(batch * (od + ad + fd), 0.0);
        self.base.act(obs, batch, &mut self.base_action);
        self.predictor
            .predict(obs, &self.base_action, batch, &mut self.forecast);
        adapter_input(
            &obs[..batch * od],
            &self.base_action,
            &self.forecast,
            batch,
            &mut self.input,
        );
        self.adapter.act(&self.input, batch, &mut self.residual);
        for ((a, b), r) in actions.iter_mut().zip(&self.base_action).zip(&self.residual) {
            *a = b + r;
        }
        self.batch = batch;
    }
    fn trace(&self, row: usize) -> Option<Trace<'_>> {
        trace_row(&self.base_action, &self.forecast, &self.residual, row, self.batch)
    }
    /// With priming enabled, `prime_misses` of the base policy, the predictor (when it has a
    /// network) and the adapter.
    fn counters(&self) -> Vec<(&'static str, u64)> {
        match (self.base.split(), self.adapter.split()) {
            (Some(b), Some(a)) => {
                let mut c = vec![("prime_misses_base", b.misses())];
                c.extend(self.predictor.prime_misses().map(|m| ("prime_misses_predictor", m)));
                c.push(("prime_misses_adapter", a.misses()));
                c
            }
            _ => Vec::new(),
        }
    }
    /// Splits all three parts: the base policy on `late`, the predictor on `late` (and the
    /// base action), the adapter on `late`, the base action and the forecast.
    fn enable_priming(&mut self, late: &[usize]) -> bool {
        let (od, ad) = (self.obs_dim(), self.action_dim());
        let fd = self.predictor.horizon() * locowm_wm::SUBSTATE_DIM;
        let adapter_late: Vec<usize> = late.iter().copied().chain(od..od + ad + fd).collect();
        // checked here, so that no part is left split when the whole cannot be
        let mut seen = vec![false; od];
        if !late.iter().all(|&i| i < od && !std::mem::replace(&mut seen[i], true)) {
            return false;
        }
        let ok = self.base.enable_priming(late)
            && self.predictor.enable_priming(late)
            && self.adapter.enable_priming(&adapter_late);
        if ok {
            self.base_action.resize(ad, 0.0);
            self.forecast.resize(fd, 0.0);
            self.residual.resize(ad, 0.0);
            self.input.resize(od + ad + fd, 0.0);
        }
        ok
    }
    fn prime(&mut self, next_obs: &[f32]) {
        let (od, ad) = (self.obs_dim(), self.action_dim());
        self.base.prime(next_obs);
        self.predictor.prime(next_obs);
        // the adapter's known entries: the observation's (its late ones are ignored)
        let fd = self.predictor.horizon() * locowm_wm::SUBSTATE_DIM;
        self.input.resize(od + ad + fd, 0.0);
        self.input[..od].copy_from_slice(next_obs);
        self.input[od..].fill(0.0);
        self.adapter.prime(&self.input);
    }
    fn act_primed(&mut self, obs: &[f32], action: &mut [f32]) {
        let (od, ad) = (self.obs_dim(), self.action_dim());
        let fd = self.predictor.horizon() * locowm_wm::SUBSTATE_DIM;
        self.base_action.resize(ad, 0.0);
        self.forecast.resize(fd, 0.0);
        self.residual.resize(ad, 0.0);
        self.input.resize(od + ad + fd, 0.0);
        self.base.act_primed(obs, &mut self.base_action);
        self.predictor
            .predict_primed(obs, &self.base_action, &mut self.forecast);
        adapter_input(&obs[..od], &self.base_action, &self.forecast, 1, &mut self.input);
        self.adapter.act_primed(&self.input, &mut self.residual);
        for ((a, b), r) in action.iter_mut().zip(&self.base_action).zip(&self.residual) {
            *a = b + r;
        }
        self.batch = 1;
    }
}

/// React's forecast: `H × 9` zeros, whatever the observation (the adapter's input width stays
/// that of LocoWM's, 323).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ZeroForecast {
    /// Forecast horizon H.
    pub horizon: usize,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub action_dim: usize,
}

impl SubstatePredictor for ZeroForecast {
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn action_dim(&self) -> usize {
        self.action_dim
    }
    fn predict(&mut self, _: &[f32], _: &[f32], batch: usize, out: &mut [f32]) {
        out[..batch * self.horizon * locowm_wm::SUBSTATE_DIM].fill(0.0);
    }
    fn enable_priming(&mut self, late_obs: &[usize]) -> bool {
        late_obs.iter().all(|&i| i < self.obs_dim)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use locowm_nn::{MlpConfig, Rng, SeedableRng};
    use locowm_wm::WorldModel;

    /// With a zero-initialised adapter output layer the composite equals the base policy.
    #[test]
    fn zero_initialised_adapter_leaves_the_base_action() {
        let mut rng = Rng::seed_from_u64(1);
        let base = Mlp::new(&MlpConfig::new(&[6, 8, 2]), &mut rng);
        let wm = WorldModel::new(Mlp::new(&MlpConfig::new(&[8, 8, 18]), &mut rng), 6).unwrap();
        let adapter = Mlp::new(
            &MlpConfig {
                sizes: vec![26, 8, 2],
                zero_init_output: true,
            },
            &mut rng,
        );
        let mut c = ResidualController::new(base.clone(), wm, adapter);
        let obs: Vec<f32> = (0..12).map(|i| i as f32 * 0.1).collect();
        let mut a = vec![0.0; 4];
        c.act(&obs, 2, &mut a);
        let mut plain = MlpController::new(base);
        let mut b = vec![0.0; 4];
        plain.act(&obs, 2, &mut b);
        assert_eq!(a, b);
    }

    /// The trace of each row is its base action, forecast and residual, and they compose the
    /// action bit for bit; a bare policy has none.
    #[test]
    fn trace_gives_each_rows_parts() {
        let mut rng = Rng::seed_from_u64(2);
        let base = Mlp::new(&MlpConfig::new(&[6, 8, 2]), &mut rng);
        let mut wm = WorldModel::new(Mlp::new(&MlpConfig::new(&[8, 8, 18]), &mut rng), 6).unwrap();
        let adapter = Mlp::new(&MlpConfig::new(&[26, 8, 2]), &mut rng);
        let mut c = ResidualController::new(base.clone(), wm.clone(), adapter.clone());
        assert!(c.trace(0).is_none(), "no trace before the first step");
        let obs: Vec<f32> = (0..12).map(|i| (i as f32 * 0.37).sin()).collect();
        let mut a = vec![0.0; 4];
        c.act(&obs, 2, &mut a);
        let mut plain = MlpController::new(base);
        for r in 0..2 {
            let t = c.trace(r).expect("row acted on");
            let o = &obs[r * 6..(r + 1) * 6];
            let mut b = [0.0f32; 2];
            plain.act(o, 1, &mut b);
            assert!(t.base_action.iter().zip(&b).all(|(p, q)| (p - q).abs() < 1e-6));
            // one row at a time rounds differently from the batch of two: equal to 1e-5
            let close = |x: &[f32], y: &[f32]| x.iter().zip(y).all(|(p, q)| (p - q).abs() < 1e-5);
            let mut z = [0.0f32; 18];
            wm.predict(o, &b, 1, &mut z);
            assert!(close(t.forecast, &z), "{:?} vs {z:?}", t.forecast);
            let mut input = [0.0f32; 26];
            adapter_input(o, &b, &z, 1, &mut input);
            let mut res = [0.0f32; 2];
            MlpController::new(adapter.clone()).act(&input, 1, &mut res);
            assert!(close(t.correction, &res));
            let sum: Vec<f32> = t.base_action.iter().zip(t.correction).map(|(x, y)| x + y).collect();
            assert_eq!(
                &a[2 * r..2 * r + 2],
                &sum[..],
                "the parts compose the action bit for bit"
            );
        }
        assert!(c.trace(2).is_none());
        assert!(plain.trace(0).is_none());
    }
}
