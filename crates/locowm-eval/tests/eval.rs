//! Evaluation protocols end to end (smoke, 1 trial per condition), table snapshots and
//! checkpoint rejection.

use std::path::{Path, PathBuf};

use locowm_adapter::Controller;
use locowm_eval::checkpoint::{Manifest, Verify, load_controller};
use locowm_eval::protocol::{
    EvalError, EvalOptions, LevelingTrial, SuccessOutcome, SuccessTrial, run_flat, run_leveling, run_success,
};
use locowm_eval::report::{
    MethodTrials, Report, Suite, leveling_csv, leveling_latex, leveling_markdown, leveling_rows, success_csv,
    success_latex, success_markdown,
};
use locowm_nn::{Mlp, MlpConfig, Rng, SeedableRng};
use locowm_sim::{RobotModel, default_urdf};

/// Holds the default pose with the wheels still: a controller whose outcome is known.
struct Stand;

impl Controller for Stand {
    fn obs_dim(&self) -> usize {
        262
    }
    fn action_dim(&self) -> usize {
        16
    }
    fn act(&mut self, _obs: &[f32], _batch: usize, actions: &mut [f32]) {
        actions.fill(0.0);
    }
}

fn one_trial() -> EvalOptions {
    EvalOptions {
        trials: 1,
        ..EvalOptions::default()
    }
}

/// A robot that stands still meets known answers. On the bump lanes and the Perlin lanes
/// from tier 50 % a feature lies under its scan from the start, so every trial is valid
/// and its tracking error is the whole 1 m/s command. The slope ridge starts 1 m ahead,
/// beyond the 0.8 m scan, and Perlin at 25 % has less than 1.5 cm of relief under it, so
/// those have no gated step. Straddling the bridge edge it rolls over onto its low side
/// within about a second: MuJoCo does the same (`bench/python/mujoco_stand.py assets/go2w.urdf
/// 1.2 0.0625`: roll 90° at 1.0 s), so the payload is lost there. On the 100 % bump tier the
/// robot lands across a 0.2 m block, and whether the payload stays depends on the legs' damping:
/// it stayed with the implicit PD's extra K_p·h and tips at 0.84 s with session 33's explicit
/// spring (`LegPd`). No reference engine has been run on that landing, so there only a
/// consistent report is asserted.
#[test]
fn leveling_smoke_with_a_standing_robot() {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let mut calls = 0;
    let trials = run_leveling(&mut Stand, model, &one_trial(), &mut |_, _| calls += 1).unwrap();
    assert_eq!(calls, 900, "ramp 2.5 s + settle 0.5 s + 15 s at 50 Hz");
    assert_eq!(trials.len(), 16);
    for t in &trials {
        let c = t.condition;
        if c < 4 || c == 8 {
            assert_eq!(t.gated_steps, 0, "{t:?}");
            assert!(t.e_track.is_nan() && t.slide_m.is_nan());
        } else {
            assert_eq!(t.gated_steps, 750, "{t:?}");
            assert!((t.e_track - 1.0).abs() < 0.02, "standing still: e_track = 1 m/s, {t:?}");
        }
        if c >= 12 {
            assert!(
                t.roll_deg[1] > 80.0 && !t.success && t.fell,
                "rolls over on the bridge: {t:?}"
            );
            assert!(t.tipped_at_s < 2.0, "within the first seconds: {t:?}");
        } else {
            if c == 7 {
                assert!(!t.fell && t.success == t.tipped_at_s.is_nan(), "{t:?}");
            } else {
                assert!(t.success && !t.fell && t.tipped_at_s.is_nan(), "{t:?}");
            }
            if t.gated_steps > 0 {
                assert!(t.pitch_deg[1] < 3.0 && t.roll_deg[1] < 3.0, "{t:?}");
                assert!(t.az[1] < 1.0 && t.vz[1] < 0.05, "{t:?}");
                // no slide is measured once the payload has tipped
                assert!(
                    if t.success {
                        t.slide_m < 0.01
                    } else {
                        t.slide_m.is_nan()
                    },
                    "{t:?}"
                );
            }
        }
    }
    let report = Report {
        suite: Suite::Terrain,
        options: one_trial(),
        wall_s: 0.0,
        methods: vec![MethodTrials {
            label: "Stand".into(),
            checkpoint: "-".into(),
            trials,
        }],
    };
    let (rows, cond) = leveling_rows(&report);
    assert_eq!((rows.len(), cond.len()), (4, 16));
    assert_eq!(rows[0].terrain, "Slope");
    assert_eq!(rows[0].valid, 0);
    assert_eq!((rows[1].terrain.as_str(), rows[1].valid), ("Bump", 4));
    assert_eq!((rows[2].terrain.as_str(), rows[2].success_pct), ("Bridge", 0.0));
}

/// On flat ground every step after the settle is measured; standing still, the error is
/// the whole command, the stance is within MuJoCo's 2° and the payload stays.
#[test]
fn flat_drive_with_a_standing_robot() {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let opts = EvalOptions {
        trials: 2,
        ..EvalOptions::default()
    };
    let trials = run_flat(&mut Stand, model, &opts, &mut |_, _| {}).unwrap();
    assert_eq!(trials.len(), 2);
    for t in &trials {
        assert_eq!((t.condition, t.gated_steps), (0, 750), "{t:?}");
        assert!(
            (t.e_track - 1.0).abs() < 0.01 && t.pitch_deg[1] < 3.0 && t.success && !t.fell,
            "{t:?}"
        );
    }
}

/// Standing still never reaches 5 m: every trial times out, nothing drops.
#[test]
fn success_smoke_with_a_standing_robot() {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let trials = run_success(&mut Stand, model, &one_trial(), &mut |_, _| {}).unwrap();
    assert_eq!(trials.len(), 16);
    for t in &trials {
        assert_eq!(t.outcome, SuccessOutcome::Timeout, "{t:?}");
        assert_eq!(t.ramp_drops, 0);
        assert!(t.distance_m.abs() < 0.2, "{t:?}");
        assert!(t.entry_lateral_m.is_nan(), "never in the feature band: {t:?}");
    }
}

/// Legs held at q0; each side's wheel-speed action is its gain times the observed v_x command
/// (1.0 ≈ 10 rad/s at 1 m/s), so the wheels follow the protocol's ramp and the payload stays on.
struct Roll {
    right: f32,
    left: f32,
}

