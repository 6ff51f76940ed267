"""Unit tests of the MPI identification (PHYSICS.md §2.4–§2.5)."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np
import pytest

from hmt_mj.analysis.identify import (
    MIN_SAMPLES,
    IdentificationResult,
    identify_mpi,
    ramp_test_input,
)
from hmt_mj.errors import InputError
from hmt_mj.physics.hysteresis import mpi_from_params, nccp, rms
from hmt_mj.resources import shared_dir

SHARED = shared_dir() or Path("shared-not-found")
BENCH_CSV = SHARED / "bench" / "hyst-ramp-40s.csv"

# Paper (PHYSICS.md §3.1): "NCCP = 0.99 over 0–150 s". The RMS bound 0.025 is half the
# paper's 0.05 loop width (task spec); §2.5 reports 0.0021 on synthetic data.
NCCP_MIN = 0.99
RMS_MAX = 0.025
# PHYSICS.md §2.5: synthetic bench data noise σ = 0.002.
NOISE = 0.002
# Paper §3.1: ramp period T = 40 s, amplitudes 1/0.8/0.6/0.4, fit over 0–150 s; 1 kHz like
# the bench records (MEASUREMENT_FORMAT.md, bench/INDEX.md).
AMPS_ID = (1.0, 0.8, 0.6, 0.4)
AMPS_HELD_OUT = (0.9, 0.5, 0.7, 0.3)  # task: a different amplitude sequence
PERIOD_S, DURATION_S, DT_S = 40.0, 150.0, 1e-3
# Task: identifying a 150 s, 1 kHz record takes ≤ 5 s on the dev machine.


def _record(amps: tuple[float, ...], seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t, u = ramp_test_input(amps, period_s=PERIOD_S, duration_s=DURATION_S, dt_s=DT_S)
    y = mpi_from_params()(u) + np.random.default_rng(seed).normal(0.0, NOISE, u.size)
    return t, u, y


@pytest.fixture(scope="module")
def synthetic() -> tuple[IdentificationResult, float]:
    t, u, y = _record(AMPS_ID, seed=1)
    t0 = time.perf_counter()
    res = identify_mpi(u, y, time_s=t)
    return res, time.perf_counter() - t0


def test_ramp_test_input_shape() -> None:
    t, u = ramp_test_input(AMPS_ID, period_s=PERIOD_S, duration_s=DURATION_S, dt_s=DT_S)
    assert t.size == 150_001 and t[-1] == pytest.approx(150.0)
    # 0 → 1 → 0 in the first 40 s, peak 0.4 at t = 140 s (paper §3.1 ramp test)
    assert u[20_000] == pytest.approx(1.0) and u[40_000] == pytest.approx(0.0)
    assert u[140_000] == pytest.approx(0.4)


def test_identify_synthetic(synthetic: tuple[IdentificationResult, float]) -> None:
    res, _ = synthetic  # its wall time is a benchmark (benchmarks/bench_identify.py)
    assert res.n_samples == 150_001
    assert res.nccp >= NCCP_MIN
    assert res.rms_error <= RMS_MAX
    assert res.max_error >= res.rms_error
    res.model.check_invertible()


def test_identify_synthetic_held_out(synthetic: tuple[IdentificationResult, float]) -> None:
    res, _ = synthetic
    t, u, y = _record(AMPS_HELD_OUT, seed=2)
    y_hat = res.model(u)
    assert nccp(y, y_hat) >= NCCP_MIN
    assert rms(y_hat - y) <= RMS_MAX


def test_identified_model_is_odd_and_invertible(
    synthetic: tuple[IdentificationResult, float],
) -> None:
    model = synthetic[0].model
    u = np.clip(np.cumsum(np.random.default_rng(3).normal(0, 0.02, 4000)), -1, 1)
    # PHYSICS.md §2.4: the negative side is the mirror image (paper: "the same").
    np.testing.assert_allclose(model(-u), -model(u), atol=1e-12)
    # §2.6 round trip on the identified model (task tolerance 1e-9).
    assert np.max(np.abs(model.inverse()(model(u)) - u)) < 1e-9


def test_identify_with_dt_and_without_refinement() -> None:
    t, u, y = _record(AMPS_ID, seed=4)
    res = identify_mpi(u[::10], y[::10], dt_s=0.01, refine=False)
    # §2.5: the error model alone reached NCCP 0.99998, RMS 0.0021 at Ts = 10 ms.
    assert not res.refined
    assert res.nccp >= NCCP_MIN and res.rms_error <= RMS_MAX


def _read_bench(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader)
        cols = [header.index(c) for c in ("time_s", "u_stroke", "istroke")]
        data = np.array([[float(row[c]) for c in cols] for row in reader])
    return data[:, 0], data[:, 1], data[:, 2]


@pytest.mark.slow  # 150 s record; identification is checked fast on synthetic records
@pytest.mark.skipif(not BENCH_CSV.exists(), reason=f"bench record {BENCH_CSV} not present")
def test_identify_bench_record() -> None:
    t, u, y = _read_bench(BENCH_CSV)
    res = identify_mpi(u, y, time_s=t)
    # paper §3.1: NCCP 0.99 over 0–150 s; RMS bound from the task (half the 0.05 width).
    assert res.n_samples == t.size
    assert res.nccp >= NCCP_MIN
    assert res.rms_error <= RMS_MAX


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------


def _small() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(1000) * 0.01
    u = np.interp(t, [0, 5, 10], [0, 1, 0])
    return t, u, mpi_from_params()(u)


def test_rejects_short_record() -> None:
    t, u, y = _small()
    n = MIN_SAMPLES - 1
    with pytest.raises(InputError, match=f"record too short: {n} samples.*at least {MIN_SAMPLES}"):
        identify_mpi(u[:n], y[:n], time_s=t[:n])


def test_rejects_monotone_command() -> None:
    t, u, y = _small()
    with pytest.raises(InputError, match="u: no reversal"):
        identify_mpi(t / 10, y, time_s=t)


def test_rejects_non_increasing_time() -> None:
    t, u, y = _small()
    t = t.copy()
    t[500] = t[499]
    with pytest.raises(InputError, match="time_s: not strictly increasing at sample 500"):
        identify_mpi(u, y, time_s=t)


@pytest.mark.parametrize("which", ["u", "y", "time_s"])
def test_rejects_nan(which: str) -> None:
    t, u, y = _small()
    arrays = {"u": u.copy(), "y": y.copy(), "time_s": t.copy()}
    arrays[which][123] = np.nan
    with pytest.raises(InputError, match=f"{which}: NaN or infinite value at sample 123"):
        identify_mpi(arrays["u"], arrays["y"], time_s=arrays["time_s"])


def test_rejects_bad_arguments() -> None:
    t, u, y = _small()
    with pytest.raises(InputError, match="exactly one of time_s"):
        identify_mpi(u, y)
    with pytest.raises(InputError, match="exactly one of time_s"):
        identify_mpi(u, y, time_s=t, dt_s=0.01)
    with pytest.raises(InputError, match="dt_s: sample time"):
        identify_mpi(u, y, dt_s=0.0)
    with pytest.raises(InputError, match="differ in length"):
        identify_mpi(u, y[:-1], dt_s=0.01)
    with pytest.raises(InputError, match="y: the measured output is constant"):
        identify_mpi(u, np.zeros_like(y), dt_s=0.01)
