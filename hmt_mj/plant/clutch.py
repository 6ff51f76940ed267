"""The friction clutch element used everywhere in hmt-mj.

A clutch couples two joints ``a`` and ``b`` through a fixed tendon

    L = q_a - ratio * q_b            (slip speed s = dL/dt = w_a - ratio * w_b)

whose ``tendon_frictionloss`` is set at run time to the clutch's torque capacity. MuJoCo's
friction-loss constraint then behaves as a dry-friction clutch: while slipping it transmits
exactly the capacity, opposing the slip; while locked it transmits whatever torque keeps the slip
at zero, up to the capacity. ``ratio`` is a gear ratio, so a clutch can connect a shaft to a loose
gear sitting on another shaft (e.g. a range clutch whose loose gear turns at ``ratio`` times the
shaft speed).

Sign convention: the clutch torque ``T`` reported by :class:`ClutchBank` is the friction force of
the tendon, i.e. the torque the clutch applies to joint ``a`` [N·m]; joint ``b`` receives
``-ratio * T``. ``T`` always opposes the slip while slipping (``T * s < 0``). This is the Modelica
``Clutch`` convention (``+tau`` on flange_a, ``-tau`` on flange_b) for ``ratio = 1``.

Solver settings (deliberate, see MUJOCO_NOTES): ``solreffriction = (2*dt, 1)`` (the smallest time
constant MuJoCo accepts) and ``solimpfriction = (0.9999, 0.9999, 0.001, 0.5, 2)``. With the default
``solreffriction`` a locked clutch creeps at ~0.5 rad/s; with these the creep measured in
tests/unit/test_clutch.py is 4e-7 rad/s at dt = 1e-3 and 4e-8 rad/s at dt = 1e-4 (it scales with
dt and with the torque carried), and the locked torque equals the required one to 1e-12 N·m.
The settings depend on the timestep, so add the clutches *after* setting
``spec.option.timestep`` (or pass ``timestep=``); :class:`ClutchBank` refuses a model whose
clutch time constant is larger than 2·dt.

Break-away (static > sliding friction): :class:`ClutchBank` optionally keeps a lock state per
clutch and writes ``peak * capacity`` while locked and ``capacity`` while slipping, which is the
Modelica ``Clutch`` with ``peak``: a locked clutch holds up to ``peak`` times its sliding torque,
and once it breaks away it transmits the sliding torque.

Typical loop (one :meth:`ClutchBank.set_capacity` per ``mj_step``)::

    spec = mujoco.MjSpec.from_file(...)
    spec.option.timestep = 1e-4
    add_clutch(spec, "CL1", "shaft_in", "gear_1", ratio=1.0)
    model = spec.compile()
    data = mujoco.MjData(model)
    bank = ClutchBank(model, data, ["CL1"], peak=1.1)
    while ...:
        bank.set_capacity(caps_nm)      # reads the last step, then writes the capacities
        mujoco.mj_step(model, data)
        bank.observe()                  # optional: refresh slip/torque/locked right away

Lock state is inferred once per observation (``data.efc_state`` is not used: it can be stale
with islands on). With ``mj_step(..., nstep=k)`` between calls the bank still works, but it sees
only the last sub-step, so ``peak`` is applied up to ``k`` steps late and the reported torque is
that of the last sub-step. Not tested with MuJoCo's sleeping (``mjENBL_SLEEP``), which is off by
default.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np
import numpy.typing as npt

from hmt_mj.errors import InputError

__all__ = [
    "CLUTCH_TENDON_PREFIX",
    "CLUTCH_SOLIMP_FRICTION",
    "ClutchBank",
    "add_clutch",
    "clutch_tendon_name",
]

CLUTCH_TENDON_PREFIX: str = "clutch_"
"""Name prefix of a clutch's tendon: clutch ``CL1`` is tendon ``clutch_CL1``."""

