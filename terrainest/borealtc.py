"""Reader for the BorealTC recordings (Husky A200 wheeled robot; IMU, motor current, CC0).

LaRocque et al., "Proprioception Is All You Need: Terrain Classification for Boreal Forests",
IROS 2024 (arXiv:2403.16877). Layout: ``<CLASS>/imu_XX.csv`` (time, wx, wy, wz, ax, ay, az at
100 Hz) and ``<CLASS>/pro_XX.csv`` (time, curL, curR, velL, velR at about 6.5 Hz); one run is
one terrain. A run whose IMU file is absent is skipped.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from terrainest.csvlog import read_csv
from terrainest.recording import Recording

__all__ = ["BorealRun", "load_borealtc", "BOREALTC_CLASSES", "default_borealtc_dir"]

BOREALTC_CLASSES = ("asphalt", "flooring", "ice", "sandy_loam", "snow")
IMU_CHANNELS = ("wx", "wy", "wz", "ax", "ay", "az")
PRO_CHANNELS = ("curL", "curR", "velL", "velR")


@dataclass(frozen=True)
class BorealRun:
    """One BorealTC run: its terrain, run id and the two sensors on a common 100 Hz clock."""

    terrain: str
    run: str
    imu: Recording
    pro: Recording

    def sensors(self) -> dict[str, Recording]:
        return {"imu": self.imu, "pro": self.pro}


def default_borealtc_dir() -> Path:
    """``$TERRAINEST_BOREALTC`` if set, else ``../shared/data/borealtc`` next to the source tree."""
    env = os.environ.get("TERRAINEST_BOREALTC")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "shared" / "data" / "borealtc"


def load_borealtc(root: "str | os.PathLike | None" = None, *,
                  classes: tuple[str, ...] = BOREALTC_CLASSES) -> list[BorealRun]:
    """Read every run of the given classes.

    The IMU keeps its own 100 Hz time stamps; the motor log is resampled onto 100 Hz by linear
    interpolation and both are cut to their common time span, so that windows of the same
    sample indices cover the same time.

    Raises
    ------
    ValueError
        If `root` has none of the class folders, or a class name is unknown.
    """
    root = Path(root) if root is not None else default_borealtc_dir()
    unknown = [c for c in classes if c not in BOREALTC_CLASSES]
    if unknown:
        raise ValueError(f"unknown BorealTC classes {unknown}; the dataset has {list(BOREALTC_CLASSES)}")
    runs: list[BorealRun] = []
    found_any = False
    for terrain in classes:
        folder = root / terrain.upper()
        if not folder.is_dir():
            continue
        found_any = True
        for imu_path in sorted(folder.glob("imu_*.csv")):
            run_id = imu_path.stem.split("_", 1)[1]
            pro_path = folder / f"pro_{run_id}.csv"
            if not pro_path.exists():
                continue
            imu = read_csv(imu_path, channels=IMU_CHANNELS, terrain=terrain)
            pro = read_csv(pro_path, channels=PRO_CHANNELS, terrain=terrain, sample_rate=imu.sample_rate)
            start = max(imu.t[0], pro.t[0])
            stop = min(imu.t[-1], pro.t[-1])
            if stop - start < 1.0:
                continue
            imu = imu.between(start, stop + 1e-9)
            pro = pro.between(start, stop + 1e-9)
            n = min(imu.n_samples, pro.n_samples)
            imu = imu.replace(t=imu.t[:n], signals=imu.signals[:n], labels=imu.labels[:n],
                              sample_rate=100.0, meta={**imu.meta, "run": f"{terrain}/{run_id}"})
            pro = pro.replace(t=imu.t, signals=pro.signals[:n], labels=pro.labels[:n],
                              sample_rate=100.0, meta={**pro.meta, "run": f"{terrain}/{run_id}"})
            runs.append(BorealRun(terrain, run_id, imu, pro))
    if not found_any:
        raise ValueError(f"{root} holds none of the BorealTC class folders "
                         f"{[c.upper() for c in classes]}; pass the folder of the dataset")
    return runs
