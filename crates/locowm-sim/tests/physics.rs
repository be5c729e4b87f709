//! Physics against known figures (MuJoCo on the same URDF; reference §1): mass, stance
//! height, wheel load, v = ω·r.

use locowm_sim::terrain::{HeightMap, TerrainGrid};
use locowm_sim::{Actuation, EnvConfig, Ground, PhysicalVariation, PhysicsConfig, RobotModel, World, default_urdf};
use rapier3d::prelude::*;

fn standing_world() -> World {
    standing_world_at(DT_FINE)
}

/// The default physics step, 5 ms (4 per 20 ms control step).
const DT_FINE: f32 = 0.005;
/// The coarse option of issue 22, 10 ms (`EnvConfig::coarse_stepping`: `physics_dt = 0.01`,
/// `decimation = 2`, `pgs_iterations = 4`, `prediction_distance = 0.01`): every
/// check against a MuJoCo or hand-computed figure below runs at both steps ([`at_both_steps`]).
const DT_COARSE: f32 = 0.01;

fn standing_world_at(dt: f32) -> World {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let ground = Ground::from_heightmap(&TerrainGrid::flat().build());
    World::new(&model, &ground, &physics_at(dt), Actuation::default(), 0.45)
}

/// The physics settings of a step: the default, or the coarse option's (its PGS iterations too).
fn physics_at(dt: f32) -> PhysicsConfig {
    let env = EnvConfig::default();
    let env = if dt == DT_COARSE { env.coarse_stepping() } else { env };
    assert_eq!(env.physics_dt, dt);
    env.physics()
}

/// Physics steps in `seconds` at the world's step.
fn steps_in(w: &World, seconds: f32) -> usize {
    (seconds / w.params.dt).round() as usize
}

/// `#[test]` wrappers running each named check (a `fn(dt)`) at 5 ms and at 10 ms.
macro_rules! at_both_steps {
    ($($check:ident),* $(,)?) => {
        mod at_5_ms {
            $(#[test]
            fn $check() {
                super::$check(super::DT_FINE)
            })*
        }
        mod at_10_ms {
            $(#[test]
            fn $check() {
                super::$check(super::DT_COARSE)
            })*
        }
    };
}

at_both_steps!(
    stands_at_the_default_pose,
    keeps_its_stance_for_15_seconds,
    wheels_carry_the_weight,
    physical_variation_changes_the_weight_and_does_not_compound,
    drives_at_omega_times_r,
    recovers_from_a_lateral_push,
    wheel_and_ground_materials_multiply,
    the_robot_stands_on_a_bridge_block,
    rolls_over_standing_astride_a_bridge_edge,
    a_reset_leaves_nothing_of_the_last_episode,
    loses_speed_on_the_rough_tiles_as_mujoco_does,
);

/// The collider is the sampled map: ray casts onto it hit where `height_at` says.
#[test]
fn heightfield_collider_matches_sampled_heights() {
    let mut g = TerrainGrid::stage1();
    g.rows = 2;
    g.columns = g.columns[6..9].to_vec();
    let map: HeightMap = g.build();
    let ground = Ground::from_heightmap(&map);
    let mut worst = 0.0f32;
    for k in 0..400 {
        let x = -6.0 + (k % 20) as f32 * 0.61;
        let y = -10.0 + (k / 20) as f32 * 0.97;
        let ray = Ray::new(Vector::new(x, y, 5.0), Vector::new(0.0, 0.0, -1.0));
        let toi = ground
            .shape
            .cast_ray(&ground.pose, &ray, 20.0, true)
            .expect("ray hits the field");
        worst = worst.max((5.0 - toi - map.height_at(x, y)).abs());
    }
    assert!(worst < 1e-4, "ray-cast vs sampled height differ by {worst}");
    assert!(map.h.iter().any(|&h| h > 0.01), "the test map has relief");
}

#[test]
fn total_mass_is_nominal() {
    let w = standing_world();
    assert!((w.mass() - 19.806).abs() < 0.01, "mass {}", w.mass());
}

fn settle(w: &mut World, seconds: f32) {
    for _ in 0..steps_in(w, seconds) {
        w.step();
    }
}

fn pitch_roll(w: &World) -> (f32, f32) {
    let (_, pitch, roll) = w.base_pose().rotation.to_euler(rapier3d::glamx::EulerRot::ZYX);
    (pitch, roll)
}

