//! Stage 2: the residual adapter. The Stage-1 base policy π_b and its world model f are
//! frozen; a zero-initialised adapter π_r([o_t, a_b, ẑ]) is trained by PPO on the transport
//! task, and the executed action is drawn from N(a_b + a_r, σ) with a learned log σ. React
//! feeds the adapter zeros instead of the forecast; Recon feeds it the Stage-1 Recon model's
//! reconstruction of the current substate (paper §3.3, reference facts §5, §7, §8.3).
//!
//! The run is the shared [`crate::ppo_run::run_ppo`] loop; what is Stage 2's is the composed
//! actor-critic ([`ResidualActorCritic`]) and [`Stage2Hooks`].

use std::path::{Path, PathBuf};

use locowm_adapter::checkpoint::{CheckpointDir, Manifest, Variant, Verify, react_forecast};
use locowm_adapter::{Controller, ResidualController};
use locowm_eval::protocol::CurriculumStart;
use locowm_nn::{DiagGaussian, Mlp, MlpConfig, MlpWorkspace, NnError, Parallelism, Rng, SeedableRng, TensorFile};
use locowm_ppo::{ActorCritic, Checkpoint, IterationLog, OnPolicyRunner, PpoConfig};
use locowm_sim::{EnvConfig, Go2wVecEnv, RobotModel, Task};
use locowm_spec::{HORIZON, SUBSTATE};
use locowm_wm::SubstatePredictor;
use serde::{Deserialize, Serialize};

use crate::error::{IoContext, TrainError};
use crate::log::Cell;
use crate::ppo_run::{LoopOutcome, LoopSettings, STATE_FILE, StageHooks, StageStep, run_ppo};
use crate::profile::{SelectConfig, check_run, check_select};
use crate::progress::Progress;
use crate::run_dir::{CHECKPOINT, RunDir, start_run, write};
use crate::sim_env::{SimEnv, SimStepInfo};

/// `[run]` of a Stage-2 profile.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage2Run {
    /// Robots stepped together.
    pub num_envs: usize,
    /// PPO iterations.
    pub iterations: u64,
    /// A checkpoint every this many iterations (and after the last).
    pub save_every: u64,
    /// Seed of the adapter's and critic's initialisation and of the run.
    pub seed: u64,
    /// Hidden widths of the adapter (the paper: 256, 128).
    #[serde(default = "adapter_hidden")]
    pub adapter_hidden: Vec<usize>,
    /// Hidden widths of the new critic (the paper: 512, 256, 128).
    #[serde(default = "critic_hidden")]
    pub critic_hidden: Vec<usize>,
    /// Initial σ of the action distribution (log σ starts at its log: 0 for 1.0).
    #[serde(default = "one")]
    pub init_std: f32,
    /// Where the curricula start: `"start"` (the reference: command level 0.1 on the easiest
    /// terrain row) or `"top"` (the full command ranges, a random terrain row per robot, where
    /// the reference's 80,000-iteration runs settle: [`Go2wVecEnv::set_curriculum_top`]). They
    /// move on from there as in training either way (docs/decisions.md, "Stage 2").
    #[serde(default, skip_serializing_if = "crate::profile::is_start")]
    pub curriculum: CurriculumStart,
}

fn adapter_hidden() -> Vec<usize> {
    vec![256, 128]
}
fn critic_hidden() -> Vec<usize> {
    vec![512, 256, 128]
}
fn one() -> f32 {
    1.0
}

/// `[stage2]`: which variant on which Stage-1 checkpoint (set from the command line; kept in
/// the run's `config.toml`, so a resume cannot change it).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage2Section {
    /// What the adapter reads besides o_t and a_b.
    pub variant: Variant,
    /// The Stage-1 checkpoint directory the frozen parts come from.
    pub stage1: PathBuf,
}

/// A Stage-2 training profile (`configs/stage2-<name>.toml`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stage2Profile {
    /// `[run]`.
    pub run: Stage2Run,
    /// `[env]`: must be the transport task.
    pub env: EnvConfig,
    /// `[ppo]`: the same settings as Stage 1 unless changed.
    #[serde(default)]
    pub ppo: PpoConfig,
    /// `[select]`: checkpoint selection by the flat-ground validation drive.
    #[serde(default)]
    pub select: SelectConfig,
    /// `[stage2]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stage2: Option<Stage2Section>,
}

