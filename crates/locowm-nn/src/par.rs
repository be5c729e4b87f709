//! How much parallelism a call may use. A thin, faer-free mirror of `faer::Par`, so faer
//! stays private to this crate.

use rayon::prelude::*;

/// Parallelism for one call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Parallelism {
    /// One thread. Use this for batch-1 and per-environment work.
    Seq,
    /// Rayon's current pool, split into at most this many tasks (`0` = the pool's size).
    Rayon(usize),
}

impl Parallelism {
    /// `Rayon(0)` when the current pool has more than one thread, else `Seq`.
    pub fn from_pool() -> Self {
        if rayon::current_num_threads() > 1 { Self::Rayon(0) } else { Self::Seq }
    }

    pub(crate) fn threads(self) -> usize {
        match self {
            Self::Seq => 1,
            Self::Rayon(0) => rayon::current_num_threads(),
            Self::Rayon(n) => n,
        }
    }

    pub(crate) fn faer(self) -> faer::Par {
        match self.threads() {
            1 => faer::Par::Seq,
            n => faer::Par::rayon(n),
        }
    }
}

/// Below this many elements an elementwise pass is not worth splitting across threads.
const PAR_ELEMS: usize = 1 << 15;

/// Runs `f` on contiguous row blocks of the row-major `data` (`cols` wide), in parallel when
/// the work is large enough. Row blocks are disjoint, so the result does not depend on the
/// thread count.
pub(crate) fn for_row_blocks(
    data: &mut [f32],
    cols: usize,
    par: Parallelism,
    f: impl Fn(&mut [f32]) + Sync + Send,
) {
    let threads = par.threads();
    if threads <= 1 || data.len() < PAR_ELEMS || cols == 0 {
        f(data);
        return;
    }
    let rows = data.len() / cols;
    let rows_per = rows.div_ceil(threads);
    data.par_chunks_mut(rows_per * cols).for_each(|chunk| f(chunk));
}

/// Like [`for_row_blocks`], with a matching read-only row block of `other` (same row count).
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
