//! Issue 20: the deploy observation builder, fed the simulator's raw readings (what a robot's
//! IMU and encoders report), gives the simulator's policy observation bit for bit, through
//! resets; both go through locowm-spec's one `PolicyObs`.

use locowm_deploy::{ObsBuilder, SensorFrame};
use locowm_sim::{EnvConfig, Go2wVecEnv, Randomization, RobotModel, TerrainChoice, default_urdf};

#[test]
fn the_deploy_builder_reproduces_the_simulators_observation() {
    let cfg = EnvConfig {
        terrain: TerrainChoice::Rough,
        randomization: Randomization::none(),
        episode_s: 2.0,
        random_initial_episode_length: false,
        ..EnvConfig::default()
    };
    let n = 3;
    let mut env = Go2wVecEnv::new(cfg, RobotModel::load(&default_urdf()).unwrap(), n);
    env.reset(11);
    let mut builders: Vec<ObsBuilder> = (0..n).map(|_| ObsBuilder::new()).collect();
    let frame = |env: &Go2wVecEnv, i: usize| {
        let r = env.readings(i);
        let (q, qd) = env.joint_state(i);
        SensorFrame {
            command: r.command,
            ang_vel: r.ang_vel,
            gravity: Some(r.gravity),
            orientation_xyzw: env.base_kinematics(i).orientation_xyzw,
            q,
            qd,
        }
    };
    let mut compared = 0;
    let mut resets = 0;
    for t in 0..250 {
        for (i, b) in builders.iter_mut().enumerate() {
            let got = b.push(&frame(&env, i)).to_vec();
            let want = &env.observations().0[i * 262..(i + 1) * 262];
            let same = got.iter().zip(want).all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(
                same,
                "robot {i}, step {t}: the first difference at {:?}",
                got.iter().zip(want).position(|(a, b)| a.to_bits() != b.to_bits())
            );
            compared += 1;
            // the IMU's quaternion gives the same gravity to rounding
            let g = locowm_deploy::projected_gravity(env.base_kinematics(i).orientation_xyzw);
            let r = env.readings(i).gravity;
            assert!(g.iter().zip(&r).all(|(a, b)| (a - b).abs() < 1e-5), "{g:?} vs {r:?}");
        }
        let actions: Vec<f32> = (0..n * 16)
            .map(|k| 0.3 * (((k * 13 + t * 7) % 17) as f32 / 17.0 - 0.5))
            .collect();
        let out = env.step(&actions);
        let done: Vec<bool> = (0..n).map(|i| out.terminated[i] || out.truncated[i]).collect();
        for (i, b) in builders.iter_mut().enumerate() {
            if done[i] {
                // a new episode: the robot's runtime restarts its builder
                b.reset();
                resets += 1;
            } else {
                b.set_last_action(actions[i * 16..(i + 1) * 16].try_into().unwrap());
            }
        }
    }
    assert_eq!(compared, 750);
    assert!(
        resets >= 3,
        "2 s episodes: every robot restarted at least once ({resets})"
    );
}
