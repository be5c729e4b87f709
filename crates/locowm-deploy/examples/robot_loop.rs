//! A robot-side control loop around the deploy runtime (README, "Deploy"): load a committed
//! checkpoint, feed each tick's sensor frame (or `None` when none arrived), send the targets,
//! and keep a flight record. The sensor and motor calls are stand-ins for a robot's own I/O.

use std::path::Path;
use std::time::{Duration, Instant};

use locowm_deploy::{Recorder, Runtime, RuntimeConfig, SensorFrame, TickOutput, TickParts, TickRecord};

/// Stand-in for the robot's sensor driver: the newest frame, if one arrived since the last tick.
fn read_sensors() -> Option<SensorFrame> {
    Some(SensorFrame {
        gravity: Some([0.0, 0.0, -1.0]),
        q: locowm_spec::DEFAULT_POSE,
        ..SensorFrame::default()
    })
}

/// Stand-in for the motor driver.
fn send_targets(_out: &TickOutput) {}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "assets/checkpoints/stage1".into());
    let cfg = RuntimeConfig::default(); // 50 Hz, 3 stale ticks, the training command ranges
    let period = Duration::from_secs_f32(cfg.control_dt);
    let mut runtime = Runtime::load(Path::new(&dir), cfg)?;
    let mut recorder = Recorder::create(Path::new("flight.mcap"), 0.02)?;
    let mut next = Instant::now();
    for tick in 0..250u64 {
        let frame = read_sensors();
        let out = runtime.tick(frame.as_ref());
        if let Some(fault) = out.fault {
            // the targets already hold q0 and brake the wheels; say why once per tick
            eprintln!("tick {tick}: watchdog {fault:?}");
        }
        send_targets(&out);
        let mut observation = [0.0f32; locowm_spec::POLICY_OBS];
        observation.copy_from_slice(runtime.observation());
        recorder.record(TickRecord {
            tick,
            frame,
            fresh: frame.is_some(),
            observation,
            out,
            parts: runtime.trace().as_ref().and_then(TickParts::from_trace),
        });
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    let dropped = recorder.dropped();
    let written = recorder.finish()?;
    eprintln!("{written} ticks recorded ({dropped} dropped) in flight.mcap");
    Ok(())
}
