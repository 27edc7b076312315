"""The FMI call choke point (cosim/fmi.py) on real FMUs: statuses, terminate requests, log messages, trace.

FMUs: tests/fmus/stepper.c built here as FMI 2.0 and FMI 3.0 co-simulation (y = u + t; at
``stop_time`` a terminate request or a chosen status; optional log chatter), and the pythonfmu
``faulty`` FMU (its mode 2 asks to end the simulation the way pythonfmu does: Discard + fmi2Terminated).
fmpy.simulate_fmu is the second opinion on terminate requests.
"""

from __future__ import annotations

import importlib.util
import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest

from conftest import cosim_cli
from cosim import fmi
from cosim.components import fmu_component
from cosim.errors import SimulationError, TerminationRequested
from cosim.fmu import load_fmu_info
from cosim.isolation import IsolatedComponent

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("c_fmu", HERE / "fmus" / "c_fmu.py")
c_fmu = importlib.util.module_from_spec(_spec)
sys.modules["c_fmu"] = c_fmu
_spec.loader.exec_module(c_fmu)

STOP = 0.5     # stop_time of the stepper
H = 0.01


def cli_command() -> list[str]:
    exe = shutil.which("cosim")
    return [exe] if exe else [sys.executable, "-m", "cosim"]


@pytest.fixture(scope="module")
def stepper(tmp_path_factory) -> dict[int, Path]:
    dest = tmp_path_factory.mktemp("stepper")
    return {v: c_fmu.build_stepper(dest, v) for v in (2, 3)}


def _started(fmu: Path, *, isolated: bool = False, logging_on: bool | str = True, **start):
    """An instance of the stepper with u bound to an input buffer and y to a bus slot, ready to step."""
    info = load_fmu_info(fmu)
    comp = IsolatedComponent("s", info, timeout=20.0) if isolated else fmu_component("s", info, logging_on=logging_on)
    comp.instantiate(0.0, 1.0)
    bus = np.zeros(1)
    comp.bind({"real": [info.variables["u"]]}, {"real": [info.variables["y"]]}, {"real": bus})
    comp.set_start_values({"stop_time": STOP, **start})
    comp.enter_initialization()
    comp.exit_initialization()
    comp.in_buf["real"][0] = 1.0
    return comp, bus


def _run_until_stopped(comp, bus) -> tuple[TerminationRequested, int]:
    n = 0
    with pytest.raises(TerminationRequested) as request:
        for n in range(100):
            comp.write_inputs()
            comp.do_step(n * H, H)
            comp.read_outputs()
    comp.read_outputs()   # the outputs of the step that asked to stop are valid
    return request.value, n


# ---- statuses ----------------------------------------------------------------------------------

def test_severity_orders_statuses_and_never_ors_them():
    assert fmi.worst(fmi.WARNING, fmi.DISCARD) == fmi.DISCARD      # Warning | Discard == 3 would say Error
    assert fmi.worst(fmi.OK, fmi.ERROR, fmi.WARNING) == fmi.ERROR
    assert fmi.worst(fmi.FATAL, fmi.ERROR) == fmi.FATAL
    assert [fmi.severity(s) for s in (0, 1, 2, 3, 4)] == [0, 1, 2, 3, 4]
    assert fmi.severity(fmi.PENDING) == fmi.severity(fmi.ERROR)   # cosim never steps asynchronously
    assert fmi.severity(17) == 4 and fmi.status_name(17) == "unknown status 17"


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("outcome,word", [(2, "Discard"), (3, "Error"), (4, "Fatal")])
def test_failing_status_names_function_status_time_and_the_fmus_message(stepper, version, outcome, word):
    comp, bus = _started(stepper[version], outcome=outcome)
    try:
        with pytest.raises(SimulationError) as err:
            for n in range(100):
                comp.write_inputs()
                comp.do_step(n * H, H)
                comp.read_outputs()
    finally:
        comp.terminate()
    msg = str(err.value)
    assert f"fmi{version}DoStep(t=0.49, h=0.01) returned {word} at t=0.49 s" in msg, msg
    assert "stop_time reached" in msg   # the FMU's own log message, quoted
    assert comp._failed == (0 if outcome == 2 else outcome)   # after Error: only free; after Fatal: nothing


@pytest.mark.parametrize("version", [2, 3])
def test_warning_status_is_logged_once_and_the_run_goes_on(stepper, version, caplog):
    comp, bus = _started(stepper[version], outcome=1)
    with caplog.at_level(logging.WARNING, logger="cosim"):
        for n in range(100):
            comp.write_inputs()
            comp.do_step(n * H, H)
            comp.read_outputs()
    comp.terminate()
    assert bus[0] == pytest.approx(1.0 + 1.0)
    status_lines = [r.getMessage() for r in caplog.records if "returned Warning" in r.getMessage()]
    assert len(status_lines) == 1 and f"fmi{version}DoStep" in status_lines[0], status_lines
    # and the FMU's own warning message reached the log (warnings are on by default)
    assert any("stop_time reached: a warning" in r.getMessage() for r in caplog.records)