impl Stage2Profile {
    /// Reads and checks a profile file.
    pub fn from_toml_file(path: &Path) -> Result<Self, TrainError> {
        let text = std::fs::read_to_string(path).at(path)?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses and checks a profile; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, TrainError> {
        let p: Self = crate::profile::parse_toml(text, origin)?;
        p.validate(origin)?;
        Ok(p)
    }

    /// The profile as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a profile serialises")
    }

    /// Checks every range.
    pub fn validate(&self, origin: &str) -> Result<(), TrainError> {
        let bad = |field: &str, reason: String| Err(TrainError::config(origin, field, reason));
        self.env
            .validate(origin)
            .map_err(|e| TrainError::config(origin, format!("env.{}", e.field), e.reason))?;
        if self.env.task != Task::Transport {
            return bad("env.task", "Stage 2 trains on the transport task".into());
        }
        self.ppo.validate(origin)?;
        let r = &self.run;
        let hidden = [
            ("run.adapter_hidden", &r.adapter_hidden[..]),
            ("run.critic_hidden", &r.critic_hidden[..]),
        ];
        check_run(
            origin,
            r.num_envs,
            r.iterations,
            r.save_every,
            r.init_std,
            &hidden,
            &self.ppo,
        )?;
        check_select(origin, &self.select, r.save_every)?;
        Ok(())
    }

    /// The first field in which `other` differs, ignoring `run.iterations`.
    pub fn differs_from(&self, other: &Self) -> Option<String> {
        let (mut a, mut b) = (self.clone(), other.clone());
        a.run.iterations = 0;
        b.run.iterations = 0;
        let v = |p: &Self| toml::Value::try_from(p).expect("a profile serialises");
        crate::profile::first_difference(&v(&a), &v(&b), String::new())
    }
}

/// The composed actor-critic: frozen π_b and predictor, trainable adapter, log σ and critic.
/// Its mean is `a_b + π_r([o, a_b, ẑ])`; only [`ActorCritic::param_groups`]'s three groups
/// (adapter, critic, log σ) are optimised.
#[derive(Clone, Debug)]
pub struct ResidualActorCritic<P: SubstatePredictor> {
    /// The frozen base policy.
    pub base: Mlp,
    /// The frozen predictor (world model, zeros, or the Recon model).
    pub predictor: P,
    /// The residual network, `262 + 16 + H·9 → 16`.
    pub adapter: Mlp,
    /// The new critic.
    pub critic: Mlp,
    /// The action distribution around the composed mean (ln σ).
    pub gauss: DiagGaussian,
    grad_adapter: Vec<f32>,
    grad_critic: Vec<f32>,
    grad_std: Vec<f32>,
    ws_base: MlpWorkspace,
    ws_adapter: MlpWorkspace,
    ws_critic: MlpWorkspace,
    base_action: Vec<f32>,
    forecast: Vec<f32>,
    input: Vec<f32>,
    mean: Vec<f32>,
    critic_obs: Vec<f32>,
    batch: usize,
    residual_sq: f64,
    residual_count: u64,
}

