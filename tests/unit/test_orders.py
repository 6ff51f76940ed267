"""Fast tests of the order analysis of a residual (hmt_mj.analysis.orders) on synthetic series.

No simulation: the shaft speeds are numpy profiles on a 2.5 s, 1 kHz time base (a replay
window at the sampling of hmt_mj.sim.loop results). Two cases:

* changing speeds: the input shaft ramps 1200 → 2000 r/min and the output shaft 200 → 900 r/min
  (their ratio changes from 0.17 to 0.45), the pump turns at 1.25 × the input (a fixed ratio,
  as through a gear), the motor and the clutch shafts follow other profiles of their own;
* constant speeds, like a sub-shift at constant input speed: input 1600, pump 2000, motor
  −1440, odd 975, even 2228, output 600 r/min. Every speed ratio is fixed, so a line fits
  every shaft equally well and only the tie-break can name one.

The residual is a line of amplitude 3.0 locked to one shaft plus white noise (σ = 1.0) plus a
shift-like broadband transient (a decaying 5 → 40 Hz chirp burst of peak 10 at t = 1.2 s).
"""

from __future__ import annotations

import json
import re
import time

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from hmt_mj.analysis.orders import (
    FIXED,
    SHAFTS,
    OrderLine,
    find_order_lines,
    find_order_lines_runs,
    order_spectrum,
)
from hmt_mj.errors import InputError
from hmt_mj.units import RPM_TO_RAD_S

DT = 1e-3  # 1 kHz, the sampling of hmt_mj.sim.loop results
T_END = 2.5  # task: t = 0 … 2.5 s
T = np.round(np.arange(0.0, T_END + DT / 2, DT), 9)  # 2501 samples
A_LINE = 3.0  # task: the line's amplitude
NOISE = 1.0  # task: σ of the white noise
ORDER_TOL = 0.05  # task: the order within ±0.05
AMP_TOL = 0.15  # task: the amplitude within 15 %


def varying_speeds(scale: float = 1.0) -> dict[str, np.ndarray]:
    """The changing-speed case (rad/s); ``scale`` multiplies every speed (another run)."""
    s = T / T_END
    rpm = {
        "input shaft": 1200.0 + 800.0 * s,  # task: 1200 → 2000 r/min
        "output shaft": 200.0 + 700.0 * s,  # task: 200 → 900 r/min (ratio to input changes)
        "odd clutch shaft": 1000.0 + 400.0 * s**2,
        "even clutch shaft": 2400.0 - 900.0 * s,
        "motor shaft": -(1500.0 - 300.0 * s + 200.0 * np.sin(2.0 * np.pi * 0.4 * T)),
    }
    rpm["pump shaft"] = 1.25 * rpm["input shaft"]  # task: pump = 1.25 × input
    return {k: scale * v * RPM_TO_RAD_S for k, v in rpm.items()}


CONSTANT_RPM = {"input shaft": 1600.0, "pump shaft": 2000.0, "motor shaft": -1440.0,
                "odd clutch shaft": 975.0, "even clutch shaft": 2228.0, "output shaft": 600.0}
"""Task: the constant speeds of a sub-shift, r/min."""


def constant_speeds() -> dict[str, np.ndarray]:
    return {k: np.full(T.size, v * RPM_TO_RAD_S) for k, v in CONSTANT_RPM.items()}


def angle(w: np.ndarray) -> np.ndarray:
    return cumulative_trapezoid(np.abs(w), T, initial=0.0)


def transient(t0: float = 1.2, peak: float = 10.0) -> np.ndarray:
    """A shift-like broadband burst: a chirp 5 → 40 Hz over 0.2 s, peak ``peak``, decaying with
    a 0.05 s time constant from ``t0`` (task: "amplitude ~10 at t ≈ 1.2 s")."""
    tau = np.clip(T - t0, 0.0, None)
    f_hz = 5.0 + 35.0 * tau / 0.2
    phase = 2.0 * np.pi * np.cumsum(f_hz) * DT
    return np.where(T >= t0, peak * np.exp(-tau / 0.05) * np.sin(phase), 0.0)


