//! The plain actor-critic: an actor MLP for the mean, a critic MLP for the value, and a
//! state-independent diagonal Gaussian (rsl_rl's `ActorCritic`).

use std::path::Path;

use locowm_nn::{DiagGaussian, Mlp, MlpConfig, MlpWorkspace, NnError, Parallelism, Rng, TensorFile};

use crate::traits::{ActorCritic, Policy};

/// Actor and critic MLPs plus the Gaussian head, with their gradients and workspaces.
#[derive(Clone, Debug)]
pub struct MlpActorCritic {
    /// Mean network.
    pub actor: Mlp,
    /// Value network (output width 1).
    pub critic: Mlp,
    /// Action distribution.
    pub gauss: DiagGaussian,
    grad_actor: Vec<f32>,
    grad_critic: Vec<f32>,
    grad_std: Vec<f32>,
    ws_actor: MlpWorkspace,
    ws_critic: MlpWorkspace,
    obs: Vec<f32>,
    critic_obs: Vec<f32>,
    batch: usize,
}

impl MlpActorCritic {
    /// Builds the networks with PyTorch init, drawing actor then critic from `rng`.
    pub fn new(actor: &MlpConfig, critic: &MlpConfig, gauss: DiagGaussian, rng: &mut Rng) -> Self {
        let actor = Mlp::new(actor, rng);
        let critic = Mlp::new(critic, rng);
        Self::from_parts(actor, critic, gauss)
    }

    /// Wraps existing networks.
    ///
    /// # Panics
    /// If the critic's output is not 1 wide or the Gaussian's width differs from the actor's.
    pub fn from_parts(actor: Mlp, critic: Mlp, gauss: DiagGaussian) -> Self {
        assert_eq!(critic.output_dim(), 1, "critic must output one value");
        assert_eq!(gauss.dim(), actor.output_dim(), "gaussian width vs actor output");
        Self {
            grad_actor: vec![0.0; actor.params().len()],
            grad_critic: vec![0.0; critic.params().len()],
            grad_std: vec![0.0; gauss.dim()],
            ws_actor: actor.workspace(1),
            ws_critic: critic.workspace(1),
            actor,
            critic,
            gauss,
            obs: Vec::new(),
            critic_obs: Vec::new(),
            batch: 0,
        }
    }

    fn ensure(&mut self, batch: usize) {
        if self.ws_actor.capacity() < batch {
            self.ws_actor = self.actor.workspace(batch);
            self.ws_critic = self.critic.workspace(batch);
        }
    }

    /// Writes `actor.*`, `critic.*` and `std` tensors plus the Gaussian's metadata.
    pub fn write_tensors(&self, f: &mut TensorFile) {
        self.actor.write_tensors("actor.", f);
        self.critic.write_tensors("critic.", f);
        f.insert("std_param", &[self.gauss.dim()], &self.gauss.param);
        f.metadata
            .insert("actor.architecture".into(), format!("{:?}", self.actor.sizes()));
        f.metadata
            .insert("critic.architecture".into(), format!("{:?}", self.critic.sizes()));
        f.metadata.insert(
            "std_param.kind".into(),
            serde_json::to_string(&self.gauss.kind).unwrap(),
        );
    }

    /// Reads what [`MlpActorCritic::write_tensors`] wrote, into networks of this shape.
    pub fn read_tensors(&mut self, path: &Path, f: &mut TensorFile) -> Result<(), NnError> {
        let kind = serde_json::to_string(&self.gauss.kind).unwrap();
        locowm_nn::check_meta(path, f, "std_param.kind", &kind)?;
        self.actor = Mlp::read_tensors(path, f, "actor.", self.actor.sizes())?;
        self.critic = Mlp::read_tensors(path, f, "critic.", self.critic.sizes())?;
        self.gauss.param = f.take(path, "std_param", &[self.gauss.dim()])?;
        Ok(())
    }
}

impl Policy for MlpActorCritic {
    fn obs_dim(&self) -> usize {
        self.actor.input_dim()
    }
    fn action_dim(&self) -> usize {
        self.actor.output_dim()
    }
    fn act_deterministic(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]) {
        self.ensure(batch);
        let m = self
            .actor
            .forward(obs, batch, &mut self.ws_actor, Parallelism::from_pool());
        actions.copy_from_slice(m);
    }
    fn act_stochastic(&mut self, obs: &[f32], batch: usize, rng: &mut Rng, actions: &mut [f32]) {
        self.ensure(batch);
        let m = self
            .actor
            .forward(obs, batch, &mut self.ws_actor, Parallelism::from_pool());
        self.gauss.sample(m, rng, actions);
    }
}

impl ActorCritic for MlpActorCritic {
    fn obs_dim(&self) -> usize {
        self.actor.input_dim()
    }
    fn critic_obs_dim(&self) -> usize {
        self.critic.input_dim()
    }
    fn action_dim(&self) -> usize {
        self.actor.output_dim()
    }
    fn gaussian(&self) -> &DiagGaussian {
        &self.gauss
    }
    fn act(&mut self, obs: &[f32], critic_obs: &[f32], batch: usize, mean: &mut [f32], value: &mut [f32]) {
        self.ensure(batch);
        let par = Parallelism::from_pool();
        mean.copy_from_slice(self.actor.forward(obs, batch, &mut self.ws_actor, par));
        value.copy_from_slice(self.critic.forward(critic_obs, batch, &mut self.ws_critic, par));
    }
    fn forward_train(&mut self, obs: &[f32], critic_obs: &[f32], batch: usize) -> (&[f32], &[f32]) {
        self.ensure(batch);
        self.batch = batch;
        self.obs.clear();
        self.obs.extend_from_slice(obs);
        self.critic_obs.clear();
        self.critic_obs.extend_from_slice(critic_obs);
        let par = Parallelism::from_pool();
        self.actor.forward(obs, batch, &mut self.ws_actor, par);
        self.critic.forward(critic_obs, batch, &mut self.ws_critic, par);
        (self.ws_actor.output(batch), self.ws_critic.output(batch))
    }
    fn backward(&mut self, dmean: &[f32], dvalue: &[f32], dstd_param: &[f32]) {
        let par = Parallelism::from_pool();
        let b = self.batch;
        self.actor
            .backward(&self.obs, b, &mut self.ws_actor, dmean, &mut self.grad_actor, None, par);
        self.critic.backward(
            &self.critic_obs,
            b,
            &mut self.ws_critic,
            dvalue,
            &mut self.grad_critic,
            None,
            par,
        );
        self.grad_std.copy_from_slice(dstd_param);
    }
    fn param_groups(&mut self) -> Vec<(&mut [f32], &mut [f32])> {
        vec![
            (self.actor.params_mut(), &mut self.grad_actor),
            (self.critic.params_mut(), &mut self.grad_critic),
            (&mut self.gauss.param, &mut self.grad_std),
        ]
    }
}
