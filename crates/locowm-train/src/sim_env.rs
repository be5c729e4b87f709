//! The simulator seen through PPO's interface: `locowm_sim::Go2wVecEnv` as a
//! `locowm_ppo::VecEnv`. It lives in the training crate, the lowest that knows both, so that
//! the simulator stays free of learning code and evaluation free of PPO.

use locowm_ppo::{EnvSnapshot, EnvSpec, SnapshotError, StepInfo, TermSum, Transition, VecEnv};
use locowm_sim::{ACTIONS, FinishedEpisode, Go2wVecEnv, POLICY_OBS, rewards::RewardTerm};

/// The per-step information PPO reads, copied out of the simulator's step info.
#[derive(Debug, Default)]
pub struct SimStepInfo {
    /// Episodes finished this step.
    pub finished: Vec<FinishedEpisode>,
    /// Non-finite resets this step.
    pub nonfinite: u64,
    /// World-model targets, `num_envs × 9`.
    pub wm_target: Vec<f32>,
    active: Vec<usize>,
}

impl StepInfo for SimStepInfo {
    fn finished_episode_terms(&self, out: &mut Vec<TermSum>) {
        for f in &self.finished {
            for &i in &self.active {
                out.push(TermSum {
                    name: RewardTerm::ALL[i].name(),
                    sum: f.term_sums[i],
                });
            }
        }
    }
    fn nonfinite_resets(&self) -> u64 {
        self.nonfinite
    }
}

/// A [`Go2wVecEnv`] usable by the PPO runner.
#[derive(Debug)]
pub struct SimEnv {
    /// The simulator.
    pub inner: Go2wVecEnv,
    info: SimStepInfo,
    steps: u64,
}

impl SimEnv {
    /// Wraps a simulator.
    pub fn new(inner: Go2wVecEnv) -> Self {
        let active = inner
            .reward_weights()
            .iter()
            .enumerate()
            .filter(|(_, (_, w))| *w != 0.0)
            .map(|(i, _)| i)
            .collect();
        Self {
            info: SimStepInfo {
                active,
                ..Default::default()
            },
            inner,
            steps: 0,
        }
    }
}

impl VecEnv for SimEnv {
    type Info = SimStepInfo;
    fn spec(&self) -> EnvSpec {
        EnvSpec {
            num_envs: self.inner.num_envs(),
            obs_dim: POLICY_OBS,
            critic_obs_dim: self.inner.critic_dim(),
            action_dim: ACTIONS,
        }
    }
    fn reset(&mut self, seed: u64) {
        self.inner.reset(seed);
    }
    fn observations(&self) -> (&[f32], &[f32]) {
        self.inner.observations()
    }
    fn step(&mut self, actions: &[f32]) -> Transition<'_, SimStepInfo> {
        self.steps += 1;
        let out = self.inner.step(actions);
        self.info.finished.clear();
        self.info.finished.extend_from_slice(&out.info.finished);
        self.info.nonfinite = out.info.nonfinite_resets;
        self.info.wm_target.clear();
        self.info.wm_target.extend_from_slice(&out.info.wm_target);
        Transition {
            reward: out.reward,
            terminated: out.terminated,
            truncated: out.truncated,
            obs: out.obs,
            critic_obs: out.critic_obs,
            info: &self.info,
        }
    }
}

/// rapier worlds are not serialised, so a resumed run restarts every episode from a seed
/// derived from the number of steps taken: networks, optimiser and counters resume exactly,
/// the simulator's episodes do not (docs/decisions.md, "Resume").
impl EnvSnapshot for SimEnv {
    fn snapshot(&self) -> Vec<u8> {
        self.steps.to_le_bytes().to_vec()
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let b: [u8; 8] = bytes.try_into().map_err(|_| SnapshotError {
            field: "steps".into(),
            reason: format!("expected 8 bytes, got {}", bytes.len()),
        })?;
        self.steps = u64::from_le_bytes(b);
        self.inner.reset(self.steps);
        Ok(())
    }
}
