"""SSP export that keeps the system: a swapped plant (mapping, units, sign) and a Model Exchange plant
(solver, isolation, logging) survive `cosim export` and re-import bit for bit, results keep the
interface names, and the standard part of the SSD alone is right for other masters.
"""

from __future__ import annotations

import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

import cosim
from conftest import cosim_cli, load_module as _load
from cosim.ssp import import_ssp

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
STOP = 5.6   # the front axle climbs the bump at 5 s: strokes of ~3 cm, every conversion exercised



@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    """examples/thirdparty as a user has it: FMUs in build/, system files, mapping, the road CSV."""
    root = tmp_path_factory.mktemp("tp")
    _load("thirdparty_build_ssp", TP / "build.py").build_all(root / "build")
    csv = (ROOT / "scenarios" / "systems" / "bump_20kmh_inputs.csv").as_posix()
    for name in ("bump_20kmh_pythonfmu.toml", "bump_20kmh_casadi.toml"):
        text = (TP / name).read_text().replace('"../../scenarios/systems/bump_20kmh_inputs.csv"', f'"{csv}"')
        (root / name).write_text(text)
    shutil.copy(TP / "pythonfmu_plant_mapping.toml", root)
    return root


def _same(a, b) -> list[str]:
    assert list(a.columns) == list(b.columns)
    return [c for c in b.columns if not np.array_equal(a[c].to_numpy(), b[c].to_numpy())]


def test_swapped_plant_round_trip_is_bit_identical_in_interface_names(tree, tmp_path):
    proc = cosim_cli("export", str(tree / "bump_20kmh_pythonfmu.toml"), str(tmp_path / "py.ssp"))
    assert proc.returncode == 0, proc.stderr
    assert "warning: component 'plant' answers to its mapping's names in cosim only" in proc.stderr
    toml = cosim.run(tree / "bump_20kmh_pythonfmu.toml", stop_time=STOP, out=tmp_path / "toml")
    ssp = cosim.run(tmp_path / "py.ssp", stop_time=STOP, out=tmp_path / "ssp")
    assert "plant.stroke_fl" in ssp.df.columns and "plant.defl_1" in ssp.df.columns
    assert _same(ssp.df, toml.df) == []
    # the README's comparison by interface names works on the imported system's result
    proc = cosim_cli("compare", str(ssp.csv_path), str(toml.csv_path), "--signals", "plant.stroke_*",
                     "plant.driver_accel_z", "--value-margin", "0", "--abs-margin", "0")
    assert proc.returncode == 0 and "all signals inside the tube" in proc.stdout, proc.stdout + proc.stderr


def test_mapping_becomes_connector_units_and_linear_transformations(tree, tmp_path):
    assert cosim_cli("export", str(tree / "bump_20kmh_pythonfmu.toml"), str(tmp_path / "py.ssp")).returncode == 0
    with zipfile.ZipFile(tmp_path / "py.ssp") as z:
        ssd = z.read("SystemStructure.ssd").decode()
        mapping = z.read("resources/plant.mapping.toml").decode()
    assert re.search(r'<ssd:Connector name="defl_1" kind="output">\s*<ssc:Real unit="mm" />', ssd)
    assert re.search(r'<ssc:Unit name="mm">\s*<ssc:BaseUnit m="1" factor="0.001" />', ssd)
    # mm -> m and the pitch sign travel in the connection; tools must not convert again
    one = re.search(r'startConnector="defl_1" endElement="controller" endConnector="stroke_fl" '
                    r'suppressUnitConversion="true">\s*<ssc:LinearTransformation factor="([^"]+)"', ssd)
    assert one and float(one.group(1)) == pytest.approx(1e-3, rel=1e-15)
    pitch = re.search(r'startConnector="q_cab" endElement="controller" endConnector="cabin_pitch_rate" '
                      r'suppressUnitConversion="true">\s*<ssc:LinearTransformation factor="([^"]+)"', ssd)
    assert pitch and float(pitch.group(1)) == pytest.approx(-np.pi / 180, rel=1e-15)
    assert 'cabin_pitch_rate = { name = "q_cab", scale = -1.0 }' in mapping and 'interface = "cabin_plant"' in mapping
    assert '<cosim:Connection from="plant.stroke_fl" to="controller.stroke_fl"' in ssd