def residual(speeds: dict[str, np.ndarray], shaft: str, order: float, seed: int,
             amplitude: float = A_LINE) -> np.ndarray:
    """A line locked to ``shaft`` (phase k·θ_shaft + φ) + white noise + the transient."""
    rng = np.random.default_rng(seed)
    phi = rng.uniform(0.0, 2.0 * np.pi)
    line = amplitude * np.sin(order * angle(speeds[shaft]) + phi)
    return line + rng.normal(0.0, NOISE, T.size) + transient()


def test_shafts_mapping() -> None:
    # task: display name -> model signal, in this order
    assert list(SHAFTS) == ["input shaft", "pump shaft", "motor shaft", "odd clutch shaft",
                            "even clutch shaft", "output shaft"]
    assert SHAFTS["input shaft"] == "w_in_rad_s" and SHAFTS["output shaft"] == "w_out_rad_s"


# ---------------------------------------------------------------------------------------------
# the order spectrum's amplitude convention
# ---------------------------------------------------------------------------------------------


def test_order_spectrum_amplitude_convention() -> None:
    """A pure A·sin(kθ + φ) gives A at order k (task: within 2 %), whatever the speed profile.

    k = 1.7 on the ramping input shaft (67 revolutions: resolution 0.015 order). On a uniform
    grid (the non-uniform FFT) the peak is at k (within 0.01, the task's location accuracy)
    and the grid agrees with the direct sum at a few orders (to 1e-9 of A: both evaluate the
    same sum, the FFT's gridding error being ~1e-12).
    """
    w = varying_speeds()["input shaft"]
    k, amp = 1.7, 2.5
    r = amp * np.sin(k * angle(w) + 0.4)
    assert order_spectrum(T, r, w, k) == pytest.approx(amp, rel=0.02)
    grid = 1.5 + 0.0005 * np.arange(801)  # 1.5 … 1.9
    spec = order_spectrum(T, r, w, grid)
    assert spec.shape == grid.shape
    assert float(spec.max()) == pytest.approx(amp, rel=0.02)
    assert abs(float(grid[np.argmax(spec)]) - k) <= 0.01
    some = grid[[0, 123, 400, 777]]  # 4 orders: summed directly
    assert np.allclose(order_spectrum(T, r, w, some), spec[[0, 123, 400, 777]], rtol=0,
                       atol=1e-9 * amp)
    # the speed's sign does not matter (θ = ∫|ω| dt): the motor turns backwards
    assert order_spectrum(T, r, -w, k) == pytest.approx(order_spectrum(T, r, w, k), rel=1e-12)


# ---------------------------------------------------------------------------------------------
# one line, changing speeds
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("shaft", ["input shaft", "output shaft"])
@pytest.mark.parametrize("order", [0.5, 1.0, 2.0, 3.0])
def test_line_locked_to_a_shaft_with_changing_speeds(shaft: str, order: float) -> None:
    speeds = varying_speeds()
    r = residual(speeds, shaft, order, seed=int(10 * order) + (100 if shaft == "output shaft"
                                                                 else 0))
    lines = find_order_lines(T, r, speeds)
    assert lines, "no line found"
    top = lines[0]
    assert top.shaft == shaft
    assert abs(top.order - order) <= ORDER_TOL
    assert top.amplitude == pytest.approx(A_LINE, rel=AMP_TOL)
    assert top.per_run == ()  # one series: no per-run amplitudes
    if shaft == "input shaft":
        # the pump turns at 1.25 × the input all the time: the same line is order k/1.25 of
        # the pump, which fits as well; the input's near-(half-)integer order wins the tie
        alt = dict(top.alternatives)
        assert alt["pump shaft"] == pytest.approx(order / 1.25, abs=ORDER_TOL)
    else:
        # no other shaft keeps a fixed ratio to the output: nothing else fits as well
        assert top.alternatives == ()


