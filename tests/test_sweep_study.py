"""Study files: the schema (unknown keys, types, file:line), the designs, and bad input through the CLI."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.errors import ValidationError
from cosim.sweep.study import STUDY_FILE, study_from_data

from conftest import ROOT, cosim_cli

BUMP = ROOT / "scenarios" / "systems" / "bump_20kmh_active_ds4000.toml"


def _study(text: str):
    import tomllib
    return study_from_data(tomllib.loads(text), name="s.toml", text=text)


def test_grid_is_every_combination_first_name_slowest():
    s = _study('[[vary]]\nname = "a.x"\nvalues = [1, 2]\n[[vary]]\nname = "b.y"\nrange = [0.0, 1.0]\ncount = 3\n')
    assert s.points == ({"a.x": 1, "b.y": 0.0}, {"a.x": 1, "b.y": 0.5}, {"a.x": 1, "b.y": 1.0},
                        {"a.x": 2, "b.y": 0.0}, {"a.x": 2, "b.y": 0.5}, {"a.x": 2, "b.y": 1.0})


def test_lhs_is_seeded_stratified_and_inside_the_range():
    text = ('[design]\ntype = "lhs"\nruns = 20\nseed = 7\n[[vary]]\nname = "a.x"\nrange = [10.0, 20.0]\n'
            '[[vary]]\nname = "a.n"\nrange = [1.0, 100.0]\nscale = "log"\ninteger = true\n'
            '[[vary]]\nname = "scenario.road_class"\nvalues = ["A", "B"]\n')
    a, b = _study(text), _study(text)
    assert a.points == b.points and len(a.points) == 20
    xs = sorted(p["a.x"] for p in a.points)
    # Latin hypercube: exactly one sample in each of the 20 equal strata of the range
    assert [int((x - 10.0) / 0.5) for x in xs] == list(range(20))
    assert all(isinstance(p["a.n"], int) and 1 <= p["a.n"] <= 100 for p in a.points)
    assert {p["scenario.road_class"] for p in a.points} == {"A", "B"}
    assert _study(text.replace("seed = 7", "seed = 8")).points != a.points


def test_sobol_sample_is_balanced():
    s = _study('[design]\ntype = "sobol"\nruns = 16\nseed = 1\n[[vary]]\nname = "a.x"\nrange = [0.0, 1.0]\n')
    xs = sorted(p["a.x"] for p in s.points)
    assert [int(x * 16) for x in xs] == list(range(16))   # a scrambled Sobol net: one point per 1/16


def test_list_design_and_set():
    s = _study('[set]\n"experiment.stop" = 1.0\nplant.k = 2\n[design]\ntype = "list"\n'
               '[[design.points]]\n"a.x" = 1\n[[design.points]]\n"a.x" = 3\n')
    assert s.points == ({"a.x": 1}, {"a.x": 3}) and s.fixed == {"experiment.stop": 1.0, "plant.k": 2}


@pytest.mark.parametrize("text, line, words", [
    ('[design]\ntype = "grid"\n[[vary]]\nname = "a.x"\nvalus = [1]\n', 5, ["unknown key vary #1.valus",
                                                                         "did you mean 'values'"]),
    ('[studdy]\nmetrics = ["final"]\n', 1, ["unknown section [studdy]", "did you mean [study]"]),
    ('[[vary]]\nname = "a.x"\nrange = [2.0, 2.0]\ncount = 3\n', 3, ["empty range"]),
    ('[[vary]]\nname = "a.x"\nvalues = []\n', 3, ["is empty"]),
    ('[design]\ntype = "lhs"\nruns = 0\n[[vary]]\nname = "a.x"\nrange = [0.0, 1.0]\n', 3,
     ["design.runs must be an integer >= 1, got 0"]),
    ('[design]\ntype = "list"\n', 2, ["zero runs"]),
    ('[design]\ntype = "sobol"\nruns = 10\n[[vary]]\nname = "a.x"\nrange = [0.0, 1.0]\n', 3, ["power of two"]),
    ('[design]\ntype = "latin"\n', 2, ['is not known (use "grid", "list", "lhs" or "sobol")']),
    ('[[vary]]\nname = "a.x"\nrange = [0.0, 1.0]\n', 2, ["needs count = N"]),
    ('[[vary]]\nname = "a.x"\nvalues = [1]\n[[vary]]\nname = "a.x"\nvalues = [2]\n', 5, ["varied twice"]),
])
def test_bad_study_files_name_file_and_line(text, line, words):
    with pytest.raises(ValidationError) as info:
        _study(text)
    message = info.value.problems[0]
    assert message.startswith(f"s.toml:{line}: "), message
    for w in words:
        assert w in message, (w, message)


def test_reference_is_generated_from_the_table():
    from cosim.schema import markdown
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- study reference: generated.*?-->\n(.*?)<!-- end of study reference -->", readme, re.S)
    assert block, "README has no generated study reference"
    assert block.group(1) == markdown(STUDY_FILE)


# ---------------------------------------------------------------------------------------------
# the CLI: one line, exit 2, before anything runs
# ---------------------------------------------------------------------------------------------


def _sweep(tmp_path: Path, study: str, *extra: str, system: Path | None = BUMP, timeout: float = 120):
    (tmp_path / "study.toml").write_text(study)
    args = ["sweep", *([str(system)] if system else []), str(tmp_path / "study.toml"), "--out", str(tmp_path / "o"),
            *extra]
    return cosim_cli(*args, cwd=tmp_path, timeout=timeout)


def _one_line(proc: subprocess.CompletedProcess) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [ln for ln in proc.stderr.strip().splitlines() if not ln.endswith("problem(s) found")]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


@pytest.mark.parametrize("study, words", [
    ('[[vary]]\nname = "plant.active_damper_rat"\nvalues = [1.0]\n',
     ["study.toml:2:", "no variable 'active_damper_rat'", "did you mean 'active_damper_rate'"]),
    ('[[vary]]\nname = "plantt.active_damper_rate"\nvalues = [1.0]\n',
     ["no component 'plantt'", "did you mean 'plant'"]),
    ('[[vary]]\nname = "experiment.stopp"\nvalues = [1.0]\n', ["unknown experiment setting 'stopp'",
                                                              "did you mean 'stop'"]),
    ('[[vary]]\nname = "scenario.speed"\nvalues = [1.0]\n', ["needs a [scenario] generator"]),
    ('[study]\nmetrics = ["rcii"]\n[[vary]]\nname = "plant.active_damper_rate"\nvalues = [1.0]\n',
     ["unknown metric function 'rcii'", "did you mean 'rci'"]),
    ('[[vary]]\nname = "plant.active_damper_rate"\nrange = [5.0, 1.0]\ncount = 2\n', ["study.toml:3:", "empty range"]),
    ('[design]\ntype = "list"\n[[vary]]\nname = "plant.active_damper_rate"\n', ["zero runs"]),
    ('[[vary]]\nname = "plant.active_damper_rate"\nvalues = [1.0]\nvalues_ = 3\n',
     ["study.toml:4:", "unknown key vary #1.values_"]),
])
def test_cli_bad_study(tmp_path, study, words):
    message = _one_line(_sweep(tmp_path, study))
    for w in words:
        assert w in message, (w, message)
    assert not (tmp_path / "o").exists()   # nothing ran, nothing written


def test_cli_generator_input_that_does_not_exist(tmp_path):
    study = '[scenario]\ngenerator = "cabin"\n[[vary]]\nname = "scenario.sped"\nvalues = [10.0]\n'
    message = _one_line(_sweep(tmp_path, study, system=None))
    assert "study.toml:4:" in message and "no input 'sped'" in message and "did you mean 'speed'" in message


def test_cli_unreachable_scheduler_is_one_line_within_the_timeout(tmp_path):
    with socket.socket() as s:   # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = _sweep(tmp_path, '[set]\n"experiment.stop" = 0.01\n[[vary]]\nname = "plant.active_damper_rate"\n'
                  'values = [1.0]\n', "--scheduler", f"127.0.0.1:{port}", "--quiet", timeout=90)  # no hang
    message = _one_line(proc)
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port} within 10 s" in message, message


def test_python_api_bad_study_raises_validation_error():
    import cosim
    with pytest.raises(ValidationError, match="no variable 'active_damper_rat'"):
        cosim.sweep(BUMP, {"vary": [{"name": "plant.active_damper_rat", "values": [1.0]}]})


def test_cosim_sweep_is_the_function_and_the_package_stays_importable():
    import cosim
    from cosim.sweep import Session  # noqa: F401
    assert callable(cosim.sweep)
    assert subprocess.run([sys.executable, "-c", "import cosim.sweep.driver"], check=False).returncode == 0
