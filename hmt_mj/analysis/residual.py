"""Analysis of a replay residual ``r = measured − model``: whiteness, spectrum, shape, regressors.

Per channel (:func:`analyse_channel`):

* **whiteness**: the Ljung–Box statistic ``Q = n(n+2) Σ_{k=1..h} ρ_k² / (n−k)`` for
  ``h = 10, 20, 40`` lags, with its χ²(h) p-value (own implementation, ``scipy.stats.chi2``); a
  white residual has p > 0.05. The residual is first decimated to 100 Hz (block means of
  10 ms) so that the test reads the structure a model can explain, not the sensor's
  sample-to-sample noise;
* **spectrum**: Welch PSD (``scipy.signal.welch``, 0.256 s Hann segments) and the dominant
  frequencies (the largest local maxima above 1 Hz) with the share of the residual's power
  within ±2 Hz of each;
* **shape in shift-locked windows**: the residual's RMS and mean in windows aligned on the
  shift command (the first rising edge of a range-clutch valve after t = 0): ``before``
  (−0.2…0 s), ``fill`` (0…0.3 s), ``plateau`` (0.3…0.5 s), ``lockup`` (0.5…0.8 s) and
  ``after`` (0.8 s…end), plus the time of the largest |r|;
* **regressors** (PHYSICS.md §5's list): HSU pressure ΔP, sign(ΔP)·range parity, stroke rate,
  |d istroke_cmd/dt|, on-coming and off-going slip speed, on-coming pressure rate (fill flow),
  line pressure, output-speed squared, output-torque rate, and the shift-locked window
  indicators; the Pearson correlation of the residual with each (both decimated to 100 Hz).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy import signal, stats

from hmt_mj.interface import valve_on
from hmt_mj.io.measurement import MeasuredRun
from hmt_mj.sim.result import RunResult
from hmt_mj.units import display_unit

__all__ = [
    "WINDOWS",
    "ChannelResidual",
    "LjungBox",
    "analyse",
    "analyse_channel",
    "decimate",
    "display_unit",
    "dominant_frequencies",
    "ljung_box",
    "regressors",
    "shift_time",
    "valve_edges",
    "welch",
]

WINDOWS: tuple[tuple[str, float, float], ...] = (
    ("before", -0.2, 0.0),
    ("fill", 0.0, 0.3),
    ("plateau", 0.3, 0.5),
    ("lockup", 0.5, 0.8),
    ("after", 0.8, np.inf),
)
"""Shift-locked windows: name, start and end relative to the shift command, s."""

DECIMATE_S = 0.01
"""Block length of the decimation before the whiteness test and the correlations, s."""


def decimate(x: np.ndarray, fs_hz: float, block_s: float = DECIMATE_S) -> np.ndarray:
    """Block means of ``block_s`` seconds (a 100 Hz series at the default)."""
    n = max(int(round(block_s * fs_hz)), 1)
    m = len(x) // n
    return np.asarray(x[: m * n], dtype=float).reshape(m, n).mean(axis=1)


@dataclass(frozen=True, kw_only=True)
class LjungBox:
    """Ljung–Box whiteness test.

    Attributes
    ----------
    lags : tuple of int
        The lags ``h`` tested.
    q : tuple of float
        The statistic at each lag.
    p : tuple of float
        Its χ²(h) p-value.
    """

    lags: tuple[int, ...]
    q: tuple[float, ...]
    p: tuple[float, ...]

    @property
    def white(self) -> bool:
        """Whether every p-value exceeds 0.05."""
        return all(p > 0.05 for p in self.p)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"lags": list(self.lags), "q": list(self.q), "p": list(self.p),
                "white": self.white}


def ljung_box(r: np.ndarray, lags: Sequence[int] = (10, 20, 40)) -> LjungBox:
    """Ljung–Box test of ``r`` (mean removed) at the given lags."""
    x = np.asarray(r, dtype=float) - float(np.mean(r))
    n = x.size
    v = float(np.dot(x, x))
    hs = [h for h in lags if h < n - 1]
    if v == 0.0 or not hs:
        return LjungBox(lags=tuple(hs), q=tuple(0.0 for _ in hs), p=tuple(1.0 for _ in hs))
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(x, nfft)
    acf = np.fft.irfft(f * np.conj(f), nfft)[: max(hs) + 1] / v
    k = np.arange(1, max(hs) + 1)
    terms = acf[1:] ** 2 / (n - k)
    qs, ps = [], []
    for h in hs:
        q = float(n * (n + 2) * np.sum(terms[:h]))
        qs.append(q)
        ps.append(float(stats.chi2.sf(q, h)))
    return LjungBox(lags=tuple(hs), q=tuple(qs), p=tuple(ps))


def welch(r: np.ndarray, fs_hz: float, seg_s: float = 0.256) -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD of ``r``: (frequencies in Hz, PSD in unit²/Hz)."""
    nper = min(len(r), max(int(seg_s * fs_hz), 16))
    f, pxx = signal.welch(np.asarray(r, dtype=float), fs=fs_hz, nperseg=nper, detrend="constant")
    return f, pxx


