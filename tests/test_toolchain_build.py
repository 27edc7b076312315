"""FMU toolchain: a tiny model built for FMI 2 and 3, validated, simulated, cached, consistent."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from cosim.errors import CosimError
from fmus.toolchain import build, generate
from fmus.toolchain.build import ensure_fmu
from fmus.toolchain.runner import FmuRunner

EXAMPLE = Path(__file__).resolve().parents[1] / "fmus" / "examples" / "oscillator"


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fmu_build")
    mp = pytest.MonkeyPatch()
    mp.setenv("COSIM_FMU_BUILD_DIR", str(d))
    yield d
    mp.undo()


@pytest.fixture(scope="module")
def fmus(build_dir):
    return {v: ensure_fmu(EXAMPLE, v) for v in ("2.0", "3.0")}


def analytic(t, m=1.0, k=400.0, d=2.0, x0=0.01):
    wn = np.sqrt(k / m)
    z = d / (2 * np.sqrt(k * m))
    wd = wn * np.sqrt(1 - z * z)
    return x0 * np.exp(-z * wn * t) * (np.cos(wd * t) + z * wn / wd * np.sin(wd * t))


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_validates_and_simulates(fmus, version):
    path = fmus[version]
    assert validate_fmu(str(path)) == []
    res = simulate_fmu(str(path), stop_time=1.0, step_size=1e-3, output_interval=1e-3, output=["x", "steps_taken"])
    np.testing.assert_allclose(res["x"], analytic(res["time"]), atol=1e-9)
    assert res["steps_taken"][-1] == 10000  # t = t0 + n*h_internal, integer counting


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_archive_layout(fmus, version):
    with zipfile.ZipFile(fmus[version]) as zf:
        names = set(zf.namelist())
    plat = "linux64" if version == "2.0" else "x86_64-linux"
    assert f"binaries/{plat}/oscillator.so" in names
    for f in ("modelDescription.xml", "sources/fmi_glue.c", "sources/model.c", "sources/model_vars.c",
              "sources/model_vars.h", "sources/model_api.h", "sources/fmi_config.h"):
        assert f in names
    major = version[0]
    assert f"sources/fmi{major}Functions.h" in names
    if version == "3.0":
        assert "sources/buildDescription.xml" in names


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmpy_can_rebuild_from_sources(fmus, version, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not available")
    copy = tmp_path / fmus[version].name
    shutil.copyfile(fmus[version], copy)
    with zipfile.ZipFile(copy) as zf:  # drop the binary so the rebuilt one is what runs
        items = [(i, zf.read(i)) for i in zf.infolist() if not i.filename.startswith("binaries/")]
    with zipfile.ZipFile(copy, "w") as zf:
        for i, data in items:
            zf.writestr(i, data)
    r = subprocess.run([sys.executable, "-m", "fmpy.cli", "compile", "--all-warnings", str(copy)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    res = simulate_fmu(str(copy), stop_time=0.5, step_size=1e-3, output=["x"])
    np.testing.assert_allclose(res["x"], analytic(res["time"]), atol=1e-9)


def test_header_and_xml_agree(fmus, tmp_path):
    spec = generate.load_model(EXAMPLE)
    token = build.token_from_hash(build.source_hash(spec))
    header = generate.c_header(spec, token)
    enum = dict((n, int(v)) for n, v in re.findall(r"VR_(\w+) = (\d+),", header))
    md2 = read_model_description(str(fmus["2.0"]))
    md3 = read_model_description(str(fmus["3.0"]))
    assert md2.guid == md3.guid == token
    for md in (md2, md3):
        got = {v.name: v.valueReference for v in md.modelVariables}
        assert got == enum
    with zipfile.ZipFile(fmus["2.0"]) as zf:
        assert zf.read("sources/model_vars.h").decode() == header
    # units have base units so other tools can convert
    assert any(u.name == "N" and u.baseUnit.kg == 1 and u.baseUnit.s == -2 for u in md3.unitDefinitions)


def test_cache_hit_and_rebuild_on_change(build_dir, fmus, tmp_path):
    # a model directory outside fmus/ works, and a source change gives a new FMU
    model = tmp_path / "my_model"
    shutil.copytree(EXAMPLE, model)
    first = ensure_fmu(model, "2.0")
    mtime = first.stat().st_mtime_ns
    assert ensure_fmu(model, "2.0") == first and first.stat().st_mtime_ns == mtime  # cache hit
    src = model / "model.c"
    src.write_text(src.read_text().replace("ctx->v.damping * x[1]", "2.0 * ctx->v.damping * x[1]"))
    os.utime(first, (time.time() - 2 * build.STALE_AFTER_S,) * 2)  # pretend it is old
    second = ensure_fmu(model, "2.0")
    assert second != first and second.is_file() and not first.exists()  # stale build removed
    res = simulate_fmu(str(second), stop_time=1.0, step_size=1e-3, output=["x"])
    np.testing.assert_allclose(res["x"], analytic(res["time"], d=4.0), atol=1e-9)
    assert read_model_description(str(second)).guid != read_model_description(str(fmus["2.0"])).guid
    forced = ensure_fmu(model, "2.0", force=True)
    assert forced == second


def test_compile_warning_is_error(build_dir, tmp_path):
    model = tmp_path / "warn_model"
    shutil.copytree(EXAMPLE, model)
    src = model / "model.c"
    src.write_text(src.read_text().replace("int model_validate_inputs(ModelContext *ctx) {",
                                           "int model_validate_inputs(ModelContext *ctx) {\n    int unused_var;"))
    with pytest.raises(CosimError, match="unused"):
        ensure_fmu(model, "3.0")


def test_bad_table_is_reported(tmp_path):
    model = tmp_path / "bad"
    shutil.copytree(EXAMPLE, model)
    t = model / "variables.py"
    t.write_text(t.read_text().replace('source="assumption: example value"),\n    Real("stiffness"',
                                       '),\n    Real("stiffness"'))
    with pytest.raises(CosimError, match="mass: parameters need source"):
        generate.load_model(model)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_error_statuses_name_the_variable(fmus, version):
    with FmuRunner(fmus[version]) as r:
        with pytest.raises(FMICallException):
            r.set(mass=-1.0)
        assert any("'mass'" in m and "minimum" in m for m in r.errors())
        with pytest.raises(FMICallException):
            r.set(force=float("nan"))
        assert any("'force'" in m and "NaN" in m for m in r.errors())
        r.initialize()
        with pytest.raises(FMICallException):
            r.set(stiffness=1.0)  # fixed parameter in step mode
        assert any("'stiffness'" in m and "cannot be set" in m for m in r.errors())
        with pytest.raises(FMICallException):
            r.fmu.doStep(0.0, 1.5e-4)  # not a multiple of h_internal
        assert any("integer multiple" in m for m in r.errors())


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_zero_mass_rejected_at_initialization(fmus, version):
    with FmuRunner(fmus[version]) as r:
        r.set(mass=0.0)
        with pytest.raises(FMICallException):
            r.initialize()
        assert any("'mass'" in m for m in r.errors())


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmu_state_round_trip_and_state_access(fmus, version):
    with FmuRunner(fmus[version]) as r:
        r.initialize()
        r.simulate(100, 1e-3, ["x"])
        blob = r.snapshot()
        x = FmuRunner.states_of(blob)
        assert x[0] == pytest.approx(r.get1("x")) and x[1] == pytest.approx(r.get1("v"))
        a = r.simulate(50, 1e-3, ["x"])
        r.restore(blob)
        b = r.simulate(50, 1e-3, ["x"])
        np.testing.assert_array_equal(a, b)  # deterministic, bit for bit
        r.restore(FmuRunner.with_states(blob, [0.0, 0.0]))
        assert r.get1("x") == 0.0


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_state_machine_rejects_illegal_calls_and_reset_works(fmus, version):
    with FmuRunner(fmus[version]) as r:
        with pytest.raises(FMICallException):
            r.fmu.doStep(0.0, 1e-3)  # before initialization
        assert any("must not be called in state Instantiated" in m for m in r.errors())
        with pytest.raises(FMICallException):
            r.get1("x")  # outputs are not available before initialization mode
        r.enter_init()
        with pytest.raises(FMICallException):
            r.fmu.doStep(0.0, 1e-3)  # still in initialization mode
        assert r.get1("x") == pytest.approx(0.01)  # initial outputs are available in init mode
        r.exit_init()
        with pytest.raises(FMICallException):
            r.fmu.doStep(0.5, 1e-3)  # not contiguous with the FMU time
        assert any("does not match the FMU time" in m for m in r.errors())
        a = r.simulate(100, 1e-3, ["x"])
        r.fmu.reset()
        r.time = 0.0
        r.initialize()
        b = r.simulate(100, 1e-3, ["x"])
        np.testing.assert_array_equal(a, b)


def test_two_instances_are_independent(fmus):
    with FmuRunner(fmus["2.0"], "a") as a, FmuRunner(fmus["2.0"], "b") as b:
        a.initialize(x0=0.01)
        b.initialize(x0=0.02)
        ra = a.simulate(200, 1e-3, ["x"])
        rb = b.simulate(200, 1e-3, ["x"])
        np.testing.assert_allclose(rb[:, 1], 2 * ra[:, 1], rtol=1e-12)
