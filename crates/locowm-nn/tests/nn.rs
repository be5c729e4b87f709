//! Integration tests of locowm-nn: gradients against finite differences, batched vs batch-1
//! inference, initialisation, and safetensors round trips and rejections.

use std::path::Path;

use locowm_nn::{Mlp, MlpConfig, NnError, Parallelism, Rng, SeedableRng, TensorFile};

fn net(sizes: &[usize], seed: u64) -> Mlp {
    Mlp::new(&MlpConfig::new(sizes), &mut Rng::seed_from_u64(seed))
}

fn inputs(n: usize, seed: u64) -> Vec<f32> {
    use locowm_nn::RngExt;
    let mut r = Rng::seed_from_u64(seed);
    (0..n).map(|_| r.random_range(-2.0f32..2.0)).collect()
}

/// L = Σ w ⊙ y with fixed weights w, evaluated in f64 for the finite differences.
fn loss(m: &Mlp, x: &[f32], batch: usize, w: &[f32]) -> f64 {
    let mut ws = m.workspace(batch);
    let y = m.forward(x, batch, &mut ws, Parallelism::Seq);
    y.iter().zip(w).map(|(a, b)| (*a as f64) * (*b as f64)).sum()
}

#[test]
fn gradients_match_finite_differences() {
    let sizes = [5, 7, 6, 3];
    let batch = 4;
    let mut m = net(&sizes, 1);
    let x = inputs(batch * 5, 2);
    let w = inputs(batch * 3, 3);
    let mut ws = m.workspace(batch);
    m.forward(&x, batch, &mut ws, Parallelism::Seq);
    let mut g = vec![0.0f32; m.params().len()];
    let mut dx = vec![0.0f32; x.len()];
    m.backward(&x, batch, &mut ws, &w, &mut g, Some(&mut dx), Parallelism::Seq);

    let h = 1e-2f32;
    let mut worst = 0.0f64;
    for i in 0..m.params().len() {
        let p0 = m.params()[i];
        m.params_mut()[i] = p0 + h;
        let lp = loss(&m, &x, batch, &w);
        m.params_mut()[i] = p0 - h;
        let lm = loss(&m, &x, batch, &w);
        m.params_mut()[i] = p0;
        let fd = (lp - lm) / (2.0 * h as f64);
        worst = worst.max((fd - g[i] as f64).abs() / (1.0 + fd.abs()));
    }
    assert!(worst < 2e-3, "parameter gradient error {worst}");
    let mut worst = 0.0f64;
    for i in 0..x.len() {
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[i] += h;
        xm[i] -= h;
        let fd = (loss(&m, &xp, batch, &w) - loss(&m, &xm, batch, &w)) / (2.0 * h as f64);
        worst = worst.max((fd - dx[i] as f64).abs() / (1.0 + fd.abs()));
    }
    assert!(worst < 2e-3, "input gradient error {worst}");
}

#[test]
fn batch_one_path_matches_batched_forward() {
    let m = net(&[262, 512, 256, 128, 16], 4);
    let batch = 8;
    let x = inputs(batch * 262, 5);
    let mut ws = m.workspace(batch);
    let y = m.forward(&x, batch, &mut ws, Parallelism::Seq).to_vec();
    let mut ws1 = m.workspace(1);
    for r in 0..batch {
        let y1 = m.forward_one(&x[r * 262..(r + 1) * 262], &mut ws1);
        for (a, b) in y1.iter().zip(&y[r * 16..(r + 1) * 16]) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }
}

