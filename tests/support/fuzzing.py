"""Hypothesis settings shared by the fuzz tests (tests/test_fuzz_*.py; on the path via pyproject).

Examples are bounded and derandomised (no example database), so the default run is fast and
deterministic; ``$TERRAINEST_FUZZ_SCALE`` multiplies every property's examples (CI's deeper run).
"""

from __future__ import annotations

import os

from hypothesis import settings


def fuzz_examples(default: int) -> int:
    """Examples per property: `default` times ``$TERRAINEST_FUZZ_SCALE`` (1 unless set)."""
    return max(1, round(default * float(os.environ.get("TERRAINEST_FUZZ_SCALE", "1"))))


def fuzz_settings(default: int, **extra) -> settings:
    """Derandomised settings without deadline or database, `default` examples (scaled)."""
    return settings(max_examples=fuzz_examples(default), deadline=None, derandomize=True,
                    database=None, **extra)
