//! `cargo xtask train-wm --run <dir> --out <dir> [--iterations N] [--envs N] [--action-noise STD]
//! [--seed S] [--balance]`: continues training a Stage-1 run's world model and Recon model on fresh
//! rollouts of its *frozen* base policy, acting with its mean action plus optional Gaussian
//! noise. Stage 2 queries the world model with mean actions, while Stage 1 trains it on the
//! exploration-noised actions of a policy that is still learning; this phase trains it on the
//! distribution it will be used on (docs/decisions.md, "World model polish"). Writes a new
//! checkpoint directory: the actor and config copied, both models updated, a sha256 manifest.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use locowm_nn::{Parallelism, Rng, SeedableRng, atomic_write, standard_normal};
use locowm_ppo::mix_seed;
use locowm_sim::{Go2wVecEnv, RobotModel, default_urdf};
use locowm_wm::{SubstatePredictor, r_squared_pooled, recon_targets, rollout_targets};

use crate::Flags;

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let dir = PathBuf::from(flags.value("--run")?.context("--run <stage-1 run dir> is required")?);
    let out = PathBuf::from(
        flags
            .value("--out")?
            .context("--out <new checkpoint dir> is required")?,
    );
    let iterations: u64 = flags.parsed("--iterations")?.unwrap_or(300);
    let envs: usize = flags.parsed("--envs")?.unwrap_or(64);
    let noise: f32 = flags.parsed("--action-noise")?.unwrap_or(0.1);
    let seed: u64 = flags.parsed("--seed")?.unwrap_or(77);
    let balance = flags.switch("--balance");
    flags.finish()?;
    if envs == 0 || iterations == 0 || !(noise >= 0.0 && noise.is_finite()) {
        bail!("--envs and --iterations must be ≥ 1 and --action-noise a non-negative number");
    }
    if out == dir {
        bail!("--out must differ from --run: the Stage-1 checkpoint stays as it was");
    }
    let crate::train::Stage1 {
        profile,
        actor,
        world_model: mut wm,
        mut recon,
    } = crate::train::load_stage1(&dir)?;
    let steps = profile.ppo.steps_per_env;
    let (od, ad) = (locowm_sim::POLICY_OBS, locowm_sim::ACTIONS);
    let mut env = Go2wVecEnv::new(profile.env.clone(), RobotModel::load(&default_urdf())?, envs);
    env.reset(seed);
    let n = steps * envs;
    let (mut obs, mut act) = (vec![0.0f32; n * od], vec![0.0f32; n * ad]);
    let (mut recorded, mut done) = (vec![0.0f32; n * 9], vec![false; n]);
    let mut pred = vec![0.0f32; n * wm.model.horizon() * 9];
    let mut ws = actor.workspace(envs);
    let mut rng = Rng::seed_from_u64(seed ^ 0xA11CE);
    let bar = locowm_ppo::progress_bar(iterations, 0);
    let (mut r2_wm, mut r2_recon) = (Vec::new(), Vec::new());
    for it in 0..iterations {
        for t in 0..steps {
            let o = &mut obs[t * envs * od..(t + 1) * envs * od];
            o.copy_from_slice(env.observations().0);
            let a = &mut act[t * envs * ad..(t + 1) * envs * ad];
            a.copy_from_slice(actor.forward(o, envs, &mut ws, Parallelism::from_pool()));
            if noise > 0.0 {
                a.iter_mut().for_each(|v| *v += noise * standard_normal(&mut rng));
            }
            let out = env.step(a);
            recorded[t * envs * 9..(t + 1) * envs * 9].copy_from_slice(&out.info.wm_target);
            for e in 0..envs {
                done[t * envs + e] = out.terminated[e] || out.truncated[e];
            }
        }
        let targets = rollout_targets(&recorded, &done, envs, wm.model.horizon());
        let rt = recon_targets(&recorded, envs);
        if balance && it == 0 {
            // weight each component by 1 / its variance (mean weight 1), from this rollout
            let mut stats = crate::train::SubstateStats::default();
            stats.push_rows(&recorded);
            let w = stats.weights();
            wm.component_weights = w;
            recon.component_weights = w;
            bar.println(format!("component weights {w:.3?}"));
        }
        // held out: this rollout, before training on it
        wm.model.predict(&obs, &act, n, &mut pred);
        r2_wm.push(r_squared_pooled(&pred, &targets, 4..5, 6..9));
        recon.model.predict(&obs, &act, n, &mut pred[..n * 9]);
        r2_recon.push(r_squared_pooled(&pred[..n * 9], &rt, 0..1, 6..9));
        let mut wrng = Rng::seed_from_u64(mix_seed(seed ^ 0x78, it));
        wm.train(&obs, &act, &targets, 5, 4, &mut wrng);
        recon.train(&obs, &act, &rt, 5, 4, &mut wrng);
        bar.set_position(it + 1);
        if (it + 1) % 50 == 0 || it + 1 == iterations {
            let k = r2_wm.len().saturating_sub(50);
            let m = |v: &[f32]| v[k..].iter().filter(|x| x.is_finite()).sum::<f32>() / (v.len() - k) as f32;
            bar.println(format!(
                "iteration {}: held-out R², last 50 rollouts: 5-step gravity {:.3}, Recon gravity {:.3}",
                it + 1,
                m(&r2_wm),
                m(&r2_recon)
            ));
        }
    }
    bar.finish();
    std::fs::create_dir_all(&out)?;
    for f in ["actor.safetensors", "config.toml"] {
        atomic_write(&out.join(f), &std::fs::read(dir.join(f))?)?;
    }
    wm.save(&out.join("world_model.safetensors"))?;
    recon.save(&out.join("recon_model.safetensors"))?;
    let files = crate::train::sha256_files(&out, &crate::train::STAGE1_FILES)?;
    let manifest = serde_json::json!({
        "method": "Base Policy",
        "stage1_run": dir.display().to_string(),
        "world_model_polish": {"iterations": iterations, "envs": envs, "steps_per_env": steps,
                               "action_noise": noise, "seed": seed, "balanced_loss": balance,
                               "component_weights": wm.component_weights.to_vec()},
        "sha256": files,
    });
    atomic_write(
        &out.join("manifest.json"),
        serde_json::to_string_pretty(&manifest)?.as_bytes(),
    )?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn inverse_variance_weights_by_hand() {
        assert_eq!(crate::train::SubstateStats::default().weights(), [1.0; 9]);
        // component 0 alternates ±1 (var 1), component 1 ±2 (var 4), the rest ±1
        let mut rec = Vec::new();
        for k in 0..4 {
            let s = if k % 2 == 0 { 1.0 } else { -1.0 };
            rec.extend([s, 2.0 * s, s, s, s, s, s, s, s]);
        }
        let mut stats = crate::train::SubstateStats::default();
        stats.push_rows(&rec[..18]);
        stats.push_rows(&rec[18..]);
        let w = stats.weights();
        // 1/var = [1, 0.25, 1 ×7], mean 8.25/9
        let m = 8.25 / 9.0;
        assert!((w[0] - 1.0 / m).abs() < 1e-5 && (w[1] - 0.25 / m).abs() < 1e-5, "{w:?}");
    }

    use super::*;

    #[test]
    fn bad_arguments_are_errors() {
        let e = |a: &[&str]| crate::error_of(run, a);
        assert!(e(&[]).contains("--run"));
        assert!(e(&["--run", "a"]).contains("--out"));
        assert!(e(&["--run", "a", "--out", "a"]).contains("must differ"));
        assert!(e(&["--run", "a", "--out", "b", "--action-noise", "-1"]).contains("non-negative"));
        assert!(e(&["--run", "/no/such/run", "--out", "b"]).contains("/no/such/run/config.toml"));
    }
}
