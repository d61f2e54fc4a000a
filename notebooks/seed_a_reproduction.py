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
# # Seed A: haptic terrain classification with a reservoir network (AMOS II leg)
#
# Borijindakul, Jinuntuya and Manoonpong classify six terrains (floor, sand, foams A-D of
# density 80, 32, 89 and 37 kg/m^3) from the ground contact force of AMOS II's right front leg
# with an echo state network trained online by RLS, and compare it with a standard-deviation
# and a metrology technique (their Table 2 and Fig. 7). Here the leg is simulated
# (`terrainest.physics.HexapodLeg`); training and test recordings come from different seeds.

# %%
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from terrainest.evaluation import seed_a
from terrainest.evaluation.common import training_recordings

MODE = os.environ.get("TERRAINEST_NOTEBOOK_MODE", "full")  # "full", "quick" or "test"
SIZES = {"test": (20.0, 12.0), "quick": (60.0, 30.0), "full": (240.0, 100.0)}[MODE]
SEED = 0
terrains = seed_a.TABLE2_ORDER
train = training_recordings(terrains, seconds=SIZES[0], seeds=(2000 + SEED,), sensors=("leg",))["leg"]
test = training_recordings(terrains, seconds=SIZES[1], seeds=(3000 + SEED,), sensors=("leg",))["leg"]

# %% [markdown]
# ## The haptic feedback on each terrain (seed A Fig. 6)

# %%
fig, axes = plt.subplots(len(terrains), 1, sharex=True, figsize=(9, 8))
for ax, rec in zip(axes, train):
    k = rec.channels.index("foot_force")
    n = int(6 * rec.sample_rate)
    ax.plot(rec.t[:n], rec.signals[:n, k], lw=0.8)
    ax.set_ylabel(str(rec.labels[0]), fontsize=8)
axes[-1].set_xlabel("time [s]")
plt.show()

# %% [markdown]
# ## Table 2 and Fig. 7: three techniques

# %%
result = seed_a.compare(train, test, random_state=SEED)
for name in ("reservoir", "sd", "metrology"):
    print(f"\n{name}: mean accuracy {result[name]['mean_accuracy']:.2f}")
    print("actual \\ predicted".ljust(14), " ".join(c[:7].rjust(7) for c in result["columns"]))
    for t, row in zip(result["terrains"], result[name]["confusion_percent"]):
        print(t.ljust(14), " ".join(f"{v:7.0f}" for v in row))

fig, ax = plt.subplots(figsize=(7, 3))
width = 0.27
x = np.arange(len(result["terrains"]))
for k, name in enumerate(("reservoir", "sd", "metrology")):
    acc = [result[name]["per_terrain_accuracy"][t] for t in result["terrains"]]
    ax.bar(x + (k - 1) * width, acc, width, label=name)
ax.set_xticks(x, result["terrains"])
ax.set_ylabel("accuracy")
ax.legend()
plt.show()

# %% [markdown]
# ## Missing feedback (seed A Fig. 4)
#
# The feedback is removed for a stretch of a floor recording; the network runs on through the
# gap. And with 10% of the samples lost in short gaps everywhere:

# %%
print(result["missing_feedback"])
for name in ("reservoir", "sd", "metrology"):
    print(f"{name:10s} accuracy {result[name]['mean_accuracy']:.2f} -> with 10% dropout "
          f"{result[name]['dropout_mean_accuracy']:.2f}")
