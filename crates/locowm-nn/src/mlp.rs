//! The multilayer perceptron: `Linear → ELU → … → Linear`, PyTorch layouts and init.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef};
use rand::Rng;

use crate::activation::{bias_act_rows, elu_backward_from_output, elu_in_place};
use crate::error::NnError;
use rayon::prelude::*;

use crate::par::{PAR_ELEMS, Parallelism, for_row_blocks_zip};

/// faer's parallelism for a whole product under [`Parallelism::FaerGemm`], else `None`
/// (the product is split into per-thread blocks instead).
fn faer_gemm(par: Parallelism) -> Option<faer::Par> {
    match par {
        Parallelism::FaerGemm(_) if par.threads() > 1 => Some(faer::Par::rayon(par.threads())),
        _ => None,
    }
}

/// The architecture of an [`Mlp`]: layer widths from input to output, ELU between layers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MlpConfig {
    /// `[input, hidden…, output]`; at least two entries, none zero.
    pub sizes: Vec<usize>,
    /// Initialise the output layer's weights and bias to exactly zero (the residual
    /// adapter's trick: its first output is 0).
    pub zero_init_output: bool,
}

impl MlpConfig {
    /// An MLP with PyTorch's default initialisation everywhere.
    pub fn new(sizes: &[usize]) -> Self {
        Self {
            sizes: sizes.to_vec(),
            zero_init_output: false,
        }
    }

    /// Checks the sizes; `what` names the network in the error.
    pub fn validate(&self, what: &str) -> Result<(), NnError> {
        if self.sizes.len() < 2 || self.sizes.contains(&0) {
            return Err(NnError::Config {
                what: what.to_string(),
                reason: format!(
                    "layer sizes must have at least two non-zero entries, got {:?}",
                    self.sizes
                ),
            });
        }
        Ok(())
    }
}

/// A dense ELU network. Parameters live in one flat buffer, layer by layer, each as the
/// PyTorch `nn.Linear` weight `[out, in]` (row-major) followed by its bias `[out]`, so an
/// optimiser or a gradient-norm clip sees one slice.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    params: Vec<f32>,
    /// `(weight offset, bias offset)` into `params` for each layer.
    offsets: Vec<(usize, usize)>,
    /// Each layer's weights rounded to IEEE half or quantised to 8 bits and packed for the
    /// batch-1 kernels ([`InferencePrecision::F16`], [`InferencePrecision::Int8`]), read by
    /// [`Mlp::forward_one`]; `None` in f32 mode.
    packed: Option<Packed>,
}

/// The reduced-precision copies [`Mlp::forward_one`] reads.
#[derive(Clone, Debug, PartialEq)]
enum Packed {
    F16(Vec<Vec<u16>>),
    Int8(Vec<crate::matvec::Int8Layer>),
}

/// What [`Mlp::forward_one`] reads its weights from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InferencePrecision {
    /// The f32 parameters (bit for bit what training wrote).
    #[default]
    F32,
    /// The weights rounded to IEEE half (biases and arithmetic stay f32): half the bytes per
    /// control step. Fast where the CPU converts halves in hardware (AVX-512); with AVX2 only
    /// the conversion costs more than the bytes it saves.
    F16,
    /// The weights quantised to 8 bits with one scale per output row, each layer's input to
    /// 15 bits by its largest magnitude, the products summed exactly in 32-bit integers
    /// (AVX2's `pmaddwd`), then scaled back to f32 and the f32 bias added: a quarter of the
    /// bytes, the same bits on every CPU, and an error set by the 8-bit weights
    /// (docs/results.md reports it on recorded ticks). Layer inputs up to 1024 wide.
    Int8,
}

impl InferencePrecision {
    /// Every precision, in the order of their names.
    pub const ALL: [Self; 3] = [Self::F32, Self::F16, Self::Int8];

    /// The name configs and command lines use (`f32`, `f16`, `int8`).
    pub fn name(self) -> &'static str {
        match self {
            Self::F32 => "f32",
            Self::F16 => "f16",
            Self::Int8 => "int8",
        }
    }

    /// The precision of a [`InferencePrecision::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// Scratch for batched forward and backward passes, sized once for a maximum batch.
/// Reusing it means a training step allocates nothing.
#[derive(Clone, Debug)]
pub struct MlpWorkspace {
    capacity: usize,
    /// Output of each layer (post-activation for hidden layers), `capacity × width`.
    pub(crate) acts: Vec<Vec<f32>>,
    grad_a: Vec<f32>,
    grad_b: Vec<f32>,
    ones: Vec<f32>,
    /// Hidden-layer outputs of the row-task passes, task-major: each task's block of rows
    /// holds its rows of every hidden layer, layer after layer.
    hidden: Vec<f32>,
    /// One parameter-gradient buffer per row task when there are several (grown on first use).
    grad_tasks: Vec<f32>,
    /// How the last forward pass laid out its activations: `Some((batch, rows per task))`
    /// for row tasks (`hidden`), `None` for whole layers (`acts`).
    rows_layout: Option<(usize, usize)>,
}

