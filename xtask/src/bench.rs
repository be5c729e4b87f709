//! `cargo xtask bench …`: throughput benchmarks with medians and same-run peers.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use locowm_nn::{Adam, Mlp, MlpConfig, Parallelism, Rng, RngExt, SeedableRng};
use serde_json::{Value, json};

use crate::Flags;

pub(crate) fn run(args: &[String]) -> Result<()> {
    let Some(which) = args.first() else {
        bail!("bench needs a target: nn or ppo")
    };
    let mut flags = Flags::new(&args[1..]);
    match which.as_str() {
        "nn" => {
            let as_json = flags.switch("--json");
            let torch = flags.value("--torch")?;
            let rounds: usize = flags.parsed("--rounds")?.unwrap_or(if torch.is_some() { 5 } else { 1 });
            flags.finish()?;
            if rounds == 0 {
                bail!("--rounds must be at least 1");
            }
            bench_nn(as_json, torch, rounds)
        }
        "ppo" => {
            let as_json = flags.switch("--json");
            let seeds: u64 = flags.parsed("--seeds")?.unwrap_or(3);
            let steps: u64 = flags.parsed("--steps")?.unwrap_or(200_000);
            flags.finish()?;
            bench_ppo(as_json, seeds, steps)
        }
        "sim" => {
            let as_json = flags.switch("--json");
            let steps: usize = flags.parsed("--steps")?.unwrap_or(300);
            flags.finish()?;
            bench_sim(as_json, steps)
        }
        other => bail!("unknown bench {other:?}: expected sim, nn or ppo"),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

/// Median samples/s of `f` over `repeats` timed calls after one warm-up.
fn rate(samples: usize, repeats: usize, mut f: impl FnMut()) -> f64 {
    f();
    let v = (0..repeats)
        .map(|_| {
            let t = Instant::now();
            f();
            samples as f64 / t.elapsed().as_secs_f64()
        })
        .collect();
    median(v)
}

fn random(n: usize, rng: &mut Rng) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

fn bench_nn(as_json: bool, torch: Option<String>, rounds: usize) -> Result<()> {
    // Rounds alternate ours and the peer so that both see the same drift of this noisy
    // machine; each figure is the median over rounds, and each ratio the median of the
    // per-round ratios (ours over the peer measured right after it).
    let mut ours: Vec<Vec<Value>> = Vec::new();
    let mut peers: Vec<Value> = Vec::new();
    for _ in 0..rounds {
        ours.push(nn_cases()?);
        if let Some(python) = &torch {
            peers.push(torch_cases(python)?);
        }
    }
    let mut cases = ours[0].clone();
    for (k, c) in cases.iter_mut().enumerate() {
        let v: Vec<f64> = ours.iter().map(|r| r[k]["samples_per_s"].as_f64().unwrap()).collect();
        c["samples_per_s"] = json!(median(v.clone()));
        c["rounds"] = json!(rounds);
        if c.get("latency_us").is_some() {
            c["latency_us"] = json!(1e6 / median(v.clone()));
        }
        let mut t = Vec::new();
        let mut ratio = Vec::new();
        for (r, peer) in peers.iter().enumerate() {
            let hit = peer["cases"]
                .as_array()
                .into_iter()
                .flatten()
                .find(|p| p["name"] == c["name"] && p["threads"] == c["threads"]);
            if let Some(x) = hit.and_then(|p| p["samples_per_s"].as_f64()) {
                t.push(x);
                ratio.push(v[r] / x);
            }
        }
        if !t.is_empty() {
            c["torch_samples_per_s"] = json!(median(t));
            c["ratio_vs_torch"] = json!(median(ratio));
        }
    }
    let mut out = json!({"bench": "nn", "cases": cases, "rounds": rounds});
    if let Some(p) = peers.first() {
        out["torch_version"] = p["torch"].clone();
    }
    if as_json {
        println!("{out}");
    } else {
        println!(
            "{:<22} {:>7} {:>14} {:>14} {:>7}",
            "case", "threads", "samples/s", "torch", "ratio"
        );
        for c in out["cases"].as_array().unwrap() {
            println!(
                "{:<22} {:>7} {:>14.0} {:>14} {:>7}",
                c["name"].as_str().unwrap(),
                c["threads"],
                c["samples_per_s"].as_f64().unwrap(),
                c.get("torch_samples_per_s")
                    .and_then(Value::as_f64)
                    .map_or("-".into(), |v| format!("{v:.0}")),
                c.get("ratio_vs_torch")
                    .and_then(Value::as_f64)
                    .map_or("-".into(), |v| format!("{v:.2}")),
            );
        }
    }
    Ok(())
}

/// One pass over every case of our networks.
fn nn_cases() -> Result<Vec<Value>> {
    let nets = [
        ("actor", vec![262, 512, 256, 128, 16]),
        ("critic", vec![488, 512, 256, 128, 1]),
    ];
    let mut cases = Vec::new();
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
        let par = if threads == 1 {
            Parallelism::Seq
        } else {
            Parallelism::Rayon(threads)
        };
        pool.install(|| {
            let mut rng = Rng::seed_from_u64(0);
            for (name, sizes) in &nets {
                let mut m = Mlp::new(&MlpConfig::new(sizes), &mut rng);
                let x = random(1024 * sizes[0], &mut rng);
                let mut ws = m.workspace(6144);
                let r = rate(1024, 15, || {
                    m.forward(&x, 1024, &mut ws, par);
                });
                cases.push(json!({"name": format!("{name}_forward_b1024"), "threads": threads, "samples_per_s": r}));
                let xb = random(6144 * sizes[0], &mut rng);
                let g = random(6144 * sizes.last().unwrap(), &mut rng);
                let mut grads = vec![0.0f32; m.params().len()];
                let mut opt = Adam::new(m.params().len());
                let r = rate(6144, 9, || {
                    m.forward(&xb, 6144, &mut ws, par);
                    m.backward(&xb, 6144, &mut ws, &g, &mut grads, None, par);
                    opt.step(m.params_mut(), &grads, 1e-3);
                });
                cases.push(json!({"name": format!("{name}_train_b6144"), "threads": threads, "samples_per_s": r}));
                if threads > 1 {
                    // the same step with faer's own parallel GEMM for every product
                    let p = Parallelism::FaerGemm(threads);
                    let r = rate(6144, 9, || {
                        m.forward(&xb, 6144, &mut ws, p);
                        m.backward(&xb, 6144, &mut ws, &g, &mut grads, None, p);
                        opt.step(m.params_mut(), &grads, 1e-3);
                    });
                    cases.push(json!({"name": format!("{name}_train_b6144_faergemm"), "threads": threads, "samples_per_s": r}));
                }
                if threads == 1 {
                    let x1 = random(sizes[0], &mut rng);
                    let mut ws1 = m.workspace(1);
                    let r = rate(100, 15, || {
                        for _ in 0..100 {
                            std::hint::black_box(m.forward_one(&x1, &mut ws1));
                        }
                    });
                    cases.push(json!({"name": format!("{name}_forward_b1"), "threads": 1, "samples_per_s": r, "latency_us": 1e6 / r}));
                }
            }
        });
    }
    Ok(cases)
}

/// One run of the PyTorch peer script.
fn torch_cases(python: &str) -> Result<Value> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../bench/torch_mlp.py");
    let o = std::process::Command::new(python)
        .arg(script)
        .output()
        .with_context(|| format!("running {python}"))?;
    if !o.status.success() {
        bail!("torch peer failed: {}", String::from_utf8_lossy(&o.stderr));
    }
    serde_json::from_slice(&o.stdout).context("torch peer output")
}

