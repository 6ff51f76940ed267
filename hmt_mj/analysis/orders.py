"""Order analysis of a replay residual: spectral lines locked to the rotation of a shaft.

When a residual ``r(t) = measured − model`` is not white, a line in its spectrum often turns
with a shaft (a gear mesh, an unbalance, a pump's pistons). Its frequency then follows the
shaft's speed, so a Welch spectrum smears it whenever the speed changes during the run. This
module names such a line by the shaft, its order (cycles per shaft revolution) and its
amplitude (:func:`find_order_lines`, :func:`find_order_lines_runs`).

Method
------
* **Detrend**: the mean is removed and a 2nd-order Butterworth high-pass at 1 Hz is applied
  forwards and backwards (zero phase, |H|² of a 4th order). It is preferred to subtracting a
  0.5 s centred moving average, whose sinc response lets the gain ripple between about 0.8 and
  1.2 up to ~6 Hz (the lines of a slow output shaft sit there); the Butterworth's gain rises
  monotonically (0.89 at 1.7 Hz, 0.99 at 3 Hz) and has no sidelobes through which the trend
  could leak. It runs as ``scipy.signal.filtfilt(..., method="gust")``: Gustafsson's initial
  conditions leave no edge transient, whereas ``sosfiltfilt``'s short odd padding leaves one
  of the order of the signal itself, decaying over ~0.5 s at a 1 Hz corner, which inflated a
  fitted amplitude's noise fourfold (a 2nd-order filter needs no second-order sections). A
  line's amplitude is fitted with its regressors passed through the same filter, so the
  filter does not bias it even at 1–2 Hz.
* **Order spectrum** (:func:`order_spectrum`): a non-uniform DFT on the shaft angle
  ``θ(t) = ∫|ω| dt`` (trapezoid), ``X(k) = 2 |Σ q_i r_i e^{−jkθ_i}|`` with Hann-in-time
  weights ``q`` (times the sample steps, normalised to sum 1), so that a pure
  ``A·sin(kθ + φ)`` gives ``A`` at order ``k`` whatever the speed profile. A line locked to the
  shaft is sharp (resolution ``1/revolutions`` orders); on any other shaft whose speed ratio to
  it changes during the run it smears. The spectrum over a uniform order grid is evaluated
  by a type-1 non-uniform FFT (Gaussian gridding, relative error ~1e-12), which costs
  ``O(N + M log M)`` instead of the direct sum's ``O(M·N)``; arbitrary orders are summed
  directly, chunked over orders to bound memory.
* **Shafts**: each shaft of ``speeds`` plus a ``"fixed frequency"`` pseudo-shaft (ω = 2π rad/s,
  so its order is the frequency in Hz, 1 Hz … min(200 Hz, fs/2.5)): a line locked to no shaft
  (a 50 Hz hum, a 23 Hz ripple while every shaft changes speed) is named as such rather than
  forced onto a shaft. A shaft whose mean |ω| is below 1 rad/s or that turns fewer than 3
  revolutions in a run is skipped in that run (its order resolution ``1/revolutions`` would be
  coarser than a third of an order). Orders whose mean frequency is below the 1 Hz high-pass,
  that complete fewer than ``MIN_CYCLES`` (6) cycles in the run (a shift transient's power sits
  at a few cycles per record; a line persists) or whose highest frequency exceeds fs/2.5 are
  not searched.
* **Peaks**: the grid step is 0.1/revolutions; a peak is a local maximum whose
  *prominence* — its amplitude over the median of the spectrum within ±1 order (the noise
  floor; at least ±20 resolution bins, which matters for the fixed-frequency pseudo-shaft whose
  "order" is 1 Hz) — reaches ``min_prominence``. Broadband shift transients raise the floor
  over a wide band but make no narrow peak above it: the prominence test is what rejects them.
  The best peak of each shaft is refined by a bounded scalar maximisation of the amplitude
  (``scipy.optimize.minimize_scalar``) between its grid neighbours.
* **Attribution**: the shaft whose refined peak is the largest wins (with a changing speed ratio
  only the right shaft's spectrum is sharp; by Cauchy–Schwarz the matched phase law gives the
  largest amplitude). The same line on another shaft sits at the order of equal mean frequency
  ``k_w·θ_w/θ_s`` (searched within ±1 resolution bin). If its amplitude there is within 5 % of
  the best, the two speeds kept a fixed ratio in the run (every speed is constant in a
  sub-shift at constant input speed) and the run cannot tell them apart: the candidate whose
  order is within 0.03 of a multiple of 0.5 is preferred, then the lower order; the fixed
  frequency wins such a tie only if no shaft has a near-half-integer order. The others are
  listed in :attr:`OrderLine.alternatives`.
* **Several lines**: the line's sinusoid is fitted by least squares on ``cos kθ, sin kθ``
  (filtered like the residual) and subtracted, and the search repeats (up to ``max_lines``);
  it stops at the first line whose prominence is below ``min_prominence`` or whose share
  ``(A²/2)/var`` of the detrended residual's power is below ``min_share``.
* **Persistence**: a line must hold at least half its amplitude in ``MIN_PERSISTENCE`` (3 of
  4) of the equal time segments of the runs that show it. A mode the shift rings (the HSU's
  16 Hz after the kiss in a synthetic sub-shift) is narrow and prominent over a 2.5 s record
  but lives in one segment: it is subtracted and the search goes on, without reporting it (the
  residual signature's dominant frequencies still show it).
* **Several runs** (:func:`find_order_lines_runs`): a line locked to a shaft has the same order
  in every run, so the runs' order spectra are power-averaged, weighted by each run's number
  of samples (a run in which a shaft is skipped contributes zero power to it), and the line is
  searched once on the combination; each run's amplitude is then fitted on its own (the phase
  differs between runs).

Limitations: the time base should be uniform (the high-pass uses the median step; the DFT's
weights use the actual steps). When every speed ratio is fixed the run cannot tell the shafts
apart, and the tie-break may name a shaft for a line that is none's (a 50 Hz hum at 2000 r/min
is order 1.50 of that shaft): the alternatives say so. A broadband transient much larger than
the line raises the floor near its band and can hide a line of a slow shaft (few revolutions,
wide bins). Six shafts over a 2.5 s record at 1 kHz take ~0.04 s; a 30 s record ~1.3 s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy import fft, ndimage, optimize, signal
from scipy.integrate import cumulative_trapezoid

from hmt_mj.errors import InputError, check_nonneg, check_positive
from hmt_mj.units import DISPLAY_UNITS, display_unit

__all__ = [
    "FIXED",
    "SHAFTS",
    "OrderLine",
    "find_order_lines",
    "find_order_lines_runs",
    "order_spectrum",
]

SHAFTS: dict[str, str] = {
    "input shaft": "w_in_rad_s",
    "pump shaft": "w_pump_rad_s",
    "motor shaft": "w_motor_rad_s",
    "odd clutch shaft": "w_odd_shaft_rad_s",
    "even clutch shaft": "w_even_shaft_rad_s",
    "output shaft": "w_out_rad_s",
}
"""Shaft display name -> the model signal of its speed (rad/s)."""

FIXED = "fixed frequency"
"""The pseudo-shaft of a line locked to no shaft (ω = 2π rad/s: its order is in Hz)."""

MIN_SAMPLES = 64
"""Fewest samples of a series."""
MIN_RATE_HZ = 10.0
"""Lowest sample rate: the 1 Hz high-pass and the fixed-frequency range need a few Hz."""
HIGHPASS_HZ = 1.0
"""Corner of the detrending high-pass, Hz."""
F_FIXED_MAX_HZ = 200.0
"""Top of the fixed-frequency pseudo-shaft's range, Hz (also at most fs/2.5)."""
NYQUIST_MARGIN = 2.5
"""Lines are searched up to fs / this (well below the Nyquist frequency fs/2)."""
MIN_MEAN_SPEED_RAD_S = 1.0
"""A shaft slower than this on average is skipped in the run."""
MIN_REVOLUTIONS = 3.0
"""A shaft turning fewer revolutions in the run is skipped (order resolution 1/revolutions)."""
MIN_CYCLES = 6.0
"""A line must complete at least this many cycles in the run (order × revolutions): a
shift's transient has its power at a few cycles per record (a 1.4 Hz "line" of 3.5 cycles in
the clutch-pressure residual of a 2.5 s sub-shift run), a line persists."""
GRID_STEP = 0.1
"""Order grid step, in resolution bins (1/revolutions)."""
FLOOR_ORDERS = 1.0
"""Half-width of the noise-floor window around a peak, orders ..."""
FLOOR_BINS = 20.0
"""... and at least this many resolution bins."""
TIE = 0.05
"""Two shafts explain a line equally well when their amplitudes differ by less than this."""
HALF_TOL = 0.01
"""An order within this of a multiple of 0.5 is 'near half-integer' (preferred in a tie); the
refined order of a clean line is within 0.002 of the truth, and a looser tolerance lets one of
six shafts claim a fixed-frequency line by coincidence (at ±0.03, about half of all
frequencies are near a half-integer order of one of them)."""
SEGMENTS = 4
"""A run is cut into this many equal time segments for the persistence test ..."""
MIN_PERSISTENCE = 0.75
"""... and a line must hold at least half its run's amplitude in this share of the segments
of the runs that show it: a gear mesh or an unbalance turns all the time, a mode rung by the
shift (a 16 Hz HSU ringing after the kiss) decays within a segment and is not a line."""
PRESENT = 0.5
"""A run shows the line when its amplitude is at least this times the largest run's."""

