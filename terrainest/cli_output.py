"""Output helpers of the ``terrainest`` command line: number formatting, tables, ``--json``."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

__all__ = ["_fmt", "_table", "_emit", "_format_result", "_json_flag", "_quiet_flag"]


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


def _emit(args: argparse.Namespace, data: Any, text: str) -> int:
    """Print `data` as JSON with ``--json``, else `text`; exit status 0."""
    print(json.dumps(data, indent=2) if args.json else text)
    return 0


def _format_result(result: Any, indent: int = 0) -> str:
    pad = "  " * indent
    lines = []
    if isinstance(result, dict):
        for k, v in result.items():
            if isinstance(v, dict):
                lines.append(f"{pad}{k}:")
                lines.append(_format_result(v, indent + 1))
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v) and len(v) <= 12:
                lines.append(f"{pad}{k}:")  # a short list of records: one line each
                for x in v:
                    lines.append(f"{pad}  - " + ", ".join(
                        f"{a}: {_fmt(b) if isinstance(b, float) else b}" for a, b in x.items()))
            elif isinstance(v, list) and len(v) > 12:
                lines.append(f"{pad}{k}: [{len(v)} values]")
            else:
                lines.append(f"{pad}{k}: {_fmt(v) if isinstance(v, float) else v}")
    else:
        lines.append(f"{pad}{result}")
    return "\n".join(lines)


def _json_flag(p: argparse.ArgumentParser, help: str = "print machine-readable JSON") -> None:
    p.add_argument("--json", action="store_true", help=help)


def _quiet_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar (there is none anyway when standard error is not a terminal)")
