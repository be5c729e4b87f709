//! Velocity commands: the training samplers with their per-env, per-axis curriculum, and
//! scripted profiles for evaluation (reference §8.1, §8.5).

use rand::Rng;

use crate::config::Task;

/// Sampled ranges and curriculum state of one environment's command.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CommandSampler {
    /// Full ranges `[min, max]` of (vx, vy, ωz).
    pub ranges: [[f32; 2]; 3],
    /// Axes with a curriculum (transport has none on y).
    pub curriculum: [bool; 3],
    /// Curriculum level per axis, in `[0.1, 1]`.
    pub level: [f32; 3],
    /// Level before the last curriculum update: while `level > prev_level` on an axis, every
    /// resample until the next update (the rest of the episode) draws from the 15 / 70 / 15 %
    /// bins around the old range (reference §8.1).
    pub prev_level: [f32; 3],
    /// EMA of the per-second tracking reward per axis.
    pub ema: [f32; 3],
    /// Resample interval bounds, s.
    pub resample_s: [f32; 2],
}

/// Curriculum thresholds (up, down) × the term's weight, per axis (reference §8.5).
const THRESHOLDS: [(f32, f32); 3] = [(0.8, 0.5), (0.8, 0.5), (0.6, 0.3)];

impl CommandSampler {
    /// The sampler for a task.
    pub fn for_task(task: Task) -> Self {
        match task {
            Task::Locomotion => Self {
                ranges: locowm_spec::COMMAND_RANGE_LOCOMOTION,
                curriculum: [true; 3],
                level: [0.1; 3],
                prev_level: [0.1; 3],
                ema: [0.0; 3],
                resample_s: [10.0, 10.0],
            },
            Task::Transport => Self {
                ranges: locowm_spec::COMMAND_RANGE_TRANSPORT,
                curriculum: [true, false, true],
                level: [0.1, 1.0, 0.1],
                prev_level: [0.1, 1.0, 0.1],
                ema: [0.0; 3],
                resample_s: [6.0, 8.0],
            },
        }
    }

    /// Draws a command: 10 % standing, 5 % bang-bang, otherwise curriculum-scaled.
    pub fn sample(&self, rng: &mut impl Rng) -> [f32; 3] {
        let u: f32 = rng.random();
        if u < 0.10 {
            [0.0; 3]
        } else if u < 0.15 {
            self.bang_bang(rng)
        } else {
            let mut c = [0.0; 3];
            for a in 0..3 {
                let [lo, hi] = self.ranges[a];
                let (l, p) = if self.curriculum[a] {
                    (self.level[a], self.prev_level[a])
                } else {
                    (1.0, 1.0)
                };
                let (a_lo, a_hi) = if l > p {
                    let b: f32 = rng.random();
                    if b < 0.15 {
                        (lo * l, lo * p)
                    } else if b < 0.85 {
                        (lo * p, hi * p)
                    } else {
                        (hi * p, hi * l)
                    }
                } else {
                    (lo * l, hi * l)
                };
                c[a] = if a_hi > a_lo {
                    rng.random_range(a_lo..a_hi)
                } else {
                    a_lo
                };
            }
            c
        }
    }

    /// A random element of {min, 0, max}³ with some component > 0.01 (the authors' set,
    /// which excludes all-negative combinations; reference §8.1 [!]).
    fn bang_bang(&self, rng: &mut impl Rng) -> [f32; 3] {
        loop {
            let mut c = [0.0; 3];
            for a in 0..3 {
                let [lo, hi] = self.ranges[a];
                c[a] = [lo, 0.0, hi][rng.random_range(0..3)];
            }
            if c.iter().any(|&v| v > 0.01) {
                return c;
            }
        }
    }

    /// Seconds until the next resample.
    pub fn interval(&self, rng: &mut impl Rng) -> f32 {
        let [a, b] = self.resample_s;
        if b > a { rng.random_range(a..b) } else { a }
    }

    /// End-of-episode curriculum update from each axis's episode tracking sum (already
    /// × weight × dt) over an episode of `episode_s` seconds, with the axes' weights.
    /// The levels before the update become [`Self::prev_level`].
    pub fn update_curriculum(&mut self, episode_sums: [f32; 3], weights: [f32; 3], episode_s: f32) {
        self.prev_level = self.level;
        for a in 0..3 {
            if !self.curriculum[a] || weights[a] <= 0.0 {
                continue;
            }
            self.ema[a] = 0.5 * self.ema[a] + 0.5 * episode_sums[a] / episode_s;
            let (up, down) = THRESHOLDS[a];
            if self.ema[a] > up * weights[a] {
                self.level[a] = (self.level[a] + 0.1).min(1.0);
            } else if self.ema[a] < down * weights[a] {
                self.level[a] = (self.level[a] - 0.1).max(0.1);
            }
        }
    }
}

/// A scripted command profile for evaluation and rollouts; `t` is seconds since reset.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CommandProfile {
    /// Linear ramp from 0 to `vx` over `ramp_s`, then hold (the evaluation command).
    Ramp {
        /// Target forward speed, m/s.
        vx: f32,
        /// Ramp duration, s.
        ramp_s: f32,
    },
    /// Piecewise-constant forward speeds, each held `hold_s` (e.g. 0 → 1 → −1 → 1 → 0).
    Steps {
        /// The speeds.
        values: Vec<f32>,
        /// Hold time of each, s.
        hold_s: f32,
    },
    /// Triangle wave in forward speed between ±`amplitude` with `period_s`.
    Triangle {
        /// Peak speed, m/s.
        amplitude: f32,
        /// Period, s.
        period_s: f32,
    },
}

