"""Clutch lock-ups in a measured run, and the fit's residual at them.

When an on-coming clutch locks, its slip ends within one sample, and the torques that carried
the slipping pair's inertia fall to their locked level between two samples (the output torque
of ``shared/bench-cases/none/subshift-12-nodelay`` falls 390 → 169 N·m between 0.754 and
0.755 s). Of the lock-up instant the samples say only that it lies inside that interval.

The amplitude residual at the bench's last slipping sample is then a step function of the
model's lock-up instant: it is small while the model still slips at that sample and the whole
jump (220 N·m, 88 % of that run's sum of squares) once the model locks a fraction of a
millisecond earlier. A least-squares fit by finite differences cannot follow a step, and one
sample decides it (docs/diagnosis.md, "The output torque of subshift-12-nodelay is decided by
one sample"). So, **in the fit only** (the reported errors stay the plain ones,
:func:`hmt_mj.diagnosis.replay.compare`), the residual of each jumping channel at that sample
is replaced by the lock-up's timing error expressed at the jump's rate,

    r = (t_lock,model − t_mid) · |Δ| / T_s,

with ``t_mid`` the middle of the bench's lock-up interval, ``Δ`` the measured jump and ``T_s``
the sample period: continuous in the parameters, zero when the model locks mid-interval, and as
large as the jump for a timing error of one sample. The next sample's residual is dropped while
the model has not locked by then (the timing term carries it). The model's lock-up instant comes
from its own slip: the first sample at which the on-coming clutch's slip is zero, the crossing
found between it and the sample before by the parabola through the last three slipping samples
(a line through two would put it late: the slip's decline speeds up as the torque ramps).

A lock-up is recognised in the bench's output torque after each on-coming (0 → 1) range-clutch
command as the largest one-sample change within :data:`SEARCH_S`, if it stands out: at least
:data:`JUMP_NOISE` times the channel's sample-to-sample noise and :data:`JUMP_NEIGHBOURS` times
every other change within :data:`NEIGHBOURS` samples of it. A run without such a step (a
compliant driveline that rings through the lock-up, a synchronous kiss) keeps its plain
residual.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hmt_mj.io.measurement import MeasuredRun
from hmt_mj.sim.result import RunResult

__all__ = [
    "JUMP_CHANNELS",
    "JUMP_NEIGHBOURS",
    "JUMP_NOISE",
    "LOCKED_SLIP_RAD_S",
    "LockUp",
    "MODEL_REACH",
    "NEIGHBOURS",
    "SEARCH_S",
    "apply",
    "find_lockups",
    "model_lock_time",
    "timing_lines",
]

JUMP_CHANNELS: tuple[str, ...] = ("tq_out_nm", "tq_in_nm")
"""Channels whose residual at a lock-up is replaced: the torques, which carry the slipping
pair's inertia torque until the lock and step with it (the pressures and speeds are continuous
through it)."""

SEARCH_S = 1.0
"""Window after an on-coming command in which its lock-up is looked for, s: the valve delay
and fill (0.07 + 0.175 s, PHYSICS.md §3.3) and the slip phase fit in it with a margin."""

JUMP_NOISE = 10.0
"""A lock-up's one-sample change is at least this many times the channel's sample-to-sample
noise (1.4826 × the median absolute change over the window, the robust σ of a difference)."""

JUMP_NEIGHBOURS = 4.0
"""... and this many times every other one-sample change within :data:`NEIGHBOURS` samples: a
step, not the steepest sample of a ramp or an oscillation."""

NEIGHBOURS = 5
"""Samples on each side of the step compared with it."""

MODEL_REACH = 20
"""Samples on each side of the bench's lock-up in which the model's is looked for: 20 ms, far
more than any fit's lock-up moves (< 1 ms on bench-cases/none, docs/diagnosis.md)."""

LOCKED_SLIP_RAD_S = 1e-3
"""A model clutch whose slip is below this is locked, rad/s (a locked pack creeps at < 1e-4 rad/s,
tests/model/test_constraints.py)."""


@dataclass(frozen=True)
class LockUp:
    """One lock-up of an on-coming clutch in a measured run.

    Attributes
    ----------
    clutch : int
        Range clutch 1–4 whose command went on.
    index : int
        The bench's last slipping sample (locked at ``index + 1``).
    t_mid_s : float
        Middle of the lock-up interval, s.
    period_s : float
        Sample period there, s.
    jumps : mapping
        Channel → measured change from ``index`` to ``index + 1`` (SI).
    """

    clutch: int
    index: int
    t_mid_s: float
    period_s: float
    jumps: Mapping[str, float]


def _step_at(y: np.ndarray, lo: int, hi: int) -> int | None:
    """Index ``i`` of the one-sample step ``y[i] → y[i+1]`` in ``y[lo:hi]``, or None."""
    d = np.diff(y[lo:hi])
    if d.size < 2 * NEIGHBOURS + 1:
        return None
    i = int(np.argmax(np.abs(d)))
    big = abs(float(d[i]))
    noise = 1.4826 * float(np.median(np.abs(d)))
    near = np.abs(np.concatenate([d[max(i - NEIGHBOURS, 0):i], d[i + 1:i + 1 + NEIGHBOURS]]))
    # (near is never empty: d has at least 2·NEIGHBOURS + 1 changes)
    if big <= JUMP_NOISE * noise or big <= JUMP_NEIGHBOURS * float(near.max()):
        return None
    return lo + i


