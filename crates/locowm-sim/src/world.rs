//! One robot in one rapier world: the multibody, its motors, the ground, and stepping.

use std::path::Path;

use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};

use crate::urdf::{load_urdf, merge_fixed_links, total_mass};
use crate::{JOINTS, SimError};

/// Joint-space PD gains, limits and the default pose (locowm-reference-facts §1.3–1.5).
#[derive(Clone, Debug, PartialEq)]
pub struct Actuation {
    /// Leg stiffness, N·m/rad.
    pub leg_kp: f32,
    /// Leg damping, N·m·s/rad.
    pub leg_kd: f32,
    /// Wheel velocity damping, N·m·s/rad (implicit).
    pub wheel_kd: f32,
    /// Effort limit of every joint, N·m.
    pub effort_limit: f32,
    /// Default pose q0 in [`JOINTS`] order.
    pub q0: [f32; 16],
}

impl Default for Actuation {
    fn default() -> Self {
        let q0 = locowm_spec::DEFAULT_POSE;
        Self {
            leg_kp: 50.0,
            leg_kd: 1.0,
            wheel_kd: 0.5,
            effort_limit: 23.5,
            q0,
        }
    }
}

/// Radius of the ball that stands in for the height field inside a [`WorldState`].
const GROUND_PLACEHOLDER_RADIUS: f32 = 1e-3;

/// One world's physics state ([`World::snapshot`], [`World::restore`]): every body, collider
/// and joint, the islands, the broad phase and the narrow phase (contact manifolds with their
/// warm-start impulses), and what `set_physical` and `set_payload` change. serde, so a caller
/// picks the encoding.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
pub struct WorldState {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    multibody_joints: MultibodyJointSet,
    impulse_joints: ImpulseJointSet,
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    kp: [f32; 16],
    kd: [f32; 16],
    mass: f32,
    payload: Option<(RigidBodyHandle, PayloadConfig)>,
}

impl std::fmt::Debug for WorldState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WorldState")
            .field("bodies", &self.bodies.len())
            .field("colliders", &self.colliders.len())
            .finish_non_exhaustive()
    }
}

/// A collision shape of a link, in the link's frame (for viewers; the simulator's own shapes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LinkShape {
    /// A box with these half extents, m.
    Cuboid {
        /// Half extents along x, y, z.
        half: [f32; 3],
    },
    /// A cylinder along the shape frame's y axis (parry's convention).
    Cylinder {
        /// Radius, m.
        radius: f32,
        /// Half height, m.
        half_height: f32,
    },
    /// A sphere.
    Ball {
        /// Radius, m.
        radius: f32,
    },
    /// Any other shape (not drawn).
    Other,
}

/// One link of the simulated robot: its URDF name, its parent link (an index into
/// [`World::links`]; `None` for the root), and its collision shapes with their poses in the
/// link frame.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkInfo {
    /// URDF link name (fixed links merged into their parents).
    pub name: String,
    /// Index of the parent link.
    pub parent: Option<usize>,
    /// Collision shapes, link frame.
    pub shapes: Vec<(Pose, LinkShape)>,
}

/// Physics settings.
#[derive(Clone, Debug, PartialEq)]
pub struct PhysicsConfig {
    /// Physics step, s.
    pub dt: f32,
    /// rapier substeps per physics step (`num_solver_iterations`).
    pub solver_iterations: usize,
    /// Gravity along −Z, m/s².
    pub gravity: f32,
    /// Ground friction coefficient (combined with the robot's by multiplication).
    pub ground_friction: f32,
    /// Collision shape of the wheels.
    pub wheel_shape: WheelShape,
    /// rapier's speculative-contact margin, m. rapier's default 0.02 makes every collider
    /// near the ground test many height-field triangles; 0.005 (one physics step at 1 m/s)
    /// is 1.4× faster on rough ground and keeps the physics tests passing at 5 ms, 0.002 does
    /// not; the 10 ms option needs 0.01 ([`crate::EnvConfig::coarse_stepping`]).
    pub prediction_distance: f32,
    /// Solve friction in rapier's biased pass too (rapier's default: off). It stops the
    /// wheel creep below, but it pumps energy into the payload's contact: payloads topple
    /// on landing. Off by default; kept as an option for the record (docs/decisions.md).
    pub friction_in_bias_pass: bool,
    /// PGS iterations per solver iteration (`num_internal_pgs_iterations`, rapier's default
    /// 1). With 1 and one solver iteration the wheel contacts creep sideways under a standing
    /// robot: the front hips splay to ±0.5 rad within 14 s, where MuJoCo holds them within
    /// ±0.04 rad. 2 holds the stance (±0.012 rad) and keeps payloads upright on landing.
    pub pgs_iterations: usize,
    /// How the legs' PD law is discretised.
    pub leg_pd: LegPd,
}

