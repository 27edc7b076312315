"""Unit-aware connections and name/unit mappings onto a published interface."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from conftest import cosim_cli
from cosim import PythonComponent, System, ValidationError
from cosim.system import Connection
from cosim.units import KNOWN_UNITS, UnitMismatch, conversion

IFACE = Path(__file__).parent / "data" / "interfaces" / "mini_plant.toml"


def test_conversion_factors():
    assert conversion(KNOWN_UNITS["mm"], KNOWN_UNITS["m"]) == (1e-3, 0.0)
    s, o = conversion(KNOWN_UNITS["deg"], KNOWN_UNITS["rad"])
    assert math.isclose(s, math.pi / 180)
    s, o = conversion(KNOWN_UNITS["degC"], KNOWN_UNITS["K"])
    assert (s, o) == (1.0, 273.15)
    with pytest.raises(UnitMismatch, match="cannot be converted"):
        conversion(KNOWN_UNITS["N"], KNOWN_UNITS["m"])


def source(unit: str, value: float = 1000.0):
    return PythonComponent("src", outputs={"y": value}, units={"y": unit},
                           initial=lambda i, s: {"y": value}, step=lambda t, h, i, s: {"y": value})


def sink(unit: str | None):
    return PythonComponent("dst", inputs={"u": 0.0}, outputs={"z": 0.0}, units={"u": unit} if unit else {},
                           step=lambda t, h, i, s: {"z": i["u"]})


def test_connection_converts_units_automatically(tmp_path):
    sys_ = System.from_components([source("mm"), sink("m")], [Connection("src.y", "dst.u")], stop=0.2, step=0.1)
    df = sys_.run(out=tmp_path).df
    assert df["dst.z"].iloc[-1] == pytest.approx(1.0)


def test_explicit_scale_applies_after_unit_conversion(tmp_path):
    sys_ = System.from_components([source("kN", 2.0), sink("N")], [Connection("src.y", "dst.u", -1.0, 5.0)],
                                  stop=0.2, step=0.1)
    assert sys_.run(out=tmp_path).df["dst.z"].iloc[-1] == pytest.approx(-2000.0 + 5.0)


def test_dimension_mismatch_is_an_error_before_time_zero():
    sys_ = System.from_components([source("N"), sink("m")], [Connection("src.y", "dst.u")], stop=0.2, step=0.1)
    with pytest.raises(ValidationError, match="unit dimension mismatch: N .* cannot be converted to m"):
        sys_.validate()


def test_unknown_unit_needs_explicit_scale(tmp_path):
    sys_ = System.from_components([source("furlong"), sink("m")], [Connection("src.y", "dst.u")], stop=0.2, step=0.1)
    with pytest.raises(ValidationError, match="cannot convert 'furlong' to 'm'"):
        sys_.validate()
    sys_ = System.from_components([source("furlong", 1.0), sink("m")], [Connection("src.y", "dst.u", 201.168)],
                                  stop=0.2, step=0.1)
    assert sys_.run(out=tmp_path).df["dst.z"].iloc[-1] == pytest.approx(201.168)


def foreign_plant():
    """A 'third-party' plant with its own names, mm / deg / kN and the opposite pitch sign."""
    def step(t, h, i, s):
        f_kN = i["f"]
        return {"s1": 2.0 * f_kN, "theta": -math.degrees(0.01)}
    return PythonComponent("plant", inputs={"f": 0.0}, outputs={"s1": 0.0, "theta": 0.0},
                           units={"f": "kN", "s1": "mm", "theta": "deg"}, step=step)


def controller():
    return PythonComponent("ctrl", outputs={"force": 1500.0}, units={"force": "N"},
                           initial=lambda i, s: {"force": 1500.0}, step=lambda t, h, i, s: {"force": 1500.0})


def mapped_system(mapping) -> System:
    sys_ = System.from_components([controller(), foreign_plant()], [Connection("ctrl.force", "plant.force")],
                                  stop=0.2, step=0.1, outputs=["plant.stroke", "plant.pitch", "plant.force"])
    sys_.spec = sys_.spec.with_component("plant", mapping=mapping)
    return sys_


def test_mapping_renames_converts_units_and_flips_sign(tmp_path):
    mapping = {"interface": str(IFACE), "variables": {"force": "f", "stroke": "s1",
                                                      "pitch": {"name": "theta", "scale": -1.0}}}
    df = mapped_system(mapping).run(out=tmp_path).df
    last = df.iloc[-1]
    assert last["plant.force"] == pytest.approx(1500.0)          # recorded in interface units (N)
    assert last["plant.stroke"] == pytest.approx(2.0 * 1.5 * 1e-3)  # 1.5 kN -> 3 mm -> 0.003 m
    assert last["plant.pitch"] == pytest.approx(0.01)             # -(-0.573 deg) in rad


def test_mapping_file_reused_and_problems_listed(tmp_path):
    (tmp_path / "map.toml").write_text(f'interface = "{IFACE}"\n[variables]\nforce = "ff"\nstrok = "s1"\n'
                                       'pitch = {{ name = "theta", scale = -1.0 }}\n'.replace("{{", "{").replace("}}", "}"))
    sys_ = mapped_system(str(tmp_path / "map.toml"))
    sys_.spec = sys_.spec.with_component("plant", base_dir=tmp_path)
    with pytest.raises(ValidationError) as err:
        sys_.validate()
    text = str(err.value)
    assert "has no variable 'ff'" in text and "did you mean 'f'" in text
    assert "'strok' is not in interface 'mini_plant'" in text and "did you mean 'stroke'" in text


def test_mapping_dimension_mismatch(tmp_path):
    mapping = {"interface": str(IFACE), "variables": {"force": "f", "stroke": "theta", "pitch": "s1"}}
    with pytest.raises(ValidationError, match="unit dimension mismatch"):
        mapped_system(mapping).validate()


def _iface(tmp_path, pitch_required: bool = True) -> Path:
    text = IFACE.read_text()
    if not pitch_required:
        text = text.replace('description = "pitch angle, + nose down"', 'description = "pitch angle, + nose down"\nrequired = false')
    path = tmp_path / "mini.toml"
    path.write_text(text)
    return path


def test_cosim_check_reports_and_prints_starter_mapping(tmp_path, third_party_fmus):
    fmu = tmp_path / "faulty.fmu"
    shutil.copy(third_party_fmus["faulty"], fmu)
    iface = _iface(tmp_path, pitch_required=False)
    proc = cosim_cli("check", str(fmu), "--interface", str(iface), "--write-mapping", "map.toml", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "PROBLEM  missing: input 'force'" in proc.stdout
    assert "extra input: 'u'" in proc.stdout
    starter = (tmp_path / "map.toml").read_text()
    assert 'interface = "mini.toml"' in starter and 'force = "TODO"' in starter
    # the starter as written is not a mapping yet: every TODO is a problem
    proc = cosim_cli("check", str(fmu), "--mapping", "map.toml", cwd=tmp_path)
    assert proc.returncode == 1 and "PROBLEM  'force' is not mapped yet (TODO)" in proc.stdout
    head = f'interface = "{iface}"\n[variables]\n'
    cases = {
        'force = "u"\nstroke = { name = "y", unit = "m" }\n':
            "'force' -> 'u': 'u' declares no unit and the mapping gives none; the interface wants N",
        'force = { name = "u", unit = "N" }\nstroke = { name = "y", unit = "m" }\npitch = "fail_time"\n':
            "'pitch' -> 'fail_time': the interface needs an output, 'fail_time' is a parameter",
        'force = { name = "u", unit = "N" }\nstroke = { name = "y", unit = "m" }\npitch = "count"\n':
            "'pitch' -> 'count': the interface needs a Real variable, 'count' is of type Integer",
    }
    for body, message in cases.items():
        (tmp_path / "map.toml").write_text(head + body)
        proc = cosim_cli("check", str(fmu), "--mapping", "map.toml", cwd=tmp_path)
        assert proc.returncode == 1 and f"PROBLEM  {message}" in proc.stdout, proc.stdout
    (tmp_path / "map.toml").write_text(head + 'force = { name = "u", unit = "N" }\nstroke = { name = "y", unit = "m" }\n')
    proc = cosim_cli("check", str(fmu), "--mapping", "map.toml", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout
    assert "missing (optional): output 'pitch'" in proc.stdout


def test_cosim_check_bad_input(tmp_path):
    proc = cosim_cli("check", "nothing.fmu", "--interface", str(IFACE), cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.startswith("error: FMU not found")


def test_mapping_unit_without_interface_converts(tmp_path):
    """A mapping may declare the FMU variable's unit even without an interface."""
    a = PythonComponent("a", outputs={"y": 5.0}, initial=lambda i, s: {"y": 5.0}, step=lambda t, h, i, s: {"y": 5.0})
    sys_ = System.from_components([a, sink("m")], [Connection("a.dist", "dst.u")], stop=0.2, step=0.1)
    sys_.spec = sys_.spec.with_component("a", mapping={"variables": {"dist": {"name": "y", "unit": "mm"}}})
    assert sys_.run(out=tmp_path).df["dst.z"].iloc[-1] == pytest.approx(0.005)


