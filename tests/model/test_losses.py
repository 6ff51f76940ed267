"""The mechanical losses of the nominal model (issue 11, hmt_mj/losses.py).

* steady-state power balance: input power (at the input torque sensor) = output power + the
  sum of the losses the model reports, within 0.5 %, in every range with the HSU pumping and
  with it motoring (the stroke's sign decides it at a given load direction);
* every reported loss is non-negative, at steady state and through a sub-shift;
* the HSU loss follows the direction of power flow: ``|T|·(1/η − 1)`` on a unit that pumps,
  ``|T|·(1 − η)`` on one that motors;
* the input torque is measured between the traction motor's rotor and the HMT.
"""

from __future__ import annotations

import numpy as np
import pytest

from hmt_mj.controllers.stroke import OpenLoopStroke
from hmt_mj.experiments.scenarios import run_subshift
from hmt_mj.params import Params
from hmt_mj.plant.losses import lossless
from hmt_mj.plant.model import build_model
from hmt_mj.plant.swash import SwashPlate
from hmt_mj.sim.loop import InitialState, simulate
from hmt_mj.units import RPM_TO_RAD_S

P = Params()
W_IN = 1600 * RPM_TO_RAD_S
LOAD = 150.0

# (range, stroke, whether the pump pumps there): each range once with the pump pumping and
# once with it motoring (the motor then does the opposite)
CASES = [(1, -0.5, True), (1, 0.5, False), (2, 0.3, True), (2, -0.5, False),
         (3, -0.5, True), (3, 0.4, False), (4, 0.5, True), (4, -0.5, False)]


def _steady(rng: int, s: float, p: Params = P, duration: float = 1.2):
    hm = build_model(p)
    valves = [0] * 6
    valves[rng - 1] = 1
    valves[4] = 1
    u = SwashPlate(p.swash, p.sim.plant_dt_s, s).u
    r = simulate(hm, OpenLoopStroke(lambda t: u, valves, p.sim.plant_dt_s),
                 duration_s=duration, initial=InitialState(range=rng, direction=1, istroke=s),
                 w_in_rad_s=W_IN, tq_load_nm=LOAD, name="losses")
    return r, r.time_s >= duration - 0.4


def _mean(r, m, key):
    return float(np.mean(np.asarray(r[key])[m]))


@pytest.mark.parametrize(("rng", "s", "pumping"), CASES)
def test_power_balance(rng, s, pumping):
    r, m = _steady(rng, s)
    p_in = float(np.mean((r["tq_in_nm"] * r["w_in_rad_s"])[m]))
    p_out = float(np.mean((r["tq_out_nm"] * r["w_out_rad_s"])[m]))
    losses = {k: _mean(r, m, k) for k in r.signals if k.startswith("p_loss_")}
    total = losses.pop("p_loss_total_w")
    assert total == pytest.approx(sum(losses.values()), rel=1e-9)
    balance = (p_in - p_out - total) / p_in
    print(f"range {rng} stroke {s:+.2f} pump {'pumping' if pumping else 'motoring'}: "
          f"P_in {p_in:.1f} W, P_out {p_out:.1f} W, losses {total:.1f} W "
          f"({100 * total / p_in:.1f} %), balance {100 * balance:+.4f} %")
    assert abs(balance) < 0.005  # issue 11: 0.5 %
    # the HSU works in the mode the case names
    t_pump = -np.asarray(r["istroke"]) * P.hsu.disp_pump_max_m3_rad * np.asarray(r["p_hsu_pa"])
    assert (float(np.mean((t_pump * r["w_pump_rad_s"])[m])) < 0.0) == pumping
    # every loss is there and none is negative
    for k in losses:
        assert np.all(np.asarray(r[k]) >= 0.0), k
    for k in ("p_loss_pump_w", "p_loss_motor_w", "p_loss_charge_pump_w", "p_loss_drag_w",
              "p_loss_range_gears_w", "p_loss_mesh_s1p1_w"):
        assert losses[k] > 1.0, k


