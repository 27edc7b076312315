"""Memory safety: a plant simulation (with snapshots and error paths) under valgrind, no errors."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from fmus.registry import cabin_plant
from fmus.toolchain.build import TOOLCHAIN_DIR, fmi_header_dir

pytestmark = pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")


def test_plant_under_valgrind(tmp_path):
    fmu = cabin_plant("2.0")
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(tmp_path / "fmu")
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = sorted(v.valueReference for v in md.modelVariables if v.causality == "output")
    assert outputs == list(range(outputs[0], outputs[-1] + 1))  # contiguous Real block
    assert all(v.type == "Real" for v in md.modelVariables if v.causality == "output")
    driver = tmp_path / "driver"
    subprocess.run(["gcc", "-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-Werror", f"-I{fmi_header_dir()}",
                    "-o", str(driver), str(TOOLCHAIN_DIR / "fmi2_driver.c"), "-ldl", "-lm"], check=True)
    so = tmp_path / "fmu" / "binaries" / "linux64" / "cabin_plant.so"
    args = [str(so), md.guid, f"{outputs[0]}:{len(outputs)}", "400", "0.005", str(vr["road_front_left"]), "0.05",
            f"{vr['force_cmd_fl']}=3494.8125", f"{vr['force_cmd_fr']}=3494.8125",
            f"{vr['force_cmd_rl']}=2881.6875", f"{vr['force_cmd_rr']}=2881.6875", f"{vr['manoeuvre_ay']}=1.0"]
    res = subprocess.run(["valgrind", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite",
                          "-q", str(driver), *args], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "final time 2.000000" in res.stdout
    assert "==" not in res.stderr.replace("[expected-or-not error]", "")  # no valgrind reports
