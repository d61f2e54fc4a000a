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
# # Your own logs: an honest number for your robot's folder of labelled recordings
#
# You have recordings of your robot, each driven on one known terrain. This notebook reads
# such a folder with `terrainest.load_log_folder`, scores the estimator's defaults on it with
# the `logs` protocol (70/30 splits by run, beside a plain baseline on the same splits) and
# runs one estimator over a run it was not fitted on, to show its belief over time.
#
# **Point it at your folder** with the environment variable `TERRAINEST_LOGS_DIR` (and, for a
# configuration kept outside the folder, `TERRAINEST_LOGS_CONFIG`). Without it, the notebook
# reads the real BorealTC recordings (Husky A200, IMU and motor log, five terrains, CC0) from
# `../shared/data/borealtc` beside the repository.
#
# ## The folder
#
# One subfolder per terrain, named after the terrain; one run is one terrain. Two layouts:
#
# ```
# DIR/                              DIR/
#   grass/                            ASPHALT/
#     run1.csv                          imu_00.csv   pro_00.csv
#     run2.csv                          imu_01.csv   pro_01.csv
#   gravel/                           SNOW/
#     morning.csv                       imu_00.csv   pro_00.csv
# ```
#
# - **`DIR/<terrain>/<run>.csv`** (left): one file per run with every channel. Every numeric
#   column but `time` becomes one sensor, `"imu"`.
# - **`DIR/<terrain>/<sensor>_<run>.csv`** (right, BorealTC's): one file per sensor and run,
#   paired by the run key (`imu_00.csv` with `pro_00.csv`). Every file prefix is a sensor, and
#   every numeric column but `time` of its files is one of its channels. A run missing a
#   sensor's file is used with the sensors it has. Each sensor keeps its own sample rate
#   (BorealTC: IMU 100 Hz, motor log 6.5 Hz) and the sensors are aligned by time.
#
# Each file has a header row and a time column; an empty cell is a lost sample.
#
# ## The optional `terrainest.json`
#
# When the defaults do not fit, `DIR/terrainest.json` says what the files hold (or pass the same
# as `config=`, a path or a dict, for a folder you cannot write to). Every key is optional:
#
# ```json
# {"sensors": {"imu": ["wx", "wy", "wz", "ax", "ay", "az"], "pro": ["curL", "curR"]},
#  "time": "stamp",
#  "time_unit": "ms"}
# ```
#
# - `sensors`: sensor -> its columns (channel groups). In the runs layout this splits one file
#   into several sensors; in the sensors layout the names are the file prefixes, and only these
#   sensors and columns are read.
# - `time`: the name of the time column (default `"time"`).
# - `time_unit`: `"s"` (default), `"ms"`, `"us"` or `"ns"`.
#
# and, rarely needed: `terrains` (which folders to use, or folder -> terrain name), `layout`
# (`"runs"` or `"sensors"`, default found from the file names), `rate_tolerance` (how far a
# sensor's files' rates may differ and still be resampled to one rate, default 1%) and
# `delimiter`.

# %%
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

import terrainest
from terrainest.evaluation import logs
from terrainest.logfolder import FolderConfig
from terrainest.plotting import belief_figure

MODE = os.environ.get("TERRAINEST_NOTEBOOK_MODE", "full")  # "full", "quick" or "test"
SEED = 0
try:
    HERE = Path(__file__).resolve().parent  # run as a script
except NameError:
    HERE = Path.cwd()  # in Jupyter: the notebook's folder
DEFAULT_LOGS_DIR = HERE.parent.parent / "shared" / "data" / "borealtc"
LOGS_DIR = Path(os.environ.get("TERRAINEST_LOGS_DIR") or DEFAULT_LOGS_DIR)
CONFIG = os.environ.get("TERRAINEST_LOGS_CONFIG") or None  # None: DIR/terrainest.json or defaults
if not LOGS_DIR.is_dir():
    raise FileNotFoundError(
        f"no folder of logs at {LOGS_DIR}: set TERRAINEST_LOGS_DIR to your folder "
        "(DIR/<terrain>/<run>.csv or DIR/<terrain>/<sensor>_<run>.csv); by default this notebook "
        "reads the BorealTC recordings from ../shared/data/borealtc beside the repository")
print(MODE, LOGS_DIR)

# A configuration is checked when it is read; FolderConfig shows what it means (a typo in a key
# is an error naming the keys there are).
print(FolderConfig.from_mapping({"sensors": {"imu": ["wx", "wy", "wz", "ax", "ay", "az"]},
                                 "time": "stamp", "time_unit": "ms"}))

# %% [markdown]
# In the tiny `test` mode (what the test suite runs), the folder is a small one written to a
# temporary directory: the first 40 s of three BorealTC runs of each of three terrains, in the
# sensors layout, with the time in ms in a column `stamp`, described by a `terrainest.json`.
# Its numbers say nothing about the library; they only show that every step runs. (Three runs
# per terrain, so that every split trains on two runs of each terrain: an estimator that has
# seen a terrain on one run only calls most windows of its other runs "new".)

