//! PPO on the simulator through the glue: a tiny smoke run.

use locowm_nn::{DiagGaussian, MlpConfig, Rng, SeedableRng};
use locowm_ppo::{MlpActorCritic, OnPolicyRunner, PpoConfig};
use locowm_sim::{EnvConfig, Go2wVecEnv, RobotModel, TerrainChoice, default_urdf};
use locowm_train::sim_env::SimEnv;

#[test]
fn ppo_runs_on_the_simulator() {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let env = SimEnv::new(Go2wVecEnv::new(
        EnvConfig {
            terrain: TerrainChoice::Flat,
            ..Default::default()
        },
        model,
        4,
    ));
    let mut rng = Rng::seed_from_u64(0);
    let ac = MlpActorCritic::new(
        &MlpConfig::new(&[262, 64, 16]),
        &MlpConfig::new(&[452, 64, 1]),
        DiagGaussian::with_std(16, 1.0),
        &mut rng,
    );
    let cfg = PpoConfig {
        steps_per_env: 8,
        epochs: 2,
        minibatches: 2,
        ..Default::default()
    };
    let mut runner = OnPolicyRunner::new(env, ac, cfg, 0);
    for _ in 0..2 {
        let log = runner.iterate();
        assert!(
            log.update.value_loss.is_finite() && log.update.kl.is_finite(),
            "{log:?}"
        );
        assert_eq!(log.nonfinite_resets, 0);
    }
    assert_eq!(runner.env_steps, 2 * 8 * 4);
}

use std::path::{Path, PathBuf};

use locowm_adapter::checkpoint::{Manifest, Verify};
use locowm_train::log::LogTable;
use locowm_train::ppo_run::{Interrupt, LoopSettings, StageHooks, StageStep, run_ppo};
use locowm_train::run_dir::{RunDir, Start};
use locowm_train::stage1::{Stage1Hooks, stage1_actor_critic};
use locowm_train::{Profile, Quiet, Stage1, Stage1Options, TrainError, train_stage1};
use locowm_wm::SubstatePredictor;

fn smoke_profile() -> Profile {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/stage1-smoke.toml");
    Profile::from_toml_file(Path::new(path)).unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("locowm-train-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn opts(out: &Path, resume: bool, stop_after: Option<u64>) -> Stage1Options {
    Stage1Options {
        out: out.to_path_buf(),
        resume,
        command: vec!["test".into()],
        stop_after: stop_after.map(Interrupt::from),
    }
}

/// Issue 19, item 1: two runs of one profile are the same bit for bit — every file of
/// `checkpoint/` and `best/` (weights, optimiser, simulator and replay state, manifest) and
/// every log value but the wall-clock columns.
fn assert_same_run(a: &Path, b: &Path) {
    let names = |d: &Path| -> Vec<std::ffi::OsString> {
        let mut v: Vec<_> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name()).collect();
        v.sort();
        v
    };
    for sub in ["checkpoint", "best"] {
        let (da, db) = (a.join(sub), b.join(sub));
        assert_eq!(names(&da), names(&db), "{sub}/ holds other files");
        for n in names(&da) {
            let same = std::fs::read(da.join(&n)).unwrap() == std::fs::read(db.join(&n)).unwrap();
            assert!(
                same,
                "{sub}/{} differs between the resumed and the uninterrupted run",
                n.to_string_lossy()
            );
        }
    }
    for file in ["log.csv", "validation.csv"] {
        let (ta, tb) = (
            LogTable::read(&a.join(file)).unwrap(),
            LogTable::read(&b.join(file)).unwrap(),
        );
        assert_eq!(ta.header, tb.header, "{file}");
        assert_eq!(ta.rows.len(), tb.rows.len(), "{file}");
        for (c, name) in ta.header.iter().enumerate() {
            if locowm_train::ppo_run::WALL_CLOCK_COLUMNS.contains(&name.as_str()) {
                continue;
            }
            for (k, (ra, rb)) in ta.rows.iter().zip(&tb.rows).enumerate() {
                assert_eq!(
                    ra[c].to_bits(),
                    rb[c].to_bits(),
                    "{file}: {name} in row {k}: {} vs {}",
                    ra[c],
                    rb[c]
                );
            }
        }
    }
}

