"""Wrong answers without an error, found by trying to fool cosim as a user with their own files would.

Each test is a way a run, a study or a comparison used to give a plausible but wrong answer with exit 0;
each runs real FMUs (the toolchain's oscillator example, small C FMUs) through the real CLI.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.fmubuild import ensure_fmu
from tests.conftest import ROOT, cosim_cli

OSCILLATOR = ROOT / "fmus" / "examples" / "oscillator"


@pytest.fixture(scope="module")
def oscillator_fmu(tmp_path_factory) -> Path:
    """The toolchain's oscillator (FMI 2: force [N] in, x [m] / v [m/s] out), copied to a scratch folder."""
    dest = tmp_path_factory.mktemp("osc") / "osc.fmu"
    shutil.copy(ensure_fmu(OSCILLATOR, "2.0"), dest)
    return dest


def _system(tmp_path: Path, fmu: Path, body: str, stop: float = 1.0, step: float = 1e-3) -> Path:
    shutil.copy(fmu, tmp_path / fmu.name)
    path = tmp_path / "system.toml"
    path.write_text(f"[experiment]\nstop = {stop}\nstep = {step}\n\n{body}")
    return path


# --- a start value that the connection overwrites -------------------------------------------------------

DRIVEN = """
[components.b]
fmu = "osc.fmu"
start = { force = 50.0 }

[[inputs]]
file = "force.csv"
map = { f = "b.force" }
"""


def test_start_value_of_an_input_driven_by_a_table_is_refused(tmp_path, oscillator_fmu):
    """b.force is driven by a CSV column; its start value (or --set b.force=...) was silently overwritten
    before time zero, so a run 'with force 50' or a study varying it showed the same result for every value."""
    system = _system(tmp_path, oscillator_fmu, DRIVEN)
    (tmp_path / "force.csv").write_text("time,f\n0,0\n1,0\n")
    r = cosim_cli("run", str(system), "--out", str(tmp_path / "out"), "--quiet")
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 2 and "Traceback" not in r.stderr, r.stderr   # the problem and the count
    assert "b.force = 50.0" in lines[0] and "driven by inputs #1 (force.csv) column 'f'" in lines[0] and "no effect" in lines[0]
    assert not (tmp_path / "out" / "result.csv").exists()


def test_set_on_an_externally_driven_input_is_refused_and_an_undriven_one_works(tmp_path, oscillator_fmu):
    system = _system(tmp_path, oscillator_fmu, '[components.a]\nfmu = "osc.fmu"\n\n'
                     '[[inputs]]\nconstant = 0.0\nto = "a.force"\n')
    r = cosim_cli("run", str(system), "--set", "a.force=5", "--out", str(tmp_path / "o1"), "--quiet")
    assert r.returncode == 2 and "driven by inputs #1 constant" in r.stderr, r.stdout + r.stderr
    # the same start value on an input nothing drives is used (it changes the answer)
    free = _system(tmp_path, oscillator_fmu, '[components.a]\nfmu = "osc.fmu"\n')
    runs = []
    for k, value in enumerate(("0", "5")):
        r = cosim_cli("run", str(free), "--set", f"a.force={value}", "--out", str(tmp_path / f"f{k}"), "--quiet")
        assert r.returncode == 0, r.stderr
        runs.append(pd.read_csv(tmp_path / f"f{k}" / "result.csv"))
    assert runs[1]["a.x"].iloc[-1] != runs[0]["a.x"].iloc[-1]


# --- cosim compare: a result recorded too sparsely to show the reference -----------------------------------

def test_compare_judges_a_sparse_result_between_its_samples(tmp_path, oscillator_fmu):
    """The oscillator (20 rad/s) run once recorded at every step (the reference) and once every 0.25 s: the
    sparse result's samples lie exactly on the reference, so it 'passed', though it shows none of the
    oscillation (its straight lines between samples miss the reference by most of its range)."""
    body = '[components.a]\nfmu = "osc.fmu"\n\n[outputs]\nvariables = ["a.x"]\n'
    runs = {}
    for name, interval in (("ref", ""), ("sparse", "interval = 0.25\n"), ("fine", "interval = 0.002\n")):
        system = _system(tmp_path, oscillator_fmu, body + interval)
        r = cosim_cli("run", str(system), "--out", str(tmp_path / name), "--quiet")
        assert r.returncode == 0, r.stderr
        runs[name] = tmp_path / name / "result.csv"
    coarse, ref = pd.read_csv(runs["sparse"]), pd.read_csv(runs["ref"]).set_index("time")
    assert len(coarse) == 5 and np.array_equal(coarse["a.x"].to_numpy(), ref.loc[coarse["time"], "a.x"].to_numpy())

    r = cosim_cli("compare", str(runs["sparse"]), str(runs["ref"]))
    assert r.returncode == 1, r.stdout + r.stderr
    assert "a.x       FAIL" in r.stdout and "samples are up to 0.25 s apart" in r.stdout, r.stdout
    assert "outputs.interval" in r.stdout
    # the reference against itself, and a result sampled within the tube's window (2 x 0.002 s), still pass
    assert cosim_cli("compare", str(runs["ref"]), str(runs["ref"])).returncode == 0
    r = cosim_cli("compare", str(runs["fine"]), str(runs["ref"]))
    assert r.returncode == 0, r.stdout