/// Half-precision inference: the batch-1 pass reads the rounded weights (close to f32, not
/// equal), batched passes and the parameters stay f32, a parameter write returns the network to
/// f32, and a weight beyond half's range is refused by layer and index.
#[test]
fn half_precision_inference() {
    use locowm_nn::InferencePrecision::{F16, F32};
    let mut m = net(&[262, 512, 256, 128, 16], 4);
    let x = inputs(262, 5);
    let mut ws = m.workspace(1);
    let exact = m.forward_one(&x, &mut ws).to_vec();
    let params = m.params().to_vec();
    assert_eq!(m.inference_precision(), F32);
    m.set_inference_precision(F16).unwrap();
    assert_eq!(m.inference_precision(), F16);
    assert_eq!(m.params(), &params[..], "the f32 parameters are kept");
    let half = m.forward_one(&x, &mut ws).to_vec();
    let err = exact
        .iter()
        .zip(&half)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(err > 0.0 && err < 2e-3, "half-weight error {err}");
    let batched = m.forward(&x, 1, &mut m.workspace(1), Parallelism::Seq).to_vec();
    assert!(
        batched.iter().zip(&exact).all(|(a, b)| (a - b).abs() < 1e-5),
        "batched passes stay f32"
    );
    m.params_mut()[0] += 0.0;
    assert_eq!(m.inference_precision(), F32, "a parameter write drops the half copy");
    m.layer_mut(1).0[7] = 1e5;
    let e = m.set_inference_precision(F16).unwrap_err().to_string();
    assert!(e.contains("layer 1 weight 7") && e.contains("100000"), "{e}");
    assert_eq!(m.inference_precision(), F32);
}

/// 8-bit inference: the batch-1 pass reads the quantised weights (close to f32; equal to f32
/// arithmetic on the dequantised weights up to the 15-bit input rounding), the f32 parameters
/// and batched passes are untouched, and a non-finite weight or a layer wider than the kernel
/// takes is refused by name.
#[test]
fn int8_inference() {
    use locowm_nn::InferencePrecision::{F32, Int8};
    let mut m = net(&[262, 512, 256, 128, 16], 4);
    let x = inputs(262, 5);
    let mut ws = m.workspace(1);
    let exact = m.forward_one(&x, &mut ws).to_vec();
    let params = m.params().to_vec();
    m.set_inference_precision(Int8).unwrap();
    assert_eq!(m.inference_precision(), Int8);
    assert_eq!(m.params(), &params[..]);
    let q = m.forward_one(&x, &mut ws).to_vec();
    let again = m.forward_one(&x, &mut ws).to_vec();
    assert_eq!(q, again, "deterministic");
    let err = exact.iter().zip(&q).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    let scale = exact.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
    assert!(
        err > 0.0 && err < 0.02 * scale.max(1.0),
        "8-bit error {err} (outputs up to {scale})"
    );
    // the same network with its weights replaced by the dequantised ones, in f32
    let mut deq = m.clone();
    for l in 0..m.num_layers() {
        let w = m.inference_weights(l);
        deq.layer_mut(l).0.copy_from_slice(&w);
    }
    assert_eq!(deq.inference_precision(), F32);
    let on_deq = deq.forward_one(&x, &mut deq.workspace(1)).to_vec();
    let rounding = q.iter().zip(&on_deq).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(
        rounding < err / 4.0,
        "input rounding {rounding} against weight rounding {err}"
    );
    let batched = m.forward(&x, 1, &mut m.workspace(1), Parallelism::Seq).to_vec();
    assert!(batched.iter().zip(&exact).all(|(a, b)| (a - b).abs() < 1e-5));
    m.layer_mut(2).0[3] = f32::NAN;
    let e = m.set_inference_precision(Int8).unwrap_err().to_string();
    assert!(e.contains("layer 2 weight 3") && e.contains("finite"), "{e}");
    let mut wide = net(&[1025, 4], 1);
    let e = wide.set_inference_precision(Int8).unwrap_err().to_string();
    assert!(e.contains("layer 0") && e.contains("1025") && e.contains("1024"), "{e}");
    assert_eq!(wide.inference_precision(), F32);
}

