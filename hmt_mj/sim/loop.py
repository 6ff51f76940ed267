"""The simulation loop: MuJoCo steps the drivetrain, Python runs the plant and the controller.

Per plant period (``SimParams.plant_dt_s``, 1 ms):

1. every ``controller.period_s`` the controller reads an :class:`~hmt_mj.interface.Observation`
   and returns a :class:`~hmt_mj.interface.Command`;
2. the swash plate advances (valve command → hysteresis → servo) and sets the HSU stroke;
3. the clutch hydraulics advance and set every clutch's torque capacity;
4. the bench's set points are written (input speed to the traction motor, load torque to the
   dynamometer);
5. MuJoCo takes ``plant_dt_s / dt_s`` steps in one ``mj_step(nstep=...)`` call (no Python
   inside);
6. one row of signals is recorded.

A run that MuJoCo reset (its time no longer advancing as expected) or that raised any MuJoCo
warning raises :class:`~hmt_mj.errors.SimulationError`: it is never returned as a result.
"""

from __future__ import annotations

import contextlib
import functools
import gc
import math
import struct
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from itertools import chain
from typing import Any

import mujoco
import numpy as np

from hmt_mj.errors import InputError, SimulationError
from hmt_mj.interface import CLUTCH_NAMES, Command, Controller, Observation
from hmt_mj.physics.kinematics import shaft_speeds
from hmt_mj.physics.topology import CLUTCHES, SHAFTS, SIGNAL_NAME, clutch_ratio
from hmt_mj.plant.clutch import FastClutches
from hmt_mj.plant.effects import Effect, from_params
from hmt_mj.plant.hydraulics import ClutchHydraulics
from hmt_mj.plant.losses import LOSS_NAMES, MechanicalLosses, loss_signals
from hmt_mj.plant.model import HmtModel, HsuCoupling, speeds_to_qvel
from hmt_mj.plant.swash import PrescribedStroke, SwashPlate
from hmt_mj.sim.result import RunResult

Profile = float | Callable[[np.ndarray], np.ndarray] | np.ndarray
"""A bench set point: a constant, a function of the time array, or an array on the plant grid."""


@dataclass(frozen=True, kw_only=True)
class InitialState:
    """The rig's state at t = 0.

    Parameters
    ----------
    range
        Engaged range clutch 1–4, or 0 for none.
    direction
        +1 forward (FOR engaged), -1 reverse (REV), 0 neutral.
    istroke
        Stroke, dimensionless.
    u_stroke
        The valve command that holds the plate at ``istroke`` (a measured run's first
        command), or ``None``: the plate's memory is then that of a monotone approach from 0
        (:class:`hmt_mj.plant.swash.SwashPlate`).
    """

    range: int = 0
    direction: int = 1
    istroke: float = 0.0
    u_stroke: float | None = None

    def __post_init__(self) -> None:
        if self.range not in (0, 1, 2, 3, 4):
            raise InputError(f"initial.range: must be 0-4, got {self.range!r}")
        if self.direction not in (-1, 0, 1):
            raise InputError(f"initial.direction: must be +1, -1 or 0, got {self.direction!r}")
        if not -1.0 <= self.istroke <= 1.0:
            raise InputError(f"initial.istroke: must be in [-1, 1], got {self.istroke!r}")

    def engaged(self) -> list[int]:
        """Valve states (0/1) of CL1–CL4, FOR, REV in this state."""
        v = [0] * len(CLUTCHES)
        if self.range:
            v[self.range - 1] = 1
        if self.direction == 1:
            v[4] = 1
        elif self.direction == -1:
            v[5] = 1
        return v


def check_warnings(data: mujoco.MjData) -> None:
    """Raise :class:`SimulationError` if MuJoCo raised any warning (it resets silently)."""
    for i in range(len(data.warning)):
        w = data.warning[i]
        if w.number > 0:
            name = mujoco.mjtWarning(i).name
            raise SimulationError(f"MuJoCo warning {name} ({w.number}x, info {w.lastinfo}) "
                                  f"at t = {data.time:.6f} s: the run is not a result")


