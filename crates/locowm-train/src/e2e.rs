//! End-to-End: one policy 262 → 512 → 256 → 128 → 16 with the 488-wide transport critic,
//! trained from scratch by PPO on the transport task — the paper's baseline without a base
//! policy or a world model. The run is the shared [`crate::ppo_run::run_ppo`] loop with
//! nothing of its own but its files.

use std::path::Path;

use locowm_adapter::checkpoint::Manifest;
use locowm_adapter::{Controller, MlpController};
use locowm_ppo::{IterationLog, MlpActorCritic, OnPolicyRunner};
use locowm_sim::{Go2wVecEnv, RobotModel, Task};

use crate::error::TrainError;
use crate::ppo_run::{LoopOutcome, LoopSettings, STATE_FILE, StageHooks, StageStep, run_ppo};
use crate::profile::Profile;
use crate::progress::Progress;
use crate::run_dir::{CHECKPOINT, start_run, write};
use crate::sim_env::{SimEnv, SimStepInfo};
use crate::stage1::{Stage1Options, stage1_actor_critic};

/// End-to-End's part of the loop: the actor and the profile in every checkpoint.
#[derive(Debug)]
pub struct E2eHooks {
    config_toml: String,
}

impl StageHooks<MlpActorCritic> for E2eHooks {
    fn columns(&self) -> Vec<&'static str> {
        Vec::new()
    }
    fn on_step(&mut self, _: usize, _: &SimStepInfo) {}
    fn after_update(&mut self, _: &mut OnPolicyRunner<SimEnv, MlpActorCritic>) -> Result<StageStep, TrainError> {
        Ok(StageStep::default())
    }
    fn write_files(
        &self,
        runner: &OnPolicyRunner<SimEnv, MlpActorCritic>,
        dir: &Path,
        _state: bool,
    ) -> Result<Vec<String>, TrainError> {
        runner.ac.actor.save(&dir.join("actor.safetensors"))?;
        write(&dir.join("config.toml"), self.config_toml.as_bytes())?;
        Ok(vec!["actor.safetensors".into(), "config.toml".into()])
    }
    fn resume(&mut self, _: &Path) -> Result<(), TrainError> {
        Ok(())
    }
    fn controller(&self, runner: &OnPolicyRunner<SimEnv, MlpActorCritic>) -> Box<dyn Controller + Send> {
        Box::new(MlpController::new(runner.ac.actor.clone()))
    }
    fn checkpoint_line(&self, runner: &OnPolicyRunner<SimEnv, MlpActorCritic>, log: &IterationLog) -> String {
        format!(
            "iteration {}: mean return {:.3}, length {:.0}",
            runner.iteration, log.mean_return, log.mean_length
        )
    }
}

/// Trains (or resumes) End-to-End in `opts.out` from `profile`, which must be a transport
/// profile without world-model settings (`[wm]` is Stage 1's).
pub fn train_e2e(
    profile: &Profile,
    opts: &Stage1Options,
    progress: &mut dyn Progress,
) -> Result<LoopOutcome, TrainError> {
    profile.validate("the profile")?;
    if profile.env.task != Task::Transport {
        return Err(TrainError::config(
            "the profile",
            "env.task",
            "End-to-End trains on the transport task",
        ));
    }
    if !profile.wm.polish.is_empty() {
        return Err(TrainError::config(
            "the profile",
            "wm.polish",
            "End-to-End has no world model to polish",
        ));
    }
    let dir = start_run(&opts.out, opts.resume, &profile.to_toml(), &opts.command, |saved| {
        Ok(Profile::from_toml_file(saved)?.differs_from(profile))
    })?;
    let ckpt = dir.path(CHECKPOINT);
    let robot = RobotModel::load(&locowm_sim::default_urdf())?;
    let env = SimEnv::new(Go2wVecEnv::new(
        profile.env.clone(),
        robot.clone(),
        profile.run.num_envs,
    ));
    let ac = stage1_actor_critic(profile, env.inner.critic_dim());
    let mut runner = OnPolicyRunner::new(env, ac, profile.ppo.clone(), profile.run.seed);
    if opts.resume {
        runner.resume(&ckpt.join(STATE_FILE))?;
        progress.say(&format!("resumed {} at iteration {}", ckpt.display(), runner.iteration));
    }
    let mut hooks = E2eHooks {
        config_toml: profile.to_toml(),
    };
    let settings = LoopSettings {
        iterations: profile.run.iterations,
        save_every: profile.run.save_every,
        select: profile.select.clone(),
        config_toml: profile.to_toml(),
        manifest: Manifest {
            method: Some("End-to-End".into()),
            actor: Some(runner.ac.actor.sizes().to_vec()),
            critic: Some(runner.ac.critic.sizes().to_vec()),
            ..Manifest::default()
        },
        stop_after: opts.stop_after,
    };
    run_ppo(&dir, &mut runner, &mut hooks, &settings, &robot, progress)
}

