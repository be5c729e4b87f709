//! The 50 Hz runtime: raw sensor frames in, joint targets out, through any committed
//! controller, with a watchdog that falls back to a damping-safe output within the tick.

use std::path::Path;

use locowm_adapter::checkpoint::{CheckpointError, Verify, load_controller_with};
use locowm_adapter::{Controller, Trace};
use locowm_nn::InferencePrecision;
use locowm_spec::{
    ACTIONS, ActionPath, COMMAND_RANGE_LOCOMOTION, CONTROL_DT, DEFAULT_POSE, LEG_FILTER_HZ, LEG_LOWER, LEG_UPPER,
    POLICY_OBS, WHEEL_FILTER_HZ, WHEEL_SPEED_LIMIT, lowpass_alpha,
};

use crate::{ObsBuilder, SensorFrame};

/// Why the watchdog holds the robot this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// A sensor value or the command is NaN or infinite.
    NonFiniteInput,
    /// No new valid sensor frame for more than [`RuntimeConfig::stale_ticks`] ticks, or none
    /// since the watchdog last held (the ticks since the last valid frame or the last reset;
    /// a rejected frame counts as a missing one).
    Stale(u32),
    /// The command is outside [`RuntimeConfig::command_range`].
    CommandOutOfRange,
    /// The controller produced a non-finite action.
    NonFiniteAction,
    /// The controller produced an action beyond [`RuntimeConfig::action_limit`] (finite, but
    /// larger than any the policy observed as its last action: it would pin the action filter
    /// at a joint limit for many ticks).
    ActionOutOfRange,
}

/// The runtime's limits.
#[derive(Clone, Debug, PartialEq)]
pub struct RuntimeConfig {
    /// Control period, s (the action filters' coefficients come from it).
    pub control_dt: f32,
    /// A frame may be missing for this many ticks (the last one is reused); one more is a fault.
    /// Only a valid frame ends a hold: a missing one never does.
    pub stale_ticks: u32,
    /// Accepted commands `[min, max]` per axis.
    pub command_range: [[f32; 2]; 3],
    /// The weights the networks read each tick: f32 (what training wrote, the default), IEEE
    /// half or 8-bit (less memory traffic; see docs/results.md for the action error they cost).
    pub precision: InferencePrecision,
    /// The largest |raw action| accepted; beyond it the tick is held
    /// ([`Fault::ActionOutOfRange`]). Default: the observation's clip of the last action, ±100.
    pub action_limit: f32,
    /// Precompute between ticks ([`Runtime::prepare_next`]) the part of the next tick that
    /// reads only what is known before its frame — the older history frames and the last
    /// action, 221 of the 262 observation values — so the tick itself computes only the part
    /// that depends on the new frame (the first layers split in two; `Controller::enable_priming`).
    /// The action is the unsplit one up to the rounding of the split sums. Off by default
    /// (bit for bit what the tables evaluated); controllers that do not split (WM-QP) ignore it.
    pub prime: bool,
}

impl Default for RuntimeConfig {
    /// 50 Hz, 3 stale ticks, the Stage-1 training command ranges.
    fn default() -> Self {
        Self {
            control_dt: CONTROL_DT,
            stale_ticks: 3,
            command_range: COMMAND_RANGE_LOCOMOTION,
            precision: InferencePrecision::F32,
            action_limit: locowm_spec::obs::LAST_ACTION_CLIP,
            prime: false,
        }
    }
}

/// One tick's output.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickOutput {
    /// Leg joint position targets, rad, inside the joint limits.
    pub leg_targets: [f32; 12],
    /// Wheel velocity targets, rad/s, inside the speed limit.
    pub wheel_velocity: [f32; 4],
    /// The raw action the controller chose (zeros while faulted).
    pub action: [f32; ACTIONS],
    /// Why the safe output was sent, if it was.
    pub fault: Option<Fault>,
}

impl TickOutput {
    /// The damping-safe output: legs hold q0 (the PD's damping brakes them), wheels brake to 0.
    pub fn safe(fault: Fault) -> Self {
        Self {
            leg_targets: DEFAULT_POSE[..12].try_into().expect("12 legs"),
            wheel_velocity: [0.0; 4],
            action: [0.0; ACTIONS],
            fault: Some(fault),
        }
    }
}

