"""The prescribed-stroke plate (hmt_mj.plant.swash.PrescribedStroke) of a replay on the measured
stroke: it hands the loop its trajectory one plant period ahead, as the plate's servo does."""

from __future__ import annotations

import numpy as np
import pytest

from hmt_mj.errors import InputError
from hmt_mj.plant.swash import PrescribedStroke


def test_steps_through_the_trajectory_and_holds_its_end() -> None:
    s = np.array([-0.72, -0.71, -0.70, 1.5])  # the last beyond the plate's end stop: clipped
    plate = PrescribedStroke(s, 1e-3)
    assert plate.x == -0.72 and plate.v == 0.0
    out = [plate.step(0.3) for _ in range(5)]
    assert out == [-0.71, -0.70, 1.0, 1.0, 1.0]  # sample i + 1 at step i, then held
    assert plate.u == 0.3  # recorded, drives nothing
    assert plate.v == 0.0 and plate.x == plate.y == 1.0


@pytest.mark.parametrize("bad, needle", [
    (np.array([]), "non-empty"), (np.array([0.0, np.nan]), "finite"),
    (np.zeros((2, 2)), "1-D")])
def test_bad_trajectory_is_refused(bad: np.ndarray, needle: str) -> None:
    with pytest.raises(InputError, match=f"istroke: .*{needle}"):
        PrescribedStroke(bad, 1e-3)


def test_bad_period_is_refused() -> None:
    with pytest.raises(InputError, match="dt_s: must be > 0"):
        PrescribedStroke(np.zeros(3), 0.0)
