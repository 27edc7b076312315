"""The system-file schema (cosim/schema/) through the real CLI: every unknown key, wrong type, non-boolean
boolean and impossible experiment is one line ``error: file:line: ...`` with exit 2; specs are frozen."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import cosim
from conftest import ROOT, cosim_cli
from cosim.errors import CosimError, ValidationError
from cosim.schema import COMPONENT, REQUIRED, SYSTEM_FILE, Document, FrozenDict, Integer, Key, Section, String, markdown
from cosim.system import load_system_spec, parse_system, validate


def broken(directory: Path, *edits: tuple[str, str], append: str = "") -> str:
    """The oscillator system with text edits (each must apply), written as broken.toml."""
    text = (directory / "system.toml").read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    (directory / "broken.toml").write_text(text + append)
    return "broken.toml"


def errors(proc: subprocess.CompletedProcess) -> list[str]:
    """The error lines of a failed command, after checking the error contract."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert lines and all(line.startswith("error: ") for line in lines[:-1]), proc.stderr
    assert re.fullmatch(r"\d+ problem\(s\) found", lines[-1]) or lines[-1].startswith("error: "), proc.stderr
    return [line for line in lines if line.startswith("error: ")]


# ---- unknown keys, everywhere, with a suggestion ---------------------------------------------------

UNKNOWN = [
    ("section", (("[outputs]", "[output]"),), "", "unknown section [output]; did you mean [outputs]?"),
    ("experiment", (("algorithm = ", "algoritm = "),), "", "unknown key experiment.algoritm; did you mean 'algorithm'?"),
    ("components", (("[components.velocity]\n", "[components.velocity]\nisolat = true\n"),), "",
     "unknown key components.velocity.isolat; did you mean 'isolate'?"),
    ("connections", (('to = "velocity.x"\n', 'to = "velocity.x"\nscael = 2.0\n'),), "",
     "unknown key connections #1.scael; did you mean 'scale'?"),
    ("inputs", (), '\n[[inputs]]\nconstant = 1.0\nto = "velocity.x"\ninterpolaton = "hold"\n',
     "unknown key inputs #1.interpolaton; did you mean 'interpolation'?"),
    ("outputs", (("variables = [", "variabels = ["),), "",
     "unknown key outputs.variabels; did you mean 'variables'?"),
]


@pytest.mark.parametrize("where, edits, append, needle", UNKNOWN, ids=[u[0] for u in UNKNOWN])
def test_unknown_key_in_every_section_is_an_error_with_a_suggestion(oscillator_dir, where, edits, append, needle):
    name = broken(oscillator_dir, *edits, append=append)
    lines = errors(cosim_cli("validate", name, cwd=oscillator_dir))
    assert len(lines) == 1 and needle in lines[0], lines
    assert re.match(r"error: broken\.toml:\d+: ", lines[0]), lines   # the line of the key
    assert errors(cosim_cli("run", name, cwd=oscillator_dir)) == lines


def test_the_misspelt_outputs_key_no_longer_records_everything(oscillator_dir):
    """`[outputs] variabels = [...]` used to be ignored silently (all outputs recorded, exit 0)."""
    name = broken(oscillator_dir, ("variables = [", "variabels = ["))
    proc = cosim_cli("run", name, "--out", "o", cwd=oscillator_dir)
    assert errors(proc) and not (oscillator_dir / "o" / "result.csv").exists()


def test_line_numbers_point_at_the_key(oscillator_dir):
    name = broken(oscillator_dir, ("[components.velocity]\n", "[components.velocity]\nisolate = 1\n"))
    text = (oscillator_dir / name).read_text().splitlines()
    (line,) = errors(cosim_cli("validate", name, cwd=oscillator_dir))
    number = int(line.split(":")[2])
    assert text[number - 1] == "isolate = 1", (line, text[number - 1])


