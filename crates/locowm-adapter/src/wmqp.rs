//! WM-QP: an online-optimisation baseline on the frozen world model (issue 21). At every
//! control step, for each robot:
//!
//! 1. the frozen base action `a_b = π_b(o)` and the world model's forecast `ẑ(o, a_b)`;
//! 2. the forecast linearised around `a_b`: `ẑ(a_b + δ) ≈ ẑ(a_b) + J δ`, `J = ∂ẑ/∂a`; the
//!    QP reads only the 10 projected-gravity x/y rows of the 45, so they are pulled back by
//!    reverse mode ([`WorldModel::forecast_jacobian_rows`]: 10 adjoints, where forward mode
//!    needs 16 tangents for the whole 45 × 16);
//! 3. the QP, solved by clarabel,
//!    `min_δ Σ_k w_k ‖P(ẑ_k + J_k δ) − g*‖² + λ‖δ‖² + μ‖δ − δ_prev‖²`
//!    subject to `lo ≤ δ ≤ hi`, where `P` picks the projected-gravity x/y of forecast step k,
//!    `g*` is the ideal gravity of the commanded acceleration (paper appendix A), and the box
//!    is `±bound` intersected with the joint limits of `a_b + δ`;
//! 4. the action `a_b + δ*`.
//!
//! Each robot keeps its clarabel solver between steps and only its data change (clarabel
//! reuses the problem structure; an interior-point method has no primal warm start).
//! A QP that is infeasible, fails or runs out of its time budget, and any non-finite input,
//! gives `δ = 0`, and is counted ([`WmQpCounters`]); a non-finite observation's base action
//! is itself NaN, so the caller sees it.

use std::path::Path;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};
use locowm_nn::{Mlp, MlpWorkspace, Parallelism};
use locowm_spec::{ACTIONS, HISTORY, IDEAL_GRAVITY_DEAD_BAND, IDEAL_GRAVITY_GAIN, POLICY_OBS, SUBSTATE, obs};
use locowm_wm::{SubstatePredictor, WorldModel};
use serde::{Deserialize, Serialize};

use crate::Controller;

/// Offset of the projected-gravity x/y in one forecast step (angular velocity, acceleration,
/// gravity: 3 each).
const GRAVITY_XY: usize = 6;
/// Gravity in the ideal tilt, m/s².
const G: f64 = 9.81;

/// The `[wmqp]` section of `wmqp.toml`: every weight, bound and budget, no defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WmQpSettings {
    /// `w_k` for each forecast step k = 1 … H.
    pub weights: Vec<f64>,
    /// λ, the pull of δ towards 0.
    pub lambda: f64,
    /// μ, the pull of δ towards the previous step's δ.
    pub mu: f64,
    /// Largest |δ| per action, raw action units.
    pub bound: f64,
    /// Lowest raw action per joint (the joint limits in action units; wheels: speed limits).
    pub action_lower: Vec<f64>,
    /// Highest raw action per joint.
    pub action_upper: Vec<f64>,
    /// Control period, s (the commanded acceleration is a difference of commands over it).
    pub control_dt: f64,
    /// The commanded acceleration is the command difference over this many frames of the
    /// observation's command history (1 … HISTORY − 1), clipped to ±`accel_max`.
    pub accel_frames: usize,
    /// Largest commanded acceleration used for g*, m/s².
    pub accel_max: f64,
    /// clarabel's time budget per QP, s.
    pub time_limit_s: f64,
    /// clarabel's iteration budget per QP.
    pub max_iter: u32,
}

/// `wmqp.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WmQpFile {
    /// The settings.
    pub wmqp: WmQpSettings,
}

/// Why WM-QP settings were refused.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("wmqp.{field}: {reason}")]
pub struct WmQpError {
    /// The field.
    pub field: &'static str,
    /// What is wrong.
    pub reason: String,
}

fn bad(field: &'static str, reason: impl Into<String>) -> WmQpError {
    WmQpError {
        field,
        reason: reason.into(),
    }
}

