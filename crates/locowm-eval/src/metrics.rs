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
}

/// Statistics of `signal − target` (per sample), see [`ErrorStats`].
pub fn error_stats(signal: &[f32], target: &[f32], angular: bool) -> Option<ErrorStats> {
    assert_eq!(signal.len(), target.len());
    if signal.is_empty() {
        return None;
    }
    let (mut sq, mut peak, mut abs) = (0.0f64, 0.0f32, 0.0f64);
    for (s, t) in signal.iter().zip(target) {
        let e = if angular { wrap_angle(s - t) } else { s - t };
        sq += (e as f64).powi(2);
        abs += e.abs() as f64;
        peak = peak.max(e.abs());
    }
    let n = signal.len() as f64;
    Some(ErrorStats {
        rms: (sq / n).sqrt() as f32,
        peak,
        mean_abs: (abs / n) as f32,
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
        assert!((s.rms - 12.5f32.sqrt()).abs() < 1e-6 && s.peak == 4.0 && s.mean_abs == 3.5);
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
}
