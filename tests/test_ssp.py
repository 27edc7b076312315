"""SSP 1.0 export and import: a system exported by cosim runs in cosim and in ecospy with the same results."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

import cosim
from conftest import cosim_cli
from cosim.ssp import NS, import_ssp


def test_export_then_import_runs_identically(oscillator_dir):
    proc = cosim_cli("export", "system.toml", "osc.ssp", "--set", "position.x0=2.0", cwd=oscillator_dir)
    assert proc.returncode == 0, proc.stderr
    with zipfile.ZipFile(oscillator_dir / "osc.ssp") as z:
        names = set(z.namelist())
        ssd = z.read("SystemStructure.ssd").decode()
    assert {"SystemStructure.ssd", "resources/position.fmu", "resources/velocity.fmu"} <= names
    assert NS["ssd"] in ssd and 'name="x0"' in ssd
    spec = import_ssp(oscillator_dir / "osc.ssp")
    assert spec.experiment.step == 0.001 and spec.experiment.order == ("position", "velocity")
    a = cosim.run(oscillator_dir / "osc.ssp", out=oscillator_dir / "a").df
    sys_ = cosim.load_system(oscillator_dir / "system.toml")
    sys_.set("position.x0", 2.0)      # the .ssp keeps the recorded columns and interval (cabin-cosim annotation)
    b = sys_.run(out=oscillator_dir / "b").df
    assert a["position.x"].iloc[0] == 2.0
    assert np.array_equal(a["position.x"].to_numpy(), b["position.x"].to_numpy())


def test_ecospy_runs_the_exported_ssp_like_cosim_jacobi(oscillator_dir):
    ecospy = pytest.importorskip("ecospy")
    assert cosim_cli("export", "system.toml", "osc.ssp", cwd=oscillator_dir).returncode == 0
    ours = cosim.load_system(oscillator_dir / "system.toml").run(algorithm="jacobi", out=oscillator_dir / "j").df
    xs = []
    with ecospy.EcosSimulation(ssp_path=str(oscillator_dir / "osc.ssp"), step_size=0.001) as sim:
        sim.init(parameter_set="initialValues")
        for _ in range(200):   # ecospy exchanges all values at the communication points: Jacobi
            sim.step(10)
            xs.append(sim.get_real("position::x"))
        sim.terminate()
    assert np.allclose(xs, ours["position.x"].to_numpy()[1:], rtol=0, atol=1e-9)


def test_export_turns_csv_inputs_into_table_fmus(tmp_path, third_party_fmus):
    """SSP 1.0 cannot express CSV inputs: export packs them as table FMUs (tests/test_ssp_tables.py)."""
    import shutil
    shutil.copy(third_party_fmus["faulty"], tmp_path / "f.fmu")
    (tmp_path / "in.csv").write_text("time,u\n0,0\n1,1\n")
    (tmp_path / "s.toml").write_text('[experiment]\nstop = 1.0\nstep = 0.1\n[components.f]\nfmu = "f.fmu"\n'
                                     '[[inputs]]\nfile = "in.csv"\n[inputs.map]\nu = "f.u"\n')
    proc = cosim_cli("export", "s.toml", "s.ssp", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "resources/inputs_1.fmu" in zipfile.ZipFile(tmp_path / "s.ssp").namelist()
    a = cosim.run(tmp_path / "s.toml", out=tmp_path / "a").df
    b = cosim.run(tmp_path / "s.ssp", out=tmp_path / "b").df
    assert np.array_equal(a["f.y"].to_numpy(), b["f.y"].to_numpy())


def test_ssp_without_step_asks_for_it(oscillator_dir):
    assert cosim_cli("export", "system.toml", "osc.ssp", cwd=oscillator_dir).returncode == 0
    src = zipfile.ZipFile(oscillator_dir / "osc.ssp")
    with zipfile.ZipFile(oscillator_dir / "nostep.ssp", "w") as z:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "SystemStructure.ssd":
                data = data.replace(b"org.cabin-cosim", b"org.other")
            z.writestr(item, data)
    proc = cosim_cli("run", "nostep.ssp", cwd=oscillator_dir)
    assert proc.returncode == 2 and "give --step" in proc.stderr
    assert cosim_cli("run", "nostep.ssp", "--step", "0.001", cwd=oscillator_dir).returncode == 0


def test_not_an_ssp(tmp_path):
    (tmp_path / "x.ssp").write_text("nope")
    proc = cosim_cli("run", "x.ssp", cwd=tmp_path)
    assert proc.returncode == 2 and "not an SSP archive" in proc.stderr
