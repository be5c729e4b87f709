//! Issue 20's latency path: a runtime that primes the next tick between ticks
//! (`RuntimeConfig::prime`) acts as the unprimed one up to the rounding of the split first
//! layers, through missing frames, faults, recoveries and resets, for LocoWM-, React- and
//! Base-shaped controllers at every precision; its primes are used (few misses), and a tick
//! with its `prepare_next` allocates nothing.

#[path = "../../locowm-nn/tests/common/mod.rs"]
mod common;

use locowm_adapter::{Controller, MlpController, ResidualController, ZeroForecast};
use locowm_deploy::{Runtime, RuntimeConfig, SensorFrame};
use locowm_nn::{InferencePrecision, Mlp, MlpConfig, Rng, SeedableRng};
use locowm_spec::{ACTIONS, DEFAULT_POSE, FORECAST, POLICY_OBS};
use locowm_wm::WorldModel;

fn nets(p: InferencePrecision) -> (Mlp, WorldModel, Mlp) {
    let mut rng = Rng::seed_from_u64(11);
    let mut base = Mlp::new(&MlpConfig::new(&[POLICY_OBS, 512, 256, 128, ACTIONS]), &mut rng);
    let mut wm = WorldModel::init(POLICY_OBS, ACTIONS, &[512, 256, 128], 5, 12);
    let mut adapter = Mlp::new(
        &MlpConfig::new(&[POLICY_OBS + ACTIONS + FORECAST, 256, 128, ACTIONS]),
        &mut rng,
    );
    for net in [&mut base, &mut wm.net, &mut adapter] {
        net.set_inference_precision(p).unwrap();
    }
    (base, wm, adapter)
}

fn controller(kind: &str, p: InferencePrecision) -> Box<dyn Controller + Send> {
    let (base, wm, adapter) = nets(p);
    match kind {
        "LocoWM" => Box::new(ResidualController::new(base, wm, adapter)),
        "React" => Box::new(ResidualController::new(
            base,
            ZeroForecast {
                horizon: 5,
                obs_dim: POLICY_OBS,
                action_dim: ACTIONS,
            },
            adapter,
        )),
        _ => Box::new(MlpController::new(base)),
    }
}

/// A frame moving with `t`, so every tick's observation is new.
fn frame(t: u64) -> SensorFrame {
    let s = t as f32 * 0.05;
    SensorFrame {
        command: [0.5 + 0.3 * s.sin(), 0.0, 0.1],
        ang_vel: [0.2 * s.sin(), 0.1 * s.cos(), 0.05],
        gravity: Some([0.05 * s.sin(), 0.02, -1.0]),
        q: std::array::from_fn(|k| DEFAULT_POSE[k] + 0.1 * (s + k as f32).sin()),
        qd: std::array::from_fn(|k| (s * 2.0 + k as f32).cos()),
        ..SensorFrame::default()
    }
}

/// Fresh frames with two missing ones, a non-finite one, and a reset now and then.
fn script(t: u64) -> (Option<SensorFrame>, bool) {
    let f = match t % 37 {
        7 | 8 => None,
        20 => Some(SensorFrame {
            qd: [f32::NAN; 16],
            ..frame(t)
        }),
        _ => Some(frame(t)),
    };
    (f, t % 101 == 100)
}

#[test]
fn a_primed_runtime_acts_as_the_unprimed_one() {
    let primed_cfg = RuntimeConfig {
        prime: true,
        ..RuntimeConfig::default()
    };
    for kind in ["LocoWM", "React", "Base"] {
        for p in InferencePrecision::ALL {
            let mut plain = Runtime::new(controller(kind, p), kind.into(), RuntimeConfig::default());
            let mut primed = Runtime::new(controller(kind, p), kind.into(), primed_cfg.clone());
            assert!(primed.priming() && !plain.priming(), "{kind} {p:?}");
            let (mut worst, mut scale, mut restarts) = (0.0f32, 0.0f32, 0u64);
            for t in 0..300 {
                let (f, reset) = script(t);
                let (x, y) = (plain.tick(f.as_ref()), primed.tick(f.as_ref()));
                assert_eq!(x.fault, y.fault, "{kind} {p:?} tick {t}");
                for (a, b) in x.action.iter().zip(&y.action) {
                    worst = worst.max((a - b).abs());
                    scale = scale.max(a.abs());
                }
                restarts += u64::from(x.fault.is_some() || reset);
                if reset {
                    plain.reset();
                    primed.reset();
                } else {
                    plain.prepare_next();
                    primed.prepare_next();
                }
            }
            // f32 and half: the split sums' rounding; 8-bit: each part's own input scale
            let tol = if p == InferencePrecision::Int8 { 2e-2 } else { 1e-4 };
            assert!(
                worst <= tol * scale.max(1.0),
                "{kind} {p:?}: max |Δa| {worst} (actions up to {scale})"
            );
            assert!(
                plain.counters().is_empty(),
                "{kind}: unprimed controllers count nothing"
            );
            let c = primed.counters();
            assert!(!c.is_empty(), "{kind}: a primed controller counts its misses");
            for (name, misses) in c {
                // a restart (episode start, recovery) is a miss; every other tick used its prime
                assert!(
                    misses <= restarts + 1,
                    "{kind} {p:?}: {name} {misses} > {restarts} restarts + 1"
                );
            }
        }
    }
}

#[test]
fn a_primed_tick_allocates_nothing_after_warm_up() {
    for p in InferencePrecision::ALL {
        let cfg = RuntimeConfig {
            prime: true,
            ..RuntimeConfig::default()
        };
        let mut rt = Runtime::new(controller("LocoWM", p), "LocoWM".into(), cfg);
        let run = |rt: &mut Runtime, ticks: std::ops::Range<u64>| {
            for t in ticks {
                let (f, reset) = script(t);
                std::hint::black_box(rt.tick(f.as_ref()));
                if reset {
                    rt.reset();
                } else {
                    rt.prepare_next();
                }
            }
        };
        run(&mut rt, 0..40);
        common::track_this_thread();
        let before = common::allocations();
        run(&mut rt, 40..240);
        let allocated = common::allocations() - before;
        assert_eq!(allocated, 0, "{p:?}: {allocated} allocations in 200 primed ticks");
    }
}
