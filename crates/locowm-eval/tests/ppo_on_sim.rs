//! PPO on the simulator through the glue: a tiny smoke run.

use locowm_eval::sim_env::SimEnv;
use locowm_nn::{DiagGaussian, MlpConfig, Rng, SeedableRng};
use locowm_ppo::{MlpActorCritic, OnPolicyRunner, PpoConfig};
use locowm_sim::{EnvConfig, Go2wVecEnv, RobotModel, TerrainChoice, default_urdf};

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
