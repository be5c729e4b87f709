//! ELU and a vectorisable `exp`.
//!
//! libm's scalar `expf` cannot be auto-vectorised and halves the forward speed of an ELU
//! network, so [`exp_fast`] is a branch-free Cody–Waite range reduction plus a degree-6
//! polynomial, written only with operations LLVM vectorises (mul, add, magic-number
//! rounding, integer shifts; no float-to-int cast, whose saturating semantics LLVM
//! scalarises). The loops are the bodies of `pulp::WithSimd` implementations, which
//! `pulp::Arch::dispatch` compiles for the best instruction set the CPU offers (AVX-512,
//! AVX2+FMA, or SSE2). A closure passed to `dispatch` is not enough: its `FnOnce` shim was
//! not inlined into the target-feature function, and the loop ran as 4-wide SSE with a
//! scalar conversion per element (a fifth of a batch-1024 forward pass, by `perf`).

/// `exp(x)` for `x` in `[-87.3, 88.3]` with relative error below 2e-7; inputs outside are
/// clamped, so the result is always finite and positive.
#[inline(always)]
pub fn exp_fast(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23: adding it rounds to the nearest integer
    let x = x.clamp(-87.3, 88.3);
    // adding ROUND rounds x·log2(e) to the nearest integer n: t = 1.5·2^23 + n
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    let r = x - n * LN2_HI - n * LN2_LO;
    // Taylor/minimax coefficients of e^r on |r| <= ln2/2 (Cephes expf).
    let mut p = 1.987_569_1e-4_f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 0.5;
    let e = (p * r * r + r) + 1.0;
    // 2^n from the rounding itself: `t`'s low mantissa bits hold n, and shifting n + 127
    // into the exponent field drops everything above them
    let bits = t.to_bits().wrapping_add(127) << 23;
    e * f32::from_bits(bits)
}

/// ELU with α = 1: `x` for `x > 0`, `exp(x) − 1` otherwise; NaN stays NaN (as PyTorch's), so
/// a non-finite value is never hidden by the layer after it.
#[inline(always)]
pub fn elu(x: f32) -> f32 {
    let neg = exp_fast(x.min(0.0)) - 1.0;
    if x <= 0.0 { neg } else { x }
}

/// [`elu`] over `y` in place, compiled for the best instruction set the CPU offers (the
/// batch-1 forward passes call it between layers).
pub fn elu_in_place(y: &mut [f32]) {
    pulp::Arch::new().dispatch(EluInPlace { y });
}

struct EluInPlace<'a> {
    y: &'a mut [f32],
}

impl pulp::WithSimd for EluInPlace<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        for v in self.y.iter_mut() {
            *v = elu(*v);
        }
    }
}

/// Adds `bias` to every row of the row-major `rows × bias.len()` matrix `y`, then applies
/// ELU in place when `activate` is set.
pub fn bias_act_rows(y: &mut [f32], bias: &[f32], activate: bool) {
    debug_assert_eq!(y.len() % bias.len().max(1), 0);
    pulp::Arch::new().dispatch(BiasAct { y, bias, activate });
}

struct BiasAct<'a> {
    y: &'a mut [f32],
    bias: &'a [f32],
    activate: bool,
}

impl pulp::WithSimd for BiasAct<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let Self { y, bias, activate } = self;
        if bias.is_empty() {
            return;
        }
        for row in y.chunks_exact_mut(bias.len()) {
            if activate {
                for (v, b) in row.iter_mut().zip(bias) {
                    *v = elu(*v + *b);
                }
            } else {
                for (v, b) in row.iter_mut().zip(bias) {
                    *v += *b;
                }
            }
        }
    }
}

/// Multiplies the upstream gradient `g` in place by ELU's derivative, written in terms of
/// the layer's *output* `a = elu(z)`: `1` where `a > 0`, `a + 1 = exp(z)` elsewhere.
pub fn elu_backward_from_output(g: &mut [f32], a: &[f32]) {
    debug_assert_eq!(g.len(), a.len());
    pulp::Arch::new().dispatch(EluBackward { g, a });
}

struct EluBackward<'a> {
    g: &'a mut [f32],
    a: &'a [f32],
}

impl pulp::WithSimd for EluBackward<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        for (g, a) in self.g.iter_mut().zip(self.a) {
            let d = if *a > 0.0 { 1.0 } else { *a + 1.0 };
            *g *= d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_fast_matches_libm() {
        let mut worst = 0.0f32;
        let mut x = -87.0f32;
        while x < 88.3 {
            let rel = ((exp_fast(x) - x.exp()) / x.exp()).abs();
            worst = worst.max(rel);
            x += 0.0137;
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        assert_eq!(exp_fast(0.0), 1.0);
        assert!(exp_fast(-1e9) > 0.0 && exp_fast(1e9).is_finite());
    }

    #[test]
    fn elu_hand_values() {
        assert_eq!(elu(2.0), 2.0);
        assert_eq!(elu(0.0), 0.0);
        assert!((elu(-1.0) - (-0.632_120_56)).abs() < 1e-6);
        assert!((elu(-100.0) + 1.0).abs() < 1e-6);
        assert!(elu(f32::NAN).is_nan(), "ELU hid a NaN");
        assert_eq!(elu(f32::INFINITY), f32::INFINITY);
        assert_eq!(elu(f32::NEG_INFINITY), -1.0);
    }

    #[test]
    fn elu_in_place_is_elu_elementwise() {
        // every lane of a SIMD width, a tail, NaN and both signs of zero
        let mut y: Vec<f32> = (0..37).map(|i| (i as f32 - 18.0) * 0.37).collect();
        y[5] = f32::NAN;
        y[6] = -0.0;
        let want: Vec<u32> = y.iter().map(|&v| elu(v).to_bits()).collect();
        elu_in_place(&mut y);
        let got: Vec<u32> = y.iter().map(|v| v.to_bits()).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn elu_derivative_from_output() {
        let z = [-2.0f32, -0.5, 0.5, 3.0];
        let a: Vec<f32> = z.iter().map(|&v| elu(v)).collect();
        let mut g = [1.0f32; 4];
        elu_backward_from_output(&mut g, &a);
        for (gi, zi) in g.iter().zip(z) {
            let want = if zi > 0.0 { 1.0 } else { zi.exp() };
            assert!((gi - want).abs() < 1e-6);
        }
    }
}
