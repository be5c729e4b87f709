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

/// [`matvec_bias_f16`] without SIMD intrinsics (same summation order), compiled for the CPU's
/// best instruction set through pulp's dispatch: with AVX2 and FMA, LLVM vectorises the
/// branch-free conversion and `mul_add` becomes one fused multiply-add, where outside a
/// dispatch `mul_add` is a libm call (a 2.5 ms tick on a machine without AVX-512, session 12).
fn matvec_f16_portable(out: &mut [f32], packed: &[u16], x: &[f32], b: &[f32]) {
    pulp::Arch::new().dispatch(MatvecF16 { out, packed, x, b });
}

/// The body of [`matvec_f16_portable`] as a `pulp::WithSimd`.
struct MatvecF16<'a> {
    out: &'a mut [f32],
    packed: &'a [u16],
    x: &'a [f32],
    b: &'a [f32],
}

impl pulp::WithSimd for MatvecF16<'_> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) {
        let Self { out, packed, x, b } = self;
        let n = x.len();
        let (xq, xr) = x.split_at(n - n % 4);
        #[inline(always)]
        fn fma16(a: &mut [f32; BLOCK], w: &[u16], xk: f32) {
            for l in 0..BLOCK {
                a[l] = f16_to_f32(w[l]).mul_add(xk, a[l]);
            }
        }
        for bi in 0..b.len().div_ceil(BLOCK) {
            let blk = &packed[bi * n * BLOCK..(bi + 1) * n * BLOCK];
            let (wq, wr) = blk.split_at(xq.len() * BLOCK);
            // accumulator k mod 4, as the AVX-512 kernel
            let (mut a0, mut a1, mut a2, mut a3) = ([0.0f32; BLOCK], [0.0f32; BLOCK], [0.0f32; BLOCK], [0.0f32; BLOCK]);
            for (w4, x4) in wq.chunks_exact(4 * BLOCK).zip(xq.chunks_exact(4)) {
                fma16(&mut a0, &w4[..BLOCK], x4[0]);
                fma16(&mut a1, &w4[BLOCK..2 * BLOCK], x4[1]);
                fma16(&mut a2, &w4[2 * BLOCK..3 * BLOCK], x4[2]);
                fma16(&mut a3, &w4[3 * BLOCK..], x4[3]);
            }
            for (k, (w1, xk)) in wr.chunks_exact(BLOCK).zip(xr).enumerate() {
                match k {
                    0 => fma16(&mut a0, w1, *xk),
                    1 => fma16(&mut a1, w1, *xk),
                    _ => fma16(&mut a2, w1, *xk),
                }
            }
            let v: [f32; BLOCK] = std::array::from_fn(|l| (a0[l] + a1[l]) + (a2[l] + a3[l]));
            store_block(out, bi, &v, b);
        }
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

/// Widest layer input the 8-bit kernel takes: 1024 × 127 × 16383 stays inside an i32.
pub const INT8_MAX_FAN_IN: usize = 1024;
/// The largest magnitude of a quantised input (15 bits, so two products and their sum fit
/// `pmaddwd`'s i32 and 1024 of them fit the accumulator).
const X_LEVELS: f32 = 16383.0;

/// One layer's weights in 8 bits with a scale per output row (`w ≈ scale[r] · q`, the row's
/// largest magnitude mapped to 127), packed for [`matvec_bias_int8`]: for each block of 16
/// output rows (the last padded with zero rows) and each pair of inputs (2k, 2k + 1; an odd
/// width padded with a zero column), 32 bytes: rows 0–7 of the block, each its two weights,
/// then rows 8–15.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Int8Layer {
    q: Vec<i8>,
    scale: Vec<f32>,
    pairs: usize,
}

/// `t` rounded half away from zero, by truncation (no libm call outside a SIMD dispatch).
#[inline(always)]
fn round_half_away(t: f32) -> i32 {
    (t + 0.5f32.copysign(t)) as i32
}

/// [`round_half_away`] of a `t` with `|t| ≤ X_LEVELS` (an input scaled by its largest
/// magnitude), without a float-to-int cast, which LLVM scalarises: the rounded value is
/// integral and below 2^22 in magnitude, so adding 1.5 · 2^23 puts it, exactly, in the low
/// mantissa bits.
#[inline(always)]
fn quantise_input(t: f32) -> i32 {
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23
    let r = (t + 0.5f32.copysign(t)).trunc();
    (r + ROUND).to_bits() as i32 - ROUND.to_bits() as i32
}

