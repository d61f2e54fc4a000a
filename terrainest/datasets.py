"""Simulated datasets: the seeds' protocols, generated in parallel, cached by configuration.

A dataset is a folder of recordings, one file per (terrain, speed, seed) job, plus a
``manifest.json`` that records the full configuration, its hash and every file's checksum. The
files are identical whatever the number of workers or the scheduler, because every job draws
its random numbers from a generator seeded by the job alone. Every file is written atomically
(temporary file and rename), and the manifest last, so an interrupted run leaves only complete
files and a rerun reuses them.

Cache location (for `cached_dataset`): ``$TERRAINEST_CACHE`` if set, else the platform's user
cache folder: ``$XDG_CACHE_HOME/terrainest`` or ``~/.cache/terrainest`` on Linux,
``~/Library/Caches/terrainest`` on macOS, ``%LOCALAPPDATA%\\terrainest\\Cache`` on Windows.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
import math
import os
import sys
import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from terrainest.recording import Recording, atomic_write, load_recording

__all__ = [
    "RIGS",
    "make_rig",
    "DatasetConfig",
    "generate_dataset",
    "load_dataset",
    "cache_dir",
    "cached_dataset",
    "dask_map",
    "pool_context",
]

RIGS: Mapping[str, str] = {
    "whisker": "terrainest.physics.whisker:WhiskerRig",
    "leg": "terrainest.physics.leg:HexapodLeg",
}
"""Rig name -> ``module:class`` of the simulator (imported on first use)."""

MANIFEST = "manifest.json"
DATASET_FORMAT = "terrainest.dataset"
DATASET_VERSION = 1


def rig_class(name: str) -> type:
    """The simulator class of rig `name` ("whisker" or "leg")."""
    if name not in RIGS:
        raise ValueError(f"unknown rig {name!r}; choose one of {sorted(RIGS)}")
    module, cls = RIGS[name].split(":")
    return getattr(importlib.import_module(module), cls)


def make_rig(name: str, **params: Any) -> Any:
    """Build rig `name` with keyword parameters (``speed=...`` for the whisker, ...)."""
    return rig_class(name)(**params)


@dataclass(frozen=True)
class DatasetConfig:
    """What to simulate.

    Parameters
    ----------
    rig : {"whisker", "leg"}
        Which simulator.
    terrains : tuple of str
        Catalogue terrain names.
    seconds : float
        Duration of every recording in s (seed B: 600 s per terrain and speed).
    seeds : tuple of int
        Simulation seeds; one recording per (terrain, speed, seed).
    speeds : tuple of float or None
        Robot speeds in m/s (whisker only; seed B: 0.1 to 0.5). None for the leg.
    sample_rate : float
        Output rate in Hz.
    rig_params : dict
        Further keyword arguments of the rig (plain JSON values).
    """

    rig: str
    terrains: tuple[str, ...]
    seconds: float
    seeds: tuple[int, ...] = (0,)
    speeds: tuple[float, ...] | None = None
    sample_rate: float = 100.0
    rig_params: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        from terrainest.physics.terrain import get_terrain

        if self.rig not in RIGS:
            raise ValueError(f"unknown rig {self.rig!r}; choose one of {sorted(RIGS)}")
        object.__setattr__(self, "terrains", tuple(self.terrains))
        if not self.terrains:
            raise ValueError("terrains must name at least one catalogue terrain")
        for name in self.terrains:
            get_terrain(name)
        if len(set(self.terrains)) != len(self.terrains):
            raise ValueError(f"terrains must not repeat: {list(self.terrains)}")
        if not (isinstance(self.seconds, (int, float)) and math.isfinite(self.seconds)
                and self.seconds > 0):
            raise ValueError(f"seconds must be positive and finite, got {self.seconds!r}")
        seeds = tuple(self.seeds)
        if not seeds or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0
                            for s in seeds):
            raise ValueError(f"seeds must be non-negative integers, got {list(self.seeds)}")
        object.__setattr__(self, "seeds", tuple(int(s) for s in seeds))
        if self.speeds is not None:
            speeds = tuple(float(v) for v in self.speeds)
            if not speeds or any(not (math.isfinite(v) and v > 0) for v in speeds):
                raise ValueError(f"speeds must be positive numbers in m/s, got {list(self.speeds)}")
            if self.rig != "whisker":
                raise ValueError("speeds apply to the whisker rig only (the leg walks at its gait's pace)")
            object.__setattr__(self, "speeds", speeds)
        if not (math.isfinite(self.sample_rate) and self.sample_rate > 0):
            raise ValueError(f"sample_rate must be positive, got {self.sample_rate}")
        try:
            params = json.loads(json.dumps(dict(self.rig_params)))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"rig_params must be plain JSON values: {exc}") from None
        object.__setattr__(self, "rig_params", params)

    def to_dict(self) -> dict[str, Any]:
        return {
            "rig": self.rig, "terrains": list(self.terrains), "seconds": float(self.seconds),
            "seeds": list(self.seeds),
            "speeds": None if self.speeds is None else list(self.speeds),
            "sample_rate": float(self.sample_rate), "rig_params": dict(self.rig_params),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "DatasetConfig":
        return cls(rig=data["rig"], terrains=tuple(data["terrains"]), seconds=data["seconds"],
                   seeds=tuple(data["seeds"]),
                   speeds=None if data.get("speeds") is None else tuple(data["speeds"]),
                   sample_rate=data.get("sample_rate", 100.0),
                   rig_params=data.get("rig_params", {}))

    def digest(self) -> str:
        """Hash of everything that determines the files: this configuration, the full physical
        parameters of its terrains, the terrainest version and the source of the physics
        package (a changed simulator never reuses stale files)."""
        from terrainest import __version__
        from terrainest.physics.terrain import get_terrain

        blob = {
            "config": self.to_dict(),
            "terrain_params": {n: get_terrain(n).to_dict() for n in self.terrains},
            "terrainest": __version__,
            "physics_source": physics_source_digest(),
        }
        return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()

    def jobs(self) -> list[dict[str, Any]]:
        """One job per (terrain, speed, seed), each with its own seed and file name."""
        out = []
        speeds = self.speeds if self.speeds is not None else (None,)
        for terrain in self.terrains:
            for speed in speeds:
                for seed in self.seeds:
                    tag = f"{terrain}_s{seed}" if speed is None else f"{terrain}_v{speed:.2f}_s{seed}"
                    entropy = [seed, zlib.crc32(terrain.encode()),
                               0 if speed is None else int(round(speed * 1e6))]
                    job_seed = int(np.random.SeedSequence(entropy).generate_state(1, np.uint64)[0]
                                   >> np.uint64(1))
                    params = dict(self.rig_params)
                    params["sample_rate"] = self.sample_rate
                    if speed is not None:
                        params["speed"] = speed
                    out.append({"file": f"{tag}.npz", "terrain": terrain, "speed": speed,
                                "seed": seed, "job_seed": job_seed, "rig": self.rig,
                                "params": params, "seconds": float(self.seconds)})
        return out


def physics_source_digest() -> str:
    """SHA-256 over the source files of `terrainest.physics` (the simulators)."""
    import terrainest.physics as physics

    h = hashlib.sha256()
    for path in sorted(Path(physics.__file__).parent.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def run_job(job: Mapping[str, Any], out_dir: str) -> dict[str, Any]:
    """Simulate one job and write its recording atomically into `out_dir`.

    Module-level (picklable by reference) so that process pools and Dask workers can run it.
    """
    rig = make_rig(job["rig"], **job["params"])
    rec = rig.simulate(job["terrain"], duration=job["seconds"], random_state=job["job_seed"])
    meta = rec.meta
    meta["dataset_job"] = {k: job[k] for k in ("terrain", "speed", "seed", "job_seed", "digest")}
    rec = rec.replace(meta=meta)
    path = rec.save(Path(out_dir) / job["file"])
    return {"file": job["file"], "sha256": _file_sha256(path), "n_samples": rec.n_samples}


def _progress(iterable: Iterable, total: int, desc: str, enabled: bool) -> Iterable:
    if not enabled:
        return iterable
    from tqdm.auto import tqdm

    return tqdm(iterable, total=total, desc=desc, unit="rec", file=sys.stderr)


def pool_context():
    """The multiprocessing context of terrainest's process pools: fork where the platform has
    it (no re-import of exudyn per worker), spawn elsewhere."""
    import multiprocessing as mp

    fork = "fork" in mp.get_all_start_methods() and sys.platform != "darwin"
    return mp.get_context("fork" if fork else "spawn")


def _run_local(jobs: list[dict], out: Path, workers: int, progress: bool) -> list[dict]:
    if workers == 1:
        return [run_job(j, str(out)) for j in _progress(jobs, len(jobs), "simulating", progress)]
    with ProcessPoolExecutor(max_workers=workers, mp_context=pool_context()) as pool:
        futures = [pool.submit(run_job, j, str(out)) for j in jobs]
        results = []
        for fut in _progress(futures, len(futures), "simulating", progress):
            results.append(fut.result())
    return results


def dask_map(func: Any, items: list, scheduler: str, **kwargs: Any) -> list:
    """``[func(item, **kwargs) for item in items]`` on a Dask distributed cluster, in order.

    Parameters
    ----------
    func : callable
        A module-level function (the workers import it).
    items : list
    scheduler : str
        A scheduler address (``tcp://host:8786``), or ``"local"`` for a local cluster of two
        single-threaded worker processes that is closed afterwards.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ValueError(
            "--scheduler needs Dask distributed: pip install 'terrainest[dask]'"
        ) from None
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = client.map(func, items, pure=False, **kwargs)
        results = client.gather(futures)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return list(results)


def _run_dask(jobs: list[dict], out: Path, scheduler: str, progress: bool) -> list[dict]:
    return dask_map(run_job, jobs, scheduler, out_dir=str(out))


def generate_dataset(
    config: DatasetConfig,
    out: "str | os.PathLike",
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = False,
) -> Path:
    """Simulate `config` into folder `out`, reusing what an earlier run left there.

    Parameters
    ----------
    config : DatasetConfig
    out : path
        Output folder (created). A folder holding another configuration's manifest is refused.
    workers : int
        Local worker processes (1 = in this process).
    scheduler : str, optional
        Dask distributed scheduler address (``tcp://host:8786``) or ``"local"`` to start a
        LocalCluster; needs the ``dask`` extra. Overrides `workers`.
    progress : bool
        Show a progress bar on stderr.

    Returns
    -------
    Path
        The folder, with ``manifest.json``.
    """
    if not isinstance(config, DatasetConfig):
        raise TypeError(f"config must be a DatasetConfig, got {type(config).__name__}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    digest = config.digest()
    manifest_path = out / MANIFEST
    if manifest_path.exists():
        try:
            old = json.loads(manifest_path.read_text())
        except (OSError, json.JSONDecodeError):
            old = None
        if old is not None and old.get("digest") not in (None, digest):
            raise ValueError(
                f"{out} already holds a dataset of another configuration; choose another --out "
                "folder or remove that one"
            )
        if old is not None and _complete(out, old):
            return out
    jobs = [{**j, "digest": digest} for j in config.jobs()]
    done = _existing(out, jobs)
    todo = [j for j in jobs if j["file"] not in done]
    if todo:
        if scheduler is not None:
            results = _run_dask(todo, out, scheduler, progress)
        else:
            results = _run_local(todo, out, workers, progress)
        for r in results:
            done[r["file"]] = r
    files = [{**{k: j[k] for k in ("file", "terrain", "speed", "seed", "job_seed")},
              "sha256": done[j["file"]]["sha256"], "n_samples": done[j["file"]]["n_samples"]}
             for j in jobs]
    manifest = {"format": DATASET_FORMAT, "version": DATASET_VERSION, "digest": digest,
                "config": config.to_dict(), "files": files}
    _atomic_write_text(manifest_path, json.dumps(manifest, indent=2))
    return out


def _existing(out: Path, jobs: list[dict]) -> dict[str, dict]:
    """Files of these jobs already in `out` from an interrupted run of the same configuration."""
    done: dict[str, dict] = {}
    for job in jobs:
        path = out / job["file"]
        if not path.exists():
            continue
        try:
            rec = load_recording(path)
        except ValueError:
            continue
        info = rec.meta.get("dataset_job", {})
        if info.get("digest") == job["digest"] and info.get("job_seed") == job["job_seed"]:
            done[job["file"]] = {"file": job["file"], "sha256": _file_sha256(path),
                                 "n_samples": rec.n_samples}
    return done


def _complete(out: Path, manifest: Mapping[str, Any]) -> bool:
    for entry in manifest.get("files", []):
        path = out / entry["file"]
        if not path.exists() or _file_sha256(path) != entry["sha256"]:
            return False
    return bool(manifest.get("files"))


def _atomic_write_text(path: Path, text: str) -> None:
    """Write `text` to `path` through a temporary file and a rename (readers never see half);
    the file gets the permissions the umask leaves, like any file the user writes."""
    atomic_write(path, lambda fh: fh.write(text), binary=False)


def load_dataset(folder: "str | os.PathLike", *, verify: bool = True) -> dict[str, list[Recording]]:
    """Read a dataset folder: terrain name -> list of recordings (manifest order).

    Raises ValueError if the folder has no manifest, a file is missing, or (with `verify`) a
    file's checksum differs from the manifest's.
    """
    folder = Path(folder)
    manifest_path = folder / MANIFEST
    if not manifest_path.exists():
        raise ValueError(f"{folder} is not a terrainest dataset (no {MANIFEST}); make one with "
                         "`terrainest dataset`")
    try:
        manifest = json.loads(manifest_path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{manifest_path} is corrupted: {exc}") from None
    if manifest.get("format") != DATASET_FORMAT:
        raise ValueError(f"{manifest_path} is not a terrainest dataset manifest")
    out: dict[str, list[Recording]] = {}
    for entry in manifest["files"]:
        path = folder / entry["file"]
        if not path.exists():
            raise ValueError(f"dataset file {path} is missing; rerun `terrainest dataset` to complete it")
        if verify and _file_sha256(path) != entry["sha256"]:
            raise ValueError(f"dataset file {path} does not match its manifest checksum")
        out.setdefault(entry["terrain"], []).append(load_recording(path))
    return out


def cache_dir() -> Path:
    """The user cache folder of terrainest (see the module docstring); not created here."""
    env = os.environ.get("TERRAINEST_CACHE")
    if env:
        return Path(env)
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA", Path.home() / "AppData" / "Local"))
        return base / "terrainest" / "Cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "terrainest"
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "terrainest"


def cached_dataset(config: DatasetConfig, *, workers: int = 1, progress: bool = False,
                   root: "str | os.PathLike | None" = None) -> Path:
    """Generate `config` into the cache (keyed by its digest) unless it is there already."""
    root = Path(root) if root is not None else cache_dir()
    folder = root / "datasets" / f"{config.rig}-{config.digest()[:16]}"
    return generate_dataset(config, folder, workers=workers, progress=progress)
