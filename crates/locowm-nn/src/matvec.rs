//! Batch-1 kernels: `out = W·x + b` for a row-major `W` with f32 weights, and for weights
//! rounded to IEEE half and packed in blocks of 16 output rows.

/// `out = W·x + b` for a row-major `W` of shape `[out.len(), x.len()]`, with sixteen
/// independent accumulators per row so LLVM can vectorise the dot products.
pub(crate) fn matvec_bias(out: &mut [f32], w: &[f32], x: &[f32], b: &[f32]) {
    pulp::Arch::new().dispatch(MatvecBias { out, w, x, b });
}

/// The body of [`matvec_bias`] as a `pulp::WithSimd` (compiled for the CPU's best
/// instruction set; a closure was not inlined into the dispatch, see `activation.rs`).
struct MatvecBias<'a> {
    out: &'a mut [f32],
    w: &'a [f32],
    x: &'a [f32],
    b: &'a [f32],
}

impl pulp::WithSimd for MatvecBias<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let Self { out, w, x, b } = self;
        let n = x.len();
        if n == 0 {
            out.copy_from_slice(b);
            return;
        }
        for ((o, row), bias) in out.iter_mut().zip(w.chunks_exact(n)).zip(b) {
            let mut acc = [0.0f32; 16];
            let (rc, rr) = row.split_at(n - n % 16);
            let (xc, xr) = x.split_at(n - n % 16);
            for (r16, x16) in rc.chunks_exact(16).zip(xc.chunks_exact(16)) {
                for k in 0..16 {
                    acc[k] += r16[k] * x16[k];
                }
            }
            let mut s = 0.0f32;
            for (r, xv) in rr.iter().zip(xr) {
                s += r * xv;
            }
            *o = acc.iter().sum::<f32>() + s + bias;
        }
    }
}

/// Output rows per block of the packed half layout.
pub(crate) const BLOCK: usize = 16;

/// `W` (`rows × n`, row-major f32) as IEEE half bits packed for [`matvec_bias_f16`]: for each
/// block of 16 output rows (the last padded with zero rows), for each input k, the 16 weights
/// `W[block·16 + 0..16][k]` — so the kernel reads one contiguous run per block and needs no
/// horizontal sums.
pub(crate) fn pack_f16(w: &[f32], rows: usize, n: usize) -> Vec<u16> {
    let blocks = rows.div_ceil(BLOCK);
    let mut p = vec![0u16; blocks * n * BLOCK];
    for r in 0..rows {
        let (bi, lane) = (r / BLOCK, r % BLOCK);
        for k in 0..n {
            p[(bi * n + k) * BLOCK + lane] = f16_bits(w[r * n + k]);
        }
    }
    p
}

/// `out = W·x + b` with `W` packed by [`pack_f16`], arithmetic in f32: per block, four
/// accumulators over k mod 4 (fused multiply-adds of the broadcast x_k with the block's 16
/// weights), summed as ((a0 + a1) + (a2 + a3)), plus the bias. AVX-512's half conversion where
/// the CPU has it; elsewhere the same order in portable code, so both give the same bits.
pub(crate) fn matvec_bias_f16(out: &mut [f32], packed: &[u16], x: &[f32], b: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V4::try_new() {
        simd.vectorize(MatvecF16V4 {
            simd,
            out,
            packed,
            x,
            b,
        });
        return;
    }
    matvec_f16_portable(out, packed, x, b);
}

/// One block's 16 results into `out` (the last block's padded rows dropped).
#[inline(always)]
fn store_block(out: &mut [f32], bi: usize, v: &[f32; BLOCK], b: &[f32]) {
    let lo = bi * BLOCK;
    for (l, o) in out[lo..(lo + BLOCK).min(b.len())].iter_mut().enumerate() {
        *o = v[l] + b[lo + l];
    }
}

