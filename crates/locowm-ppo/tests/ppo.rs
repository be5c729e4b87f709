//! PPO math against hand-computed values, bit-exact resume, and a short Pendulum run.

use locowm_ppo::pendulum::{PendulumRun, evaluate, runner};
use locowm_ppo::{
    PpoConfig, Schedule, adapt_learning_rate, bootstrap_truncations, compute_gae, linear_learning_rate, surrogate_term,
    value_term,
};

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() < 1e-5
}

/// γ = 0.5, λ = 0.5, one env, three steps, no dones, last value 4.
#[test]
fn gae_three_steps_by_hand() {
    let (r, v) = ([1.0f32, 2.0, 3.0], [0.5f32, 1.0, 1.5]);
    let (mut adv, mut ret) = ([0.0f32; 3], [0.0f32; 3]);
    compute_gae(&r, &[false; 3], &v, &[4.0], 1, 0.5, 0.5, &mut adv, &mut ret);
    // δ2 = 3 + 0.5·4 − 1.5 = 3.5;  A2 = 3.5
    // δ1 = 2 + 0.5·1.5 − 1 = 1.75; A1 = 1.75 + 0.25·3.5 = 2.625
    // δ0 = 1 + 0.5·1 − 0.5 = 1.0;  A0 = 1 + 0.25·2.625 = 1.65625
    assert!(
        close(adv[2], 3.5) && close(adv[1], 2.625) && close(adv[0], 1.65625),
        "{adv:?}"
    );
    assert!(close(ret[0], 1.65625 + 0.5) && close(ret[2], 5.0));
}

#[test]
fn terminal_step_cuts_the_bootstrap() {
    let (r, v) = ([1.0f32, 2.0], [0.5f32, 1.0]);
    let (mut adv, mut ret) = ([0.0f32; 2], [0.0f32; 2]);
    compute_gae(&r, &[true, false], &v, &[10.0], 1, 0.9, 0.95, &mut adv, &mut ret);
    // step 0 is terminal: A0 = r0 − V0 = 0.5, nothing flows back from step 1
    assert!(close(adv[0], 0.5), "{adv:?}");
    assert!(close(adv[1], 2.0 + 0.9 * 10.0 - 1.0));
}

#[test]
fn timeout_adds_gamma_times_value() {
    let mut r = [1.0f32, 1.0, 1.0];
    bootstrap_truncations(
        &mut r,
        &[true, false, true],
        &[false, false, true],
        &[2.0, 2.0, 2.0],
        0.9,
    );
    // truncated only → +0.9·2; not done → unchanged; terminated wins over truncated
    assert!(close(r[0], 2.8) && close(r[1], 1.0) && close(r[2], 1.0), "{r:?}");
}

#[test]
fn ratio_clipping() {
    let cfg = PpoConfig::default(); // ε = 0.2
    // A > 0, ratio e^0.5 ≈ 1.65 > 1.2: clipped, loss −A·1.2, no gradient
    let (l, d, c) = surrogate_term(2.0, 0.5, 0.0, &cfg);
    assert!(close(l, -2.4) && d == 0.0 && c);
    // A > 0, ratio e^−0.5 ≈ 0.607 < 0.8: unclipped term is larger, gradient −A·r
    let r = (-0.5f32).exp();
    let (l, d, _) = surrogate_term(2.0, -0.5, 0.0, &cfg);
    assert!(close(l, -2.0 * r) && close(d, -2.0 * r));
    // A < 0, ratio 1.65: the unclipped term −A·r is larger → gradient flows
    let r = 0.5f32.exp();
    let (l, d, _) = surrogate_term(-1.0, 0.5, 0.0, &cfg);
    assert!(close(l, r) && close(d, r));
    // inside the clip range: plain −A·r
    let (l, d, c) = surrogate_term(1.0, 0.1, 0.0, &cfg);
    assert!(close(l, -(0.1f32).exp()) && close(d, -(0.1f32).exp()) && !c);
    // log-ratio clamp at ±20: no gradient past it
    let (_, d, _) = surrogate_term(-1.0, 25.0, 0.0, &cfg);
    assert_eq!(d, 0.0);
}