impl WmQpSettings {
    /// Checks every field for a world model of horizon `horizon`.
    pub fn validate(&self, horizon: usize) -> Result<(), WmQpError> {
        let finite = |field: &'static str, v: f64, lo: f64| -> Result<(), WmQpError> {
            if v.is_finite() && v >= lo {
                Ok(())
            } else {
                Err(bad(field, format!("{v} must be a finite number ≥ {lo}")))
            }
        };
        if self.weights.len() != horizon {
            return Err(bad(
                "weights",
                format!("expected {horizon} (one per forecast step), got {}", self.weights.len()),
            ));
        }
        for &w in &self.weights {
            finite("weights", w, 0.0)?;
        }
        finite("lambda", self.lambda, 0.0)?;
        finite("mu", self.mu, 0.0)?;
        if self.lambda + self.mu <= 0.0 {
            return Err(bad(
                "lambda",
                "lambda + mu must be positive (the QP must be strictly convex)",
            ));
        }
        finite("bound", self.bound, 0.0)?;
        for (field, v) in [
            ("action_lower", &self.action_lower),
            ("action_upper", &self.action_upper),
        ] {
            if v.len() != ACTIONS {
                return Err(bad(field, format!("expected {ACTIONS} values, got {}", v.len())));
            }
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(bad(field, format!("{x} is not finite")));
            }
        }
        if let Some(k) = (0..ACTIONS).find(|&k| self.action_lower[k] > self.action_upper[k]) {
            return Err(bad(
                "action_lower",
                format!(
                    "joint {k}: lower {} > upper {}",
                    self.action_lower[k], self.action_upper[k]
                ),
            ));
        }
        if !(self.control_dt.is_finite() && self.control_dt > 0.0) {
            return Err(bad("control_dt", format!("{} must be positive", self.control_dt)));
        }
        if !(1..HISTORY).contains(&self.accel_frames) {
            return Err(bad(
                "accel_frames",
                format!("{} must be in 1..{HISTORY}", self.accel_frames),
            ));
        }
        finite("accel_max", self.accel_max, 0.0)?;
        if !(self.time_limit_s.is_finite() && self.time_limit_s > 0.0) {
            return Err(bad("time_limit_s", format!("{} must be positive", self.time_limit_s)));
        }
        if self.max_iter == 0 {
            return Err(bad("max_iter", "must be at least 1"));
        }
        Ok(())
    }

    /// Reads and validates `path` (`wmqp.toml`); the error names the field (the caller adds
    /// the file).
    pub fn load(path: &Path, horizon: usize) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
        let file: WmQpFile = toml::from_str(&text).map_err(|e| e.to_string())?;
        file.wmqp.validate(horizon).map_err(|e| e.to_string())?;
        Ok(file.wmqp)
    }
}

/// What happened to the QPs so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct WmQpCounters {
    /// QPs solved (clarabel: solved or almost solved).
    pub solved: u64,
    /// Box empty (the base action outside the joint limits by more than the bound) or
    /// clarabel reported infeasibility: δ = 0.
    pub infeasible: u64,
    /// clarabel stopped on its time or iteration budget, or numerically: δ = 0.
    pub failed: u64,
    /// Non-finite observation, base action, forecast or Jacobian: δ = 0.
    pub nonfinite: u64,
}

/// One robot's QP and its persistent clarabel solver (only the data change between steps).
#[derive(Default)]
pub struct QpSolver {
    solver: Option<DefaultSolver<f64>>,
    /// Upper triangle of P, column-major (clarabel's CSC order).
    p_nz: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
}

impl std::fmt::Debug for QpSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpSolver")
            .field("warm", &self.solver.is_some())
            .finish_non_exhaustive()
    }
}

/// The QP's inputs for one robot.
#[derive(Clone, Copy, Debug)]
pub struct QpInput<'a> {
    /// The forecast ẑ(o, a_b), `H × 9`.
    pub forecast: &'a [f32],
    /// ∂ẑ/∂a of the projected-gravity x/y rows only, `2H × 16` row-major (row `2k + c` is
    /// component c of forecast step k).
    pub jac: &'a [f32],
    /// The ideal projected gravity's x/y, g*.
    pub g: [f64; 2],
    /// The base action.
    pub a_b: &'a [f32],
    /// The previous step's δ.
    pub prev: &'a [f64; ACTIONS],
}

