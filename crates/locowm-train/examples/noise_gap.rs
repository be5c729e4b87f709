//! The gap between a Stage-1 policy's mean and its training noise on flat ground (issue 22).
//!
//! PPO trains the *noisy* policy, N(μ(o), σ), and the evaluation runs its mean μ(o). Where the
//! robot is slower under noise than without it, the learned mean overshoots the command by about
//! that loss. This example runs the flat validation drives (the selection's protocol) twice per
//! speed: with the mean actions, and with Gaussian noise of a run's σ added to every action.
//!
//! ```text
//! cargo run --release -p locowm-train --example noise_gap -- <policy dir> <σ source> [speeds…]
//! ```
//! `<σ source>` is a run's `checkpoint/checkpoint.safetensors` (its per-action `std_param`) or
//! one number for every action. Speeds default to −1, 0.5 and 1 m/s. 16 trials per drive, seed 1;
//! the noise stream is seeded too, so a run repeats.
use std::path::Path;
use std::process::ExitCode;

use locowm_adapter::checkpoint::Verify;
use locowm_adapter::{Controller, MlpController};
use locowm_eval::protocol::{EvalOptions, run_flat};
use locowm_nn::TensorFile;
use locowm_sim::{RobotModel, default_urdf};
use locowm_spec::ACTIONS;
use locowm_train::stage1::Stage1;

/// The mean policy plus seeded Gaussian noise of std `sigma` (xorshift64 and Box–Muller, as
/// `locowm_nn::standard_normal` draws, inlined because locowm-train does not depend on `rand`;
/// the stream is the one docs/results.md's session-28 figures were measured with).
struct Noisy {
    inner: MlpController,
    sigma: Vec<f32>,
    state: u64,
}

impl Noisy {
    fn uniform(&mut self) -> f32 {
        let s = &mut self.state;
        *s ^= *s << 13;
        *s ^= *s >> 7;
        *s ^= *s << 17;
        ((*s >> 40) as f32 + 0.5) / (1u64 << 24) as f32 // (0, 1)
    }
}

impl Controller for Noisy {
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    fn act(&mut self, obs: &[f32], batch: usize, actions: &mut [f32]) {
        self.inner.act(obs, batch, actions);
        for i in 0..actions.len() {
            let (u1, u2) = (self.uniform(), self.uniform());
            let z = (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
            actions[i] += self.sigma[i % ACTIONS] * z;
        }
    }
}

fn sigma_from(source: &str) -> Result<Vec<f32>, String> {
    if let Ok(s) = source.parse::<f32>() {
        return if s.is_finite() && s >= 0.0 {
            Ok(vec![s; ACTIONS])
        } else {
            Err(format!("σ: {source} is not a finite, non-negative number"))
        };
    }
    let path = Path::new(source);
    let mut f = TensorFile::load(path).map_err(|e| e.to_string())?;
    let s = f.take(path, "std_param", &[ACTIONS]).map_err(|e| e.to_string())?;
    match f.metadata.get("std_param.kind").map(String::as_str) {
        Some("\"std\"") => Ok(s),
        Some("\"log_std\"") => Ok(s.iter().map(|v| v.exp()).collect()),
        other => Err(format!(
            "{}: std_param.kind is {other:?}, expected \"std\" or \"log_std\"",
            path.display()
        )),
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [dir, source, speeds @ ..] = args.as_slice() else {
        return Err("usage: noise_gap <policy dir> <checkpoint.safetensors | σ> [speeds…]".into());
    };
    let sigma = sigma_from(source)?;
    let speeds: Vec<f32> = if speeds.is_empty() {
        vec![-1.0, 0.5, 1.0]
    } else {
        speeds
            .iter()
            .map(|s| {
                s.parse::<f32>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or(format!("speed: {s:?} is not a finite number"))
            })
            .collect::<Result<_, _>>()?
    };
    let policy = Stage1::load(Path::new(dir), Verify::Manifest).map_err(|e| e.to_string())?;
    let model = RobotModel::load(&default_urdf()).map_err(|e| e.to_string())?;
    println!(
        "{dir}: σ mean {:.3} (legs {:.3}, wheels {:.3})",
        mean(&sigma),
        mean(&sigma[..12]),
        mean(&sigma[12..])
    );
    println!("speed   | mean actions: v − cmd, RMS | with σ: v − cmd, RMS");
    for &speed in &speeds {
        let opts = EvalOptions {
            trials: 16,
            seed: 1,
            speed,
            ramp_s: 2.5,
            ..EvalOptions::default()
        };
        let mut row = format!("{speed:+.2}");
        for noisy in [false, true] {
            let mut ctl = Noisy {
                inner: MlpController::new(policy.actor.clone()),
                sigma: if noisy { sigma.clone() } else { vec![0.0; ACTIONS] },
                state: 0x9E37_79B9_7F4A_7C15,
            };
            let t = run_flat(&mut ctl, model.clone(), &opts, &mut |_, _| {}).map_err(|e| e.to_string())?;
            let bias = mean(&t.iter().map(|x| x.e_track_mean).collect::<Vec<_>>());
            let rms = mean(&t.iter().map(|x| x.e_track).collect::<Vec<_>>());
            let falls = t.iter().filter(|x| x.fell).count();
            row += &format!(
                "   | {bias:+.3}, {rms:.3}{}",
                if falls > 0 {
                    format!(" ({falls} falls)")
                } else {
                    String::new()
                }
            );
        }
        println!("{row}");
    }
    Ok(())
}

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len().max(1) as f32
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("noise_gap: {e}");
            ExitCode::FAILURE
        }
    }
}
