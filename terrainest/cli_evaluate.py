"""``terrainest evaluate``: the protocols, the options each takes, the subcommand."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Callable

from terrainest.cli_output import _emit, _format_result, _json_flag

__all__ = ["PROTOCOLS", "EVALUATE_OPTIONS", "_add_evaluate"]

PROTOCOLS = {
    "borealtc": "terrainest.evaluation.borealtc",
    "filter": "terrainest.evaluation.filter_study",
    "seed-a": "terrainest.evaluation.seed_a",
    "seed-b": "terrainest.evaluation.seed_b",
    "whisker-calibration": "terrainest.evaluation.whisker_calibration",
    "leg-calibration": "terrainest.evaluation.leg_calibration",
    "model": "terrainest.evaluation.model_eval",
    "faults": "terrainest.evaluation.faults",
    "logs": "terrainest.evaluation.logs",
}


#: The options of ``terrainest evaluate`` passed on to a protocol's ``run``: option -> keyword.
EVALUATE_OPTIONS = {"--seed": "seed", "--data": "data", "--model": "model", "--quick": "quick",
                    "--train-seconds": "train_seconds", "--train-recordings": "train_recordings",
                    "--config": "config", "--splits": "splits", "--open-set": "open_set",
                    "--workers": "workers", "--scheduler": "scheduler", "--window": "window_s",
                    "--train-fraction": "train_fraction"}


def _protocol_kwargs(args: argparse.Namespace, run: Callable[..., Any]) -> dict[str, Any]:
    """The keywords of `run` for the options the user gave; ValueError for one it does not take.

    An option counts as given when it differs from its unset default (None, or False for a
    flag); every given option must be a keyword of the protocol's `run`, so none is dropped.
    """
    import inspect

    params = inspect.signature(run).parameters
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    accepted = sorted(opt for opt, key in EVALUATE_OPTIONS.items() if key in params)
    kwargs: dict[str, Any] = {}
    for option, key in EVALUATE_OPTIONS.items():
        value = getattr(args, key)
        if value is None or value is False:
            continue
        if key not in params and not takes_any:
            raise ValueError(f"protocol {args.protocol!r} does not take {option}; it takes "
                             f"{', '.join(accepted) or 'no options'}")
        kwargs[key] = value
    options = {key: opt for opt, key in EVALUATE_OPTIONS.items()}
    for key, p in params.items():
        if p.kind is p.KEYWORD_ONLY and p.default is p.empty and key not in kwargs:
            raise ValueError(f"protocol {args.protocol!r} needs {options.get(key, key)}")
    if "data" in kwargs and args.protocol != "model":
        if len(kwargs["data"]) > 1:
            raise ValueError(f"protocol {args.protocol!r} reads one --data folder")
        kwargs["data"] = kwargs["data"][0]
    if "progress" in params:
        kwargs["progress"] = not args.json
    return kwargs


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import importlib

    if args.protocol not in PROTOCOLS:
        raise ValueError(f"unknown protocol {args.protocol!r}; choose one of {sorted(PROTOCOLS)}")
    if args.protocol == "model" and args.model is None:
        raise ValueError("--protocol model needs --model FILE (from `terrainest train`) and --data DIR")
    module = importlib.import_module(PROTOCOLS[args.protocol])
    kwargs = _protocol_kwargs(args, module.run)
    if args.model is not None and not Path(args.model).exists():
        raise FileNotFoundError(f"no such model file: {args.model}")
    result = module.run(**kwargs)
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2))
    return _emit(args, result, _format_result(result))


def _add_evaluate(sub: Any) -> None:
    p = sub.add_parser("evaluate", help="run an evaluation protocol",
                       description="Run an evaluation protocol; every protocol reruns with one "
                                   "command and a seed. An option the protocol does not take is "
                                   "refused, never ignored.")
    p.add_argument("--protocol", required=True, choices=sorted(PROTOCOLS))
    p.add_argument("--data", action="append", help="data folder the protocol reads (BorealTC; a "
                                                   "folder of labelled logs for --protocol logs; "
                                                   "dataset folders for --protocol model; repeatable)")
    p.add_argument("--config", help="configuration of the --data folder of labelled logs "
                                    "(default DIR/terrainest.json; --protocol logs)")
    p.add_argument("--splits", type=int, default=None,
                   help="random splits by run (protocol logs, default 10; borealtc)")
    p.add_argument("--train-fraction", type=float, default=None,
                   help="share of every terrain's runs trained on (protocol logs, default 0.7; "
                        "0.2 asks how the defaults do with few training runs)")
    p.add_argument("--open-set", action="store_true",
                   help="also leave every terrain out in turn and score it as new (protocol logs)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes over the splits (protocol logs; results do not depend on it)")
    p.add_argument("--scheduler", default=None,
                   help="Dask scheduler address (tcp://host:8786) or 'local' to run the splits on "
                        "(protocol logs; needs terrainest[dask]; results do not depend on it)")
    p.add_argument("--model", help="a model file from `terrainest train` (--protocol model)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the protocol's, 0)")
    p.add_argument("--quick", action="store_true", help="a smaller, faster version")
    p.add_argument("--train-seconds", type=float, default=None,
                   help="training seconds per terrain (protocols filter, faults, seed-a)")
    p.add_argument("--window", type=float, default=None, dest="window_s",
                   help="window length in s (protocol seed-a, default 3)")
    p.add_argument("--train-recordings", type=int, default=None,
                   help="recordings the training seconds are split over, each its own draw of "
                        "the terrain (protocols filter, default 6, and faults, default 1)")
    p.add_argument("--out", help="also write the JSON result to this file")
    _json_flag(p)
    p.set_defaults(func=_cmd_evaluate)
