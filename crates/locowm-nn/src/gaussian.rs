//! A diagonal Gaussian action head with a state-independent standard deviation.

use rand::Rng;

const LN_2PI: f32 = 1.837_877_1; // ln(2π)

/// How the learnable standard deviation is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StdParam {
    /// The parameter *is* σ, clamped to `[min, max]` (rsl_rl's `noise_std_type = "scalar"`).
    Std,
    /// The parameter is ln σ, clamped to `[min, max]` (rsl_rl's `"log"`).
    LogStd,
}

/// `N(mean, diag(σ²))` where `mean` comes from a network and σ is a parameter vector.
/// Log-probabilities and entropies are summed over action dimensions, as rsl_rl does.
#[derive(Clone, Debug, PartialEq)]
pub struct DiagGaussian {
    /// Parameterisation of [`DiagGaussian::param`].
    pub kind: StdParam,
    /// One learnable value per action dimension.
    pub param: Vec<f32>,
    /// Lower clamp on the parameter (σ or ln σ).
    pub min: f32,
    /// Upper clamp on the parameter.
    pub max: f32,
}

/// One standard-normal draw (Box–Muller; the second value is discarded so that a draw
/// always consumes exactly two uniforms, keeping RNG streams easy to reason about).
pub fn standard_normal(rng: &mut impl Rng) -> f32 {
    let u1: f32 = 1.0 - rng.random::<f32>(); // (0, 1]
    let u2: f32 = rng.random::<f32>();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

impl DiagGaussian {
    /// σ parameterised directly, initialised to `init_std`, clamped to `[1e-6, 5]`
    /// (LocoWM's stage-1 policy).
    pub fn with_std(dim: usize, init_std: f32) -> Self {
        Self {
            kind: StdParam::Std,
            param: vec![init_std; dim],
            min: 1e-6,
            max: 5.0,
        }
    }

    /// ln σ parameterised, initialised to `ln(init_std)`, clamped to `[−10, 2]`
    /// (LocoWM's adapter).
    pub fn with_log_std(dim: usize, init_std: f32) -> Self {
        Self {
            kind: StdParam::LogStd,
            param: vec![init_std.ln(); dim],
            min: -10.0,
            max: 2.0,
        }
    }

    /// Action dimension.
    pub fn dim(&self) -> usize {
        self.param.len()
    }

    /// σ for dimension `i`, after the clamp.
    #[inline]
    pub fn std_at(&self, i: usize) -> f32 {
        let p = self.param[i].clamp(self.min, self.max);
        match self.kind {
            StdParam::Std => p,
            StdParam::LogStd => p.exp(),
        }
    }

    /// Writes σ into `out`.
    pub fn std_into(&self, out: &mut [f32]) {
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.std_at(i);
        }
    }

    /// ∂σᵢ/∂paramᵢ, zero where the clamp is active.
    #[inline]
    fn dstd_dparam(&self, i: usize) -> f32 {
        let p = self.param[i];
        if p < self.min || p > self.max {
            return 0.0;
        }
        match self.kind {
            StdParam::Std => 1.0,
            StdParam::LogStd => p.exp(),
        }
    }

    /// Entropy `Σᵢ (½ + ½ ln 2π + ln σᵢ)`, the same for every state.
    pub fn entropy(&self) -> f32 {
        (0..self.dim()).map(|i| 0.5 + 0.5 * LN_2PI + self.std_at(i).ln()).sum()
    }

    /// Adds `coef · ∂entropy/∂param` into `dparam`.
    pub fn entropy_backward(&self, coef: f32, dparam: &mut [f32]) {
        for (i, d) in dparam.iter_mut().enumerate() {
            *d += coef * self.dstd_dparam(i) / self.std_at(i);
        }
    }

    /// Log-densities of the rows of `action` (`batch × dim`) under the rows of `mean`.
    pub fn log_prob(&self, mean: &[f32], action: &[f32], out: &mut [f32]) {
        let d = self.dim();
        assert_eq!(mean.len(), action.len());
        assert_eq!(mean.len(), out.len() * d);
        for ((o, m), a) in out.iter_mut().zip(mean.chunks_exact(d)).zip(action.chunks_exact(d)) {
            let mut s = 0.0f32;
            for i in 0..d {
                let sd = self.std_at(i);
                let z = (a[i] - m[i]) / sd;
                s += -0.5 * z * z - sd.ln() - 0.5 * LN_2PI;
            }
            *o = s;
        }
    }

    /// Backward of `L = Σ_b coef_b · log p(action_b | mean_b)`: writes ∂L/∂mean into `dmean`
    /// (overwriting) and adds ∂L/∂param into `dparam`.
    pub fn log_prob_backward(&self, mean: &[f32], action: &[f32], coef: &[f32], dmean: &mut [f32], dparam: &mut [f32]) {
        let d = self.dim();
        assert_eq!(mean.len(), coef.len() * d);
        assert_eq!(dmean.len(), mean.len());
        let std: Vec<f32> = (0..d).map(|i| self.std_at(i)).collect();
        let mut dstd = vec![0.0f32; d];
        for (((dm, m), a), &c) in dmean
            .chunks_exact_mut(d)
            .zip(mean.chunks_exact(d))
            .zip(action.chunks_exact(d))
            .zip(coef)
        {
            for i in 0..d {
                let diff = a[i] - m[i];
                let var = std[i] * std[i];
                dm[i] = c * diff / var;
                dstd[i] += c * (diff * diff / (var * std[i]) - 1.0 / std[i]);
            }
        }
        for i in 0..d {
            dparam[i] += dstd[i] * self.dstd_dparam(i);
        }
    }

    /// Fills `out` with `mean + σ·ε`, ε ~ N(0, 1) drawn from `rng` in row-major order.
    pub fn sample(&self, mean: &[f32], rng: &mut impl Rng, out: &mut [f32]) {
        let d = self.dim();
        assert_eq!(mean.len(), out.len());
        for (o_row, m_row) in out.chunks_exact_mut(d).zip(mean.chunks_exact(d)) {
            for i in 0..d {
                o_row[i] = m_row[i] + self.std_at(i) * standard_normal(rng);
            }
        }
    }
}