/// MuJoCo: base at 0.38–0.39 m within 2 s, drifting < 1 cm/s.
fn stands_at_the_default_pose(dt: f32) {
    let mut w = standing_world_at(dt);
    settle(&mut w, 2.0);
    let z0 = w.base_pose().translation.z;
    settle(&mut w, 0.5);
    let z1 = w.base_pose().translation.z;
    assert!((0.38..=0.39).contains(&z1), "stance height {z1}");
    assert!(((z1 - z0) / 0.5).abs() < 0.01, "drift {} m/s", (z1 - z0) / 0.5);
    let (pitch, roll) = pitch_roll(&w);
    // MuJoCo pitches −1.80° at 3 s (bench/python/mujoco_stand.py); within 1° of it, level in roll
    assert!(
        (pitch.to_degrees() + 1.80).abs() < 1.0 && roll.abs() < 0.02,
        "pitch {pitch} roll {roll}"
    );
}

/// Standing still, the ground carries the whole weight: Σ wheel normal force = m·g ± 2 %.
/// Standing for 15 s with zero action. MuJoCo 4.0.1 on the same URDF, gains and 5 ms step
/// (`bench/python/mujoco_stand.py`): base 0.3825 m, pitch −1.97°, hips within ±0.043 rad at
/// 15 s. With friction solved only in rapier's relax pass and one solver iteration, the
/// wheels crept sideways and the front hips splayed to ±0.5 rad (pitch +10°, base 0.35 m):
/// this test is what caught it.
fn keeps_its_stance_for_15_seconds(dt: f32) {
    let mut w = standing_world_at(dt);
    settle(&mut w, 15.0);
    let (q, _) = w.joint_state();
    let z = w.base_pose().translation.z;
    let (pitch, roll) = pitch_roll(&w);
    let hips = (0..4).map(|leg| q[3 * leg].abs()).fold(0.0f32, f32::max);
    eprintln!(
        "{} ms: height {z:.4} m, pitch {:.2}°, hips within {hips:.3} rad at 15 s",
        dt * 1000.0,
        pitch.to_degrees()
    );
    assert!((0.375..0.395).contains(&z), "height {z}");
    assert!(
        pitch.abs() < 3f32.to_radians() && roll.abs() < 1f32.to_radians(),
        "pitch {pitch} roll {roll}"
    );
    for leg in 0..4 {
        assert!(q[3 * leg].abs() < 0.06, "hip {leg} splayed to {} rad", q[3 * leg]);
    }
    let (v, _) = w.base_velocity();
    assert!(v.length() < 0.01, "still moving at {v:?}");
}

fn wheels_carry_the_weight(dt: f32) {
    let mut w = standing_world_at(dt);
    settle(&mut w, 2.0);
    let mut sum = 0.0;
    for _ in 0..20 {
        w.step();
        sum += w.wheel_contact_forces().iter().map(|f| f.z).sum::<f32>();
    }
    let fz = sum / 20.0;
    let mg = w.mass() * 9.81;
    assert!((fz - mg).abs() < 0.02 * mg, "Σ normal force {fz} vs m·g {mg}");
}

fn mean_wheel_load(w: &mut World) -> f32 {
    let mut sum = 0.0;
    for _ in 0..20 {
        w.step();
        sum += w.wheel_contact_forces().iter().map(|f| f.z).sum::<f32>();
    }
    sum / 20.0
}

/// A startup variation changes what the ground carries: +2 kg on the base weighs 2·g more, a
/// shifted COM and scaled inertias leave the weight alone, and a second variation replaces
/// the first instead of adding to it.
fn physical_variation_changes_the_weight_and_does_not_compound(dt: f32) {
    let mut w = standing_world_at(dt);
    let heavy = PhysicalVariation {
        base_mass_delta: 2.0,
        base_com_offset: [0.03, -0.02, 0.01],
        inertia_scale: vec![[1.4, 0.6, 1.1]; w.link_count()],
        wheel_friction: 0.7,
        wheel_restitution: 0.2,
    };
    w.set_physical(&heavy);
    assert!((w.mass() - 21.806).abs() < 0.01, "mass {}", w.mass());
    settle(&mut w, 2.0);
    let fz = mean_wheel_load(&mut w);
    assert!((fz - 21.806 * 9.81).abs() < 0.02 * 21.806 * 9.81, "Σ normal force {fz}");
    w.set_physical(&PhysicalVariation {
        base_mass_delta: -1.0,
        ..PhysicalVariation::default()
    });
    assert!((w.mass() - 18.806).abs() < 0.01, "replaces, not adds: {}", w.mass());
    settle(&mut w, 1.0);
    let fz = mean_wheel_load(&mut w);
    assert!((fz - 18.806 * 9.81).abs() < 0.02 * 18.806 * 9.81, "Σ normal force {fz}");
}

