"""Signals end a run as an interruption, with the reason written: real ``cosim run`` processes, real signals.

Issue 12 point 4: SIGTERM ended a run without a word (exit -15, sidecar without error), and Ctrl-C on
an FMU hanging in its doStep was reported as "returned Fatal ... unknown error". Now: one line
``error: interrupted by SIGTERM ...``, exit 128 + signal, the rows recorded so far in the CSV (every
row whole: no half-filled last row) and the sidecar ``complete: false`` with ``error`` and
``interrupted`` naming the signal. A native call that never returns is ended after
``COSIM_SIGNAL_GRACE`` seconds by the watchdog, with the same record.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import TEST_FMUS, _build

LONG = """[experiment]
stop = {stop}
step = 0.01

[components.f]
fmu = "{fmu}"
{extra}

[[inputs]]
constant = 1.0
to = "f.u"

[outputs]
variables = ["f.u", "f.y"]
"""


@pytest.fixture(scope="module")
def fmus(tmp_path_factory, third_party_fmus) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("signal_fmus")
    return {"faulty": third_party_fmus["faulty"], "crashy": _build(TEST_FMUS / "crashy.py", "pythonfmu", dest),
            "stuck": _build(TEST_FMUS / "stuck.py", "pythonfmu", dest)}


def _cosim() -> list[str]:
    exe = shutil.which("cosim")
    return [exe] if exe else [sys.executable, "-m", "cosim"]


def _start(tmp_path: Path, fmu: Path, *, stop: float, extra: str = "", env: dict | None = None,
           system: str | None = None) -> subprocess.Popen:
    shutil.copy(fmu, tmp_path / fmu.name)
    (tmp_path / "system.toml").write_text(system or LONG.format(stop=stop, fmu=fmu.name, extra=extra))
    return subprocess.Popen([*_cosim(), "run", "system.toml", "--out", "o", "--quiet"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **(env or {})})


def _wait_for(condition, proc: subprocess.Popen, what: str, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            raise AssertionError(f"cosim ended before {what}: {proc.returncode} {proc.communicate()}")
        if time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def _cpu_ticks(pid: int) -> int:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])   # utime + stime


def _wait_until_blocked(proc: subprocess.Popen, sidecar: Path) -> None:
    """The run started (sidecar written) and the process uses no CPU for a second: it hangs in the FMU."""
    _wait_for(sidecar.exists, proc, "the run to start")
    ticks, since = _cpu_ticks(proc.pid), time.monotonic()
    while time.monotonic() - since < 1.0:
        time.sleep(0.1)
        now = _cpu_ticks(proc.pid)
        if now != ticks:
            ticks, since = now, time.monotonic()
        assert proc.poll() is None, proc.communicate()


def _finish(proc: subprocess.Popen, timeout: float = 60.0) -> tuple[int, str]:
    try:
        _, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise AssertionError(f"cosim did not end after the signal: {proc.communicate()}") from None
    return proc.returncode, stderr


def _one_error_line(stderr: str) -> str:
    assert "Traceback" not in stderr, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    return lines[0]


def _check_result(directory: Path, signal_name: str) -> tuple[pd.DataFrame, dict]:
    meta = json.loads((directory / "result.json").read_text())
    assert meta["complete"] is False, meta
    assert meta["interrupted"] == signal_name and meta["error"].startswith(f"interrupted by {signal_name}"), meta
    frame = pd.read_csv(directory / "result.csv")
    t = frame["time"].to_numpy()
    assert np.all(np.diff(t) > 0), "rows out of order or repeated"
    return frame, meta


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_sigterm_mid_run_keeps_whole_rows(tmp_path, fmus, loop):
    """A long run of a C FMU (our plant: compiled loop or Python loop), ended by SIGTERM after rows exist."""
    from cosim.system import resolve_builtin
    plant = resolve_builtin("cabin_plant", "2.0")
    system = ("[experiment]\nstop = 1000.0\nstep = 0.001\n[components.plant]\nfmu = \"plant.fmu\"\n"
              "parameters = { configuration = 3 }\n[outputs]\nvariables = [\"plant.cabin_heave\"]\n")
    proc = _start(tmp_path, plant, stop=0, system=system.replace("plant.fmu", plant.name),
                  env={"COSIM_KERNEL": "1" if loop == "compiled" else "0"})
    csv = tmp_path / "o" / "result.csv"
    _wait_for(lambda: csv.exists() and csv.stat().st_size > 50_000, proc, "rows in the CSV")
    proc.send_signal(signal.SIGTERM)
    code, stderr = _finish(proc)
    assert code == 128 + signal.SIGTERM, (code, stderr)
    line = _one_error_line(stderr)
    frame, meta = _check_result(tmp_path / "o", "SIGTERM")
    last = frame["time"].iloc[-1]
    assert f"error: interrupted by SIGTERM; rows up to t={last:.6g} s kept in o/result.csv (marked incomplete)" == line
    assert 0 < last < 1000 and meta["stepping"] == loop
    assert np.allclose(np.diff(frame["time"].to_numpy()), 0.001)   # no row lost in between, none half written
    assert np.isfinite(frame["plant.cabin_heave"]).all()


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_sigterm_mid_run_of_a_model_exchange_fmu(tmp_path, loop):
    """The master's RK4 integrates a C ME FMU (in the compiled loop since the ME kernel): same record."""
    from cosim.fmubuild import ensure_fmu
    chain = ensure_fmu(Path(__file__).resolve().parents[1] / "benchmarks" / "models" / "me_chain", "2.0")
    system = (f"[experiment]\nstop = 10000.0\nstep = 0.001\n[components.m]\nfmu = \"{chain.name}\"\n"
              "[outputs]\nvariables = [\"m.x1\", \"m.x10\"]\n")
    proc = _start(tmp_path, chain, stop=0, system=system, env={"COSIM_KERNEL": "1" if loop == "compiled" else "0"})
    csv = tmp_path / "o" / "result.csv"
    _wait_for(lambda: csv.exists() and csv.stat().st_size > 50_000, proc, "rows in the CSV")
    proc.send_signal(signal.SIGTERM)
    code, stderr = _finish(proc)
    assert code == 128 + signal.SIGTERM, (code, stderr)
    line = _one_error_line(stderr)
    frame, meta = _check_result(tmp_path / "o", "SIGTERM")
    last = frame["time"].iloc[-1]
    assert line.startswith(f"error: interrupted by SIGTERM; rows up to t={last:.6g} s kept"), line
    assert meta["stepping"] == loop and 0 < last < 10000
    assert np.allclose(np.diff(frame["time"].to_numpy()), 0.001)
    assert np.isfinite(frame[["m.x1", "m.x10"]].to_numpy()).all()


