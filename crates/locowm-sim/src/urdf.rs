//! Loading the robot description: parse with urdf-rs, validate, and merge every fixed joint
//! into its parent so the multibody has one rigid body per moving part (1.5× faster, and
//! the wheel-hub cylinders can no longer collide with their own wheels).

use std::path::{Path, PathBuf};

use urdf_rs::{Collision, Inertia, Inertial, Joint, JointType, Link, Pose, Robot, Vec3};

use crate::SimError;

type M3 = [[f64; 3]; 3];

fn rpy_to_mat(rpy: [f64; 3]) -> M3 {
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    // URDF: R = Rz(yaw) · Ry(pitch) · Rx(roll)
    [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
}

fn mat_to_rpy(m: &M3) -> [f64; 3] {
    let pitch = (-m[2][0]).clamp(-1.0, 1.0).asin();
    if m[2][0].abs() < 1.0 - 1e-12 {
        [m[2][1].atan2(m[2][2]), pitch, m[1][0].atan2(m[0][0])]
    } else {
        // gimbal lock: put everything in roll
        [(-m[1][2]).atan2(m[1][1]), pitch, 0.0]
    }
}

fn mul(a: &M3, b: &M3) -> M3 {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn transpose(a: &M3) -> M3 {
    let mut t = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            t[i][j] = a[j][i];
        }
    }
    t
}

