//! `cargo ci` (or `cargo xtask ci`): exactly what CI runs.

use anyhow::{Result, bail};

use crate::Flags;

pub(crate) fn run(args: &[String]) -> Result<()> {
    Flags::new(args).finish()?;
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let steps: [&[&str]; 3] = [
        &["fmt", "--all", "--", "--check"],
        &["clippy", "--workspace", "--all-targets", "--", "-D", "warnings"],
        &["test", "--workspace"],
    ];
    for step in steps {
        eprintln!("== cargo {}", step.join(" "));
        let t = std::time::Instant::now();
        let status = std::process::Command::new(&cargo).args(step).status()?;
        eprintln!("== {:.0} s", t.elapsed().as_secs_f32());
        if !status.success() {
            bail!("`cargo {}` failed", step.join(" "));
        }
    }
    Ok(())
}