impl CommandProfile {
    /// The command at time `t`.
    pub fn at(&self, t: f32) -> [f32; 3] {
        let vx = match self {
            Self::Ramp { vx, ramp_s } => vx * (t / ramp_s.max(1e-6)).min(1.0),
            Self::Steps { values, hold_s } => {
                let i = (t / hold_s.max(1e-6)) as usize;
                values.get(i).or(values.last()).copied().unwrap_or(0.0)
            }
            Self::Triangle { amplitude, period_s } => {
                let p = (t / period_s).rem_euclid(1.0);
                let tri = if p < 0.25 {
                    4.0 * p
                } else if p < 0.75 {
                    2.0 - 4.0 * p
                } else {
                    4.0 * p - 4.0
                };
                amplitude * tri
            }
        };
        [vx, 0.0, 0.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn profiles_by_hand() {
        let r = CommandProfile::Ramp { vx: 1.0, ramp_s: 2.5 };
        assert_eq!(r.at(1.25)[0], 0.5);
        assert_eq!(r.at(10.0)[0], 1.0);
        let s = CommandProfile::Steps {
            values: vec![0.0, 1.0, -1.0, 1.0, 0.0],
            hold_s: 2.0,
        };
        assert_eq!(
            [s.at(1.0)[0], s.at(2.5)[0], s.at(4.1)[0], s.at(99.0)[0]],
            [0.0, 1.0, -1.0, 0.0]
        );
        let t = CommandProfile::Triangle {
            amplitude: 1.0,
            period_s: 4.0,
        };
        assert_eq!(
            [t.at(0.0)[0], t.at(1.0)[0], t.at(2.0)[0], t.at(3.0)[0]],
            [0.0, 1.0, 0.0, -1.0]
        );
    }

    #[test]
    fn curriculum_moves_with_the_ema() {
        let mut s = CommandSampler::for_task(Task::Locomotion);
        // a perfect episode: sum = weight × 20 s → ema = 0.5·weight after one update
        s.update_curriculum([20.0, 15.0, 15.0], [1.0, 0.75, 0.75], 20.0);
        assert_eq!(
            s.level, [0.1; 3],
            "ema 0.5·w is between the thresholds for x and y, above yaw's 0.3 but below 0.6"
        );
        s.update_curriculum([20.0, 15.0, 15.0], [1.0, 0.75, 0.75], 20.0);
        // ema 0.75·w: still below x's 0.8, above yaw's 0.6
        assert!((s.level[2] - 0.2).abs() < 1e-6 && s.level[0] == 0.1);
        s.update_curriculum([0.0; 3], [1.0, 0.75, 0.75], 20.0);
        s.update_curriculum([0.0; 3], [1.0, 0.75, 0.75], 20.0);
        assert_eq!(s.level, [0.1; 3], "demoted, floored at 0.1");
    }

    #[test]
    fn after_a_promotion_every_resample_of_the_episode_uses_the_bins() {
        let mut s = CommandSampler::for_task(Task::Locomotion);
        s.curriculum = [true, false, false];
        s.ranges = [[-1.0, 1.0], [0.0, 0.0], [0.0, 0.0]];
        s.ema = [1.0; 3];
        // ema 0.5 + 0.5 = 1.0 > 0.8: x promoted 0.1 → 0.2
        s.update_curriculum([20.0, 0.0, 0.0], [1.0, 0.75, 0.75], 20.0);
        assert!((s.level[0] - 0.2).abs() < 1e-6 && (s.prev_level[0] - 0.1).abs() < 1e-6);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        // Curriculum draws after the promotion: 15 % in [-0.2, -0.1], 70 % in [-0.1, 0.1],
        // 15 % in [0.1, 0.2], on every resample until the next update, not the first only.
        let (mut inner, mut outer, mut n) = (0usize, 0usize, 0usize);
        for _ in 0..4000 {
            let c = s.sample(&mut rng)[0];
            if c == 0.0 || c.abs() == 1.0 {
                continue; // standing or bang-bang
            }
            assert!(c.abs() <= 0.2 + 1e-6, "{c}");
            n += 1;
            if c.abs() <= 0.1 {
                inner += 1;
            } else {
                outer += 1;
            }
        }
        let outer_share = outer as f64 / n as f64;
        assert!(
            inner > 0 && (outer_share - 0.30).abs() < 0.04,
            "outer share {outer_share}"
        );
        // The next update without a change ends the bins: uniform in [-0.2, 0.2] (half outside 0.1).
        s.ema = [0.65; 3];
        s.update_curriculum([0.65 * 20.0, 0.0, 0.0], [1.0, 0.75, 0.75], 20.0);
        assert_eq!(s.level[0], s.prev_level[0]);
        let (mut outer, mut n) = (0usize, 0usize);
        for _ in 0..4000 {
            let c = s.sample(&mut rng)[0];
            if c == 0.0 || c.abs() == 1.0 {
                continue;
            }
            n += 1;
            outer += usize::from(c.abs() > 0.1);
        }
        let outer_share = outer as f64 / n as f64;
        assert!((outer_share - 0.5).abs() < 0.04, "outer share {outer_share}");
    }

    #[test]
    fn samples_respect_levels_and_bang_bang_excludes_all_negative() {
        let s = CommandSampler::for_task(Task::Locomotion);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        for _ in 0..2000 {
            let c = s.sample(&mut rng);
            let bang = c
                .iter()
                .zip(&s.ranges)
                .all(|(v, r)| *v == 0.0 || *v == r[0] || *v == r[1])
                && c != [0.0; 3];
            if bang && c[0].abs() > 0.5 {
                assert!(c.iter().any(|&v| v > 0.01));
            } else if !bang {
                assert!(c[0].abs() <= 0.15 + 1e-6, "level 0.1 bounds vx to ±0.15, got {c:?}");
            }
        }
    }
}