/// How the legs' PD law `τ = K_p(q* − q) − K_d q̇` is discretised in rapier's implicit joint motor.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LegPd {
    /// The spring on the substep's starting angle, the damping implicit: `τ = K_p(q* − q_n) −
    /// K_d q̇_{n+1}`, MuJoCo's `implicitfast` treatment of a position servo and, to first order in
    /// the step, the reference's ideal PD. rapier's motor is given the damping `K_d − K_p·h`
    /// ([`motor_damping`]). The default since session 33 (docs/decisions.md, "Leg PD and solver substeps").
    #[default]
    ExplicitSpring,
    /// rapier's backward Euler on both terms: the spring read at the substep's end, which adds
    /// `K_p·h` to the damping (0.25 N·m·s/rad at K_p 50 and a 5 ms substep, a quarter of K_d).
    /// Every checkpoint trained before session 33 was trained with it.
    Implicit,
}

/// The damping to give rapier's force-based joint motor so that it applies the PD law as `mode`
/// says, over a solver substep of `h` seconds. rapier's motor applies
/// `K_p(q* − q_n) − (d + K_p·h)·q̇_{n+1}` for a damping `d`, so [`LegPd::ExplicitSpring`] passes
/// `d = K_d − K_p·h`, which may be negative: the motor's own coefficients stay positive while
/// `K_d > 0`. A `K_d ≤ 0` has no implicit damping to keep, so it is passed as it is.
pub fn motor_damping(mode: LegPd, kp: f32, kd: f32, h: f32) -> f32 {
    match mode {
        LegPd::ExplicitSpring if kd > 0.0 => kd - kp * h,
        _ => kd,
    }
}

/// How wheels collide. The URDF says cylinder (r 0.086 m, width 0.045 m); a ball of the
/// same radius touches flat and gently curved ground at the same point and is several times
/// cheaper against height-field triangles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WheelShape {
    /// The URDF cylinder.
    Cylinder,
    /// A ball of the wheel's radius.
    Ball,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            dt: 0.005,
            solver_iterations: 1,
            gravity: 9.81,
            ground_friction: 1.0,
            wheel_shape: WheelShape::Cylinder,
            prediction_distance: 0.005,
            friction_in_bias_pass: false,
            pgs_iterations: 2,
            leg_pd: LegPd::ExplicitSpring,
        }
    }
}

/// A startup variation of the robot's physical parameters, see [`World::set_physical`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PhysicalVariation {
    /// Added to the base mass, kg.
    pub base_mass_delta: f32,
    /// Base COM offset in the base frame, m.
    pub base_com_offset: [f32; 3],
    /// Per link (load order): factors on the inertia diagonal; empty = nominal.
    pub inertia_scale: Vec<[f32; 3]>,
    /// Wheel friction coefficient.
    pub wheel_friction: f32,
    /// Wheel restitution.
    pub wheel_restitution: f32,
}

impl Default for PhysicalVariation {
    /// The nominal robot.
    fn default() -> Self {
        Self {
            base_mass_delta: 0.0,
            base_com_offset: [0.0; 3],
            inertia_scale: Vec::new(),
            wheel_friction: 1.0,
            wheel_restitution: 0.0,
        }
    }
}

/// Height of the platform's top surface in the base frame, m (see `assets/go2w.urdf`).
pub const PLATFORM_TOP_Z: f32 = 0.067;

/// The unsecured payload: an upright cylinder resting on the platform (reference §2.2).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PayloadConfig {
    /// Radius, m.
    pub radius: f32,
    /// Height, m.
    pub height: f32,
    /// Mass, kg.
    pub mass: f32,
    /// Friction coefficient, combined with the platform's by multiplication.
    pub friction: f32,
    /// Per-episode uniform ranges that replace the fixed values above (`[payload.randomize]`;
    /// none by default, as in the authors' code).
    pub randomize: PayloadRanges,
}

/// `[lo, hi]` ranges for the payload, drawn at every episode reset; absent = fixed.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PayloadRanges {
    /// Radius, m.
    pub radius: Option<[f32; 2]>,
    /// Height, m.
    pub height: Option<[f32; 2]>,
    /// Mass, kg.
    pub mass: Option<[f32; 2]>,
    /// Friction coefficient.
    pub friction: Option<[f32; 2]>,
}

impl PayloadRanges {
    /// Named ranges, for validation.
    pub fn named(&self) -> [(&'static str, Option<[f32; 2]>); 4] {
        [
            ("radius", self.radius),
            ("height", self.height),
            ("mass", self.mass),
            ("friction", self.friction),
        ]
    }
}

impl Default for PayloadConfig {
    fn default() -> Self {
        Self {
            radius: 0.032,
            height: 0.16,
            mass: 0.5,
            friction: 1.0,
            randomize: PayloadRanges::default(),
        }
    }
}

/// The payload's state relative to the base.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PayloadStatus {
    /// Payload pose (body frame: its axis is +Z).
    pub pose: Pose,
    /// Tilt of its axis from world vertical > 45°, or its centre > 0.15 m below the base
    /// origin (the control-metric evaluation rule).
    pub tipped: bool,
    /// Its centre below the base origin (the success-evaluation rule).
    pub dropped: bool,
}

