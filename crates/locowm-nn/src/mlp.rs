//! The multilayer perceptron: `Linear → ELU → … → Linear`, PyTorch layouts and init.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef};
use rand::Rng;

use crate::activation::{bias_act_rows, elu, elu_backward_from_output};
use crate::error::NnError;
use crate::par::{Parallelism, for_output_blocks, for_row_blocks_zip};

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
}

/// Scratch for batched forward and backward passes, sized once for a maximum batch.
/// Reusing it means a training step allocates nothing.
#[derive(Clone, Debug)]
pub struct MlpWorkspace {
    capacity: usize,
    /// Output of each layer (post-activation for hidden layers), `capacity × width`.
    acts: Vec<Vec<f32>>,
    grad_a: Vec<f32>,
    grad_b: Vec<f32>,
    ones: Vec<f32>,
}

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
    /// All parameters, flat and mutable (for an optimiser).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }
    /// Layer `l`'s weight `[out, in]` (row-major) and bias `[out]`.
    pub fn layer(&self, l: usize) -> (&[f32], &[f32]) {
        let (wo, bo) = self.offsets[l];
        let out = self.sizes[l + 1];
        (&self.params[wo..bo], &self.params[bo..bo + out])
    }
    /// Mutable view of layer `l`'s weight and bias.
    pub fn layer_mut(&mut self, l: usize) -> (&mut [f32], &mut [f32]) {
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
        for l in 0..=last {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w, b) = self.layer(l);
            let (before, after) = ws.acts.split_at_mut(l);
            let input: &[f32] = if l == 0 { x } else { &before[l - 1][..batch * fan_in] };
            let out = &mut after[0][..batch * fan_out];
            let act = l < last;
            // out rows = input rows · Wᵀ
            let product = |o: &mut [f32], i: &[f32], fp: faer::Par| {
                let rows = o.len() / fan_out;
                matmul(
                    MatMut::from_row_major_slice_mut(o, rows, fan_out),
                    Accum::Replace,
                    MatRef::from_row_major_slice(i, rows, fan_in),
                    MatRef::from_row_major_slice(w, fan_out, fan_in).transpose(),
                    1.0f32,
                    fp,
                );
            };
            match faer_gemm(par) {
                Some(fp) => {
                    product(out, input, fp);
                    for_row_blocks_zip(out, fan_out, &ws.ones[..batch], 1, par, |o, _| bias_act_rows(o, b, act));
                }
                // Rows are independent: each thread runs its block of rows single-threaded,
                // fusing the product with bias and ELU. No reduction crosses blocks.
                None => for_row_blocks_zip(out, fan_out, input, fan_in, par, |o, i| {
                    product(o, i, faer::Par::Seq);
                    bias_act_rows(o, b, act);
                }),
            }
        }
        &ws.acts[last][..batch * self.output_dim()]
    }

    /// Backward pass for the batch last given to [`Mlp::forward`] with the same `x` and `ws`.
    /// `dout` is ∂L/∂output (`batch × output`). Writes ∂L/∂params into `grads` (overwriting;
    /// same layout as [`Mlp::params`]) and, when `dx` is given, ∂L/∂x into it.
    ///
    /// # Panics
    /// On any shape mismatch.
    #[allow(clippy::too_many_arguments)]
    pub fn backward(
        &self,
        x: &[f32],
        batch: usize,
        ws: &mut MlpWorkspace,
        dout: &[f32],
        grads: &mut [f32],
        mut dx: Option<&mut [f32]>,
        par: Parallelism,
    ) {
        assert_eq!(x.len(), batch * self.input_dim(), "backward: input shape");
        assert_eq!(dout.len(), batch * self.output_dim(), "backward: dout shape");
        assert_eq!(grads.len(), self.params.len(), "backward: grads length");
        if let Some(dx) = dx.as_deref() {
            assert_eq!(dx.len(), x.len(), "backward: dx shape");
        }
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
            // cur holds ∂L/∂z of this layer (ELU' was applied when it was produced).
            let dz: &[f32] = &cur[..batch * fan_out];
            let input: &[f32] = if l == 0 { x } else { &acts[l - 1][..batch * fan_in] };
            let (gw, gb) = grads[wo..bo + fan_out].split_at_mut(bo - wo);
            let ones = &ones[..batch];
            let w = &self.params[wo..bo];
            let shape = (batch, fan_in, fan_out);
            let dst: Option<&mut [f32]> = if l > 0 {
                Some(&mut next[..batch * fan_in])
            } else {
                dx.as_deref_mut()
            };
            let below = (l > 0).then(|| &acts[l - 1][..batch * fan_in]);
            let threads = par.threads();
            match dst {
                // dW and ∂L/∂input cost the same and are independent: on several threads,
                // each half of the pool takes one, so each product stays whole.
                Some(dst) if threads >= 2 && matches!(par, Parallelism::Rayon(_)) => {
                    let (pa, pb) = (
                        Parallelism::Rayon(threads / 2),
                        Parallelism::Rayon(threads - threads / 2),
                    );
                    rayon::join(
                        || weight_grads(gw, gb, dz, input, ones, shape, pa),
                        || input_grads(dst, dz, w, below, shape, pb),
                    );
                }
                Some(dst) => {
                    weight_grads(gw, gb, dz, input, ones, shape, par);
                    input_grads(dst, dz, w, below, shape, par);
                }
                None => weight_grads(gw, gb, dz, input, ones, shape, par),
            }
            if l == 0 {
                break;
            }
            std::mem::swap(&mut cur, &mut next);
        }
    }

    /// Batch-1 inference: allocation-free, single-threaded, and independent of faer's
    /// blocking, so it is the path for per-step control. Uses `ws.acts` as scratch.
    ///
    /// # Panics
    /// If `x.len() != input` or the workspace was built for another network.
    pub fn forward_one<'w>(&self, x: &[f32], ws: &'w mut MlpWorkspace) -> &'w [f32] {
        assert_eq!(x.len(), self.input_dim(), "forward_one: input shape");
        assert!(ws.capacity >= 1);
        let last = self.num_layers() - 1;
        for l in 0..=last {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w, b) = self.layer(l);
            let (before, after) = ws.acts.split_at_mut(l);
            let input: &[f32] = if l == 0 { x } else { &before[l - 1][..fan_in] };
            let out = &mut after[0][..fan_out];
            matvec_bias(out, w, input, b);
            if l < last {
                for v in out.iter_mut() {
                    *v = elu(*v);
                }
            }
        }
        &ws.acts[last][..self.output_dim()]
    }
}