/// Environment steps of a Stage-1 or End-to-End profile's whole run.
pub fn env_steps(profile: &Profile) -> u64 {
    profile.run.iterations * (profile.run.num_envs * profile.ppo.steps_per_env) as u64
}

/// Checks that End-to-End's profile (`e2e`, read from `origin`) gets exactly the Stage-1 and
/// Stage-2 profiles' environment steps combined (issue 17: the baseline is not starved, and no
/// richer either); the error names the iterations it should have.
pub fn check_budget(
    stage1: &Profile,
    stage2: &crate::stage2::Stage2Profile,
    e2e: &Profile,
    origin: &str,
) -> Result<(), TrainError> {
    let want = env_steps(stage1) + crate::stage2::env_steps(stage2);
    let got = env_steps(e2e);
    if got == want {
        return Ok(());
    }
    let per = (e2e.run.num_envs * e2e.ppo.steps_per_env) as u64;
    let hint = if want.is_multiple_of(per) {
        format!("{} iterations", want / per)
    } else {
        format!("a run.num_envs × ppo.steps_per_env that divides {want}")
    };
    Err(TrainError::config(
        origin,
        "run.iterations",
        format!(
            "End-to-End gets Stage 1's and Stage 2's environment steps combined ({} + {} = {want}), \
             this profile gives {got}: it needs {hint}",
            env_steps(stage1),
            crate::stage2::env_steps(stage2)
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(name: &str) -> String {
        std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../configs")
                .join(name),
        )
        .unwrap()
    }

    /// The committed quick and scale profiles add up; the smoke profiles do not and say how.
    #[test]
    fn e2e_budget_is_stage1_plus_stage2() {
        for name in ["quick", "scale"] {
            let s1 = Profile::from_toml_str(&read(&format!("stage1-{name}.toml")), "s1").unwrap();
            let s2 = crate::stage2::Stage2Profile::from_toml_str(&read(&format!("stage2-{name}.toml")), "s2").unwrap();
            let e = Profile::from_toml_str(&read(&format!("e2e-{name}.toml")), "e2e").unwrap();
            check_budget(&s1, &s2, &e, "e2e").unwrap();
        }
        let s1 = Profile::from_toml_str(&read("stage1-smoke.toml"), "s1").unwrap();
        let s2 = crate::stage2::Stage2Profile::from_toml_str(&read("stage2-smoke.toml"), "s2").unwrap();
        let mut e = Profile::from_toml_str(&read("e2e-smoke.toml"), "e2e").unwrap();
        e.run.iterations = 10;
        let msg = check_budget(&s1, &s2, &e, "configs/e2e-smoke.toml")
            .unwrap_err()
            .to_string();
        // 60 × 16 × 24 + 30 × 16 × 24 = 34,560 = 90 iterations of 16 × 24
        assert!(
            msg.contains("configs/e2e-smoke.toml") && msg.contains("run.iterations"),
            "{msg}"
        );
        assert!(
            msg.contains("23040 + 11520 = 34560") && msg.contains("90 iterations"),
            "{msg}"
        );
        e.run.iterations = 90;
        check_budget(&s1, &s2, &e, "e2e").unwrap();
    }
}