/// A frozen controller run tick by tick on raw sensor frames.
pub struct Runtime {
    controller: Box<dyn Controller + Send>,
    label: String,
    cfg: RuntimeConfig,
    obs: ObsBuilder,
    path: ActionPath,
    alpha: (f32, f32),
    last: Option<SensorFrame>,
    missing: u32,
    faulted: bool,
    action: [f32; ACTIONS],
    /// Whether the controller ran in the last tick (its trace is that tick's).
    acted: bool,
    /// Whether the last tick built an observation.
    observed: bool,
    /// Whether the controller splits its steps ([`RuntimeConfig::prime`]).
    priming: bool,
}

impl std::fmt::Debug for Runtime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runtime")
            .field("label", &self.label)
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

fn frame_is_finite(s: &SensorFrame) -> bool {
    s.command.iter().all(|v| v.is_finite())
        && s.ang_vel.iter().all(|v| v.is_finite())
        && s.gravity.is_none_or(|g| g.iter().all(|v| v.is_finite()))
        && (s.gravity.is_some() || s.orientation_xyzw.iter().all(|v| v.is_finite()))
        && s.q.iter().all(|v| v.is_finite())
        && s.qd.iter().all(|v| v.is_finite())
}

impl Runtime {
    /// Loads any committed method's checkpoint directory (Base, End-to-End, React, Recon,
    /// LocoWM, WM-QP) through the sha256-checked manifest.
    pub fn load(dir: &Path, cfg: RuntimeConfig) -> Result<Self, CheckpointError> {
        let c = load_controller_with(dir, Verify::Manifest, cfg.precision)?;
        Ok(Self::new(c.controller, c.label, cfg))
    }

    /// Runs `controller` (262 → 16).
    ///
    /// # Panics
    /// If the controller is not 262 → 16 wide.
    pub fn new(mut controller: Box<dyn Controller + Send>, label: String, cfg: RuntimeConfig) -> Self {
        assert_eq!(
            (controller.obs_dim(), controller.action_dim()),
            (POLICY_OBS, ACTIONS),
            "controller widths"
        );
        let alpha = (
            lowpass_alpha(LEG_FILTER_HZ, cfg.control_dt),
            lowpass_alpha(WHEEL_FILTER_HZ, cfg.control_dt),
        );
        let priming = cfg.prime && controller.enable_priming(&locowm_spec::obs::late_entries());
        Self {
            priming,
            controller,
            label,
            cfg,
            obs: ObsBuilder::new(),
            path: ActionPath::default(),
            alpha,
            last: None,
            missing: 0,
            faulted: false,
            action: [0.0; ACTIONS],
            acted: false,
            observed: false,
        }
    }

    /// The method's label.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// The controller's event counters (`Controller::counters`: WM-QP's solver outcomes, a
    /// primed controller's `prime_misses`).
    pub fn counters(&self) -> Vec<(&'static str, u64)> {
        self.controller.counters()
    }

    /// Whether ticks run primed ([`RuntimeConfig::prime`] and a controller that splits).
    pub fn priming(&self) -> bool {
        self.priming
    }

    /// Between ticks, after the output is sent: with [`RuntimeConfig::prime`], precomputes
    /// the next tick's part that reads only what is already known (nothing after a held tick
    /// or a reset, when the next frame starts over). Without it, does nothing. A tick that
    /// follows no `prepare_next`, or whose known values differ from the prepared ones,
    /// computes everything itself: skipping this call costs time, never correctness.
    pub fn prepare_next(&mut self) {
        if !(self.priming && self.observed && !self.faulted) {
            return;
        }
        if let Some(next) = self.obs.next_known() {
            self.controller.prime(next.as_slice());
        }
    }

    /// Starts a new episode: histories, filters, the last action and any state the controller
    /// carries (WM-QP's) from scratch.
    pub fn reset(&mut self) {
        self.obs.reset();
        self.path = ActionPath::default();
        self.controller.reset();
        self.last = None;
        self.missing = 0;
        self.faulted = false;
        self.action = [0.0; ACTIONS];
        self.acted = false;
        self.observed = false;
    }

