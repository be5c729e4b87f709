//! The vendored rapier's sparse mass-matrix products (vendor/rapier3d/LOCOWM-PATCH.md) against
//! nalgebra's dense `quadform` and `gemm_tr`, bit for bit, on Jacobians shaped like the Go2-W's:
//! 22 DoFs (6 for the floating base, 4 per leg), each link's columns zero outside its ancestors'.

use rapier3d::locowm_patch::{nonzero_columns, sparse_gemm_tr, sparse_quadform};
use rapier3d::math::Jacobian;
use rapier3d::na::{DMatrix, SMatrix};

const NDOFS: usize = 22;

/// A small deterministic generator (no test depends on its quality, only on its spread).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    /// Mostly spread values, with some exact zeros and negative zeros inside the support, and
    /// magnitudes over many octaves (so that the sums round).
    fn entry(&mut self) -> f32 {
        let u = self.next();
        match (u * 1000.0) as i32 % 17 {
            0 => 0.0,
            1 => -0.0,
            _ => self.next() * 10f32.powi((self.next() * 4.0) as i32),
        }
    }
}

/// The DoFs of the Go2-W's 17 links' ancestors: the base (free joint, DoFs 0–5), then per leg
/// hip, thigh, calf and wheel, each adding its own DoF to its parent's.
fn link_supports() -> Vec<Vec<usize>> {
    let mut out = vec![(0..6).collect::<Vec<_>>()];
    for leg in 0..4 {
        for depth in 1..=4 {
            let mut s: Vec<usize> = (0..6).collect();
            s.extend((0..depth).map(|d| 6 + 4 * leg + d));
            out.push(s);
        }
    }
    out
}

fn jacobian(rng: &mut Lcg, support: &[usize]) -> Jacobian<f32> {
    let mut j = Jacobian::<f32>::zeros(NDOFS);
    for &c in support {
        for r in 0..6 {
            j[(r, c)] = rng.entry();
        }
    }
    j
}

fn spd6(rng: &mut Lcg) -> SMatrix<f32, 6, 6> {
    let a = SMatrix::<f32, 6, 6>::from_fn(|_, _| rng.next());
    a.transpose() * a + SMatrix::<f32, 6, 6>::identity() * 0.1
}

fn bits(m: &DMatrix<f32>) -> Vec<u32> {
    m.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn sparse_mass_matrix_products_equal_nalgebras_dense_ones_bit_for_bit() {
    let mut rng = Lcg(7);
    for round in 0..20 {
        // accumulate over the 17 links into one matrix, as `update_mass_matrix` does
        let (mut dense, mut sparse) = (DMatrix::<f32>::zeros(NDOFS, NDOFS), DMatrix::<f32>::zeros(NDOFS, NDOFS));
        let (mut support, mut support_c) = (Vec::new(), Vec::new());
        for link in link_supports() {
            let j = jacobian(&mut rng, &link);
            let mid = spd6(&mut rng);
            dense.quadform(1.0, &mid, &j, 1.0);
            nonzero_columns(&j, &mut support);
            assert!(
                support.iter().all(|c| link.contains(c)),
                "round {round}: support {support:?} outside {link:?}"
            );
            sparse_quadform(&mut sparse, &mid, &j, &support);

            // the Coriolis term's factor has the same column structure, its own values
            let c = jacobian(&mut rng, &link);
            dense.gemm_tr(1.0, &j, &c, 1.0);
            nonzero_columns(&c, &mut support_c);
            sparse_gemm_tr(&mut sparse, &j, &c, &support, &support_c);
        }
        assert_eq!(bits(&dense), bits(&sparse), "round {round}");
        // and the result is not trivial: the base block and every leg's block are filled
        assert!(dense[(0, 0)] != 0.0 && dense[(21, 21)] != 0.0 && dense[(5, 21)] != 0.0);
        assert_eq!(dense[(6, 21)], 0.0, "two legs do not couple");
    }
}

#[test]
fn nonzero_columns_counts_nan_and_skips_both_zeros() {
    let mut j = Jacobian::<f32>::zeros(5);
    j[(3, 1)] = -0.0;
    j[(0, 2)] = f32::NAN;
    j[(5, 4)] = 1e-30;
    let mut out = vec![99];
    nonzero_columns(&j, &mut out);
    assert_eq!(out, vec![2, 4]);
}
