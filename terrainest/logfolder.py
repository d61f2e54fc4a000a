"""A folder of labelled logs: one terrain per subfolder, one run per file or per sensor and file.

Layouts
-------
``DIR/<terrain>/<run>.csv``
    One file per run holding every channel ("runs" layout). By default every numeric column but
    the time (of the first file; every file must have them) is one sensor, ``"imu"``; a
    configuration can split the columns into sensors.
``DIR/<terrain>/<sensor>_<run>.csv``
    One file per sensor and run ("sensors" layout), paired by the run key, as BorealTC's
    ``imu_00.csv`` and ``pro_00.csv``. A run missing a sensor's file is kept with the sensors it
    has. By default every file prefix is a sensor and every numeric column but the time (of its
    first file) is one of its channels.

The layout is "sensors" when the configuration says so, when its sensors are the files'
prefixes, or when every file name has a ``<prefix>_`` and there are at least two prefixes;
otherwise "runs".

Configuration
-------------
``DIR/terrainest.json``, or the `config` argument of `load_log_folder` (a path to such a file or
a mapping, for a folder you cannot write to), with any of these keys:

``sensors``        sensor -> list of columns (only these sensors are loaded)
``time``           name of the time column (default ``"time"``)
``time_unit``      ``"s"``, ``"ms"``, ``"us"`` or ``"ns"`` (default ``"s"``)
``terrains``       the terrain folders to use: a list, or folder -> terrain name
``layout``         ``"runs"`` or ``"sensors"`` (default: found from the file names)
``rate_tolerance`` relative difference of a sensor's file rates that is one rate (default 0.01)
``delimiter``      field separator (default ``","``)

Each sensor keeps its own rate; its files are brought to one rate (`common_rate`, `resample`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Iterable, Iterator, Mapping, Sequence

from terrainest.csvlog import TIME_UNITS, read_csv
from terrainest.recording import Recording
from terrainest.resample import common_rate, resample

__all__ = ["load_log_folder", "LogFolder", "LogRun", "FolderConfig", "CONFIG_FILE",
           "DEFAULT_SENSOR"]

CONFIG_FILE = "terrainest.json"
#: The sensor name of the "runs" layout when no configuration names sensors.
DEFAULT_SENSOR = "imu"
_LAYOUTS = ("runs", "sensors")
_SNIFF_BYTES = 1 << 16


@dataclass(frozen=True)
class FolderConfig:
    """What a folder's ``terrainest.json`` says (see the module docstring for the keys)."""

    sensors: dict[str, tuple[str, ...]] | None = None
    time: str = "time"
    time_unit: str = "s"
    terrains: dict[str, str] | None = None
    layout: str | None = None
    rate_tolerance: float = 0.01
    delimiter: str = ","

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], where: str = "config") -> "FolderConfig":
        """Check a configuration mapping; ValueError names `where` and the bad key."""
        if not isinstance(mapping, Mapping):
            raise ValueError(f"{where} must be a JSON object (a mapping), got {type(mapping).__name__}")
        known = [f for f in cls.__dataclass_fields__]
        unknown = sorted(set(mapping) - set(known))
        if unknown:
            raise ValueError(f"{where} has unknown keys {unknown}; the keys are {known}")
        out = dict(mapping)
        if "sensors" in out:
            out["sensors"] = _check_sensors(out["sensors"], where)
        if "terrains" in out:
            out["terrains"] = _check_terrains(out["terrains"], where)
        for key in ("time", "delimiter"):
            if key in out and not (isinstance(out[key], str) and out[key]):
                raise ValueError(f"{where}: {key} must be a non-empty string, got {out[key]!r}")
        if out.get("time_unit", "s") not in TIME_UNITS:
            raise ValueError(f"{where}: time_unit must be one of {list(TIME_UNITS)}, "
                             f"got {out['time_unit']!r}")
        if out.get("layout") not in (None, *_LAYOUTS):
            raise ValueError(f"{where}: layout must be one of {list(_LAYOUTS)}, got {out['layout']!r}")
        tol = out.get("rate_tolerance", 0.01)
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (
                math.isfinite(tol) and tol >= 0):
            raise ValueError(f"{where}: rate_tolerance must be a number >= 0, got {tol!r}")
        return cls(**out)


