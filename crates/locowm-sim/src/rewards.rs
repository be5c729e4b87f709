//! Reward terms: each a named function of the step's [`RewardInputs`], sanitised with its own
//! clip, then × weight × dt (reference §8.2–8.3, §12.1, §12.20).

/// Everything a reward term reads, computed once per control step (body frame unless noted).
#[derive(Clone, Debug, Default)]
pub struct RewardInputs {
    /// Command (vx, vy, ωz).
    pub command: [f32; 3],
    /// Base linear velocity, body frame.
    pub lin_vel_b: [f32; 3],
    /// Base angular velocity, body frame.
    pub ang_vel_b: [f32; 3],
    /// Projected gravity, body frame (unit vector).
    pub gravity_b: [f32; 3],
    /// Ideal projected gravity, body frame (section 6 of the reference).
    pub ideal_gravity_b: [f32; 3],
    /// Base linear acceleration, body frame, m/s² (raw).
    pub lin_acc_b: [f32; 3],
    /// Applied joint torques, N·m.
    pub torques: [f32; 16],
    /// Joint accelerations, rad/s².
    pub joint_acc: [f32; 16],
    /// Joint positions minus the default pose.
    pub joint_pos_rel: [f32; 16],
    /// Raw actions of this and the previous step.
    pub action: [f32; 16],
    /// Previous raw action.
    pub prev_action: [f32; 16],
    /// Base height above the mean terrain height under it (3 × 3 samples), m.
    pub base_height_above_terrain: f32,
    /// Largest contact force on the base and on each hip, thigh and calf, N.
    pub body_contact: [f32; 13],
    /// `track_gravity_exp` as the authors' code computes it (see
    /// [`crate::config::TrackGravity`]).
    pub track_gravity_reference_code: bool,
}

/// The reward terms locowm knows. Names are the TOML keys.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RewardTerm {
    /// exp(−(c_vx − v_x)²/0.25) · (−g_z).
    TrackLinVelX,
    /// exp(−(c_vy − v_y)²/0.25) · (−g_z).
    TrackLinVelY,
    /// exp(−(c_ωz − ω_z)²/0.25) · (−g_z).
    TrackAngVelZ,
    /// v_z², clip 4.
    LinVelZL2,
    /// ω_x² + ω_y², clip 100.
    AngVelXyL2,
    /// g_x² + g_y², clip 0.2.
    FlatOrientationL2,
    /// Σ τ², clip 5000.
    JointTorquesL2,
    /// Σ q̈² over the legs, clip 4e6.
    LegJointAccL2,
    /// Σ q̈² over the wheels, clip 4e7.
    WheelJointAccL2,
    /// (z − (0.40 + terrain))², clip 0.09.
    BaseHeightL2,
    /// Number of non-wheel bodies with a contact force above 0.1 N.
    UndesiredContacts,
    /// Σ (a_t − a_{t−1})² with differences clamped to ±7.
    ActionRateL2,
    /// Σ |q − q0| over the legs when ‖command‖ < 0.1, clip 4.
    StandStillWithoutCmd,
    /// Σ (q − q0)² over the hips.
    HipDeviationL2,
    /// Σ (q − q0)² over the legs.
    JointDeviationL2,
    /// exp(−‖g_xy − g*_xy‖²/0.25) with g* the ideal gravity (body frame).
    TrackGravityExp,
    /// (clamp(a_x² − 1, 0, 81) + clamp(a_y² − 1, 0, 81)) / 2.
    BaseAccL2,
}

