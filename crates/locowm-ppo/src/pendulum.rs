//! Gymnasium's `Pendulum-v1`, exactly: dynamics, reward and 200-step time limit. The
//! standard task on which this crate's PPO is checked against stable-baselines3.

use locowm_nn::{Rng, RngExt, SeedableRng};

use crate::runner::EnvSnapshot;
use crate::traits::{EnvSpec, Transition, VecEnv};

const MAX_SPEED: f64 = 8.0;
const MAX_TORQUE: f64 = 2.0;
const DT: f64 = 0.05;
const G: f64 = 10.0;
const M: f64 = 1.0;
const L: f64 = 1.0;
/// Gymnasium's `TimeLimit` for Pendulum-v1.
pub const EPISODE_STEPS: u32 = 200;

/// `n` independent pendulums with auto-reset. Observation `[cos θ, sin θ, θ̇]`; the critic
/// sees the same. Action: torque, clipped to ±2 inside the environment.
#[derive(Clone, Debug)]
pub struct Pendulum {
    theta: Vec<f64>,
    theta_dot: Vec<f64>,
    t: Vec<u32>,
    rng: Rng,
    obs: Vec<f32>,
    reward: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

fn angle_normalize(x: f64) -> f64 {
    (x + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

impl Pendulum {
    /// `n` pendulums; call [`VecEnv::reset`] before stepping.
    pub fn new(n: usize) -> Self {
        Self {
            theta: vec![0.0; n],
            theta_dot: vec![0.0; n],
            t: vec![0; n],
            rng: Rng::seed_from_u64(0),
            obs: vec![0.0; 3 * n],
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
        }
    }

    fn reset_one(&mut self, i: usize) {
        self.theta[i] = self.rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        self.theta_dot[i] = self.rng.random_range(-1.0..1.0);
        self.t[i] = 0;
    }

    fn write_obs(&mut self, i: usize) {
        self.obs[3 * i] = self.theta[i].cos() as f32;
        self.obs[3 * i + 1] = self.theta[i].sin() as f32;
        self.obs[3 * i + 2] = self.theta_dot[i] as f32;
    }
}

impl VecEnv for Pendulum {
    type Info = ();
    fn spec(&self) -> EnvSpec {
        EnvSpec {
            num_envs: self.theta.len(),
            obs_dim: 3,
            critic_obs_dim: 3,
            action_dim: 1,
        }
    }
    fn reset(&mut self, seed: u64) {
        self.rng = Rng::seed_from_u64(seed);
        for i in 0..self.theta.len() {
            self.reset_one(i);
            self.write_obs(i);
        }
    }
    fn observations(&self) -> (&[f32], &[f32]) {
        (&self.obs, &self.obs)
    }
    fn step(&mut self, actions: &[f32]) -> Transition<'_, ()> {
        for i in 0..self.theta.len() {
            let u = (actions[i] as f64).clamp(-MAX_TORQUE, MAX_TORQUE);
            let th = self.theta[i];
            let thdot = self.theta_dot[i];
            let cost = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + 0.001 * u * u;
            let new_thdot =
                (thdot + (3.0 * G / (2.0 * L) * th.sin() + 3.0 / (M * L * L) * u) * DT).clamp(-MAX_SPEED, MAX_SPEED);
            self.theta[i] = th + new_thdot * DT;
            self.theta_dot[i] = new_thdot;
            self.t[i] += 1;
            self.reward[i] = -cost as f32;
            self.terminated[i] = false;
            self.truncated[i] = self.t[i] >= EPISODE_STEPS;
            if self.truncated[i] {
                self.reset_one(i);
            }
            self.write_obs(i);
        }
        Transition {
            reward: &self.reward,
            terminated: &self.terminated,
            truncated: &self.truncated,
            obs: &self.obs,
            critic_obs: &self.obs,
            info: &(),
        }
    }
}

impl EnvSnapshot for Pendulum {
    fn snapshot(&mut self) -> Vec<u8> {
        let mut b = Vec::new();
        for i in 0..self.theta.len() {
            b.extend(self.theta[i].to_le_bytes());
            b.extend(self.theta_dot[i].to_le_bytes());
            b.extend(self.t[i].to_le_bytes());
        }
        b.extend(serde_json::to_vec(&self.rng).expect("rng state serialises"));
        b
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), crate::SnapshotError> {
        let n = self.theta.len();
        if bytes.len() <= n * 20 {
            return Err(crate::SnapshotError {
                field: "length".into(),
                reason: format!("snapshot has {} bytes, too few for {n} pendulums", bytes.len()),
            });
        }
        self.rng = serde_json::from_slice(&bytes[n * 20..]).map_err(|e| crate::SnapshotError {
            field: "rng".into(),
            reason: e.to_string(),
        })?;
        for i in 0..n {
            let o = i * 20;
            self.theta[i] = f64::from_le_bytes(bytes[o..o + 8].try_into().unwrap());
            self.theta_dot[i] = f64::from_le_bytes(bytes[o + 8..o + 16].try_into().unwrap());
            self.t[i] = u32::from_le_bytes(bytes[o + 16..o + 20].try_into().unwrap());
            self.write_obs(i);
        }
        Ok(())
    }
}

/// Settings of the Pendulum proof run.
#[derive(Clone, Debug, PartialEq)]
pub struct PendulumRun {
    /// Parallel pendulums.
    pub envs: usize,
    /// Environment steps to train for (rounded up to whole iterations).
    pub env_steps: u64,
    /// Hidden widths of actor and critic.
    pub hidden: Vec<usize>,
    /// Initial σ.
    pub init_std: f32,
    /// PPO settings.
    pub ppo: crate::PpoConfig,
}

impl Default for PendulumRun {
    /// The rl-zoo Pendulum settings mapped onto this PPO: 4 envs × 1024 steps, γ 0.9,
    /// λ 0.95, 10 epochs, minibatch 64, lr 1e-3, no entropy bonus, and SB3's defaults where
    /// the zoo is silent (value coefficient 0.5, unclipped value loss, grad norm 0.5) — but
    /// clip 0.1, not the zoo's 0.2: the zoo explores with gSDE, which we do not have, and
    /// with plain Gaussian noise clip 0.2 left 3 of 16 seeds in the hanging-down optimum
    /// (≈ −670) while 0.1 passes all 16 (docs/decisions.md, "Pendulum recipe"). No value
    /// clamp: that is LocoWM's, tuned to its reward scale.
    fn default() -> Self {
        Self {
            envs: 4,
            env_steps: 200_000,
            hidden: vec![64, 64],
            init_std: 1.0,
            ppo: crate::PpoConfig {
                steps_per_env: 1024,
                epochs: 10,
                minibatches: 64,
                gamma: 0.9,
                lambda: 0.95,
                learning_rate: 1e-3,
                clip: 0.1,
                schedule: crate::Schedule::Fixed,
                entropy_coef: 0.0,
                value_clamp: None,
                max_grad_norm: 0.5,
                clipped_value_loss: false,
                value_coef: 0.5,
                ..Default::default()
            },
        }
    }
}

/// Builds a runner for `run` from `seed`.
pub fn runner(run: &PendulumRun, seed: u64) -> crate::OnPolicyRunner<Pendulum, crate::MlpActorCritic> {
    use locowm_nn::{DiagGaussian, MlpConfig};
    let mut sizes = vec![3];
    sizes.extend(&run.hidden);
    let mut actor = sizes.clone();
    actor.push(1);
    let mut critic = sizes;
    critic.push(1);
    let mut rng = Rng::seed_from_u64(crate::mix_seed(seed, u64::MAX));
    let ac = crate::MlpActorCritic::new(
        &MlpConfig::new(&actor),
        &MlpConfig::new(&critic),
        DiagGaussian::with_log_std(1, run.init_std),
        &mut rng,
    );
    crate::OnPolicyRunner::new(Pendulum::new(run.envs), ac, run.ppo.clone(), seed)
}

/// Mean undiscounted return of `episodes` deterministic (mean-action) episodes, all run
/// side by side from `seed`.
pub fn evaluate(policy: &mut impl crate::Policy, episodes: usize, seed: u64) -> f32 {
    let mut env = Pendulum::new(episodes);
    env.reset(seed);
    let mut total = 0.0f64;
    let mut actions = vec![0.0f32; episodes];
    for _ in 0..EPISODE_STEPS {
        let obs = env.observations().0.to_vec();
        policy.act_deterministic(&obs, episodes, &mut actions);
        let tr = env.step(&actions);
        total += tr.reward.iter().map(|&r| r as f64).sum::<f64>();
    }
    (total / episodes as f64) as f32
}
