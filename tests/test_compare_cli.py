"""`cosim compare` on the command line: exit codes, table, JSON, plots, through the installed CLI."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.compare import compare_results, main as compare_main
from cosim.errors import CosimError


def _cosim_command() -> list[str]:
    exe = shutil.which("cosim")
    return [exe] if exe else [sys.executable, "-m", "cosim"]


def cosim(*args, cwd=None) -> subprocess.CompletedProcess:
    """Run the installed ``cosim`` entry point (or ``python -m cosim``) in a subprocess."""
    return subprocess.run([*_cosim_command(), *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


@pytest.fixture
def files(tmp_path):
    t = np.linspace(0.0, 10.0, 1001)
    ref = pd.DataFrame({"time": t, "plant.z": np.sin(t), "plant.v": np.cos(t),
                        "ctrl.u": np.where(t >= 2.0, 1.0, 0.0)})
    good = ref.copy()
    good["ctrl.u"] = np.where(t >= 2.01, 1.0, 0.0)  # a step one sample late: inside the tube
    bad = ref.copy()
    bad.loc[700, "plant.z"] += 0.5  # spike at t = 7 s
    bad["plant.v"] = bad["plant.v"] * 1.1
    paths = {}
    for name, frame in {"ref": ref, "good": good, "bad": bad}.items():
        paths[name] = tmp_path / f"{name}.csv"
        frame.to_csv(paths[name], index=False)
    return paths


def test_pass_exit_0_with_table(files):
    proc = cosim("compare", files["good"], files["ref"])
    assert proc.returncode == 0, proc.stderr
    assert "all signals inside the tube" in proc.stdout
    rows = {line.split()[0]: line.split()[1] for line in proc.stdout.splitlines()
            if line.startswith(("plant.", "ctrl."))}
    assert rows == {"plant.z": "pass", "plant.v": "pass", "ctrl.u": "pass"}


def test_fail_exit_1_names_signal_and_time(files):
    proc = cosim("compare", files["bad"], files["ref"])
    assert proc.returncode == 1, proc.stderr
    assert "2 of 3 signals outside the tube" in proc.stdout
    z_row = next(line for line in proc.stdout.splitlines() if line.startswith("plant.z"))
    assert "FAIL" in z_row and " 7 " in f"{z_row} "  # worst deviation at t = 7 s


def test_signals_and_margins_options(files):
    assert cosim("compare", files["bad"], files["ref"], "--signals", "ctrl.*").returncode == 0
    assert cosim("compare", files["bad"], files["ref"], "--signals", "plant.v",
                 "--value-margin", "0.06").returncode == 0
    # the late step fails with no time margin at all, passes with an absolute one
    assert cosim("compare", files["good"], files["ref"], "--rel-time-margin", "0").returncode == 1
    assert cosim("compare", files["good"], files["ref"], "--rel-time-margin", "0",
                 "--time-margin", "0.015").returncode == 0


def test_map_renames(files, tmp_path):
    renamed = pd.read_csv(files["good"]).rename(columns={"plant.z": "body.heave"})
    renamed.to_csv(tmp_path / "renamed.csv", index=False)
    missing = cosim("compare", tmp_path / "renamed.csv", files["ref"])
    assert missing.returncode == 2 and "plant.z" in missing.stderr and "--map" in missing.stderr
    assert cosim("compare", tmp_path / "renamed.csv", files["ref"],
                 "--map", "body.heave=plant.z").returncode == 0


def test_json_output_parses(files):
    proc = cosim("compare", files["bad"], files["ref"], "--json")
    assert proc.returncode == 1
    report = json.loads(proc.stdout)
    assert report["passed"] is False and report["n_failed"] == 2
    by_name = {s["name"]: s for s in report["signals"]}
    assert by_name["plant.z"]["worst_time"] == pytest.approx(7.0)
    assert by_name["ctrl.u"]["passed"] is True
    assert report["tube"] == {"time_margin": 0.0, "rel_time_margin": 0.002, "value_margin": 0.01,
                              "abs_margin": 1e-9}


def test_plot_writes_pngs_only_for_failing_signals(files, tmp_path):
    plots = tmp_path / "plots"
    proc = cosim("compare", files["bad"], files["ref"], "--plot", plots, "--json")
    assert proc.returncode == 1
    written = sorted(p.name for p in plots.iterdir())
    assert written == ["plant.v.png", "plant.z.png"]
    assert all((plots / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for name in written)
    assert sorted(Path(p).name for p in json.loads(proc.stdout)["plots"]) == written
    # nothing failing: no plots
    clean = tmp_path / "clean"
    assert cosim("compare", files["good"], files["ref"], "--plot", clean).returncode == 0
    assert not clean.exists() or not any(clean.iterdir())


@pytest.mark.parametrize("make_args, message", [
    (lambda f, d: [d / "missing.csv", f["ref"]], "file not found"),
    (lambda f, d: [d / "empty.csv", f["ref"]], "empty"),
    (lambda f, d: [d / "headerless.csv", f["ref"]], "not column names"),
    (lambda f, d: [f["good"], f["ref"], "--signals", "nothing.*"], "matches no column"),
    (lambda f, d: [f["good"], f["ref"], "--map", "novalue"], "OLD=NEW"),
    (lambda f, d: [f["good"], f["ref"], "--value-margin", "-1"], "value_margin"),
])
def test_bad_input_exit_2_one_line_no_traceback(files, tmp_path, make_args, message):
    (tmp_path / "empty.csv").write_text("")
    (tmp_path / "headerless.csv").write_text("0,1\n1,2\n")
    proc = cosim("compare", *make_args(files, tmp_path))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and message in errors[0], proc.stderr


def test_unparsable_number_option_is_exit_2(files):
    proc = cosim("compare", files["good"], files["ref"], "--time-margin", "abc")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_standalone_harness_same_exit_codes(files, capsys):
    """``python -m cosim.compare`` works without the rest of the CLI (used before cli.py existed)."""
    assert compare_main([str(files["good"]), str(files["ref"])]) == 0
    capsys.readouterr()
    assert compare_main([str(files["bad"]), str(files["ref"]), "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["n_failed"] == 2
    assert compare_main([str(files["good"]), str(files["ref"]), "--signals", "zzz"]) == 2
    assert "error: signal pattern 'zzz'" in capsys.readouterr().err


# ---- issue 12 (messages) and issue 11 (text columns) ------------------------------------------------

def test_a_directory_is_named_as_such(files, tmp_path):
    """Before: "file not found" for a directory that exists; now it says what it is and what to give."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    proc = cosim("compare", run_dir, files["ref"])
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "is a directory, not a CSV file" in proc.stderr and "not found" not in proc.stderr, proc.stderr
    shutil.copy(files["good"], run_dir / "result.csv")
    proc = cosim("compare", run_dir, files["ref"])
    assert proc.returncode == 2 and f"did you mean {run_dir / 'result.csv'}?" in proc.stderr, proc.stderr