/// The robot description, loaded, validated and with fixed links merged, once for all
/// worlds.
#[derive(Clone, Debug)]
pub struct RobotModel {
    /// Merged description.
    pub robot: urdf_rs::Robot,
    /// Total mass, kg.
    pub mass: f32,
    /// Name of the root link.
    pub root: String,
}

impl RobotModel {
    /// Loads `path` (see [`load_urdf`]) and merges its fixed links.
    pub fn load(path: &Path) -> Result<Self, SimError> {
        let raw = load_urdf(path, &JOINTS)?;
        let robot = merge_fixed_links(&raw);
        let root = robot
            .links
            .iter()
            .find(|l| !robot.joints.iter().any(|j| j.child.link == l.name))
            .map(|l| l.name.clone())
            .expect("load_urdf checked there is one root");
        Ok(Self {
            mass: total_mass(&robot) as f32,
            robot,
            root,
        })
    }
}

/// The ground: the height-field collider's shape (shared between worlds) and pose, and the
/// vertical-walled blocks standing on it (see [`crate::terrain::Block`]).
#[derive(Clone)]
pub struct Ground {
    /// Shape, usually a height field.
    pub shape: SharedShape,
    /// Pose in the world.
    pub pose: Pose,
    /// Boxes standing on the field.
    pub blocks: Vec<crate::terrain::Block>,
}

/// `user_data` of every ground collider (the field and its blocks), so contact queries can
/// tell the ground from the payload and the robot.
const GROUND_TAG: u128 = 0x6E0D;

impl std::fmt::Debug for Ground {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ground")
            .field("pose", &self.pose)
            .finish_non_exhaustive()
    }
}

impl Ground {
    /// The collider for a height map.
    pub fn from_heightmap(map: &crate::terrain::HeightMap) -> Self {
        let (shape, pose) = map.collider_shape();
        Self {
            shape,
            pose,
            blocks: map.blocks().to_vec(),
        }
    }
}

/// A Go2-W in a rapier world.
pub struct World {
    pipeline: PhysicsPipeline,
    /// Integration parameters (dt, substeps).
    pub params: IntegrationParameters,
    gravity: Vector,
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    root: RigidBodyHandle,
    mb: MultibodyIndex,
    /// Link id of each actuated joint's child, in [`JOINTS`] order.
    link_ids: [usize; 16],
    /// Offset of each actuated joint in the generalised coordinates.
    dof: [usize; 16],
    wheel_colliders: [ColliderHandle; 4],
    /// Colliders of the base (index 0) and of each hip, thigh and calf (1..=12, [`JOINTS`]
    /// leg order), for contact checks.
    body_colliders: Vec<(usize, ColliderHandle)>,
    /// Actuation settings.
    pub act: Actuation,
    /// Per-joint stiffness (legs) used by the motors.
    pub kp: [f32; 16],
    /// Per-joint damping of the PD law (legs) or velocity servo (wheels); the motors get it
    /// through [`motor_damping`].
    pub kd: [f32; 16],
    /// How the legs' PD law is discretised.
    leg_pd: LegPd,
    mass: f32,
    payload: Option<(RigidBodyHandle, PayloadConfig)>,
    /// Every link body with its mass properties as loaded, for [`World::set_physical`]; in
    /// [`World::links`] order.
    nominal: Vec<(RigidBodyHandle, MassProperties)>,
    /// Every link's name, parent and collision shapes.
    links: Vec<LinkInfo>,
    /// Reused displacement buffer, so a reset inside `step` allocates nothing.
    disp: Vec<f32>,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("mass", &self.mass)
            .finish_non_exhaustive()
    }
}