# ---- terminate requests ------------------------------------------------------------------------

def _fmpy_reference(fmu: Path):
    return fmpy.simulate_fmu(str(fmu), stop_time=1.0, output_interval=H, start_values={"stop_time": STOP},
                             input=np.array([(0.0, 1.0), (1.0, 1.0)], dtype=[("time", float), ("u", float)]),
                             output=["y"], validate=False)


@pytest.mark.parametrize("isolated", [False, True], ids=["in-process", "isolated"])
@pytest.mark.parametrize("version", [2, 3])
def test_terminate_request_after_a_completed_step_with_valid_outputs(stepper, version, isolated):
    comp, bus = _started(stepper[version], isolated=isolated)
    try:
        request, n = _run_until_stopped(comp, bus)
        assert (request.component, request.time) == ("s", pytest.approx(STOP))
        assert "stop_time reached: asking to end the simulation" in request.reason
        assert n == round(STOP / H) - 1 and comp.sim_time == pytest.approx(STOP)
        assert bus[0] == pytest.approx(1.0 + STOP)   # y = u + t at the step's end
    finally:
        comp.terminate()
    # fmpy, the second opinion, also ends there with the same last value
    ref = _fmpy_reference(stepper[version])
    assert ref["time"][-1] == pytest.approx(STOP) and ref["y"][-1] == bus[0]


def test_terminate_request_through_raise_status_as_the_compiled_loop_reports_it(stepper):
    """The compiled loop sees only fmi2DoStep's Discard; raise_status must still recognise the request."""
    comp, bus = _started(stepper[2])
    try:
        native = comp.native_stepping()
        assert native is not None and native.fmi_major == 2 and native.do_step
        import ctypes
        do_step = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                   ctypes.c_int)(native.do_step)
        statuses = [do_step(native.instance, n * H, H, 1) for n in range(round(STOP / H))]
        assert statuses[-1] == fmi.DISCARD and not any(statuses[:-1])
        comp.sim_time = STOP - H   # as the compiled loop sets it before reporting
        with pytest.raises(TerminationRequested) as request:
            comp.raise_status(statuses[-1], "fmi2DoStep", f"(t={STOP - H:.6g}, h={H:.6g})")
        assert request.value.time == pytest.approx(STOP)   # fmi2LastSuccessfulTime
    finally:
        comp.terminate()


def test_pythonfmu_terminate_request(third_party_fmus, tmp_path):
    """pythonfmu: a step returning False is Discard with fmi2Terminated (faulty.py mode 2)."""
    info = load_fmu_info(third_party_fmus["faulty"])
    comp = fmu_component("f", info)
    comp.instantiate(0.0, 1.0)
    bus = np.zeros(1)
    comp.bind({"real": [info.variables["u"]]}, {"real": [info.variables["y"]]}, {"real": bus})
    comp.set_start_values({"fail_time": 0.3, "mode": 2})
    comp.enter_initialization()
    comp.exit_initialization()
    try:
        with pytest.raises(TerminationRequested) as request:
            for n in range(100):
                comp.write_inputs()
                comp.do_step(n * H, H)
                comp.read_outputs()
        assert request.value.time == pytest.approx(0.3)   # pythonfmu: fmi2LastSuccessfulTime = the refused step's start
        assert "deliberate stop" in request.value.reason
    finally:
        comp.terminate()


def _master_ends_runs_on_terminate_requests() -> bool:
    return "TerminationRequested" in (Path(__file__).resolve().parents[1] / "cosim" / "master.py").read_text()


@pytest.mark.skipif(not _master_ends_runs_on_terminate_requests(),
                    reason="the master does not handle TerminationRequested yet (core helper)")