def _check_sensors(sensors: Any, where: str) -> dict[str, tuple[str, ...]]:
    if not isinstance(sensors, Mapping) or not sensors:
        raise ValueError(f"{where}: sensors must map each sensor name to a list of columns, "
                         f"got {sensors!r}")
    out = {}
    for name, columns in sensors.items():
        if isinstance(columns, str) or not isinstance(columns, Sequence) or not columns or not all(
                isinstance(c, str) and c for c in columns):
            raise ValueError(f"{where}: sensors[{name!r}] must be a non-empty list of column "
                             f"names, got {columns!r}")
        out[str(name)] = tuple(columns)
    return out


def _check_terrains(terrains: Any, where: str) -> dict[str, str]:
    if isinstance(terrains, Mapping):
        pairs = list(terrains.items())
    elif isinstance(terrains, Sequence) and not isinstance(terrains, str):
        pairs = [(t, t) for t in terrains]
    else:
        raise ValueError(f"{where}: terrains must be a list of folder names or a mapping "
                         f"folder -> terrain name, got {terrains!r}")
    if not pairs or not all(isinstance(a, str) and a and isinstance(b, str) and b for a, b in pairs):
        raise ValueError(f"{where}: terrains must name at least one folder, as strings, got "
                         f"{terrains!r}")
    return dict(pairs)


@dataclass(frozen=True)
class LogRun:
    """One run: its terrain, its key (the file name's run part) and its recordings by sensor.

    Every recording is labelled with `terrain` on every sample and has times in s.
    """

    terrain: str
    key: str
    sensors: Mapping[str, Recording] = field(repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "sensors", MappingProxyType(dict(self.sensors)))

    @property
    def name(self) -> str:
        """``"<terrain folder>/<key>"``, the run's name in messages and in ``meta["run"]``."""
        return str(next(iter(self.sensors.values())).meta.get("run", f"{self.terrain}/{self.key}"))

    def __repr__(self) -> str:
        return f"LogRun({self.name!r}, terrain={self.terrain!r}, sensors={list(self.sensors)})"


