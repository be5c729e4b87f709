//! locowm-deploy: running a frozen controller at 50 Hz.
//!
//! It owns what inference on the robot needs and nothing else: loading frozen weights and
//! one allocation-free, single-threaded forward per control tick ([`FrozenPolicy`]), and the
//! observation builder from raw sensor frames ([`ObsBuilder`]) on locowm-spec's one
//! definition of the layout. It depends on locowm-nn and locowm-spec (the layering allows
//! locowm-wm and locowm-adapter for the composed controller) — never on the simulator, PPO or
//! evaluation. [`Runtime`] runs any committed controller tick by tick with the simulator's
//! action path (locowm-spec's `ActionPath`), clamps to the joint and wheel-speed limits, and a
//! watchdog ([`Fault`]), and [`Recorder`], the flight recorder (MCAP from a background thread).
//! [`RobotIo`] is what a robot (or the simulator standing in for one) exchanges with the
//! runtime, and [`io::run`] the loop between them.
#![warn(missing_docs)]

use std::path::Path;

use locowm_nn::{Mlp, MlpWorkspace, NnError};

pub mod io;
pub mod recorder;
pub mod runtime;
pub use io::{FaultCounts, RobotIo, RunReport};
pub use recorder::{Recorder, TickParts, TickRecord};
pub use runtime::{Fault, Runtime, RuntimeConfig, TickOutput};

/// A frozen actor network evaluated one observation at a time.
#[derive(Clone, Debug)]
pub struct FrozenPolicy {
    net: Mlp,
    ws: MlpWorkspace,
}

impl FrozenPolicy {
    /// Loads a bare-network safetensors file (see `locowm_nn::Mlp::save`).
    pub fn load(path: &Path) -> Result<Self, NnError> {
        Ok(Self::new(Mlp::load(path)?))
    }

    /// Wraps a network.
    pub fn new(net: Mlp) -> Self {
        Self {
            ws: net.workspace(1),
            net,
        }
    }

    /// One control tick: the action for `obs`. Allocation-free.
    ///
    /// # Panics
    /// If `obs` has the wrong width.
    pub fn act(&mut self, obs: &[f32]) -> &[f32] {
        self.net.forward_one(obs, &mut self.ws)
    }
}

/// One tick's raw sensor readings, as a robot reports them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensorFrame {
    /// The velocity command (vx, vy, ωz).
    pub command: [f32; 3],
    /// IMU angular velocity, body frame, rad/s.
    pub ang_vel: [f32; 3],
    /// Projected gravity, body frame (a unit vector), when the IMU reports it …
    pub gravity: Option<[f32; 3]>,
    /// … else the IMU orientation quaternion `[x, y, z, w]` (world from body).
    pub orientation_xyzw: [f32; 4],
    /// Joint positions, rad, in `locowm_spec::JOINTS` order (absolute).
    pub q: [f32; 16],
    /// Joint velocities, rad/s.
    pub qd: [f32; 16],
}

/// Projected gravity in the body frame from an orientation quaternion `[x, y, z, w]`:
/// `R⁻¹ (0, 0, −1)`.
pub fn projected_gravity(q: [f32; 4]) -> [f32; 3] {
    let [x, y, z, w] = q;
    [
        -2.0 * (x * z - w * y),
        -2.0 * (y * z + w * x),
        -(1.0 - 2.0 * (x * x + y * y)),
    ]
}

/// Builds the 262-wide policy observation from raw sensor frames, tick by tick, through
/// locowm-spec's `PolicyObs` — the simulator's own definition of the layout, scales and
/// clips, so the two cannot drift apart. It keeps the histories and the last action.
#[derive(Clone, Debug, Default)]
pub struct ObsBuilder {
    obs: locowm_spec::obs::PolicyObs,
    last_action: [f32; 16],
    started: bool,
}