# ---- types ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("edits, needle", [
    ((("[components.velocity]\n", '[components.velocity]\nisolate = "no"\n'),),
     "components.velocity.isolate must be true or false (a TOML boolean, without quotes), got 'no' (a string)"),
    ((("[components.velocity]\n", '[components.velocity]\nlogging = "off"\n'),),
     "components.velocity.logging = 'off' is not known; true and false are written without quotes"),
    ((("[components.velocity]\n", '[components.velocity]\nisolate = 0\n'),),
     "components.velocity.isolate must be true or false"),
    ((("stop = 2.0", 'stop = "2.0"'),), "experiment.stop must be a number, got '2.0' (a string)"),
    ((("step = 0.001", "step = -0.001"),), "experiment.step must be a positive number, got -0.001"),
    ((("[components.velocity]\n", "[components.velocity]\nstep_multiple = 1.5\n"),),
     "components.velocity.step_multiple must be an integer >= 1, got 1.5 (a float)"),
    ((('variables = ["position.x", "velocity.v"]', "variables = 5"),),
     "outputs.variables must be an array of names or globs, got 5 (an integer)"),
    ((("parameters = { x0 = 1.0 }", "parameters = 3"),),
     "components.position.parameters must be a table, got 3 (an integer)"),
    ((('algorithm = "gauss-seidel"', 'algorithm = "gauss_seidel"'),),
     "experiment.algorithm = 'gauss_seidel' is not known; did you mean 'gauss-seidel'?"),
    ((('from = "position.x"', "from = 1"),), 'connections #1.from must be a string "component.variable", got 1 (an integer)'),
    ((('fmu = "position.fmu"', 'fmu = "position.fmu"\nfmi_version = 2.0'),),
     "components.position.fmi_version = 2.0 is not known"),
    ((('order = ["position", "velocity"]', 'order = "position"'),), "experiment.order must be an array of strings"),
])
def test_wrong_types_are_one_line_each(oscillator_dir, edits, needle):
    lines = errors(cosim_cli("validate", broken(oscillator_dir, *edits), cwd=oscillator_dir))
    assert len(lines) == 1 and needle in lines[0], lines


def test_logging_takes_true_false_or_all(oscillator_dir):
    for value in ("true", "false", '"all"'):
        name = broken(oscillator_dir, ("[components.velocity]\n", f"[components.velocity]\nlogging = {value}\n"))
        proc = cosim_cli("validate", name, cwd=oscillator_dir)
        assert proc.returncode == 0, (value, proc.stderr)
    assert cosim.load_system(oscillator_dir / name).spec.components["velocity"].logging == "all"


def test_every_problem_of_the_file_at_once(oscillator_dir):
    name = broken(oscillator_dir, ("algorithm = ", "algoritm = "), ("stop = 2.0", 'stop = "2"'),
                  ("parameters = { x0 = 1.0 }", 'parameters = { x0 = 1.0 }\nisolate = "yes"'),
                  ("variables = [", "variabels = ["))
    lines = errors(cosim_cli("validate", name, cwd=oscillator_dir))
    assert len(lines) == 4, lines


@pytest.mark.parametrize("body, needle", [
    ("experiment = 5\n", "[experiment] must be a table, got 5 (an integer)"),
    ("components = 5\n", "[components] must be a table of [components.NAME] tables, got 5 (an integer)"),
    ("connections = 5\n", "connections must be an array of tables ([[connections]]), got 5 (an integer)"),
    ("connections = [5]\n", "[[connections]] #1 must be a table, got 5 (an integer)"),
    ("outputs = []\n", "[outputs] must be a table, got [] (an array)"),
])
def test_a_section_of_the_wrong_shape_is_one_clear_line(oscillator_dir, body, needle):
    """`experiment = 5` used to print four lines of follow-on noise."""
    text = (oscillator_dir / "system.toml").read_text()
    section = body.split(" ")[0]
    (oscillator_dir / "broken.toml").write_text(body + _without_section(text, section))
    lines = errors(cosim_cli("validate", "broken.toml", cwd=oscillator_dir))
    assert len(lines) == 1 and needle in lines[0], lines


def _without_section(text: str, name: str) -> str:
    """The TOML text without the tables of one top-level section (so a replacement does not clash)."""
    out, skip = [], False
    for line in text.splitlines():
        header = re.match(r"^\s*\[\[?\s*([A-Za-z_]+)", line)
        if header:
            skip = header.group(1) == name
        if not skip:
            out.append(line)
    return "\n".join(out) + "\n"


