//! The held-out measure of a Stage-1 directory's world model and Recon model: fresh rollouts
//! of its frozen base policy (mean actions, the way Stage 2 queries them) in its own training
//! environment with another seed; R² per forecast step and substate group, and the attitude
//! error of the gravity forecast.

use std::collections::BTreeMap;
use std::path::Path;

use locowm_adapter::MlpController;
use locowm_nn::{Rng, SeedableRng, TensorFile};
use locowm_ppo::VecEnv;
use locowm_sim::{Go2wVecEnv, RobotModel};
use locowm_spec::{ACTIONS, POLICY_OBS, SUBSTATE};
use locowm_wm::{RolloutTargets, SubstatePredictor, SubstateReading, r_squared_pooled, recon_targets, rollout_targets};
use serde::{Deserialize, Serialize};

use crate::error::TrainError;
use crate::rollout::{Recorded, roll_out};
use crate::run_dir::write;
use crate::sim_env::SimEnv;
use crate::stage1::Stage1;

/// The substate groups R² is reported for.
pub const GROUPS: [(&str, std::ops::Range<usize>); 3] = [
    ("angular velocity", 0..3),
    ("acceleration", 3..6),
    ("projected gravity", 6..9),
];

/// What to roll out.
#[derive(Clone, Debug, PartialEq)]
pub struct WmEvalOptions {
    /// Robots.
    pub envs: usize,
    /// Control steps.
    pub steps: usize,
    /// Seed (other than the training run's).
    pub seed: u64,
    /// Std of Gaussian noise on the mean action (0: mean actions).
    pub action_noise: f32,
}

impl Default for WmEvalOptions {
    fn default() -> Self {
        Self {
            envs: 64,
            steps: 500,
            seed: 1_000_003,
            action_noise: 0.0,
        }
    }
}

/// R² of one substate group.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroupR2 {
    /// World model, per forecast step t+1 … t+H.
    pub world_model: Vec<f32>,
    /// Recon model (the current substate).
    pub recon: f32,
}

/// Pitch and roll read from forecast and target (`SubstateReading`), over the valid targets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeErrors {
    /// RMS pitch error per forecast step, degrees.
    pub pitch_rmse: Vec<f32>,
    /// RMS roll error per forecast step, degrees.
    pub roll_rmse: Vec<f32>,
    /// Std of the targets' pitch, degrees.
    pub pitch_std: f32,
    /// Std of the targets' roll, degrees.
    pub roll_std: f32,
}

/// `wm_eval.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WmEvalReport {
    /// Robots.
    pub envs: usize,
    /// Steps.
    pub steps: usize,
    /// Seed.
    pub seed: u64,
    /// "mean" or "mean + N(0, σ²)".
    pub actions: String,
    /// Per substate group.
    pub r_squared: BTreeMap<String, GroupR2>,
    /// Attitude from the projected-gravity forecast.
    pub attitude_error_deg: AttitudeErrors,
}

/// Every sample of an evaluation, for `--dump`.
#[derive(Debug)]
pub struct WmEvalSamples {
    /// The rollout.
    pub rollout: Recorded,
    /// World-model targets.
    pub targets: RolloutTargets,
    /// World-model forecasts, `n × H × 9`.
    pub pred: Vec<f32>,
    /// Recon targets.
    pub recon_targets: RolloutTargets,
    /// Recon predictions, `n × 9`.
    pub recon_pred: Vec<f32>,
}

