"""Declared calibration of one labelled bench case (issue 11).

    python benchmarks/calibrate_bench_case.py CASE KEY,KEY,... MAX_NFEV SEARCH_EVALS

Replays the three sub-shift runs of ../shared/bench-cases/CASE/ with the nominal parameters,
calibrates the given parameters on them together and prints the fitted values against the
truth INDEX.md gives for case `none` (nominal x (1 + deviation)), the findings and the per-channel
RMS before and after (bar, r/min, N·m). KEY,KEY,... may be DECLARED; bounds as the diagnosis
gives them (``diagnose.declared_parameter``: loss drags 0.25-8x nominal). The diagnosis's
baseline is ``diagnose.DECLARED`` with MAX_NFEV 18 and SEARCH_EVALS 36.

Environment: ``OVR`` a JSON object of parameter overrides for the start model
(``{"clutch": {"ring_time_s": 0.015}}``); ``DUMP`` a path for an ``.npz`` of the weighted
residual, the Jacobian and their layout at the optimum.
"""
import json
import os
import sys
import time

import numpy as np

from hmt_mj.diagnosis.calibrate import Objective, calibrate
from hmt_mj.diagnosis.diagnose import DECLARED, declared_parameter, fit_channels
from hmt_mj.diagnosis.replay import compare, replay
from hmt_mj.io.measurement.readers import load_run
from hmt_mj.params import Params
from hmt_mj.resources import shared_dir

UNIT = {"Pa": 1e-5, "rad/s": 60.0 / (2.0 * np.pi)}
TRUTH = {"clutch.mu": 0.10 * (1 - 0.0375), "clutch.a_dis_s": 0.0728 * (1 - 0.0306),
         "hsu.leakage_m3_s_pa": 3e-12 * (1 + 0.046)}
"""bench-cases/INDEX.md: case none, nominal x (1 + deviation)."""


def show(errs):
    """RMS per channel in bar, r/min and N·m."""
    return {e.channel: round(e.rms * UNIT.get(e.unit, 1.0), 3) for e in errs}


def main() -> None:
    case = sys.argv[1]
    keys = list(DECLARED) if sys.argv[2] == "DECLARED" else sys.argv[2].split(",")
    max_nfev, search = int(sys.argv[3]), int(sys.argv[4])
    names = ["subshift-12-nodelay", "subshift-12-100nm", "subshift-12-300nm"]
    runs = [load_run(shared_dir() / "bench-cases" / case / f"{n}.json") for n in names]
    p0 = Params().replace(json.loads(os.environ["OVR"])) if os.environ.get("OVR") else Params()
    before = [compare(r, replay(r, p0)) for r in runs]
    for r, b in zip(runs, before, strict=True):
        print("before", r.name, show(b), flush=True)
    chans = fit_channels(runs, before)
    print("channels", chans, flush=True)
    fps = [declared_parameter(p0, k) for k in keys]
    t = time.time()
    obj = Objective(runs, p0, fps, channels=chans)
    cal = calibrate(runs, fps, p0, channels=chans, max_nfev=max_nfev, search_evals=search,
                    objective=obj)
    if os.environ.get("DUMP"):
        np.savez(os.environ["DUMP"], res=cal.residual, jac=cal.jac, run=obj.layout.run,
                 chan=obj.layout.chan, x=cal.x, keys=np.array([f.key for f in fps]))
    print("wall", time.time() - t, cal.status, cal.message, flush=True)
    for row in cal.table():
        k = row["parameter"]
        tv = TRUTH.get(k) if case == "none" else None
        extra = ""
        if tv is not None:
            inside = row["ci95_lo"] <= tv <= row["ci95_hi"]
            extra = f" truth {tv:.5g} err {100 * (row['value'] / tv - 1):+.2f}% inside {inside}"
        print(f"{k:32s} {row['value']:.5g} [{row['ci95_lo']:.5g}, {row['ci95_hi']:.5g}] "
              f"bounds [{row['lo']:.4g},{row['hi']:.4g}]{extra}")
    print("findings", cal.findings())
    for r in runs:
        print("after", r.name, show(compare(r, replay(r, cal.params))))


if __name__ == "__main__":
    main()
