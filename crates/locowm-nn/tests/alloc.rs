//! The batch-1 inference path allocates nothing, counted by a wrapping global allocator.

mod common;

use locowm_nn::{Mlp, MlpConfig, Rng, SeedableRng};

#[test]
fn forward_one_allocates_nothing() {
    common::track_this_thread();
    let probe = common::allocations();
    drop(std::hint::black_box(Vec::<u8>::with_capacity(8)));
    assert!(common::allocations() > probe, "the counter sees this thread");
    let m = Mlp::new(&MlpConfig::new(&[262, 512, 256, 128, 16]), &mut Rng::seed_from_u64(0));
    let mut ws = m.workspace(1);
    let x = vec![0.1f32; 262];
    m.forward_one(&x, &mut ws); // warm-up (pulp's CPU detection may cache)
    let before = common::allocations();
    let mut s = 0.0f32;
    for _ in 0..100 {
        s += m.forward_one(&x, &mut ws)[0];
    }
    let after = common::allocations();
    assert!(s.is_finite());
    assert_eq!(
        after - before,
        0,
        "forward_one allocated {} times in 100 calls",
        after - before
    );
}