/// Rows per sub-block of a row task in the backward pass: one sub-block's gradients of a
/// 512-wide layer (512 KiB) stay in cache from one layer to the next. Measured paired in one
/// process (2 threads, batch 6144, fwd+bwd): 128 rows the same, 1024 rows 5–10 % slower, a
/// whole task (3072 rows, i.e. layer by layer within the task) 13–17 % slower.
const SUB_ROWS: usize = 256;
/// Rows per sub-block of a row task in the forward pass. Larger blocks pay the GEMM's
/// packing of the weights less often: 1024 rows measured ≈ 4.5 % faster than 256 for a
/// batch-1024 forward on one thread (paired in one process), and the same within ±1 % in
/// a training step. The backward pass does not depend on it (`hidden` is laid out per task).
const FWD_SUB_ROWS: usize = 1024;

impl MlpWorkspace {
    /// The largest batch this workspace serves.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The output of the last forward pass over `batch` rows.
    pub fn output(&self, batch: usize) -> &[f32] {
        let last = self.acts.last().unwrap();
        &last[..batch * (last.len() / self.capacity)]
    }
}

fn offsets_for(sizes: &[usize]) -> (Vec<(usize, usize)>, usize) {
    let mut offsets = Vec::with_capacity(sizes.len() - 1);
    let mut at = 0;
    for w in sizes.windows(2) {
        let (fan_in, fan_out) = (w[0], w[1]);
        offsets.push((at, at + fan_in * fan_out));
        at += fan_in * fan_out + fan_out;
    }
    (offsets, at)
}

impl Mlp {
    /// Builds a network with PyTorch's default `nn.Linear` initialisation: weights and
    /// biases uniform in `±1/√fan_in` (kaiming-uniform with a = √5), drawn layer by layer,
    /// weight before bias, from `rng`.
    ///
    /// # Panics
    /// If `config` fails [`MlpConfig::validate`].
    pub fn new(config: &MlpConfig, rng: &mut impl Rng) -> Self {
        config.validate("mlp").expect("invalid MlpConfig");
        let (offsets, len) = offsets_for(&config.sizes);
        let mut params = vec![0.0f32; len];
        let layers = offsets.len();
        for (l, w) in config.sizes.windows(2).enumerate() {
            let (fan_in, fan_out) = (w[0], w[1]);
            let (wo, bo) = offsets[l];
            if config.zero_init_output && l + 1 == layers {
                continue;
            }
            let bound = 1.0 / (fan_in as f32).sqrt();
            for p in &mut params[wo..bo + fan_out] {
                *p = rng.random_range(-bound..bound);
            }
        }
        Self {
            sizes: config.sizes.clone(),
            params,
            offsets,
            packed: None,
        }
    }

    /// Builds a network from a flat parameter vector in this type's layout.
    pub fn from_params(sizes: &[usize], params: Vec<f32>) -> Result<Self, NnError> {
        let config = MlpConfig::new(sizes);
        config.validate("mlp")?;
        let (offsets, len) = offsets_for(sizes);
        if params.len() != len {
            return Err(NnError::Config {
                what: "mlp".into(),
                reason: format!("{sizes:?} needs {len} parameters, got {}", params.len()),
            });
        }
        Ok(Self {
            sizes: sizes.to_vec(),
            params,
            offsets,
            packed: None,
        })
    }