def test_sigint_on_a_hanging_python_fmu_is_an_interruption_not_a_fatal_error(tmp_path, fmus):
    """Before: "error: ... fmi2DoStep ... returned Fatal ... unknown error" on two lines, exit 2."""
    proc = _start(tmp_path, fmus["crashy"], stop=1.0, extra="parameters = { fail_time = 0.5, mode = 2 }")
    _wait_until_blocked(proc, tmp_path / "o" / "result.json")
    proc.send_signal(signal.SIGINT)
    code, stderr = _finish(proc)
    assert code == 128 + signal.SIGINT, (code, stderr)
    line = _one_error_line(stderr)
    assert line.startswith("error: interrupted by SIGINT while component 'f' was running at t=0.5 s"), line
    assert "Fatal" not in line and "rows up to t=0.5 s kept in o/result.csv (marked incomplete)" in line, line
    frame, meta = _check_result(tmp_path / "o", "SIGINT")
    assert frame["time"].iloc[-1] == 0.5 and len(frame) == 51
    assert "the component then reported" in meta["error"]   # the FMU's own words stay in the sidecar


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_a_native_call_that_never_returns_is_ended_by_the_watchdog(tmp_path, fmus, loop):
    """No Python runs in the main thread (a C call blocked on a mutex): the watchdog ends the run after 1 s."""
    proc = _start(tmp_path, fmus["stuck"], stop=1.0, extra="parameters = { stuck_time = 0.5 }",
                  env={"COSIM_SIGNAL_GRACE": "1", "COSIM_KERNEL": "1" if loop == "compiled" else "0"})
    _wait_until_blocked(proc, tmp_path / "o" / "result.json")
    proc.send_signal(signal.SIGTERM)
    code, stderr = _finish(proc)
    assert code == 128 + signal.SIGTERM, (code, stderr)
    line = _one_error_line(stderr)
    assert "interrupted by SIGTERM: a component call did not return within 1 s of the signal" in line, line
    frame, _ = _check_result(tmp_path / "o", "SIGTERM")
    # the Python loop's recorded rows are all written; the compiled loop holds its unfinished chunk's in C
    last = frame["time"].iloc[-1]
    assert last == 0.5 if loop == "python" else 0.0 <= last < 0.5
    assert f"rows up to t={last:g} s kept in o/result.csv (marked incomplete)" in line, line