/// [`matvec_bias_f16`] without SIMD intrinsics (same summation order).
fn matvec_f16_portable(out: &mut [f32], packed: &[u16], x: &[f32], b: &[f32]) {
    let n = x.len();
    for bi in 0..b.len().div_ceil(BLOCK) {
        let mut acc = [[0.0f32; BLOCK]; 4];
        for (k, xk) in x.iter().enumerate() {
            let w = &packed[(bi * n + k) * BLOCK..(bi * n + k + 1) * BLOCK];
            for l in 0..BLOCK {
                acc[k % 4][l] = f16_to_f32(w[l]).mul_add(*xk, acc[k % 4][l]);
            }
        }
        let v: [f32; BLOCK] = std::array::from_fn(|l| (acc[0][l] + acc[1][l]) + (acc[2][l] + acc[3][l]));
        store_block(out, bi, &v, b);
    }
}

#[cfg(target_arch = "x86_64")]
struct MatvecF16V4<'a> {
    simd: pulp::x86::V4,
    out: &'a mut [f32],
    packed: &'a [u16],
    x: &'a [f32],
    b: &'a [f32],
}

#[cfg(target_arch = "x86_64")]
impl pulp::NullaryFnOnce for MatvecF16V4<'_> {
    type Output = ();
    #[inline(always)]
    fn call(self) {
        use core::arch::x86_64::{__m256i, __m512};
        let Self {
            simd,
            out,
            packed,
            x,
            b,
        } = self;
        let f = simd.avx512f;
        let n = x.len();
        let cvt = |c: &[u16]| -> __m512 {
            let c: [u16; BLOCK] = c.try_into().expect("16 lanes");
            f._mm512_cvtph_ps(pulp::cast::<[u16; BLOCK], __m256i>(c))
        };
        let (xq, xr) = x.split_at(n - n % 4);
        for bi in 0..b.len().div_ceil(BLOCK) {
            let blk = &packed[bi * n * BLOCK..(bi + 1) * n * BLOCK];
            let (wq, wr) = blk.split_at(xq.len() * BLOCK);
            // four named accumulators (an indexed array would live in memory)
            let (mut a0, mut a1, mut a2, mut a3) = (
                f._mm512_setzero_ps(),
                f._mm512_setzero_ps(),
                f._mm512_setzero_ps(),
                f._mm512_setzero_ps(),
            );
            for (w4, x4) in wq.chunks_exact(4 * BLOCK).zip(xq.chunks_exact(4)) {
                a0 = f._mm512_fmadd_ps(cvt(&w4[..BLOCK]), f._mm512_set1_ps(x4[0]), a0);
                a1 = f._mm512_fmadd_ps(cvt(&w4[BLOCK..2 * BLOCK]), f._mm512_set1_ps(x4[1]), a1);
                a2 = f._mm512_fmadd_ps(cvt(&w4[2 * BLOCK..3 * BLOCK]), f._mm512_set1_ps(x4[2]), a2);
                a3 = f._mm512_fmadd_ps(cvt(&w4[3 * BLOCK..]), f._mm512_set1_ps(x4[3]), a3);
            }
            for (k, (w1, xk)) in wr.chunks_exact(BLOCK).zip(xr).enumerate() {
                let v = f._mm512_fmadd_ps(cvt(w1), f._mm512_set1_ps(*xk), [a0, a1, a2][k]);
                match k {
                    0 => a0 = v,
                    1 => a1 = v,
                    _ => a2 = v,
                }
            }
            let sum = f._mm512_add_ps(f._mm512_add_ps(a0, a1), f._mm512_add_ps(a2, a3));
            let v: [f32; BLOCK] = pulp::cast(sum);
            store_block(out, bi, &v, b);
        }
    }
}

/// `x` rounded to the nearest IEEE half (ties to even), as its bits.
pub fn f16_bits(x: f32) -> u16 {
    half::f16::from_f32(x).to_bits()
}

