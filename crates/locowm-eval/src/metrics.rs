//! Per-trial metrics and their aggregation across trials.

/// Wraps an angle to `[−π, π)`.
pub fn wrap_angle(a: f32) -> f32 {
    let two_pi = std::f32::consts::TAU;
    let w = (a + std::f32::consts::PI).rem_euclid(two_pi) - std::f32::consts::PI;
    if w >= std::f32::consts::PI { w - two_pi } else { w }
}

/// RMS, peak |·| and mean |·| of an error signal, each sample wrapped to `[−π, π)` first
/// when `angular` is set. `None` for an empty signal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorStats {
    /// Root mean square.
    pub rms: f32,
    /// Largest absolute value.
    pub peak: f32,
    /// Mean absolute value.
    pub mean_abs: f32,
    /// Signed mean (the bias of the error).
    pub mean: f32,
}

/// Statistics of `signal − target` (per sample), see [`ErrorStats`].
pub fn error_stats(signal: &[f32], target: &[f32], angular: bool) -> Option<ErrorStats> {
    assert_eq!(signal.len(), target.len());
    if signal.is_empty() {
        return None;
    }
    let (mut sq, mut peak, mut abs, mut sum) = (0.0f64, 0.0f32, 0.0f64, 0.0f64);
    for (s, t) in signal.iter().zip(target) {
        let e = if angular { wrap_angle(s - t) } else { s - t };
        sq += (e as f64).powi(2);
        abs += e.abs() as f64;
        sum += e as f64;
        peak = peak.max(e.abs());
    }
    let n = signal.len() as f64;
    Some(ErrorStats {
        rms: (sq / n).sqrt() as f32,
        peak,
        mean_abs: (abs / n) as f32,
        mean: (sum / n) as f32,
    })
}

/// Mean and sample standard deviation (n − 1; 0 for one value) over the finite values;
/// `None` if there are none.
pub fn mean_std(values: &[f32]) -> Option<(f32, f32)> {
    let v: Vec<f64> = values.iter().filter(|x| x.is_finite()).map(|&x| x as f64).collect();
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    Some((m as f32, s as f32))
}

/// Roll and pitch (rad) of a unit quaternion `[x, y, z, w]`: the x and y angles of the
/// Euler xyz decomposition R = Rz(yaw)·Ry(pitch)·Rx(roll), as Isaac Lab's
/// `euler_xyz_from_quat` computes them, each wrapped to `[−π, π)`.
pub fn roll_pitch(q: [f32; 4]) -> (f32, f32) {
    let [x, y, z, w] = q.map(|v| v as f64);
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    (wrap_angle(roll as f32), wrap_angle(pitch as f32))
}

/// Streaming form of [`error_stats`] for already-computed errors: RMS, peak |·| and
/// mean |·| without storing the signal.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Running {
    n: u32,
    sum_sq: f64,
    sum_abs: f64,
    sum: f64,
    peak: f32,
}

impl Running {
    /// Adds one error sample.
    pub fn push(&mut self, e: f32) {
        self.n += 1;
        self.sum_sq += (e as f64).powi(2);
        self.sum_abs += e.abs() as f64;
        self.sum += e as f64;
        self.peak = self.peak.max(e.abs());
    }

    /// Samples so far.
    pub fn count(&self) -> u32 {
        self.n
    }

    /// The statistics, `None` before the first sample.
    pub fn stats(&self) -> Option<ErrorStats> {
        (self.n > 0).then(|| ErrorStats {
            rms: (self.sum_sq / self.n as f64).sqrt() as f32,
            peak: self.peak,
            mean_abs: (self.sum_abs / self.n as f64) as f32,
            mean: (self.sum / self.n as f64) as f32,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::PI;

    #[test]
    fn wrapping() {
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-6);
        assert!((wrap_angle(PI) + PI).abs() < 1e-6, "π maps to −π");
        assert!((wrap_angle(-PI / 3.0) + PI / 3.0).abs() < 1e-6);
    }

    #[test]
    fn error_stats_by_hand() {
        // errors 3, −4 → rms √12.5, peak 4, mean |e| 3.5
        let s = error_stats(&[3.0, -4.0], &[0.0, 0.0], false).unwrap();
        assert!((s.rms - 12.5f32.sqrt()).abs() < 1e-6 && s.peak == 4.0 && s.mean_abs == 3.5 && s.mean == -0.5);
        // a 350° "error" is a −10° error once wrapped
        let s = error_stats(&[350f32.to_radians()], &[0.0], true).unwrap();
        assert!((s.peak - 10f32.to_radians()).abs() < 1e-5);
        assert!(error_stats(&[], &[], true).is_none());
    }

    #[test]
    fn mean_std_by_hand() {
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, f32::NAN]).unwrap();
        assert!((m - 2.0).abs() < 1e-6 && (s - 1.0).abs() < 1e-6);
        assert_eq!(mean_std(&[5.0]), Some((5.0, 0.0)));
        assert_eq!(mean_std(&[f32::NAN]), None);
    }

    #[test]
    fn roll_pitch_by_hand() {
        // a pure rotation of 0.3 rad about y: q = (0, sin 0.15, 0, cos 0.15)
        let (r, p) = roll_pitch([0.0, 0.15f32.sin(), 0.0, 0.15f32.cos()]);
        assert!(r.abs() < 1e-6 && (p - 0.3).abs() < 1e-6, "{r} {p}");
        // a pure rotation of −0.5 rad about x
        let (r, p) = roll_pitch([(-0.25f32).sin(), 0.0, 0.0, 0.25f32.cos()]);
        assert!((r + 0.5).abs() < 1e-6 && p.abs() < 1e-6);
        // yaw alone leaves both at zero
        let (r, p) = roll_pitch([0.0, 0.0, 1.0f32.sin(), 1.0f32.cos()]);
        assert!(r.abs() < 1e-6 && p.abs() < 1e-6);
        // yaw 90° then pitch 0.2: R = Rz·Ry, so q = qz ⊗ qy
        let (cz, sz, cy, sy) = (
            std::f32::consts::FRAC_PI_4.cos(),
            std::f32::consts::FRAC_PI_4.sin(),
            0.1f32.cos(),
            0.1f32.sin(),
        );
        let q = [-sz * sy, cz * sy, sz * cy, cz * cy];
        let (r, p) = roll_pitch(q);
        assert!(r.abs() < 1e-5 && (p - 0.2).abs() < 1e-5, "{r} {p}");
    }

    #[test]
    fn running_matches_error_stats() {
        let e = [0.5f32, -2.0, 1.25, 0.0, -0.75];
        let mut r = Running::default();
        assert!(r.stats().is_none());
        e.iter().for_each(|&x| r.push(x));
        assert_eq!(r.count(), 5);
        let a = r.stats().unwrap();
        let b = error_stats(&e, &[0.0; 5], false).unwrap();
        assert!((a.rms - b.rms).abs() < 1e-6 && a.peak == 2.0 && (a.mean_abs - 0.9).abs() < 1e-6);
        // signed mean (0.5 − 2 + 1.25 + 0 − 0.75) / 5 = −0.2
        assert!((a.mean + 0.2).abs() < 1e-6 && (b.mean + 0.2).abs() < 1e-6);
    }
}
