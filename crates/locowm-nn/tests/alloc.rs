//! The batch-1 inference path allocates nothing: counted with a wrapping global allocator
//! (its own test binary, so no other test shares the counter).
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use locowm_nn::{Mlp, MlpConfig, Rng, SeedableRng};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn forward_one_allocates_nothing() {
    let m = Mlp::new(&MlpConfig::new(&[262, 512, 256, 128, 16]), &mut Rng::seed_from_u64(0));
    let mut ws = m.workspace(1);
    let x = vec![0.1f32; 262];
    m.forward_one(&x, &mut ws); // warm-up (pulp's CPU detection may cache)
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut s = 0.0f32;
    for _ in 0..100 {
        s += m.forward_one(&x, &mut ws)[0];
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(s.is_finite());
    assert_eq!(
        after - before,
        0,
        "forward_one allocated {} times in 100 calls",
        after - before
    );
}