CLUTCH_SOLIMP_FRICTION: tuple[float, float, float, float, float] = (0.9999, 0.9999, 0.001, 0.5, 2.0)
"""``solimpfriction`` of every clutch tendon (dmin, dmax, width [rad], midpoint, power)."""

CLUTCH_SOLREF_DAMPRATIO: float = 1.0
"""Damping ratio of ``solreffriction``; the time constant is ``2 * timestep`` [s]."""

_FRICTION_TENDON = int(mujoco.mjtConstraint.mjCNSTR_FRICTION_TENDON)


def clutch_tendon_name(name: str) -> str:
    """Return the tendon name of clutch ``name`` (``"clutch_" + name``)."""
    return CLUTCH_TENDON_PREFIX + name


def add_clutch(
    spec: mujoco.MjSpec,
    name: str,
    joint_a: str,
    joint_b: str,
    ratio: float = 1.0,
    *,
    timestep: float | None = None,
    capacity: float = 0.0,
) -> mujoco.MjsTendon:
    """Add a friction clutch between two joints of a model spec.

    Creates the fixed tendon ``clutch_<name>`` with length ``q_a - ratio * q_b`` [rad], friction
    loss ``capacity`` [N·m] and the clutch's friction solver settings.

    Parameters
    ----------
    spec
        The model spec; modified in place. Both joints must already exist (hinge joints).
    name
        Clutch name, e.g. ``"CL1"``. The tendon is called ``clutch_<name>``.
    joint_a, joint_b
        Names of the two coupled joints.
    ratio
        Gear ratio [-]: the clutch is locked when ``w_a = ratio * w_b``. Non-zero and finite.
    timestep
        Timestep the model will run at [s]; default ``spec.option.timestep``. The friction time
        constant is set to ``2 * timestep``.
    capacity
        Initial torque capacity [N·m] (≥ 0); normally 0, and set at run time by
        :class:`ClutchBank`.

    Returns
    -------
    mujoco.MjsTendon
        The new tendon.

    Raises
    ------
    InputError
        If a name is empty or already used, a joint is missing or not a hinge, or a number is
        out of range.
    """
    if not isinstance(name, str) or not name:
        raise InputError(f"add_clutch: name: must be a non-empty string, got {name!r}")
    tname = clutch_tendon_name(name)
    if spec.tendon(tname) is not None:
        raise InputError(f"add_clutch({name!r}): tendon {tname!r} already exists")
    if joint_a == joint_b:
        raise InputError(f"add_clutch({name!r}): joint_a and joint_b are both {joint_a!r}")
    for arg, jname in (("joint_a", joint_a), ("joint_b", joint_b)):
        joint = spec.joint(jname)
        if joint is None:
            raise InputError(f"add_clutch({name!r}): {arg}: no joint named {jname!r}")
        if joint.type != mujoco.mjtJoint.mjJNT_HINGE:
            raise InputError(f"add_clutch({name!r}): {arg}: joint {jname!r} is not a hinge")
    ratio = float(ratio)
    if not math.isfinite(ratio) or ratio == 0.0:
        raise InputError(f"add_clutch({name!r}): ratio: must be finite and non-zero, got {ratio}")
    dt = float(spec.option.timestep if timestep is None else timestep)
    if not math.isfinite(dt) or dt <= 0.0:
        raise InputError(f"add_clutch({name!r}): timestep: must be > 0 s, got {dt}")
    capacity = float(capacity)
    if not math.isfinite(capacity) or capacity < 0.0:
        raise InputError(f"add_clutch({name!r}): capacity: must be ≥ 0 N·m, got {capacity}")

    tendon = spec.add_tendon(
        name=tname,
        frictionloss=capacity,
        solref_friction=[2.0 * dt, CLUTCH_SOLREF_DAMPRATIO],
        solimp_friction=list(CLUTCH_SOLIMP_FRICTION),
    )
    tendon.wrap_joint(joint_a, 1.0)
    tendon.wrap_joint(joint_b, -ratio)
    return tendon