# --- units: one side without a unit, a scale that repeats the automatic conversion -----------------------

GAIN_C = """#include "model_api.h"

static double steps_since_load = 0.0;   /* a global of the library, as some exporters keep model data */

size_t model_state_size(void) { return sizeof(double); }
double *model_continuous_states(ModelContext *ctx, size_t *nx) { *nx = 0; return (double *)ctx->state; }
int model_validate_parameters(ModelContext *ctx) { (void)ctx; return 0; }
int model_validate_inputs(ModelContext *ctx) { (void)ctx; return 0; }
int model_initialize(ModelContext *ctx) { (void)ctx; return 0; }
int model_step(ModelContext *ctx, double h) { (void)ctx; (void)h; steps_since_load += 1.0; return 0; }
void model_outputs(ModelContext *ctx) { ctx->v.y = ctx->v.k * ctx->v.u; ctx->v.steps = steps_since_load; }
"""


def gain_fmu(dest: Path, identifier: str, u_unit: str | None, y_unit: str | None, version: str = "2.0") -> Path:
    """A toolchain FMU (FMI 2 or 3): y = k u in the units given; 'steps' counts steps in a library global."""
    model = dest / f"model-{identifier}"
    model.mkdir(parents=True, exist_ok=True)
    (model / "gain.c").write_text(GAIN_C)
    (model / "variables.py").write_text(
        "from cosim.fmubuild import Real\n\n"
        f"IDENTIFIER = {identifier!r}\nDESCRIPTION = 'y = k u'\n"
        "VARIABLES = [\n"
        "    Real('k', 'parameter', start=1.0, description='gain', source='assumption: test'),\n"
        f"    Real('u', 'input', start=0.0, unit={u_unit!r}, description='input'),\n"
        f"    Real('y', 'output', unit={y_unit!r}, description='k u'),\n"
        "    Real('steps', 'output', description='steps since the library was loaded (a global)'),\n]\n")
    fmu = dest / f"{identifier}.fmu"
    shutil.copy(ensure_fmu(model, version), fmu)
    return fmu


@pytest.fixture(scope="module")
def gains(tmp_path_factory) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("gains")
    return {"kmh": gain_fmu(dest, "gain_kmh", None, "km/h"), "ms": gain_fmu(dest, "gain_ms", "m/s", "m/s")}


def _unit_system(tmp_path: Path, gains: dict[str, Path], connection: str, driven: str = "car.u") -> Path:
    for fmu in gains.values():
        shutil.copy(fmu, tmp_path / fmu.name)
    path = tmp_path / "system.toml"
    path.write_text("[experiment]\nstop = 0.01\nstep = 0.001\n\n"
                    '[components.car]\nfmu = "gain_kmh.fmu"\n\n[components.model]\nfmu = "gain_ms.fmu"\n\n'
                    f"[[connections]]\n{connection}\n\n"
                    f'[[inputs]]\nconstant = 36.0\nto = "{driven}"\n')
    return path


