"""Memory safety: a plant simulation (with snapshots, error paths and a step that is not a multiple of the
internal step) under valgrind, no errors, for both FMI versions, through small C drivers
(tests/fmus/fmi{2,3}_driver.c)."""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from cosim.fmubuild.build import fmi_header_dir, platform_dir
from fmus.registry import cabin_plant

DRIVERS = Path(__file__).resolve().parent / "fmus"

pytestmark = pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")


@pytest.mark.parametrize("major", [2, 3])
def test_plant_under_valgrind(tmp_path, major):
    fmu = cabin_plant(f"{major}.0")
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(tmp_path / "fmu")
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = sorted(v.valueReference for v in md.modelVariables if v.causality == "output")
    assert outputs == list(range(outputs[0], outputs[-1] + 1))  # contiguous block of Real outputs
    assert all(v.type in ("Real", "Float64") for v in md.modelVariables if v.causality == "output")
    driver = tmp_path / "driver"
    subprocess.run(["gcc", "-std=c99", "-O1", "-g", "-Wall", "-Wextra", "-Werror", f"-I{fmi_header_dir()}",
                    "-o", str(driver), str(DRIVERS / f"fmi{major}_driver.c"), "-ldl", "-lm"], check=True)
    so = tmp_path / "fmu" / "binaries" / platform_dir(major) / "cabin_plant.so"
    f, r = 3494.8125, 2881.6875
    args = [str(so), md.guid, f"{outputs[0]}:{len(outputs)}", "400", "0.005", str(vr["road_front_left"]), "0.05",
            f"{vr['force_cmd_fl']}={f}", f"{vr['force_cmd_fr']}={f}", f"{vr['force_cmd_rl']}={r}",
            f"{vr['force_cmd_rr']}={r}", f"{vr['manoeuvre_ay']}=1.0"]
    res = subprocess.run(["valgrind", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite",
                          "-q", str(driver), *args], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "final time 2.001850" in res.stdout  # the whole run, snapshots, error paths and the odd step completed
    assert "==" not in res.stderr  # valgrind -q prints nothing unless it found a problem
    # the expected error paths were logged through the FMI logger, naming the variable
    assert "'road_front_left' set to NaN" in res.stderr and "does not match the FMU time" in res.stderr