impl ObsBuilder {
    /// A builder whose next frame starts an episode (every history frame becomes it).
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts over: the next frame fills every history frame, the last action is zero.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Records the raw action sent this tick (the next observation's last-action term).
    pub fn set_last_action(&mut self, a: &[f32; 16]) {
        self.last_action = *a;
    }

    /// The observation after the last push.
    pub fn observation(&self) -> &[f32] {
        self.obs.as_slice()
    }

    /// The next observation as far as it is known before its frame (`PolicyObs::next_known`:
    /// the histories shifted, the last action set), or `None` when the next push starts an
    /// episode (every history frame becomes the frame, so nothing is known).
    pub fn next_known(&self) -> Option<locowm_spec::obs::PolicyObs> {
        self.started.then(|| self.obs.next_known(&self.last_action))
    }

    /// Pushes one frame and returns the observation. Allocation-free.
    pub fn push(&mut self, s: &SensorFrame) -> &[f32] {
        let r = locowm_spec::obs::Readings {
            command: s.command,
            ang_vel: s.ang_vel,
            gravity: s.gravity.unwrap_or_else(|| projected_gravity(s.orientation_xyzw)),
            joint_pos_rel: locowm_spec::obs::joint_pos_rel(&s.q, &locowm_spec::DEFAULT_POSE),
            joint_vel: s.qd,
            last_action: self.last_action,
        };
        self.obs.push(&r, !self.started, None);
        self.started = true;
        self.obs.as_slice()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use locowm_nn::{MlpConfig, Rng, SeedableRng};

    #[test]
    fn projected_gravity_by_hand() {
        assert_eq!(projected_gravity([0.0, 0.0, 0.0, 1.0]), [0.0, 0.0, -1.0]);
        // pitched nose-down by 0.3 rad about +y: gravity reads (sin 0.3, 0, −cos 0.3)
        let (s, c) = (0.15f32.sin(), 0.15f32.cos());
        let g = projected_gravity([0.0, s, 0.0, c]);
        assert!(
            (g[0] - 0.3f32.sin()).abs() < 1e-6 && g[1].abs() < 1e-7 && (g[2] + 0.3f32.cos()).abs() < 1e-6,
            "{g:?}"
        );
    }

    #[test]
    fn the_first_frame_fills_the_histories() {
        let mut b = ObsBuilder::new();
        let f = SensorFrame {
            command: [0.5, 0.0, 0.1],
            ang_vel: [0.4, 0.0, 0.0],
            gravity: Some([0.0, 0.0, -1.0]),
            q: locowm_spec::DEFAULT_POSE,
            ..SensorFrame::default()
        };
        let o = b.push(&f).to_vec();
        assert_eq!(o.len(), 262);
        for k in 0..6 {
            assert_eq!(o[3 * k], 0.5, "command frame {k}");
            assert_eq!(o[18 + 3 * k], 0.1, "angular velocity × 0.25, frame {k}");
        }
        b.set_last_action(&[0.25; 16]);
        let f2 = SensorFrame {
            ang_vel: [0.8, 0.0, 0.0],
            ..f
        };
        let o = b.push(&f2).to_vec();
        assert_eq!((o[18], o[18 + 15]), (0.1, 0.2), "oldest stays, newest enters");
        assert_eq!(o[246..262], [0.25; 16]);
    }

    #[test]
    fn a_saved_policy_acts_the_same_after_loading() {
        let net = Mlp::new(&MlpConfig::new(&[5, 7, 2]), &mut Rng::seed_from_u64(3));
        let p = std::env::temp_dir().join(format!("locowm-deploy-{}.safetensors", std::process::id()));
        net.save(&p).unwrap();
        let mut a = FrozenPolicy::new(net);
        let mut b = FrozenPolicy::load(&p).unwrap();
        let obs = [0.1, -0.2, 0.3, 0.0, 1.0];
        assert_eq!(a.act(&obs), b.act(&obs));
        assert!(FrozenPolicy::load(Path::new("/nonexistent.safetensors")).is_err());
    }
}