/// Wheels ramped to 10 rad/s over 1 s roll at v = ω·r = 0.86 m/s (± 0.03), level.
fn drives_at_omega_times_r(dt: f32) {
    let mut w = standing_world_at(dt);
    settle(&mut w, 1.0);
    let mut targets = Actuation::default().q0;
    for i in 0..steps_in(&w, 3.0) {
        let omega = 10.0 * ((i + 1) as f32 * dt).min(1.0);
        for t in &mut targets[12..] {
            *t = omega;
        }
        w.set_targets(&targets);
        w.step();
    }
    let (v, _) = w.base_velocity();
    let (pitch, _) = pitch_roll(&w);
    assert!((v.x - 0.86).abs() < 0.03, "forward speed {}", v.x);
    assert!(v.y.abs() < 0.05, "lateral drift {}", v.y);
    assert!(pitch.abs() < 0.05, "pitch {pitch}");
}

/// A 100 N lateral push on the base for 0.1 s, standing at the default pose once the drop has
/// settled (2.5 s): the robot stays upright, returns to its stance height and to MuJoCo's pitch.
/// MuJoCo (`python bench/python/mujoco_stand.py assets/go2w.urdf 5.6 0 0 --push-at 2.5 --every
/// 0.5`) pitches from −1.99° to −3.76° and is back at −2.52° 3 s after the push, still recovering;
/// ours settles into −3.0° (docs/results.md, "Physics checks").
fn recovers_from_a_lateral_push(dt: f32) {
    let mut w = standing_world_at(dt);
    settle(&mut w, 2.5);
    let z_stance = w.base_pose().translation.z;
    let (pitch_stance, _) = pitch_roll(&w);
    let mut worst_roll = 0.0f32;
    let mut peak_vy = 0.0f32;
    let push_steps = steps_in(&w, 0.1);
    for i in 0..steps_in(&w, 3.0) {
        let f = if i < push_steps {
            Vector::new(0.0, 100.0, 0.0)
        } else {
            Vector::ZERO
        };
        w.set_base_wrench(f, Vector::ZERO);
        w.step();
        worst_roll = worst_roll.max(pitch_roll(&w).1.abs());
        peak_vy = peak_vy.max(w.base_velocity().0.y);
    }
    // the push is felt: 10 N·s on 19.8 kg is up to 0.5 m/s
    assert!(peak_vy > 0.2, "push had no effect: peak lateral speed {peak_vy}");
    let (pitch, roll) = pitch_roll(&w);
    let z = w.base_pose().translation.z;
    assert!(worst_roll < 0.5, "rolled {worst_roll} rad during the push");
    // level in roll, and within 1° of MuJoCo's pitch 3 s after the same push
    eprintln!(
        "dt {dt}: stance pitch {:.2}°, 3 s after the push {:.2}° (MuJoCo −2.52°), roll {:.2}°",
        pitch_stance.to_degrees(),
        pitch.to_degrees(),
        roll.to_degrees()
    );
    assert!(roll.abs() < 0.035, "not level 3 s after the push: roll {roll} rad");
    assert!(
        (pitch.to_degrees() + 2.52).abs() < 1.0,
        "pitch {}° 3 s after the push (stance {}°), MuJoCo −2.52°",
        pitch.to_degrees(),
        pitch_stance.to_degrees()
    );
    assert!((z - z_stance).abs() < 0.01, "height {z} vs stance {z_stance}");
    let (v, _) = w.base_velocity();
    assert!(v.length() < 0.1, "still moving at {v:?}");
}

