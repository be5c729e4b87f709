"""Peer check for locowm-sim's `loses_speed_on_the_rough_tiles_as_mujoco_does` (tests/physics.rs):
the Go2-W holding q0 with its wheels ramped to a speed, on flat ground and on locowm-sim's
rough height map (as an hfield), in MuJoCo with the same gains, limits, time step and starts.

usage: LOCOWM_ROLL_SCENE=/tmp/roll cargo test -p locowm-sim --test physics rough -- --nocapture
       python bench/python/mujoco_roll.py /tmp/roll/roll-5ms.json   (and roll-10ms.json)

Prints one line per start (ground, start_y, v_x over the window, pitch and roll RMS in degrees,
lateral drift) and one JSON line per ground: how many drives stayed upright (roll RMS within the
scene's rolled_deg) and their mean v_x, ours beside MuJoCo's, and both engines' means over the
starts that stayed upright in both.
"""
import json
import sys

import mujoco
import numpy as np

from mujoco_sim import build  # the same model, actuators and ground as the throughput peer


def pitch_roll(q):
    w, x, y, z = q
    pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1, 1)))
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    return pitch, roll


def drive(scene, m, adr, spawn):
    d = mujoco.MjData(m)
    d.qpos[:3] = spawn
    q0 = np.array(scene["q0"])
    d.qpos[adr] = q0
    dt = scene["dt"]
    n = lambda s: int(round(s / dt))
    settle, ramp, lead, window, omega = (scene[k] for k in ["settle", "ramp", "lead", "window", "omega"])
    start, total = n(settle + ramp + lead), n(settle + ramp + lead + window)
    p2 = r2 = 0.0
    x0 = y0 = 0.0
    for i in range(total):
        t = (i + 1) * dt - settle
        d.ctrl[:12] = q0[:12]
        d.ctrl[12:] = omega * min(max(t / ramp, 0.0), 1.0)
        mujoco.mj_step(m, d)
        if i + 1 == start:
            x0, y0 = d.qpos[0], d.qpos[1]
        if i + 1 > start:
            p, r = pitch_roll(d.qpos[3:7])
            p2 += p * p
            r2 += r * r
    k = total - start
    return (d.qpos[0] - x0) / window, np.sqrt(p2 / k), np.sqrt(r2 / k), d.qpos[1] - y0


def main():
    scene = json.load(open(sys.argv[1]))
    summary = {}
    for case in scene["cases"]:
        m, adr = build({**scene, **case})
        speeds, rolls = [], []
        for spawn, dy in zip(case["spawn"], scene["starts_y"]):
            v, p, r, drift = drive(scene, m, adr, spawn)
            print(f"{case['ground']:<8} {dy:>7.1f}  {v:>9.3f}  {p:>13.2f}  {r:>12.2f}  {drift:>17.3f}")
            speeds.append(float(v))
            rolls.append(float(r))
        limit = scene["rolled_deg"]

        def upright(vs, rs):
            kept = [v for v, r in zip(vs, rs) if r <= limit]
            return {"upright": len(kept), "of": len(vs), "mean_v_x": float(np.mean(kept)) if kept else None}

        both = [k for k in range(len(speeds)) if rolls[k] <= limit and case["ours_roll_rms"][k] <= limit]
        summary[case["ground"]] = {"mujoco": upright(speeds, rolls),
                                   "ours": upright(case["ours_v_x"], case["ours_roll_rms"]),
                                   "upright_in_both": {
                                       "starts": len(both),
                                       "mujoco_mean_v_x": float(np.mean([speeds[k] for k in both])) if both else None,
                                       "ours_mean_v_x": float(np.mean([case["ours_v_x"][k] for k in both])) if both else None}}
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
