"""Peer check of the clutch element: the Modelica ``CoupledClutches`` example.

The rig (``mjcf/coupled_clutches.xml``) is four 1 kg·m² inertias in a row,

    torque source -> J1 -[clutch1]- J2 -[clutch2]- J3 -[clutch3]- J4,

with the three clutches added by :func:`hmt_mj.plant.clutch.add_clutch`, so the check exercises
exactly the clutch code the HMT model uses. Inputs (see
``shared/peers/coupled-clutches/README.md``):

* drive torque on J1: ``tau = 10 sin(2π·5·t)`` [N·m];
* clutch1: ``u1 = sin(2π·0.2·t + 1.57)`` (phase 1.57, *not* π/2, as in both reference CSVs);
* clutch2: ``u2`` = step 0 → 1 at 0.4 s; clutch3: ``u3`` = step 0 → 1 at 0.9 s;
* sliding torque ``10·u`` N·m, break-away torque ``11·u`` N·m (peak 1.1), free when ``u ≤ 0``;
* J1 starts at 10 rad/s, J2..J4 at rest.

How the inputs are sampled: MuJoCo's (semi-implicit) Euler step applies one force over the whole
step, so each step gets the *exact mean* of the drive torque and of each clutch's sliding torque
over ``[t_k, t_k + dt]``. While every clutch slips, the speeds at step instants are then exact up
to round-off; while locked, the locked group's momentum is exact too. The timestep must divide
1 ms, so the u2/u3 steps (0.4 s, 0.9 s), the 0.8 s sign change of the drive torque and the
reference's 1 ms output grid all fall on step instants. What remains is the soft friction
constraint (creep while locked) and the one step at every lock/break-away in which MuJoCo and the
event-driven Modelica solution differ.

Lock/unlock events: an event is a change of a clutch's *stuck* state, as in the README's event
table: "lock" = slipping → stuck, "unlock" = stuck → slipping (break-away) or stuck → free.
Engagement (free → slipping at 0.4 s and 0.9 s) and disengagement while slipping (clutch1 at
u1 = 0, 1.2506 s) are not lock/unlock events. The reference then has exactly six.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from os import PathLike
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from hmt_mj.errors import InputError, SimulationError
from hmt_mj.plant.clutch import ClutchBank, add_clutch
from hmt_mj.resources import mjcf_path
from hmt_mj.sim.loop import check_warnings

__all__ = [
    "CLUTCH_NAMES",
    "JOINT_NAMES",
    "REFERENCE_EVENTS",
    "ClutchEvent",
    "CoupledClutchesResult",
    "EventMatch",
    "JointError",
    "PeerComparison",
    "compare_with_reference",
    "build_model",
    "detect_reference_events",
    "engagement",
    "raise_on_warning",
    "read_reference_csv",
    "run_coupled_clutches",
]

JOINT_NAMES: tuple[str, ...] = ("J1", "J2", "J3", "J4")
"""Joints of the rig, left to right."""
CLUTCH_NAMES: tuple[str, ...] = ("clutch1", "clutch2", "clutch3")
"""Clutches of the rig; clutch k couples J<k> (joint a) and J<k+1> (joint b)."""

STOP_TIME: float = 1.5
"""End of the reference run [s]."""
W1_START: float = 10.0
"""Initial speed of J1 [rad/s]."""
TAU_AMPLITUDE: float = 10.0
"""Drive torque amplitude [N·m]."""
TAU_FREQ: float = 5.0
"""Drive torque frequency [Hz]."""
U1_FREQ: float = 0.2
"""Frequency of clutch1's engagement signal [Hz]."""
U1_PHASE: float = 1.57
"""Phase of clutch1's engagement signal [rad] (1.57, as both reference CSVs; not π/2)."""
T2_STEP: float = 0.4
"""Engagement step of clutch2 [s]."""
T3_STEP: float = 0.9
"""Engagement step of clutch3 [s]."""
SLIDING_TORQUE: float = 10.0
"""Sliding torque per unit engagement [N·m]: cgeo·mu·fn_max = 1·0.5·20."""
PEAK: float = 1.1
"""Static/sliding friction ratio of every clutch [-]."""
EVENT_WINDOW: float = 5e-3
"""Half-width of the window around each lock/unlock event left out of the main error [s]."""


