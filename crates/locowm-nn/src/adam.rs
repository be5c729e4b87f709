//! Adam (PyTorch semantics) and global gradient-norm clipping.

use pulp::Arch;

/// Adam over one flat parameter slice, as `torch.optim.Adam` with default
/// `amsgrad = false, weight_decay = 0`. The learning rate is passed to every
/// [`Adam::step`], so a schedule (PPO's adaptive-KL rule) can change it at every step.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// First-moment decay, 0.9 by default.
    pub beta1: f32,
    /// Second-moment decay, 0.999 by default.
    pub beta2: f32,
    /// Denominator guard, 1e-8 by default.
    pub eps: f32,
    m: Vec<f32>,
    v: Vec<f32>,
    t: u64,
}

impl Adam {
    /// An optimiser for `n` parameters with β = (0.9, 0.999), ε = 1e-8.
    pub fn new(n: usize) -> Self {
        Self {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// The state `(m, v, t)`, for checkpoints.
    pub fn state(&self) -> (&[f32], &[f32], u64) {
        (&self.m, &self.v, self.t)
    }

    /// Restores a state saved with [`Adam::state`].
    ///
    /// # Panics
    /// If the lengths differ from this optimiser's.
    pub fn set_state(&mut self, m: &[f32], v: &[f32], t: u64) {
        assert_eq!(m.len(), self.m.len());
        assert_eq!(v.len(), self.v.len());
        self.m.copy_from_slice(m);
        self.v.copy_from_slice(v);
        self.t = t;
    }

    /// One update: `p ← p − lr · m̂ / (√v̂ + ε)` with bias-corrected moments.
    ///
    /// # Panics
    /// If `params` or `grads` differ in length from the optimiser.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32) {
        assert_eq!(params.len(), self.m.len(), "adam: params length");
        assert_eq!(grads.len(), self.m.len(), "adam: grads length");
        self.t += 1;
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let bc1 = 1.0 - (b1 as f64).powi(self.t as i32);
        let bc2 = 1.0 - (b2 as f64).powi(self.t as i32);
        let step_size = (lr as f64 / bc1) as f32;
        let inv_sqrt_bc2 = (1.0 / bc2.sqrt()) as f32;
        Arch::new().dispatch(AdamKernel {
            params,
            grads,
            m: &mut self.m,
            v: &mut self.v,
            b1,
            b2,
            eps,
            step_size,
            inv_sqrt_bc2,
        });
    }
}

/// The elementwise Adam update, compiled by `pulp` for the CPU's best instruction set (a
/// `WithSimd` body, not a closure: see `activation.rs`).
struct AdamKernel<'a> {
    params: &'a mut [f32],
    grads: &'a [f32],
    m: &'a mut [f32],
    v: &'a mut [f32],
    b1: f32,
    b2: f32,
    eps: f32,
    step_size: f32,
    inv_sqrt_bc2: f32,
}

impl pulp::WithSimd for AdamKernel<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let Self {
            params,
            grads,
            m,
            v,
            b1,
            b2,
            eps,
            step_size,
            inv_sqrt_bc2,
        } = self;
        for (((p, g), m), v) in params.iter_mut().zip(grads).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            let denom = v.sqrt() * inv_sqrt_bc2 + eps;
            *p -= step_size * *m / denom;
        }
    }
}

/// The global L2 norm of several gradient slices taken together.
pub fn grad_norm(grads: &[&[f32]]) -> f32 {
    let mut s = 0.0f64;
    for g in grads {
        let mut acc = [0.0f32; 8];
        let chunks = g.chunks_exact(8);
        let rest = chunks.remainder();
        for c in chunks {
            for k in 0..8 {
                acc[k] += c[k] * c[k];
            }
        }
        s += acc.iter().map(|&a| a as f64).sum::<f64>();
        s += rest.iter().map(|&a| (a * a) as f64).sum::<f64>();
    }
    s.sqrt() as f32
}

/// `torch.nn.utils.clip_grad_norm_` over several slices jointly: if the global norm exceeds
/// `max_norm`, every gradient is scaled by `max_norm / (norm + 1e-6)`. Returns the norm
/// before clipping.
pub fn clip_grad_norm(grads: &mut [&mut [f32]], max_norm: f32) -> f32 {
    let views: Vec<&[f32]> = grads.iter().map(|g| &**g).collect();
    let norm = grad_norm(&views);
    let coef = max_norm / (norm + 1e-6);
    if coef < 1.0 {
        for g in grads.iter_mut() {
            for x in g.iter_mut() {
                *x *= coef;
            }
        }
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two Adam steps by hand: p0 = 1, g = 0.5 then −0.25, lr 0.1.
    #[test]
    fn adam_matches_hand_computation() {
        let mut opt = Adam::new(1);
        let mut p = [1.0f32];
        opt.step(&mut p, &[0.5], 0.1);
        // m = 0.05, v = 0.00025; m̂ = 0.5, v̂ = 0.25 → step = 0.1·0.5/(0.5+1e-8)
        let p1 = 1.0 - 0.1 * 0.5 / (0.5 + 1e-8);
        assert!((p[0] - p1 as f32).abs() < 1e-7);
        opt.step(&mut p, &[-0.25], 0.1);
        let m: f64 = 0.9 * 0.05 + 0.1 * -0.25; // 0.02
        let v: f64 = 0.999 * 0.00025 + 0.001 * 0.0625; // 0.00031225
        let mh = m / (1.0 - 0.81);
        let vh = v / (1.0 - 0.998001);
        let p2 = p1 - 0.1 * mh / (vh.sqrt() + 1e-8);
        assert!((p[0] as f64 - p2).abs() < 1e-6, "{} vs {p2}", p[0]);
    }

    #[test]
    fn clip_scales_jointly() {
        let mut a = [3.0f32];
        let mut b = [4.0f32, 0.0];
        let n = clip_grad_norm(&mut [&mut a, &mut b], 1.0);
        assert!((n - 5.0).abs() < 1e-6);
        assert!((a[0] - 0.6).abs() < 1e-5 && (b[0] - 0.8).abs() < 1e-5);
        let mut c = [0.3f32];
        clip_grad_norm(&mut [&mut c], 1.0);
        assert_eq!(c[0], 0.3);
    }
}
