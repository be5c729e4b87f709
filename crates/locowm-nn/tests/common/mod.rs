//! A global allocator that counts allocations, for the allocation tests. Each test binary
//! that uses it holds one test, so no other test shares the counter. Only threads that
//! called [`track_this_thread`] are counted: libtest's main thread allocates at moments of its
//! own (seen: 4 allocations inside a 100-call window on a busy machine), which is not the
//! code under test.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

pub struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // const-initialised and without a destructor, so reading it never allocates
    static TRACKED: Cell<bool> = const { Cell::new(false) };
}

/// Counts this thread's allocations from now on (the test thread, and each worker of a
/// rayon pool through its `start_handler`).
pub fn track_this_thread() {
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

/// Allocations so far by the tracked threads.
pub fn allocations() -> usize {
    ALLOCS.load(Ordering::SeqCst)
}
