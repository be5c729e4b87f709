//! Rollout storage: one iteration's transitions, `steps × envs`, row-major by step.

/// Everything collected in one iteration, plus the advantages and returns computed from it.
#[derive(Clone, Debug)]
pub struct RolloutStorage {
    /// Environments.
    pub envs: usize,
    /// Steps per environment.
    pub steps: usize,
    /// Actor observation width.
    pub obs_dim: usize,
    /// Critic observation width.
    pub critic_obs_dim: usize,
    /// Action width.
    pub action_dim: usize,
    /// Actor observations at each step.
    pub obs: Vec<f32>,
    /// Critic observations at each step.
    pub critic_obs: Vec<f32>,
    /// Sampled actions.
    pub actions: Vec<f32>,
    /// Action means when acting.
    pub means: Vec<f32>,
    /// σ when acting (state-independent, stored per step for the KL).
    pub stds: Vec<f32>,
    /// Log-probabilities of the actions when acting.
    pub logp: Vec<f32>,
    /// Values when acting.
    pub values: Vec<f32>,
    /// Rewards (truncations already bootstrapped).
    pub rewards: Vec<f32>,
    /// Terminal flags.
    pub terminated: Vec<bool>,
    /// Time-limit flags.
    pub truncated: Vec<bool>,
    /// `terminated || truncated`.
    pub dones: Vec<bool>,
    /// GAE advantages (normalised after [`crate::Ppo::update`]'s first phase).
    pub advantages: Vec<f32>,
    /// Value targets.
    pub returns: Vec<f32>,
    /// Steps filled so far.
    pub len: usize,
}

impl RolloutStorage {
    /// Allocates a rollout.
    pub fn new(steps: usize, envs: usize, obs_dim: usize, critic_obs_dim: usize, action_dim: usize) -> Self {
        let n = steps * envs;
        Self {
            envs,
            steps,
            obs_dim,
            critic_obs_dim,
            action_dim,
            obs: vec![0.0; n * obs_dim],
            critic_obs: vec![0.0; n * critic_obs_dim],
            actions: vec![0.0; n * action_dim],
            means: vec![0.0; n * action_dim],
            stds: vec![0.0; steps * action_dim],
            logp: vec![0.0; n],
            values: vec![0.0; n],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            dones: vec![false; n],
            advantages: vec![0.0; n],
            returns: vec![0.0; n],
            len: 0,
        }
    }

    /// Samples in the rollout.
    pub fn batch(&self) -> usize {
        self.steps * self.envs
    }

    /// Row range of step `t` in the per-sample arrays.
    pub fn rows(&self, t: usize) -> std::ops::Range<usize> {
        t * self.envs..(t + 1) * self.envs
    }
}
