//! Issue 20: after warm-up a deploy tick of the composed controller (observation build, base
//! policy, world model, adapter, action path, clamps, watchdog) and queueing its flight record
//! allocate nothing — through missing frames, a fault and the recovery after it.

#[path = "../../locowm-nn/tests/common/mod.rs"]
mod common;

use locowm_adapter::ResidualController;
use locowm_deploy::{Recorder, Runtime, RuntimeConfig, SensorFrame};
use locowm_nn::{InferencePrecision, Mlp, MlpConfig, Rng, SeedableRng};
use locowm_spec::{ACTIONS, DEFAULT_POSE, FORECAST, POLICY_OBS};
use locowm_wm::WorldModel;

#[test]
fn a_tick_allocates_nothing_after_warm_up() {
    for precision in [
        InferencePrecision::F32,
        InferencePrecision::F16,
        InferencePrecision::Int8,
    ] {
        ticks_allocate_nothing(precision);
    }
}

fn ticks_allocate_nothing(precision: InferencePrecision) {
    let mut rng = Rng::seed_from_u64(3);
    let mut base = Mlp::new(&MlpConfig::new(&[POLICY_OBS, 512, 256, 128, ACTIONS]), &mut rng);
    let mut wm = WorldModel::init(POLICY_OBS, ACTIONS, &[512, 256, 128], 5, 9);
    let mut adapter = Mlp::new(
        &MlpConfig::new(&[POLICY_OBS + ACTIONS + FORECAST, 256, 128, ACTIONS]),
        &mut rng,
    );
    for net in [&mut base, &mut wm.net, &mut adapter] {
        net.set_inference_precision(precision).unwrap();
    }
    let controller = ResidualController::new(base, wm, adapter);
    let mut rt = Runtime::new(Box::new(controller), "LocoWM".into(), RuntimeConfig::default());
    let path = std::env::temp_dir().join(format!("locowm-tick-alloc-{}-{precision:?}.mcap", std::process::id()));
    let mut rec = Recorder::create(&path, 0.02).unwrap();
    let frame = |t: u64| SensorFrame {
        command: [0.5, 0.0, 0.1],
        ang_vel: [0.01 * (t as f32).sin(), 0.0, 0.0],
        gravity: Some([0.0, 0.0, -1.0]),
        q: DEFAULT_POSE,
        ..SensorFrame::default()
    };
    // every kind of tick: fresh, missing (reused), a non-finite frame (fault), recovery
    let script = |t: u64| match t % 20 {
        5 | 6 => None,
        11 => Some(SensorFrame {
            ang_vel: [f32::NAN; 3],
            ..frame(t)
        }),
        _ => Some(frame(t)),
    };
    let run = |rt: &mut Runtime, rec: &mut Recorder, ticks: std::ops::Range<u64>| {
        let mut faults = 0;
        for t in ticks {
            let f = script(t);
            let out = rt.tick(f.as_ref());
            faults += usize::from(out.fault.is_some());
            rec.record(rt.record(t, f, out));
        }
        faults
    };
    run(&mut rt, &mut rec, 0..40);
    common::track_this_thread();
    let before = common::allocations();
    let faults = run(&mut rt, &mut rec, 40..240);
    let allocated = common::allocations() - before;
    assert_eq!(allocated, 0, "{precision:?}: {allocated} allocations in 200 ticks");
    assert_eq!(faults, 10, "one non-finite frame every 20 ticks");
    assert!(rec.finish().unwrap() > 0);
    let _ = std::fs::remove_file(&path);
}

/// README's deploy example is the example crate's code, so it compiles with every `cargo test`.
#[test]
fn readme_example_is_the_example_crate() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("../../README.md")).unwrap();
    let example = std::fs::read_to_string(root.join("examples/robot_loop.rs")).unwrap();
    let section = &readme[readme.find("## Deploy").expect("README has a Deploy section")..];
    let start = section.find("```rust\n").expect("a rust block") + "```rust\n".len();
    let block = &section[start..start + section[start..].find("```").unwrap()];
    assert!(block.lines().count() > 10, "the block is the loop, not a fragment");
    assert!(
        example.contains(block),
        "README's deploy block differs from examples/robot_loop.rs"
    );
}
