//! `cargo xtask rollout --scenario <file.toml> --out <file.mcap>`: a scripted rollout of one
//! Go2-W, logged to MCAP as JSON messages with JSON schemas (Foxglove and the Python `mcap`
//! reader open it).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use locowm_eval::record::{STATE_SCHEMA, state_message};
use locowm_nn::Mlp;
use locowm_sim::commands::CommandProfile;
use locowm_sim::{
    ACTIONS, Actuation, EnvConfig, Go2wVecEnv, LegPd, PayloadConfig, Randomization, RobotModel, TerrainChoice,
    default_urdf,
};
use serde::Deserialize;

use crate::Flags;

/// A rollout scenario.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Scenario {
    terrain: TerrainChoice,
    seconds: f32,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    payload: bool,
    /// A base-policy actor (`actor.safetensors`); otherwise `targets` drive the joints.
    #[serde(default)]
    policy: Option<PathBuf>,
    /// Velocity command profile seen by the policy.
    #[serde(default)]
    command: Option<CommandProfile>,
    /// Episode length, s (default: longer than the rollout); episodes that end are marked in
    /// the stream (`episode_end`) and the next starts.
    #[serde(default)]
    episode_s: Option<f32>,
    /// Open-loop joint targets: 12 leg angles (rad) and 4 wheel speeds (rad/s), each held
    /// from `at_s` on.
    #[serde(default)]
    targets: Vec<TargetStep>,
    /// Physics settings that differ from the default `EnvConfig`'s, to probe the stepping
    /// (for example `solver_iterations = 4`, `physics_dt = 0.001` with `decimation = 20`, or
    /// `wheel_shape = "ball"`).
    #[serde(default)]
    physics: Option<PhysicsOverride>,
}

/// A scenario's `[physics]` table: each field, when given, replaces the `EnvConfig` default.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct PhysicsOverride {
    physics_dt: Option<f32>,
    decimation: Option<usize>,
    solver_iterations: Option<usize>,
    pgs_iterations: Option<usize>,
    prediction_distance: Option<f32>,
    friction_in_bias_pass: Option<bool>,
    leg_pd: Option<LegPd>,
    wheel_shape: Option<locowm_sim::WheelShape>,
}

impl PhysicsOverride {
    fn apply(&self, cfg: &mut EnvConfig) {
        let o = self;
        cfg.physics_dt = o.physics_dt.unwrap_or(cfg.physics_dt);
        cfg.decimation = o.decimation.unwrap_or(cfg.decimation);
        cfg.solver_iterations = o.solver_iterations.unwrap_or(cfg.solver_iterations);
        cfg.pgs_iterations = o.pgs_iterations.unwrap_or(cfg.pgs_iterations);
        cfg.prediction_distance = o.prediction_distance.unwrap_or(cfg.prediction_distance);
        cfg.friction_in_bias_pass = o.friction_in_bias_pass.unwrap_or(cfg.friction_in_bias_pass);
        cfg.leg_pd = o.leg_pd.unwrap_or(cfg.leg_pd);
        cfg.wheel_shape = o.wheel_shape.unwrap_or(cfg.wheel_shape);
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TargetStep {
    at_s: f32,
    joint_targets: Vec<f32>,
}

fn load(path: &Path) -> Result<Scenario> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let s: Scenario = toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {}", path.display(), e))?;
    let p = path.display();
    if !(s.seconds > 0.0 && s.seconds <= 600.0) {
        bail!("{p}: seconds: must be in (0, 600]");
    }
    if let Some(e) = s.episode_s
        && !(e.is_finite() && e > 0.0)
    {
        bail!("{p}: episode_s: must be a positive number of seconds");
    }
    if s.policy.is_none() && s.targets.is_empty() {
        bail!("{p}: targets: give open-loop [[targets]] or a policy");
    }
    for (i, t) in s.targets.iter().enumerate() {
        if t.joint_targets.len() != ACTIONS {
            bail!(
                "{p}: targets[{i}].joint_targets: expected {ACTIONS} values, got {}",
                t.joint_targets.len()
            );
        }
        if t.joint_targets.iter().any(|v| !v.is_finite()) || !t.at_s.is_finite() {
            bail!("{p}: targets[{i}]: values must be finite numbers");
        }
    }
    Ok(s)
}

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let Some(scenario) = flags.value("--scenario")? else {
        bail!("rollout needs --scenario <file.toml>")
    };
    let Some(out) = flags.value("--out")? else {
        bail!("rollout needs --out <file.mcap>")
    };
    flags.finish()?;
    let (n, path) = write_rollout(Path::new(&scenario), Path::new(&out))?;
    eprintln!("wrote {n} control steps to {}", path.display());
    Ok(())
}