@dataclass(frozen=True, kw_only=True)
class ClutchEvent:
    """A change of a clutch's stuck state.

    Attributes
    ----------
    time
        Event time [s].
    clutch
        Clutch number, 1..3.
    kind
        ``"lock"`` (slipping → stuck) or ``"unlock"`` (stuck → slipping or free).
    """

    time: float
    clutch: int
    kind: str

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict."""
        return {"time": self.time, "clutch": self.clutch, "kind": self.kind}


REFERENCE_EVENTS: tuple[ClutchEvent, ...] = (
    ClutchEvent(time=0.70979, clutch=2, kind="lock"),
    ClutchEvent(time=0.79126, clutch=1, kind="lock"),
    ClutchEvent(time=0.83117, clutch=1, kind="unlock"),
    ClutchEvent(time=0.90660, clutch=1, kind="lock"),
    ClutchEvent(time=1.00033, clutch=1, kind="unlock"),
    ClutchEvent(time=1.14401, clutch=3, kind="lock"),
)
"""The six lock/unlock events of the README's event table (SystemModeler times, 5 decimals)."""


@dataclass(frozen=True, kw_only=True)
class CoupledClutchesResult:
    """Result of :func:`run_coupled_clutches`.

    Attributes
    ----------
    dt
        Timestep [s].
    time
        Step instants ``k·dt`` [s], shape ``(n,)``, from 0 to the stop time.
    speed
        Joint speeds [rad/s], shape ``(n, 4)``, columns J1..J4.
    events
        Lock/unlock events found, in time order.
    steps
        Number of ``mj_step`` calls.
    wall_time
        Wall-clock time of the stepping loop [s].
    max_locked_creep
        Largest ``|slip speed|`` of a clutch while the bank reported it locked [rad/s].
    """

    dt: float
    time: npt.NDArray[np.float64] = field(repr=False)
    speed: npt.NDArray[np.float64] = field(repr=False)
    events: tuple[ClutchEvent, ...]
    steps: int
    wall_time: float
    max_locked_creep: float

    def to_dict(self, *, trajectory: bool = False) -> dict[str, Any]:
        """Return a JSON-ready dict; the trajectory (large) only if ``trajectory``."""
        out: dict[str, Any] = {
            "dt": self.dt,
            "steps": self.steps,
            "wall_time": self.wall_time,
            "max_locked_creep": self.max_locked_creep,
            "events": [e.to_dict() for e in self.events],
        }
        if trajectory:
            out["time"] = self.time.tolist()
            out["speed"] = {j: self.speed[:, k].tolist() for k, j in enumerate(JOINT_NAMES)}
        return out


@dataclass(frozen=True, kw_only=True)
class JointError:
    """Speed error of one inertia against the reference [rad/s].

    Attributes
    ----------
    joint
        ``"J1"`` .. ``"J4"``.
    max_outside_events
        Largest ``|w - w_ref|`` at reference rows farther than the event window from every
        reference lock/unlock event [rad/s].
    max_error
        Largest ``|w - w_ref|`` over the whole run [rad/s].
    time_of_max
        Reference time of ``max_error`` [s].
    rms_error
        Root mean square of ``w - w_ref`` over all (de-duplicated) reference rows [rad/s].
    """

    joint: str
    max_outside_events: float
    max_error: float
    time_of_max: float
    rms_error: float

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict."""
        return {
            "joint": self.joint,
            "max_outside_events": self.max_outside_events,
            "max_error": self.max_error,
            "time_of_max": self.time_of_max,
            "rms_error": self.rms_error,
        }


@dataclass(frozen=True, kw_only=True)
class EventMatch:
    """One reference event and the simulated event matched to it.

    Attributes
    ----------
    reference
        The reference event (time from the CSV).
    found
        The simulated event of the same clutch and kind nearest in time, or ``None``.
    time_error
        ``found.time - reference.time`` [s], or ``None``.
    """

    reference: ClutchEvent
    found: ClutchEvent | None
    time_error: float | None

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict."""
        return {
            "reference": self.reference.to_dict(),
            "found": None if self.found is None else self.found.to_dict(),
            "time_error": self.time_error,
        }