def _many_signals(tmp_path: Path) -> tuple[Path, Path]:
    t = np.linspace(0.0, 1.0, 11)
    frame = pd.DataFrame({"time": t, **{f"plant.s{i:04d}": np.sin(t + i) for i in range(3000)}})
    frame.to_csv(tmp_path / "many.csv", index=False)
    return tmp_path / "many.csv", tmp_path / "many.csv"


def test_output_into_a_closed_pipe_ends_quietly(tmp_path):
    """`cosim compare ... | head`: before, "error: Broken pipe" (exit 2); now silent, exit 141 like a Unix tool."""
    result, reference = _many_signals(tmp_path)   # a table of 3000 rows: far more than a pipe buffer
    shell = subprocess.run(f"{' '.join(_cosim_command())} compare {result} {reference} | head -n 1",
                           shell=True, capture_output=True, text=True, timeout=120)
    assert shell.stdout.startswith(f"{result} vs {reference}: all signals inside the tube"), shell.stdout
    assert shell.stderr == "", shell.stderr
    proc = subprocess.Popen([*_cosim_command(), "compare", str(result), str(reference)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()   # the reader is gone before the first line is written
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and stderr == "", stderr


def test_text_columns_outside_the_signals_are_fine(files, tmp_path):
    """Issue 11: a reference with a non-numeric column was refused even when that column is not compared."""
    reference = pd.read_csv(files["ref"])
    reference["note"] = np.where(reference["time"] < 5, "before", "after")
    reference.to_csv(tmp_path / "annotated.csv", index=False)
    proc = cosim("compare", files["good"], tmp_path / "annotated.csv", "--signals", "plant.*", "ctrl.u")
    assert proc.returncode == 0, proc.stderr
    proc = cosim("compare", files["good"], tmp_path / "annotated.csv")   # all reference columns: 'note' too
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    [line] = proc.stderr.splitlines()
    assert "column 'note' has 'before', which is not a number" in line and "--signals" in line, line
    # the same on the result side, and for DataFrames through the Python API
    proc = cosim("compare", tmp_path / "annotated.csv", files["ref"], "--signals", "plant.z")
    assert proc.returncode == 0, proc.stderr
    report = compare_results(reference, pd.read_csv(files["ref"]), signals=["plant.z"])
    assert report.passed
    with pytest.raises(CosimError, match="column 'note' is not numeric"):
        compare_results(pd.read_csv(files["ref"]).assign(note="x"), reference, signals=["note"])


def test_a_compared_text_column_is_refused_even_when_the_result_has_it(tmp_path):
    (tmp_path / "a.csv").write_text("time,mode\n0,idle\n1,run\n")
    proc = cosim("compare", tmp_path / "a.csv", tmp_path / "a.csv", "--signals", "mode")
    assert proc.returncode == 2 and "signal 'mode' cannot be compared" in proc.stderr, proc.stderr


@pytest.mark.parametrize("text, message", [
    ("time,u\n0,0,5\n1,1,5\n", ":2: row has 3 values but the header names 2 columns; decimal commas?"),
    ("time;u\n0;0.5\n1;1,5\n", "decimal commas (line 3) and decimal points (line 2)"),
    ("time,u\n0,1_0\n1,2\n", ":2: column 'u' has '1_0', which is not a number"),
    (b"time,u\n0,\x00\x01\n", "is not a text file"),
])
def test_values_are_never_read_wrong(tmp_path, text, message):
    """Lenient about headers, never about values: each of these was read with wrong numbers and exit 0."""
    path = tmp_path / "odd.csv"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    proc = cosim("compare", path, path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    [line] = proc.stderr.splitlines()
    assert line.startswith("error: ") and message in line, line
