//! A robot-side control loop around the deploy runtime (README, "Deploy"): load a committed
//! checkpoint, feed each tick's sensor frame (or `None` when none arrived), send the targets,
//! and keep a flight record. `Go2w` stands in for a robot's own drivers: a real one implements
//! `RobotIo` on its sensor and motor interfaces (the simulator does, in `deploy-sim`).

use std::path::Path;
use std::time::{Duration, Instant};

use locowm_deploy::{Recorder, RobotIo, Runtime, RuntimeConfig, SensorFrame, TickOutput};

/// Stand-in for the robot's drivers.
struct Go2w;

impl RobotIo for Go2w {
    /// The newest sensor frame, if one arrived since the last tick.
    fn read(&mut self) -> Option<SensorFrame> {
        Some(SensorFrame {
            gravity: Some([0.0, 0.0, -1.0]),
            q: locowm_spec::DEFAULT_POSE,
            ..SensorFrame::default()
        })
    }

    /// Sends the 12 leg position targets and the 4 wheel velocity targets to the motors.
    fn write(&mut self, _out: &TickOutput) -> bool {
        false
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "assets/checkpoints/stage1".into());
    let mut robot = Go2w;
    let cfg = RuntimeConfig::default(); // 50 Hz, 3 stale ticks, the training command ranges
    let period = Duration::from_secs_f32(cfg.control_dt);
    let mut runtime = Runtime::load(Path::new(&dir), cfg)?;
    let mut recorder = Recorder::create(Path::new("flight.mcap"), 0.02)?;
    let mut next = Instant::now();
    for tick in 0..250u64 {
        let frame = robot.read();
        let out = runtime.tick(frame.as_ref());
        if let Some(fault) = out.fault {
            // the targets already hold q0 and brake the wheels; say why once per tick
            eprintln!("tick {tick}: watchdog {fault:?}");
        }
        robot.write(&out);
        // the flight record: inputs, observation, the controller's parts, output, watchdog
        recorder.record(runtime.record(tick, frame, out));
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    let dropped = recorder.dropped();
    let written = recorder.finish()?;
    eprintln!("{written} ticks recorded ({dropped} dropped) in flight.mcap");
    Ok(())
}
