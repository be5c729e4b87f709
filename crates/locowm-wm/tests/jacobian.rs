//! `WorldModel::forecast_jacobian` against central finite differences of `predict`, with and
//! without an input normaliser (whose per-column scale the Jacobian must carry).

use locowm_nn::{RngExt, SeedableRng};
use locowm_wm::{SubstatePredictor, WorldModel};

fn check(mut wm: WorldModel, seed: u64) {
    let mut rng = locowm_nn::Rng::seed_from_u64(seed);
    let obs: Vec<f32> = (0..262).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let act: Vec<f32> = (0..16).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let mut z = vec![0.0f32; 45];
    let mut jac = vec![0.0f32; 45 * 16];
    wm.forecast_jacobian(&obs, &act, &mut z, &mut jac);
    let mut p = vec![0.0f32; 45];
    wm.predict(&obs, &act, 1, &mut p);
    assert!(
        z.iter().zip(&p).all(|(a, b)| (a - b).abs() < 1e-5),
        "the forecast is predict's"
    );
    let h = 1e-2f32;
    let (mut zp, mut zm) = (vec![0.0f32; 45], vec![0.0f32; 45]);
    let mut worst = 0.0f32;
    for c in 0..16 {
        let mut a = act.clone();
        a[c] += h;
        wm.predict(&obs, &a, 1, &mut zp);
        a[c] -= 2.0 * h;
        wm.predict(&obs, &a, 1, &mut zm);
        for o in 0..45 {
            worst = worst.max(((zp[o] - zm[o]) / (2.0 * h) - jac[o * 16 + c]).abs());
        }
    }
    let scale = jac.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(scale > 1e-3, "a non-trivial Jacobian");
    // reverse mode on the gravity-x/y rows agrees with those rows
    let rows: Vec<usize> = (0..5).flat_map(|k| [9 * k + 6, 9 * k + 7]).collect();
    let mut part = vec![0.0f32; rows.len() * 16];
    let mut z2 = vec![0.0f32; 45];
    wm.forecast_jacobian_rows(&obs, &act, &rows, &mut z2, &mut part);
    for (r, &o) in rows.iter().enumerate() {
        for c in 0..16 {
            let (a, b) = (part[r * 16 + c], jac[o * 16 + c]);
            assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "row {o} col {c}: {a} vs {b}");
        }
    }
    assert!(
        worst < 2e-3 * scale.max(1.0),
        "worst |fd − J| {worst} (max |J| {scale})"
    );
}

#[test]
fn jacobian_matches_finite_differences() {
    check(WorldModel::init(262, 16, &[512, 256, 128], 5, 1), 2);
}

#[test]
fn jacobian_carries_the_input_normaliser() {
    let mut wm = WorldModel::init(262, 16, &[128, 64], 5, 3).with_input_normalization();
    let mut rng = locowm_nn::Rng::seed_from_u64(4);
    // statistics with action columns of std ≈ 3 and 0.2
    let obs: Vec<f32> = (0..64 * 262).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let act: Vec<f32> = (0..64 * 16)
        .map(|i| rng.random_range(-1.0f32..1.0) * if i % 2 == 0 { 5.0 } else { 0.3 })
        .collect();
    wm.observe(&obs, &act, 64);
    check(wm, 5);
}