_CHUNK = 1 << 20
"""Complex exponentials per chunk of the direct DFT (16 MB)."""
_SPREAD = 12
"""Half-width of the non-uniform FFT's Gaussian, grid points (relative error ~1e-12)."""


# ---------------------------------------------------------------------------------------------
# the line
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class OrderLine:
    """A spectral line of a residual, locked to a shaft (or at a fixed frequency).

    Attributes
    ----------
    shaft : str
        A key of the ``speeds`` mapping given, or ``"fixed frequency"``.
    order : float
        Cycles per shaft revolution; for ``"fixed frequency"`` the frequency in Hz.
    amplitude : float
        Amplitude of the sinusoid, in the residual's (SI) units; over several runs the RMS of
        the amplitudes of the runs that show the line (at least half the largest run's),
        weighted by their number of samples.
    f_hz : tuple of float
        Lowest and highest frequency of the line over the samples used,
        ``order · |ω| / 2π``, Hz.
    share : float
        Fraction of the detrended residual's power the line carries, ``(A²/2) / var``.
    prominence : float
        Peak amplitude of the order spectrum over its median within ±1 order of the peak
        (at least ±20 resolution bins): the line's height above the noise floor.
    alternatives : tuple of (str, float)
        Other (shaft, order) that fit as well (within 5 %): their speeds kept a fixed ratio to
        the named shaft's in this run, so it cannot tell them apart. Most plausible first.
    per_run : tuple of float
        The line's amplitude in each run (SI) when several runs were analysed; else empty.
    persistence : float
        Share of the time segments (:data:`SEGMENTS` per run, of the runs that show it) in
        which the line holds at least half its amplitude (at least :data:`MIN_PERSISTENCE`).
    """

    shaft: str
    order: float
    amplitude: float
    f_hz: tuple[float, float]
    share: float
    prominence: float
    alternatives: tuple[tuple[str, float], ...] = ()
    per_run: tuple[float, ...] = ()
    persistence: float = 1.0

    def _present(self) -> tuple[int, ...]:
        """The runs (1-based) whose amplitude is at least half the largest run's."""
        if not self.per_run:
            return ()
        top = max(self.per_run)
        return tuple(i + 1 for i, a in enumerate(self.per_run) if top > 0 and a >= PRESENT * top)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "shaft": self.shaft, "order": self.order, "amplitude": self.amplitude,
            "f_hz": list(self.f_hz), "share": self.share, "prominence": self.prominence,
            "alternatives": [{"shaft": s, "order": k} for s, k in self.alternatives],
            "per_run": list(self.per_run), "persistence": self.persistence,
        }

    def text(self, channel: str) -> str:
        """One plain sentence for the verdict, in display units.

        ``"a 26.7 Hz line in tq_in, order 1.00 of the input shaft, 3.1 N·m, present in every
        run"``; a changing speed gives the frequency range (``"8.3–24.9 Hz"``).
        """
        factor, unit = display_unit(channel)
        lo, hi = (f"{f:.1f}" for f in self.f_hz)
        freq = f"{lo} Hz" if lo == hi else f"{lo}–{hi} Hz"
        where = ("at a fixed frequency" if self.shaft == FIXED
                 else f"order {self.order:.2f} of the {self.shaft}")
        amp = f"{_two_digits(self.amplitude * factor)} {unit}".rstrip()
        out = f"a {freq} line in {_bare_name(channel)}, {where}, {amp}"
        if len(self.per_run) > 1:
            runs = self._present()
            if len(runs) == len(self.per_run):
                out += ", present in every run"
            elif runs:
                label = "run" if len(runs) == 1 else "runs"
                out += (f", only in {label} {', '.join(str(i) for i in runs)} "
                        f"of {len(self.per_run)}")
        if self.alternatives:
            s, k = self.alternatives[0]
            if s == FIXED:
                out += f" (or a fixed {k:.1f} Hz: the {self.shaft}'s speed was constant)"
            elif self.shaft == FIXED:
                out += f" (or order {k:.2f} of the {s}: its speed was constant)"
            else:
                out += f" (or order {k:.2f} of the {s}: their speeds kept a fixed ratio)"
        return out