def dominant_frequencies(f: np.ndarray, pxx: np.ndarray, *, n: int = 3, f_min_hz: float = 1.0,
                         band_hz: float = 2.0) -> list[dict[str, float]]:
    """The ``n`` largest PSD peaks above ``f_min_hz``: frequency and share of total power."""
    total = float(np.trapezoid(pxx, f)) if pxx.size > 1 else 0.0
    sel = f >= f_min_hz
    if total <= 0 or sel.sum() < 3:
        return []
    idx = np.flatnonzero(sel)
    peaks, _ = signal.find_peaks(pxx[idx])
    peaks = idx[peaks]
    if peaks.size == 0:
        peaks = idx[[int(np.argmax(pxx[idx]))]]
    peaks = peaks[np.argsort(pxx[peaks])[::-1]][:n]
    df = float(f[1] - f[0])
    total = float(np.sum(pxx)) * df
    half = max(band_hz, df)
    out = []
    for i in peaks:
        band = (f >= f[i] - half) & (f <= f[i] + half)
        out.append({"f_hz": float(f[i]), "share": float(np.sum(pxx[band]) * df / total)})
    return out


def valve_edges(run: MeasuredRun) -> list[dict[str, Any]]:
    """Every switching edge of the valve commands: time (s), channel, rising or falling."""
    out = []
    t = run.time_s
    for c in ("cmd_cl1", "cmd_cl2", "cmd_cl3", "cmd_cl4", "cmd_for", "cmd_rev"):
        if not run.has(c):
            continue
        v = valve_on(run[c])
        for i in np.flatnonzero(v[1:] != v[:-1]) + 1:
            out.append({"t_s": float(t[i]), "channel": c, "rising": bool(v[i])})
    return sorted(out, key=lambda e: e["t_s"])


def shift_time(run: MeasuredRun) -> float | None:
    """The shift command: the first rising edge of a range-clutch valve (s), or None."""
    for e in valve_edges(run):
        if e["rising"] and e["channel"].startswith("cmd_cl"):
            return float(e["t_s"])
    return None


def _oncoming_offgoing(run: MeasuredRun) -> tuple[int | None, int | None]:
    on = off = None
    for e in valve_edges(run):
        if e["channel"].startswith("cmd_cl"):
            k = int(e["channel"][-1])
            if e["rising"] and on is None:
                on = k
            if not e["rising"] and off is None:
                off = k
    return on, off


REGRESSOR_SOURCE: dict[str, str] = {
    "dP_hsu": "p_hsu_pa", "p_line": "p_line_pa", "w_out_sq": "w_out_rad_s",
    "dtq_out_dt": "tq_out_nm", "stroke_rate": "istroke",
}
"""Regressors built from a measured channel (not correlated with that channel's residual)."""



def regressors(run: MeasuredRun, model: RunResult) -> dict[str, np.ndarray]:
    """Candidate regressors of PHYSICS.md §5 on the run's time base (SI units)."""
    t = np.asarray(run.time_s)
    dt = float(np.median(np.diff(t)))
    out: dict[str, np.ndarray] = {}

    def get(name: str) -> np.ndarray | None:
        if run.has(name):
            return np.asarray(run[name], dtype=float)
        if name in model:
            return np.asarray(model[name], dtype=float)
        return None

    def smooth_diff(x: np.ndarray) -> np.ndarray:
        k = max(int(round(0.01 / dt)), 1)
        xs = np.convolve(x, np.ones(k) / k, mode="same")
        return np.gradient(xs, dt)

    dp = get("p_hsu_pa")
    rng = np.asarray(model["range"]) if "range" in model else None
    if dp is not None:
        out["dP_hsu"] = dp
        if rng is not None:
            parity = np.where(rng % 2 == 1, 1.0, -1.0) * (rng > 0)
            out["sign_dP_x_parity"] = np.sign(dp) * parity
    s = get("istroke")
    if s is not None:
        out["stroke_rate"] = smooth_diff(s)
    if run.has("istroke_cmd") and np.all(np.isfinite(run["istroke_cmd"])):
        out["abs_stroke_cmd_rate"] = np.abs(smooth_diff(np.asarray(run["istroke_cmd"])))
    on, off = _oncoming_offgoing(run)
    for label, k in (("slip_oncoming", on), ("slip_offgoing", off)):
        if k is not None and f"slip_cl{k}_rad_s" in model:
            out[label] = np.abs(np.asarray(model[f"slip_cl{k}_rad_s"]))
    if on is not None:
        p_on = get(f"p_cl{on}_pa")
        if p_on is not None:
            out["dp_oncoming_dt"] = smooth_diff(p_on)
    pl = get("p_line_pa")
    if pl is not None:
        out["p_line"] = pl
    w = get("w_out_rad_s")
    if w is not None:
        out["w_out_sq"] = w * w
    tq = get("tq_out_nm")
    if tq is not None:
        out["dtq_out_dt"] = smooth_diff(tq)
    t0 = shift_time(run)
    if t0 is not None:
        for name, a, b in WINDOWS:
            out[f"win_{name}"] = ((t >= t0 + a) & (t < t0 + b)).astype(float)
    return out