@pytest.mark.parametrize("version", [2, 3])
def test_cli_run_ends_cleanly_on_a_terminate_request(stepper, version, tmp_path):
    shutil.copy(stepper[version], tmp_path / "s.fmu")
    (tmp_path / "system.toml").write_text(f"""[experiment]
stop = 1.0
step = {H}
[components.s]
fmu = "s.fmu"
parameters = {{ stop_time = {STOP} }}
[[inputs]]
constant = 1.0
to = "s.u"
""")
    proc = cosim_cli("run", "system.toml", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr


# ---- log messages ------------------------------------------------------------------------------

@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("chatty", [1, 2], ids=["honours-categories", "ignores-categories"])
def test_default_logging_passes_only_warnings_and_errors(stepper, version, chatty):
    """A chatty FMU's debug messages never reach Python by default; 'all' passes them; False none."""
    passed = {}
    for setting in (True, "all", False):
        comp, bus = _started(stepper[version], logging_on=setting, chatty=chatty, outcome=1)
        for n in range(100):
            comp.write_inputs()
            comp.do_step(n * H, H)
            comp.read_outputs()
        sent, passed[setting] = comp._log.counts
        calls = comp.get_values(["calls"])[0]
        comp.terminate()
        assert calls > 300   # about one message per FMI call when they are on
        if setting is True:   # only the warning at stop_time passes; a careless FMU still sends the rest
            assert passed[True] == 1 and (sent == 1 if chatty == 1 else sent > 300), sent
    assert passed["all"] > 300 and passed[False] == 0


def test_fmi2_printf_messages_are_formatted(stepper):
    comp, bus = _started(stepper[2], outcome=3)
    try:
        with pytest.raises(SimulationError):
            for n in range(100):
                comp.do_step(n * H, H)
    finally:
        comp.terminate()
    # stepper.c logs through the format "%s": unformatted, the message would read "%s"
    assert comp.messages[-1] == "stop_time reached: an error"
    assert fmi.log_functions().native


def test_debug_traces_every_fmi_call(stepper, tmp_path):
    shutil.copy(stepper[2], tmp_path / "s.fmu")
    (tmp_path / "system.toml").write_text(f"""[experiment]
stop = 0.05
step = {H}
[components.s]
fmu = "s.fmu"
[[inputs]]
constant = 1.5
to = "s.u"
""")
    # the Python loop (as under --debug once the compiled loop asks native_stepping(), which declines)
    proc = subprocess.run([*cli_command(), "--debug", "run", "system.toml", "--out", "out", "--quiet"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120, env={**os.environ, "COSIM_KERNEL": "0"})
    assert proc.returncode == 0, proc.stderr
    trace = [ln for ln in proc.stderr.splitlines() if "cosim.fmi:" in ln]
    assert any("fmi2Instantiate(" in ln and "-> " in ln for ln in trace), trace[:5]
    steps = [ln for ln in trace if "fmi2DoStep(" in ln]
    assert len(steps) == 5 and "fmi2DoStep(0.04, 0.01, 1) -> OK" in steps[-1], steps
    assert any("fmi2SetReal([0], 1, [1.5]" in ln for ln in trace)   # value references, n, values
    assert all(ln.rstrip().endswith("us)") for ln in steps)          # with the call's duration


def test_native_stepping_declines_under_debug_so_every_call_is_traced(stepper):
    comp, _ = _started(stepper[3])
    try:
        assert comp.native_stepping() is not None
        previous = fmi.log.level
        fmi.log.setLevel(logging.DEBUG)
        try:
            assert comp.native_stepping() is None
        finally:
            fmi.log.setLevel(previous)
    finally:
        comp.terminate()


@pytest.mark.parametrize("setting", ["true", '"all"', "false"])
def test_logging_key_decides_what_a_chatty_fmu_prints(stepper, tmp_path, setting):
    shutil.copy(stepper[3], tmp_path / "s.fmu")
    (tmp_path / "system.toml").write_text(f"""[experiment]
stop = 0.1
step = {H}
[components.s]
fmu = "s.fmu"
logging = {setting}
parameters = {{ chatty = 1, outcome = 1, stop_time = 0.05 }}
""")
    proc = cosim_cli("run", "system.toml", "--out", "out", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    chatter = [ln for ln in proc.stderr.splitlines() if "logEvents" in ln]
    fmu_warning = [ln for ln in proc.stderr.splitlines() if "logStatusWarning: stop_time reached" in ln]
    assert len(chatter) == (0 if setting != '"all"' else pytest.approx(35, abs=10)), proc.stderr[:2000]
    assert len(fmu_warning) == (0 if setting == "false" else 1), proc.stderr


def test_without_a_c_compiler_log_messages_go_through_python(stepper, tmp_path):
    """No gcc: a warning, then the same routing in Python (FMI 2 messages keep their printf placeholders)."""
    script = f"""
import sys
from tests_helper import run
for version, path in ((2, r"{stepper[2]}"), (3, r"{stepper[3]}")):
    print(version, run(path))
"""
    (tmp_path / "tests_helper.py").write_text('''
import numpy as np
from cosim import fmi
from cosim.components import fmu_component
from cosim.errors import SimulationError
from cosim.fmu import load_fmu_info

def run(path):
    info = load_fmu_info(path)
    comp = fmu_component("s", info)
    comp.instantiate(0.0, 1.0)
    comp.bind({}, {}, {})
    comp.set_start_values({"stop_time": 0.05, "outcome": 3})
    comp.enter_initialization()
    comp.exit_initialization()
    assert not fmi.log_functions().native
    try:
        for n in range(10):
            comp.do_step(n * 0.01, 0.01)
    except SimulationError as exc:
        return str(exc)
    finally:
        comp.terminate()
''')
    env = {**os.environ, "CC": "/nonexistent/cc", "COSIM_CACHE": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env=env)
    assert proc.returncode == 0, proc.stderr
    assert "FMU log messages go through Python" in proc.stderr
    out = dict(line.split(" ", 1) for line in proc.stdout.strip().splitlines())
    assert out["3"].endswith("returned Error at t=0.04 s: stop_time reached: an error"), out
    assert out["2"].endswith("returned Error at t=0.04 s: %s"), out   # (the format, not the text)