impl Controller for Roll {
    fn obs_dim(&self) -> usize {
        262
    }
    fn action_dim(&self) -> usize {
        16
    }
    fn act(&mut self, obs: &[f32], _batch: usize, actions: &mut [f32]) {
        use locowm_spec::obs::{COMMAND, frame};
        let vx = frame(COMMAND, 3, locowm_spec::HISTORY - 1);
        for (a, o) in actions.chunks_mut(16).zip(obs.chunks(262)) {
            a.fill(0.0);
            let (r, l) = (self.right * o[vx], self.left * o[vx]);
            // JOINTS order: the wheels FR, FL, RR, RL last
            a[12..16].copy_from_slice(&[r, l, r, l]);
        }
    }
}

/// The success track's lane measure: rolling straight, the base reaches the feature band within
/// a few cm of its spawn line; veering slowly (the left wheels at 0.65 of the straight drive's speed, the right at 0.35; the
/// four stiff wheels skid, so it takes this much) it arrives
/// past `OFF_LANE_M` and the trial is off its lane. Rough 25 % (condition 8).
#[test]
fn success_track_measures_straying_from_the_lane() {
    use locowm_eval::protocol::OFF_LANE_M;
    let model = RobotModel::load(&default_urdf()).unwrap();
    let straight = run_success(
        &mut Roll { right: 1.0, left: 1.0 },
        model.clone(),
        &one_trial(),
        &mut |_, _| {},
    )
    .unwrap();
    let t = &straight[8];
    assert_eq!(t.condition, 8);
    assert!(t.entry_lateral_m < 0.3 * OFF_LANE_M && !t.off_lane(), "{t:?}");
    let veer = run_success(
        &mut Roll {
            right: 0.35,
            left: 0.65,
        },
        model,
        &one_trial(),
        &mut |_, _| {},
    )
    .unwrap();
    let t = &veer[8];
    assert!(t.entry_lateral_m > OFF_LANE_M && t.off_lane(), "{t:?}");
}

/// The leveling drive's lane measure, on flat ground where every step after the settle is
/// measured: rolling straight, the base keeps to its spawn line for most of the window; veering as
/// in the success-track test, it leaves it and most measured steps are off the lane. (On the
/// evaluation lanes a stiff-legged roll wanders: the bumps and the Perlin tiles turn it, and the
/// bridge pushes it off the edge, as every controller's trace there shows.)
#[test]
fn leveling_drive_measures_straying_from_the_lane() {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let opts = one_trial();
    let straight = run_flat(
        &mut Roll { right: 1.0, left: 1.0 },
        model.clone(),
        &opts,
        &mut |_, _| {},
    )
    .unwrap();
    let t = &straight[0];
    // it holds its line within 0.14 m for most of the window, not all of it: a heading error of
    // 0.5° is 0.14 m over the 16 m it drives, and the stiff roll's heading moves with the
    // physics' rounding (627 of 750 steps with rapier's dense LU, 556 with the tree-sparse mass
    // solver of session 32), so the bound is "most", not a figure
    assert!(t.gated_steps == 750 && t.on_lane_fraction().unwrap() > 0.5, "{t:?}");
    let veer = run_flat(
        &mut Roll {
            right: 0.35,
            left: 0.65,
        },
        model,
        &opts,
        &mut |_, _| {},
    )
    .unwrap();
    let t = &veer[0];
    // 110 of 750 on the lane when the bounds were set
    assert!(t.gated_steps == 750 && t.on_lane_fraction().unwrap() < 0.25, "{t:?}");
}

