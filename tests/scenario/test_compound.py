"""Two undeclared effects at once: the forward selection finds both, in the order of their
share of the residual (issue 12 points 1 and 4).

Each "measured" run is a synthetic 1→2 sub-shift at 300 N·m (the load at which the leakage rise
and the slip-dependent friction show, ``test_diagnose.TRUTH``) with the declared parameters
deviated (``synthetic.DEVIATIONS``), sensor noise and two effects of the library switched on,
among them the pairs whose signatures mimic each other. The null case (no effect: nothing
accepted, the forward selection adds nothing) is ``test_diagnose.test_no_effect_nothing_accepted``.

The expected order is measured, not assumed: an effect's share of the residual is the weighted
sum of squares of what it changes in this run's outputs — the replay of the run with both
effects minus the replay without it — with the diagnosis's weights (1/σ², σ the nominal
replay's RMS residual of each fitted channel). The effect with the larger share must be found
first.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import synthetic  # noqa: E402

from hmt_mj.diagnosis.diagnose import diagnose  # noqa: E402
from hmt_mj.diagnosis.replay import replay  # noqa: E402
from hmt_mj.params import Params  # noqa: E402

DECLARED = ("clutch.mu", "clutch.fill_time_s", "clutch.a_dis_s", "hsu.leakage_m3_s_pa")
"""The declared parameters ``synthetic.DEVIATIONS`` deviates."""

LOAD_NM = 300.0

VALUES = {"hsu_leakage_pressure": {"p_ref_pa": 1.0e7}, "slip_friction": {"static_ratio": 1.8}}
"""Effect values of the "measured" rig (``test_diagnose.TRUTH``); the others at defaults."""

PAIRS = [
    ("driveline_compliance", "gear_backlash"),   # both ring after lock-up (tq_out, w_out)
    ("line_sag", "hsu_leakage_pressure"),        # both lower a pressure at the shift
    ("open_clutch_drag", "slip_friction"),       # both change the transmitted torque
    ("sensor_lag", "driveline_compliance"),      # both delay and reshape tq_out
    ("line_sag", "open_clutch_drag"),            # the independent bench's two-effect case
    ("hsu_leakage_pressure", "open_clutch_drag"),  # both bend the HSU's torque balance
]
"""Two-effect cases, including the pairs issue 12 names as mimicking each other."""

MIN_RIGHT = 5
"""Issue 12 point 4: the exact set, in order, in at least five of the six."""


def _truth(effects: dict[str, dict]) -> Params:
    return synthetic.deviated(Params()).replace(
        {"effects": {e: {"enabled": True, **v} for e, v in effects.items()}})


@functools.cache
def _case(a: str, b: str):
    """The measured run, its diagnosis and each effect's share of the residual."""
    from hmt_mj.experiments.scenarios import run_subshift

    both = {a: VALUES.get(a, {}), b: VALUES.get(b, {})}
    p = _truth(both)
    run = synthetic.to_measured(run_subshift(p, "pair", load_nm=LOAD_NM), f"{a}+{b}",
                                t_start_s=0.3, t_end_s=1.4)
    d = diagnose(run, declared=DECLARED, max_nfev=4)
    nominal, full = replay(run, Params()), replay(run, p)
    chans = d.channels
    sigma = {c: float(np.sqrt(np.mean((np.asarray(run[c]) - np.asarray(nominal[c])) ** 2)))
             for c in chans}
    share = {}
    for e in (a, b):
        without = replay(run, _truth({k: v for k, v in both.items() if k != e}))
        share[e] = sum(float(np.sum(((np.asarray(full[c]) - np.asarray(without[c]))
                                     / sigma[c]) ** 2)) for c in chans)
    return d, share


def _expected(a: str, b: str) -> tuple[str, str]:
    _, share = _case(a, b)
    return tuple(sorted((a, b), key=lambda e: -share[e]))


@pytest.mark.slow
def test_two_effects_found_in_order():
    right, report = 0, []
    for a, b in PAIRS:
        d, share = _case(a, b)
        want = _expected(a, b)
        ok = d.accepted == want
        right += ok
        report.append(f"{a}+{b}: want {want} (shares {share}), got {d.accepted}"
                      f"{'' if ok else ': ' + d.summary}")
    assert right >= MIN_RIGHT, "\n".join(report)


@pytest.mark.slow
def test_compound_reports_every_step():
    """Each step's channel errors are in the result; the masking check ran on the final set."""
    a, b = PAIRS[1]
    d, _ = _case(a, b)
    obj = d.to_dict()
    assert obj["accepted"] == list(d.accepted)
    assert [s["effects"] for s in obj["steps"]][: len(d.accepted) + 1] == [
        list(d.accepted[:k]) for k in range(len(d.accepted) + 1)]
    for s in obj["steps"]:
        assert {r["channel"] for r in s["channels"]} >= set(d.channels)
    if len(d.accepted) >= 2:
        assert d.replays["masking"] > 0