impl QpSolver {
    /// Solves the QP of `input` under `s`; `None` (δ = 0) on a fallback, which is counted.
    pub fn solve(
        &mut self,
        s: &WmQpSettings,
        input: QpInput<'_>,
        counters: &mut WmQpCounters,
    ) -> Option<[f64; ACTIONS]> {
        let QpInput {
            forecast,
            jac,
            g,
            a_b,
            prev,
        } = input;
        let h = s.weights.len();
        if forecast.len() != h * SUBSTATE
            || jac.len() != 2 * h * ACTIONS
            || a_b.len() != ACTIONS
            || !(forecast.iter().all(|v| v.is_finite())
                && jac.iter().all(|v| v.is_finite())
                && a_b.iter().all(|v| v.is_finite())
                && g.iter().all(|v| v.is_finite())
                && prev.iter().all(|v| v.is_finite()))
        {
            counters.nonfinite += 1;
            return None;
        }
        // the box: ±bound ∩ joint limits of a_b + δ
        let mut lo = [0.0f64; ACTIONS];
        let mut hi = [0.0f64; ACTIONS];
        for k in 0..ACTIONS {
            lo[k] = (-s.bound).max(s.action_lower[k] - f64::from(a_b[k]));
            hi[k] = s.bound.min(s.action_upper[k] - f64::from(a_b[k]));
            if lo[k] > hi[k] {
                counters.infeasible += 1;
                return None;
            }
        }
        // H = Σ w_k J_kᵀ J_k + (λ + μ) I over the gravity-x/y rows; P = 2H,
        // q = 2(Σ w_k J_kᵀ (P ẑ_k − g*) − μ δ_prev)
        let mut hm = [[0.0f64; ACTIONS]; ACTIONS];
        let mut lin = [0.0f64; ACTIONS];
        for (k, &w) in s.weights.iter().enumerate() {
            for c in 0..2 {
                let row = k * SUBSTATE + GRAVITY_XY + c;
                let jr = &jac[(2 * k + c) * ACTIONS..(2 * k + c + 1) * ACTIONS];
                let e = f64::from(forecast[row]) - g[c];
                for i in 0..ACTIONS {
                    let ji = f64::from(jr[i]);
                    lin[i] += w * ji * e;
                    for j in i..ACTIONS {
                        hm[i][j] += w * ji * f64::from(jr[j]);
                    }
                }
            }
        }
        self.p_nz.resize(ACTIONS * (ACTIONS + 1) / 2, 0.0);
        self.q.resize(ACTIONS, 0.0);
        self.b.resize(2 * ACTIONS, 0.0);
        let mut at = 0;
        for j in 0..ACTIONS {
            for (i, hrow) in hm.iter().enumerate().take(j + 1) {
                let diag = if i == j { s.lambda + s.mu } else { 0.0 };
                self.p_nz[at] = 2.0 * (hrow[j] + diag);
                at += 1;
            }
            self.q[j] = 2.0 * (lin[j] - s.mu * prev[j]);
            self.b[j] = hi[j];
            self.b[ACTIONS + j] = -lo[j];
        }
        if let Some(solver) = &mut self.solver {
            let ok = solver.update_P(&self.p_nz).is_ok()
                && solver.update_q(&self.q).is_ok()
                && solver.update_b(&self.b).is_ok();
            if !ok {
                self.solver = None;
            }
        }
        if self.solver.is_none() {
            let settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .presolve_enable(false)
                .input_sparse_dropzeros(false)
                .time_limit(s.time_limit_s)
                .max_iter(s.max_iter)
                .build()
                .expect("the fixed fields of clarabel's settings are valid");
            let p = triu_pattern(ACTIONS, &self.p_nz);
            let a = box_matrix(ACTIONS);
            let cones = [NonnegativeConeT(2 * ACTIONS)];
            match DefaultSolver::new(&p, &self.q, &a, &self.b, &cones, settings) {
                Ok(solver) => self.solver = Some(solver),
                Err(_) => {
                    counters.failed += 1;
                    return None;
                }
            }
        }
        let solver = self.solver.as_mut().expect("built above");
        solver.solve();
        let sol = &solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved if sol.x.iter().all(|v| v.is_finite()) => {
                counters.solved += 1;
                // an interior-point solution may sit a tolerance outside its box
                Some(std::array::from_fn(|k| sol.x[k].clamp(lo[k], hi[k])))
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                counters.infeasible += 1;
                None
            }
            _ => {
                counters.failed += 1;
                None
            }
        }
    }
}

/// One robot's QP and previous δ.
#[derive(Debug, Default)]
struct RowQp {
    qp: QpSolver,
    prev: [f64; ACTIONS],
}

