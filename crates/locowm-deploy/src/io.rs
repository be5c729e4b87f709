//! The robot side of the runtime: [`RobotIo`], what a robot (or a simulator standing in for
//! one) exchanges with the runtime each tick — raw sensor frames in, joint targets out — and
//! the loops built on it: [`run`] (the 50 Hz loop, optionally into the flight recorder),
//! [`record_frames`], and the replay helpers the latency benchmark uses ([`tick_latency`],
//! [`max_action_difference`]).

use crate::{Fault, Recorder, Runtime, SensorFrame, TickOutput};

/// What a robot exchanges with the runtime each tick. The caller paces the loop (a robot's
/// loop sleeps to the 20 ms period, as README's example does; [`run`] does not pace: the
/// simulator runs as fast as it can).
pub trait RobotIo {
    /// This tick's sensor frame, or `None` when no message arrived.
    fn read(&mut self) -> Option<SensorFrame>;
    /// Applies the runtime's output — [`TickOutput::leg_targets`] to the leg joints' position
    /// controllers, [`TickOutput::wheel_velocity`] to the wheels' velocity controllers; returns
    /// true when the robot's episode ended (the runtime starts over).
    fn write(&mut self, out: &TickOutput) -> bool;
}

/// Ticks the watchdog held, by fault.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounts {
    /// [`Fault::NonFiniteInput`].
    pub non_finite_input: usize,
    /// [`Fault::Stale`], whatever the count.
    pub stale: usize,
    /// [`Fault::CommandOutOfRange`].
    pub command_out_of_range: usize,
    /// [`Fault::NonFiniteAction`].
    pub non_finite_action: usize,
    /// [`Fault::ActionOutOfRange`].
    pub action_out_of_range: usize,
}

impl FaultCounts {
    /// Counts one held tick.
    pub fn add(&mut self, f: Fault) {
        *match f {
            Fault::NonFiniteInput => &mut self.non_finite_input,
            Fault::Stale(_) => &mut self.stale,
            Fault::CommandOutOfRange => &mut self.command_out_of_range,
            Fault::NonFiniteAction => &mut self.non_finite_action,
            Fault::ActionOutOfRange => &mut self.action_out_of_range,
        } += 1;
    }

    /// Ticks held, whatever the fault.
    pub fn held(&self) -> usize {
        self.non_finite_input
            + self.stale
            + self.command_out_of_range
            + self.non_finite_action
            + self.action_out_of_range
    }
}

impl std::fmt::Display for FaultCounts {
    /// `never held`, or the non-zero counts (`Stale × 3, NonFiniteInput × 1`).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.held() == 0 {
            return write!(f, "never held");
        }
        let parts = [
            ("NonFiniteInput", self.non_finite_input),
            ("Stale", self.stale),
            ("CommandOutOfRange", self.command_out_of_range),
            ("NonFiniteAction", self.non_finite_action),
            ("ActionOutOfRange", self.action_out_of_range),
        ];
        let mut first = true;
        for (name, n) in parts.into_iter().filter(|(_, n)| *n > 0) {
            write!(f, "{}{name} × {n}", if first { "" } else { ", " })?;
            first = false;
        }
        Ok(())
    }
}

/// What a run of the loop did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunReport {
    /// Ticks run.
    pub ticks: usize,
    /// The raw action of every tick (zeros on held ticks).
    pub actions: Vec<[f32; 16]>,
    /// The output of every tick.
    pub outputs: Vec<TickOutput>,
    /// Episodes that ended.
    pub episodes: usize,
    /// Ticks the watchdog held the robot.
    pub faults: FaultCounts,
}

/// Runs `runtime` against `robot` for `ticks` ticks, each tick into `recorder` when given,
/// keeping every tick's action and output in the report (sim in the loop and tests; the
/// report's buffers are reserved up front, so the loop itself does not reallocate).
pub fn run(
    runtime: &mut Runtime,
    robot: &mut dyn RobotIo,
    ticks: usize,
    mut recorder: Option<&mut Recorder>,
) -> RunReport {
    let mut report = RunReport {
        actions: Vec::with_capacity(ticks),
        outputs: Vec::with_capacity(ticks),
        ..RunReport::default()
    };
    for tick in 0..ticks {
        let frame = robot.read();
        let out = runtime.tick(frame.as_ref());
        if let Some(r) = recorder.as_deref_mut() {
            r.record(runtime.record(tick as u64, frame, out));
        }
        if let Some(f) = out.fault {
            report.faults.add(f);
        }
        report.actions.push(out.action);
        report.outputs.push(out);
        if robot.write(&out) {
            runtime.reset();
            report.episodes += 1;
        } else {
            runtime.prepare_next();
        }
        report.ticks += 1;
    }
    report
}

/// The sensor frames `runtime` meets driving `robot` for `ticks` ticks (episodes restarted as
/// they end; a tick without a frame runs and adds none), to replay through other runtimes: the
/// latency benchmark's input.
pub fn record_frames(runtime: &mut Runtime, robot: &mut dyn RobotIo, ticks: usize) -> Vec<SensorFrame> {
    let mut frames = Vec::with_capacity(ticks);
    for _ in 0..ticks {
        let f = robot.read();
        let out = runtime.tick(f.as_ref());
        frames.extend(f);
        if robot.write(&out) {
            runtime.reset();
        } else {
            runtime.prepare_next();
        }
    }
    frames
}

