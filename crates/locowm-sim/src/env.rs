//! The Go2-W environment: one robot per rapier world, stepped in parallel with automatic
//! reset. Observations, rewards and terminations follow locowm-reference-facts §3, §6, §8.
//!
//! One control step (reference §0): process the raw action once (low-pass filter, targets),
//! then `decimation` × (delay line → motors → physics step); then terminations, rewards,
//! resets of finished environments, command updates, pushes, and finally observations.

use rand::{Rng, SeedableRng};
use rapier3d::prelude::*;
use rayon::prelude::*;

use crate::SimError;
use crate::commands::{CommandProfile, CommandSampler};
use crate::config::{EnvConfig, Task, TerrainChoice};
use crate::rewards::{RewardInputs, RewardTerm};
use crate::terrain::{HeightMap, TerrainGrid};
use crate::world::{Actuation, Ground, PhysicalVariation, PhysicsConfig, RobotModel, World, WorldState};

type EnvRng = rand_pcg::Pcg64Mcg;

use locowm_spec::obs::{self as spec_obs, PolicyObs, Readings};
pub use locowm_spec::{
    ACTIONS, CRITIC_OBS_LOCOMOTION, CRITIC_OBS_TRANSPORT, HISTORY, POLICY_OBS, SCAN_POINTS, SUBSTATE as WM_TARGET,
};
use locowm_spec::{LEG_FILTER_HZ, WHEEL_FILTER_HZ};

const IDEAL_GRAVITY_HZ: f32 = 1.0;
pub use locowm_spec::{IDEAL_GRAVITY_DEAD_BAND, IDEAL_GRAVITY_GAIN};
const G: f32 = 9.81;

pub use locowm_spec::lowpass_alpha;

/// A frame-history buffer: `HISTORY` frames of `dim` values, oldest first.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct History {
    dim: usize,
    data: Vec<f32>,
}

impl History {
    fn new(dim: usize) -> Self {
        Self {
            dim,
            data: vec![0.0; dim * HISTORY],
        }
    }
    fn push(&mut self, frame: &[f32], fill: bool) {
        if fill {
            for chunk in self.data.chunks_exact_mut(self.dim) {
                chunk.copy_from_slice(frame);
            }
        } else {
            self.data.copy_within(self.dim.., 0);
            let n = self.data.len();
            self.data[n - self.dim..].copy_from_slice(frame);
        }
    }
}

fn sanitize(x: f32, clip: f32) -> f32 {
    if x.is_nan() { 0.0 } else { x.clamp(-clip, clip) }
}

fn rotate_inv(q: Rotation, v: Vector) -> [f32; 3] {
    (q.inverse() * v).to_array()
}

/// Terrain shared by every environment.
#[derive(Debug)]
struct TerrainSetup {
    map: HeightMap,
    ground: Ground,
    grid: TerrainGrid,
}

/// Where an environment spawns and its terrain-curriculum state.
#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
struct Origin {
    row: usize,
    col: usize,
    x: f32,
    y: f32,
    z: f32,
}

/// A scripted push on the base: a horizontal force of `force_n` newtons held for
/// `duration_s` from `start_s` seconds after the episode start, in direction `direction_deg`
/// measured from the robot's heading at the time (0° forward, 90° to its left).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PushEvent {
    /// Start, s after reset.
    pub start_s: f32,
    /// Duration, s.
    pub duration_s: f32,
    /// Force magnitude, N.
    pub force_n: f32,
    /// Direction relative to the heading, degrees.
    pub direction_deg: f32,
}

/// One finished episode's per-term reward sums.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FinishedEpisode {
    /// Environment index.
    pub env: usize,
    /// Control steps in the episode.
    pub length: u32,
    /// Sum of each [`RewardTerm::ALL`] term over the episode (× weight × dt).
    pub term_sums: [f32; RewardTerm::ALL.len()],
}

/// The curriculum state averaged over a vector environment's robots
/// ([`Go2wVecEnv::curriculum`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CurriculumState {
    /// Mean command level of (vx, vy, ωz), each in `[0.1, 1]` (1 for an axis without one).
    pub command_level: [f32; 3],
    /// Mean terrain row, `0..terrain_rows`.
    pub terrain_row: f32,
    /// Rows of the terrain grid.
    pub terrain_rows: usize,
}

/// Typed per-step information.
#[derive(Clone, Debug, Default)]
pub struct StepInfo {
    /// `num_envs × 9` world-model targets read after the step (for an environment reset in
    /// this step, its new episode's first state).
    pub wm_target: Vec<f32>,
    /// Episodes that ended in this step.
    pub finished: Vec<FinishedEpisode>,
    /// Environments reset this step because their state went non-finite.
    pub nonfinite_resets: u64,
    /// Non-finite resets since construction.
    pub nonfinite_total: u64,
    /// Applied joint torques, `num_envs × 16`.
    pub torques: Vec<f32>,
    /// Per env: the payload tipped this step (false without a payload).
    pub payload_tipped: Vec<bool>,
    /// Per env: the payload dropped below the base this step (false without a payload).
    pub payload_dropped: Vec<bool>,
}

/// Per-environment state.
#[derive(Debug)]
struct Env {
    world: World,
    rng: EnvRng,
    origin: Origin,
    step: u32,
    episode_steps: u32,
    filtered: locowm_spec::ActionPath,
    action: [f32; 16],
    prev_action: [f32; 16],
    delay: usize,
    target_line: [[f32; 16]; 4],
    applied: [f32; 16],
    command: [f32; 3],
    sampled_command: [f32; 3],
    next_resample: u32,
    sampler: CommandSampler,
    profile: Option<CommandProfile>,
    push: Option<PushEvent>,
    payload_flags: (bool, bool),
    wrench: (Vector, Vector),
    next_push: u32,
    ideal_acc: [f32; 2],
    lin_acc_w: Vector,
    joint_acc: [f32; 16],
    torques: [f32; 16],
    term_sums: [f32; RewardTerm::ALL.len()],
    // observation histories: policy (noisy) and critic (clean)
    /// The policy observation (with training noise) and its clean copy, the critic's first
    /// [`POLICY_OBS`] values: locowm-spec's one definition of the layout.
    pobs: PolicyObs,
    cobs: PolicyObs,
    /// The readings the last observation was built from.
    readings: Readings,
    h_acc: History,
    h_ideal: History,
    obs: Vec<f32>,
    critic: Vec<f32>,
    wm_target: [f32; 9],
    reward: f32,
    terminated: bool,
    truncated: bool,
    finished: Option<FinishedEpisode>,
    nonfinite: bool,
    /// Base or hip touched the ground in the last step (> 1 N), whatever the task.
    fell: bool,
    /// Startup physical variation (nominal when startup randomisation is off).
    physical: PhysicalVariation,
}

