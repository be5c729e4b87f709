//! `cargo xtask eval-wm --run <dir> [--envs N] [--steps N] [--seed S] [--action-noise STD]`: the frozen world model
//! and Recon model of a Stage-1 run on fresh rollouts of its base policy (mean actions, the
//! way Stage 2 queries them), in the run's own training environment with another seed.
//! Prints R² per forecast step and substate group and writes `<dir>/wm_eval.json`.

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
    let actions = if noise > 0.0 {
        format!("mean + N(0, {noise}²)")
    } else {
        "mean".into()
    };
    let json = serde_json::json!({"envs": envs, "steps": steps, "seed": seed, "actions": actions, "r_squared": table});
    let path = dir.join("wm_eval.json");
    atomic_write(&path, serde_json::to_string_pretty(&json)?.as_bytes())?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_arguments_are_errors() {
        let e = |a: &[&str]| crate::error_of(run, a);
        assert!(e(&[]).contains("--run"));
        assert!(e(&["--run", "a", "--steps", "3"]).contains("--steps"));
        assert!(e(&["--run", "/no/such/run"]).contains("/no/such/run/config.toml"));
    }
}
