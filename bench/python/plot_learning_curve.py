"""Plot a train-stage1 log.csv: mean return, episode length and world-model R², plus the
best-checkpoint validation (validation.csv beside the log) when the run has one.

Usage: python plot_learning_curve.py runs/<name>/log.csv out.png
"""
import csv
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

rows = list(csv.DictReader(open(sys.argv[1])))
def col(name):
    return [float(r[name]) if r.get(name) not in (None, "", "NaN") else math.nan for r in rows]

steps = [s / 1e6 for s in col("env_steps")]
val_path = os.path.join(os.path.dirname(sys.argv[1]), "validation.csv")
val = list(csv.DictReader(open(val_path))) if os.path.exists(val_path) else []
fig, ax = plt.subplots(1, 4 if val else 3, figsize=(17 if val else 13, 3.6))
ax[0].plot(steps, col("mean_return"))
ax[0].set(xlabel="env steps (M)", ylabel="mean episode return", title="PPO base policy")
ax[1].plot(steps, col("mean_length"))
ax[1].set(xlabel="env steps (M)", ylabel="mean episode length (steps)", title="episode length (max 1000)")
if "wm_r2_gravity_h5" in rows[0]:
    ax[2].plot(steps, col("wm_r2_gravity_h5"), label="world model, 5-step gravity")
    ax[2].plot(steps, col("recon_r2_gravity"), label="Recon, current gravity")
    ax[2].set_ylim(-0.2, 1.0)
    ax[2].legend()
ax[2].set(xlabel="env steps (M)", ylabel="held-out R²", title="substate models")
if val:
    per_it = steps[-1] / len(steps) if steps else 0.0
    vx = [float(r["iteration"]) * per_it for r in val]
    ax[3].plot(vx, [float(r["e_track_mean"]) for r in val], "o-", ms=3, label="mean over speeds")
    best = min((r for r in val if int(r["falls"]) == 0), key=lambda r: float(r["e_track_mean"]), default=None)
    if best is not None:
        ax[3].axvline(float(best["iteration"]) * per_it, color="k", ls="--", lw=0.8,
                      label=f"selected: iteration {best['iteration']}")
    ax[3].set(xlabel="env steps (M)", ylabel="flat tracking RMS (m/s)", title="validation (select.speeds)")
    ax[3].legend()
for a in ax:
    a.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=110)
print(f"wrote {sys.argv[2]} from {len(rows)} iterations")