def test_changing_speed_gives_a_frequency_range_in_the_text() -> None:
    """Order 1 of the input, 1200 → 2000 r/min: the line sweeps 20.0 → 33.3 Hz (1200/60 and
    2000/60; within 0.1 Hz as the order is found within ~0.003)."""
    speeds = varying_speeds()
    top = find_order_lines(T, residual(speeds, "input shaft", 1.0, seed=1), speeds)[0]
    assert top.f_hz[0] == pytest.approx(20.0, abs=0.1)
    assert top.f_hz[1] == pytest.approx(2000.0 / 60.0, abs=0.1)
    text = top.text("tq_in_nm")
    assert re.match(r"a \d+\.\d–\d+\.\d Hz line in tq_in, order 1\.00 of the input shaft, "
                    r"[\d.]+ N·m \(or order 0\.80 of the pump shaft: their speeds kept a fixed "
                    r"ratio\)$", text), text
    d = top.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["alternatives"][0]["shaft"] == "pump shaft"


# ---------------------------------------------------------------------------------------------
# one line, constant speeds (every ratio fixed: the tie-break names the shaft)
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("shaft", "order"), [
    ("input shaft", 0.5), ("input shaft", 1.0), ("input shaft", 2.0), ("input shaft", 3.0),
    ("output shaft", 1.0), ("output shaft", 2.0), ("output shaft", 3.0),
])
def test_line_locked_to_a_shaft_with_constant_speeds(shaft: str, order: float) -> None:
    """Every shaft's spectrum holds the same line (the speeds are constant): the shaft whose
    order is within 0.03 of a multiple of 0.5 is named. At these speeds that is unique except
    for order 3 of the input (80 Hz = 3 × 1600/60), which is also order 8 of the output
    (8 × 600/60): the lower order wins and the output is the first alternative."""
    speeds = constant_speeds()
    r = residual(speeds, shaft, order, seed=200 + int(10 * order)
                 + (50 if shaft == "output shaft" else 0))
    top = find_order_lines(T, r, speeds)[0]
    assert top.shaft == shaft
    assert abs(top.order - order) <= ORDER_TOL
    assert top.amplitude == pytest.approx(A_LINE, rel=AMP_TOL)
    # the other five shafts and the fixed frequency fit as well: all listed
    assert {s for s, _ in top.alternatives} == set(CONSTANT_RPM) - {shaft} | {FIXED}
    f_line = order * CONSTANT_RPM[shaft] / 60.0
    assert top.f_hz == pytest.approx((f_line, f_line), abs=0.05)  # ±0.05 Hz: order ±0.002
    if (shaft, order) == ("input shaft", 3.0):
        s, k = top.alternatives[0]
        assert s == "output shaft" and k == pytest.approx(8.0, abs=ORDER_TOL)
        assert "(or order 8.00 of the output shaft: their speeds kept a fixed ratio)" in \
            top.text("tq_in_nm")


def test_text_of_a_constant_speed_line() -> None:
    """Order 1 of the input at 1600 r/min: 26.7 Hz (1600/60), the task's example sentence."""
    speeds = constant_speeds()
    top = find_order_lines(T, residual(speeds, "input shaft", 1.0, seed=7), speeds)[0]
    assert top.text("tq_in_nm").startswith(
        "a 26.7 Hz line in tq_in, order 1.00 of the input shaft, ")
    # a pressure channel is shown in bar (display_unit): 3.0 Pa is 3.0e-05 bar
    assert re.search(r", [23]\.\de-05 bar ", top.text("p_hsu_pa")), top.text("p_hsu_pa")


# ---------------------------------------------------------------------------------------------
# lines locked to no shaft, no line, two lines
# ---------------------------------------------------------------------------------------------