# %%
TINY_RUNS = {"ASPHALT": ("00", "03", "04"), "SANDY_LOAM": ("01", "04", "06"),
             "SNOW": ("05", "06", "07")}
TINY_SECONDS = 40.0


def write_tiny_folder(source: Path, target: Path) -> Path:
    """The first seconds of a few BorealTC runs, as <terrain>/<sensor>_<run>.csv with ms times."""
    for terrain, keys in TINY_RUNS.items():
        (target / terrain).mkdir(parents=True)
        for key in keys:
            for sensor in ("imu", "pro"):
                rec = terrainest.read_csv(source / terrain / f"{sensor}_{key}.csv")
                rec = rec.between(rec.t[0], rec.t[0] + TINY_SECONDS)
                np.savetxt(target / terrain / f"{sensor}_{key}.csv",
                           np.column_stack([rec.t * 1e3, rec.signals]), delimiter=",", fmt="%.10g",
                           header=",".join(("stamp", *rec.channels)), comments="")
    config = {"sensors": {"imu": ["wx", "wy", "wz", "ax", "ay", "az"],
                          "pro": ["curL", "curR", "velL", "velR"]},
              "time": "stamp", "time_unit": "ms"}
    (target / "terrainest.json").write_text(json.dumps(config, indent=1))
    return target


if MODE == "test":
    tiny = tempfile.TemporaryDirectory(prefix="terrainest-own-logs-")  # never in the repository
    DATA = write_tiny_folder(LOGS_DIR, Path(tiny.name))
    CONFIG = None  # the tiny folder's own terrainest.json
    print((DATA / "terrainest.json").read_text())
else:
    DATA = LOGS_DIR

# %% [markdown]
# ## What the folder holds
#
# `load_log_folder` reads every file (and checks it: a missing column, a bad row, sensors at
# rates that are not one rate are errors that name the file). Look at what it found: the
# terrains, how many runs and minutes each has, the sensors with their channels and rates, and
# the runs that miss a sensor's file.

# %%
folder = terrainest.load_log_folder(DATA, config=CONFIG)
print(folder)
print(f"\n{'terrain':12s} {'runs':>5s} {'with every sensor':>18s} {'minutes':>8s}")
for terrain in folder.terrains:
    runs = [r for r in folder.runs if r.terrain == terrain]
    whole = sum(len(r.sensors) == len(folder.sensors) for r in runs)
    minutes = sum(max(rec.duration for rec in r.sensors.values()) for r in runs) / 60
    print(f"{terrain:12s} {len(runs):5d} {whole:18d} {minutes:8.1f}")
print()
for sensor in folder.sensors:
    first = next(r.sensors[sensor] for r in folder.runs if sensor in r.sensors)
    print(f"sensor {sensor!r}: {folder.sample_rates[sensor]:g} Hz, channels {list(first.channels)}")
partial = [f"{r.name} ({', '.join(r.sensors)} only)" for r in folder.runs
           if len(r.sensors) < len(folder.sensors)]
print("runs missing a sensor:", partial or "none")

# %% [markdown]
# ## The `logs` protocol: the defaults against a baseline
#
# `terrainest.evaluation.logs.run` splits the runs 70/30 (stratified by terrain, whole runs on
# either side), fits `TerrainEstimator()` with its defaults on the training runs, runs it over
# each test run with all sensors fused and with each sensor alone, and scores a plain baseline
# (log band powers + logistic regression per window, then a sticky HMM) on the same splits.
# Here: one split in `test` mode, the first two splits (`quick=True`) otherwise. The full ten
# splits, from a shell (add `--workers 2` to use two cores, `--open-set` to leave every terrain
# out in turn and score how often it is called "new"):
#
# ```bash
# terrainest evaluate --protocol logs --data DIR --seed 0 --json
# ```

# %%
split_args = {"splits": 1} if MODE == "test" else {"quick": True}
report = logs.run(data=DATA, config=CONFIG, seed=SEED, progress=MODE != "test", **split_args)
print("test runs of each split:", report["setup"]["test_runs"])

# %% [markdown]
# The key figures, as mean and sd over the splits. An accuracy pools the windows of the test
# runs; a window called "new" or a created class, or one without evidence, counts as wrong.
#
# - **fused filtered**: the estimator's answer, all sensors fused and filtered over time.
# - **baseline filtered**: the baseline's answer on the same windows. *The library must not lose
#   to it*: if it does on your folder, that is a shortcoming of the defaults (please report it).
# - **per sensor, filtered / window**: each sensor alone, after the filter and window by window.
#   *Filtered should be >= window* (the filter adds evidence over time; below, it locks onto
#   wrong terrains), and fused should be at least the better sensor alone.
# - **called new**: the share of windows of known terrains called "new" or a created class.
#   Every test terrain was trained on, so *it should be small* (a few percent at most).
# - **created classes**: classes the estimator created over the test runs; *should be 0*.
# - **ece**: calibration error of the filtered posterior (how far its confidence is from its
#   accuracy); about 0.05 or less means its probabilities can be taken at face value.