/// Quantises `w` (`rows × n`, row-major, finite, `n ≤ INT8_MAX_FAN_IN`) per row.
pub(crate) fn pack_int8(w: &[f32], rows: usize, n: usize) -> Int8Layer {
    let pairs = n.div_ceil(2);
    let blocks = rows.div_ceil(BLOCK);
    let mut q = vec![0i8; blocks * pairs * 2 * BLOCK];
    let mut scale = vec![0.0f32; rows];
    for r in 0..rows {
        let row = &w[r * n..(r + 1) * n];
        let max = row.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        scale[r] = max / 127.0;
        if max == 0.0 {
            continue;
        }
        let inv = 127.0 / max;
        let (bi, half, lane) = (r / BLOCK, (r % BLOCK) / 8, r % 8);
        for (k, &v) in row.iter().enumerate() {
            let (p, j) = (k / 2, k % 2);
            q[((bi * pairs + p) * 2 + half) * 16 + lane * 2 + j] = round_half_away(v * inv).clamp(-127, 127) as i8;
        }
    }
    Int8Layer { q, scale, pairs }
}

impl Int8Layer {
    /// The weights the kernel computes with, `scale[r] · q[r][k]`, row-major (for tests and the
    /// error bound).
    pub(crate) fn dequantised(&self, rows: usize, n: usize) -> Vec<f32> {
        let mut w = vec![0.0f32; rows * n];
        for r in 0..rows {
            let (bi, half, lane) = (r / BLOCK, (r % BLOCK) / 8, r % 8);
            for k in 0..n {
                let (p, j) = (k / 2, k % 2);
                w[r * n + k] =
                    self.scale[r] * f32::from(self.q[((bi * self.pairs + p) * 2 + half) * 16 + lane * 2 + j]);
            }
        }
        w
    }
}