/// The authors' materials multiply (reference §1): the wheel's drawn friction times the
/// ground's is the effective friction (rapier would average them by default), and the
/// ground's restitution 0 zeroes the wheel's.
fn wheel_and_ground_materials_multiply(dt: f32) {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let ground = Ground::from_heightmap(&TerrainGrid::flat().build());
    for (ground_mu, wheel_mu, expect) in [(1.0f32, 0.4f32, 0.4f32), (1.0, 2.0, 2.0), (0.5, 1.6, 0.8)] {
        let physics = PhysicsConfig {
            ground_friction: ground_mu,
            ..physics_at(dt)
        };
        let mut w = World::new(&model, &ground, &physics, Actuation::default(), 0.45);
        w.set_physical(&PhysicalVariation {
            wheel_friction: wheel_mu,
            wheel_restitution: 0.3,
            ..Default::default()
        });
        settle(&mut w, 0.5);
        for (k, m) in w.wheel_contact_materials().iter().enumerate() {
            let (mu, e) = m.unwrap_or_else(|| panic!("wheel {k} touches the ground"));
            assert!(
                (mu - expect).abs() < 1e-6,
                "wheel {k}: μ {mu}, expected {ground_mu} × {wheel_mu}"
            );
            assert_eq!(e, 0.0, "wheel {k}: restitution");
        }
    }
}

/// A vertical-walled block is solid ground: a robot set down on the 0.25 m bridge of the
/// success track stands on its top, and the block carries the whole weight.
fn the_robot_stands_on_a_bridge_block(dt: f32) {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let g = TerrainGrid::success_track();
    let map = g.build();
    let ground = Ground::from_heightmap(&map);
    assert!(!ground.blocks.is_empty());
    let (cx, cy) = g.tile_centre(0, 15);
    let (x, y) = (cx + 3.2, cy + 0.9);
    assert_eq!(map.height_at(x, y), 0.25);
    let mut w = World::new(&model, &ground, &physics_at(dt), Actuation::default(), 0.0);
    let pose = Pose::from_translation(Vector::new(x, y, 0.25 + 0.45));
    w.reset_state(pose, Vector::ZERO, Vector::ZERO, &Actuation::default().q0, &[0.0; 16]);
    settle(&mut w, 2.0);
    let z = w.base_pose().translation.z - 0.25;
    assert!((0.37..0.40).contains(&z), "stance height over the block top {z}");
    let fz = mean_wheel_load(&mut w);
    let mg = w.mass() * 9.81;
    assert!((fz - mg).abs() < 0.02 * mg, "the block carries {fz} of m·g {mg}");
}

/// Standing still astride the one-sided bridge's edge (evaluation lane column 12, tier 25 %:
/// the +y half 6.5 cm higher) the robot rolls over onto its low side, as MuJoCo does
/// (`bench/python/mujoco_stand.py assets/go2w.urdf 1.5 0.0625`: dropped from 0.4975 m above the
/// bridge top centred on the edge, roll 90° at 1.0 s).
fn rolls_over_standing_astride_a_bridge_edge(dt: f32) {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let g = TerrainGrid::eval_lanes();
    let map = g.build();
    let ground = Ground::from_heightmap(&map);
    let (cx, cy) = g.tile_centre(0, 12);
    // 0.25 × 0.25 m, on the height field's 5 mm vertical grid: 0.065 m
    let (rise, low) = (map.height_at(cx, cy + 0.5), map.height_at(cx, cy - 0.5));
    assert!(
        (rise - 0.0625).abs() <= 0.0025 && low == 0.0,
        "the edge at the tile centre: {rise} / {low}"
    );
    let mut w = World::new(&model, &ground, &physics_at(dt), Actuation::default(), 0.0);
    let pose = Pose::from_translation(Vector::new(cx, cy, rise + 0.4975));
    w.reset_state(pose, Vector::ZERO, Vector::ZERO, &Actuation::default().q0, &[0.0; 16]);
    settle(&mut w, 1.0);
    let (_, roll) = pitch_roll(&w);
    println!(
        "astride the bridge edge at {dt} s steps: roll {:.1}° at 1.0 s",
        roll.to_degrees()
    );
    // the high (+y) side lifts, so the roll about +x is positive; MuJoCo 90°, ours 91.1° at
    // 5 ms and 97.9° at 10 ms (docs/results.md, physics checks)
    assert!(roll.to_degrees() > 60.0, "roll {}° at 1.0 s", roll.to_degrees());
}

