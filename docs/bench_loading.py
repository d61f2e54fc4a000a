"""Time CSV readers on the BorealTC logs and on a large synthetic log (see docs/loading.md).

Run from the repository root: ``python docs/bench_loading.py [--rows 200000] [--repeat 3]``.
pandas and pyarrow are timed when importable (they are not dependencies of terrainest).
Each reader parses the numeric columns into a float64 array; "exact" says whether every value
equals Python's ``float()`` of the text (what the reference reader returns).
"""

from __future__ import annotations

import argparse
import csv
import glob
import math
import os
import tempfile
import time
from pathlib import Path

import numpy as np

BOREALTC = Path(__file__).resolve().parents[2] / "shared" / "data" / "borealtc"


def read_csv_module(path):
    with open(path, newline="", encoding="utf-8") as fh:
        rows = csv.reader(fh)
        next(rows)
        return np.array([[float(v) for v in row] for row in rows if row])


def read_loadtxt(path):
    return np.loadtxt(path, delimiter=",", skiprows=1, dtype=float, comments=None,
                      quotechar='"', encoding="utf-8", ndmin=2)


def read_genfromtxt(path):
    return np.genfromtxt(path, delimiter=",", skip_header=1, dtype=float, comments=None,
                         encoding="utf-8", ndmin=2)


def read_terrainest(path):
    from terrainest import read_csv
    rec = read_csv(path)
    return np.column_stack([rec.t, rec.signals])


def read_reference(path):
    """terrainest's reference parser alone (the csv module and float(), row by row)."""
    from terrainest import csvlog
    path = Path(path)
    text = csvlog._read_text(path)
    cols = csvlog._find_columns(path, csvlog._read_header(path, text, ","), "time", None, None)
    t, signals, _ = csvlog._parse_rows(path, text, cols, ",")
    return np.column_stack([t, signals])


def readers():
    out = {"csv module + float()": read_csv_module, "numpy.loadtxt": read_loadtxt,
           "numpy.genfromtxt": read_genfromtxt,
           "terrainest.read_csv, reference parser only": read_reference,
           "terrainest.read_csv": read_terrainest}
    try:
        import pandas as pd

        out[f"pandas {pd.__version__} (C engine)"] = lambda p: pd.read_csv(p, dtype=float).to_numpy()
    except ImportError:
        pass
    try:
        import pyarrow as pa
        import pyarrow.csv as pacsv

        def read_pyarrow(p, threads=True):
            opts = pacsv.ReadOptions(use_threads=threads)
            table = pacsv.read_csv(p, read_options=opts)
            return np.column_stack([c.to_numpy() for c in table.columns]).astype(float)

        out[f"pyarrow {pa.__version__}"] = read_pyarrow
        out[f"pyarrow {pa.__version__} (one thread)"] = lambda p: read_pyarrow(p, threads=False)
    except ImportError:
        pass
    return out


def synthetic(path, rows, seed=0):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.004, 0.006, rows))
    data = np.column_stack([t, rng.normal(size=(rows, 6)) * [1, 1, 1, 5, 5, 9.8]])
    with open(path, "w") as fh:
        fh.write("time,wx,wy,wz,ax,ay,az\n")
        for row in data:
            fh.write(",".join(repr(float(v)) for v in row) + "\n")


def best_of(fn, files, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        arrays = [fn(f) for f in files]
        times.append(time.perf_counter() - t0)
    return min(times), arrays


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        big = os.path.join(tmp, "synthetic.csv")
        synthetic(big, args.rows)
        sets = {f"synthetic, {args.rows} rows x 7 columns": [big]}
        boreal = sorted(glob.glob(str(BOREALTC / "*" / "*.csv")))
        if boreal:
            sets[f"BorealTC, {len(boreal)} files"] = boreal
        for name, files in sets.items():
            _, ref = best_of(read_csv_module, files, 1)
            table = readers()
            best = {label: math.inf for label in table}
            exact = {}
            for _ in range(args.repeat):  # rounds over all readers: load changes hit them alike
                for label, fn in table.items():
                    seconds, arrays = best_of(fn, files, 1)
                    best[label] = min(best[label], seconds)
                    exact[label] = all(np.array_equal(a, b) for a, b in zip(arrays, ref))
            print(f"\n{name}\n| reader | best of {args.repeat} (s) | exact |\n| --- | --- | --- |")
            for label in table:
                print(f"| {label} | {best[label]:.3f} | {'yes' if exact[label] else 'no'} |")
    if BOREALTC.is_dir():
        from terrainest.logfolder import load_log_folder

        seconds, folders = best_of(load_log_folder, [BOREALTC], args.repeat)
        print(f"\nload_log_folder(BorealTC): {seconds:.2f} s (best of {args.repeat}), {folders[0]}")
    print(f"load average at the end: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
