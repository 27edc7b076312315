"""Wrong mappings are caught before a run: by `cosim check` (names, units, causality) or by
`cosim check --probe` (behaviour: signs, corners, unit factors), on the project's third-party plants.

The plants (examples/thirdparty/): a pythonfmu plant in mm / deg / kN with pitch + nose up and
unit definitions, the same plant as a generic exporter writes it (numbered ports, no units), a
CasADi FMI 3 Model Exchange plant, and our own plant. Every mistake below is one a user made in
issue 13 or one the issue lists.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from conftest import cosim_cli
from cosim.mapping import load_interface
from cosim.probe import Plant, dominant_mode, probe
from tests.conftest import load_module as _load

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
MAPPING = TP / "pythonfmu_plant_mapping.toml"
GENERIC_MAPPING = TP / "generic_plant_mapping.toml"



tp_build = _load("thirdparty_build_probe", TP / "build.py")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    return tp_build.build_all(tmp_path_factory.mktemp("probe_fmus"))


def edited(tmp_path: Path, source: Path, replace: dict[str, str], name: str = "map.toml") -> Path:
    """A copy of a mapping with whole lines replaced (key -> new line), as a user edits it."""
    lines = source.read_text().splitlines()
    for key, line in replace.items():
        hits = [i for i, text in enumerate(lines) if text.split("=")[0].strip() == key]
        assert hits, key
        lines[hits[0]] = line
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def run_probe(fmu: Path, mapping: Path | None, **kw):
    return probe(Plant(fmu=fmu, interface=load_interface("cabin_plant"),
                       mapping=str(mapping) if mapping else None, **kw))


# ------------------------------------------------------------------------------------------------
# correct plants pass, and the probe measures what the equations say


@pytest.mark.parametrize("plant, mapping", [("pythonfmu", MAPPING), ("generic", GENERIC_MAPPING)])
def test_a_correct_mapping_has_no_findings(fmus, plant, mapping, tmp_path):
    proc = cosim_cli("check", str(fmus[plant]), "--mapping", str(mapping), "--probe", cwd=tmp_path, timeout=300)
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 finding(s): the plant behaves as the interface says" in proc.stdout
    # the actuators carry the weight (springs unloaded at nominal height): the controller's default
    assert "[properties] carry_static_weight = true" in proc.stdout
    # static corner stiffness: a rigid cab on four 60 kN/m springs, a force at one corner
    # (heave + roll + pitch compliance of the corner, README's equations) -> about 73.9 kN/m
    for value in re.findall(r"-> stroke_\w\w ([\d.]+) kN/m", proc.stdout):
        assert float(value) == pytest.approx(73.8, rel=0.01)
    assert "lowest modes seen: cab roll 1.20 Hz" in proc.stdout


def test_casadi_model_exchange_plant_passes(fmus, tmp_path):
    proc = cosim_cli("check", str(fmus["casadi"]), "--probe", "--solver-step", "0.001", cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 finding(s)" in proc.stdout


def test_our_plant_modes_match_its_linear_model():
    """The modes the probe fits agree with the README's eigenfrequencies (active cab, linearised)."""
    from fmus.registry import cabin_plant

    report = run_probe(cabin_plant("2.0"), None)
    assert report.ok, report.text()
    assert report.properties == {"carry_static_weight": True}
    expected = {"cab roll": 1.07, "cab pitch": 2.46, "cab heave": 2.63}   # README, "The plant and the controller"
    for name, hz in expected.items():
        assert report.modes[name][0] == pytest.approx(hz, rel=0.03), name


def test_preloaded_springs_give_the_other_controller_setting(fmus):
    report = run_probe(fmus["pythonfmu"], MAPPING, parameters={"spring_preload": True})
    assert report.ok, report.text()
    assert report.properties == {"carry_static_weight": False}
    assert "holds its nominal height" in report.text() and "carry_static_weight = false" in report.text()


# ------------------------------------------------------------------------------------------------
# wrong mappings caught by the behaviour


def test_pitch_rate_sign_flipped(fmus, tmp_path):
    mapping = edited(tmp_path, MAPPING, {"cabin_pitch_rate": 'cabin_pitch_rate = "q_cab"'})
    proc = cosim_cli("check", str(fmus["pythonfmu"]), "--mapping", str(mapping), "--probe", cwd=tmp_path, timeout=300)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "0 problem(s)" in proc.stdout                      # names and units are fine: only behaviour tells
    assert "the sign of cabin_pitch_rate is flipped (it moved the wrong way in 9 of 9 experiments)" in proc.stdout


def test_front_force_commands_swapped(fmus, tmp_path):
    mapping = edited(tmp_path, MAPPING, {"force_cmd_fl": 'force_cmd_fl = "F_cmd_2"', "force_cmd_fr": 'force_cmd_fr = "F_cmd_1"'})
    report = run_probe(fmus["pythonfmu"], mapping)
    assert not report.ok
    assert "force inputs swapped: force_cmd_fl and force_cmd_fr act on each other's corner" in "\n".join(report.fixes)


def test_front_strokes_swapped(fmus, tmp_path):
    mapping = edited(tmp_path, MAPPING, {"stroke_fl": 'stroke_fl = "defl_2"', "stroke_fr": 'stroke_fr = "defl_1"'})
    report = run_probe(fmus["pythonfmu"], mapping)
    assert "outputs swapped: stroke_fl and stroke_fr" in "\n".join(report.fixes), report.text()