/// A non-finite input reaches the output at every precision, batch 1 and batched: no layer
/// (ELU included: ELU(NaN) was 0 before session 27) turns it into a finite action.
#[test]
fn a_non_finite_input_is_never_hidden() {
    use locowm_nn::InferencePrecision;
    for p in InferencePrecision::ALL {
        let mut m = net(&[20, 16, 8, 3], 6);
        m.set_inference_precision(p).unwrap();
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let mut x = inputs(20, 7);
            x[11] = bad;
            let y = m.forward_one(&x, &mut m.workspace(1)).to_vec();
            assert!(y.iter().all(|v| !v.is_finite()), "{}: input {bad} gave {y:?}", p.name());
            let y = m.forward(&x, 1, &mut m.workspace(1), Parallelism::Seq).to_vec();
            assert!(y.iter().any(|v| !v.is_finite()), "batched: input {bad} gave {y:?}");
        }
    }
}

#[test]
fn parallel_forward_and_backward_equal_sequential() {
    // two hidden layers, input gradients, and a batch that is no multiple of the backward's
    // 256-row sub-block nor of the forward's 1024-row one (sequential: 1024 + 1024 + 252
    // rows; 2 tasks: 1024 + 126 each; 3 tasks: 767 each)
    let m = net(&[64, 128, 48, 32], 6);
    let batch = 2300;
    let x = inputs(batch * 64, 7);
    let dout = inputs(batch * 32, 8);
    let run = |par: Parallelism| {
        let mut ws = m.workspace(batch);
        let y = m.forward(&x, batch, &mut ws, par).to_vec();
        let mut g = vec![0.0f32; m.params().len()];
        let mut dx = vec![0.0f32; x.len()];
        m.backward(&x, batch, &mut ws, &dout, &mut g, Some(&mut dx), par);
        (y, g, dx)
    };
    let (ys, gs, dxs) = run(Parallelism::Seq);
    let close = |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(u, v)| (u - v).abs() <= 1e-4 * (1.0 + u.abs()));
    for threads in [2, 3] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        // row tasks against the whole-layer products on faer's GEMM: two independent codes
        for par in [Parallelism::Rayon(threads), Parallelism::FaerGemm(threads)] {
            let (yp, gp, dxp) = pool.install(|| run(par));
            assert!(close(&ys, &yp), "{par:?} forward");
            assert!(close(&gs, &gp), "{par:?} parameter gradients");
            assert!(close(&dxs, &dxp), "{par:?} input gradients");
        }
        // the row tasks give the same numbers run after run
        let a = pool.install(|| run(Parallelism::Rayon(threads)));
        let b = pool.install(|| run(Parallelism::Rayon(threads)));
        assert!(a == b, "deterministic for a given thread count");
    }
}

#[test]
#[should_panic(expected = "batch differs from the forward pass")]
fn backward_rejects_another_batch() {
    let m = net(&[4, 8, 2], 1);
    let mut ws = m.workspace(8);
    m.forward(&inputs(32, 2), 8, &mut ws, Parallelism::Seq);
    let mut g = vec![0.0f32; m.params().len()];
    m.backward(
        &inputs(16, 3),
        4,
        &mut ws,
        &inputs(8, 4),
        &mut g,
        None,
        Parallelism::Seq,
    );
}

