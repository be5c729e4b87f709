//! Rollouts of a frozen controller, recorded for the substate models: what the world-model
//! polish trains on and what `eval-wm` measures on. They go through the same interfaces as
//! everything else — [`Controller`] for the actions, [`VecEnv`] for the simulator — so any
//! controller can be rolled out.

use locowm_adapter::Controller;
use locowm_nn::{Rng, standard_normal};
use locowm_ppo::VecEnv;
use locowm_spec::{ACTIONS, POLICY_OBS, SUBSTATE};

use crate::sim_env::SimEnv;

/// One recorded rollout of `steps` control steps on `envs` robots (row = step · envs + env).
#[derive(Clone, Debug, Default)]
pub struct Recorded {
    /// Robots.
    pub envs: usize,
    /// Control steps.
    pub steps: usize,
    /// Policy observations o_t, `steps · envs × 262`.
    pub obs: Vec<f32>,
    /// Executed actions, `steps · envs × 16`.
    pub actions: Vec<f32>,
    /// The world-model target s_{t+1} read after each step, `steps · envs × 9`.
    pub substate: Vec<f32>,
    /// The episode ended at this step (terminated or truncated).
    pub done: Vec<bool>,
}

impl Recorded {
    /// Buffers for `steps` steps of `envs` robots.
    pub fn new(envs: usize, steps: usize) -> Self {
        let n = envs * steps;
        Self {
            envs,
            steps,
            obs: vec![0.0; n * POLICY_OBS],
            actions: vec![0.0; n * ACTIONS],
            substate: vec![0.0; n * SUBSTATE],
            done: vec![false; n],
        }
    }

    /// Samples: `steps · envs`.
    pub fn len(&self) -> usize {
        self.envs * self.steps
    }

    /// Whether it holds no sample.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Rolls `ctl` out for `out.steps` steps in `env`, continuing from its current state, with
/// Gaussian noise of std `noise` added to every action (0: the controller's own actions),
/// and records every step into `out`.
///
/// # Panics
/// If `out` was sized for another number of robots than `env` has.
pub fn roll_out(env: &mut SimEnv, ctl: &mut dyn Controller, noise: f32, rng: &mut Rng, out: &mut Recorded) {
    let envs = out.envs;
    assert_eq!(env.spec().num_envs, envs, "recording buffers vs robots");
    let (od, ad, sd) = (POLICY_OBS, ACTIONS, SUBSTATE);
    for t in 0..out.steps {
        let o = &mut out.obs[t * envs * od..(t + 1) * envs * od];
        o.copy_from_slice(env.observations().0);
        let a = &mut out.actions[t * envs * ad..(t + 1) * envs * ad];
        ctl.act(o, envs, a);
        if noise > 0.0 {
            a.iter_mut().for_each(|v| *v += noise * standard_normal(rng));
        }
        let tr = env.step(a);
        for e in 0..envs {
            out.done[t * envs + e] = tr.terminated[e] || tr.truncated[e];
        }
        out.substate[t * envs * sd..(t + 1) * envs * sd].copy_from_slice(&tr.info.wm_target);
    }
}