/// A reset leaves nothing of the last episode behind: the robot, left lying on its side where
/// a fall ended and then reset into the air elsewhere, steps exactly as a robot built at that
/// pose. (rapier moves a multibody link's colliders only when the link's own position setter
/// ran; until session 23 the reset moved the links' bodies and left their colliders where the
/// fall ended, so the first step collided those ghosts with the ground: a training robot was
/// thrown at 40 rad/s just after its spawn.)
fn a_reset_leaves_nothing_of_the_last_episode(dt: f32) {
    let model = RobotModel::load(&default_urdf()).unwrap();
    let ground = Ground::from_heightmap(&TerrainGrid::flat().build());
    let q0 = Actuation::default().q0;
    let spawn = Pose::from_translation(Vector::new(0.0, 0.0, 0.5));
    // the reference: built at the spawn pose, reset there (nothing to leave behind)
    let mut fresh = World::new(&model, &ground, &physics_at(dt), Actuation::default(), 0.5);
    fresh.reset_state(spawn, Vector::ZERO, Vector::ZERO, &q0, &[0.0; 16]);
    // the other: a fall first, ending on its side 0.6 m away, half its links on the ground
    let mut reused = World::new(&model, &ground, &physics_at(dt), Actuation::default(), 0.5);
    let fallen = Pose::from_parts(Vector::new(0.6, 0.0, 0.25), Rotation::from_rotation_x(1.6));
    reused.reset_state(fallen, Vector::ZERO, Vector::ZERO, &q0, &[0.0; 16]);
    settle(&mut reused, 0.5);
    reused.reset_state(spawn, Vector::ZERO, Vector::ZERO, &q0, &[0.0; 16]);
    for step in 0..steps_in(&fresh, 0.1) {
        fresh.step();
        reused.step();
        let (v, w) = (fresh.base_velocity(), reused.base_velocity());
        let (qd_f, qd_r) = (fresh.joint_state().1, reused.joint_state().1);
        let dv = (v.0 - w.0).length().max((v.1 - w.1).length());
        let dq = qd_f
            .iter()
            .zip(&qd_r)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            dv < 1e-4 && dq < 1e-3,
            "step {step}: base velocity differs by {dv}, a joint velocity by {dq} (reused {w:?})"
        );
    }
}

/// locowm-spec's joint limits (what deployment clamps to) are the URDF's.
#[test]
fn spec_joint_limits_are_the_urdfs() {
    let model = RobotModel::load(&default_urdf()).unwrap();
    for (k, name) in locowm_sim::JOINTS.iter().enumerate() {
        let j = model.robot.joints.iter().find(|j| &j.name == name).unwrap();
        if k < 12 {
            assert!(
                (j.limit.lower as f32 - locowm_sim::spec::LEG_LOWER[k]).abs() < 1e-6,
                "{name} lower"
            );
            assert!(
                (j.limit.upper as f32 - locowm_sim::spec::LEG_UPPER[k]).abs() < 1e-6,
                "{name} upper"
            );
        } else {
            assert_eq!(
                j.limit.velocity as f32,
                locowm_sim::spec::WHEEL_SPEED_LIMIT,
                "{name} velocity"
            );
        }
    }
}

/// Issue 18: the links a viewer draws — one tree rooted at the base (every parent chain ends
/// there), the root's pose is the base pose, a child keeps its URDF offset from its parent at
/// the default pose, and the wheels are cylinders of the URDF's radius.
#[test]
fn links_form_the_urdf_tree_with_their_shapes() {
    use locowm_sim::LinkShape;
    let mut w = standing_world();
    for _ in 0..20 {
        w.step();
    }
    let links = w.links().to_vec();
    let roots: Vec<_> = links.iter().filter(|l| l.parent.is_none()).collect();
    assert_eq!(roots.len(), 1);
    assert_eq!(roots[0].name, "base");
    for l in &links {
        let (mut at, mut hops) = (l, 0);
        while let Some(p) = at.parent {
            at = &links[p];
            hops += 1;
            assert!(hops < links.len(), "a cycle at {}", l.name);
        }
        assert_eq!(at.name, "base");
    }
    let mut poses = Vec::new();
    w.link_poses(&mut poses);
    assert_eq!(poses.len(), links.len());
    let root = links.iter().position(|l| l.parent.is_none()).unwrap();
    assert_eq!(poses[root], w.base_pose());
    // FL_hip's joint sits at the URDF's (0.1934, 0.0465, 0) from the base: the offset turns with
    // the base but keeps its length
    let hip = links.iter().position(|l| l.name == "FL_hip").unwrap();
    assert_eq!(links[hip].parent, Some(root));
    let d = (poses[hip].translation - poses[root].translation).length();
    assert!((d - (0.1934f32.powi(2) + 0.0465f32.powi(2)).sqrt()).abs() < 1e-3, "{d}");
    let wheel = links.iter().find(|l| l.name == "FL_foot").unwrap();
    assert!(
        wheel
            .shapes
            .iter()
            .any(|(_, s)| matches!(s, LinkShape::Cylinder { radius, .. } if (radius - 0.086).abs() < 0.01)),
        "{:?}",
        wheel.shapes
    );
}

