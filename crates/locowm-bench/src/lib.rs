//! locowm-bench: the measurements behind `cargo xtask bench …` — MLP throughput against the
//! PyTorch peer, PPO on Pendulum, simulator throughput against the MuJoCo peer, and per-step
//! latency of WM-QP and the deploy tick (with the PyTorch peer) — each with medians and its
//! peer in the same run. Results go to stdout as one JSON line, a readable table to stderr
//! unless `as_json`. xtask only parses flags and calls these.
//!
//! It sits above every other locowm crate; nothing but xtask depends on it.
#![warn(missing_docs)]

use std::time::Instant;

use anyhow::{Context, Result, bail};
use locowm_nn::{Adam, Mlp, MlpConfig, Parallelism, Rng, RngExt, SeedableRng};
use serde_json::{Value, json};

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

/// MLP forward and training throughput (actor 262-512-256-128-16, critic 488-512-256-128-1)
/// on 1 and 2 threads; with `torch`, the PyTorch peer in the same run, `rounds` paired rounds.
pub fn bench_nn(as_json: bool, torch: Option<String>, rounds: usize) -> Result<()> {
    // Paired measurement: in every round each case is timed on our side and on the peer's
    // right after one another (which goes first alternates by round), so both see the same
    // state of this noisy machine; each figure is the median over rounds, and each ratio
    // the median of the per-round ratios.
    let mut cases = nn_cases()?;
    let mut peer = torch.as_deref().map(TorchPeer::start).transpose()?;
    let mut ours: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    let mut theirs: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    for round in 0..rounds {
        for (k, c) in cases.iter_mut().enumerate() {
            let p = peer.as_mut().filter(|_| c.peer);
            match p {
                Some(p) if round % 2 == 1 => {
                    theirs[k].push(p.measure(&c.name, c.threads)?);
                    ours[k].push((c.run)());
                }
                Some(p) => {
                    ours[k].push((c.run)());
                    theirs[k].push(p.measure(&c.name, c.threads)?);
                }
                None => ours[k].push((c.run)()),
            }
        }
    }
    let mut out_cases = Vec::new();
    for (k, c) in cases.iter().enumerate() {
        let v = median(ours[k].clone());
        let mut j = json!({"name": c.name, "threads": c.threads, "samples_per_s": v, "rounds": rounds});
        if c.latency {
            j["latency_us"] = json!(1e6 / v);
        }
        if !theirs[k].is_empty() {
            let ratio = ours[k].iter().zip(&theirs[k]).map(|(a, b)| a / b).collect();
            j["torch_samples_per_s"] = json!(median(theirs[k].clone()));
            j["ratio_vs_torch"] = json!(median(ratio));
        }
        out_cases.push(j);
    }
    let mut out = json!({"bench": "nn", "cases": out_cases, "rounds": rounds});
    if let Some(p) = &peer {
        out["torch_version"] = json!(p.version);
        out["method"] = json!("paired: each case ours and torch back to back, order alternating by round");
    }
    if as_json {
        println!("{out}");
    } else {
        println!(
            "{:<28} {:>7} {:>14} {:>14} {:>7}",
            "case", "threads", "samples/s", "torch", "ratio"
        );
        for c in out["cases"].as_array().unwrap() {
            println!(
                "{:<28} {:>7} {:>14.0} {:>14} {:>7}",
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

/// One benchmark case of our networks: `run` times it once (median samples/s of its repeats).
struct NnCase {
    name: String,
    threads: usize,
    /// The torch peer has this case.
    peer: bool,
    /// Batch-1 latency case.
    latency: bool,
    run: Box<dyn FnMut() -> f64>,
}

/// Every case, each with its own network, data and thread pool, built once.
fn nn_cases() -> Result<Vec<NnCase>> {
    let nets = [
        ("actor", vec![262usize, 512, 256, 128, 16]),
        ("critic", vec![488, 512, 256, 128, 1]),
    ];
    let mut cases = Vec::new();
    let mut rng = Rng::seed_from_u64(0);
    for threads in [1usize, 2] {
        let pool = std::sync::Arc::new(rayon::ThreadPoolBuilder::new().num_threads(threads).build()?);
        let par = if threads == 1 {
            Parallelism::Seq
        } else {
            Parallelism::Rayon(threads)
        };
        for (name, sizes) in &nets {
            let case = |kind: &str, peer: bool, latency: bool, run: Box<dyn FnMut() -> f64>| NnCase {
                name: format!("{name}_{kind}"),
                threads,
                peer,
                latency,
                run,
            };
            let m = std::sync::Arc::new(Mlp::new(&MlpConfig::new(sizes), &mut rng));
            let x = random(1024 * sizes[0], &mut rng);
            let (mut ws, p, mm) = (m.workspace(1024), pool.clone(), m.clone());
            cases.push(case(
                "forward_b1024",
                true,
                false,
                Box::new(move || {
                    p.install(|| {
                        rate(1024, 15, || {
                            mm.forward(&x, 1024, &mut ws, par);
                        })
                    })
                }),
            ));
            let modes: &[(&str, Parallelism, bool)] = if threads > 1 {
                // the same step with faer's own parallel GEMM for every product
                &[
                    ("train_b6144", par, true),
                    ("train_b6144_faergemm", Parallelism::FaerGemm(threads), false),
                ]
            } else {
                &[("train_b6144", par, true)]
            };
            for &(kind, pm, peer) in modes {
                let xb = random(6144 * sizes[0], &mut rng);
                let g = random(6144 * sizes.last().unwrap(), &mut rng);
                let (mut mm, m) = (Mlp::clone(&m), m.clone());
                let (mut ws, p) = (mm.workspace(6144), pool.clone());
                let mut grads = vec![0.0f32; mm.params().len()];
                cases.push(case(
                    kind,
                    peer,
                    false,
                    Box::new(move || {
                        // every measurement starts from the same weights and a fresh Adam, as
                        // the peer does: steps on drifted weights run into other arithmetic
                        // (saturated ELUs, subnormal gradients), so the rounds would differ
                        mm.params_mut().copy_from_slice(m.params());
                        let mut opt = Adam::new(mm.params().len());
                        p.install(|| {
                            rate(6144, 9, || {
                                mm.forward(&xb, 6144, &mut ws, pm);
                                mm.backward(&xb, 6144, &mut ws, &g, &mut grads, None, pm);
                                opt.step(mm.params_mut(), &grads, 1e-3);
                            })
                        })
                    }),
                ));
            }
            if threads == 1 {
                // f32 (the peer has it) and the deploy tick's 8-bit weights (PyTorch has no
                // 8-bit batch-1 path)
                use locowm_nn::InferencePrecision::{F32, Int8};
                for (kind, precision, peer) in [("forward_b1", F32, true), ("forward_b1_int8", Int8, false)] {
                    let mut mm = Mlp::clone(&m);
                    mm.set_inference_precision(precision)?;
                    let (x1, mut ws1, p) = (random(sizes[0], &mut rng), mm.workspace(1), pool.clone());
                    cases.push(case(
                        kind,
                        peer,
                        true,
                        Box::new(move || {
                            p.install(|| {
                                rate(100, 15, || {
                                    for _ in 0..100 {
                                        std::hint::black_box(mm.forward_one(&x1, &mut ws1));
                                    }
                                })
                            })
                        }),
                    ));
                }
            }
        }
    }
    Ok(cases)
}

/// The PyTorch peer script in its paired mode (`bench/torch_mlp.py --serve`): one case per
/// request, the networks built once.
struct TorchPeer {
    child: std::process::Child,
    stdin: std::process::ChildStdin,
    stdout: std::io::BufReader<std::process::ChildStdout>,
    version: String,
}

impl TorchPeer {
    fn start(python: &str) -> Result<Self> {
        use std::process::{Command, Stdio};
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../bench/torch_mlp.py");
        let mut child = Command::new(python)
            .arg(script)
            .arg("--serve")
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("--torch {python}: starting the peer {script}"))?;
        let stdin = child.stdin.take().context("torch peer stdin")?;
        let stdout = std::io::BufReader::new(child.stdout.take().context("torch peer stdout")?);
        let mut peer = Self {
            child,
            stdin,
            stdout,
            version: String::new(),
        };
        let hello = peer.reply()?;
        peer.version = hello["torch"]
            .as_str()
            .context("torch peer: first line has no \"torch\" version")?
            .to_string();
        Ok(peer)
    }

    fn reply(&mut self) -> Result<Value> {
        use std::io::BufRead;
        let mut line = String::new();
        if self.stdout.read_line(&mut line)? == 0 {
            bail!("torch peer exited early (its error is above)");
        }
        serde_json::from_str(&line).with_context(|| format!("torch peer printed {line:?}"))
    }

    fn measure(&mut self, name: &str, threads: usize) -> Result<f64> {
        use std::io::Write;
        writeln!(self.stdin, "{name} {threads}")?;
        self.stdin.flush()?;
        let r = self.reply()?;
        r["samples_per_s"]
            .as_f64()
            .with_context(|| format!("torch peer: no samples_per_s for {name} ({threads} threads): {r}"))
    }
}

impl Drop for TorchPeer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// PPO on Pendulum-v1 for seeds `0..seeds`: the deterministic 50-episode return after `steps`
/// environment steps and the wall time.
pub fn bench_ppo(
    as_json: bool,
    seeds: u64,
    steps: u64,
    progress: &mut (dyn FnMut(u64, u64, &str) + Send),
) -> Result<()> {
    let mut runs = Vec::new();
    for seed in 0..seeds {
        let t = Instant::now();
        let (ret, done) = pendulum_return(seed, steps, progress)?;
        let wall = t.elapsed().as_secs_f64();
        if !as_json {
            eprintln!("seed {seed}: {done} env steps, deterministic 50-episode return {ret:.1}, {wall:.1} s");
        }
        runs.push(json!({"seed": seed, "env_steps": done, "eval_return_mean": ret, "wall_s": wall}));
    }
    let out = json!({"bench": "ppo", "task": "pendulum", "threads": 1, "runs": runs});
    println!("{out}");
    Ok(())
}

/// PPO on Pendulum-v1 with the default recipe for `steps` environment steps on one thread;
/// the deterministic 50-episode mean return and the steps taken.
pub fn pendulum_return(seed: u64, steps: u64, progress: &mut (dyn FnMut(u64, u64, &str) + Send)) -> Result<(f32, u64)> {
    use locowm_ppo::pendulum::{PendulumRun, evaluate, runner};
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let run = PendulumRun {
        env_steps: steps,
        ..Default::default()
    };
    Ok(pool.install(|| {
        let mut r = runner(&run, seed);
        let total = run.env_steps.div_ceil((run.envs * run.ppo.steps_per_env) as u64);
        while r.env_steps < run.env_steps {
            let log = r.iterate();
            progress(r.iteration, total, &log.summary());
        }
        (evaluate(&mut r.ac, 50, 1_000_000 + seed), r.env_steps)
    }))
}

/// Median control steps/s of `envs` robots on `choice` ground stepping random actions, on a
/// pool of `threads`.
fn sim_rate(
    model: &locowm_sim::RobotModel,
    choice: locowm_sim::TerrainChoice,
    envs: usize,
    threads: usize,
    steps: usize,
    stepping: &locowm_sim::EnvConfig,
) -> Result<f64> {
    use locowm_sim::{EnvConfig, Go2wVecEnv};
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    Ok(pool.install(|| {
        let cfg = EnvConfig {
            terrain: choice,
            ..stepping.clone()
        };
        let mut env = Go2wVecEnv::new(cfg, model.clone(), envs);
        env.reset(0);
        let mut rng = Rng::seed_from_u64(1);
        let actions: Vec<Vec<f32>> = (0..16)
            .map(|_| (0..envs * 16).map(|_| rng.random_range(-0.5f32..0.5)).collect())
            .collect();
        for a in actions.iter().take(8) {
            env.step(a);
        }
        let reps: Vec<f64> = (0..5)
            .map(|_| {
                let t = Instant::now();
                for i in 0..steps / 5 {
                    env.step(&actions[i % actions.len()]);
                }
                (steps / 5 * envs) as f64 / t.elapsed().as_secs_f64()
            })
            .collect();
        median(reps)
    }))
}

/// Control steps/s of the simulator on flat and rough ground (1 robot on 1 thread, 64 on all
/// threads), at the default stepping (4 × 5 ms) and, on rough ground, with one PGS iteration
/// and at the coarse option (2 × 10 ms, [`EnvConfig::coarse_stepping`]); with `mujoco`, paired
/// rounds against the MuJoCo peer at both steppings.
///
/// [`EnvConfig::coarse_stepping`]: locowm_sim::EnvConfig::coarse_stepping
pub fn bench_sim(as_json: bool, steps: usize, mujoco: Option<String>, rounds: usize) -> Result<()> {
    use locowm_sim::{EnvConfig, RobotModel, TerrainChoice, default_urdf};
    let model = RobotModel::load(&default_urdf())?;
    let all = rayon::current_num_threads();
    let fine = EnvConfig::default();
    let coarse = EnvConfig::default().coarse_stepping();
    let mut cases = Vec::new();
    if let Some(python) = mujoco {
        for (terrain, choice) in [("flat", TerrainChoice::Flat), ("rough", TerrainChoice::Rough)] {
            let mut by_stepping = Vec::new();
            for (stepping, cfg) in [("4x5ms", &fine), ("2x10ms", &coarse)] {
                let scene = MujocoScene::write(terrain, cfg)?;
                let (mut ours, mut theirs, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
                for round in 0..rounds {
                    // paired: the two sides run back to back, the first alternating by round;
                    // both in control steps/s (physics steps/s ÷ steps per control step)
                    let mut pair = [0.0f64; 2];
                    for side in [round % 2, 1 - round % 2] {
                        pair[side] = if side == 0 {
                            sim_rate(&model, choice, 64, all, steps, cfg)?
                        } else {
                            scene.measure(&python, 64, all, steps)? / cfg.decimation as f64
                        };
                    }
                    if !as_json {
                        eprintln!(
                            "round {round} {terrain:>5} {stepping:>6}: locowm-sim {:>7.0}, MuJoCo {:>7.0} physics steps/s, ratio {:.3}",
                            pair[0] * cfg.decimation as f64,
                            pair[1] * cfg.decimation as f64,
                            pair[0] / pair[1]
                        );
                    }
                    ours.push(pair[0]);
                    theirs.push(pair[1]);
                    ratios.push(pair[0] / pair[1]);
                }
                let (o, t, r) = (median(ours.clone()), median(theirs.clone()), median(ratios.clone()));
                let d = cfg.decimation as f64;
                if !as_json {
                    eprintln!(
                        "{terrain:>5} {stepping:>6}, 64 robots, {all} threads / {all} processes: ours {:.0}, MuJoCo {:.0} physics steps/s, ratio {r:.3} (median of {rounds})",
                        o * d,
                        t * d
                    );
                }
                by_stepping.push((o, t));
                cases.push(json!({"name": format!("64env_{terrain}_{stepping}_vs_mujoco"), "envs": 64,
                    "threads": all, "terrain": terrain, "physics_dt": cfg.physics_dt,
                    "physics_steps_per_control_step": cfg.decimation, "pgs_iterations": cfg.pgs_iterations,
                    "prediction_distance": cfg.prediction_distance,
                    "ours_physics_steps_per_s": o * d, "mujoco_physics_steps_per_s": t * d,
                    "ours_control_steps_per_s": o, "mujoco_control_steps_per_s": t, "ratio": r,
                    "rounds": {"ours_control_steps_per_s": ours, "mujoco_control_steps_per_s": theirs, "ratio": ratios}}));
            }
            // ours at the coarse option against MuJoCo at the default stepping, per control step
            let cross = by_stepping[1].0 / by_stepping[0].1;
            if !as_json {
                eprintln!(
                    "{terrain:>5}: ours at 2 x 10 ms against MuJoCo at 4 x 5 ms, control steps/s: {cross:.3} (medians)"
                );
            }
            cases.push(
                json!({"name": format!("64env_{terrain}_2x10ms_vs_mujoco_4x5ms"), "terrain": terrain,
                "ours_control_steps_per_s": by_stepping[1].0, "mujoco_control_steps_per_s": by_stepping[0].1,
                "ratio": cross}),
            );
        }
        println!("{}", json!({"bench": "sim", "peer": "mujoco", "cases": cases}));
        return Ok(());
    }
    // The four required cases, then 64 envs on rough ground with rapier's default of one PGS
    // iteration (the baseline the solver setting is compared against), at the coarse option and
    // with two solver substeps.
    let pgs1 = EnvConfig {
        pgs_iterations: 1,
        ..EnvConfig::default()
    };
    let mut plan = Vec::new();
    for (envs, threads) in [(1usize, 1usize), (64, all)] {
        for (terrain, choice) in [("flat", TerrainChoice::Flat), ("rough", TerrainChoice::Rough)] {
            plan.push((envs, threads, terrain, choice, "", &fine));
        }
    }
    // two rapier substeps per 5 ms step, the option the one-substep default is weighed against
    // (docs/decisions.md, "Leg PD and solver substeps")
    let substeps2 = EnvConfig {
        solver_iterations: 2,
        ..EnvConfig::default()
    };
    plan.push((64, all, "rough", TerrainChoice::Rough, "_pgs1", &pgs1));
    plan.push((64, all, "rough", TerrainChoice::Rough, "_2x10ms", &coarse));
    plan.push((64, all, "rough", TerrainChoice::Rough, "_substeps2", &substeps2));
    for (envs, threads, terrain, choice, suffix, cfg) in plan {
        let n = if envs == 1 { steps * 8 } else { steps };
        let rate = sim_rate(&model, choice, envs, threads, n, cfg)?;
        let name = format!("{envs}env_{terrain}{suffix}");
        if !as_json {
            eprintln!("{name:>28}, {threads} threads: {rate:>8.0} control steps/s");
        }
        cases.push(
            json!({"name": name, "envs": envs, "threads": threads, "terrain": terrain,
            "physics_dt": cfg.physics_dt, "physics_steps_per_control_step": cfg.decimation,
            "pgs_iterations": cfg.pgs_iterations, "solver_iterations": cfg.solver_iterations, "prediction_distance": cfg.prediction_distance,
            "control_steps_per_s": rate}),
        );
    }
    println!("{}", json!({"bench": "sim", "cases": cases}));
    Ok(())
}

/// The MuJoCo peer's scene: the same URDF, gains, steps, action path and ground as
/// locowm-sim's, written for `bench/python/mujoco_sim.py`.
struct MujocoScene {
    path: std::path::PathBuf,
}

impl MujocoScene {
    fn write(terrain: &str, stepping: &locowm_sim::EnvConfig) -> Result<Self> {
        use locowm_sim::terrain::TerrainGrid;
        use locowm_sim::{Actuation, PhysicsConfig, default_urdf, workspace_root};
        let dir = workspace_root().0.join("target").join("bench-sim");
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        let grid = if terrain == "rough" {
            TerrainGrid::rough()
        } else {
            TerrainGrid::flat()
        };
        let map = grid.build();
        let act = Actuation::default();
        let physics = PhysicsConfig::default();
        let (dt, decimation) = (stepping.physics_dt, stepping.decimation);
        let control_dt = stepping.control_dt();
        // spawn as the vector env does: the column tile centres of row 0, 0.45 m above the
        // highest ground within ±1 m
        let spawn: Vec<[f32; 3]> = (0..grid.columns.len())
            .map(|col| {
                let (x, y) = grid.tile_centre(0, col);
                let z = (0..=20)
                    .flat_map(|i| (0..=20).map(move |j| (i, j)))
                    .map(|(i, j)| map.height_at(x - 1.0 + 0.1 * i as f32, y - 1.0 + 0.1 * j as f32))
                    .fold(f32::MIN, f32::max);
                [x, y, z + 0.45]
            })
            .collect();
        let mut scene = json!({
            "urdf": default_urdf(), "dt": dt, "substeps": decimation,
            "kp": act.leg_kp, "kd": act.leg_kd, "wheel_kd": act.wheel_kd,
            "effort_limit": act.effort_limit, "q0": act.q0,
            "leg_scale": locowm_sim::spec::LEG_ACTION_SCALE, "wheel_scale": locowm_sim::spec::WHEEL_ACTION_SCALE,
            "alpha_leg": locowm_sim::lowpass_alpha(locowm_sim::spec::LEG_FILTER_HZ, control_dt),
            "alpha_wheel": locowm_sim::lowpass_alpha(locowm_sim::spec::WHEEL_FILTER_HZ, control_dt),
            "friction": physics.ground_friction, "spawn": spawn,
        });
        if terrain == "rough" {
            let heights = dir.join("rough-heights.f32");
            let bytes: Vec<u8> = map.h.iter().flat_map(|v| v.to_le_bytes()).collect();
            locowm_nn::atomic_write(&heights, &bytes)?;
            scene["heights"] = json!(heights);
            scene["nx"] = json!(map.nx);
            scene["ny"] = json!(map.ny);
            scene["res"] = json!(map.res);
            scene["x0"] = json!(map.x0);
            scene["y0"] = json!(map.y0);
        }
        let path = dir.join(format!("mujoco-{terrain}-{decimation}x{:.0}ms.json", dt * 1000.0));
        locowm_nn::atomic_write(&path, serde_json::to_string_pretty(&scene)?.as_bytes())?;
        Ok(Self { path })
    }

    /// Physics steps/s of `robots` robots split over `processes` MuJoCo processes running at
    /// once (the sum of their rates).
    fn measure(&self, python: &str, robots: usize, processes: usize, steps: usize) -> Result<f64> {
        use std::process::{Command, Stdio};
        let script = locowm_sim::workspace_root().0.join("bench/python/mujoco_sim.py");
        let children: Vec<_> = (0..processes)
            .map(|p| {
                let share = robots / processes + usize::from(p < robots % processes);
                Command::new(python)
                    .arg(&script)
                    .arg(&self.path)
                    .arg(share.to_string())
                    .arg((steps / 5).to_string())
                    .arg("5")
                    .stdout(Stdio::piped())
                    .stderr(Stdio::inherit())
                    .spawn()
                    .with_context(|| format!("--mujoco {python}: starting {}", script.display()))
            })
            .collect::<Result<_>>()?;
        let mut total = 0.0;
        for c in children {
            let out = c.wait_with_output()?;
            if !out.status.success() {
                bail!(
                    "--mujoco {python}: the peer failed ({}); its error is above",
                    out.status
                );
            }
            let text = String::from_utf8_lossy(&out.stdout);
            let v: Value = serde_json::from_str(text.trim()).with_context(|| {
                format!(
                    "--mujoco {python}: the peer printed {:?}, not its JSON line",
                    text.trim()
                )
            })?;
            total += v["physics_steps_per_s"]
                .as_f64()
                .filter(|r| r.is_finite() && *r > 0.0)
                .with_context(|| format!("--mujoco {python}: no positive physics_steps_per_s in {v}"))?;
        }
        Ok(total)
    }
}

fn percentiles(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99), v[v.len() - 1])
}

/// How often this thread loses the CPU, measured in a timing loop: for `seconds`, consecutive
/// `Instant::now` readings further apart than `threshold_us` count as one interruption (a timer
/// interrupt, the hypervisor running something else, a preemption). A computation of `t` µs is
/// hit with probability ≈ `per_second · t · 1e-6`; once that exceeds 1 %, its p99 reads the
/// computation plus an interruption, whatever the code does. Returns (interruptions per second,
/// their median and p99 length in µs).
pub fn interruption_probe(seconds: f64, threshold_us: f64) -> (f64, f64, f64) {
    probe_with(seconds, threshold_us, || ())
}

/// [`interruption_probe`] with `between` run between consecutive readings (a no-op there).
fn probe_with(seconds: f64, threshold_us: f64, mut between: impl FnMut()) -> (f64, f64, f64) {
    let start = Instant::now();
    let mut prev = start;
    let mut gaps = Vec::with_capacity(1 << 16);
    loop {
        between();
        let now = Instant::now();
        let gap = (now - prev).as_secs_f64() * 1e6;
        if gap > threshold_us && gaps.len() < gaps.capacity() {
            gaps.push(gap);
        }
        prev = now;
        if (now - start).as_secs_f64() >= seconds {
            break;
        }
    }
    let per_s = gaps.len() as f64 / seconds;
    if gaps.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let (p50, p99, _) = percentiles(gaps);
    (per_s, p50, p99)
}

/// Per-step latency, batch 1 (single-threaded paths), of the base policy, the LocoWM composition
/// (base, world model, adapter; the adapter's weights drawn at random: the latency does not
/// depend on them), the world model's forecast Jacobian alone, and WM-QP (base, forecast,
/// Jacobian, QP), on observations recorded from the base policy driving on flat ground.
pub fn bench_wmqp(as_json: bool, stage1: &std::path::Path, wmqp_profile: &std::path::Path, steps: usize) -> Result<()> {
    use locowm_adapter::checkpoint::{CheckpointDir, Verify};
    use locowm_adapter::{Controller, MlpController, ResidualController};
    use locowm_sim::{EnvConfig, Go2wVecEnv, RobotModel, TerrainChoice, default_urdf};
    let ck = CheckpointDir::open(stage1, Verify::Manifest)?;
    let actor = ck.actor()?;
    let wm = ck.substate_model("world_model.safetensors")?;
    let cfg = locowm_train::wmqp::WmQpConfig::from_toml_file(wmqp_profile)?;
    let model = RobotModel::load(&default_urdf())?;
    let settings = cfg.settings(&model);
    // observations of the base policy following a speed step, so the QPs see accelerations
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let obs: Vec<Vec<f32>> = pool.install(|| {
        let mut env = Go2wVecEnv::new(
            EnvConfig {
                terrain: TerrainChoice::Flat,
                ..Default::default()
            },
            model.clone(),
            1,
        );
        env.set_command_profile(Some(locowm_sim::commands::CommandProfile::Steps {
            values: vec![0.0, 1.0, -1.0, 1.0, 0.0],
            hold_s: 2.0,
        }));
        env.reset(3);
        let mut base = MlpController::new(actor.clone());
        let mut a = vec![0.0f32; 16];
        (0..steps)
            .map(|_| {
                let o = env.observations().0.to_vec();
                base.act(&o, 1, &mut a);
                env.step(&a);
                o
            })
            .collect()
    });
    let mut rng = Rng::seed_from_u64(7);
    let adapter = Mlp::new(&MlpConfig::new(&[locowm_sim::spec::ADAPTER_IN, 256, 128, 16]), &mut rng);
    type Case<'a> = (&'a str, Box<dyn FnMut(&[f32])>);
    let mut cases: Vec<Case> = Vec::new();
    let mut base = MlpController::new(actor.clone());
    let mut out = vec![0.0f32; 16];
    cases.push(("base policy", Box::new(move |o| base.act(o, 1, &mut out))));
    let mut locowm = ResidualController::new(actor.clone(), wm.clone(), adapter);
    let mut out = vec![0.0f32; 16];
    cases.push((
        "LocoWM (base + world model + adapter)",
        Box::new(move |o| locowm.act(o, 1, &mut out)),
    ));
    let mut wm_j = wm.clone();
    let mut base_j = MlpController::new(actor.clone());
    let (mut ab, mut z, mut j) = (vec![0.0f32; 16], vec![0.0f32; 45], vec![0.0f32; 45 * 16]);
    cases.push((
        "base + forecast + full Jacobian (forward mode, 16 tangents)",
        Box::new(move |o| {
            base_j.act(o, 1, &mut ab);
            wm_j.forecast_jacobian(o, &ab, &mut z, &mut j);
        }),
    ));
    let mut wm_r = wm.clone();
    let mut base_r = MlpController::new(actor.clone());
    let rows: Vec<usize> = (0..5).flat_map(|k| [9 * k + 6, 9 * k + 7]).collect();
    let (mut ab, mut z, mut j) = (vec![0.0f32; 16], vec![0.0f32; 45], vec![0.0f32; 10 * 16]);
    cases.push((
        "base + forecast + gravity-x/y rows (reverse mode, 10 adjoints)",
        Box::new(move |o| {
            base_r.act(o, 1, &mut ab);
            wm_r.forecast_jacobian_rows(o, &ab, &rows, &mut z, &mut j);
        }),
    ));
    let qp = std::rc::Rc::new(std::cell::RefCell::new(locowm_adapter::wmqp::WmQpController::new(
        actor, wm, settings,
    )?));
    let mut out = vec![0.0f32; 16];
    let in_case = qp.clone();
    cases.push((
        "WM-QP (base + forecast + Jacobian + clarabel QP)",
        Box::new(move |o| in_case.borrow_mut().act(o, 1, &mut out)),
    ));
    let mut rows = Vec::new();
    {
        for (name, f) in &mut cases {
            for o in obs.iter().take(20) {
                f(o);
            }
            let t: Vec<f64> = obs
                .iter()
                .map(|o| {
                    let t0 = Instant::now();
                    f(o);
                    t0.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            let (p50, p99, max) = percentiles(t);
            if !as_json {
                eprintln!("{name:>50}: p50 {p50:>8.1} µs, p99 {p99:>8.1} µs, max {max:>8.1} µs");
            }
            rows.push(json!({"case": name, "p50_us": p50, "p99_us": p99, "max_us": max}));
        }
    }
    drop(cases);
    let c = qp.borrow().counters();
    if !as_json {
        eprintln!(
            "WM-QP: {} QPs solved, {} infeasible, {} failed, {} non-finite",
            c.solved, c.infeasible, c.failed, c.nonfinite
        );
    }
    println!(
        "{}",
        json!({"bench": "wmqp", "steps": steps, "threads": 1, "cases": rows, "qp": c})
    );
    Ok(())
}

/// Latency of one full deploy tick (`Runtime::tick`: observation build from the raw frame,
/// the controller, the action path and clamps), batch 1, on frames recorded from the base
/// policy following speed steps on flat ground with the payload; Base, LocoWM (the real world
/// model, an adapter of random weights: the latency does not depend on them) with f32 and with
/// half weights, and WM-QP; with `--torch`, the same three LocoWM networks in PyTorch eager
/// (`inference_mode`, 1 thread) on the recorded observations, in the same run. `case` keeps
/// only the runtimes whose name contains it (for a profiler), and then skips the action-error
/// comparisons.
pub fn bench_deploy(
    as_json: bool,
    stage1: &std::path::Path,
    wmqp_profile: &std::path::Path,
    ticks: usize,
    torch: Option<&str>,
    case: Option<&str>,
) -> Result<()> {
    use locowm_adapter::ResidualController;
    use locowm_adapter::checkpoint::{CheckpointDir, Verify};
    use locowm_deploy::io::{max_action_difference, record_frames, tick_latency};
    use locowm_deploy::{Runtime, RuntimeConfig};
    use locowm_eval::deploy_sim::{DeployScenario, SimRobot};
    use locowm_nn::InferencePrecision;
    use locowm_sim::{RobotModel, default_urdf};
    let model = RobotModel::load(&default_urdf())?;
    let ck = CheckpointDir::open(stage1, Verify::Manifest)?;
    let sc = DeployScenario {
        seconds: ticks as f32 * 0.02,
        command: locowm_sim::commands::CommandProfile::Steps {
            values: vec![0.0, 1.0, -1.0, 1.0, 0.0],
            hold_s: 3.0,
        },
        ..DeployScenario::default()
    };
    let mut base = Runtime::load(stage1, RuntimeConfig::default())?;
    let frames = record_frames(&mut base, &mut SimRobot::new(sc.env(model)), ticks);
    let mut rng = Rng::seed_from_u64(7);
    let adapter = Mlp::new(&MlpConfig::new(&[locowm_sim::spec::ADAPTER_IN, 256, 128, 16]), &mut rng);
    let (actor, wm) = (ck.actor()?, ck.substate_model("world_model.safetensors")?);
    let locowm_with = |p: InferencePrecision, prime: bool| -> Result<Runtime> {
        let (mut a, mut w, mut r) = (actor.clone(), wm.clone(), adapter.clone());
        for net in [&mut a, &mut w.net, &mut r] {
            net.set_inference_precision(p)?;
        }
        let c = ResidualController::new(a, w, r);
        let cfg = RuntimeConfig {
            prime,
            ..RuntimeConfig::default()
        };
        Ok(Runtime::new(Box::new(c), "LocoWM".into(), cfg))
    };
    let locowm = |p: InferencePrecision| locowm_with(p, false);
    let wmqp_dir = locowm_sim::workspace_root().0.join("target/bench-deploy/wmqp");
    let cfg = locowm_train::wmqp::WmQpConfig::from_toml_file(wmqp_profile)?;
    locowm_train::wmqp::make_wmqp(stage1, &cfg, &RobotModel::load(&default_urdf())?, &wmqp_dir)?;
    let mut runtimes = vec![
        ("Base Policy", base),
        ("LocoWM (random adapter)", locowm(InferencePrecision::F32)?),
        ("LocoWM (random adapter), f16 weights", locowm(InferencePrecision::F16)?),
        (
            "LocoWM (random adapter), 8-bit weights",
            locowm(InferencePrecision::Int8)?,
        ),
        (
            "LocoWM (random adapter), primed",
            locowm_with(InferencePrecision::F32, true)?,
        ),
        (
            "LocoWM (random adapter), 8-bit weights, primed",
            locowm_with(InferencePrecision::Int8, true)?,
        ),
        ("WM-QP", Runtime::load(&wmqp_dir, RuntimeConfig::default())?),
    ];
    if let Some(c) = case {
        runtimes.retain(|(name, _)| name.contains(c));
        if runtimes.is_empty() {
            bail!(
                "--case {c:?} matches no deploy case (names contain e.g. \"Base Policy\", \"8-bit weights, primed\", \"WM-QP\")"
            );
        }
    }
    // the machine's own interruptions, measured on this thread before the ticks
    let (per_s, gap_p50, gap_p99) = interruption_probe(2.0, 2.0);
    if !as_json {
        eprintln!(
            "{:>46}: {per_s:.0} interruptions/s of this thread (gaps > 2 µs in a timing loop), median {gap_p50:.1} µs, p99 {gap_p99:.1} µs; a 20-µs tick is hit {:.1} % of the time",
            "machine",
            per_s * 20e-6 * 100.0
        );
    }
    let mut rows = Vec::new();
    for (name, rt) in &mut runtimes {
        let l = tick_latency(rt, &frames).context("no frames recorded to time")?;
        if !as_json {
            eprintln!(
                "{name:>46}: one tick p50 {:>7.1} µs, p99 {:>7.1} µs, max {:>8.1} µs; with prepare_next p50 {:>7.1}, p99 {:>7.1}",
                l.p50_us, l.p99_us, l.max_us, l.period_p50_us, l.period_p99_us
            );
        }
        rows.push(json!({
            "case": name,
            "p50_us": l.p50_us,
            "p99_us": l.p99_us,
            "max_us": l.max_us,
            "period_p50_us": l.period_p50_us,
            "period_p99_us": l.period_p99_us,
            "counters": rt.counters().into_iter().map(|(k, v)| json!({k: v})).collect::<Vec<_>>(),
        }));
    }
    // what half and 8-bit weights cost in action, on the real base policy and world model
    let mut out = json!({
        "case_filter": case,
        "bench": "deploy", "ticks": frames.len(), "batch": 1, "cases": rows,
        "interruptions": {"per_second": per_s, "p50_us": gap_p50, "p99_us": gap_p99, "threshold_us": 2.0},
    });
    for p in [InferencePrecision::F16, InferencePrecision::Int8] {
        if case.is_some() {
            break;
        }
        let error = max_action_difference(&mut locowm(InferencePrecision::F32)?, &mut locowm(p)?, &frames);
        let (name, label) = (p.name(), format!("LocoWM {} weights", p.name()));
        if !as_json {
            eprintln!("{label:>46}: max |a_{name} − a_f32| {error:.2e} (raw action units)");
        }
        out[format!("locowm_{}_max_action_error", p.name())] = json!(error);
    }
    // what priming costs in action: against the same precision unprimed, and 8-bit primed
    // against f32 unprimed
    for (p, q, key) in [
        (
            InferencePrecision::F32,
            InferencePrecision::F32,
            "locowm_primed_max_action_error",
        ),
        (
            InferencePrecision::Int8,
            InferencePrecision::Int8,
            "locowm_int8_primed_vs_int8_max_action_error",
        ),
        (
            InferencePrecision::F32,
            InferencePrecision::Int8,
            "locowm_int8_primed_max_action_error",
        ),
    ] {
        if case.is_some() {
            break;
        }
        let error = max_action_difference(&mut locowm(p)?, &mut locowm_with(q, true)?, &frames);
        if !as_json {
            eprintln!(
                "{:>46}: max |a − a_{} unprimed| {error:.2e} (raw action units)",
                format!("LocoWM {} weights, primed", q.name()),
                p.name()
            );
        }
        out[key] = json!(error);
    }
    if let Some(py) = torch {
        let peer = torch_deploy_peer(py, &actor, &wm, &adapter, &frames)?;
        if !as_json {
            eprintln!(
                "{:>38}: forward  p50 {:>8.1} µs, p99 {:>8.1} µs, max {:>8.1} µs",
                format!("PyTorch {} (3 networks)", peer["torch_version"].as_str().unwrap_or("?")),
                peer["p50_us"].as_f64().unwrap_or(f64::NAN),
                peer["p99_us"].as_f64().unwrap_or(f64::NAN),
                peer["max_us"].as_f64().unwrap_or(f64::NAN)
            );
        }
        out["torch"] = peer;
    }
    println!("{out}");
    Ok(())
}

/// The PyTorch peer of the deploy tick's networks: writes the three networks and the recorded
/// observations (built by a base-policy runtime from `frames`) to `target/bench-deploy/peer/`
/// and runs `bench/python/torch_deploy.py` on them.
fn torch_deploy_peer(
    python: &str,
    actor: &Mlp,
    wm: &locowm_wm::WorldModel,
    adapter: &Mlp,
    frames: &[locowm_deploy::SensorFrame],
) -> Result<serde_json::Value> {
    let dir = locowm_sim::workspace_root().0.join("target/bench-deploy/peer");
    std::fs::create_dir_all(&dir).with_context(|| dir.display().to_string())?;
    actor.save(&dir.join("actor.safetensors"))?;
    wm.save(&dir.join("world_model.safetensors"))?;
    adapter.save(&dir.join("adapter.safetensors"))?;
    use locowm_adapter::Controller;
    use locowm_sim::spec::{ACTIONS, POLICY_OBS};
    let mut builder = locowm_deploy::ObsBuilder::new();
    let mut obs = Vec::with_capacity(frames.len() * POLICY_OBS);
    for f in frames {
        obs.extend_from_slice(builder.push(f));
    }
    // our composed actions on the first rows, for the peer to check that it computes the same
    let check = frames.len().min(50);
    let mut ours = locowm_adapter::ResidualController::new(actor.clone(), wm.clone(), adapter.clone());
    let mut actions = vec![0.0f32; check * ACTIONS];
    for (o, a) in obs.chunks_exact(POLICY_OBS).zip(actions.chunks_exact_mut(ACTIONS)) {
        ours.act(o, 1, a);
    }
    let mut t = locowm_nn::TensorFile::default();
    t.insert("obs", &[frames.len(), POLICY_OBS], &obs);
    t.insert("actions", &[check, ACTIONS], &actions);
    t.save(&dir.join("obs.safetensors"))?;
    let script = locowm_sim::workspace_root().0.join("bench/python/torch_deploy.py");
    let out = std::process::Command::new(python)
        .arg(&script)
        .arg(&dir)
        .env("OMP_NUM_THREADS", "1")
        .output()
        .with_context(|| format!("--torch {python}: could not run {}", script.display()))?;
    if !out.status.success() {
        bail!(
            "--torch {python}: {} failed: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or(""))
        .with_context(|| format!("--torch {python}: {} printed {text:?}", script.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_peer_that_cannot_start_or_answers_nonsense_is_an_error() {
        let e = format!("{:#}", TorchPeer::start("/no/such/python").err().unwrap());
        assert!(e.contains("--torch /no/such/python"), "{e}");
        // `echo` prints its arguments, not the peer's JSON hello line
        let e = format!("{:#}", TorchPeer::start("echo").err().unwrap());
        assert!(e.contains("torch peer printed"), "{e}");
        // `true` prints nothing and exits
        let e = format!("{:#}", TorchPeer::start("true").err().unwrap());
        assert!(e.contains("exited early"), "{e}");
    }

    /// Every pause between readings longer than the threshold is one interruption, of at least
    /// the pause's length: 3-ms sleeps every 100 readings over 0.2 s, against a 1-ms threshold,
    /// read as about 0.2 s / 3 ms interruptions per 0.2 s (fewer by the loop's own time), each
    /// ≥ 3 ms; no reading is a gap above an hour.
    #[test]
    fn the_interruption_probe_counts_the_pauses_above_its_threshold() {
        let mut n = 0u64;
        let (per_s, p50, p99) = probe_with(0.2, 1000.0, || {
            n += 1;
            if n.is_multiple_of(100) {
                std::thread::sleep(std::time::Duration::from_millis(3));
            }
        });
        let sleeps = n / 100;
        assert!(sleeps >= 20, "{sleeps} sleeps");
        // every sleep is a gap; a rare preemption above 1 ms may add one
        let counted = (per_s * 0.2).round() as u64;
        assert!(
            counted >= sleeps && counted <= sleeps + 3,
            "{counted} gaps for {sleeps} sleeps"
        );
        assert!(p50 >= 3000.0 && p99 >= p50, "{p50} {p99}");
        assert_eq!(probe_with(0.02, 3.6e9, || ()).0, 0.0);
    }
}
