//! `cargo xtask train-stage1`: PPO on the Go2-W simulator, with a run directory, CSV log,
//! atomic checkpoints with a sha256 manifest, and resume.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use locowm_eval::sim_env::SimEnv;
use locowm_nn::{DiagGaussian, MlpConfig, Rng, SeedableRng, atomic_write};
use locowm_ppo::{MlpActorCritic, OnPolicyRunner, PpoConfig};
use locowm_sim::{EnvConfig, Go2wVecEnv, RobotModel, default_urdf};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::Flags;

/// `[run]` section of a training profile.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunConfig {
    num_envs: usize,
    iterations: u64,
    save_every: u64,
    seed: u64,
    #[serde(default = "hidden")]
    actor_hidden: Vec<usize>,
    #[serde(default = "hidden")]
    critic_hidden: Vec<usize>,
    #[serde(default = "one")]
    init_std: f32,
}

fn hidden() -> Vec<usize> {
    vec![512, 256, 128]
}
fn one() -> f32 {
    1.0
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Profile {
    run: RunConfig,
    #[serde(default)]
    env: EnvConfig,
    #[serde(default)]
    ppo: PpoConfig,
}

fn load_profile(path: &Path) -> Result<Profile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let p: Profile = toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e))?;
    let origin = path.display().to_string();
    p.env.validate(&origin)?;
    p.ppo.validate(&origin)?;
    if p.run.num_envs == 0 || p.run.save_every == 0 {
        bail!("{origin}: run.num_envs and run.save_every must be at least 1");
    }
    if p.run.num_envs * p.ppo.steps_per_env < p.ppo.minibatches {
        bail!("{origin}: ppo.minibatches exceeds the rollout size");
    }
    Ok(p)
}

fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

fn git_revision() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let config = PathBuf::from(
        flags
            .value("--config")?
            .unwrap_or_else(|| "configs/stage1-quick.toml".into()),
    );
    let out = flags.value("--out")?.map(PathBuf::from);
    let resume = flags.switch("--resume");
    let iterations: Option<u64> = flags.parsed("--iterations")?;
    flags.finish()?;
    let mut profile = load_profile(&config)?;
    if let Some(n) = iterations {
        profile.run.iterations = n;
    }
    let out = out.unwrap_or_else(|| {
        PathBuf::from("runs").join(
            config
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_default(),
        )
    });
    let ckpt = out.join("checkpoint.safetensors");
    if resume && !ckpt.exists() {
        bail!("--resume: no checkpoint at {}", ckpt.display());
    }
    if !resume && ckpt.exists() {
        bail!(
            "{} already holds a run; pass --resume to continue it or choose another --out",
            out.display()
        );
    }
    std::fs::create_dir_all(&out)?;
    atomic_write(&out.join("config.toml"), toml::to_string(&profile)?.as_bytes())?;
    let cmdline: Vec<String> = std::env::args().collect();
    let meta = serde_json::json!({"git_revision": git_revision(), "command": cmdline, "resumed": resume});
    atomic_write(
        &out.join(if resume { "resume.json" } else { "run.json" }),
        serde_json::to_string_pretty(&meta)?.as_bytes(),
    )?;

    let model = RobotModel::load(&default_urdf())?;
    let env = SimEnv::new(Go2wVecEnv::new(profile.env.clone(), model, profile.run.num_envs));
    let critic_dim = env.inner.critic_dim();
    let mut rng = Rng::seed_from_u64(profile.run.seed ^ 0xAC);
    let mut actor = vec![262];
    actor.extend(&profile.run.actor_hidden);
    actor.push(16);
    let mut critic = vec![critic_dim];
    critic.extend(&profile.run.critic_hidden);
    critic.push(1);
    let ac = MlpActorCritic::new(
        &MlpConfig::new(&actor),
        &MlpConfig::new(&critic),
        DiagGaussian::with_std(16, profile.run.init_std),
        &mut rng,
    );
    let mut runner = OnPolicyRunner::new(env, ac, profile.ppo.clone(), profile.run.seed);
    if resume {
        runner.resume(&ckpt)?;
        eprintln!("resumed {} at iteration {}", ckpt.display(), runner.iteration);
    }
    let csv_path = out.join("log.csv");
    let mut csv = std::fs::OpenOptions::new().create(true).append(true).open(&csv_path)?;
    if csv.metadata()?.len() == 0 {
        writeln!(
            csv,
            "iteration,env_steps,mean_return,mean_length,episodes,value_loss,surrogate,entropy,kl,learning_rate,action_std,collect_s,learn_s,samples_per_s,nonfinite_resets"
        )?;
    }
    let bar = indicatif::ProgressBar::new(profile.run.iterations);
    bar.set_style(indicatif::ProgressStyle::with_template(
        "{bar:30} {pos}/{len} it  {elapsed_precise}<{eta_precise}  {msg}",
    )?);
    bar.set_position(runner.iteration);
    while runner.iteration < profile.run.iterations {
        let log = runner.iterate();
        let u = &log.update;
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            log.iteration,
            log.env_steps,
            log.mean_return,
            log.mean_length,
            log.episodes,
            u.value_loss,
            u.surrogate,
            u.entropy,
            u.kl,
            u.learning_rate,
            u.action_std,
            log.collect_s,
            log.learn_s,
            log.samples_per_s,
            log.nonfinite_resets
        )?;
        bar.set_position(runner.iteration);
        bar.set_message(format!(
            "return {:.3}  len {:.0}  {:.0} samples/s",
            log.mean_return, log.mean_length, log.samples_per_s
        ));
        if runner.iteration % profile.run.save_every == 0 || runner.iteration == profile.run.iterations {
            csv.flush()?;
            runner.save(&ckpt)?;
            runner.ac.actor.save(&out.join("actor.safetensors"))?;
            let mut files = serde_json::Map::new();
            for f in [
                "checkpoint.safetensors",
                "checkpoint.env",
                "checkpoint.episodes.json",
                "actor.safetensors",
            ] {
                files.insert(f.into(), sha256_hex(&std::fs::read(out.join(f))?).into());
            }
            let manifest = serde_json::json!({
                "iteration": runner.iteration, "env_steps": runner.env_steps, "sha256": files,
                "actor": actor, "critic": critic, "git_revision": git_revision(),
            });
            atomic_write(
                &out.join("manifest.json"),
                serde_json::to_string_pretty(&manifest)?.as_bytes(),
            )?;
            let say = |m: String| {
                if bar.is_hidden() {
                    eprintln!("{m}")
                } else {
                    bar.println(m)
                }
            };
            say(format!(
                "iteration {}: mean return {:.3}, length {:.0}",
                runner.iteration, log.mean_return, log.mean_length
            ));
            let mut table = String::from("  reward term                  mean per episode\n");
            for (name, v) in &log.terms {
                table.push_str(&format!("  {name:<28} {v:>10.4}\n"));
            }
            say(table);
        }
    }
    bar.finish();
    eprintln!(
        "done: {} iterations, {} env steps; checkpoint {}",
        runner.iteration,
        runner.env_steps,
        ckpt.display()
    );
    Ok(())
}
