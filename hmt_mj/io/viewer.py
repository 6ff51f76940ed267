"""The Rerun viewer as a process: open a recording, stream to a fresh viewer, take a screenshot.

Recordings themselves are written by :mod:`hmt_mj.io.recording`. The viewer binds to the
loopback interface on a free port (``--port auto --bind 127.0.0.1``), never to 0.0.0.0.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

from hmt_mj.errors import HmtError, InputError

__all__ = ["ViewerError", "open_viewer", "screenshot", "spawn_loopback_viewer"]

class ViewerError(HmtError, RuntimeError):
    """The Rerun viewer could not be started, or a screenshot could not be taken."""



def _rerun_cmd() -> list[str]:
    exe = shutil.which("rerun")
    if exe is None:
        cand = Path(sys.executable).with_name("rerun")
        if cand.exists():
            exe = str(cand)
    if exe is None:
        raise ViewerError("the Rerun viewer executable 'rerun' was not found on PATH (it comes "
                          "with the rerun-sdk wheel: activate the environment it is installed in)")
    return [exe]


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_port(port: int, proc: subprocess.Popen[bytes], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise ViewerError(f"the Rerun viewer exited at start (code {proc.returncode}); "
                              "is there a display? (headless: use screenshot())")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.1)
    raise ViewerError(f"the Rerun viewer did not listen on 127.0.0.1:{port} "
                      f"within {timeout_s:g} s")


def spawn_loopback_viewer(timeout_s: float = 20.0) -> str:
    """Start a detached viewer bound to 127.0.0.1 on a free port; return its gRPC URL."""
    port = _free_port()
    cmd = _rerun_cmd() + ["--port", str(port), "--bind", "127.0.0.1", "--expect-data-soon"]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    _wait_port(port, proc, timeout_s)
    return f"rerun+http://127.0.0.1:{port}/proxy"


def open_viewer(path: str | os.PathLike[str], *, wait: bool = False) -> subprocess.Popen[bytes]:
    """Open a ``.rrd`` file in the Rerun viewer, its server bound to 127.0.0.1 only.

    Runs ``rerun --port auto --bind 127.0.0.1 FILE.rrd`` (without ``--bind`` the viewer
    listens on 0.0.0.0:9876).

    Parameters
    ----------
    path
        The recording.
    wait
        Block until the viewer window is closed.

    Returns
    -------
    subprocess.Popen
        The viewer process.

    Raises
    ------
    InputError
        ``path`` does not exist.
    ViewerError
        No viewer executable.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such recording")
    cmd = _rerun_cmd() + ["--port", "auto", "--bind", "127.0.0.1", str(p)]
    proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, start_new_session=not wait)
    if wait:
        proc.wait()
    return proc


def screenshot(rrd_path: str | os.PathLike[str], png_path: str | os.PathLike[str], *,
               size: tuple[int, int] = (1600, 1000), max_width: int | None = None,
               timeout_s: float = 180.0) -> Path:
    """Take a headless screenshot of the viewer showing a recording (with its blueprint).

    Runs ``xvfb-run -a rerun --screenshot-to PNG --window-size WxH --hide-welcome-screen
    --port auto --bind 127.0.0.1 FILE.rrd`` (8–12 s). Needs Debian's ``xvfb``, ``xauth``,
    ``mesa-vulkan-drivers``, ``libgl1-mesa-dri``, ``libegl1``, ``libxkbcommon-x11-0`` and
    ``libvulkan1``.

    Parameters
    ----------
    rrd_path
        The recording.
    png_path
        Where to write the PNG; parent folders are created.
    size
        Window size, logical px (width, height). The viewer renders at 2 px per logical px,
        so the PNG is twice as large (3200 × 2000 for the default).
    max_width
        If given, scale the PNG down to at most this width, px (with Pillow, which matplotlib
        brings along), e.g. 1600 for a picture to commit.
    timeout_s
        Give up after this long, s.

    Returns
    -------
    Path
        ``png_path``.

    Raises
    ------
    InputError
        ``rrd_path`` does not exist.
    ViewerError
        ``xvfb-run`` is missing, the viewer failed or wrote no PNG.
    """
    rrd, png = Path(rrd_path), Path(png_path)
    if not rrd.is_file():
        raise InputError(f"{rrd}: no such recording")
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        raise ViewerError("screenshot: 'xvfb-run' not found; install it with `apt-get install -y "
                          "xvfb xauth mesa-vulkan-drivers libgl1-mesa-dri libegl1 "
                          "libxkbcommon-x11-0 libvulkan1`")
    w, h = (int(x) for x in size)
    png.parent.mkdir(parents=True, exist_ok=True)
    if png.exists():
        png.unlink()
    cmd = [xvfb, "-a"] + _rerun_cmd() + [
        "--screenshot-to", str(png), "--window-size", f"{w}x{h}", "--hide-welcome-screen",
        "--port", "auto", "--bind", "127.0.0.1", str(rrd)]
    try:
        cp = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True,
                            timeout=timeout_s, check=False)
    except subprocess.TimeoutExpired:
        raise ViewerError(f"screenshot: the viewer took more than {timeout_s:g} s") from None
    if cp.returncode != 0 or not png.is_file():
        tail = (cp.stderr or b"").decode(errors="replace").strip().splitlines()[-8:]
        raise ViewerError(f"screenshot: `{' '.join(cmd)}` failed (code {cp.returncode}), "
                          f"no {png}: " + " / ".join(tail))
    if max_width is not None:
        _shrink_png(png, int(max_width))
    return png


def _shrink_png(png: Path, max_width: int) -> None:
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow comes with matplotlib
        raise ViewerError("screenshot: max_width needs Pillow (pip install pillow)") from None
    with Image.open(png) as im:
        if im.width <= max_width:
            return
        h = round(im.height * max_width / im.width)
        small = im.convert("RGB").resize((max_width, h), Image.Resampling.LANCZOS)
    small.save(png, optimize=True)