/// Plain-array kinematics of one environment's base, for evaluation and logging.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseKinematics {
    /// Base origin, world frame, m.
    pub position: [f32; 3],
    /// Base orientation quaternion `[x, y, z, w]`.
    pub orientation_xyzw: [f32; 4],
    /// COM linear velocity, world frame, m/s.
    pub linear_velocity: [f32; 3],
    /// Angular velocity, world frame, rad/s.
    pub angular_velocity: [f32; 3],
    /// COM linear acceleration over the last physics step, world frame, m/s² (no gravity term).
    pub linear_acceleration: [f32; 3],
    /// Linear velocity in the base frame, m/s.
    pub linear_velocity_body: [f32; 3],
}

/// `num_envs` Go2-W environments stepped in parallel.
#[derive(Debug)]
pub struct Go2wVecEnv {
    cfg: EnvConfig,
    model: RobotModel,
    terrain: TerrainSetup,
    physics: PhysicsConfig,
    weights: Vec<(RewardTerm, f32)>,
    envs: Vec<Env>,
    obs: Vec<f32>,
    critic: Vec<f32>,
    reward: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    info: StepInfo,
    alpha_leg: f32,
    alpha_wheel: f32,
    alpha_ideal: f32,
    seed: u64,
}

/// The outputs of one vectorised step.
#[derive(Debug)]
pub struct StepOutput<'a> {
    /// Rewards.
    pub reward: &'a [f32],
    /// Terminal flags.
    pub terminated: &'a [bool],
    /// Time-limit and out-of-bounds flags.
    pub truncated: &'a [bool],
    /// Policy observations after the step.
    pub obs: &'a [f32],
    /// Critic observations after the step.
    pub critic_obs: &'a [f32],
    /// Typed information.
    pub info: &'a StepInfo,
}

/// Draws a startup variation (reference §10); switched-off items stay nominal.
fn draw_physical(r: &crate::Randomization, links: usize, rng: &mut EnvRng) -> PhysicalVariation {
    let mut v = PhysicalVariation::default();
    if r.base_mass {
        v.base_mass_delta = rng.random_range(-1.0..2.0);
    }
    if r.base_com {
        v.base_com_offset = std::array::from_fn(|_| rng.random_range(-0.05..0.05));
    }
    if r.body_inertia {
        v.inertia_scale = (0..links)
            .map(|_| std::array::from_fn(|_| rng.random_range(0.5..1.5)))
            .collect();
    }
    if r.wheel_material {
        let stat: f32 = rng.random_range(0.4..2.0);
        let dynamic: f32 = rng.random_range(0.4..2.0);
        v.wheel_friction = dynamic.min(stat);
        v.wheel_restitution = rng.random_range(0.0..0.5);
    }
    v
}