fn apply(m: &M3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

/// `outer ∘ inner` for URDF poses.
fn compose(outer: &Pose, inner: &Pose) -> Pose {
    let ro = rpy_to_mat(outer.rpy.0);
    let ri = rpy_to_mat(inner.rpy.0);
    let t = apply(&ro, inner.xyz.0);
    Pose {
        xyz: Vec3([outer.xyz.0[0] + t[0], outer.xyz.0[1] + t[1], outer.xyz.0[2] + t[2]]),
        rpy: Vec3(mat_to_rpy(&mul(&ro, &ri))),
    }
}

fn inertia_mat(i: &Inertia) -> M3 {
    [[i.ixx, i.ixy, i.ixz], [i.ixy, i.iyy, i.iyz], [i.ixz, i.iyz, i.izz]]
}

/// A link's inertial expressed in `frame_to_link` (the link's pose in the target frame):
/// mass, COM in the target frame, and the inertia about the COM in target-frame axes.
fn inertial_in(frame_to_link: &Pose, inertial: &Inertial) -> (f64, [f64; 3], M3) {
    let com_pose = compose(frame_to_link, &inertial.origin);
    let r = rpy_to_mat(com_pose.rpy.0);
    let i = mul(&mul(&r, &inertia_mat(&inertial.inertia)), &transpose(&r));
    (inertial.mass.value, com_pose.xyz.0, i)
}

/// Combines inertials (mass, COM, inertia about own COM, common axes) by the parallel-axis
/// rule into one `Inertial` with identity orientation.
fn combine(parts: &[(f64, [f64; 3], M3)]) -> Inertial {
    let m: f64 = parts.iter().map(|p| p.0).sum();
    let mut com = [0.0; 3];
    if m > 0.0 {
        for (mi, ci, _) in parts {
            for k in 0..3 {
                com[k] += mi * ci[k] / m;
            }
        }
    }
    let mut it = [[0.0; 3]; 3];
    for (mi, ci, ii) in parts {
        let d = [ci[0] - com[0], ci[1] - com[1], ci[2] - com[2]];
        let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        for a in 0..3 {
            for b in 0..3 {
                let delta = if a == b { 1.0 } else { 0.0 };
                it[a][b] += ii[a][b] + mi * (d2 * delta - d[a] * d[b]);
            }
        }
    }
    Inertial {
        origin: Pose {
            xyz: Vec3(com),
            rpy: Vec3([0.0; 3]),
        },
        mass: urdf_rs::Mass { value: m },
        inertia: Inertia {
            ixx: it[0][0],
            ixy: it[0][1],
            ixz: it[0][2],
            iyy: it[1][1],
            iyz: it[1][2],
            izz: it[2][2],
        },
    }
}

/// Merges every fixed joint's child into its parent: inertias combine by the parallel-axis
/// rule, collisions and the child's outgoing joints are re-expressed in the parent's frame.
/// Visuals are dropped. The result has only moving joints.
pub fn merge_fixed_links(robot: &Robot) -> Robot {
    let mut robot = robot.clone();
    while let Some(ji) = robot
        .joints
        .iter()
        .position(|j| matches!(j.joint_type, JointType::Fixed))
    {
        let joint = robot.joints.remove(ji);
        let ci = robot
            .links
            .iter()
            .position(|l| l.name == joint.child.link)
            .expect("validated: child exists");
        let child = robot.links.remove(ci);
        let pi = robot
            .links
            .iter()
            .position(|l| l.name == joint.parent.link)
            .expect("validated: parent exists");
        let parent = &mut robot.links[pi];
        let identity = Pose {
            xyz: Vec3([0.0; 3]),
            rpy: Vec3([0.0; 3]),
        };
        let parts = [
            inertial_in(&identity, &parent.inertial),
            inertial_in(&joint.origin, &child.inertial),
        ];
        parent.inertial = combine(&parts);
        for c in child.collision {
            parent.collision.push(Collision {
                origin: compose(&joint.origin, &c.origin),
                ..c
            });
        }
        parent.visual.clear();
        for j in robot.joints.iter_mut().filter(|j| j.parent.link == child.name) {
            j.parent.link = joint.parent.link.clone();
            j.origin = compose(&joint.origin, &j.origin);
        }
    }
    for l in &mut robot.links {
        l.visual.clear();
    }
    robot
}

/// Reads and validates a URDF: unique link and joint names, every joint's parent and child
/// present, a single root, and each of `required_joints` present as a revolute or
/// continuous joint. Errors name the file and the element.
pub fn load_urdf(path: &Path, required_joints: &[&str]) -> Result<Robot, SimError> {
    let err = |field: String, reason: String| SimError::Urdf {
        path: PathBuf::from(path),
        field,
        reason,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err("file".into(), e.to_string()))?;
    let robot = urdf_rs::read_from_string(&text).map_err(|e| err("file".into(), e.to_string()))?;
    let mut names = std::collections::HashSet::new();
    for l in &robot.links {
        if !names.insert(&l.name) {
            return Err(err(format!("link {}", l.name), "duplicate link name".into()));
        }
        if !(l.inertial.mass.value >= 0.0 && l.inertial.mass.value.is_finite()) {
            return Err(err(
                format!("link {}", l.name),
                format!("mass {} is not a non-negative number", l.inertial.mass.value),
            ));
        }
    }
    let mut jn = std::collections::HashSet::new();
    for j in &robot.joints {
        if !jn.insert(&j.name) {
            return Err(err(format!("joint {}", j.name), "duplicate joint name".into()));
        }
        for end in [&j.parent.link, &j.child.link] {
            if !names.contains(end) {
                return Err(err(
                    format!("joint {}", j.name),
                    format!("refers to missing link {end:?}"),
                ));
            }
        }
    }
    let roots: Vec<&Link> = robot
        .links
        .iter()
        .filter(|l| !robot.joints.iter().any(|j| j.child.link == l.name))
        .collect();
    if roots.len() != 1 {
        return Err(err(
            "robot".into(),
            format!("expected one root link, found {}", roots.len()),
        ));
    }
    for name in required_joints {
        match robot.joints.iter().find(|j| j.name == *name) {
            None => return Err(err(format!("joint {name}"), "required joint is missing".into())),
            Some(Joint {
                joint_type: JointType::Revolute | JointType::Continuous,
                ..
            }) => {}
            Some(_) => return Err(err(format!("joint {name}"), "must be revolute or continuous".into())),
        }
    }
    Ok(robot)
}

/// Total mass of all links.
pub fn total_mass(robot: &Robot) -> f64 {
    robot.links.iter().map(|l| l.inertial.mass.value).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_round_trip() {
        for rpy in [
            [0.1, -0.4, 2.0],
            [std::f64::consts::FRAC_PI_2, 0.0, 0.0],
            [0.0, 2.8782, 0.0],
            [-0.3, 0.2, -3.0],
        ] {
            let back = mat_to_rpy(&rpy_to_mat(rpy));
            let (a, b) = (rpy_to_mat(rpy), rpy_to_mat(back));
            for i in 0..3 {
                for j in 0..3 {
                    assert!((a[i][j] - b[i][j]).abs() < 1e-9);
                }
            }
        }
    }

    /// Two point masses 1 kg at ±1 m on x, merged: COM 0, Iyy = Izz = 2, Ixx = 0.
    #[test]
    fn parallel_axis_by_hand() {
        let z = [[0.0; 3]; 3];
        let i = combine(&[(1.0, [1.0, 0.0, 0.0], z), (1.0, [-1.0, 0.0, 0.0], z)]);
        assert_eq!(i.mass.value, 2.0);
        assert_eq!(i.origin.xyz.0, [0.0; 3]);
        assert!(
            (i.inertia.iyy - 2.0).abs() < 1e-12 && (i.inertia.izz - 2.0).abs() < 1e-12 && i.inertia.ixx.abs() < 1e-12
        );
    }
}
