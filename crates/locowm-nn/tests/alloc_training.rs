//! Reused batched forward and backward passes allocate nothing after the first, on one and two
//! threads, counted by a wrapping global allocator.

mod common;

use locowm_nn::{Mlp, MlpConfig, Parallelism, Rng, SeedableRng};

#[test]
fn training_passes_allocate_nothing_after_the_first() {
    let m = Mlp::new(&MlpConfig::new(&[262, 512, 256, 128, 16]), &mut Rng::seed_from_u64(0));
    let batch = 1024;
    let mut ws = m.workspace(batch);
    let x = vec![0.1f32; batch * 262];
    let dout = vec![0.01f32; batch * 16];
    let mut g = vec![0.0f32; m.params().len()];
    common::track_this_thread();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .start_handler(|_| common::track_this_thread())
        .build()
        .unwrap();
    let probe = common::allocations();
    pool.install(|| drop(std::hint::black_box(Vec::<u8>::with_capacity(8))));
    assert!(common::allocations() > probe, "the counter sees the pool's workers");
    for par in [Parallelism::Seq, Parallelism::Rayon(2)] {
        let allocs = pool.install(|| {
            // warm-up: the workspace grows its per-task gradient buffers once
            m.forward(&x, batch, &mut ws, par);
            m.backward(&x, batch, &mut ws, &dout, &mut g, None, par);
            let before = common::allocations();
            for _ in 0..5 {
                m.forward(&x, batch, &mut ws, par);
                m.backward(&x, batch, &mut ws, &dout, &mut g, None, par);
            }
            common::allocations() - before
        });
        assert_eq!(allocs, 0, "{par:?}: {allocs} allocations in 5 training passes");
    }
}
