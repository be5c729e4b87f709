//! locowm-spec: the one definition of the widths and orders that cross crate boundaries.
//!
//! The simulator builds observations of these widths, training sizes its networks from them,
//! evaluation and deployment check checkpoints against them. Every other crate reads them
//! from here (locowm-sim re-exports them), so a width is spelled once. It has no
//! dependencies, so the lowest crates (the simulator, the controller loader) can share it.
//! locowm-wm keeps its own `SUBSTATE_DIM`, so that it can be used with locowm-nn alone;
//! `tests/` checks that the two agree.
#![warn(missing_docs)]

/// Policy observation width (reference §3.1): 6 frames each of the velocity command (3),
/// base angular velocity (3), projected gravity (3), joint positions (16) and joint
/// velocities (16), then the last raw action (16); laid out by locowm-sim.
pub const POLICY_OBS: usize = 262;
/// Critic width for locomotion (§3.2).
pub const CRITIC_OBS_LOCOMOTION: usize = 452;
/// Critic width for transport (§3.2).
pub const CRITIC_OBS_TRANSPORT: usize = 488;
/// The substate the world model forecasts per step (§3.3): body angular velocity × 0.25,
/// world-frame base acceleration × 0.25, projected gravity.
pub const SUBSTATE: usize = 9;
/// Actions: 12 leg position targets, then 4 wheel velocity targets, in [`JOINTS`] order.
pub const ACTIONS: usize = 16;
/// Frames of history per observation term.
pub const HISTORY: usize = 6;
/// Height-scan points: 17 along x × 11 along y at 0.1 m.
pub const SCAN_POINTS: usize = 187;
/// The world model's forecast horizon H (paper §3.2).
pub const HORIZON: usize = 5;
/// Forecast width H × 9, what a LocoWM adapter reads besides o_t and a_b.
pub const FORECAST: usize = HORIZON * SUBSTATE;
/// Input width of a LocoWM or React adapter: o_t ‖ a_b ‖ ẑ (323).
pub const ADAPTER_IN: usize = POLICY_OBS + ACTIONS + FORECAST;
/// Input width of a Recon adapter: o_t ‖ a_b ‖ the reconstructed current substate (287).
pub const RECON_ADAPTER_IN: usize = POLICY_OBS + ACTIONS + SUBSTATE;

/// Raw leg action → position-target offset from q0, rad (reference §0).
pub const LEG_ACTION_SCALE: f32 = 0.25;
/// Raw wheel action → wheel velocity target, rad/s (reference §0).
pub const WHEEL_ACTION_SCALE: f32 = 10.0;
/// Cut-off of the first-order low-pass filter on raw leg actions, Hz (reference §0).
pub const LEG_FILTER_HZ: f32 = 5.0;
/// The control period, s (50 Hz): the simulator's physics step × steps per control step, and
/// deployment's tick.
pub const CONTROL_DT: f32 = 0.02;
/// The longest actuator delay the simulator draws at reset, s: 0–3 physics steps of 5 ms
/// (reference §1.5), whole steps of whatever physics step is configured.
pub const MAX_ACTUATOR_DELAY_S: f32 = 0.015;
/// Cut-off of the first-order low-pass filter on raw wheel actions, Hz (reference §0).
pub const WHEEL_FILTER_HZ: f32 = 15.0;

/// Filtered horizontal accelerations below this are treated as zero by the ideal gravity,
/// m/s² (reference §6).
pub const IDEAL_GRAVITY_DEAD_BAND: f32 = 0.1;
/// Gain on the filtered horizontal acceleration in the ideal gravity (reference §6).
pub const IDEAL_GRAVITY_GAIN: f32 = 1.5;

