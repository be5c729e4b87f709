//! The vectorised environment: shapes, standing, determinism across runs and thread counts,
//! robustness to bad actions, and config validation.

use locowm_sim::{
    CRITIC_OBS_LOCOMOTION, CRITIC_OBS_TRANSPORT, EnvConfig, Go2wVecEnv, POLICY_OBS, Randomization, RobotModel, Task,
    TerrainChoice, default_urdf,
};
use rand::{Rng, SeedableRng};

fn model() -> RobotModel {
    RobotModel::load(&default_urdf()).unwrap()
}

fn quiet(task: Task, terrain: TerrainChoice) -> EnvConfig {
    EnvConfig {
        task,
        terrain,
        randomization: Randomization::none(),
        random_initial_episode_length: false,
        ..Default::default()
    }
}

#[test]
fn observation_sizes_follow_the_reference() {
    let mut e = Go2wVecEnv::new(quiet(Task::Locomotion, TerrainChoice::Flat), model(), 2);
    e.reset(0);
    assert_eq!(e.observations().0.len(), 2 * POLICY_OBS);
    assert_eq!(e.observations().1.len(), 2 * CRITIC_OBS_LOCOMOTION);
    let mut t = Go2wVecEnv::new(quiet(Task::Transport, TerrainChoice::Flat), model(), 1);
    t.reset(0);
    assert_eq!(t.observations().1.len(), CRITIC_OBS_TRANSPORT);
    assert_eq!(POLICY_OBS, 262);
}

#[test]
fn zero_actions_stand_still_on_flat_ground() {
    let mut e = Go2wVecEnv::new(quiet(Task::Locomotion, TerrainChoice::Flat), model(), 1);
    e.reset(1);
    let zeros = vec![0.0f32; 16];
    let mut any_done = false;
    for _ in 0..150 {
        let out = e.step(&zeros);
        assert!(out.reward[0].is_finite());
        any_done |= out.terminated[0] || out.truncated[0];
    }
    assert!(!any_done, "standing robot must not terminate");
    let (pose, v, _) = e.base_state(0);
    assert!(
        (0.37..0.40).contains(&pose.translation.z),
        "height {}",
        pose.translation.z
    );
    assert!(v.length() < 0.05);
    // projected gravity (newest frame of term 3) is straight down; no noise in this config
    let obs = e.observations().0;
    let g = &obs[18 + 18 + 15..18 + 18 + 18];
    // MuJoCo stands at −1.97° pitch (g_x ≈ 0.034); allow up to 3°
    assert!(
        (g[2] + 1.0).abs() < 2e-3 && g[0].abs() < 0.05 && g[1].abs() < 0.02,
        "{g:?}"
    );
    // wm target: projected gravity last
    let wm = &e.step(&zeros).info.wm_target[..9];
    assert!((wm[8] + 1.0).abs() < 1e-3);
}

#[test]
fn a_reset_fills_every_history_frame() {
    let mut e = Go2wVecEnv::new(quiet(Task::Locomotion, TerrainChoice::Flat), model(), 1);
    e.reset(2);
    let obs = e.observations().0;
    let jpos = &obs[54..54 + 96];
    for f in 1..6 {
        assert_eq!(&jpos[..16], &jpos[16 * f..16 * (f + 1)]);
    }
}

fn rollout(threads: usize, seed: u64) -> Vec<u32> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let cfg = EnvConfig {
            terrain: TerrainChoice::Stage1,
            ..Default::default()
        };
        let mut e = Go2wVecEnv::new(cfg, model(), 6);
        e.reset(seed);
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        let mut bits = Vec::new();
        for _ in 0..40 {
            let a: Vec<f32> = (0..96).map(|_| rng.random_range(-1.0f32..1.0)).collect();
            let out = e.step(&a);
            bits.extend(out.obs.iter().step_by(7).map(|v| v.to_bits()));
            bits.extend(out.reward.iter().map(|v| v.to_bits()));
        }
        bits
    })
}

#[test]
fn bit_identical_across_runs_and_thread_counts() {
    let a = rollout(1, 5);
    assert_eq!(a, rollout(1, 5), "same seed, same thread count");
    assert_eq!(a, rollout(2, 5), "1 vs 2 threads");
    assert_ne!(a, rollout(1, 6), "another seed differs");
}

