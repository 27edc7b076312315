"""The one FMU toolchain (cosim.fmubuild): models built for FMI 2 and 3, validated, simulated by fmpy
and by cosim, cached, consistent; compile errors cite the author's file; the step-size policy."""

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
from fmpy.validation import validate_fmu

import cosim
from cosim.errors import CosimError, SimulationError
from cosim.fmubuild import CompileError, build, ensure_fmu, load_model
from cosim.fmubuild import generate
from cosim.fmubuild.runner import FmuRunner

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "fmus" / "examples" / "oscillator"
BALL = ROOT / "tests" / "fmus" / "me_ball"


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
    spec = load_model(EXAMPLE)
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
    # units have base units so other tools can convert, from cosim's one unit table
    from cosim.units import KNOWN_UNITS
    for u in md3.unitDefinitions:
        exps = tuple(int(getattr(u.baseUnit, d) or 0) for d in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"))
        assert exps == KNOWN_UNITS[u.name].exponents and float(u.baseUnit.factor or 1.0) == KNOWN_UNITS[u.name].factor
    assert any(u.name == "N" for u in md3.unitDefinitions)


def test_unknown_unit_points_to_the_one_unit_table(tmp_path):
    model = tmp_path / "bad_unit"
    shutil.copytree(EXAMPLE, model)
    t = model / "variables.py"
    t.write_text(t.read_text().replace('unit="N/m"', 'unit="furlong/fortnight"'))
    with pytest.raises(CosimError, match=r"unit 'furlong/fortnight' unknown; add it to cosim/units.py KNOWN_UNITS"):
        load_model(model)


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


def test_compile_error_cites_the_model_file_and_keeps_the_build_folder(build_dir, tmp_path):
    model = tmp_path / "warn_model"
    shutil.copytree(EXAMPLE, model)
    src = model / "model.c"
    text = src.read_text()
    marker = "int model_validate_inputs(ModelContext *ctx) {"
    line = text[:text.index(marker)].count("\n") + 2   # the line after the marker
    src.write_text(text.replace(marker, marker + "\n    int unused_var;"))
    with pytest.raises(CompileError) as info:
        ensure_fmu(model, "3.0")
    message = str(info.value)
    first = message.splitlines()[0]
    # the first line names the author's own file and line, as gcc printed it (not a generated copy)
    assert f"{src}:{line}:" in first and "unused_var" in first, first
    assert "warnings are errors" in first
    kept = info.value.build_dir
    assert kept is not None and kept.is_dir() and f"build folder kept: {kept}" in first
    assert (kept / "build.log").is_file() and "unused_var" in (kept / "build.log").read_text()
    assert (kept / "sources" / "model_vars.h").is_file()   # the generated files are there to inspect
    # the CLI shows it as a one-line error (exit 2), the kept folder named
    proc = subprocess.run([sys.executable, "-m", "cosim", "build", str(model), "--fmi", "2"], capture_output=True,
                          text=True, env=dict(os.environ, COSIM_FMU_BUILD_DIR=str(build_dir)))
    assert proc.returncode == 2 and proc.stderr.startswith("error: compiling oscillator (FMI 2.0"), proc.stderr
    assert f"{src}:{line}:" in proc.stderr.splitlines()[0] and "Traceback" not in proc.stderr
    # fixed: the build works and the failed build folders are cleaned up
    src.write_text(text)
    ensure_fmu(model, "3.0")
    assert not kept.exists()


def test_bad_table_is_reported(tmp_path):
    model = tmp_path / "bad"
    shutil.copytree(EXAMPLE, model)
    t = model / "variables.py"
    t.write_text(t.read_text().replace('source="assumption: example value"),\n    Real("stiffness"',
                                       '),\n    Real("stiffness"'))
    with pytest.raises(CosimError, match="mass: parameters need source"):
        load_model(model)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_error_statuses_name_the_variable(fmus, version):
    with FmuRunner(fmus[version]) as r:
        with pytest.raises(SimulationError, match="'mass'.*minimum"):
            r.set(mass=-1.0)
        with pytest.raises(SimulationError, match="'force' set to NaN"):
            r.set(force=float("nan"))
        r.initialize()
        with pytest.raises(SimulationError, match="'stiffness'.*cannot be set"):
            r.set(stiffness=1.0)  # fixed parameter in step mode


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_any_communication_step_is_taken(fmus, version):
    """Steps that are not multiples of h_internal end with a shorter substep (declared:
    canHandleVariableCommunicationStepSize, FMI 3 fixedInternalStepSize); multiples are whole substeps,
    bit for bit the same whatever the communication step."""
    md = read_model_description(str(fmus[version]))
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    if version == "3.0":
        assert float(md.coSimulation.fixedInternalStepSize) == 1e-4
    with FmuRunner(fmus[version]) as a, FmuRunner(fmus[version]) as b, FmuRunner(fmus[version]) as c:
        for r in (a, b, c):
            r.initialize()
        ra = a.simulate(100, 1e-4, ["x"])[10::10]          # 1000 substeps of h
        rb = b.simulate(10, 1e-3, ["x"])[1:]                # 10 substeps per step
        np.testing.assert_array_equal(ra, rb)
        rc = c.simulate(1000, 1.5e-4, ["x", "v"])           # 1 substep + 0.5 h each
        assert c.get1("steps_taken") == 2000 and c.get1("time") == pytest.approx(0.15, abs=1e-15)
        np.testing.assert_allclose(rc[:, 1], analytic(rc[:, 0]), atol=1e-9)
    res = simulate_fmu(str(fmus[version]), stop_time=0.2, step_size=1.5e-4, output_interval=1.5e-4, output=["x"])
    np.testing.assert_allclose(res["x"], analytic(res["time"]), atol=1e-9)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_zero_mass_rejected_at_initialization(fmus, version):
    with FmuRunner(fmus[version]) as r:
        r.set(mass=0.0)
        with pytest.raises(SimulationError, match="'mass' must be > 0"):
            r.initialize()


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
        with pytest.raises(SimulationError, match="must not be called in state Instantiated"):
            r.step(1e-3)  # before initialization
        with pytest.raises(SimulationError):
            r.get1("x")  # outputs are not available before initialization mode
        r.enter_init()
        with pytest.raises(SimulationError, match="InitializationMode"):
            r.step(1e-3)  # still in initialization mode
        assert r.get1("x") == pytest.approx(0.01)  # initial outputs are available in init mode
        r.exit_init()
        r.time = 0.5
        with pytest.raises(SimulationError, match="Discard.*does not match the FMU time"):
            r.step(1e-3)  # not contiguous: refused, nothing computed
        r.time = 0.0
        a = r.simulate(100, 1e-3, ["x"])   # the refusal left it usable
        r.fmu.reset()
        r.time = 0.0
        r.initialize()
        b = r.simulate(100, 1e-3, ["x"])
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_wrong_token_is_refused(fmus, version, tmp_path):
    """The glue compares the instantiation token (FMI 2 GUID) with the one it was built with."""
    path = tmp_path / f"wrong_{version[0]}.fmu"
    with zipfile.ZipFile(fmus[version]) as src, zipfile.ZipFile(path, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb'(guid|instantiationToken)="\{[0-9a-f]', rb'\1="{f', data)
            dst.writestr(item, data)
    with pytest.raises(SimulationError, match="does not match this binary"):
        FmuRunner(path)


def test_two_instances_are_independent(fmus):
    with FmuRunner(fmus["2.0"], "a") as a, FmuRunner(fmus["2.0"], "b") as b:
        a.initialize(x0=0.01)
        b.initialize(x0=0.02)
        ra = a.simulate(200, 1e-3, ["x"])
        rb = b.simulate(200, 1e-3, ["x"])
        np.testing.assert_allclose(rb[:, 1], 2 * ra[:, 1], rtol=1e-12)


# ---- Model Exchange through the same glue --------------------------------------------------------------

@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_model_exchange_fmu_from_the_same_toolchain(build_dir, version, tmp_path):
    """tests/fmus/me_ball: states, derivatives and an event indicator declared in the table; fmpy's own
    ME integrator and cosim's (tests/test_me.py covers the events in depth) both see the first impact at
    sqrt(2 h0 / g) and the time event at t_switch."""
    path = ensure_fmu(BALL, version)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.modelExchange is not None and md.coSimulation is None
    assert [md.modelVariables[i].name for i in range(len(md.modelVariables))
            if md.modelVariables[i].derivative is not None] == ["der(h)", "der(v)", "der(x)", "der(ramp)"]
    assert md.numberOfEventIndicators == 1
    res = simulate_fmu(str(path), stop_time=0.6, output_interval=1e-3, output=["h", "bounces", "t_bounce", "t_event"])
    # fmpy's CVODE locates the impact to ~5e-6 s
    assert res["bounces"][-1] == 1 and res["t_bounce"][-1] == pytest.approx(np.sqrt(2 / 9.81), abs=2e-5)
    assert res["t_event"][-1] == pytest.approx(0.3337, abs=1e-12)
    (tmp_path / "ball.fmu").write_bytes(path.read_bytes())
    (tmp_path / "s.toml").write_text('[experiment]\nstop = 0.6\nstep = 0.01\n[components.m]\nfmu = "ball.fmu"\n'
                                     'solver_step = 1e-4\n[outputs]\nvariables = ["m.bounces", "m.t_bounce"]\n')
    df = cosim.run(tmp_path / "s.toml", out=tmp_path / "out").df
    assert df["m.bounces"].iloc[-1] == 1 and df["m.t_bounce"].iloc[-1] == pytest.approx(np.sqrt(2 / 9.81), abs=1e-6)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_model_exchange_state_machine(build_dir, version):
    """A discrete input may change only in event mode; CS calls are refused by an ME-only FMU."""
    from fmpy import extract
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Model
    from fmpy.fmi3 import FMU3Model

    path = ensure_fmu(BALL, version)
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(path))
    messages = []
    try:
        cls = FMU2Model if version == "2.0" else FMU3Model
        fmu = cls(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="me_ball", instanceName="ball")
        if version == "2.0":
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
        else:
            fmu.instantiate(logMessage=lambda env, status, cat, msg: messages.append(msg.decode()))
            fmu.enterInitializationMode(startTime=0.0)
        set_int = fmu.setInteger if version == "2.0" else fmu.setInt32
        set_int([vr["boost"]], [1])                        # initialization mode: allowed
        fmu.exitInitializationMode()                       # -> event mode
        if version == "2.0":
            fmu.newDiscreteStates()
        else:
            fmu.updateDiscreteStates()
        fmu.enterContinuousTimeMode()
        with pytest.raises(FMICallException):
            set_int([vr["boost"]], [2])                    # continuous-time mode: refused
        if version == "3.0":
            assert any("'boost'" in m and "event mode" in m for m in messages), messages
        fmu.enterEventMode()
        set_int([vr["boost"]], [2])                        # event mode: allowed
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)
