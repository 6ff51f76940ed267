"""Fast tests of the shift-quality metrics (hmt_mj.analysis.metrics) on synthetic RunResults."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hmt_mj.analysis.metrics import (
    RunMetrics,
    ShiftMetrics,
    ShiftWindow,
    events,
    find_shifts,
    run_metrics,
    shift_metrics,
)
from hmt_mj.errors import InputError
from hmt_mj.physics.timing import oncoming_kiss_time, torque_balance_delay
from hmt_mj.sim.result import RunResult

DT = 1e-3  # 1 kHz, the sampling of hmt_mj.sim.loop results


def grid(t_end: float = 3.0) -> np.ndarray:
    return np.round(np.arange(0.0, t_end + DT / 2, DT), 9)


def make_result(t: np.ndarray, **signals: np.ndarray | float) -> RunResult:
    """A RunResult with every signal the metrics read; ``signals`` override the defaults.

    Defaults: 100 N·m output torque and load, range 1 engaged (cmd_cl1 = 1), zero clutch torque,
    slip and capacity, vehicle at rest, istroke = istroke_cmd = 0. A value ``None`` drops the
    signal.
    """
    n = len(t)
    sig: dict[str, np.ndarray] = {
        "time_s": t, "tq_out_nm": np.full(n, 100.0), "tq_load_nm": np.full(n, 100.0),
        "v_vehicle_kmh": np.zeros(n), "istroke": np.zeros(n), "istroke_cmd": np.zeros(n),
    }
    for k in (1, 2, 3, 4):
        sig[f"cmd_cl{k}"] = np.full(n, 1.0 if k == 1 else 0.0)
        for q in ("cap_cl{}_nm", "tq_cl{}_nm", "slip_cl{}_rad_s"):
            sig[q.format(k)] = np.zeros(n)
    for name, v in signals.items():
        if v is None:
            sig.pop(name)
        else:
            sig[name] = np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy()
    return RunResult(sig, {"scenario": "synthetic"})


SHIFT_12 = ShiftWindow(t_cmd_s=1.0, t_off_cmd_s=1.11, from_range=1, to_range=2, kind="up")


# ---------------------------------------------------------------------------------------------
# torque dip, interruption, shock
# ---------------------------------------------------------------------------------------------


def dip_result() -> RunResult:
    # load 100 N·m; torque drops to 10 N·m at t = 1.2 s for exactly 30 samples (30 ms),
    # then one sample of shock at 180 N·m, then back to 100 N·m.
    t = grid()
    tq = np.full(len(t), 100.0)
    i = int(round(1.2 / DT))
    tq[i:i + 30] = 10.0
    tq[i + 30] = 180.0
    return make_result(t, tq_out_nm=tq)


def test_torque_dip_metrics() -> None:
    m = shift_metrics(dip_result(), SHIFT_12)
    assert m.torque_before_nm == pytest.approx(100.0)  # constant 100 N·m before the command
    assert m.torque_min_nm == pytest.approx(10.0)  # the dip level
    assert m.t_torque_min_s == pytest.approx(1.2)  # first sample of the dip
    assert m.dip_depth == pytest.approx(0.9)  # 1 - 10/100
    assert m.min_torque_ratio == pytest.approx(0.1)  # 10 / 100
    # 30 samples below 20 N·m (0.2·100); the linear interpolation of the edges adds or removes
    # less than one sample period
    assert m.interruption_time_s == pytest.approx(0.030, abs=DT)
    assert m.torque_peak_nm == pytest.approx(180.0)  # the shock sample
    assert m.t_torque_peak_s == pytest.approx(1.23)  # 1.2 s + 30 samples
    assert m.shock == pytest.approx(1.8)  # 180 / 100
    assert m.peak_over_load_nm == pytest.approx(80.0)  # 180 - 100
    assert m.peak_to_peak_nm == pytest.approx(170.0)  # 180 - 10
    assert m.load_nm == pytest.approx(100.0)  # constant load


def test_interruption_time_is_exact_for_piecewise_linear_torque() -> None:
    # torque ramps linearly 100 -> 0 over 1.2..1.3 s, stays 0 until 1.4 s, ramps back by 1.5 s.
    # Below 0.2·100 = 20 N·m: the last 20 ms of the down-ramp, 100 ms flat, the first 20 ms of
    # the up-ramp = 0.140 s, exact for the linear interpolant (up to rounding).
    t = grid()
    tq = np.interp(t, [0, 1.2, 1.3, 1.4, 1.5, 3.0], [100, 100, 0, 0, 100, 100])
    m = shift_metrics(make_result(t, tq_out_nm=tq), SHIFT_12)
    assert m.interruption_time_s == pytest.approx(0.140, abs=1e-9)
    # fraction 0.5: 50 ms + 100 ms + 50 ms by the same reasoning
    m = shift_metrics(make_result(t, tq_out_nm=tq), SHIFT_12, interruption_fraction=0.5)
    assert m.interruption_time_s == pytest.approx(0.200, abs=1e-9)


def test_interruption_follows_a_varying_load() -> None:
    # constant 50 N·m output; load 100 N·m, then 300 N·m from 1.5 s on: below 0.2·load only when
    # the load is 300 (60 > 50), i.e. from 1.5 s to the window end 2.0 s = 0.5 s (one sample of
    # the load step is interpolated, hence abs=DT)
    t = grid()
    load = np.where(t >= 1.5, 300.0, 100.0)
    m = shift_metrics(make_result(t, tq_out_nm=50.0, tq_load_nm=load), SHIFT_12)
    assert m.interruption_time_s == pytest.approx(0.5, abs=DT)
    assert m.min_torque_ratio == pytest.approx(0.5)  # first minimum at t_cmd, load 100 there


# ---------------------------------------------------------------------------------------------
# jerk
# ---------------------------------------------------------------------------------------------


def test_jerk_of_cubic_speed_is_exact() -> None:
    # v = c·t³ m/s has jerk d²v/dt² = 6·c·t. A zero-phase filter with unit DC gain (symmetric
    # kernel, sum 1) maps a cubic p to p + const·p'', whose second derivative is still p''; the
    # central second difference is exact for cubics. So over the window [1, 2] s the peak is
    # 6·c·2 = 12·c at t = 2 s, up to the filter's start-up transient (padded away; the record
    # runs to 3 s).
    c = 0.05
    t = grid(3.0)
    m = shift_metrics(make_result(t, v_vehicle_kmh=3.6 * c * t**3), SHIFT_12)
    assert m.peak_jerk_m_s3 == pytest.approx(12 * c, rel=1e-4)
    assert m.t_peak_jerk_s == pytest.approx(2.0)


def test_jerk_step_is_bounded_by_the_filter_overshoot() -> None:
    # v = (J/2)·(t - 1.3)² after 1.3 s, 0 before: a jerk step 0 -> J at 1.3 s. The filter is
    # LTI, so the filtered jerk is J times the filter's step response; the zero-phase
    # 2nd-order Butterworth at 10 Hz (butter + filtfilt) overshoots a step by 3.35 %
    # (scipy, 1 kHz). Far from the step the jerk is J again.
    jerk = 4.0
    t = grid(3.0)
    tau = np.clip(t - 1.3, 0.0, None)
    m = shift_metrics(make_result(t, v_vehicle_kmh=3.6 * 0.5 * jerk * tau**2), SHIFT_12)
    assert jerk <= m.peak_jerk_m_s3 <= 1.034 * jerk
    assert 1.3 < m.t_peak_jerk_s < 1.4  # the overshoot follows the step within ~1/fc
    # a one-sample speed spike of 0.01 m/s (sensor noise): its raw second difference is
    # 2·0.01/dt² = 2e4 m/s³; after the 10 Hz filter it is 0.82 m/s³ (measured with scipy when
    # this test was written: impulse area 1e-5 m times the second derivative of the smoothing
    # kernel, which scales with fc³), asserted with margin as < 10 m/s³
    v = np.zeros(len(t))
    v[int(round(1.5 / DT))] = 0.01
    m = shift_metrics(make_result(t, v_vehicle_kmh=3.6 * v), SHIFT_12)
    assert m.peak_jerk_m_s3 < 10.0
    m_raw = shift_metrics(make_result(t, v_vehicle_kmh=3.6 * v), SHIFT_12, jerk_filter_hz=499.0)
    assert m_raw.peak_jerk_m_s3 > 10 * m.peak_jerk_m_s3  # the filter is what removes it


def test_jerk_falls_back_to_output_speed() -> None:
    # without v_vehicle_kmh, v = w_out·R/i = w_out·0.75/22 (VehicleParams defaults); a cubic
    # w_out = c·t³ gives jerk 6·c·t·0.75/22, peak at t = 2 s
    c = 1.0
    t = grid(3.0)
    r = make_result(t, v_vehicle_kmh=None, w_out_rad_s=c * t**3)
    m = shift_metrics(r, SHIFT_12)
    assert m.peak_jerk_m_s3 == pytest.approx(12 * c * 0.75 / 22, rel=1e-4)


# ---------------------------------------------------------------------------------------------
# clutch energy and timing
# ---------------------------------------------------------------------------------------------


def test_slip_energy_constant_torque_times_slip() -> None:
    # on-coming CL2: 500 N·m × 10 rad/s = 5 kW for the 1.0 s window -> 5000 J;
    # off-going CL1: 200 N·m × (-3 rad/s) -> |.| = 600 W × 1.0 s = 600 J
    t = grid()
    r = make_result(t, tq_cl2_nm=500.0, slip_cl2_rad_s=10.0, tq_cl1_nm=200.0,
                    slip_cl1_rad_s=-3.0)
    m = shift_metrics(r, SHIFT_12)
    assert m.slip_energy_on_j == pytest.approx(5000.0)
    assert m.slip_energy_off_j == pytest.approx(600.0)
    assert m.slip_energy_j == {"cl2": pytest.approx(5000.0), "cl1": pytest.approx(600.0)}
    # a 0.5 s window halves both (power is constant)
    m = shift_metrics(r, SHIFT_12, window_after_s=0.5)
    assert m.slip_energy_on_j == pytest.approx(2500.0)


def timing_result() -> RunResult:
    """A 1→2 shift commanded at 1.0 s with known kiss, lock-up and release times.

    Relative to the command (tau = t - 1 s):
    * CL2 capacity 0 until tau = 0.2 s, then 1000 N·m (kiss at 0.2 s).
    * CL2 slip 0 until 0.1 s (a synchronous command: slip is ~0 before the kiss), 20 rad/s from
      0.1 s, with a 5 ms dip to 0 at 0.25 s, then a linear ramp 20 -> 0 over 0.3–0.5 s, 0 after.
    * CL1 capacity 1706 N·m until tau = 0.11 + 0.02 s (off command + td_off), then
      1706·exp(-(tau - 0.13)/0.0728) (PHYSICS.md eq. (24) with a_dis = 72.8 ms).
    * CL1 torque 100 N·m until 0.3 s, 0 after.
    """
    t = grid()
    tau = t - 1.0
    cap2 = np.where(tau >= 0.2 - DT / 2, 1000.0, 0.0)
    slip2 = np.interp(tau, [-1, 0.1 - DT, 0.1, 0.3, 0.5, 2], [0, 0, 20, 20, 0, 0])
    slip2[(tau >= 0.25 - DT / 2) & (tau < 0.255 - DT / 2)] = 0.0
    cap1 = np.where(tau < 0.13, 1706.0, 1706.0 * np.exp(-(tau - 0.13) / 0.0728))
    tq1 = np.where(tau < 0.3 - DT / 2, 100.0, 0.0)
    cmd1 = np.where(tau < 0.11 - DT / 2, 1.0, 0.0)
    cmd2 = np.where(tau < -DT / 2, 0.0, 1.0)
    return make_result(t, cap_cl2_nm=cap2, slip_cl2_rad_s=slip2, cap_cl1_nm=cap1,
                       tq_cl1_nm=tq1, cmd_cl1=cmd1, cmd_cl2=cmd2, istroke=-0.70,
                       istroke_cmd=-0.72)


def test_kiss_lockup_release_times() -> None:
    r = timing_result()
    (shift,) = find_shifts(r)
    assert shift == SHIFT_12  # edges at 1.0 s (CL2 on) and 1.11 s (CL1 off)
    m = shift_metrics(r, shift, lock_slip_rad_s=0.75)
    assert m.t_kiss_s == pytest.approx(1.2)  # capacity > 0 from tau = 0.2 s
    # |slip| < 0.75 on the ramp 20·(0.5 - tau)/0.2 once tau > 0.4925 -> first sample 0.493 s;
    # neither the zero slip before the kiss nor the 5 ms dip (< lock_hold_s = 20 ms) counts
    assert m.t_lockup_s == pytest.approx(1.493)
    assert m.shift_duration_s == pytest.approx(0.493)
    # cap ≤ 1 N·m once tau - 0.13 ≥ 0.0728·ln(1706) = 0.54169 s -> first sample 0.672 s
    assert m.t_off_release_s == pytest.approx(1.672)
    assert m.t_off_unload_s == pytest.approx(1.3)  # CL1 torque is 0 from tau = 0.3 s
    assert m.oncoming_slip_at_command_rad_s == pytest.approx(0.0)  # synchronous command
    assert m.oncoming_slip_at_engagement_rad_s == pytest.approx(20.0)  # slip at the kiss
    assert m.stroke_error_at_command == pytest.approx(0.02)  # -0.70 - (-0.72)
    assert m.missing_signals == ()


def test_lock_hold_rejects_short_dips_only() -> None:
    # with lock_hold_s = 4 ms the 5 ms dip at tau = 0.25 s (samples 0.250..0.254) already counts
    m = shift_metrics(timing_result(), SHIFT_12, lock_slip_rad_s=0.75, lock_hold_s=0.004)
    assert m.t_lockup_s == pytest.approx(1.25)


def test_events_timeline() -> None:
    r = timing_result()
    ev = events(r, lock_slip_rad_s=0.75)
    # times from test_kiss_lockup_release_times, sorted
    assert [(e["kind"], e["t_s"]) for e in ev] == [
        ("shift_command", pytest.approx(1.0)), ("off_command", pytest.approx(1.11)),
        ("kiss", pytest.approx(1.2)), ("lockup", pytest.approx(1.493)),
        ("off_release", pytest.approx(1.672))]
    assert all(set(e) == {"t_s", "kind", "text"} for e in ev)
    assert "CL2" in ev[0]["text"] and "1→2" in ev[0]["text"]
    # a precomputed RunMetrics gives the same list
    assert events(r, metrics=run_metrics(r, lock_slip_rad_s=0.75)) == ev


def test_missing_optional_signals_give_nan() -> None:
    t = grid()
    r = make_result(t, cap_cl2_nm=None, slip_cl2_rad_s=None, istroke_cmd=None,
                    v_vehicle_kmh=None)
    m = shift_metrics(r, SHIFT_12)
    assert math.isnan(m.t_kiss_s) and math.isnan(m.t_lockup_s) and math.isnan(m.shift_duration_s)
    assert math.isnan(m.slip_energy_on_j) and math.isnan(m.stroke_error_at_command)
    assert math.isnan(m.peak_jerk_m_s3)
    assert set(m.missing_signals) == {"cap_cl2_nm", "slip_cl2_rad_s", "istroke_cmd",
                                      "v_vehicle_kmh"}
    assert m.min_torque_ratio == pytest.approx(1.0)  # torque metrics still work
    d = m.to_dict()
    assert d["t_kiss_s"] is None  # NaN -> None for JSON
    json.dumps(d, allow_nan=False)


# ---------------------------------------------------------------------------------------------
# shift detection
# ---------------------------------------------------------------------------------------------


def commands(t: np.ndarray, changes: list[tuple[float, int, int]]) -> dict[str, np.ndarray]:
    """cmd_cl1..4 starting with CL1 on; each (t, k, level) switches clutch k from t on."""
    cmd = {f"cmd_cl{k}": np.full(len(t), 1.0 if k == 1 else 0.0) for k in (1, 2, 3, 4)}
    for tc, k, level in changes:
        cmd[f"cmd_cl{k}"][t >= tc - DT / 2] = level
    return cmd


def test_find_shifts_up_and_down() -> None:
    t = grid(6.0)
    cmd = commands(t, [
        (1.0, 2, 1), (1.11, 1, 0),  # 1→2 up, off-going 110 ms later
        (2.0, 3, 1), (2.19, 2, 0),  # 2→3 up, 190 ms later
        (3.0, 2, 1), (3.0, 3, 0),  # 3→2 down, same sample
        (4.0, 1, 1), (4.6, 2, 0),  # CL1 on, CL2 off 0.6 s later: not a shift (> 0.5 s)
    ])
    shifts = find_shifts(make_result(t, **cmd))
    assert [(s.from_range, s.to_range, s.kind) for s in shifts] == [
        (1, 2, "up"), (2, 3, "up"), (3, 2, "down")]
    assert [s.t_cmd_s for s in shifts] == pytest.approx([1.0, 2.0, 3.0])
    assert [s.t_off_cmd_s for s in shifts] == pytest.approx([1.11, 2.19, 3.0])
    assert [s.off_delay_s for s in shifts] == pytest.approx([0.11, 0.19, 0.0])
    assert shifts[0].oncoming == "cl2" and shifts[0].offgoing == "cl1"
    # the 0.6 s pair is a shift once the bound allows it
    shifts = find_shifts(make_result(t, **cmd), max_off_delay_s=0.7)
    assert [(s.from_range, s.to_range, s.kind) for s in shifts][-1] == (2, 1, "down")


def test_find_shifts_underlap_needs_negative_min_delay() -> None:
    # CL1 off 10 ms before CL2 on: not found by default, found with min_off_delay_s = -0.02
    t = grid()
    cmd = commands(t, [(0.99, 1, 0), (1.0, 2, 1)])
    assert find_shifts(make_result(t, **cmd)) == ()
    (s,) = find_shifts(make_result(t, **cmd), min_off_delay_s=-0.02)
    assert s.off_delay_s == pytest.approx(-0.01)


def test_run_metrics_table_and_json() -> None:
    t = grid(6.0)
    cmd = commands(t, [(1.0, 2, 1), (1.11, 1, 0), (3.0, 3, 1), (3.19, 2, 0)])
    tq = np.full(len(t), 100.0)
    tq[(t >= 1.2) & (t < 1.25)] = 30.0  # dip to 30 % in the first shift
    tq[(t >= 3.2) & (t < 3.25)] = 60.0  # dip to 60 % in the second
    rm = run_metrics(make_result(t, tq_out_nm=tq, **cmd))
    assert isinstance(rm, RunMetrics) and all(isinstance(s, ShiftMetrics) for s in rm.shifts)
    assert [s.shift.label for s in rm.shifts] == ["1→2", "2→3"]
    assert rm.min_torque_ratio == pytest.approx(0.3)  # the worse of 0.3 and 0.6
    rows = rm.table()
    assert [r["shift"] for r in rows] == ["1→2", "2→3"]
    assert rows[1]["min_torque_ratio"] == pytest.approx(0.6)
    d = json.loads(json.dumps(rm.to_dict(), allow_nan=False))
    assert d["scenario"] == "synthetic" and d["summary"]["n_shifts"] == 2
    assert d["shifts"][0]["shift"]["to_range"] == 2
    with pytest.raises(TypeError, match="no_such_threshold"):
        run_metrics(make_result(t, **cmd), no_such_threshold=1.0)


# ---------------------------------------------------------------------------------------------
# timing model, PHYSICS.md §1.6
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("load_nm", "delay_s"), [(100.0, 0.11), (300.0, 0.19)])
def test_torque_balance_delay_reproduces_the_paper(load_nm: float, delay_s: float) -> None:
    # t_S = 0.3366 s, td_off = 0.02 s, a_dis = 72.8 ms, T_cap = 1706.5 N·m (PHYSICS.md §1.6,
    # §3.3); the paper reports t_delay = 0.11 s at 100 N·m and 0.19 s at 300 N·m (§3.1)
    assert torque_balance_delay(0.3366, 0.02, 0.0728, 1706.5, load_nm) == pytest.approx(
        delay_s, abs=0.01)


def test_torque_balance_delay_properties() -> None:
    d100 = torque_balance_delay(0.3366, 0.02, 0.0728, 1706.5, 100.0)
    d300 = torque_balance_delay(0.3366, 0.02, 0.0728, 1706.5, 300.0)
    # tripling the load lengthens the delay by a_dis·ln 3 = 0.0800 s (PHYSICS.md §1.6)
    assert d300 - d100 == pytest.approx(0.0728 * math.log(3.0))
    # at the delay the decayed off-going torque equals the load exactly when the on-coming kisses
    t_rel = 0.3366 - d100 - 0.02
    assert 1706.5 * math.exp(-t_rel / 0.0728) == pytest.approx(100.0)
    # a fast decay is clipped at 0: 0.1 - 0.02 - 0.05·ln(100) < 0
    assert torque_balance_delay(0.1, 0.02, 0.05, 1e4, 100.0) == 0.0
    # td_on = 0.07 s (paper) plus a 0.2666 s fill gives the t_S used above
    assert oncoming_kiss_time(0.07, 0.2666) == pytest.approx(0.3366)


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["tq_out_nm", "tq_load_nm"])
def test_missing_required_signal_is_named(name: str) -> None:
    r = make_result(grid(), **{name: None})
    with pytest.raises(InputError, match=name):
        shift_metrics(r, SHIFT_12)


def test_find_shifts_needs_all_commands() -> None:
    with pytest.raises(InputError, match="cmd_cl3"):
        find_shifts(make_result(grid(), cmd_cl3=None))


@pytest.mark.parametrize(("kw", "value"), [
    ("window_before_s", 0.0), ("window_after_s", -1.0), ("interruption_fraction", 0.0),
    ("interruption_fraction", 1.5), ("jerk_filter_hz", 0.0), ("jerk_filter_hz", 500.0),
    ("lock_slip_rad_s", 0.0), ("lock_hold_s", -0.01), ("release_capacity_nm", -1.0),
    ("kiss_capacity_nm", math.nan),
])
def test_bad_threshold_is_named(kw: str, value: float) -> None:
    with pytest.raises(InputError, match=kw):
        shift_metrics(make_result(grid()), SHIFT_12, **{kw: value})


def test_other_bad_inputs() -> None:
    r = make_result(grid())
    late = ShiftWindow(t_cmd_s=5.0, t_off_cmd_s=5.1, from_range=1, to_range=2, kind="up")
    with pytest.raises(InputError, match="outside the record"):
        shift_metrics(r, late)
    with pytest.raises(InputError, match="kind"):
        ShiftWindow(t_cmd_s=1.0, t_off_cmd_s=1.1, from_range=2, to_range=1, kind="up")
    with pytest.raises(InputError, match="to_range"):
        ShiftWindow(t_cmd_s=1.0, t_off_cmd_s=1.1, from_range=2, to_range=5, kind="up")
    with pytest.raises(InputError, match="max_off_delay_s"):
        find_shifts(r, min_off_delay_s=0.1, max_off_delay_s=0.0)
    t = grid()
    t_bad = t.copy()
    t_bad[100:] += 0.0005  # one irregular step
    with pytest.raises(InputError, match="uniformly"):
        shift_metrics(make_result(t_bad), SHIFT_12)
    with pytest.raises(InputError, match="load_nm"):
        torque_balance_delay(0.3, 0.02, 0.07, 1700.0, 0.0)
    with pytest.raises(InputError, match="a_dis_s"):
        torque_balance_delay(0.3, 0.02, -0.07, 1700.0, 100.0)
    with pytest.raises(InputError, match="fill_time_s"):
        oncoming_kiss_time(0.07, -0.1)
    with pytest.raises(InputError, match="not used"):
        events(r, metrics=run_metrics(r), window_after_s=0.5)
