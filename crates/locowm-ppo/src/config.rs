//! Every PPO hyperparameter in one struct, loaded from TOML with unknown keys rejected.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::PpoError;

/// PPO settings. Defaults are LocoWM's (locowm-reference-facts §7), which are rsl_rl 2.3's
/// plus the value clamp.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Control steps collected per environment per iteration (rsl_rl `num_steps_per_env`).
    pub steps_per_env: usize,
    /// Passes over the rollout per update.
    pub epochs: usize,
    /// Minibatches per epoch; the rollout is split by one permutation per update.
    pub minibatches: usize,
    /// Discount γ.
    pub gamma: f32,
    /// GAE λ.
    pub lambda: f32,
    /// Starting learning rate.
    pub learning_rate: f32,
    /// `"adaptive"` (KL-driven, rsl_rl), `"fixed"` or `"linear"` (annealed to zero over the run).
    pub schedule: Schedule,
    /// Target KL for the adaptive schedule.
    pub desired_kl: f32,
    /// Lower bound of the adaptive learning rate.
    pub lr_min: f32,
    /// Upper bound of the adaptive learning rate.
    pub lr_max: f32,
    /// Factor the adaptive rule multiplies or divides by.
    pub lr_factor: f32,
    /// Ratio clip ε (also the value clip).
    pub clip: f32,
    /// Clamp on log(π_new/π_old) before exp.
    pub log_ratio_clamp: f32,
    /// Use the clipped value loss.
    pub clipped_value_loss: bool,
    /// Clamp returns and old/new values to `[lo, hi]` before the value loss (LocoWM's
    /// `[-5, 10]`); `None` disables it.
    pub value_clamp: Option<[f32; 2]>,
    /// Value-loss coefficient.
    pub value_coef: f32,
    /// Entropy-bonus coefficient.
    pub entropy_coef: f32,
    /// Global gradient-norm clip over all trained parameters.
    pub max_grad_norm: f32,
    /// Normalise advantages once over the whole rollout.
    pub normalize_advantage: bool,
}

/// Learning-rate schedule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Schedule {
    /// rsl_rl's KL-adaptive rule, checked every minibatch.
    Adaptive,
    /// Constant.
    Fixed,
    /// `learning_rate × (1 − i / N)` at iteration `i` of an `N`-iteration run, so the last
    /// update is taken at `learning_rate / N` (CleanRL's `anneal_lr`). The runner's loop sets it
    /// before each update with [`crate::Ppo::anneal`]; without that call it stays constant.
    Linear,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            steps_per_env: 24,
            epochs: 5,
            minibatches: 4,
            gamma: 0.99,
            lambda: 0.95,
            learning_rate: 1e-3,
            schedule: Schedule::Adaptive,
            desired_kl: 0.01,
            lr_min: 1e-5,
            lr_max: 1e-2,
            lr_factor: 1.5,
            clip: 0.2,
            log_ratio_clamp: 20.0,
            clipped_value_loss: true,
            value_clamp: Some([-5.0, 10.0]),
            value_coef: 1.0,
            entropy_coef: 0.01,
            max_grad_norm: 1.0,
            normalize_advantage: true,
        }
    }
}

impl PpoConfig {
    /// Parses TOML text; `origin` names the file in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, PpoError> {
        let cfg: Self = toml::from_str(text).map_err(|e| PpoError::Config {
            origin: origin.to_string(),
            reason: e.to_string(),
        })?;
        cfg.validate(origin)?;
        Ok(cfg)
    }

    /// Reads and parses a TOML file.
    pub fn from_toml_file(path: &Path) -> Result<Self, PpoError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| PpoError::Config {
            origin: origin.clone(),
            reason: e.to_string(),
        })?;
        Self::from_toml_str(&text, &origin)
    }

    /// Checks ranges; the error names the field.
    pub fn validate(&self, origin: &str) -> Result<(), PpoError> {
        let bad = |field: &str, why: &str| {
            Err(PpoError::Config {
                origin: origin.to_string(),
                reason: format!("{field}: {why}"),
            })
        };
        // every float must be finite: NaN passes no comparison, so each test is written to fail it
        let finite_in = |v: f32, lo: f32, hi: f32| v.is_finite() && v >= lo && v <= hi;
        if !(1..=100_000).contains(&self.steps_per_env) {
            return bad("steps_per_env", "must be 1..=100000");
        }
        if !(1..=1000).contains(&self.epochs) {
            return bad("epochs", "must be 1..=1000");
        }
        if !(1..=100_000).contains(&self.minibatches) {
            return bad("minibatches", "must be 1..=100000");
        }
        if !finite_in(self.gamma, 0.0, 1.0) {
            return bad("gamma", "must be in [0, 1]");
        }
        if !finite_in(self.lambda, 0.0, 1.0) {
            return bad("lambda", "must be in [0, 1]");
        }
        if !(self.learning_rate > 0.0 && self.learning_rate <= 1.0) {
            return bad("learning_rate", "must be in (0, 1]");
        }
        if !(self.lr_min > 0.0 && self.lr_max <= 1.0 && self.lr_min <= self.lr_max) {
            return bad("lr_min", "must be > 0 and <= lr_max <= 1");
        }
        if !(self.lr_factor > 1.0 && self.lr_factor <= 100.0) {
            return bad("lr_factor", "must be in (1, 100]");
        }
        if !(self.desired_kl > 0.0 && self.desired_kl.is_finite()) {
            return bad("desired_kl", "must be a positive number");
        }
        if !(self.clip > 0.0 && self.clip <= 10.0) {
            return bad("clip", "must be in (0, 10]");
        }
        if !(self.log_ratio_clamp > 0.0 && self.log_ratio_clamp.is_finite()) {
            return bad("log_ratio_clamp", "must be a positive number");
        }
        if let Some([lo, hi]) = self.value_clamp
            && !(lo < hi && lo.is_finite() && hi.is_finite())
        {
            return bad("value_clamp", "needs finite lo < hi");
        }
        if !finite_in(self.value_coef, 0.0, 1e6) {
            return bad("value_coef", "must be a finite number >= 0");
        }
        if !finite_in(self.entropy_coef, -1e6, 1e6) {
            return bad("entropy_coef", "must be a finite number");
        }
        if !(self.max_grad_norm > 0.0 && self.max_grad_norm.is_finite()) {
            return bad("max_grad_norm", "must be a positive number");
        }
        Ok(())
    }
}
