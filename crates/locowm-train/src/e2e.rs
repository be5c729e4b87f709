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