impl World {
    /// Builds the multibody (free base at `base_z`, default pose) on `ground`.
    pub fn new(model: &RobotModel, ground: &Ground, physics: &PhysicsConfig, act: Actuation, base_z: f32) -> Self {
        let robot = &model.robot;
        let mass = model.mass;
        let opts = UrdfLoaderOptions {
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            collider_blueprint: ColliderBuilder::default().density(0.0).friction(1.0),
            shift: Pose::from_translation(Vector::new(0.0, 0.0, base_z)),
            ..Default::default()
        };
        let mut urdf_robot = UrdfRobot::from_robot(robot, opts, Path::new("."));
        let link_names: Vec<String> = urdf_robot
            .links
            .iter()
            .map(|l| robot.links[l.urdf_link_index].name.clone())
            .collect();
        let joint_names: Vec<String> = urdf_robot
            .joints
            .iter()
            .map(|j| robot.joints[j.urdf_joint_index].name.clone())
            .collect();
        // Wheels spin freely: drop their ±999999 rad "limits" (one constraint row each).
        for (j, name) in urdf_robot.joints.iter_mut().zip(&joint_names) {
            if name.ends_with("_foot_joint") {
                j.joint.limit_axes.remove(JointAxesMask::ANG_X);
            }
        }
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut multibody_joints = MultibodyJointSet::new();
        let handles = urdf_robot.insert_using_multibody_joints(
            &mut bodies,
            &mut colliders,
            &mut multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let body_of = |name: &str| -> Option<RigidBodyHandle> {
            link_names.iter().position(|n| n == name).map(|i| handles.links[i].body)
        };
        let root = body_of(&model.root).expect("validated by RobotModel::load");
        let mb = multibody_joints
            .rigid_body_link(root)
            .expect("root is in a multibody")
            .multibody;
        let mut link_ids = [0usize; 16];
        let mut dof = [0usize; 16];
        for (k, name) in JOINTS.iter().enumerate() {
            let ji = joint_names
                .iter()
                .position(|n| n == name)
                .expect("validated by load_urdf");
            let h = handles.joints[ji].joint.expect("tree joints are inserted");
            let (m, id) = multibody_joints.get(h).unwrap();
            link_ids[k] = id;
            dof[k] = m.link(id).unwrap().assembly_id();
        }
        let mut wheel_colliders = [ColliderHandle::invalid(); 4];
        for (k, name) in JOINTS[12..].iter().enumerate() {
            let link = name.trim_end_matches("_joint");
            let li = link_names.iter().position(|n| n == link).expect("wheel link");
            wheel_colliders[k] = handles.links[li].colliders[0].handle;
            if physics.wheel_shape == WheelShape::Ball {
                let r = colliders[wheel_colliders[k]]
                    .shape()
                    .as_cylinder()
                    .map_or(0.086, |c| c.radius);
                colliders[wheel_colliders[k]].set_shape(SharedShape::ball(r));
            }
        }
        let nominal: Vec<(RigidBodyHandle, MassProperties)> = handles
            .links
            .iter()
            .map(|l| {
                // local_mprops is filled lazily by the first step; compute it now
                bodies[l.body].recompute_mass_properties_from_colliders(&colliders);
                (l.body, bodies[l.body].mass_properties().local_mprops)
            })
            .collect();
        let links: Vec<LinkInfo> = link_names
            .iter()
            .enumerate()
            .map(|(li, name)| {
                let parent = robot
                    .joints
                    .iter()
                    .find(|j| &j.child.link == name)
                    .and_then(|j| link_names.iter().position(|n| *n == j.parent.link));
                let shapes = handles.links[li]
                    .colliders
                    .iter()
                    .map(|c| {
                        let col = &colliders[c.handle];
                        let sh = col.shape();
                        let kind = if let Some(b) = sh.as_cuboid() {
                            LinkShape::Cuboid {
                                half: b.half_extents.to_array(),
                            }
                        } else if let Some(cy) = sh.as_cylinder() {
                            LinkShape::Cylinder {
                                radius: cy.radius,
                                half_height: cy.half_height,
                            }
                        } else if let Some(b) = sh.as_ball() {
                            LinkShape::Ball { radius: b.radius }
                        } else {
                            LinkShape::Other
                        };
                        (col.position_wrt_parent().copied().unwrap_or(Pose::IDENTITY), kind)
                    })
                    .collect();
                LinkInfo {
                    name: name.clone(),
                    parent,
                    shapes,
                }
            })
            .collect();
        let mut body_colliders = Vec::new();
        for (li, name) in link_names.iter().enumerate() {
            let slot = if name == &model.root {
                Some(0)
            } else {
                JOINTS[..12]
                    .iter()
                    .position(|j| j.trim_end_matches("_joint") == name)
                    .map(|k| k + 1)
            };
            if let Some(slot) = slot {
                for c in &handles.links[li].colliders {
                    body_colliders.push((slot, c.handle));
                }
            }
        }
        // The authors' materials combine by multiplication (reference §1): with the ground's
        // μ = 1 the wheel's drawn friction is the effective one, and restitution is 0.
        let material = |b: ColliderBuilder| {
            b.friction(physics.ground_friction)
                .restitution(0.0)
                .friction_combine_rule(CoefficientCombineRule::Multiply)
                .restitution_combine_rule(CoefficientCombineRule::Multiply)
                .user_data(GROUND_TAG)
        };
        colliders.insert(material(ColliderBuilder::new(ground.shape.clone()).position(ground.pose)).build());
        for b in &ground.blocks {
            let half = Vector::new((b.x[1] - b.x[0]) / 2.0, (b.y[1] - b.y[0]) / 2.0, b.top / 2.0);
            let centre = Vector::new((b.x[0] + b.x[1]) / 2.0, (b.y[0] + b.y[1]) / 2.0, b.top / 2.0);
            colliders.insert(material(ColliderBuilder::cuboid(half.x, half.y, half.z).translation(centre)).build());
        }

        let mut params = IntegrationParameters {
            dt: physics.dt,
            ..Default::default()
        };
        params.num_solver_iterations = physics.solver_iterations;
        params.max_ccd_substeps = 0;
        params.friction_in_bias_pass = physics.friction_in_bias_pass;
        params.num_internal_pgs_iterations = physics.pgs_iterations;
        params.normalized_prediction_distance = physics.prediction_distance;
        let mut w = Self {
            pipeline: PhysicsPipeline::new(),
            params,
            gravity: Vector::new(0.0, 0.0, -physics.gravity),
            islands: IslandManager::new(),
            broad_phase: DefaultBroadPhase::new(),
            narrow_phase: NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints,
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            root,
            mb,
            link_ids,
            dof,
            wheel_colliders,
            body_colliders,
            kp: [act.leg_kp; 16],
            kd: std::array::from_fn(|k| if k < 12 { act.leg_kd } else { act.wheel_kd }),
            act,
            leg_pd: physics.leg_pd,
            mass,
            payload: None,
            nominal,
            links,
            disp: Vec::new(),
        };
        w.configure_motors();
        let q0 = w.act.q0;
        w.set_joint_state(&q0, &[0.0; 16]);
        w
    }

    /// Total mass of the robot (kg): as loaded, or as last set by [`World::set_physical`].
    pub fn mass(&self) -> f32 {
        self.mass
    }

    /// Number of link bodies (the length [`PhysicalVariation::inertia_scale`] may have).
    pub fn link_count(&self) -> usize {
        self.nominal.len()
    }

    /// Applies a startup variation of the physical parameters on top of the nominal model
    /// (reference §10). Calling it again replaces the previous variation; it never compounds.
    ///
    /// The base mass changes by `base_mass_delta` with its inertia scaled by the same ratio;
    /// the base COM moves by `base_com_offset` (base frame); each link's inertia tensor has
    /// its diagonal (xx, yy, zz, link frame) scaled by `inertia_scale[link]`; the wheels get
    /// `wheel_friction` and `wheel_restitution` (multiplied with the ground's, see [`World::new`]).
    ///
    /// # Panics
    /// If `inertia_scale` is neither empty nor [`World::link_count`] long.
    pub fn set_physical(&mut self, v: &PhysicalVariation) {
        assert!(
            v.inertia_scale.is_empty() || v.inertia_scale.len() == self.nominal.len(),
            "set_physical: inertia_scale length"
        );
        let mut total = 0.0;
        for (k, &(h, nominal)) in self.nominal.iter().enumerate() {
            let mut inertia = nominal.reconstruct_inertia_matrix();
            if let Some(s) = v.inertia_scale.get(k) {
                inertia.x_axis.x *= s[0];
                inertia.y_axis.y *= s[1];
                inertia.z_axis.z *= s[2];
            }
            let mut com = nominal.local_com;
            let mut mass = nominal.mass();
            if h == self.root {
                let m = (mass + v.base_mass_delta).max(0.1 * mass);
                inertia *= m / mass;
                mass = m;
                com += Vector::from_array(v.base_com_offset);
            }
            total += mass;
            let props = MassProperties::with_inertia_matrix(com, mass, inertia);
            self.bodies[h].set_additional_mass_properties(props, true);
        }
        self.mass = total;
        for &c in &self.wheel_colliders {
            let col = &mut self.colliders[c];
            col.set_friction(v.wheel_friction);
            col.set_restitution(v.wheel_restitution);
        }
    }

    /// Whether the last physics step solved the robot's constraint rows with the vendored
    /// rapier's tree-sparse mass-matrix inverse (vendor/rapier3d/LOCOWM-PATCH.md) rather than
    /// its dense LU fallback: a speed property, checked by the tests.
    pub fn uses_tree_mass_solver(&self) -> bool {
        self.multibody().uses_tree_mass_solver()
    }

    fn multibody(&self) -> &Multibody {
        self.multibody_joints.get_multibody(self.mb).unwrap()
    }

    fn multibody_mut(&mut self) -> &mut Multibody {
        self.multibody_joints.get_multibody_mut(self.mb).unwrap()
    }

    /// The solver substep, s: what rapier's motors integrate over.
    fn substep(&self) -> f32 {
        self.params.dt / self.params.num_solver_iterations as f32
    }

    fn configure_motors(&mut self) {
        let act = self.act.clone();
        let ids = self.link_ids;
        let leg_kd = motor_damping(self.leg_pd, act.leg_kp, act.leg_kd, self.substep());
        let mb = self.multibody_mut();
        mb.damping_mut().fill(0.0);
        for (k, &id) in ids.iter().enumerate() {
            let data = &mut mb.link_mut(id).unwrap().joint.data;
            data.set_motor_model(JointAxis::AngX, MotorModel::ForceBased);
            data.set_motor_max_force(JointAxis::AngX, act.effort_limit);
            if k < 12 {
                data.set_motor(JointAxis::AngX, act.q0[k], 0.0, act.leg_kp, leg_kd);
            } else {
                data.set_motor_velocity(JointAxis::AngX, 0.0, act.wheel_kd);
            }
        }
    }

    /// Sets joint positions and velocities ([`JOINTS`] order), keeping the base pose.
    pub fn set_joint_state(&mut self, q: &[f32; 16], qd: &[f32; 16]) {
        let (ids, dof) = (self.link_ids, self.dof);
        let mb = self.multibody_joints.get_multibody_mut(self.mb).unwrap();
        let disp = &mut self.disp;
        disp.clear();
        disp.resize(mb.ndofs(), 0.0);
        for k in 0..16 {
            let cur = mb.link(ids[k]).unwrap().joint().coords()[3];
            disp[dof[k]] = q[k] - cur;
        }
        mb.apply_displacements(disp);
        let mut v = mb.generalized_velocity_mut();
        for k in 0..16 {
            v[dof[k]] = qd[k];
        }
        mb.forward_kinematics(&self.bodies, true);
        mb.update_rigid_bodies(&mut self.bodies, true);
        self.move_link_colliders();
    }

    /// Sets the motor targets: leg positions (rad) for the first 12 entries, wheel
    /// velocities (rad/s) for the last 4.
    pub fn set_targets(&mut self, targets: &[f32; 16]) {
        let (ids, kp, kd, mode, h) = (self.link_ids, self.kp, self.kd, self.leg_pd, self.substep());
        let mb = self.multibody_mut();
        for (k, &id) in ids.iter().enumerate() {
            let data = &mut mb.link_mut(id).unwrap().joint.data;
            if k < 12 {
                data.set_motor(
                    JointAxis::AngX,
                    targets[k],
                    0.0,
                    kp[k],
                    motor_damping(mode, kp[k], kd[k], h),
                );
            } else {
                data.set_motor_velocity(JointAxis::AngX, targets[k], kd[k]);
            }
        }
    }

    /// The torque each motor applies for `targets` at joint state `(q, qd)`: the PD law
    /// `kp(q* − q) − kd·q̇` (legs) or `kd(ω* − q̇)` (wheels), clipped to the effort limit
    /// (the nominal law, whichever [`LegPd`] discretises it).
    /// rapier integrates the same law implicitly and exposes no motor impulse, so this is
    /// evaluated on the state after the step (docs/decisions.md, "Applied torques").
    pub fn motor_torques(&self, targets: &[f32; 16], q: &[f32; 16], qd: &[f32; 16]) -> [f32; 16] {
        let lim = self.act.effort_limit;
        std::array::from_fn(|k| {
            let t = if k < 12 {
                self.kp[k] * (targets[k] - q[k]) - self.kd[k] * qd[k]
            } else {
                self.kd[k] * (targets[k] - qd[k])
            };
            t.clamp(-lim, lim)
        })
    }

    /// Places the base (link frame) at `pose` with COM velocity `linvel` and angular
    /// velocity `angvel` (world frame), and the joints at `q`, `qd`; clears user forces.
    pub fn reset_state(&mut self, pose: Pose, linvel: Vector, angvel: Vector, q: &[f32; 16], qd: &[f32; 16]) {
        self.bodies[self.root].set_position(pose, true);
        self.set_joint_state(q, qd);
        let mb = self.multibody_joints.get_multibody_mut(self.mb).unwrap();
        let mut v = mb.generalized_velocity_mut();
        for k in 0..3 {
            v[k] = linvel[k];
            v[3 + k] = angvel[k];
        }
        // the poses are set_joint_state's (it moved the colliders); only the velocities changed
        mb.forward_kinematics(&self.bodies, true);
        mb.update_rigid_bodies(&mut self.bodies, true);
        let rb = &mut self.bodies[self.root];
        rb.reset_forces(false);
        rb.reset_torques(false);
    }

    /// Puts every link's colliders on its body. rapier moves a body's colliders before the next
    /// step only when that body's own position setter ran; `Multibody::update_rigid_bodies`
    /// moves the links' bodies without it, so after a reset the colliders stayed where the
    /// last episode ended and the first step collided those ghosts with the ground
    /// (`tests/physics.rs`, `a_reset_leaves_nothing_of_the_last_episode`).
    fn move_link_colliders(&mut self) {
        for (h, _) in &self.nominal {
            let rb = &self.bodies[*h];
            let pose = *rb.position();
            for &c in rb.colliders() {
                let col = &mut self.colliders[c];
                if let Some(rel) = col.position_wrt_parent().copied() {
                    col.set_position(pose * rel);
                }
            }
        }
    }

    /// Adds the payload to the world (once) and places it on the platform.
    pub fn add_payload(&mut self, cfg: &PayloadConfig) {
        if self.payload.is_none() {
            let body = self.bodies.insert(RigidBodyBuilder::dynamic().can_sleep(false).build());
            // rapier cylinders stand along local Y; turn the axis to the body's +Z
            let col = ColliderBuilder::cylinder(cfg.height / 2.0, cfg.radius)
                .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
                .mass(cfg.mass)
                .friction(cfg.friction)
                .friction_combine_rule(CoefficientCombineRule::Multiply)
                .restitution_combine_rule(CoefficientCombineRule::Multiply)
                .build();
            self.colliders.insert_with_parent(col, body, &mut self.bodies);
            self.payload = Some((body, cfg.clone()));
        }
        self.reset_payload();
    }

    /// Gives the payload (added if there is none) the size, mass and friction of `cfg`, and puts
    /// it back on the platform. The collider is edited in place: no allocation once it exists.
    pub fn set_payload(&mut self, cfg: &PayloadConfig) {
        let Some((h, _)) = self.payload.clone() else {
            self.add_payload(cfg);
            return;
        };
        let c = self.bodies[h].colliders()[0];
        let col = &mut self.colliders[c];
        col.set_shape(SharedShape::cylinder(cfg.height / 2.0, cfg.radius));
        col.set_mass(cfg.mass);
        col.set_friction(cfg.friction);
        if let Some((_, stored)) = self.payload.as_mut() {
            stored.radius = cfg.radius;
            stored.height = cfg.height;
            stored.mass = cfg.mass;
            stored.friction = cfg.friction;
        }
        self.reset_payload();
    }

    /// The payload's current size, mass and friction, if there is one.
    pub fn payload_config(&self) -> Option<&PayloadConfig> {
        self.payload.as_ref().map(|(_, c)| c)
    }

    /// Puts the payload upright on the platform surface, at rest, aligned with the base.
    pub fn reset_payload(&mut self) {
        let Some((h, cfg)) = self.payload.clone() else { return };
        let base = self.base_pose();
        let centre = base * Vector::new(0.0, 0.0, PLATFORM_TOP_Z + cfg.height / 2.0 + 0.001);
        let rb = &mut self.bodies[h];
        rb.set_position(Pose::from_parts(centre, base.rotation), true);
        rb.set_linvel(Vector::ZERO, true);
        rb.set_angvel(Vector::ZERO, true);
    }

    /// The payload's pose and flags, if there is one.
    pub fn payload_status(&self) -> Option<PayloadStatus> {
        let (h, _) = self.payload.as_ref()?;
        let pose = *self.bodies[*h].position();
        let axis = pose.rotation * Vector::Z;
        let base_z = self.base_pose().translation.z;
        let z = pose.translation.z;
        Some(PayloadStatus {
            pose,
            tipped: axis.z < std::f32::consts::FRAC_1_SQRT_2 || z < base_z - 0.15,
            dropped: z < base_z,
        })
    }

    /// Adds `dv` to the base's linear velocity (a velocity push).
    pub fn add_base_velocity(&mut self, dv: Vector) {
        let mb = self.multibody_mut();
        let mut v = mb.generalized_velocity_mut();
        for k in 0..3 {
            v[k] += dv[k];
        }
    }

    /// Sets the external force and torque (world frame) on the base for the next steps,
    /// replacing the previous ones (rapier keeps user forces until reset).
    pub fn set_base_wrench(&mut self, force: Vector, torque: Vector) {
        let rb = &mut self.bodies[self.root];
        rb.reset_forces(false);
        rb.reset_torques(false);
        rb.add_force(force, false);
        rb.add_torque(torque, false);
    }

    /// Largest ground-contact force magnitude (N) on the base (slot 0) and on each hip, thigh
    /// and calf (slots 1..=12) over the last step.
    pub fn body_contact_forces(&self, out: &mut [f32; 13]) {
        out.fill(0.0);
        for &(slot, c) in &self.body_colliders {
            // only the ground counts: the payload resting on the platform is not a fall
            for pair in self.ground_pairs(c) {
                let f = pair.total_impulse_magnitude() / self.params.dt;
                out[slot] = out[slot].max(f);
            }
        }
    }

    /// The contact pairs between collider `c` and any ground collider.
    fn ground_pairs(&self, c: ColliderHandle) -> impl Iterator<Item = &ContactPair> {
        self.narrow_phase.contact_pairs_with(c).filter(move |p| {
            let other = if p.collider1 == c { p.collider2 } else { p.collider1 };
            self.colliders.get(other).is_some_and(|o| o.user_data == GROUND_TAG)
        })
    }

    /// The wheels' ground contacts as rapier combined them: `(friction, restitution)` of the
    /// first manifold of each wheel touching the ground.
    pub fn wheel_contact_materials(&self) -> [Option<(f32, f32)>; 4] {
        std::array::from_fn(|k| {
            self.ground_pairs(self.wheel_colliders[k])
                .flat_map(|p| p.manifolds().iter())
                .find(|m| !m.points.is_empty())
                .map(|m| (m.data.friction, m.data.restitution))
        })
    }

    /// Whether any body state is non-finite.
    pub fn is_finite(&self) -> bool {
        let mb = self.multibody();
        let p = self.bodies[self.root].position();
        mb.generalized_velocity().iter().all(|v| v.is_finite()) && p.translation.is_finite() && p.rotation.is_finite()
    }

    /// One physics step.
    pub fn step(&mut self) {
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    /// The height-field colliders (the shared ground), by handle.
    fn height_field_colliders(&self) -> Vec<ColliderHandle> {
        self.colliders
            .iter()
            .filter(|(_, c)| c.user_data == GROUND_TAG && c.shape().as_heightfield().is_some())
            .map(|(h, _)| h)
            .collect()
    }

    /// The world's physics state, for a bit-identical resume ([`WorldState`]). The shared
    /// height field is left out: for the copy it is swapped for a placeholder and back, which
    /// marks the ground collider changed for the next step. A run takes its snapshots whether
    /// or not it is later resumed, so the interrupted and the uninterrupted run make that same
    /// step (`world_snapshot_restore_is_bit_identical`).
    pub fn snapshot(&mut self) -> WorldState {
        let ground = self.height_field_colliders();
        let mut fields = Vec::with_capacity(ground.len());
        for &h in &ground {
            let c = self.colliders.get_mut(h).expect("a live handle");
            fields.push(c.shared_shape().clone());
            c.set_shape(SharedShape::ball(GROUND_PLACEHOLDER_RADIUS));
        }
        let state = WorldState {
            bodies: self.bodies.clone(),
            colliders: self.colliders.clone(),
            multibody_joints: self.multibody_joints.clone(),
            impulse_joints: self.impulse_joints.clone(),
            islands: self.islands.clone(),
            broad_phase: self.broad_phase.clone(),
            narrow_phase: self.narrow_phase.clone(),
            kp: self.kp,
            kd: self.kd,
            mass: self.mass,
            payload: self.payload.clone(),
        };
        for (&h, shape) in ground.iter().zip(fields) {
            self.colliders.get_mut(h).expect("a live handle").set_shape(shape);
        }
        state
    }

    /// Restores a [`World::snapshot`] into this world, which must have been built from the
    /// same robot, ground and physics settings: the ground's height field stays this world's
    /// (the caller checks that the terrain is the same; a different set of bodies or ground
    /// colliders is refused here).
    pub fn restore(&mut self, state: WorldState) -> Result<(), SimError> {
        let ground: Vec<(ColliderHandle, SharedShape)> = self
            .height_field_colliders()
            .into_iter()
            .map(|h| (h, self.colliders[h].shared_shape().clone()))
            .collect();
        let WorldState {
            bodies,
            mut colliders,
            multibody_joints,
            impulse_joints,
            islands,
            broad_phase,
            narrow_phase,
            kp,
            kd,
            mass,
            payload,
        } = state;
        for (h, shape) in ground {
            let placeholder = colliders.get(h).is_some_and(|c| {
                c.user_data == GROUND_TAG
                    && c.shape()
                        .as_ball()
                        .is_some_and(|b| b.radius == GROUND_PLACEHOLDER_RADIUS)
            });
            if !placeholder {
                return Err(SimError::State(
                    "the snapshot's ground colliders are not this world's (another terrain or robot)".into(),
                ));
            }
            colliders.get_mut(h).expect("checked").set_shape(shape);
        }
        if bodies.len() != self.bodies.len() || !bodies.contains(self.root) {
            return Err(SimError::State("the snapshot's bodies are not this robot's".into()));
        }
        self.bodies = bodies;
        self.colliders = colliders;
        self.multibody_joints = multibody_joints;
        self.impulse_joints = impulse_joints;
        self.islands = islands;
        self.broad_phase = broad_phase;
        self.narrow_phase = narrow_phase;
        self.kp = kp;
        self.kd = kd;
        self.mass = mass;
        self.payload = payload;
        // the pipeline holds only scratch space; a fresh one steps as the old would
        self.pipeline = PhysicsPipeline::new();
        Ok(())
    }

    /// The robot's links: names, parents and collision shapes (index = position here).
    pub fn links(&self) -> &[LinkInfo] {
        &self.links
    }

    /// Each link's pose in the world, in [`World::links`] order, into `out`.
    pub fn link_poses(&self, out: &mut Vec<Pose>) {
        out.clear();
        out.extend(self.nominal.iter().map(|(h, _)| *self.bodies[*h].position()));
    }

    /// Base pose (link frame) in the world.
    pub fn base_pose(&self) -> Pose {
        *self.bodies[self.root].position()
    }

    /// Base COM linear velocity and angular velocity, world frame.
    pub fn base_velocity(&self) -> (Vector, Vector) {
        let v = self.multibody().generalized_velocity();
        (Vector::new(v[0], v[1], v[2]), Vector::new(v[3], v[4], v[5]))
    }

    /// Joint positions and velocities in [`JOINTS`] order.
    pub fn joint_state(&self) -> ([f32; 16], [f32; 16]) {
        let mb = self.multibody();
        let v = mb.generalized_velocity();
        let mut q = [0.0; 16];
        let mut qd = [0.0; 16];
        for k in 0..16 {
            q[k] = mb.link(self.link_ids[k]).unwrap().joint().coords()[3];
            qd[k] = v[self.dof[k]];
        }
        (q, qd)
    }

    /// Contact force on each wheel from the ground (world frame, N), over the last step.
    pub fn wheel_contact_forces(&self) -> [Vector; 4] {
        let mut out = [Vector::ZERO; 4];
        for (k, &wheel) in self.wheel_colliders.iter().enumerate() {
            for pair in self.ground_pairs(wheel) {
                let sign = if pair.collider1 == wheel { -1.0 } else { 1.0 };
                out[k] += pair.total_impulse() * (sign / self.params.dt);
            }
        }
        out
    }
}