# ------------------------------------------------------------------------------------------------
# the one resolver: mistakes a mapping cannot get past (validate, run and cosim check alike)


def _validate_problems(mapping) -> str:
    with pytest.raises(ValidationError) as err:
        mapped_system(mapping).validate()
    return str(err.value)


def test_unknown_unit_is_an_error_with_or_without_a_scale():
    for entry in ({"name": "theta", "unit": "degps"}, {"name": "theta", "unit": "degps", "scale": -1.0}):
        text = _validate_problems({"interface": str(IFACE), "variables": {"force": "f", "stroke": "s1",
                                                                          "pitch": entry}})
        assert "'pitch' -> 'theta': unknown unit 'degps' (did you mean 'deg/s'?)" in text


def test_a_mapping_unit_must_not_contradict_the_fmu():
    text = _validate_problems({"interface": str(IFACE), "variables": {
        "force": "f", "stroke": {"name": "s1", "unit": "m"}, "pitch": {"name": "theta", "scale": -1.0}}})
    assert "the mapping says unit 'm' but the FMU declares 'mm' for 's1'" in text
    assert text.count("\n") == 0, text      # reported once, not again by the uses of plant.stroke


def test_one_fmu_variable_cannot_play_two_names():
    text = _validate_problems({"interface": str(IFACE), "variables": {"force": "f", "stroke": "s1",
                                                                      "pitch": {"name": "s1", "scale": -1.0}}})
    assert "'s1' plays 'stroke' and 'pitch': one FMU variable can play only one interface name" in text


