"""Where hmt-mj finds files it did not get as arguments: its MJCF and the ``shared/`` folder.

Both lookups live here once. The MJCF ships inside the package (``hmt_mj.mjcf``, mapped from the
top-level ``mjcf/`` folder); ``shared/`` (bench runs, labelled bench cases, the Modelica peer
reference) is the folder next to a checkout, or wherever ``$HMT_MJ_SHARED`` points.
"""

from __future__ import annotations

import importlib.resources
import os
from pathlib import Path

from hmt_mj.errors import InputError

SHARED_ENV = "HMT_MJ_SHARED"
"""Environment variable naming the ``shared/`` folder explicitly."""


def mjcf_path(name: str = "hmt.xml") -> str:
    """Path of a packaged MJCF file (found through the package, not the working directory).

    An installed hmt-mj has the files in its package ``hmt_mj.mjcf``. When ``hmt_mj`` is
    imported from a source checkout instead (a worker process whose path starts with the
    checkout), the package maps to the checkout's top-level ``mjcf/`` folder, next to it.
    """
    try:
        res = importlib.resources.files("hmt_mj.mjcf") / name
        found = res.is_file()
    except ModuleNotFoundError:
        res, found = None, False
    if not found:
        src = Path(__file__).resolve().parents[1] / "mjcf" / name
        if src.is_file():
            return str(src)
        raise InputError(f"mjcf: no packaged model file {name!r}")
    return str(res)


def shared_candidates() -> list[Path]:
    """The places :func:`shared_dir` looks, in order.

    ``$HMT_MJ_SHARED`` if set (and then only it), else ``../shared`` and ``./shared`` from the
    working directory, then the folder next to the source checkout this package was imported
    from (the layout of a clone with ``shared/`` beside it).
    """
    env = os.environ.get(SHARED_ENV)
    if env:
        return [Path(env)]
    here = Path(__file__).resolve().parents[1]
    cands = [Path.cwd().parent / "shared", Path.cwd() / "shared", here.parent / "shared"]
    out: list[Path] = []
    for c in cands:
        if c not in out:
            out.append(c)
    return out


def shared_dir() -> Path | None:
    """The project's ``shared/`` folder, or ``None`` if none of :func:`shared_candidates` is one."""
    for c in shared_candidates():
        if c.is_dir():
            return c
    return None