#[test]
fn value_clipping_and_clamp() {
    let mut cfg = PpoConfig {
        value_clamp: None,
        ..Default::default()
    };
    // v moved 1.0 from v_old = 0 towards... past R = 0.5: clipped v_c = 0.2;
    // (v−R)² = 0.25, (v_c−R)² = 0.09 → unclipped is max, gradient 2(v−R) = 1
    let (l, d) = value_term(1.0, 0.0, 0.5, &cfg);
    assert!(close(l, 0.25) && close(d, 1.0));
    // v moved away from R: v = −1, v_old = 0, R = 1 → v_c = −0.2; (v−R)² = 4 > 1.44 → grad −4
    let (l, d) = value_term(-1.0, 0.0, 1.0, &cfg);
    assert!(close(l, 4.0) && close(d, -4.0));
    // clipped branch wins: v = 0.9, v_old = 0, R = 0.8 → v_c = 0.2, (v_c−R)² = 0.36 > 0.01;
    // v − v_old is outside ±ε, so no gradient
    let (l, d) = value_term(0.9, 0.0, 0.8, &cfg);
    assert!(close(l, 0.36) && d == 0.0);
    // LocoWM's clamp to [−5, 10]: returns of 50 count as 10; a value beyond 10 has no gradient
    cfg.value_clamp = Some([-5.0, 10.0]);
    cfg.clipped_value_loss = false;
    let (l, d) = value_term(9.0, 9.0, 50.0, &cfg);
    assert!(close(l, 1.0) && close(d, -2.0));
    let (_, d) = value_term(12.0, 9.0, 50.0, &cfg);
    assert_eq!(d, 0.0);
}

#[test]
fn learning_rate_rules() {
    let cfg = PpoConfig::default(); // target 0.01, factor 1.5, [1e-5, 1e-2]
    assert!(close(adapt_learning_rate(1e-3, 0.03, &cfg), 1e-3 / 1.5));
    assert!(close(adapt_learning_rate(1e-3, 0.001, &cfg), 1.5e-3));
    assert_eq!(adapt_learning_rate(1e-3, 0.01, &cfg), 1e-3);
    assert_eq!(
        adapt_learning_rate(1e-3, 0.0, &cfg),
        1e-3,
        "KL of exactly 0 leaves lr alone"
    );
    assert_eq!(adapt_learning_rate(1e-5, 1.0, &cfg), 1e-5, "floor");
    assert_eq!(adapt_learning_rate(1e-2, 1e-4, &cfg), 1e-2, "cap");
}

/// The linear schedule by hand: 1e-3 over a 4-iteration run is 1e-3, 7.5e-4, 5e-4, 2.5e-4.
#[test]
fn linear_schedule_by_hand() {
    let want = [1e-3f32, 7.5e-4, 5e-4, 2.5e-4];
    for (i, w) in want.iter().enumerate() {
        assert!(close(linear_learning_rate(1e-3, i as u64, 4), *w), "iteration {i}");
    }
    assert_eq!(linear_learning_rate(1e-3, 5, 4), 0.0, "past the end");
    assert_eq!(linear_learning_rate(1e-3, 0, 0), 1e-3, "a run of no iterations");
    let cfg = PpoConfig::from_toml_str("schedule = \"linear\"\nlearning_rate = 1e-3", "cfg.toml").unwrap();
    assert_eq!(cfg.schedule, Schedule::Linear);
    let run = PendulumRun {
        ppo: cfg,
        ..Default::default()
    };
    let mut r = runner(&run, 0);
    r.ppo.anneal(3, 4);
    assert!(close(r.ppo.learning_rate, 2.5e-4), "{}", r.ppo.learning_rate);
    r.ppo.anneal(4, 4);
    assert!(
        close(r.ppo.learning_rate, 2.5e-4),
        "past the end the rate is left alone"
    );
    // the update itself does not move a linear rate (only the adaptive rule does)
    r.iterate();
    assert!(close(r.ppo.learning_rate, 2.5e-4), "{}", r.ppo.learning_rate);
    // under the other schedules anneal is a no-op (Pendulum's recipe is fixed)
    let mut a = runner(&PendulumRun::default(), 0);
    let before = a.ppo.learning_rate;
    a.ppo.anneal(3, 4);
    assert_eq!(a.ppo.learning_rate, before);
}

