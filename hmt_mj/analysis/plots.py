"""Figures drawn with matplotlib (headless, Agg backend): the paper's Fig 3 and sweep plots."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hmt_mj.params import Params
from hmt_mj.physics.kinematics import operating_span, speed_ratio, sync_points, zero_stroke_odd

RANGE_COLORS = {1: "#1f77b4", 2: "#d62728", 3: "#2ca02c", 4: "#9467bd"}



def plot_speed_ratio_lines(p: Params, out: str | Path,
                           model_points: Sequence[dict[str, Any]] | None = None) -> Path:
    """Draw speed ratio against stroke for the four ranges (the paper's Fig 3) to a PNG.

    Each range's line is solid over its operating span and dotted elsewhere; the synchronous
    points and the zero-speed stroke are marked and labelled. ``model_points`` (dicts with
    ``range``, ``istroke``, ``speed_ratio``) are overlaid as markers.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = np.linspace(-1.0, 1.0, 401)
    fig, ax = plt.subplots(figsize=(8, 5.5), dpi=120)
    for k in (1, 2, 3, 4):
        sr = speed_ratio(p, s, k)
        lo, hi = operating_span(p, k)
        on = (s >= lo) & (s <= hi)
        ax.plot(s, sr, ":", color=RANGE_COLORS[k], lw=1)
        ax.plot(s[on], sr[on], "-", color=RANGE_COLORS[k], lw=2.2, label=f"range {k}")
    for sp in sync_points(p):
        ax.plot(sp.istroke, sp.speed_ratio, "ko", ms=6)
        ax.annotate(f"{sp.lower}–{sp.upper}: istroke {sp.istroke:+.3f}\nSR {sp.speed_ratio:.4f}",
                    (sp.istroke, sp.speed_ratio), textcoords="offset points", xytext=(8, -22),
                    fontsize=8)
    s0 = zero_stroke_odd(p)
    ax.plot(s0, 0.0, "ks", ms=6)
    ax.annotate(f"zero speed, istroke {s0:.2f}", (s0, 0.0), textcoords="offset points",
                xytext=(-110, 8), fontsize=8)
    if model_points:
        for k in (1, 2, 3, 4):
            pts = [m for m in model_points if m["range"] == k]
            if pts:
                ax.plot([m["istroke"] for m in pts], [m["speed_ratio"] for m in pts], "x",
                        color=RANGE_COLORS[k], ms=8, mew=2,
                        label=f"MuJoCo steady state, range {k}")
    ax.set_xlabel("istroke (HSU stroke, 1)")
    ax.set_ylabel("speed ratio SR = wheel speed / input speed (1)")
    ax.set_title("HMT speed ratio against HSU stroke (paper Fig 3, reconstructed)")
    ax.set_xlim(-1.0, 1.0)
    ax.set_ylim(bottom=-0.005)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", ncol=2)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