@dataclass(frozen=True, kw_only=True)
class PeerComparison:
    """Result of :func:`compare_with_reference`.

    Attributes
    ----------
    reference
        Path of the reference CSV.
    dt
        Timestep of the simulation [s].
    event_window
        Half-width of the window left out around each reference event [s].
    joints
        Errors per inertia, J1..J4.
    reference_events
        Lock/unlock events detected in the reference CSV.
    matches
        One entry per reference event.
    unmatched
        Simulated events not matched to any reference event.
    """

    reference: str
    dt: float
    event_window: float
    joints: tuple[JointError, ...]
    reference_events: tuple[ClutchEvent, ...]
    matches: tuple[EventMatch, ...]
    unmatched: tuple[ClutchEvent, ...]

    @property
    def max_event_time_error(self) -> float:
        """Largest ``|time_error|`` over the matches [s]; ``inf`` if one is unmatched."""
        errs = [abs(m.time_error) if m.time_error is not None else math.inf for m in self.matches]
        return max(errs, default=0.0)

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-ready dict."""
        return {
            "reference": self.reference,
            "dt": self.dt,
            "event_window": self.event_window,
            "joints": [j.to_dict() for j in self.joints],
            "reference_events": [e.to_dict() for e in self.reference_events],
            "matches": [m.to_dict() for m in self.matches],
            "unmatched": [e.to_dict() for e in self.unmatched],
            "max_event_time_error": self.max_event_time_error,
        }


# ---------------------------------------------------------------------------------- inputs
def engagement(t: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Return the engagement signals ``(u1, u2, u3)`` at times ``t`` [s], shape ``(..., 3)``."""
    t = np.asarray(t, dtype=np.float64)
    u1 = np.sin(2.0 * math.pi * U1_FREQ * t + U1_PHASE)
    u2 = (t >= T2_STEP).astype(np.float64)
    u3 = (t >= T3_STEP).astype(np.float64)
    return np.stack([u1, u2, u3], axis=-1)


def _mean_sin(omega: float, phase: float, t0: float, t1: float) -> float:
    """Mean of ``sin(omega·t + phase)`` over ``[t0, t1]``."""
    return (math.cos(omega * t0 + phase) - math.cos(omega * t1 + phase)) / (omega * (t1 - t0))


def _mean_pos_sin(omega: float, phase: float, t0: float, t1: float) -> float:
    """Mean of ``max(0, sin(omega·t + phase))`` over ``[t0, t1]`` (``t1 - t0`` < half a period)."""
    a0, a1 = omega * t0 + phase, omega * t1 + phase
    s0, s1 = math.sin(a0), math.sin(a1)
    if s0 >= 0.0 and s1 >= 0.0:
        return max(0.0, _mean_sin(omega, phase, t0, t1))
    if s0 <= 0.0 and s1 <= 0.0:
        return 0.0
    # one zero crossing inside: integrate the positive part only
    tz = (math.pi * math.ceil(a0 / math.pi) - phase) / omega
    lo, hi = (t0, tz) if s0 > 0.0 else (tz, t1)
    return (math.cos(omega * lo + phase) - math.cos(omega * hi + phase)) / (omega * (t1 - t0))


