"""Peer check: the Go2-W standing with zero action (leg targets q0, wheel speed 0) in MuJoCo,
with the same gains, limits and time step as locowm-sim. Prints base pose and hip angles over
time, to compare with `cargo test -p locowm-sim --test physics stand_still_long -- --nocapture`.

usage: python bench/python/mujoco_stand.py [assets/go2w.urdf] [seconds] [bridge_height_m] [wheel_step_rad_s] [spawn_z_m]
       [--payload] [--urdf-mass] [--every S] [--step-at S] [--push-at S] [--solref T] [--elliptic] [--impratio R]

With a bridge height, the +y half of the ground is raised by it (the one-sided bridge of the
evaluation lanes) and the robot is dropped straddling the edge from spawn_z_m above the bridge.
With a wheel step, the wheel targets jump from 0 to it at t = 1 s through locowm-sim's 15 Hz
first-order filter (α = 0.84816 per 20 ms control step), as `scenarios/drive-flat.toml` does;
--step-at S moves the step to t = S s (the robot has settled from its drop by about 2 s).
--push-at S pushes the base with 100 N along +y (world) for 0.1 s from t = S s, as
`tests/physics.rs` `recovers_from_a_lateral_push` does.
--solref T sets every geom's contact time constant to T s (MuJoCo's default 0.02; smaller is stiffer),
--elliptic uses MuJoCo's elliptic friction cone instead of its default pyramidal one, and --impratio R
sets its ratio of frictional to normal constraint impedance (default 1): probes of how
much MuJoCo's own contact model moves a figure (docs/results.md, session 33).
The base starts spawn_z_m (default 0.4975) above the ground, or above the bridge's top.

--payload puts locowm-sim's default payload on the platform: a free 0.5 kg cylinder, radius 0.032 m,
height 0.16 m, its centre 0.148 m above the base origin (PLATFORM_TOP_Z + height / 2 + 1 mm).
--urdf-mass turns off MuJoCo's mass from geoms for links without <inertial> (the calflower links:
47 g a leg), so the robot weighs the URDF's 19.806 kg as in locowm-sim (it cannot be combined with
--payload: MuJoCo then refuses the payload's massless free body). --every S prints every S seconds.
"""
import sys
import numpy as np
import mujoco

flags = [a for a in sys.argv[1:] if a.startswith("--")]


def take_number(flag, default):
    """Removes `flag S` from sys.argv and returns S as a float, or `default` without the flag."""
    if flag not in sys.argv:
        return default
    i = sys.argv.index(flag)
    try:
        value = float(sys.argv[i + 1])
    except (IndexError, ValueError):
        value = float("nan")
    if not np.isfinite(value):
        sys.exit(f"{flag} needs a finite number")
    del sys.argv[i:i + 2]
    return value


every = take_number("--every", None)
step_at = take_number("--step-at", 1.0)
solref = take_number("--solref", None)
impratio = take_number("--impratio", None)
push_at = take_number("--push-at", None)
sys.argv = [a for a in sys.argv if not a.startswith("--")]
payload = "--payload" in flags
if payload and "--urdf-mass" in flags:
    sys.exit("--payload and --urdf-mass cannot be combined")
urdf = sys.argv[1] if len(sys.argv) > 1 else "assets/go2w.urdf"
seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 15.0
bridge = float(sys.argv[3]) if len(sys.argv) > 3 else 0.0
wheel_step = float(sys.argv[4]) if len(sys.argv) > 4 else 0.0
spawn_z = float(sys.argv[5]) if len(sys.argv) > 5 else 0.4975
spec = mujoco.MjSpec.from_file(urdf)
spec.option.timestep = 0.005
spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
if "--urdf-mass" in flags:
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
base = spec.worldbody.first_body()
base.add_freejoint()
spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50, 50, 0.1], friction=[1.0, 0.005, 0.0001])
if bridge > 0:
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[50, 5, bridge / 2], pos=[0, 5, bridge / 2],
                            friction=[1.0, 0.005, 0.0001])
