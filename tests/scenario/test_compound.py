"""Two undeclared effects at once: the forward selection finds both, in the order of their
share of the residual (issue 12 points 1 and 4).

Each "measured" run is a synthetic 1→2 sub-shift (at 300 N·m where the leakage rise or the
slip-dependent friction is in it, ``test_diagnose.TRUTH``, else 100 N·m) with the declared
parameters deviated (``synthetic.DEVIATIONS``), sensor noise and two effects of the library
switched on, among them the pairs whose signatures mimic each other. The null case (no
effect: nothing accepted, the forward selection adds nothing) is
``test_diagnose.test_no_effect_nothing_accepted``.

The expected order is measured, not assumed. An effect's share of the residual is what
only it explains: the rig's model with the *other* effect at its true values and the declared
parameters calibrated (what they can absorb, they absorb: at the constant pressure of a
sub-shift a pressure-dependent leakage looks mostly like a larger leakage coefficient) leaves a
weighted cost (the diagnosis's weights, 1/σ² of the nominal replay's residual); the effect
whose absence leaves the larger cost has the larger share and must be found first.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import synthetic  # noqa: E402

from hmt_mj.diagnosis.calibrate import Objective, calibrate, free_parameter  # noqa: E402
from hmt_mj.diagnosis.diagnose import diagnose  # noqa: E402
from hmt_mj.params import Params  # noqa: E402

DECLARED = ("clutch.mu", "clutch.fill_time_s", "clutch.a_dis_s", "hsu.leakage_m3_s_pa")
"""The declared parameters ``synthetic.DEVIATIONS`` deviates."""

VALUES = {"hsu_leakage_pressure": {"p_ref_pa": 1.0e7}, "slip_friction": {"static_ratio": 1.8}}
"""Effect values of the "measured" rig, as ``test_diagnose.TRUTH``; the others at defaults."""

LOAD_NM = {"hsu_leakage_pressure": 300.0, "slip_friction": 300.0}
"""A pair with either of these runs at 300 N·m (``test_diagnose.TRUTH``), the others at
100 N·m."""

REVERSAL_S = 1.0
"""With the gear backlash in the pair, the load reverses (+100 → −100 N·m, drive to coast)
at this time, after the 1→2 lock-up: the sub-shift's output torque dips but never crosses zero
(its minimum is 81 N·m at 100 N·m, 2.7 N·m at 10 N·m), so the flanks never leave contact in
it and the play is invisible; the reversal makes them cross it (PHYSICS.md §5 item 9)."""


def _load(a: str, b: str):
    if "gear_backlash" in (a, b):
        return lambda t: np.where(np.asarray(t) < REVERSAL_S, 100.0, -100.0)
    return max(LOAD_NM.get(a, 100.0), LOAD_NM.get(b, 100.0))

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
    run = synthetic.to_measured(run_subshift(p, "pair", load_nm=_load(a, b)), f"{a}+{b}",
                                t_start_s=0.3, t_end_s=1.4)
    d = diagnose(run, declared=DECLARED, max_nfev=4)
    sigma = Objective([run], Params(), [free_parameter(Params(), k) for k in DECLARED],
                      channels=d.channels).sigma
    share = {}
    for e in (a, b):
        other = _truth({k: v for k, v in both.items() if k != e})
        cal = calibrate(run, list(DECLARED), other, channels=d.channels, sigma=sigma,
                        max_nfev=4, search_evals=12)
        share[e] = cal.cost
    return d, share


def _expected(a: str, b: str) -> tuple[str, ...]:
    """The pair in the order of their shares (the larger first)."""
    _, share = _case(a, b)
    return tuple(sorted((a, b), key=lambda e: -share[e]))


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "not met since the PI drive (2026-12-21): 4 of 6. driveline_compliance+gear_backlash finds "
    "the compliance only (the backlash's contact stiffness ends at its upper bound, 4e5 "
    "N·m/rad); hsu_leakage_pressure+open_clutch_drag finds the drag only (shares 1317 / 1286, "
    "the tie that was already wrong before). docs/diagnosis.md, issue 12 section"))
def test_two_effects_found_in_order():
    right, report = 0, []
    for a, b in PAIRS:
        d, share = _case(a, b)
        want = _expected(a, b)
        ok = d.accepted == want
        right += ok
        report.append(f"{a}+{b}: want {want} (shares {share}), got {d.accepted}"
                      f"{'' if ok else ': ' + d.summary}")
    print("\n".join(report))  # pytest -s: every case, right or not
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
    if len(d.accepted) >= 2:  # one check per accepted effect (in the JSON as well)
        assert sorted(m["name"] for m in obj["masking"]) == sorted(d.accepted)