class ClutchBank:
    """Run-time access to a set of clutches of one compiled model and its data.

    Sets every clutch's capacity each step (with an optional static/kinetic break-away factor)
    and reads back slip speed, transmitted torque and lock state. ``model.tendon_frictionloss``
    is a *model* parameter, so one bank drives one ``(model, data)`` pair.

    Lock detection (``data.efc_state`` can be stale with islands on, so it is not used). After a
    step, with ``s`` the slip speed, ``T`` the friction force of the step and ``C`` the capacity
    that was in effect:

    * a slipping clutch locks when its friction row was *not* saturated
      (``|T| < (1 - sat_rtol) * C``: the constraint held the slip) or when its slip changed sign
      during the step (it went through zero while engaged, as in Modelica);
    * a locked clutch breaks away when its row was saturated (``|T| ≥ (1 - sat_rtol) * C``) and
      ``|s|`` grew during the step;
    * a clutch with ``C = 0`` is free (never locked).

    At the first :meth:`set_capacity` (or after :meth:`reset`) a clutch whose ``|s|`` is at most
    ``init_lock_speed`` starts locked, like Modelica's initialisation of a stuck clutch.

    Parameters
    ----------
    model, data
        The compiled model and its data.
    names
        Clutch names (as given to :func:`add_clutch`).
    peak
        Static/sliding friction ratio [-], ≥ 1, one value or one per clutch. 1 (default) means no
        break-away effect; then the lock state is only reported.
    sat_rtol
        Relative tolerance [-] for "friction row saturated".
    init_lock_speed
        Slip speed [rad/s] at or below which a clutch starts locked.

    Raises
    ------
    InputError
        If a clutch is missing, its tendon is not a two-joint fixed tendon, its friction time
        constant exceeds ``2 * model.opt.timestep``, or a parameter is out of range.

    Notes
    -----
    The arrays returned by the properties are the bank's own read-only buffers, refreshed in
    place by :meth:`observe`/:meth:`set_capacity`; copy them to keep a history.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        names: Sequence[str],
        *,
        peak: float | Sequence[float] = 1.0,
        sat_rtol: float = 1e-6,
        init_lock_speed: float = 1e-6,
    ) -> None:
        if isinstance(names, str):
            raise InputError(f"ClutchBank: names: must be a sequence of names, got {names!r}")
        names = tuple(names)
        if not names:
            raise InputError("ClutchBank: names: empty")
        if len(set(names)) != len(names):
            raise InputError(f"ClutchBank: names: duplicates in {names!r}")
        n = len(names)
        tid = np.empty(n, dtype=np.int64)
        dof = np.empty((2, n), dtype=np.int64)
        coef = np.empty((2, n), dtype=np.float64)
        dt = float(model.opt.timestep)
        for i, cname in enumerate(names):
            tname = clutch_tendon_name(cname)
            t = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, tname)
            if t < 0:
                raise InputError(f"ClutchBank: clutch {cname!r}: no tendon named {tname!r}")
            adr, num = int(model.tendon_adr[t]), int(model.tendon_num[t])
            if num != 2 or any(
                model.wrap_type[adr + k] != mujoco.mjtWrap.mjWRAP_JOINT for k in range(2)
            ):
                raise InputError(
                    f"ClutchBank: clutch {cname!r}: tendon {tname!r} is not a fixed tendon "
                    "of two joints"
                )
            for k in range(2):
                jnt = int(model.wrap_objid[adr + k])
                dof[k, i] = int(model.jnt_dofadr[jnt])
                coef[k, i] = float(model.wrap_prm[adr + k])
            tc = float(model.tendon_solref_fri[t, 0])
            if tc > 2.0 * dt * (1.0 + 1e-9):
                raise InputError(
                    f"ClutchBank: clutch {cname!r}: solreffriction time constant {tc:g} s is "
                    f"larger than 2*timestep = {2 * dt:g} s; add the clutch after setting the "
                    "timestep (add_clutch(..., timestep=dt))"
                )
            tid[i] = t
        peak_arr = np.broadcast_to(np.asarray(peak, dtype=np.float64), (n,)).copy()
        if not np.all(np.isfinite(peak_arr)) or np.any(peak_arr < 1.0):
            raise InputError(f"ClutchBank: peak: must be finite and ≥ 1, got {peak!r}")
        if not (0.0 <= sat_rtol < 0.1):
            raise InputError(f"ClutchBank: sat_rtol: must be in [0, 0.1), got {sat_rtol}")
        if not init_lock_speed >= 0.0:
            raise InputError(f"ClutchBank: init_lock_speed: must be ≥ 0, got {init_lock_speed}")

        self._model = model
        self._data = data
        self._names = names
        self._n = n
        # Plain Python lists/floats: at n ≤ ~8 they are several times cheaper per call than
        # small numpy operations (each of which costs ~0.5-1 µs).
        self._tid: list[int] = [int(x) for x in tid]
        self._row_of_tendon: dict[int, int] = {int(t): i for i, t in enumerate(tid)}
        self._dof_a: list[int] = [int(x) for x in dof[0]]
        self._dof_b: list[int] = [int(x) for x in dof[1]]
        self._coef_a: list[float] = [float(x) for x in coef[0]]
        self._coef_b: list[float] = [float(x) for x in coef[1]]
        self._peak: list[float] = [float(x) for x in peak_arr]
        self._sat = 1.0 - float(sat_rtol)
        self._init_lock_speed = float(init_lock_speed)
        # View into model memory; stays valid for the model's lifetime.
        self._frictionloss = model.tendon_frictionloss
        self._qvel = data.qvel
        self._slip: list[float] = [0.0] * n
        self._torque: list[float] = [0.0] * n
        self._locked: list[bool] = [False] * n
        self._cap: list[float] = [0.0] * n  # sliding capacity last requested [N·m]
        self._cap_eff: list[float] = [0.0] * n  # capacity written to the model [N·m]
        self._t_obs: float | None = None

    # ------------------------------------------------------------------ properties
    @property
    def names(self) -> tuple[str, ...]:
        """Clutch names, in the order of every per-clutch array."""
        return self._names

    @property
    def tendon_ids(self) -> npt.NDArray[np.int64]:
        """Tendon id of each clutch."""
        return np.array(self._tid, dtype=np.int64)

    @property
    def slip_speed(self) -> npt.NDArray[np.float64]:
        """Slip speed ``w_a - ratio * w_b`` [rad/s] at the last observation (a new array)."""
        return np.array(self._slip)

    @property
    def torque(self) -> npt.NDArray[np.float64]:
        """Clutch torque on joint ``a`` during the last step [N·m] (a new array).

        Joint ``b`` receives ``-ratio * torque``. 0 for a free clutch.
        """
        return np.array(self._torque)

    @property
    def locked(self) -> npt.NDArray[np.bool_]:
        """Lock state after the last observation; ``False`` when free or slipping (a new array)."""
        return np.array(self._locked, dtype=bool)

    @property
    def capacity(self) -> npt.NDArray[np.float64]:
        """Capacity written to the model for the next step [N·m] (``peak``·sliding if locked)."""
        return np.array(self._cap_eff)

    def state(self, i: int) -> tuple[float, float, bool]:
        """Return ``(slip speed [rad/s], torque [N·m], locked)`` of clutch ``i`` as plain values.

        The cheapest way to read one clutch inside a control loop.
        """
        return self._slip[i], self._torque[i], self._locked[i]

    # ------------------------------------------------------------------ run time
    def reset(self) -> None:
        """Forget the lock history; the next :meth:`set_capacity` re-initialises from the state.

        Call after changing ``data.qvel``/``data.time`` by hand (e.g. after ``mj_resetData``).
        """
        self._t_obs = None

    def _read_slip(self) -> list[float]:
        qv = self._qvel.tolist()
        return [
            ca * qv[ia] + cb * qv[ib]
            for ca, ia, cb, ib in zip(
                self._coef_a, self._dof_a, self._coef_b, self._dof_b, strict=True
            )
        ]

    def _read_torque(self) -> None:
        d = self._data
        torque = self._torque
        for i in range(self._n):
            torque[i] = 0.0
        nf = d.nf
        if nf:
            ne = d.ne
            typ = d.efc_type[ne : ne + nf].tolist()
            ids = d.efc_id[ne : ne + nf].tolist()
            force = d.efc_force[ne : ne + nf].tolist()
            rows = self._row_of_tendon
            for ty, oid, f in zip(typ, ids, force, strict=True):
                if ty == _FRICTION_TENDON:
                    i = rows.get(oid)
                    if i is not None:
                        torque[i] = f

    def _initialise(self) -> None:
        self._slip = self._read_slip()
        lim = self._init_lock_speed
        self._locked = [abs(s) <= lim for s in self._slip]
        self._torque = [0.0] * self._n
        self._t_obs = float(self._data.time)

    def observe(self) -> None:
        """Read slip, torque and lock state from the step just taken.

        Does nothing if ``data.time`` has not advanced since the last observation, so it is
        safe to call it more than once per step; :meth:`set_capacity` calls it itself. If
        ``data.time`` went backwards (a reset), the bank re-initialises as after :meth:`reset`.
        """
        t = self._data.time
        t_obs = self._t_obs
        if t_obs is None or t < t_obs:
            self._initialise()
            return
        if t == t_obs:
            return
        self._t_obs = t
        prev = self._slip
        slip = self._read_slip()
        self._slip = slip
        self._read_torque()
        sat = self._sat
        locked = self._locked
        for i, (s, sp, f, c) in enumerate(
            zip(slip, prev, self._torque, self._cap_eff, strict=True)
        ):
            if c <= 0.0:
                locked[i] = False
            elif locked[i]:
                # break-away: friction saturated and the slip grew
                if abs(f) >= sat * c and abs(s) > abs(sp):
                    locked[i] = False
            elif abs(f) < sat * c or s * sp < 0.0:
                # the constraint held the slip, or the slip went through zero while engaged
                locked[i] = True

    def set_capacity(self, caps_nm: npt.ArrayLike) -> None:
        """Observe the last step, then set every clutch's sliding torque capacity.

        Parameters
        ----------
        caps_nm
            Sliding (kinetic) torque capacity per clutch [N·m], in the order of :attr:`names`
            (a sequence or 1-D array). A value ≤ 0 means the clutch is free (disengaged). While a
            clutch is locked, the capacity written to MuJoCo is ``peak * caps_nm``.

        Raises
        ------
        InputError
            If a capacity is not finite or the number of values is wrong.
        """
        self.observe()
        caps = caps_nm.tolist() if isinstance(caps_nm, np.ndarray) else caps_nm
        n = self._n
        if len(caps) != n:
            raise InputError(f"ClutchBank.set_capacity: caps_nm: need {n} values, got {len(caps)}")
        fl = self._frictionloss
        cap, eff, locked, peak = self._cap, self._cap_eff, self._locked, self._peak
        for i, (c, t) in enumerate(zip(caps, self._tid, strict=True)):
            c = float(c)
            if not math.isfinite(c):
                raise InputError(
                    f"ClutchBank.set_capacity: caps_nm[{i}] ({self._names[i]}): not finite: {c}"
                )
            if c <= 0.0:
                c = 0.0
                locked[i] = False  # a free clutch is never stuck
            cap[i] = c
            e = c * peak[i] if locked[i] else c
            eff[i] = e
            fl[t] = e


class FastClutches:
    """Lean run-time access to a model's clutches for a loop that steps many at once.

    Capacities are written as one slice of ``tendon_frictionloss`` and the transmitted torques
    read from the friction rows of ``efc_force`` (MuJoCo creates a row only for a clutch with
    a capacity, so the rows are matched by ``efc_id``). No break-away factor (``peak`` = 1);
    use :class:`ClutchBank` for that. A disengaged clutch has no row, which keeps the solver
    cheaper than a floor capacity would (measured: +1.7 µs per step for four floor rows).

    Parameters
    ----------
    model, data
        The compiled model and its data.
    names
        Clutch names; their tendons must have consecutive ids in this order.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData,
                 names: Sequence[str]) -> None:
        tids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, clutch_tendon_name(n))
                for n in names]
        if min(tids) < 0 or tids != list(range(tids[0], tids[0] + len(tids))):
            raise InputError(f"FastClutches: clutch tendons {names} must exist with "
                             f"consecutive ids, got {tids}")
        self._data = data
        self._n = len(tids)
        self._t0 = tids[0]
        self._fl = model.tendon_frictionloss[tids[0]:tids[0] + len(tids)]
        self._flv = memoryview(self._fl)  # item writes from plain floats, no numpy conversion
        self._ten_vel = memoryview(data.ten_velocity)
        # friction rows come after the equality rows: first one per joint with a friction loss
        # (the mechanical losses of hmt_mj.plant.losses, which always keep one), then one per tendon
        # with a friction loss in tendon order. Other friction-loss tendons must come after
        # the clutches' so that the clutch rows start right after the joints' rows.
        self._dof_rows = int(np.count_nonzero(model.dof_frictionloss > 0.0))
        other = [i for i in np.flatnonzero(model.tendon_frictionloss > 0.0).tolist()
                 if i not in tids]
        if any(i < tids[0] for i in other):
            raise InputError("FastClutches: a tendon with a friction loss comes before the "
                             "clutches' tendons")
        self._other_rows = len(other)
        self._engaged: list[int] = []
        self.torque: list[float] = [0.0] * self._n
        """Clutch torques (on joint a) of the last step read, N·m."""

    def write(self, caps_nm: Sequence[float]) -> None:
        """Write every clutch's capacity, N·m (0 or less: disengaged)."""
        fl = self._flv
        eng = []
        for j, c in enumerate(caps_nm):
            fl[j] = c
            if c > 0.0:
                eng.append(j)
        self._engaged = eng

    def read(self) -> list[float]:
        """Read the clutch torques of the step just taken into :attr:`torque` (a new list).

        The friction rows follow the equality rows and the joints' loss rows, one per engaged
        clutch in tendon order.
        """
        out = [0.0] * self._n
        eng = self._engaged
        if eng:
            d = self._data
            k = d.ne + self._dof_rows
            f = d.efc_force.tolist()  # the whole (short) row list: cheaper than a slice
            for j in eng:
                out[j] = f[k]
                k += 1
        self.torque = out
        return out

    def check_rows(self) -> None:
        """Check that the friction rows are the engaged clutches'.

        Cheap enough to call now and then, too dear for every step.

        Raises
        ------
        InputError
            If they are not.
        """
        d = self._data
        ne, eng = d.ne + self._dof_rows, self._engaged
        ids = d.efc_id[ne:ne + len(eng)].tolist()
        if d.nf != self._dof_rows + len(eng) + self._other_rows or ids != [
                self._t0 + j for j in eng] or (
                eng and not np.all(d.efc_type[ne:ne + len(eng)] == _FRICTION_TENDON)):
            raise InputError(f"FastClutches: friction rows {ids} are not the engaged clutches "
                             f"{eng}")

    def state(self, i: int) -> tuple[float, float, bool]:
        """``(slip speed [rad/s], torque [N·m], locked)`` of clutch ``i``, as plain values.

        The slip is the tendon velocity of the last step; "locked" means the friction row was
        not saturated.
        """
        slip = self._ten_vel[self._t0 + i]
        f = self.torque[i]
        cap = self._flv[i]
        return slip, f, cap > 0.0 and abs(f) < (1.0 - 1e-6) * cap
