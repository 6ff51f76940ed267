"""Time-step convergence study (issue 13, part 1): what changes when ``[sim] dt_s`` grows.

    python benchmarks/bench_timestep.py [--out benchmarks/results/timestep.json] [--quick]

For each physics timestep dt in (1e-4, 2e-4, 2.5e-4, 5e-4, 1e-3) s (1 ms, the plant and
controller period, must be a whole multiple of dt) and a finer check point 5e-5 s, it measures

* every shift-quality metric of ``launch-15kph``, ``subshift-12-nodelay``,
  ``subshift-12-100nm``, ``subshift-12-300nm`` and ``downshift-321``
  (``hmt-mj run NAME --params F --json --no-record``), and its change against dt = 1e-4;
* the replay residuals (``hmt-mj replay RUN --params F --json``) of the bench runs
  ``../shared/bench/subshift-12-*`` and ``launch-15kph``;
* the constraint errors as ``tests/model/test_constraints.py`` measures them on the
  ``range1-ramp`` run (gear ratios, Willis residuals, locked-clutch creep; the high-load creep
  run and the slipping-clutch capacity check), and the criterion of
  ``tests/model/test_timestep.py`` (range1-ramp at dt and dt/2, max change of output speed and
  torque relative to their peak);
* the CoupledClutches peer error at 1e-5 … 1e-3 s (the peer builds its own model; its timestep
  is an argument of ``run_coupled_clutches``, not of the parameter set, and ``hmt-mj run
  coupled-clutches`` always runs at 1e-5 s);
* wall time of every run and the bare ``mj_step`` cost of the exported MJCF.

Everything that a user can run goes through the command line (``python -m hmt_mj.cli``), so
this script does not depend on internal module paths. Three checks have no command: the
high-load creep run, the slipping-clutch run and the peer at a chosen dt; they import
``hmt_mj``/``controllers`` in :func:`internal_checks` (keep the imports there when modules move).

Prints the tables and writes everything as one JSON file (the table of ``docs/timestep.md``).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from hmt_mj.controllers.stroke import OpenLoopStroke
from hmt_mj.experiments.peer import compare_with_reference, run_coupled_clutches
from hmt_mj.params import Params
from hmt_mj.resources import shared_dir
from hmt_mj.sim.loop import InitialState
from hmt_mj.sim.rig import run_rig

ROOT = Path(__file__).resolve().parents[1]
SHARED = shared_dir() or ROOT.parent / "shared"
BENCH = SHARED / "bench"
PEERS = SHARED / "peers" / "coupled-clutches"

DTS = (1e-4, 1.25e-4, 2e-4, 2.5e-4, 5e-4, 1e-3)
"""The candidate timesteps, s (1 ms must be a whole multiple): the issue's list and 1.25e-4
(1 ms / 8), the only round divisor of 1 ms between 1e-4 and 2e-4."""
REF_DT = 1e-4
FINE_DT = 5e-5
"""A finer point, to see how far the 1e-4 reference itself is from convergence."""
PEER_DTS = (1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 2.5e-4, 5e-4, 1e-3)

SHIFT_SCENARIOS = ("launch-15kph", "subshift-12-nodelay", "subshift-12-100nm",
                   "subshift-12-300nm", "downshift-321")
REPLAY_RUNS = ("subshift-12-nodelay", "subshift-12-100nm", "subshift-12-300nm", "launch-15kph")

SHIFT_TOL = 0.005
"""Issue 13: every shift metric within 0.5 % of the dt = 1e-4 reference."""

# Bounds of the existing tests (tests/model/test_constraints.py, test_timestep.py,
# test_peer_coupled_clutches.py); the study checks each at every dt.
BOUNDS = {
    "gear_ratio_rel": 1e-6,
    "willis_rel": 1e-6,
    "creep_ramp_rad_s": 1e-4,
    "creep_400nm_rad_s": 1e-4,
    "slip_capacity_rel": 1e-6,
    "halving_rel": 0.005,
}
PEER_BOUNDS = {"max_outside_events": 1e-4, "max_error": 3e-4, "rms_error": 2e-5,
               "max_event_time_error": 5e-4, "max_locked_creep": 1e-5}

# How each shift metric is compared (the key after the "1→2 " prefix).
PLANT_PERIOD_S = 1e-3
QUANTISED = {"t_cmd_s", "off_delay_s", "shift_duration_s", "t_kiss_s"}
"""Event times: sample times of the 1 ms record (t_cmd on the TCU's 10 ms grid, off_delay the
difference of two valve edges). They can only move by whole plant periods; compared in periods."""
DISCRETE = {"n_shifts", "final_range"}
"""Counts: must be equal."""
INPUTS = {"load_nm"}
"""The dynamometer set point averaged over the shift window: an input, not a result."""
NEAR_ZERO = {
    # metric: (|reference| below which it counts as near zero, absolute tolerance), its unit
    "interruption_time_s": (5e-4, 5e-4),      # 0 = no interruption; tol half a 1 ms sample
    "torque_min_nm": (5.0, 0.5),              # an interrupted shift (5 % / 0.5 % of 100 N·m)
    "min_torque_ratio": (0.05, 0.005),        # the same, as a fraction of the load
    "stroke_error_at_command": (1e-3, 5e-5),  # fraction of full stroke
    "oncoming_slip_at_engagement_rad_s": (0.05, 5e-3),  # rad/s; ~0 for a synchronous kiss
    "slip_energy_on_j": (1e-3, 1e-4),         # J; ~0 when the on-coming clutch kisses in sync
}
"""Metrics that are zero or nearly zero in some runs (no interruption; a synchronous kiss; an
interrupted shift's torque floor). Where |reference| is below the first number the change is
compared as an absolute change against the second (in the metric's unit); otherwise as a
relative change against 0.5 %. A relative change of a near-zero number says nothing about the
shift (the on-coming slip energy of a synchronous kiss is 4e-6 J)."""
NOT_METRICS = {"wall_time_s", "real_time_factor"}


def py() -> list[str]:
    return [sys.executable, "-m", "hmt_mj.cli"]


def cli_json(args: list[str]) -> tuple[Any, float]:
    """Run ``hmt-mj ARGS`` and return (its JSON output, wall s of the subprocess)."""
    t0 = time.perf_counter()
    cp = subprocess.run(py() + args, capture_output=True, text=True, cwd=ROOT, check=False)
    wall = time.perf_counter() - t0
    if cp.returncode != 0:
        raise RuntimeError(f"hmt-mj {' '.join(args)}: exit {cp.returncode}: {cp.stderr.strip()}")
    return json.loads(cp.stdout), wall


def params_file(tmp: Path, dt: float) -> Path:
    f = tmp / f"dt_{dt:g}.toml"
    # both steps: the closed-loop runs step at dt_s, the replays at replay_dt_s
    f.write_text(f"[sim]\ndt_s = {dt!r}\nreplay_dt_s = {dt!r}\n", encoding="utf-8")
    return f


# ---------------------------------------------------------------------------------------------
# measurements
# ---------------------------------------------------------------------------------------------

def shift_runs(tmp: Path, dts: list[float]) -> dict[str, Any]:
    """{dt: {scenario: {"metrics": {label: {...}}, "wall_s": ..., "sim_wall_s": {...}}}}."""
    out: dict[str, Any] = {}
    gv = gear_values()
    for dt in dts:
        f = params_file(tmp, dt)
        out[repr(dt)] = {}
        for sc in SHIFT_SCENARIOS:
            # the sub-shift runs are written (to measure the constraint errors at lock-up)
            rec = ["--out", str(tmp / f"{sc}_{dt:g}")] if sc.startswith("subshift") else [
                "--no-record"]
            d, wall = cli_json(["run", sc, "--params", str(f), "--json", *rec])
            out[repr(dt)][sc] = {
                "metrics": d["metrics"], "wall_s": wall,
                "sim_wall_s": {k: v.get("wall_time_s") for k, v in d["metrics"].items()}}
            if d.get("files"):
                out[repr(dt)][sc]["constraints"] = {
                    k: constraint_errors(load_npz(v["result"]), gv, t_from=0.01)
                    for k, v in d["files"].items()}
            print(f"  dt {dt:g}  {sc:22s} {wall:6.2f} s", flush=True)
    return out


def replay_runs(tmp: Path, dts: list[float]) -> dict[str, Any]:
    """{dt: {run: {"channels": {name: {rms, nrms, nccp, max}}, "wall_s": ...}}}."""
    out: dict[str, Any] = {}
    for dt in dts:
        f = params_file(tmp, dt)
        out[repr(dt)] = {}
        for run in REPLAY_RUNS:
            path = BENCH / f"{run}.csv"
            d, wall = cli_json(["replay", str(path), "--params", str(f), "--json"])
            ch = {c["channel"]: {k: c[k] for k in ("rms", "nrms", "nccp", "max")}
                  for c in d["channels"]}
            out[repr(dt)][run] = {"channels": ch, "wall_s": wall, "replay_wall_s": d.get("wall_s")}
            print(f"  dt {dt:g}  replay {run:22s} {wall:6.2f} s", flush=True)
    return out


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(a)))


def gear_values() -> dict[str, float]:
    g = cli_json(["params", "--json"])[0]["gears"]
    gv = {k: v["value"] for k, v in g.items()}
    gv["q"] = gv["z_s1"] * gv["z_p2"] / (gv["z_p1"] * gv["z_s2"])  # GearParams.q, PHYSICS.md §1.2
    return gv


def load_npz(path: str) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files if not k.startswith("__")}


def constraint_errors(r: dict[str, np.ndarray], gv: dict[str, float],
                      t_from: float = 0.0) -> dict[str, Any]:
    """Gear-ratio and Willis errors as tests/model/test_constraints.py measures them.

    Scales (the max of the driven speed, of the sun speed) are over the whole run; the errors
    over ``t >= t_from`` (0: the test's measure). Also the time of the largest gear error.
    """
    keep = r["time_s"] >= t_from
    gear, t_max = {}, {}
    for a, b, ratio in (
            ("w_pump_rad_s", "w_in_rad_s", gv["i_ep"]), ("w_sun1_rad_s", "w_in_rad_s", 1.0),
            ("w_ring_rad_s", "w_motor_rad_s", gv["i_mr"]),
            ("w_odd_shaft_rad_s", "w_carrier_rad_s", 1.0),
            ("w_even_shaft_rad_s", "w_sun2_rad_s", 1.0),
            ("w_vehicle_rad_s", "w_out_rad_s", 1.0)):
        e = np.abs(r[a] - ratio * r[b])[keep] / np.max(np.abs(r[a]))
        gear[f"{a}/{b}"] = float(np.max(e))
        t_max[f"{a}/{b}"] = float(r["time_s"][keep][np.argmax(e)])
    ws, wr, wc, w2 = (r[k] for k in ("w_sun1_rad_s", "w_ring_rad_s", "w_carrier_rad_s",
                                      "w_sun2_rad_s"))
    r1 = (gv["z_s1"] * ws + gv["z_r"] * wr) / (gv["z_s1"] + gv["z_r"]) - wc
    r2 = gv["q"] * ws + (1 - gv["q"]) * wc - w2
    scale = np.max(np.abs(ws))
    worst = max(gear, key=gear.__getitem__)
    return {"gear_ratio_rel": gear, "gear_ratio_rel_max": gear[worst], "gear_worst": worst,
            "t_gear_worst_s": t_max[worst],
            "willis_ring_rel": float(np.max(np.abs(r1[keep])) / scale),
            "willis_sun2_rel": float(np.max(np.abs(r2[keep])) / scale)}


def ramp_runs(tmp: Path, dts: list[float]) -> dict[str, Any]:
    """range1-ramp at each dt: the constraint errors of tests/model/test_constraints.py.

    Returns {dt: {errors...}} and keeps the output speed and torque for the halving check.
    """
    gv = gear_values()
    out: dict[str, Any] = {}
    traces: dict[str, dict[str, np.ndarray]] = {}
    for dt in dts:
        f = params_file(tmp, dt)
        od = tmp / f"ramp_{dt:g}"
        d, wall = cli_json(["run", "range1-ramp", "--params", str(f), "--json", "--out", str(od)])
        npz = d["files"]["range1-ramp"]["result"]
        r = load_npz(npz)
        out[repr(dt)] = {
            # test_gear_ratio_error, test_willis_residuals: the whole run, as the test
            **constraint_errors(r, gv),
            # the same after the start-up transient (load applied at t = 0)
            "after_10ms": constraint_errors(r, gv, t_from=0.01),
            # test_locked_clutch_creep
            "creep_cl1_rad_s": float(np.max(np.abs(r["slip_cl1_rad_s"]))),
            "creep_for_rad_s": float(np.max(np.abs(r["slip_for_rad_s"]))),
            "wall_s": wall, "sim_wall_s": d["metrics"]["range1-ramp"].get("wall_time_s"),
            "final_speed_kmh": d["metrics"]["range1-ramp"].get("final_speed_kmh"),
        }
        traces[repr(dt)] = {k: r[k] for k in ("w_out_rad_s", "tq_out_nm")}
        print(f"  dt {dt:g}  range1-ramp {wall:6.2f} s", flush=True)
    # test_timestep.py: a = run at dt, b = run at dt/2, max|a-b| / max|b| < 0.5 %
    for dt in dts:
        half = repr(dt / 2)
        if half not in traces:
            continue
        a, b = traces[repr(dt)], traces[half]
        out[repr(dt)]["halving"] = {
            k: float(np.max(np.abs(a[k] - b[k])) / np.max(np.abs(b[k]))) for k in a}
    return out


def internal_checks(dts: list[float], peer_dts: list[float]) -> dict[str, Any]:
    """The checks with no command: high-load creep, slipping capacity, peer at a chosen dt."""
    out: dict[str, Any] = {"creep_400nm": {}, "slip_capacity": {}, "peer": {}}
    for dt in dts:
        p = Params().replace({"sim": {"dt_s": dt}})
        # test_locked_clutch_creep_at_high_load
        tcu = OpenLoopStroke(lambda t: -0.70, [1, 0, 0, 0, 1, 0], 0.01)
        r = run_rig(p, tcu, duration_s=1.0, initial=InitialState(
            range=1, direction=1, istroke=-0.6), w_in_rad_s=167.55, tq_load_nm=400.0)
        out["creep_400nm"][repr(dt)] = float(np.max(np.abs(r["slip_cl1_rad_s"])))
        # test_slipping_clutch_transmits_its_capacity
        tcu = OpenLoopStroke(lambda t: -0.3, [1, 1, 0, 0, 1, 0], 0.01)
        r = run_rig(p, tcu, duration_s=0.8, initial=InitialState(
            range=1, direction=1, istroke=-0.3), w_in_rad_s=167.55, tq_load_nm=100.0)
        worst, n_slip, sign_ok = 0.0, 0, True
        for cl in ("cl1", "cl2"):
            slipping = (np.abs(r[f"slip_{cl}_rad_s"]) > 0.05) & (r[f"cap_{cl}_nm"] > 10.0)
            n_slip += int(np.count_nonzero(slipping))
            tq, cap = r[f"tq_{cl}_nm"][slipping], r[f"cap_{cl}_nm"][slipping]
            if tq.size:
                worst = max(worst, float(np.max(np.abs(np.abs(tq) - cap) / cap)))
                sign_ok &= bool(np.all(tq * r[f"slip_{cl}_rad_s"][slipping] < 0))
        out["slip_capacity"][repr(dt)] = {"rel": worst, "n_slipping": n_slip,
                                          "opposes_slip": sign_ok}
        print(f"  dt {dt:g}  creep 400 N·m / slipping capacity", flush=True)
    csvs = {"SystemModeler": PEERS / "SystemModeler-5.0_ref.csv",
            "MapleSim": PEERS / "MapleSim-2019_ref.csv"}
    if all(c.exists() for c in csvs.values()):
        for dt in peer_dts:
            res = run_coupled_clutches(dt)
            row: dict[str, Any] = {"wall_s": res.wall_time, "steps": res.steps,
                                   "n_events": len(res.events),
                                   "max_locked_creep": res.max_locked_creep}
            for tool, path in csvs.items():
                cmp = compare_with_reference(res, path)
                row[tool] = {
                    "max_outside_events": max(j.max_outside_events for j in cmp.joints),
                    "max_error": max(j.max_error for j in cmp.joints),
                    "rms_error": max(j.rms_error for j in cmp.joints),
                    "max_event_time_error": cmp.max_event_time_error,
                    "unmatched": len(cmp.unmatched)}
            row["failures"] = peer_failures(row)
            out["peer"][repr(dt)] = row
            print(f"  peer dt {dt:g}  {res.wall_time:6.2f} s", flush=True)
    return out


def paired_walls(tmp: Path, dts: list[float], repeats: int = 3) -> dict[str, Any]:
    """Wall time of launch-15kph (its two 20 s runs), dts interleaved, median of ``repeats``.

    On a shared machine only times taken close together compare; the shift runs above are
    timed one dt after the other and are noisier.
    """
    walls: dict[str, list[float]] = {repr(dt): [] for dt in dts}
    for _ in range(repeats):
        for dt in dts:
            d, _wall = cli_json(["run", "launch-15kph", "--params", str(params_file(tmp, dt)),
                                 "--json", "--no-record"])
            walls[repr(dt)].append(sum(m["wall_time_s"] for m in d["metrics"].values()))
    return {k: {"median_s": float(np.median(v)), "all_s": v} for k, v in walls.items()}


def bare_step(tmp: Path, dts: list[float], n_steps: int = 50_000) -> dict[str, float]:
    """Bare ``mj_step`` µs per step of the exported MJCF at each dt (range 1, loaded)."""
    import mujoco  # noqa: PLC0415

    out = {}
    for dt in dts:
        xml = tmp / f"mjcf_{dt:g}.xml"
        subprocess.run(py() + ["export-mjcf", "--params", str(params_file(tmp, dt)), "--out",
                               str(xml)], check=True, capture_output=True, cwd=ROOT)
        m = mujoco.MjModel.from_xml_path(str(xml))
        d = mujoco.MjData(m)
        for name, cap in (("clutch_CL1", 1700.0), ("clutch_FOR", 1700.0)):
            m.tendon_frictionloss[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, name)] = cap
        d.ctrl[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "drive")] = 167.55
        d.ctrl[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "dyno")] = 100.0
        mujoco.mj_step(m, d, nstep=2000)
        t0 = time.perf_counter()
        mujoco.mj_step(m, d, nstep=n_steps)
        out[repr(dt)] = 1e6 * (time.perf_counter() - t0) / n_steps
    return out


# ---------------------------------------------------------------------------------------------
# comparison
# ---------------------------------------------------------------------------------------------

def _kind(key: str, ref: float) -> str:
    base = key.split(" ", 1)[1] if " " in key else key
    if base in DISCRETE:
        return "discrete"
    if base in INPUTS:
        return "input"
    if base in QUANTISED:
        return "quantised"
    if base in NEAR_ZERO and abs(ref) < NEAR_ZERO[base][0]:
        return "near_zero"
    return "continuous"


def compare_shifts(shifts: dict[str, Any], dts: list[float]) -> list[dict[str, Any]]:
    """One row per (scenario, run label, metric): reference and change at every dt."""
    ref = shifts[repr(REF_DT)]
    rows = []
    for sc, sref in ref.items():
        for label, mref in sref["metrics"].items():
            for key, v0 in mref.items():
                if key in NOT_METRICS or not isinstance(v0, (int, float)) or v0 is None:
                    continue
                kind = _kind(key, v0)
                base = key.split(" ", 1)[1] if " " in key else key
                row: dict[str, Any] = {"scenario": sc, "run": label, "metric": key,
                                       "kind": kind, "ref": v0, "values": {}, "change": {},
                                       "unit_of_change": "", "pass": {}}
                for dt in dts:
                    v = shifts[repr(dt)][sc]["metrics"][label].get(key)
                    row["values"][repr(dt)] = v
                    if v is None or (isinstance(v, float) and math.isnan(v)):
                        row["change"][repr(dt)], row["pass"][repr(dt)] = None, None
                        continue
                    if kind == "discrete":
                        c, ok, unit = v - v0, v == v0, "count"
                    elif kind == "input":
                        c, ok, unit = v - v0, True, "abs (input)"
                    elif kind == "quantised":
                        c = round((v - v0) / PLANT_PERIOD_S)
                        ok, unit = c == 0, "plant periods (1 ms)"
                    elif kind == "near_zero":
                        c, unit = abs(v - v0), f"abs (tol {NEAR_ZERO[base][1]:g})"
                        ok = c <= NEAR_ZERO[base][1]
                    else:
                        c = abs(v - v0) / abs(v0) if v0 != 0 else (0.0 if v == 0 else math.inf)
                        ok, unit = c <= SHIFT_TOL, "relative"
                    row["change"][repr(dt)], row["pass"][repr(dt)] = c, bool(ok)
                    row["unit_of_change"] = unit
                rows.append(row)
    return rows


def compare_replays(rep: dict[str, Any], dts: list[float]) -> list[dict[str, Any]]:
    """Per (run, channel): reference RMS residual and its relative change at every dt."""
    ref = rep[repr(REF_DT)]
    rows = []
    for run, rr in ref.items():
        for ch, c0 in rr["channels"].items():
            row = {"run": run, "channel": ch, "rms_ref": c0["rms"], "nrms_ref": c0["nrms"],
                   "rms_change": {}, "nrms_change_abs": {}}
            for dt in dts:
                c = rep[repr(dt)][run]["channels"][ch]
                row["rms_change"][repr(dt)] = (abs(c["rms"] - c0["rms"]) / c0["rms"]
                                               if c0["rms"] else None)
                row["nrms_change_abs"][repr(dt)] = abs(c["nrms"] - c0["nrms"])
            rows.append(row)
    return rows


def peer_failures(row: dict[str, Any]) -> list[str]:
    """The bounds of tests/model/test_peer_coupled_clutches.py that a peer run misses."""
    fails = [f"{tool} {n} = {row[tool][n]:.3g} > {b:g}" for tool in ("SystemModeler", "MapleSim")
             for n, b in PEER_BOUNDS.items() if n in row[tool] and row[tool][n] > b]
    if row["max_locked_creep"] > PEER_BOUNDS["max_locked_creep"]:
        fails.append(f"max_locked_creep = {row['max_locked_creep']:.3g}")
    if row["n_events"] != 6 or any(row[t]["unmatched"] for t in ("SystemModeler", "MapleSim")):
        fails.append(f"{row['n_events']} events (6 expected)")
    return fails


def decide(cmp_rows: list[dict[str, Any]], ramp: dict[str, Any], internal: dict[str, Any],
           dts: list[float], shift_runs: dict[str, Any]) -> dict[str, Any]:
    """The largest dt that keeps every shift metric and every constraint bound."""
    per_dt: dict[str, Any] = {}
    for dt in dts:
        k = repr(dt)
        fails = [f"{r['scenario']}/{r['run']}/{r['metric']} ({r['kind']}, change "
                 f"{r['change'][k]:.3g} {r['unit_of_change']})"
                 for r in cmp_rows if r["pass"].get(k) is False]
        rr = ramp[k]
        checks = {
            "gear_ratio_rel": rr["gear_ratio_rel_max"],
            "willis_rel": max(rr["willis_ring_rel"], rr["willis_sun2_rel"]),
            "creep_ramp_rad_s": max(rr["creep_cl1_rad_s"], rr["creep_for_rad_s"]),
            "creep_400nm_rad_s": internal["creep_400nm"].get(k, math.nan),
            "slip_capacity_rel": internal["slip_capacity"].get(k, {}).get("rel", math.nan),
            "halving_rel": max(rr["halving"].values()) if "halving" in rr else math.nan,
        }
        bound_fails = [f"{n} = {v:.3g} > {BOUNDS[n]:g}" for n, v in checks.items()
                       if not math.isnan(v) and v > BOUNDS[n]]
        # informational, no test bounds them: the ramp after its start-up transient, and the
        # sub-shift runs (their lock-up) after 10 ms
        a10 = rr["after_10ms"]
        info = {"gear_ratio_rel_ramp_after_10ms": a10["gear_ratio_rel_max"],
                "willis_rel_ramp_after_10ms": max(a10["willis_ring_rel"], a10["willis_sun2_rel"])}
        for sd in shift_runs.get(k, {}).values():
            for lab, c in sd.get("constraints", {}).items():
                info[f"gear_ratio_rel_{lab}"] = c["gear_ratio_rel_max"]
                info[f"t_gear_worst_s_{lab}"] = c["t_gear_worst_s"]
        per_dt[k] = {"shift_failures": fails, "bound_values": checks,
                     "bound_failures": bound_fails, "informational": info,
                     "ok": not fails and not bound_fails}
    cont = [abs(r["change"][repr(FINE_DT)]) for r in cmp_rows
            if r["kind"] == "continuous" and r["change"].get(repr(FINE_DT)) is not None]
    # first-order error (the study shows change ∝ |dt - 1e-4|): the 1e-4 reference is off the
    # dt -> 0 limit by about twice its change to 5e-5
    ref_err = 2 * max(cont) if cont else math.nan
    ok = [dt for dt in dts if per_dt[repr(dt)]["ok"]]
    # the largest dt such that it and every smaller candidate pass
    best = REF_DT
    for dt in sorted(dts):
        if not per_dt[repr(dt)]["ok"]:
            break
        best = dt
    return {"per_dt": per_dt, "passing": ok, "recommended_dt_s": best,
            "ref_dt_error_estimate": ref_err}


# ---------------------------------------------------------------------------------------------
# printing
# ---------------------------------------------------------------------------------------------

def _f(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "ok" if v else "FAIL"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.3g}"
    return str(v)


def print_tables(res: dict[str, Any]) -> None:
    dts = [float(d) for d in res["dts"]]
    hdr = "".join(f"{d:>11g}" for d in dts)
    print("\nshift metrics: worst change per scenario and kind against dt = 1e-4")
    print(f"{'scenario/run':38s}{'kind':12s}{hdr}")
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in res["shift_metrics"]:
        groups.setdefault((f"{r['scenario']}/{r['run']}", r["kind"]), []).append(r)
    for (name, kind), rows in groups.items():
        if kind == "input":
            continue
        cells = []
        for d in dts:
            cs = [abs(r["change"][repr(d)]) for r in rows if r["change"].get(repr(d)) is not None]
            cells.append(f"{max(cs):11.3g}" if cs else f"{'-':>11s}")
        print(f"{name:38s}{kind:12s}{''.join(cells)}")
    print("\nfailing shift metrics per dt")
    for d in dts:
        f = res["decision"]["per_dt"][repr(d)]["shift_failures"]
        print(f"  {d:g}: {len(f)}" + "".join(f"\n     {x}" for x in f[:12]))
    print("\nconstraint and test bounds")
    names = list(BOUNDS)
    print(f"{'check':22s}{'bound':>9s}{hdr}")
    for n in names:
        vals = [res["decision"]["per_dt"][repr(d)]["bound_values"][n] for d in dts]
        print(f"{n:22s}{BOUNDS[n]:9.0e}" + "".join(f"{_f(v):>11s}" for v in vals))
    print("informational (no test bound)")
    info_keys = list(res["decision"]["per_dt"][repr(dts[0])]["informational"])
    for n in info_keys:
        vals = [res["decision"]["per_dt"][repr(d)]["informational"].get(n) for d in dts]
        print(f"{n[:31]:31s}" + "".join(f"{_f(v):>11s}" for v in vals))
    print("\nreplay residuals: largest relative change of a channel's RMS (all channels)")
    print(f"{'run':24s}{hdr}")
    for run in REPLAY_RUNS:
        rows = [r for r in res["replay"] if r["run"] == run]
        print(f"{run:24s}" + "".join(
            f"{max(r['rms_change'][repr(d)] or 0 for r in rows):11.3g}" for d in dts))
    if res["internal"].get("peer"):
        print("\nCoupledClutches peer (worst joint; SystemModeler / MapleSim)")
        print(f"{'dt':>8s} {'outside ev':>21s} {'max':>21s} {'rms':>21s} {'event t':>9s} "
              f"{'creep':>9s} {'wall s':>7s}")
        for d, row in res["internal"]["peer"].items():
            sm, ms = row["SystemModeler"], row["MapleSim"]
            print(f"{float(d):8g} " + " ".join(
                f"{sm[k]:10.3g}/{ms[k]:<10.3g}" for k in ("max_outside_events", "max_error",
                                                          "rms_error"))
                  + f" {max(sm['max_event_time_error'], ms['max_event_time_error']):9.2g}"
                  f" {row['max_locked_creep']:9.2g} {row['wall_s']:7.2f}")
        for d, row in res["internal"]["peer"].items():
            pf = peer_failures(row)
            print(f"  peer dt {float(d):g}: " + ("passes the test bounds" if not pf else
                                                 "; ".join(pf)))
    print(f"\nfirst-order estimate of the 1e-4 reference's own error (2 x change to 5e-5): "
          f"{res['decision'].get('ref_dt_error_estimate', math.nan):.3g} (worst metric)")
    print("\nwall time, s (sum of the shift scenarios' simulate() walls; bare mj_step µs/step)")
    for d in dts:
        sc = res["shift_runs"][repr(d)]
        sim = sum(v for s in sc.values() for v in s["sim_wall_s"].values() if v)
        print(f"  {d:8g}: {sim:7.2f} s   bare {res['bare_step_us'].get(repr(d), math.nan):.2f} "
              "µs/step")
    print(f"\nrecommended dt: {res['decision']['recommended_dt_s']:g} s "
          f"(passing: {', '.join(f'{d:g}' for d in res['decision']['passing'])})")


def markdown(res: dict[str, Any]) -> str:
    """The tables of docs/timestep.md, from a result."""
    dts = [float(d) for d in res["dts"]]
    hdr = "| | " + " | ".join(f"{d:g}" for d in dts) + " |\n|---|" + "---:|" * len(dts) + "\n"
    per = res["decision"]["per_dt"]
    lines = ["**Shift metrics** (worst relative change against dt = 1e-4 over the 5 scenarios, "
             "9 runs, 15 shifts; near-zero metrics as absolute change; event times in plant "
             "periods)\n\n", hdr]

    def worst(kind: str, d: float) -> tuple[float, str]:
        rows = [r for r in res["shift_metrics"] if r["kind"] == kind
                and r["change"].get(repr(d)) is not None]
        if not rows:
            return math.nan, ""
        def size(r: dict[str, Any]) -> float:
            c = abs(r["change"][repr(d)])
            if kind == "near_zero":  # as a fraction of its tolerance (units differ)
                return c / NEAR_ZERO[r["metric"].split(" ", 1)[1]][1]
            return c

        r = max(rows, key=size)
        return size(r), f"{r['scenario']} {r['run']} {r['metric']}"

    cells = [worst("continuous", d) for d in dts]
    lines.append("| worst relative change | " + " | ".join(
        f"{100 * c:.2f} %" for c, _ in cells) + " |\n")
    lines.append("| metrics over 0.5 % | " + " | ".join(
        str(len(per[repr(d)]["shift_failures"])) for d in dts) + " |\n")
    for kind, label in (("near_zero", "near-zero metrics, worst abs change / tolerance"),
                        ("quantised", "event times moved (periods)"),
                        ("discrete", "shift count / final range changed")):
        lines.append(f"| {label} | " + " | ".join(_f(worst(kind, d)[0]) for d in dts) + " |\n")
    lines.append("\n**Per scenario** (worst relative change of a continuous shift metric)\n\n")
    lines.append(hdr)
    for sc in SHIFT_SCENARIOS:
        for lab in res["shift_runs"][repr(REF_DT)][sc]["metrics"]:
            rows = [r for r in res["shift_metrics"] if r["scenario"] == sc and r["run"] == lab
                    and r["kind"] == "continuous"]
            name = sc if lab == sc else f"{sc} ({lab})"
            lines.append(f"| {name} | " + " | ".join(
                f"{100 * max(abs(r['change'][repr(d)]) for r in rows):.2f} %" for d in dts)
                + " |\n")
    lines.append("\n**Bounds of the existing tests** (range1-ramp unless stated)\n\n")
    lines.append("| check (bound) | " + " | ".join(f"{d:g}" for d in dts) + " |\n|---|"
                 + "---:|" * len(dts) + "\n")
    for n, b in BOUNDS.items():
        lines.append(f"| {n} (< {b:g}) | " + " | ".join(
            _f(per[repr(d)]["bound_values"][n]) for d in dts) + " |\n")
    for n in ("gear_ratio_rel_ramp_after_10ms", "gear_ratio_rel_subshift-12-100nm",
              "gear_ratio_rel_subshift-12-300nm"):
        lines.append(f"| {n} (no bound) | " + " | ".join(
            _f(per[repr(d)]["informational"].get(n)) for d in dts) + " |\n")
    lines.append("\n**Replay residuals** (largest relative change of a channel's RMS residual; "
                 "the channel)\n\n" + hdr)
    for run in REPLAY_RUNS:
        rows = [r for r in res["replay"] if r["run"] == run]
        cells = []
        for d in dts:
            r = max(rows, key=lambda r: r["rms_change"][repr(d)] or 0)
            c = r["rms_change"][repr(d)] or 0
            cells.append(f"{100 * c:.2f} % {r['channel']}" if c else "0")
        lines.append(f"| {run} | " + " | ".join(cells) + " |\n")
    if "paired_wall_s" in res:
        pw = res["paired_wall_s"]
        ks = [k for k in res["dts"] if k in pw]
        lines.append("\n**Wall time** (launch-15kph, its two 20 s runs, median of 3 interleaved "
                     "repeats; bare mj_step of the exported MJCF, timed once per dt, noisier)"
                     "\n\n| | " + " | ".join(f"{float(k):g}" for k in ks) + " |\n|---|"
                     + "---:|" * len(ks) + "\n")
        lines.append("| launch-15kph wall s | " + " | ".join(
            f"{pw[k]['median_s']:.2f}" for k in ks) + " |\n")
        lines.append("| relative to 1e-4 | " + " | ".join(
            f"{pw[k]['median_s'] / pw[repr(REF_DT)]['median_s']:.2f}" for k in ks) + " |\n")
        lines.append("| bare mj_step µs/step | " + " | ".join(
            f"{res['bare_step_us'][k]:.1f}" for k in ks) + " |\n")
    if res["internal"].get("peer"):
        lines.append("\n**CoupledClutches peer** (worst joint, SystemModeler / MapleSim; bounds "
                     "1e-4 outside events, 3e-4 max, 2e-5 RMS)\n\n| dt | outside events | "
                     "max | RMS | event time | wall s | test bounds |\n|---:|---:|---:|---:|"
                     "---:|---:|---|\n")
        for d, row in res["internal"]["peer"].items():
            sm, ms = row["SystemModeler"], row["MapleSim"]
            cell = [f"{sm[k]:.2g} / {ms[k]:.2g}" for k in ("max_outside_events", "max_error",
                                                          "rms_error")]
            et = max(sm["max_event_time_error"], ms["max_event_time_error"])
            ok = "pass" if not peer_failures(row) else "fail: " + ", ".join(
                sorted({f.split(" ")[1] for f in peer_failures(row)}))
            lines.append(f"| {float(d):g} | " + " | ".join(cell) + f" | {et:.2g} | "
                         f"{row['wall_s']:.2f} | {ok} |\n")
    return "".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "timestep.json"))
    ap.add_argument("--quick", action="store_true", help="only 1e-4 and 1e-3 (a smoke test)")
    ap.add_argument("--from-json", metavar="F",
                    help="re-analyse and re-print a saved result (no new runs)")
    ap.add_argument("--timing", action="store_true",
                    help="only the paired wall-time measurement, added to the --out file")
    ap.add_argument("--markdown", action="store_true",
                    help="with --from-json: print the tables of docs/timestep.md")
    a = ap.parse_args()
    if a.from_json:
        res = json.loads(Path(a.from_json).read_text(encoding="utf-8"))
        all_dts = [float(d) for d in res["dts"]]
        res["shift_metrics"] = compare_shifts(res["shift_runs"], all_dts)
        res["replay"] = compare_replays(res["replay_runs"], all_dts)
        res["decision"] = decide(res["shift_metrics"], res["constraints"], res["internal"],
                                 all_dts, res["shift_runs"])
        print(markdown(res)) if a.markdown else print_tables(res)
        return
    dts = [REF_DT, 1e-3] if a.quick else list(DTS)
    all_dts = sorted({FINE_DT, *dts})
    if a.timing:
        out = Path(a.out)
        res = json.loads(out.read_text(encoding="utf-8"))
        with tempfile.TemporaryDirectory(prefix="bench_timestep_") as td:
            res["paired_wall_s"] = paired_walls(Path(td), dts)
        out.write_text(json.dumps(res, allow_nan=True), encoding="utf-8")
        for k, v in res["paired_wall_s"].items():
            print(f"  dt {float(k):g}: launch-15kph (2 x 20 s) {v['median_s']:.2f} s wall")
        return
    ramp_dts = sorted({*all_dts, *(d / 2 for d in dts)})
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_timestep_") as td:
        tmp = Path(td)
        print("shift scenarios", flush=True)
        shifts = shift_runs(tmp, all_dts)
        print("replays", flush=True)
        rep = replay_runs(tmp, all_dts)
        print("constraints (range1-ramp)", flush=True)
        ramp = ramp_runs(tmp, ramp_dts)
        print("internal checks", flush=True)
        internal = internal_checks(all_dts, [1e-5, REF_DT, 1e-3] if a.quick else list(PEER_DTS))
        bare = bare_step(tmp, all_dts)
        walls = paired_walls(tmp, dts)
        _, cli_peer_wall = cli_json(["run", "coupled-clutches", "--json"])
    cmp_rows = compare_shifts(shifts, all_dts)
    res = {
        "dts": [repr(d) for d in all_dts], "ref_dt": REF_DT, "shift_tol": SHIFT_TOL,
        "bounds": BOUNDS, "peer_bounds": PEER_BOUNDS,
        "shift_metrics": cmp_rows, "shift_runs": shifts,
        "replay": compare_replays(rep, all_dts), "replay_runs": rep,
        "constraints": ramp, "internal": internal, "bare_step_us": bare,
        "cli_coupled_clutches_wall_s": cli_peer_wall, "paired_wall_s": walls,
        "decision": decide(cmp_rows, ramp, internal, all_dts, shifts),
        "total_wall_s": time.perf_counter() - t0,
    }
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, allow_nan=True), encoding="utf-8")
    print_tables(res)
    print(f"\nwritten {out} ({res['total_wall_s']:.0f} s)")


if __name__ == "__main__":
    main()
