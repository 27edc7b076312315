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


def test_cosim_check_reports_and_prints_starter_mapping(tmp_path, third_party_fmus):
    fmu = tmp_path / "faulty.fmu"
    shutil.copy(third_party_fmus["faulty"], fmu)
    proc = cosim_cli("check", str(fmu), "--interface", str(IFACE), "--write-mapping", "map.toml", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "PROBLEM  missing: input 'force'" in proc.stdout
    assert "extra input: 'u'" in proc.stdout
    starter = (tmp_path / "map.toml").read_text()
    assert 'interface = "mini_plant"' in starter and "force = " in starter
    # completed mapping: no problems left, units noted
    (tmp_path / "map.toml").write_text(f'interface = "{IFACE}"\n[variables]\nforce = "u"\nstroke = "y"\n'
                                       'pitch = "fail_time"\n')
    proc = cosim_cli("check", str(fmu), "--mapping", "map.toml", cwd=tmp_path)
    assert "wrong causality: 'pitch' must be an output" in proc.stdout and proc.returncode == 1
    (tmp_path / "map.toml").write_text(f'interface = "{IFACE}"\n[variables]\nforce = "u"\nstroke = "y"\n'
                                       'pitch = "count"\n')
    proc = cosim_cli("check", str(fmu), "--mapping", "map.toml", cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout


def test_cosim_check_bad_input(tmp_path):
    proc = cosim_cli("check", "nothing.fmu", "--interface", str(IFACE), cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.startswith("error: FMU not found")


def test_mapping_unit_without_interface_converts(tmp_path):
    """A mapping may declare the FMU variable's unit even without an interface."""
    a = PythonComponent("a", outputs={"y": 5.0}, initial=lambda i, s: {"y": 5.0}, step=lambda t, h, i, s: {"y": 5.0})
    sys_ = System.from_components([a, sink("m")], [Connection("a.dist", "dst.u")], stop=0.2, step=0.1)
    sys_.spec = sys_.spec.with_component("a", mapping={"variables": {"dist": {"name": "y", "unit": "mm"}}})
    assert sys_.run(out=tmp_path).df["dst.z"].iloc[-1] == pytest.approx(0.005)