/// The largest |difference| between two runtimes' raw actions over the same frames (both reset
/// first, each prepared between ticks as in the loop): e.g. half against f32 weights, or a
/// primed runtime against an unprimed one.
pub fn max_action_difference(a: &mut Runtime, b: &mut Runtime, frames: &[SensorFrame]) -> f32 {
    a.reset();
    b.reset();
    let mut worst = 0.0f32;
    for f in frames {
        let (x, y) = (a.tick(Some(f)), b.tick(Some(f)));
        a.prepare_next();
        b.prepare_next();
        for (p, q) in x.action.iter().zip(&y.action) {
            worst = worst.max((p - q).abs());
        }
    }
    worst
}

/// One tick's latency percentiles, µs: the tick (frame in → targets out, what the robot
/// waits for) and the whole control period's compute (the tick and [`Runtime::prepare_next`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickLatency {
    /// Median tick.
    pub p50_us: f64,
    /// 99th percentile tick.
    pub p99_us: f64,
    /// Slowest tick.
    pub max_us: f64,
    /// Median of tick + `prepare_next`.
    pub period_p50_us: f64,
    /// 99th percentile of tick + `prepare_next`.
    pub period_p99_us: f64,
}

/// Times `runtime.tick`, and the `prepare_next` after it, on each frame (after 20 warm-up
/// ticks and a reset), batch 1 on the calling thread; `None` when `frames` is empty.
pub fn tick_latency(runtime: &mut Runtime, frames: &[SensorFrame]) -> Option<TickLatency> {
    if frames.is_empty() {
        return None;
    }
    for f in frames.iter().take(20) {
        runtime.tick(Some(f));
        runtime.prepare_next();
    }
    runtime.reset();
    let (mut tick, mut period): (Vec<f64>, Vec<f64>) = frames
        .iter()
        .map(|f| {
            let t0 = std::time::Instant::now();
            std::hint::black_box(runtime.tick(Some(f)));
            let t1 = std::time::Instant::now();
            runtime.prepare_next();
            let t2 = std::time::Instant::now();
            ((t1 - t0).as_secs_f64() * 1e6, (t2 - t0).as_secs_f64() * 1e6)
        })
        .unzip();
    tick.sort_by(f64::total_cmp);
    period.sort_by(f64::total_cmp);
    let at = |t: &[f64], q: f64| t[((t.len() - 1) as f64 * q).round() as usize];
    Some(TickLatency {
        p50_us: at(&tick, 0.5),
        p99_us: at(&tick, 0.99),
        max_us: tick[tick.len() - 1],
        period_p50_us: at(&period, 0.5),
        period_p99_us: at(&period, 0.99),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RuntimeConfig;
    use locowm_adapter::Controller;
    use locowm_spec::{ACTIONS, DEFAULT_POSE, POLICY_OBS};

    /// Returns the newest command's vx as every action.
    struct Echo;
    impl Controller for Echo {
        fn obs_dim(&self) -> usize {
            POLICY_OBS
        }
        fn action_dim(&self) -> usize {
            ACTIONS
        }
        fn act(&mut self, obs: &[f32], _batch: usize, actions: &mut [f32]) {
            actions.fill(obs[15]);
        }
    }

    /// A scripted robot: drops the frames of `gaps`, ends its episode at `end`, and keeps
    /// what it was sent.
    struct Scripted {
        tick: usize,
        gaps: std::ops::Range<usize>,
        end: usize,
        sent: Vec<TickOutput>,
    }
    impl RobotIo for Scripted {
        fn read(&mut self) -> Option<SensorFrame> {
            (!self.gaps.contains(&self.tick)).then(|| SensorFrame {
                command: [0.5, 0.0, 0.0],
                gravity: Some([0.0, 0.0, -1.0]),
                q: DEFAULT_POSE,
                ..SensorFrame::default()
            })
        }
        fn write(&mut self, out: &TickOutput) -> bool {
            self.sent.push(*out);
            self.tick += 1;
            self.tick == self.end
        }
    }

    #[test]
    fn the_loop_holds_through_a_dropout_and_sends_every_output() {
        let mut rt = Runtime::new(Box::new(Echo), "echo".into(), RuntimeConfig::default());
        let mut robot = Scripted {
            tick: 0,
            gaps: 10..16,
            end: 30,
            sent: Vec::new(),
        };
        let report = run(&mut rt, &mut robot, 40, None);
        assert_eq!((report.ticks, report.episodes), (40, 1));
        // 6 missing frames: 3 reuse the last, 3 are held
        assert_eq!((report.faults.stale, report.faults.held()), (3, 3));
        assert_eq!(report.faults.to_string(), "Stale × 3");
        let held: Vec<_> = report.outputs.iter().filter_map(|o| o.fault).collect();
        assert_eq!(held, [Fault::Stale(4), Fault::Stale(5), Fault::Stale(6)]);
        assert_eq!(robot.sent, report.outputs, "the robot got every output");
        assert!(
            report.outputs[..13]
                .iter()
                .all(|o| o.fault.is_none() && o.action == [0.5; 16])
        );
        assert_eq!(report.outputs[16].fault, None, "recovered on the first frame back");
    }

    #[test]
    fn latency_needs_frames() {
        let mut rt = Runtime::new(Box::new(Echo), "echo".into(), RuntimeConfig::default());
        assert_eq!(tick_latency(&mut rt, &[]), None);
        let l = tick_latency(&mut rt, &[SensorFrame::default(); 30]).unwrap();
        assert!(l.p50_us <= l.p99_us && l.p99_us <= l.max_us);
    }
}
