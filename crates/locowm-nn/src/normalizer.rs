//! A running mean/variance normaliser with rsl_rl `EmpiricalNormalization` semantics.

/// `y = (x − mean) / (std + eps)` with statistics merged batch by batch:
/// `count += n; rate = n / count; mean += rate·(mean_b − mean);
/// var += rate·(var_b − var + δ·(mean_b − mean_new))`, where `var_b` is the biased batch
/// variance and `δ = mean_b − mean_old`. Updates stop once `count ≥ until` (if set).
#[derive(Clone, Debug, PartialEq)]
pub struct EmpiricalNormalizer {
    /// Running mean.
    pub mean: Vec<f32>,
    /// Running variance.
    pub var: Vec<f32>,
    /// Samples merged so far.
    pub count: u64,
    /// Added to the standard deviation (rsl_rl: 1e-2).
    pub eps: f32,
    /// Stop updating after this many samples (`None`: never stop).
    pub until: Option<u64>,
}

impl EmpiricalNormalizer {
    /// Mean 0, variance 1, count 0, eps 1e-2.
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 0,
            eps: 1e-2,
            until: None,
        }
    }

    /// Merges the rows of the row-major `batch` (`n × dim`).
    pub fn update(&mut self, batch: &[f32]) {
        let d = self.mean.len();
        let n = batch.len() / d;
        if n == 0 || self.until.is_some_and(|u| self.count >= u) {
            return;
        }
        self.count += n as u64;
        let rate = n as f64 / self.count as f64;
        for i in 0..d {
            let mut s = 0.0f64;
            for r in 0..n {
                s += batch[r * d + i] as f64;
            }
            let mb = s / n as f64;
            let mut v = 0.0f64;
            for r in 0..n {
                let e = batch[r * d + i] as f64 - mb;
                v += e * e;
            }
            let vb = v / n as f64;
            let old = self.mean[i] as f64;
            let delta = mb - old;
            let new_mean = old + rate * delta;
            let var = self.var[i] as f64;
            self.mean[i] = new_mean as f32;
            self.var[i] = (var + rate * (vb - var + delta * (mb - new_mean))) as f32;
        }
    }

    /// Normalises the rows of `x` in place.
    pub fn apply(&self, x: &mut [f32]) {
        let d = self.mean.len();
        for row in x.chunks_exact_mut(d) {
            for i in 0..d {
                row[i] = (row[i] - self.mean[i]) / (self.var[i].sqrt() + self.eps);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values worked out by hand with rsl_rl's update formula.
    #[test]
    fn merges_batches_like_rsl_rl() {
        let mut n = EmpiricalNormalizer::new(1);
        n.update(&[1.0, 3.0]); // count 2, rate 1: mean 2, var 0 + 1·(1 − 0 + 2·0)... see below
        // var = 1 + 1·(1 − 1 + 2·(2 − 2)) = 1 (biased batch var of [1,3] is 1)
        assert_eq!(n.mean[0], 2.0);
        assert_eq!(n.var[0], 1.0);
        n.update(&[6.0, 8.0]); // mean_b 7, var_b 1, rate 0.5, δ = 5
        // mean = 2 + 2.5 = 4.5; var = 1 + 0.5·(1 − 1 + 5·(7 − 4.5)) = 7.25
        assert_eq!(n.mean[0], 4.5);
        assert_eq!(n.var[0], 7.25);
        // the exact population variance of [1,3,6,8] is 7.25 too
        let mut x = [4.5f32 + 7.25f32.sqrt()];
        n.apply(&mut x);
        assert!((x[0] - 7.25f32.sqrt() / (7.25f32.sqrt() + 0.01)).abs() < 1e-6);
    }
}
