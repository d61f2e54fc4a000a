# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The terrain filter: fusion, sensor loss, bumps, a never-seen terrain, and real data
#
# `TerrainEstimator` turns each sensor's classifier into log-likelihoods (posterior divided by
# the training prior, a floor that bounds one window's influence, tempering by reliability and
# by a learned fusion weight) and fuses them in a sticky hidden-Markov filter with a "new
# terrain" hypothesis. This notebook measures it on simulated courses driven by both rigs and on
# the real BorealTC recordings.

# %%
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from terrainest.estimator import TerrainEstimator
from terrainest.evaluation.common import random_course, simulate_course, training_recordings
from terrainest.physics import TERRAINS, inject_faults

MODE = os.environ.get("TERRAINEST_NOTEBOOK_MODE", "full")  # "full", "quick" or "test"
SIZES = {"test": dict(train=20.0, recordings=1, course=40.0, levels=(0.0, 0.3), splits=1, runs=3),
         "quick": dict(train=90.0, recordings=3, course=150.0, levels=(0.0, 0.1, 0.2, 0.3, 0.5),
                       splits=3, runs=None),
         "full": dict(train=600.0, recordings=6, course=300.0, levels=(0.0, 0.1, 0.2, 0.3, 0.4, 0.5),
                      splits=10, runs=None)}[MODE]
SEED = 0
NOVEL = "carpet"
known = [t for t in TERRAINS if t != NOVEL]
print(MODE, SIZES)

# %% [markdown]
# ## Training on single-terrain recordings of both rigs
#
# Several recordings per terrain, each its own draw of the terrain and of the sensor noise (as
# in `terrainest evaluate --protocol filter`: six of 100 s), so that the models learn how a
# terrain varies between recordings.

# %%
n_rec = SIZES["recordings"]
train = training_recordings(known, seconds=SIZES["train"] / n_rec,
                            seeds=tuple(SEED + 100 * i for i in range(n_rec)))
est = TerrainEstimator(auto_label=False, random_state=SEED).fit(train)
print("fusion weights:", est.fusion_weights_)

# %% [markdown]
# ## One course: clean, and with 20% dropout plus bumps

# %%
course = random_course(known, SIZES["course"], novel=NOVEL, random_state=SEED + 1)
clean = simulate_course(course, random_state=SEED + 2)
faulty = {s: inject_faults(r, dropout=0.2, bumps=0.2, random_state=k) for k, (s, r) in enumerate(clean.items())}
for name, recs in (("clean", clean), ("dropout + bumps", faulty)):
    trace = est.run(recs)
    print(f"{name:16s} steady-state accuracy {trace.accuracy(settle=3.0, known=known):.3f}")

fig, ax = plt.subplots(figsize=(11, 3))
ax.stackplot(trace.t, trace.probs.T, labels=trace.hypotheses)
ax.set_xlabel("time [s]")
ax.set_ylabel("P")
ax.legend(loc="upper left", bbox_to_anchor=(1, 1), fontsize=7)
plt.show()

# %% [markdown]
# ## Degradation against the dropout level
#
# The same course, each sensor losing a growing fraction of its samples in 0.1-1 s gaps.

# %%
levels = SIZES["levels"]
curve = []
for level in levels:
    recs = {s: inject_faults(r, dropout=level, random_state=k) for k, (s, r) in enumerate(clean.items())}
    fused = est.run(recs).accuracy(settle=3.0, known=known)
    single = {s: est.run({s: recs[s]}).accuracy(settle=3.0, known=known) for s in recs}
    curve.append((level, fused, single["leg"], single["whisker"]))
    print(f"dropout {level:.1f}: fused {fused:.3f}, leg {single['leg']:.3f}, whisker {single['whisker']:.3f}")
curve = np.array(curve)
fig, ax = plt.subplots(figsize=(5, 3.2))
for k, label in enumerate(("fused", "leg only", "whisker only"), start=1):
    ax.plot(curve[:, 0], curve[:, k], marker="o", label=label)
ax.set_xlabel("dropout fraction")
ax.set_ylabel("filtered accuracy")
ax.legend()
plt.show()

# %% [markdown]
# ## Real data: BorealTC (Husky A200; IMU and motor current)
#
# Runs split 70/30 at random; IMU alone, motor log alone, and both fused.

# %%
from terrainest.borealtc import default_borealtc_dir
from terrainest.evaluation import borealtc

data_dir = os.environ.get("TERRAINEST_BOREALTC", str(default_borealtc_dir()))
if os.path.isdir(data_dir):
    result = borealtc.run(data=data_dir, seed=SEED, splits=SIZES["splits"], runs_per_class=SIZES["runs"])
    for name in ("imu", "pro", "fused"):
        r = result[name]
        print(f"{name:6s} filtered {r['filtered_accuracy']['mean']:.3f} "
              f"(single window {r['window_accuracy']['mean']:.3f})")
else:
    print(f"BorealTC not found at {data_dir}; set TERRAINEST_BOREALTC")