fn env_seed(seed: u64, env: usize) -> u64 {
    let mut z = seed ^ (env as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Go2wVecEnv {
    /// Builds `num_envs` environments from the robot at `urdf`.
    pub fn new(cfg: EnvConfig, model: RobotModel, num_envs: usize) -> Self {
        let grid = match cfg.terrain {
            TerrainChoice::Flat => TerrainGrid::flat(),
            TerrainChoice::Stage1 => TerrainGrid::stage1(),
            TerrainChoice::Rough => TerrainGrid::rough(),
            TerrainChoice::EvalLanes => TerrainGrid::eval_lanes(),
            TerrainChoice::SuccessTrack => TerrainGrid::success_track(),
            TerrainChoice::Transport => TerrainGrid::transport(),
            TerrainChoice::Stage1Bridge => TerrainGrid::stage1_bridge(),
            TerrainChoice::BridgeDrill => TerrainGrid::bridge_drill(),
        };
        let map = grid.build();
        let ground = Ground::from_heightmap(&map);
        let terrain = TerrainSetup { map, ground, grid };
        let physics = cfg.physics();
        let dt = cfg.control_dt();
        let weights = cfg.reward_weights();
        let critic_dim = match cfg.task {
            Task::Locomotion => CRITIC_OBS_LOCOMOTION,
            Task::Transport => CRITIC_OBS_TRANSPORT,
        };
        let envs = (0..num_envs)
            .map(|i| {
                let cols = terrain.grid.columns.len();
                let origin = Self::origin_for(&terrain, 0, i % cols);
                let mut world = World::new(&model, &terrain.ground, &physics, Actuation::default(), origin.z + 0.5);
                if let Some(p) = &cfg.payload {
                    world.add_payload(p);
                }
                Env {
                    world,
                    rng: EnvRng::seed_from_u64(env_seed(0, i)),
                    origin,
                    step: 0,
                    episode_steps: cfg.episode_steps(),
                    filtered: locowm_spec::ActionPath::default(),
                    action: [0.0; 16],
                    prev_action: [0.0; 16],
                    delay: 0,
                    target_line: [[0.0; 16]; 4],
                    applied: [0.0; 16],
                    command: [0.0; 3],
                    sampled_command: [0.0; 3],
                    next_resample: 0,
                    sampler: CommandSampler::for_task(cfg.task),
                    profile: None,
                    push: None,
                    payload_flags: (false, false),
                    wrench: (Vector::ZERO, Vector::ZERO),
                    next_push: u32::MAX,
                    ideal_acc: [0.0; 2],
                    lin_acc_w: Vector::ZERO,
                    joint_acc: [0.0; 16],
                    torques: [0.0; 16],
                    term_sums: [0.0; RewardTerm::ALL.len()],
                    pobs: PolicyObs::default(),
                    cobs: PolicyObs::default(),
                    readings: Readings::default(),
                    h_acc: History::new(3),
                    h_ideal: History::new(3),
                    obs: vec![0.0; POLICY_OBS],
                    critic: vec![0.0; critic_dim],
                    wm_target: [0.0; 9],
                    reward: 0.0,
                    terminated: false,
                    truncated: false,
                    finished: None,
                    nonfinite: false,
                    fell: false,
                    physical: PhysicalVariation::default(),
                }
            })
            .collect();
        let n = num_envs;
        Self {
            alpha_leg: lowpass_alpha(LEG_FILTER_HZ, dt),
            alpha_wheel: lowpass_alpha(WHEEL_FILTER_HZ, dt),
            alpha_ideal: lowpass_alpha(IDEAL_GRAVITY_HZ, dt),
            obs: vec![0.0; n * POLICY_OBS],
            critic: vec![0.0; n * critic_dim],
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            info: StepInfo {
                wm_target: vec![0.0; n * WM_TARGET],
                finished: Vec::with_capacity(n),
                torques: vec![0.0; n * 16],
                payload_tipped: vec![false; n],
                payload_dropped: vec![false; n],
                ..Default::default()
            },
            cfg,
            model,
            terrain,
            physics,
            weights,
            envs,
            seed: 0,
        }
    }

    fn origin_for(t: &TerrainSetup, row: usize, col: usize) -> Origin {
        let (x, y) = t.grid.tile_centre(row, col);
        let mut z = f32::MIN;
        for i in 0..=20 {
            for j in 0..=20 {
                z = z.max(t.map.height_at(x - 1.0 + 0.1 * i as f32, y - 1.0 + 0.1 * j as f32));
            }
        }
        Origin { row, col, x, y, z }
    }

    /// Environments.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Critic observation width (452 or 488).
    pub fn critic_dim(&self) -> usize {
        self.critic.len() / self.envs.len().max(1)
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// The shared terrain height map.
    pub fn height_map(&self) -> &HeightMap {
        &self.terrain.map
    }

    /// Reward weights in effect, by term.
    pub fn reward_weights(&self) -> &[(RewardTerm, f32)] {
        &self.weights
    }

    /// Replaces the command sampler of every environment with a scripted profile (`None`
    /// restores sampling). Takes effect at the next reset.
    pub fn set_command_profile(&mut self, profile: Option<CommandProfile>) {
        for e in &mut self.envs {
            e.profile = profile.clone();
        }
    }

    /// Schedules a push for environment `i` in every episode from now on (`None` clears it).
    pub fn set_push(&mut self, i: usize, push: Option<PushEvent>) {
        self.envs[i].push = push;
    }

    /// Size, mass and friction of environment `i`'s payload in this episode, if it has one.
    pub fn payload_config(&self, i: usize) -> Option<&crate::PayloadConfig> {
        self.envs[i].world.payload_config()
    }

    /// Payload pose and flags of environment `i`, if the task has a payload.
    pub fn payload_status(&self, i: usize) -> Option<crate::PayloadStatus> {
        self.envs[i].world.payload_status()
    }

    /// Resets every environment from `seed`.
    pub fn reset(&mut self, seed: u64) {
        self.seed = seed;
        let spread = self.cfg.random_initial_episode_length;
        let (ctx, envs) = self.split();
        envs.par_iter_mut().enumerate().for_each(|(i, e)| {
            let r = &ctx.cfg.randomization;
            if r.any_startup() {
                // its own stream, so switching it on does not change the episode draws
                let mut rng = EnvRng::seed_from_u64(env_seed(seed ^ 0x5747_4152_5455_5021, i));
                e.physical = draw_physical(r, e.world.link_count(), &mut rng);
                e.world.set_physical(&e.physical);
            }
            e.rng = EnvRng::seed_from_u64(env_seed(seed, i));
            e.reset(&ctx);
            if spread {
                e.step = e.rng.random_range(0..e.episode_steps);
            }
            e.observe(&ctx, true);
        });
        self.gather();
    }

    /// The shared read-only context and the environments, borrowed apart.
    fn split(&mut self) -> (Ctx<'_>, &mut Vec<Env>) {
        let ctx = Ctx {
            cfg: &self.cfg,
            model: &self.model,
            terrain: &self.terrain,
            physics: &self.physics,
            weights: &self.weights,
            alpha_leg: self.alpha_leg,
            alpha_wheel: self.alpha_wheel,
            alpha_ideal: self.alpha_ideal,
        };
        (ctx, &mut self.envs)
    }

    /// Current `(policy, critic)` observations.
    pub fn observations(&self) -> (&[f32], &[f32]) {
        (&self.obs, &self.critic)
    }

    /// One control step for every environment with `actions` (`num_envs × 16`).
    ///
    /// # Panics
    /// If `actions` has the wrong length.
    pub fn step(&mut self, actions: &[f32]) -> StepOutput<'_> {
        self.drive(actions, Drive::Raw)
    }

    /// One control step for every environment driven by joint targets (`num_envs × 16`: 12
    /// leg positions, rad, then 4 wheel velocities, rad/s) instead of raw actions: a deploy
    /// runtime's output, which has already run the action path and its clamps. The targets go
    /// through the same actuator delay line and PD motors as [`Go2wVecEnv::step`]'s; a
    /// non-finite target holds q0 (legs) or 0 (wheels). The action filter is set to the state
    /// that would give these targets, and the environment's own last-action observation term
    /// and action-rate rewards read that filtered action (there is no raw action to read).
    ///
    /// # Panics
    /// If `targets` has the wrong length.
    pub fn step_targets(&mut self, targets: &[f32]) -> StepOutput<'_> {
        self.drive(targets, Drive::Targets)
    }

    fn drive(&mut self, input: &[f32], kind: Drive) -> StepOutput<'_> {
        assert_eq!(input.len(), self.envs.len() * ACTIONS, "step: actions shape");
        let (ctx, envs) = self.split();
        envs.par_iter_mut().zip(input.par_chunks(ACTIONS)).for_each(|(e, a)| {
            e.control_step(&ctx, a, kind);
        });
        self.gather();
        StepOutput {
            reward: &self.reward,
            terminated: &self.terminated,
            truncated: &self.truncated,
            obs: &self.obs,
            critic_obs: &self.critic,
            info: &self.info,
        }
    }

    fn gather(&mut self) {
        let cd = self.critic_dim();
        self.info.finished.clear();
        self.info.nonfinite_resets = 0;
        for (i, e) in self.envs.iter_mut().enumerate() {
            self.obs[i * POLICY_OBS..(i + 1) * POLICY_OBS].copy_from_slice(&e.obs);
            self.critic[i * cd..(i + 1) * cd].copy_from_slice(&e.critic);
            self.reward[i] = e.reward;
            self.terminated[i] = e.terminated;
            self.truncated[i] = e.truncated;
            self.info.wm_target[i * 9..(i + 1) * 9].copy_from_slice(&e.wm_target);
            self.info.torques[i * 16..(i + 1) * 16].copy_from_slice(&e.torques);
            (self.info.payload_tipped[i], self.info.payload_dropped[i]) = e.payload_flags;
            if let Some(mut f) = e.finished.take() {
                f.env = i;
                self.info.finished.push(f);
            }
            if e.nonfinite {
                e.nonfinite = false;
                self.info.nonfinite_resets += 1;
            }
        }
        self.info.nonfinite_total += self.info.nonfinite_resets;
    }

    /// Base state of environment `i`: pose, COM linear and angular velocity (world frame).
    pub fn base_state(&self, i: usize) -> (Pose, Vector, Vector) {
        let w = &self.envs[i].world;
        let (v, a) = w.base_velocity();
        (w.base_pose(), v, a)
    }

    /// Joint positions and velocities of environment `i`.
    pub fn joint_state(&self, i: usize) -> ([f32; 16], [f32; 16]) {
        self.envs[i].world.joint_state()
    }

    /// World-frame base acceleration of environment `i` over the last physics step.
    pub fn base_acceleration(&self, i: usize) -> Vector {
        self.envs[i].lin_acc_w
    }

    /// Wheel contact forces of environment `i` (world frame, N).
    pub fn wheel_forces(&self, i: usize) -> [Vector; 4] {
        self.envs[i].world.wheel_contact_forces()
    }

    /// Torques applied by environment `i`'s motors in its last step.
    pub fn last_torques(&self, i: usize) -> [f32; 16] {
        self.envs[i].torques
    }

    /// Current command of environment `i`.
    pub fn command(&self, i: usize) -> [f32; 3] {
        self.envs[i].command
    }

    /// Base kinematics of environment `i` as plain arrays.
    pub fn base_kinematics(&self, i: usize) -> BaseKinematics {
        let e = &self.envs[i];
        let pose = e.world.base_pose();
        let (v, w) = e.world.base_velocity();
        let vb = rotate_inv(pose.rotation, v);
        BaseKinematics {
            position: pose.translation.to_array(),
            orientation_xyzw: pose.rotation.to_array(),
            linear_velocity: v.to_array(),
            angular_velocity: w.to_array(),
            linear_acceleration: e.lin_acc_w.to_array(),
            linear_velocity_body: vb,
        }
    }

    /// The readings environment `i`'s last policy observation was built from (before the
    /// sanitiser, noise and scales): what a robot's sensors would report.
    pub fn readings(&self, i: usize) -> Readings {
        self.envs[i].readings
    }

    /// The 1 Hz-filtered world-frame horizontal base acceleration of environment `i` that its
    /// ideal gravity is made from (before the dead band and gain), m/s².
    pub fn ideal_acceleration(&self, i: usize) -> [f32; 2] {
        self.envs[i].ideal_acc
    }

    /// Relief under environment `i`'s height scan: max − min of the terrain height at the
    /// 17 × 11 scan points (1.6 m × 1.0 m, yaw-aligned, unclamped), m. The evaluation gates its
    /// metrics on this exceeding 0.015 m (reference §11).
    pub fn scan_relief(&self, i: usize) -> f32 {
        let pose = self.envs[i].world.base_pose();
        let fwd = pose.rotation * Vector::X;
        let (ys, yc) = fwd.y.atan2(fwd.x).sin_cos();
        let map = &self.terrain.map;
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for ix in 0..17 {
            for iy in 0..11 {
                let (dx, dy) = (-0.8 + 0.1 * ix as f32, -0.5 + 0.1 * iy as f32);
                let h = map.height_at(
                    pose.translation.x + yc * dx - ys * dy,
                    pose.translation.y + ys * dx + yc * dy,
                );
                if h.is_finite() {
                    lo = lo.min(h);
                    hi = hi.max(h);
                }
            }
        }
        if hi >= lo { hi - lo } else { 0.0 }
    }

    /// Startup physical variation of environment `i` (drawn at `reset(seed)`) and its robot's
    /// resulting total mass, kg.
    pub fn physical(&self, i: usize) -> (&PhysicalVariation, f32) {
        (&self.envs[i].physical, self.envs[i].world.mass())
    }

    /// Environment `i`'s world (for viewers and recorders: links, their poses).
    pub fn world(&self, i: usize) -> &World {
        &self.envs[i].world
    }

    /// Whether environment `i`'s base or a hip touched the ground (> 1 N) in its last step.
    /// Locomotion terminates on this; transport and evaluation do not, so they read it here.
    pub fn fallen(&self, i: usize) -> bool {
        self.envs[i].fell
    }

    /// Spawn point `(x, y, z)` of environment `i` (its tile centre; z = ground height there).
    pub fn origin(&self, i: usize) -> [f32; 3] {
        let o = self.envs[i].origin;
        [o.x, o.y, o.z]
    }

    /// Terrain column (evaluation condition) of environment `i`.
    pub fn column(&self, i: usize) -> usize {
        self.envs[i].origin.col
    }

    /// The curriculum state averaged over the environments: the command level per axis
    /// (`[0.1, 1]`; an axis without a curriculum reads 1) and the terrain row (0 = easiest),
    /// with the number of rows. Training logs it, so that a falling return can be told apart
    /// from a rising difficulty.
    pub fn curriculum(&self) -> CurriculumState {
        // summed in f64, so that equal levels average to themselves
        let n = self.envs.len().max(1) as f64;
        let mut level = [0.0f64; 3];
        let mut row = 0.0f64;
        for e in &self.envs {
            for (a, l) in level.iter_mut().enumerate() {
                *l += f64::from(if e.sampler.curriculum[a] {
                    e.sampler.level[a]
                } else {
                    1.0
                });
            }
            row += e.origin.row as f64;
        }
        CurriculumState {
            command_level: level.map(|l| (l / n) as f32),
            terrain_row: (row / n) as f32,
            terrain_rows: self.terrain.grid.rows,
        }
    }

    /// Puts every environment at the top of both curricula, the state a long training run
    /// settles in: command levels 1 (the task's full ranges) and a terrain row drawn uniformly
    /// from `seed` per environment (the reference sends robots that finish the top row to a
    /// random row). It takes effect at the next [`Self::reset`]; the curricula then move on
    /// as in training. Evaluation grids (fixed tiers per column) keep their rows.
    pub fn set_curriculum_top(&mut self, seed: u64) {
        let eval_grid = self.terrain.grid.column_tier.is_some();
        let rows = self.terrain.grid.rows;
        for (i, e) in self.envs.iter_mut().enumerate() {
            for a in 0..3 {
                if e.sampler.curriculum[a] {
                    e.sampler.level[a] = 1.0;
                    e.sampler.prev_level[a] = 1.0;
                }
            }
            if !eval_grid && rows > 1 {
                let mut rng = EnvRng::seed_from_u64(env_seed(seed ^ 0x544f_505f_524f_5753, i));
                let row = rng.random_range(0..rows);
                e.origin = Self::origin_for(&self.terrain, row, e.origin.col);
            }
        }
    }

    /// Control steps since environment `i`'s episode began.
    pub fn episode_step(&self, i: usize) -> u32 {
        self.envs[i].step
    }

    /// Starts a new episode in environment `i` now (evaluation protocols that end a trial
    /// on their own criterion). Its random stream continues, so runs stay deterministic.
    pub fn reset_env(&mut self, i: usize) {
        let cd = self.critic_dim();
        let (ctx, envs) = self.split();
        let e = &mut envs[i];
        e.reset(&ctx);
        e.fell = false;
        e.payload_flags = (false, false);
        e.observe(&ctx, true);
        self.obs[i * POLICY_OBS..(i + 1) * POLICY_OBS].copy_from_slice(&self.envs[i].obs);
        self.critic[i * cd..(i + 1) * cd].copy_from_slice(&self.envs[i].critic);
    }

    /// The complete state, for a restore that continues bit for bit (see [`VecEnvState`]).
    /// Takes `&mut self` because each world's height field is swapped out and back while its
    /// physics is copied; nothing observable changes.
    pub fn snapshot(&mut self) -> VecEnvState {
        VecEnvState {
            config: toml::to_string(&self.cfg).expect("a configuration serialises"),
            seed: self.seed,
            envs: self.envs.iter_mut().map(Env::state).collect(),
            finished: self.info.finished.clone(),
            nonfinite_resets: self.info.nonfinite_resets,
            nonfinite_total: self.info.nonfinite_total,
        }
    }

    /// Restores a [`Go2wVecEnv::snapshot`] of an environment built from the same
    /// configuration and robot, with as many robots. A state that does not fit is refused,
    /// naming what differs, before any environment changes — except a robot whose own physics
    /// does not fit (another robot model), which leaves the robots before it restored:
    /// rebuild the environment after that error.
    pub fn restore(&mut self, state: VecEnvState) -> Result<(), SimError> {
        let cfg = toml::to_string(&self.cfg).expect("a configuration serialises");
        if state.config != cfg {
            let parse = |t: &str| t.parse::<toml::Table>().unwrap_or_default();
            let (a, b) = (parse(&state.config), parse(&cfg));
            let field = b
                .keys()
                .chain(a.keys())
                .find(|k| a.get(*k) != b.get(*k))
                .cloned()
                .unwrap_or_else(|| "?".into());
            return Err(SimError::State(format!(
                "taken under another environment configuration (first difference: env.{field})"
            )));
        }
        if state.envs.len() != self.envs.len() {
            return Err(SimError::State(format!(
                "holds {} robots, this environment has {}",
                state.envs.len(),
                self.envs.len()
            )));
        }
        for (i, (e, s)) in self.envs.iter().zip(&state.envs).enumerate() {
            e.check_state(i, s)?;
        }
        for (i, (e, s)) in self.envs.iter_mut().zip(state.envs).enumerate() {
            e.set_state(i, s)?;
        }
        self.seed = state.seed;
        self.gather();
        self.info.finished = state.finished;
        self.info.nonfinite_resets = state.nonfinite_resets;
        self.info.nonfinite_total = state.nonfinite_total;
        Ok(())
    }
}

