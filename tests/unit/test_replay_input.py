"""A run too short for a replay is refused, naming the minimum (hmt_mj.diagnosis.replay)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hmt_mj.cli.main import main
from hmt_mj.diagnosis.replay import MIN_REPLAY_SAMPLES, replay, rig_params, smooth_speed
from hmt_mj.errors import InputError
from hmt_mj.io.measurement import MeasuredRun, RunDescription, save_run
from hmt_mj.io.measurement.description import Rig
from hmt_mj.params import Params
from hmt_mj.units import RPM_TO_RAD_S

RATE_HZ = 1000.0  # the bench's sampling rate (shared/bench/*.json: sample_rate_hz)


def short_run(n: int) -> MeasuredRun:
    """A valid run of ``n`` samples with the set points a replay needs (w_in, tq_load)."""
    t = np.round(np.arange(n) / RATE_HZ, 6)
    return MeasuredRun(
        name=f"short{n}",
        description=RunDescription(experiment="short", sample_rate_hz=RATE_HZ),
        channels={
            "time_s": t,
            "w_in_rad_s": np.full(n, 1600.0 * RPM_TO_RAD_S),  # the bench's nominal input speed
            "tq_load_nm": np.full(n, 100.0),
            "u_stroke": np.full(n, -0.74),
        },
    )


def test_minimum_is_where_smooth_speed_starts_filtering() -> None:
    # The reason for MIN_REPLAY_SAMPLES (its docstring): below it the input speed is not filtered.
    rng = np.random.default_rng(0)
    for n, filtered in ((MIN_REPLAY_SAMPLES - 1, False), (MIN_REPLAY_SAMPLES, True)):
        w = 167.6 + 0.05 * rng.standard_normal(n)  # ~1600 r/min, 0.05 rad/s (~0.5 r/min) noise
        assert (not np.array_equal(smooth_speed(w, RATE_HZ), w)) is filtered, n


# 3: the corrupted bench file of the issue; MIN_REPLAY_SAMPLES - 1: the longest refused.
@pytest.mark.parametrize("n", [3, MIN_REPLAY_SAMPLES - 1])
def test_short_run_is_refused_naming_the_minimum(n: int) -> None:
    with pytest.raises(InputError) as info:
        replay(short_run(n))
    msg = str(info.value)
    for needle in (f"'short{n}'", f"{n} samples", "too short", "MIN_REPLAY_SAMPLES = 16"):
        assert needle in msg, msg  # 16: MIN_REPLAY_SAMPLES, smooth_speed's threshold (above)


def test_cli_replay_of_a_3_sample_file_fails_naming_the_minimum(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _json, data = save_run(short_run(3), tmp_path / "short3", "csv")  # 3: the file
    assert main(["replay", str(data)]) == 2  # 2: hmt-mj's exit status for an HmtError
    err = capsys.readouterr().err
    assert "short3" in err and "3 samples" in err and "MIN_REPLAY_SAMPLES = 16" in err, err


@pytest.mark.parametrize("scale", [1.0, 0.951, 1.05])
def test_the_rig_emulates_its_declared_inertia_times_its_tolerance(scale: float) -> None:
    # 4.068 kg·m²: the inertia the bench runs declare (shared/bench/*.json, rig); 0.951: the
    # emulated inertia of bench-cases/hsu_leak_growth (INDEX.md: J_veh_scale -4.91 %)
    run = short_run(MIN_REPLAY_SAMPLES)
    run = MeasuredRun(name=run.name, channels=run.channels, description=RunDescription(
        experiment="short", sample_rate_hz=RATE_HZ, rig=Rig(vehicle_inertia_kgm2=4.068)))
    base = Params().replace({"vehicle": {"mass_kg": 3000.0, "rig_inertia_scale": scale}})
    p = rig_params(run, base)
    assert p.vehicle.inertia_at_output_kgm2 == pytest.approx(4.068 * scale, rel=1e-12)
    assert p.vehicle.tire_radius_m == base.vehicle.tire_radius_m  # the speed conversion kept
    # without a declared inertia the parameter's own vehicle stays (ours is not a rig)
    assert rig_params(short_run(MIN_REPLAY_SAMPLES), base) is base


def test_the_input_speed_is_the_one_input_a_fit_may_name() -> None:
    # the replay's PI speed loop makes the input speed's dips the model's own (REPLAYED_INPUTS);
    # every other input is played back, so fitting it would compare the run with itself
    from hmt_mj.diagnosis.replay import FIT_CHANNELS, OUTPUT_CHANNELS, fit_si_name
    assert fit_si_name("w_in_rpm", "x") == fit_si_name("w_in_rad_s", "x") == "w_in_rad_s"
    assert fit_si_name("tq_out_nm", "x") == "tq_out_nm"
    assert FIT_CHANNELS == (*OUTPUT_CHANNELS, "w_in_rad_s")
    for name in ("tq_load_nm", "u_stroke", "cmd_cl1"):
        with pytest.raises(InputError) as info:
            fit_si_name(name, "calibrate: channels")
        msg = str(info.value)
        assert msg.startswith(f"calibrate: channels: {name!r}") and "w_in_rpm" in msg, msg