@pytest.mark.parametrize(("rng", "s", "pumping"), [CASES[0], CASES[1]])
def test_hsu_loss_follows_power_flow(rng, s, pumping):
    r, m = _steady(rng, s)
    lp = P.losses
    dp = _mean(r, m, "p_hsu_pa")
    stroke = _mean(r, m, "istroke")
    t_pump = abs(stroke * P.hsu.disp_pump_max_m3_rad * dp)
    k_hsu = (1.0 / lp.hsu_pump_eta_hm - 1.0) if pumping else (1.0 - lp.hsu_pump_eta_hm)
    k_gear = (1.0 / lp.mesh_eta_ep - 1.0) if pumping else (1.0 - lp.mesh_eta_ep)
    expect = t_pump * k_hsu + t_pump * (1.0 + k_hsu) * k_gear
    assert _mean(r, m, "fl_pump_nm") == pytest.approx(expect, rel=0.01)
    t_motor = abs(P.hsu.disp_motor_m3_rad * dp)
    k_hsu = (1.0 - lp.hsu_motor_eta_hm) if pumping else (1.0 / lp.hsu_motor_eta_hm - 1.0)
    k_gear = (1.0 - lp.mesh_eta_mr) if pumping else (1.0 / lp.mesh_eta_mr - 1.0)
    expect = t_motor * k_hsu + t_motor * (1.0 + k_hsu) * k_gear
    assert _mean(r, m, "fl_motor_nm") == pytest.approx(expect, rel=0.01)


def test_ideal_transmission_has_no_losses():
    r, m = _steady(1, -0.5, lossless(P))
    mech = sum(_mean(r, m, k) for k in r.signals if k.startswith("p_loss_") and k not in (
        "p_loss_total_w", "p_loss_leakage_w", "p_loss_charge_pump_w"))
    assert mech < 1.0  # W: only the friction-row floors are left
    p_in = float(np.mean((r["tq_in_nm"] * r["w_in_rad_s"])[m]))
    assert p_in == pytest.approx(float(np.mean((r["tq_out_nm"] * r["w_out_rad_s"])[m]))
                                 + _mean(r, m, "p_loss_leakage_w")
                                 + _mean(r, m, "p_loss_charge_pump_w"), rel=0.005)


def test_losses_never_negative_through_a_subshift():
    r = run_subshift(P, load_nm=100.0)
    for k in r.signals:
        if k.startswith("p_loss_") or k.startswith("fl_"):
            assert np.all(np.asarray(r[k]) >= 0.0), k


def test_input_torque_sensor_sits_between_rotor_and_hmt():
    # MEASUREMENT_FORMAT.md: the input torque sensor sits on the input shaft between the
    # traction motor's rotor and the HMT, so it reads the air-gap torque less the rotor's
    # inertia torque J_rotor·dω/dt. Integrated over time, their difference is J_rotor·Δω.
    r = run_subshift(P, load_nm=100.0)
    t = np.asarray(r.time_s)
    w = np.asarray(r["w_in_rad_s"])
    gap = np.asarray(r["tq_drive_nm"]) - np.asarray(r["tq_in_nm"])
    dt = float(t[1] - t[0])
    # the integral of the sampled gap (each sample holds over its period) against Δω
    g_int = np.concatenate([[0.0], np.cumsum(gap[1:]) * dt])
    dw = w - w[0]
    assert float(np.ptp(dw)) > 0.1  # rad/s: the shift moves the input speed
    j_fit = float(np.dot(dw, g_int) / np.dot(dw, dw))
    # (a sample is the last sub-step's acceleration, the integral the mean over the period)
    assert j_fit == pytest.approx(P.drive.rotor_inertia_kgm2, rel=0.05)
    assert float(np.max(np.abs(gap))) > 0.1  # N·m
