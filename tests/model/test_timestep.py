"""The default timestep is converged: halving it changes output speed and torque < 0.5 %."""

from __future__ import annotations

import numpy as np

from hmt_mj.experiments.scenarios import SCENARIOS
from hmt_mj.params import Params


def test_halving_the_timestep():
    p = Params()
    half = p.replace({"sim": {"dt_s": p.sim.dt_s / 2}})
    a = SCENARIOS["range1-ramp"].run(p).runs["range1-ramp"]
    b = SCENARIOS["range1-ramp"].run(half).runs["range1-ramp"]
    for name in ("w_out_rad_s", "tq_out_nm"):
        scale = np.max(np.abs(b[name]))
        assert np.max(np.abs(a[name] - b[name])) / scale < 0.005, name  # issue 2: 0.5 %