#[test]
fn mismatched_controllers_are_rejected() {
    struct Wrong;
    impl Controller for Wrong {
        fn obs_dim(&self) -> usize {
            10
        }
        fn action_dim(&self) -> usize {
            16
        }
        fn act(&mut self, _: &[f32], _: usize, _: &mut [f32]) {}
    }
    let model = RobotModel::load(&default_urdf()).unwrap();
    let e = run_leveling(&mut Wrong, model.clone(), &one_trial(), &mut |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("expected 262→16"), "{e}");
    // issue 19, item 8: an absurd trial count is refused before anything is allocated
    let many = EvalOptions {
        trials: 100_000_000,
        ..one_trial()
    };
    let e = run_success(&mut Stand, model.clone(), &many, &mut |_, _| {}).unwrap_err();
    assert_eq!(e, EvalError::Trials(100_000_000));
    let nan = EvalOptions {
        speed: f32::NAN,
        ..one_trial()
    };
    let e = run_flat(&mut Stand, model.clone(), &nan, &mut |_, _| {}).unwrap_err();
    assert!(e.to_string().contains("speed"), "{e}");
    // issue 19, item 4: a controller that emits NaN gets no table, not a pass
    struct Nan;
    impl Controller for Nan {
        fn obs_dim(&self) -> usize {
            262
        }
        fn action_dim(&self) -> usize {
            16
        }
        fn act(&mut self, _: &[f32], batch: usize, actions: &mut [f32]) {
            actions[..batch * 16].fill(0.0);
            actions[batch * 16 - 3] = f32::NAN;
        }
    }
    let e = run_success(&mut Nan, model, &one_trial(), &mut |_, _| {}).unwrap_err();
    assert!(
        matches!(e, EvalError::NonFiniteAction { trial: 15, step: 0, .. }),
        "{e}"
    );
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("locowm-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn checkpoint_directories_are_checked() {
    let load = |d: &Path| load_controller(d, Verify::Manifest);
    let e = load(Path::new("/nonexistent/ckpt")).unwrap_err().to_string();
    assert!(
        e.contains("/nonexistent/ckpt") && e.contains("actor.safetensors"),
        "{e}"
    );

    // issue 19, item 5: no manifest is an error unless verification is skipped on purpose
    let d = tmp("ckpt");
    let e = load(&d).unwrap_err().to_string();
    assert!(e.contains("manifest.json") && e.contains("--no-verify"), "{e}");
    let e = load_controller(&d, Verify::Skip).unwrap_err().to_string();
    assert!(e.contains("actor.safetensors") && e.contains("missing"), "{e}");

    let mut rng = Rng::seed_from_u64(0);
    Mlp::new(&MlpConfig::new(&[10, 8, 16]), &mut rng)
        .save(&d.join("actor.safetensors"))
        .unwrap();
    let e = load_controller(&d, Verify::Skip).unwrap_err().to_string();
    assert!(e.contains("expected a 262→16 network, found 10→16"), "{e}");

    Mlp::new(&MlpConfig::new(&[262, 8, 16]), &mut rng)
        .save(&d.join("actor.safetensors"))
        .unwrap();
    assert_eq!(load_controller(&d, Verify::Skip).unwrap().label, "Base Policy");
    // the manifest written by its one writer verifies
    let mut m = Manifest {
        method: Some("Mine".into()),
        ..Manifest::default()
    };
    m.write(&d, &["actor.safetensors"]).unwrap();
    assert_eq!(load(&d).unwrap().label, "Mine");
    assert_eq!(Manifest::read(&d).unwrap(), m);
    std::fs::write(
        d.join("manifest.json"),
        r#"{"method": "Mine", "sha256": {"actor.safetensors": "00ff"}}"#,
    )
    .unwrap();
    let e = load(&d).unwrap_err().to_string();
    assert!(e.contains("sha256") && e.contains("expected 00ff"), "{e}");
    std::fs::write(d.join("manifest.json"), r#"{"method": 3, "sha256": {}}"#).unwrap();
    let e = load(&d).unwrap_err().to_string();
    assert!(e.contains("manifest.json: json: method: invalid type"), "{e}");
    // a file the manifest does not vouch for is refused
    std::fs::write(d.join("manifest.json"), r#"{"method": "Mine", "sha256": {}}"#).unwrap();
    let e = load(&d).unwrap_err().to_string();
    assert!(
        e.contains("sha256.actor.safetensors") && e.contains("not recorded"),
        "{e}"
    );
    std::fs::write(d.join("manifest.json"), r#"{"sha256": {}, "metod": "x"}"#).unwrap();
    let e = load(&d).unwrap_err().to_string();
    assert!(e.contains("unknown field") && e.contains("metod"), "{e}");
    std::fs::write(d.join("manifest.json"), "{").unwrap();
    let e = load(&d).unwrap_err().to_string();
    assert!(e.contains("manifest.json: json"), "{e}");
}

/// The committed Stage-1 checkpoint loads through the typed manifest and verifies.
#[test]
fn the_committed_stage1_checkpoint_verifies() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/checkpoints/stage1");
    let m = Manifest::read(&dir).unwrap();
    m.verify_all(&dir).unwrap();
    assert_eq!(m.iteration, Some(350));
    assert!(m.selection.is_some() && m.world_model_polish.is_some());
    assert_eq!(load_controller(&dir, Verify::Manifest).unwrap().label, "Base Policy");
}

/// Synthetic trials whose every value is known, for the table snapshots.
fn synthetic() -> (Report<LevelingTrial>, Report<SuccessTrial>) {
    let lev = |label: &str, scale: f32| MethodTrials {
        label: label.into(),
        checkpoint: format!("ckpt/{label}"),
        trials: (0..32)
            .map(|k| {
                let c = k % 16;
                let v = scale * (1.0 + c as f32 + 0.5 * (k / 16) as f32);
                LevelingTrial {
                    condition: c,
                    gated_steps: if c == 0 && label == "B" { 0 } else { 100 },
                    pitch_deg: [v, 2.0 * v, 0.5 * v],
                    roll_deg: [v / 2.0, v, v / 4.0],
                    az: [v / 10.0, v / 5.0],
                    vz: [v / 100.0, v / 50.0],
                    e_track: 0.1 * scale,
                    e_track_mean: -0.05 * scale,
                    slide_m: 0.0,
                    success: k % 3 != 0,
                    tipped_at_s: f32::NAN,
                    fell: false,
                    off_lane_steps: if label == "B" && c == 13 {
                        None
                    } else if k % 4 == 3 {
                        Some(40)
                    } else {
                        Some(0)
                    },
                }
            })
            .collect(),
    };
    let outcomes = [
        SuccessOutcome::Success,
        SuccessOutcome::Drop,
        SuccessOutcome::Success,
        SuccessOutcome::Timeout,
        SuccessOutcome::Uncounted,
    ];
    let suc = |label: &str, shift: usize| MethodTrials {
        label: label.into(),
        checkpoint: format!("ckpt/{label}"),
        trials: (0..32)
            .map(|k| SuccessTrial {
                condition: k % 16,
                outcome: outcomes[(k + shift) % 5],
                ramp_drops: (k % 2) as u32,
                distance_m: 5.5,
                fell: false,
                entry_lateral_m: if k % 4 == 3 { 0.3 } else { 0.05 },
            })
            .collect(),
    };
    let opts = EvalOptions {
        trials: 2,
        ..EvalOptions::default()
    };
    (
        Report {
            suite: Suite::Terrain,
            options: opts.clone(),
            wall_s: 1.0,
            methods: vec![lev("A", 1.0), lev("B", 0.5), lev("C_&", 2.0)],
        },
        Report {
            suite: Suite::Success,
            options: opts,
            wall_s: 1.0,
            methods: vec![suc("A", 0), suc("B", 1)],
        },
    )
}

fn snapshot(name: &str, got: &str) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots").join(name);
    if std::env::var_os("LOCOWM_UPDATE_SNAPSHOTS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, got).unwrap();
        return;
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; run with LOCOWM_UPDATE_SNAPSHOTS=1 to create it",
            path.display()
        )
    });
    assert_eq!(
        got,
        want,
        "{} differs; LOCOWM_UPDATE_SNAPSHOTS=1 rewrites it",
        path.display()
    );
}