/// The WM-QP controller.
pub struct WmQpController {
    base: Mlp,
    base_ws: MlpWorkspace,
    wm: WorldModel,
    settings: WmQpSettings,
    qps: Vec<RowQp>,
    forecast: Vec<f32>,
    jac: Vec<f32>,
    /// The forecast rows the QP reads: projected gravity x/y of every step.
    rows: Vec<usize>,
    counters: WmQpCounters,
    /// The last `act`'s rows for [`Controller::trace`]: a_b, ẑ (NaN where none was computed), δ.
    trace_base: Vec<f32>,
    trace_forecast: Vec<f32>,
    trace_delta: Vec<f32>,
    batch: usize,
}

impl std::fmt::Debug for WmQpController {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WmQpController")
            .field("settings", &self.settings)
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

/// The dense upper-triangular `n × n` pattern in CSC order.
fn triu_pattern(n: usize, values: &[f64]) -> CscMatrix<f64> {
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    for c in 0..n {
        rowval.extend(0..=c);
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, values.to_vec())
}

/// `A = [I; −I]` (2n × n): `δ + s = hi`, `−δ + s = −lo`, `s ≥ 0`.
fn box_matrix(n: usize) -> CscMatrix<f64> {
    let colptr = (0..=n).map(|c| 2 * c).collect();
    let rowval = (0..n).flat_map(|c| [c, n + c]).collect();
    let nzval = (0..n).flat_map(|_| [1.0, -1.0]).collect();
    CscMatrix::new(2 * n, n, colptr, rowval, nzval)
}

impl WmQpController {
    /// WM-QP on a frozen base policy and world model.
    pub fn new(base: Mlp, wm: WorldModel, settings: WmQpSettings) -> Result<Self, WmQpError> {
        if base.input_dim() != POLICY_OBS || base.output_dim() != ACTIONS {
            return Err(bad(
                "actor",
                format!("expected {POLICY_OBS} → {ACTIONS}, got {:?}", base.sizes()),
            ));
        }
        if wm.obs_dim() != POLICY_OBS || wm.action_dim() != ACTIONS {
            return Err(bad("world_model", "expected the 262-wide observation and 16 actions"));
        }
        settings.validate(wm.horizon())?;
        let h = wm.horizon();
        Ok(Self {
            base_ws: base.workspace(1),
            base,
            forecast: vec![0.0; h * SUBSTATE],
            jac: vec![0.0; 2 * h * ACTIONS],
            rows: (0..h)
                .flat_map(|k| [k * SUBSTATE + GRAVITY_XY, k * SUBSTATE + GRAVITY_XY + 1])
                .collect(),
            wm,
            settings,
            qps: Vec::new(),
            counters: WmQpCounters::default(),
            trace_base: Vec::new(),
            trace_forecast: Vec::new(),
            trace_delta: Vec::new(),
            batch: 0,
        })
    }

    /// The counters so far.
    pub fn counters(&self) -> WmQpCounters {
        self.counters
    }

    /// The settings.
    pub fn settings(&self) -> &WmQpSettings {
        &self.settings
    }