def _two_digits(x: float) -> str:
    """Two significant digits, trailing zero kept: 3.02 → ``3.0``, 31.4 → ``31``."""
    ax = abs(x)
    if ax == 0.0:
        return "0"
    if not 1e-3 <= ax < 1e5:
        return f"{x:.1e}"
    return f"{x:.{max(0, 1 - math.floor(math.log10(ax)))}f}"


def _bare_name(channel: str) -> str:
    """``tq_in_nm`` → ``tq_in``: the channel without its SI unit suffix."""
    for suffix, *_ in DISPLAY_UNITS:
        if channel.endswith(suffix) and len(channel) > len(suffix):
            return channel[: -len(suffix)]
    return channel


# ---------------------------------------------------------------------------------------------
# input checks
# ---------------------------------------------------------------------------------------------


def _series(where: str, name: str, x: Any, n: int | None = None) -> np.ndarray:
    """``x`` as a finite 1-D float array (of ``n`` samples, the length of ``t_s``)."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as e:
        raise InputError(f"{where}: {name}: must be an array of numbers ({e})") from None
    if a.ndim != 1:
        raise InputError(f"{where}: {name}: must be a 1-D array, got shape {a.shape}")
    if n is not None and a.size != n:
        raise InputError(f"{where}: {name}: has {a.size} samples, t_s has {n}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise InputError(f"{where}: {name}: non-finite value {float(a[bad[0]])!r} at "
                         f"sample {bad[0]}")
    return a


def _time(where: str, t_s: Any) -> np.ndarray:
    """A finite, strictly increasing time base of at least :data:`MIN_SAMPLES` samples."""
    t = _series(where, "t_s", t_s)
    if t.size < MIN_SAMPLES:
        raise InputError(f"{where}: t_s: has {t.size} samples, at least {MIN_SAMPLES} needed")
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        raise InputError(f"{where}: t_s: not increasing at sample {bad[0] + 1} "
                         f"({float(t[bad[0]])!r} then {float(t[bad[0] + 1])!r})")
    fs = 1.0 / float(np.median(dt))
    if fs < MIN_RATE_HZ:
        raise InputError(f"{where}: t_s: sample rate {fs:.3g} Hz is below {MIN_RATE_HZ:g} Hz")
    return t


def _check_options(where: str, min_order: float, max_order: float, min_prominence: float,
                   min_share: float, max_lines: int) -> None:
    check_positive(where, min_order=min_order, max_order=max_order)
    check_nonneg(where, min_prominence=min_prominence, min_share=min_share)
    if max_order <= min_order:
        raise InputError(f"{where}: max_order: must exceed min_order {min_order!r}, "
                         f"got {max_order!r}")
    if isinstance(max_lines, bool) or not isinstance(max_lines, int) or max_lines < 0:
        raise InputError(f"{where}: max_lines: must be an integer >= 0, got {max_lines!r}")


# ---------------------------------------------------------------------------------------------
# the order spectrum
# ---------------------------------------------------------------------------------------------


def _angle(t: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Shaft angle θ(t) = ∫|ω| dt from t[0] (trapezoid), rad."""
    return cumulative_trapezoid(np.abs(omega), t, initial=0.0)