/// Runs the scenario and writes the MCAP file atomically; returns the number of steps.
pub(crate) fn write_rollout(scenario: &Path, out: &Path) -> Result<(usize, PathBuf)> {
    let s = load(scenario)?;
    let mut cfg = EnvConfig {
        terrain: s.terrain,
        randomization: Randomization::none(),
        random_initial_episode_length: false,
        payload: s.payload.then(PayloadConfig::default),
        episode_s: s.episode_s.unwrap_or(s.seconds + 1.0),
        ..Default::default()
    };
    if let Some(o) = &s.physics {
        o.apply(&mut cfg);
        // the file and the field: `physics.<field>` of the scenario
        cfg.validate(&format!("{} [physics]", scenario.display()))?;
    }
    let dt = cfg.control_dt();
    let mut policy = match &s.policy {
        Some(p) => {
            let m = Mlp::load(p)?;
            if m.input_dim() != locowm_sim::POLICY_OBS || m.output_dim() != ACTIONS {
                bail!(
                    "{}: policy: expected a {}→{} actor, got {:?}",
                    p.display(),
                    locowm_sim::POLICY_OBS,
                    ACTIONS,
                    m.sizes()
                );
            }
            let ws = m.workspace(1);
            Some((m, ws))
        }
        None => None,
    };
    let mut env = Go2wVecEnv::new(cfg, RobotModel::load(&default_urdf())?, 1);
    env.set_command_profile(s.command.clone());
    env.reset(s.seed);

    let mut buf = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new().compression(None).create(&mut buf)?;
    let sid = w.add_schema("locowm.Go2wState", "jsonschema", STATE_SCHEMA.as_bytes())?;
    let cid = w.add_channel(sid, "/locowm/state", "json", &BTreeMap::new())?;
    let q0 = Actuation::default().q0;
    let steps = (s.seconds / dt).round() as usize;
    let mut action = vec![0.0f32; ACTIONS];
    let mut episode = 0usize;
    for k in 0..steps {
        let t = k as f32 * dt;
        match &mut policy {
            Some((m, ws)) => action.copy_from_slice(m.forward_one(env.observations().0, ws)),
            None => {
                if let Some(step) = s.targets.iter().rev().find(|x| x.at_s <= t) {
                    for j in 0..ACTIONS {
                        let q = step.joint_targets[j];
                        action[j] = if j < 12 { (q - q0[j]) / 0.25 } else { q / 10.0 };
                    }
                }
            }
        }
        let out = env.step(&action);
        let reward = out.reward[0];
        // an episode that ends is marked on its last message, not reset silently
        let end = if out.terminated[0] {
            Some("terminated")
        } else if out.truncated[0] {
            Some("time_out")
        } else {
            None
        };
        let msg = state_message(&env, 0, t + dt, episode, end, reward);
        let ns = ((k + 1) as f64 * dt as f64 * 1e9) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: k as u32,
                log_time: ns,
                publish_time: ns,
            },
            msg.to_string().as_bytes(),
        )?;
        episode += usize::from(end.is_some());
    }
    w.finish()?;
    drop(w);
    locowm_nn::atomic_write(out, buf.get_ref())?;
    Ok((steps, out.to_path_buf()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_a_readable_mcap_and_rejects_bad_scenarios() {
        let dir = std::env::temp_dir().join(format!("locowm-rollout-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scen = dir.join("s.toml");
        std::fs::write(&scen, "terrain = \"flat\"\nseconds = 0.5\npayload = true\n[[targets]]\nat_s = 0.0\njoint_targets = [0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 5.0, 5.0, 5.0, 5.0]\n").unwrap();
        let out = dir.join("r.mcap");
        let (n, _) = write_rollout(&scen, &out).unwrap();
        assert_eq!(n, 25);
        let bytes = std::fs::read(&out).unwrap();
        let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .collect::<Result<Vec<_>, _>>()
            .unwrap();
        assert_eq!(msgs.len(), 25);
        assert_eq!(msgs[0].channel.message_encoding, "json");
        assert_eq!(msgs[0].channel.schema.as_ref().unwrap().encoding, "jsonschema");
        let v: serde_json::Value = serde_json::from_slice(&msgs[24].data).unwrap();
        assert_eq!(v["joints"]["names"][12], "FR_foot_joint");
        assert_eq!(v["joints"]["torque"].as_array().unwrap().len(), 16);
        assert!(v["payload"]["position"][2].as_f64().unwrap() > 0.3);
        assert_eq!((v["episode"].as_u64(), v["episode_end"].is_null()), (Some(0), true));
        // an episode that ends is marked on its last message and the next one counts on
        std::fs::write(&scen, "terrain = \"flat\"\nseconds = 1.0\nepisode_s = 0.5\n[[targets]]\nat_s = 0.0\njoint_targets = [0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.0, 0.0, 0.0]\n").unwrap();
        write_rollout(&scen, &out).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        let v: Vec<serde_json::Value> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| serde_json::from_slice(&m.unwrap().data).unwrap())
            .collect();
        let ends: Vec<usize> = (0..v.len()).filter(|&k| !v[k]["episode_end"].is_null()).collect();
        assert_eq!(ends, vec![24, 49], "0.5 s episodes of 25 steps");
        assert_eq!(v[24]["episode_end"], "time_out");
        assert_eq!(
            (v[24]["episode"].as_u64(), v[25]["episode"].as_u64()),
            (Some(0), Some(1))
        );

        std::fs::write(
            &scen,
            "terrain = \"flat\"\nseconds = 1.0\n[[targets]]\nat_s = 0.0\njoint_targets = [0.0]\n",
        )
        .unwrap();
        let e = write_rollout(&scen, &out).unwrap_err().to_string();
        assert!(e.contains("targets[0].joint_targets"), "{e}");
        std::fs::write(&scen, "terrain = \"moon\"\nseconds = 1.0\n").unwrap();
        let e = write_rollout(&scen, &out).unwrap_err().to_string();
        assert!(e.contains("terrain") || e.contains("moon"), "{e}");
        std::fs::write(&scen, "terrain = \"flat\"\nsecs = 1.0\n").unwrap();
        let e = write_rollout(&scen, &out).unwrap_err().to_string();
        assert!(e.contains("secs"), "{e}");

        // a `[physics]` table: applied, then checked, naming the file and the field
        let stand = "terrain = \"flat\"\nseconds = 0.2\n[[targets]]\nat_s = 0.0\njoint_targets = [0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.8, -1.5, 0.0, 0.0, 0.0, 0.0]\n";
        std::fs::write(
            &scen,
            format!(
                "{stand}[physics]\nsolver_iterations = 2\nphysics_dt = 0.0025\ndecimation = 8\nleg_pd = \"implicit\"\nwheel_shape = \"ball\"\n"
            ),
        )
        .unwrap();
        assert_eq!(write_rollout(&scen, &out).unwrap().0, 10);
        for (table, field) in [
            ("decimation = 2", "decimation"),
            ("physics_dt = nan\ndecimation = 4", "physics_dt"),
            ("solver_iterations = 0", "solver_iterations"),
            ("pgs_iterations = 17", "pgs_iterations"),
            ("substeps = 4", "substeps"),
            ("leg_pd = \"explicit\"", "leg_pd"),
            ("wheel_shape = \"disc\"", "wheel_shape"),
        ] {
            std::fs::write(&scen, format!("{stand}[physics]\n{table}\n")).unwrap();
            let e = format!("{:#}", write_rollout(&scen, &out).unwrap_err());
            assert!(e.contains(field) && e.contains("s.toml"), "{table}: {e}");
        }
    }

    #[test]
    fn the_committed_rollout_scenarios_load() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        for name in ["drive-flat.toml", "drive-flat-no-payload.toml", "wheel-step-6.toml"] {
            let s = load(&root.join(name)).unwrap_or_else(|e| panic!("{name}: {e:#}"));
            assert!(!s.targets.is_empty() && s.physics.is_none(), "{name}");
        }
    }
}