    /// The ideal projected gravity's x/y in the base frame for the commanded acceleration of
    /// the observation row `o` (the command history's difference over `accel_frames`).
    pub fn ideal_gravity_xy(&self, o: &[f32]) -> [f64; 2] {
        let s = &self.settings;
        let newest = obs::frame(obs::COMMAND, 3, HISTORY - 1);
        let older = obs::frame(obs::COMMAND, 3, HISTORY - 1 - s.accel_frames);
        let span = s.accel_frames as f64 * s.control_dt;
        let acc = |k: usize| {
            let a = (f64::from(o[newest + k]) - f64::from(o[older + k])) / span;
            let a = a.clamp(-s.accel_max, s.accel_max);
            if a.abs() < f64::from(IDEAL_GRAVITY_DEAD_BAND) {
                0.0
            } else {
                f64::from(IDEAL_GRAVITY_GAIN) * a
            }
        };
        let (ax, ay) = (acc(0), acc(1));
        let n = (ax * ax + ay * ay + G * G).sqrt();
        [-ax / n, -ay / n]
    }
}

impl Controller for WmQpController {
    fn obs_dim(&self) -> usize {
        POLICY_OBS
    }
    fn action_dim(&self) -> usize {
        ACTIONS
    }
    fn act(&mut self, o: &[f32], batch: usize, actions: &mut [f32]) {
        while self.qps.len() < batch {
            self.qps.push(RowQp::default());
        }
        if self.base_ws.capacity() < batch {
            self.base_ws = self.base.workspace(batch);
        }
        actions.copy_from_slice(self.base.forward(o, batch, &mut self.base_ws, Parallelism::from_pool()));
        let fd = self.forecast.len();
        self.trace_base.resize(batch * ACTIONS, 0.0);
        self.trace_delta.resize(batch * ACTIONS, 0.0);
        self.trace_forecast.resize(batch * fd, 0.0);
        self.batch = batch;
        for r in 0..batch {
            let orow = &o[r * POLICY_OBS..(r + 1) * POLICY_OBS];
            let a_b: [f32; ACTIONS] = actions[r * ACTIONS..(r + 1) * ACTIONS].try_into().expect("16 actions");
            let delta = if orow.iter().all(|v| v.is_finite()) && a_b.iter().all(|v| v.is_finite()) {
                self.wm
                    .forecast_jacobian_rows(orow, &a_b, &self.rows, &mut self.forecast, &mut self.jac);
                let g = self.ideal_gravity_xy(orow);
                let row = &mut self.qps[r];
                let input = QpInput {
                    forecast: &self.forecast,
                    jac: &self.jac,
                    g,
                    a_b: &a_b,
                    prev: &row.prev,
                };
                row.qp.solve(&self.settings, input, &mut self.counters)
            } else {
                self.counters.nonfinite += 1;
                self.forecast.fill(f32::NAN);
                None
            };
            let delta = delta.unwrap_or([0.0; ACTIONS]);
            self.qps[r].prev = delta;
            for k in 0..ACTIONS {
                actions[r * ACTIONS + k] = a_b[k] + delta[k] as f32;
                self.trace_delta[r * ACTIONS + k] = delta[k] as f32;
            }
            self.trace_base[r * ACTIONS..(r + 1) * ACTIONS].copy_from_slice(&a_b);
            self.trace_forecast[r * fd..(r + 1) * fd].copy_from_slice(&self.forecast);
        }
    }
    fn trace(&self, row: usize) -> Option<crate::Trace<'_>> {
        crate::trace_row(
            &self.trace_base,
            &self.trace_forecast,
            &self.trace_delta,
            row,
            self.batch,
        )
    }
    fn reset(&mut self) {
        // new solvers (their equilibration is set by the first problem) and δ_prev = 0
        self.qps.clear();
        self.batch = 0;
    }
    fn counters(&self) -> Vec<(&'static str, u64)> {
        let c = self.counters;
        vec![
            ("qp_solved", c.solved),
            ("qp_infeasible", c.infeasible),
            ("qp_failed", c.failed),
            ("qp_nonfinite", c.nonfinite),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn settings() -> WmQpSettings {
        WmQpSettings {
            weights: vec![1.0; 5],
            lambda: 1e-3,
            mu: 1e-3,
            bound: 0.5,
            action_lower: vec![-100.0; ACTIONS],
            action_upper: vec![100.0; ACTIONS],
            control_dt: 0.02,
            accel_frames: 5,
            accel_max: 3.0,
            time_limit_s: 0.05,
            max_iter: 50,
        }
    }

    #[test]
    fn settings_name_the_field() {
        assert!(settings().validate(5).is_ok());
        let e = |f: &dyn Fn(&mut WmQpSettings)| {
            let mut s = settings();
            f(&mut s);
            s.validate(5).unwrap_err().field
        };
        assert_eq!(e(&|s| s.weights.pop().map_or((), |_| ())), "weights");
        assert_eq!(e(&|s| s.lambda = f64::NAN), "lambda");
        assert_eq!(
            e(&|s| {
                s.lambda = 0.0;
                s.mu = 0.0
            }),
            "lambda"
        );
        assert_eq!(e(&|s| s.action_upper[3] = -200.0), "action_lower");
        assert_eq!(e(&|s| s.accel_frames = 6), "accel_frames");
        assert_eq!(e(&|s| s.time_limit_s = f64::INFINITY), "time_limit_s");
        let e = toml::from_str::<WmQpFile>("[wmqp]\nlambda = 1.0\n").unwrap_err();
        assert!(e.to_string().contains("missing field"), "{e}");
    }

    /// A seeded instance: J, forecast, g*, a_b, δ_prev.
    type Instance = (Vec<f32>, Vec<f32>, [f64; 2], Vec<f32>, [f64; ACTIONS]);

    fn instance(seed: u64) -> Instance {
        use locowm_nn::{RngExt, SeedableRng};
        let mut rng = locowm_nn::Rng::seed_from_u64(seed);
        let mut u = |a: f32| rng.random_range(-a..a);
        let jac: Vec<f32> = (0..2 * 5 * ACTIONS).map(|_| u(0.1)).collect();
        let forecast: Vec<f32> = (0..5 * SUBSTATE).map(|_| u(0.3)).collect();
        let g = [f64::from(u(0.2)), f64::from(u(0.2))];
        let a_b: Vec<f32> = (0..ACTIONS).map(|_| u(1.0)).collect();
        let prev = std::array::from_fn(|_| f64::from(u(0.1)));
        (jac, forecast, g, a_b, prev)
    }

    /// Solves `m x = r` by Gaussian elimination with partial pivoting.
    fn solve_dense(mut m: Vec<Vec<f64>>, mut r: Vec<f64>) -> Vec<f64> {
        let n = r.len();
        for c in 0..n {
            let p = (c..n).max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs())).unwrap();
            m.swap(c, p);
            r.swap(c, p);
            for i in c + 1..n {
                let f = m[i][c] / m[c][c];
                for j in c..n {
                    m[i][j] -= f * m[c][j];
                }
                r[i] -= f * r[c];
            }
        }
        let mut x = vec![0.0; n];
        for i in (0..n).rev() {
            x[i] = (r[i] - (i + 1..n).map(|j| m[i][j] * x[j]).sum::<f64>()) / m[i][i];
        }
        x
    }