def test_millimetres_declared_as_metres(fmus, tmp_path):
    """The generic plant declares no units: only the magnitudes can tell mm from m."""
    mapping = edited(tmp_path, GENERIC_MAPPING, {f"stroke_{c}": f'stroke_{c} = {{ name = "y{i}", unit = "m" }}'
                                                 for i, c in enumerate(("fl", "fr", "rl", "rr"), start=1)})
    proc = cosim_cli("check", str(fmus["generic"]), "--mapping", str(mapping), "--probe", cwd=tmp_path, timeout=300)
    assert proc.returncode == 1 and "0 problem(s)" in proc.stdout, proc.stdout
    out = proc.stdout
    assert "stroke_rate_fl = 0.001 x d/dt stroke_fl: their units disagree (off by x1/1000" in out
    assert "static stiffness force_cmd_fl -> stroke_fl is 73.8 N/m, outside the plausible" in out
    assert "x1000 would put it in range: mm or kN declared as m or N" in out


def test_one_stroke_in_millimetres_declared_as_metres(fmus, tmp_path):
    mapping = edited(tmp_path, GENERIC_MAPPING, {"stroke_fl": 'stroke_fl = { name = "y1", unit = "m" }'})
    report = run_probe(fmus["generic"], mapping)
    assert any(f.startswith("the unit or scale of stroke_fl is wrong") and "x1000" in f for f in report.fixes), \
        report.text()
    assert not report.swaps            # one stroke too large is a unit mistake, not swapped corners


def test_stroke_rate_mapped_to_an_acceleration(fmus, tmp_path):
    """Without units in the FMU the mapping's claim (mm/s) passes check; the behaviour does not."""
    mapping = edited(tmp_path, GENERIC_MAPPING, {"stroke_rate_fl": 'stroke_rate_fl = { name = "y19", unit = "mm/s" }',
                                                 "cabin_accel_z": ""})
    report = run_probe(fmus["generic"], mapping)
    assert any(f.startswith("stroke_rate_fl does not behave like the rate of stroke_fl") for f in report.findings), \
        report.text()


def test_force_in_kilonewtons_declared_as_newtons(fmus, tmp_path):
    """The plant runs away under the static command; the probe says so instead of crashing."""
    mapping = edited(tmp_path, GENERIC_MAPPING, {f"force_cmd_{c}": f'force_cmd_{c} = {{ name = "u{i}", unit = "N" }}'
                                                 for i, c in enumerate(("fl", "fr", "rl", "rr"), start=1)})
    report = run_probe(fmus["generic"], mapping)
    text = report.text()
    assert not report.ok and "rest_command" in report.failed, text
    assert "the static stiffness is implausible" in text and "force_cmd_fl" in text


# ------------------------------------------------------------------------------------------------
# wrong mappings caught by cosim check already (the FMU declares its units)


@pytest.mark.parametrize("replace, message", [
    ({"stroke_fl": 'stroke_fl = { name = "defl_1", unit = "m" }'},
     "'stroke_fl' -> 'defl_1': the mapping says unit 'm' but the FMU declares 'mm'"),
    ({"stroke_rate_fl": 'stroke_rate_fl = "az_cab"'},
     "'stroke_rate_fl' -> 'az_cab': unit dimension mismatch: m/s2 [m·s^-2] cannot be converted to m/s"),
    ({"stroke_fr": 'stroke_fr = "defl_1"'}, "'defl_1' plays 'stroke_fl' and 'stroke_fr'"),
    ({"cabin_pitch_rate": 'cabin_pitch_rate = { name = "q_cab", unit = "degps", scale = -1.0 }'},
     "'cabin_pitch_rate' -> 'q_cab': unknown unit 'degps' (did you mean 'deg/s'?)"),
    ({"cabin_roll_rate": 'cabin_roll_rate = { name = "p_cab", confirmed = false }'},
     "'cabin_roll_rate' -> 'p_cab': unconfirmed guess (confirmed = false)"),
])
def test_wrong_mappings_caught_by_check(fmus, tmp_path, replace, message):
    mapping = edited(tmp_path, MAPPING, replace)
    proc = cosim_cli("check", str(fmus["pythonfmu"]), "--mapping", str(mapping), "--probe", cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout
    assert f"PROBLEM  {message}" in proc.stdout
    assert "probe skipped: fix the problems above first" in proc.stdout


def test_the_starter_mapping_of_a_generic_plant_is_right_but_unconfirmed(fmus, tmp_path):
    """Guessed from the descriptions alone (numbered ports, no units): every guess right, none trusted."""
    proc = cosim_cli("check", str(fmus["generic"]), "--write-mapping", "start.toml", cwd=tmp_path)
    assert proc.returncode == 1
    starter = (tmp_path / "start.toml").read_text()
    completed = GENERIC_MAPPING.read_text()
    for line in completed.splitlines():
        if " = { name = " in line and not line.startswith("#"):
            name, entry = line.split(" = ", 1)
            assert f"{name} = {entry[:-2]}, confirmed = false }}" in starter, line
    proc = cosim_cli("check", str(fmus["generic"]), "--mapping", "start.toml", cwd=tmp_path)
    assert proc.returncode == 1 and proc.stdout.count("unconfirmed guess") == 40, proc.stdout


# ------------------------------------------------------------------------------------------------
# the mode fit


def test_dominant_mode_of_a_known_response():
    t = np.arange(0.0, 3.0, 1e-3)
    after = t - 0.5
    y = np.where(after >= 0, np.exp(-0.1 * 2 * math.pi * 1.5 * after) * np.sin(2 * math.pi * 1.5 * math.sqrt(0.99) * after)
                 + 0.2 * np.exp(-0.3 * 2 * math.pi * 4.0 * after) * np.sin(2 * math.pi * 4.0 * math.sqrt(0.91) * after), 0)
    f, zeta = dominant_mode(t, y, 0.5)
    assert f == pytest.approx(1.5, rel=1e-3) and zeta == pytest.approx(0.1, rel=1e-2)