def test_a_scale_that_repeats_the_unit_conversion_is_a_warning(tmp_path, gains):
    """car.y [km/h] -> model.u [m/s] with scale = 1/3.6 written by hand: cosim converts km/h to m/s itself
    and then applies the scale, so 36 km/h arrived as 2.78 m/s instead of 10, with no word about it."""
    system = _unit_system(tmp_path, gains, 'from = "car.y"\nto = "model.u"\nscale = 0.2777777777777778')
    r = cosim_cli("run", str(system), "--out", str(tmp_path / "out"), "--quiet")
    assert r.returncode == 0, r.stderr
    df = pd.read_csv(tmp_path / "out" / "result.csv")
    assert df["model.y"].iloc[-1] == pytest.approx(10.0 / 3.6)   # what the file says: the warning is the point
    warnings = [line for line in r.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "converted twice" in warnings[0] and "km/h -> m/s" in warnings[0], r.stderr
    import json
    assert "converted twice" in json.loads((tmp_path / "out" / "result.json").read_text())["warnings"][0]
    # without the scale: converted once, right, and nothing to warn about
    system = _unit_system(tmp_path, gains, 'from = "car.y"\nto = "model.u"')
    r = cosim_cli("run", str(system), "--out", str(tmp_path / "once"), "--quiet")
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr
    assert pd.read_csv(tmp_path / "once" / "result.csv")["model.y"].iloc[-1] == pytest.approx(10.0)


def test_a_unit_on_one_side_only_is_a_warning(tmp_path, gains):
    """model.y [m/s] -> car.u (no unit): passed unchanged, which is right only if car.u means m/s."""
    system = _unit_system(tmp_path, gains, 'from = "model.y"\nto = "car.u"', driven="model.u")
    r = cosim_cli("validate", str(system))
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("warning:") == 1 and "'model.y' is in 'm/s' but 'car.u' declares no unit" in r.stderr
    # an explicit scale says the user has thought about it: no warning
    system = _unit_system(tmp_path, gains, 'from = "model.y"\nto = "car.u"\nscale = 3.6', driven="model.u")
    r = cosim_cli("validate", str(system))
    assert r.returncode == 0 and "warning" not in r.stderr, r.stderr


# --- sweep: an FMU that keeps its model data in globals, in a worker that keeps its library loaded ------

def _patched(fmu: Path, dest: Path, old: bytes, new: bytes) -> Path:
    """The same archive with one text of its modelDescription.xml replaced (as another exporter writes it)."""
    import zipfile
    with zipfile.ZipFile(fmu) as zi, zipfile.ZipFile(dest, "w") as zo:
        for item in zi.infolist():
            data = zi.read(item.filename)
            if item.filename == "modelDescription.xml":
                assert data.count(old) == 1, data
                data = data.replace(old, new)
            zo.writestr(item, data)
    return dest


def _declare_once_per_process(fmu: Path, dest: Path) -> Path:
    """Declaring canBeInstantiatedOnlyOncePerProcess="true" (as exporters whose generated code keeps model
    data in globals do)."""
    return _patched(fmu, dest, b"<CoSimulation ", b'<CoSimulation canBeInstantiatedOnlyOncePerProcess="true" ')


def test_sweep_does_not_reuse_an_fmu_that_may_be_instantiated_once_per_process(tmp_path, gains):
    """Four runs of one system (three of them the same point) on one worker: the FMU counts its steps in a
    library global. Kept loaded between runs (reuse_fmus, the default), run n started where run n-1 ended
    (steps 100, 200, 300, 400): the same point gave different answers, each with status ok."""
    _declare_once_per_process(gains["kmh"], tmp_path / "once.fmu")
    (tmp_path / "system.toml").write_text('[experiment]\nstop = 0.1\nstep = 0.001\n\n[components.g]\nfmu = "once.fmu"\n'
                                          '\n[[inputs]]\nconstant = 1.0\nto = "g.u"\n')
    (tmp_path / "study.toml").write_text('[study]\nmetrics = ["final"]\n\n[[vary]]\nname = "g.k"\n'
                                         'values = [1.0, 1.0, 2.0, 1.0]\n')
    r = cosim_cli("sweep", str(tmp_path / "system.toml"), str(tmp_path / "study.toml"), "--workers", "1",
                  "--out", str(tmp_path / "sweep"), "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    table = pd.read_csv(tmp_path / "sweep" / "results.csv")
    assert (table["status"] == "ok").all(), table["error"]
    assert table["final.g.steps"].tolist() == [100.0] * 4
    assert table["final.g.y"].tolist() == [1.0, 1.0, 2.0, 1.0]


def test_sweep_marks_a_run_a_component_ended_early(tmp_path):
    """stepper.c asks to end the simulation at its stop_time (FMI 2 Discard + fmi2Terminated). `cosim run`
    says so; the sweep's row said status ok with the metrics of 0.05 s of a 0.1 s experiment, like any other."""
    from tests.fmus.c_fmu import build_stepper

    build_stepper(tmp_path, 2)
    (tmp_path / "system.toml").write_text('[experiment]\nstop = 0.1\nstep = 0.001\n\n[components.s]\n'
                                          'fmu = "stepper2.fmu"\n\n[[inputs]]\nconstant = 1.0\nto = "s.u"\n')
    (tmp_path / "study.toml").write_text('[study]\nmetrics = ["final"]\n\n[[vary]]\nname = "s.stop_time"\n'
                                         'values = [0.05, 10.0]\n')
    args = ("sweep", str(tmp_path / "system.toml"), str(tmp_path / "study.toml"), "--workers", "1",
            "--out", str(tmp_path / "sweep"))
    r = cosim_cli(*args, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 ended early by a component's terminate request" in r.stderr, r.stderr
    table = pd.read_csv(tmp_path / "sweep" / "results.csv")
    assert table["status"].tolist() == ["terminated", "ok"]
    assert "'s' ended the simulation at t=0.05 s of 0.1 s" in table["error"][0]
    assert table["final.s.y"].tolist() == pytest.approx([1.05, 1.1])   # y = u + t at its last row
    # a terminated run is finished: resuming the study runs nothing again
    r = cosim_cli(*args, timeout=300)
    assert r.returncode == 0 and "2 already done" in r.stderr, r.stderr


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_a_temperature_difference_is_converted_without_the_unit_offset(tmp_path, version):
    """hot.y is a temperature *difference* in degC (relativeQuantity = true), cold.u one in K: 10 degC of
    difference are 10 K, but cosim added 273.15 (fmpy does not read a variable's own relativeQuantity)."""
    hot = gain_fmu(tmp_path, f"dtc{version[0]}", None, "degC", version)
    cold = gain_fmu(tmp_path, f"dtk{version[0]}", "K", "K", version)
    tag = b'<Real unit="degC"/>' if version == "2.0" else b'unit="degC"'
    new = b'<Real unit="degC" relativeQuantity="true"/>' if version == "2.0" else b'unit="degC" relativeQuantity="true"'
    _patched(hot, tmp_path / "hot.fmu", tag, new)
    shutil.copy(cold, tmp_path / "cold.fmu")
    system = tmp_path / "system.toml"
    body = ("[experiment]\nstop = 0.01\nstep = 0.001\n\n[components.hot]\nfmu = \"{}\"\n\n[components.cold]\n"
            'fmu = "cold.fmu"\n\n[[connections]]\nfrom = "hot.y"\nto = "cold.u"\n\n'
            '[[inputs]]\nconstant = 10.0\nto = "hot.u"\n')
    for fmu, expected in (("hot.fmu", 10.0), (hot.name, 283.15)):   # a difference; an absolute temperature
        system.write_text(body.format(fmu))
        out = tmp_path / f"out-{fmu}"
        r = cosim_cli("run", str(system), "--out", str(out), "--quiet")
        assert r.returncode == 0, r.stderr
        assert pd.read_csv(out / "result.csv")["cold.y"].iloc[-1] == pytest.approx(expected)


def test_sweep_gives_two_instances_of_one_fmu_their_own_library_as_cosim_run_does(tmp_path, gains):
    """Two corners from one FMU file that counts its steps in a library global (and declares nothing):
    `cosim run` extracts a copy per component, so each counts its own 100 steps. The sweep worker kept one
    loaded library for the file, so the two instances shared the global (199 and 200), status ok."""
    shutil.copy(gains["kmh"], tmp_path / "corner.fmu")
    (tmp_path / "system.toml").write_text(
        '[experiment]\nstop = 0.1\nstep = 0.001\n\n[components.fl]\nfmu = "corner.fmu"\n\n[components.fr]\n'
        'fmu = "corner.fmu"\n\n[[inputs]]\nconstant = 1.0\nto = "fl.u"\n\n[[inputs]]\nconstant = 1.0\nto = "fr.u"\n')
    (tmp_path / "study.toml").write_text('[study]\nmetrics = ["final"]\n\n[[vary]]\nname = "fl.k"\n'
                                         'values = [1.0, 2.0]\n')
    r = cosim_cli("run", str(tmp_path / "system.toml"), "--out", str(tmp_path / "run"), "--quiet")
    assert r.returncode == 0, r.stderr
    single = pd.read_csv(tmp_path / "run" / "result.csv").iloc[-1]
    assert single["fl.steps"] == single["fr.steps"] == 100.0
    r = cosim_cli("sweep", str(tmp_path / "system.toml"), str(tmp_path / "study.toml"), "--workers", "1",
                  "--out", str(tmp_path / "sweep"), "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    table = pd.read_csv(tmp_path / "sweep" / "results.csv")
    assert (table["status"] == "ok").all(), table["error"]
    assert table["final.fl.steps"].tolist() == table["final.fr.steps"].tolist() == [100.0, 100.0]
    assert table["final.fl.y"].tolist() == [1.0, 2.0]


# --- CSV inputs whose headers name their units ---------------------------------------------------------

def test_csv_headers_that_name_another_unit_are_refused(tmp_path, oscillator_fmu):
    """A measurement export with 'Time [ms]' and 'F [kN]' headers, mapped as written: the times were read as
    seconds and the force as newtons (1000x off each), exit 0. Headers in the reading units, and array
    element columns like 'y[1]', are fine."""
    def system(header: str, time_column: str, column: str, rows: str = "0,1\n1,1\n") -> Path:
        (tmp_path / "table.csv").write_text(f"{header}\n{rows}")
        return _system(tmp_path, oscillator_fmu, '[components.osc]\nfmu = "osc.fmu"\n\n[[inputs]]\n'
                       f'file = "table.csv"\ntime_column = "{time_column}"\nmap = {{ "{column}" = "osc.force" }}\n')

    r = cosim_cli("run", str(system("Time [ms],F [kN]", "Time [ms]", "F [kN]", "0,1\n1000,1\n")),
                  "--out", str(tmp_path / "bad"), "--quiet")
    assert r.returncode == 2, r.stdout + r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 2 and "Traceback" not in r.stderr, r.stderr
    assert "column 'Time [ms]' is in ms and cosim reads times in s" in errors[0] and "(x 0.001)" in errors[0]
    assert "column 'F [kN]' is in kN and osc.force is in N" in errors[1] and "(x 1000)" in errors[1]
    r = cosim_cli("validate", str(system("time,F [m]", "time", "F [m]")))
    assert r.returncode == 2 and "'F [m]' is in m but osc.force is in N" in r.stderr, r.stderr
    for header, column in (("Time [s],F [N]", "F [N]"), ("Time [s],y[1]", "y[1]"), ("Time [s],F [left]", "F [left]")):
        r = cosim_cli("run", str(system(header, "Time [s]", column)), "--out", str(tmp_path / "ok"), "--quiet")
        assert r.returncode == 0, (header, r.stderr)


def test_an_ssp_binding_of_a_connected_input_is_a_warning(tmp_path, third_party_fmus):
    """SSP tools often bind every input's initial value: the archive still runs, with one warning line."""
    from tests.test_ssp_import import archive

    def bind_v(ssd: str) -> str:
        return ssd.replace('<ssv:Parameter name="x0">', '<ssv:Parameter name="v"><ssv:Real value="3.0"/></ssv:Parameter>'
                           '<ssv:Parameter name="x0">', 1)

    name = archive(tmp_path, third_party_fmus, edit=bind_v)
    r = cosim_cli("run", str(tmp_path / name), "--step", "0.001", "--out", str(tmp_path / "o"), "--quiet")
    assert r.returncode == 0, r.stderr
    warnings = [line for line in r.stderr.splitlines() if line.startswith("warning:")]
    assert len(warnings) == 1 and "position.v = 3.0" in warnings[0] and "no effect" in warnings[0], r.stderr


def test_sweep_varies_a_structural_parameter_as_cosim_run_does(tmp_path, typed_fmus):
    """arrays3r: z has n elements (a structural parameter). The worker's reusing adapter was made before a
    run's values were set, so it kept n = 4 and refused n = 6 and n = 2 with 'the binary reports n = 6 ...
    re-export the FMU', though `cosim run --set a.n=6` runs it."""
    shutil.copy(typed_fmus["arrays3r"], tmp_path / "arrays3r.fmu")
    system = tmp_path / "system.toml"
    system.write_text('[experiment]\nstop = 0.01\nstep = 0.001\n\n[components.a]\nfmu = "arrays3r.fmu"\n')
    (tmp_path / "study.toml").write_text('[study]\nmetrics = ["final"]\n\n[[vary]]\nname = "a.n"\nvalues = [4, 6, 2]\n')
    r = cosim_cli("sweep", str(system), str(tmp_path / "study.toml"), "--workers", "1", "--out", str(tmp_path / "sw"),
                  "--quiet", timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    table = pd.read_csv(tmp_path / "sw" / "results.csv")
    assert (table["status"] == "ok").all(), table["error"].tolist()
    for n, s in zip(table["a.n"], table["final.a.s"], strict=True):
        r = cosim_cli("run", str(system), "--set", f"a.n={n}", "--out", str(tmp_path / f"r{n}"), "--quiet")
        assert r.returncode == 0, r.stderr
        assert s == pd.read_csv(tmp_path / f"r{n}" / "result.csv")["a.s"].iloc[-1]