def test_sigterm_with_an_isolated_component(tmp_path, fmus):
    """The component runs in a child process; the parent is signalled and ends both, with the record."""
    proc = _start(tmp_path, fmus["faulty"], stop=1e5, extra="isolate = true")
    csv = tmp_path / "o" / "result.csv"
    _wait_for(lambda: csv.exists() and csv.stat().st_size > 20_000, proc, "rows in the CSV")
    proc.send_signal(signal.SIGTERM)
    code, stderr = _finish(proc)
    assert code == 128 + signal.SIGTERM, (code, stderr)
    line = _one_error_line(stderr)
    assert line.startswith("error: interrupted by SIGTERM"), line
    frame, _ = _check_result(tmp_path / "o", "SIGTERM")
    rest = frame.iloc[1:]   # after t = 0, y = u + t on every row kept
    assert len(rest) > 100 and np.allclose(rest["f.y"], rest["f.u"] + rest["time"], rtol=0, atol=1e-9)


def test_an_earlier_runs_sidecar_is_not_relabelled(tmp_path):
    """Interrupted before this run wrote its sidecar: the one on disk is an earlier run's and stays as it is."""
    from cosim.signals import Interrupted, _identity, mark_sidecar
    sidecar = tmp_path / "result.json"
    sidecar.write_text(json.dumps({"complete": False, "error": None}))
    before = _identity(sidecar)
    assert mark_sidecar(sidecar, Interrupted(signal.SIGTERM), before=before) is None
    assert json.loads(sidecar.read_text()) == {"complete": False, "error": None}
    time.sleep(0.01)
    sidecar.write_text(json.dumps({"complete": False, "error": None, "rows": 7}))   # this run's own
    meta = mark_sidecar(sidecar, Interrupted(signal.SIGTERM), before=before)
    assert meta == {"complete": False, "error": "interrupted by SIGTERM", "rows": 7, "interrupted": "SIGTERM"}
    assert json.loads(sidecar.read_text()) == meta


def test_a_killed_runs_temporary_folders_are_removed_by_the_next_run(tmp_path, fmus):
    """Issue 12 point 5: kill -9 leaves the SSP and FMU extraction folders; the next run removes them (only those)."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {"TMPDIR": str(tmp)}
    shutil.copy(fmus["faulty"], tmp_path / fmus["faulty"].name)
    (tmp_path / "system.toml").write_text(LONG.format(stop=1e5, fmu=fmus["faulty"].name, extra=""))
    export = subprocess.run([*_cosim(), "export", "system.toml", "long.ssp"], cwd=tmp_path, capture_output=True,
                            text=True, timeout=120, env={**os.environ, **env})
    assert export.returncode == 0, export.stderr
    proc = subprocess.Popen([*_cosim(), "run", "long.ssp", "--out", "o", "--quiet"], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, **env})
    csv = tmp_path / "o" / "result.csv"
    _wait_for(lambda: csv.exists() and csv.stat().st_size > 20_000, proc, "rows in the CSV")
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    left = sorted(p.name.rsplit("-", 1)[0] for p in tmp.iterdir())
    assert "cosim-ssp" in left and any(name.startswith("cosim-fmu-") for name in left), left
    someone_elses = tmp / "cosim-ssp-notours"   # no owner marker: not ours to remove
    someone_elses.mkdir()
    short = subprocess.run([*_cosim(), "run", "long.ssp", "--stop-time", "0.1", "--out", "o2", "--quiet"],
                           cwd=tmp_path, capture_output=True, text=True, timeout=120, env={**os.environ, **env})
    assert short.returncode == 0, short.stderr
    assert sorted(tmp.iterdir()) == [someone_elses]


def test_one_report_when_the_grace_runs_out_as_the_command_ends(monkeypatch):
    """The watchdog's grace may run out just as the command finishes its clean-up after a signal (a loaded
    machine): whichever claims the report first gives the one error line. Here the watchdog has claimed it, so
    the command does not go on to print its own but waits for the watchdog to end the process."""
    from cosim import signals

    monkeypatch.setattr(signals, "WATCHDOG_REPORT_S", 0.3)
    t0 = time.monotonic()
    with signals.handling():
        assert signals._state is not None and signals._state.report.acquire(blocking=False)   # the watchdog's claim
    assert time.monotonic() - t0 >= 0.3
    t0 = time.monotonic()
    with signals.handling():   # nobody else claimed it: the command ends at once
        pass
    assert time.monotonic() - t0 < 0.3