impl<P: SubstatePredictor> ResidualActorCritic<P> {
    /// Composes the frozen parts with a zero-initialised adapter (output layer zero) and a
    /// new critic, both drawn from `rng`, and log σ = ln(`init_std`).
    ///
    /// # Panics
    /// If the predictor does not read the base policy's observation and action.
    pub fn new(
        base: Mlp,
        predictor: P,
        adapter_hidden: &[usize],
        critic_dim: usize,
        critic_hidden: &[usize],
        init_std: f32,
        rng: &mut Rng,
    ) -> Self {
        let (od, ad) = (base.input_dim(), base.output_dim());
        assert_eq!(
            (predictor.obs_dim(), predictor.action_dim()),
            (od, ad),
            "predictor vs base policy"
        );
        let fd = predictor.horizon() * SUBSTATE;
        let sizes: Vec<usize> = std::iter::once(od + ad + fd)
            .chain(adapter_hidden.iter().copied())
            .chain([ad])
            .collect();
        let adapter = Mlp::new(
            &MlpConfig {
                sizes,
                zero_init_output: true,
            },
            rng,
        );
        let critic_sizes: Vec<usize> = std::iter::once(critic_dim)
            .chain(critic_hidden.iter().copied())
            .chain([1])
            .collect();
        let critic = Mlp::new(&MlpConfig::new(&critic_sizes), rng);
        Self {
            grad_adapter: vec![0.0; adapter.params().len()],
            grad_critic: vec![0.0; critic.params().len()],
            grad_std: vec![0.0; ad],
            ws_base: base.workspace(1),
            ws_adapter: adapter.workspace(1),
            ws_critic: critic.workspace(1),
            gauss: DiagGaussian::with_log_std(ad, init_std),
            base,
            predictor,
            adapter,
            critic,
            base_action: Vec::new(),
            forecast: Vec::new(),
            input: Vec::new(),
            mean: Vec::new(),
            critic_obs: Vec::new(),
            batch: 0,
            residual_sq: 0.0,
            residual_count: 0,
        }
    }

    /// The composed mean for `batch` rows of `obs` into `self.mean` (and the adapter's input
    /// into `self.input`); accumulates the residual's square for [`Self::take_residual_rms`].
    fn compose(&mut self, obs: &[f32], batch: usize) {
        let (od, ad) = (self.base.input_dim(), self.base.output_dim());
        let fd = self.predictor.horizon() * SUBSTATE;
        if self.ws_base.capacity() < batch {
            self.ws_base = self.base.workspace(batch);
            self.ws_adapter = self.adapter.workspace(batch);
            self.ws_critic = self.critic.workspace(batch);
        }
        let par = Parallelism::from_pool();
        self.base_action.resize(batch * ad, 0.0);
        self.forecast.resize(batch * fd, 0.0);
        self.input.resize(batch * (od + ad + fd), 0.0);
        self.mean.resize(batch * ad, 0.0);
        self.base_action
            .copy_from_slice(self.base.forward(obs, batch, &mut self.ws_base, par));
        self.predictor
            .predict(obs, &self.base_action, batch, &mut self.forecast);
        locowm_adapter::adapter_input(
            &obs[..batch * od],
            &self.base_action,
            &self.forecast,
            batch,
            &mut self.input,
        );
        let residual = self.adapter.forward(&self.input, batch, &mut self.ws_adapter, par);
        for ((m, b), r) in self.mean.iter_mut().zip(&self.base_action).zip(residual) {
            *m = b + r;
            self.residual_sq += f64::from(*r) * f64::from(*r);
        }
        self.residual_count += (batch * ad) as u64;
    }

    /// The adapter's input rows `[o, a_b, ẑ]` of the last composed batch.
    pub fn adapter_input(&self) -> &[f32] {
        &self.input
    }

    /// RMS of the residual a_r over every action composed since the last call (0 before any).
    pub fn take_residual_rms(&mut self) -> f32 {
        let rms = (self.residual_sq / self.residual_count.max(1) as f64).sqrt() as f32;
        (self.residual_sq, self.residual_count) = (0.0, 0);
        rms
    }
}

impl<P: SubstatePredictor> ActorCritic for ResidualActorCritic<P> {
    fn obs_dim(&self) -> usize {
        self.base.input_dim()
    }
    fn critic_obs_dim(&self) -> usize {
        self.critic.input_dim()
    }
    fn action_dim(&self) -> usize {
        self.base.output_dim()
    }
    fn gaussian(&self) -> &DiagGaussian {
        &self.gauss
    }
    fn act(&mut self, obs: &[f32], critic_obs: &[f32], batch: usize, mean: &mut [f32], value: &mut [f32]) {
        self.compose(obs, batch);
        mean.copy_from_slice(&self.mean);
        let par = Parallelism::from_pool();
        value.copy_from_slice(self.critic.forward(critic_obs, batch, &mut self.ws_critic, par));
    }
    fn forward_train(&mut self, obs: &[f32], critic_obs: &[f32], batch: usize) -> (&[f32], &[f32]) {
        self.compose(obs, batch);
        self.batch = batch;
        self.critic_obs.clear();
        self.critic_obs.extend_from_slice(critic_obs);
        let par = Parallelism::from_pool();
        self.critic.forward(critic_obs, batch, &mut self.ws_critic, par);
        (&self.mean, self.ws_critic.output(batch))
    }
    fn backward(&mut self, dmean: &[f32], dvalue: &[f32], dstd_param: &[f32]) {
        // mean = a_b + a_r with a_b frozen: the mean's gradient is the residual's
        let par = Parallelism::from_pool();
        let b = self.batch;
        self.adapter.backward(
            &self.input,
            b,
            &mut self.ws_adapter,
            dmean,
            &mut self.grad_adapter,
            None,
            par,
        );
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
            (self.adapter.params_mut(), &mut self.grad_adapter),
            (self.critic.params_mut(), &mut self.grad_critic),
            (&mut self.gauss.param, &mut self.grad_std),
        ]
    }
}

