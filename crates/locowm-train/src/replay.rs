//! What the substate models train on: the last rollouts ([`Replay`]) and the running
//! statistics of their targets for the balanced loss ([`SubstateStats`]).

use std::path::Path;

use locowm_nn::{NnError, TensorFile};
use locowm_spec::{ACTIONS, POLICY_OBS};
use locowm_wm::RolloutTargets;
use serde::{Deserialize, Serialize};

/// Running mean and variance of the 9 substate components (Welford), for the balanced loss.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SubstateStats {
    count: f64,
    mean: [f64; 9],
    m2: [f64; 9],
}

impl SubstateStats {
    /// Adds every 9-value row of `rows`.
    pub fn push_rows(&mut self, rows: &[f32]) {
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
    pub fn weights(&self) -> [f32; 9] {
        if self.count == 0.0 {
            return [1.0; 9];
        }
        let inv: [f64; 9] = std::array::from_fn(|c| 1.0 / (self.m2[c] / self.count).max(1e-8));
        let m = inv.iter().sum::<f64>() / 9.0;
        std::array::from_fn(|c| (inv[c] / m) as f32)
    }
}

const OD: usize = POLICY_OBS;
const AD: usize = ACTIONS;

/// The last `slots` rollouts of observations, actions and both models' targets, in
/// preallocated rings (filled in order, so the first `len()` samples are the valid ones).
#[derive(Debug)]
pub struct Replay {
    slots: usize,
    per: usize,
    filled: usize,
    next: usize,
    /// Observations, `len() × 262`.
    pub obs: Vec<f32>,
    /// Actions, `len() × 16`.
    pub actions: Vec<f32>,
    /// World-model targets.
    pub wm: RolloutTargets,
    /// Recon-model targets.
    pub recon: RolloutTargets,
}

impl Replay {
    /// Rings for `slots` rollouts of `per` samples, with `horizon`-step world-model targets.
    pub fn new(slots: usize, per: usize, horizon: usize) -> Self {
        let m = slots * per;
        let t = |h: usize| RolloutTargets {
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

    /// Valid samples.
    pub fn len(&self) -> usize {
        self.filled * self.per
    }

    /// Whether nothing was pushed yet.
    pub fn is_empty(&self) -> bool {
        self.filled == 0
    }

    /// Stores one rollout, over the oldest once the rings are full.
    pub fn push(&mut self, obs: &[f32], actions: &[f32], wm: &RolloutTargets, recon: &RolloutTargets) {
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

    /// Writes the rings and their positions to `path` (a training checkpoint's state, so that
    /// a resumed run trains its models on the same samples).
    pub fn save(&self, path: &Path) -> Result<(), NnError> {
        let mut f = TensorFile::default();
        f.metadata.insert("format".into(), "locowm-replay".into());
        for (k, v) in [
            ("slots", self.slots),
            ("per", self.per),
            ("filled", self.filled),
            ("next", self.next),
        ] {
            f.metadata.insert(k.into(), v.to_string());
        }
        let m = self.slots * self.per;
        f.insert("obs", &[m, OD], &self.obs);
        f.insert("actions", &[m, AD], &self.actions);
        for (name, t) in [("wm", &self.wm), ("recon", &self.recon)] {
            f.insert(format!("{name}.targets"), &[m, t.horizon, 9], &t.targets);
            let mask: Vec<f32> = t.mask.iter().map(|&b| f32::from(u8::from(b))).collect();
            f.insert(format!("{name}.mask"), &[m, t.horizon], &mask);
        }
        f.save(path)
    }

    /// Reads [`Replay::save`]'s file into rings of the same shape; anything else is an error
    /// naming the file and the field.
    pub fn load(&mut self, path: &Path) -> Result<(), NnError> {
        let mut f = TensorFile::load(path)?;
        locowm_nn::check_meta(path, &f, "format", "locowm-replay")?;
        for (k, v) in [("slots", self.slots), ("per", self.per)] {
            locowm_nn::check_meta(path, &f, k, &v.to_string())?;
        }
        let pos = |f: &TensorFile, k: &str, max: usize| -> Result<usize, NnError> {
            let s = f.meta(path, k)?;
            s.parse().ok().filter(|&n| n <= max).ok_or_else(|| NnError::Checkpoint {
                path: path.to_path_buf(),
                field: k.into(),
                reason: format!("expected an integer in 0..={max}, got {s:?}"),
            })
        };
        let filled = pos(&f, "filled", self.slots)?;
        let next = pos(&f, "next", self.slots.saturating_sub(1))?;
        let m = self.slots * self.per;
        let obs = f.take(path, "obs", &[m, OD])?;
        let actions = f.take(path, "actions", &[m, AD])?;
        let mut targets = Vec::new();
        for (name, h) in [("wm", self.wm.horizon), ("recon", self.recon.horizon)] {
            let t = f.take(path, &format!("{name}.targets"), &[m, h, 9])?;
            let mask = f.take(path, &format!("{name}.mask"), &[m, h])?;
            if let Some(v) = mask.iter().find(|&&v| v != 0.0 && v != 1.0) {
                return Err(NnError::Checkpoint {
                    path: path.to_path_buf(),
                    field: format!("{name}.mask"),
                    reason: format!("expected 0 or 1, got {v}"),
                });
            }
            targets.push((t, mask.iter().map(|&v| v == 1.0).collect::<Vec<bool>>()));
        }
        f.expect_empty(path)?;
        let [(wt, wmask), (rt, rmask)]: [(Vec<f32>, Vec<bool>); 2] = targets.try_into().expect("two models");
        (self.filled, self.next, self.obs, self.actions) = (filled, next, obs, actions);
        (self.wm.targets, self.wm.mask, self.recon.targets, self.recon.mask) = (wt, wmask, rt, rmask);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
            let t = RolloutTargets {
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
}