def test_fixed_frequency_while_every_speed_changes() -> None:
    """A 23 Hz ripple while all the shafts change speed is named a fixed frequency, 23 ± 0.1 Hz
    (task); its frequency does not move."""
    rng = np.random.default_rng(23)
    r = A_LINE * np.sin(2.0 * np.pi * 23.0 * T + 1.0) + rng.normal(0.0, NOISE, T.size) \
        + transient()
    top = find_order_lines(T, r, varying_speeds())[0]
    assert top.shaft == FIXED
    assert top.order == pytest.approx(23.0, abs=0.1)
    assert top.f_hz == (top.order, top.order)
    assert top.amplitude == pytest.approx(A_LINE, rel=AMP_TOL)
    assert top.text("tq_in_nm").startswith("a 23.0 Hz line in tq_in, at a fixed frequency, ")


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("case", ["changing", "constant"])
def test_white_noise_has_no_line(seed: int, case: str) -> None:
    """White noise alone, and white noise with the shift transient, give no line: no order
    spectrum peak of noise stands 6× above its floor (typically 4×), and the transient is
    broadband (it raises the floor, it makes no peak)."""
    speeds = varying_speeds() if case == "changing" else constant_speeds()
    noise = np.random.default_rng(300 + seed).normal(0.0, NOISE, T.size)
    assert find_order_lines(T, noise, speeds) == []
    assert find_order_lines(T, noise + transient(), speeds) == []


def test_two_lines_are_both_found() -> None:
    """Order 1 of the input (A = 3.0) and order 2 of the output (A = 2.0) with changing speeds:
    the stronger first, then the other after the first's sinusoid is subtracted."""
    speeds = varying_speeds()
    rng = np.random.default_rng(42)
    r = (3.0 * np.sin(angle(speeds["input shaft"]) + 0.3)
         + 2.0 * np.sin(2.0 * angle(speeds["output shaft"]) + 2.0)
         + rng.normal(0.0, NOISE, T.size) + transient())
    lines = find_order_lines(T, r, speeds)
    assert [(ln.shaft, round(ln.order)) for ln in lines[:2]] == [("input shaft", 1),
                                                                  ("output shaft", 2)]
    assert all(abs(ln.order - round(ln.order)) <= ORDER_TOL for ln in lines[:2])
    assert lines[0].amplitude == pytest.approx(3.0, rel=AMP_TOL)
    assert lines[1].amplitude == pytest.approx(2.0, rel=AMP_TOL)
    # shares of the detrended power: (3²/2)/var and (2²/2)/var, var ≈ 4.5 + 2 + 1 + transient
    assert lines[0].share > lines[1].share > 0.02
    assert len(lines) == 2  # nothing else: the third search finds only noise and the transient


# ---------------------------------------------------------------------------------------------
# several runs
# ---------------------------------------------------------------------------------------------


def _runs(with_line: tuple[bool, ...]) -> list[tuple[np.ndarray, np.ndarray, dict]]:
    """Three runs at 1.0, 0.9 and 1.1 × the changing speeds; order 2 of the input where
    ``with_line``; noise and the transient in every run."""
    out = []
    for i, (scale, present) in enumerate(zip((1.0, 0.9, 1.1), with_line, strict=True)):
        speeds = varying_speeds(scale)
        r = residual(speeds, "input shaft", 2.0, seed=400 + i,
                     amplitude=A_LINE if present else 0.0)
        out.append((T, r, speeds))
    return out


def test_runs_line_in_two_of_three() -> None:
    """The line in runs 1 and 3 only: found on the runs together, per-run amplitudes 3.0, ~0,
    3.0 (run 2's is the noise's projection, ~0.05, far below half the largest); the line's
    amplitude is that of the runs that show it, 3.0."""
    lines = find_order_lines_runs(_runs((True, False, True)))
    top = lines[0]
    assert top.shaft == "input shaft" and abs(top.order - 2.0) <= ORDER_TOL
    assert len(top.per_run) == 3
    assert top.per_run[0] == pytest.approx(A_LINE, rel=AMP_TOL)
    assert top.per_run[2] == pytest.approx(A_LINE, rel=AMP_TOL)
    assert top.per_run[1] < 0.5 * max(top.per_run)
    assert top.amplitude == pytest.approx(A_LINE, rel=AMP_TOL)
    assert ", only in runs 1, 3 of 3" in top.text("tq_in_nm")