def find_lockups(run: MeasuredRun) -> tuple[LockUp, ...]:
    """The lock-ups of the run's on-coming range clutches (see the module docstring)."""
    if not run.has("tq_out_nm"):
        return ()
    t = np.asarray(run.time_s, dtype=float)
    y = np.asarray(run["tq_out_nm"], dtype=float)
    out = []
    for k in (1, 2, 3, 4):
        name = f"cmd_cl{k}"
        if not run.has(name):
            continue
        v = np.asarray(run[name], dtype=float)
        for e in np.flatnonzero((v[1:] > 0.5) & (v[:-1] <= 0.5)) + 1:
            hi = int(np.searchsorted(t, t[e] + SEARCH_S))
            i = _step_at(y, int(e), min(hi, t.size))
            if i is None or i + 1 >= t.size:
                continue
            jumps = {c: float(run[c][i + 1] - run[c][i]) for c in JUMP_CHANNELS if run.has(c)}
            ts = float(t[i + 1] - t[i])
            out.append(LockUp(clutch=k, index=i, t_mid_s=float(t[i]) + 0.5 * ts, period_s=ts,
                              jumps=jumps))
    return tuple(out)


def model_lock_time(result: RunResult, lock: LockUp, t_s: np.ndarray) -> float | None:
    """The model's lock-up instant of ``lock``'s clutch near the bench's, s.

    ``result`` is on the run's time base ``t_s`` (a replay). None when the model's clutch does
    not lock within :data:`MODEL_REACH` samples of the bench's lock-up.
    """
    s = np.abs(np.asarray(result[f"slip_cl{lock.clutch}_rad_s"], dtype=float))
    reach = MODEL_REACH
    for j in range(max(lock.index - reach, 3), min(lock.index + reach + 1, s.size)):
        if s[j] < LOCKED_SLIP_RAD_S <= s[j - 1]:
            frac = _zero_after(s[j - 3], s[j - 2], s[j - 1])
            return float(t_s[j - 1] + frac * (t_s[j] - t_s[j - 1]))
    return None


def _zero_after(s3: float, s2: float, s1: float) -> float:
    """Where the slip reaches zero, in samples after the last slipping one (within [0, 1]).

    ``s3, s2, s1`` are the last three slipping samples. The parabola through them (the slip's
    decline speeds up as the on-coming torque ramps), else the line through the last two.
    """
    a = 0.5 * (s3 - 2.0 * s2 + s1)  # s(x) = s1 + b·x + a·x², x = 0 at s1, −1 at s2, −2 at s3
    b = a - (s2 - s1)
    roots = np.roots([a, b, s1]) if abs(a) > 1e-12 else np.array([-s1 / b if b else np.inf])
    real = [float(r.real) for r in np.atleast_1d(roots) if abs(r.imag) < 1e-12 and r.real > 0]
    if real:
        return min(min(real), 1.0)
    rate = s2 - s1
    return min(max(s1 / rate, 0.0), 1.0) if rate > 0.0 else 1.0


def apply(raw: np.ndarray, channels: list[str], lockups: tuple[LockUp, ...],
          result: RunResult, t_s: np.ndarray) -> np.ndarray:
    """Put each lock-up's timing term into one run's raw residual, in place; returns ``raw``.

    ``raw`` holds ``channels`` in order, ``len(t_s)`` samples each (``measured − model``).
    """
    n = t_s.size
    for lock in lockups:
        t_lock = model_lock_time(result, lock, t_s)
        if t_lock is None:
            continue  # no lock-up near the bench's: the plain residual says so
        i = lock.index
        for c, jump in lock.jumps.items():
            if c not in channels:
                continue
            off = channels.index(c) * n
            raw[off + i] = (t_lock - lock.t_mid_s) * abs(jump) / lock.period_s
            if t_lock > t_s[i + 1]:
                raw[off + i + 1] = 0.0
    return raw


def timing_lines(runs: list[MeasuredRun], results: list[RunResult]) -> list[str]:
    """One line per lock-up of the runs: when the bench locked and how far off the model is."""
    out = []
    for run, res in zip(runs, results, strict=True):
        t = np.asarray(run.time_s, dtype=float)
        for lock in find_lockups(run):
            t_lock = model_lock_time(res, lock, t)
            off = (f"does not lock within {MODEL_REACH} samples of it" if t_lock is None
                   else f"locks {1e3 * (t_lock - lock.t_mid_s):+.2f} ms from its middle")
            out.append(f"{run.name}: CL{lock.clutch} locks within {lock.t_mid_s:.4f} s ± "
                       f"{0.5e3 * lock.period_s:.1f} ms; the model {off}")
    return out