def test_unconfirmed_guess_blocks_the_run_until_edited(tmp_path):
    mapping = {"interface": str(IFACE), "variables": {"force": "f", "stroke": {"name": "s1", "confirmed": False},
                                                      "pitch": {"name": "theta", "scale": -1.0}}}
    assert "'stroke' -> 's1': unconfirmed guess (confirmed = false)" in _validate_problems(mapping)
    mapping["variables"]["stroke"] = {"name": "s1"}
    assert mapped_system(mapping).run(out=tmp_path).complete


def test_mapping_properties_are_checked_against_the_interface(tmp_path):
    (tmp_path / "mini.toml").write_text(IFACE.read_text() + '\n[[properties]]\nname = "free_travel"\nunit = "m"\n'
                                        'description = "free stroke"\n')
    variables = {"force": "f", "stroke": "s1", "pitch": {"name": "theta", "scale": -1.0}}
    ok = {"interface": str(tmp_path / "mini.toml"), "variables": variables, "properties": {"free_travel": 0.04}}
    assert mapped_system(ok).run(out=tmp_path / "ok").complete
    bad = {**ok, "properties": {"free_travl": 0.04}}
    assert "properties.free_travl is not a property of interface 'mini_plant'; did you mean 'free_travel'?" \
        in _validate_problems(bad)