    /// Layer widths `[input, hidden…, output]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }
    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }
    /// Output width.
    pub fn output_dim(&self) -> usize {
        *self.sizes.last().unwrap()
    }
    /// Number of linear layers.
    pub fn num_layers(&self) -> usize {
        self.offsets.len()
    }
    /// All parameters, flat.
    pub fn params(&self) -> &[f32] {
        &self.params
    }
    /// All parameters, flat and mutable (for an optimiser). Returns the network to
    /// [`InferencePrecision::F32`], as a half copy would go stale.
    pub fn params_mut(&mut self) -> &mut [f32] {
        self.packed = None;
        &mut self.params
    }
    /// Layer `l`'s weight `[out, in]` (row-major) and bias `[out]`.
    pub fn layer(&self, l: usize) -> (&[f32], &[f32]) {
        let (wo, bo) = self.offsets[l];
        let out = self.sizes[l + 1];
        (&self.params[wo..bo], &self.params[bo..bo + out])
    }
    /// Mutable view of layer `l`'s weight and bias (returns the network to f32 inference).
    pub fn layer_mut(&mut self, l: usize) -> (&mut [f32], &mut [f32]) {
        self.packed = None;
        let (wo, bo) = self.offsets[l];
        let out = self.sizes[l + 1];
        let (w, b) = self.params[wo..bo + out].split_at_mut(bo - wo);
        (w, b)
    }

    /// Scratch for batches of up to `capacity` rows.
    pub fn workspace(&self, capacity: usize) -> MlpWorkspace {
        let widest = *self.sizes.iter().max().unwrap();
        MlpWorkspace {
            capacity,
            acts: self.sizes[1..].iter().map(|&w| vec![0.0; capacity * w]).collect(),
            grad_a: vec![0.0; capacity * widest],
            grad_b: vec![0.0; capacity * widest],
            ones: vec![1.0; capacity],
            hidden: vec![0.0; capacity * self.sizes[1..self.sizes.len() - 1].iter().sum::<usize>()],
            grad_tasks: Vec::new(),
            rows_layout: None,
        }
    }

    /// Batched forward pass over the row-major `batch × input` matrix `x`. Returns the
    /// `batch × output` result, which stays in `ws` for a following [`Mlp::backward`].
    ///
    /// # Panics
    /// If `x.len() != batch × input`, or `batch` exceeds the workspace's capacity.
    pub fn forward<'w>(&self, x: &[f32], batch: usize, ws: &'w mut MlpWorkspace, par: Parallelism) -> &'w [f32] {
        assert_eq!(x.len(), batch * self.input_dim(), "forward: input shape");
        assert!(
            batch <= ws.capacity,
            "forward: batch {batch} > workspace {}",
            ws.capacity
        );
        let last = self.num_layers() - 1;
        match faer_gemm(par) {
            Some(fp) => {
                for l in 0..=last {
                    let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
                    let (w, b) = self.layer(l);
                    let (before, after) = ws.acts.split_at_mut(l);
                    let input: &[f32] = if l == 0 { x } else { &before[l - 1][..batch * fan_in] };
                    let out = &mut after[0][..batch * fan_out];
                    rows_times_wt(out, input, w, fan_in, fp);
                    for_row_blocks_zip(out, fan_out, &ws.ones[..batch], 1, par, |o, _| {
                        bias_act_rows(o, b, l < last)
                    });
                }
                ws.rows_layout = None;
            }
            None => self.forward_rows(x, batch, ws, par),
        }
        &ws.acts[last][..batch * self.output_dim()]
    }

    /// Backward pass for the batch last given to [`Mlp::forward`] with the same `x` and `ws`.
    /// `dout` is ∂L/∂output (`batch × output`). Writes ∂L/∂params into `grads` (overwriting;
    /// same layout as [`Mlp::params`]) and, when `dx` is given, ∂L/∂x into it. It runs as
    /// the forward pass was split (row tasks, or whole layers after a
    /// [`Parallelism::FaerGemm`] forward, when `par` sets faer's threads).
    ///
    /// # Panics
    /// On any shape mismatch, or a `batch` other than the forward pass's.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        x: &[f32],
        batch: usize,
        ws: &mut MlpWorkspace,
        dout: &[f32],
        grads: &mut [f32],
        dx: Option<&mut [f32]>,
        par: Parallelism,
    ) {
        assert_eq!(x.len(), batch * self.input_dim(), "backward: input shape");
        assert_eq!(dout.len(), batch * self.output_dim(), "backward: dout shape");
        assert_eq!(grads.len(), self.params.len(), "backward: grads length");
        if let Some(dx) = dx.as_deref() {
            assert_eq!(dx.len(), x.len(), "backward: dx shape");
        }
        match ws.rows_layout {
            Some((rows, per)) => {
                assert_eq!(rows, batch, "backward: batch differs from the forward pass");
                self.backward_rows(x, batch, ws, dout, grads, dx, per)
            }
            None => {
                let fp = faer_gemm(par).unwrap_or(faer::Par::Seq);
                self.backward_layers(x, batch, ws, dout, grads, dx, fp, par)
            }
        }
    }

    /// Where hidden layer `l`'s output starts inside a task's block of `rows` rows of
    /// `hidden` (for `l` = the last layer: the block's end).
    fn hidden_offset(&self, l: usize, rows: usize) -> usize {
        rows * self.sizes[1..=l].iter().sum::<usize>()
    }

    /// Row tasks: the batch is cut into one contiguous block of rows per thread, and each
    /// task runs every layer on its rows, `FWD_SUB_ROWS` at a time, single-threaded. No barrier
    /// between layers, and a layer's output is read back while it is still in cache.
    fn forward_rows(&self, x: &[f32], batch: usize, ws: &mut MlpWorkspace, par: Parallelism) {
        let widest = *self.sizes.iter().max().unwrap();
        let tasks = if batch * widest < PAR_ELEMS {
            1
        } else {
            par.threads().clamp(1, batch.max(1))
        };
        let per = batch.div_ceil(tasks).max(1);
        ws.rows_layout = Some((batch, per));
        let (id, od) = (self.input_dim(), self.output_dim());
        let hw = self.hidden_offset(self.num_layers() - 1, 1);
        let last = ws.acts.len() - 1;
        let out = &mut ws.acts[last][..batch * od];
        let hidden = &mut ws.hidden[..batch * hw];
        let task = |((hid, x), out): ((&mut [f32], &[f32]), &mut [f32])| self.forward_task(hid, x, out);
        if tasks == 1 {
            task(((hidden, x), out));
        } else {
            hidden
                .par_chunks_mut(per * hw)
                .zip(x.par_chunks(per * id))
                .zip(out.par_chunks_mut(per * od))
                .for_each(task);
        }
    }

    /// One row task of [`Mlp::forward_rows`]: `x` is its rows of the input, `hid` its block
    /// of `hidden`, `out` its rows of the output.
    fn forward_task(&self, hid: &mut [f32], x: &[f32], out: &mut [f32]) {
        let last = self.num_layers() - 1;
        let rows = x.len() / self.input_dim();
        for r0 in (0..rows).step_by(FWD_SUB_ROWS) {
            let m = FWD_SUB_ROWS.min(rows - r0);
            for l in 0..=last {
                let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
                let (w, b) = self.layer(l);
                // layer l-1's block ends where layer l's begins (the last layer writes `out`)
                let (below, here) = hid.split_at_mut(self.hidden_offset(l, rows));
                let input: &[f32] = if l == 0 {
                    &x[r0 * fan_in..(r0 + m) * fan_in]
                } else {
                    let at = self.hidden_offset(l - 1, rows) + r0 * fan_in;
                    &below[at..at + m * fan_in]
                };
                let dst: &mut [f32] = if l == last {
                    &mut out[r0 * fan_out..(r0 + m) * fan_out]
                } else {
                    &mut here[r0 * fan_out..(r0 + m) * fan_out]
                };
                rows_times_wt(dst, input, w, fan_in, faer::Par::Seq);
                bias_act_rows(dst, b, l < last);
            }
        }
    }

    /// The backward pass as the row tasks of the forward pass: each task accumulates the
    /// parameter gradients of its rows over its sub-blocks, and the task sums are added in
    /// task order, so the result depends on the thread count but not on scheduling.
    #[allow(clippy::too_many_arguments)]
    fn backward_rows(
        &self,
        x: &[f32],
        batch: usize,
        ws: &mut MlpWorkspace,
        dout: &[f32],
        grads: &mut [f32],
        dx: Option<&mut [f32]>,
        per: usize,
    ) {
        let widest = *self.sizes.iter().max().unwrap();
        let np = self.params.len();
        let (id, od) = (self.input_dim(), self.output_dim());
        let hw = self.hidden_offset(self.num_layers() - 1, 1);
        let MlpWorkspace {
            hidden,
            grad_a,
            grad_b,
            ones,
            grad_tasks,
            ..
        } = ws;
        let (hidden, ones) = (&hidden[..batch * hw], &ones[..]);
        let (cur, next) = (&mut grad_a[..batch * widest], &mut grad_b[..batch * widest]);
        let used = batch.div_ceil(per);
        if used <= 1 {
            self.backward_task(hidden, cur, next, grads, x, dout, dx, ones);
            return;
        }
        if grad_tasks.len() < used * np {
            grad_tasks.resize(used * np, 0.0);
        }
        let parts = hidden
            .par_chunks(per * hw)
            .zip(cur.par_chunks_mut(per * widest))
            .zip(next.par_chunks_mut(per * widest))
            .zip(grad_tasks.par_chunks_mut(np))
            .zip(x.par_chunks(per * id))
            .zip(dout.par_chunks(per * od));
        match dx {
            Some(dx) => parts
                .zip(dx.par_chunks_mut(per * id))
                .for_each(|((((((h, c), n), g), x), d), dx)| self.backward_task(h, c, n, g, x, d, Some(dx), ones)),
            None => parts.for_each(|(((((h, c), n), g), x), d)| self.backward_task(h, c, n, g, x, d, None, ones)),
        }
        let chunk = np.div_ceil(used);
        grads.par_chunks_mut(chunk).enumerate().for_each(|(c, g)| {
            let at = c * chunk;
            g.copy_from_slice(&grad_tasks[at..at + g.len()]);
            for t in 1..used {
                let src = &grad_tasks[t * np + at..t * np + at + g.len()];
                g.iter_mut().zip(src).for_each(|(a, b)| *a += b);
            }
        });
    }

    /// One row task of [`Mlp::backward_rows`] over its rows `x`/`dout`/`dx` and its block
    /// `hid` of the hidden outputs; `cur`/`next` are its scratch, `g` its gradient sum.
    #[allow(clippy::too_many_arguments)]
    fn backward_task(
        &self,
        hid: &[f32],
        cur: &mut [f32],
        next: &mut [f32],
        g: &mut [f32],
        x: &[f32],
        dout: &[f32],
        mut dx: Option<&mut [f32]>,
        ones: &[f32],
    ) {
        let last = self.num_layers() - 1;
        let (id, od) = (self.input_dim(), self.output_dim());
        let rows = x.len() / id;
        let seq = faer::Par::Seq;
        if rows == 0 {
            g.fill(0.0);
            return;
        }
        for r0 in (0..rows).step_by(SUB_ROWS) {
            let m = SUB_ROWS.min(rows - r0);
            let (mut cur, mut next) = (&mut cur[..], &mut next[..]);
            cur[..m * od].copy_from_slice(&dout[r0 * od..(r0 + m) * od]);
            let acc = if r0 == 0 { Accum::Replace } else { Accum::Add };
            for l in (0..=last).rev() {
                let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
                let (wo, bo) = self.offsets[l];
                // cur holds ∂L/∂z of this layer (ELU' was applied when it was produced)
                let dz = MatRef::from_row_major_slice(&cur[..m * fan_out], m, fan_out);
                let input: &[f32] = if l == 0 {
                    &x[r0 * fan_in..(r0 + m) * fan_in]
                } else {
                    let at = self.hidden_offset(l - 1, rows) + r0 * fan_in;
                    &hid[at..at + m * fan_in]
                };
                let (gw, gb) = g[wo..bo + fan_out].split_at_mut(bo - wo);
                let input_m = MatRef::from_row_major_slice(input, m, fan_in);
                let gw = MatMut::from_row_major_slice_mut(gw, fan_out, fan_in);
                matmul(gw, acc, dz.transpose(), input_m, 1.0f32, seq);
                let ones = MatRef::from_row_major_slice(&ones[..m], 1, m);
                matmul(
                    MatMut::from_row_major_slice_mut(gb, 1, fan_out),
                    acc,
                    ones,
                    dz,
                    1.0f32,
                    seq,
                );
                let w = MatRef::from_row_major_slice(&self.params[wo..bo], fan_out, fan_in);
                if l > 0 {
                    let d = &mut next[..m * fan_in];
                    matmul(
                        MatMut::from_row_major_slice_mut(d, m, fan_in),
                        Accum::Replace,
                        dz,
                        w,
                        1.0f32,
                        seq,
                    );
                    elu_backward_from_output(d, input);
                    std::mem::swap(&mut cur, &mut next);
                } else if let Some(dx) = dx.as_deref_mut() {
                    let d = &mut dx[r0 * id..(r0 + m) * id];
                    matmul(
                        MatMut::from_row_major_slice_mut(d, m, id),
                        Accum::Replace,
                        dz,
                        w,
                        1.0f32,
                        seq,
                    );
                }
            }
        }
    }

    /// The backward pass layer by layer, every product whole on faer's parallel GEMM
    /// ([`Parallelism::FaerGemm`]).
    #[allow(clippy::too_many_arguments)]
    fn backward_layers(
        &self,
        x: &[f32],
        batch: usize,
        ws: &mut MlpWorkspace,
        dout: &[f32],
        grads: &mut [f32],
        mut dx: Option<&mut [f32]>,
        fp: faer::Par,
        par: Parallelism,
    ) {
        let last = self.num_layers() - 1;
        let MlpWorkspace {
            acts,
            grad_a,
            grad_b,
            ones,
            ..
        } = ws;
        let (mut cur, mut next) = (grad_a, grad_b);
        cur[..dout.len()].copy_from_slice(dout);
        for l in (0..=last).rev() {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (wo, bo) = self.offsets[l];
            let dz = MatRef::from_row_major_slice(&cur[..batch * fan_out], batch, fan_out);
            let input: &[f32] = if l == 0 { x } else { &acts[l - 1][..batch * fan_in] };
            let (gw, gb) = grads[wo..bo + fan_out].split_at_mut(bo - wo);
            let input_m = MatRef::from_row_major_slice(input, batch, fan_in);
            matmul(
                MatMut::from_row_major_slice_mut(gw, fan_out, fan_in),
                Accum::Replace,
                dz.transpose(),
                input_m,
                1.0f32,
                fp,
            );
            let ones = MatRef::from_row_major_slice(&ones[..batch], 1, batch);
            matmul(
                MatMut::from_row_major_slice_mut(gb, 1, fan_out),
                Accum::Replace,
                ones,
                dz,
                1.0f32,
                faer::Par::Seq,
            );
            let w = MatRef::from_row_major_slice(&self.params[wo..bo], fan_out, fan_in);
            let dst: &mut [f32] = if l > 0 {
                &mut next[..batch * fan_in]
            } else if let Some(dx) = dx.as_deref_mut() {
                dx
            } else {
                break;
            };
            matmul(
                MatMut::from_row_major_slice_mut(dst, batch, fan_in),
                Accum::Replace,
                dz,
                w,
                1.0f32,
                fp,
            );
            if l == 0 {
                break;
            }
            for_row_blocks_zip(
                dst,
                fan_in,
                &acts[l - 1][..batch * fan_in],
                fan_in,
                par,
                elu_backward_from_output,
            );
            std::mem::swap(&mut cur, &mut next);
        }
    }

    /// Sets what [`Mlp::forward_one`] reads its weights from. `F16` keeps a rounded copy
    /// (ties to even) and fails when a weight is outside half's finite range (±65504),
    /// naming the layer and index; the f32 parameters, batched passes and training are
    /// untouched, and any write to the parameters returns the network to `F32`.
    pub fn set_inference_precision(&mut self, p: InferencePrecision) -> Result<(), NnError> {
        if p == InferencePrecision::F32 {
            self.packed = None;
            return Ok(());
        }
        let (limit, what) = match p {
            InferencePrecision::Int8 => (f32::MAX, "an 8-bit weight must be a finite number"),
            _ => (65504.0, "outside half precision's finite range"),
        };
        for l in 0..self.num_layers() {
            let (w, _) = self.layer(l);
            if let Some(i) = w.iter().position(|v| !(v.abs() <= limit)) {
                return Err(NnError::Config {
                    what: format!("layer {l} weight {i}"),
                    reason: format!("{} is {what}", w[i]),
                });
            }
            if p == InferencePrecision::Int8 && self.sizes[l] > crate::matvec::INT8_MAX_FAN_IN {
                return Err(NnError::Config {
                    what: format!("layer {l}"),
                    reason: format!(
                        "{} inputs; 8-bit inference takes at most {}",
                        self.sizes[l],
                        crate::matvec::INT8_MAX_FAN_IN
                    ),
                });
            }
        }
        let layers = 0..self.num_layers();
        let shape = |l: usize| (self.layer(l).0, self.sizes[l + 1], self.sizes[l]);
        self.packed = Some(match p {
            InferencePrecision::Int8 => Packed::Int8(
                layers
                    .map(|l| {
                        let (w, rows, n) = shape(l);
                        crate::matvec::pack_int8(w, rows, n)
                    })
                    .collect(),
            ),
            _ => Packed::F16(
                layers
                    .map(|l| {
                        let (w, rows, n) = shape(l);
                        crate::matvec::pack_f16(w, rows, n)
                    })
                    .collect(),
            ),
        });
        Ok(())
    }

    /// What [`Mlp::forward_one`] reads its weights from.
    pub fn inference_precision(&self) -> InferencePrecision {
        match self.packed {
            None => InferencePrecision::F32,
            Some(Packed::F16(_)) => InferencePrecision::F16,
            Some(Packed::Int8(_)) => InferencePrecision::Int8,
        }
    }

    /// Each layer's weights as the batch-1 path computes with them: the f32 parameters, or
    /// their half or 8-bit copies converted back (row-major, per layer).
    pub fn inference_weights(&self, l: usize) -> Vec<f32> {
        let (w, _) = self.layer(l);
        let (rows, n) = (self.sizes[l + 1], self.sizes[l]);
        match &self.packed {
            None => w.to_vec(),
            Some(Packed::F16(_)) => w
                .iter()
                .map(|&v| crate::matvec::f16_to_f32(crate::matvec::f16_bits(v)))
                .collect(),
            Some(Packed::Int8(q)) => q[l].dequantised(rows, n),
        }
    }

    /// [`Mlp::forward_one`] row by row over `batch` rows of `x` into `out` (`batch × output`):
    /// how a reduced-precision network ([`Mlp::set_inference_precision`]) serves a batch,
    /// each row exactly as deployment computes it.
    ///
    /// # Panics
    /// If `x` or `out` is not `batch` rows wide.
    pub fn forward_one_rows(&self, x: &[f32], batch: usize, ws: &mut MlpWorkspace, out: &mut [f32]) {
        let (i, o) = (self.input_dim(), self.output_dim());
        assert_eq!(x.len(), batch * i, "forward_one_rows: input shape");
        assert_eq!(out.len(), batch * o, "forward_one_rows: output shape");
        for (xr, yr) in x.chunks_exact(i).zip(out.chunks_exact_mut(o)) {
            yr.copy_from_slice(self.forward_one(xr, ws));
        }
    }

    /// Batch-1 inference: allocation-free, single-threaded, and independent of faer's
    /// blocking, so it is the path for per-step control (with f32 or, after
    /// [`Mlp::set_inference_precision`], half weights). Uses `ws.acts` as scratch.
    ///
    /// # Panics
    /// If `x.len() != input` or the workspace was built for another network.
    pub fn forward_one<'w>(&self, x: &[f32], ws: &'w mut MlpWorkspace) -> &'w [f32] {
        assert_eq!(x.len(), self.input_dim(), "forward_one: input shape");
        self.forward_one_layers(0, x, ws)
    }

    /// [`Mlp::forward_one`] from layer `first` on, its input the previous layer's output
    /// already in `ws` (for the split pass, `split.rs`).
    pub(crate) fn forward_one_from<'w>(&self, first: usize, ws: &'w mut MlpWorkspace) -> &'w [f32] {
        self.forward_one_layers(first, &[], ws)
    }

    fn forward_one_layers<'w>(&self, first: usize, x: &[f32], ws: &'w mut MlpWorkspace) -> &'w [f32] {
        assert!(ws.capacity >= 1);
        let last = self.num_layers() - 1;
        for l in first..=last {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w, b) = self.layer(l);
            let (before, after) = ws.acts.split_at_mut(l);
            let input: &[f32] = if l == 0 { x } else { &before[l - 1][..fan_in] };
            let out = &mut after[0][..fan_out];
            match &self.packed {
                None => crate::matvec::matvec_bias(out, w, input, b),
                Some(Packed::F16(h)) => crate::matvec::matvec_bias_f16(out, &h[l], input, b),
                Some(Packed::Int8(q)) => crate::matvec::matvec_bias_int8(out, &q[l], input, b),
            }
            if l < last {
                elu_in_place(out);
            }
        }
        &ws.acts[last][..self.output_dim()]
    }
}

