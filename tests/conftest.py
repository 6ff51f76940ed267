"""Shared fixtures: the read-only ``shared/`` folder next to the repository."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _shared() -> Path | None:
    env = os.environ.get("HMT_MJ_SHARED")
    for cand in ([Path(env)] if env else []) + [REPO.parent / "shared"]:
        if cand.is_dir():
            return cand
    return None


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The project's shared/ folder (bench runs, peer references, PHYSICS.md)."""
    d = _shared()
    if d is None:
        pytest.skip("shared/ folder not found next to the repository (set HMT_MJ_SHARED)")
    return d


@pytest.fixture(scope="session")
def bench_dir(shared_dir: Path) -> Path:
    """shared/bench: the virtual test bench's measured runs."""
    return shared_dir / "bench"
