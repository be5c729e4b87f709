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

/// The Wilson score interval for `successes` of `n` Bernoulli trials, as fractions `(lo, hi)`,
/// at `z` standard errors (1.96 for 95 %): the `p` whose normal-approximation test against the
/// observed rate does not reject, which stays inside `[0, 1]` and is not empty at 0 or `n`
/// successes, where the plain `p̂ ± z·√(p̂(1 − p̂)/n)` collapses to a point. `None` for no
/// trials, more successes than trials, or a `z` that is not finite and positive.
pub fn wilson_interval(successes: usize, n: usize, z: f64) -> Option<(f64, f64)> {
    if n == 0 || successes > n || !(z.is_finite() && z > 0.0) {
        return None;
    }
    let (k, n) = (successes as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denom;
    Some(((centre - half).max(0.0), (centre + half).min(1.0)))
}

/// [`wilson_interval`] at 95 % (z = 1.959964), in percent, as the tables print it: `"83.0–96.6"`,
/// or `"–"` for no trials.
pub fn wilson95_pct(successes: usize, n: usize) -> String {
    match wilson_interval(successes, n, 1.959_964) {
        Some((lo, hi)) => format!("{:.1}–{:.1}", 100.0 * lo, 100.0 * hi),
        None => "–".into(),
    }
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

/// Gravity in the ideal-tilt formulas (reference §6).
pub const G: f32 = 9.81;
/// Dead band on the filtered horizontal acceleration, m/s² (the simulator's, reference §6).
pub const IDEAL_DEAD_BAND: f32 = locowm_sim::IDEAL_GRAVITY_DEAD_BAND;
/// Gain on the filtered horizontal acceleration (the simulator's, reference §6).
pub const IDEAL_GAIN: f32 = locowm_sim::IDEAL_GRAVITY_GAIN;

/// The ideal pitch θ* (rad) for a filtered forward acceleration `a_x` (world frame, m/s²):
/// the platform normal along −g_ideal = (1.5·a_x, 9.81) normalised, i.e. θ* = atan(1.5·a_x / g),
/// with |a_x| < 0.1 m/s² read as 0 (reference §6; positive: nose down, leaning into a forward
/// acceleration, the sign of `roll_pitch`'s pitch).
pub fn ideal_pitch(a_x: f32) -> f32 {
    let a = if a_x.abs() < IDEAL_DEAD_BAND {
        0.0
    } else {
        IDEAL_GAIN * a_x
    };
    (a / G).atan()
}

/// Pearson correlation of two equally long signals; `None` with fewer than two samples or a
/// constant signal.
pub fn correlation(x: &[f32], y: &[f32]) -> Option<f32> {
    assert_eq!(x.len(), y.len(), "signals of equal length");
    let n = x.len();
    if n < 2 {
        return None;
    }
    let mean = |v: &[f32]| v.iter().map(|&a| f64::from(a)).sum::<f64>() / n as f64;
    let (mx, my) = (mean(x), mean(y));
    let (mut sxy, mut sxx, mut syy) = (0.0f64, 0.0f64, 0.0f64);
    for (&a, &b) in x.iter().zip(y) {
        let (dx, dy) = (f64::from(a) - mx, f64::from(b) - my);
        sxy += dx * dy;
        sxx += dx * dx;
        syy += dy * dy;
    }
    (sxx > 0.0 && syy > 0.0).then(|| (sxy / (sxx * syy).sqrt()) as f32)
}

/// The lag `k` in `−max_lag..=max_lag` (samples) that maximises the correlation of `x[t]`
/// with `y[t + k]` over their overlap, and that correlation: a positive `k` means `y` follows
/// `x` by `k` samples. `None` when no lag leaves two samples of overlap with variance.
pub fn best_lag(x: &[f32], y: &[f32], max_lag: usize) -> Option<(i32, f32)> {
    assert_eq!(x.len(), y.len(), "signals of equal length");
    let n = x.len() as i64;
    let m = max_lag as i64;
    let mut best: Option<(i32, f32)> = None;
    for k in -m..=m {
        let (xs, ys) = if k >= 0 {
            let k = (k.min(n)) as usize;
            (&x[..x.len() - k], &y[k..])
        } else {
            let k = ((-k).min(n)) as usize;
            (&x[k..], &y[..y.len() - k])
        };
        if let Some(c) = correlation(xs, ys)
            && best.is_none_or(|(_, b)| c > b)
        {
            best = Some((k as i32, c));
        }
    }
    best
}

/// Where a success-rate curve over increasing forces crosses 50 %.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Envelope {
    /// Already below 50 % at the smallest force.
    Below(f32),
    /// Crosses 50 % at this force (linear interpolation between the two grid forces).
    At(f32),
    /// At or above 50 % up to the largest force.
    Above(f32),
}

/// The 50 % envelope of `rates` (0..=1) over the increasing `forces`.
///
/// # Panics
/// If the slices differ in length or are empty.
pub fn envelope_50(forces: &[f32], rates: &[f32]) -> Envelope {
    assert!(!forces.is_empty() && forces.len() == rates.len(), "one rate per force");
    if rates[0] < 0.5 {
        return Envelope::Below(forces[0]);
    }
    for i in 1..forces.len() {
        if rates[i] < 0.5 {
            let (f0, f1, r0, r1) = (forces[i - 1], forces[i], rates[i - 1], rates[i]);
            return Envelope::At(f0 + (f1 - f0) * (r0 - 0.5) / (r0 - r1));
        }
    }
    Envelope::Above(forces[forces.len() - 1])
}

/// The bin of a body-frame push direction (rad, 0 = forward, counter-clockwise) among `n`
/// equal bins centred on `k · 2π / n`.
///
/// # Panics
/// If `n` is 0.
pub fn direction_bin(angle: f32, n: usize) -> usize {
    assert!(n > 0, "at least one bin");
    let width = std::f32::consts::TAU / n as f32;
    let a = (angle + width / 2.0).rem_euclid(std::f32::consts::TAU);
    ((a / width) as usize).min(n - 1)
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

    #[test]
    fn ideal_pitch_by_hand() {
        assert_eq!(ideal_pitch(0.05), 0.0, "inside the dead band");
        // 1.5 · 9.81 / 9.81 = 1.5: atan(1.5)
        assert!((ideal_pitch(9.81) - 1.5f32.atan()).abs() < 1e-6);
        assert!((ideal_pitch(-2.0) + (3.0f32 / 9.81).atan()).abs() < 1e-6);
    }

    #[test]
    fn correlation_and_lag_by_hand() {
        let x = [1.0, 2.0, 3.0, 4.0];
        assert!((correlation(&x, &[2.0, 4.0, 6.0, 8.0]).unwrap() - 1.0).abs() < 1e-6);
        assert!((correlation(&x, &[4.0, 3.0, 2.0, 1.0]).unwrap() + 1.0).abs() < 1e-6);
        // x = (1, 2, 3), y = (1, 3, 2): Σdx·dy = 1, Σdx² = Σdy² = 2 → r = 0.5
        assert!((correlation(&[1.0, 2.0, 3.0], &[1.0, 3.0, 2.0]).unwrap() - 0.5).abs() < 1e-6);
        assert_eq!(correlation(&x, &[1.0; 4]), None, "a constant signal");
        assert_eq!(correlation(&[1.0], &[1.0]), None);
        // y follows x by 3 samples
        let x: Vec<f32> = (0..60)
            .map(|t| (t as f32 * 0.3).sin() + 0.1 * (t as f32 * 1.7).cos())
            .collect();
        let mut y = vec![0.0; 60];
        y[3..].copy_from_slice(&x[..57]);
        let (lag, c) = best_lag(&x, &y, 6).unwrap();
        assert_eq!(lag, 3);
        assert!((c - 1.0).abs() < 1e-5, "{c}");
        let (lag, _) = best_lag(&y, &x, 6).unwrap();
        assert_eq!(lag, -3);
    }

    #[test]
    fn wilson_interval_by_hand() {
        // 59 of 64, z = 1.96: p̂ = 0.921875, z²/n = 0.060025, centre = (p̂ + z²/2n) / (1 + z²/n)
        // = 0.951888 / 1.060025 = 0.897986, half-width = 1.96 · √(p̂(1 − p̂)/n + z²/4n²) / 1.060025
        // = 1.96 · √(0.00112534 + 0.00023447) / 1.060025 = 0.068183
        let (lo, hi) = wilson_interval(59, 64, 1.96).unwrap();
        assert!(
            (lo - 0.829803).abs() < 1e-5 && (hi - 0.966169).abs() < 1e-5,
            "{lo} {hi}"
        );
        // none of 16: [0, z² / (n + z²)] = [0, 3.8416 / 19.8416]; all of 16: [n / (n + z²), 1]
        let (lo, hi) = wilson_interval(0, 16, 1.96).unwrap();
        assert!(lo == 0.0 && (hi - 3.8416 / 19.8416).abs() < 1e-12, "{lo} {hi}");
        let (lo, hi) = wilson_interval(16, 16, 1.96).unwrap();
        assert!((lo - 16.0 / 19.8416).abs() < 1e-12 && hi == 1.0, "{lo} {hi}");
        // half of 4: symmetric about 0.5, centre exactly 0.5
        let (lo, hi) = wilson_interval(2, 4, 1.96).unwrap();
        assert!((lo + hi - 1.0).abs() < 1e-12 && lo > 0.1 && lo < 0.2, "{lo} {hi}");
        assert_eq!(wilson_interval(0, 0, 1.96), None);
        assert_eq!(wilson_interval(5, 4, 1.96), None);
        assert_eq!(wilson_interval(1, 4, f64::NAN), None);
        assert_eq!(wilson_interval(1, 4, 0.0), None);
        assert_eq!(wilson95_pct(59, 64), "83.0–96.6");
        assert_eq!(wilson95_pct(0, 0), "–");
    }

    #[test]
    fn envelope_by_hand() {
        let f = [50.0, 100.0, 150.0, 200.0];
        assert_eq!(envelope_50(&f, &[1.0, 0.75, 0.25, 0.0]), Envelope::At(125.0));
        assert_eq!(envelope_50(&f, &[1.0, 1.0, 0.6, 0.4]), Envelope::At(175.0));
        assert_eq!(envelope_50(&f, &[0.4, 0.2, 0.0, 0.0]), Envelope::Below(50.0));
        assert_eq!(envelope_50(&f, &[1.0, 0.9, 0.5, 0.5]), Envelope::Above(200.0));
    }

    #[test]
    fn direction_bins_by_hand() {
        use std::f32::consts::{FRAC_PI_2, PI};
        assert_eq!(direction_bin(0.0, 16), 0);
        assert_eq!(direction_bin(FRAC_PI_2, 4), 1);
        assert_eq!(direction_bin(PI, 4), 2);
        assert_eq!(direction_bin(-FRAC_PI_2, 4), 3);
        // the bin edges sit halfway: just below π/4 is bin 0 of 4, just above is bin 1
        assert_eq!(direction_bin(PI / 4.0 - 1e-4, 4), 0);
        assert_eq!(direction_bin(PI / 4.0 + 1e-4, 4), 1);
        assert_eq!(direction_bin(-1e-4, 16), 0);
        assert_eq!(direction_bin(7.0 * PI, 2), 1);
    }
}
