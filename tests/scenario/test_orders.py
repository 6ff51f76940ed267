"""What the library does not hold, named anyway: a periodic disturbance locked to a shaft
(issue 12 point 3a, tested as point 4 asks).

A synthetic 1→2 sub-shift (``synthetic.subshift_truth``: deviated declared parameters, sensor
noise) gets a torque ripple of 3 N·m that turns with the input shaft (in the input-torque
sensor's signal) or with the output shaft (in the output torque's) at orders 0.5, 1, 2 and 3 —
a disturbance no effect of the library makes. The fast tests replay it with the rig's own
declared parameters (what a perfect declared calibration leaves: the ripple, the noise) and
check that :func:`hmt_mj.diagnosis.diagnose.residual_lines` names the shaft and the order;
the slow ones run the whole diagnosis.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

sys.path.insert(0, str(Path(__file__).resolve().parent))

import synthetic  # noqa: E402

from hmt_mj.diagnosis.diagnose import diagnose, residual_lines  # noqa: E402
from hmt_mj.diagnosis.replay import replay  # noqa: E402

T_START_S, T_END_S = 0.3, 2.8
"""The run's window: 2.5 s, as the bench's sub-shift runs (the output shaft turns 25 times at
600 r/min, so even its order 0.5 completes 12 cycles)."""

AMPLITUDE_NM = 3.0
"""The ripple's amplitude: six times the torque sensors' noise σ (``synthetic.NOISE``)."""

SHAFT = {"input shaft": ("w_in_rad_s", "tq_in_nm"), "output shaft": ("w_out_rad_s", "tq_out_nm")}
"""Shaft -> (its speed in the simulation, the torque channel the ripple is added to)."""


@functools.cache
def _rig():
    from hmt_mj.experiments.scenarios import run_subshift

    p = synthetic.subshift_truth(None)
    return p, run_subshift(p, "ripple", load_nm=100.0)


def _rippled(shaft: str, order: float):
    """The measured run with the ripple ``3 N·m · sin(order · θ_shaft + 0.3)``."""
    p, res = _rig()
    speed, channel = SHAFT[shaft]
    t = np.asarray(res.time_s)
    sl = slice(int(np.searchsorted(t, T_START_S - 1e-9)), int(np.searchsorted(t, T_END_S,
                                                                                "right")))
    theta = cumulative_trapezoid(np.abs(np.asarray(res[speed])[sl]), t[sl], initial=0.0)

    def ripple(sig: dict[str, np.ndarray]) -> None:
        sig[channel] = sig[channel] + AMPLITUDE_NM * np.sin(order * theta + 0.3)

    run = synthetic.to_measured(res, f"ripple-{shaft.split()[0]}-{order}", t_start_s=T_START_S,
                                t_end_s=T_END_S, extra=ripple)
    return p, run, channel


@pytest.mark.parametrize("order", [0.5, 1.0, 2.0, 3.0])
@pytest.mark.parametrize("shaft", list(SHAFT))
def test_ripple_named_by_shaft_and_order(shaft: str, order: float):
    p, run, channel = _rippled(shaft, order)
    lines = residual_lines([run], [replay(run, p)])
    mine = [x for x in lines if x["channel"] == channel]
    assert mine, lines
    top = mine[0]
    # issue 12 point 4: the order named within ±0.05, on the right shaft (at the sub-shift's
    # constant speeds every shaft's order is a fixed multiple of the input's; the tie-break
    # prefers the simple order: order 3 of the input is also order 8.0 of the output)
    assert top["shaft"] == shaft, top["text"]
    assert abs(top["order"] - order) <= 0.05, top["text"]
    # its amplitude within 15 % (the noise σ 0.5 N·m over 2500 samples leaves ~2 %)
    assert top["amplitude"] == pytest.approx(AMPLITUDE_NM, rel=0.15), top["text"]
    assert f"order {order:.2f} of the {shaft}" in top["text"]


def test_no_ripple_no_line():
    """The same run without a ripple: the residual of the rig's own parameters holds noise and
    a ringing the shift excites, no line."""
    p, res = _rig()
    run = synthetic.to_measured(res, "no-ripple", t_start_s=T_START_S, t_end_s=T_END_S)
    assert residual_lines([run], [replay(run, p)]) == []


@pytest.mark.slow
@pytest.mark.parametrize("order", [0.5, 1.0, 2.0, 3.0])
@pytest.mark.parametrize("shaft", list(SHAFT))
def test_ripple_outside_the_library_in_the_diagnosis(shaft: str, order: float):
    """The whole diagnosis on the rippled run, every order of both shafts: nothing of the
    library accepted, the verdict names the line (issue 12 points 3 and 4: "not in the library:
    a … Hz line in tq_…, order … of the … shaft", the order within ±0.05 in every case)."""
    _, run, channel = _rippled(shaft, order)
    d = diagnose(run, declared=("clutch.mu", "clutch.fill_time_s", "clutch.a_dis_s",
                                "hsu.leakage_m3_s_pa"), max_nfev=4)
    assert d.accepted == (), d.summary
    mine = [x for x in d.lines if x["channel"] == channel]
    assert mine and mine[0]["shaft"] == shaft, d.summary
    assert abs(mine[0]["order"] - order) <= 0.05, d.summary
    assert "Not in the library: " in d.summary and f"of the {shaft}" in d.summary
    assert d.to_dict()["lines"][0]["text"] in d.summary