/// Scratch for [`Mlp::input_jacobian`] and [`Mlp::input_jacobian_rows`]: the tangents (or
/// adjoints) of one layer and the next, and the activations of a batch-1 forward pass.
#[derive(Clone, Debug)]
pub struct JacobianWorkspace {
    k: usize,
    m: usize,
    cur: Vec<f32>,
    next: Vec<f32>,
    ws: MlpWorkspace,
}

impl Mlp {
    /// A workspace for Jacobians with respect to `k` input columns (forward mode).
    pub fn jacobian_workspace(&self, k: usize) -> JacobianWorkspace {
        self.jacobian_workspace_rows(k, k)
    }

    /// A workspace for Jacobians of up to `m` output rows with respect to `k` input columns
    /// (reverse mode, [`Mlp::input_jacobian_rows`]; forward mode too).
    pub fn jacobian_workspace_rows(&self, k: usize, m: usize) -> JacobianWorkspace {
        let widest = self.sizes.iter().copied().max().unwrap_or(0);
        let n = widest * k.max(m);
        JacobianWorkspace {
            k,
            m,
            cur: vec![0.0; n],
            next: vec![0.0; n],
            ws: self.workspace(1),
        }
    }

    /// Batch-1 forward pass and the Jacobian of the output rows `rows` with respect to the `k`
    /// input columns `first..first + k`, by reverse mode: one adjoint per selected row pulled
    /// back through every layer (`G ← (G · D_l) · W_l`). Cheaper than [`Mlp::input_jacobian`]
    /// when fewer rows are needed than there are columns' worth of forward tangents. Writes the
    /// whole output to `y` and the Jacobian row-major (`rows.len() × k`) to `jac`.
    /// Allocation-free with a workspace from [`Mlp::jacobian_workspace_rows`].
    ///
    /// # Panics
    /// On shapes that do not match the network or the workspace, or a row out of range.
    pub fn input_jacobian_rows(
        &self,
        x: &[f32],
        rows: &[usize],
        first: usize,
        ws: &mut JacobianWorkspace,
        y: &mut [f32],
        jac: &mut [f32],
    ) {
        let (k, m) = (ws.k, rows.len());
        assert!(m <= ws.m, "input_jacobian_rows: more rows than the workspace holds");
        assert!(
            first + k <= self.input_dim(),
            "input_jacobian_rows: columns out of range"
        );
        assert!(
            rows.iter().all(|&r| r < self.output_dim()),
            "input_jacobian_rows: row out of range"
        );
        assert_eq!(y.len(), self.output_dim(), "input_jacobian_rows: output shape");
        assert_eq!(jac.len(), m * k, "input_jacobian_rows: Jacobian shape");
        y.copy_from_slice(self.forward_one(x, &mut ws.ws));
        let last = self.num_layers() - 1;
        // G = the selected rows of the last layer's weights (m × its fan-in)
        let fan_in = self.sizes[last];
        let (w, _) = self.layer(last);
        for (r, &o) in rows.iter().enumerate() {
            ws.cur[r * fan_in..(r + 1) * fan_in].copy_from_slice(&w[o * fan_in..(o + 1) * fan_in]);
        }
        for l in (0..last).rev() {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let act = &ws.ws.acts[l][..fan_out];
            let (w, _) = self.layer(l);
            let cur = &mut ws.cur[..m * fan_out];
            for row in cur.chunks_exact_mut(fan_out) {
                for (g, &a) in row.iter_mut().zip(act) {
                    *g *= if a > 0.0 { 1.0 } else { a + 1.0 };
                }
            }
            if l == 0 {
                jac.fill(0.0);
                for r in 0..m {
                    let out = &mut jac[r * k..(r + 1) * k];
                    for (j, &g) in cur[r * fan_out..(r + 1) * fan_out].iter().enumerate() {
                        if g != 0.0 {
                            for (o, &wj) in out.iter_mut().zip(&w[j * fan_in + first..j * fan_in + first + k]) {
                                *o += g * wj;
                            }
                        }
                    }
                }
                return;
            }
            let next = &mut ws.next[..m * fan_in];
            next.fill(0.0);
            for r in 0..m {
                let out = &mut next[r * fan_in..(r + 1) * fan_in];
                for (j, &g) in cur[r * fan_out..(r + 1) * fan_out].iter().enumerate() {
                    if g != 0.0 {
                        for (o, &wj) in out.iter_mut().zip(&w[j * fan_in..(j + 1) * fan_in]) {
                            *o += g * wj;
                        }
                    }
                }
            }
            std::mem::swap(&mut ws.cur, &mut ws.next);
        }
        // a single-layer network: the Jacobian is the selected rows' columns
        let (w, _) = self.layer(0);
        let fan_in = self.sizes[0];
        for (r, &o) in rows.iter().enumerate() {
            jac[r * k..(r + 1) * k].copy_from_slice(&w[o * fan_in + first..o * fan_in + first + k]);
        }
    }

