//! How much parallelism a call may use. A thin, faer-free mirror of `faer::Par`, so faer
//! stays private to this crate.

use rayon::prelude::*;

/// Parallelism for one call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Parallelism {
    /// One thread. Use this for batch-1 and per-environment work.
    Seq,
    /// Rayon's current pool, split into at most this many tasks (`0` = the pool's size):
    /// each task runs a contiguous block of the batch's rows through every layer,
    /// single-threaded (the backward pass sums the tasks' parameter gradients in task order).
    Rayon(usize),
    /// Like [`Parallelism::Rayon`] for the elementwise work, but every matrix product goes
    /// whole to faer's own parallel GEMM with this many threads (`0` = the pool's size).
    /// Kept for comparison (`cargo xtask bench nn`); measured no faster on 2 cores.
    FaerGemm(usize),
}

impl Parallelism {
    /// `Rayon(0)` when the current pool has more than one thread, else `Seq`.
    pub fn from_pool() -> Self {
        if rayon::current_num_threads() > 1 {
            Self::Rayon(0)
        } else {
            Self::Seq
        }
    }

    pub(crate) fn threads(self) -> usize {
        match self {
            Self::Seq => 1,
            Self::Rayon(0) | Self::FaerGemm(0) => rayon::current_num_threads(),
            Self::Rayon(n) | Self::FaerGemm(n) => n,
        }
    }
}

/// Below this many elements an elementwise pass is not worth splitting across threads.
pub(crate) const PAR_ELEMS: usize = 1 << 15;

/// Runs `f` on contiguous blocks of whole rows of the row-major `data` (`cols` wide) and
/// the matching rows of `other`, in parallel when the work is large enough. Blocks are
/// disjoint, so no value depends on how many threads ran.
pub(crate) fn for_row_blocks_zip(
    data: &mut [f32],
    cols: usize,
    other: &[f32],
    other_cols: usize,
    par: Parallelism,
    f: impl Fn(&mut [f32], &[f32]) + Sync + Send,
) {
    let threads = par.threads();
    if threads <= 1 || data.len() < PAR_ELEMS || cols == 0 {
        f(data, other);
        return;
    }
    let rows = data.len() / cols;
    let rows_per = rows.div_ceil(threads);
    data.par_chunks_mut(rows_per * cols)
        .zip(other.par_chunks(rows_per * other_cols))
        .for_each(|(a, b)| f(a, b));
}