/// The complete state of a [`Go2wVecEnv`] between two steps: every robot's physics
/// ([`WorldState`]), random stream, episode and curriculum state, observation histories and
/// last outputs, and what the last step reported. [`Go2wVecEnv::restore`] into an environment
/// built from the same configuration, robot and robot count continues bit for bit as the
/// original would have. serde, so the caller picks the encoding; the terrain's height field is
/// not in it (it is rebuilt from the configuration).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct VecEnvState {
    /// The configuration it was taken under, as TOML (a restore into another is refused).
    config: String,
    seed: u64,
    envs: Vec<EnvState>,
    finished: Vec<FinishedEpisode>,
    nonfinite_resets: u64,
    nonfinite_total: u64,
}

impl VecEnvState {
    /// Robots in the state.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }
}

/// [`EnvState::readings`]' parts: [`Readings`]' fields in order, with their widths.
const READINGS: [(&str, usize); 6] = [
    ("command", 3),
    ("ang_vel", 3),
    ("gravity", 3),
    ("joint_pos_rel", ACTIONS),
    ("joint_vel", ACTIONS),
    ("last_action", ACTIONS),
];

/// One environment's part of a [`VecEnvState`]: [`Env`] field by field, with the world as its
/// snapshot and the spec's types as plain values.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct EnvState {
    world: WorldState,
    rng: EnvRng,
    origin: Origin,
    step: u32,
    episode_steps: u32,
    filtered: [f32; 16],
    action: [f32; 16],
    prev_action: [f32; 16],
    delay: usize,
    target_line: [[f32; 16]; 4],
    applied: [f32; 16],
    command: [f32; 3],
    sampled_command: [f32; 3],
    next_resample: u32,
    sampler: CommandSampler,
    profile: Option<CommandProfile>,
    push: Option<PushEvent>,
    payload_flags: (bool, bool),
    wrench: ([f32; 3], [f32; 3]),
    next_push: u32,
    ideal_acc: [f32; 2],
    lin_acc_w: [f32; 3],
    joint_acc: [f32; 16],
    torques: [f32; 16],
    term_sums: [f32; RewardTerm::ALL.len()],
    pobs: Vec<f32>,
    cobs: Vec<f32>,
    readings: [Vec<f32>; 6],
    h_acc: History,
    h_ideal: History,
    obs: Vec<f32>,
    critic: Vec<f32>,
    wm_target: [f32; 9],
    reward: f32,
    terminated: bool,
    truncated: bool,
    finished: Option<FinishedEpisode>,
    nonfinite: bool,
    fell: bool,
    physical: PhysicalVariation,
}

