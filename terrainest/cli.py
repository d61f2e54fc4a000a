"""The ``terrainest`` command line.

Every subcommand has ``--help``; those that print results accept ``--json`` for machines.
Errors in the user's input (an unknown terrain, a file that is not a recording) exit with
status 2 and a one-line message, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["main", "build_parser"]


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        if math.isinf(value):
            return "inf"
        if value == 0:
            return "0"
        if abs(value) >= 1e4 or abs(value) < 1e-3:
            return f"{value:.3g}"
        return f"{value:.4g}"
    return str(value)


def _table(rows: list[list[str]], header: list[str]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(header, widths)),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


# -- terrains ---------------------------------------------------------------------------------
def _cmd_terrains(args: argparse.Namespace) -> int:
    from terrainest.physics.terrain import TERRAINS, get_terrain

    names = args.names or list(TERRAINS)
    terrains = [get_terrain(n) for n in names]
    if args.json:
        print(json.dumps({t.name: t.to_dict() for t in terrains}, indent=2))
        return 0
    columns = [("name", "name"), ("kind", "kind"), ("E [Pa]", "youngs_modulus"),
               ("n", "contact_exponent"), ("alpha [s/m]", "damping"),
               ("layer [m]", "layer_thickness"), ("rho [kg/m3]", "density"),
               ("Bekker n", "bekker_n"), ("k_phi", "bekker_kphi"), ("mu", "friction"),
               ("rms [m]", "roughness_rms"), ("feature", "feature_kind")]
    rows = [[_fmt(getattr(t, f)) for _, f in columns] for t in terrains]
    print(_table(rows, [c for c, _ in columns]))
    if args.names:
        for t in terrains:
            print(f"\n{t.name}: {t.description}\n  source: {t.source}")
    else:
        print("\n`terrainest terrains NAME` shows a terrain's description and sources; --json gives every field.")
    return 0


# -- inspect ----------------------------------------------------------------------------------
def _nan_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def summarise_recording(rec: Any) -> dict[str, Any]:
    """A plain-JSON summary of a recording (duration, channels, rate, labels, NaN runs)."""
    lost = np.isnan(rec.signals).any(axis=1)
    runs = _nan_runs(lost)
    labels, counts = np.unique(rec.labels, return_counts=True)
    with np.errstate(all="ignore"):
        stats = {
            c: {"mean": float(np.nanmean(rec.signals[:, k])) if np.isfinite(rec.signals[:, k]).any() else None,
                "std": float(np.nanstd(rec.signals[:, k])) if np.isfinite(rec.signals[:, k]).any() else None,
                "nan_fraction": float(np.isnan(rec.signals[:, k]).mean())}
            for k, c in enumerate(rec.channels)
        }
    return {
        "n_samples": rec.n_samples,
        "duration_s": float(rec.t[-1] - rec.t[0] + 1.0 / rec.sample_rate),
        "start_s": float(rec.t[0]),
        "sample_rate_hz": rec.sample_rate,
        "channels": list(rec.channels),
        "channel_stats": stats,
        "labels": {str(k) if k else "(unknown)": int(v) for k, v in zip(labels, counts)},
        "nan_runs": {
            "count": len(runs),
            "samples": int(lost.sum()),
            "longest_s": (max(b - a for a, b in runs) / rec.sample_rate) if runs else 0.0,
            "first": [{"start_s": float(rec.t[a]), "samples": b - a} for a, b in runs[:5]],
        },
        "faults": len(rec.meta.get("faults", [])),
        "meta_keys": sorted(rec.meta),
    }


def _cmd_inspect(args: argparse.Namespace) -> int:
    from terrainest.csvlog import read_csv
    from terrainest.recording import load_recording

    path = Path(args.file)
    if path.suffix.lower() == ".csv":
        rec = read_csv(path, time=args.time)
    else:
        rec = load_recording(path)
    summary = summarise_recording(rec)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"{path}")
    print(f"  samples    {summary['n_samples']}  ({summary['duration_s']:.2f} s from t = "
          f"{summary['start_s']:g} s at {summary['sample_rate_hz']:g} Hz)")
    print(f"  channels   {', '.join(summary['channels'])}")
    print("  labels     " + ", ".join(f"{k}: {v}" for k, v in summary["labels"].items()))
    nr = summary["nan_runs"]
    print(f"  lost       {nr['samples']} samples in {nr['count']} run(s), longest {nr['longest_s']:.2f} s")
    if summary["faults"]:
        print(f"  faults     {summary['faults']} injected (see meta['faults'])")
    rows = [[c, _fmt(s["mean"]) if s["mean"] is not None else "-",
             _fmt(s["std"]) if s["std"] is not None else "-", f"{100 * s['nan_fraction']:.1f}%"]
            for c, s in summary["channel_stats"].items()]
    print(_table(rows, ["channel", "mean", "std", "NaN"]))
    return 0


# -- parser -----------------------------------------------------------------------------------
Command = Callable[[argparse.Namespace], int]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="terrainest",
        description="Probabilistic terrain estimation for walking and wheeled robots.",
    )
    from terrainest import __version__

    parser.add_argument("--version", action="version", version=f"terrainest {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("terrains", help="list the terrain catalogue",
                       description="Print the terrain catalogue (physical parameters in SI units).")
    p.add_argument("names", nargs="*", help="terrains to show (default: all)")
    p.add_argument("--json", action="store_true", help="print every field as JSON")
    p.set_defaults(func=_cmd_terrains)

    p = sub.add_parser("inspect", help="summarise a recording (.npz) or CSV log",
                       description="Summarise a recording: duration, channels, rate, labels, "
                                   "runs of lost (NaN) samples.")
    p.add_argument("file", help="a recording written by Recording.save, or a CSV log")
    p.add_argument("--time", default="time", help="time column of a CSV log (default: time)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_cmd_inspect)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"terrainest {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("terrainest: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
