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
    /// No new sensor frame for more than [`RuntimeConfig::stale_ticks`] ticks (the count so far).
    Stale(u32),
    /// The command is outside [`RuntimeConfig::command_range`].
    CommandOutOfRange,
    /// The controller produced a non-finite action.
    NonFiniteAction,
}

/// The runtime's limits.
#[derive(Clone, Debug, PartialEq)]
pub struct RuntimeConfig {
    /// Control period, s (the action filters' coefficients come from it).
    pub control_dt: f32,
    /// A frame may be missing for this many ticks (the last one is reused); one more is a fault.
    pub stale_ticks: u32,
    /// Accepted commands `[min, max]` per axis.
    pub command_range: [[f32; 2]; 3],
    /// The weights the networks read each tick: f32 (what training wrote, the default) or
    /// IEEE half (half the memory traffic; see docs/results.md for the action error it costs).
    pub precision: InferencePrecision,
}

impl Default for RuntimeConfig {
    /// 50 Hz, 3 stale ticks, the Stage-1 training command ranges.
    fn default() -> Self {
        Self {
            control_dt: CONTROL_DT,
            stale_ticks: 3,
            command_range: COMMAND_RANGE_LOCOMOTION,
            precision: InferencePrecision::F32,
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
    pub fn new(controller: Box<dyn Controller + Send>, label: String, cfg: RuntimeConfig) -> Self {
        assert_eq!(
            (controller.obs_dim(), controller.action_dim()),
            (POLICY_OBS, ACTIONS),
            "controller widths"
        );
        let alpha = (
            lowpass_alpha(LEG_FILTER_HZ, cfg.control_dt),
            lowpass_alpha(WHEEL_FILTER_HZ, cfg.control_dt),
        );
        Self {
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
        }
    }

    /// The method's label.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Starts a new episode: histories, filters and the last action from scratch.
    pub fn reset(&mut self) {
        self.obs.reset();
        self.path = ActionPath::default();
        self.last = None;
        self.missing = 0;
        self.faulted = false;
        self.action = [0.0; ACTIONS];
        self.acted = false;
    }

    /// The last tick's base action, forecast and correction when the controller has parts
    /// (React, Recon, LocoWM, WM-QP) and acted that tick (not when the watchdog held it).
    pub fn trace(&self) -> Option<Trace<'_>> {
        if self.acted { self.controller.trace(0) } else { None }
    }

    /// The last observation built (for the flight recorder).
    pub fn observation(&self) -> &[f32] {
        self.obs.observation()
    }

    /// One control tick: `frame` is this tick's sensor message, `None` when none arrived.
    pub fn tick(&mut self, frame: Option<&SensorFrame>) -> TickOutput {
        let fault = match frame {
            Some(f) if !frame_is_finite(f) => Some(Fault::NonFiniteInput),
            Some(f)
                if (0..3).any(|k| {
                    !(self.cfg.command_range[k][0]..=self.cfg.command_range[k][1]).contains(&f.command[k])
                }) =>
            {
                Some(Fault::CommandOutOfRange)
            }
            Some(f) => {
                self.last = Some(*f);
                self.missing = 0;
                None
            }
            None => {
                self.missing += 1;
                if self.missing > self.cfg.stale_ticks || self.last.is_none() {
                    Some(Fault::Stale(self.missing))
                } else {
                    None
                }
            }
        };
        self.acted = false;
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
        let mut a = [0.0f32; ACTIONS];
        self.controller.act(obs, 1, &mut a);
        self.acted = true;
        if !a.iter().all(|v| v.is_finite()) {
            return self.hold(Fault::NonFiniteAction);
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

    #[test]
    fn the_watchdog_holds_within_the_tick_and_recovers() {
        let mut r = runtime(0.4);
        assert_eq!(r.tick(None).fault, Some(Fault::Stale(1)), "no frame yet");
        assert_eq!(r.tick(Some(&frame())).fault, None);
        let mut bad = frame();
        bad.qd[3] = f32::NAN;
        let out = r.tick(Some(&bad));
        assert_eq!(out, TickOutput::safe(Fault::NonFiniteInput));
        assert_eq!(out.leg_targets[..], DEFAULT_POSE[..12]);
        assert_eq!(r.tick(Some(&frame())).fault, None, "recovers on valid input");
        // up to 3 missing frames reuse the last one; the 4th is a fault
        for _ in 0..3 {
            assert_eq!(r.tick(None).fault, None);
        }
        assert_eq!(r.tick(None).fault, Some(Fault::Stale(4)));
        assert_eq!(r.tick(Some(&frame())).fault, None);
        let mut fast = frame();
        fast.command[0] = 3.0;
        assert_eq!(r.tick(Some(&fast)).fault, Some(Fault::CommandOutOfRange));
        fast.command[0] = f32::INFINITY;
        assert_eq!(r.tick(Some(&fast)).fault, Some(Fault::NonFiniteInput));
        let mut nan_ctl = runtime(f32::NAN);
        assert_eq!(nan_ctl.tick(Some(&frame())).fault, Some(Fault::NonFiniteAction));
    }

    #[test]
    fn outputs_stay_inside_the_joint_and_speed_limits() {
        for a in [1e6f32, -1e6, 37.0, -0.7] {
            let mut r = runtime(a);
            for _ in 0..50 {
                let out = r.tick(Some(&frame()));
                for k in 0..12 {
                    assert!(
                        (LEG_LOWER[k]..=LEG_UPPER[k]).contains(&out.leg_targets[k]),
                        "{a}: joint {k}"
                    );
                }
                assert!(out.wheel_velocity.iter().all(|w| w.abs() <= WHEEL_SPEED_LIMIT), "{a}");
            }
        }
    }
}