def _profile(value: Profile, t: np.ndarray, name: str) -> np.ndarray:
    if callable(value):
        out = np.asarray(value(t), dtype=float)
    elif np.ndim(value) == 0:
        out = np.full(t.shape, float(value))  # type: ignore[arg-type]
    else:
        out = np.asarray(value, dtype=float)
    if out.shape != t.shape:
        raise InputError(f"{name}: expected {t.shape[0]} samples on the plant grid, got "
                         f"{out.shape}")
    if not np.all(np.isfinite(out)):
        raise InputError(f"{name}: contains NaN or infinite values")
    return out


def _steady_state(hm: HmtModel, data: mujoco.MjData, hsu: HsuCoupling, init: InitialState,
                  istroke: float, w_in_target: float, tq_load: float,
                  caps: Sequence[float], losses: MechanicalLosses, p_line_pa: float) -> float:
    """Put the rig in steady state: consistent speeds, the static HSU pressure and drive torque.

    Accelerations are affine in the HSU pressure and the input torque, so two unknowns are
    solved from three ``mj_forward`` evaluations so that the input and output accelerate
    neither. With a PI speed loop (``drive.integral_gain_nm_rad`` > 0) the input starts at its
    set point and the integral holds that torque; with a proportional loop alone, at the droop
    that produces it. The mechanical losses (``losses``) are written from each iteration's
    solution, so the next iteration solves with them.

    Returns
    -------
    float
        The speed loop's integral state: the offset of the drive's set point, rad/s, that
        makes its torque at zero speed error.
    """
    m = hm.model
    p = hm.params
    mujoco.mj_resetData(m, data)
    m.tendon_frictionloss[list(hm.ids.clutch_tendon)] = caps
    d_in, d_out = hm.ids.dof["input"], hm.ids.dof["vehicle"]
    dp, tq_in = 0.0, 0.0
    kv = p.drive.speed_gain_nm_s_rad
    droop = p.drive.droops
    # clutch torques for the range- and direction-gear losses: the engaged ones carry the load
    tq_cl = [0.0] * len(CLUTCHES)
    if init.range:
        tq_cl[init.range - 1] = tq_load
    if init.direction:
        tq_cl[4 if init.direction == 1 else 5] = tq_load
    for _ in range(5):
        w_in = w_in_target - tq_in / kv if droop else w_in_target
        slip = p.hsu.leakage_m3_s_pa * dp / p.hsu.disp_motor_m3_rad
        sp = shaft_speeds(p, w_in, istroke, init.range, init.direction, slip)
        data.qvel[:] = speeds_to_qvel(hm, sp)
        data.qvel[hm.ids.leak_dof] = p.hsu.leakage_m3_s_pa * dp * 1e6  # cm³/s
        if init.range == 0 or init.direction == 0:
            break
        data.ctrl[hm.ids.drive] = w_in  # zero speed error: the actuator adds nothing
        data.ctrl[hm.ids.dyno] = tq_load
        acc = []
        for trial_dp, trial_tq in ((0.0, 0.0), (1e6, 0.0), (0.0, 100.0)):
            hsu.set_pressure(data, trial_dp)
            data.qfrc_applied[d_in] = trial_tq
            mujoco.mj_forward(m, data)
            acc.append((data.qacc[d_in], data.qacc[d_out]))
        data.qfrc_applied[d_in] = 0.0
        a0 = np.array(acc[0])
        jac = np.column_stack([(np.array(acc[1]) - a0) / 1e6, (np.array(acc[2]) - a0) / 100.0])
        dp, tq_in = np.linalg.solve(jac, -a0)
        # the losses at this solution, for the next iteration
        hsu.set_pressure(data, float(dp))
        data.qfrc_applied[d_in] = tq_in
        mujoco.mj_forward(m, data)
        data.qfrc_applied[d_in] = 0.0
        losses.locate_rows()
        losses.write(float(dp), istroke, p_line_pa, tq_cl, data.qvel.tolist())
    hsu.set_pressure(data, float(dp))
    integ = 0.0 if droop else float(tq_in) / kv
    data.ctrl[hm.ids.drive] = w_in_target + integ
    return integ


