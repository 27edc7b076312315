"""Process isolation (``isolate = true``): faulty FMUs end the run cleanly, healthy ones run unchanged.

Every faulty case runs through the installed ``cosim run`` (all at once, to keep the suite fast):
a segfault, an abort, a hang past the watchdog, the process exiting, an error status and a NaN
output, each at t = 0.5 s of a 1 s run with 10 ms steps. Each must give exit code 2, one line
``error: ...`` naming the component, the time and the step, no traceback, the CSV up to the
failure and a sidecar with ``complete: false``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import cosim

HERE = Path(__file__).resolve().parent

SYSTEM = """[experiment]
stop = 1.0
step = 0.01

[components.bad]
fmu = "{fmu}"
isolate = true
timeout = {timeout}
parameters = {{ fail_time = 0.5, mode = {mode} }}

[[inputs]]
constant = 1.0
to = "bad.u"
"""

# case -> (FMU, mode, watchdog timeout, words the message must contain, time of the last CSV row)
CASES = {
    "segfault": ("crashy", 0, 10.0, ["crashed with SIGSEGV", "segmentation fault", "doStep from t=0.5 s"], 0.5),
    "abort": ("crashy", 1, 10.0, ["crashed with SIGABRT", "abort", "doStep from t=0.5 s"], 0.5),
    "hang": ("crashy", 2, 1.0, ["did not return within the watchdog time of 1 s", "doStep from t=0.5 s",
                                "components.bad.timeout"], 0.5),
    "exit": ("crashy", 3, 10.0, ["exited with code 3", "doStep from t=0.5 s"], 0.5),
    "error_status": ("faulty", 0, 10.0, ["fmi2DoStep", "returned Fatal", "deliberate failure"], 0.5),
    "nan_output": ("faulty", 1, 10.0, ["output bad.y became nan at t=0.51 s"], 0.51),
}


def _cli() -> list[str]:
    exe = shutil.which("cosim")
    return [exe] if exe else [sys.executable, "-m", "cosim"]


@pytest.fixture(scope="module")
def faulty_runs(tmp_path_factory, third_party_fmus) -> dict[str, tuple[subprocess.CompletedProcess, Path, float]]:
    """Run every faulty case at once; (process result, its directory, wall time) by case."""
    root = tmp_path_factory.mktemp("isolation")
    crashy = subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(HERE / "fmus" / "crashy.py"),
                             "-d", str(root)], check=True, stdout=subprocess.DEVNULL)
    assert crashy.returncode == 0
    fmus = {"crashy": root / "crashy.fmu", "faulty": third_party_fmus["faulty"]}
    procs = {}
    for case, (fmu, mode, timeout, _, _) in CASES.items():
        d = root / case
        d.mkdir()
        shutil.copy(fmus[fmu], d / f"{fmu}.fmu")
        (d / "system.toml").write_text(SYSTEM.format(fmu=f"{fmu}.fmu", mode=mode, timeout=timeout))
        procs[case] = (subprocess.Popen([*_cli(), "run", "system.toml", "--out", "out"], cwd=d, text=True,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE), d, time.perf_counter())
    results = {}
    for case, (proc, d, t0) in procs.items():
        out, err = proc.communicate(timeout=120)
        results[case] = (subprocess.CompletedProcess(proc.args, proc.returncode, out, err), d,
                         time.perf_counter() - t0)
    return results


@pytest.mark.parametrize("case", list(CASES))
def test_faulty_isolated_fmu_ends_the_run_cleanly(faulty_runs, case):
    proc, d, _ = faulty_runs[case]
    _, _, _, words, last_time = CASES[case]
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    message = lines[0]
    for needle in ["component 'bad'" if case != "nan_output" else "bad.y", "(step 51",
                   "results so far kept in", "marked incomplete", *words]:
        assert needle in message, (needle, message)
    df = pd.read_csv(d / "out" / "result.csv")
    assert df["time"].iloc[-1] == pytest.approx(last_time) and len(df) == round(last_time / 0.01) + 1
    assert df["bad.y"].iloc[1] == pytest.approx(1.01)   # y = u + t before the failure
    meta = json.loads((d / "out" / "result.json").read_text())
    assert meta["complete"] is False
    assert meta["steps_done"] == 50 + (case == "nan_output")
    assert "step 51" in meta["error"]


def test_watchdog_ends_a_hang_promptly(faulty_runs):
    _, _, wall = faulty_runs["hang"]
    assert wall < 30   # timeout 1 s; the FMU would sleep for an hour


def test_isolated_components_give_identical_results(oscillator_dir):
    text = (oscillator_dir / "system.toml").read_text()
    # the in-process reference runs in its own process too: pythonfmu FMUs loaded and freed many
    # times in one process (the test process) have been seen to crash it
    proc = subprocess.run([*_cli(), "run", "system.toml", "--out", "a", "--quiet"], cwd=oscillator_dir,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    inproc = cosim.Result(oscillator_dir / "a" / "result.csv")
    isolated_toml = oscillator_dir / "isolated.toml"
    isolated_toml.write_text(text.replace('fmu = "position.fmu"', 'fmu = "position.fmu"\nisolate = true')
                             .replace('fmu = "velocity.fmu"', 'fmu = "velocity.fmu"\nisolate = true\ntimeout = 20.0'))
    isolated = cosim.run(isolated_toml, out=oscillator_dir / "b")
    assert isolated.complete
    assert inproc.df.equals(isolated.df)   # bit for bit: same FMUs, same calls, another process
    meta = isolated.meta["components"]
    assert meta["position"]["isolated"] is True and meta["velocity"]["timeout"] == 20.0
    assert meta["position"]["guid"] == inproc.meta["components"]["position"]["guid"]


def test_proxy_calls_larger_than_the_socket_buffer(third_party_fmus):
    from cosim.fmu import load_fmu_info
    from cosim.isolation import IsolatedComponent

    comp = IsolatedComponent("f", load_fmu_info(third_party_fmus["faulty"]), timeout=20.0)
    try:
        comp.instantiate(0.0, 1.0)
        comp.bind({}, {}, {})
        comp.set_start_values({"fail_time": 0.25})
        comp.enter_initialization()
        comp.exit_initialization()
        names = ["fail_time", "count"] * 40000       # a request and an answer of several 100 kB
        values = comp.get_values(names)
        assert values[:2] == [0.25, 0] and len(values) == len(names)
        comp.do_step(0.0, 0.1)
        assert comp.get_values(["count"]) == [1]
    finally:
        comp.terminate()
        comp.terminate()   # twice is harmless
    assert comp.proc.poll() is not None


def test_isolated_fmu_warnings_reach_the_parents_log(tmp_path, caplog):
    """What the child logs (here the FMU's own warning and the Warning status) is replayed in the parent."""
    import importlib.util
    import logging

    import numpy as np

    from cosim.fmu import load_fmu_info
    from cosim.isolation import IsolatedComponent

    spec = importlib.util.spec_from_file_location("c_fmu", HERE / "fmus" / "c_fmu.py")
    c_fmu = importlib.util.module_from_spec(spec)
    sys.modules["c_fmu"] = c_fmu
    spec.loader.exec_module(c_fmu)
    info = load_fmu_info(c_fmu.build_stepper(tmp_path, 2))
    comp = IsolatedComponent("s", info, timeout=20.0)
    with caplog.at_level(logging.WARNING, logger="cosim"):
        try:
            comp.instantiate(0.0, 1.0)
            comp.bind({"real": [info.variables["u"]]}, {"real": [info.variables["y"]]}, {"real": np.zeros(1)})
            comp.set_start_values({"stop_time": 0.05, "outcome": 1})
            comp.enter_initialization()
            comp.exit_initialization()
            for n in range(10):
                comp.write_inputs()
                comp.do_step(n * 0.01, 0.01)
                comp.read_outputs()
        finally:
            comp.terminate()
    texts = [r.getMessage() for r in caplog.records]
    assert any("stop_time reached: a warning (isolated)" in t for t in texts), texts
    assert any("fmi2DoStep(t=0.04, h=0.01) returned Warning" in t for t in texts), texts
