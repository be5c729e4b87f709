//! The narrow interfaces PPO is generic over: a vectorised environment, a policy and an
//! actor-critic.

use locowm_nn::{DiagGaussian, Rng};

/// Sizes of a vectorised environment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EnvSpec {
    /// Environments stepped together.
    pub num_envs: usize,
    /// Actor observation width.
    pub obs_dim: usize,
    /// Critic (privileged) observation width.
    pub critic_obs_dim: usize,
    /// Action width.
    pub action_dim: usize,
}

/// What one vectorised step returns. Slices have one entry per environment (observations
/// `num_envs × width`, row-major). Observations of an environment that finished in this
/// step are already those of its next episode (auto-reset).
#[derive(Debug)]
pub struct Transition<'a, I> {
    /// Reward of the step.
    pub reward: &'a [f32],
    /// The episode ended in a terminal state (no bootstrap).
    pub terminated: &'a [bool],
    /// The episode was cut by a time limit (bootstrap with the value).
    pub truncated: &'a [bool],
    /// Actor observations after the step.
    pub obs: &'a [f32],
    /// Critic observations after the step.
    pub critic_obs: &'a [f32],
    /// Typed extra information.
    pub info: &'a I,
}

/// The sum of one named reward term over a finished episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TermSum {
    /// Term name.
    pub name: &'static str,
    /// Sum over the episode (already × weight × dt).
    pub sum: f32,
}

/// Typed step information PPO's runner understands.
pub trait StepInfo {
    /// For every episode that ended in this step, its per-term reward sums. Default: none.
    fn finished_episode_terms(&self, _out: &mut Vec<TermSum>) {}
    /// How many environments were reset this step because their state went non-finite.
    fn nonfinite_resets(&self) -> u64 {
        0
    }
}

impl StepInfo for () {}

/// A batch of environments stepped in lockstep with automatic reset.
pub trait VecEnv {
    /// Typed step information.
    type Info: StepInfo;
    /// Sizes.
    fn spec(&self) -> EnvSpec;
    /// Resets every environment from `seed`; observations are then available.
    fn reset(&mut self, seed: u64);
    /// Current `(actor, critic)` observations.
    fn observations(&self) -> (&[f32], &[f32]);
    /// Applies `actions` (`num_envs × action_dim`) for one step.
    fn step(&mut self, actions: &[f32]) -> Transition<'_, Self::Info>;
}

/// Something that maps batched observations to actions.
pub trait Policy {
    /// Observation width.
    fn obs_dim(&self) -> usize;
    /// Action width.
    fn action_dim(&self) -> usize;
    /// Mean actions for the rows of `obs`.
    fn act_deterministic(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]);
    /// Sampled actions for the rows of `obs`.
    fn act_stochastic(&mut self, obs: &[f32], batch: usize, rng: &mut Rng, actions: &mut [f32]);
}

/// A trainable actor-critic. The actor may be a composite (a frozen base plus a trainable
/// residual); only what [`ActorCritic::param_groups`] returns is optimised.
pub trait ActorCritic {
    /// Observation width of the actor.
    fn obs_dim(&self) -> usize;
    /// Observation width of the critic.
    fn critic_obs_dim(&self) -> usize;
    /// Action width.
    fn action_dim(&self) -> usize;
    /// The action distribution around the actor's mean.
    fn gaussian(&self) -> &DiagGaussian;
    /// Inference for a rollout step: writes action means and values for `batch` rows.
    fn act(&mut self, obs: &[f32], critic_obs: &[f32], batch: usize, mean: &mut [f32], value: &mut [f32]);
    /// Training forward for a minibatch; keeps what [`ActorCritic::backward`] needs and
    /// returns `(means, values)`.
    fn forward_train(&mut self, obs: &[f32], critic_obs: &[f32], batch: usize) -> (&[f32], &[f32]);
    /// Backward for the last [`ActorCritic::forward_train`]: `dmean`, `dvalue` are the loss
    /// gradients w.r.t. its outputs, `dstd_param` w.r.t. the Gaussian's parameter. Overwrites
    /// the gradients of every trainable parameter.
    fn backward(&mut self, dmean: &[f32], dvalue: &[f32], dstd_param: &[f32]);
    /// `(parameters, gradients)` of every trainable group, in a fixed order.
    fn param_groups(&mut self) -> Vec<(&mut [f32], &mut [f32])>;
}