#[test]
fn table_snapshots() {
    let (lev, suc) = synthetic();
    snapshot("leveling.md", &leveling_markdown(&lev));
    snapshot("leveling.tex", &leveling_latex(&lev));
    snapshot("leveling.csv", &leveling_csv(&lev));
    snapshot("success.md", &success_markdown(&suc));
    snapshot("success.tex", &success_latex(&suc));
    snapshot("success.csv", &success_csv(&suc));
    // a few cells by hand, so the snapshot is not the only witness:
    // method A, slope (conditions 0–3), pitch RMS of trial k: 1 + c + 0.5·(k/16)
    // → mean over c = 0..3 and both halves = 2.5 + 0.25 = 2.75
    let (rows, _) = leveling_rows(&lev);
    let a_slope = &rows[0];
    assert_eq!((a_slope.method.as_str(), a_slope.terrain.as_str()), ("A", "Slope"));
    assert!((a_slope.metrics[0].unwrap().mean - 2.75).abs() < 1e-6);
    // B's condition 0 has no gated steps: 6 of 8 slope trials are valid
    assert_eq!(rows[1].valid, 6);
    // success %: trials k with k % 3 != 0 among k ∈ {0,1,2,3,16,17,18,19} → 5 of 8
    assert!((a_slope.success_pct - 62.5).abs() < 1e-4);
    // success, method A, slope: k ∈ {0,1,2,3,16,17,18,19}, outcome (k mod 5): S D S T D S T U →
    // 7 counted, successes k = 0, 2, 17; off lane where k mod 4 = 3 → k = 3 (counted) and 19
    // (uncounted): 1 off lane, and all 3 successes on it (3 of 7)
    let srows = locowm_eval::report::success_rows(&suc);
    let (sa, sb) = (&srows[0], &srows[1]);
    assert_eq!((sa.method.as_str(), sa.terrain.as_str()), ("A", "Slope"));
    assert_eq!((sa.counted, sa.successes, sa.off_lane), (7, 3, 1));
    assert!((sa.on_lane_pct - 300.0 / 7.0).abs() < 1e-4);
    // method B, slope (outcome (k + 1) mod 5): k = 0 D, 1 S, 2 T, 3 U, 16 S, 17 T, 18 U, 19 S →
    // 6 counted, successes k = 1, 16, 19, and k = 19 is off lane: 2 of 6 on lane
    assert_eq!((sb.counted, sb.successes, sb.off_lane), (6, 3, 1));
    assert!((sb.on_lane_pct - 200.0 / 6.0).abs() < 1e-4);
    // on lane, bridge (conditions 12–15: k = 12–15, 28–31, 100 gated steps each): off lane
    // 40 steps where k mod 4 = 3 (k = 15, 31) → A 720 of 800 on lane; B's condition 13 (k = 13,
    // 29) was not measured and drops out → 520 of 600; A's bridge 100 % alone: 120 of 200
    let (a_bridge, b_bridge) = (&rows[6], &rows[7]);
    assert_eq!((a_bridge.terrain.as_str(), b_bridge.method.as_str()), ("Bridge", "B"));
    assert!((a_bridge.on_lane_pct - 90.0).abs() < 1e-4, "{}", a_bridge.on_lane_pct);
    assert!(
        (b_bridge.on_lane_pct - 520.0 / 6.0).abs() < 1e-4,
        "{}",
        b_bridge.on_lane_pct
    );
    let (_, cond) = leveling_rows(&lev);
    let a_bridge_100 = cond
        .iter()
        .find(|r| r.method == "A" && r.terrain == "Bridge" && r.tier == Some(100))
        .unwrap();
    assert!((a_bridge_100.on_lane_pct - 60.0).abs() < 1e-4);
    let tex = leveling_latex(&lev);
    assert!(tex.contains("C\\_\\&"), "method names are escaped");
    assert!(tex.contains("\\tb{"), "best values are marked");
}

/// The task return counts every step's reward and every episode that ended: two robots, 0.5 s
/// episodes (25 steps) for 60 steps end four episodes; the mean return of those episodes is
/// 25 steps' worth of the per-step reward's scale.
#[test]
fn task_return_counts_steps_and_episodes() {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let cfg = locowm_sim::EnvConfig {
        task: locowm_sim::Task::Transport,
        terrain: locowm_sim::TerrainChoice::Flat,
        episode_s: 0.5,
        random_initial_episode_length: false,
        ..Default::default()
    };
    let mut calls = 0;
    let r = locowm_eval::protocol::run_task_return(
        &mut Stand,
        model,
        &cfg,
        locowm_eval::protocol::CurriculumStart::Start,
        2,
        60,
        3,
        &mut |_, _| calls += 1,
    )
    .unwrap();
    assert_eq!((r.robots, r.steps, r.episodes, calls), (2, 60, 4, 60));
    assert!(r.reward_per_step.is_finite() && r.episode_return.is_finite(), "{r:?}");
    assert!(
        (r.episode_return / 25.0 - r.reward_per_step).abs() < 0.5 * r.reward_per_step.abs().max(0.05),
        "{r:?}"
    );
}

/// A standing robot in the acceleration suite: it never moves, so its tracking error is the
/// RMS of the command over the measured window (computed here from the profile itself), its
/// pitch stays at its stance tilt (−1.7° with the payload on the back) where θ* is 0, and it
/// keeps the payload. The suite writes its tables and one figure per method as PNG and SVG.
#[test]
fn issue_18_accel_suite_on_a_standing_robot() {
    let model = RobotModel::load(&default_urdf()).unwrap();
    // an output folder that does not exist yet, as `reproduce-tables --out <new dir>` gives
    let dir = tempdir("accel").join("accel");
    let mut loaded = vec![locowm_eval::checkpoint::LoadedController {
        label: "Stand still".into(),
        dir: dir.clone(),
        controller: Box::new(Stand),
        manifest: None,
    }];
    let opts = EvalOptions {
        trials: 2,
        ..EvalOptions::default()
    };
    let out = locowm_eval::suite::run_suite(Suite::Accel, &mut loaded, &model, &opts, &dir, &mut |_, _, _| {}).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    let rows = json["aggregate"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2, "{}", out.markdown);
    let s = &opts.accel;
    for (row, p) in rows.iter().zip(locowm_eval::accel::AccelProfile::ALL) {
        assert_eq!(row["profile"], p.name());
        let (command, duration) = s.profile(p);
        let steps = (duration / 0.02).round() as usize;
        let from = (s.settle_s / 0.02).round() as usize;
        let sq: f64 = (from..steps)
            .map(|k| f64::from(command.at((k + 1) as f32 * 0.02)[0]).powi(2))
            .sum();
        let expect = (sq / (steps - from) as f64).sqrt();
        let e = row["e_track"].as_f64().unwrap();
        assert!(
            (e - expect).abs() < 0.02,
            "{}: e_track {e}, the command's RMS {expect}",
            p.name()
        );
        let tilt = row["tilt_error_deg"][0].as_f64().unwrap();
        assert!(
            (1.0..2.5).contains(&tilt),
            "{}: tilt RMS {tilt} is the stance tilt",
            p.name()
        );
        assert_eq!(row["kept_pct"].as_f64().unwrap(), 100.0);
    }
    let traces = &json["aggregate"]["traces"]["Stand still"];
    assert_eq!(traces[0]["t"].as_array().unwrap().len(), 750, "15 s at 50 Hz");
    for ext in ["png", "svg"] {
        let f = dir.join(format!("accel-Stand_still.{ext}"));
        assert!(
            std::fs::metadata(&f).map(|m| m.len() > 1000).unwrap_or(false),
            "{}",
            f.display()
        );
    }
    assert!(out.markdown.contains("| Stand still | steps |"), "{}", out.markdown);
}