class Plant:
    """What an effect's hooks may read and change during a run (see :mod:`hmt_mj.plant.effects`)."""

    __slots__ = ("hm", "model", "data", "ids", "params", "swash", "hyd", "hsu", "bank")

    def __init__(self, hm: HmtModel, data: mujoco.MjData, swash: SwashPlate,
                 hyd: ClutchHydraulics, hsu: HsuCoupling, bank: FastClutches) -> None:
        self.hm = hm
        self.model = hm.model
        self.data = data
        self.ids = hm.ids
        self.params = hm.params
        self.swash = swash
        self.hyd = hyd
        self.hsu = hsu
        self.bank = bank


def _stack(rows: list[Sequence[float]]) -> np.ndarray:
    """Rows of equal length as a 2-D float array (faster than ``np.array`` of the nested list)."""
    k = len(rows[0]) if rows else 0
    return np.fromiter(chain.from_iterable(rows), float, len(rows) * k).reshape(len(rows), k)


class _Recorder:
    """The run's record: filled period by period, turned into columns once the run is over.

    What changes every period is written every period into preallocated arrays, without float
    objects: the shaft speeds (``qvel``) copied as a memoryview slice, the plant's scalars of
    :attr:`PERIOD` then per clutch pressure and capacity (``per``) and the clutch torques
    (``tq_cl``) packed with a :class:`struct.Struct` (one C call per row: as cheap as
    appending a tuple, and nothing to convert or free after the run). The controller's command
    is appended only when the controller runs (``cmd_rows``: :attr:`COMMAND`, then the valves)
    and the bench's set points are known before the run (``inputs``).
    """

    SCALARS = ("istroke", "u_stroke", "istroke_cmd", "p_hsu_pa", "p_line_pa", "tq_out_nm",
               "tq_in_nm", "tq_load_nm", "w_in_target_rad_s", "ctrl_state", "range",
               "v_target_kmh", "tq_drive_nm")
    PERIOD = ("istroke", "p_hsu_pa", "p_line_pa", "tq_out_nm", "tq_in_nm", "tq_drive_nm")
    COMMAND = ("u_stroke", "istroke_cmd", "ctrl_state", "range")

    def __init__(self, n: int, nv: int, inputs: dict[str, np.ndarray]) -> None:
        nc = len(CLUTCHES)
        self.n = n
        self.inputs = inputs
        self.qvel = np.empty((n, nv))
        self.qvel_flat = memoryview(self.qvel.reshape(-1))
        self.per = np.empty((n, len(self.PERIOD) + 2 * nc))
        self.per_row = struct.Struct(f"{self.per.shape[1]}d")
        """``per_row.pack_into(per_bytes, i * per_row.size, *values)`` writes row ``i``."""
        self.per_bytes = memoryview(self.per).cast("B")
        self.tq_cl = np.empty((n, nc))
        self.tq_row = struct.Struct(f"{nc}d")
        self.tq_bytes = memoryview(self.tq_cl).cast("B")
        self.fl = np.empty((n, len(LOSS_NAMES)))
        """Friction losses in force over each period (:mod:`hmt_mj.plant.losses`), N·m."""
        self.fl_row = struct.Struct(f"{len(LOSS_NAMES)}d")
        self.fl_bytes = memoryview(self.fl).cast("B")
        self.cmd_rows: list[tuple[float, ...]] = []
        self.n_ctrl = 1
        """Plant periods per command row."""

    def stack(self) -> None:
        """Turn the record into the columns of :attr:`scalars` once the run is over.

        The columns: :attr:`SCALARS`, then per clutch pressure, capacity, valve command.
        """
        n, nc = self.n, len(CLUTCHES)
        per = self.per
        cmd = np.repeat(_stack(self.cmd_rows), self.n_ctrl, axis=0)[:n]
        col = {k: per[:, j] for j, k in enumerate(self.PERIOD)}
        col.update({k: cmd[:, j] for j, k in enumerate(self.COMMAND)})
        col.update(self.inputs)
        k, kc = len(self.PERIOD), len(self.COMMAND)
        self.scalars = np.column_stack([col[key] for key in self.SCALARS]
                                       + [per[:, k:k + 2 * nc], cmd[:, kc:kc + nc]])
        self.cmd_rows.clear()

    @property
    def p_cl(self) -> np.ndarray:
        """Piston pressures, Pa."""
        k = len(self.SCALARS)
        return self.scalars[:, k:k + len(CLUTCHES)]

    @property
    def cap(self) -> np.ndarray:
        """Capacities, N·m."""
        k = len(self.SCALARS) + len(CLUTCHES)
        return self.scalars[:, k:k + len(CLUTCHES)]

    @property
    def cmd(self) -> np.ndarray:
        """Valve commands."""
        k = len(self.SCALARS) + 2 * len(CLUTCHES)
        return self.scalars[:, k:k + len(CLUTCHES)]


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """Pause the garbage collector for a run and restore its state however the run ends.

    The loop's row lists only grow; collecting them every few thousand appends costs more than
    the loop. A run that raises (a MuJoCo reset) must not leave the collector off for the rest
    of the process (sweep workers, calibration replays).
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _with_gc_paused(fn: Callable[..., RunResult]) -> Callable[..., RunResult]:
    """Run ``fn`` inside :func:`gc_paused`."""

    @functools.wraps(fn)
    def run(*args: Any, **kwargs: Any) -> RunResult:
        with gc_paused():
            return fn(*args, **kwargs)

    return run


@_with_gc_paused
def simulate(
    hm: HmtModel,
    controller: Controller,
    *,
    duration_s: float,
    initial: InitialState,
    w_in_rad_s: Profile,
    tq_load_nm: Profile,
    v_target_kmh: Profile | None = None,
    istroke: Profile | None = None,
    name: str = "run",
    meta: dict[str, Any] | None = None,
) -> RunResult:
    """Run one simulation and return its signals.

    Parameters
    ----------
    hm
        The compiled model (its ``tendon_frictionloss``, ``wrap_prm`` and spring rest length are
        written during the run: one model per concurrent run).
    controller
        The TCU; its ``period_s`` must be a whole multiple of the plant period.
    duration_s
        Simulated time, s.
    initial
        The state at t = 0 (steady state at the initial set points).
    w_in_rad_s, tq_load_nm
        Bench set points: input speed (traction motor) and load torque (dynamometer).
    v_target_kmh
        Optional target vehicle speed handed to the controller.
    istroke
        Optional prescribed HSU stroke (dimensionless): the plate then follows it
        (:class:`hmt_mj.plant.swash.PrescribedStroke`) and the valve command drives nothing; a
        replay on the measured stroke. Its first value must be ``initial.istroke``.
    name
        Scenario name, stored in the result's metadata.
    meta
        Extra metadata for the result.

    Raises
    ------
    SimulationError
        If MuJoCo warned or reset the simulation.
    """
    p = hm.params
    m = hm.model
    dt = p.sim.dt_s
    plant_dt = p.sim.plant_dt_s
    n_sub = round(plant_dt / dt)
    if n_sub < 1 or abs(n_sub * dt - plant_dt) > 1e-9 * plant_dt:
        raise InputError(f"sim.plant_dt_s: {plant_dt} s is not a whole multiple of sim.dt_s "
                         f"{dt} s")
    n_ctrl = round(controller.period_s / plant_dt)
    if n_ctrl < 1 or abs(n_ctrl * plant_dt - controller.period_s) > 1e-9 * plant_dt:
        raise InputError(f"controller.period_s: {controller.period_s} s is not a whole multiple "
                         f"of the plant period {plant_dt} s")
    if not duration_s > 0.0:
        raise InputError(f"duration_s: must be > 0, got {duration_s}")
    n = round(duration_s / plant_dt) + 1
    t_grid = np.arange(n) * plant_dt
    w_in_set = _profile(w_in_rad_s, t_grid, "w_in_rad_s")
    load_set = _profile(tq_load_nm, t_grid, "tq_load_nm")
    v_target = (_profile(v_target_kmh, t_grid, "v_target_kmh") if v_target_kmh is not None
                else np.full(n, math.nan))

    data = mujoco.MjData(m)
    if istroke is None:
        swash: SwashPlate | PrescribedStroke = SwashPlate(p.swash, plant_dt, initial.istroke,
                                                          initial.u_stroke)
    else:
        s_set = _profile(istroke, t_grid, "istroke")
        if abs(float(s_set[0]) - initial.istroke) > 1e-9:
            raise InputError(f"istroke: the prescribed stroke starts at {float(s_set[0]):g}, "
                             f"not at initial.istroke = {initial.istroke:g}")
        swash = PrescribedStroke(s_set, plant_dt)
    hsu = HsuCoupling(hm, data, swash.x)
    hyd = ClutchHydraulics(p.clutch, p.supply, len(CLUTCHES), plant_dt)
    hyd.p_line = p.supply.line_pressure_pa + p.supply.pump_disp_m3_rad * float(w_in_set[0]) / (
        p.supply.relief_gain_m3_s_pa)
    hyd.set_engaged(initial.engaged())
    losses = MechanicalLosses(hm, data)
    integ = _steady_state(hm, data, hsu, initial, swash.x, float(w_in_set[0]),
                          float(load_set[0]), hyd.cap, losses, hyd.p_line)

    bank = FastClutches(m, data, CLUTCHES)
    bank.write(hyd.cap)
    effects = from_params(p.effects)
    plant = Plant(hm, data, swash, hyd, hsu, bank)
    for e in effects:
        e.attach(plant)
    # each hook of the effects that implement it (the base class's are no-ops: not called)
    before_plant, before_step, after_step = (
        [getattr(e, h) for e in effects if getattr(type(e), h) is not getattr(Effect, h)]
        for h in ("before_plant", "before_step", "after_step"))
    # an effect may wrap a plant stage (a rate-limited swash plate, a sagging supply)
    swash, hyd, hsu = plant.swash, plant.hyd, plant.hsu
    controller.reset()
    obs = Observation()
    rec = _Recorder(n, m.nv, {"tq_load_nm": load_set, "w_in_target_rad_s": w_in_set,
                        "v_target_kmh": v_target})
    rec.n_ctrl = n_ctrl
    ids = hm.ids
    d_veh = ids.dof["vehicle"]
    d_in, d_out, d_mot = ids.dof["input"], ids.dof["hmt_out"], ids.dof["motor"]
    j_veh = p.vehicle.inertia_at_output_kgm2
    j_rotor_per_dt = p.drive.rotor_inertia_kgm2 / plant_dt
    act_drive, act_dyno = ids.drive, ids.dyno
    qvel = data.qvel
    # memoryviews: their items are plain floats, read and written without numpy scalars
    qacc, ctrl, act_force = (memoryview(a) for a in (data.qacc, data.ctrl, data.actuator_force))
    cmd: Command = Command(swash.u, initial.engaged())
    cmd.range = initial.range
    hyd.command(0.0, cmd.valves)
    mujoco.mj_forward(m, data)
    losses.locate_rows()
    tq_cl = bank.read()
    bank_read = bank.read
    mstep = mujoco.mj_step
    t0_wall = time.perf_counter()
    cap = hyd.cap
    tq_out = float(load_set[0])
    tq_drive = float(act_force[act_drive])
    # the input torque sensor sits between the traction motor's rotor and the HMT
    # (MEASUREMENT_FORMAT.md): the drive's air-gap torque less the rotor's inertia torque
    tq_in = tq_drive
    # hot path: bound methods and plain lists; rows are appended and stacked after the run
    swash_step, hyd_step, hyd_command = swash.step, hyd.step, hyd.command
    set_stroke, pressure = hsu.set_stroke, hsu.pressure_pa
    bank_write, ctl_step = bank.write, controller.step
    l_set, v_set = load_set.tolist(), v_target.tolist()
    w_next, l_next = w_in_set[1:].tolist(), load_set[1:].tolist()
    w_in_set_i = float(w_in_set[0])
    cmd_rows = rec.cmd_rows
    qv, qv_rec, nv = memoryview(qvel), rec.qvel_flat, m.nv
    pack_per, per_bytes, per_size = rec.per_row.pack_into, rec.per_bytes, rec.per_row.size
    pack_tq, tq_bytes, tq_size = rec.tq_row.pack_into, rec.tq_bytes, rec.tq_row.size
    pack_fl, fl_bytes, fl_size = rec.fl_row.pack_into, rec.fl_bytes, rec.fl_row.size
    loss_write, loss_f = losses.write, losses.f
    p_cl = hyd.p
    half_dt = 0.5 * dt
    # the speed loop's integral, as an offset of the velocity actuator's set point (rad/s):
    # k_v·(w_set + integ − w) = k_v·(w_set − w) + k_i·∫(w_set − w) dt; clamped at the torque limit
    ki_dt = p.drive.integral_gain_nm_rad / p.drive.speed_gain_nm_s_rad * plant_dt
    integ_max = p.drive.torque_limit_nm / p.drive.speed_gain_nm_s_rad
    # the garbage collector is paused by simulate(): the command rows only grow; a collection
    # pass would walk them all
    for i in range(n):
        t = i * plant_dt
        # plain floats from here on (numpy scalars cost 5x per operation): memoryview items
        w_in = qv[d_in]
        p_hsu = pressure(data)
        if i % n_ctrl == 0:
            obs.t_s = t
            obs.w_in_rad_s = w_in
            obs.w_out_rad_s = qv[d_out]
            obs.w_motor_rad_s = qv[d_mot]
            obs.istroke = swash.x
            obs.p_hsu_pa = p_hsu
            obs.p_line_pa = hyd.p_line
            obs.p_clutch_pa = list(p_cl)
            obs.tq_out_nm = tq_out
            obs.tq_in_nm = tq_in
            obs.tq_load_nm = l_set[i]
            obs.v_target_kmh = v_set[i]
            cmd = ctl_step(t, obs)
            hyd_command(t, cmd.valves)
            # the command holds until the next call: one row per call
            cmd_rows.append((cmd.u_stroke, cmd.istroke_cmd, cmd.state, cmd.range, *cmd.valves))
        # record the state at t (before advancing)
        qv_rec[i * nv:(i + 1) * nv] = qv
        pack_per(per_bytes, i * per_size, swash.x, p_hsu, hyd.p_line, tq_out, tq_in, tq_drive,
                 *p_cl, *cap)
        pack_tq(tq_bytes, i * tq_size, *tq_cl)
        if i == n - 1:
            pack_fl(fl_bytes, i * fl_size, *loss_f)  # the losses last in force
            break
        # advance the plant over [t, t + plant_dt]
        t1 = t + plant_dt
        pcmd = cmd
        if before_plant:
            pcmd = _copy_command(cmd)
            for hook in before_plant:
                hook(t, plant, pcmd)
            if pcmd.valves != cmd.valves:
                hyd_command(t, pcmd.valves)
        set_stroke(data, swash_step(pcmd.u_stroke))
        hyd_step(t1, w_in)
        for hook in before_step:
            hook(t, plant)
        bank_write(cap)
        loss_write(p_hsu, hsu.stroke, hyd.p_line, tq_cl, qv)
        pack_fl(fl_bytes, i * fl_size, *loss_f)
        if ki_dt:
            integ += ki_dt * (w_in_set_i - w_in)
            integ = integ_max if integ > integ_max else (-integ_max if integ < -integ_max
                                                        else integ)
        w_in_set_i = w_next[i]
        ctrl[act_drive] = w_in_set_i + integ
        ctrl[act_dyno] = l_next[i]
        mstep(m, data, n_sub)
        tq_cl = bank_read()  # the clutch torques of the step just taken
        for hook in after_step:
            hook(t1, plant)
        tq_out = j_veh * qacc[d_veh] + l_next[i]
        tq_drive = act_force[act_drive]
        # the rotor's inertia torque over the period (a sample of the last sub-step's
        # acceleration would alias the constraint solver's sub-step ripple into the sensor)
        tq_in = tq_drive - j_rotor_per_dt * (qv[d_in] - w_in)
        if abs(data.time - t1) > half_dt:
            check_warnings(data)
            raise SimulationError(f"MuJoCo reset the simulation at t = {t:.6f} s "
                                  f"(time is now {data.time:.6f} s)")
        if i % 256 == 0:
            check_warnings(data)
            bank.check_rows()
    # stacked (and freed) while the collector is still paused: its first pass would otherwise walk
    # every row of the run (0.1 s after a 20 000-period run)
    rec.stack()
    check_warnings(data)
    wall_s = time.perf_counter() - t0_wall
    meta = dict(meta or {})
    # what the TCU decided and when (shift commands, releases, stroke-hold ends), if it says
    meta.setdefault("events", [dict(e) for e in getattr(controller, "events", [])])
    meta.setdefault("ctrl_states", dict(getattr(controller, "STATES", {})))
    result = _assemble(hm, rec, t_grid, name, wall_s, initial, meta)
    if effects:
        sig = {k: np.array(v) for k, v in result.signals.items()}
        for e in effects:
            e.measure(sig, p)
        result = RunResult(sig, result.meta)
    return result


def _copy_command(cmd: Command) -> Command:
    c = Command(cmd.u_stroke, cmd.valves)
    c.istroke_cmd, c.state, c.range = cmd.istroke_cmd, cmd.state, cmd.range
    return c


def _assemble(hm: HmtModel, rec: _Recorder, t: np.ndarray, name: str, wall_s: float,
              initial: InitialState, meta: dict[str, Any]) -> RunResult:
    p = hm.params
    sig: dict[str, np.ndarray] = {"time_s": t}
    for shaft in SHAFTS:
        sig[f"w_{SIGNAL_NAME.get(shaft, shaft)}_rad_s"] = rec.qvel[:, hm.ids.dof[shaft]].copy()
    for k, key in enumerate(_Recorder.SCALARS):
        sig[key] = rec.scalars[:, k].copy()
    for c, cname in enumerate(CLUTCH_NAMES):
        low = cname.lower()
        sig[f"p_{low}_pa"] = rec.p_cl[:, c].copy()
        sig[f"cap_{low}_nm"] = rec.cap[:, c].copy()
        sig[f"tq_{low}_nm"] = rec.tq_cl[:, c].copy()
        sig[f"cmd_{low}"] = rec.cmd[:, c].copy()
        ja, jb, ratio = clutch_ratio(p, cname)
        sig[f"slip_{low}_rad_s"] = (rec.qvel[:, hm.ids.dof[ja]]
                                    - ratio * rec.qvel[:, hm.ids.dof[jb]])
    sig["v_vehicle_kmh"] = p.vehicle.speed_kmh(sig["w_vehicle_rad_s"])
    # mechanical losses: the friction losses written, the leak flow, and the loss powers
    for k, lname in enumerate(LOSS_NAMES):
        sig[f"fl_{lname}_nm"] = rec.fl[:, k].copy()
    sig["q_hsu_leak_m3_s"] = rec.qvel[:, hm.ids.leak_dof] * 1e-6  # the leak joint: cm³/s
    sig.update(loss_signals(sig, p))
    meta = {"scenario": name, "wall_time_s": wall_s, "dt_s": p.sim.dt_s,
            "plant_dt_s": p.sim.plant_dt_s,
            "initial": {"range": initial.range, "direction": initial.direction,
                        "istroke": initial.istroke},
            "params": p.to_dict(), **meta}
    return RunResult(sig, meta)