/// Stage-1 weights (reference §8.2).
pub const LOCOMOTION_WEIGHTS: &[(RewardTerm, f32)] = &[
    (RewardTerm::TrackLinVelX, 1.0),
    (RewardTerm::TrackLinVelY, 0.75),
    (RewardTerm::TrackAngVelZ, 0.75),
    (RewardTerm::LinVelZL2, -2.0),
    (RewardTerm::AngVelXyL2, -0.05),
    (RewardTerm::FlatOrientationL2, -0.5),
    (RewardTerm::JointTorquesL2, -2e-4),
    (RewardTerm::LegJointAccL2, -2.5e-7),
    (RewardTerm::WheelJointAccL2, -2.5e-9),
    (RewardTerm::BaseHeightL2, -10.0),
    (RewardTerm::UndesiredContacts, -1.0),
    (RewardTerm::ActionRateL2, -0.01),
    (RewardTerm::StandStillWithoutCmd, -0.25),
    (RewardTerm::HipDeviationL2, -0.3),
    (RewardTerm::JointDeviationL2, -0.1),
];

/// Stage-2 / end-to-end weights (reference §8.3): locomotion without base height and flat
/// orientation, v_z weight −10, plus gravity tracking and the acceleration penalty.
pub const TRANSPORT_WEIGHTS: &[(RewardTerm, f32)] = &[
    (RewardTerm::TrackLinVelX, 1.0),
    (RewardTerm::TrackLinVelY, 0.75),
    (RewardTerm::TrackAngVelZ, 0.75),
    (RewardTerm::LinVelZL2, -10.0),
    (RewardTerm::AngVelXyL2, -0.05),
    (RewardTerm::JointTorquesL2, -2e-4),
    (RewardTerm::LegJointAccL2, -2.5e-7),
    (RewardTerm::WheelJointAccL2, -2.5e-9),
    (RewardTerm::UndesiredContacts, -1.0),
    (RewardTerm::ActionRateL2, -0.01),
    (RewardTerm::StandStillWithoutCmd, -0.25),
    (RewardTerm::HipDeviationL2, -0.3),
    (RewardTerm::JointDeviationL2, -0.1),
    (RewardTerm::TrackGravityExp, 0.5),
    (RewardTerm::BaseAccL2, -0.2),
];

fn sanitize(x: f32, clip: f32) -> f32 {
    if x.is_nan() { 0.0 } else { x.clamp(-clip, clip) }
}

impl RewardTerm {
    /// Every term, in a fixed order (the order of per-term sums in step info).
    pub const ALL: [RewardTerm; 17] = [
        Self::TrackLinVelX,
        Self::TrackLinVelY,
        Self::TrackAngVelZ,
        Self::LinVelZL2,
        Self::AngVelXyL2,
        Self::FlatOrientationL2,
        Self::JointTorquesL2,
        Self::LegJointAccL2,
        Self::WheelJointAccL2,
        Self::BaseHeightL2,
        Self::UndesiredContacts,
        Self::ActionRateL2,
        Self::StandStillWithoutCmd,
        Self::HipDeviationL2,
        Self::JointDeviationL2,
        Self::TrackGravityExp,
        Self::BaseAccL2,
    ];