/// A standing robot shoved for 0.1 s: 50 N (a 0.25 m/s kick) leaves it standing with the
/// payload on in every direction; the suite writes the success table, one polar map per
/// method and the envelope overlay.
#[test]
fn issue_18_push_suite_on_a_standing_robot() {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let dir = tempdir("push");
    let mut loaded = vec![locowm_eval::checkpoint::LoadedController {
        label: "Stand".into(),
        dir: dir.clone(),
        controller: Box::new(Stand),
        manifest: None,
    }];
    let opts = EvalOptions {
        push: locowm_eval::push::PushSettings {
            directions: 4,
            forces_n: vec![50.0, 1500.0],
            trials: 1,
            ..Default::default()
        },
        ..EvalOptions::default()
    };
    let out = locowm_eval::suite::run_suite(Suite::Push, &mut loaded, &model, &opts, &dir, &mut |_, _, _| {}).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    let map = &json["aggregate"]["maps"][0];
    for d in 0..4 {
        assert_eq!(map["rate"][d][0], 1.0, "50 N from direction {d}: {map}");
    }
    // 1500 N for 0.1 s is a 7.5 m/s kick: nothing stays up
    assert_eq!(map["by_force"][1], 0.0, "{map}");
    for stem in ["push-Stand", "push-envelopes"] {
        for ext in ["png", "svg"] {
            let f = dir.join(format!("{stem}.{ext}"));
            assert!(
                std::fs::metadata(&f).map(|m| m.len() > 1000).unwrap_or(false),
                "{}",
                f.display()
            );
        }
    }
    assert!(out.markdown.contains("| Stand | 100.0 | 0.0 |"), "{}", out.markdown);
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("locowm-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Issue 20: the same episode driven by a controller on the simulator's observation (as the
/// evaluation protocols do) and by the deploy runtime on raw sensor frames (sim in the loop)
/// gives identical actions, tick for tick, through episode ends. Observation noise is off: the
/// runtime sees clean sensors.
#[test]
fn issue_20_deploy_sim_acts_as_the_eval_controller() {
    use locowm_adapter::MlpController;
    use locowm_deploy::io::run;
    use locowm_eval::deploy_sim::SimRobot;
    use locowm_sim::{EnvConfig, Go2wVecEnv, Randomization, TerrainChoice};
    let model = RobotModel::load(&default_urdf()).unwrap();
    let cfg = EnvConfig {
        terrain: TerrainChoice::Rough,
        randomization: Randomization {
            observation_noise: false,
            ..Randomization::eval()
        },
        episode_s: 3.0,
        random_initial_episode_length: false,
        ..EnvConfig::default()
    };
    let net = Mlp::new(&MlpConfig::new(&[262, 64, 16]), &mut Rng::seed_from_u64(4));
    let ticks = 400;
    // the evaluation's way
    let mut env = Go2wVecEnv::new(cfg.clone(), model.clone(), 1);
    env.reset(21);
    let mut ctl = MlpController::new(net.clone());
    let mut direct = Vec::new();
    let mut a = vec![0.0f32; 16];
    for _ in 0..ticks {
        ctl.act(env.observations().0, 1, &mut a);
        direct.push(<[f32; 16]>::try_from(&a[..]).unwrap());
        env.step(&a);
    }
    // the deploy runtime's way
    let mut env = Go2wVecEnv::new(cfg, model, 1);
    env.reset(21);
    let mut rt = locowm_deploy::Runtime::new(
        Box::new(MlpController::new(net)),
        "mlp".into(),
        locowm_deploy::RuntimeConfig::default(),
    );
    let report = run(&mut rt, &mut SimRobot::new(env), ticks, None);
    assert_eq!(report.faults.held(), 0);
    assert!(report.episodes >= 2, "3 s episodes: {} ended", report.episodes);
    for (t, (x, y)) in direct.iter().zip(&report.actions).enumerate() {
        assert!(
            x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()),
            "tick {t}: {x:?} vs {y:?}"
        );
    }
}

/// Issue 20: the committed LocoWM checkpoint (base policy, world model, adapter), loaded by the
/// deploy runtime from its manifest and driven on raw sensor frames whose joint targets go to
/// the simulator's motors, acts as the evaluation's controller on the simulator's own
/// observation, tick for tick and bit for bit, on the scripted speed steps with the payload.
/// The runtime's clamps never bind here (asserted), so the two simulators see the same targets.
#[test]
fn issue_20_deploy_sim_acts_as_the_eval_controller_with_the_committed_locowm() {
    use locowm_deploy::io::run;
    use locowm_eval::deploy_sim::{DeployScenario, SimRobot};
    let root = locowm_sim::workspace_root().0;
    let dir = root.join("assets/checkpoints/locowm");
    let sc = DeployScenario::load(&root.join("scenarios/deploy-steps.toml")).unwrap();
    let model = RobotModel::load(&default_urdf()).unwrap();
    let ticks = 300;
    // the evaluation's way: the controller on the simulator's observation, raw actions in
    let mut ctl = load_controller(&dir, Verify::Manifest).unwrap().controller;
    let mut env = sc.env(model.clone());
    let mut direct = Vec::new();
    let mut a = vec![0.0f32; 16];
    for _ in 0..ticks {
        ctl.act(env.observations().0, 1, &mut a);
        direct.push(<[f32; 16]>::try_from(&a[..]).unwrap());
        let o = env.step(&a);
        assert!(!(o.terminated[0] || o.truncated[0]), "one episode");
    }
    // the deploy runtime's way
    let mut rt = locowm_deploy::Runtime::load(&dir, locowm_deploy::RuntimeConfig::default()).unwrap();
    assert_eq!(rt.label(), "LocoWM");
    let report = run(&mut rt, &mut SimRobot::new(sc.env(model)), ticks, None);
    assert_eq!(report.faults.held(), 0);
    let mut path = locowm_spec::ActionPath::default();
    let alpha = (
        locowm_spec::lowpass_alpha(locowm_spec::LEG_FILTER_HZ, 0.02),
        locowm_spec::lowpass_alpha(locowm_spec::WHEEL_FILTER_HZ, 0.02),
    );
    for (t, (x, (y, out))) in direct
        .iter()
        .zip(report.actions.iter().zip(&report.outputs))
        .enumerate()
    {
        assert!(
            x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()),
            "tick {t}: {x:?} vs {y:?}"
        );
        let unclamped = path.step(y, alpha.0, alpha.1);
        assert_eq!(out.leg_targets[..], unclamped[..12], "tick {t}: a leg clamp bound");
        assert_eq!(out.wheel_velocity[..], unclamped[12..], "tick {t}: a wheel clamp bound");
    }
    assert!(direct.iter().any(|a| a.iter().any(|&v| v.abs() > 0.1)), "it moved");
}