/// Rolls the frozen base policy of `stage1` out and measures both substate models on it.
pub fn evaluate_world_models(
    stage1: &Stage1,
    robot: &RobotModel,
    opts: &WmEvalOptions,
) -> (WmEvalReport, WmEvalSamples) {
    let (envs, steps, seed, noise) = (opts.envs, opts.steps, opts.seed, opts.action_noise);
    let mut wm = stage1.world_model.model.clone();
    let mut recon = stage1.recon.model.clone();
    let mut env = SimEnv::new(Go2wVecEnv::new(stage1.profile.env.clone(), robot.clone(), envs));
    env.reset(seed);
    let mut rec = Recorded::new(envs, steps);
    let mut policy = MlpController::new(stage1.actor.clone());
    let mut rng = Rng::seed_from_u64(seed ^ 0xD1CE);
    roll_out(&mut env, &mut policy, noise, &mut rng, &mut rec);
    let n = rec.len();
    let h = wm.horizon();
    let targets = rollout_targets(&rec.substate, &rec.done, envs, h);
    let mut pred = vec![0.0f32; n * h * SUBSTATE];
    wm.predict(&rec.obs, &rec.actions, n, &mut pred);
    let rt = recon_targets(&rec.substate, envs);
    let mut rpred = vec![0.0f32; n * SUBSTATE];
    recon.predict(&rec.obs, &rec.actions, n, &mut rpred);
    let r_squared = GROUPS
        .iter()
        .map(|(name, comps)| {
            let per_step = (0..h)
                .map(|k| r_squared_pooled(&pred, &targets, k..k + 1, comps.clone()))
                .collect();
            let r = r_squared_pooled(&rpred, &rt, 0..1, comps.clone());
            (
                name.to_string(),
                GroupR2 {
                    world_model: per_step,
                    recon: r,
                },
            )
        })
        .collect();
    let report = WmEvalReport {
        envs,
        steps,
        seed,
        actions: if noise > 0.0 {
            format!("mean + N(0, {noise}²)")
        } else {
            "mean".into()
        },
        r_squared,
        attitude_error_deg: attitude_errors(&pred, &targets.targets, &targets.mask, h),
    };
    let samples = WmEvalSamples {
        rollout: rec,
        targets,
        pred,
        recon_targets: rt,
        recon_pred: rpred,
    };
    (report, samples)
}

impl WmEvalReport {
    /// The table for a terminal: R² per forecast step and group, then the attitude errors.
    pub fn table(&self) -> String {
        let h = self.attitude_error_deg.pitch_rmse.len();
        let mut s = format!(
            "held-out R² over {} envs × {} steps (seed {}, actions {}), variance-weighted per group:\n{:<20}",
            self.envs, self.steps, self.seed, self.actions, ""
        );
        for k in 1..=h {
            s.push_str(&format!(" {:>8}", format!("t+{k}")));
        }
        s.push_str(&format!(" {:>8}\n", "Recon"));
        for (name, _) in GROUPS {
            let g = &self.r_squared[name];
            s.push_str(&format!("{name:<20}"));
            for v in &g.world_model {
                s.push_str(&format!(" {v:>8.3}"));
            }
            s.push_str(&format!(" {:>8.3}\n", g.recon));
        }
        let a = &self.attitude_error_deg;
        s.push_str(&format!(
            "attitude from the projected-gravity forecast (appendix A), RMS error in degrees, t+1..t+{h}: pitch {:.2?}, roll {:.2?}; the targets' std: pitch {:.2}°, roll {:.2}°",
            a.pitch_rmse, a.roll_rmse, a.pitch_std, a.roll_std
        ));
        s
    }

    /// Writes the report as JSON, atomically.
    pub fn write(&self, path: &Path) -> Result<(), TrainError> {
        write(
            path,
            serde_json::to_string_pretty(self)
                .expect("a report serialises")
                .as_bytes(),
        )
    }
}