/// `dW = dzᵀ · input` and `db = 1ᵀ · dz` for one layer, `shape = (batch, fan_in, fan_out)`;
/// split over blocks of output units (no sum shared between threads) or, under
/// [`Parallelism::FaerGemm`], one product on faer's parallel GEMM.
fn weight_grads(
    gw: &mut [f32],
    gb: &mut [f32],
    dz: &[f32],
    input: &[f32],
    ones: &[f32],
    (batch, fan_in, fan_out): (usize, usize, usize),
    par: Parallelism,
) {
    // output units o0..o0+n: gw block = dz[:, o0..]ᵀ · input, gb block = 1ᵀ · dz[:, o0..]
    let block = |o0: usize, gw: &mut [f32], gb: &mut [f32], fp: faer::Par| {
        let n = gb.len();
        let dz_blk = MatRef::from_row_major_slice(dz, batch, fan_out).subcols(o0, n);
        matmul(
            MatMut::from_row_major_slice_mut(gw, n, fan_in),
            Accum::Replace,
            dz_blk.transpose(),
            MatRef::from_row_major_slice(input, batch, fan_in),
            1.0f32,
            fp,
        );
        matmul(
            MatMut::from_row_major_slice_mut(gb, 1, n),
            Accum::Replace,
            MatRef::from_row_major_slice(ones, 1, batch),
            dz_blk,
            1.0f32,
            faer::Par::Seq,
        );
    };
    match faer_gemm(par) {
        Some(fp) => block(0, gw, gb, fp),
        None => for_output_blocks(gw, gb, fan_in, batch * fan_out, par, |o0, gw, gb| {
            block(o0, gw, gb, faer::Par::Seq)
        }),
    }
}

/// `∂L/∂input = dz · W` for one layer, then, when `below` (the layer's input activations)
/// is given, ELU' of the layer below; split over blocks of rows.
fn input_grads(
    dst: &mut [f32],
    dz: &[f32],
    w: &[f32],
    below: Option<&[f32]>,
    (_batch, fan_in, fan_out): (usize, usize, usize),
    par: Parallelism,
) {
    // rows of dst from the same rows of dz: dst = dz · W
    let rows = |d: &mut [f32], z: &[f32], fp: faer::Par| {
        let r = d.len() / fan_in;
        matmul(
            MatMut::from_row_major_slice_mut(d, r, fan_in),
            Accum::Replace,
            MatRef::from_row_major_slice(z, r, fan_out),
            MatRef::from_row_major_slice(w, fan_out, fan_in),
            1.0f32,
            fp,
        );
    };
    match faer_gemm(par) {
        Some(fp) => rows(dst, dz, fp),
        None => for_row_blocks_zip(dst, fan_in, dz, fan_out, par, |d, z| rows(d, z, faer::Par::Seq)),
    }
    if let Some(below) = below {
        for_row_blocks_zip(dst, fan_in, below, fan_in, par, elu_backward_from_output);
    }
}

/// `out = W·x + b` for a row-major `W` of shape `[out.len(), x.len()]`, with eight
/// independent accumulators per row so LLVM can vectorise the dot products.
fn matvec_bias(out: &mut [f32], w: &[f32], x: &[f32], b: &[f32]) {
    let n = x.len();
    pulp::Arch::new().dispatch(
        #[inline(always)]
        || {
            for ((o, row), bias) in out.iter_mut().zip(w.chunks_exact(n)).zip(b) {
                let mut acc = [0.0f32; 16];
                let (rc, rr) = row.split_at(n - n % 16);
                let (xc, xr) = x.split_at(n - n % 16);
                for (r16, x16) in rc.chunks_exact(16).zip(xc.chunks_exact(16)) {
                    for k in 0..16 {
                        acc[k] += r16[k] * x16[k];
                    }
                }
                let mut s = 0.0f32;
                for (r, xv) in rr.iter().zip(xr) {
                    s += r * xv;
                }
                *o = acc.iter().sum::<f32>() + s + bias;
            }
        },
    );
}
