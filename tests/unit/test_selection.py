"""The forward selection's statistics: the stability check's block bootstrap and the condition
number of a fit (issue 12 point 2), on plain-data fit results built by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmt_mj.diagnosis.diagnose import RULE, condition_number, inclusion_frequency

N_BLOCKS = 20
"""0.1 s blocks of one 2 s run."""


def _fit(held: np.ndarray, fit: np.ndarray, k: int) -> dict:
    """A fit result as ``_fit_model`` returns it (only what the bootstrap reads)."""
    return {"ok": True, "held_blocks": held, "fit_blocks": fit[:, None], "keys": ["p"] * k,
            "block_run": np.zeros(held.size), "block_channels": ["tq_out_nm"]}


def test_inclusion_of_an_effect_seen_in_every_block():
    """A candidate that halves the error of every block: every resample selects it (its gain
    is 50 % in any resample, its ΔBIC = m_eff·ln 0.5 + ln m_eff ≪ −10)."""
    base = _fit(np.full(N_BLOCKS, 100.0), np.full(N_BLOCKS, 100.0), 3)
    cand = _fit(np.full(N_BLOCKS, 50.0), np.full(N_BLOCKS, 50.0), 4)
    inc = inclusion_frequency("a", {"a": cand}, base, {"a": ("tq_out_nm",)}, m_eff=200.0)
    assert inc == 1.0


def test_inclusion_of_an_effect_carried_by_one_block():
    """All of the gain in one block of 20 (its error 1000 → 1, every other block 100): the full
    record passes the rule (gain 999/2900 = 34 %), and so does every resample that holds the
    block, but a resample of 20 blocks drawn with replacement misses it with probability
    (19/20)^20 = 0.358: the selection rests on one block, inclusion 0.64 < 0.80."""
    held = np.full(N_BLOCKS, 100.0)
    held[7] = 1000.0
    held_c = np.full(N_BLOCKS, 100.0)
    held_c[7] = 1.0
    base = _fit(held, held, 3)
    cand = _fit(held_c, held_c, 4)
    assert 1.0 - held_c.sum() / held.sum() >= RULE["min_gain_cv"]
    inc = inclusion_frequency("a", {"a": cand}, base, {"a": ("tq_out_nm",)}, m_eff=2000.0,
                              resamples=2000)
    assert inc < RULE["min_inclusion"]
    # binomial standard error of 2000 resamples: √(0.64·0.36/2000) = 0.011
    assert inc == pytest.approx(1.0 - (19 / 20) ** 20, abs=0.035)


def test_inclusion_needs_the_best_gain():
    """Two candidates, one always better: the worse one is never selected."""
    base = _fit(np.full(N_BLOCKS, 100.0), np.full(N_BLOCKS, 100.0), 3)
    good = _fit(np.full(N_BLOCKS, 40.0), np.full(N_BLOCKS, 40.0), 4)
    fair = _fit(np.full(N_BLOCKS, 60.0), np.full(N_BLOCKS, 60.0), 4)
    fits = {"good": good, "fair": fair}
    outs = {"good": ("tq_out_nm",), "fair": ("tq_out_nm",)}
    assert inclusion_frequency("fair", fits, base, outs, m_eff=200.0) == 0.0
    assert inclusion_frequency("good", fits, base, outs, m_eff=200.0) == 1.0


@pytest.mark.parametrize("angle_deg", [90.0, 10.0, 0.1])
def test_condition_number_of_two_columns(angle_deg: float):
    """Two unit columns at angle a: singular values √(1 ± cos a), so the condition number is
    √((1 + cos a)/(1 − cos a)) = cot(a/2); columns of any scale give the same number (they are
    normalised first)."""
    a = math.radians(angle_deg)
    jac = np.array([[1.0, math.cos(a)], [0.0, math.sin(a)], [0.0, 0.0]]) * [1e-6, 3e4]
    assert condition_number(jac) == pytest.approx(1.0 / math.tan(a / 2.0), rel=1e-6)


def test_condition_number_of_dead_and_dependent_columns():
    """A parameter that moves nothing is left out (its infinite interval is a finding of its
    own); two proportional columns are dependent: the number is infinite."""
    assert condition_number(np.array([[1.0, 0.0], [2.0, 0.0]])) == 1.0
    assert condition_number(np.array([[1.0, -2.0], [2.0, -4.0]])) > 1e15
    assert condition_number(np.zeros((5, 0))) == 1.0