class LogFolder:
    """The runs of a folder of labelled logs, ready for `TerrainEstimator`.

    Attributes
    ----------
    root : Path
        The folder read.
    runs : tuple of LogRun
        In terrain-folder order, then natural order of the run keys.
    sensors : tuple of str
        Every sensor some run has.
    sample_rates : dict of str -> float
        The one rate (Hz) of each sensor's recordings.
    """

    def __init__(self, root: Path, runs: Sequence[LogRun], sample_rates: Mapping[str, float]):
        self.root = Path(root)
        self.runs = tuple(runs)
        self.sample_rates = dict(sample_rates)
        self.sensors = tuple(self.sample_rates)

    @property
    def terrains(self) -> tuple[str, ...]:
        """The terrain names, in folder order."""
        return tuple(dict.fromkeys(r.terrain for r in self.runs))

    def __len__(self) -> int:
        return len(self.runs)

    def __iter__(self) -> Iterator[LogRun]:
        return iter(self.runs)

    def __getitem__(self, run: "int | str") -> LogRun:
        return self.run(run)

    def __repr__(self) -> str:
        rates = ", ".join(f"{s}: {r:g} Hz" for s, r in self.sample_rates.items())
        return (f"LogFolder({str(self.root)!r}, {len(self.runs)} runs, terrains={list(self.terrains)}, "
                f"sensors={{{rates}}})")

    def run(self, run: "int | str | LogRun") -> LogRun:
        """A run by position, by name (``"SNOW/00"``) or as given."""
        if isinstance(run, LogRun):
            return run
        if isinstance(run, (int,)) and not isinstance(run, bool):
            if not -len(self.runs) <= run < len(self.runs):
                raise IndexError(f"run {run} out of range: the folder has {len(self.runs)} runs")
            return self.runs[run]
        for r in self.runs:
            if r.name == run:
                return r
        names = [r.name for r in self.runs]
        shown = names if len(names) <= 8 else names[:8] + ["..."]
        raise KeyError(f"no run {run!r} in {self.root}; runs are {shown}")

    def recordings(self, runs: "Iterable[int | str | LogRun] | None" = None, *,
                   sensors: Iterable[str] | None = None,
                   partial: bool = True) -> dict[str, list[Recording]]:
        """The input of `TerrainEstimator.fit`: sensor -> list of recordings of the runs.

        The runs that have every one of the `sensors` come first, in the same order in every
        list, so that position k is one run for all sensors (fit then pairs their windows).
        The runs that miss a sensor follow in the lists of the sensors they have (``partial``);
        when more than one sensor has such runs, their positions are different runs, so pass
        ``partial=False`` to leave them out if fusion should see only paired windows.

        Parameters
        ----------
        runs : iterable of int, str or LogRun, optional
            Default: every run.
        sensors : iterable of str, optional
            Default: every sensor of the folder.
        partial : bool
            Include the runs that miss some of the `sensors`.
        """
        chosen = self.runs if runs is None else [self.run(r) for r in runs]
        names = self.sensors if sensors is None else tuple(sensors)
        unknown = [s for s in names if s not in self.sensors]
        if unknown:
            raise ValueError(f"unknown sensors {unknown}; this folder has {list(self.sensors)}")
        full = [r for r in chosen if all(s in r.sensors for s in names)]
        rest = [r for r in chosen if partial and not all(s in r.sensors for s in names)]
        out: dict[str, list[Recording]] = {s: [] for s in names}
        for r in full + rest:
            for s in names:
                if s in r.sensors:
                    out[s].append(r.sensors[s])
        return {s: recs for s, recs in out.items() if recs}

    def course(self, run: "int | str | LogRun") -> dict[str, Recording]:
        """The input of `TerrainEstimator.run` for one run: sensor -> its recording."""
        return dict(self.run(run).sensors)


def load_log_folder(path: "str | os.PathLike", *,
                    config: "str | os.PathLike | Mapping[str, Any] | None" = None) -> LogFolder:
    """Read a folder of labelled logs (layouts and configuration: see the module docstring).

    Parameters
    ----------
    path : str or path-like
        The folder, with one subfolder per terrain.
    config : path or mapping, optional
        The configuration; default ``path/terrainest.json`` when it exists.

    Returns
    -------
    LogFolder

    Raises
    ------
    FileNotFoundError
        If `path` or the `config` file does not exist.
    ValueError
        If the folder has no terrain folders or no CSV files, the configuration is not valid
        (unknown keys, wrong types, terrains that are not there, sensors without files), a file
        misses a column (from `read_csv`, naming file and columns), or a sensor's files have
        rates further apart than ``rate_tolerance``.
    """
    root = Path(path)
    if not root.is_dir():
        if not root.exists():
            raise FileNotFoundError(f"no such folder: {root}")
        raise ValueError(f"{root} is not a folder; give the folder of terrain folders")
    cfg = _load_config(root, config)
    files = _csv_files(root, cfg)
    layout = cfg.layout or _find_layout(files, cfg)
    plan = _plan_sensors(files, cfg) if layout == "sensors" else _plan_runs(files, cfg)
    runs = [LogRun(terrain, key, sensors) for terrain, key, sensors in plan]
    rates = _one_rate_per_sensor(runs, cfg.rate_tolerance)
    runs = [LogRun(r.terrain, r.key, {s: _at_rate(rec, rates[s]) for s, rec in r.sensors.items()})
            for r in runs]
    return LogFolder(root, runs, rates)