/// Where each term sits in the [`POLICY_OBS`]-wide policy observation: [`HISTORY`] frames of a
/// term, oldest first, one term after another, then the last raw action (locowm-sim writes it
/// in this order).
pub mod obs {
    use super::{ACTIONS, HISTORY};
    /// Velocity command (vx, vy, ωz) frames.
    pub const COMMAND: usize = 0;
    /// Base angular velocity frames (× 0.25).
    pub const ANG_VEL: usize = COMMAND + 3 * HISTORY;
    /// Projected gravity frames.
    pub const GRAVITY: usize = ANG_VEL + 3 * HISTORY;
    /// Joint position (relative to q0) frames.
    pub const JOINT_POS: usize = GRAVITY + 3 * HISTORY;
    /// Joint velocity (× 0.05) frames.
    pub const JOINT_VEL: usize = JOINT_POS + ACTIONS * HISTORY;
    /// The last raw action.
    pub const LAST_ACTION: usize = JOINT_VEL + ACTIONS * HISTORY;
    /// Offset of frame `f` (0 = oldest) of a term of width `dim` starting at `term`.
    pub const fn frame(term: usize, dim: usize, f: usize) -> usize {
        term + f * dim
    }

    /// How one term's raw reading becomes observation values (reference §3.1): the sanitiser's
    /// clip, then (in training only) uniform noise of this amplitude, then the scale.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct Term {
        /// Uniform noise amplitude, training only.
        pub noise: f32,
        /// Sanitiser clip.
        pub clip: f32,
        /// Scale applied last.
        pub scale: f32,
    }

    /// The velocity command's clip (no noise, no scale).
    pub const COMMAND_CLIP: f32 = 10.0;
    /// Base angular velocity, body frame, rad/s.
    pub const ANG_VEL_TERM: Term = Term {
        noise: 0.2,
        clip: 100.0,
        scale: 0.25,
    };
    /// Projected gravity, body frame, unit vector.
    pub const GRAVITY_TERM: Term = Term {
        noise: 0.05,
        clip: 1.0,
        scale: 1.0,
    };
    /// Joint positions relative to the default pose, rad (wheels: 0).
    pub const JOINT_POS_TERM: Term = Term {
        noise: 0.01,
        clip: 10.0,
        scale: 1.0,
    };
    /// Joint velocities, rad/s.
    pub const JOINT_VEL_TERM: Term = Term {
        noise: 1.5,
        clip: 1000.0,
        scale: 0.05,
    };
    /// The last raw action's clip.
    pub const LAST_ACTION_CLIP: f32 = 100.0;

    /// NaN → 0, then clamp to ±`clip` (the sanitiser every observation value goes through).
    #[inline]
    pub fn sanitize(x: f32, clip: f32) -> f32 {
        if x.is_nan() { 0.0 } else { x.clamp(-clip, clip) }
    }

    /// One control tick's readings, as the policy observation takes them.
    #[derive(Clone, Copy, Debug, Default, PartialEq)]
    pub struct Readings {
        /// Velocity command (vx, vy, ωz).
        pub command: [f32; 3],
        /// Base angular velocity, body frame, rad/s.
        pub ang_vel: [f32; 3],
        /// Projected gravity, body frame (unit vector).
        pub gravity: [f32; 3],
        /// Joint positions relative to the default pose ([`joint_pos_rel`]).
        pub joint_pos_rel: [f32; ACTIONS],
        /// Joint velocities, rad/s.
        pub joint_vel: [f32; ACTIONS],
        /// The last raw action sent.
        pub last_action: [f32; ACTIONS],
    }

    /// Joint positions relative to the default pose `q0`; the wheels' angles are not observed
    /// (0).
    pub fn joint_pos_rel(q: &[f32; ACTIONS], q0: &[f32; ACTIONS]) -> [f32; ACTIONS] {
        std::array::from_fn(|k| if k < 12 { q[k] - q0[k] } else { 0.0 })
    }

    /// Each history term's offset and width per frame, in layout order.
    const TERMS: [(usize, usize); 5] = [
        (COMMAND, 3),
        (ANG_VEL, 3),
        (GRAVITY, 3),
        (JOINT_POS, ACTIONS),
        (JOINT_VEL, ACTIONS),
    ];

    /// How many entries each push writes from its frame (the newest frame of every history).
    pub const LATE_ENTRIES: usize = 3 + 3 + 3 + ACTIONS + ACTIONS;

    /// The observation entries that arrive with a tick's frame — each history's newest frame —
    /// ascending. Every other entry is known a tick earlier ([`PolicyObs::next_known`]): the
    /// older frames, shifted, and the last action.
    pub fn late_entries() -> [usize; LATE_ENTRIES] {
        let mut out = [0usize; LATE_ENTRIES];
        let mut n = 0;
        for (at, dim) in TERMS {
            for k in 0..dim {
                out[n] = frame(at, dim, HISTORY - 1) + k;
                n += 1;
            }
        }
        out
    }

    /// The policy observation kept in its layout: each term's [`HISTORY`] frames (oldest
    /// first) and the last action. The one definition of how readings become the observation,
    /// used by the simulator and by deployment.
    #[derive(Clone, Debug, PartialEq)]
    pub struct PolicyObs {
        data: [f32; super::POLICY_OBS],
    }

    impl Default for PolicyObs {
        fn default() -> Self {
            Self {
                data: [0.0; super::POLICY_OBS],
            }
        }
    }

    impl PolicyObs {
        /// The observation.
        pub fn as_slice(&self) -> &[f32] {
            &self.data
        }

        /// An observation with these values (a saved state); `None` unless there are exactly
        /// [`POLICY_OBS`](super::POLICY_OBS) of them.
        pub fn from_slice(values: &[f32]) -> Option<Self> {
            Some(Self {
                data: values.try_into().ok()?,
            })
        }

        /// Pushes one tick's frame: every history shifts by one frame (or, when `fresh`, every
        /// frame becomes this one, as at an episode's start). `noise(amplitude)` draws each
        /// value's training noise, term by term and component by component in layout order;
        /// `None` adds none.
        pub fn push(&mut self, r: &Readings, fresh: bool, mut noise: Option<&mut dyn FnMut(f32) -> f32>) {
            let cmd: [f32; 3] = std::array::from_fn(|k| sanitize(r.command[k], COMMAND_CLIP));
            self.push_term(COMMAND, &cmd, fresh);
            let mut term = |values: &[f32], t: Term, out: &mut [f32; ACTIONS]| {
                for (k, &x) in values.iter().enumerate() {
                    let c = sanitize(x, t.clip);
                    out[k] = match noise.as_mut() {
                        Some(draw) => (c + draw(t.noise)) * t.scale,
                        None => c * t.scale,
                    };
                }
            };
            let mut buf = [[0.0f32; ACTIONS]; 4];
            term(&r.ang_vel, ANG_VEL_TERM, &mut buf[0]);
            term(&r.gravity, GRAVITY_TERM, &mut buf[1]);
            term(&r.joint_pos_rel, JOINT_POS_TERM, &mut buf[2]);
            term(&r.joint_vel, JOINT_VEL_TERM, &mut buf[3]);
            self.push_term(ANG_VEL, &buf[0][..3], fresh);
            self.push_term(GRAVITY, &buf[1][..3], fresh);
            self.push_term(JOINT_POS, &buf[2], fresh);
            self.push_term(JOINT_VEL, &buf[3], fresh);
            for k in 0..ACTIONS {
                self.data[LAST_ACTION + k] = sanitize(r.last_action[k], LAST_ACTION_CLIP);
            }
        }

        /// The next observation as far as it is known before its frame arrives: every
        /// history shifted by one frame (the newest frame's entries, [`late_entries`], left as
        /// they are: the next push overwrites them) and the last action `last_action`. Equal
        /// to the next [`PolicyObs::push`] (not fresh, without noise) at every other entry.
        pub fn next_known(&self, last_action: &[f32; ACTIONS]) -> Self {
            let mut next = self.clone();
            for (at, dim) in TERMS {
                next.data[at..at + dim * HISTORY].copy_within(dim.., 0);
            }
            for k in 0..ACTIONS {
                next.data[LAST_ACTION + k] = sanitize(last_action[k], LAST_ACTION_CLIP);
            }
            next
        }

        fn push_term(&mut self, at: usize, frame: &[f32], fresh: bool) {
            let dim = frame.len();
            let region = &mut self.data[at..at + dim * HISTORY];
            if fresh {
                for chunk in region.chunks_exact_mut(dim) {
                    chunk.copy_from_slice(frame);
                }
            } else {
                region.copy_within(dim.., 0);
                region[(HISTORY - 1) * dim..].copy_from_slice(frame);
            }
        }
    }
}