def test_check_and_validate_print_the_same_message(tmp_path, third_party_fmus):
    """The mistakes of issue 13 that check and validate used to judge differently."""
    shutil.copy(third_party_fmus["faulty_real"], tmp_path / "plant.fmu")
    iface = _iface(tmp_path, pitch_required=False)
    good = 'force = { name = "u", unit = "N" }\nstroke = { name = "y", unit = "m" }\n'
    mistakes = {   # mapping body -> the message both must print
        good + 'strok = "y"\n': "'strok' is not in interface 'mini_plant'; did you mean 'stroke'?",
        'force = { name = "uu", unit = "N" }\nstroke = { name = "y", unit = "m" }\n':
            "'force' -> 'uu': the FMU has no variable 'uu'; did you mean 'u'?",
        'force = { name = "u", unit = "N" }\nstroke = { name = "y", unit = "degps", scale = -1.0 }\n':
            "'stroke' -> 'y': unknown unit 'degps'",
        good + 'pitch = { name = "y", unit = "rad" }\n': "'y' plays 'stroke' and 'pitch'",
    }
    system = ('[experiment]\nstop = 0.1\nstep = 0.01\n[components.plant]\nfmu = "plant.fmu"\nmapping = "map.toml"\n'
              '[[inputs]]\nconstant = 1.0\nto = "plant.force"\n')
    (tmp_path / "system.toml").write_text(system)
    for body, message in mistakes.items():
        (tmp_path / "map.toml").write_text(f'interface = "{iface}"\n[variables]\n' + body)
        check = cosim_cli("check", "plant.fmu", "--mapping", "map.toml", cwd=tmp_path)
        validate = cosim_cli("validate", "system.toml", cwd=tmp_path)
        assert check.returncode == 1 and f"PROBLEM  {message}" in check.stdout, check.stdout
        assert validate.returncode == 2 and f"components.plant.mapping: {message}" in validate.stderr, validate.stderr
    (tmp_path / "map.toml").write_text(f'interface = "{iface}"\n[variables]\n' + good)
    assert cosim_cli("check", "plant.fmu", "--mapping", "map.toml", cwd=tmp_path).returncode == 0
    assert cosim_cli("validate", "system.toml", cwd=tmp_path).returncode == 0


def test_guesses_only_among_compatible_variables():
    """A guess is never of another dimension or causality, never one FMU variable twice; descriptions count."""
    from cosim.fmu import Variable
    from cosim.mapping import guess_mapping, load_interface

    def var(name, causality, unit, description=""):
        return Variable(name, 0, "Real", "real", causality, "continuous", None, 0.0, unit, description)
    iface = load_interface(IFACE)
    fmu = {v.name: v for v in [
        var("stroke_acc", "output", "m/s2", "stroke acceleration"),     # name fits, dimension does not
        var("stroke", "input", "m", "stroke demand"),                   # name fits, causality does not
        var("y7", "output", None, "corner stroke, + extension [mm]"),   # only the description says it
        var("F_up", "input", "kN", "actuator force, + up"),
        var("ang", "output", "deg", "pitch angle, + nose up"),
    ]}
    guesses = guess_mapping(iface, fmu, {}, list(iface.variables))
    assert guesses["stroke"].target == "y7" and guesses["stroke"].unit == "mm"
    assert guesses["force"].target == "F_up"
    assert guesses["pitch"].target == "ang" and guesses["pitch"].flip     # nose up vs nose down: scale = -1
    assert len({g.target for g in guesses.values()}) == len(guesses)
