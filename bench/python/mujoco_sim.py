"""Peer benchmark for `cargo xtask bench sim --mujoco <python>`: physics steps/s of MuJoCo on the
same Go2-W URDF, gains, effort limit, 5 ms step and 4 physics steps per control step as
locowm-sim, with random actions through the same action filters (5 Hz legs, 15 Hz wheels) and scales, and the same
ground (a plane, or locowm-sim's rough height map as an hfield). Physics steps only: no
observations, rewards or resets.

usage: python bench/python/mujoco_sim.py <scene.json> <robots> <control_steps> <repeats>

scene.json is written by xtask: urdf, dt, substeps, kp, kd, wheel_kd, effort_limit, q0,
leg_scale, wheel_scale, alpha_leg, alpha_wheel, friction, spawn [[x, y, z], ...], and for rough ground
heights (a little-endian f32 file, h[iy * nx + ix]), nx, ny, res, x0, y0.
Prints one JSON line: {"physics_steps_per_s": median over repeats, "robots": n, ...}.
"""
import json
import sys
import time

import mujoco
import numpy as np


def build(scene):
    spec = mujoco.MjSpec.from_file(scene["urdf"])
    spec.option.timestep = scene["dt"]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.first_body().add_freejoint()
    mu = scene["friction"]
    if "heights" in scene:
        nx, ny, res = scene["nx"], scene["ny"], scene["res"]
        h = np.fromfile(scene["heights"], dtype="<f4").reshape(ny, nx)
        lo, hi = float(h.min()), float(h.max())
        rise = max(hi - lo, 1e-3)
        sx, sy = (nx - 1) * res / 2, (ny - 1) * res / 2
        hf = spec.add_hfield(name="ground", nrow=ny, ncol=nx, size=[sx, sy, rise, 0.1])
        hf.userdata = ((h - lo) / rise).astype(np.float32).ravel().tolist()
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="ground",
                                pos=[scene["x0"] + sx, scene["y0"] + sy, lo], friction=[mu, 0.005, 0.0001])
    else:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[100, 100, 0.1],
                                friction=[mu, 0.005, 0.0001])
    legs = ["FR", "FL", "RR", "RL"]
    joints = [f"{l}_{j}_joint" for l in legs for j in ["hip", "thigh", "calf"]] + [f"{l}_foot_joint" for l in legs]
    for k, j in enumerate(joints):
        a = spec.add_actuator(name=j, target=j, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.forcelimited = True
        a.forcerange = [-scene["effort_limit"], scene["effort_limit"]]
        kp, kd = (scene["kp"], scene["kd"]) if k < 12 else (0.0, scene["wheel_kd"])
        a.gainprm = [kp if k < 12 else kd] + [0.0] * 9
        a.biasprm = [0.0, -kp, -kd] + [0.0] * 7
        a.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    m = spec.compile()
    ground = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0]
    for g in range(m.ngeom):  # robot–ground contacts only, as in locowm-sim
        m.geom_contype[g], m.geom_conaffinity[g] = (0, 1) if g in ground else (1, 0)
    adr = [m.jnt_qposadr[m.joint(j).id] for j in joints]
    return m, adr


def main():
    scene = json.load(open(sys.argv[1]))
    robots, steps, repeats = int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    m, adr = build(scene)
    q0 = np.array(scene["q0"])
    datas = []
    for r in range(robots):
        d = mujoco.MjData(m)
        x, y, z = scene["spawn"][r % len(scene["spawn"])]
        d.qpos[:3] = [x, y, z]
        d.qpos[adr] = q0
        datas.append(d)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-0.5, 0.5, size=(16, robots, 16))
    filt = np.zeros((robots, 16))
    scale = np.array([scene["leg_scale"]] * 12 + [scene["wheel_scale"]] * 4)
    offset = np.concatenate([q0[:12], np.zeros(4)])
    alpha = np.array([scene["alpha_leg"]] * 12 + [scene["alpha_wheel"]] * 4)
    sub = scene["substeps"]

    def control_step(i):
        filt[:] = alpha * actions[i % 16] + (1 - alpha) * filt
        for r, d in enumerate(datas):
            d.ctrl[:] = offset + scale * filt[r]
            for _ in range(sub):
                mujoco.mj_step(m, d)

    for i in range(8):
        control_step(i)
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for i in range(steps):
            control_step(i)
        rates.append(steps * sub * robots / (time.perf_counter() - t))
    print(json.dumps({"physics_steps_per_s": float(np.median(rates)), "robots": robots,
                      "ncon_mean": float(np.mean([d.ncon for d in datas]))}))


if __name__ == "__main__":
    main()