/// The smoke profile through the library entry point: a run stopped between two
/// checkpoints (as a kill would stop it) resumes from the last one; every iteration is logged
/// exactly once (issue 16: `log.csv` numbers rows from 0, and a resume kept one too many);
/// the return rises; `best/` is selected, polished and measured; the figure is drawn.
#[test]
fn issue_16_resume_between_checkpoints_logs_each_iteration_once() {
    let dir = tmp("smoke");
    let profile = smoke_profile();
    assert_eq!((profile.run.iterations, profile.run.save_every), (60, 20));
    // stopped after 27 iterations: the checkpoint holds 20, rows 20..26 are in the log
    let first = train_stage1(&profile, &opts(&dir, false, Some(27)), &mut Quiet).unwrap();
    assert_eq!(first.run.stopped_at, Some(27));
    assert_eq!(LogTable::read(&dir.join("log.csv")).unwrap().rows.len(), 27);
    assert_eq!(Manifest::read(&first.checkpoint).unwrap().iteration, Some(20));
    // a fresh start over it is refused
    let e = train_stage1(&profile, &opts(&dir, false, None), &mut Quiet).unwrap_err();
    assert!(e.to_string().contains("already holds a run"), "{e}");
    // killed again, in the middle of writing the iteration-40 checkpoint (fault injection):
    // the state files are in checkpoint.new/, its manifest is not, checkpoint/ is still 20's
    let mut killed = opts(&dir, true, None);
    killed.stop_after = Some(Interrupt::InCheckpointWrite(40));
    let torn = train_stage1(&profile, &killed, &mut Quiet).unwrap();
    assert_eq!(torn.run.stopped_at, Some(40));
    assert!(dir.join("checkpoint.new/checkpoint.env").is_file());
    assert!(!dir.join("checkpoint.new/manifest.json").exists());
    assert_eq!(Manifest::read(&dir.join("checkpoint")).unwrap().iteration, Some(20));
    let done = train_stage1(&profile, &opts(&dir, true, None), &mut Quiet).unwrap();
    assert_eq!((done.run.iterations, done.run.stopped_at), (60, None));
    assert!(dir.join("resume-2.json").is_file() && dir.join("run.json").is_file());
    // issue 19, item 1: twice killed and resumed, it is the uninterrupted run bit for bit
    let reference = tmp("smoke-reference");
    train_stage1(&profile, &opts(&reference, false, None), &mut Quiet).unwrap();
    assert_same_run(&dir, &reference);
    let _ = std::fs::remove_dir_all(&reference);

    let log = LogTable::read(&dir.join("log.csv")).unwrap();
    let its: Vec<u64> = log.column("iteration").unwrap().iter().map(|&i| i as u64).collect();
    assert_eq!(
        its,
        (0..60).collect::<Vec<_>>(),
        "one row per iteration across the resume"
    );
    // iterations before the first finished episode log NaN
    let returns: Vec<f64> = log.column("mean_return").unwrap();
    let finite: Vec<f64> = returns.iter().copied().filter(|r| r.is_finite()).collect();
    let first5: f64 = finite[..5].iter().sum::<f64>() / 5.0;
    let last5: f64 = finite[finite.len() - 5..].iter().sum::<f64>() / 5.0;
    assert!(
        last5 > first5 + 0.2,
        "mean return did not rise: first five {first5}, last five {last5}, all {returns:?}"
    );
    // the MCAP mirror: one message per iteration, increasing log time, a schema that
    // requires every column and allows null (issue 19, item 9)
    let bytes = std::fs::read(dir.join("log.mcap")).unwrap();
    let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap();
    assert_eq!(msgs.len(), 60);
    assert!(msgs.windows(2).all(|w| w[1].log_time > w[0].log_time));
    let schema: serde_json::Value = serde_json::from_slice(&msgs[0].channel.schema.as_ref().unwrap().data).unwrap();
    assert_eq!(schema["required"].as_array().unwrap().len(), log.header.len());
    let m0: serde_json::Value = serde_json::from_slice(&msgs[0].data).unwrap();
    assert!(m0["mean_return"].is_null() || m0["mean_return"].is_number(), "{m0}");
    // validation rows carry their checkpoint's iteration: 20 from the first process
    let val = LogTable::read(&dir.join("validation.csv")).unwrap();
    assert_eq!(val.column("iteration").unwrap(), [20.0, 40.0, 60.0]);
    // the learning curve, drawn in Rust with the bundled font
    for ext in ["png", "svg"] {
        let p = dir.join(format!("learning_curve.{ext}"));
        assert!(std::fs::metadata(&p).unwrap().len() > 1000, "{}", p.display());
    }
    // checkpoint/ and best/ load and verify as Stage-1 directories
    let ck = Stage1::load(&done.checkpoint, Verify::Manifest).unwrap();
    assert_eq!(ck.manifest.as_ref().unwrap().iteration, Some(60));
    let best = Stage1::load(&dir.join("best"), Verify::Manifest).unwrap();
    assert_eq!(best.world_model.model.horizon(), 5);
    let m = best.manifest.unwrap();
    let sel = m.selection.expect("best/ names its selection");
    assert!(sel.e_track_mean.is_finite() && sel.e_track_mean >= 0.0);
    // the world-model polish ran on best/ and was measured
    let polish = m.world_model_polish.expect("the smoke profile polishes");
    assert_eq!(polish.phases.len(), 2);
    assert_eq!((polish.phases[0].iterations, polish.phases[1].iterations), (3, 2));
    assert_eq!(polish.phases[1].action_noise, 0.0);
    assert!(polish.phases[1].held_out_r2_last50.wm_gravity_h5.is_some());
    assert!(dir.join("best/wm_eval.json").exists() && done.wm_eval.is_some());
    // the input normaliser merged every training rollout up to the selected iteration
    // (× 16 × 24 samples) and the polish's (5 × 16 × 24)
    let norm = best
        .world_model
        .model
        .input_normalizer()
        .expect("normalize_input = true");
    assert_eq!(norm.count, (m.iteration.unwrap() + 5) * 16 * 24);
    // a resume after the end does nothing more, and the polish is not run twice
    let again = train_stage1(&profile, &opts(&dir, true, None), &mut Quiet).unwrap();
    assert_eq!(again.run.iterations, 60);
    assert!(again.wm_eval.is_none());
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 19, item 7: a resume whose profile differs from the run's is refused, naming the
/// field, before anything in the run directory is rewritten.
#[test]
fn issue_19_a_resume_with_another_profile_is_refused_before_any_write() {
    let dir = tmp("mismatch");
    let mut profile = tiny_profile();
    train_stage1(&profile, &opts(&dir, false, None), &mut Quiet).unwrap();
    let config = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    for (field, change) in [
        ("run.seed", (|p: &mut Profile| p.run.seed += 1) as fn(&mut Profile)),
        ("run.num_envs", |p| p.run.num_envs += 1),
        ("wm.normalize_input", |p| p.wm.normalize_input = !p.wm.normalize_input),
    ] {
        let mut other = profile.clone();
        change(&mut other);
        let e = train_stage1(&other, &opts(&dir, true, None), &mut Quiet).unwrap_err();
        assert!(
            matches!(&e, TrainError::Config { field: f, .. } if f == field),
            "{field}: {e}"
        );
        assert_eq!(std::fs::read_to_string(dir.join("config.toml")).unwrap(), config);
        assert!(!dir.join("resume-1.json").exists(), "a refused resume recorded itself");
    }
    // only the iteration count may change
    profile.run.iterations += 2;
    let done = train_stage1(&profile, &opts(&dir, true, None), &mut Quiet).unwrap();
    assert_eq!(done.run.iterations, 6);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 19, item 7: two runs cannot share one directory.
#[test]
fn issue_19_a_run_directory_is_locked() {
    let dir = tmp("lock");
    let held = RunDir::open(&dir, Start::Fresh).unwrap();
    let e = RunDir::open(&dir, Start::Fresh).unwrap_err().to_string();
    assert!(e.contains("another process") && e.contains(".lock"), "{e}");
    drop(held);
    RunDir::open(&dir, Start::Fresh).unwrap();
    let e = RunDir::open(&tmp("lock-none"), Start::Resume).unwrap_err().to_string();
    assert!(e.contains("--resume"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 19, item 2: a checkpoint is one unit. A crash while `checkpoint.new/` was written
/// leaves the old checkpoint in force; a crash between the two renames promotes the new set
/// only if its manifest verifies; a tampered file stops a resume naming it.
#[test]
fn issue_19_a_torn_checkpoint_is_never_resumed() {
    let dir = tmp("torn");
    let profile = tiny_profile();
    train_stage1(&profile, &opts(&dir, false, None), &mut Quiet).unwrap();
    let ck = dir.join("checkpoint");
    let good = Manifest::read(&ck).unwrap();
    let copy = |from: &Path, to: &Path| {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    };
    // 1. killed while writing checkpoint.new: half a set, no manifest
    std::fs::create_dir_all(dir.join("checkpoint.new")).unwrap();
    std::fs::write(dir.join("checkpoint.new/actor.safetensors"), b"half").unwrap();
    drop(RunDir::open(&dir, Start::Resume).unwrap());
    assert!(!dir.join("checkpoint.new").exists());
    assert_eq!(Manifest::read(&ck).unwrap(), good);
    // 2. killed between the renames with a torn new set: the old one comes back
    std::fs::rename(&ck, dir.join("checkpoint.old")).unwrap();
    copy(&dir.join("checkpoint.old"), &dir.join("checkpoint.new"));
    std::fs::write(dir.join("checkpoint.new/actor.safetensors"), b"torn").unwrap();
    drop(RunDir::open(&dir, Start::Resume).unwrap());
    assert_eq!(Manifest::read(&ck).unwrap(), good);
    Manifest::read(&ck).unwrap().verify_all(&ck).unwrap();
    // 3. the same with a complete new set: it is promoted
    std::fs::rename(&ck, dir.join("checkpoint.old")).unwrap();
    copy(&dir.join("checkpoint.old"), &dir.join("checkpoint.new"));
    drop(RunDir::open(&dir, Start::Resume).unwrap());
    assert!(ck.is_dir() && !dir.join("checkpoint.old").exists());
    // 4. a file changed behind the manifest's back: the resume names it
    let bytes = std::fs::read(ck.join("checkpoint.env")).unwrap();
    std::fs::write(ck.join("checkpoint.env"), [bytes.as_slice(), b"x"].concat()).unwrap();
    let e = train_stage1(&profile, &opts(&dir, true, None), &mut Quiet)
        .unwrap_err()
        .to_string();
    assert!(e.contains("checkpoint.env") && e.contains("sha256"), "{e}");
    // 5. no manifest: not a checkpoint to resume
    std::fs::remove_file(ck.join("manifest.json")).unwrap();
    let e = train_stage1(&profile, &opts(&dir, true, None), &mut Quiet)
        .unwrap_err()
        .to_string();
    assert!(e.contains("no complete checkpoint"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A stage whose own training goes NaN at one iteration (fault injection).
struct NanAt {
    inner: Stage1Hooks,
    at: u64,
}

impl StageHooks<locowm_ppo::MlpActorCritic> for NanAt {
    fn columns(&self) -> Vec<&'static str> {
        self.inner.columns()
    }
    fn on_step(&mut self, t: usize, info: &locowm_train::sim_env::SimStepInfo) {
        self.inner.on_step(t, info)
    }
    fn after_update(
        &mut self,
        runner: &mut locowm_ppo::OnPolicyRunner<locowm_train::sim_env::SimEnv, locowm_ppo::MlpActorCritic>,
    ) -> Result<StageStep, TrainError> {
        let mut step = self.inner.after_update(runner)?;
        if runner.iteration == self.at {
            step.finite.push(("world model loss", f32::NAN));
        }
        Ok(step)
    }
    fn write_files(
        &self,
        runner: &locowm_ppo::OnPolicyRunner<locowm_train::sim_env::SimEnv, locowm_ppo::MlpActorCritic>,
        dir: &Path,
        state: bool,
    ) -> Result<Vec<String>, TrainError> {
        self.inner.write_files(runner, dir, state)
    }
    fn resume(&mut self, dir: &Path) -> Result<(), TrainError> {
        self.inner.resume(dir)
    }
    fn controller(
        &self,
        runner: &locowm_ppo::OnPolicyRunner<locowm_train::sim_env::SimEnv, locowm_ppo::MlpActorCritic>,
    ) -> Box<dyn locowm_adapter::Controller + Send> {
        self.inner.controller(runner)
    }
    fn checkpoint_line(
        &self,
        runner: &locowm_ppo::OnPolicyRunner<locowm_train::sim_env::SimEnv, locowm_ppo::MlpActorCritic>,
        log: &locowm_ppo::IterationLog,
    ) -> String {
        self.inner.checkpoint_line(runner, log)
    }
}

/// Issue 19, item 4: the first non-finite loss stops training with an error naming the
/// iteration and the term, and the last good checkpoint is left as it was.
#[test]
fn issue_19_a_non_finite_loss_stops_training_and_keeps_the_checkpoint() {
    let dir = tmp("nan");
    let profile = tiny_profile();
    let run = RunDir::open(&dir, Start::Fresh).unwrap();
    let model = locowm_sim::RobotModel::load(&locowm_sim::default_urdf()).unwrap();
    let env = locowm_train::sim_env::SimEnv::new(locowm_sim::Go2wVecEnv::new(
        profile.env.clone(),
        model.clone(),
        profile.run.num_envs,
    ));
    let ac = stage1_actor_critic(&profile, env.inner.critic_dim());
    let mut runner = locowm_ppo::OnPolicyRunner::new(env, ac, profile.ppo.clone(), profile.run.seed);
    let mut hooks = NanAt {
        inner: Stage1Hooks::new(&profile),
        at: 3,
    };
    let settings = LoopSettings {
        iterations: 4,
        save_every: 2,
        select: Default::default(),
        config_toml: profile.to_toml(),
        manifest: Manifest::default(),
        stop_after: None,
    };
    let e = run_ppo(&run, &mut runner, &mut hooks, &settings, &model, &mut Quiet).unwrap_err();
    match &e {
        TrainError::NonFinite { iteration, term, .. } => {
            assert_eq!((*iteration, term.as_str()), (2, "world model loss"), "{e}")
        }
        other => panic!("expected NonFinite, got {other}"),
    }
    assert!(e.to_string().contains("iteration 2") && e.to_string().contains("world model loss"));
    let ck = dir.join("checkpoint");
    let m = Manifest::read(&ck).unwrap();
    assert_eq!(m.iteration, Some(2));
    m.verify_all(&ck).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

/// Four robots, four iterations, a checkpoint every two, no selection: the cheapest run.
fn tiny_profile() -> Profile {
    let text = "[run]\nnum_envs = 4\niterations = 4\nsave_every = 2\nseed = 3\nactor_hidden = [32]\ncritic_hidden = [32]\n\
                [env]\nterrain = \"flat\"\n[ppo]\nsteps_per_env = 8\nminibatches = 2\nepochs = 1\n";
    Profile::from_toml_str(text, "tiny.toml").unwrap()
}

// ---- Stage 2 -------------------------------------------------------------------------------

use locowm_adapter::checkpoint::{CheckpointDir, Variant, load_controller, react_forecast};
use locowm_ppo::ActorCritic;
use locowm_train::stage2::{ResidualActorCritic, Stage2Options, Stage2Profile, Stage2Section, train_stage2};

fn committed_stage1() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/checkpoints/stage1")
}

/// Observations of a few robots of the transport task, a few steps in.
fn transport_obs(n: usize) -> (Vec<f32>, Vec<f32>) {
    let model = locowm_sim::RobotModel::load(&locowm_sim::default_urdf()).unwrap();
    let cfg = locowm_sim::EnvConfig {
        task: locowm_sim::Task::Transport,
        terrain: locowm_sim::TerrainChoice::Flat,
        ..Default::default()
    };
    let mut env = locowm_sim::Go2wVecEnv::new(cfg, model, n);
    env.reset(5);
    for _ in 0..3 {
        env.step(&vec![0.1; n * 16]);
    }
    let (o, c) = env.observations();
    (o.to_vec(), c.to_vec())
}

fn compose<P: locowm_wm::SubstatePredictor>(predictor: P) -> ResidualActorCritic<P> {
    let base = CheckpointDir::open(&committed_stage1(), Verify::Manifest)
        .unwrap()
        .actor()
        .unwrap();
    let mut rng = <locowm_nn::Rng as locowm_nn::SeedableRng>::seed_from_u64(9);
    ResidualActorCritic::new(base, predictor, &[256, 128], 488, &[512, 256, 128], 1.0, &mut rng)
}

/// At initialisation the composed mean is the base action, bit for bit, for every variant;
/// React's forecast input is exactly zero; Recon's adapter reads 287 values; log σ starts at 0.
#[test]
fn stage2_composed_mean_is_the_base_action_at_init() {
    let ck = CheckpointDir::open(&committed_stage1(), Verify::Manifest).unwrap();
    let (obs, critic) = transport_obs(8);
    let mut base = locowm_adapter::MlpController::new(ck.actor().unwrap());
    let mut want = vec![0.0; 8 * 16];
    locowm_adapter::Controller::act(&mut base, &obs, 8, &mut want);
    let check = |ac: &mut dyn ActorCritic| {
        let (mut mean, mut value) = (vec![0.0; 8 * 16], vec![0.0; 8]);
        ac.act(&obs, &critic, 8, &mut mean, &mut value);
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&mean), bits(&want), "the composed mean is not the base action");
        assert!(ac.gaussian().param.iter().all(|&p| p == 0.0), "log σ starts at 0");
    };
    let mut wm = compose(ck.substate_model("world_model.safetensors").unwrap());
    check(&mut wm);
    assert_eq!(wm.adapter.input_dim(), 323);
    let mut react = compose(react_forecast());
    check(&mut react);
    assert_eq!(react.adapter.input_dim(), 323);
    let input = react.adapter_input();
    assert!(
        input
            .chunks(323)
            .all(|row| row[278..].iter().all(|&v| v.to_bits() == 0))
    );
    let mut recon = compose(ck.substate_model("recon_model.safetensors").unwrap());
    check(&mut recon);
    assert_eq!(recon.adapter.input_dim(), 287);
    assert_eq!(Variant::Recon.adapter_inputs(), 287);
}

/// The composed actor's trainable gradients against finite differences (adapter weights
/// made non-zero first, so every layer's gradient is tested).
#[test]
fn stage2_gradients_match_finite_differences() {
    let mut rng = <locowm_nn::Rng as locowm_nn::SeedableRng>::seed_from_u64(3);
    let base = locowm_nn::Mlp::new(&locowm_nn::MlpConfig::new(&[6, 8, 3]), &mut rng);
    let wm = locowm_wm::WorldModel::init(6, 3, &[8], 2, 4);
    let mut ac = ResidualActorCritic::new(base, wm, &[7], 5, &[4], 1.0, &mut rng);
    for (k, p) in ac.adapter.params_mut().iter_mut().enumerate() {
        *p = 0.3 * ((k as f32 * 0.37).sin());
    }
    let batch = 4;
    let obs: Vec<f32> = (0..batch * 6).map(|k| (k as f32 * 0.21).cos()).collect();
    let critic: Vec<f32> = (0..batch * 5).map(|k| (k as f32 * 0.13).sin()).collect();
    let w: Vec<f32> = (0..batch * 3).map(|k| 0.5 + (k as f32 * 0.7).sin()).collect();
    let loss = |ac: &mut ResidualActorCritic<locowm_wm::WorldModel>| -> f64 {
        let (m, _) = ac.forward_train(&obs, &critic, batch);
        m.iter().zip(&w).map(|(a, b)| f64::from(*a) * f64::from(*b)).sum()
    };
    loss(&mut ac);
    ac.backward(&w, &vec![0.0; batch], &[0.0; 3]);
    let grads: Vec<f32> = ac.param_groups()[0].1.to_vec();
    let n = ac.adapter.params().len();
    for k in (0..n).step_by(7) {
        let keep = ac.adapter.params()[k];
        let eps = 1e-2;
        ac.adapter.params_mut()[k] = keep + eps;
        let up = loss(&mut ac);
        ac.adapter.params_mut()[k] = keep - eps;
        let down = loss(&mut ac);
        ac.adapter.params_mut()[k] = keep;
        let fd = (up - down) / (2.0 * f64::from(eps));
        let g = f64::from(grads[k]);
        assert!(
            (fd - g).abs() <= 2e-3 + 2e-2 * g.abs(),
            "param {k}: backward {g}, finite difference {fd}"
        );
    }
}

fn stage2_profile(variant: Variant, iterations: u64) -> Stage2Profile {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/stage2-smoke.toml");
    let mut p = Stage2Profile::from_toml_file(Path::new(path)).unwrap();
    p.run.iterations = iterations;
    p.stage2 = Some(Stage2Section {
        variant,
        stage1: committed_stage1(),
    });
    p
}

fn s2opts(out: &Path, resume: bool, stop_after: Option<u64>) -> Stage2Options {
    Stage2Options {
        out: out.to_path_buf(),
        resume,
        command: vec!["test".into()],
        stop_after: stop_after.map(Interrupt::from),
    }
}

fn sha_of(path: &Path) -> String {
    locowm_adapter::checkpoint::sha256_hex(&std::fs::read(path).unwrap())
}

/// The smoke profile trains LocoWM with a stop between checkpoints and a resume: the
/// residual is no longer zero, the run resumed, every iteration is logged once, the frozen
/// files are the Stage-1 ones byte for byte, and `best/` loads as a LocoWM controller. React and Recon run a
/// checkpoint's worth each and load with their own predictors.
#[test]
fn stage2_smoke_learns_and_resumes() {
    let dir = tmp("stage2");
    let profile = stage2_profile(Variant::Locowm, 30);
    let first = train_stage2(&profile, &s2opts(&dir, false, Some(15)), &mut Quiet).unwrap();
    assert_eq!(first.stopped_at, Some(15));
    let done = train_stage2(&profile, &s2opts(&dir, true, None), &mut Quiet).unwrap();
    assert_eq!(done.iterations, 30);
    assert!(dir.join("resume-1.json").is_file(), "the run resumed");
    // issue 19, item 1: the resumed run is the uninterrupted one bit for bit
    let reference = tmp("stage2-reference");
    train_stage2(&profile, &s2opts(&reference, false, None), &mut Quiet).unwrap();
    assert_same_run(&dir, &reference);
    let _ = std::fs::remove_dir_all(&reference);
    let log = LogTable::read(&dir.join("log.csv")).unwrap();
    let its: Vec<u64> = log.column("iteration").unwrap().iter().map(|&i| i as u64).collect();
    assert_eq!(its, (0..30).collect::<Vec<_>>());
    let rms = log.column("residual_rms").unwrap();
    assert!(rms[rms.len() - 1] > 1e-4, "the residual stayed zero: {rms:?}");
    // episodes end (4 s episodes), so the return is measured; whether it rises is a question
    // for a run longer than CI affords (at 30 iterations it has not yet: issue 17's note)
    let returns = log.column("mean_return").unwrap();
    assert!(returns.iter().filter(|r| r.is_finite()).count() >= 10, "{returns:?}");
    // the frozen parts in the checkpoint are the Stage-1 files, byte for byte
    for f in ["actor.safetensors", "world_model.safetensors"] {
        assert_eq!(
            sha_of(&dir.join("checkpoint").join(f)),
            sha_of(&committed_stage1().join(f)),
            "{f}"
        );
    }
    let best = load_controller(&dir.join("best"), Verify::Manifest).unwrap();
    assert_eq!(best.label, "LocoWM");
    // the smoke profile keeps best/ by the transport task's return, measured in the loop
    let sel = Manifest::read(&dir.join("best")).unwrap().selection.unwrap();
    assert!(sel.rule.contains("training-task return"), "{sel:?}");
    assert!(sel.task_return.is_some_and(f32::is_finite), "{sel:?}");
    // both curriculum states are measured at every checkpoint; best/ holds the highest return
    // from the start (the default `select.task_curriculum`)
    let val = LogTable::read(&dir.join("validation.csv")).unwrap();
    let start = val.column("task_return_start").unwrap();
    let top = val.column("task_return_top").unwrap();
    assert!(
        start.len() == 3 && start.iter().chain(&top).all(|r| r.is_finite()),
        "{start:?} {top:?}"
    );
    assert_ne!(start, top, "the full command ranges are another task");
    let max = start.iter().copied().fold(f64::MIN, f64::max);
    assert!(
        (f64::from(sel.task_return.unwrap()) - max).abs() < 1e-4 * max.abs().max(1.0),
        "{sel:?} {start:?}"
    );
    // the curricula are logged each iteration, in their ranges (one terrain row: level 0)
    let level = log.column("cmd_level_x").unwrap();
    assert!(level.iter().all(|l| (0.099..=1.0).contains(l)), "{level:?}");
    assert!(log.column("terrain_level").unwrap().iter().all(|&l| l == 0.0));
    let (obs, _) = transport_obs(2);
    let mut c = best.controller;
    let mut a = vec![0.0; 32];
    c.act(&obs, 2, &mut a);
    assert!(a.iter().all(|v| v.is_finite()));
    let _ = std::fs::remove_dir_all(&dir);
    for (variant, file) in [
        (Variant::React, None),
        (Variant::Recon, Some("recon_model.safetensors")),
    ] {
        let d = tmp(variant.name());
        let mut p = stage2_profile(variant, 20);
        p.select.keep_every = Some(10);
        // React starts its curricula at their top (`run.curriculum = "top"`), Recon at the start
        let top = variant == Variant::React;
        if top {
            p.run.curriculum = locowm_eval::protocol::CurriculumStart::Top;
        }
        train_stage2(&p, &s2opts(&d, false, None), &mut Quiet).unwrap();
        let first = LogTable::read(&d.join("log.csv"))
            .unwrap()
            .column("cmd_level_x")
            .unwrap()[0];
        assert!(
            (first - if top { 1.0 } else { 0.1 }).abs() < 1e-6,
            "{variant:?}: {first}"
        );
        // `select.keep_every` keeps a verified, loadable policy at each multiple
        for it in [10, 20] {
            let snap = d.join(locowm_train::ppo_run::snapshot_name(it));
            let m = Manifest::read(&snap).unwrap();
            assert_eq!(m.iteration, Some(it));
            assert_eq!(load_controller(&snap, Verify::Manifest).unwrap().label, variant.label());
        }
        let m = Manifest::read(&d.join("checkpoint")).unwrap();
        assert_eq!(m.variant, Some(variant));
        assert!(!m.sha256.contains_key("world_model.safetensors"));
        if let Some(f) = file {
            assert_eq!(
                sha_of(&d.join("checkpoint").join(f)),
                sha_of(&committed_stage1().join(f))
            );
        }
        let c = load_controller(&d.join("checkpoint"), Verify::Manifest).unwrap();
        assert_eq!(c.label, variant.label());
        let _ = std::fs::remove_dir_all(&d);
    }
}

/// Training changes only the adapter, the critic and log σ: the frozen base policy and world
/// model hash the same after PPO updates, and the optimiser's groups are exactly those three.
#[test]
fn stage2_trains_only_the_adapter_critic_and_log_std() {
    let ck = CheckpointDir::open(&committed_stage1(), Verify::Manifest).unwrap();
    let wm = ck.substate_model("world_model.safetensors").unwrap();
    let ac = compose(wm);
    let model = locowm_sim::RobotModel::load(&locowm_sim::default_urdf()).unwrap();
    let cfg = locowm_sim::EnvConfig {
        task: locowm_sim::Task::Transport,
        terrain: locowm_sim::TerrainChoice::Flat,
        ..Default::default()
    };
    let env = SimEnv::new(locowm_sim::Go2wVecEnv::new(cfg, model, 4));
    let ppo = locowm_ppo::PpoConfig {
        steps_per_env: 8,
        minibatches: 2,
        epochs: 2,
        ..Default::default()
    };
    let mut runner = locowm_ppo::OnPolicyRunner::new(env, ac, ppo, 0);
    let hash =
        |v: &[f32]| locowm_adapter::checkpoint::sha256_hex(&v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<_>>());
    let (base0, wm0, adapter0) = (
        hash(runner.ac.base.params()),
        hash(runner.ac.predictor.net.params()),
        hash(runner.ac.adapter.params()),
    );
    let sizes: Vec<usize> = runner
        .ac
        .param_groups()
        .iter()
        .map(|(p, g)| {
            assert_eq!(p.len(), g.len());
            p.len()
        })
        .collect();
    assert_eq!(
        sizes,
        [runner.ac.adapter.params().len(), runner.ac.critic.params().len(), 16]
    );
    for _ in 0..2 {
        runner.iterate();
    }
    assert_eq!(hash(runner.ac.base.params()), base0, "the base policy changed");
    assert_eq!(hash(runner.ac.predictor.net.params()), wm0, "the world model changed");
    assert_ne!(hash(runner.ac.adapter.params()), adapter0, "the adapter did not train");
}

/// End-to-End trains on the transport task through the shared loop and its checkpoint loads
/// as a plain policy labelled "End-to-End"; a locomotion profile is refused.
#[test]
fn e2e_smoke_trains_and_loads() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/e2e-smoke.toml");
    let profile = Profile::from_toml_file(Path::new(path)).unwrap();
    let dir = tmp("e2e");
    let done = locowm_train::e2e::train_e2e(&profile, &opts(&dir, false, None), &mut Quiet).unwrap();
    assert_eq!(done.iterations, 10);
    let m = Manifest::read(&dir.join("checkpoint")).unwrap();
    assert_eq!(m.critic.as_ref().unwrap()[0], 488, "the transport critic");
    let c = load_controller(&dir.join("checkpoint"), Verify::Manifest).unwrap();
    assert_eq!(c.label, "End-to-End");
    let _ = std::fs::remove_dir_all(&dir);
    let e =
        locowm_train::e2e::train_e2e(&smoke_profile(), &opts(&tmp("e2e-loco"), false, None), &mut Quiet).unwrap_err();
    assert!(
        e.to_string().contains("env.task") || e.to_string().contains("wm.polish"),
        "{e}"
    );
}

/// Issue 21: `make_wmqp` on a Stage-1 checkpoint writes one verified unit that
/// `load_controller` builds into WM-QP; a tampered `wmqp.toml` (re-hashed so that only its
/// content is wrong) fails naming the file and the field; a missing one fails naming it.
#[test]
fn issue_21_wmqp_checkpoints_load_and_refuse_bad_settings() {
    use locowm_adapter::checkpoint::{Manifest, Verify, WMQP_FILE, load_controller};
    use locowm_nn::{Mlp, MlpConfig, SeedableRng};
    let root = std::env::temp_dir().join(format!("locowm-wmqp-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let stage1 = root.join("stage1");
    std::fs::create_dir_all(&stage1).unwrap();
    let mut rng = locowm_nn::Rng::seed_from_u64(1);
    Mlp::new(&MlpConfig::new(&[262, 32, 16]), &mut rng)
        .save(&stage1.join("actor.safetensors"))
        .unwrap();
    locowm_wm::WorldModel::init(262, 16, &[32], 5, 2)
        .save(&stage1.join("world_model.safetensors"))
        .unwrap();
    Manifest::default()
        .write(&stage1, &["actor.safetensors", "world_model.safetensors"])
        .unwrap();
    let model = locowm_sim::RobotModel::load(&locowm_sim::default_urdf()).unwrap();
    let cfg_path = locowm_sim::workspace_root().0.join("configs/wmqp.toml");
    let cfg = locowm_train::wmqp::WmQpConfig::from_toml_file(&cfg_path).unwrap();
    let out = root.join("wmqp");
    locowm_train::wmqp::make_wmqp(&stage1, &cfg, &model, &out).unwrap();
    let mut c = load_controller(&out, Verify::Manifest).unwrap();
    assert_eq!(c.label, "WM-QP");
    let obs = vec![0.0f32; 262];
    let mut a = vec![0.0f32; 16];
    c.controller.act(&obs, 1, &mut a);
    assert!(a.iter().all(|v| v.is_finite()));
    assert_eq!(c.controller.counters()[0], ("qp_solved", 1));
    // the frozen models are the Stage-1 files, byte for byte
    for f in ["actor.safetensors", "world_model.safetensors"] {
        assert_eq!(
            std::fs::read(out.join(f)).unwrap(),
            std::fs::read(stage1.join(f)).unwrap()
        );
    }
    // the knee's joint limits in raw action units: (lower − q0) / 0.25
    let text = std::fs::read_to_string(out.join(WMQP_FILE)).unwrap();
    assert!(text.contains("-4.8908"), "{text}");
    let bad: String = text
        .lines()
        .map(|l| if l.starts_with("lambda = ") { "lambda = nan" } else { l })
        .collect::<Vec<_>>()
        .join("\n");
    assert_ne!(bad, text);
    std::fs::write(out.join(WMQP_FILE), &bad).unwrap();
    let mut m = Manifest::read(&out).unwrap();
    m.write(&out, &["actor.safetensors", "world_model.safetensors", WMQP_FILE])
        .unwrap();
    let e = load_controller(&out, Verify::Manifest).unwrap_err().to_string();
    assert!(e.contains("wmqp.toml") && e.contains("lambda"), "{e}");
    std::fs::remove_file(out.join(WMQP_FILE)).unwrap();
    let e = load_controller(&out, Verify::Manifest).unwrap_err().to_string();
    assert!(e.contains("wmqp.toml") && e.contains("missing"), "{e}");
    // rebuilding replaces the directory as one unit
    locowm_train::wmqp::make_wmqp(&stage1, &cfg, &model, &out).unwrap();
    assert!(load_controller(&out, Verify::Manifest).is_ok());
    assert!(!root.join("wmqp.new").exists() && !root.join("wmqp.old").exists());
    let _ = std::fs::remove_dir_all(&root);
}

/// Every profile under `configs/` loads with its stage's loader (unknown fields and values are
/// errors there), so a profile the docs name cannot rot unnoticed; the diagnostic grids among
/// them select the terrain they say.
#[test]
fn every_config_in_configs_loads() {
    let dir = locowm_sim::workspace_root().0.join("configs");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if !name.ends_with(".toml") {
            continue;
        }
        let loaded = if name.starts_with("stage1-") || name.starts_with("e2e-") {
            Profile::from_toml_file(&path).map(|p| {
                if name == "stage1-diag-bridge.toml" {
                    assert_eq!(p.env.terrain, TerrainChoice::Stage1Bridge, "{name}");
                }
                if name == "stage1-diag-bridge50.toml" {
                    assert_eq!(p.env.terrain, TerrainChoice::BridgeDrill, "{name}");
                }
            })
        } else if name.starts_with("stage2-") {
            Stage2Profile::from_toml_file(&path).map(|_| ())
        } else if name == "wmqp.toml" {
            locowm_train::wmqp::WmQpConfig::from_toml_file(&path).map(|_| ())
        } else {
            panic!("{name}: no loader for this profile; name it stage1-, stage2-, e2e- or wmqp")
        };
        loaded.unwrap_or_else(|e| panic!("{name}: {e}"));
        seen += 1;
    }
    assert!(seen >= 15, "{seen} profiles");
}