legs = ["FR", "FL", "RR", "RL"]
joints = [f"{l}_{j}_joint" for l in legs for j in ["hip", "thigh", "calf"]] + [f"{l}_foot_joint" for l in legs]
q0 = np.array([0.0, 0.8, -1.5] * 4 + [0.0] * 4)
for k, j in enumerate(joints):
    a = spec.add_actuator(name=j, target=j, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    a.forcelimited = True
    a.forcerange = [-23.5, 23.5]
    kp, kd = (50.0, 1.0) if k < 12 else (0.0, 0.5)
    gain = kp if k < 12 else kd  # position servo: kp·(u − q) − kd·q̇; velocity servo: kd·(u − q̇)
    a.gainprm = [gain] + [0.0] * 9
    a.biasprm = [0.0, -kp, -kd] + [0.0] * 7
    a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
if payload:
    pb = spec.worldbody.add_body(name="payload", pos=[0, 0, spawn_z + bridge + 0.067 + 0.08 + 0.001])
    pb.add_freejoint()
    pb.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.032, 0.08, 0], mass=0.5,
                friction=[1.0, 0.005, 0.0001])
m = spec.compile()
# no self-collision, as in locowm-sim: robot geoms collide with the floor only
ground = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]
for g in range(m.ngeom):
    m.geom_contype[g], m.geom_conaffinity[g] = (0, 1) if g in ground else (1, 0)
if payload:  # the payload touches the robot (its platform) and the ground
    for g in range(m.ngeom):
        if m.geom_bodyid[g] == m.body("payload").id:
            m.geom_contype[g], m.geom_conaffinity[g] = 1, 1
if solref is not None:
    m.geom_solref[:, 0] = solref
if impratio is not None:
    m.opt.impratio = impratio
if "--elliptic" in flags:
    m.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
d = mujoco.MjData(m)
base_id = m.body(base.name).id
d.qpos[2] = spawn_z + bridge
for k, j in enumerate(joints):
    d.qpos[m.jnt_qposadr[m.joint(j).id]] = q0[k]
d.ctrl[:12] = q0[:12]
d.ctrl[12:] = 0.0
assert abs(m.actuator_gainprm[0, 0] - 50.0) < 1e-9 and abs(m.actuator_biasprm[12, 2] + 0.5) < 1e-9
print(f"mass {sum(m.body_mass):.3f} kg")
steps = int(seconds / 0.005)
for s in range(steps + 1):
    if s % 4 == 0 and s * 0.005 >= step_at - 1e-9:
        d.ctrl[12:] = 0.84816 * wheel_step + (1 - 0.84816) * d.ctrl[12:]
    period = (300 if bridge == 0 and wheel_step == 0 else 20 if wheel_step == 0 else 200) if every is None \
        else max(1, round(every / 0.005))
    if s % period == 0:
        w, x, y, z = d.qpos[3:7]
        pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1, 1)))
        roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
        hips = [d.qpos[m.jnt_qposadr[m.joint(f"{l}_hip_joint").id]] for l in legs]
        thigh = d.qpos[m.jnt_qposadr[m.joint("RR_thigh_joint").id]]
        calf = d.qpos[m.jnt_qposadr[m.joint("RR_calf_joint").id]]
        print(f"t {s*0.005:5.1f} vx {d.qvel[0]:+.2f} RR thigh/calf {thigh:.2f} {calf:.2f} x {d.qpos[0]:+.4f} y {d.qpos[1]:+.4f} z {d.qpos[2]:.4f} pitch {pitch:+.2f} roll {roll:+.2f} hips {np.round(hips, 3)}")
    if push_at is not None:
        pushing = push_at - 1e-9 <= s * 0.005 < push_at + 0.1 - 1e-9
        d.xfrc_applied[base_id, :] = [0.0, 100.0 if pushing else 0.0, 0.0, 0.0, 0.0, 0.0]
    mujoco.mj_step(m, d)
