"""Results of real runs: in memory (nothing written), Parquet, ``[outputs] format``, crash-safe CSV.

The crash test runs ``cosim run`` on an in-process FMU that segfaults after a few seconds of
wall time and checks what a user finds afterwards: the header, every row older than one second
(each row carries the FMU's own wall clock), whole lines, and a sidecar saying incomplete.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import cosim
from cosim import PythonComponent, SimulationError, System

from conftest import TEST_FMUS, _build, cosim_cli

ROOT = Path(__file__).resolve().parents[1]
BUMP = ROOT / "scenarios" / "systems" / "bump_20kmh_active_ds4000.toml"


def _counter_system(fail_at: float | None = None) -> System:
    def step(t, h, inputs, state):
        if fail_at is not None and t + h > fail_at:
            raise SimulationError(f"deliberate failure at t={t + h:g} s")
        return {"y": t + h, "n": int(round((t + h) / h))}
    comp = PythonComponent("c", outputs={"y": 0.0, "n": 0}, step=step)
    return System.from_components([comp], stop=1.0, step=0.01)


def _temp_entries() -> set[str]:
    return {p for p in os.listdir(tempfile.gettempdir()) if p.startswith("cosim-")}


def test_run_without_out_writes_nothing_and_keeps_the_arrays(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = _temp_entries()
    result = _counter_system().run()
    assert _temp_entries() <= before and not list(tmp_path.iterdir())   # nothing new left behind (others may clean /tmp)
    assert result.in_memory and result.complete and result.path is None
    df = result.df
    assert len(df) == 101 and df["c.y"].iloc[-1] == 1.0 and df["c.n"].dtype == np.int64
    assert list(df["c.n"]) == list(range(101))
    written = result.to_csv(tmp_path / "out" / "result.csv")
    on_disk = _counter_system().run(out=tmp_path / "run")
    assert written.path.read_bytes() == on_disk.path.read_bytes()   # the same text as a run writing it
    pd.testing.assert_frame_equal(on_disk.df, df)


def test_the_arrays_of_an_in_memory_result_are_its_frame_without_pandas(tmp_path):
    """``Result.arrays()``: time, names and values as the DataFrame would hold them (integer columns as
    floats), views of the kept rows; None once the DataFrame has taken them, and for a result on disk."""
    result = _counter_system().run()
    arrays = result.arrays()
    assert arrays is not None and arrays.names == ["c.y", "c.n"] and len(arrays) == 101
    assert "c.n" in arrays and "c.x" not in arrays
    with pytest.raises(KeyError):
        arrays.column("c.x")
    df = result.df
    assert np.array_equal(arrays.time, df.index.to_numpy()) and arrays.values.dtype == np.float64
    for name in df.columns:
        assert np.array_equal(arrays.column(name), df[name].to_numpy(dtype=float))
    assert np.shares_memory(arrays.values, df["c.y"].to_numpy())   # no copy of the rows
    assert result.arrays() is None   # the frame holds the rows now
    assert _counter_system().run(out=tmp_path / "run").arrays() is None


def test_a_failed_run_in_memory_carries_the_rows_so_far(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SimulationError, match="deliberate failure") as info:
        _counter_system(fail_at=0.5).run()
    partial = info.value.result
    assert not partial.complete and partial.in_memory
    assert partial.df.index[-1] == pytest.approx(0.5) and "deliberate failure" in partial.meta["error"]
    assert not list(tmp_path.iterdir())


def test_keep_writes_the_same_files_and_gives_their_frame_from_memory(tmp_path, monkeypatch):
    plain = cosim.load_system(BUMP).run(stop_time=0.5, out=tmp_path / "plain")
    kept = cosim.load_system(BUMP).run(stop_time=0.5, out=tmp_path / "kept", keep=True)
    assert kept.path == tmp_path / "kept" / "result.csv" and not kept.in_memory and kept.complete
    assert kept.path.read_bytes() == plain.path.read_bytes()
    volatile = ("created", "wall_time_s")
    same = lambda meta: {k: v for k, v in json.loads(json.dumps(meta, default=str)).items()  # noqa: E731
                         if k not in volatile}
    assert same(json.loads(kept.sidecar_path.read_text())) == same(plain.meta) == same(kept.meta)
    monkeypatch.setattr("cosim.results.result.read_result_csv", lambda *a, **k: pytest.fail("read back"))
    df = kept.df   # from memory: bit for bit the frame the CSV reads back as (checked below, after the patch)
    monkeypatch.undo()
    back = plain.df
    pd.testing.assert_frame_equal(df, back, check_exact=True)
    assert np.array_equal(df.to_numpy().view(np.int64), back.to_numpy().view(np.int64))

    with pytest.raises(SimulationError, match="deliberate failure") as info:   # nothing lost on a failure
        _counter_system(fail_at=0.5).run(out=tmp_path / "failed", keep=True)
    partial = info.value.result
    meta = json.loads((tmp_path / "failed" / "result.json").read_text())
    assert partial.path == tmp_path / "failed" / "result.csv" and meta["complete"] is False and not partial.complete
    assert meta["rows"] == len(partial.df) == 51 and partial.df["c.n"].dtype == np.int64
    pd.testing.assert_frame_equal(partial.df, cosim.results.read_result_csv(partial.path))


def test_parquet_run_gives_the_csv_runs_frame(tmp_path):
    system = cosim.load_system(BUMP)
    csv = system.run(stop_time=0.5, out=tmp_path / "csv")
    pq = system.run(stop_time=0.5, out=tmp_path / "pq", format="parquet")
    mem = system.run(stop_time=0.5)
    assert csv.path.name == "result.csv" and pq.path.name == "result.parquet"
    assert not (tmp_path / "pq" / "result.csv").exists()
    pd.testing.assert_frame_equal(csv.df, pq.df)
    pd.testing.assert_frame_equal(csv.df, mem.df)
    meta = json.loads((tmp_path / "pq" / "result.json").read_text())
    assert meta["format"] == "parquet" and meta["complete"] and meta["rows"] == 501
    assert meta["components"]["plant"]["parameters"] == {"configuration": 3, "active_damper_rate": 4000.0}


def test_outputs_format_key_and_the_cli_flag(tmp_path):
    text = BUMP.read_text().replace('[outputs]\n', '[outputs]\nformat = "parquet"\n')
    (tmp_path / "sys.toml").write_text(text)
    shutil.copy(BUMP.with_name("bump_20kmh_inputs.csv"), tmp_path)
    proc = cosim_cli("run", "sys.toml", "--stop-time", "0.2", "--out", "a", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "a" / "result.parquet").exists() and not (tmp_path / "a" / "result.csv").exists()
    assert "result.parquet" in proc.stdout
    proc = cosim_cli("run", "sys.toml", "--stop-time", "0.2", "--out", "a", "--format", "csv", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "a" / "result.csv").exists() and not (tmp_path / "a" / "result.parquet").exists()
    (tmp_path / "bad.toml").write_text(text.replace('format = "parquet"', 'format = "xlsx"'))
    proc = cosim_cli("run", "bad.toml", "--out", "b", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "outputs.format = 'xlsx' is not known (use \"csv\" or \"parquet\")" in proc.stderr


CRASH_AFTER = 4.5
CRASH_SYSTEM = """[experiment]
stop = 10000.0
step = 0.001