impl Env {
    fn state(&mut self) -> EnvState {
        let r = &self.readings;
        EnvState {
            world: self.world.snapshot(),
            rng: self.rng.clone(),
            origin: self.origin,
            step: self.step,
            episode_steps: self.episode_steps,
            filtered: self.filtered.filtered,
            action: self.action,
            prev_action: self.prev_action,
            delay: self.delay,
            target_line: self.target_line,
            applied: self.applied,
            command: self.command,
            sampled_command: self.sampled_command,
            next_resample: self.next_resample,
            sampler: self.sampler.clone(),
            profile: self.profile.clone(),
            push: self.push,
            payload_flags: self.payload_flags,
            wrench: (self.wrench.0.to_array(), self.wrench.1.to_array()),
            next_push: self.next_push,
            ideal_acc: self.ideal_acc,
            lin_acc_w: self.lin_acc_w.to_array(),
            joint_acc: self.joint_acc,
            torques: self.torques,
            term_sums: self.term_sums,
            pobs: self.pobs.as_slice().to_vec(),
            cobs: self.cobs.as_slice().to_vec(),
            readings: [
                r.command.to_vec(),
                r.ang_vel.to_vec(),
                r.gravity.to_vec(),
                r.joint_pos_rel.to_vec(),
                r.joint_vel.to_vec(),
                r.last_action.to_vec(),
            ],
            h_acc: self.h_acc.clone(),
            h_ideal: self.h_ideal.clone(),
            obs: self.obs.clone(),
            critic: self.critic.clone(),
            wm_target: self.wm_target,
            reward: self.reward,
            terminated: self.terminated,
            truncated: self.truncated,
            finished: self.finished.clone(),
            nonfinite: self.nonfinite,
            fell: self.fell,
            physical: self.physical.clone(),
        }
    }

    /// Checks that `s` fits this environment (every width and range), naming environment `i`.
    fn check_state(&self, i: usize, s: &EnvState) -> Result<(), SimError> {
        let bad = |what: String| Err(SimError::State(format!("environment {i}: {what}")));
        if s.pobs.len() != POLICY_OBS || s.cobs.len() != POLICY_OBS {
            return bad(format!(
                "policy observation history of {} and {} values, not {POLICY_OBS}",
                s.pobs.len(),
                s.cobs.len()
            ));
        }
        for (k, (name, want)) in READINGS.iter().enumerate() {
            if s.readings[k].len() != *want {
                return bad(format!(
                    "readings.{name}: expected {want} values, got {}",
                    s.readings[k].len()
                ));
            }
        }
        if s.obs.len() != self.obs.len() || s.critic.len() != self.critic.len() {
            return bad("observation of the wrong width (another task?)".into());
        }
        if s.h_acc.dim != self.h_acc.dim
            || s.h_acc.data.len() != self.h_acc.data.len()
            || s.h_ideal.dim != self.h_ideal.dim
            || s.h_ideal.data.len() != self.h_ideal.data.len()
        {
            return bad("acceleration history of the wrong length".into());
        }
        if s.delay >= s.target_line.len() {
            return bad(format!("actuator delay {} out of range", s.delay));
        }
        Ok(())
    }

