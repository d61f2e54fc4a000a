"""Shared fixtures: where the real recordings live (read from ../shared, never copied)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BOREALTC = REPO.parent / "shared" / "data" / "borealtc"


@pytest.fixture(scope="session")
def borealtc_dir() -> Path:
    """The BorealTC folder (``../shared/data/borealtc``); the test is skipped when absent."""
    if not (BOREALTC / "SNOW" / "imu_00.csv").exists():
        pytest.skip(f"BorealTC data not found at {BOREALTC}")
    return BOREALTC