    /// Batch-1 forward pass and the Jacobian of the output with respect to the `k` input
    /// columns `first..first + k`, by forward mode: `k` tangents pushed through every layer
    /// (`T_l = D_l · W_l · T_{l−1}`, `D_l` the ELU derivative from its output: 1 where the
    /// output is positive, `y + 1` elsewhere). Writes the output to `y` and the Jacobian
    /// row-major (`output × k`) to `jac`. Allocation-free with a workspace from
    /// [`Mlp::jacobian_workspace`]; forward mode costs `k` tangents where reverse mode would
    /// cost one backward pass per output.
    ///
    /// # Panics
    /// On shapes that do not match the network or the workspace.
    pub fn input_jacobian(&self, x: &[f32], first: usize, ws: &mut JacobianWorkspace, y: &mut [f32], jac: &mut [f32]) {
        let k = ws.k;
        assert!(first + k <= self.input_dim(), "input_jacobian: columns out of range");
        assert_eq!(y.len(), self.output_dim(), "input_jacobian: output shape");
        assert_eq!(jac.len(), self.output_dim() * k, "input_jacobian: Jacobian shape");
        y.copy_from_slice(self.forward_one(x, &mut ws.ws));
        let last = self.num_layers() - 1;
        for l in 0..=last {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w, _) = self.layer(l);
            let next = &mut ws.next[..fan_out * k];
            if l == 0 {
                for i in 0..fan_out {
                    next[i * k..(i + 1) * k].copy_from_slice(&w[i * fan_in + first..i * fan_in + first + k]);
                }
            } else {
                let cur = &ws.cur[..fan_in * k];
                next.fill(0.0);
                for i in 0..fan_out {
                    let row = &w[i * fan_in..(i + 1) * fan_in];
                    let out = &mut next[i * k..(i + 1) * k];
                    for (j, &wij) in row.iter().enumerate() {
                        if wij != 0.0 {
                            for (o, &t) in out.iter_mut().zip(&cur[j * k..(j + 1) * k]) {
                                *o += wij * t;
                            }
                        }
                    }
                }
            }
            if l < last {
                let act = &ws.ws.acts[l][..fan_out];
                for (i, &a) in act.iter().enumerate() {
                    let d = if a > 0.0 { 1.0 } else { a + 1.0 };
                    for v in &mut next[i * k..(i + 1) * k] {
                        *v *= d;
                    }
                }
            }
            std::mem::swap(&mut ws.cur, &mut ws.next);
        }
        jac.copy_from_slice(&ws.cur[..self.output_dim() * k]);
    }
}

/// `out = input · Wᵀ` for the row-major `input` (`rows × fan_in`) and `W` (`fan_out × fan_in`).
fn rows_times_wt(out: &mut [f32], input: &[f32], w: &[f32], fan_in: usize, fp: faer::Par) {
    let rows = input.len() / fan_in;
    let fan_out = w.len() / fan_in;
    matmul(
        MatMut::from_row_major_slice_mut(out, rows, fan_out),
        Accum::Replace,
        MatRef::from_row_major_slice(input, rows, fan_in),
        MatRef::from_row_major_slice(w, fan_out, fan_in).transpose(),
        1.0f32,
        fp,
    );
}
