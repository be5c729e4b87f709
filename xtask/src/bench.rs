//! `cargo xtask bench …`: flags, then the measurement in `locowm_bench`.

use anyhow::{Result, bail};
use locowm_bench::{bench_deploy, bench_nn, bench_ppo, bench_sim, bench_wmqp};

use crate::Flags;

pub(crate) fn run(args: &[String]) -> Result<()> {
    let Some(which) = args.first() else {
        bail!("bench needs a target: sim, nn, ppo, wmqp or deploy")
    };
    let mut flags = Flags::new(&args[1..]);
    match which.as_str() {
        "nn" => {
            let as_json = flags.switch("--json");
            let torch = flags.value("--torch")?;
            let rounds: usize = flags.parsed("--rounds")?.unwrap_or(if torch.is_some() { 5 } else { 1 });
            flags.finish()?;
            if rounds == 0 {
                bail!("--rounds must be at least 1");
            }
            bench_nn(as_json, torch, rounds)
        }
        "ppo" => {
            let as_json = flags.switch("--json");
            let seeds: u64 = flags.parsed("--seeds")?.unwrap_or(3);
            let steps: u64 = flags.parsed("--steps")?.unwrap_or(200_000);
            flags.finish()?;
            bench_ppo(as_json, seeds, steps, &mut crate::progress::iterations_bar())
        }
        "sim" => {
            let as_json = flags.switch("--json");
            let steps: usize = flags.parsed("--steps")?.unwrap_or(300);
            let mujoco = flags.value("--mujoco")?;
            let rounds: usize = flags.parsed("--rounds")?.unwrap_or(3);
            flags.finish()?;
            if steps < 5 || rounds == 0 {
                bail!("--steps must be at least 5 and --rounds at least 1");
            }
            bench_sim(as_json, steps, mujoco, rounds)
        }
        "wmqp" => {
            let as_json = flags.switch("--json");
            let stage1 = flags
                .value("--stage1")?
                .unwrap_or_else(|| "assets/checkpoints/stage1".into());
            let steps: usize = flags.parsed("--steps")?.unwrap_or(500);
            flags.finish()?;
            if steps < 10 {
                bail!("--steps must be at least 10");
            }
            let profile = crate::paths::resolve(std::path::Path::new(crate::wmqp::WMQP_PROFILE))?;
            bench_wmqp(
                as_json,
                &crate::paths::resolve(std::path::Path::new(&stage1))?,
                &profile,
                steps,
            )
        }
        "deploy" => {
            let as_json = flags.switch("--json");
            let stage1 = flags
                .value("--stage1")?
                .unwrap_or_else(|| "assets/checkpoints/stage1".into());
            let ticks: usize = flags.parsed("--ticks")?.unwrap_or(1000);
            let torch = flags.value("--torch")?;
            let case = flags.value("--case")?;
            flags.finish()?;
            if ticks < 10 {
                bail!("--ticks must be at least 10");
            }
            let profile = crate::paths::resolve(std::path::Path::new(crate::wmqp::WMQP_PROFILE))?;
            let stage1 = crate::paths::resolve(std::path::Path::new(&stage1))?;
            bench_deploy(as_json, &stage1, &profile, ticks, torch.as_deref(), case.as_deref())
        }
        other => bail!("unknown bench {other:?}: expected sim, nn, ppo, wmqp or deploy"),
    }
}