    /// The last tick's base action, forecast and correction when the controller has parts
    /// (React, Recon, LocoWM, WM-QP) and acted that tick: not when the watchdog held it on
    /// the input, but on an action fault, to show which part went wrong.
    pub fn trace(&self) -> Option<Trace<'_>> {
        if self.acted { self.controller.trace(0) } else { None }
    }

    /// The last observation built (for the flight recorder).
    pub fn observation(&self) -> &[f32] {
        self.obs.observation()
    }

    /// Whether the last tick built an observation (not when the watchdog held it on the input).
    pub fn observed(&self) -> bool {
        self.observed
    }

    /// The flight record of the tick just run: `frame` (what arrived, if anything) and `out`
    /// (what the tick returned) with this runtime's observation and the controller's parts.
    /// Allocation-free.
    pub fn record(&self, tick: u64, frame: Option<SensorFrame>, out: TickOutput) -> crate::TickRecord {
        let mut observation = [0.0f32; POLICY_OBS];
        observation.copy_from_slice(self.observation());
        crate::TickRecord {
            tick,
            frame,
            fresh: frame.is_some(),
            observed: self.observed,
            observation,
            out,
            parts: self.trace().as_ref().and_then(crate::TickParts::from_trace),
        }
    }

    /// One control tick: `frame` is this tick's sensor message, `None` when none arrived.
    pub fn tick(&mut self, frame: Option<&SensorFrame>) -> TickOutput {
        let rejected = match frame {
            Some(f) if !frame_is_finite(f) => Some(Fault::NonFiniteInput),
            Some(f)
                if (0..3).any(|k| {
                    !(self.cfg.command_range[k][0]..=self.cfg.command_range[k][1]).contains(&f.command[k])
                }) =>
            {
                Some(Fault::CommandOutOfRange)
            }
            _ => None,
        };
        let fault = match (frame, rejected) {
            (Some(f), None) => {
                self.last = Some(*f);
                self.missing = 0;
                None
            }
            (_, Some(r)) => {
                // a rejected frame is no frame for the staleness count
                self.missing = self.missing.saturating_add(1);
                Some(r)
            }
            (None, None) => {
                self.missing = self.missing.saturating_add(1);
                if self.missing > self.cfg.stale_ticks || self.last.is_none() || self.faulted {
                    Some(Fault::Stale(self.missing))
                } else {
                    None
                }
            }
        };
        self.acted = false;
        self.observed = false;
        if let Some(f) = fault {
            return self.hold(f);
        }
        if self.faulted {
            // back from a fault: start over, as at an episode's start
            let last = self.last;
            self.reset();
            self.last = last;
        }
        let frame = self.last.expect("checked above");
        let obs = self.obs.push(&frame);
        self.observed = true;
        let mut a = [0.0f32; ACTIONS];
        if self.priming {
            self.controller.act_primed(obs, &mut a);
        } else {
            self.controller.act(obs, 1, &mut a);
        }
        self.acted = true;
        if !a.iter().all(|v| v.is_finite()) {
            return self.hold(Fault::NonFiniteAction);
        }
        if a.iter().any(|v| v.abs() > self.cfg.action_limit) {
            return self.hold(Fault::ActionOutOfRange);
        }
        self.obs.set_last_action(&a);
        self.action = a;
        let t = self.path.step(&a, self.alpha.0, self.alpha.1);
        TickOutput {
            leg_targets: std::array::from_fn(|k| t[k].clamp(LEG_LOWER[k], LEG_UPPER[k])),
            wheel_velocity: std::array::from_fn(|k| t[12 + k].clamp(-WHEEL_SPEED_LIMIT, WHEEL_SPEED_LIMIT)),
            action: a,
            fault: None,
        }
    }

    fn hold(&mut self, fault: Fault) -> TickOutput {
        self.faulted = true;
        TickOutput::safe(fault)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Returns a fixed action.
    struct Fixed(f32);

    impl Controller for Fixed {
        fn obs_dim(&self) -> usize {
            POLICY_OBS
        }
        fn action_dim(&self) -> usize {
            ACTIONS
        }
        fn act(&mut self, _obs: &[f32], _batch: usize, actions: &mut [f32]) {
            actions.fill(self.0);
        }
    }

    fn frame() -> SensorFrame {
        SensorFrame {
            command: [0.5, 0.0, 0.0],
            gravity: Some([0.0, 0.0, -1.0]),
            q: DEFAULT_POSE,
            ..SensorFrame::default()
        }
    }

    fn runtime(a: f32) -> Runtime {
        Runtime::new(Box::new(Fixed(a)), "fixed".into(), RuntimeConfig::default())
    }

    #[test]
    fn a_valid_tick_runs_the_simulators_action_path() {
        let mut r = runtime(0.4);
        let out = r.tick(Some(&frame()));
        assert_eq!(out.fault, None);
        let mut path = ActionPath::default();
        let (al, aw) = (lowpass_alpha(LEG_FILTER_HZ, 0.02), lowpass_alpha(WHEEL_FILTER_HZ, 0.02));
        let t = path.step(&[0.4; ACTIONS], al, aw);
        assert_eq!(out.leg_targets[..], t[..12]);
        assert_eq!(out.wheel_velocity[..], t[12..]);
        // the observation's last-action term is the action just sent
        r.tick(Some(&frame()));
        assert_eq!(r.observation()[246..], [0.4; 16]);
    }

    /// Holds with `fault` on `bad`, keeps holding on missing frames, then recovers on the
    /// next valid frame with the histories and filters started over.
    fn holds_then_recovers(bad: Option<SensorFrame>, make: fn() -> Runtime, fault: Fault) {
        let mut r = make();
        for _ in 0..5 {
            assert_eq!(r.tick(Some(&frame())).fault, None);
        }
        let out = r.tick(bad.as_ref());
        assert_eq!(out, TickOutput::safe(fault), "held within the tick");
        assert_eq!(out.leg_targets[..], DEFAULT_POSE[..12], "legs hold q0");
        assert_eq!(out.wheel_velocity, [0.0; 4], "wheels brake");
        assert!(r.trace().is_none());
        // a missing frame is not valid input: the hold goes on
        assert!(matches!(r.tick(None).fault, Some(Fault::Stale(_))));
        let out = r.tick(Some(&frame()));
        assert_eq!(out.fault, None, "recovers on valid input");
        // … as at an episode's start: the fresh runtime's first tick and observation, bit for bit
        let mut fresh = make();
        assert_eq!(out, fresh.tick(Some(&frame())));
        assert_eq!(r.observation(), fresh.observation(), "histories restarted");
    }

    #[test]
    fn a_non_finite_input_holds_and_recovers() {
        for k in 0..6 {
            let mut bad = frame();
            match k {
                0 => bad.qd[3] = f32::NAN,
                1 => bad.q[14] = f32::INFINITY,
                2 => bad.ang_vel[1] = f32::NEG_INFINITY,
                3 => bad.gravity = Some([0.0, f32::NAN, -1.0]),
                4 => bad.command[2] = f32::NAN,
                _ => {
                    bad.gravity = None;
                    bad.orientation_xyzw = [0.0, 0.0, f32::NAN, 1.0];
                }
            }
            holds_then_recovers(Some(bad), || runtime(0.4), Fault::NonFiniteInput);
        }
    }

    #[test]
    fn an_out_of_range_command_holds_and_recovers() {
        let [[lo, hi], _, [wlo, _]] = RuntimeConfig::default().command_range;
        for (axis, v) in [(0, hi + 0.01), (0, lo - 0.01), (2, wlo - 0.01), (0, 3.0)] {
            let mut bad = frame();
            bad.command[axis] = v;
            holds_then_recovers(Some(bad), || runtime(0.4), Fault::CommandOutOfRange);
        }
        // the range's ends are accepted
        let mut r = runtime(0.4);
        let mut edge = frame();
        edge.command[0] = hi;
        assert_eq!(r.tick(Some(&edge)).fault, None);
    }

    #[test]
    fn a_stale_sensor_holds_after_three_ticks_and_recovers() {
        let mut r = runtime(0.4);
        assert_eq!(r.tick(None).fault, Some(Fault::Stale(1)), "no frame yet");
        assert_eq!(r.tick(Some(&frame())).fault, None);
        // up to 3 missing frames reuse the last one; the 4th is a fault
        for _ in 0..3 {
            assert_eq!(r.tick(None).fault, None);
        }
        assert_eq!(r.tick(None).fault, Some(Fault::Stale(4)));
        assert_eq!(r.tick(None).fault, Some(Fault::Stale(5)));
        let out = r.tick(Some(&frame()));
        assert_eq!(out.fault, None, "recovers on valid input");
        let mut fresh = runtime(0.4);
        assert_eq!(out, fresh.tick(Some(&frame())), "as at an episode's start");
        assert_eq!(r.observation(), fresh.observation(), "histories restarted");
    }

    /// A rejected frame is no frame: after a run of them a missing frame does not "recover"
    /// onto the last valid one, however old it is.
    #[test]
    fn rejected_frames_count_towards_staleness() {
        let mut r = runtime(0.4);
        assert_eq!(r.tick(Some(&frame())).fault, None);
        let mut bad = frame();
        bad.q[0] = f32::NAN;
        for _ in 0..10 {
            assert_eq!(r.tick(Some(&bad)).fault, Some(Fault::NonFiniteInput));
        }
        assert_eq!(r.tick(None).fault, Some(Fault::Stale(11)));
        // one rejected frame between valid ones, then missing ones: still held until valid input
        let mut r = runtime(0.4);
        r.tick(Some(&frame()));
        r.tick(Some(&bad));
        assert_eq!(r.tick(None).fault, Some(Fault::Stale(2)));
        assert_eq!(r.tick(Some(&frame())).fault, None);
    }

    #[test]
    fn a_non_finite_action_holds_and_recovers() {
        let bad = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        struct Switch(std::sync::Arc<std::sync::atomic::AtomicBool>);
        impl Controller for Switch {
            fn obs_dim(&self) -> usize {
                POLICY_OBS
            }
            fn action_dim(&self) -> usize {
                ACTIONS
            }
            fn act(&mut self, _obs: &[f32], _batch: usize, actions: &mut [f32]) {
                let nan = self.0.load(std::sync::atomic::Ordering::Relaxed);
                actions.fill(if nan { f32::NAN } else { 0.4 });
            }
        }
        let mut r = Runtime::new(Box::new(Switch(bad.clone())), "switch".into(), RuntimeConfig::default());
        for _ in 0..5 {
            assert_eq!(r.tick(Some(&frame())).fault, None);
        }
        bad.store(true, std::sync::atomic::Ordering::Relaxed);
        assert_eq!(r.tick(Some(&frame())), TickOutput::safe(Fault::NonFiniteAction));
        assert_eq!(r.tick(Some(&frame())).fault, Some(Fault::NonFiniteAction));
        assert!(
            matches!(r.tick(None).fault, Some(Fault::Stale(_))),
            "a missing frame does not recover"
        );
        bad.store(false, std::sync::atomic::Ordering::Relaxed);
        let out = r.tick(Some(&frame()));
        let mut fresh = runtime(0.4);
        assert_eq!(out, fresh.tick(Some(&frame())), "recovers as at an episode's start");
        assert_eq!(r.observation(), fresh.observation(), "histories restarted");
    }

    /// A finite but huge action is held and does not reach (or poison) the action filter.
    #[test]
    fn an_out_of_range_action_holds() {
        for huge in [100.5f32, -1e30, f32::MAX] {
            let mut r = Runtime::new(Box::new(Fixed(huge)), "huge".into(), RuntimeConfig::default());
            assert_eq!(
                r.tick(Some(&frame())),
                TickOutput::safe(Fault::ActionOutOfRange),
                "{huge}"
            );
        }
        let mut edge = Runtime::new(Box::new(Fixed(100.0)), "edge".into(), RuntimeConfig::default());
        assert_eq!(edge.tick(Some(&frame())).fault, None, "the limit itself is accepted");
    }

    /// Counts resets.
    struct Counting(std::sync::Arc<std::sync::atomic::AtomicUsize>);
    impl Controller for Counting {
        fn obs_dim(&self) -> usize {
            POLICY_OBS
        }
        fn action_dim(&self) -> usize {
            ACTIONS
        }
        fn act(&mut self, _obs: &[f32], _batch: usize, actions: &mut [f32]) {
            actions.fill(0.1);
        }
        fn reset(&mut self) {
            self.0.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        }
    }

    #[test]
    fn a_reset_and_a_recovery_reset_the_controllers_state() {
        let n = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let mut r = Runtime::new(Box::new(Counting(n.clone())), "c".into(), RuntimeConfig::default());
        r.tick(Some(&frame()));
        r.reset();
        assert_eq!(n.load(std::sync::atomic::Ordering::Relaxed), 1);
        let mut bad = frame();
        bad.command[0] = 9.0;
        r.tick(Some(&bad));
        r.tick(Some(&frame()));
        assert_eq!(n.load(std::sync::atomic::Ordering::Relaxed), 2, "recovery starts over");
    }

    /// Property-style: random and adversarial frames (NaN, ±∞, huge, out-of-range commands,
    /// missing frames) against controllers whose actions are random, huge, alternating or
    /// non-finite; no output ever leaves the joint position and wheel-speed limits, every
    /// output is finite, and a held tick is exactly the safe output.
    #[test]
    fn outputs_stay_inside_the_limits_under_random_and_adversarial_input() {
        use locowm_nn::{Rng, RngExt, SeedableRng};
        /// Actions drawn from `rng` with a mix of magnitudes and non-finite values.
        struct Wild(Rng);
        impl Controller for Wild {
            fn obs_dim(&self) -> usize {
                POLICY_OBS
            }
            fn action_dim(&self) -> usize {
                ACTIONS
            }
            fn act(&mut self, _obs: &[f32], _batch: usize, actions: &mut [f32]) {
                let mode: u32 = self.0.random_range(0..6);
                for a in actions.iter_mut() {
                    *a = match mode {
                        0 => self.0.random_range(-3.0..3.0),
                        1 => self.0.random_range(-1e6..1e6),
                        2 => {
                            if self.0.random_bool(0.5) {
                                f32::MAX
                            } else {
                                f32::MIN
                            }
                        }
                        3 => [f32::NAN, f32::INFINITY, 1e30, -1e30][self.0.random_range(0..4)],
                        _ => self.0.random_range(-50.0..50.0),
                    };
                }
            }
        }
        let special = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e30, -1e30, 0.0];
        let mut rng = Rng::seed_from_u64(20);
        let mut held = 0usize;
        for trial in 0..20u64 {
            let mut r = Runtime::new(
                Box::new(Wild(Rng::seed_from_u64(100 + trial))),
                "wild".into(),
                RuntimeConfig::default(),
            );
            for _ in 0..300 {
                let roll: f32 = rng.random();
                let f = if roll < 0.1 {
                    None
                } else {
                    let mut f = frame();
                    f.command = [rng.random_range(-3.0..3.0), 0.0, rng.random_range(-1.5..1.5)];
                    for v in f.q.iter_mut().chain(f.qd.iter_mut()).chain(f.ang_vel.iter_mut()) {
                        *v = rng.random_range(-40.0..40.0);
                    }
                    if roll < 0.3 {
                        let k = rng.random_range(0..16);
                        f.q[k] = special[rng.random_range(0..special.len())];
                    }
                    if roll > 0.9 {
                        f.gravity = None;
                        f.orientation_xyzw = std::array::from_fn(|_| rng.random_range(-2.0..2.0));
                    }
                    Some(f)
                };
                let out = r.tick(f.as_ref());
                for k in 0..12 {
                    assert!(
                        (LEG_LOWER[k]..=LEG_UPPER[k]).contains(&out.leg_targets[k]),
                        "trial {trial}: joint {k}: {}",
                        out.leg_targets[k]
                    );
                }
                assert!(
                    out.wheel_velocity.iter().all(|w| w.abs() <= WHEEL_SPEED_LIMIT),
                    "{out:?}"
                );
                assert!(out.action.iter().all(|a| a.abs() <= 100.0), "{out:?}");
                if let Some(fault) = out.fault {
                    held += 1;
                    assert_eq!(out, TickOutput::safe(fault));
                }
            }
        }
        assert!(
            held > 500,
            "the adversarial inputs reached the watchdog: {held} held ticks"
        );
    }
}
