"""The library of physical effects (PHYSICS.md §5): each on against off shows its signature.

Every effect is off by default; a parameter file switches it on; unknown names and keys are
refused naming the key; a run with effects never raises a MuJoCo warning (``simulate`` turns any
warning into a :class:`~hmt_mj.errors.SimulationError`, so every run below also checks that).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.signal import lfilter

from hmt_mj.controllers.stroke import OpenLoopStroke
from hmt_mj.errors import InputError
from hmt_mj.experiments.scenarios import run_subshift
from hmt_mj.params import LineSagParams, Params, load_params
from hmt_mj.physics.topology import CLUTCHES, clutch_ratio
from hmt_mj.plant.effects import REGISTRY, from_params, names
from hmt_mj.plant.effects.slip_friction import SlipFrictionParams
from hmt_mj.plant.model import build_model
from hmt_mj.plant.swash import SwashPlate
from hmt_mj.sim.loop import InitialState, simulate
from hmt_mj.sim.result import RunResult
from hmt_mj.units import BAR_TO_PA, RPM_TO_RAD_S

EXPECTED = ("driveline_compliance", "gear_backlash", "hsu_leakage_pressure", "line_sag",
            "open_clutch_drag", "sensor_lag", "slip_friction", "swash_rate_limit")
W_IN = 1600.0 * RPM_TO_RAD_S
T0 = 0.5  # shift command of run_subshift, s


def on(**effects: dict) -> Params:
    """The default rig with the given effects switched on."""
    return Params().replace({"effects": {k: dict(v) for k, v in effects.items()}})


def hold(p: Params, *, istroke: float, rng: int, direction: int = 1, valves: list[int],
         load: object = 100.0, duration: float = 1.5, u: object = None) -> RunResult:
    """A run at a held valve command (open loop): the plate rests at ``istroke``."""
    if u is None:
        u0 = SwashPlate(p.swash, p.sim.plant_dt_s, istroke).u
        u = lambda t: u0  # noqa: E731
    ctl = OpenLoopStroke(u, valves, 0.01)
    return simulate(build_model(p), ctl, duration_s=duration,
                    initial=InitialState(range=rng, direction=direction, istroke=istroke),
                    w_in_rad_s=W_IN, tq_load_nm=load)


@pytest.fixture(scope="module")
def nominal_shift() -> RunResult:
    return run_subshift(Params(), load_nm=100.0)


def ringing_hz(t: np.ndarray, x: np.ndarray, n_cross: int = 8) -> float:
    """Frequency from the mean spacing of the first zero crossings (linear interpolation)."""
    s = np.signbit(x)
    i = np.nonzero(s[1:] != s[:-1])[0]
    tc = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    assert tc.size >= 4, "no ringing found"
    return 1.0 / (2.0 * float(np.mean(np.diff(tc[:n_cross]))))


# ---------------------------------------------------------------- the framework


def test_every_effect_is_registered_and_documented() -> None:
    assert tuple(names()) == EXPECTED
    for name in EXPECTED:
        cls = REGISTRY[name]
        doc = __import__(cls.__module__, fromlist=["x"]).__doc__
        for part in ("Physics", "Residual signature", "Parameters and sources", "Cost per step"):
            assert part in doc, (name, part)
        assert cls.outputs, name


def test_effects_are_off_by_default() -> None:
    assert dict(Params().effects) == {}
    assert not list(from_params(Params().effects))


def test_parameter_file_switches_effects_on(tmp_path: Path) -> None:
    f = tmp_path / "fx.toml"
    f.write_text("[effects.line_sag]\nenabled = true\nlube_fill_volume_m3 = 2.0e-5\n\n"
                 "[effects.sensor_lag]\ntorque_dead_time_s = 0.02\n\n"
                 "[effects.slip_friction]\nenabled = false\n", encoding="utf-8")
    p = load_params(f)
    assert p.effects["line_sag"] == {"enabled": True, "lube_fill_volume_m3": 2.0e-5}
    assert p.effects["sensor_lag"]["enabled"] is True
    built = [type(e).name for e in from_params(
        p.effects)]
    assert built == ["line_sag", "sensor_lag"]  # slip_friction is listed but disabled


@pytest.mark.parametrize(("table", "needle"), [
    ({"line_sagg": {}}, "effects.line_sagg"),
    ({"line_sag": {"plateau_bar": 5.0}}, "effects.line_sag.plateau_bar"),
    ({"line_sag": {"plateau_pressure_pa": -1.0}}, "effects.line_sag.plateau_pressure_pa"),
    ({"sensor_lag": {"enabled": "yes"}}, "effects.sensor_lag.enabled"),
    ({"swash_rate_limit": {"rate_up_1_s": 0.0}}, "effects.swash_rate_limit.rate_up_1_s"),
])
def test_unknown_or_invalid_effect_settings_are_refused(tmp_path: Path, table: dict,
                                                        needle: str) -> None:
    with pytest.raises(InputError, match=needle.replace(".", r"\.")):
        Params().replace({"effects": table}, origin="fx.toml")


def test_backlash_and_compliance_share_the_coupling_in_series() -> None:
    """The shaft's compliance and the mesh's play in one coupling (issue 12's compound pair):
    the stiffnesses in series, k_s = k·k_c/(k + k_c); at a torque reversal the relative angle
    steps by the lash plus the flank-and-shaft deflection ΔT/k_s, and the run starts without a
    jolt (the coupling is pre-twisted once, by the backlash)."""
    kw = dict(istroke=-0.72, rng=1, valves=[1, 0, 0, 0, 1, 0], duration=0.8,
              load=lambda t: np.where(t < 0.3, 100.0, -100.0))
    k, b, k_c = 1.0e4, 0.02, 1.0e5
    m = build_model(on(gear_backlash={}, driveline_compliance={}))
    tid = mujoco.mj_name2id(m.model, mujoco.mjtObj.mjOBJ_TENDON, "coupling_vehicle")
    assert m.model.tendon_stiffness[tid] == pytest.approx(k * k_c / (k + k_c))
    r = hold(on(gear_backlash={}, driveline_compliance={}), **kw)
    t = r.time_s
    dt = Params().sim.plant_dt_s
    rel = r["w_vehicle_rad_s"] - r["w_out_rad_s"]
    # no start-up jolt: before the reversal the coupling carries the load within 2 N·m (either
    # effect alone: 1.1 and 1.7 N·m; the hold's open-loop stroke settles in the first 0.1 s)
    assert np.max(np.abs(r["tq_out_nm"][t < 0.3] - 100.0)) < 2.0
    twist = np.sum(rel[t > 0.25]) * dt
    assert twist == pytest.approx(b + 200.0 / (k * k_c / (k + k_c)), rel=0.05)


def test_all_effects_together_run_without_mujoco_warning() -> None:
    # simulate raises SimulationError on any MuJoCo warning or reset
    fx = {n: {} for n in EXPECTED}
    r = run_subshift(on(**fx), load_nm=100.0)
    assert np.all(np.isfinite(r["tq_out_nm"]))
    assert r["cap_cl2_nm"][-1] > 0.0


# ---------------------------------------------------------------- 1. line_sag


def test_line_sag_and_circuit_a_plateau(nominal_shift: RunResult) -> None:
    p = on(line_sag={})
    r = run_subshift(p, load_nm=100.0)
    r0 = nominal_shift
    t = r.time_s
    sp = p.supply
    cl = p.clutch
    q_fill = cl.fill_volume_m3 / cl.fill_time_s
    law = LineSagParams()  # the defaults: on(line_sag={})
    q_avail = law.supply_flow_m3_s
    # PHYSICS §5 item 1: during the fill the line sags to where the orifice fill flow
    # q_fill·sqrt(p/p_nom) equals the supply: p_sag = p_nom·(q_avail/q_fill)² (15 bar)
    p_sag = sp.line_pressure_pa * (q_avail / q_fill) ** 2
    fill = (t > T0 + cl.td_on_s + 0.05) & (t < T0 + cl.td_on_s + 0.2)
    assert np.median(r["p_line_pa"][fill]) == pytest.approx(p_sag, rel=0.05)
    assert np.min(r0["p_line_pa"][fill]) > 0.99 * sp.line_pressure_pa  # nominal: no sag
    # §5 item 1: the off-going pressure falls with the line before its own dump and the
    # residual correlates with the on-coming fill flow (dP_on/dt while the piston fills)
    off_cmd = np.nonzero(r["cmd_cl1"] < 0.5)[0][0]
    t_dump = t[off_cmd] + cl.td_off_s
    pre = (t > T0) & (t < t_dump)
    res_off = r["p_cl1_pa"][pre] - r0["p_cl1_pa"][pre]
    assert res_off.min() < -2.0 * BAR_TO_PA
    # the fill flow is ∝ d(P_on − P_pre)/dt (P_on = P_pre + (P_kiss − P_pre)·fill, the spring's
    # pressure over the stroke; the step to the preload as the valve opens moves no oil); an
    # open valve's pressure relaxes to the line with a_eng, so the residual is the fill flow
    # seen through that first-order lag
    a = math.exp(-p.sim.plant_dt_s / cl.a_eng_s)
    stroke = np.clip(r["p_cl2_pa"] - cl.spring_preload_pa, 0.0, None)
    q_seen = lfilter([1.0 - a], [1.0, -a], np.gradient(stroke, t))[pre]
    assert np.corrcoef(res_off, q_seen)[0, 1] < -0.9
    # §5 item 2 / bench INDEX: after the kissing point the on-coming pressure stays at
    # P_SV = 5 bar for V_A/q_avail = 0.15 s, then rises; the nominal one has risen by then
    kiss = np.nonzero(r["cap_cl2_nm"] > 0.0)[0][0]
    t_k = t[kiss]
    t_sv = law.lube_fill_volume_m3 / q_avail
    # (it approaches P_SV with a_eng = 50 ms from the kiss, as on the bench: 4.3 bar 80 ms and
    # 4.8 bar 140 ms after the kiss in shared/bench/subshift-12-100nm.csv)
    window = (t >= t_k) & (t < t_k + t_sv - 0.005)
    assert np.all(r["p_cl2_pa"][window] < 5.1 * BAR_TO_PA)
    # (the piston pressure follows the valve-side one through the ring lag, ring_time_s later)
    plateau = (t > t_k + 0.1 + cl.ring_time_s) & (t < t_k + t_sv - 0.005)
    assert np.all(np.abs(r["p_cl2_pa"][plateau] - 5.0 * BAR_TO_PA) < 0.75 * BAR_TO_PA)
    k0 = np.nonzero(r0["cap_cl2_nm"] > 0.0)[0][0]
    assert r0["p_cl2_pa"][k0 + 100] > 15.0 * BAR_TO_PA
    at_psv = (r["p_line_pa"] < 5.5 * BAR_TO_PA) & (t > t_k - 0.01)
    assert np.sum(at_psv) * p.sim.plant_dt_s == pytest.approx(t_sv, abs=0.01)
    assert r["p_cl2_pa"][-1] > 19.0 * BAR_TO_PA  # risen after the plateau
    # §5 item 1: just before S the off-going clutch holds less than in the nominal model (its
    # pressure fell with the line, and the kiss came late); where that is less than the load,
    # the output torque falls below it (with the paper's 0.11 s delay the nominal plant's pack
    # still holds 107 N·m at the late kiss, as on the bench: no dip there)
    w = slice(kiss - 30, kiss)
    assert np.all(r["cap_cl1_nm"][w] < 0.9 * r0["cap_cl1_nm"][w])
    short = r["cap_cl1_nm"][w] < 100.0
    assert np.all(r["tq_out_nm"][w][short] < 100.0)


# ---------------------------------------------------------------- 2. hsu_leakage_pressure


def test_leakage_grows_with_pressure() -> None:
    kw = dict(istroke=0.3, rng=1, valves=[1, 0, 0, 0, 1, 0], load=400.0, duration=1.5)
    r0 = hold(Params(), **kw)
    r1 = hold(on(hsu_leakage_pressure={}), **kw)
    m = r0.time_s > 1.0
    dp = float(np.mean(r1["p_hsu_pa"][m]))
    assert abs(dp) > 80.0 * BAR_TO_PA  # a loaded HSU
    h = Params().hsu
    extra = h.leakage_m3_s_pa * abs(dp) / 200.0e5  # C_L(ΔP) − C_L0, p_ref = 200 bar, n = 1
    # PHYSICS §5 item 4 / eq. (3) at steady state: ω_m lower by the extra C_L·ΔP/D_m
    pred = -extra * dp / h.disp_motor_m3_rad
    dw = float(np.mean(r1["w_motor_rad_s"][m] - r0["w_motor_rad_s"][m]))
    assert abs(pred) > 1.0
    assert dw == pytest.approx(pred, rel=0.02)


def test_leakage_growth_compensated_start_keeps_the_runs_leakage() -> None:
    """The diagnosis' start for the growth: C_L0·(1 + ΔP_rms/p_ref) is the baseline's C_L."""
    from hmt_mj.io.measurement import MeasuredRun, RunDescription
    from hmt_mj.plant.effects.hsu_leakage_pressure import HsuLeakagePressure

    def run(name: str, dp_bar: np.ndarray | None) -> MeasuredRun:
        ch = {"time_s": np.arange(4) * 1e-3}
        if dp_bar is not None:
            ch["p_hsu_pa"] = dp_bar * BAR_TO_PA
        desc = RunDescription(experiment=name, sample_rate_hz=1000.0)
        return MeasuredRun(name=name, description=desc, channels=ch)

    p = on(hsu_leakage_pressure={"p_ref_pa": 250.0e5}).replace(
        {"hsu": {"leakage_m3_s_pa": 3.7e-12}})
    runs = [run("a", np.array([-30.0, -30.0, 10.0, 10.0])),
            run("b", np.array([-90.0, -90.0, 30.0, 30.0])), run("c", None)]
    dp_rms = math.sqrt((2 * 30.0**2 + 2 * 10.0**2 + 2 * 90.0**2 + 2 * 30.0**2) / 8) * BAR_TO_PA
    comp = HsuLeakagePressure.compensated(p, runs)
    # the leakage coefficient at the runs' RMS pressure is the one the baseline fitted
    assert comp["hsu.leakage_m3_s_pa"] * (1.0 + dp_rms / 250.0e5) == pytest.approx(3.7e-12)
    assert HsuLeakagePressure.compensated(p, runs[2:]) == {}  # no HSU pressure measured


# ---------------------------------------------------------------- 3. driveline_compliance


def test_compliance_rings_at_the_shaft_mode(nominal_shift: RunResult) -> None:
    k = 1.0e4
    r = run_subshift(on(driveline_compliance={"stiffness_nm_rad": k}), load_nm=100.0)
    t = r.time_s
    lock = np.nonzero(r["cap_cl2_nm"] > 0.0)[0][0]
    w = (t > t[lock] + 0.03) & (t < t[lock] + 0.8)
    f = ringing_hz(t[w], r["tq_out_nm"][w] - 100.0)
    j_veh = Params().vehicle.inertia_at_output_kgm2
    # §5 item 8: the vehicle inertia swings on the shaft, f = sqrt(k/J)/2π (the HSU spring,
    # ~4e4 N·m/rad at the output, in series lowers it a little)
    f_pred = math.sqrt(k / j_veh) / (2.0 * math.pi)
    assert f == pytest.approx(f_pred, rel=0.2)
    f0 = ringing_hz(t[w], nominal_shift["tq_out_nm"][w] - 100.0)
    assert f0 > 1.5 * f  # the rigid model rings at the HSU mode (15 Hz in range 2)
    amp = np.ptp(r["tq_out_nm"][w])
    assert amp > 1.5 * np.ptp(nominal_shift["tq_out_nm"][w])
    # steady state untouched
    assert r["tq_out_nm"][-200:].mean() == pytest.approx(100.0, abs=1.0)


# ---------------------------------------------------------------- 4. slip_friction


def test_slipping_torque_follows_mu_of_v() -> None:
    base = Params().replace({"supply": {"line_pressure_pa": 5.0 * BAR_TO_PA}})  # ΔP < 150 bar
    kw = dict(istroke=0.3, rng=0, valves=[1, 0, 0, 0, 1, 0], load=50.0, duration=0.9)
    vs = 10.0  # wider than the default 2 rad/s so that the whole slip sweeps μ(v)
    sf = {"stribeck_speed_rad_s": vs}
    r0 = hold(base, **kw)
    r1 = hold(base.replace({"effects": {"slip_friction": sf}}), **kw)
    law = SlipFrictionParams(**sf)
    inv = 1.0 / clutch_ratio(base, "CL1")[2]  # pack slip per tendon slip (i_1)
    for r, on_ in ((r0, False), (r1, True)):
        s = r["slip_cl1_rad_s"]
        c0 = base.clutch.capacity_nm(r["p_cl1_pa"])
        slipping = np.nonzero((np.abs(s) > 0.5) & (c0 > 100.0))[0]
        slipping = slipping[slipping > 0]
        ratio = np.abs(r["tq_cl1_nm"][slipping]) / c0[slipping]
        # §5 item 11: the slipping torque is μ(v)/μ_k times the pressure law, v the pack slip of
        # the step before (the friction law is explicit, 1 ms)
        want = (np.array([law.mu_ratio(v * inv) for v in s[slipping - 1]]) if on_
                else np.ones(slipping.size))
        assert slipping.size > 100
        assert np.max(np.abs(ratio / want - 1.0)) < 0.01
        if on_:
            assert ratio.max() - ratio.min() > 0.15  # the law is really exercised
    # lock-up spike: μ_s/μ_k raises the torque at the end of the slip
    assert r1["tq_out_nm"].max() > r0["tq_out_nm"].max() + 30.0


# ---------------------------------------------------------------- 5. open_clutch_drag


def test_open_packs_drag() -> None:
    kw = dict(istroke=-0.72, rng=1, valves=[1, 0, 0, 0, 1, 0], load=100.0, duration=1.2)
    p1 = on(open_clutch_drag={})
    r0, r1 = hold(Params(), **kw), hold(p1, **kw)
    m = r0.time_s > 0.8
    c = 0.086
    power = 0.0
    for name in CLUTCHES:
        if name in ("CL1", "FOR", "REV"):
            continue  # clamped (CL1, FOR), or a direction pack (not part of the effect)
        s = float(np.mean(r1[f"slip_{name.lower()}_rad_s"][m]))
        power += c * s * s  # tendon damping c: the drag c·s referred to the sub-shift output
    # §5 item 10: the estimate is 13.6 N·m at 1500 r/min of slip (linear in the slip)
    assert c * 1500.0 * RPM_TO_RAD_S == pytest.approx(13.6, rel=0.02)
    # energy balance at steady state: the input supplies the drag power Σ b·s²
    p_in = [float(np.mean(r["tq_in_nm"][m] * r["w_in_rad_s"][m])) for r in (r0, r1)]
    assert power > 100.0
    assert p_in[1] - p_in[0] == pytest.approx(power, rel=0.05)
    # the dyno holds the load, so the coupling torque is the load in both
    assert np.mean(r1["tq_out_nm"][m]) == pytest.approx(100.0, abs=0.5)


# ---------------------------------------------------------------- 6. sensor_lag


def test_sensor_dead_time_and_lag(nominal_shift: RunResult) -> None:
    td = 0.02
    r = run_subshift(on(sensor_lag={"torque_dead_time_s": td, "torque_time_constant_s": 0.0,
                                    "speed_dead_time_s": 0.0}), load_nm=100.0)
    r0 = nominal_shift
    # §5 item 17: the measured torque lags by the dead time (cross-correlation peak)
    x = r0["tq_out_nm"] - r0["tq_out_nm"].mean()
    y = r["tq_out_nm"] - r["tq_out_nm"].mean()
    lags = np.arange(-50, 51)
    xc = [np.dot(x[max(0, -k): x.size - max(0, k)], y[max(0, k): y.size - max(0, -k)])
          for k in lags]
    assert lags[int(np.argmax(xc))] * 1e-3 == pytest.approx(td, abs=1e-9)
    # never the physics: the unfiltered channels are identical
    for ch in ("w_vehicle_rad_s", "p_hsu_pa", "cap_cl2_nm", "w_out_rad_s"):
        np.testing.assert_array_equal(r[ch], r0[ch])
    # defaults: a 5 ms low-pass attenuates the torque's lock-up spike, a 10 ms speed delay
    rd = run_subshift(on(sensor_lag={}), load_nm=100.0)
    assert np.ptp(rd["tq_out_nm"]) < np.ptp(r0["tq_out_nm"])
    np.testing.assert_allclose(rd["w_out_rad_s"][10:], r0["w_out_rad_s"][:-10])


# ---------------------------------------------------------------- 7. swash_rate_limit


def test_stroke_rate_is_bounded_in_a_step() -> None:
    kw = dict(istroke=0.0, rng=0, direction=0, valves=[0] * 6, load=0.0, duration=1.2,
              u=lambda t: 0.6 if 0.1 <= t < 0.6 else 0.0)
    up, down = 2.0, 1.0
    r0 = hold(Params(), **kw)
    r1 = hold(on(swash_rate_limit={"rate_up_1_s": up, "rate_down_1_s": down}), **kw)
    dt = Params().sim.plant_dt_s
    d0, d1 = np.diff(r0["istroke"]) / dt, np.diff(r1["istroke"]) / dt
    assert d0.max() > 2.0 * up and d0.min() < -2.0 * down  # the step outruns the limit
    # §5 item 12: |d istroke/dt| never exceeds the (asymmetric) limit and reaches it
    assert d1.max() <= up * (1 + 1e-9) and d1.min() >= -down * (1 + 1e-9)
    assert d1.max() == pytest.approx(up) and d1.min() == pytest.approx(-down)
    # the stroke error ramps: the limited plate is behind
    t = r0.time_s
    assert np.max(r0["istroke"][(t > 0.1) & (t < 0.2)]
                  - r1["istroke"][(t > 0.1) & (t < 0.2)]) > 0.1


# ---------------------------------------------------------------- 8. gear_backlash


def test_backlash_dead_band_at_torque_reversal() -> None:
    kw = dict(istroke=-0.72, rng=1, valves=[1, 0, 0, 0, 1, 0], duration=0.8,
              load=lambda t: np.where(t < 0.3, 100.0, -100.0))
    r0 = hold(Params(), **kw)
    r1 = hold(on(gear_backlash={}), **kw)
    t = r0.time_s
    dt = Params().sim.plant_dt_s
    b, k = 0.02, 1.0e5
    twist = [np.sum((r["w_vehicle_rad_s"] - r["w_out_rad_s"])[t > 0.25]) * dt for r in (r0, r1)]
    # §5 item 9: the relative angle steps by the lash (plus the flank deflection 200 N·m/k)
    assert abs(twist[0]) < 1e-5
    assert twist[1] == pytest.approx(b + 200.0 / k, rel=0.05)
    # a dead time with no torque through the coupling: t_gap ≈ sqrt(2·b·J/ΔT) (the vehicle
    # is pushed by the reversed load, the HMT held by the stroke)
    after = (t > 0.3) & (t < 0.5)
    j = Params().vehicle.inertia_at_output_kgm2
    gap = np.sum(np.abs(r1["tq_out_nm"][after]) < 1.0) * dt
    assert gap == pytest.approx(math.sqrt(2.0 * b * j / 100.0), rel=0.35)
    assert np.sum(np.abs(r0["tq_out_nm"][after]) < 1.0) * dt < 0.005
    # then an impact spike well beyond the rigid model's overshoot
    assert r1["tq_out_nm"][after].min() < 1.8 * r0["tq_out_nm"][after].min()