#[test]
fn non_finite_and_huge_actions_do_not_panic() {
    let mut e = Go2wVecEnv::new(
        EnvConfig {
            terrain: TerrainChoice::Flat,
            ..Default::default()
        },
        model(),
        2,
    );
    e.reset(3);
    let mut a = vec![f32::NAN; 32];
    a[16..].fill(1e30);
    for _ in 0..50 {
        let out = e.step(&a);
        assert!(out.obs.iter().all(|v| v.is_finite()));
        assert!(out.reward.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn config_errors_name_the_field() {
    let err = |text: &str, origin: &str| EnvConfig::from_toml_str(text, origin).unwrap_err().to_string();
    let e = err("[rewards]\ntrack_lin_vel = 1.0\n", "stage1.toml");
    assert!(e.contains("stage1.toml") && e.contains("rewards.track_lin_vel"), "{e}");
    let e = err("episode_secs = 3\n", "x.toml");
    assert!(e.contains("episode_secs"), "{e}");
    let e = err("decimation = 0\n", "x.toml");
    assert!(e.contains("decimation"), "{e}");
    let e = err("[randomization]\npush = true\n", "x.toml");
    assert!(e.contains("push"), "{e}");
    let e = err("leg_pd = \"explicit\"\n", "x.toml");
    assert!(e.contains("x.toml: leg_pd:") && e.contains("explicit_spring"), "{e}");
    let e = err("[payload]\nmass = \"heavy\"\n", "x.toml");
    assert!(e.contains("x.toml: payload.mass:"), "{e}");
    // the PD discretisation reads as written, and defaults to the explicit spring
    let c = EnvConfig::from_toml_str("leg_pd = \"implicit\"\n", "x.toml").unwrap();
    assert_eq!(c.physics().leg_pd, locowm_sim::LegPd::Implicit);
    assert_eq!(EnvConfig::default().physics().leg_pd, locowm_sim::LegPd::ExplicitSpring);
    let c = EnvConfig::from_toml_str("task = \"transport\"\n[rewards]\ntrack_gravity_exp = 2.0\n", "x.toml").unwrap();
    let w = c.reward_weights();
    assert!(w.iter().any(|(t, v)| t.name() == "track_gravity_exp" && *v == 2.0));
    assert!(
        w.iter().any(|(t, v)| t.name() == "base_height_l2" && *v == 0.0),
        "transport drops base height"
    );
}

/// 10⁵ random-action control steps with full randomisation, a quarter on each terrain (the
/// stage-1 grid, the evaluation lanes, the success track with payloads, the transport grid with
/// speed bumps): no non-finite state reaches an observation. Slow: LOCOWM_SLOW_TESTS=1.
#[test]
fn long_random_rollout_stays_finite() {
    if std::env::var("LOCOWM_SLOW_TESTS").as_deref() != Ok("1") {
        eprintln!("skipped: set LOCOWM_SLOW_TESTS=1");
        return;
    }
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
    for (terrain, payload) in [
        (TerrainChoice::Stage1, false),
        (TerrainChoice::EvalLanes, false),
        (TerrainChoice::SuccessTrack, true),
        (TerrainChoice::Transport, false),
    ] {
        let cfg = EnvConfig {
            terrain,
            payload: payload.then(locowm_sim::PayloadConfig::default),
            ..EnvConfig::default()
        };
        let mut e = Go2wVecEnv::new(cfg, model(), 20);
        e.reset(9);
        let mut resets = 0;
        for _ in 0..1250 {
            let a: Vec<f32> = (0..320).map(|_| rng.random_range(-3.0f32..3.0)).collect();
            let out = e.step(&a);
            assert!(
                out.obs.iter().chain(out.critic_obs).all(|v| v.is_finite()),
                "{terrain:?}"
            );
            resets += out.info.nonfinite_resets;
        }
        assert_eq!(resets, 0, "{terrain:?}: non-finite states were reset");
    }
}

/// A 400 N forward shove for 0.3 s at t = 1 s: enough to tip the payload.
fn shove() -> locowm_sim::PushEvent {
    locowm_sim::PushEvent {
        start_s: 1.0,
        duration_s: 0.3,
        force_n: 400.0,
        direction_deg: 0.0,
    }
}

fn with_payload() -> EnvConfig {
    EnvConfig {
        payload: Some(locowm_sim::PayloadConfig::default()),
        ..quiet(Task::Locomotion, TerrainChoice::Flat)
    }
}

#[test]
fn payload_rests_on_the_platform_while_standing() {
    let mut e = Go2wVecEnv::new(with_payload(), model(), 1);
    e.reset(4);
    let zeros = vec![0.0f32; 16];
    for _ in 0..100 {
        let out = e.step(&zeros);
        assert!(!out.info.payload_tipped[0] && !out.info.payload_dropped[0]);
    }
    let (base, _, _) = e.base_state(0);
    let p = e.payload_status(0).unwrap();
    let above = p.pose.translation.z - base.translation.z;
    assert!(
        (above - (locowm_sim::PLATFORM_TOP_Z + 0.08)).abs() < 0.01,
        "payload centre {above} m above the base"
    );
    let fz: f32 = e.wheel_forces(0).iter().map(|f| f.z).sum();
    let mg = (19.806 + 0.5) * 9.81;
    assert!(
        (fz - mg).abs() < 0.03 * mg,
        "wheels carry robot and payload: {fz} vs {mg}"
    );
}

#[test]
fn a_scripted_push_moves_the_base_and_can_tip_the_payload() {
    let mut e = Go2wVecEnv::new(with_payload(), model(), 2);
    // env 0: 100 N to the robot's left for 0.1 s at t = 1 s; env 1: a violent shove
    e.set_push(
        0,
        Some(locowm_sim::PushEvent {
            start_s: 1.0,
            duration_s: 0.1,
            force_n: 100.0,
            direction_deg: 90.0,
        }),
    );
    e.set_push(1, Some(shove()));
    e.reset(5);
    let zeros = vec![0.0f32; 32];
    let (mut peak_vy, mut tipped) = (0.0f32, false);
    for _ in 0..100 {
        let out = e.step(&zeros);
        tipped |= out.info.payload_tipped[1];
        peak_vy = peak_vy.max(e.base_state(0).1.y);
    }
    assert!(peak_vy > 0.2, "the push to the left had no effect: {peak_vy}");
    assert!(tipped, "a 400 N, 0.3 s shove should tip the payload");
}

/// Training draws a startup variation per robot within the reference ranges, the same ones
/// again for the same seed, other ones for another seed; evaluation keeps the nominal robot.
#[test]
fn startup_randomisation_is_per_robot_and_seeded() {
    let cfg = EnvConfig {
        terrain: TerrainChoice::Flat,
        ..Default::default()
    };
    let mut e = Go2wVecEnv::new(cfg, model(), 4);
    e.reset(7);
    let first: Vec<_> = (0..4).map(|i| e.physical(i).0.clone()).collect();
    for (i, v) in first.iter().enumerate() {
        let mass = e.physical(i).1;
        assert!((mass - 19.806 - v.base_mass_delta).abs() < 1e-3, "{mass} {v:?}");
        assert!((-1.0..2.0).contains(&v.base_mass_delta));
        assert!(v.base_com_offset.iter().all(|c| c.abs() <= 0.05));
        assert!(v.inertia_scale.iter().flatten().all(|s| (0.5..1.5).contains(s)));
        assert!((0.4..2.0).contains(&v.wheel_friction) && (0.0..0.5).contains(&v.wheel_restitution));
    }
    assert_ne!(first[0], first[1], "robots differ");
    e.reset(7);
    assert_eq!(first[2], *e.physical(2).0, "same seed, same robot");
    e.reset(8);
    assert_ne!(first[2], *e.physical(2).0);
    for _ in 0..50 {
        assert!(e.step(&[0.1; 64]).reward.iter().all(|r| r.is_finite()));
    }
    let mut q = Go2wVecEnv::new(
        EnvConfig {
            randomization: Randomization::eval(),
            ..quiet(Task::Transport, TerrainChoice::Flat)
        },
        model(),
        2,
    );
    q.reset(7);
    assert!((q.physical(1).1 - 19.806).abs() < 1e-3 && q.physical(1).0.inertia_scale.is_empty());
}

/// `[payload.randomize]` draws size, mass and friction per episode within its ranges; a bad
/// range is a load error naming the field.
#[test]
fn payload_randomisation_draws_within_ranges() {
    let text = r#"
terrain = "flat"
task = "transport"
random_initial_episode_length = false
[randomization]
reset_yaw = false
reset_velocity = false
reset_joint_scale = false
external_wrench = false
actuator_gains = false
pushes = false
actuator_delay = false
observation_noise = false
base_mass = false
base_com = false
body_inertia = false
wheel_material = false
[payload]
mass = 0.5
[payload.randomize]
radius = [0.025, 0.04]
mass = [0.2, 1.0]
"#;
    let cfg = EnvConfig::from_toml_str(text, "p.toml").unwrap();
    let mut e = Go2wVecEnv::new(cfg, model(), 3);
    e.reset(3);
    let mut radii = Vec::new();
    for round in 0..2 {
        for i in 0..3 {
            let p = e.payload_config(i).unwrap();
            assert!(
                (0.025..0.04).contains(&p.radius) && (0.2..1.0).contains(&p.mass),
                "{p:?}"
            );
            assert_eq!((p.height, p.friction), (0.16, 1.0), "fixed fields stay");
            radii.push(p.radius);
        }
        if round == 0 {
            e.reset(4);
        }
    }
    assert!(radii.windows(2).all(|w| w[0] != w[1]), "{radii:?}");
    for _ in 0..25 {
        e.step(&[0.0; 48]);
    }
    let s = e.payload_status(0).unwrap();
    assert!(!s.tipped, "a drawn payload rests on the platform");
    let bad = text.replace("[0.2, 1.0]", "[1.0, 0.2]");
    let err = EnvConfig::from_toml_str(&bad, "p.toml").unwrap_err().to_string();
    assert!(
        err.contains("p.toml") && err.contains("payload.randomize.mass"),
        "{err}"
    );
    let err = EnvConfig::from_toml_str(&text.replace("radius =", "radios ="), "p.toml")
        .unwrap_err()
        .to_string();
    assert!(err.contains("radios"), "{err}");
}

/// Issue 19, item 10: assets are found from the current directory (or `LOCOWM_ROOT`), not
/// only through the path the binary was compiled at, and the source is named.
#[test]
fn issue_19_assets_resolve_at_run_time() {
    let (root, how) = locowm_sim::workspace_root();
    assert!(root.join("assets/go2w.urdf").is_file(), "{}", root.display());
    if std::env::var_os("LOCOWM_ROOT").is_none() {
        // cargo runs tests in the crate's folder, below the workspace root
        assert_eq!(how, "the current directory");
        assert_eq!(
            root.canonicalize().unwrap(),
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../..")
                .canonicalize()
                .unwrap()
        );
    }
    assert_eq!(locowm_sim::default_urdf(), root.join("assets/go2w.urdf"));
}

/// Issue 19, item 1: `Go2wVecEnv::snapshot` mid-episode (full randomisation, pushes, the
/// rough Stage-1 grid with its curriculum, a payload), through an encoding, restored into a
/// freshly built environment, continues bit for bit — observations, rewards, terminations and
/// finished episodes over a few hundred steps with resets in them. A state that does not fit
/// (another robot count, another configuration, a torn history) is refused, naming it.
#[test]
fn issue_19_vec_env_snapshot_restore_is_bit_identical() {
    let cfg = EnvConfig {
        terrain: TerrainChoice::Stage1,
        payload: Some(locowm_sim::PayloadConfig::default()),
        episode_s: 2.0,
        ..Default::default()
    };
    let mut a = Go2wVecEnv::new(cfg.clone(), model(), 3);
    a.reset(11);
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
    let mut act = move || -> Vec<f32> { (0..48).map(|_| rng.random_range(-1.0f32..1.0)).collect() };
    for _ in 0..70 {
        a.step(&act());
    }
    let json = serde_json::to_string(&a.snapshot()).unwrap();
    let mut b = Go2wVecEnv::new(cfg.clone(), model(), 3);
    b.reset(999); // everything must come from the state
    b.restore(serde_json::from_str(&json).unwrap()).unwrap();
    assert_eq!(a.observations().0, b.observations().0);
    let mut finished = 0;
    for k in 0..300 {
        let actions = act();
        let bits = |e: &mut Go2wVecEnv| {
            let out = e.step(&actions);
            let mut v: Vec<u32> = out
                .obs
                .iter()
                .chain(out.critic_obs)
                .chain(out.reward)
                .map(|x| x.to_bits())
                .collect();
            v.extend(out.terminated.iter().chain(out.truncated).map(|&t| u32::from(t)));
            v.extend(out.info.finished.iter().flat_map(|f| f.term_sums.map(f32::to_bits)));
            (v, out.info.finished.len())
        };
        let (va, n) = bits(&mut a);
        assert!(va == bits(&mut b).0, "step {k} after the restore differs");
        finished += n;
    }
    assert!(finished >= 3, "no episode ended in the comparison ({finished})");
    let state = a.snapshot();
    assert_eq!(state.num_envs(), 3);
    let e = Go2wVecEnv::new(cfg.clone(), model(), 2)
        .restore(state.clone())
        .unwrap_err()
        .to_string();
    assert!(e.contains("simulator state") && e.contains("3 robots"), "{e}");
    let other = EnvConfig {
        terrain: TerrainChoice::Flat,
        ..cfg.clone()
    };
    let e = Go2wVecEnv::new(other, model(), 3)
        .restore(state)
        .unwrap_err()
        .to_string();
    assert!(e.contains("env.terrain"), "{e}");
    // a history of the wrong width, as a hand-edited or truncated file would carry
    // (edited as text: a serde_json::Value would round the 128-bit random state)
    let at = json.match_indices("\"pobs\":[").nth(1).unwrap().0 + "\"pobs\":[".len();
    let comma = at + json[at..].find(',').unwrap();
    let torn = format!("{}{}", &json[..at], &json[comma + 1..]);
    let torn: locowm_sim::VecEnvState = serde_json::from_str(&torn).unwrap();
    let e = Go2wVecEnv::new(cfg, model(), 3).restore(torn).unwrap_err().to_string();
    assert!(e.contains("environment 1") && e.contains("policy observation"), "{e}");
}

/// An open-loop wheel-speed step from rest, as `scenarios/wheel-step-6.toml` scripts it: stand
/// 3 s at the default pose (the drop has settled by about 2 s in both engines), then the wheels
/// to `speed` rad/s through the 15 Hz filter, run to 6 s. Returns the pitch just before the step,
/// the most nose-up pitch after it, and the pitch at 5 s, degrees (negative: nose up, as
/// `bench/python/mujoco_stand.py` prints it).
fn wheel_step_from_rest(cfg: EnvConfig, speed: f32) -> (f32, f32, f32) {
    let mut e = Go2wVecEnv::new(EnvConfig { episode_s: 10.0, ..cfg }, model(), 1);
    e.reset(0);
    let (mut pre, mut peak, mut at5) = (0.0f32, 0.0f32, 0.0f32);
    for k in 1..=300usize {
        let mut a = [0.0f32; 16];
        if k > 150 {
            a[12..].fill(speed / 10.0); // the 10 rad/s wheel action scale
        }
        e.step(&a);
        let (pose, _, _) = e.base_state(0);
        let (_, pitch, _) = pose.rotation.to_euler(rapier3d::glamx::EulerRot::ZYX);
        let pitch = pitch.to_degrees();
        assert!(pitch.is_finite());
        if k == 150 {
            pre = pitch;
        } else if k > 150 {
            peak = peak.min(pitch);
        }
        if k == 250 {
            at5 = pitch;
        }
    }
    (pre, peak, at5)
}

/// Issue 22: the wheel-speed step against MuJoCo 4 on the same scene, URDF, gains and filter,
/// from rest (`python bench/python/mujoco_stand.py assets/go2w.urdf 6 0 <speed> [--payload]
/// --every 0.02 --step-at 3`), at both steppings; the 5 ms one is the default.
///
/// - A moderate step, 6 rad/s (0.52 m/s in 0.1 s): MuJoCo's nose rises 7.17° from its settled
///   −1.82° without the payload and 8.39° from −2.22° with it. Ours must rise within 12 % of
///   that. With the legs' implicit PD (`LegPd::Implicit`, before session 33) ours rose 0.90× and
///   0.87× as far; with the explicit spring 0.94× and 0.94×.
/// - A hard step, 10 rad/s, with the payload: MuJoCo rears onto its rear wheels and stays there,
///   −29.5° at 5 s. Ours must be within 4° of it at 5 s.
///
/// Known gap (docs/results.md, "Session 33: the wheel step from rest"): the speed from which the
/// robot stays reared is about 1 rad/s higher in ours. Without the payload MuJoCo stays reared
/// from 9 rad/s and ours from 10; with it MuJoCo from 8 and ours from 9. So the no-payload
/// 10 rad/s step sits next to ours' threshold and is printed, not asserted. The splay of the rear
/// hips in the reared state (session 32's hip sample) is a slow divergence whose onset moves with
/// the rounding, so it is not checked.
#[test]
fn issue_22_the_wheel_step_from_rest_agrees_with_mujoco_at_both_steppings() {
    for (name, plain, payload) in [
        ("4 x 5 ms", quiet(Task::Locomotion, TerrainChoice::Flat), with_payload()),
        (
            "2 x 10 ms",
            quiet(Task::Locomotion, TerrainChoice::Flat).coarse_stepping(),
            with_payload().coarse_stepping(),
        ),
    ] {
        for (scene, cfg, mujoco_rise) in [
            ("no payload", plain.clone(), 7.17f32),
            ("payload", payload.clone(), 8.39),
        ] {
            let (pre, peak, _) = wheel_step_from_rest(cfg, 6.0);
            let rise = pre - peak;
            eprintln!(
                "{name}, {scene}, 6 rad/s: pitch {pre:.2}° before, peak {peak:.2}°, rise {rise:.2}° (MuJoCo {mujoco_rise})"
            );
            assert!(
                (rise / mujoco_rise - 1.0).abs() < 0.12,
                "{name}, {scene}: the nose rose {rise}° at 6 rad/s, MuJoCo {mujoco_rise}°"
            );
            assert!(pre.abs() < 4.0, "{name}, {scene}: not at rest before the step ({pre}°)");
        }
        let (_, peak, at5) = wheel_step_from_rest(payload, 10.0);
        eprintln!("{name}, payload, 10 rad/s: peak {peak:.2}°, {at5:.2}° at 5 s (MuJoCo −29.5°)");
        assert!(
            (at5 + 29.5).abs() < 4.0,
            "{name}: pitch {at5}° at 5 s, MuJoCo −29.5° (reared)"
        );
        let (_, peak, at5) = wheel_step_from_rest(plain, 10.0);
        eprintln!("{name}, no payload, 10 rad/s: peak {peak:.2}°, {at5:.2}° at 5 s (MuJoCo −29.1°; not asserted)");
    }
}

/// Issue 22: the coarse option keeps the payload on the platform standing and still tips it
/// under a 400 N shove; a physics step that does not make the 50 Hz control period is refused.
#[test]
fn issue_22_coarse_stepping_keeps_the_payload_checks() {
    let cfg = with_payload().coarse_stepping();
    assert_eq!(cfg.validate("x.toml").map_err(|e| e.to_string()), Ok(()));
    assert_eq!(cfg.actuator_delay_choices(), 2, "0 or 10 ms");
    assert_eq!(EnvConfig::default().actuator_delay_choices(), 4, "0–15 ms");
    let mut e = Go2wVecEnv::new(cfg, model(), 2);
    e.set_push(1, Some(shove()));
    e.reset(5);
    let mut tipped = [false; 2];
    for _ in 0..100 {
        let out = e.step(&[0.0f32; 32]);
        for (t, now) in tipped.iter_mut().zip(out.info.payload_tipped.iter()) {
            *t |= *now;
        }
    }
    assert_eq!(tipped, [false, true], "standing keeps it, the shove tips it");
    let e = EnvConfig::from_toml_str("physics_dt = 0.01\n", "x.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("x.toml") && e.contains("decimation") && e.contains("0.02"),
        "{e}"
    );
}

/// The curriculum state starts where training starts (transport: command level 0.1 on vx and
/// ωz, 1 on vy which has none; every robot on row 0), and `set_curriculum_top` puts every robot
/// at the full command ranges and on a random row of the transport grid, which the next reset
/// uses: commands drawn then exceed level 0.1's |vx| ≤ 0.1 m/s (read after the 50-step zero
/// start; bang-bang commands ignore the levels), and robots spawn on harder rows (further along +x, where rows are laid).
#[test]
fn curriculum_state_and_its_top() {
    let cfg = quiet(Task::Transport, TerrainChoice::Transport);
    let mut e = Go2wVecEnv::new(cfg, model(), 40);
    e.reset(3);
    let c = e.curriculum();
    assert_eq!(
        (c.command_level, c.terrain_row, c.terrain_rows),
        ([0.1, 1.0, 0.1], 0.0, 10)
    );
    let row0_x: Vec<f32> = (0..40).map(|i| e.origin(i)[0]).collect();
    // the command is held at zero for the first 50 steps of an episode
    let zeros = vec![0.0f32; 40 * 16];
    for _ in 0..51 {
        e.step(&zeros);
    }
    // level 0.1 draws |vx| ≤ 0.1; only bang-bang commands (5 %, which ignore the levels) and
    // none else go beyond
    let beyond = (0..40).filter(|&i| e.command(i)[0].abs() > 0.1 + 1e-6).count();
    assert!(beyond <= 6, "{beyond} of 40 commands beyond level 0.1's range");
    e.set_curriculum_top(3);
    e.reset(3);
    let c = e.curriculum();
    assert_eq!(c.command_level, [1.0, 1.0, 1.0]);
    for _ in 0..51 {
        e.step(&zeros);
    }
    // 40 uniform draws from 0..10: the mean is 4.5 ± 0.45 (one sd); far outside means no draw
    assert!((2.5..6.5).contains(&c.terrain_row), "{c:?}");
    let fast = (0..40).filter(|&i| e.command(i)[0].abs() > 0.2).count();
    eprintln!("beyond 0.1 at the start: {beyond}; beyond 0.2 at the top: {fast}");
    assert!(
        fast >= 10,
        "only {fast} of 40 commands above 0.2 m/s at the full ranges"
    );
    let moved = (0..40).filter(|&i| e.origin(i)[0] > row0_x[i] + 1.0).count();
    assert!(moved >= 20, "only {moved} of 40 robots spawn on a harder row");
    // the same seed gives the same rows
    let mut f = Go2wVecEnv::new(quiet(Task::Transport, TerrainChoice::Transport), model(), 40);
    f.set_curriculum_top(3);
    f.reset(3);
    assert_eq!(
        (0..40).map(|i| f.origin(i)).collect::<Vec<_>>(),
        (0..40).map(|i| e.origin(i)).collect::<Vec<_>>()
    );
}

/// The terrain curriculum's demotion reads the *active* command at the episode's end
/// (reference §8.5): an episode that ends inside the first second's zero start (here a 0.8-s
/// episode) demotes nobody, however fast its sampled command; one that ends after it (1.6 s)
/// demotes the robots that stood still under a moving command. Robots stand still (zero
/// actions), so nobody is promoted.
#[test]
fn terrain_demotion_reads_the_active_command() {
    let run = |episode_s: f32, steps: usize| {
        let mut cfg = quiet(Task::Transport, TerrainChoice::Transport);
        cfg.episode_s = episode_s;
        let mut e = Go2wVecEnv::new(cfg, model(), 40);
        e.set_curriculum_top(3);
        e.reset(3);
        let before: Vec<f32> = (0..40).map(|i| e.origin(i)[0]).collect();
        let zeros = vec![0.0f32; 40 * 16];
        let mut moving = [false; 40];
        for _ in 0..steps {
            for (i, m) in moving.iter_mut().enumerate() {
                let c = e.command(i);
                *m |= c[0].hypot(c[1]) > 0.05;
            }
            e.step(&zeros);
        }
        let demoted = (0..40).filter(|&i| e.origin(i)[0] < before[i] - 1.0).count();
        let promoted = (0..40).filter(|&i| e.origin(i)[0] > before[i] + 1.0).count();
        // robots that had a moving command and a lower row to go to
        let lowest = before.iter().copied().fold(f32::INFINITY, f32::min);
        let candidates = (0..40).filter(|&i| moving[i] && before[i] > lowest + 1.0).count();
        (demoted, promoted, candidates)
    };
    let (d, p, _) = run(0.8, 45);
    assert_eq!((d, p), (0, 0), "an episode inside the zero start demotes nobody");
    let (d, p, c) = run(1.6, 85);
    eprintln!("1.6-s episodes: {d} demoted of {c} moving-command robots above the bottom row");
    assert_eq!(p, 0);
    assert!(c >= 10 && d >= c / 2, "{d} demoted of {c}");
}