    /// With the box inactive the optimum is the stationary point of the quadratic:
    /// `(Σ w_k J_kᵀ J_k + (λ + μ) I) δ = −(Σ w_k J_kᵀ (ẑ_k − g*) − μ δ_prev)`.
    #[test]
    fn the_unconstrained_optimum_matches_the_closed_form() {
        for seed in 0..4 {
            let (jac, forecast, g, a_b, prev) = instance(seed);
            let s = WmQpSettings {
                weights: vec![1.0, 0.8, 0.6, 0.4, 0.2],
                lambda: 2e-3,
                mu: 1e-3,
                bound: 50.0,
                ..settings()
            };
            let mut c = WmQpCounters::default();
            let input = QpInput {
                forecast: &forecast,
                jac: &jac,
                g,
                a_b: &a_b,
                prev: &prev,
            };
            let mut qp = QpSolver::default();
            let d = qp.solve(&s, input, &mut c).expect("solved");
            let mut h = vec![vec![0.0f64; ACTIONS]; ACTIONS];
            let mut rhs = vec![0.0f64; ACTIONS];
            for (k, &w) in s.weights.iter().enumerate() {
                for comp in 0..2 {
                    let row = k * SUBSTATE + GRAVITY_XY + comp;
                    let jrow = 2 * k + comp;
                    let e = f64::from(forecast[row]) - g[comp];
                    for i in 0..ACTIONS {
                        let ji = f64::from(jac[jrow * ACTIONS + i]);
                        rhs[i] -= w * ji * e;
                        for j in 0..ACTIONS {
                            h[i][j] += w * ji * f64::from(jac[jrow * ACTIONS + j]);
                        }
                    }
                }
            }
            for i in 0..ACTIONS {
                h[i][i] += s.lambda + s.mu;
                rhs[i] += s.mu * prev[i];
            }
            let want = solve_dense(h, rhs);
            let worst = d.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(worst < 1e-6, "seed {seed}: |δ − δ*| = {worst}");
            assert_eq!(c.solved, 1);
            // the second solve reuses the solver with new data and agrees too
            let d2 = qp.solve(&s, input, &mut c).expect("solved again");
            assert!(d.iter().zip(&d2).all(|(a, b)| (a - b).abs() < 1e-9));
        }
    }

