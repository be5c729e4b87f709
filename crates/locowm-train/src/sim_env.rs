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

/// The snapshot is the step count (8 bytes, little-endian) and then the simulator's complete
/// [`locowm_sim::VecEnvState`] as MessagePack: a resumed run continues bit for bit as the
/// uninterrupted one would (issue 19). Older checkpoints that hold only the step count are
/// refused, naming the format, rather than restarted from a seed.
impl EnvSnapshot for SimEnv {
    fn snapshot(&mut self) -> Vec<u8> {
        let mut out = self.steps.to_le_bytes().to_vec();
        let state = self.inner.snapshot();
        rmp_serde::encode::write_named(&mut out, &state).expect("the simulator state encodes");
        out
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let err = |field: &str, reason: String| SnapshotError {
            field: field.into(),
            reason,
        };
        if bytes.len() == 8 {
            return Err(err(
                "simulator",
                "holds only a step count (written before checkpoints saved the simulator state); resume \
                 it with the binary that wrote it, or start the run again"
                    .into(),
            ));
        }
        let (head, body) = bytes
            .split_first_chunk::<8>()
            .ok_or_else(|| err("steps", format!("expected at least 8 bytes, got {}", bytes.len())))?;
        let state: locowm_sim::VecEnvState =
            rmp_serde::from_slice(body).map_err(|e| err("simulator", format!("not a simulator state: {e}")))?;
        self.inner.restore(state).map_err(|e| err("simulator", e.to_string()))?;
        self.steps = u64::from_le_bytes(*head);
        Ok(())
    }
}
