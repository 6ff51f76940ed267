"""The parameter set: one place, SI, every value sourced, bad overrides refused by name."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from hmt_mj.cli.main import main
from hmt_mj.errors import InputError
from hmt_mj.params import Params, load_params


def test_every_field_has_unit_and_source():
    p = Params()
    for sec in dataclasses.fields(p):
        if sec.name == "effects":  # effects carry their own sourced parameters
            continue
        for f in dataclasses.fields(getattr(p, sec.name)):
            assert f.metadata.get("unit"), f"{sec.name}.{f.name} has no unit"
            assert len(f.metadata.get("source", "")) > 5, f"{sec.name}.{f.name} has no source"


def test_paper_values_are_the_defaults():
    # paper (PHYSICS.md §3.1): td_off 0.02 s, td_on 0.07 s, line pressure 20 bar
    p = Params()
    assert p.clutch.td_off_s == 0.02
    assert p.clutch.td_on_s == 0.07
    assert p.supply.line_pressure_pa == 20e5
    # PHYSICS.md §3.3: clutch pack 8 faces, mu 0.1, Ro/Ri 85/65 mm, piston 90/60 mm -> 1.7 kN·m
    assert p.clutch.r_eff_m == pytest.approx(0.0754, abs=1e-4)
    assert p.clutch.torque_per_pa * 20e5 == pytest.approx(1707, rel=2e-3)
    # vehicle 3500 kg, R 0.75 m, final drive 22 -> 4.068 kg·m² at the HMT output (bench JSONs)
    assert p.vehicle.inertia_at_output_kgm2 == pytest.approx(4.068, abs=1e-3)
    # i_mR fixed by the zero-speed stroke 0.87 (paper): -0.5/(0.87·1.25)
    assert p.gears.i_mr == pytest.approx(-0.45977, abs=1e-5)


def write(tmp_path, text):
    f = tmp_path / "over.toml"
    f.write_text(text)
    return f


def test_toml_override_applies(tmp_path):
    p = load_params(write(tmp_path, "[clutch]\nmu = 0.11\n[gears]\nz_s1 = 42\n"))
    assert p.clutch.mu == 0.11
    assert p.gears.z_s1 == 42 and isinstance(p.gears.z_s1, int)
    assert p.hsu == Params().hsu  # untouched sections stay default


@pytest.mark.parametrize(
    ("text", "must_name"),
    [
        ("[clutch]\nmu_static = 0.1\n", "clutch.mu_static"),  # unknown key
        ("[clutches]\nmu = 0.1\n", "clutches"),  # unknown section
        ('[clutch]\nmu = "high"\n', "clutch.mu"),  # wrong type
        ("[inertia]\npump_kgm2 = -0.01\n", "pump_kgm2"),  # negative inertia
        ("[gears]\nz_r = 80.5\n", "gears.z_r"),  # non-integer teeth count
        ("[supply]\nline_pressure_pa = 0\n", "line_pressure_pa"),  # line pressure of zero
        ("[clutch]\nmu = true\n", "clutch.mu"),  # bool is not a number
        ("[clutch]\nr_inner_m = 0.09\n", "r_inner_m"),  # inner radius above outer
    ],
)
def test_bad_override_refused_with_key(tmp_path, text, must_name):
    f = write(tmp_path, text)
    with pytest.raises(InputError) as exc:
        load_params(f)
    msg = str(exc.value)
    assert must_name in msg and str(f) in msg


def test_malformed_toml_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="not valid TOML"):
        load_params(write(tmp_path, "[clutch\nmu = 1"))
    with pytest.raises(InputError, match="cannot read"):
        load_params(tmp_path / "nope.toml")


def test_params_are_frozen():
    p = Params()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.clutch.mu = 0.2  # type: ignore[misc]


def test_cli_params_json(capsys):
    assert main(["params", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["clutch"]["td_on_s"] == {"value": 0.07, "unit": "s",
                                      "source": d["clutch"]["td_on_s"]["source"]}
    assert math.isclose(d["supply"]["line_pressure_pa"]["value"], 2e6)


def test_cli_params_table_and_bad_file(capsys, tmp_path):
    assert main(["params"]) == 0
    out = capsys.readouterr().out
    assert "clutch.a_dis_s" in out and "PHYSICS.md" in out
    f = write(tmp_path, "[hsu]\nleakage = 1\n")
    assert main(["params", "--params", str(f)]) == 2
    assert "hsu.leakage" in capsys.readouterr().err
