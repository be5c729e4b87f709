//! The on-policy runner: collect a rollout, compute GAE, update, log, checkpoint, resume.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

use locowm_nn::{NnError, Rng, SeedableRng, TensorFile, atomic_write};

use crate::config::PpoConfig;
use crate::gae::{bootstrap_truncations, compute_gae};
use crate::ppo::{Ppo, UpdateStats};
use crate::storage::RolloutStorage;
use crate::traits::{ActorCritic, StepInfo, TermSum, VecEnv};

/// What one iteration reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IterationLog {
    /// Iteration index (0-based) that just finished.
    pub iteration: u64,
    /// Environment steps so far (all envs).
    pub env_steps: u64,
    /// Mean return of the last ≤100 finished episodes (undiscounted, without bootstraps).
    pub mean_return: f32,
    /// Mean length of the same episodes.
    pub mean_length: f32,
    /// Episodes finished in this iteration.
    pub episodes: usize,
    /// Mean per-episode sum of each named reward term, over episodes finished this
    /// iteration, in first-seen order.
    pub terms: Vec<(&'static str, f32)>,
    /// Update statistics.
    pub update: UpdateStats,
    /// Seconds spent collecting.
    pub collect_s: f32,
    /// Seconds spent learning.
    pub learn_s: f32,
    /// Environment samples per second over the whole iteration.
    pub samples_per_s: f32,
    /// Environments reset because of a non-finite state, this iteration.
    pub nonfinite_resets: u64,
}

/// A runner owning the environment, the actor-critic and PPO's state.
#[derive(Debug)]
pub struct OnPolicyRunner<E: VecEnv, A: ActorCritic> {
    /// The environment.
    pub env: E,
    /// The actor-critic being trained.
    pub ac: A,
    /// Optimiser state.
    pub ppo: Ppo,
    /// The rollout buffer.
    pub storage: RolloutStorage,
    /// Iterations completed.
    pub iteration: u64,
    /// Environment steps completed.
    pub env_steps: u64,
    seed: u64,
    ep_return: Vec<f32>,
    ep_length: Vec<u32>,
    recent_returns: VecDeque<f32>,
    recent_lengths: VecDeque<f32>,
    mean: Vec<f32>,
    value: Vec<f32>,
    terms: Vec<TermSum>,
}

