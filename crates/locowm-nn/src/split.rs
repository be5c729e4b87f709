//! A network's first layer split by when its inputs are known, for latency: when most of a
//! step's input is known a step early (a history of frames of which only the newest arrives
//! with the step), [`Mlp::prime_one`] computes the known columns' part of the first layer
//! ahead of time, and [`Mlp::finish_one`] adds the late columns and runs the other layers.
//! The sum is the first layer's, split in two (so f32 results differ from
//! [`Mlp::forward_one`]'s by the rounding of the split sum; 8-bit weights quantise each part's
//! input by its own largest magnitude). It knows nothing of what the inputs mean: the caller
//! says which are late.

use crate::matvec::{self, Int8Layer};
use crate::{InferencePrecision, Mlp, MlpWorkspace, NnError, elu_in_place};

/// One part's weights in the network's inference precision.
#[derive(Clone, Debug)]
enum Part {
    F32(Vec<f32>),
    F16(Vec<u16>),
    Int8(Int8Layer),
}

impl Part {
    fn new(w: &[f32], rows: usize, n: usize, p: InferencePrecision) -> Self {
        match p {
            InferencePrecision::F32 => Self::F32(w.to_vec()),
            InferencePrecision::F16 => Self::F16(matvec::pack_f16(w, rows, n)),
            InferencePrecision::Int8 => Self::Int8(matvec::pack_int8(w, rows, n)),
        }
    }

    /// `out = W·x + b`.
    fn matvec(&self, out: &mut [f32], x: &[f32], b: &[f32]) {
        if x.is_empty() {
            out.copy_from_slice(b);
            return;
        }
        match self {
            Self::F32(w) => matvec::matvec_bias(out, w, x, b),
            Self::F16(h) => matvec::matvec_bias_f16(out, h, x, b),
            Self::Int8(q) => matvec::matvec_bias_int8(out, q, x, b),
        }
    }
}

/// The first layer of one network split into the columns of early and late inputs, with the
/// scratch of a primed step (built by [`Mlp::split_first_layer`]).
#[derive(Clone, Debug)]
pub struct FirstLayerSplit {
    early: Vec<usize>,
    late: Vec<usize>,
    w_early: Part,
    w_late: Part,
    precision: InferencePrecision,
    fan_in: usize,
    x_early: Vec<f32>,
    x_late: Vec<f32>,
    /// `b + W_early · x_early` of the last prime.
    pre: Vec<f32>,
    primed: bool,
    misses: u64,
}

impl FirstLayerSplit {
    /// The late inputs, ascending.
    pub fn late(&self) -> &[usize] {
        &self.late
    }

    /// Steps whose early inputs differed from the primed ones (or that were not primed), so
    /// [`Mlp::finish_one`] computed the whole first layer.
    pub fn misses(&self) -> u64 {
        self.misses
    }
}

impl Mlp {
    /// Splits the first layer's columns into `late` inputs (any order, no repeats) and the
    /// others, in the network's current inference precision (set it first). The split holds a
    /// copy of the first layer as it is now: rebuild it after changing the weights (a frozen
    /// network's never change; [`Mlp::prime_one`] checks the shape and precision, not the
    /// values).
    pub fn split_first_layer(&self, late: &[usize]) -> Result<FirstLayerSplit, NnError> {
        let n = self.input_dim();
        let mut is_late = vec![false; n];
        for &i in late {
            if i >= n || is_late[i] {
                return Err(NnError::Config {
                    what: "first-layer split".into(),
                    reason: format!("late input {i}: out of 0..{n} or repeated"),
                });
            }
            is_late[i] = true;
        }
        let (early, late): (Vec<usize>, Vec<usize>) = (0..n).partition(|&i| !is_late[i]);
        let rows = self.sizes()[1];
        let (w, _) = self.layer(0);
        let cols = |idx: &[usize]| -> Vec<f32> {
            let mut m = Vec::with_capacity(rows * idx.len());
            for r in 0..rows {
                m.extend(idx.iter().map(|&k| w[r * n + k]));
            }
            m
        };
        let p = self.inference_precision();
        Ok(FirstLayerSplit {
            w_early: Part::new(&cols(&early), rows, early.len(), p),
            w_late: Part::new(&cols(&late), rows, late.len(), p),
            x_early: vec![0.0; early.len()],
            x_late: vec![0.0; late.len()],
            pre: vec![0.0; rows],
            early,
            late,
            precision: p,
            fan_in: n,
            primed: false,
            misses: 0,
        })
    }

    fn check_split(&self, split: &FirstLayerSplit, x: &[f32]) {
        assert_eq!(x.len(), self.input_dim(), "split pass: input shape");
        assert!(
            split.fan_in == self.input_dim() && split.pre.len() == self.sizes()[1],
            "split built for another network"
        );
        assert_eq!(
            split.precision,
            self.inference_precision(),
            "split built at another inference precision"
        );
    }