# %%
def summary(entry):
    per_split = ", ".join(f"{v:.3f}" for v in entry["per_split"])
    return f"{entry['mean']:8.3f} {entry['std']:7.3f}   [{per_split}]"


rows = [("fused filtered", report["fused_filtered"]), ("fused window", report["fused_window"]),
        ("baseline filtered", report["baseline_filtered"]),
        ("baseline window", report["baseline_window"])]
for sensor, entry in report["per_sensor"].items():
    rows += [(f"{sensor} filtered", entry["filtered"]), (f"{sensor} window", entry["window"])]
rows += [("called new", report["called_new"]), ("created classes", report["created_classes"]),
         ("ece", report["ece"]), ("fit s", report["fit_s"]), ("run s (test runs)", report["run_s"])]
print(f"{'figure':20s} {'mean':>8s} {'sd':>7s}   per split")
for name, entry in rows:
    print(f"{name:20s} {summary(entry)}")
recall = {k: round(v["mean"], 3) for k, v in report["per_class_recall"].items()}
print("\nrecall per terrain:", recall)

# %% [markdown]
# What to look at, figure by figure (in `test` mode, on 40 s snippets, some fail: that is the
# tiny data, not your folder):

# %%
def mean(key):
    return report[key]["mean"]


checks = [("fused filtered >= baseline filtered",
           mean("fused_filtered") >= mean("baseline_filtered")),
          ("fused >= the better sensor alone", mean("fused_minus_best_sensor") >= 0)]
checks += [(f"{s}: filtered >= window", e["filtered"]["mean"] >= e["window"]["mean"])
           for s, e in report["per_sensor"].items()]
checks += [("called new <= 3%", mean("called_new") <= 0.03),
           ("no class created", mean("created_classes") == 0), ("ece <= 0.05", mean("ece") <= 0.05)]
for what, ok in checks:
    print(f"{'ok  ' if ok else 'LOOK'}  {what}")

# %% [markdown]
# ## One estimator, one run it has not seen
#
# The same defaults, fitted on every run but one (`folder.recordings`: sensor -> list of
# recordings, runs with every sensor first), then run over the held-out run (`folder.course`:
# sensor -> its recording). The held-out run is the first one that has every sensor and whose
# terrain has other runs; set `HELD_OUT` to a run's name (`"SNOW/05"`) to choose another.

# %%
HELD_OUT = None
counts = {t: sum(r.terrain == t for r in folder.runs) for t in folder.terrains}
held = folder.run(HELD_OUT) if HELD_OUT else next(
    r for r in folder.runs if len(r.sensors) == len(folder.sensors) and counts[r.terrain] > 1)
est = terrainest.TerrainEstimator(random_state=SEED).fit(
    folder.recordings([r for r in folder.runs if r is not held]))
trace = est.run(folder.course(held))
print(f"held out {held.name}: accuracy {trace.accuracy():.3f} over the {trace.coverage():.0%} of "
      f"its windows with evidence; fusion weights {est.fusion_weights_}")
print("created on the way:", [c["name"] for c in trace.created] or "nothing")

# %% [markdown]
# The belief over time: the probability of every hypothesis (the known terrains, any class
# created on the way, and "new"), with the true terrain in the strip above. A good run settles
# on the true terrain within a few windows and stays there.

# %%
def show(fig, name):
    """Show a figure in Jupyter; run as a script, write it to a temporary PNG and say where."""
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=100)
    try:
        from IPython import get_ipython
        from IPython.display import Image, display
    except ImportError:
        get_ipython = None
    if get_ipython is not None and get_ipython() is not None:
        display(Image(png.getvalue()))
    else:
        path = Path(tempfile.gettempdir()) / f"{name}.png"
        path.write_bytes(png.getvalue())
        print("figure written to", path)


show(belief_figure(trace.t, trace.probs, trace.hypotheses, truth=trace.truth, events=trace.events,
                   title=f"belief over the held-out run {held.name}"), "own_logs_belief")
step = max(1, trace.t.size // 12)
print(f"{'t [s]':>7s}  {'truth':12s} {'most probable':14s} {'P':>5s}")
for k in range(0, trace.t.size, step):
    top = int(np.argmax(trace.probs[k]))
    print(f"{trace.t[k]:7.1f}  {trace.truth[k]:12s} {trace.map[k] or '(no evidence)':14s} "
          f"{trace.probs[k, top]:5.2f}")

# %%
if MODE == "test":
    tiny.cleanup()