def _weights(t: np.ndarray) -> np.ndarray:
    """Hann window in time times the samples' steps, normalised to sum 1."""
    dt = np.gradient(t)
    w = 0.5 - 0.5 * np.cos(2.0 * np.pi * (t - t[0]) / (t[-1] - t[0]))
    q = w * dt
    return q / q.sum()


def _uniform_step(orders: np.ndarray) -> float | None:
    """The step of a uniform, increasing order grid (of at least 16 orders), else None."""
    if orders.size < 16:
        return None
    d = np.diff(orders)
    step = float(d.mean())
    if step <= 0 or not np.allclose(d, step, rtol=1e-9, atol=1e-12 * max(1.0, abs(step))):
        return None
    return step


class _Plan:
    """Amplitudes ``2|Σ q x e^{−jkθ}|`` on the uniform grid ``k = k0 + m·dk``, ``m < M``.

    A type-1 non-uniform FFT by Gaussian gridding (Greengard & Lee, SIAM Rev. 46, 2004): with
    ``u = dk·θ mod 2π`` and the modes centred, ``m' = m − M/2``, the sum is
    ``Σ c e^{−jm'u}`` with ``c = q x e^{−j(k0 + dk·M/2)θ}`` (``m'`` is an integer, so reducing
    ``u`` mod 2π is exact). Each ``c`` is spread onto an oversampled periodic grid (``≥ 2M``
    points) by a Gaussian of ±12 points, the grid is FFT'd and the Gaussian's transform divided
    out: relative error ~1e-12, ``O(N·24 + M log M)`` instead of ``O(M·N)``. The spreading
    indices and weights depend on θ only and are kept for every series evaluated on the plan.
    """

    def __init__(self, theta: np.ndarray, q: np.ndarray, k0: float, dk: float, m: int) -> None:
        self.m = m
        self.half = m // 2
        mr = int(fft.next_fast_len(max(2 * m, 4 * _SPREAD)))
        sigma = mr / m
        self.tau = math.pi * _SPREAD / (m * m * sigma * (sigma - 0.5))
        self.mr = mr
        self.pre = q * np.exp(-1j * (k0 + dk * self.half) * theta)
        u = np.mod(dk * theta, 2.0 * np.pi)
        h = 2.0 * np.pi / mr
        l0 = np.floor(u / h).astype(np.int64)
        off = np.arange(-_SPREAD + 1, _SPREAD + 1)
        grid = l0[:, None] + off
        self.idx = np.mod(grid, mr).ravel()
        self.g = np.exp(-((u[:, None] - grid * h) ** 2) / (4.0 * self.tau))
        mm = np.arange(m) - self.half
        self.modes = np.mod(mm, mr)
        self.deconv = math.sqrt(math.pi / self.tau) * np.exp(mm * mm * self.tau) / mr

    def amplitude(self, x: np.ndarray) -> np.ndarray:
        c = self.pre * x
        re = np.bincount(self.idx, weights=(self.g * c.real[:, None]).ravel(), minlength=self.mr)
        im = np.bincount(self.idx, weights=(self.g * c.imag[:, None]).ravel(), minlength=self.mr)
        f = fft.fft(re + 1j * im)
        return 2.0 * np.abs(f[self.modes] * self.deconv)


