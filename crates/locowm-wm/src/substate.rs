//! Appendix A of the paper: reading a 9-vector substate as attitude, attitude rates and
//! world acceleration.

/// Pitch, roll, their rates and the world-frame acceleration encoded by one substate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SubstateReading {
    /// Pitch θ_p, rad (positive nose down: `u_x = sin θ_p`).
    pub pitch: f32,
    /// Roll θ_r, rad.
    pub roll: f32,
    /// dθ_p/dt, rad/s.
    pub pitch_rate: f32,
    /// dθ_r/dt, rad/s.
    pub roll_rate: f32,
    /// World-frame base acceleration (gravity excluded), m/s².
    pub accel_world: [f32; 3],
}

impl SubstateReading {
    /// Converts `z = [0.25·ω_B, 0.25·a_W, g_B]`. The projected gravity is normalised first
    /// (forecasts are not unit vectors); |pitch| is kept below 89° before the tangent.
    pub fn from_substate(z: &[f32]) -> Self {
        assert!(z.len() >= 9, "a substate has 9 values");
        let w = [4.0 * z[0], 4.0 * z[1], 4.0 * z[2]];
        let accel_world = [4.0 * z[3], 4.0 * z[4], 4.0 * z[5]];
        let n = (z[6] * z[6] + z[7] * z[7] + z[8] * z[8]).sqrt().max(1e-9);
        let (ux, uy, uz) = (z[6] / n, z[7] / n, z[8] / n);
        let pitch = ux.atan2((uy * uy + uz * uz).sqrt());
        let roll = (-uy).atan2(-uz);
        let tp = pitch.clamp(-89f32.to_radians(), 89f32.to_radians()).tan();
        let (sr, cr) = roll.sin_cos();
        Self {
            pitch,
            roll,
            pitch_rate: cr * w[1] - sr * w[2],
            roll_rate: w[0] + sr * tp * w[1] + cr * tp * w[2],
            accel_world,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gravity_body(pitch: f32, roll: f32) -> [f32; 3] {
        // R = Rz(0)·Ry(pitch)·Rx(roll); g_B = Rᵀ (0, 0, −1)
        let (sp, cp) = pitch.sin_cos();
        let (sr, cr) = roll.sin_cos();
        [sp, -cp * sr, -cp * cr]
    }

    #[test]
    fn level_and_still() {
        let r = SubstateReading::from_substate(&[0.0, 0.0, 0.0, 0.25, 0.0, -0.5, 0.0, 0.0, -1.0]);
        assert_eq!((r.pitch, r.roll, r.pitch_rate, r.roll_rate), (0.0, 0.0, 0.0, 0.0));
        assert_eq!(r.accel_world, [1.0, 0.0, -2.0]);
    }

    #[test]
    fn recovers_pitch_and_roll() {
        for (p, r) in [(0.2f32, 0.0f32), (0.0, -0.3), (0.15, 0.25), (-0.4, 0.1)] {
            let g = gravity_body(p, r);
            // forecasts are not unit length: scale it
            let z = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.3 * g[0], 1.3 * g[1], 1.3 * g[2]];
            let s = SubstateReading::from_substate(&z);
            assert!(
                (s.pitch - p).abs() < 1e-5 && (s.roll - r).abs() < 1e-5,
                "{p} {r} -> {s:?}"
            );
        }
    }

    /// Pure pitching at level roll: θ̇_p = ω_y; pure rolling at level pitch: θ̇_r = ω_x.
    #[test]
    fn rates_by_hand() {
        let z = [0.25 * 0.7, 0.25 * 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0];
        let s = SubstateReading::from_substate(&z);
        assert!((s.pitch_rate - 0.3).abs() < 1e-6 && (s.roll_rate - 0.7).abs() < 1e-6);
    }
}