    /// Computes the early columns' part of the first layer for `x` (its late entries are
    /// ignored): the next [`Mlp::finish_one`] on an input with the same early entries reuses
    /// it. Allocation-free.
    ///
    /// # Panics
    /// If `x` is not the network's input width or `split` was built for another network or
    /// precision.
    pub fn prime_one(&self, split: &mut FirstLayerSplit, x: &[f32]) {
        self.check_split(split, x);
        for (d, &i) in split.x_early.iter_mut().zip(&split.early) {
            *d = x[i];
        }
        let (_, b) = self.layer(0);
        split.w_early.matvec(&mut split.pre, &split.x_early, b);
        split.primed = true;
    }

    /// The network's output for `x`: the primed part (recomputed first, and counted in
    /// [`FirstLayerSplit::misses`], unless the last prime had exactly `x`'s early entries)
    /// plus the late columns, then the other layers as [`Mlp::forward_one`] runs them.
    /// Allocation-free; it consumes the prime.
    ///
    /// # Panics
    /// As [`Mlp::prime_one`].
    pub fn finish_one<'w>(&self, split: &mut FirstLayerSplit, x: &[f32], ws: &'w mut MlpWorkspace) -> &'w [f32] {
        self.check_split(split, x);
        let same = split.primed
            && split
                .early
                .iter()
                .zip(&split.x_early)
                .all(|(&i, v)| x[i].to_bits() == v.to_bits());
        if !same {
            split.misses += 1;
            self.prime_one(split, x);
        }
        split.primed = false;
        for (d, &i) in split.x_late.iter_mut().zip(&split.late) {
            *d = x[i];
        }
        let last = self.num_layers() - 1;
        let out = &mut ws.acts[0][..self.sizes()[1]];
        split.w_late.matvec(out, &split.x_late, &split.pre);
        if last > 0 {
            elu_in_place(out);
        }
        self.forward_one_from(1, ws)
    }
}

#[cfg(test)]
mod tests {
    use crate::{InferencePrecision, Mlp, MlpConfig, Rng, SeedableRng};

    fn input(n: usize, t: f32) -> Vec<f32> {
        (0..n).map(|i| ((i as f32 * 0.37 + t).sin()) * 1.5).collect()
    }

    #[test]
    fn a_split_pass_is_the_forward_pass_up_to_rounding() {
        let mut net = Mlp::new(&MlpConfig::new(&[40, 32, 16, 5]), &mut Rng::seed_from_u64(9));
        let late: Vec<usize> = (30..40).chain([3, 17]).collect();
        for p in InferencePrecision::ALL {
            net.set_inference_precision(p).unwrap();
            let mut split = net.split_first_layer(&late).unwrap();
            let mut ws = net.workspace(1);
            for t in 0..4 {
                let x = input(40, t as f32);
                let whole = net.forward_one(&x, &mut ws).to_vec();
                // primed on an input whose late entries differ: they are ignored
                let mut early_only = x.clone();
                for &i in &late {
                    early_only[i] = 99.0;
                }
                net.prime_one(&mut split, &early_only);
                let y = net.finish_one(&mut split, &x, &mut ws).to_vec();
                let tol = match p {
                    InferencePrecision::F32 => 1e-5,
                    InferencePrecision::F16 => 1e-4,
                    // two input scales instead of one
                    InferencePrecision::Int8 => 2e-3,
                };
                for (a, b) in whole.iter().zip(&y) {
                    assert!((a - b).abs() <= tol * (1.0 + a.abs()), "{p:?}: {whole:?} vs {y:?}");
                }
            }
            assert_eq!(split.misses(), 0, "{p:?}");
        }
    }

    #[test]
    fn a_stale_prime_is_recomputed_not_used() {
        let net = Mlp::new(&MlpConfig::new(&[12, 8, 3]), &mut Rng::seed_from_u64(1));
        let mut split = net.split_first_layer(&[0, 1]).unwrap();
        let mut ws = net.workspace(1);
        let (x, mut other) = (input(12, 0.0), input(12, 0.0));
        other[5] += 0.5; // an early entry
        net.prime_one(&mut split, &other);
        let y = net.finish_one(&mut split, &x, &mut ws).to_vec();
        let mut fresh = net.split_first_layer(&[0, 1]).unwrap();
        net.prime_one(&mut fresh, &x);
        assert_eq!(y, net.finish_one(&mut fresh, &x, &mut ws));
        assert_eq!((split.misses(), fresh.misses()), (1, 0));
        // unprimed: computed whole, counted
        let z = net.finish_one(&mut split, &x, &mut ws).to_vec();
        assert_eq!((z, split.misses()), (y, 2));
    }

    #[test]
    fn all_late_and_all_early_splits_work_and_bad_ones_fail() {
        let net = Mlp::new(&MlpConfig::new(&[6, 4, 2]), &mut Rng::seed_from_u64(2));
        let x = input(6, 1.0);
        let mut ws = net.workspace(1);
        let whole = net.forward_one(&x, &mut ws).to_vec();
        for late in [vec![], (0..6).collect::<Vec<_>>()] {
            let mut s = net.split_first_layer(&late).unwrap();
            net.prime_one(&mut s, &x);
            let y = net.finish_one(&mut s, &x, &mut ws);
            assert!(whole.iter().zip(y).all(|(a, b)| (a - b).abs() < 1e-6), "{late:?}");
        }
        assert!(net.split_first_layer(&[6]).is_err());
        assert!(net.split_first_layer(&[2, 2]).is_err());
    }
}
