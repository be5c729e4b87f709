//! A recorded trial's state as a table (issue 22's bridge reading): base position (world frame), roll and pitch, the
//! four wheels' vertical contact forces, and each leg's hip and calf angles beside the PD
//! target they imply.
//!
//! ```text
//! cargo xtask eval --suite terrain --controller 'Base=assets/checkpoints/stage1' --trials 1 --record runs/rec-bridge --out runs/rec-bridge/eval
//! cargo run --release -p locowm-eval --example trace_state -- runs/rec-bridge/terrain-Base-bridge-50-trial0.mcap [every N steps] [until S]
//! ```
//!
//! The implied target is q* = q + (τ + K_d q̇) / K_p with the nominal gains
//! (`locowm_sim::Actuation::default()`; the evaluation randomises no gains). It is the target the
//! torque was computed from, up to the actuator delay of 0–3 physics steps, and it is marked `!`
//! where the torque sat at the effort limit, which hides the target. A joint far from its
//! implied target is yielding to its load, not following the policy.
use std::path::Path;
use std::process::ExitCode;

use locowm_eval::record::read_states;
use locowm_sim::Actuation;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: trace_state <file.mcap> [every N control steps, default 3] [until S seconds, default all]";
    let Some(file) = args.first() else {
        eprintln!("{usage}");
        return ExitCode::from(2);
    };
    let every: usize = match args.get(1).map(|s| s.parse()) {
        None => 3,
        Some(Ok(n)) if n > 0 => n,
        _ => {
            eprintln!("error: `every` must be a whole number above 0\n{usage}");
            return ExitCode::from(2);
        }
    };
    let until: f32 = match args.get(2).map(|s| s.parse::<f32>()) {
        None => f32::INFINITY,
        Some(Ok(s)) if s.is_finite() && s > 0.0 => s,
        _ => {
            eprintln!("error: `until` must be a number of seconds above 0\n{usage}");
            return ExitCode::from(2);
        }
    };
    let states = match read_states(Path::new(file)) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let act = Actuation::default();
    // JOINTS order: FR, FL, RR, RL legs (hip, thigh, calf), then the four wheels
    let legs = ["FR", "FL", "RR", "RL"];
    print!("    t       x      y      z   roll  pitch | wheel Fz (N) FR FL RR RL |");
    for l in legs {
        print!(" {l} hip q / q*  calf q / q* |");
    }
    println!();
    for s in states.iter().step_by(every).take_while(|s| s.t <= until) {
        let [x, y, z, w] = s.base.orientation_xyzw;
        let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y)).to_degrees();
        // pitch as bench/python/mujoco_stand.py prints it (negative: nose up)
        let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin().to_degrees();
        let p = s.base.position;
        print!(
            "{:5.2} {:7.3} {:6.3} {:6.3} {:6.1} {:6.1} |",
            s.t, p[0], p[1], p[2], roll, pitch
        );
        for f in &s.wheel_contact_force {
            print!(" {:4.0}", f[2]);
        }
        print!("             |");
        for l in 0..4 {
            for j in [3 * l, 3 * l + 2] {
                let (q, qd, tau) = (s.joints.position[j], s.joints.velocity[j], s.joints.torque[j]);
                let target = q + (tau + act.leg_kd * qd) / act.leg_kp;
                let mark = if tau.abs() >= act.effort_limit - 1e-3 { '!' } else { ' ' };
                print!(" {q:5.2}/{target:5.2}{mark}");
            }
            print!(" |");
        }
        println!();
    }
    ExitCode::SUCCESS
}