/// Full command ranges `[min, max]` of (vx m/s, vy m/s, ωz rad/s) in Stage-1 (locomotion)
/// training (reference §8.5).
pub const COMMAND_RANGE_LOCOMOTION: [[f32; 2]; 3] = [
    [-1.5, 1.5],
    [-0.5, 0.5],
    [-std::f32::consts::FRAC_PI_4, std::f32::consts::FRAC_PI_4],
];
/// Full command ranges in transport (Stage-2) training (reference §8.3).
pub const COMMAND_RANGE_TRANSPORT: [[f32; 2]; 3] = [
    [-1.0, 1.0],
    [0.0, 0.0],
    [-std::f32::consts::FRAC_PI_4, std::f32::consts::FRAC_PI_4],
];

/// Leg joint position limits, rad, in [`JOINTS`] order (`assets/go2w.urdf`; locowm-sim's tests
/// check them against the URDF it loads). The URDF's own digits, not π/3 or π/2.
#[allow(clippy::approx_constant)]
pub const LEG_LOWER: [f32; 12] = [
    -1.0472,
    -1.570_796_3,
    -2.7227,
    -1.0472,
    -1.570_796_3,
    -2.7227,
    -1.0472,
    -0.5236,
    -2.7227,
    -1.0472,
    -0.5236,
    -2.7227,
];
/// Upper leg joint limits, rad.
#[allow(clippy::approx_constant)]
pub const LEG_UPPER: [f32; 12] = [
    1.0472, 3.4907, -0.83776, 1.0472, 3.4907, -0.83776, 1.0472, 4.5379, -0.83776, 1.0472, 4.5379, -0.83776,
];
/// Wheel speed limit, rad/s (the URDF's velocity limit).
pub const WHEEL_SPEED_LIMIT: f32 = 30.1;