def _load_config(root: Path, config: Any) -> FolderConfig:
    if isinstance(config, Mapping):
        return FolderConfig.from_mapping(config, "config")
    if config is None:
        config_path = root / CONFIG_FILE
        if not config_path.exists():
            return FolderConfig()
    else:
        config_path = Path(config)
    try:
        text = config_path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"no such configuration file: {config_path}") from None
    try:
        mapping = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{config_path} is not valid JSON: {exc}") from None
    return FolderConfig.from_mapping(mapping, str(config_path))


def _csv_files(root: Path, cfg: FolderConfig) -> dict[tuple[str, Path], list[Path]]:
    """(terrain, folder) -> its CSV files, for the terrain folders to use."""
    folders = sorted((p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")),
                     key=lambda p: _natural(p.name))
    if cfg.terrains is not None:
        there = {p.name: p for p in folders}
        missing = [t for t in cfg.terrains if t not in there]
        if missing:
            raise ValueError(f"{root} has no terrain folder(s) {missing} named by terrains; "
                             f"its folders are {sorted(there)}")
        folders = [there[t] for t in cfg.terrains]
    if not folders:
        raise ValueError(f"{root} holds no terrain folders: expected {root}/<terrain>/<run>.csv "
                         f"or {root}/<terrain>/<sensor>_<run>.csv")
    names = cfg.terrains or {}
    files = {(names.get(p.name, p.name), p): sorted(
        (f for f in p.iterdir() if f.suffix.lower() == ".csv" and f.is_file()
         and not f.name.startswith(".")), key=lambda f: _natural(f.stem)) for p in folders}
    if not any(files.values()):
        raise ValueError(f"no CSV files in the terrain folders of {root} "
                         f"({[p.name for _, p in files]}); expected <terrain>/<run>.csv files")
    return files


def _natural(text: str) -> list:
    """Sort key that puts "run2" before "run10"."""
    return [(0, int(part), "") if part.isdigit() else (1, 0, part)
            for part in re.split(r"(\d+)", text) if part]


def _split_name(stem: str, sensors: Iterable[str] | None) -> tuple[str, str] | None:
    """(sensor, run key) of a ``<sensor>_<run>`` file name; configured sensor names first."""
    for s in sorted(sensors or (), key=len, reverse=True):
        if stem.startswith(s + "_") and len(stem) > len(s) + 1:
            return s, stem[len(s) + 1:]
    prefix, sep, key = stem.partition("_")
    return (prefix, key) if sep and prefix and key else None


def _find_layout(files: Mapping[Any, list[Path]], cfg: FolderConfig) -> str:
    stems = [f.stem for fs in files.values() for f in fs]
    split = [_split_name(s, cfg.sensors) for s in stems]
    if any(p is None for p in split):
        return "runs"
    prefixes = {p[0] for p in split}
    if cfg.sensors is not None:
        return "sensors" if prefixes <= set(cfg.sensors) or set(cfg.sensors) <= prefixes else "runs"
    return "sensors" if len(prefixes) >= 2 else "runs"


def _plan_sensors(files: Mapping[tuple[str, Path], list[Path]], cfg: FolderConfig):
    """[(terrain, key, {sensor: Recording})] of the "sensors" layout."""
    by_run: dict[tuple[str, Path, str], dict[str, Path]] = {}
    for (terrain, folder), paths in files.items():
        for f in paths:
            parts = _split_name(f.stem, cfg.sensors)
            if parts is None:
                raise ValueError(f"{f}: in a folder of <sensor>_<run>.csv files this name has no "
                                 "sensor prefix; rename it or set layout in the configuration")
            sensor, key = parts
            if cfg.sensors is None or sensor in cfg.sensors:
                by_run.setdefault((terrain, folder, key), {})[sensor] = f
    wanted = cfg.sensors or {s: None for paths in by_run.values() for s in paths}
    found = {s for paths in by_run.values() for s in paths}
    lost = [s for s in wanted if s not in found]
    if lost:
        raise ValueError(f"no files for sensor(s) {lost}: expected <terrain>/<sensor>_<run>.csv "
                         f"files with these prefixes; the prefixes there are {sorted(found)}")
    channels: dict[str, list[str]] = {}
    plan = []
    for (terrain, folder, key), paths in sorted(by_run.items(), key=lambda kv: (
            list(files).index((kv[0][0], kv[0][1])), _natural(kv[0][2]))):
        recs = {}
        for s in (s for s in wanted if s in paths):
            if s not in channels:
                channels[s] = list(cfg.sensors[s]) if cfg.sensors else _numeric_columns(
                    paths[s], cfg)
            recs[s] = _read(paths[s], channels[s], terrain, f"{folder.name}/{key}", cfg)
        plan.append((terrain, key, recs))
    return plan


def _plan_runs(files: Mapping[tuple[str, Path], list[Path]], cfg: FolderConfig):
    """[(terrain, key, {sensor: Recording})] of the "runs" layout: one file, every sensor."""
    groups = dict(cfg.sensors) if cfg.sensors else None
    plan = []
    for (terrain, folder), paths in files.items():
        for f in paths:
            if groups is None:
                groups = {DEFAULT_SENSOR: tuple(_numeric_columns(f, cfg))}
            columns = list(dict.fromkeys(c for cols in groups.values() for c in cols))
            rec = _read(f, columns, terrain, f"{folder.name}/{f.stem}", cfg)
            sensors = {s: rec if list(cols) == columns else rec.select(cols)
                       for s, cols in groups.items()}
            plan.append((terrain, f.stem, sensors))
    return plan


def _read(path: Path, channels: Sequence[str], terrain: str, run: str,
          cfg: FolderConfig) -> Recording:
    rec = read_csv(path, time=cfg.time, channels=channels, terrain=terrain,
                   time_unit=cfg.time_unit, delimiter=cfg.delimiter)
    return rec.replace(meta={**rec.meta, "run": run})


def _numeric_columns(path: Path, cfg: FolderConfig) -> list[str]:
    """The columns but time whose cells in the first rows of `path` are numbers or blank."""
    with path.open("r", encoding="utf-8", errors="replace", newline="") as fh:
        head = fh.read(_SNIFF_BYTES)
    if len(head) == _SNIFF_BYTES and "\n" in head:
        head = head[: head.rindex("\n") + 1]  # whole rows only
    rows = [r for r in csv.reader(io.StringIO(head, newline=""), delimiter=cfg.delimiter) if r]
    if not rows:
        raise ValueError(f"{path} is empty: expected a header row and data rows")
    header = [h.strip() for h in rows[0]]
    if cfg.time not in header:
        raise ValueError(f"{path} has no time column {cfg.time!r}; its columns are {header} "
                         "(name the time column with time in the configuration)")
    numeric = []
    for k, name in enumerate(header):
        cells = [r[k] for r in rows[1:] if k < len(r) and r[k].strip()]
        if name != cfg.time and all(_is_number(c) for c in cells):
            numeric.append(name)
    if not numeric:
        raise ValueError(f"{path} has no numeric column besides {cfg.time!r} (columns {header})")
    return numeric


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _one_rate_per_sensor(runs: Sequence[LogRun], tolerance: float) -> dict[str, float]:
    """Each sensor's common rate over the runs (`common_rate`), in order of first appearance."""
    by_sensor: dict[str, list[Recording]] = {}
    for r in runs:
        for s, rec in r.sensors.items():
            by_sensor.setdefault(s, []).append(rec)
    rates = {}
    for s, recs in by_sensor.items():
        try:
            rates[s] = common_rate(recs, tolerance=tolerance)
        except ValueError as exc:
            raise ValueError(f"sensor {s!r}: {exc} (rate_tolerance in the configuration)") from None
    return rates


def _at_rate(rec: Recording, rate: float) -> Recording:
    return rec if rec.sample_rate == rate else resample(rec, rate)