def test_the_standard_part_alone_runs_the_same(tree, tmp_path):
    """What another master reads (no cabin-cosim connections): FMU names, units converted once."""
    assert cosim_cli("export", str(tree / "bump_20kmh_pythonfmu.toml"), str(tmp_path / "py.ssp")).returncode == 0
    src = zipfile.ZipFile(tmp_path / "py.ssp")
    with zipfile.ZipFile(tmp_path / "plain.ssp", "w") as z:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "SystemStructure.ssd":
                data = re.sub(rb"<cosim:System .*?</cosim:System>", b"", data, flags=re.S)
                data = re.sub(rb"<ssd:Annotations>\s*<ssc:Annotation type=\"org.cabin-cosim\">\s*<cosim:Component[^>]*/>"
                              rb"\s*</ssc:Annotation>\s*</ssd:Annotations>", b"", data)
            z.writestr(item, data)
    plain = cosim.load_system(tmp_path / "plain.ssp")
    assert plain.spec.components["plant"].mapping is None
    plain.spec = plain.spec.with_outputs(variables=["plant.defl_1", "plant.q_cab", "controller.force_cmd_fl"])
    a = plain.run(stop_time=STOP, out=tmp_path / "a").df
    b = cosim.run(tree / "bump_20kmh_pythonfmu.toml", stop_time=STOP, out=tmp_path / "b").df
    for col in a.columns:
        assert np.allclose(a[col].to_numpy(), b[col].to_numpy(), rtol=1e-12, atol=1e-12 * np.ptp(b[col])), col
    assert b["plant.defl_1"].abs().max() > 10.0      # mm: a real excitation, converted once, not twice


def test_an_edited_ssd_falls_back_to_its_own_connections(tree, tmp_path, caplog):
    assert cosim_cli("export", str(tree / "bump_20kmh_pythonfmu.toml"), str(tmp_path / "py.ssp")).returncode == 0
    src = zipfile.ZipFile(tmp_path / "py.ssp")
    with zipfile.ZipFile(tmp_path / "edited.ssp", "w") as z:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "SystemStructure.ssd":
                data = data.replace(b'startConnector="w_cab"', b'startConnector="z_cab"', 1)
            z.writestr(item, data)
    with caplog.at_level("WARNING"):
        spec = import_ssp(tmp_path / "edited.ssp")
    assert "connections were edited after cosim exported it" in caplog.text
    assert any(c.source == "plant.z_cab" for c in spec.connections) and spec.components["plant"].mapping is None


def test_model_exchange_settings_survive_and_export_warns(tree, tmp_path):
    text = (tree / "bump_20kmh_casadi.toml").read_text()
    text = re.sub(r"solver_step = 0.0001.*\n", "solver_step = 0.001\nisolate = true\ntimeout = 30.0\nlogging = false\n",
                  text)
    (tree / "casadi_opts.toml").write_text(text)
    proc = cosim_cli("export", str(tree / "casadi_opts.toml"), str(tmp_path / "ca.ssp"))
    assert proc.returncode == 0, proc.stderr
    assert "warning: component 'plant' (CabPlantCasadi.fmu) is Model Exchange only" in proc.stderr
    assert "solver, solver_step, isolate, timeout, logging kept in the org.cabin-cosim annotation" in proc.stderr
    plant = import_ssp(tmp_path / "ca.ssp").components["plant"]
    assert (plant.solver, plant.solver_step, plant.isolate, plant.timeout, plant.logging) == \
        ("rk4", 0.001, True, 30.0, False)
    a = cosim.run(tmp_path / "ca.ssp", stop_time=5.2, out=tmp_path / "a")
    b = cosim.run(tree / "casadi_opts.toml", stop_time=5.2, out=tmp_path / "b")
    assert a.meta["components"]["plant"]["interface"] == "model exchange" and a.meta["components"]["plant"]["isolated"]
    assert _same(a.df, b.df) == []


def test_cvode_settings_survive(tree, tmp_path):
    text = (tree / "bump_20kmh_casadi.toml").read_text()
    text = re.sub(r'solver = "rk4".*\n', 'solver = "cvode"\n', text)
    text = re.sub(r"solver_step = 0.0001.*\n", "tolerance = 1e-08\n", text)
    (tree / "casadi_cvode.toml").write_text(text)
    assert cosim_cli("export", str(tree / "casadi_cvode.toml"), str(tmp_path / "cv.ssp")).returncode == 0
    plant = import_ssp(tmp_path / "cv.ssp").components["plant"]
    assert (plant.solver, plant.tolerance, plant.solver_step) == ("cvode", 1e-08, None)
