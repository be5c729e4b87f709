//! Heap allocations inside `Go2wVecEnv::step` once the robots have settled and are driving:
//! `cargo run --release -p locowm-sim --example step_alloc [robots] [terrain flat|rough]`.
//! A measurement, not a check: our own code allocates nothing per step, rapier and parry do
//! (docs/ARCHITECTURE.md, the invariants; docs/results.md, "Session 35: allocations in a step").
//! The counting allocator counts only the main thread and the rayon pool's workers.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use locowm_sim::{EnvConfig, Go2wVecEnv, RobotModel, TerrainChoice, default_urdf};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static TRACKED: Cell<bool> = const { Cell::new(false) };
}

fn track_this_thread() {
    TRACKED.with(|t| t.set(true));
}

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if TRACKED.try_with(Cell::get).unwrap_or(false) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
        let mut a = vec![0.0f32; robots * 16];
        for k in 0..robots {
            for w in 12..16 {
                a[k * 16 + w] = 0.5; // wheels at 5 rad/s: the robots drive over new triangles
            }
        }
        for _ in 0..150 {
            env.step(&a);
        }
        for round in 0..4 {
            let before = ALLOCS.load(Ordering::SeqCst);
            for _ in 0..50 {
                env.step(&a);
            }
            let n = ALLOCS.load(Ordering::SeqCst) - before;
            println!(
                "round {round}: {n} allocations in 50 control steps of {robots} robots, {:.1} per robot and physics step",
                n as f64 / (50 * robots * physics_steps) as f64
            );
        }
    });
}