impl WmEvalSamples {
    /// Every sample as safetensors (row = step · envs + env), for analysis outside, e.g.
    /// `safetensors.numpy.load_file`.
    pub fn to_tensor_file(&self, seed: u64) -> TensorFile {
        let r = &self.rollout;
        let (n, h) = (r.len(), self.targets.horizon);
        let mut f = TensorFile::default();
        f.metadata.insert("envs".into(), r.envs.to_string());
        f.metadata.insert("steps".into(), r.steps.to_string());
        f.metadata.insert("seed".into(), seed.to_string());
        f.insert("obs", &[n, POLICY_OBS], &r.obs);
        f.insert("action", &[n, ACTIONS], &r.actions);
        f.insert("recorded", &[n, SUBSTATE], &r.substate);
        let flag = |b: &bool| f32::from(u8::from(*b));
        f.insert("done", &[n], &r.done.iter().map(flag).collect::<Vec<_>>());
        f.insert("wm.pred", &[n, h, SUBSTATE], &self.pred);
        f.insert("wm.target", &[n, h, SUBSTATE], &self.targets.targets);
        f.insert(
            "wm.mask",
            &[n, h],
            &self.targets.mask.iter().map(flag).collect::<Vec<_>>(),
        );
        f.insert("recon.pred", &[n, SUBSTATE], &self.recon_pred);
        f.insert("recon.target", &[n, SUBSTATE], &self.recon_targets.targets);
        f
    }
}

/// Pitch and roll errors of the forecast over the valid targets, per forecast step.
pub fn attitude_errors(pred: &[f32], target: &[f32], mask: &[bool], h: usize) -> AttitudeErrors {
    let mut se = vec![[0.0f64; 2]; h];
    let mut count = vec![0usize; h];
    let (mut sum, mut sq) = ([0.0f64; 2], [0.0f64; 2]);
    for (j, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let (p, t) = (
            SubstateReading::from_substate(&pred[j * 9..j * 9 + 9]),
            SubstateReading::from_substate(&target[j * 9..j * 9 + 9]),
        );
        let k = j % h;
        // roll wraps at ±180°: take the difference on the circle
        let dr = (p.roll - t.roll + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
        se[k][0] += f64::from(p.pitch - t.pitch).powi(2);
        se[k][1] += f64::from(dr).powi(2);
        count[k] += 1;
        if k == 0 {
            for (a, v) in [t.pitch, t.roll].into_iter().enumerate() {
                sum[a] += f64::from(v);
                sq[a] += f64::from(v).powi(2);
            }
        }
    }
    let deg = |v: f64| (v.sqrt().to_degrees()) as f32;
    let rmse = |a: usize| (0..h).map(|k| deg(se[k][a] / count[k].max(1) as f64)).collect();
    let c0 = count[0].max(1) as f64;
    let std = |a: usize| deg((sq[a] / c0 - (sum[a] / c0).powi(2)).max(0.0));
    AttitudeErrors {
        pitch_rmse: rmse(0),
        roll_rmse: rmse(1),
        pitch_std: std(0),
        roll_std: std(1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gravity(pitch_deg: f32, roll_deg: f32) -> [f32; 9] {
        let (sp, cp) = pitch_deg.to_radians().sin_cos();
        let (sr, cr) = roll_deg.to_radians().sin_cos();
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, sp, -cp * sr, -cp * cr]
    }

    #[test]
    fn attitude_errors_by_hand() {
        // h = 2; sample 0: targets (0°, 0°) and (2°, −1°), forecasts off by +1° pitch / +3° roll;
        // sample 1: target (4°, 1°) at k = 0 exact, k = 1 masked out
        let (mut pred, mut target) = (Vec::new(), Vec::new());
        for (t, p) in [
            ((0.0, 0.0), (1.0, 0.0)),
            ((2.0, -1.0), (2.0, 2.0)),
            ((4.0, 1.0), (4.0, 1.0)),
            ((9.0, 9.0), (0.0, 0.0)),
        ] {
            target.extend(gravity(t.0, t.1));
            pred.extend(gravity(p.0, p.1));
        }
        let a = attitude_errors(&pred, &target, &[true, true, true, false], 2);
        let close = |x: f32, want: f32| assert!((x - want).abs() < 1e-3, "{x} vs {want}");
        close(a.pitch_rmse[0], (0.5f32).sqrt()); // errors 1°, 0°
        close(a.roll_rmse[0], 0.0);
        close(a.pitch_rmse[1], 0.0);
        close(a.roll_rmse[1], 3.0);
        close(a.pitch_std, 2.0); // pitch of the k = 0 targets: 0°, 4°
        close(a.roll_std, 0.5); // roll: 0°, 1°
    }
}