    /// Sets this environment to `s`, which [`Env::check_state`] accepted; `i` names it in
    /// errors (the world's restore checks its own fit before it changes anything).
    fn set_state(&mut self, i: usize, s: EnvState) -> Result<(), SimError> {
        let bad = |what: &str| SimError::State(format!("environment {i}: {what}"));
        let checked = "checked by check_state";
        let pobs = PolicyObs::from_slice(&s.pobs).expect(checked);
        let cobs = PolicyObs::from_slice(&s.cobs).expect(checked);
        let a3 = |k: usize| -> [f32; 3] { s.readings[k].as_slice().try_into().expect(checked) };
        let a16 = |k: usize| -> [f32; 16] { s.readings[k].as_slice().try_into().expect(checked) };
        let readings = Readings {
            command: a3(0),
            ang_vel: a3(1),
            gravity: a3(2),
            joint_pos_rel: a16(3),
            joint_vel: a16(4),
            last_action: a16(5),
        };
        self.world.restore(s.world).map_err(|e| bad(&e.to_string()))?;
        self.rng = s.rng;
        self.origin = s.origin;
        self.step = s.step;
        self.episode_steps = s.episode_steps;
        self.filtered = locowm_spec::ActionPath { filtered: s.filtered };
        self.action = s.action;
        self.prev_action = s.prev_action;
        self.delay = s.delay;
        self.target_line = s.target_line;
        self.applied = s.applied;
        self.command = s.command;
        self.sampled_command = s.sampled_command;
        self.next_resample = s.next_resample;
        self.sampler = s.sampler;
        self.profile = s.profile;
        self.push = s.push;
        self.payload_flags = s.payload_flags;
        self.wrench = (Vector::from_array(s.wrench.0), Vector::from_array(s.wrench.1));
        self.next_push = s.next_push;
        self.ideal_acc = s.ideal_acc;
        self.lin_acc_w = Vector::from_array(s.lin_acc_w);
        self.joint_acc = s.joint_acc;
        self.torques = s.torques;
        self.term_sums = s.term_sums;
        self.pobs = pobs;
        self.cobs = cobs;
        self.readings = readings;
        self.h_acc = s.h_acc;
        self.h_ideal = s.h_ideal;
        self.obs = s.obs;
        self.critic = s.critic;
        self.wm_target = s.wm_target;
        self.reward = s.reward;
        self.terminated = s.terminated;
        self.truncated = s.truncated;
        self.finished = s.finished;
        self.nonfinite = s.nonfinite;
        self.fell = s.fell;
        self.physical = s.physical;
        Ok(())
    }
}

/// Read-only context shared by all environments during a step.
struct Ctx<'a> {
    cfg: &'a EnvConfig,
    model: &'a RobotModel,
    terrain: &'a TerrainSetup,
    physics: &'a PhysicsConfig,
    weights: &'a [(RewardTerm, f32)],
    alpha_leg: f32,
    alpha_wheel: f32,
    alpha_ideal: f32,
}