def raise_on_warning(data: mujoco.MjData, where: str) -> None:
    """Raise :class:`SimulationError` if MuJoCo counted any warning in ``data``.

    MuJoCo resets an unstable simulation and only warns; a warned run is never a result.
    (The same check as the HMT loop's, :func:`hmt_mj.sim.loop.check_warnings`.)
    """
    try:
        check_warnings(data)
    except SimulationError as exc:
        raise SimulationError(f"{where}: {exc}") from None


# ---------------------------------------------------------------------------------- model
def build_model(dt: float) -> mujoco.MjModel:
    """Compile the CoupledClutches rig with its three clutches at timestep ``dt`` [s]."""
    spec = mujoco.MjSpec.from_file(mjcf_path("coupled_clutches.xml"))
    spec.option.timestep = dt
    for k, name in enumerate(CLUTCH_NAMES):
        add_clutch(spec, name, JOINT_NAMES[k], JOINT_NAMES[k + 1], ratio=1.0, timestep=dt)
    return spec.compile()


def run_coupled_clutches(
    dt: float = 1e-5, *, stop_time: float = STOP_TIME
) -> CoupledClutchesResult:
    """Simulate the CoupledClutches example.

    Parameters
    ----------
    dt
        Timestep [s]; 1 ms must be an integer multiple of it (so 0.4, 0.8, 0.9 s and the
        reference grid are step instants).
    stop_time
        End time [s], a multiple of ``dt``.

    Returns
    -------
    CoupledClutchesResult
        Speeds at every step instant and the lock/unlock events.

    Raises
    ------
    InputError
        If ``dt`` or ``stop_time`` is not on the required grid.
    SimulationError
        If MuJoCo warns (it silently resets unstable runs) or the time drifts.
    """
    dt = float(dt)
    if not (0.0 < dt <= 1e-3) or abs(1e-3 / dt - round(1e-3 / dt)) > 1e-6:
        raise InputError(f"run_coupled_clutches: dt: 1 ms must be a multiple of dt, got {dt}")
    nsteps = round(stop_time / dt)
    if nsteps < 1 or abs(nsteps * dt - stop_time) > 1e-9:
        raise InputError(f"run_coupled_clutches: stop_time: not a multiple of dt, got {stop_time}")
    k2, k3 = round(T2_STEP / dt), round(T3_STEP / dt)

    model = build_model(dt)
    data = mujoco.MjData(model)
    jdof = [int(model.jnt_dofadr[model.joint(j).id]) for j in JOINT_NAMES]
    data.qvel[jdof[0]] = W1_START
    mujoco.mj_forward(model, data)
    bank = ClutchBank(model, data, CLUTCH_NAMES, peak=PEAK)

    w_tau = 2.0 * math.pi * TAU_FREQ
    w_u1 = 2.0 * math.pi * U1_FREQ
    speed = np.empty((nsteps + 1, 4))
    speed[0] = data.qvel[jdof]
    ctrl = data.ctrl
    qvel = data.qvel
    events: list[ClutchEvent] = []
    n_cl = len(CLUTCH_NAMES)
    slip_hist = [[0.0, 0.0] for _ in range(n_cl)]  # slip at t_{k-1}, t_k [rad/s]
    margin_hist = [[0.0, 0.0] for _ in range(n_cl)]  # capacity - |torque|, last two steps [N·m]
    locked_prev = [False] * n_cl
    creep = 0.0
    caps = [0.0] * n_cl

    wall0 = time.perf_counter()
    for k in range(nsteps):
        t0 = k * dt
        t1 = t0 + dt
        caps[0] = SLIDING_TORQUE * _mean_pos_sin(w_u1, U1_PHASE, t0, t1)
        caps[1] = SLIDING_TORQUE if k >= k2 else 0.0
        caps[2] = SLIDING_TORQUE if k >= k3 else 0.0
        ctrl[0] = TAU_AMPLITUDE * _mean_sin(w_tau, 0.0, t0, t1)
        bank.set_capacity(caps)
        cap_used = bank.capacity.tolist()
        if k == 0:
            locked_prev = bank.locked.tolist()
            for i in range(n_cl):
                slip_hist[i] = [bank.state(i)[0]] * 2
        mujoco.mj_step(model, data)
        bank.observe()
        speed[k + 1] = qvel[jdof]
        for i in range(n_cl):
            s, f, lk = bank.state(i)
            sh, mh = slip_hist[i], margin_hist[i]
            if lk != locked_prev[i]:
                if lk:
                    # the slip reached zero inside this step: extrapolate the slip line of the
                    # previous step to its zero crossing
                    s1, s0 = sh[1], sh[0]
                    theta = s1 / (s0 - s1) if s0 != s1 else 1.0
                    tev = t0 + min(max(theta, 0.0), 1.0) * dt
                    events.append(ClutchEvent(time=tev, clutch=i + 1, kind="lock"))
                else:
                    # break-away: the holding margin (capacity - |torque|, a step mean, so
                    # sampled at step midpoints) reached zero; extrapolate the last two margins
                    m0, m1 = mh
                    tmid = t0 - 0.5 * dt
                    theta = m1 / (m0 - m1) if m0 > m1 else 1.0
                    tev = tmid + min(max(theta, 0.0), 1.5) * dt
                    events.append(ClutchEvent(time=tev, clutch=i + 1, kind="unlock"))
                locked_prev[i] = lk
            elif lk:
                creep = max(creep, abs(s))
            sh[0], sh[1] = sh[1], s
            mh[0], mh[1] = mh[1], cap_used[i] - abs(f)
    wall = time.perf_counter() - wall0

    raise_on_warning(data, "run_coupled_clutches")
    if abs(data.time - nsteps * dt) > 1e-6 * dt * nsteps + 1e-12:
        raise SimulationError(
            f"run_coupled_clutches: data.time = {data.time} s after {nsteps} steps of {dt} s "
            "(MuJoCo reset the simulation?)"
        )
    if not np.all(np.isfinite(speed)):
        raise SimulationError("run_coupled_clutches: non-finite speeds")
    return CoupledClutchesResult(
        dt=dt,
        time=np.arange(nsteps + 1) * dt,
        speed=speed,
        events=tuple(events),
        steps=nsteps,
        wall_time=wall,
        max_locked_creep=creep,
    )