/// The action path from raw actions to joint targets (reference §0): a first-order low-pass
/// per joint (coefficients from [`LEG_FILTER_HZ`] / [`WHEEL_FILTER_HZ`] at the control rate),
/// then leg position targets `q0 + 0.25·ã` and wheel velocity targets `10·ã`. A non-finite
/// raw action counts as 0. Used by the simulator and by deployment.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ActionPath {
    /// The filtered actions.
    pub filtered: [f32; ACTIONS],
}

impl ActionPath {
    /// Filters `raw` (α per joint: `alpha_leg` for the legs, `alpha_wheel` for the wheels) and
    /// returns the targets: 12 leg positions (rad) then 4 wheel velocities (rad/s).
    pub fn step(&mut self, raw: &[f32; ACTIONS], alpha_leg: f32, alpha_wheel: f32) -> [f32; ACTIONS] {
        let mut targets = [0.0f32; ACTIONS];
        for k in 0..ACTIONS {
            let a = if raw[k].is_finite() { raw[k] } else { 0.0 };
            let alpha = if k < 12 { alpha_leg } else { alpha_wheel };
            self.filtered[k] = alpha * a + (1.0 - alpha) * self.filtered[k];
            targets[k] = if k < 12 {
                DEFAULT_POSE[k] + LEG_ACTION_SCALE * self.filtered[k]
            } else {
                WHEEL_ACTION_SCALE * self.filtered[k]
            };
        }
        targets
    }

    /// The filter state whose targets are `targets` (12 leg positions, rad, then 4 wheel
    /// velocities, rad/s): the inverse of [`ActionPath::step`]'s scale and offset.
    pub fn giving(targets: &[f32; ACTIONS]) -> Self {
        Self {
            filtered: std::array::from_fn(|k| {
                if k < 12 {
                    (targets[k] - DEFAULT_POSE[k]) / LEG_ACTION_SCALE
                } else {
                    targets[k] / WHEEL_ACTION_SCALE
                }
            }),
        }
    }
}

/// First-order low-pass coefficient at control period `dt` for cut-off `hz`.
pub fn lowpass_alpha(hz: f32, dt: f32) -> f32 {
    1.0 - (-std::f32::consts::TAU * hz * dt).exp()
}