/// `out = W·x + b` with `W` quantised by [`pack_int8`] and `x` quantised per call to 15 bits
/// by its largest magnitude: the products are summed exactly in i32, so every path (AVX-512 or AVX2
/// `pmaddwd`, or portable code) gives the same bits; then `y = acc · (scale_r · s_x) + b`.
/// A non-finite input gives a non-finite output (all NaN), as the f32 kernel would.
pub(crate) fn matvec_bias_int8(out: &mut [f32], layer: &Int8Layer, x: &[f32], b: &[f32]) {
    debug_assert!(x.len() <= INT8_MAX_FAN_IN && layer.pairs == x.len().div_ceil(2));
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V4::try_new() {
        simd.vectorize(Int8LayerV4 { simd, out, layer, x, b });
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if let Some(simd) = pulp::x86::V3::try_new() {
        simd.vectorize(Int8LayerV3 { simd, out, layer, x, b });
        return;
    }
    int8_layer(out, layer, x, b, int8_block_portable);
}

/// The whole layer around a block kernel (inlined into the SIMD dispatch, so the input's
/// quantisation vectorises too).
#[inline(always)]
fn int8_layer(
    out: &mut [f32],
    layer: &Int8Layer,
    x: &[f32],
    b: &[f32],
    mut block: impl FnMut(&mut [i32; BLOCK], &[i8], &[i32]),
) {
    let n = x.len();
    if n == 0 {
        out.copy_from_slice(b);
        return;
    }
    // the largest magnitude as an integer maximum of the magnitudes' bits (their order is the
    // floats' order, and every non-finite value lies above the finite ones), so it vectorises
    let max_bits = x.iter().fold(0u32, |m, v| m.max(v.to_bits() & 0x7fff_ffff));
    if max_bits >= f32::INFINITY.to_bits() {
        out.fill(f32::NAN);
        return;
    }
    let max = f32::from_bits(max_bits);
    // input pairs as packed i16s (low half x_2k, high half x_2k+1), as pmaddwd reads them
    let mut xp = [0i32; INT8_MAX_FAN_IN / 2];
    let s_x = max / X_LEVELS;
    if max > 0.0 {
        let inv = X_LEVELS / max;
        let (xe, xo) = x.split_at(n - n % 2);
        for (p, v) in xp.iter_mut().zip(xe.chunks_exact(2)) {
            let (lo, hi) = (quantise_input(v[0] * inv), quantise_input(v[1] * inv));
            *p = (hi << 16) | (lo & 0xffff);
        }
        if let Some(&v) = xo.first() {
            xp[n / 2] = quantise_input(v * inv) & 0xffff;
        }
    }
    let xp = &xp[..layer.pairs];
    let mut acc = [0i32; BLOCK];
    let stride = layer.pairs * 2 * BLOCK;
    for (bi, blk) in layer
        .q
        .chunks_exact(stride.max(1))
        .enumerate()
        .take(b.len().div_ceil(BLOCK))
    {
        block(&mut acc, blk, xp);
        let (lo, hi) = (bi * BLOCK, (bi * BLOCK + BLOCK).min(b.len()));
        let rows = out[lo..hi].iter_mut().zip(&layer.scale[lo..hi]).zip(&b[lo..hi]);
        for (((o, &s), &bias), &a) in rows.zip(&acc) {
            *o = a as f32 * (s * s_x) + bias;
        }
    }
}

/// One block's 16 exact sums, in plain integer arithmetic.
fn int8_block_portable(acc: &mut [i32; BLOCK], blk: &[i8], xp: &[i32]) {
    acc.fill(0);
    for (w32, &pair) in blk.chunks_exact(2 * BLOCK).zip(xp) {
        let (x0, x1) = (i32::from(pair as i16), pair >> 16);
        for (half, w16) in w32.chunks_exact(16).enumerate() {
            for lane in 0..8 {
                acc[half * 8 + lane] += i32::from(w16[2 * lane]) * x0 + i32::from(w16[2 * lane + 1]) * x1;
            }
        }
    }
}

/// One block's 16 exact sums with AVX2: per input pair, the block's 16 × 2 weights widened to
/// i16 and `pmaddwd` against the broadcast pair.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn int8_block_v3(simd: pulp::x86::V3, acc: &mut [i32; BLOCK], blk: &[i8], xp: &[i32]) {
    use core::arch::x86_64::{__m128i, __m256i};
    let (a2, a) = (simd.avx2, simd.avx);
    let load = |c: &[i8]| -> __m256i {
        let c: [i8; 16] = c.try_into().expect("16 bytes");
        a2._mm256_cvtepi8_epi16(pulp::cast::<[i8; 16], __m128i>(c))
    };
    // two pairs per step into four accumulators (even and odd pairs), added at the end:
    // integer sums, so the order is free
    let z = a._mm256_setzero_si256();
    let (mut lo0, mut hi0, mut lo1, mut hi1) = (z, z, z, z);
    let (w2, wr) = blk.split_at(blk.len() - blk.len() % (4 * BLOCK));
    for (w64, p2) in w2.chunks_exact(4 * BLOCK).zip(xp.chunks_exact(2)) {
        let (x0, x1) = (a._mm256_set1_epi32(p2[0]), a._mm256_set1_epi32(p2[1]));
        lo0 = a2._mm256_add_epi32(lo0, a2._mm256_madd_epi16(load(&w64[..16]), x0));
        hi0 = a2._mm256_add_epi32(hi0, a2._mm256_madd_epi16(load(&w64[16..32]), x0));
        lo1 = a2._mm256_add_epi32(lo1, a2._mm256_madd_epi16(load(&w64[32..48]), x1));
        hi1 = a2._mm256_add_epi32(hi1, a2._mm256_madd_epi16(load(&w64[48..]), x1));
    }
    if let (Some(w32), Some(&pair)) = (wr.get(..2 * BLOCK), xp.last().filter(|_| !wr.is_empty())) {
        let xv = a._mm256_set1_epi32(pair);
        lo0 = a2._mm256_add_epi32(lo0, a2._mm256_madd_epi16(load(&w32[..16]), xv));
        hi0 = a2._mm256_add_epi32(hi0, a2._mm256_madd_epi16(load(&w32[16..]), xv));
    }
    let (lo, hi) = (a2._mm256_add_epi32(lo0, lo1), a2._mm256_add_epi32(hi0, hi1));
    let lo: [i32; 8] = pulp::cast(lo);
    let hi: [i32; 8] = pulp::cast(hi);
    acc[..8].copy_from_slice(&lo);
    acc[8..].copy_from_slice(&hi);
}