def test_runs_line_in_every_run() -> None:
    top = find_order_lines_runs(_runs((True, True, True)))[0]
    assert top.shaft == "input shaft" and abs(top.order - 2.0) <= ORDER_TOL
    assert all(a == pytest.approx(A_LINE, rel=AMP_TOL) for a in top.per_run)
    assert ", present in every run" in top.text("tq_in_nm")


def test_order_line_text_of_per_run() -> None:
    """The run list read by the text: present = amplitude ≥ 0.5 × the largest run's."""
    line = OrderLine(shaft="output shaft", order=2.0, amplitude=1.0, f_hz=(10.0, 20.0),
                     share=0.1, prominence=10.0, per_run=(0.2, 1.0, 0.49))
    assert line.text("tq_out_nm") == ("a 10.0–20.0 Hz line in tq_out, order 2.00 of the output "
                                      "shaft, 1.0 N·m, only in run 2 of 3")
    # the amplitude in display units, two significant digits: 2.5e5 Pa is 2.5 bar
    line = OrderLine(shaft=FIXED, order=50.0, amplitude=2.5e5, f_hz=(50.0, 50.0), share=0.1,
                     prominence=10.0)
    assert line.text("p_line_pa") == "a 50.0 Hz line in p_line, at a fixed frequency, 2.5 bar"


# ---------------------------------------------------------------------------------------------
# bad input and runtime
# ---------------------------------------------------------------------------------------------


def _bad(kind: str) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    speeds = varying_speeds()
    r = np.zeros(T.size)
    t = T
    if kind == "r":
        r = r[:-1]
    elif kind == "speed":
        speeds["output shaft"] = speeds["output shaft"][:-1]
    elif kind == "nan":
        r = r.copy()
        r[100] = np.nan
    elif kind == "time":
        t = T.copy()
        t[500] = t[499]
    elif kind == "short":
        t, r = T[:50], r[:50]
        speeds = {k: v[:50] for k, v in speeds.items()}
    return t, r, speeds


@pytest.mark.parametrize(("kind", "message"), [
    ("r", "find_order_lines: r: has 2500 samples, t_s has 2501"),
    ("speed", "find_order_lines: speeds['output shaft']: has 2500 samples, t_s has 2501"),
    ("nan", "find_order_lines: r: non-finite value nan at sample 100"),
    ("time", "find_order_lines: t_s: not increasing at sample 500"),
    ("short", "find_order_lines: t_s: has 50 samples, at least 64 needed"),
])
def test_bad_input_names_the_argument(kind: str, message: str) -> None:
    t, r, speeds = _bad(kind)
    with pytest.raises(InputError, match=re.escape(message)):
        find_order_lines(t, r, speeds)


def test_bad_input_of_runs_and_options() -> None:
    good = (T, np.zeros(T.size), varying_speeds())
    with pytest.raises(InputError, match=re.escape("runs[1]: r: has 2500 samples")):
        find_order_lines_runs([good, (T, np.zeros(T.size - 1), varying_speeds())])
    with pytest.raises(InputError, match=re.escape("order_spectrum: omega_rad_s: has 10")):
        order_spectrum(T, np.zeros(T.size), np.ones(10), 1.0)
    with pytest.raises(InputError, match="max_order"):
        find_order_lines(*good, min_order=2.0, max_order=1.0)
    with pytest.raises(InputError, match="reserved"):
        find_order_lines(T, np.zeros(T.size), {FIXED: np.ones(T.size)})


def test_runtime_six_shafts() -> None:
    """Task: well under 1 s for 6 shafts × 2500 samples (here ~0.05 s; best of 3 runs so that a
    busy machine does not fail it)."""
    speeds = varying_speeds()
    r = residual(speeds, "input shaft", 1.0, seed=5)
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        find_order_lines(T, r, speeds)
        best = min(best, time.perf_counter() - t0)
    assert best < 0.5