impl<P: SubstatePredictor> Checkpoint for ResidualActorCritic<P> {
    fn write_checkpoint(&self, f: &mut TensorFile) {
        self.adapter.write_tensors("adapter.", f);
        self.critic.write_tensors("critic.", f);
        f.insert("log_std", &[self.gauss.dim()], &self.gauss.param);
        f.metadata
            .insert("adapter.architecture".into(), format!("{:?}", self.adapter.sizes()));
        f.metadata
            .insert("critic.architecture".into(), format!("{:?}", self.critic.sizes()));
    }
    fn read_checkpoint(&mut self, path: &Path, f: &mut TensorFile) -> Result<(), NnError> {
        self.adapter = Mlp::read_tensors(path, f, "adapter.", self.adapter.sizes())?;
        self.critic = Mlp::read_tensors(path, f, "critic.", self.critic.sizes())?;
        self.gauss.param = f.take(path, "log_std", &[self.gauss.dim()])?;
        Ok(())
    }
}

/// Stage 2's part of the shared loop: the residual's size in the log, and the files of a
/// composed controller in every checkpoint.
#[derive(Debug)]
pub struct Stage2Hooks {
    profile: Stage2Profile,
    /// The frozen files (base policy, the predictor's model) as read from the Stage-1
    /// checkpoint, written into every checkpoint byte for byte, so their sha256 stay the
    /// Stage-1 manifest's.
    frozen: Vec<(&'static str, Vec<u8>)>,
    last_rms: f32,
}

/// Stage 2's log column after the PPO ones.
pub const STAGE2_COLUMNS: [&str; 1] = ["residual_rms"];

/// The predictor file each variant's checkpoint holds.
fn predictor_file(v: Variant) -> Option<&'static str> {
    match v {
        Variant::Locowm => Some("world_model.safetensors"),
        Variant::Recon => Some("recon_model.safetensors"),
        Variant::React => None,
    }
}

impl<P> StageHooks<ResidualActorCritic<P>> for Stage2Hooks
where
    P: SubstatePredictor + Clone + Send + 'static,
{
    fn columns(&self) -> Vec<&'static str> {
        STAGE2_COLUMNS.to_vec()
    }
    fn on_step(&mut self, _: usize, _: &SimStepInfo) {}
    fn after_update(
        &mut self,
        runner: &mut OnPolicyRunner<SimEnv, ResidualActorCritic<P>>,
    ) -> Result<StageStep, TrainError> {
        // the residual of every action composed in this iteration's rollout and update
        let rms = runner.ac.take_residual_rms();
        self.last_rms = rms;
        Ok(StageStep {
            cells: vec![Cell::from(rms)],
            finite: vec![("residual RMS", rms)],
        })
    }
    fn write_files(
        &self,
        runner: &OnPolicyRunner<SimEnv, ResidualActorCritic<P>>,
        dir: &Path,
        _state: bool,
    ) -> Result<Vec<String>, TrainError> {
        let ac = &runner.ac;
        ac.adapter.save(&dir.join("adapter.safetensors"))?;
        ac.critic.save(&dir.join("critic.safetensors"))?;
        write(&dir.join("config.toml"), self.profile.to_toml().as_bytes())?;
        let mut files: Vec<String> = ["adapter.safetensors", "critic.safetensors", "config.toml"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        for (file, bytes) in &self.frozen {
            write(&dir.join(file), bytes)?;
            files.push(file.to_string());
        }
        Ok(files)
    }
    fn resume(&mut self, _: &Path) -> Result<(), TrainError> {
        Ok(())
    }
    fn controller(&self, runner: &OnPolicyRunner<SimEnv, ResidualActorCritic<P>>) -> Box<dyn Controller + Send> {
        let ac = &runner.ac;
        Box::new(ResidualController::new(
            ac.base.clone(),
            ac.predictor.clone(),
            ac.adapter.clone(),
        ))
    }
    fn checkpoint_line(&self, runner: &OnPolicyRunner<SimEnv, ResidualActorCritic<P>>, log: &IterationLog) -> String {
        format!(
            "iteration {}: mean return {:.3}, length {:.0}; residual RMS {:.4}",
            runner.iteration, log.mean_return, log.mean_length, self.last_rms
        )
    }
}