/// `KL(N(μ₀, σ₀) ‖ N(μ₁, σ₁))` summed over dimensions, for one sample.
pub fn kl_diag(mu0: &[f32], std0: &[f32], mu1: &[f32], std1: &[f32]) -> f32 {
    let mut s = 0.0f32;
    for i in 0..mu0.len() {
        let d = mu0[i] - mu1[i];
        s += (std1[i] / std0[i]).ln() + (std0[i] * std0[i] + d * d) / (2.0 * std1[i] * std1[i]) - 0.5;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn log_prob_and_entropy_closed_form() {
        let g = DiagGaussian::with_std(2, 0.5);
        let mut lp = [0.0f32];
        g.log_prob(&[0.0, 1.0], &[0.5, 0.0], &mut lp);
        // each dim: −½z² − ln σ − ½ln2π with z = 1 and z = −2
        let want = (-0.5 - 0.5f32.ln() - 0.5 * LN_2PI) + (-2.0 - 0.5f32.ln() - 0.5 * LN_2PI);
        assert!((lp[0] - want).abs() < 1e-6);
        let h = 2.0 * (0.5 + 0.5 * LN_2PI + 0.5f32.ln());
        assert!((g.entropy() - h).abs() < 1e-6);
        // ln σ parameterisation gives the same distribution
        let l = DiagGaussian::with_log_std(2, 0.5);
        assert!((l.entropy() - h).abs() < 1e-6);
    }

    #[test]
    fn kl_closed_form() {
        assert_eq!(kl_diag(&[0.3], &[0.7], &[0.3], &[0.7]), 0.0);
        // KL(N(0,1)‖N(1,2)) = ln2 + (1+1)/8 − ½
        let k = kl_diag(&[0.0], &[1.0], &[1.0], &[2.0]);
        assert!((k - (2f32.ln() + 0.25 - 0.5)).abs() < 1e-6);
    }

    #[test]
    fn std_is_clamped() {
        let mut g = DiagGaussian::with_std(1, 1.0);
        g.param[0] = 9.0;
        assert_eq!(g.std_at(0), 5.0);
        g.param[0] = -1.0;
        assert_eq!(g.std_at(0), 1e-6);
    }

    #[test]
    fn samples_have_the_right_moments() {
        let g = DiagGaussian::with_std(1, 2.0);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let mean = vec![1.0f32; 20_000];
        let mut out = vec![0.0f32; 20_000];
        g.sample(&mean, &mut rng, &mut out);
        let m = out.iter().sum::<f32>() / 20_000.0;
        let v = out.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / 20_000.0;
        assert!((m - 1.0).abs() < 0.05 && (v - 4.0).abs() < 0.15, "{m} {v}");
    }

    /// Finite differences on log-prob w.r.t. mean and both std parameterisations.
    #[test]
    fn log_prob_gradients_match_finite_differences() {
        for mut g in [DiagGaussian::with_std(2, 0.8), DiagGaussian::with_log_std(2, 0.8)] {
            let mean = [0.1f32, -0.4];
            let act = [0.5f32, 0.2];
            let mut dmean = [0.0f32; 2];
            let mut dparam = [0.0f32; 2];
            g.log_prob_backward(&mean, &act, &[1.0], &mut dmean, &mut dparam);
            let f = |g: &DiagGaussian, m: &[f32]| {
                let mut o = [0.0f32];
                g.log_prob(m, &act, &mut o);
                o[0] as f64
            };
            let h = 1e-3f32;
            for i in 0..2 {
                let (mut mp, mut mm) = (mean, mean);
                mp[i] += h;
                mm[i] -= h;
                let fd = (f(&g, &mp) - f(&g, &mm)) / (2.0 * h as f64);
                assert!((fd - dmean[i] as f64).abs() < 1e-2, "dmean {fd} {}", dmean[i]);
                let p0 = g.param[i];
                g.param[i] = p0 + h;
                let fp = f(&g, &mean);
                g.param[i] = p0 - h;
                let fm = f(&g, &mean);
                g.param[i] = p0;
                let fd = (fp - fm) / (2.0 * h as f64);
                assert!((fd - dparam[i] as f64).abs() < 1e-2, "dparam {fd} {}", dparam[i]);
            }
        }
    }
}