/// Issue 20: every committed method's checkpoint loads into the deploy runtime through its
/// manifest, with its label, and runs a tick on a frame at rest.
#[test]
fn issue_20_every_committed_method_loads_into_the_runtime() {
    let root = locowm_sim::workspace_root().0.join("assets/checkpoints");
    let frame = locowm_deploy::SensorFrame {
        command: [0.5, 0.0, 0.0],
        gravity: Some([0.0, 0.0, -1.0]),
        q: locowm_spec::DEFAULT_POSE,
        ..Default::default()
    };
    for (dir, label) in [
        ("stage1", "Base Policy"),
        ("e2e", "End-to-End"),
        ("react", "React"),
        ("recon", "Recon"),
        ("locowm", "LocoWM"),
        ("wmqp", "WM-QP"),
    ] {
        let mut rt = locowm_deploy::Runtime::load(&root.join(dir), locowm_deploy::RuntimeConfig::default())
            .unwrap_or_else(|e| panic!("{dir}: {e}"));
        assert_eq!(rt.label(), label, "{dir}");
        for _ in 0..3 {
            let out = rt.tick(Some(&frame));
            assert_eq!(out.fault, None, "{dir}");
            assert!(out.action.iter().all(|a| a.is_finite()), "{dir}");
        }
        assert_eq!(rt.trace().is_some(), !matches!(dir, "stage1" | "e2e"), "{dir}: parts");
    }
}

/// Issue 20: the committed deploy scenarios load; a mutated one fails naming the file and field.
#[test]
fn issue_20_deploy_scenarios_load_and_bad_ones_fail_clearly() {
    use locowm_eval::deploy_sim::DeployScenario;
    let root = locowm_sim::workspace_root().0;
    let sc = DeployScenario::load(&root.join("scenarios/deploy-steps.toml")).unwrap();
    assert_eq!((sc.seconds, sc.payload), (15.0, true));
    let good = std::fs::read_to_string(root.join("scenarios/deploy-steps.toml")).unwrap();
    let dir = tempdir("deploy-scenarios");
    let seconds_line = good
        .lines()
        .find(|l| l.trim_start().starts_with("seconds"))
        .expect("a seconds line")
        .to_string();
    for (bad, field) in [
        (good.replace(&seconds_line, "seconds = nan"), "seconds"),
        (good.replace(&seconds_line, "seconds = -1.0"), "seconds"),
        (good.replace(&seconds_line, "seconds = 1e9"), "seconds"),
        (good.replace(&seconds_line, ""), "seconds"),
        (format!("speed = 3.0\n{good}"), "speed"),
        (good.replace("terrain", "terain"), "terain"),
    ] {
        let p = dir.join("bad.toml");
        std::fs::write(&p, &bad).unwrap();
        let e = DeployScenario::load(&p).unwrap_err();
        assert!(e.contains("bad.toml") && e.contains(field), "{field}: {e}");
    }
}

/// Issue 20: the flight record of a composed controller holds each tick's base action,
/// forecast and residual, and they compose the executed action bit for bit.
#[test]
fn issue_20_flight_record_holds_the_parts() {
    use locowm_adapter::ResidualController;
    use locowm_deploy::io::run;
    use locowm_eval::deploy_sim::SimRobot;
    use locowm_sim::{EnvConfig, Go2wVecEnv};
    use locowm_wm::WorldModel;
    let model = RobotModel::load(&default_urdf()).unwrap();
    let mut rng = Rng::seed_from_u64(6);
    let base = Mlp::new(&MlpConfig::new(&[262, 32, 16]), &mut rng);
    let wm = WorldModel::init(262, 16, &[32], 5, 9);
    let adapter = Mlp::new(&MlpConfig::new(&[262 + 16 + 45, 32, 16]), &mut rng);
    let mut rt = locowm_deploy::Runtime::new(
        Box::new(ResidualController::new(base, wm, adapter)),
        "locowm-shaped".into(),
        locowm_deploy::RuntimeConfig::default(),
    );
    let cfg = EnvConfig {
        episode_s: 1.0,
        random_initial_episode_length: false,
        ..EnvConfig::default()
    };
    let mut env = Go2wVecEnv::new(cfg, model, 1);
    env.reset(3);
    let path = tempdir("flight-parts").join("flight.mcap");
    let mut rec = locowm_deploy::Recorder::create(&path, 0.02).unwrap();
    let report = run(&mut rt, &mut SimRobot::new(env), 60, Some(&mut rec));
    assert_eq!(rec.finish().unwrap(), 60);
    let bytes = std::fs::read(&path).unwrap();
    let msgs: Vec<serde_json::Value> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| serde_json::from_slice(&m.unwrap().data).unwrap())
        .collect();
    assert_eq!(msgs.len(), 60);
    let nums = |v: &serde_json::Value| -> Vec<f32> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect()
    };
    for (t, m) in msgs.iter().enumerate() {
        let (b, r, a) = (nums(&m["base_action"]), nums(&m["correction"]), report.actions[t]);
        assert_eq!(nums(&m["forecast"]).len(), 45, "tick {t}");
        assert!(r.iter().any(|&x| x != 0.0), "a random adapter corrects");
        for k in 0..16 {
            assert_eq!((b[k] + r[k]).to_bits(), a[k].to_bits(), "tick {t} action {k}");
        }
    }
}

