"""Unit tests of the MPI hysteresis operators, model, inverse and streaming form."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hmt_mj.errors import InputError
from hmt_mj.physics.hysteresis import (
    MPIModel,
    admissible_memory_error,
    dead_zone,
    dead_zone_bank,
    load,
    mpi_from_params,
    nccp,
    play,
    play_bank,
    rms,
    superposition,
)

# Round-trip tolerance: the task asks for 1e-9; PHYSICS.md §2.6 reports 2.6e-14 / 5e-15.
RT_TOL = 1e-9
# Streaming vs vectorised agreement required by the task.
STREAM_TOL = 1e-12


def _naive_play(u: np.ndarray, r: np.ndarray, z0: np.ndarray) -> np.ndarray:
    """The recursion of PHYSICS.md §2.1, literally."""
    out = np.empty((u.size, r.size))
    y = z0.astype(float).copy()
    for k in range(u.size):
        y = np.maximum(u[k] - r, np.minimum(u[k] + r, y))
        out[k] = y
    return out


def _random_walk(n: int, seed: int, step: float = 0.02, bound: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(np.cumsum(rng.normal(0.0, step, n)), -bound, bound)


def _loop(amplitude: float = 1.0, n: int = 10_001) -> np.ndarray:
    """0 → A → 0 ramp, sampled so that u = A/2 is hit exactly on both branches."""
    return np.concatenate((np.linspace(0, amplitude, n), np.linspace(amplitude, 0, n)[1:]))


@pytest.fixture(scope="module")
def model() -> MPIModel:
    return mpi_from_params()


@pytest.fixture(scope="module")
def memory(model: MPIModel) -> np.ndarray:
    """A non-zero admissible memory: the play states after an earlier excursion."""
    z0 = model.memory_after(np.array([0.0, 0.7, 0.2, 0.5, 0.47]))
    assert np.ptp(z0) > 0 and np.all(z0 != 0)
    return z0


# ---------------------------------------------------------------------------------------------
# play operator, PHYSICS.md §2.1
# ---------------------------------------------------------------------------------------------


def test_play_zero_threshold_is_identity() -> None:
    u = _random_walk(500, 1)
    # §2.1: r = 0 makes the play the identity.
    np.testing.assert_array_equal(play(u, 0.0, z0=0.3), u)


def test_play_initial_dead_band_and_reversal() -> None:
    r = 0.04
    u = np.concatenate((np.linspace(0, 0.5, 501), np.linspace(0.5, 0.3, 201)[1:]))
    y = play(u, r)
    # §2.1: from z0 = 0 with u rising, y = 0 until u = r, then y = u − r.
    assert np.all(y[u <= r] == 0.0)
    rising = u[:501] > r
    np.testing.assert_allclose(y[:501][rising], u[:501][rising] - r, atol=1e-15)
    # §2.1: after a reversal the output is held until the input has moved 2r.
    down = u[501:]
    held = down > 0.5 - 2 * r
    np.testing.assert_array_equal(y[501:][held], 0.5 - r)
    np.testing.assert_allclose(y[501:][~held], down[~held] + r, atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(
    u=st.lists(st.floats(-2, 2, allow_nan=False), min_size=1, max_size=300),
    r=st.floats(0, 0.5),
    z0=st.floats(-2, 2),
)
def test_play_bounded_by_threshold(u: list[float], r: float, z0: float) -> None:
    y = play(np.array(u), r, z0)
    # §2.1: |y − u| ≤ r always.
    assert np.all(np.abs(y - np.array(u)) <= r + 1e-12)


@settings(max_examples=60, deadline=None)
@given(
    u=st.lists(st.floats(-2, 2, allow_nan=False), min_size=1, max_size=200),
    z0=st.floats(-0.05, 0.05),
)
def test_play_bank_equals_recursion_bitwise(u: list[float], z0: float) -> None:
    r = np.linspace(0, 0.1, 11)
    uu = np.array(u)
    # §2.1 recursion; the turning-point/scan algorithm only selects values, so it is exact.
    np.testing.assert_array_equal(play_bank(uu, r, z0), _naive_play(uu, r, np.full(11, z0)))


@pytest.mark.parametrize("n", [1, 2, 3, 70, 5000])  # both the loop (≤64 anchors) and scan paths
def test_play_bank_equals_recursion_long(n: int) -> None:
    r = np.linspace(0, 0.1, 11)
    z0 = np.linspace(0.05, -0.05, 11)  # admissible: neighbours differ by exactly Δr
    for u in (_random_walk(n, n), np.round(_random_walk(n, n + 1), 1), _loop(0.6, n)):
        np.testing.assert_array_equal(play_bank(u, r, z0), _naive_play(u, r, z0))


def test_play_rate_independent() -> None:
    # §2.1: only the order of the input values matters, not their timing. Resampling a
    # piecewise-linear path between its own knots leaves the output at the knots unchanged.
    knots = np.array([0.0, 0.6, 0.1, 0.45, -0.3, 0.2, 0.19, 0.8])
    fine = np.interp(np.linspace(0, knots.size - 1, 7001), np.arange(knots.size), knots)
    r = np.linspace(0, 0.1, 11)
    np.testing.assert_array_equal(play_bank(fine, r)[::1000], play_bank(knots, r))
    # and holding a value (repeated samples) changes nothing either
    np.testing.assert_array_equal(play_bank(np.repeat(knots, 5), r)[4::5], play_bank(knots, r))


def test_play_rejects_bad_input() -> None:
    with pytest.raises(InputError, match="u: non-finite value"):
        play(np.array([0.0, np.nan]), 0.1)
    with pytest.raises(InputError, match="r: thresholds"):
        play_bank(np.zeros(3), [-0.1])


# ---------------------------------------------------------------------------------------------
# dead zones and superposition, §2.2
# ---------------------------------------------------------------------------------------------


def test_dead_zone_definition() -> None:
    z = np.linspace(-1, 1, 201)
    # §2.2 (16): max(z − d, 0) for d > 0, z for d = 0, min(z − d, 0) for d < 0.
    np.testing.assert_array_equal(dead_zone(z, 0.3), np.maximum(z - 0.3, 0))
    np.testing.assert_array_equal(dead_zone(z, 0.0), z)
    np.testing.assert_array_equal(dead_zone(z, -0.3), np.minimum(z + 0.3, 0))
    np.testing.assert_array_equal(dead_zone_bank(z, [-0.3, 0, 0.3])[:, 2], dead_zone(z, 0.3))


def test_model_s_equals_superposition_and_slopes(model: MPIModel) -> None:
    z = np.linspace(-1.2, 1.2, 2401)
    np.testing.assert_allclose(model.S(z), superposition(z, model.d, model.w_s), atol=1e-15)
    # §2.2: on [d_i, d_{i+1}] (positive side) the slope is Σ_{j=0..i} w_sj: here
    # 0.15 on [0, 0.012], 1.0 on [0.012, 0.9], 0.95 beyond (weights of §2.6).
    for a, b, slope in ((0.001, 0.011, 0.15), (0.02, 0.8, 1.0), (0.95, 1.1, 0.95)):
        assert (model.S(b) - model.S(a)) / (b - a) == pytest.approx(slope, abs=1e-12)


# ---------------------------------------------------------------------------------------------
# closed-form inverse, §2.6 round trips
# ---------------------------------------------------------------------------------------------


def test_loading_curve_and_its_inverse(model: MPIModel) -> None:
    inv = model.inverse()
    # §2.6 check 1: r_i' = φ(r_i) ...
    np.testing.assert_allclose(inv.r, model.loading_curve(np.array(model.r)), atol=1e-15)
    # ... and φ⁻¹(φ(x)) = x (§2.6 reports 1e-15) ...
    x = np.linspace(0, 1.2, 1201)
    np.testing.assert_allclose(inv.loading_curve_inverse(model.loading_curve(x)), x, atol=RT_TOL)
    # ... and Σw_h'·Σw_h = 1 (the slope of the last segment inverts).
    assert sum(inv.w_h) * sum(model.w_h) == pytest.approx(1.0, abs=1e-12)


def test_dead_zone_inverse_round_trip(model: MPIModel) -> None:
    inv = model.inverse()
    z = np.linspace(-1.2, 1.2, 4801)
    # §2.6 check 2: S'[S[z]] = z on [−1.2, 1.2] (reported 9e-16).
    np.testing.assert_allclose(inv.S(model.S(z)), z, atol=RT_TOL)
    np.testing.assert_allclose(model.S(inv.S(z)), z, atol=RT_TOL)


def test_inverse_after_model_nonzero_memory(model: MPIModel, memory: np.ndarray) -> None:
    u = _random_walk(20_000, 3, bound=1.1)
    y = model(u, memory)
    # §2.6 check 3: Γ⁻¹[Γ[u]] = u, random walk, admissible non-zero memory (reported 2.6e-14).
    assert np.max(np.abs(model.inverse()(y, memory) - u)) < RT_TOL


def test_model_after_inverse_nonzero_memory(model: MPIModel, memory: np.ndarray) -> None:
    y_d = 0.8 * np.sin(np.linspace(0, 12 * np.pi, 12_000)) + 0.1
    # §2.6 check 4: Γ[Γ⁻¹[y_d]] = y_d for a sine (reported 5e-15).
    assert np.max(np.abs(model(model.inverse()(y_d, memory), memory) - y_d)) < RT_TOL


def test_inverse_memory_is_admissible(model: MPIModel, memory: np.ndarray) -> None:
    inv = model.inverse()
    # §2.1: admissibility of the translated memory for the inverse thresholds r'.
    assert admissible_memory_error(inv.r, model.inverse_memory(memory)) is None
    assert inv.inverse() is model


def test_inadmissible_memory_raises(model: MPIModel) -> None:
    # |z0_4 − z0_3| = 0.1 > |r_4 − r_3| = 0.01: the worst pair is named (§2.1)
    z0 = np.array([0.0, 0.0, 0.0, 0.0, 0.1])
    with pytest.raises(InputError, match=r"z0: inadmissible initial memory: \|z0\[3\] − z0\[4\]\|"):
        model(np.zeros(10), z0)
    with pytest.raises(InputError, match="inadmissible"):
        model.inverse()(np.zeros(10), z0)
    with pytest.raises(InputError, match="inadmissible"):
        model.stream(z0)
    with pytest.raises(InputError, match="z0: expected 5 play states"):
        model(np.zeros(10), np.zeros(3))


def test_inadmissible_memory_breaks_round_trip(model: MPIModel) -> None:
    # §2.1: an inconsistent z0 makes the inverse inexact during the first transient (§2.1
    # reports 6e-3 for a random z0). Bypass the check with the raw operators to show it.
    u = _random_walk(2000, 5)
    z_bad = np.array([0.0, 0.3, -0.2, 0.1, 0.0])
    assert admissible_memory_error(model.r, z_bad) is not None
    w = np.array(model.w_h)
    y = model.S(play_bank(u, model.r, z_bad) @ w)
    z_inv = np.cumsum(w) * z_bad + np.concatenate((np.cumsum((w * z_bad)[::-1])[::-1][1:], [0]))
    inv = model.inverse()
    u_back = play_bank(inv.S(y), inv.r, z_inv) @ np.array(inv.w_h)
    assert np.max(np.abs(u_back - u)) > 1e-4
    # the same with an admissible memory is exact (§2.6 check 3)
    z_good = model.memory_after(np.array([0.0, -0.4, 0.3]))
    assert np.max(np.abs(inv(model(u, z_good), z_good) - u)) < RT_TOL


def test_non_invertible_play_weights_raise() -> None:
    bad = MPIModel(r=[0, 0.01, 0.02], w_h=[0.1, -0.2, 0.5], d=[0.0], w_s=[1.0])
    # §2.5/§2.6: partial sums of w_h must be > 0; 0.1 − 0.2 < 0 at index 1.
    with pytest.raises(InputError, match=r"w_h\[1\]: not invertible, partial sum"):
        bad.inverse()
    with pytest.raises(InputError, match=r"w_h\[0\]"):
        MPIModel(r=[0, 0.01], w_h=[0.0, 1.0], d=[0.0], w_s=[1.0]).check_invertible()


def test_non_invertible_dead_zone_weights_raise() -> None:
    # §2.2/§2.6: segment slopes of S must be > 0; 1.0 − 1.2 < 0 beyond d[2] = 0.5.
    bad = MPIModel(r=[0.0], w_h=[1.0], d=[-0.5, 0.0, 0.5], w_s=[0.1, 1.0, -1.2])
    with pytest.raises(InputError, match=r"w_s\[2\]: not invertible"):
        bad.inverse()
    bad_neg = MPIModel(r=[0.0], w_h=[1.0], d=[-0.5, 0.0, 0.5], w_s=[-1.0, 1.0, 0.1])
    with pytest.raises(InputError, match=r"w_s\[0\]: not invertible"):
        bad_neg.check_invertible()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"r": [0.01, 0.02, 0.03]}, r"r\[0\]: the first play threshold must be 0"),
        ({"r": [0.0, 0.02, 0.01]}, "r: thresholds must be strictly increasing"),
        ({"w_h": [1.0]}, "w_h: 1 weights for 3 thresholds"),
        ({"d": [0.1], "w_s": [1.0]}, "d: the dead-zone thresholds must contain 0"),
        ({"d": [0.0, -0.1], "w_s": [1.0, 1.0]}, "d: thresholds must be strictly increasing"),
        ({"w_s": [1.0, np.nan]}, "w_s: non-finite"),
    ],
)
def test_model_validation(kwargs: dict, match: str) -> None:
    base = {"r": [0.0, 0.01, 0.02], "w_h": [0.2, 0.3, 0.5], "d": [0.0, 0.1], "w_s": [1.0, 0.1]}
    with pytest.raises(InputError, match=match):
        MPIModel(**{**base, **kwargs})


# ---------------------------------------------------------------------------------------------
# streaming form
# ---------------------------------------------------------------------------------------------


def test_stream_equals_vectorised(model: MPIModel, memory: np.ndarray) -> None:
    u = _random_walk(5000, 7, bound=1.1)
    y = model(u, memory)
    fwd = model.stream(memory)
    y_s = np.array([fwd.step(float(x)) for x in u])
    # task: the streaming form gives the vectorised numbers to 1e-12
    assert np.max(np.abs(y_s - y)) < STREAM_TOL
    inv = model.inverse().stream(memory)
    u_s = np.array([inv.step(float(x)) for x in y])
    assert np.max(np.abs(u_s - model.inverse()(y, memory))) < STREAM_TOL
    assert np.max(np.abs(u_s - u)) < RT_TOL
    np.testing.assert_allclose(fwd.memory, model.memory_after(u, memory), atol=STREAM_TOL)
    fwd.reset()
    np.testing.assert_array_equal(fwd.memory, memory)



# ---------------------------------------------------------------------------------------------
# NCCP and RMS, §2.7
# ---------------------------------------------------------------------------------------------


def test_nccp_identity_and_gain() -> None:
    x = np.sin(np.linspace(0, 20, 3001)) + 0.3
    # §2.7: NCCP(x, x) = 1 and a pure gain error a gives min(a, 1/a): NCCP(x, 1.05x) = 1/1.05.
    assert nccp(x, x) == pytest.approx(1.0, abs=1e-12)
    assert nccp(x, 1.05 * x) == pytest.approx(1 / 1.05, abs=1e-12)
    assert nccp(1.05 * x, x) == pytest.approx(1 / 1.05, abs=1e-12)
    # the maximum over lags: a delayed copy of a long zero-padded pulse still scores ≈ 1
    pulse = np.zeros(400)
    pulse[100:200] = 1.0
    assert nccp(pulse, np.roll(pulse, 17)) == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(InputError, match="differ in length"):
        nccp(x, x[:-1])


def test_rms() -> None:
    assert rms(np.array([3.0, -3.0, 3.0, -3.0])) == pytest.approx(3.0)


# ---------------------------------------------------------------------------------------------
# default parameter set, §2.6 / §3.1
# ---------------------------------------------------------------------------------------------


def test_default_dead_band(model: MPIModel) -> None:
    u = np.linspace(0, 1, 100_001)
    slope = np.gradient(model(u), u)
    # dead band = command at which the initial loading curve reaches 90 % of its slope at
    # u = 0.5; paper §3.1: output flat until ≈ 0.04; §2.6: 0.040. Tolerance 0.005 (task).
    dead_band = u[np.argmax(slope >= 0.9 * slope[50_000])]
    assert dead_band == pytest.approx(0.04, abs=0.005)
    # and the output there is still small (≤ 0.01) — "stays flat"
    assert model(np.array([0.0, 0.04]))[-1] < 0.01


def test_default_gap_plateau_and_peak(model: MPIModel) -> None:
    u = _loop(1.0)
    y = model(u)
    mid_up, mid_down, end = 5000, 15000, u.size - 1
    assert u[mid_up] == u[mid_down] == 0.5
    # §3.1: rising/falling branch difference 0.05 (§2.6 measures 0.049); tolerance 0.01 (task).
    assert y[mid_down] - y[mid_up] == pytest.approx(0.05, abs=0.01)
    # §3.1: 0.016 held at command 0 after the down-ramp (§2.6: 0.014); tolerance 0.004 (task).
    assert y[end] == pytest.approx(0.016, abs=0.004)
    # §2.6: output 0.96 at u = 1, "lower than the command" (§3.1).
    assert y[10_000] == pytest.approx(0.96, abs=0.005)


def test_default_odd_symmetry(model: MPIModel, memory: np.ndarray) -> None:
    u = _random_walk(3000, 11)
    # §2.4: mirrored plays and dead zones make Γ odd: Γ[−u; −z0] = −Γ[u; z0].
    np.testing.assert_allclose(model(-u, -memory), -model(u, memory), atol=1e-15)


# ---------------------------------------------------------------------------------------------
# save / load
# ---------------------------------------------------------------------------------------------


def test_save_load_round_trip(tmp_path: Path, model: MPIModel) -> None:
    path = tmp_path / "mpi.json"
    model.save(path)
    assert load(path) == model
    assert MPIModel.load(path) == model


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        ({"format": "hmt-mpi/2"}, "format: expected 'hmt-mpi/1'"),
        ({"drop": "w_s"}, "w_s: missing key"),
        ({"extra": 1}, "extra: unknown key"),
        ({"w_h": "abc"}, "w_h: expected a list of numbers"),
        ({"r": [0.0, 0.2, 0.1, 0.3, 0.4]}, "r: thresholds must be strictly increasing"),
    ],
)
def test_load_rejects_bad_file(
    tmp_path: Path, model: MPIModel, content: object, match: str
) -> None:
    path = tmp_path / "bad.json"
    if isinstance(content, str):
        path.write_text(content)
    else:
        data = model.to_dict()
        assert isinstance(content, dict)
        data.pop(content.pop("drop", None), None)
        data.update(content)
        path.write_text(json.dumps(data))
    with pytest.raises(InputError, match=match) as exc:
        load(path)
    assert str(path) in str(exc.value)


def test_load_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="cannot read MPI model file"):
        load(tmp_path / "absent.json")


@pytest.mark.parametrize("istroke, u", [(-0.72, -0.73977), (0.5, 0.52), (0.45, 0.47), (0.01, 0.0)])
def test_state_at_holds_the_output_under_the_given_command(model, istroke, u):
    # Inside the loop at u (all four are: the branch gap there is ~0.05, PHYSICS.md §3.1), a
    # measured run's first command and stroke fix a memory (the replay started
    # the bench's -0.72 stroke off by assuming a monotone approach): in it, the command gives
    # the stroke, and holding the command keeps it (the operator is rate-independent).
    z = model.state_at(istroke, u)
    y = model.apply(np.full(50, u), z)
    np.testing.assert_allclose(y, istroke, atol=1e-9)
    # the memory is admissible (|z_i − z_j| <= |r_i − r_j|, PHYSICS.md §2.1): the inverse is exact
    assert admissible_memory_error(model.r, z) is None


def test_state_at_outside_the_loop_keeps_the_closest_end(model):
    # a stroke the command cannot hold from any turning point: the nearest reachable one
    z = model.state_at(0.9, 0.0)
    y = float(model.apply(np.array([0.0]), z)[-1])
    reach = [float(model.apply(np.array([0.0]), model.memory_after(np.array([0.0, a, 0.0])))[-1])
             for a in (-1.0, 1.0)]
    assert y == pytest.approx(max(reach))