@dataclass(frozen=True, kw_only=True)
class ChannelResidual:
    """The analysis of one channel's residual.

    Attributes
    ----------
    channel : str
        SI channel name.
    rms : float
        RMS of the residual, SI.
    mean : float
        Mean of the residual, SI.
    ljung_box : LjungBox
        Whiteness test on the 100 Hz decimated residual.
    peaks : list of dict
        Dominant frequencies (``f_hz``, power ``share``).
    windows : dict
        Shift-locked window -> ``{"rms", "mean"}`` (SI); empty without a shift.
    t_peak_s : float
        Time of the largest |r|, s (relative to the shift command when there is one).
    correlations : dict
        Regressor -> Pearson correlation with the residual (sorted by |value|).
    """

    channel: str
    rms: float
    mean: float
    ljung_box: LjungBox
    peaks: list[dict[str, float]]
    windows: dict[str, dict[str, float]]
    t_peak_s: float
    shift_locked: bool
    correlations: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        d = asdict(self)
        d["ljung_box"] = self.ljung_box.to_dict()
        return d

    def signature(self) -> str:
        """One plain sentence: where, when, which frequency, what it correlates with."""
        unit_scale, unit = display_unit(self.channel)
        parts = [f"{self.channel}: RMS {self.rms * unit_scale:.3g} {unit}".rstrip()]
        if self.windows:
            w = max(self.windows.items(), key=lambda kv: kv[1]["rms"])
            parts.append(f"largest in the '{w[0]}' window (RMS {w[1]['rms'] * unit_scale:.3g}"
                         f", mean {w[1]['mean'] * unit_scale:+.3g} {unit})".rstrip())
            parts.append(f"peak |r| at {self.t_peak_s:+.3f} s from the shift command")
        if self.peaks:
            pk = self.peaks[0]
            parts.append(f"dominant frequency {pk['f_hz']:.1f} Hz ({100 * pk['share']:.0f} % "
                         "of its power)")
        if self.correlations:
            name, rho = next(iter(self.correlations.items()))
            parts.append(f"best correlated with {name} (ρ = {rho:+.2f})")
        parts.append("white" if self.ljung_box.white else
                     f"not white (Ljung–Box p = {self.ljung_box.p[0]:.2g} at lag "
                     f"{self.ljung_box.lags[0]})" if self.ljung_box.lags else "")
        return "; ".join(p for p in parts if p)


def analyse_channel(run: MeasuredRun, model: RunResult, channel: str,
                    regs: Mapping[str, np.ndarray] | None = None) -> ChannelResidual:
    """Analyse the residual of one channel (see the module docstring)."""
    t = np.asarray(run.time_s)
    fs = float(run.sample_rate_hz)
    r = np.asarray(run[channel], dtype=float) - np.asarray(model[channel], dtype=float)
    rd = decimate(r, fs)
    lb = ljung_box(rd)
    f, pxx = welch(r, fs)
    peaks = dominant_frequencies(f, pxx)
    t0 = shift_time(run)
    windows: dict[str, dict[str, float]] = {}
    if t0 is not None:
        for name, a, b in WINDOWS:
            sel = (t >= t0 + a) & (t < t0 + b)
            if sel.any():
                windows[name] = {"rms": float(np.sqrt(np.mean(r[sel] ** 2))),
                                 "mean": float(np.mean(r[sel]))}
    i_pk = int(np.argmax(np.abs(r)))
    t_pk = float(t[i_pk] - (t0 if t0 is not None else 0.0))
    regs = regs if regs is not None else regressors(run, model)
    corr: dict[str, float] = {}
    for name, x in regs.items():
        if REGRESSOR_SOURCE.get(name) == channel:
            continue  # the channel's own measurement: correlated by construction
        xd = decimate(x, fs)
        if xd.size != rd.size or np.std(xd) == 0 or np.std(rd) == 0:
            continue
        corr[name] = float(np.corrcoef(rd, xd)[0, 1])
    corr = dict(sorted(corr.items(), key=lambda kv: -abs(kv[1])))
    shift_locked = False
    if windows and "after" in windows and "before" in windows:
        inside = max(windows[w]["rms"] for w in ("fill", "plateau", "lockup") if w in windows)
        shift_locked = inside > 2.0 * max(windows["before"]["rms"], windows["after"]["rms"])
    return ChannelResidual(channel=channel, rms=float(np.sqrt(np.mean(r * r))),
                           mean=float(np.mean(r)), ljung_box=lb, peaks=peaks, windows=windows,
                           t_peak_s=t_pk, shift_locked=shift_locked, correlations=corr)


def analyse(run: MeasuredRun, model: RunResult,
            channels: Sequence[str]) -> dict[str, ChannelResidual]:
    """:func:`analyse_channel` for each channel (the regressors are computed once)."""
    regs = regressors(run, model)
    return {c: analyse_channel(run, model, c, regs) for c in channels if run.has(c)}