/// The f32 value of finite IEEE half bits, exactly (normals and subnormals; the kernels only
/// see finite weights). Branch-free, so it vectorises: the exponent and mantissa move into f32
/// position and one multiplication by 2^112 re-biases the exponent (and normalises a subnormal).
#[inline(always)]
pub fn f16_to_f32(h: u16) -> f32 {
    let h = u32::from(h);
    let magnitude = f32::from_bits((h & 0x7fff) << 13) * f32::from_bits(0x7780_0000); // 2^112
    f32::from_bits(magnitude.to_bits() | ((h & 0x8000) << 16))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// W·x + b in f64, the plain way.
    fn reference(out: &mut [f32], w: &[f32], x: &[f32], b: &[f32]) {
        let n = x.len();
        for (i, o) in out.iter_mut().enumerate() {
            let dot: f64 = (0..n).map(|k| f64::from(w[i * n + k]) * f64::from(x[k])).sum();
            *o = (dot + f64::from(b[i])) as f32;
        }
    }

    fn random(n: usize, rng: &mut rand_pcg::Pcg64Mcg) -> Vec<f32> {
        (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    fn close(got: &[f32], want: &[f32]) -> bool {
        got.iter()
            .zip(want)
            .all(|(p, q)| (p - q).abs() <= 1e-5 * (1.0 + q.abs()))
    }

    /// W·x + b (to f32 rounding) for widths with and without a 16-lane tail, and the same bits
    /// on a second call.
    #[test]
    fn kernel_computes_w_x_plus_b() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        for (rows, n) in [(512, 262), (256, 512), (16, 128), (45, 278), (3, 5), (9, 16), (1, 0)] {
            let (w, x, b) = (random(rows * n, &mut rng), random(n, &mut rng), random(rows, &mut rng));
            let (mut got, mut want, mut again) = (vec![0.0; rows], vec![0.0; rows], vec![0.0; rows]);
            matvec_bias(&mut got, &w, &x, &b);
            matvec_bias(&mut again, &w, &x, &b);
            reference(&mut want, &w, &x, &b);
            assert!(close(&got, &want), "{rows}×{n}");
            assert_eq!(got, again);
        }
    }

    /// The branch-free conversion is the exact half value for every finite bit pattern.
    #[test]
    fn f16_to_f32_is_exact_for_every_finite_half() {
        for h in 0..=u16::MAX {
            let v = half::f16::from_bits(h);
            if v.is_finite() {
                assert_eq!(f16_to_f32(h).to_bits(), v.to_f32().to_bits(), "{h:#06x}");
            }
        }
        assert_eq!(f16_bits(1.0), 0x3c00);
        assert_eq!(f16_bits(-2.0), 0xc000);
        // ties to even: 1 + 2^-11 lies halfway between 1 and 1 + 2^-10
        assert_eq!(f16_bits(1.0 + 2f32.powi(-11)), 0x3c00);
    }

    /// Half weights: the f32 result on the rounded weights (to rounding); this CPU's path and
    /// the portable one give the same bits.
    #[test]
    fn half_kernel_is_the_f32_kernel_on_rounded_weights() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(8);
        for (rows, n) in [(512, 262), (45, 278), (3, 5), (16, 7), (17, 1)] {
            let (w, x, b) = (random(rows * n, &mut rng), random(n, &mut rng), random(rows, &mut rng));
            let rounded: Vec<f32> = w.iter().map(|&v| f16_to_f32(f16_bits(v))).collect();
            let packed = pack_f16(&w, rows, n);
            let (mut got, mut portable, mut want) = (vec![0.0; rows], vec![0.0; rows], vec![0.0; rows]);
            matvec_bias_f16(&mut got, &packed, &x, &b);
            matvec_f16_portable(&mut portable, &packed, &x, &b);
            reference(&mut want, &rounded, &x, &b);
            assert!(close(&got, &want), "{rows}×{n}");
            assert_eq!(
                got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                portable.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "{rows}×{n}"
            );
        }
    }
}
