"""Shared fixtures: the read-only ``shared/`` folder next to the repository.

Found by :func:`hmt_mj.resources.shared_dir` (``$HMT_MJ_SHARED``, else the folder beside the
checkout). On a developer's machine without it, the tests that read it are skipped. In CI
(``CI=true``) a missing ``shared/`` or one of the folders below it that the suite reads ends the
session at once with a message naming what is missing: those tests must never skip there.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hmt_mj.resources import shared_candidates
from hmt_mj.resources import shared_dir as find_shared

REPO = Path(__file__).resolve().parents[1]

USED = ("bench", "bench-cases", "peers/coupled-clutches")
"""The folders of shared/ that the suite reads."""


def in_ci() -> bool:
    """Whether the suite runs in CI (``CI`` set to anything but empty/0/false/no)."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def pytest_sessionstart(session: pytest.Session) -> None:
    if not in_ci():
        return
    sd = find_shared()
    if sd is None:
        pytest.exit("CI: the shared/ folder was not found (looked in "
                    + ", ".join(str(c) for c in shared_candidates())
                    + "; set HMT_MJ_SHARED): the bench, bench-case and peer tests cannot run",
                    returncode=3)
    missing = [u for u in USED if not (sd / u).is_dir()]
    if missing:
        pytest.exit(f"CI: {sd} lacks {', '.join(missing)}: tests that read them cannot run",
                    returncode=3)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Keep each module's tests on one pytest-xdist worker (``--dist loadgroup``, pyproject).

    A test without an ``xdist_group`` mark of its own is grouped by its module, so that a
    module-scoped fixture (a launch run, a ramp, a diagnosis) is computed once, not once per
    worker. A module whose tests share several costly results (the diagnosis of each bench
    case) marks its tests with a group per result, and those groups spread over the workers.
    """
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))


def _shared_or_skip(*parts: str) -> Path:
    sd = find_shared()
    p = sd.joinpath(*parts) if sd is not None else None
    if p is None or not p.exists():
        msg = (f"shared/{'/'.join(parts)} not found (looked in "
               + ", ".join(str(c) for c in shared_candidates()) + "; set HMT_MJ_SHARED)")
        if in_ci():
            pytest.fail(msg)
        pytest.skip(msg)
    return p


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The project's shared/ folder (bench runs, peer references, PHYSICS.md)."""
    return _shared_or_skip()


@pytest.fixture(scope="session")
def bench_dir() -> Path:
    """shared/bench: the virtual test bench's measured runs of the paper's experiments."""
    return _shared_or_skip("bench")


@pytest.fixture(scope="session")
def bench_cases_dir() -> Path:
    """shared/bench-cases: labelled runs of the same independent bench."""
    return _shared_or_skip("bench-cases")