/// Issue 18: `eval --record` writes one Foxglove replay per recorded trial — the scene once,
/// every link's transform in its URDF parent's frame each step, the state channel — and the
/// root's transform is the simulator's base pose at every step. With `LOCOWM_PYTHON_TESTS=1`
/// Python's `mcap` reader checks the same file (bench/python/setup.sh installs it).
#[test]
fn issue_18_record_writes_foxglove_replays() {
    use locowm_eval::record::RecordOptions;
    let dir = tempdir("record");
    let model = RobotModel::load(&default_urdf()).unwrap();
    let opts = EvalOptions {
        trials: 2,
        record: Some(RecordOptions {
            dir: dir.clone(),
            trials: 1,
            label: "Stand still".into(),
        }),
        ..EvalOptions::default()
    };
    let trials = run_success(&mut Stand, model.clone(), &opts, &mut |_, _| {}).unwrap();
    assert_eq!(trials.len(), 32);
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    // the first trial of each of the 16 conditions, named by suite, method and condition
    assert_eq!(files.len(), 16, "{files:?}");
    let bridge = dir.join("success-Stand_still-bridge-100-trial0.mcap");
    assert!(files.contains(&bridge), "{files:?}");
    let bytes = std::fs::read(&bridge).unwrap();
    let msgs: Vec<_> = mcap::MessageStream::new(&bytes).unwrap().map(|m| m.unwrap()).collect();
    let schema = |topic: &str| {
        msgs.iter()
            .find(|m| m.channel.topic == topic)
            .map(|m| m.channel.schema.as_ref().unwrap().name.clone())
    };
    assert_eq!(schema("/tf").as_deref(), Some("foxglove.FrameTransform"));
    assert_eq!(schema("/scene").as_deref(), Some("foxglove.SceneUpdate"));
    assert_eq!(schema("/locowm/state").as_deref(), Some("locowm.Go2wState"));
    let env = locowm_sim::Go2wVecEnv::new(locowm_sim::EnvConfig::default(), model, 1);
    let links = env.world(0).links().to_vec();
    let root = links.iter().find(|l| l.parent.is_none()).unwrap().name.clone();
    let json = |m: &mcap::Message| serde_json::from_slice::<serde_json::Value>(&m.data).unwrap();
    let scenes: Vec<_> = msgs.iter().filter(|m| m.channel.topic == "/scene").collect();
    assert_eq!(scenes.len(), 1);
    let ids: Vec<String> = json(scenes[0])["entities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap().to_string())
        .collect();
    assert!(
        ids.contains(&"terrain".into()) && ids.contains(&"payload".into()),
        "{ids:?}"
    );
    assert_eq!(ids.len(), links.len() + 2);
    // every step: one transform per link (its parent's frame) and the payload; the root's is
    // the state message's base pose
    let states: Vec<_> = msgs.iter().filter(|m| m.channel.topic == "/locowm/state").collect();
    let tfs: Vec<_> = msgs.iter().filter(|m| m.channel.topic == "/tf").collect();
    assert_eq!(tfs.len(), states.len() * (links.len() + 1));
    assert!(states.len() > 100);
    for (k, st) in states.iter().enumerate().step_by(37) {
        let frame = &tfs[k * (links.len() + 1)..(k + 1) * (links.len() + 1)];
        for (f, l) in frame.iter().zip(&links) {
            let v = json(f);
            assert_eq!(v["child_frame_id"], l.name.as_str());
            let parent = l.parent.map_or("world", |p| links[p].name.as_str());
            assert_eq!(v["parent_frame_id"], parent);
            assert_eq!(f.log_time, st.log_time);
        }
        let base = json(frame[0]);
        assert_eq!(base["child_frame_id"], root.as_str(), "the root first");
        let s = json(st);
        for (axis, want) in ["x", "y", "z"].iter().zip(s["base"]["position"].as_array().unwrap()) {
            let got = base["translation"][axis].as_f64().unwrap();
            assert!((got - want.as_f64().unwrap()).abs() < 2e-6, "{axis}: {got} vs {want}");
        }
    }
    // the typed reader gives back every state message, field for field
    let typed = locowm_eval::record::read_states(&bridge).unwrap();
    assert_eq!(typed.len(), states.len());
    for (st, s) in states.iter().zip(&typed).step_by(41) {
        let v = json(st);
        assert_eq!(v["t"].as_f64().unwrap() as f32, s.t);
        assert_eq!(v["joints"]["torque"][2].as_f64().unwrap() as f32, s.joints.torque[2]);
        assert_eq!(
            v["wheel_contact_force"][3][2].as_f64().unwrap() as f32,
            s.wheel_contact_force[3][2]
        );
        assert_eq!(
            v["base"]["orientation_xyzw"][3].as_f64().unwrap() as f32,
            s.base.orientation_xyzw[3]
        );
        assert_eq!(
            v["payload"]["tipped"].as_bool().unwrap(),
            s.payload.as_ref().unwrap().tipped
        );
    }
    assert!(typed.windows(2).all(|w| w[1].t > w[0].t), "in time order");
    if std::env::var("LOCOWM_PYTHON_TESTS").as_deref() == Ok("1") {
        let root_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let python = std::env::var("LOCOWM_PYTHON").unwrap_or_else(|_| {
            let out = std::process::Command::new("bash")
                .arg(root_dir.join("bench/python/setup.sh"))
                .arg(root_dir.join("target/pyenv"))
                .output()
                .expect("running bench/python/setup.sh");
            assert!(
                out.status.success(),
                "setup.sh: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            String::from_utf8_lossy(&out.stdout).trim().to_string()
        });
        let tree: Vec<(String, Option<String>)> = links
            .iter()
            .map(|l| (l.name.clone(), l.parent.map(|p| links[p].name.clone())))
            .collect();
        let out = std::process::Command::new(python)
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/replay_check.py"))
            .arg(&bridge)
            .arg(serde_json::to_string(&tree).unwrap())
            .output()
            .unwrap();
        assert!(
            out.status.success() && String::from_utf8_lossy(&out.stdout).starts_with("OK"),
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    } else {
        eprintln!("skipped the Python reader: set LOCOWM_PYTHON_TESTS=1");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 18: snapshots of the acceleration and push tables from synthetic results whose every
/// value is known (`LOCOWM_UPDATE_SNAPSHOTS=1` rewrites them).
#[test]
fn issue_18_table_snapshots() {
    use locowm_eval::accel::{
        AccelProfile, AccelResult, AccelTrial, accel_csv, accel_latex, accel_markdown, accel_rows,
    };
    use locowm_eval::push::{PushSettings, PushTrial, push_csv, push_latex, push_map, push_markdown};
    let trial = |profile, k: f32, kept| AccelTrial {
        profile,
        tilt_error_deg: [1.0 + k, 3.0 + k, 0.5 + k],
        correlation: 0.25 * k,
        lag_s: -0.04 * k,
        lag_correlation: 0.3 * k,
        e_track: 0.1 + 0.01 * k,
        az_mean: 0.2,
        slide_m: if kept { 0.01 * k } else { f32::NAN },
        payload_kept: kept,
        fell: k > 2.5,
    };
    let r = AccelResult {
        trials: vec![
            trial(AccelProfile::Steps, 1.0, true),
            trial(AccelProfile::Steps, 3.0, false),
            trial(AccelProfile::Triangle, 2.0, true),
        ],
        traces: Vec::new(),
    };
    let rows = accel_rows("Base Policy", &r);
    let opts = EvalOptions {
        trials: 2,
        push: PushSettings {
            directions: 4,
            forces_n: vec![100.0, 200.0],
            trials: 2,
            ..PushSettings::default()
        },
        ..EvalOptions::default()
    };
    snapshot("accel.md", &accel_markdown(&rows, &opts));
    snapshot("accel.tex", &accel_latex(&rows, &opts));
    snapshot("accel.csv", &accel_csv(&rows));
    let mut trials = Vec::new();
    for d in 0..4 {
        for (k, &f) in opts.push.forces_n.iter().enumerate() {
            for t in 0..2 {
                let ok = k == 0 || (d % 2 == 0 && t == 0);
                trials.push(PushTrial {
                    direction: d,
                    direction_deg: opts.push.direction_deg(d),
                    force_n: f,
                    success: ok,
                    fell: !ok && d == 1,
                    payload_kept: ok || d == 1,
                });
            }
        }
    }
    let maps = vec![push_map("Base Policy", &opts.push, &trials)];
    snapshot("push.md", &push_markdown(&maps, &opts));
    snapshot("push.tex", &push_latex(&maps, &opts));
    snapshot("push.csv", &push_csv(&maps));
}

/// The recording reader against mutated files: each bad input is an error that names the file,
/// the message and the field, never a panic or a default.
#[test]
fn read_states_rejects_mutated_recordings() {
    use locowm_eval::record::{STATE_SCHEMA, read_states};
    let dir = tempdir("read-states");
    let model = RobotModel::load(&default_urdf()).unwrap();
    let mut env = locowm_sim::Go2wVecEnv::new(locowm_sim::EnvConfig::default(), model, 1);
    env.reset(5);
    let good = locowm_eval::record::state_message(&env, 0, 0.02, 0, None, 0.5);
    let write = |name: &str, msgs: &[serde_json::Value]| -> PathBuf {
        let path = dir.join(name);
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
        let sid = w
            .add_schema("locowm.Go2wState", "jsonschema", STATE_SCHEMA.as_bytes())
            .unwrap();
        let ch = w
            .add_channel(sid, "/locowm/state", "json", &Default::default())
            .unwrap();
        for (k, m) in msgs.iter().enumerate() {
            let data = serde_json::to_vec(m).unwrap();
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: k as u32,
                log_time: k as u64,
                publish_time: k as u64,
            };
            w.write_to_known_channel(&header, &data).unwrap();
        }
        w.finish().unwrap();
        path
    };
    let ok = write("ok.mcap", &[good.clone(), good.clone()]);
    let read = read_states(&ok).unwrap();
    assert_eq!(read.len(), 2);
    assert_eq!(read[0].reward, 0.5);
    assert_eq!(read[0].joints.position, env.joint_state(0).0);

    let err = |path: &Path| read_states(path).unwrap_err().to_string();
    let mut missing = good.clone();
    missing["base"].as_object_mut().unwrap().remove("linear_velocity");
    let e = err(&write("missing.mcap", &[good.clone(), missing]));
    assert!(
        e.contains("missing.mcap") && e.contains("state message 1") && e.contains("linear_velocity"),
        "{e}"
    );

    let mut short = good.clone();
    short["joints"]["torque"].as_array_mut().unwrap().pop();
    let e = err(&write("short.mcap", &[short]));
    assert!(e.contains("joints.torque"), "{e}");

    let mut null = good.clone();
    null["wheel_contact_force"][2][2] = serde_json::Value::Null; // what a NaN becomes in JSON
    let e = err(&write("null.mcap", &[null]));
    assert!(e.contains("wheel_contact_force"), "{e}");

    let mut names = good.clone();
    names["joints"]["names"][0] = "FL_hip_joint".into();
    let e = err(&write("names.mcap", &[names]));
    assert!(e.contains("joints.names"), "{e}");

    let mut extra = good.clone();
    extra["base"]["height"] = 0.4.into();
    let e = err(&write("extra.mcap", &[extra]));
    assert!(e.contains("height"), "{e}");

    let e = err(&write("empty.mcap", &[]));
    assert!(e.contains("no /locowm/state"), "{e}");

    let bytes = std::fs::read(&ok).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = err(&cut);
    assert!(e.contains("cut.mcap") && e.contains("not readable MCAP"), "{e}");
    let text = dir.join("text.mcap");
    std::fs::write(&text, "not a recording").unwrap();
    let e = err(&text);
    assert!(e.contains("text.mcap") && e.contains("not readable MCAP"), "{e}");
    assert!(err(&dir.join("absent.mcap")).contains("absent.mcap"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// `OFF_LANE_M` is half the wheel track at q0: each wheel link of a freshly reset robot sits that
/// far sideways from the base, to 5 mm.
#[test]
fn off_lane_is_half_the_wheel_track() {
    use locowm_eval::protocol::OFF_LANE_M;
    let model = RobotModel::load(&default_urdf()).unwrap();
    let cfg = locowm_sim::EnvConfig {
        randomization: locowm_sim::Randomization::none(),
        ..Default::default()
    };
    let mut env = locowm_sim::Go2wVecEnv::new(cfg, model, 1);
    env.reset(1);
    let w = env.world(0);
    let mut poses = Vec::new();
    w.link_poses(&mut poses);
    let base = poses[w.links().iter().position(|l| l.parent.is_none()).unwrap()];
    let wheels: Vec<f32> = w
        .links()
        .iter()
        .zip(&poses)
        .filter(|(l, _)| l.name.ends_with("_foot"))
        .map(|(_, p)| (base.rotation.inverse() * (p.translation - base.translation)).y.abs())
        .collect();
    assert_eq!(
        wheels.len(),
        4,
        "{:?}",
        w.links().iter().map(|l| &l.name).collect::<Vec<_>>()
    );
    for y in wheels {
        assert!(
            (y - OFF_LANE_M).abs() < 0.005,
            "wheel {y} m sideways, OFF_LANE_M {OFF_LANE_M}"
        );
    }
}