#[test]
fn config_rejects_unknown_keys_and_bad_values() {
    let e = PpoConfig::from_toml_str("gama = 0.9", "cfg.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("cfg.toml") && e.contains("gama"), "{e}");
    let e = PpoConfig::from_toml_str("minibatches = 0", "cfg.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("minibatches"), "{e}");
    let e = PpoConfig::from_toml_str("gamma = \"high\"", "cfg.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("gamma"), "{e}");
    let c = PpoConfig::from_toml_str("gamma = 0.9\nvalue_clamp = [-1.0, 1.0]", "x").unwrap();
    assert_eq!(c.gamma, 0.9);
    assert_eq!(c.value_clamp, Some([-1.0, 1.0]));
}

fn small_run() -> PendulumRun {
    let mut run = PendulumRun::default();
    run.ppo.steps_per_env = 64;
    run.ppo.minibatches = 4;
    run.ppo.epochs = 2;
    run
}

/// Training 3 iterations, saving, resuming in a fresh runner and training 2 more equals
/// 5 uninterrupted iterations, bit for bit.
#[test]
fn resume_equals_uninterrupted_run() {
    let run = small_run();
    let mut a = runner(&run, 3);
    for _ in 0..5 {
        a.iterate();
    }
    let dir = std::env::temp_dir().join(format!("locowm-ppo-resume-{}", std::process::id()));
    let path = dir.join("ckpt.safetensors");
    let mut b = runner(&run, 3);
    for _ in 0..3 {
        b.iterate();
    }
    b.save(&path).unwrap();
    let mut c = runner(&run, 99); // a different seed: everything must come from the file
    c.resume(&path).unwrap();
    assert_eq!(c.iteration, 3);
    let mut last = None;
    for _ in 0..2 {
        last = Some(c.iterate());
    }
    let bits = |p: &[f32]| p.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(a.ac.actor.params()), bits(c.ac.actor.params()));
    assert_eq!(bits(a.ac.critic.params()), bits(c.ac.critic.params()));
    assert_eq!(bits(&a.ac.gauss.param), bits(&c.ac.gauss.param));
    assert_eq!(a.ppo.learning_rate.to_bits(), c.ppo.learning_rate.to_bits());
    assert_eq!(a.env_steps, c.env_steps);
    assert!(last.unwrap().mean_return.is_finite());
    // a checkpoint from another configuration is refused, naming the field
    let mut other = small_run();
    other.ppo.gamma = 0.5;
    let mut d = runner(&other, 3);
    let e = d.resume(&path).unwrap_err().to_string();
    assert!(e.contains("ppo_config"), "{e}");
}

/// A short Pendulum run (CI budget): 60k steps must clearly improve on the random policy
/// (about −1200) under the deterministic evaluation.
#[test]
fn pendulum_short_run_learns() {
    let run = PendulumRun {
        env_steps: 60_000,
        ..Default::default()
    };
    let mut r = runner(&run, 1);
    let mut before = r.ac.clone();
    let start = evaluate(&mut before, 20, 777);
    while r.env_steps < run.env_steps {
        r.iterate();
    }
    let end = evaluate(&mut r.ac, 20, 777);
    assert!(end > start + 200.0, "return went from {start} to {end}");
}