/// One block's 16 exact sums with AVX-512: per input pair, the block's 32 weights (16 rows ×
/// 2, the same layout) widened to one vector of i16 and `pmaddwd` against the broadcast pair,
/// four pairs per step into four accumulators.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn int8_block_v4(simd: pulp::x86::V4, acc: &mut [i32; BLOCK], blk: &[i8], xp: &[i32]) {
    use core::arch::x86_64::{__m256i, __m512i};
    let (bw, f) = (simd.avx512bw, simd.avx512f);
    let load = |c: &[i8]| -> __m512i {
        let c: [i8; 2 * BLOCK] = c.try_into().expect("32 bytes");
        bw._mm512_cvtepi8_epi16(pulp::cast::<[i8; 2 * BLOCK], __m256i>(c))
    };
    let madd = |w: &[i8], pair: i32| bw._mm512_madd_epi16(load(w), f._mm512_set1_epi32(pair));
    let z = f._mm512_setzero_si512();
    let (mut a0, mut a1, mut a2, mut a3) = (z, z, z, z);
    let (w4, wr) = blk.split_at(blk.len() - blk.len() % (8 * BLOCK));
    let (x4, xr) = xp.split_at(w4.len() / (2 * BLOCK));
    for (w, p) in w4.chunks_exact(8 * BLOCK).zip(x4.chunks_exact(4)) {
        a0 = f._mm512_add_epi32(a0, madd(&w[..2 * BLOCK], p[0]));
        a1 = f._mm512_add_epi32(a1, madd(&w[2 * BLOCK..4 * BLOCK], p[1]));
        a2 = f._mm512_add_epi32(a2, madd(&w[4 * BLOCK..6 * BLOCK], p[2]));
        a3 = f._mm512_add_epi32(a3, madd(&w[6 * BLOCK..], p[3]));
    }
    for (w, &p) in wr.chunks_exact(2 * BLOCK).zip(xr) {
        a0 = f._mm512_add_epi32(a0, madd(w, p));
    }
    let sum = f._mm512_add_epi32(f._mm512_add_epi32(a0, a1), f._mm512_add_epi32(a2, a3));
    *acc = pulp::cast(sum);
}

#[cfg(target_arch = "x86_64")]
struct Int8LayerV4<'a> {
    simd: pulp::x86::V4,
    out: &'a mut [f32],
    layer: &'a Int8Layer,
    x: &'a [f32],
    b: &'a [f32],
}

#[cfg(target_arch = "x86_64")]
impl pulp::NullaryFnOnce for Int8LayerV4<'_> {
    type Output = ();
    #[inline(always)]
    fn call(self) {
        let Self { simd, out, layer, x, b } = self;
        int8_layer(out, layer, x, b, |acc, blk, xp| int8_block_v4(simd, acc, blk, xp));
    }
}

#[cfg(target_arch = "x86_64")]
struct Int8LayerV3<'a> {
    simd: pulp::x86::V3,
    out: &'a mut [f32],
    layer: &'a Int8Layer,
    x: &'a [f32],
    b: &'a [f32],
}

#[cfg(target_arch = "x86_64")]
impl pulp::NullaryFnOnce for Int8LayerV3<'_> {
    type Output = ();
    #[inline(always)]
    fn call(self) {
        let Self { simd, out, layer, x, b } = self;
        int8_layer(out, layer, x, b, |acc, blk, xp| int8_block_v3(simd, acc, blk, xp));
    }
}