def test_inputs_need_file_or_constant_and_only_their_keys(oscillator_dir):
    name = broken(oscillator_dir, append='\n[[inputs]]\nconstant = 1.0\n\n[[inputs]]\nfile = "x.csv"\nto = "a.b"\n'
                                         '[inputs.map]\nu = "velocity.x"\n\n[[inputs]]\ninterpolation = "hold"\n')
    joined = "\n".join(errors(cosim_cli("validate", name, cwd=oscillator_dir)))
    for needle in ('inputs #1: a constant input needs to = "component.input"',
                   "inputs #2.to does not apply to a file input; remove it",
                   "inputs #3 needs either file = ", "not neither"):
        assert needle in joined, (needle, joined)


# ---- overrides and limits -------------------------------------------------------------------------

def test_step_nan_on_a_toml_file_names_the_option(oscillator_dir):
    """`--step nan` used to say "SSP files carry none" (and then complain about outputs.interval)."""
    (line,) = errors(cosim_cli("validate", "system.toml", "--step", "nan", cwd=oscillator_dir))
    assert "--step must be a finite positive number, got nan" in line and "SSP" not in line, line
    (line,) = errors(cosim_cli("run", "system.toml", "--stop-time=-inf", cwd=oscillator_dir))
    assert "--stop-time must be a finite number, got -inf" in line, line


def test_too_many_steps_are_refused_with_the_figure(oscillator_dir):
    (line,) = errors(cosim_cli("validate", "system.toml", "--stop-time", "1e12", "--step", "1e-6", cwd=oscillator_dir))
    assert "1e+18 steps" in line and "limit of 1000000000 steps" in line and "max_steps" in line, line
    proc = cosim_cli("run", "system.toml", "--stop-time", "1e300", "--step", "1e-300", "--out", "o", cwd=oscillator_dir)
    (line,) = errors(proc)   # used to be an OverflowError traceback
    assert "more than 1e308 steps" in line, line


def test_max_steps_is_a_documented_key(oscillator_dir):
    name = broken(oscillator_dir, ("step = 0.001", "step = 0.001\nmax_steps = 1999"))
    (line,) = errors(cosim_cli("validate", name, cwd=oscillator_dir))
    assert "2000 steps" in line and "limit of 1999 steps" in line, line
    name = broken(oscillator_dir, ("step = 0.001", "step = 0.001\nmax_steps = 2000"))
    assert cosim_cli("validate", name, cwd=oscillator_dir).returncode == 0


def test_message_grammar(oscillator_dir):
    name = broken(oscillator_dir, ("parameters = { x0 = 1.0 }", "parameters = { x0 = 1.0, v = 0.0 }"))
    (line,) = errors(cosim_cli("validate", name, cwd=oscillator_dir))
    assert "'v' is an input, not a parameter" in line, line


def test_fmu_with_neither_interface(tmp_path):
    import zipfile
    md = ('<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="n" guid="{3}">'
          "<ModelVariables/></fmiModelDescription>")
    with zipfile.ZipFile(tmp_path / "n.fmu", "w") as z:
        z.writestr("modelDescription.xml", md)
    (tmp_path / "s.toml").write_text('[experiment]\nstop = 1.0\nstep = 0.1\n[components.n]\nfmu = "n.fmu"\n')
    (line,) = errors(cosim_cli("validate", "s.toml", cwd=tmp_path))
    assert "has no co-simulation or Model Exchange interface;" in line and "no interface but" not in line, line


# ---- frozen specs -----------------------------------------------------------------------------------