# ---------------------------------------------------------------------------------- reference
def read_reference_csv(
    csv_path: str | PathLike[str],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Read a CoupledClutches reference CSV (SystemModeler or MapleSim layout).

    Duplicated event rows (same time stamp) are kept once (the first copy): the speeds are
    continuous, so both copies carry the same values.

    Parameters
    ----------
    csv_path
        The CSV file: a header row, then time [s] and J1..J4 speeds [rad/s].

    Returns
    -------
    time, speed
        ``(n,)`` strictly increasing times [s] and ``(n, 4)`` speeds [rad/s].

    Raises
    ------
    InputError
        If the file cannot be read or has the wrong shape.
    """
    try:
        raw = np.loadtxt(csv_path, delimiter=",", skiprows=1, dtype=np.float64, ndmin=2)
    except (OSError, ValueError) as exc:
        raise InputError(f"{csv_path}: cannot read reference CSV: {exc}") from exc
    if raw.shape[1] != 5 or raw.shape[0] < 2:
        raise InputError(f"{csv_path}: need 5 columns (time, J1..J4), got shape {raw.shape}")
    t = raw[:, 0]
    if np.any(np.diff(t) < 0.0):
        raise InputError(f"{csv_path}: time column decreases")
    keep = np.concatenate([[True], np.diff(t) > 0.0])
    return t[keep].copy(), raw[keep, 1:].copy()


def detect_reference_events(
    time_s: npt.ArrayLike, speed: npt.ArrayLike, *, lock_tol: float = 1e-8
) -> tuple[ClutchEvent, ...]:
    """Find the lock/unlock events in a reference trajectory.

    Clutch k is stuck at a row when it is engaged (``u_k > 0`` at that time) and
    ``|w_{k+1} - w_k| ≤ lock_tol``. A lock is the first row of a stuck run, an unlock the last
    row of one (the references write a row exactly at each event).

    Parameters
    ----------
    time_s
        Times [s], increasing.
    speed
        Speeds [rad/s], shape ``(n, 4)``.
    lock_tol
        Slip speed [rad/s] at or below which a clutch counts as stuck (the references hold
        stuck inertias ~1e-10 rad/s apart).
    """
    t = np.asarray(time_s, dtype=np.float64)
    w = np.asarray(speed, dtype=np.float64)
    u = engagement(t)
    events: list[ClutchEvent] = []
    for k in range(3):
        stuck = (u[:, k] > 0.0) & (np.abs(w[:, k + 1] - w[:, k]) <= lock_tol)
        change = np.flatnonzero(np.diff(stuck.astype(np.int8)))
        for i in change:
            if stuck[i + 1]:
                events.append(ClutchEvent(time=float(t[i + 1]), clutch=k + 1, kind="lock"))
            else:
                events.append(ClutchEvent(time=float(t[i]), clutch=k + 1, kind="unlock"))
    events.sort(key=lambda e: e.time)
    return tuple(events)


def compare_with_reference(
    result: CoupledClutchesResult,
    csv_path: str | PathLike[str],
    *,
    event_window: float = EVENT_WINDOW,
) -> PeerComparison:
    """Compare a simulation with a reference CSV at the reference's time points.

    The simulated speeds are interpolated linearly (between step instants) at the reference
    times. Events are matched one-to-one by clutch and kind, nearest in time.

    Parameters
    ----------
    result
        From :func:`run_coupled_clutches`.
    csv_path
        Reference CSV (e.g. ``SystemModeler-5.0_ref.csv``).
    event_window
        Half-width [s] of the window around each reference lock/unlock event left out of
        ``max_outside_events``.

    Returns
    -------
    PeerComparison
        Errors per inertia and the event matching.
    """
    t_ref, w_ref = read_reference_csv(csv_path)
    if t_ref[-1] > result.time[-1] + 1e-12:
        raise InputError(
            f"{csv_path}: reference ends at {t_ref[-1]} s, the simulation at {result.time[-1]} s"
        )
    ref_events = detect_reference_events(t_ref, w_ref)
    near = np.zeros(t_ref.shape, dtype=bool)
    for e in ref_events:
        near |= np.abs(t_ref - e.time) <= event_window
    joints = []
    for k, name in enumerate(JOINT_NAMES):
        w_sim = np.interp(t_ref, result.time, result.speed[:, k])
        err = np.abs(w_sim - w_ref[:, k])
        i_max = int(np.argmax(err))
        joints.append(
            JointError(
                joint=name,
                max_outside_events=float(err[~near].max()),
                max_error=float(err[i_max]),
                time_of_max=float(t_ref[i_max]),
                rms_error=float(np.sqrt(np.mean(err**2))),
            )
        )
    unused = list(result.events)
    matches = []
    for ref in ref_events:
        cands = [e for e in unused if e.clutch == ref.clutch and e.kind == ref.kind]
        if cands:
            best = min(cands, key=lambda e: abs(e.time - ref.time))
            unused.remove(best)
            matches.append(EventMatch(reference=ref, found=best, time_error=best.time - ref.time))
        else:
            matches.append(EventMatch(reference=ref, found=None, time_error=None))
    return PeerComparison(
        reference=str(csv_path),
        dt=result.dt,
        event_window=event_window,
        joints=tuple(joints),
        reference_events=ref_events,
        matches=tuple(matches),
        unmatched=tuple(unused),
    )