/// A 64-bit mix so that per-iteration seeds are unrelated (SplitMix64's finaliser).
pub fn mix_seed(seed: u64, stream: u64) -> u64 {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl<E: VecEnv, A: ActorCritic> OnPolicyRunner<E, A> {
    /// Resets the environment from `seed` and prepares the rollout buffer.
    pub fn new(mut env: E, mut ac: A, cfg: PpoConfig, seed: u64) -> Self {
        let spec = env.spec();
        assert_eq!(spec.obs_dim, ac.obs_dim(), "env obs_dim vs actor");
        assert_eq!(spec.critic_obs_dim, ac.critic_obs_dim(), "env critic_obs_dim vs critic");
        assert_eq!(spec.action_dim, ac.action_dim(), "env action_dim vs actor");
        env.reset(seed);
        let storage = RolloutStorage::new(
            cfg.steps_per_env,
            spec.num_envs,
            spec.obs_dim,
            spec.critic_obs_dim,
            spec.action_dim,
        );
        let ppo = Ppo::new(cfg, &mut ac);
        let n = spec.num_envs;
        Self {
            env,
            ac,
            ppo,
            storage,
            iteration: 0,
            env_steps: 0,
            seed,
            ep_return: vec![0.0; n],
            ep_length: vec![0; n],
            recent_returns: VecDeque::with_capacity(100),
            recent_lengths: VecDeque::with_capacity(100),
            mean: vec![0.0; n * spec.action_dim],
            value: vec![0.0; n],
            terms: Vec::new(),
        }
    }

    /// Runs one iteration: collect, GAE, update.
    pub fn iterate(&mut self) -> IterationLog {
        self.iterate_with(|_, _| {})
    }

    /// Like [`OnPolicyRunner::iterate`], calling `on_step(t, info)` after every environment
    /// step of the collection (e.g. to record world-model targets alongside the rollout).
    pub fn iterate_with(&mut self, mut on_step: impl FnMut(usize, &E::Info)) -> IterationLog {
        let mut rng = Rng::seed_from_u64(mix_seed(self.seed, self.iteration));
        let spec = self.env.spec();
        let (n, ad, od, cd) = (spec.num_envs, spec.action_dim, spec.obs_dim, spec.critic_obs_dim);
        let t0 = Instant::now();
        let mut episodes = 0usize;
        let mut term_acc: Vec<(&'static str, f64)> = Vec::new();
        let mut nonfinite = 0u64;

        // Collect.
        let st = &mut self.storage;
        for t in 0..st.steps {
            let rows = st.rows(t);
            {
                let (obs, critic_obs) = self.env.observations();
                st.obs[rows.start * od..rows.end * od].copy_from_slice(obs);
                st.critic_obs[rows.start * cd..rows.end * cd].copy_from_slice(critic_obs);
            }
            let obs = &st.obs[rows.start * od..rows.end * od];
            let critic_obs = &st.critic_obs[rows.start * cd..rows.end * cd];
            self.ac.act(obs, critic_obs, n, &mut self.mean, &mut self.value);
            let g = self.ac.gaussian();
            let actions = &mut st.actions[rows.start * ad..rows.end * ad];
            g.sample(&self.mean, &mut rng, actions);
            g.log_prob(&self.mean, actions, &mut st.logp[rows.clone()]);
            g.std_into(&mut st.stds[t * ad..(t + 1) * ad]);
            st.means[rows.start * ad..rows.end * ad].copy_from_slice(&self.mean);
            st.values[rows.clone()].copy_from_slice(&self.value);

            let tr = self.env.step(&st.actions[rows.start * ad..rows.end * ad]);
            on_step(t, tr.info);
            self.terms.clear();
            tr.info.finished_episode_terms(&mut self.terms);
            nonfinite += tr.info.nonfinite_resets();
            for ts in &self.terms {
                match term_acc.iter_mut().find(|(k, _)| *k == ts.name) {
                    Some((_, v)) => *v += ts.sum as f64,
                    None => term_acc.push((ts.name, ts.sum as f64)),
                }
            }
            for e in 0..n {
                let i = rows.start + e;
                st.rewards[i] = tr.reward[e];
                st.terminated[i] = tr.terminated[e];
                st.truncated[i] = tr.truncated[e];
                st.dones[i] = tr.terminated[e] || tr.truncated[e];
                self.ep_return[e] += tr.reward[e];
                self.ep_length[e] += 1;
                if st.dones[i] {
                    episodes += 1;
                    if self.recent_returns.len() == 100 {
                        self.recent_returns.pop_front();
                        self.recent_lengths.pop_front();
                    }
                    self.recent_returns.push_back(self.ep_return[e]);
                    self.recent_lengths.push_back(self.ep_length[e] as f32);
                    self.ep_return[e] = 0.0;
                    self.ep_length[e] = 0;
                }
            }
            bootstrap_truncations(
                &mut st.rewards[rows.clone()],
                &st.truncated[rows.clone()],
                &st.terminated[rows.clone()],
                &st.values[rows.clone()],
                self.ppo.cfg.gamma,
            );
        }
        st.len = st.steps;
        // Bootstrap value of the state after the last step.
        {
            let (obs, critic_obs) = self.env.observations();
            self.ac.act(obs, critic_obs, n, &mut self.mean, &mut self.value);
        }
        compute_gae(
            &st.rewards,
            &st.dones,
            &st.values,
            &self.value,
            n,
            self.ppo.cfg.gamma,
            self.ppo.cfg.lambda,
            &mut st.advantages,
            &mut st.returns,
        );
        let collect_s = t0.elapsed().as_secs_f32();

        // Learn.
        let t1 = Instant::now();
        let update = self.ppo.update(&mut self.ac, &mut self.storage, &mut rng);
        let learn_s = t1.elapsed().as_secs_f32();

        self.iteration += 1;
        let samples = (self.storage.steps * n) as u64;
        self.env_steps += samples;
        let mean = |q: &VecDeque<f32>| {
            if q.is_empty() {
                f32::NAN
            } else {
                q.iter().sum::<f32>() / q.len() as f32
            }
        };
        IterationLog {
            iteration: self.iteration - 1,
            env_steps: self.env_steps,
            mean_return: mean(&self.recent_returns),
            mean_length: mean(&self.recent_lengths),
            episodes,
            terms: term_acc
                .into_iter()
                .map(|(k, v)| (k, (v / episodes.max(1) as f64) as f32))
                .collect(),
            update,
            collect_s,
            learn_s,
            samples_per_s: samples as f32 / (collect_s + learn_s),
            nonfinite_resets: nonfinite,
        }
    }
}

impl IterationLog {
    /// One line for a progress bar: return, length, losses, KL, learning rate, throughput.
    pub fn summary(&self) -> String {
        format!(
            "return {:.3}  len {:.0}  vloss {:.4}  kl {:.4}  lr {:.1e}  std {:.3}  {:.0} samples/s ({:.2} s collect, {:.2} s learn)",
            self.mean_return,
            self.mean_length,
            self.update.value_loss,
            self.update.kl,
            self.update.learning_rate,
            self.update.action_std,
            self.samples_per_s,
            self.collect_s,
            self.learn_s
        )
    }

    /// The per-term reward table: name and mean per finished episode.
    pub fn term_table(&self) -> String {
        let mut t = String::from("  reward term                  mean per episode\n");
        for (name, v) in &self.terms {
            t.push_str(&format!("  {name:<28} {v:>10.4}\n"));
        }
        t
    }
}

/// The checkpoint hooks a runner needs from its actor-critic and environment.
pub trait Checkpoint {
    /// Adds this object's tensors and metadata.
    fn write_checkpoint(&self, f: &mut TensorFile);
    /// Restores them.
    fn read_checkpoint(&mut self, path: &Path, f: &mut TensorFile) -> Result<(), NnError>;
}

impl Checkpoint for crate::MlpActorCritic {
    fn write_checkpoint(&self, f: &mut TensorFile) {
        self.write_tensors(f);
    }
    fn read_checkpoint(&mut self, path: &Path, f: &mut TensorFile) -> Result<(), NnError> {
        self.read_tensors(path, f)
    }
}

/// An environment whose full state can be saved, so that a resumed run continues
/// bit-identically. Environments that cannot are restarted from a fresh seed on resume.
pub trait EnvSnapshot {
    /// The complete state as bytes (`&mut`: taking it may borrow parts out and back).
    fn snapshot(&mut self) -> Vec<u8>;
    /// Restores a snapshot; the error says what did not match.
    fn restore(&mut self, bytes: &[u8]) -> Result<(), crate::SnapshotError>;
}

fn ep_file(path: &Path) -> PathBuf {
    path.with_extension("episodes.json")
}

impl<E: VecEnv + EnvSnapshot, A: ActorCritic + Checkpoint> OnPolicyRunner<E, A> {
    /// Writes the whole training state atomically: networks and optimiser to `path`
    /// (safetensors), the environment snapshot to `path.env`, episode trackers to
    /// `path.episodes.json`.
    pub fn save(&mut self, path: &Path) -> Result<(), NnError> {
        let mut f = TensorFile::default();
        f.metadata.insert("format".into(), "locowm-ppo-checkpoint".into());
        f.metadata
            .insert("format_version".into(), locowm_nn::FORMAT_VERSION.into());
        f.metadata.insert("iteration".into(), self.iteration.to_string());
        f.metadata.insert("env_steps".into(), self.env_steps.to_string());
        f.metadata.insert("seed".into(), self.seed.to_string());
        f.metadata
            .insert("ppo_config".into(), serde_json::to_string(&self.ppo.cfg).unwrap());
        self.ac.write_checkpoint(&mut f);
        self.ppo.write_state(&mut f);
        f.insert("runner.ep_return", &[self.ep_return.len()], &self.ep_return);
        let lens: Vec<f32> = self.ep_length.iter().map(|&l| l as f32).collect();
        f.insert("runner.ep_length", &[lens.len()], &lens);
        let io = |e: std::io::Error| NnError::Checkpoint {
            path: path.to_path_buf(),
            field: "file".into(),
            reason: e.to_string(),
        };
        atomic_write(&path.with_extension("env"), &self.env.snapshot()).map_err(io)?;
        let recent = serde_json::json!({"returns": self.recent_returns, "lengths": self.recent_lengths});
        atomic_write(&ep_file(path), recent.to_string().as_bytes()).map_err(io)?;
        f.save(path)
    }

    /// Restores a state written by [`OnPolicyRunner::save`] into a runner built with the
    /// same configuration.
    pub fn resume(&mut self, path: &Path) -> Result<(), NnError> {
        let mut f = TensorFile::load(path)?;
        locowm_nn::check_meta(path, &f, "format", "locowm-ppo-checkpoint")?;
        let parse = |f: &TensorFile, key: &str| -> Result<u64, NnError> {
            let s = f.meta(path, key)?;
            s.parse().map_err(|_| NnError::Checkpoint {
                path: path.to_path_buf(),
                field: key.into(),
                reason: format!("not an integer: {s:?}"),
            })
        };
        let want_cfg = serde_json::to_string(&self.ppo.cfg).unwrap();
        locowm_nn::check_meta(path, &f, "ppo_config", &want_cfg)?;
        self.iteration = parse(&f, "iteration")?;
        self.env_steps = parse(&f, "env_steps")?;
        self.seed = parse(&f, "seed")?;
        self.ac.read_checkpoint(path, &mut f)?;
        self.ppo.read_state(path, &mut f)?;
        let n = self.ep_return.len();
        self.ep_return = f.take(path, "runner.ep_return", &[n])?;
        self.ep_length = f
            .take(path, "runner.ep_length", &[n])?
            .iter()
            .map(|&l| l as u32)
            .collect();
        f.expect_empty(path)?;
        let env_path = path.with_extension("env");
        let bytes = std::fs::read(&env_path).map_err(|e| NnError::Checkpoint {
            path: env_path.clone(),
            field: "file".into(),
            reason: e.to_string(),
        })?;
        self.env.restore(&bytes).map_err(|e| NnError::Checkpoint {
            path: env_path,
            field: format!("environment.{}", e.field),
            reason: e.reason,
        })?;
        let ep = ep_file(path);
        let text = std::fs::read_to_string(&ep).map_err(|e| NnError::Checkpoint {
            path: ep.clone(),
            field: "file".into(),
            reason: e.to_string(),
        })?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| NnError::Checkpoint {
            path: ep.clone(),
            field: "file".into(),
            reason: e.to_string(),
        })?;
        let list = |k: &str| -> Result<VecDeque<f32>, NnError> {
            v[k].as_array()
                .ok_or_else(|| NnError::Checkpoint {
                    path: ep.clone(),
                    field: k.into(),
                    reason: "expected a list".into(),
                })?
                .iter()
                .map(|x| {
                    x.as_f64().map(|x| x as f32).ok_or_else(|| NnError::Checkpoint {
                        path: ep.clone(),
                        field: k.into(),
                        reason: "expected numbers".into(),
                    })
                })
                .collect()
        };
        self.recent_returns = list("returns")?;
        self.recent_lengths = list("lengths")?;
        Ok(())
    }
}
