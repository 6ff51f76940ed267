"""Clutch lock-ups in measured runs and the fit's timing term at them (hmt_mj.diagnosis.lockup).

Measured data: ``shared/bench-cases/`` (the independent bench). The lock-up of an on-coming
clutch ends its slip within one sample, and the torques that carried the slipping side's inertia
step to their locked level: PHYSICS.md eq. (22) (a slipping pack transmits its capacity, a locked
one what the drivetrain needs).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hmt_mj.diagnosis import lockup
from hmt_mj.diagnosis.calibrate import Objective, free_parameter
from hmt_mj.io.measurement.readers import load_run
from hmt_mj.params import Params
from hmt_mj.sim.result import RunResult


@pytest.fixture(scope="module")
def nodelay(bench_cases_dir: Path):
    return load_run(bench_cases_dir / "none" / "subshift-12-nodelay.json")


def test_the_lock_up_of_the_on_coming_clutch_is_found_in_the_bench_run(nodelay):
    """The bench's CL2 (commanded on at the shift) locks once; its output torque falls from the
    slipping level to the locked one between two samples, by far more than the sensor's noise
    (1 N·m, INDEX.md) and the ramp's rise per sample before it."""
    (lock,) = lockup.find_lockups(nodelay)
    assert lock.clutch == 2
    y = np.asarray(nodelay["tq_out_nm"])
    i = lock.index
    assert lock.jumps["tq_out_nm"] == pytest.approx(y[i + 1] - y[i])
    assert lock.jumps["tq_out_nm"] < -100.0  # the inertia torque of the slipping side
    rise = np.diff(y[i - 5:i + 1])
    assert np.all(rise > 0) and abs(lock.jumps["tq_out_nm"]) > 4 * rise.max()
    assert lock.t_mid_s == pytest.approx(float(nodelay.time_s[i]) + 0.5e-3)
    assert lock.jumps["tq_in_nm"] < 0.0  # the input side's torque steps with it


def test_a_compliant_driveline_has_no_step_to_find(bench_cases_dir: Path):
    """Through a 15 Hz output shaft (bench-cases/shaft_compliance, INDEX.md) the lock-up rings
    instead of stepping: no lock-up is claimed, and the fit keeps the plain residual."""
    for name in ("subshift-12-nodelay", "subshift-12-100nm", "subshift-12-300nm"):
        run = load_run(bench_cases_dir / "shaft_compliance" / f"{name}.json")
        assert lockup.find_lockups(run) == (), name


def _result(run, lock: lockup.LockUp, t_lock: float) -> RunResult:
    """A model that reproduces the run's torques except for locking at ``t_lock``; its CL2
    slip falls linearly to zero there (0.2 rad/s per ms)."""
    t = np.asarray(run.time_s)
    i = lock.index
    sig = {"time_s": t}
    for c in lockup.JUMP_CHANNELS:
        y = np.asarray(run[c], dtype=float).copy()
        if t_lock <= t[i]:
            y[i] = y[i + 1]  # already at the locked level at the bench's last slipping sample
        sig[c] = y
    sig["slip_cl2_rad_s"] = np.clip(200.0 * (t_lock - t), 0.0, None)
    return RunResult(sig, {})


def test_the_timing_term_is_continuous_where_the_plain_residual_steps(nodelay):
    """Two models locking 0.1 ms apart, on either side of the bench's last slipping sample: the
    plain residual there differs by the whole jump, the timing term by 0.1 ms of it, and it is
    zero for a model locking mid-interval (module docstring of hmt_mj.diagnosis.lockup)."""
    (lock,) = lockup.find_lockups(nodelay)
    t = np.asarray(nodelay.time_s)
    ti = float(t[lock.index])
    chans = list(lockup.JUMP_CHANNELS)
    n = t.size
    raw = {}
    for name, tl in (("early", ti - 0.05e-3), ("late", ti + 0.05e-3), ("mid", lock.t_mid_s)):
        res = _result(nodelay, lock, tl)
        assert lockup.model_lock_time(res, lock, t) == pytest.approx(tl, abs=1e-9)
        plain = np.concatenate([np.asarray(nodelay[c]) - res[c] for c in chans])
        raw[name] = (plain.copy(), lockup.apply(plain, chans, (lock,), res, t))
    jump = abs(lock.jumps["tq_out_nm"])
    i = lock.index  # tq_out is the first block
    assert abs(raw["early"][0][i] - raw["late"][0][i]) == pytest.approx(jump)
    assert abs(raw["early"][1][i] - raw["late"][1][i]) == pytest.approx(0.1 * jump, rel=1e-6)
    assert raw["mid"][1][i] == pytest.approx(0.0, abs=1e-9)
    assert raw["mid"][1][n + i] == pytest.approx(0.0, abs=1e-9)  # tq_in, same instant
    # away from the lock-up nothing changes
    other = np.ones(2 * n, dtype=bool)
    other[[i, i + 1, n + i, n + i + 1]] = False
    assert np.array_equal(raw["early"][0][other], raw["early"][1][other])


def test_the_objective_uses_the_timing_term_only_when_asked(nodelay):
    """Objective(lockup_timing=True) finds the run's lock-up; the default fits the plain
    residual (the reported errors are always the plain ones)."""
    p = Params()
    free = [free_parameter(p, "clutch.mu")]
    sig = {(0, c): 1.0 for c in ("tq_out_nm", "tq_in_nm")}
    plain = Objective([nodelay], p, free, channels=["tq_out_nm", "tq_in_nm"], sigma=sig)
    timed = Objective([nodelay], p, free, channels=["tq_out_nm", "tq_in_nm"], sigma=sig,
                      lockup_timing=True)
    assert plain.lockups == [()]
    assert [lk.clutch for lk in timed.lockups[0]] == [2]


def test_the_model_lock_up_instant_follows_a_slip_that_declines_faster_and_faster(nodelay):
    """As the on-coming torque ramps, the slip's decline speeds up towards the lock-up: a
    parabola through the last three slipping samples finds the instant between two samples
    exactly where a line through the last two would put it late."""
    (lock,) = lockup.find_lockups(nodelay)
    t = np.asarray(nodelay.time_s)
    t_lock = float(t[lock.index]) + 0.3e-3
    x = np.clip(t_lock - t, 0.0, None)
    slip = 100.0 * x - 2.0e4 * x ** 2 * (x < 4e-3)  # falls at (100 − 4e4·x) rad/s², x = t_lock − t
    res = RunResult({"time_s": t, "slip_cl2_rad_s": np.where(x > 0, slip, 0.0)}, {})
    assert lockup.model_lock_time(res, lock, t) == pytest.approx(t_lock, abs=1e-9)
