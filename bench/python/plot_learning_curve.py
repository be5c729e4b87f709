"""Plot a train-stage1 log.csv: mean return, episode length and world-model R².

Usage: python plot_learning_curve.py runs/<name>/log.csv out.png
"""
import csv
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

rows = list(csv.DictReader(open(sys.argv[1])))
def col(name):
    return [float(r[name]) if r.get(name) not in (None, "", "NaN") else math.nan for r in rows]

steps = [s / 1e6 for s in col("env_steps")]
fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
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
for a in ax:
    a.grid(alpha=0.3)
fig.tight_layout()
fig.savefig(sys.argv[2], dpi=110)
print(f"wrote {sys.argv[2]} from {len(rows)} iterations")