    /// The TOML key.
    pub fn name(self) -> &'static str {
        match self {
            Self::TrackLinVelX => "track_lin_vel_x",
            Self::TrackLinVelY => "track_lin_vel_y",
            Self::TrackAngVelZ => "track_ang_vel_z",
            Self::LinVelZL2 => "lin_vel_z_l2",
            Self::AngVelXyL2 => "ang_vel_xy_l2",
            Self::FlatOrientationL2 => "flat_orientation_l2",
            Self::JointTorquesL2 => "joint_torques_l2",
            Self::LegJointAccL2 => "leg_joint_acc_l2",
            Self::WheelJointAccL2 => "wheel_joint_acc_l2",
            Self::BaseHeightL2 => "base_height_l2",
            Self::UndesiredContacts => "undesired_contacts",
            Self::ActionRateL2 => "action_rate_l2",
            Self::StandStillWithoutCmd => "stand_still_without_cmd",
            Self::HipDeviationL2 => "hip_deviation_l2",
            Self::JointDeviationL2 => "joint_deviation_l2",
            Self::TrackGravityExp => "track_gravity_exp",
            Self::BaseAccL2 => "base_acc_l2",
        }
    }

    /// The term with this TOML key.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|t| t.name() == name)
    }

    /// The raw (unweighted, sanitised) value.
    pub fn value(self, r: &RewardInputs) -> f32 {
        let upright = -r.gravity_b[2];
        let track = |c: f32, v: f32| (-(c - v) * (c - v) / 0.25).exp() * upright;
        let sq = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>();
        let (raw, clip) = match self {
            Self::TrackLinVelX => (track(r.command[0], r.lin_vel_b[0]), 1e6),
            Self::TrackLinVelY => (track(r.command[1], r.lin_vel_b[1]), 1e6),
            Self::TrackAngVelZ => (track(r.command[2], r.ang_vel_b[2]), 1e6),
            Self::LinVelZL2 => (r.lin_vel_b[2] * r.lin_vel_b[2], 4.0),
            Self::AngVelXyL2 => (sq(&r.ang_vel_b[..2]), 100.0),
            Self::FlatOrientationL2 => (sq(&r.gravity_b[..2]), 0.2),
            Self::JointTorquesL2 => (sq(&r.torques), 5000.0),
            Self::LegJointAccL2 => (sq(&r.joint_acc[..12]), 4e6),
            Self::WheelJointAccL2 => (sq(&r.joint_acc[12..]), 4e7),
            Self::BaseHeightL2 => {
                let e = r.base_height_above_terrain - 0.40;
                (e * e, 0.09)
            }
            Self::UndesiredContacts => (r.body_contact.iter().filter(|&&f| f > 0.1).count() as f32, 1e6),
            Self::ActionRateL2 => {
                let s: f32 = r
                    .action
                    .iter()
                    .zip(&r.prev_action)
                    .map(|(a, b)| (a - b).clamp(-7.0, 7.0).powi(2))
                    .sum();
                (s, 1e6)
            }
            Self::StandStillWithoutCmd => {
                let moving = sq(&r.command).sqrt() >= 0.1;
                (
                    if moving {
                        0.0
                    } else {
                        r.joint_pos_rel[..12].iter().map(|x| x.abs()).sum()
                    },
                    4.0,
                )
            }
            Self::HipDeviationL2 => ((0..4).map(|l| r.joint_pos_rel[3 * l].powi(2)).sum(), 1e6),
            Self::JointDeviationL2 => (sq(&r.joint_pos_rel[..12]), 1e6),
            Self::TrackGravityExp => {
                // effective: the ideal gravity's tilt in the base frame (0 when the platform's
                // normal is along it); reference code: body gravity minus body ideal gravity
                let (dx, dy) = if r.track_gravity_reference_code {
                    (
                        r.gravity_b[0] - r.ideal_gravity_b[0],
                        r.gravity_b[1] - r.ideal_gravity_b[1],
                    )
                } else {
                    (r.ideal_gravity_b[0], r.ideal_gravity_b[1])
                };
                ((-(dx * dx + dy * dy) / 0.25).exp(), 1e6)
            }
            Self::BaseAccL2 => {
                let p = |a: f32| (a * a - 1.0).clamp(0.0, 81.0);
                ((p(r.lin_acc_b[0]) + p(r.lin_acc_b[1])) / 2.0, 1e6)
            }
        };
        sanitize(raw, clip)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn upright() -> RewardInputs {
        RewardInputs {
            gravity_b: [0.0, 0.0, -1.0],
            ideal_gravity_b: [0.0, 0.0, -1.0],
            ..Default::default()
        }
    }

    #[test]
    fn tracking_by_hand() {
        let mut r = upright();
        r.command = [1.0, 0.0, 0.0];
        r.lin_vel_b = [0.5, 0.0, 0.0];
        assert!((RewardTerm::TrackLinVelX.value(&r) - (-1.0f32).exp()).abs() < 1e-6);
        assert_eq!(RewardTerm::TrackLinVelY.value(&r), 1.0);
        // upside down the tracking reward turns negative
        r.gravity_b = [0.0, 0.0, 1.0];
        assert_eq!(RewardTerm::TrackLinVelY.value(&r), -1.0);
    }

    /// Forward acceleration 2 m/s² (×1.5 → 3): the effective gravity points along
    /// (−3, 0, −9.81)/n. A base pitched nose-down by θ* = atan(3/9.81) has that direction
    /// along its −z: the paper's comparison scores it 1, a level base exp(−(3/n)²/0.25). The
    /// authors' code scores both about the same (it compares two vectors rotated alike).
    #[test]
    fn gravity_tracking_leans_into_the_acceleration() {
        let a = 3.0f32;
        let n = (a * a + 9.81 * 9.81f32).sqrt();
        let ideal_w = [-a / n, 0.0, -9.81 / n];
        // base-frame coordinates of a world vector for a pitch θ about +y
        let body = |th: f32, v: [f32; 3]| {
            [
                th.cos() * v[0] - th.sin() * v[2],
                v[1],
                th.sin() * v[0] + th.cos() * v[2],
            ]
        };
        let at = |th: f32, code: bool| {
            let r = RewardInputs {
                gravity_b: body(th, [0.0, 0.0, -1.0]),
                ideal_gravity_b: body(th, ideal_w),
                track_gravity_reference_code: code,
                ..upright()
            };
            RewardTerm::TrackGravityExp.value(&r)
        };
        let star = (a / 9.81f32).atan();
        assert!(
            (at(star, false) - 1.0).abs() < 1e-6,
            "at the ideal tilt: {}",
            at(star, false)
        );
        let level = (-(a / n).powi(2) / 0.25).exp();
        assert!((at(0.0, false) - level).abs() < 1e-6);
        assert!(at(-star, false) < level, "leaning the wrong way is worse than level");
        // the reference code's comparison moves by under 5 % between level and the ideal tilt
        assert!((at(0.0, true) - level).abs() < 1e-6);
        assert!(
            (at(star, true) / at(0.0, true) - 1.0).abs() < 0.05,
            "{} {}",
            at(star, true),
            at(0.0, true)
        );
    }

    #[test]
    fn penalties_by_hand_and_clipped() {
        let mut r = upright();
        r.lin_vel_b = [0.0, 0.0, 3.0];
        assert_eq!(RewardTerm::LinVelZL2.value(&r), 4.0, "9 clipped to 4");
        r.action = [10.0; 16];
        assert_eq!(
            RewardTerm::ActionRateL2.value(&r),
            16.0 * 49.0,
            "differences clamped to ±7"
        );
        r.body_contact[0] = 0.2;
        r.body_contact[5] = 0.05;
        assert_eq!(RewardTerm::UndesiredContacts.value(&r), 1.0);
        r.joint_pos_rel[0] = 0.5;
        r.joint_pos_rel[1] = -1.0;
        assert_eq!(RewardTerm::HipDeviationL2.value(&r), 0.25);
        assert_eq!(RewardTerm::JointDeviationL2.value(&r), 1.25);
        assert_eq!(RewardTerm::StandStillWithoutCmd.value(&r), 1.5);
        r.command = [0.5, 0.0, 0.0];
        assert_eq!(RewardTerm::StandStillWithoutCmd.value(&r), 0.0);
        r.lin_acc_b = [2.0, 0.5, 30.0];
        assert_eq!(RewardTerm::BaseAccL2.value(&r), 1.5, "(3 + 0)/2; z ignored");
        r.base_height_above_terrain = 0.30;
        assert!((RewardTerm::BaseHeightL2.value(&r) - 0.01).abs() < 1e-6);
    }

    #[test]
    fn names_round_trip() {
        for t in RewardTerm::ALL {
            assert_eq!(RewardTerm::from_name(t.name()), Some(t));
        }
        assert_eq!(RewardTerm::from_name("track_lin_vel"), None);
    }
}