def test_specs_are_frozen_and_overrides_make_new_ones(oscillator_dir):
    system = cosim.load_system(oscillator_dir / "system.toml")
    spec = system.spec
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.experiment.step = 1.0   # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.components["position"].isolate = True   # type: ignore[misc]
    for mapping in (spec.components, spec.components["position"].parameters):
        with pytest.raises(TypeError):
            mapping["x"] = 1   # type: ignore[index]
    assert isinstance(spec.connections, tuple) and isinstance(spec.outputs.variables, tuple)
    system.set("position.x0", 2.0)
    resolved = system.validate(stop_time=1.0, step=0.01)
    assert system.spec is spec and spec.experiment.stop == 2.0 and spec.components["position"].start == {}
    assert resolved.spec.experiment.stop == 1.0 and resolved.spec.components["position"].start == {"x0": 2.0}
    with pytest.raises(dataclasses.FrozenInstanceError):
        resolved.order = ()   # type: ignore[misc]
    changed = spec.with_component("velocity", step_multiple=2).with_outputs(interval=0.02)
    assert changed.components["velocity"].step_multiple == 2 and spec.components["velocity"].step_multiple == 1
    with pytest.raises(CosimError, match="did you mean 'velocity'"):
        spec.with_component("velocty", isolate=True)


def test_validate_does_not_change_its_input(oscillator_dir):
    """It used to set exp.step = 1.0 on a spec without a step (an SSP file)."""
    spec = load_system_spec(oscillator_dir / "system.toml").with_experiment(step=float("nan"))
    before = repr(spec)
    with pytest.raises(ValidationError, match="has no step size"):
        validate(spec)
    assert repr(spec) == before


def test_frozen_specs_still_pickle_and_serialise(oscillator_dir):
    import json
    import pickle
    spec = load_system_spec(oscillator_dir / "system.toml")
    assert pickle.loads(pickle.dumps(spec)) == spec
    assert json.loads(json.dumps(spec.components["velocity"].parameters)) == {"omega": 6.283185307179586, "v0": 0.0}


# ---- the table is the reference --------------------------------------------------------------------

def test_readme_reference_is_generated_from_the_table():
    readme = (ROOT / "README.md").read_text()
    begin = "<!-- schema reference: generated by `python -m cosim.schema --markdown`, do not edit by hand -->\n"
    end = "<!-- end of schema reference -->"
    assert begin in readme and end in readme
    block = readme.split(begin, 1)[1].split(end, 1)[0]
    generated = subprocess.run([sys.executable, "-m", "cosim.schema", "--markdown"], capture_output=True, text=True,
                               check=True).stdout
    assert block == generated, "README is stale: paste the output of `python -m cosim.schema --markdown`"
    for section in SYSTEM_FILE.sections:
        for key in section.keys:
            assert f"| `{key.name}` |" in block


def test_readme_example_uses_only_known_keys():
    readme = (ROOT / "README.md").read_text()
    example = readme.split("## System file (TOML)", 1)[1].split("```toml\n", 1)[1].split("```", 1)[0]
    spec = parse_system(tomllib.loads(example), base_dir=ROOT)
    assert spec.components["position"].isolate is True and len(spec.inputs) == 2


def test_a_new_key_is_one_line_and_reaches_the_spec(monkeypatch):
    """How another module adds a key: one Key in the section's table; no field -> ``extras``."""
    import cosim.system as system
    limits = COMPONENT.with_key(Key("limits", Integer(minimum=0), 0, "a test key"))
    monkeypatch.setattr(system, "COMPONENT", limits)
    monkeypatch.setattr(system, "SYSTEM_FILE", SYSTEM_FILE.with_section(limits))
    data = {"experiment": {"stop": 1.0, "step": 0.1}, "components": {"a": {"fmu": "a.fmu", "limits": 3}}}
    assert system.parse_system(data, base_dir=ROOT).components["a"].extras == {"limits": 3}
    with pytest.raises(ValidationError, match="limits must be an integer >= 0"):
        system.parse_system({**data, "components": {"a": {"fmu": "a.fmu", "limits": -1}}}, base_dir=ROOT)
    assert "| `limits` |" in markdown(system.SYSTEM_FILE)


def test_the_machinery_checks_other_files_too():
    """A mapping-like file declared with the same pieces gets the same messages."""
    doc = Document("mapping file", (Section("variables", form="named", keys=(Key("name", String(), REQUIRED),)),))
    problems: list[str] = []
    doc.check({"variables": {"force": {"nmae": "f"}}, "interfaces": 1}, lambda path, msg: problems.append(msg))
    assert any("unknown section [interfaces]" in p for p in problems)
    assert any("unknown key variables.force.nmae; did you mean 'name'?" in p for p in problems)
    assert isinstance(FrozenDict(a=1), dict)