fn bench_ppo(as_json: bool, seeds: u64, steps: u64) -> Result<()> {
    use locowm_ppo::pendulum::{PendulumRun, evaluate, runner};
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut runs = Vec::new();
    for seed in 0..seeds {
        let run = PendulumRun {
            env_steps: steps,
            ..Default::default()
        };
        let (ret, wall, done) = pool.install(|| {
            let t = Instant::now();
            let mut r = runner(&run, seed);
            let total = run.env_steps.div_ceil((run.envs * run.ppo.steps_per_env) as u64);
            let bar = locowm_ppo::progress_bar(total, 0);
            while r.env_steps < run.env_steps {
                let log = r.iterate();
                bar.set_position(r.iteration);
                bar.set_message(log.summary());
            }
            bar.finish_and_clear();
            let wall = t.elapsed().as_secs_f64();
            (evaluate(&mut r.ac, 50, 1_000_000 + seed), wall, r.env_steps)
        });
        if !as_json {
            eprintln!("seed {seed}: {done} env steps, deterministic 50-episode return {ret:.1}, {wall:.1} s");
        }
        runs.push(json!({"seed": seed, "env_steps": done, "eval_return_mean": ret, "wall_s": wall}));
    }
    let out = json!({"bench": "ppo", "task": "pendulum", "threads": 1, "runs": runs});
    println!("{out}");
    Ok(())
}

fn bench_sim(as_json: bool, steps: usize) -> Result<()> {
    use locowm_sim::{EnvConfig, Go2wVecEnv, RobotModel, TerrainChoice, default_urdf};
    let model = RobotModel::load(&default_urdf())?;
    let all = rayon::current_num_threads();
    let mut cases = Vec::new();
    // The four required cases, then the 64-env rough case with rapier's default of one PGS
    // iteration as the baseline the solver setting is compared against.
    let mut plan = Vec::new();
    for (envs, threads) in [(1usize, 1usize), (64, all)] {
        for (terrain, choice) in [("flat", TerrainChoice::Flat), ("rough", TerrainChoice::Rough)] {
            plan.push((envs, threads, terrain, choice, 2usize));
        }
    }
    plan.push((64, all, "rough", TerrainChoice::Rough, 1));
    for (envs, threads, terrain, choice, pgs) in plan {
        {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
            let rate = pool.install(|| {
                let cfg = EnvConfig {
                    terrain: choice,
                    pgs_iterations: pgs,
                    ..Default::default()
                };
                let mut env = Go2wVecEnv::new(cfg, model.clone(), envs);
                env.reset(0);
                let mut rng = Rng::seed_from_u64(1);
                let actions: Vec<Vec<f32>> = (0..16)
                    .map(|_| (0..envs * 16).map(|_| rng.random_range(-0.5f32..0.5)).collect())
                    .collect();
                let n = if envs == 1 { steps * 8 } else { steps };
                for a in actions.iter().take(8) {
                    env.step(a);
                }
                let reps: Vec<f64> = (0..5)
                    .map(|_| {
                        let t = Instant::now();
                        for i in 0..n / 5 {
                            env.step(&actions[i % actions.len()]);
                        }
                        (n / 5 * envs) as f64 / t.elapsed().as_secs_f64()
                    })
                    .collect();
                median(reps)
            });
            let name = format!("{envs}env_{terrain}{}", if pgs == 2 { "" } else { "_pgs1" });
            if !as_json {
                eprintln!("{name:>28}, {threads} threads: {rate:>8.0} control steps/s");
            }
            cases.push(
                json!({"name": name, "envs": envs, "threads": threads, "terrain": terrain,
                              "pgs_iterations": pgs, "control_steps_per_s": rate}),
            );
        }
    }
    println!("{}", json!({"bench": "sim", "cases": cases}));
    Ok(())
}