    #[test]
    fn bounds_always_hold() {
        let mut c = WmQpCounters::default();
        let mut at_bound = 0;
        for seed in 0..50 {
            let (jac, forecast, g, mut a_b, prev) = instance(100 + seed);
            let mut s = WmQpSettings {
                bound: 0.05,
                lambda: 1e-6,
                mu: 0.0,
                ..settings()
            };
            // joint limits close to the base action on a few joints
            s.action_upper[2] = f64::from(a_b[2]) + 0.01;
            s.action_lower[5] = f64::from(a_b[5]) - 0.02;
            a_b[7] = 99.97; // the limit is 100: hi = 0.03
            let input = QpInput {
                forecast: &forecast,
                jac: &jac,
                g,
                a_b: &a_b,
                prev: &prev,
            };
            let d = QpSolver::default().solve(&s, input, &mut c).expect("solved");
            for k in 0..ACTIONS {
                let a = f64::from(a_b[k]) + d[k];
                assert!(d[k].abs() <= s.bound, "seed {seed} joint {k}: δ {}", d[k]);
                assert!(
                    a >= s.action_lower[k] - 1e-12 && a <= s.action_upper[k] + 1e-12,
                    "seed {seed} joint {k}: {a}"
                );
                at_bound += usize::from((d[k].abs() - s.bound).abs() < 1e-9);
            }
        }
        assert!(at_bound > 50, "the box binds on some joints ({at_bound})");
    }

    #[test]
    fn fallbacks_are_counted() {
        let (jac, mut forecast, g, mut a_b, prev) = instance(7);
        let s = settings();
        let mut c = WmQpCounters::default();
        a_b[4] = 100.6; // above the upper limit 100 by more than the 0.5 bound: empty box
        let input = QpInput {
            forecast: &forecast,
            jac: &jac,
            g,
            a_b: &a_b,
            prev: &prev,
        };
        assert!(QpSolver::default().solve(&s, input, &mut c).is_none());
        assert_eq!((c.infeasible, c.solved), (1, 0));
        a_b[4] = 0.0;
        forecast[3] = f32::NAN;
        let input = QpInput {
            forecast: &forecast,
            jac: &jac,
            g,
            a_b: &a_b,
            prev: &prev,
        };
        assert!(QpSolver::default().solve(&s, input, &mut c).is_none());
        assert_eq!(c.nonfinite, 1);
    }

    fn controller(lambda: f64) -> WmQpController {
        use locowm_nn::{MlpConfig, SeedableRng};
        let mut rng = locowm_nn::Rng::seed_from_u64(5);
        let actor = Mlp::new(&MlpConfig::new(&[POLICY_OBS, 32, ACTIONS]), &mut rng);
        let wm = WorldModel::init(POLICY_OBS, ACTIONS, &[64, 32], 5, 9);
        WmQpController::new(actor, wm, WmQpSettings { lambda, ..settings() }).unwrap()
    }