/// How to run Stage 2.
#[derive(Clone, Debug)]
pub struct Stage2Options {
    /// The run directory.
    pub out: PathBuf,
    /// Continue the run in `out`.
    pub resume: bool,
    /// The command line, for `run.json`.
    pub command: Vec<String>,
    /// Cut the run short as a kill would (the resume tests' fault injection).
    pub stop_after: Option<crate::ppo_run::Interrupt>,
}

/// Trains (or resumes) one Stage-2 variant of `profile` (whose `[stage2]` names the variant
/// and the Stage-1 checkpoint) in `opts.out`.
pub fn train_stage2(
    profile: &Stage2Profile,
    opts: &Stage2Options,
    progress: &mut dyn Progress,
) -> Result<LoopOutcome, TrainError> {
    profile.validate("the profile")?;
    let Some(s2) = profile.stage2.clone() else {
        return Err(TrainError::config(
            "the profile",
            "stage2",
            "needs a variant and a Stage-1 checkpoint",
        ));
    };
    let dir = start_run(&opts.out, opts.resume, &profile.to_toml(), &opts.command, |saved| {
        Ok(Stage2Profile::from_toml_file(saved)?.differs_from(profile))
    })?;
    let ckpt = dir.path(CHECKPOINT);
    // the frozen parts: from the Stage-1 checkpoint, or from this run's own copies on resume
    let source = if opts.resume { ckpt.clone() } else { s2.stage1.clone() };
    let frozen = CheckpointDir::open(&source, Verify::Manifest)?;
    // the Stage-1 budget, for the tables: its own manifest's steps, or (on resume) what this
    // run recorded of them
    let mut stage1_env_steps = frozen
        .manifest
        .as_ref()
        .and_then(|m| if opts.resume { m.stage1_env_steps } else { m.env_steps });
    if stage1_env_steps.is_none() && opts.resume {
        // a run started before the field existed: the Stage-1 checkpoint it names
        stage1_env_steps = CheckpointDir::open(&s2.stage1, Verify::Manifest)
            .ok()
            .and_then(|c| c.manifest)
            .and_then(|m| m.env_steps);
    }
    let base = frozen.actor()?;
    let mut files = vec!["actor.safetensors"];
    files.extend(predictor_file(s2.variant));
    let mut frozen_bytes = Vec::new();
    for f in files {
        let path = frozen.file(f)?;
        frozen_bytes.push((f, std::fs::read(&path).at(&path)?));
    }
    let robot = RobotModel::load(&locowm_sim::default_urdf())?;
    let mut ctx = Ctx {
        dir: &dir,
        profile,
        robot: &robot,
        opts,
        variant: s2.variant,
        frozen: frozen_bytes,
        stage1_env_steps,
        progress,
    };
    match s2.variant {
        Variant::Locowm | Variant::Recon => {
            let file = predictor_file(s2.variant).expect("a model variant");
            let model = frozen.substate_model(file)?;
            let want = if s2.variant == Variant::Locowm { HORIZON } else { 1 };
            if model.horizon() != want {
                return Err(TrainError::config(
                    source.join(file).display().to_string(),
                    "horizon",
                    format!("expected {want} forecast step(s), found {}", model.horizon()),
                ));
            }
            ctx.run(base, model)
        }
        Variant::React => ctx.run(base, react_forecast()),
    }
}

