//! Heap allocations inside `Go2wVecEnv::step` once the robots have settled and are driving:
//! `cargo run --release -p locowm-sim --example step_alloc [robots] [terrain flat|rough]`.
//! A measurement, not a check: our own code allocates nothing per step, rapier and parry do
//! (docs/ARCHITECTURE.md, the invariants; docs/results.md, "Session 35: allocations in a step").
//! The counting allocator counts only the main thread and the rayon pool's workers.

// the workspace's counting allocator, shared with the nn and deploy allocation tests
#[path = "../../locowm-nn/tests/common/mod.rs"]
mod common;

use common::{allocations, track_this_thread};
use locowm_sim::spec::{ACTIONS, WHEEL_ACTION_SCALE};
use locowm_sim::{EnvConfig, Go2wVecEnv, RobotModel, TerrainChoice, default_urdf};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let robots: usize = match args.first() {
        None => 4,
        Some(a) => match a.parse() {
            Ok(n) if n > 0 => n,
            _ => {
                eprintln!("step_alloc: robots: expected a positive count, got {a:?}");
                std::process::exit(2);
            }
        },
    };
    let terrain = match args.get(1).map(String::as_str) {
        None | Some("rough") => TerrainChoice::Rough,
        Some("flat") => TerrainChoice::Flat,
        Some(t) => {
            eprintln!("step_alloc: terrain: expected flat or rough, got {t:?}");
            std::process::exit(2);
        }
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .start_handler(|_| track_this_thread())
        .build()
        .unwrap();
    track_this_thread();
    let cfg = EnvConfig {
        terrain,
        ..EnvConfig::default()
    };
    let model = match RobotModel::load(&default_urdf()) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("step_alloc: {e}");
            std::process::exit(1);
        }
    };
    let physics_steps = cfg.decimation;
    pool.install(|| {
        let mut env = Go2wVecEnv::new(cfg, model, robots);
        env.reset(3);
        // the last four actions are the wheels: 5 rad/s, so the robots drive over new triangles
        let mut a = vec![0.0f32; robots * ACTIONS];
        for robot in a.chunks_mut(ACTIONS) {
            robot[ACTIONS - 4..].fill(5.0 / WHEEL_ACTION_SCALE);
        }
        for _ in 0..150 {
            env.step(&a);
        }
        for round in 0..4 {
            let before = allocations();
            for _ in 0..50 {
                env.step(&a);
            }
            let n = allocations() - before;
            println!(
                "round {round}: {n} allocations in 50 control steps of {robots} robots, {:.1} per robot and physics step",
                n as f64 / (50 * robots * physics_steps) as f64
            );
        }
    });
}