/// Issue 19, item 1 (the physics part): a world restored from a snapshot steps bit for bit as
/// the world it was taken from, contacts, warm starts and all; the snapshot leaves the shared
/// height field out, is the same when taken twice, and does not restore into another robot.
#[test]
fn world_snapshot_restore_is_bit_identical() {
    let mut a = standing_world();
    let mut targets = locowm_sim::Actuation::default().q0;
    let drive = |k: usize, t: &mut [f32; 16]| {
        t[12] = 5.0 * (k as f32 * 0.1).sin();
        t[13] = 5.0 * (k as f32 * 0.1).sin();
        t[1] = 0.8 + 0.2 * (k as f32 * 0.05).cos();
    };
    for k in 0..60 {
        drive(k, &mut targets);
        a.set_targets(&targets);
        a.step();
    }
    let snap = a.snapshot();
    let json = serde_json::to_string(&snap).unwrap();
    assert_eq!(
        json,
        serde_json::to_string(&a.snapshot()).unwrap(),
        "a second snapshot states the same"
    );
    assert!(
        json.len() < 1_000_000,
        "the height field is left out: {} bytes",
        json.len()
    );
    let mut b = standing_world();
    b.restore(serde_json::from_str(&json).unwrap()).unwrap();
    for k in 60..260 {
        drive(k, &mut targets);
        a.set_targets(&targets);
        b.set_targets(&targets);
        a.step();
        b.step();
        let bits = |w: &World| {
            let (q, qd) = w.joint_state();
            let p = w.base_pose();
            (
                p.translation.to_array().map(f32::to_bits),
                q.map(f32::to_bits),
                qd.map(f32::to_bits),
            )
        };
        assert_eq!(bits(&a), bits(&b), "step {k}");
    }
    // a world with another set of bodies (here, a payload) refuses it, naming the mismatch
    let mut with_payload = standing_world();
    with_payload.add_payload(&locowm_sim::PayloadConfig::default());
    let e = standing_world()
        .restore(with_payload.snapshot())
        .unwrap_err()
        .to_string();
    assert!(e.contains("simulator state") && e.contains("bodies"), "{e}");
}