[components.bad]
fmu = "wallclock_crash.fmu"
parameters = {{ crash_after = {crash_after}, step_sleep = {sleep} }}
"""


@pytest.fixture(scope="module")
def crash_fmu(tmp_path_factory) -> Path:
    return _build(TEST_FMUS / "wallclock_crash.py", "pythonfmu", tmp_path_factory.mktemp("crash"))


@pytest.mark.parametrize("loop,sleep", [("python", 0.0005), ("compiled", 0.0005), ("compiled", 0.0)])
def test_a_segfault_in_process_keeps_the_header_and_every_row_older_than_a_second(tmp_path, crash_fmu, loop, sleep):
    shutil.copy(crash_fmu, tmp_path)
    (tmp_path / "system.toml").write_text(CRASH_SYSTEM.format(crash_after=CRASH_AFTER, sleep=sleep))
    exe = shutil.which("cosim")
    cmd = [exe] if exe else [sys.executable, "-m", "cosim"]
    env = {**os.environ, "COSIM_KERNEL": "0" if loop == "python" else "1"}
    proc = subprocess.run([*cmd, "run", "system.toml", "--out", "o", "--quiet"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == -11, (proc.returncode, proc.stderr)   # killed by SIGSEGV, nothing cleaned up
    text = (tmp_path / "o" / "result.csv").read_text()
    lines = text.split("\n")
    assert lines[0] == "time,bad.wall"
    whole = lines[1:-1]   # the last piece is empty or a line cut by the crash
    rows = np.array([[float(x) for x in line.split(",")] for line in whole])
    assert len(rows) > 100 and all(line.count(",") == 1 for line in whole)
    assert np.all(np.diff(rows[:, 0]) > 0)
    # every row computed more than one second before the crash (at wall > CRASH_AFTER) is on disk
    assert rows[-1, 1] >= CRASH_AFTER - 1.0, f"last row on disk is {CRASH_AFTER - rows[-1, 1]:.2f} s old"
    meta = json.loads((tmp_path / "o" / "result.json").read_text())
    assert meta["complete"] is False


def test_importing_the_cli_imports_no_heavy_library():
    code = ("import sys, cosim.cli; heavy = [m for m in ('pandas', 'scipy', 'matplotlib', 'pyarrow', 'fmpy') "
            "if m in sys.modules]; print(','.join(heavy))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == ""
    proc = cosim_cli("--help")
    assert proc.returncode == 0 and "scenario" in proc.stdout and "compare" in proc.stdout