#[test]
fn init_follows_pytorch_bounds_and_zero_output() {
    let m = net(&[100, 50, 4], 9);
    let (w0, b0) = m.layer(0);
    assert!(w0.iter().chain(b0).all(|v| v.abs() <= 0.1));
    assert!(w0.iter().any(|v| v.abs() > 0.09), "uses the full ±1/√fan_in range");
    let cfg = MlpConfig {
        sizes: vec![10, 8, 3],
        zero_init_output: true,
    };
    let z = Mlp::new(&cfg, &mut Rng::seed_from_u64(1));
    let mut ws = z.workspace(1);
    assert!(z.forward_one(&inputs(10, 1), &mut ws).iter().all(|&v| v == 0.0));
    let (w1, _) = z.layer(0);
    assert!(w1.iter().any(|&v| v != 0.0));
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("locowm-nn-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

#[test]
fn save_load_round_trip_is_bit_exact() {
    let m = net(&[262, 512, 256, 128, 16], 10);
    let p = tmp("rt.safetensors");
    m.save(&p).unwrap();
    let back = Mlp::load(&p).unwrap();
    assert_eq!(m.sizes(), back.sizes());
    assert!(
        m.params()
            .iter()
            .zip(back.params())
            .all(|(a, b)| a.to_bits() == b.to_bits())
    );
    let f = TensorFile::load(&p).unwrap();
    assert_eq!(f.tensors["0.weight"].shape, vec![512, 262]);
    assert_eq!(f.tensors["6.bias"].shape, vec![16]);
    assert_eq!(f.metadata["architecture"], "[262,512,256,128,16]");
    assert_eq!(f.metadata["activation"], "elu");
}

fn expect_err(p: &Path, field: &str) {
    match Mlp::load(p) {
        Err(NnError::Checkpoint { field: f, .. }) => assert_eq!(f, field, "wrong field reported"),
        other => panic!("expected a checkpoint error on {field}, got {other:?}"),
    }
}

#[test]
fn malformed_files_are_rejected_with_the_field() {
    let m = net(&[4, 3, 2], 11);
    let good = tmp("good.safetensors");
    m.save(&good).unwrap();
    let bytes = std::fs::read(&good).unwrap();

    let p = tmp("trunc.safetensors");
    std::fs::write(&p, &bytes[..bytes.len() - 5]).unwrap();
    expect_err(&p, "file");
    std::fs::write(&p, &bytes[..3]).unwrap();
    expect_err(&p, "file");
    expect_err(&tmp("does-not-exist.safetensors"), "file");

    let mut f = TensorFile::load(&good).unwrap();
    let t = f.tensors.remove("2.weight").unwrap();
    f.tensors.insert(
        "2.weight".into(),
        locowm_nn::Tensor {
            shape: vec![3, 2],
            data: t.data,
        },
    );
    let p = tmp("shape.safetensors");
    f.save(&p).unwrap();
    expect_err(&p, "2.weight");

    let mut f = TensorFile::load(&good).unwrap();
    let t = f.tensors.remove("0.bias").unwrap();
    f.tensors.insert("0.b".into(), t);
    let p = tmp("name.safetensors");
    f.save(&p).unwrap();
    expect_err(&p, "0.bias");

    let mut f = TensorFile::load(&good).unwrap();
    f.metadata.insert("activation".into(), "relu".into());
    let p = tmp("act.safetensors");
    f.save(&p).unwrap();
    expect_err(&p, "activation");

    // a valid safetensors file whose tensor is f64
    let data = [0u8; 8 * 6];
    let view = safetensors::tensor::TensorView::new(safetensors::Dtype::F64, vec![3, 2], &data).unwrap();
    let bytes = safetensors::serialize([("2.weight", view)], None).unwrap();
    let p = tmp("dtype.safetensors");
    std::fs::write(&p, bytes).unwrap();
    expect_err(&p, "2.weight");
}

/// Issue 19, item 3: the same contents give the same bytes however they were built, so a
/// checkpoint's sha256 identifies it; the bytes are a valid safetensors file.
#[test]
fn issue_19_same_contents_same_bytes() {
    let mut a = TensorFile::default();
    let mut b = TensorFile::default();
    let keys = ["zeta", "alpha", "format", "architecture", "iteration", "m"];
    for k in keys {
        a.metadata.insert(k.into(), format!("v-{k}"));
    }
    for k in keys.iter().rev() {
        b.metadata.insert(k.to_string(), format!("v-{k}"));
    }
    a.insert("w", &[2, 2], &[1.0, 2.0, 3.0, 4.0]);
    a.insert("b", &[3], &[5.0, 6.0, 7.0]);
    b.insert("b", &[3], &[5.0, 6.0, 7.0]);
    b.insert("w", &[2, 2], &[1.0, 2.0, 3.0, 4.0]);
    let bytes = a.to_bytes();
    assert_eq!(bytes, b.to_bytes());
    // header: 8-byte length, JSON padded to a multiple of 8, metadata first
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    assert_eq!(n % 8, 0);
    let header = std::str::from_utf8(&bytes[8..8 + n]).unwrap();
    assert!(
        header.starts_with("{\"__metadata__\":{\"alpha\":\"v-alpha\""),
        "{header}"
    );
    assert_eq!(bytes.len(), 8 + n + 7 * 4);
    // the reference parser reads it, and so do we, bit for bit
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    assert_eq!(st.tensor("w").unwrap().shape(), &[2, 2]);
    let back = TensorFile::from_bytes(Path::new("x"), &bytes).unwrap();
    assert_eq!(back, a);
    // metadata that needs escaping survives
    let mut c = TensorFile::default();
    c.metadata.insert("cfg".into(), "{\"a\": \"q\\\"uote\"}\n".into());
    assert_eq!(TensorFile::from_bytes(Path::new("x"), &c.to_bytes()).unwrap(), c);
}

/// Issue 19, item 4: a weights file holding NaN or ±∞ is an error naming the tensor.
#[test]
fn issue_19_non_finite_weights_are_rejected() {
    let m = net(&[4, 3, 2], 12);
    let good = tmp("finite.safetensors");
    m.save(&good).unwrap();
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut f = TensorFile::load(&good).unwrap();
        f.tensors.get_mut("2.bias").unwrap().data[1] = bad;
        let p = tmp("nonfinite.safetensors");
        f.save(&p).unwrap();
        expect_err(&p, "2.bias");
        let e = Mlp::load(&p).unwrap_err().to_string();
        assert!(e.contains("non-finite") && e.contains("nonfinite.safetensors"), "{e}");
    }
}

/// Loads our file into `torch.nn.Sequential` and compares a forward pass to 1e-5.
/// Runs only with `LOCOWM_PYTHON_TESTS=1`. `LOCOWM_PYTHON` picks an interpreter that has
/// torch and safetensors; without it the test installs them from PyPI into `target/pyenv`
/// with `bench/python/setup.sh`.
#[test]
fn torch_sequential_loads_our_file() {
    if std::env::var("LOCOWM_PYTHON_TESTS").as_deref() != Ok("1") {
        eprintln!("skipped: set LOCOWM_PYTHON_TESTS=1 to run the PyTorch interop test");
        return;
    }
    let m = net(&[262, 512, 256, 128, 16], 12);
    let p = tmp("torch.safetensors");
    m.save(&p).unwrap();
    let batch = 16;
    let x = inputs(batch * 262, 13);
    let mut ws = m.workspace(batch);
    let y = m.forward(&x, batch, &mut ws, Parallelism::Seq).to_vec();
    let mut io = TensorFile::default();
    io.insert("x", &[batch, 262], &x);
    io.insert("y", &[batch, 16], &y);
    let io_path = tmp("io.safetensors");
    io.save(&io_path).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let python = match std::env::var("LOCOWM_PYTHON") {
        Ok(p) => p,
        Err(_) => {
            let out = std::process::Command::new("bash")
                .arg(root.join("bench/python/setup.sh"))
                .arg(root.join("target/pyenv"))
                .output()
                .expect("running bench/python/setup.sh");
            assert!(
                out.status.success(),
                "setup.sh failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            String::from_utf8_lossy(&out.stdout).trim().to_string()
        }
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/torch_interop.py");
    let out = std::process::Command::new(python)
        .arg(script)
        .arg(&p)
        .arg(&io_path)
        .output()
        .expect("running python");
    eprintln!("{}", String::from_utf8_lossy(&out.stdout).trim());
    assert!(
        out.status.success(),
        "torch interop failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn empty_batch_in_an_empty_workspace() {
    let m = net(&[4, 8, 2], 1);
    let mut ws = m.workspace(0);
    assert!(m.forward(&[], 0, &mut ws, Parallelism::Seq).is_empty());
    let mut g = vec![1.0f32; m.params().len()];
    m.backward(&[], 0, &mut ws, &[], &mut g, None, Parallelism::Seq);
    assert!(g.iter().all(|v| *v == 0.0), "no rows, no gradient");
}

/// Issue 19, item 6: `atomic_write` never replaces a device or a folder, leaves no temporary
/// file behind, and names the path in its errors.
#[test]
fn issue_19_atomic_write_replaces_only_regular_files() {
    use locowm_nn::atomic_write;
    if Path::new("/dev/full").exists() {
        let e = atomic_write(Path::new("/dev/full"), b"x").unwrap_err().to_string();
        assert!(e.contains("/dev/full") && e.contains("not a regular file"), "{e}");
        assert!(!Path::new("/dev/full").is_file(), "the device node was replaced");
    }
    let dir = tmp("aw-dir");
    std::fs::create_dir_all(&dir).unwrap();
    let e = atomic_write(&dir, b"x").unwrap_err().to_string();
    assert!(e.contains("aw-dir"), "{e}");
    assert!(dir.is_dir());
    // a parent that is a file: the error names the path and nothing is left over (in a
    // directory of its own: the other tests write their files beside each other in parallel)
    let own = tmp("aw-leftovers");
    std::fs::create_dir_all(&own).unwrap();
    let file = own.join("aw-file");
    atomic_write(&file, b"old").unwrap();
    atomic_write(&file, b"new").unwrap();
    assert_eq!(std::fs::read(&file).unwrap(), b"new");
    let below = file.join("child");
    let e = atomic_write(&below, b"x").unwrap_err().to_string();
    assert!(e.contains("aw-file"), "{e}");
    let parent = file.parent().unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(parent)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

/// Property-style (issue 19): two thousand corruptions of a weights file — header bytes
/// changed, the length prefix altered, the file cut — load as an error naming the file or
/// a tensor, or as a valid network; none panics.
#[test]
fn mutated_safetensors_never_panic() {
    let m = net(&[6, 5, 3], 13);
    let good = tmp("fuzz-good.safetensors");
    m.save(&good).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let header = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize + 8;
    let mut rng = <locowm_nn::Rng as locowm_nn::SeedableRng>::seed_from_u64(0x9E37_79B9_7F4A_7C15u64);
    let mut next = |n: usize| locowm_nn::RngExt::random_range(&mut rng, 0..n.max(1));
    let p = tmp("fuzz.safetensors");
    let mut refused = 0;
    for k in 0..2000 {
        let mut b = bytes.clone();
        match k % 4 {
            0 => {
                let i = 8 + next(header - 8);
                let alphabet = b"{}[]\":,0123456789.-eE \\nulltrue";
                b[i] = alphabet[next(alphabet.len())];
            }
            1 => {
                let i = next(8);
                b[i] = b[i].wrapping_add(1 + next(255) as u8);
            }
            2 => b.truncate(next(b.len())),
            _ => {
                let i = next(b.len());
                b[i] ^= 1 << next(8);
            }
        }
        std::fs::write(&p, &b).unwrap();
        match std::panic::catch_unwind(|| Mlp::load(&p)) {
            Ok(Ok(_)) => {}
            Ok(Err(NnError::Checkpoint { path, .. })) => {
                assert_eq!(path, p);
                refused += 1;
            }
            Ok(Err(e)) => panic!("unexpected error kind {e}"),
            Err(_) => panic!("a corrupted file panicked the loader (mutation {k})"),
        }
    }
    assert!(refused > 1000, "{refused}");
}
