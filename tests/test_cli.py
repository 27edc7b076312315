"""The CLI as a user runs it (installed entry point): happy paths and every bad input.

Each bad input must give a one-line ``error:`` message naming the problem, exit code 2, and no
traceback unless ``--debug``.
"""

from __future__ import annotations

import json
import re
import shutil
import zipfile
from pathlib import Path

import pytest

from conftest import cosim_cli

MD_FMI1 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="1.0" modelName="old" modelIdentifier="old" guid="{1}"
  numberOfContinuousStates="0" numberOfEventIndicators="0"><ModelVariables/></fmiModelDescription>"""
MD_ME_ONLY = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="me" guid="{2}">
  <ModelExchange modelIdentifier="me"/>
  <ModelVariables>
    <ScalarVariable name="x" valueReference="0" causality="output"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="1"/></Outputs></ModelStructure>
</fmiModelDescription>"""


def assert_user_error(proc, *needles: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.startswith("error: "), proc.stderr
    for needle in needles:
        assert needle in proc.stderr, (needle, proc.stderr)


def write_system(directory: Path, body: str, name: str = "system.toml") -> Path:
    path = directory / name
    path.write_text(body)
    return path


SINGLE = """
[experiment]
stop = 0.1
step = 0.01
[components.c]
fmu = "{fmu}"
"""


# ---- happy paths --------------------------------------------------------------------------------

def test_version_and_help():
    proc = cosim_cli("--version")
    assert proc.returncode == 0 and proc.stdout.startswith("cosim ")
    proc = cosim_cli("--help")
    assert proc.returncode == 0 and "run" in proc.stdout and "validate" in proc.stdout and "info" in proc.stdout


def test_run_writes_csv_and_sidecar(oscillator_dir):
    proc = cosim_cli("run", "system.toml", "--out", "res", "--stop-time", "1.0", "--set", "position.x0=0.5",
                     cwd=oscillator_dir)
    assert proc.returncode == 0, proc.stderr
    csv = (oscillator_dir / "res" / "result.csv").read_text().splitlines()
    assert csv[0] == "time,position.x,velocity.v" and csv[1] == "0.0,0.5,0.0" and csv[-1].startswith("1.0,")
    meta = json.loads((oscillator_dir / "res" / "result.json").read_text())
    assert meta["complete"] and meta["stop_time"] == 1.0


def test_validate_ok(oscillator_dir):
    proc = cosim_cli("validate", "system.toml", cwd=oscillator_dir)
    assert proc.returncode == 0 and "OK" in proc.stdout and "position -> velocity" in proc.stdout


def test_info_lists_variables_capabilities_platforms(third_party_fmus):
    proc = cosim_cli("info", str(third_party_fmus["velocity"]))
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert "FMI version  3.0" in out and "x86_64-linux" in out and "canHandleVariableCommunicationStepSize" in out
    assert "omega" in out and "parameter" in out and "output" in out


# ---- bad FMU files ----------------------------------------------------------------------------------

def test_nonexistent_fmu(tmp_path):
    write_system(tmp_path, SINGLE.format(fmu="missing.fmu"))
    assert_user_error(cosim_cli("run", "system.toml", cwd=tmp_path), "FMU not found", "missing.fmu")


def test_file_that_is_not_a_zip(tmp_path):
    (tmp_path / "bad.fmu").write_text("hello")
    write_system(tmp_path, SINGLE.format(fmu="bad.fmu"))
    assert_user_error(cosim_cli("run", "system.toml", cwd=tmp_path), "not a zip")


def test_zip_without_model_description(tmp_path):
    with zipfile.ZipFile(tmp_path / "empty.fmu", "w") as z:
        z.writestr("readme.txt", "nothing")
    write_system(tmp_path, SINGLE.format(fmu="empty.fmu"))
    assert_user_error(cosim_cli("run", "system.toml", cwd=tmp_path), "no modelDescription.xml")


def test_no_binary_for_this_platform(tmp_path, third_party_fmus):
    src = zipfile.ZipFile(third_party_fmus["position"])
    with zipfile.ZipFile(tmp_path / "nobin.fmu", "w") as z:
        for item in src.infolist():
            if not item.filename.startswith("binaries/linux64"):
                z.writestr(item, src.read(item))
    write_system(tmp_path, SINGLE.format(fmu="nobin.fmu"))
    assert_user_error(cosim_cli("run", "system.toml", cwd=tmp_path), "no binary for this platform", "linux64", "win64")


def test_fmi1_fmu_is_rejected_saying_what_is_supported(tmp_path):
    with zipfile.ZipFile(tmp_path / "old.fmu", "w") as z:
        z.writestr("modelDescription.xml", MD_FMI1)
    write_system(tmp_path, SINGLE.format(fmu="old.fmu"))
    assert_user_error(cosim_cli("run", "system.toml", cwd=tmp_path), "FMI 1.0", "FMI 2.0 and FMI 3.0 co-simulation")


def test_model_exchange_only_fmu_is_accepted_but_needs_a_binary(tmp_path):
    # Model Exchange FMUs run under the master's integrator (cosim.me, tests/test_me.py)
    with zipfile.ZipFile(tmp_path / "me.fmu", "w") as z:
        z.writestr("modelDescription.xml", MD_ME_ONLY)
    write_system(tmp_path, SINGLE.format(fmu="me.fmu"))
    info = cosim_cli("info", "me.fmu", cwd=tmp_path)
    assert info.returncode == 0 and "model exchange" in info.stdout, info
    assert_user_error(cosim_cli("run", "system.toml", cwd=tmp_path), "no binary for this platform")


# ---- bad system files -------------------------------------------------------------------------------

def _osc(oscillator_dir: Path, replace: tuple[str, str] | None = None, append: str = "") -> Path:
    text = (oscillator_dir / "system.toml").read_text()
    if replace:
        assert replace[0] in text
        text = text.replace(*replace)
    return write_system(oscillator_dir, text + append, "broken.toml")


def test_unknown_component_suggests_closest(oscillator_dir):
    _osc(oscillator_dir, ('from = "position.x"', 'from = "positon.x"'))
    assert_user_error(cosim_cli("run", "broken.toml", cwd=oscillator_dir), "unknown component 'positon'",
                      "did you mean 'position'")


def test_unknown_variable_suggests_closest(oscillator_dir):
    _osc(oscillator_dir, ('to = "velocity.x"', 'to = "velocity.xx"'))
    assert_user_error(cosim_cli("run", "broken.toml", cwd=oscillator_dir), "has no variable 'xx'", "did you mean 'x'",
                      "line ")


def test_output_connected_to_output(oscillator_dir):
    _osc(oscillator_dir, ('to = "velocity.x"', 'to = "velocity.v"'))
    assert_user_error(cosim_cli("run", "broken.toml", cwd=oscillator_dir), "is an output")


def test_parameter_as_connection_target(oscillator_dir):
    _osc(oscillator_dir, ('to = "velocity.x"', 'to = "velocity.omega"'))
    assert_user_error(cosim_cli("run", "broken.toml", cwd=oscillator_dir), "is a parameter")


def test_input_driven_twice(oscillator_dir):
    _osc(oscillator_dir, append='\n[[connections]]\nfrom = "velocity.v"\nto = "velocity.x"\n')
    assert_user_error(cosim_cli("run", "broken.toml", cwd=oscillator_dir), "'velocity.x'", "driven twice")


def test_type_mismatch(oscillator_dir, third_party_fmus):
    shutil.copy(third_party_fmus["faulty"], oscillator_dir / "faulty.fmu")
    _osc(oscillator_dir, ('from = "velocity.v"\nto = "position.v"', 'from = "faulty.count"\nto = "position.v"'),
         append='\n[components.faulty]\nfmu = "faulty.fmu"\n')
    assert_user_error(cosim_cli("run", "broken.toml", cwd=oscillator_dir), "type mismatch", "Integer", "Real")


def test_stop_not_a_multiple_of_step(oscillator_dir):
    proc = cosim_cli("run", "system.toml", "--stop-time", "1.0005", "--step", "0.0005", cwd=oscillator_dir)
    assert proc.returncode == 0, proc.stderr   # 2001 steps of 0.5 ms: fine
    proc = cosim_cli("run", "system.toml", "--stop-time", "1.0005", cwd=oscillator_dir)
    assert_user_error(proc, "not a multiple of step")


def test_step_multiple_must_divide(oscillator_dir):
    _osc(oscillator_dir, ('fmu = "velocity.fmu"', 'fmu = "velocity.fmu"\nstep_multiple = 3'))
    assert_user_error(cosim_cli("run", "broken.toml", cwd=oscillator_dir), "step_multiple = 3", "does not divide")


def test_stop_before_start(oscillator_dir):
    _osc(oscillator_dir, ("stop = 2.0", "stop = -1.0"))
    assert_user_error(cosim_cli("run", "broken.toml", cwd=oscillator_dir), "must be after experiment.start")


def test_malformed_toml_names_line(oscillator_dir):
    write_system(oscillator_dir, "[experiment]\nstop = 1.0\nstep = = 0.1\n", "broken.toml")
    assert_user_error(cosim_cli("run", "broken.toml", cwd=oscillator_dir), "malformed TOML", "line 3")


def test_unknown_set_target(oscillator_dir):
    proc = cosim_cli("run", "system.toml", "--set", "position.x00=1", cwd=oscillator_dir)
    assert_user_error(proc, "no variable 'x00'", "did you mean 'x0'")


# ---- CSV inputs -------------------------------------------------------------------------------------

CSV_SYSTEM = """
[experiment]
stop = 1.0
step = 0.01
[components.f]
fmu = "faulty.fmu"
[[inputs]]
file = "in.csv"
[inputs.map]
{mapping}
"""


@pytest.mark.parametrize("csv, mapping, needles", [
    ("t,u\n0,1\n1,2\n", 'u = "f.u"', ["no time column 'time'"]),
    ("time,u\n0,1\n0.5,2\n0.4,3\n", 'u = "f.u"', ["time decreases at line 4"]),
    ("time,u\n0,1\n0.5,\n1,3\n", 'u = "f.u"', ["line 3 of in.csv, column 'u': the cell is empty"]),
    ("time,u\n0,1\n1,2\n", 'u = "f.uu"', ["has no variable 'uu'", "did you mean 'u'"]),
    ("time,u\n0,1\n1,2\n", 'w = "f.u"', ["column 'w' not in in.csv"]),
])
def test_bad_csv_inputs(tmp_path, third_party_fmus, csv, mapping, needles):
    shutil.copy(third_party_fmus["faulty"], tmp_path / "faulty.fmu")
    (tmp_path / "in.csv").write_text(csv)
    write_system(tmp_path, CSV_SYSTEM.format(mapping=mapping))
    assert_user_error(cosim_cli("run", "system.toml", cwd=tmp_path), *needles)


def test_csv_input_drives_fmu_linear_and_hold(tmp_path, third_party_fmus):
    shutil.copy(third_party_fmus["faulty"], tmp_path / "faulty.fmu")
    (tmp_path / "in.csv").write_text("time,u\n0,0\n1,10\n")
    write_system(tmp_path, CSV_SYSTEM.format(mapping='u = "f.u"') + '\n[outputs]\nvariables = ["f.u", "f.y"]\n')
    assert cosim_cli("run", "system.toml", "--out", "lin", cwd=tmp_path).returncode == 0
    rows = [list(map(float, r.split(","))) for r in (tmp_path / "lin/result.csv").read_text().splitlines()[1:]]
    t, u, y = zip(*rows, strict=True)
    assert abs(u[50] - 5.0) < 1e-12             # linear: u(0.5) = 5
    assert abs(y[51] - (u[50] + 0.51)) < 1e-12  # the step from 0.5 used the value at 0.5
    text = (tmp_path / "system.toml").read_text().replace('file = "in.csv"', 'file = "in.csv"\ninterpolation = "hold"')
    (tmp_path / "system.toml").write_text(text)
    assert cosim_cli("run", "system.toml", "--out", "hold", cwd=tmp_path).returncode == 0
    rows = [list(map(float, r.split(","))) for r in (tmp_path / "hold/result.csv").read_text().splitlines()[1:]]
    assert rows[50][1] == 0.0 and rows[-1][1] == 10.0


# ---- all problems at once, debug, run-time failure -------------------------------------------------

def test_validate_reports_every_problem_at_once(oscillator_dir):
    text = (oscillator_dir / "system.toml").read_text()
    text = text.replace('from = "position.x"', 'from = "positon.x"').replace('to = "position.v"', 'to = "position.x0"')
    text = text.replace("stop = 2.0", "stop = 2.00051").replace("x0 = 1.0", "x0 = 1.0, xo = 2.0")
    write_system(oscillator_dir, text, "broken.toml")
    proc = cosim_cli("validate", "broken.toml", cwd=oscillator_dir)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = [l for l in proc.stderr.splitlines() if l.startswith("error: ")]
    assert len(lines) >= 4, proc.stderr
    joined = "\n".join(lines)
    for needle in ("not a multiple of step", "unknown component 'positon'", "is a parameter", "no variable 'xo'"):
        assert needle in joined, (needle, joined)
    assert "4 problem(s) found" in proc.stderr


def test_debug_shows_traceback(tmp_path):
    write_system(tmp_path, SINGLE.format(fmu="missing.fmu"))
    proc = cosim_cli("--debug", "run", "system.toml", cwd=tmp_path)
    assert proc.returncode != 0 and "Traceback" in proc.stderr


def test_runtime_failure_keeps_results_and_exits_2(tmp_path, third_party_fmus):
    shutil.copy(third_party_fmus["faulty"], tmp_path / "faulty.fmu")
    write_system(tmp_path, SINGLE.format(fmu="faulty.fmu").replace("stop = 0.1", "stop = 1.0")
                 + "parameters = { fail_time = 0.3 }\n")
    proc = cosim_cli("run", "system.toml", "--out", "o", cwd=tmp_path)
    assert_user_error(proc, "component 'c'", "fmi2DoStep", "t=0.3", "step 31", "results so far kept")
    meta = json.loads((tmp_path / "o" / "result.json").read_text())
    assert meta["complete"] is False
    assert len((tmp_path / "o" / "result.csv").read_text().splitlines()) == 32


# ---- issue 12: no wrong answer without an error ------------------------------------------------------

def _csv_run(tmp_path: Path, third_party_fmus, csv: str, *args: str) -> object:
    shutil.copy(third_party_fmus["faulty"], tmp_path / "faulty.fmu")
    (tmp_path / "in.csv").write_text(csv)
    write_system(tmp_path, CSV_SYSTEM.format(mapping='u = "f.u"') + '\n[outputs]\nvariables = ["f.u"]\n')
    return cosim_cli("run", "system.toml", "--out", "o", *args, cwd=tmp_path)


@pytest.mark.parametrize("csv, needles", [
    # before: u = 5.0 and exit 0 (pandas took the extra field as the row index)
    ("time,u\n0,0,5\n1,1,5\n", ["in.csv", "line 2", "3 fields but the header has 2", "decimal commas?",
                                "use '.' as decimal separator"]),
    # before: exit 0 with the extra field dropped, or "no time column 'time'" with no hint of the cause
    ("time;u\n0;0,5\n1;1,5\n", ["in.csv", "line 1", "separated by ';'"]),
    ("time,u,u\n0,1,2\n1,2,3\n", ["column 'u' appears twice"]),
    ("time,u\n0,1\n1,2\n1,3\n1,4\n", ["time 1.0 appears on more than 2 rows", "lines 3-5"]),
    # before: "... value (np.float64(nan)) at line 2"
    ("time,u\n0,nan\n1,2\n", ["line 2 of in.csv, column 'u': 'nan' is not a finite number"]),
])
def test_csv_read_wrong_is_an_error_with_file_line_and_cause(tmp_path, third_party_fmus, csv, needles):
    proc = _csv_run(tmp_path, third_party_fmus, csv)
    assert_user_error(proc, *needles)
    assert "np.float64" not in proc.stderr
    assert not (tmp_path / "o" / "result.csv").exists()


def test_large_csv_with_a_mixed_column_runs_without_pandas_noise(tmp_path, third_party_fmus):
    """Before: "DtypeWarning: Columns (2: note) have mixed types" on stderr of a successful run."""
    n = 300_000
    rows = [f"{i * 1e-3!r},{i * 1e-3!r},{i if i < n - 10 else 'x'}" for i in range(n)]
    proc = _csv_run(tmp_path, third_party_fmus, "time,u,note\n" + "\n".join(rows) + "\n", "--quiet")
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    values = [line.split(",") for line in (tmp_path / "o" / "result.csv").read_text().splitlines()[1:]]
    assert [float(u) for _, u in values[::10]] == [float(t) for t, _ in values[::10]]   # u = t


def test_causality_in_messages_reads_as_english(tmp_path, third_party_fmus):
    """Before: "the interface needs an output, 'u' is a input"."""
    shutil.copy(third_party_fmus["faulty"], tmp_path / "faulty.fmu")
    (tmp_path / "mini.toml").write_text('name = "mini"\n[[variables]]\nname = "pos"\ncausality = "output"\n')
    (tmp_path / "map.toml").write_text('interface = "mini.toml"\n[variables]\npos = "u"\n')
    proc = cosim_cli("check", "faulty.fmu", "--mapping", "map.toml", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "'pos' -> 'u': the interface needs an output, 'u' is an input" in proc.stdout, proc.stdout
    assert " a output" not in proc.stdout and " a input" not in proc.stdout


def test_causality_of_a_parameter_reads_as_english(tmp_path, third_party_fmus):
    shutil.copy(third_party_fmus["faulty"], tmp_path / "faulty.fmu")
    write_system(tmp_path, SINGLE.format(fmu="faulty.fmu") + "parameters = { u = 1.0 }\n")
    proc = cosim_cli("validate", "system.toml", cwd=tmp_path)
    assert_user_error(proc, "'u' is an input, not a parameter")


def test_interface_names_without_a_mapping_are_one_line(tmp_path, third_party_fmus):
    """Before: one "has no variable" line per connection, input and output using the names (21 for our plant)."""
    shutil.copy(third_party_fmus["faulty"], tmp_path / "faulty.fmu")
    names = ["road_front_left", "road_front_right", "road_rear_left", "road_rear_right", "stroke_fl", "stroke_fr"]
    write_system(tmp_path, SINGLE.format(fmu="faulty.fmu") + "".join(f'[[inputs]]\nconstant = 0.0\nto = "c.{n}"\n'
                                                                   for n in names))
    proc = cosim_cli("validate", "system.toml", cwd=tmp_path)
    assert_user_error(proc, "component 'c' has no variables 'road_front_left', 'road_front_right'", "and 1 more",
                      "(6 names the system uses)", "give it a mapping (components.c.mapping")
    assert len([line for line in proc.stderr.splitlines() if line.startswith("error: ")]) == 1, proc.stderr
    # a few wrong names are still one line each, with their own did-you-mean
    write_system(tmp_path, SINGLE.format(fmu="faulty.fmu") + '[[inputs]]\nconstant = 0.0\nto = "c.uu"\n'
                 '[[connections]]\nfrom = "c.yy"\nto = "c.u"\n')
    proc = cosim_cli("validate", "system.toml", cwd=tmp_path)
    assert_user_error(proc, "has no variable 'yy'; did you mean 'y'?", "has no variable 'uu'; did you mean 'u'?")


def test_ssp_annotation_with_a_non_numeric_attribute_is_one_line(oscillator_dir):
    """Issue 12 point 2 on cosim's own annotation: `scale="soon"` there was a ValueError traceback."""
    assert cosim_cli("export", "system.toml", "sys.ssp", cwd=oscillator_dir).returncode == 0
    with zipfile.ZipFile(oscillator_dir / "sys.ssp") as z:
        members = {n: z.read(n) for n in z.namelist()}
    ssd = members["SystemStructure.ssd"].decode()
    annotation = ssd.index("org.cabin-cosim")
    at = ssd.index("<cosim:Connection ", annotation)
    end = ssd.index("/>", at)
    element = re.sub(r'\sscale="[^"]*"', "", ssd[at:end]).rstrip() + ' scale="soon"'
    members["SystemStructure.ssd"] = (ssd[:at] + element + ssd[end:]).encode()
    with zipfile.ZipFile(oscillator_dir / "bad.ssp", "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    proc = cosim_cli("validate", "bad.ssp", cwd=oscillator_dir)
    assert_user_error(proc, "annotation org.cabin-cosim", "scale='soon' is not a finite number")
    assert len(proc.stderr.strip().splitlines()) <= 2, proc.stderr   # the line (and the count)


@pytest.mark.parametrize("replace, needle", [
    (("step = 0.001", "setp = 0.001"), "unknown key experiment.setp; did you mean 'step'?"),   # not the stop given
    (('from = "position.x"', 'frm = "position.x"'), "did you mean 'from'?"),
    (('to = "velocity.x"', 'ot = "velocity.x"'), "did you mean 'to'?"),
])
def test_a_misspelt_required_key_is_one_line(oscillator_dir, replace, needle):
    """Before: the unknown key and then "needs step = ..." (or "needs to = ..."): two lines, one problem."""
    _osc(oscillator_dir, replace)
    proc = cosim_cli("validate", "broken.toml", cwd=oscillator_dir)
    assert_user_error(proc, needle)
    assert len([line for line in proc.stderr.splitlines() if line.startswith("error: ")]) == 1, proc.stderr


def test_a_broken_interface_file_is_one_line_per_problem(tmp_path, third_party_fmus):
    """Before: `unit = nan` was a TypeError traceback, `causality = "inptu"` and unknown keys were taken as given."""
    shutil.copy(third_party_fmus["faulty"], tmp_path / "faulty.fmu")
    text = (Path(__file__).parent / "data" / "interfaces" / "mini_plant.toml").read_text()
    for old, new in (('unit = "N"', "unit = nan"), ('causality = "output"\nunit = "m"', 'causality = "outptu"\nunit = "m"'),
                     ('unit = "rad"', 'unit = "rad"\nrnage = [-1, 1]')):
        assert old in text
        text = text.replace(old, new, 1)
    (tmp_path / "mine.toml").write_text(text)
    proc = cosim_cli("check", "faulty.fmu", "--interface", "mine.toml", cwd=tmp_path)
    assert_user_error(proc, "[[variables]] #1 ('force'): unit must be a unit name (a string)",
                      "[[variables]] #2 ('stroke'): causality must be \"input\", \"output\" or \"parameter\"",
                      "[[variables]] #3 ('pitch'): unknown key 'rnage'; did you mean 'range'?")
    assert len([line for line in proc.stderr.splitlines() if line.startswith("error: ")]) == 3, proc.stderr
    (tmp_path / "latin1.toml").write_bytes('name = "caf\xe9"\n'.encode("latin-1"))
    proc = cosim_cli("check", "faulty.fmu", "--interface", "latin1.toml", cwd=tmp_path)
    assert_user_error(proc, "latin1.toml: not a UTF-8 text file (byte 11)")
