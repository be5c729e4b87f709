//! `cargo xtask eval-wm --run <dir> [--envs N] [--steps N] [--seed S] [--action-noise STD]
//! [--dump <file.safetensors>]`: the frozen world model
//! and Recon model of a Stage-1 run on fresh rollouts of its base policy (mean actions, the
//! way Stage 2 queries them), in the run's own training environment with another seed.
//! Prints R² per forecast step and substate group and writes `<dir>/wm_eval.json`; `--dump`
//! also writes every sample (inputs, targets, masks, both models' predictions; row = step ·
//! envs + env) for analysis outside, e.g. `safetensors.numpy.load_file`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use locowm_nn::{Parallelism, atomic_write};
use locowm_sim::{Go2wVecEnv, RobotModel, default_urdf};
use locowm_wm::{SubstatePredictor, r_squared_pooled, recon_targets, rollout_targets};

use crate::Flags;

const GROUPS: [(&str, std::ops::Range<usize>); 3] = [
    ("angular velocity", 0..3),
    ("acceleration", 3..6),
    ("projected gravity", 6..9),
];

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let dir = PathBuf::from(
        flags
            .value("--run")?
            .context("--run <stage-1 run or checkpoint dir> is required")?,
    );
    let envs: usize = flags.parsed("--envs")?.unwrap_or(64);
    let steps: usize = flags.parsed("--steps")?.unwrap_or(500);
    let seed: u64 = flags.parsed("--seed")?.unwrap_or(1_000_003);
    let noise: f32 = flags.parsed("--action-noise")?.unwrap_or(0.0);
    let dump = flags.value("--dump")?.map(PathBuf::from);
    flags.finish()?;
    if envs == 0 || steps < 10 {
        bail!("--envs must be ≥ 1 and --steps ≥ 10");
    }
    let crate::train::Stage1 {
        profile,
        actor,
        world_model,
        recon,
    } = crate::train::load_stage1(&dir)?;
    let (mut wm, mut recon) = (world_model.model, recon.model);
    let (od, ad) = (locowm_sim::POLICY_OBS, locowm_sim::ACTIONS);
    let mut env = Go2wVecEnv::new(profile.env.clone(), RobotModel::load(&default_urdf())?, envs);
    env.reset(seed);
    let n = steps * envs;
    let mut obs = vec![0.0f32; n * od];
    let mut act = vec![0.0f32; n * ad];
    let mut recorded = vec![0.0f32; n * 9];
    let mut done = vec![false; n];
    let mut ws = actor.workspace(envs);
    let mut rng = <locowm_nn::Rng as locowm_nn::SeedableRng>::seed_from_u64(seed ^ 0xD1CE);
    for t in 0..steps {
        let o = &mut obs[t * envs * od..(t + 1) * envs * od];
        o.copy_from_slice(env.observations().0);
        let mut a = actor.forward(o, envs, &mut ws, Parallelism::from_pool()).to_vec();
        if noise > 0.0 {
            for v in &mut a {
                *v += noise * locowm_nn::standard_normal(&mut rng);
            }
        }
        act[t * envs * ad..(t + 1) * envs * ad].copy_from_slice(&a);
        let out = env.step(&a);
        recorded[t * envs * 9..(t + 1) * envs * 9].copy_from_slice(&out.info.wm_target);
        for e in 0..envs {
            done[t * envs + e] = out.terminated[e] || out.truncated[e];
        }
    }
    let h = wm.horizon();
    let targets = rollout_targets(&recorded, &done, envs, h);
    let mut pred = vec![0.0f32; n * h * 9];
    wm.predict(&obs, &act, n, &mut pred);
    let rt = recon_targets(&recorded, envs);
    let mut rpred = vec![0.0f32; n * 9];
    recon.predict(&obs, &act, n, &mut rpred);
    let mut table = serde_json::Map::new();
    println!(
        "held-out R² over {envs} envs × {steps} steps (seed {seed}, action noise {noise}), variance-weighted per group:"
    );
    print!("{:<20}", "");
    for k in 1..=h {
        print!(" {:>8}", format!("t+{k}"));
    }
    println!(" {:>8}", "Recon");
    for (name, comps) in GROUPS {
        let per_step: Vec<f32> = (0..h)
            .map(|k| r_squared_pooled(&pred, &targets, k..k + 1, comps.clone()))
            .collect();
        let r = r_squared_pooled(&rpred, &rt, 0..1, comps.clone());
        print!("{name:<20}");
        for v in &per_step {
            print!(" {v:>8.3}");
        }
        println!(" {r:>8.3}");
        table.insert(name.into(), serde_json::json!({"world_model": per_step, "recon": r}));
    }
    let att = attitude_errors(&pred, &targets.targets, &targets.mask, h);
    println!(
        "attitude from the projected-gravity forecast (appendix A), RMS error in degrees, t+1..t+{h}: pitch {:.2?}, roll {:.2?}; the targets' std: pitch {:.2}°, roll {:.2}°",
        att.pitch_rmse, att.roll_rmse, att.pitch_std, att.roll_std
    );
    let actions = if noise > 0.0 {
        format!("mean + N(0, {noise}²)")
    } else {
        "mean".into()
    };
    if let Some(path) = dump {
        let mut f = locowm_nn::TensorFile::default();
        f.metadata.insert("envs".into(), envs.to_string());
        f.metadata.insert("steps".into(), steps.to_string());
        f.metadata.insert("seed".into(), seed.to_string());
        f.insert("obs", &[n, od], &obs);
        f.insert("action", &[n, ad], &act);
        f.insert("recorded", &[n, 9], &recorded);
        let done_f: Vec<f32> = done.iter().map(|&d| f32::from(u8::from(d))).collect();
        f.insert("done", &[n], &done_f);
        f.insert("wm.pred", &[n, h, 9], &pred);
        f.insert("wm.target", &[n, h, 9], &targets.targets);
        let mask: Vec<f32> = targets.mask.iter().map(|&m| f32::from(u8::from(m))).collect();
        f.insert("wm.mask", &[n, h], &mask);
        f.insert("recon.pred", &[n, 9], &rpred);
        f.insert("recon.target", &[n, 9], &rt.targets);
        f.save(&path)
            .with_context(|| format!("--dump: writing {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    let attitude = serde_json::json!({"pitch_rmse": att.pitch_rmse, "roll_rmse": att.roll_rmse,
        "pitch_std": att.pitch_std, "roll_std": att.roll_std});
    let json = serde_json::json!({"envs": envs, "steps": steps, "seed": seed, "actions": actions, "r_squared": table,
        "attitude_error_deg": attitude});
    let path = dir.join("wm_eval.json");
    atomic_write(&path, serde_json::to_string_pretty(&json)?.as_bytes())?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Pitch and roll read from forecast and target (`SubstateReading`), over the valid targets.
struct AttitudeErrors {
    pitch_rmse: Vec<f32>,
    roll_rmse: Vec<f32>,
    pitch_std: f32,
    roll_std: f32,
}

fn attitude_errors(pred: &[f32], target: &[f32], mask: &[bool], h: usize) -> AttitudeErrors {
    use locowm_wm::SubstateReading;
    let mut se = vec![[0.0f64; 2]; h];
    let mut count = vec![0usize; h];
    let (mut sum, mut sq) = ([0.0f64; 2], [0.0f64; 2]);
    for (j, _) in mask.iter().enumerate().filter(|(_, m)| **m) {
        let (p, t) = (
            SubstateReading::from_substate(&pred[j * 9..j * 9 + 9]),
            SubstateReading::from_substate(&target[j * 9..j * 9 + 9]),
        );
        let k = j % h;
        // roll wraps at ±180°: take the difference on the circle
        let dr = (p.roll - t.roll + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
        se[k][0] += f64::from(p.pitch - t.pitch).powi(2);
        se[k][1] += f64::from(dr).powi(2);
        count[k] += 1;
        if k == 0 {
            for (a, v) in [t.pitch, t.roll].into_iter().enumerate() {
                sum[a] += f64::from(v);
                sq[a] += f64::from(v).powi(2);
            }
        }
    }
    let deg = |v: f64| (v.sqrt().to_degrees()) as f32;
    let rmse = |a: usize| (0..h).map(|k| deg(se[k][a] / count[k].max(1) as f64)).collect();
    let c0 = count[0].max(1) as f64;
    let std = |a: usize| deg((sq[a] / c0 - (sum[a] / c0).powi(2)).max(0.0));
    AttitudeErrors {
        pitch_rmse: rmse(0),
        roll_rmse: rmse(1),
        pitch_std: std(0),
        roll_std: std(1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gravity(pitch_deg: f32, roll_deg: f32) -> [f32; 9] {
        let (sp, cp) = pitch_deg.to_radians().sin_cos();
        let (sr, cr) = roll_deg.to_radians().sin_cos();
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, sp, -cp * sr, -cp * cr]
    }

    #[test]
    fn attitude_errors_by_hand() {
        // h = 2; sample 0: targets (0°, 0°) and (2°, −1°), forecasts off by +1° pitch / +3° roll;
        // sample 1: target (4°, 1°) at k = 0 exact, k = 1 masked out
        let (mut pred, mut target) = (Vec::new(), Vec::new());
        for (t, p) in [
            ((0.0, 0.0), (1.0, 0.0)),
            ((2.0, -1.0), (2.0, 2.0)),
            ((4.0, 1.0), (4.0, 1.0)),
            ((9.0, 9.0), (0.0, 0.0)),
        ] {
            target.extend(gravity(t.0, t.1));
            pred.extend(gravity(p.0, p.1));
        }
        let a = attitude_errors(&pred, &target, &[true, true, true, false], 2);
        let close = |x: f32, want: f32| assert!((x - want).abs() < 1e-3, "{x} vs {want}");
        close(a.pitch_rmse[0], (0.5f32).sqrt()); // errors 1°, 0°
        close(a.roll_rmse[0], 0.0);
        close(a.pitch_rmse[1], 0.0);
        close(a.roll_rmse[1], 3.0);
        close(a.pitch_std, 2.0); // pitch of the k = 0 targets: 0°, 4°
        close(a.roll_std, 0.5); // roll: 0°, 1°
    }

    #[test]
    fn bad_arguments_are_errors() {
        let e = |a: &[&str]| crate::error_of(run, a);
        assert!(e(&[]).contains("--run"));
        assert!(e(&["--run", "a", "--steps", "3"]).contains("--steps"));
        assert!(e(&["--run", "/no/such/run"]).contains("/no/such/run/config.toml"));
    }
}