def _dft_amplitude(theta: np.ndarray, q: np.ndarray, x: np.ndarray,
                   orders: np.ndarray) -> np.ndarray:
    """``2|Σ q x e^{−jkθ}|`` for each order ``k``.

    On a uniform grid of orders by the non-uniform FFT of :class:`_Plan`; otherwise the direct
    sum, chunked over orders (at most ~1e6 exponentials at a time).
    """
    step = _uniform_step(orders)
    if step is not None:
        return _Plan(theta, q, float(orders[0]), step, orders.size).amplitude(x)
    qx = q * x
    out = np.empty(orders.size)
    rows = max(_CHUNK // theta.size, 1)
    for i in range(0, orders.size, rows):
        k = orders[i: i + rows]
        out[i: i + rows] = np.abs(np.exp(-1j * np.outer(k, theta)) @ qx)
    return 2.0 * out


def order_spectrum(t_s: np.ndarray, r: np.ndarray, omega_rad_s: np.ndarray,
                   orders: np.ndarray | Sequence[float] | float) -> np.ndarray:
    """Amplitude spectrum of ``r`` over shaft orders.

    A non-uniform DFT on the shaft angle ``θ(t) = ∫|ω| dt`` (trapezoid), with a Hann window in
    time, amplitude-corrected so that a pure ``A·sin(kθ + φ)`` gives ``A`` at order ``k``
    (for any speed profile; the leakage of the negative order is below 1 % once the line
    spans a few revolutions). ``r`` is used as given (not detrended). Vectorised; chunked over
    orders to bound memory, and factorised on a uniform grid of orders.

    Parameters
    ----------
    t_s : array
        Time, s (strictly increasing, at least 64 samples).
    r : array
        The series (e.g. a residual), same length.
    omega_rad_s : array
        The shaft speed, rad/s, same length (its sign is ignored).
    orders : array or float
        The orders (cycles per revolution) at which to evaluate the spectrum.

    Returns
    -------
    array
        The amplitude at each order, in the units of ``r`` (the shape of ``orders``).
    """
    where = "order_spectrum"
    t = _time(where, t_s)
    x = _series(where, "r", r, t.size)
    w = _series(where, "omega_rad_s", omega_rad_s, t.size)
    k = np.asarray(orders, dtype=float)
    if not np.all(np.isfinite(k)):
        raise InputError(f"{where}: orders: must be finite")
    return _dft_amplitude(_angle(t, w), _weights(t), x, k.ravel()).reshape(k.shape)


# ---------------------------------------------------------------------------------------------
# the search
# ---------------------------------------------------------------------------------------------


@dataclass
class _Run:
    """One residual series prepared: time base, filter, window, detrended residual."""

    t: np.ndarray
    fs: float
    ba: tuple[np.ndarray, np.ndarray]
    q: np.ndarray
    r: np.ndarray  # detrended; the lines found so far are subtracted from it
    var: float

    @property
    def n(self) -> int:
        return self.t.size

    def detrend(self, x: np.ndarray) -> np.ndarray:
        """The detrending high-pass (zero phase, Gustafsson's edges) along axis 0."""
        return signal.filtfilt(*self.ba, x, axis=0, method="gust")


def _prepare(t: np.ndarray, r: np.ndarray) -> _Run:
    fs = 1.0 / float(np.median(np.diff(t)))
    b, a = signal.butter(2, HIGHPASS_HZ, btype="highpass", fs=fs)
    rd = signal.filtfilt(b, a, r - r.mean(), method="gust")
    return _Run(t=t, fs=fs, ba=(b, a), q=_weights(t), r=rd, var=float(np.var(rd)))


class _Shaft:
    """A shaft over the runs: angles, order grid, and its (combined) spectrum."""

    def __init__(self, name: str, runs: Sequence[_Run], omegas: Sequence[np.ndarray],
                 lo: float, hi: float) -> None:
        self.name = name
        self.theta: list[np.ndarray | None] = []
        self.absw: list[np.ndarray | None] = []
        revs, lows, highs = [], [], []
        for run, w in zip(runs, omegas, strict=True):
            aw = np.abs(w)
            th = _angle(run.t, w)
            mean_w = th[-1] / (run.t[-1] - run.t[0])
            rev = th[-1] / (2.0 * np.pi)
            if name != FIXED and (mean_w < MIN_MEAN_SPEED_RAD_S or rev < MIN_REVOLUTIONS):
                self.theta.append(None)
                self.absw.append(None)
                continue
            self.theta.append(th)
            self.absw.append(aw)
            revs.append(rev)
            lows.append(max(HIGHPASS_HZ * 2.0 * np.pi / mean_w, MIN_CYCLES / rev))
            highs.append(run.fs / NYQUIST_MARGIN * 2.0 * np.pi / float(aw.max()))
        self.ok = bool(revs)
        if not self.ok:
            return
        self.rev = max(revs)
        self.total = sum(th[-1] for th in self.theta if th is not None)
        self.lo, self.hi = max(lo, *lows), min(hi, *highs)
        self.step = GRID_STEP / self.rev
        m = int(np.floor((self.hi - self.lo) / self.step)) + 1 if self.hi > self.lo else 0
        self.ok = m >= 3
        if not self.ok:
            return
        self.grid = self.lo + self.step * np.arange(m)
        n_tot = sum(run.n for run in runs)
        self.weight = [run.n / n_tot for run in runs]
        self.plans = [None if th is None else _Plan(th, run.q, self.lo, self.step, m)
                      for run, th in zip(runs, self.theta, strict=True)]
        self.half = max(FLOOR_ORDERS, FLOOR_BINS / self.rev)

    def spectrum(self, runs: Sequence[_Run]) -> np.ndarray:
        """Power average of the runs' order spectra (weighted by their number of samples)."""
        p = np.zeros(self.grid.size)
        for run, plan, wt in zip(runs, self.plans, self.weight, strict=True):
            if plan is not None:
                p += wt * plan.amplitude(run.r) ** 2
        return np.sqrt(p)

    def amp_at(self, runs: Sequence[_Run], k: float) -> float:
        """The combined amplitude at one order."""
        p = 0.0
        for run, th, wt in zip(runs, self.theta, self.weight, strict=True):
            if th is not None:
                p += wt * (2.0 * abs(np.dot(run.q * run.r, np.exp(-1j * k * th)))) ** 2
        return math.sqrt(p)

    def refine(self, runs: Sequence[_Run], a: float, b: float) -> tuple[float, float]:
        """The order of the largest amplitude in [a, b] (bounded Brent) and that amplitude."""
        a, b = max(a, self.lo), min(b, self.hi)
        res = optimize.minimize_scalar(lambda k: -self.amp_at(runs, k), bounds=(a, b),
                                       method="bounded",
                                       options={"xatol": 1e-3 * self.step})
        best = (float(res.x), -float(res.fun))
        mid = 0.5 * (a + b)
        a_mid = self.amp_at(runs, mid)
        return best if best[1] >= a_mid else (float(mid), a_mid)

    def floor_at(self, spec: np.ndarray, k: float) -> float:
        """Median of the spectrum within ±half of order ``k``: the local noise floor."""
        sel = np.abs(self.grid - k) <= self.half
        return float(np.median(spec[sel]))

    def best_peak(self, runs: Sequence[_Run], spec: np.ndarray,
                  min_prominence: float) -> tuple[float, float] | None:
        """The largest local maximum that stands ``min_prominence`` above its floor, refined.

        The floor is screened on the spectrum sampled every resolution bin (a running median,
        interpolated back); the refined peak's floor is then taken exactly.
        """
        peaks, _ = signal.find_peaks(spec)
        if peaks.size == 0:
            return None
        d = max(int(round(1.0 / GRID_STEP)), 1)
        sub = spec[::d]
        size = 2 * int(math.ceil(self.half * self.rev)) + 1
        size = min(size, sub.size if sub.size % 2 else sub.size - 1)
        floor = np.interp(self.grid, self.grid[::d],
                          ndimage.median_filter(sub, size=max(size, 1), mode="reflect"))
        ok = peaks[spec[peaks] >= min_prominence * np.maximum(floor[peaks], 1e-300)]
        if ok.size == 0:
            return None
        i = int(ok[np.argmax(spec[ok])])
        return self.refine(runs, self.grid[i] - self.step, self.grid[i] + self.step)

    def fit(self, runs: Sequence[_Run],
            k: float) -> list[tuple[np.ndarray, float, float] | None]:
        """Least-squares sinusoid at order ``k`` in each run (regressors detrended too).

        Per run its (detrended) component, amplitude and persistence (the share of the run's
        :data:`SEGMENTS` time segments whose own fit holds at least half that amplitude);
        None where the shaft is skipped.
        """
        out: list[tuple[np.ndarray, float, float] | None] = []
        for run, th in zip(runs, self.theta, strict=True):
            if th is None:
                out.append(None)
                continue
            x = run.detrend(np.column_stack((np.cos(k * th), np.sin(k * th))))
            beta, *_ = np.linalg.lstsq(x, run.r, rcond=None)
            amp = float(np.hypot(beta[0], beta[1]))
            held = 0
            for seg in np.array_split(np.arange(run.n), SEGMENTS):
                b_s, *_ = np.linalg.lstsq(x[seg], run.r[seg], rcond=None)
                held += float(np.hypot(b_s[0], b_s[1])) >= 0.5 * amp
            out.append((x @ beta, amp, held / SEGMENTS))
        return out

    def f_range(self, k: float) -> tuple[float, float]:
        if self.name == FIXED:
            return (k, k)
        lo = min(float(w.min()) for w in self.absw if w is not None)
        hi = max(float(w.max()) for w in self.absw if w is not None)
        return (float(k * lo / (2.0 * np.pi)), float(k * hi / (2.0 * np.pi)))


@dataclass
class _Candidate:
    shaft: _Shaft
    order: float
    amp: float

    @property
    def near_half(self) -> bool:
        return self.shaft.name != FIXED and abs(self.order - round(2.0 * self.order) / 2.0) \
            <= HALF_TOL


def _preferred(ties: list[_Candidate]) -> list[_Candidate]:
    """Ties in order of preference.

    Near-half-integer shaft orders (lowest first), then the fixed frequency, then the other
    shafts (lowest order first); the fixed frequency comes first if no shaft has a
    near-half-integer order.
    """
    any_half = any(c.near_half for c in ties)

    def key(c: _Candidate) -> tuple[int, float]:
        if c.shaft.name == FIXED:
            return (1 if any_half else -1, 0.0)
        return (0 if c.near_half else 2, c.order)

    return sorted(ties, key=key)


def _search(runs: list[_Run], speeds: list[Mapping[str, np.ndarray]], names: list[str], *,
            min_order: float, max_order: float, min_prominence: float, min_share: float,
            max_lines: int) -> list[OrderLine]:
    total_var = sum(run.n * run.var for run in runs)
    if total_var <= 0 or max_lines == 0:
        return []
    shafts = [_Shaft(nm, runs, [sp[nm] for sp in speeds], min_order, max_order) for nm in names]
    f_top = min(F_FIXED_MAX_HZ, min(run.fs for run in runs) / NYQUIST_MARGIN)
    shafts.append(_Shaft(FIXED, runs, [np.full(run.n, 2.0 * np.pi) for run in runs],
                         HIGHPASS_HZ, f_top))
    shafts = [s for s in shafts if s.ok]
    lines: list[OrderLine] = []
    tries = 0
    while len(lines) < max_lines and tries < max_lines + SEGMENTS:
        tries += 1
        spectra = {s.name: s.spectrum(runs) for s in shafts}
        cands = []
        for s in shafts:
            pk = s.best_peak(runs, spectra[s.name], min_prominence)
            if pk is not None:
                cands.append(_Candidate(s, *pk))
        if not cands:
            break
        win = max(cands, key=lambda c: c.amp)
        ties = [win]
        for s in shafts:
            if s is win.shaft:
                continue
            k_eq = float(win.order * win.shaft.total / s.total)
            bin_ = 1.0 / s.rev
            if not s.lo - bin_ <= k_eq <= s.hi + bin_:
                continue
            k, a = s.refine(runs, k_eq - bin_, k_eq + bin_)
            if a >= (1.0 - TIE) * win.amp:
                ties.append(_Candidate(s, k, a))
        ranked = _preferred(ties)
        best = ranked[0]
        floor = best.shaft.floor_at(spectra[best.shaft.name], best.order)
        prominence = float(best.amp / max(floor, 1e-300))
        fits = best.shaft.fit(runs, best.order)
        amps = [0.0 if f is None else f[1] for f in fits]
        share = sum(run.n * a * a / 2.0 for run, a in zip(runs, amps, strict=True)) / total_var
        if prominence < min_prominence or share < min_share:
            break
        for run, f in zip(runs, fits, strict=True):
            if f is not None:
                run.r = run.r - f[0]
        top = max(amps)
        kept = [f[2] for f, a in zip(fits, amps, strict=True)
                if f is not None and a >= PRESENT * top]
        persistence = float(np.mean(kept)) if kept else 0.0
        if persistence < MIN_PERSISTENCE:
            continue  # a ringing, not a line: removed from the residual, not reported
        shown = [(run.n, a) for run, a in zip(runs, amps, strict=True) if a >= PRESENT * top]
        amplitude = math.sqrt(sum(n * a * a for n, a in shown) / sum(n for n, _ in shown))
        lines.append(OrderLine(
            shaft=best.shaft.name, order=best.order, amplitude=amplitude,
            f_hz=best.shaft.f_range(best.order), share=share, prominence=prominence,
            alternatives=tuple((c.shaft.name, c.order) for c in ranked[1:]),
            per_run=tuple(amps), persistence=persistence))
    return lines


def _speeds(where: str, speeds: Any, n: int) -> dict[str, np.ndarray]:
    if not isinstance(speeds, Mapping):
        raise InputError(f"{where}: speeds: must be a mapping shaft -> ω (rad/s), "
                         f"got {type(speeds).__name__}")
    out = {}
    for name, w in speeds.items():
        if not isinstance(name, str) or name == FIXED:
            raise InputError(f"{where}: speeds: {name!r} is not a usable shaft name "
                             f"({FIXED!r} is reserved)")
        out[name] = _series(where, f"speeds[{name!r}]", w, n)
    return out


def find_order_lines(t_s: np.ndarray, r: np.ndarray, speeds: Mapping[str, np.ndarray], *,
                     min_order: float = 0.25, max_order: float = 10.0,
                     min_prominence: float = 6.0, min_share: float = 0.02,
                     max_lines: int = 3) -> list[OrderLine]:
    """Lines in one residual series (see the module docstring).

    Parameters
    ----------
    t_s : array
        Time, s: strictly increasing, uniform, at least 64 samples.
    r : array
        The residual ``measured − model`` (SI), same length.
    speeds : mapping
        Shaft name (e.g. a key of :data:`SHAFTS`) -> ω(t), rad/s, same length. A shaft whose
        mean |ω| is below 1 rad/s or that turns fewer than 3 revolutions is skipped. A
        ``"fixed frequency"`` pseudo-shaft (1 Hz … min(200 Hz, fs/2.5)) is always added.
    min_order, max_order : float
        The range of shaft orders searched.
    min_prominence : float
        Smallest peak-to-floor ratio of a line.
    min_share : float
        Smallest fraction of the detrended residual's power a line must carry.
    max_lines : int
        At most this many lines (each is subtracted before the next is searched).

    Returns
    -------
    list of OrderLine
        The lines found, in the order found, which is strongest first (empty for a white
        residual).

    Raises
    ------
    InputError
        On a length mismatch between ``t_s``, ``r`` and a speed, non-finite values, fewer than
        64 samples, a non-increasing time base, or a bad option (each names the argument).
    """
    where = "find_order_lines"
    _check_options(where, min_order, max_order, min_prominence, min_share, max_lines)
    t = _time(where, t_s)
    x = _series(where, "r", r, t.size)
    sp = _speeds(where, speeds, t.size)
    lines = _search([_prepare(t, x)], [sp], list(sp), min_order=min_order,
                    max_order=max_order, min_prominence=min_prominence, min_share=min_share,
                    max_lines=max_lines)
    return [replace(line, per_run=()) for line in lines]


def find_order_lines_runs(
        runs: Sequence[tuple[np.ndarray, np.ndarray, Mapping[str, np.ndarray]]], *,
        min_order: float = 0.25, max_order: float = 10.0, min_prominence: float = 6.0,
        min_share: float = 0.02, max_lines: int = 3) -> list[OrderLine]:
    """Lines in several runs of one channel, found on the runs together.

    The runs' order spectra are power-averaged, weighted by each run's number of samples
    (right because a line locked to a shaft has the same order in every run); the line's
    order is refined on that combination, and its amplitude is fitted in each run
    (:attr:`OrderLine.per_run`; zero in a run where the shaft was skipped). The line's
    ``amplitude`` is the RMS of the amplitudes of the runs that show it (at least half the
    largest run's), weighted by their number of samples; its ``share`` is the fraction of the
    runs' total detrended power.

    Parameters
    ----------
    runs : sequence of (t_s, r, speeds)
        Per run, as for :func:`find_order_lines`; every run gives the same shafts.
    min_order, max_order, min_prominence, min_share, max_lines
        As for :func:`find_order_lines`.

    Returns
    -------
    list of OrderLine
        The lines found, with ``per_run`` filled.

    Raises
    ------
    InputError
        As :func:`find_order_lines`, naming the run (``runs[1]: r: ...``); also on no runs or
        runs with different shafts.
    """
    where = "find_order_lines_runs"
    _check_options(where, min_order, max_order, min_prominence, min_share, max_lines)
    if isinstance(runs, str | bytes) or not isinstance(runs, Sequence) or len(runs) == 0:
        raise InputError(f"{where}: runs: must be a non-empty sequence of (t_s, r, speeds)")
    prepared, speeds = [], []
    names: list[str] | None = None
    for i, item in enumerate(runs):
        w = f"{where}: runs[{i}]"
        if not isinstance(item, Sequence) or len(item) != 3:
            raise InputError(f"{w}: must be a tuple (t_s, r, speeds)")
        t = _time(w, item[0])
        x = _series(w, "r", item[1], t.size)
        sp = _speeds(w, item[2], t.size)
        if names is None:
            names = list(sp)
        elif set(sp) != set(names):
            raise InputError(f"{w}: speeds: shafts {sorted(sp)} differ from runs[0]'s "
                             f"{sorted(names)}")
        prepared.append(_prepare(t, x))
        speeds.append(sp)
    assert names is not None
    return _search(prepared, speeds, names, min_order=min_order, max_order=max_order,
                   min_prominence=min_prominence, min_share=min_share, max_lines=max_lines)