/// Every SIMD block kernel this CPU can run, each with its name, for the test that they agree
/// with the portable sums.
#[cfg(test)]
fn int8_block_simd_paths(blk: &[i8], xp: &[i32]) -> Vec<(&'static str, [i32; BLOCK])> {
    #[allow(unused_mut)]
    let mut got = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        struct V4One<'a>(pulp::x86::V4, &'a mut [i32; BLOCK], &'a [i8], &'a [i32]);
        impl pulp::NullaryFnOnce for V4One<'_> {
            type Output = ();
            fn call(self) {
                int8_block_v4(self.0, self.1, self.2, self.3)
            }
        }
        struct V3One<'a>(pulp::x86::V3, &'a mut [i32; BLOCK], &'a [i8], &'a [i32]);
        impl pulp::NullaryFnOnce for V3One<'_> {
            type Output = ();
            fn call(self) {
                int8_block_v3(self.0, self.1, self.2, self.3)
            }
        }
        if let Some(simd) = pulp::x86::V4::try_new() {
            let mut acc = [0i32; BLOCK];
            simd.vectorize(V4One(simd, &mut acc, blk, xp));
            got.push(("AVX-512", acc));
        }
        if let Some(simd) = pulp::x86::V3::try_new() {
            let mut acc = [0i32; BLOCK];
            simd.vectorize(V3One(simd, &mut acc, blk, xp));
            got.push(("AVX2", acc));
        }
    }
    got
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

    /// 8-bit weights: the f64 result on the dequantised weights and the quantised input, to
    /// the input's 15-bit rounding; AVX2 and portable sums are the same integers; zero and
    /// non-finite inputs.
    #[test]
    fn int8_kernel_is_w_x_on_its_quantised_weights() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(10);
        for (rows, n) in [
            (512, 262),
            (45, 278),
            (3, 5),
            (16, 7),
            (17, 1),
            (9, 2),
            (20, 10),
            (33, 12),
            (16, 16),
        ] {
            let (w, x, b) = (random(rows * n, &mut rng), random(n, &mut rng), random(rows, &mut rng));
            let layer = pack_int8(&w, rows, n);
            let deq = layer.dequantised(rows, n);
            // per weight within half a quantisation step of its row
            for r in 0..rows {
                for k in 0..n {
                    assert!(
                        (deq[r * n + k] - w[r * n + k]).abs() <= 0.5001 * layer.scale[r],
                        "{r},{k}"
                    );
                }
            }
            let (mut got, mut want) = (vec![0.0; rows], vec![0.0; rows]);
            matvec_bias_int8(&mut got, &layer, &x, &b);
            reference(&mut want, &deq, &x, &b);
            let xmax = x.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            for r in 0..rows {
                let l1: f32 = (0..n).map(|k| deq[r * n + k].abs()).sum();
                // the input rounding: at most half of max|x| / 16383 per element
                let bound = l1 * 0.5 * xmax / 16383.0 + 1e-5 * (1.0 + want[r].abs());
                assert!(
                    (got[r] - want[r]).abs() <= bound,
                    "{rows}×{n} row {r}: {} vs {}",
                    got[r],
                    want[r]
                );
            }
            // the SIMD and portable block sums agree exactly
            let mut xp = vec![0i32; n.div_ceil(2)];
            for (p, v) in xp.iter_mut().enumerate() {
                // extreme and mixed-sign pairs: ±16383 in either half
                let (lo, hi) = match p % 3 {
                    0 => (16383, -16383),
                    1 => (-16383, 16383),
                    _ => ((p as i32 * 37) % 16383, (p as i32 * -91) % 16383),
                };
                *v = (hi << 16) | (lo & 0xffff);
            }
            for bi in 0..rows.div_ceil(BLOCK) {
                let blk = &layer.q[bi * layer.pairs * 2 * BLOCK..(bi + 1) * layer.pairs * 2 * BLOCK];
                let mut slow = [0i32; BLOCK];
                int8_block_portable(&mut slow, blk, &xp);
                for (path, fast) in int8_block_simd_paths(blk, &xp) {
                    assert_eq!(fast, slow, "{path}: {rows}×{n} block {bi}");
                }
            }
            // the whole layer (the input's quantisation included) as the SIMD dispatch and as
            // portable code: the same bits
            let mut portable = vec![0.0; rows];
            int8_layer(&mut portable, &layer, &x, &b, int8_block_portable);
            matvec_bias_int8(&mut got, &layer, &x, &b);
            assert_eq!(
                got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                portable.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "{rows}×{n}: dispatched and portable layers differ"
            );
            let mut zero = vec![1.0; rows];
            matvec_bias_int8(&mut zero, &layer, &vec![0.0; n], &b);
            assert_eq!(zero, b, "a zero input gives the bias");
            for v in [f32::INFINITY, f32::NEG_INFINITY, f32::NAN] {
                let mut bad = x.clone();
                bad[n / 2] = v;
                matvec_bias_int8(&mut got, &layer, &bad, &b);
                assert!(got.iter().all(|v| v.is_nan()), "a non-finite input ({v}) is not hidden");
            }
        }
    }

    /// The cast-free input rounding is `round_half_away` on every value the scaled input can
    /// take: each integer and half-integer in ±16383, and the floats on either side of them.
    #[test]
    fn input_quantisation_rounds_half_away_from_zero() {
        assert_eq!(
            (quantise_input(2.5), quantise_input(-2.5), quantise_input(-0.0)),
            (3, -3, 0)
        );
        assert_eq!((quantise_input(2.499_999_8), quantise_input(16383.0)), (2, 16383));
        for i in -32766..=32766 {
            let t = i as f32 * 0.5;
            for v in [t, t.next_down(), t.next_up()] {
                assert_eq!(quantise_input(v), round_half_away(v), "{v}");
            }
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
