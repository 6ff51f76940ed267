"""Peer check: the clutch element against the Modelica CoupledClutches reference results.

Reference material: shared/peers/coupled-clutches/README.md (model, parameters, the two
CSVs, the event table). Acceptance numbers are the project's (the brief of the clutch element).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hmt_mj.errors import InputError, SimulationError
from hmt_mj.experiments.peer import (
    JOINT_NAMES,
    REFERENCE_EVENTS,
    build_model,
    compare_with_reference,
    detect_reference_events,
    raise_on_warning,
    read_reference_csv,
    run_coupled_clutches,
)
from hmt_mj.resources import shared_dir

PEERS = (shared_dir() or Path("shared-not-found")) / "peers" / "coupled-clutches"
SYSTEMMODELER = PEERS / "SystemModeler-5.0_ref.csv"
MAPLESIM = PEERS / "MapleSim-2019_ref.csv"
DT = 1e-5  # s; errors at 1e-4 are ~8x larger and close to the RMS bound (see the report)

pytestmark = pytest.mark.skipif(not SYSTEMMODELER.exists(), reason="peer references not present")


@pytest.fixture(scope="module")
def result():
    return run_coupled_clutches(DT)


def test_reference_csv_is_read_and_deduplicated() -> None:
    t, w = read_reference_csv(SYSTEMMODELER)
    assert np.all(np.diff(t) > 0.0)
    assert w.shape == (t.size, 4)
    # README: 1,614 data rows, every 1 ms grid point 0..1.5 s present; t = 1.5 s four times
    assert t.size < 1614
    assert np.isclose(t, 1.0).any() and t[-1] == 1.5
    assert w[-1].tolist() == pytest.approx(
        [3.2450799290647256, 2.46384235893078, 2.463842359030834, 2.4638423591308367], abs=0
    )


def test_reference_has_the_readme_events() -> None:
    # README event table: exactly six lock/unlock events (engagements at 0.4/0.9 s and clutch1
    # going free at u1 = 0, 1.2506 s, are not lock/unlock events); times to 5 decimals there.
    for path in (SYSTEMMODELER, MAPLESIM):
        ev = detect_reference_events(*read_reference_csv(path))
        assert [(e.clutch, e.kind) for e in ev] == [(e.clutch, e.kind) for e in REFERENCE_EVENTS]
        # README: "MapleSim agrees to about 1e-6 s"; 5 decimals -> 5e-6 s rounding
        for e, r in zip(ev, REFERENCE_EVENTS, strict=True):
            assert abs(e.time - r.time) < 1e-5


def test_run_is_cheap_and_clean(result) -> None:
    assert result.steps == round(1.5 / DT)
    assert result.wall_time < 20.0  # brief: the peer test must run in < 20 s
    # MUJOCO_NOTES: locked creep 5e-6 rad/s at dt = 1e-4 with the clutch's solref/solimp
    assert result.max_locked_creep < 1e-5
    json.dumps(result.to_dict())


@pytest.mark.parametrize("csv_path", [SYSTEMMODELER, MAPLESIM], ids=["SystemModeler", "MapleSim"])
def test_speeds_match_the_reference(result, csv_path: Path) -> None:
    cmp = compare_with_reference(result, csv_path)
    json.dumps(cmp.to_dict())
    for j, name in zip(cmp.joints, JOINT_NAMES, strict=True):
        assert j.joint == name
        # brief: within 1e-4 rad/s outside ±5 ms of every lock/unlock event. The floor is the
        # tools' own disagreement, 5.5e-5 rad/s (README "Agreement between the two tools").
        assert j.max_outside_events <= 1e-4, j
        # brief: within 3e-4 rad/s over the whole run (events included)
        assert j.max_error <= 3e-4, j
        # brief: RMS error <= 2e-5 rad/s
        assert j.rms_error <= 2e-5, j


@pytest.mark.parametrize("csv_path", [SYSTEMMODELER, MAPLESIM], ids=["SystemModeler", "MapleSim"])
def test_events_match_the_reference(result, csv_path: Path) -> None:
    cmp = compare_with_reference(result, csv_path)
    # brief: exactly the reference's six lock/unlock events ...
    assert len(result.events) == 6, result.events
    assert cmp.unmatched == ()
    assert len(cmp.matches) == 6
    for m in cmp.matches:
        assert m.found is not None, m
        # ... each within 0.5 ms
        assert abs(m.time_error) <= 5e-4, m
    assert cmp.max_event_time_error <= 5e-4


def test_locked_speeds_at_the_readme_lock_instants(result) -> None:
    # README "Locked speeds at the lock instants (SystemModeler)", 8 significant digits, at the
    # exact lock times of the CSV. These are event instants, so the brief's whole-run bound
    # (3e-4 rad/s) applies.
    locks = [
        e for e in detect_reference_events(*read_reference_csv(SYSTEMMODELER)) if e.kind == "lock"
    ]
    expected = {
        (2, 0.70979): ((1, 2), 3.0979319),
        (1, 0.79126): ((0, 1, 2), 3.3373041),
        (1, 0.90660): ((0, 1, 2), 3.5212709),
        (3, 1.14401): ((1, 2, 3), 2.4400661),
    }
    assert len(locks) == len(expected)
    for e in locks:
        ((cols, w_ref),) = [
            v for (c, t), v in expected.items() if c == e.clutch and abs(t - e.time) < 1e-5
        ]
        for c in cols:
            w = float(np.interp(e.time, result.time, result.speed[:, c]))
            assert w == pytest.approx(w_ref, abs=3e-4), (e, c)


def test_coast_speed_after_clutch1_frees(result) -> None:
    # README: J2 = J3 = J4 coast at 2.4638424 rad/s (SystemModeler) after 1.2506 s; the
    # brief's 1e-4 rad/s bound applies (far from any lock/unlock event)
    assert result.speed[-1, 1:].tolist() == pytest.approx([2.4638424] * 3, abs=1e-4)
    assert result.speed[-1, 0] == pytest.approx(3.2450799, abs=1e-4)


def test_warnings_are_errors() -> None:
    model = build_model(1e-4)
    data = mujoco.MjData(model)
    raise_on_warning(data, "clean")
    data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number = 1
    with pytest.raises(SimulationError, match="mjWARN_BADQACC"):
        raise_on_warning(data, "test")


def test_bad_timestep_is_an_input_error() -> None:
    with pytest.raises(InputError, match="dt"):
        run_coupled_clutches(3e-4)
    assert math.isfinite(run_coupled_clutches(1e-3, stop_time=0.01).speed[-1, 0])
