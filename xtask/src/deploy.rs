//! `cargo xtask deploy-sim --controller <dir> [--scenario FILE] [--ticks N] [--record FILE.mcap]
//! [--precision f32|f16|int8] [--prime]`: the deploy
//! runtime (`locowm_deploy::Runtime`) against the simulator at 50 Hz, raw sensor frames only
//! (`locowm_deploy::RobotIo`, implemented by `locowm_eval::deploy_sim::SimRobot`).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use locowm_eval::deploy_sim::{DeployScenario, SimRobot};
use locowm_sim::{RobotModel, default_urdf};

use crate::Flags;

pub(crate) fn run(args: &[String]) -> Result<()> {
    let mut flags = Flags::new(args);
    let controller = PathBuf::from(
        flags
            .value("--controller")?
            .context("--controller <checkpoint dir> is required")?,
    );
    let scenario = flags.value("--scenario")?.map(PathBuf::from);
    let ticks: Option<usize> = flags.parsed("--ticks")?;
    let record = flags.value("--record")?.map(PathBuf::from);
    let precision = crate::eval::precision_flag(&mut flags)?;
    let prime = flags.switch("--prime");
    flags.finish()?;
    let sc = match &scenario {
        Some(p) => DeployScenario::load(&crate::paths::resolve(p)?).map_err(anyhow::Error::msg)?,
        None => DeployScenario::default(),
    };
    let ticks = ticks.unwrap_or((sc.seconds / 0.02).round() as usize);
    if ticks == 0 || ticks > 1_000_000 {
        bail!("--ticks must be 1..=1000000");
    }
    let cfg = locowm_deploy::RuntimeConfig {
        precision,
        prime,
        ..Default::default()
    };
    let mut rt = locowm_deploy::Runtime::load(&controller, cfg)?;
    let model = RobotModel::load(&default_urdf())?;
    let mut robot = SimRobot::new(sc.env(model));
    let t0 = std::time::Instant::now();
    let mut recorder = record
        .as_deref()
        .map(|p| locowm_deploy::Recorder::create(p, 0.02))
        .transpose()?;
    let report = locowm_deploy::io::run(&mut rt, &mut robot, ticks, recorder.as_mut());
    if let Some(r) = recorder {
        let dropped = r.dropped();
        let n = r.finish()?;
        eprintln!(
            "flight recorder: {n} ticks in {} ({dropped} dropped)",
            record.as_deref().map(|p| p.display().to_string()).unwrap_or_default()
        );
    }
    if prime && !rt.priming() {
        eprintln!(
            "--prime: {} does not split its steps; every tick computes everything",
            rt.label()
        );
    }
    let k = robot.env.base_kinematics(0);
    let travel = k.position[0] - robot.env.origin(0)[0];
    println!(
        "{}: {} ticks ({:.1} s simulated) in {:.1} s wall; {} episode end(s); watchdog: {}; forward travel {travel:.2} m",
        rt.label(),
        report.ticks,
        report.ticks as f32 * 0.02,
        t0.elapsed().as_secs_f32(),
        report.episodes,
        report.faults,
    );
    for (name, n) in rt.counters() {
        eprintln!("{name}: {n}");
    }
    Ok(())
}