impl Env {
    fn reset(&mut self, ctx: &Ctx) {
        let r = &ctx.cfg.randomization;
        let act = Actuation::default();
        let rng = &mut self.rng;
        let yaw = if r.reset_yaw {
            rng.random_range(-std::f32::consts::PI..std::f32::consts::PI)
        } else {
            0.0
        };
        let pose = Pose::from_parts(
            Vector::new(self.origin.x, self.origin.y, self.origin.z + 0.50),
            Rotation::from_rotation_z(yaw),
        );
        let (lin, ang) = if r.reset_velocity {
            let lin = Vector::new(
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.15..0.15),
                rng.random_range(-0.2..0.2),
            );
            let ang = if ctx.cfg.task == Task::Locomotion {
                Vector::new(
                    rng.random_range(-0.35..0.35),
                    rng.random_range(-0.35..0.35),
                    rng.random_range(-0.35..0.35),
                )
            } else {
                Vector::ZERO
            };
            (lin, ang)
        } else {
            (Vector::ZERO, Vector::ZERO)
        };
        let mut q = act.q0;
        if r.reset_joint_scale && ctx.cfg.task == Task::Locomotion {
            for v in q.iter_mut().take(12) {
                *v *= rng.random_range(0.95..1.05);
            }
        }
        for k in 0..16 {
            let g = |rng: &mut EnvRng| {
                if r.actuator_gains {
                    rng.random_range(0.8f32.ln()..1.2f32.ln()).exp()
                } else {
                    1.0
                }
            };
            let base_kd = if k < 12 { act.leg_kd } else { act.wheel_kd };
            self.world.kp[k] = act.leg_kp * g(rng);
            self.world.kd[k] = base_kd * g(rng);
        }
        self.wrench = if r.external_wrench {
            let mut u = || rng.random_range(-10.0f32..10.0);
            (Vector::new(u(), u(), u()), Vector::new(u(), u(), u()))
        } else {
            (Vector::ZERO, Vector::ZERO)
        };
        self.delay = if r.actuator_delay {
            rng.random_range(0..ctx.cfg.actuator_delay_choices())
        } else {
            0
        };
        let dt = ctx.cfg.control_dt();
        self.next_push = if r.pushes {
            (rng.random_range(6.0f32..10.0) / dt) as u32
        } else {
            u32::MAX
        };
        self.world.reset_state(pose, lin, ang, &q, &[0.0; 16]);
        match &ctx.cfg.payload {
            Some(p) if p.randomize != crate::world::PayloadRanges::default() => {
                let mut draw = |fixed: f32, r: Option<[f32; 2]>| match r {
                    Some([lo, hi]) if hi > lo => self.rng.random_range(lo..hi),
                    Some([lo, _]) => lo,
                    None => fixed,
                };
                let cfg = crate::PayloadConfig {
                    radius: draw(p.radius, p.randomize.radius),
                    height: draw(p.height, p.randomize.height),
                    mass: draw(p.mass, p.randomize.mass),
                    friction: draw(p.friction, p.randomize.friction),
                    randomize: crate::world::PayloadRanges::default(),
                };
                self.world.set_payload(&cfg);
            }
            _ => self.world.reset_payload(),
        }
        self.filtered = locowm_spec::ActionPath::default();
        self.action = [0.0; 16];
        self.prev_action = [0.0; 16];
        let mut initial = act.q0;
        for t in &mut initial[12..] {
            *t = 0.0;
        }
        self.target_line = [initial; 4];
        self.applied = initial;
        self.step = 0;
        self.term_sums = [0.0; RewardTerm::ALL.len()];
        self.sampled_command = self.sampler.sample(&mut self.rng);
        self.next_resample = (self.sampler.interval(&mut self.rng) / dt) as u32;
        self.command = self.current_command(dt);
        self.lin_acc_w = Vector::ZERO;
        self.joint_acc = [0.0; 16];
        self.torques = [0.0; 16];
    }

    fn current_command(&self, dt: f32) -> [f32; 3] {
        match &self.profile {
            Some(p) => p.at(self.step as f32 * dt),
            None if self.step < 50 => [0.0; 3],
            None => self.sampled_command,
        }
    }

    fn control_step(&mut self, ctx: &Ctx, input: &[f32], kind: Drive) {
        // 1. Action processing: raw → low-pass → targets (or the targets themselves).
        self.prev_action = self.action;
        let targets = match kind {
            Drive::Raw => {
                for k in 0..16 {
                    self.action[k] = if input[k].is_finite() { input[k] } else { 0.0 };
                }
                // locowm-spec's action path, the one deployment runs
                self.filtered.step(&self.action, ctx.alpha_leg, ctx.alpha_wheel)
            }
            Drive::Targets => {
                let t: [f32; 16] = std::array::from_fn(|k| {
                    if input[k].is_finite() {
                        input[k]
                    } else {
                        locowm_spec::DEFAULT_POSE[k]
                    }
                });
                self.filtered = locowm_spec::ActionPath::giving(&t);
                self.action = self.filtered.filtered;
                t
            }
        };
        // 2. Physics substeps through the delay line.
        let (force_b, torque_b) = self.wrench;
        let mut v_before = Vector::ZERO;
        let mut qd_before = [0.0f32; 16];
        let h = ctx.cfg.physics_dt;
        for s in 0..ctx.cfg.decimation {
            self.target_line.rotate_right(1);
            self.target_line[0] = targets;
            self.applied = self.target_line[self.delay];
            self.world.set_targets(&self.applied);
            let rot = self.world.base_pose().rotation;
            let mut force = rot * force_b;
            if let Some(p) = self.push {
                let t = self.step as f32 * ctx.cfg.control_dt() + s as f32 * h;
                if t >= p.start_s && t < p.start_s + p.duration_s {
                    let fwd = rot * Vector::X;
                    let heading = fwd.y.atan2(fwd.x) + p.direction_deg.to_radians();
                    force += Vector::new(heading.cos(), heading.sin(), 0.0) * p.force_n;
                }
            }
            self.world.set_base_wrench(force, rot * torque_b);
            if s + 1 == ctx.cfg.decimation {
                v_before = self.world.base_velocity().0;
                qd_before = self.world.joint_state().1;
            }
            self.world.step();
        }
        if !self.world.is_finite() {
            self.recover(ctx);
            return;
        }
        let (v_after, _) = self.world.base_velocity();
        self.lin_acc_w = (v_after - v_before) / h;
        let (q, qd) = self.world.joint_state();
        for k in 0..16 {
            self.joint_acc[k] = (qd[k] - qd_before[k]) / h;
        }
        self.torques = self.world.motor_torques(&self.applied, &q, &qd);
        self.payload_flags = self
            .world
            .payload_status()
            .map_or((false, false), |p| (p.tipped, p.dropped));
        self.step += 1;

        // 3. Terminations.
        let mut contacts = [0.0f32; 13];
        self.world.body_contact_forces(&mut contacts);
        let pose = self.world.base_pose();
        let map = &ctx.terrain.map;
        let (sx, sy) = map.size();
        let (cx, cy) = (map.x0 + sx / 2.0, map.y0 + sy / 2.0);
        let out_of_bounds =
            (pose.translation.x - cx).abs() > sx / 2.0 - 3.0 || (pose.translation.y - cy).abs() > sy / 2.0 - 3.0;
        let time_out = self.step >= self.episode_steps;
        let fell = ctx.cfg.task == Task::Locomotion && (contacts[0] > 1.0 || (0..4).any(|l| contacts[1 + 3 * l] > 1.0));
        self.fell = contacts[0] > 1.0 || (0..4).any(|l| contacts[1 + 3 * l] > 1.0);
        self.terminated = fell;
        self.truncated = !fell && (time_out || out_of_bounds);

        // 4. Rewards.
        let inputs = self.reward_inputs(ctx, &q, &contacts);
        let dt = ctx.cfg.control_dt();
        let mut total = 0.0f32;
        for (i, &(term, w)) in ctx.weights.iter().enumerate() {
            if w == 0.0 {
                continue;
            }
            let r = term.value(&inputs) * w * dt;
            self.term_sums[i] += r;
            total += r;
        }
        self.reward = total;

        // 5. Reset finished environments (curricula first).
        if self.terminated || self.truncated {
            self.finish_episode(ctx);
            self.reset(ctx);
            self.observe(ctx, true);
            return;
        }
        // 6. Commands and pushes.
        if self.step >= self.next_resample && self.profile.is_none() {
            self.sampled_command = self.sampler.sample(&mut self.rng);
            self.next_resample = self.step + (self.sampler.interval(&mut self.rng) / dt) as u32;
        }
        self.command = self.current_command(dt);
        if self.step >= self.next_push {
            let dv = Vector::new(self.rng.random_range(-0.5..0.5), self.rng.random_range(-0.3..0.3), 0.0);
            self.world.add_base_velocity(dv);
            self.next_push = self.step + (self.rng.random_range(6.0f32..10.0) / dt) as u32;
        }
        // 7. Observations.
        self.observe(ctx, false);
    }

    fn finish_episode(&mut self, ctx: &Ctx) {
        let mut sums = self.term_sums;
        // The episode sums are per *full* episode length in the curriculum rule.
        let tracking = [
            RewardTerm::TrackLinVelX,
            RewardTerm::TrackLinVelY,
            RewardTerm::TrackAngVelZ,
        ];
        let mut ep = [0.0f32; 3];
        let mut w = [0.0f32; 3];
        for (a, t) in tracking.iter().enumerate() {
            let i = RewardTerm::ALL.iter().position(|x| x == t).unwrap();
            ep[a] = sums[i];
            w[a] = ctx.weights[i].1;
        }
        if self.profile.is_none() {
            self.sampler.update_curriculum(ep, w, ctx.cfg.episode_s);
            self.update_terrain_level(ctx);
        }
        for s in &mut sums {
            *s = sanitize(*s, 1e9);
        }
        self.finished = Some(FinishedEpisode {
            env: 0,
            length: self.step,
            term_sums: sums,
        });
    }

    fn update_terrain_level(&mut self, ctx: &Ctx) {
        let grid = &ctx.terrain.grid;
        if grid.rows <= 1 {
            return;
        }
        let p = self.world.base_pose().translation;
        let dist = ((p.x - self.origin.x).powi(2) + (p.y - self.origin.y).powi(2)).sqrt();
        // The active command at the episode's end (reference §8.5): zero during the first
        // second's zero start, so a robot that falls in its first second is not demoted.
        let cmd = (self.command[0].powi(2) + self.command[1].powi(2)).sqrt();
        if grid.column_tier.is_some() {
            return; // evaluation grids have no curriculum
        }
        let mut row = self.origin.row as i64;
        if dist > grid.tile / 2.0 {
            row += 1;
        } else if dist < 0.5 * cmd * ctx.cfg.episode_s {
            row -= 1;
        }
        let row = if row >= grid.rows as i64 {
            self.rng.random_range(0..grid.rows)
        } else {
            row.max(0) as usize
        };
        if row != self.origin.row {
            self.origin = Go2wVecEnv::origin_for(ctx.terrain, row, self.origin.col);
        }
    }

    /// A non-finite state: rebuild this environment's world and start a new episode.
    fn recover(&mut self, ctx: &Ctx) {
        self.world = World::new(
            ctx.model,
            &ctx.terrain.ground,
            ctx.physics,
            Actuation::default(),
            self.origin.z + 0.5,
        );
        self.world.set_physical(&self.physical);
        if let Some(p) = &ctx.cfg.payload {
            self.world.add_payload(p);
        }
        self.nonfinite = true;
        self.terminated = false;
        self.truncated = true;
        self.reward = 0.0;
        self.finished = None;
        self.reset(ctx);
        self.observe(ctx, true);
    }

    fn reward_inputs(&self, ctx: &Ctx, q: &[f32; 16], contacts: &[f32; 13]) -> RewardInputs {
        let pose = self.world.base_pose();
        let rot = pose.rotation;
        let (v, w) = self.world.base_velocity();
        let q0 = Actuation::default().q0;
        let map = &ctx.terrain.map;
        let mut terrain = 0.0;
        for i in -1..=1 {
            for j in -1..=1 {
                let h = map.height_at(
                    pose.translation.x + 0.05 * i as f32,
                    pose.translation.y + 0.05 * j as f32,
                );
                terrain += h.clamp(-0.5, 0.5) / 9.0;
            }
        }
        RewardInputs {
            command: self.command,
            lin_vel_b: rotate_inv(rot, v),
            ang_vel_b: rotate_inv(rot, w),
            gravity_b: rotate_inv(rot, Vector::new(0.0, 0.0, -1.0)),
            ideal_gravity_b: self.ideal_gravity_b(),
            lin_acc_b: rotate_inv(rot, self.lin_acc_w),
            torques: self.torques,
            joint_acc: self.joint_acc,
            joint_pos_rel: std::array::from_fn(|k| q[k] - q0[k]),
            action: self.action,
            prev_action: self.prev_action,
            base_height_above_terrain: pose.translation.z - terrain,
            body_contact: *contacts,
            track_gravity_reference_code: ctx.cfg.track_gravity == crate::config::TrackGravity::ReferenceCode,
        }
    }

    /// The ideal projected gravity in the base frame from the filtered horizontal
    /// acceleration (reference §6: 0.1 m/s² dead band, gain 1.5).
    fn ideal_gravity_b(&self) -> [f32; 3] {
        let db = |a: f32| {
            if a.abs() < IDEAL_GRAVITY_DEAD_BAND {
                0.0
            } else {
                IDEAL_GRAVITY_GAIN * a
            }
        };
        let (ax, ay) = (db(self.ideal_acc[0]), db(self.ideal_acc[1]));
        let g = Vector::new(-ax, -ay, -G).normalize();
        rotate_inv(self.world.base_pose().rotation, g)
    }

    fn observe(&mut self, ctx: &Ctx, fresh: bool) {
        let pose = self.world.base_pose();
        let rot = pose.rotation;
        let (v, w) = self.world.base_velocity();
        let (q, qd) = self.world.joint_state();
        let q0 = Actuation::default().q0;
        // ideal-gravity filter: reset to the raw value at episode start (docs/decisions.md)
        let a = ctx.alpha_ideal;
        if fresh {
            self.ideal_acc = [self.lin_acc_w.x, self.lin_acc_w.y];
        } else {
            self.ideal_acc[0] = a * self.lin_acc_w.x + (1.0 - a) * self.ideal_acc[0];
            self.ideal_acc[1] = a * self.lin_acc_w.y + (1.0 - a) * self.ideal_acc[1];
        }
        let noisy = ctx.cfg.randomization.observation_noise;
        let rng = &mut self.rng;
        let readings = Readings {
            command: self.command,
            ang_vel: rotate_inv(rot, w),
            gravity: rotate_inv(rot, Vector::new(0.0, 0.0, -1.0)),
            joint_pos_rel: spec_obs::joint_pos_rel(&q, &q0),
            joint_vel: qd,
            last_action: self.action,
        };
        // noise before scaling (reference §3.1), drawn term by term in layout order
        let mut draw = |amp: f32| {
            if noisy && amp > 0.0 {
                rng.random_range(-amp..amp)
            } else {
                0.0
            }
        };
        self.readings = readings;
        self.pobs.push(&readings, fresh, Some(&mut draw));
        self.cobs.push(&readings, fresh, None);
        self.obs.copy_from_slice(self.pobs.as_slice());
        self.critic[..POLICY_OBS].copy_from_slice(self.cobs.as_slice());
        let mut at = POLICY_OBS;
        let put = |dst: &mut Vec<f32>, src: &[f32], at: &mut usize| {
            dst[*at..*at + src.len()].copy_from_slice(src);
            *at += src.len();
        };
        let lin = rotate_inv(rot, v);
        let lin: [f32; 3] = std::array::from_fn(|k| sanitize(lin[k], 100.0) * 2.0);
        put(&mut self.critic, &lin, &mut at);
        // height scan: 17 × 11 points, 1.6 m × 1.0 m, yaw-aligned, hits clamped to ±0.2 m
        let (yaw_s, yaw_c) = {
            let fwd = rot * Vector::X;
            let yaw = fwd.y.atan2(fwd.x);
            yaw.sin_cos()
        };
        let map = &ctx.terrain.map;
        for ix in 0..17 {
            for iy in 0..11 {
                let (dx, dy) = (-0.8 + 0.1 * ix as f32, -0.5 + 0.1 * iy as f32);
                let x = pose.translation.x + yaw_c * dx - yaw_s * dy;
                let y = pose.translation.y + yaw_s * dx + yaw_c * dy;
                let hit = map.height_at(x, y).clamp(-0.2, 0.2);
                self.critic[at] = sanitize(pose.translation.z - hit - 0.4, 1.0);
                at += 1;
            }
        }
        if ctx.cfg.task == Task::Transport {
            let acc = rotate_inv(rot, self.lin_acc_w);
            let acc: [f32; 3] = std::array::from_fn(|k| sanitize(acc[k], 1000.0) * 0.25);
            self.h_acc.push(&acc, fresh);
            let ideal = self.ideal_gravity_b();
            let ideal: [f32; 3] = std::array::from_fn(|k| sanitize(ideal[k], 1.0));
            self.h_ideal.push(&ideal, fresh);
            put(&mut self.critic, &self.h_acc.data, &mut at);
            put(&mut self.critic, &self.h_ideal.data, &mut at);
        }
        debug_assert_eq!(at, self.critic.len());

        // world-model target: ω_b × 0.25, a_w × 0.25, g_b
        let acc_w = self.lin_acc_w;
        let (ang, grav) = (readings.ang_vel, readings.gravity);
        self.wm_target = [
            sanitize(ang[0], 100.0) * 0.25,
            sanitize(ang[1], 100.0) * 0.25,
            sanitize(ang[2], 100.0) * 0.25,
            sanitize(acc_w.x, 1000.0) * 0.25,
            sanitize(acc_w.y, 1000.0) * 0.25,
            sanitize(acc_w.z, 1000.0) * 0.25,
            grav[0],
            grav[1],
            grav[2],
        ];
    }
}

/// What drives a control step (see [`Go2wVecEnv::step_targets`]).
#[derive(Clone, Copy, Debug)]
enum Drive {
    /// Raw policy actions, through the action path.
    Raw,
    /// Joint targets, as a deploy runtime sends them.
    Targets,
}
