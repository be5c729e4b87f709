//! The legs' PD discretisation (`LegPd`, docs/decisions.md "Leg PD and solver substeps"): the damping handed to
//! rapier's force-based motor, and what one rapier step then does to a single joint, both
//! against hand-computed values.

use locowm_sim::{LegPd, motor_damping};
use rapier3d::prelude::*;

#[test]
fn motor_damping_takes_the_springs_share_off_the_damping() {
    // K_p 50, K_d 1: the 5 ms substep's K_p·h is 0.25, a 2.5 ms one's 0.125
    assert_eq!(motor_damping(LegPd::ExplicitSpring, 50.0, 1.0, 0.005), 0.75);
    assert_eq!(motor_damping(LegPd::ExplicitSpring, 50.0, 1.0, 0.0025), 0.875);
    // the coarse option's 10 ms, with the randomisation's weakest damping and stiffest spring
    let d = motor_damping(LegPd::ExplicitSpring, 60.0, 0.8, 0.01);
    assert!((d - 0.2).abs() < 1e-6, "{d}");
    // below zero is allowed: the motor's coefficients use d + K_p·h = K_d
    assert!((motor_damping(LegPd::ExplicitSpring, 50.0, 0.1, 0.005) + 0.15).abs() < 1e-6);
    assert_eq!(motor_damping(LegPd::Implicit, 50.0, 1.0, 0.005), 1.0);
    // no damping to keep: passed as it is, never made negative
    assert_eq!(motor_damping(LegPd::ExplicitSpring, 50.0, 0.0, 0.005), 0.0);
    assert_eq!(motor_damping(LegPd::ExplicitSpring, 0.0, 0.5, 0.005), 0.5);
}

/// One revolute joint on a fixed root, no gravity: a body of moment of inertia `inertia` about
/// the axis, at angle 0 turning at `v0`, with a force-based motor towards `target`. Returns
/// the joint's velocity and angle after one rapier step of `h` (one substep).
fn one_step(mode: LegPd, kp: f32, kd: f32, inertia: f32, v0: f32, target: f32, h: f32) -> (f32, f32) {
    let mut bodies = RigidBodySet::new();
    let mut colliders = ColliderSet::new();
    let root = bodies.insert(RigidBodyBuilder::fixed());
    let props = MassProperties::new(Vector::ZERO, 1.0, Vector::new(inertia, inertia, inertia));
    let link = bodies.insert(RigidBodyBuilder::dynamic().additional_mass_properties(props));
    let joint = RevoluteJointBuilder::new(Vector::X)
        .motor_model(MotorModel::ForceBased)
        .motor_position(target, kp, motor_damping(mode, kp, kd, h))
        .motor_max_force(1e6);
    let mut multibody_joints = MultibodyJointSet::new();
    let handle = multibody_joints.insert(root, link, joint, true).unwrap();
    // rapier gives the fixed root six DoFs until the first step drops them; the joint's is
    // after them
    {
        let (mb, id) = multibody_joints.get_mut(handle).unwrap();
        assert_eq!(mb.ndofs(), 7, "a fixed root's six DoFs and one revolute joint");
        let dof = mb.link(id).unwrap().assembly_id();
        mb.generalized_velocity_mut()[dof] = v0;
        // rapier's default joint damping (0.1) off, as `World` sets it
        mb.damping_mut().fill(0.0);
    };
    let params = IntegrationParameters {
        dt: h,
        num_solver_iterations: 1,
        ..Default::default()
    };
    let mut pipeline = PhysicsPipeline::new();
    let (mut islands, mut broad_phase, mut narrow_phase) =
        (IslandManager::new(), DefaultBroadPhase::new(), NarrowPhase::new());
    let (mut impulse_joints, mut ccd, mut soft) = (ImpulseJointSet::new(), CCDSolver::new(), SoftBodySet::new());
    pipeline.step(
        Vector::ZERO,
        &params,
        &mut islands,
        &mut broad_phase,
        &mut narrow_phase,
        &mut bodies,
        &mut colliders,
        &mut impulse_joints,
        &mut multibody_joints,
        &mut soft,
        &mut ccd,
        &(),
        &(),
    );
    let (mb, id) = multibody_joints.get(handle).unwrap();
    assert_eq!(mb.ndofs(), 1, "the step dropped the fixed root's DoFs");
    let dof = mb.link(id).unwrap().assembly_id();
    (mb.generalized_velocity()[dof], mb.link(id).unwrap().joint().coords()[3])
}

/// rapier's motor with damping d applies K_p(q* − q_n) − (d + K_p·h)·q̇_{n+1}, so with
/// `motor_damping` the explicit-spring mode is I(v⁺ − v) = h[K_p(q* − q) − K_d v⁺] and the
/// implicit mode adds K_p·h to K_d. Hand-computed for I 0.02 kg·m², K_p 50, K_d 1, h 5 ms,
/// v 0.4 rad/s, q* 0.1 rad, q 0:
/// - explicit spring: v⁺ = (0.02·0.4 + 0.005·50·0.1) / (0.02 + 0.005·1) = 0.033 / 0.025 = 1.32;
/// - implicit: v⁺ = 0.033 / (0.02 + 0.005·1.25) = 0.033 / 0.02625 = 1.257142…;
///
/// and q⁺ = h·v⁺ (semi-implicit Euler).
#[test]
fn one_rapier_step_applies_the_pd_law_each_mode_says() {
    for (mode, want) in [(LegPd::ExplicitSpring, 1.32f32), (LegPd::Implicit, 0.033 / 0.02625)] {
        let (v, q) = one_step(mode, 50.0, 1.0, 0.02, 0.4, 0.1, 0.005);
        assert!((v - want).abs() < 1e-4, "{mode:?}: v⁺ {v}, hand-computed {want}");
        assert!((q - 0.005 * v).abs() < 1e-6, "{mode:?}: q⁺ {q}, h·v⁺ {}", 0.005 * v);
    }
    // the spring alone (K_d = 0, passed unchanged): backward Euler, I v⁺ = h K_p (q* − h v⁺)
    let (v, _) = one_step(LegPd::ExplicitSpring, 50.0, 0.0, 0.02, 0.0, 0.1, 0.005);
    let want = 0.005 * 50.0 * 0.1 / (0.02 + 0.005 * 0.005 * 50.0);
    assert!((v - want).abs() < 1e-4, "v⁺ {v}, hand-computed {want}");
}
