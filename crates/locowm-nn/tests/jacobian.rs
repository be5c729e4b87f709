//! `Mlp::input_jacobian` against a hand-computed network and central finite differences.

use locowm_nn::{Mlp, MlpConfig, RngExt, SeedableRng};

/// 2 → 2 → 1: h = elu(W1 x + b1), y = w2 · h + b2. At x = (1, −1):
/// z1 = 0.5·1 − 1·(−1) + 0 = 1.5 (> 0, slope 1); z2 = 1·1 + 2·(−1) − 0.5 = −1.5
/// (h2 = e^−1.5 − 1, slope e^−1.5); y = 2·h1 − 3·h2.
/// ∂y/∂x1 = 2·0.5 − 3·e^−1.5·1, ∂y/∂x2 = 2·(−1) − 3·e^−1.5·2.
#[test]
fn jacobian_by_hand() {
    let params = vec![0.5, -1.0, 1.0, 2.0, 0.0, -0.5, 2.0, -3.0, 0.25];
    let net = Mlp::from_params(&[2, 2, 1], params).unwrap();
    let mut ws = net.jacobian_workspace(2);
    let (mut y, mut j) = ([0.0f32; 1], [0.0f32; 2]);
    net.input_jacobian(&[1.0, -1.0], 0, &mut ws, &mut y, &mut j);
    let e = (-1.5f32).exp();
    assert!((y[0] - (2.0 * 1.5 - 3.0 * (e - 1.0) + 0.25)).abs() < 1e-5, "{y:?}");
    assert!((j[0] - (1.0 - 3.0 * e)).abs() < 1e-5, "{j:?}");
    assert!((j[1] - (-2.0 - 6.0 * e)).abs() < 1e-5, "{j:?}");
    // one column only: the second input
    let mut ws = net.jacobian_workspace(1);
    let mut j1 = [0.0f32; 1];
    net.input_jacobian(&[1.0, -1.0], 1, &mut ws, &mut y, &mut j1);
    assert_eq!(j1[0], j[1]);
}

/// A world-model-sized network (278 → 512 → 256 → 128 → 45), the last 16 inputs: forward
/// mode agrees with central differences of `forward_one` (f32, step 1e-2).
#[test]
fn jacobian_matches_finite_differences() {
    let mut rng = locowm_nn::Rng::seed_from_u64(3);
    let net = Mlp::new(&MlpConfig::new(&[278, 512, 256, 128, 45]), &mut rng);
    let x: Vec<f32> = (0..278).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let (first, k) = (262, 16);
    let mut ws = net.jacobian_workspace(k);
    let mut y = vec![0.0f32; 45];
    let mut jac = vec![0.0f32; 45 * k];
    net.input_jacobian(&x, first, &mut ws, &mut y, &mut jac);
    let mut fws = net.workspace(1);
    assert_eq!(y, net.forward_one(&x, &mut fws), "the output is the forward pass");
    let h = 1e-2f32;
    let mut worst = 0.0f32;
    for c in 0..k {
        let mut xp = x.clone();
        xp[first + c] += h;
        let yp = net.forward_one(&xp, &mut fws).to_vec();
        let mut xm = x.clone();
        xm[first + c] -= h;
        let ym = net.forward_one(&xm, &mut fws).to_vec();
        for o in 0..45 {
            let fd = (yp[o] - ym[o]) / (2.0 * h);
            worst = worst.max((fd - jac[o * k + c]).abs());
        }
    }
    let scale = jac.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(
        worst < 2e-3 * scale.max(1.0),
        "worst |fd − J| {worst} (max |J| {scale})"
    );
}

/// Reverse mode on selected rows equals the forward-mode Jacobian's rows.
#[test]
fn reverse_mode_rows_match_forward_mode() {
    let mut rng = locowm_nn::Rng::seed_from_u64(8);
    for sizes in [vec![278, 512, 256, 128, 45], vec![20, 7], vec![20, 9, 7]] {
        let net = Mlp::new(&MlpConfig::new(&sizes), &mut rng);
        let n_in = sizes[0];
        let n_out = *sizes.last().unwrap();
        let x: Vec<f32> = (0..n_in).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let (first, k) = (n_in - 5, 5);
        let mut fws = net.jacobian_workspace(k);
        let (mut y, mut full) = (vec![0.0f32; n_out], vec![0.0f32; n_out * k]);
        net.input_jacobian(&x, first, &mut fws, &mut y, &mut full);
        let rows = [n_out - 1, 0, 3];
        let mut rws = net.jacobian_workspace_rows(k, rows.len());
        let (mut y2, mut part) = (vec![0.0f32; n_out], vec![0.0f32; rows.len() * k]);
        net.input_jacobian_rows(&x, &rows, first, &mut rws, &mut y2, &mut part);
        assert_eq!(y, y2);
        for (r, &o) in rows.iter().enumerate() {
            for c in 0..k {
                let (a, b) = (part[r * k + c], full[o * k + c]);
                assert!(
                    (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                    "{sizes:?} row {o} col {c}: {a} vs {b}"
                );
            }
        }
    }
}
