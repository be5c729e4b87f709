//! The vendored rapier's patches (vendor/rapier3d/LOCOWM-PATCH.md) on matrices shaped like the
//! Go2-W's: 22 DoFs (6 for the floating base, 4 per leg), each link's Jacobian columns zero
//! outside its ancestors'. The sparse mass-matrix products against nalgebra's dense `quadform`,
//! `gemm_tr` and `gemm` (the Coriolis term's), bit for bit; the tree-sparse mass-matrix inverse against hand-computed values
//! and a double-precision dense solve.

use locowm_sim::terrain::TerrainGrid;
use locowm_sim::{Actuation, EnvConfig, Ground, RobotModel, World, default_urdf};
use rapier3d::locowm_patch::{TreeLdl, nonzero_columns, sparse_gemm_tr, sparse_gemm3, sparse_quadform};
use rapier3d::math::Jacobian;
use rapier3d::na::{DMatrix, Dyn, Matrix3, OMatrix, SMatrix, U3};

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
fn the_coriolis_terms_column_restricted_gemm_equals_nalgebras_dense_one_bit_for_bit() {
    // `update_mass_matrix`'s Coriolis products: a 3 × 22 accumulator times a 3 × 3 factor and a
    // 3 × 22 matrix (an owned one, or the angular rows of a body Jacobian), both zero outside
    // the link's ancestors' DoFs
    let mut rng = Lcg(13);
    let mut checked = 0;
    for round in 0..20 {
        for link in link_supports() {
            let a = Matrix3::<f32>::from_fn(|_, _| rng.entry());
            let alpha = rng.next() * 3.0;
            let j = jacobian(&mut rng, &link);
            let mut y0 = OMatrix::<f32, U3, Dyn>::zeros(NDOFS);
            let mut b = OMatrix::<f32, U3, Dyn>::zeros(NDOFS);
            for &c in &link {
                for r in 0..3 {
                    y0[(r, c)] = rng.entry();
                    b[(r, c)] = rng.entry();
                }
            }
            // β = 1 against an owned factor and against a Jacobian's angular rows
            for beta_one_view in [false, true] {
                let (mut dense, mut sparse) = (y0.clone(), y0.clone());
                if beta_one_view {
                    let bw = j.fixed_rows::<3>(3);
                    dense.gemm(alpha, &a, &bw, 1.0);
                    sparse_gemm3(&mut sparse, alpha, &a, &bw, 1.0, &link);
                } else {
                    dense.gemm(alpha, &a, &b, 1.0);
                    sparse_gemm3(&mut sparse, alpha, &a, &b, 1.0, &link);
                }
                let (db, sb): (Vec<u32>, Vec<u32>) = (
                    dense.iter().map(|v| v.to_bits()).collect(),
                    sparse.iter().map(|v| v.to_bits()).collect(),
                );
                assert_eq!(db, sb, "round {round}, link {link:?}, view {beta_one_view}");
                checked += 1;
            }
            // β = 0 into a cleared block of a 6-row matrix, as the caller does: the support's
            // columns bit for bit, the rest zero in both (upstream's may be −0)
            let mut dense = Jacobian::<f32>::from_fn(NDOFS, |_, _| rng.entry());
            let mut sparse = Jacobian::<f32>::zeros(NDOFS);
            dense.fixed_rows_mut::<3>(3).gemm(alpha, &a, &b, 0.0);
            sparse_gemm3(&mut sparse.fixed_rows_mut::<3>(3), alpha, &a, &b, 0.0, &link);
            for c in 0..NDOFS {
                for r in 3..6 {
                    let (d, s) = (dense[(r, c)], sparse[(r, c)]);
                    if link.contains(&c) {
                        assert_eq!(d.to_bits(), s.to_bits(), "round {round}, ({r}, {c})");
                    } else {
                        assert!(d == 0.0 && s.to_bits() == 0, "round {round}, ({r}, {c}): {d} {s}");
                    }
                }
            }
        }
    }
    assert_eq!(checked, 20 * 17 * 2);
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

const NONE: usize = TreeLdl::NONE;

/// The Go2-W's DoF tree: the base's six DoFs in a chain, then per leg hip, thigh, calf and
/// wheel, the hip's parent the base's last DoF (the ordering of [`link_supports`]).
fn go2w_dof_parents() -> Vec<usize> {
    let mut p = vec![NONE, 0, 1, 2, 3, 4];
    for leg in 0..4 {
        p.push(5);
        for d in 1..4 {
            p.push(6 + 4 * leg + d - 1);
        }
    }
    p
}

/// A mass matrix as `update_mass_matrix` forms it: the 17 links' `Jᵀ M J` over their supports,
/// plus the armature and `dt · damping` on the diagonal.
fn go2w_mass_matrix(rng: &mut Lcg) -> DMatrix<f32> {
    let mut h = DMatrix::<f32>::zeros(NDOFS, NDOFS);
    let mut support = Vec::new();
    for link in link_supports() {
        let j = jacobian(rng, &link);
        nonzero_columns(&j, &mut support);
        sparse_quadform(&mut h, &spd6(rng), &j, &support);
    }
    for k in 6..NDOFS {
        h[(k, k)] += 0.01 + 0.005 * 0.5;
    }
    h
}

/// `h⁻¹ · b` in double precision by Gaussian elimination with partial pivoting.
fn dense_solve_f64(h: &DMatrix<f32>, b: &[f32]) -> Vec<f64> {
    let n = b.len();
    let mut a: Vec<Vec<f64>> = (0..n)
        .map(|r| (0..n).map(|c| h[(r, c)] as f64).chain([b[r] as f64]).collect())
        .collect();
    for c in 0..n {
        let p = (c..n).max_by(|&x, &y| a[x][c].abs().total_cmp(&a[y][c].abs())).unwrap();
        a.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            for k in c..=n {
                a[r][k] -= f * a[c][k];
            }
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (a[r][n] - s) / a[r][r];
    }
    x
}

#[test]
fn tree_ldl_solves_a_hand_computed_three_dof_tree() {
    // DoF 0 the root, 1 and 2 its children (siblings do not couple):
    // H = [[4, 2, 2], [2, 3, 0], [2, 0, 5]], det 28, H⁻¹ = [[15, −10, −6], [−10, 16, 4], [−6, 4, 8]] / 28.
    let h = DMatrix::<f32>::from_row_slice(3, 3, &[4.0, 2.0, 2.0, 2.0, 3.0, 0.0, 2.0, 0.0, 5.0]);
    let mut t = TreeLdl::default();
    assert!(t.set_tree(&[NONE, 0, 0]));
    assert!(t.factorize(&h));
    assert!(t.is_active());
    let inv = [[15.0, -10.0, -6.0], [-10.0, 16.0, 4.0], [-6.0, 4.0, 8.0]];
    let mut b = DMatrix::<f32>::identity(3, 3);
    t.solve_mut(&mut b);
    for r in 0..3 {
        for c in 0..3 {
            assert!(
                (b[(r, c)] - inv[r][c] / 28.0).abs() < 1e-6,
                "H⁻¹[{r}][{c}] = {}",
                b[(r, c)]
            );
        }
    }
    // H x = (1, 2, 3) → x = (−23, 34, 26) / 28
    let mut x = rapier3d::na::DVector::from_vec(vec![1.0f32, 2.0, 3.0]);
    t.solve_mut(&mut x);
    for (got, want) in x.iter().zip([-23.0f32, 34.0, 26.0]) {
        assert!((got - want / 28.0).abs() < 1e-6, "{got} vs {}", want / 28.0);
    }
}

#[test]
fn tree_ldl_matches_a_double_precision_solve_on_go2w_shaped_mass_matrices() {
    let mut rng = Lcg(11);
    let mut t = TreeLdl::default();
    assert!(t.set_tree(&go2w_dof_parents()));
    let supports = link_supports();
    let mut worst = 0.0f64;
    for round in 0..20 {
        let h = go2w_mass_matrix(&mut rng);
        assert!(
            t.factorize(&h),
            "round {round}: a positive definite tree-shaped matrix factorises"
        );
        // right-hand sides as the solver builds them: a unit vector (a joint motor or limit
        // row) and a link's Jᵀ·f (a contact row), zero outside the link's support
        for (case, support) in [vec![6 + (round % 16)], supports[round % supports.len()].clone()]
            .iter()
            .enumerate()
        {
            let mut b = vec![0.0f32; NDOFS];
            for &c in support {
                b[c] = if case == 0 { 1.0 } else { rng.next() * 3.0 };
            }
            let want = dense_solve_f64(&h, &b);
            let mut x = rapier3d::na::DVector::from_vec(b.clone());
            t.solve_mut(&mut x);
            let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let err = x
                .iter()
                .zip(&want)
                .fold(0.0f64, |m, (g, w)| m.max((*g as f64 - w).abs()));
            worst = worst.max(err / scale);
            assert!(
                err <= 1e-4 * scale,
                "round {round} case {case}: error {err} against scale {scale}"
            );
        }
    }
    assert!(worst > 0.0, "an f32 solve is not exact: the comparison is live");
}

#[test]
fn tree_ldl_refuses_what_it_cannot_factorise() {
    let mut t = TreeLdl::default();
    assert!(!t.set_tree(&[1, NONE]), "a parent after its child");
    assert!(!t.set_tree(&vec![NONE; 65]), "more DoFs than the ancestor masks hold");
    assert!(t.set_tree(&go2w_dof_parents()));
    let h = go2w_mass_matrix(&mut Lcg(3));
    assert!(t.factorize(&h));
    // two legs coupled: off the tree's pattern, in either triangle
    for (r, c) in [(10, 6), (6, 10)] {
        let mut bad = h.clone();
        bad[(r, c)] = 1e-3;
        assert!(!t.factorize(&bad), "entry ({r}, {c}) off the pattern");
        assert!(!t.is_active());
    }
    let mut bad = h.clone();
    bad[(21, 21)] = -1.0;
    assert!(!t.factorize(&bad), "a non-positive pivot");
    let mut bad = h.clone();
    bad[(3, 3)] = f32::NAN;
    assert!(!t.factorize(&bad), "a NaN pivot");
    assert!(!t.factorize(&DMatrix::<f32>::identity(21, 21)), "the wrong size");
    assert!(t.factorize(&h) && t.is_active(), "and it recovers");
}

#[test]
fn the_go2w_multibody_steps_on_the_tree_mass_solver() {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let ground = Ground::from_heightmap(&TerrainGrid::flat().build());
    let mut w = World::new(
        &model,
        &ground,
        &EnvConfig::default().physics(),
        Actuation::default(),
        0.45,
    );
    for _ in 0..10 {
        w.step();
        assert!(
            w.uses_tree_mass_solver(),
            "the Go2-W's mass matrix falls back to the dense LU"
        );
    }
}