    /// λ → ∞ pins δ to 0: the actions are the base policy's, bit for bit.
    #[test]
    fn a_huge_lambda_returns_the_base_action() {
        use locowm_nn::{RngExt, SeedableRng};
        let mut rng = locowm_nn::Rng::seed_from_u64(11);
        let obs: Vec<f32> = (0..3 * POLICY_OBS).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let mut c = controller(1e12);
        let mut a = vec![0.0f32; 3 * ACTIONS];
        c.act(&obs, 3, &mut a);
        let mut base = crate::MlpController::new(c.base.clone());
        let mut b = vec![0.0f32; 3 * ACTIONS];
        base.act(&obs, 3, &mut b);
        assert_eq!(a, b);
        assert_eq!(c.counters().solved, 3);
        // a moderate λ moves the action, within the bound
        let mut c = controller(1e-4);
        c.act(&obs, 3, &mut a);
        assert!(a.iter().zip(&b).any(|(x, y)| x != y));
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= 0.5 + 1e-6));
        // non-finite observations give the base action (δ = 0) and are counted
        let mut bad = obs.clone();
        bad[10] = f32::NAN;
        c.act(&bad, 3, &mut a);
        assert_eq!(c.counters().nonfinite, 1);
    }

    /// Each row's trace is the base action, the forecast and δ with a = a_b + δ bit for bit;
    /// a row whose input was not finite has no forecast (NaN), δ = 0 and a NaN action.
    #[test]
    fn trace_rows_compose_the_action() {
        use locowm_nn::{RngExt, SeedableRng};
        let mut rng = locowm_nn::Rng::seed_from_u64(13);
        let mut obs: Vec<f32> = (0..3 * POLICY_OBS).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        obs[POLICY_OBS + 7] = f32::NAN;
        let mut c = controller(1e-4);
        assert!(c.trace(0).is_none(), "no trace before the first step");
        let mut a = vec![0.0f32; 3 * ACTIONS];
        c.act(&obs, 3, &mut a);
        let mut fresh = controller(1e-4);
        let mut fc = vec![0.0f32; 5 * 9];
        for r in 0..3 {
            let t = c.trace(r).expect("a row it acted on");
            assert_eq!(
                (t.base_action.len(), t.forecast.len(), t.correction.len()),
                (16, 45, 16)
            );
            for k in 0..ACTIONS {
                assert_eq!(
                    a[r * ACTIONS + k].to_bits(),
                    (t.base_action[k] + t.correction[k]).to_bits()
                );
            }
            if r == 1 {
                assert!(t.forecast.iter().all(|v| v.is_nan()) && t.correction.iter().all(|&d| d == 0.0));
                // the base policy does not hide the NaN either: the row's action is not finite
                assert!(a[ACTIONS..2 * ACTIONS].iter().all(|v| v.is_nan()));
            } else {
                fresh
                    .wm
                    .predict(&obs[r * POLICY_OBS..(r + 1) * POLICY_OBS], t.base_action, 1, &mut fc);
                // the Jacobian's pass rounds differently from a plain forward pass
                assert!(t.forecast.iter().zip(&fc).all(|(p, q)| (p - q).abs() < 1e-5));
            }
        }
        assert!(c.trace(3).is_none());
        c.reset();
        assert!(c.trace(0).is_none());
    }

    /// After `reset` the controller acts exactly as a fresh one: no δ_prev and no solver scaling
    /// carried over from earlier problems (a suite run after another reproduces on its own).
    #[test]
    fn reset_acts_as_a_fresh_controller() {
        use locowm_nn::{RngExt, SeedableRng};
        let mut rng = locowm_nn::Rng::seed_from_u64(12);
        let steps: Vec<Vec<f32>> = (0..4)
            .map(|_| (0..2 * POLICY_OBS).map(|_| rng.random_range(-1.0f32..1.0)).collect())
            .collect();
        let run = |c: &mut WmQpController| {
            let mut out = Vec::new();
            for o in &steps {
                let mut a = vec![0.0f32; 2 * ACTIONS];
                c.act(o, 2, &mut a);
                out.push(a);
            }
            out
        };
        let fresh = run(&mut controller(1e-4));
        let mut used = controller(1e-4);
        run(&mut used);
        used.reset();
        assert_eq!(run(&mut used), fresh);
    }

    #[test]
    fn ideal_gravity_leans_into_the_commanded_acceleration() {
        let c = controller(1.0);
        let mut o = vec![0.0f32; POLICY_OBS];
        // vx command rising from 0 to 0.1 m/s over the 5 frames of 20 ms: 1 m/s²
        o[obs::frame(obs::COMMAND, 3, HISTORY - 1)] = 0.1;
        let g = c.ideal_gravity_xy(&o);
        let ax = 1.5 * 1.0;
        let n = (ax * ax + 9.81f64 * 9.81).sqrt();
        assert!((g[0] + ax / n).abs() < 1e-6 && g[1] == 0.0, "{g:?}");
        // a step command is clipped at accel_max (3 m/s²)
        o[obs::frame(obs::COMMAND, 3, HISTORY - 1)] = 1.0;
        let g = c.ideal_gravity_xy(&o);
        let ax = 1.5 * 3.0;
        assert!((g[0] + ax / (ax * ax + 9.81f64 * 9.81).sqrt()).abs() < 1e-6);
    }

    #[test]
    fn box_matrix_is_i_over_minus_i() {
        let a = box_matrix(2);
        assert_eq!(a.colptr, vec![0, 2, 4]);
        assert_eq!(a.rowval, vec![0, 2, 1, 3]);
        assert_eq!(a.nzval, vec![1.0, -1.0, 1.0, -1.0]);
        let p = triu_pattern(3, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(p.colptr, vec![0, 1, 3, 6]);
        assert_eq!(p.rowval, vec![0, 0, 1, 0, 1, 2]);
    }
}