/// Rolling over the Stage-1 grid's rough tiles (issue 22): legs held at q0, the wheels ramped
/// to 10 rad/s over 1 s as in [`drives_at_omega_times_r`], from 13 lateral starts on flat
/// ground and on the full-difficulty Perlin and random-uniform tiles of
/// [`TerrainGrid::rough`]. The rough tiles cost the robot 22–31 % of its flat speed at 5 ms,
/// and MuJoCo on the same height map (an hfield), gains and starts loses as much (27–30 %): our
/// wheel–height-field contact is not where a blind policy's learned overdrive on flat ground
/// comes from (docs/results.md, "Session 29").
///
/// The MuJoCo figures are `bench/python/mujoco_roll.py <scene>` (MuJoCo 4.2.0) on the scene
/// this check writes when `LOCOWM_ROLL_SCENE=<dir>` is set:
/// `LOCOWM_ROLL_SCENE=/tmp/roll cargo test -p locowm-sim --test physics rough -- --nocapture`.
/// Each is the mean forward speed over the 2 s window of the drives that stayed upright (roll
/// RMS ≤ 30°; asserted within 10 % at 5 ms and 15 % at 10 ms): flat 13 of 13 at 0.859 m/s; Perlin 11 of 13 at 0.625; random 12 of 13 at 0.601
/// (5 ms); at 10 ms 0.857, 0.613 (11 of 13), 0.593 (12 of 13). Ours at 5 ms: 0.854, 0.665 (9 of
/// 13), 0.593 (12 of 13); at 10 ms, the coarse option, 0.867, 0.569 (12 of 13), 0.516 (12 of 13),
/// and before its margin was raised to 0.01 m the wheels stalled (0.236 and 0.049 m/s).
fn loses_speed_on_the_rough_tiles_as_mujoco_does(dt: f32) {
    const STARTS_Y: [f32; 13] = [-3.0, -2.5, -2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0];
    const START_X: f32 = -2.5;
    const ROLLED_DEG: f32 = 30.0;
    // settle at q0, ramp, lead-in, measured window (s)
    const PHASES: [f32; 4] = [1.0, 1.0, 1.0, 2.0];
    // `LOCOWM_ROLL_OMEGA=<rad/s>` drives at another wheel speed for the record; the MuJoCo
    // figures are at 10 rad/s, so the comparison is then printed, not asserted
    let omega: f32 = match std::env::var("LOCOWM_ROLL_OMEGA") {
        Ok(v) => v
            .parse()
            .ok()
            .filter(|w: &f32| w.is_finite())
            .unwrap_or_else(|| panic!("LOCOWM_ROLL_OMEGA={v}: not a finite number")),
        Err(std::env::VarError::NotPresent) => 10.0,
        Err(e) => panic!("LOCOWM_ROLL_OMEGA: {e}"),
    };
    let mujoco = |ground: &str| match (ground, dt == DT_COARSE) {
        ("flat", false) => 0.859,
        ("perlin", false) => 0.625,
        ("random", false) => 0.601,
        ("flat", true) => 0.857,
        ("perlin", true) => 0.613,
        (_, true) => 0.593,
        _ => unreachable!(),
    };
    let model = RobotModel::load(&default_urdf()).unwrap();
    let physics = physics_at(dt);
    let act = Actuation::default();
    let (flat, rough) = (TerrainGrid::flat(), TerrainGrid::rough());
    let rough_map = rough.build();
    // the scene's paths are absolute, so the peer can run from anywhere
    let scene_dir = std::env::var_os("LOCOWM_ROLL_SCENE").map(|d| {
        assert!(!d.is_empty(), "LOCOWM_ROLL_SCENE is empty: give a directory");
        std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("LOCOWM_ROLL_SCENE={d:?}: {e}"));
        std::fs::canonicalize(&d).unwrap_or_else(|e| panic!("LOCOWM_ROLL_SCENE={d:?}: {e}"))
    });
    let (mut scene_cases, mut summary) = (Vec::new(), Vec::new());
    for (name, grid, col) in [("flat", &flat, 0), ("perlin", &rough, 0), ("random", &rough, 4)] {
        let map = if name == "flat" {
            flat.build()
        } else {
            rough_map.clone()
        };
        let ground = Ground::from_heightmap(&map);
        let (cx, cy) = grid.tile_centre(0, col);
        let (mut spawns, mut speeds, mut rolls) = (Vec::new(), Vec::new(), Vec::new());
        for dy in STARTS_Y {
            let (x, y) = (cx + START_X, cy + dy);
            // dropped 0.45 m above the highest ground within ±0.5 m
            let top = (0..=10)
                .flat_map(|i| (0..=10).map(move |j| (i, j)))
                .map(|(i, j)| map.height_at(x - 0.5 + 0.1 * i as f32, y - 0.5 + 0.1 * j as f32))
                .fold(f32::MIN, f32::max);
            let spawn = [x, y, top + 0.45];
            let mut w = World::new(&model, &ground, &physics, act.clone(), 0.0);
            let pose = Pose::from_translation(Vector::new(spawn[0], spawn[1], spawn[2]));
            w.reset_state(pose, Vector::ZERO, Vector::ZERO, &act.q0, &[0.0; 16]);
            let start = steps_in(&w, PHASES[0] + PHASES[1] + PHASES[2]);
            let total = steps_in(&w, PHASES.iter().sum());
            let mut targets = act.q0;
            let (mut x0, mut p2, mut r2) = (0.0, 0.0f64, 0.0f64);
            for i in 0..total {
                let t = (i + 1) as f32 * dt - PHASES[0];
                for v in &mut targets[12..] {
                    *v = omega * (t / PHASES[1]).clamp(0.0, 1.0);
                }
                w.set_targets(&targets);
                w.step();
                if i + 1 == start {
                    x0 = w.base_pose().translation.x;
                }
                if i + 1 > start {
                    let (pitch, roll) = pitch_roll(&w);
                    p2 += f64::from(pitch.to_degrees()).powi(2);
                    r2 += f64::from(roll.to_degrees()).powi(2);
                }
            }
            let v = (w.base_pose().translation.x - x0) / PHASES[3];
            let roll_rms = (r2 / (total - start) as f64).sqrt() as f32;
            let pitch_rms = (p2 / (total - start) as f64).sqrt();
            println!("{name:<7} start y {dy:+.1}: v_x {v:.3} m/s, pitch RMS {pitch_rms:.1}°, roll RMS {roll_rms:.1}°");
            spawns.push(spawn);
            speeds.push(v);
            rolls.push(roll_rms);
        }
        let upright: Vec<f32> = speeds
            .iter()
            .zip(&rolls)
            .filter(|(_, r)| **r <= ROLLED_DEG)
            .map(|(v, _)| *v)
            .collect();
        let mean = upright.iter().sum::<f32>() / upright.len().max(1) as f32;
        println!(
            "{name} at {dt} s steps, {omega} rad/s: {} of 13 upright, mean v_x {mean:.3} m/s (MuJoCo at 10 rad/s {})",
            upright.len(),
            mujoco(name)
        );
        summary.push((name, upright.len(), mean));
        let mut case = serde_json::json!({"ground": name, "spawn": spawns, "ours_v_x": speeds, "ours_roll_rms": rolls});
        if name != "flat" {
            case["nx"] = map.nx.into();
            case["ny"] = map.ny.into();
            case["res"] = map.res.into();
            case["x0"] = map.x0.into();
            case["y0"] = map.y0.into();
        }
        scene_cases.push((case, map));
    }
    if let Some(dir) = scene_dir {
        let tag = if dt == DT_COARSE { "10ms" } else { "5ms" };
        let tag = if omega == 10.0 {
            tag.to_string()
        } else {
            format!("{tag}-{omega}rad")
        };
        let mut cases = Vec::new();
        for (mut case, map) in scene_cases {
            if case["ground"] != "flat" {
                let heights = dir.join(format!("rough-{tag}-{}.f32", case["ground"].as_str().unwrap()));
                let bytes: Vec<u8> = map.h.iter().flat_map(|v| v.to_le_bytes()).collect();
                std::fs::write(&heights, bytes).unwrap();
                case["heights"] = serde_json::json!(heights);
            }
            cases.push(case);
        }
        let scene = serde_json::json!({
            "urdf": default_urdf(), "dt": dt, "kp": act.leg_kp, "kd": act.leg_kd,
            "wheel_kd": act.wheel_kd, "effort_limit": act.effort_limit, "q0": act.q0,
            "friction": physics.ground_friction, "settle": PHASES[0], "ramp": PHASES[1],
            "lead": PHASES[2], "window": PHASES[3], "omega": omega, "starts_y": STARTS_Y,
            "rolled_deg": ROLLED_DEG, "cases": cases,
        });
        let path = dir.join(format!("roll-{tag}.json"));
        std::fs::write(&path, serde_json::to_string_pretty(&scene).unwrap()).unwrap();
        println!("scene for bench/python/mujoco_roll.py: {}", path.display());
    }
    // the scene is written first, so a failing check can still be rerun in MuJoCo
    if omega != 10.0 {
        eprintln!("at {omega} rad/s the speeds are printed, not asserted (MuJoCo's figures are at 10 rad/s)");
        return;
    }
    for (name, n_upright, mean) in summary {
        if name == "flat" {
            assert_eq!(n_upright, 13, "flat: every drive stays upright");
            assert!((mean - mujoco(name)).abs() < 0.03, "flat: v_x {mean}");
        } else {
            // MuJoCo keeps 11–12 of 13 upright, ours 9–12: both engines lose some starts
            // to a roll-over, and which ones is chaotic; at most a third may roll. Soft
            // (MuJoCo) and speculative (rapier) contacts differ by +6 / −1 % at 5 ms and
            // −7 / −13 % at 10 ms here; a stalling contact loses 62–92 %.
            assert!(n_upright >= 8, "{name}: {} of 13 upright", n_upright);
            let tolerance = if dt == DT_COARSE { 0.15 } else { 0.10 };
            let rel = mean / mujoco(name) - 1.0;
            assert!(
                rel.abs() < tolerance,
                "{name}: v_x {mean} m/s, {:+.1} % of MuJoCo's",
                100.0 * rel
            );
        }
    }
}