struct Ctx<'a> {
    dir: &'a RunDir,
    profile: &'a Stage2Profile,
    robot: &'a RobotModel,
    opts: &'a Stage2Options,
    variant: Variant,
    frozen: Vec<(&'static str, Vec<u8>)>,
    stage1_env_steps: Option<u64>,
    progress: &'a mut dyn Progress,
}

impl Ctx<'_> {
    fn run<P: SubstatePredictor + Clone + Send + 'static>(
        &mut self,
        base: Mlp,
        predictor: P,
    ) -> Result<LoopOutcome, TrainError> {
        let p = self.profile;
        let r = &p.run;
        let mut vec_env = Go2wVecEnv::new(p.env.clone(), self.robot.clone(), r.num_envs);
        if r.curriculum == CurriculumStart::Top {
            // before the runner's first reset, which applies it; a resume restores the curricula
            vec_env.set_curriculum_top(r.seed ^ 0x70F);
        }
        let env = SimEnv::new(vec_env);
        let mut rng = Rng::seed_from_u64(r.seed ^ 0x5A2);
        let ac = ResidualActorCritic::new(
            base,
            predictor,
            &r.adapter_hidden,
            env.inner.critic_dim(),
            &r.critic_hidden,
            r.init_std,
            &mut rng,
        );
        let adapter_sizes = ac.adapter.sizes().to_vec();
        let critic_sizes = ac.critic.sizes().to_vec();
        let mut runner = OnPolicyRunner::new(env, ac, p.ppo.clone(), r.seed);
        let ckpt = self.dir.path(CHECKPOINT);
        if self.opts.resume {
            runner.resume(&ckpt.join(STATE_FILE))?;
            self.progress
                .say(&format!("resumed {} at iteration {}", ckpt.display(), runner.iteration));
        }
        let mut hooks = Stage2Hooks {
            profile: p.clone(),
            frozen: std::mem::take(&mut self.frozen),
            last_rms: 0.0,
        };
        let settings = LoopSettings {
            iterations: r.iterations,
            save_every: r.save_every,
            select: p.select.clone(),
            config_toml: p.to_toml(),
            manifest: Manifest {
                method: Some(self.variant.label().into()),
                variant: Some(self.variant),
                actor: Some(adapter_sizes),
                critic: Some(critic_sizes),
                stage1_run: p.stage2.as_ref().map(|s| s.stage1.display().to_string()),
                stage1_env_steps: self.stage1_env_steps,
                ..Manifest::default()
            },
            stop_after: self.opts.stop_after,
        };
        run_ppo(self.dir, &mut runner, &mut hooks, &settings, self.robot, self.progress)
    }
}

/// The training budget of a Stage-2 profile in environment steps.
pub fn env_steps(profile: &Stage2Profile) -> u64 {
    profile.run.iterations * (profile.run.num_envs * profile.ppo.steps_per_env) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn smoke() -> String {
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/stage2-smoke.toml")).unwrap()
    }

    /// `run.curriculum` defaults to the reference's start, reads `"top"`, is written back only
    /// when it is not the default (so older run directories resume), and a bad value is refused
    /// naming the file and the field.
    #[test]
    fn the_curriculum_start_is_a_checked_profile_field() {
        let base = smoke();
        let p = Stage2Profile::from_toml_str(&base, "s2.toml").unwrap();
        assert_eq!(p.run.curriculum, CurriculumStart::Start);
        assert!(!p.to_toml().contains("curriculum ="));
        let top = base.replacen("[run]\n", "[run]\ncurriculum = \"top\"\n", 1);
        let p = Stage2Profile::from_toml_str(&top, "s2.toml").unwrap();
        assert_eq!(p.run.curriculum, CurriculumStart::Top);
        assert_eq!(Stage2Profile::from_toml_str(&p.to_toml(), "again").unwrap().run, p.run);
        for bad in ["\"middle\"", "1"] {
            let text = base.replacen("[run]\n", &format!("[run]\ncurriculum = {bad}\n"), 1);
            let e = Stage2Profile::from_toml_str(&text, "s2.toml").unwrap_err().to_string();
            assert!(e.contains("s2.toml") && e.contains("curriculum"), "{e}");
        }
    }
}