/// The default joint pose q0 in [`JOINTS`] order (hip 0, thigh 0.8, calf −1.5; wheels 0).
pub const DEFAULT_POSE: [f32; ACTIONS] = [
    0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.0, 0.0, 0.0,
];

/// The 16 actuated joints in the order used by actions, joint observations and torques:
/// the 12 leg joints leg-major (FR, FL, RR, RL; hip, thigh, calf), then the 4 wheels in the
/// same leg order. See docs/decisions.md, "Joint order".
#[rustfmt::skip]
pub const JOINTS: [&str; ACTIONS] = [
    "FR_hip_joint", "FR_thigh_joint", "FR_calf_joint",
    "FL_hip_joint", "FL_thigh_joint", "FL_calf_joint",
    "RR_hip_joint", "RR_thigh_joint", "RR_calf_joint",
    "RL_hip_joint", "RL_thigh_joint", "RL_calf_joint",
    "FR_foot_joint", "FL_foot_joint", "RR_foot_joint", "RL_foot_joint",
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widths_by_hand() {
        assert_eq!(FORECAST, 45);
        assert_eq!(ADAPTER_IN, 323);
        assert_eq!(RECON_ADAPTER_IN, 287);
        assert_eq!(CRITIC_OBS_TRANSPORT - CRITIC_OBS_LOCOMOTION, 36);
        assert_eq!(obs::LAST_ACTION + ACTIONS, POLICY_OBS);
        assert_eq!(
            (obs::ANG_VEL, obs::GRAVITY, obs::JOINT_POS, obs::JOINT_VEL),
            (18, 36, 54, 150)
        );
        assert_eq!(obs::frame(obs::COMMAND, 3, HISTORY - 1), 15, "the newest command");
    }

    /// `next_known` is the next push at every entry but the late ones, whatever the frame.
    #[test]
    fn the_next_observation_is_known_but_for_the_newest_frame() {
        use obs::{PolicyObs, Readings, late_entries};
        let late = late_entries();
        assert_eq!(late.len(), 41);
        assert_eq!((late[0], late[3], late[9], late[25]), (15, 33, 150 - 96 + 80, 230));
        let reading = |t: f32| Readings {
            command: [t, 0.1 * t, -t],
            ang_vel: [t.sin(), t.cos(), 0.3],
            gravity: [0.1 * t, 0.0, -1.0],
            joint_pos_rel: std::array::from_fn(|k| (k as f32 + t).sin()),
            joint_vel: std::array::from_fn(|k| (k as f32 * t).cos() * 20.0),
            last_action: std::array::from_fn(|k| k as f32 * 0.1 - t),
        };
        let mut o = PolicyObs::default();
        o.push(&reading(0.0), true, None);
        for t in 1..9 {
            let next_action = reading(t as f32).last_action;
            let known = o.next_known(&next_action);
            o.push(&reading(t as f32), false, None);
            for i in 0..POLICY_OBS {
                if !late.contains(&i) {
                    assert_eq!(known.as_slice()[i].to_bits(), o.as_slice()[i].to_bits(), "entry {i}");
                }
            }
        }
    }

    #[test]
    fn the_action_path_by_hand_and_its_inverse() {
        let mut p = ActionPath::default();
        let mut raw = [0.0f32; ACTIONS];
        raw[1] = 2.0; // thigh
        raw[12] = -1.0; // wheel
        raw[2] = f32::NAN; // counts as 0
        let t = p.step(&raw, 0.5, 0.25);
        // legs: q0 + 0.25 · (0.5 · 2); wheels: 10 · (0.25 · −1)
        assert_eq!(t[1], 0.8 + 0.25);
        assert_eq!(t[2], -1.5);
        assert_eq!(t[12], -2.5);
        // the inverse, up to the rounding of q0 + 0.25 · f
        let q = ActionPath::giving(&t);
        assert!((q.filtered[1] - 1.0).abs() < 1e-6, "{}", q.filtered[1]);
        assert_eq!(q.filtered[12], -0.25);
        assert_eq!(q.filtered[2], 0.0);
        let mut again = q;
        let t2 = again.step(&q.filtered, 1.0, 1.0);
        assert!(t.iter().zip(&t2).all(|(a, b)| (a - b).abs() < 1e-6));
    }
}
