"""Cross-master check: one third-party FMU driven from a CSV table, run by `cosim run` and by
`fmpy.simulate_fmu`, compared with `cosim compare`.

The FMU is a first-order lag y' = (u - y)/tau exported with pythonfmu (FMI 2.0 co-simulation). Its
do_step is exact for an input held over the step: y(t+h) = u + (y - u) exp(-h/tau).

When inputs are applied: both masters set, for the step from t_n to t_n+1, the table's value at
t_n (linearly interpolated; at a repeated time stamp, the value after the event), so the outputs
agree to round-off (FMPy computes each step size as a difference of two times, t_n+1 - t_n, which
differs from h in the last bits; cosim passes h itself).

The one-step difference is in what a *recorded input column* means. FMPy records a row at t_n+1
right after the step by reading the FMU's variables, before it sets the next input: its ``u`` at
t_n+1 is u(t_n), the value that acted over the step just finished (the table's step at t=0.5 s
shows in FMPy's row at t=0.51 s). cosim records an input as the value its source has at the row's
time, u(t_n+1), the value that will act over the next step (the step shows at t=0.50 s). (An
earlier cosim recorded the FMU-side value like FMPy; the tests accept either and say which.) So the
input columns of the two results differ by one step wherever the input changes; a time margin of
one step (``--time-margin 0.01``) makes them agree, and the outputs agree with no time margin.
"""

from __future__ import annotations

import io
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.compare import assert_results_match, compare_results
from cosim.csvread import read_csv

pytest.importorskip("pythonfmu")
fmpy = pytest.importorskip("fmpy")

H = 0.01
TAU = 0.2
STOP = 2.0

LAG_FMU_SOURCE = '''
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class lag(Fmi2Slave):
    description = "first-order lag y' = (u - y) / tau, exact for an input held over the step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.tau = 0.2
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("tau", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = self.u + (self.y - self.u) * math.exp(-step_size / self.tau)
        return True
'''

# a step at t = 0.5 s (repeated time stamp), a ramp from 1 s to 1.5 s, then a hold; the table's
# grid (irregular) is not the master's grid
INPUT_CSV = """time,u
0.0,0.0
0.5,0.0
0.5,1.0
1.0,1.0
1.5,2.0
2.0,2.0
"""

SYSTEM_TOML = f"""
[experiment]
start = 0.0
stop = {STOP}
step = {H}

[components.lag]
fmu = "lag.fmu"

[[inputs]]
file = "in.csv"
interpolation = "linear"
[inputs.map]
u = "lag.u"

[outputs]
variables = ["lag.*"]
"""


def _cosim() -> list[str]:
    exe = shutil.which("cosim")
    return [exe] if exe else [sys.executable, "-m", "cosim"]


def _run(*args, cwd) -> subprocess.CompletedProcess:
    return subprocess.run([*_cosim(), *map(str, args)], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def _table_value(t):
    table = pd.read_csv(io.StringIO(INPUT_CSV))
    tt, uu = table["time"].to_numpy(), table["u"].to_numpy()
    return np.interp(t, tt, uu)  # at the repeated stamp np.interp takes the later row (after the event)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    work = tmp_path_factory.mktemp("crossmaster")
    (work / "lag.py").write_text(LAG_FMU_SOURCE)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "lag.py", "-d", "."], cwd=work,
                   check=True, capture_output=True, timeout=300)
    assert (work / "lag.fmu").is_file()
    (work / "in.csv").write_text(INPUT_CSV)
    (work / "system.toml").write_text(SYSTEM_TOML)

    proc = _run("run", "system.toml", "--out", "out", "--quiet", cwd=work)
    if proc.returncode != 0 and "invalid choice" in proc.stderr:
        pytest.skip("`cosim run` is not available")
    assert proc.returncode == 0, proc.stderr
    cosim_csv = work / "out" / "result.csv"

    # the same FMU, the same table, run by FMPy: input as a structured array, one output per step
    table = np.genfromtxt(work / "in.csv", delimiter=",", names=True)
    signals = np.array(list(zip(table["time"], table["u"], strict=True)), dtype=[("time", float), ("u", float)])
    result = fmpy.simulate_fmu(str(work / "lag.fmu"), start_time=0.0, stop_time=STOP, step_size=H,
                               output_interval=H, input=signals, output=["u", "y"])
    fmpy_csv = work / "fmpy.csv"
    from fmpy.util import write_csv
    write_csv(fmpy_csv, result)  # FMPy's own format: quoted names, "time"
    return {"dir": work, "cosim": cosim_csv, "fmpy": fmpy_csv}


def _input_shift(runs) -> int:
    """0 if cosim records u(t_n) at row t_n (its source's value now), 1 if u(t_n-1) like FMPy."""
    ours = read_csv(runs["cosim"])
    t = ours["time"].to_numpy()
    if np.allclose(ours["lag.u"], _table_value(t), rtol=0, atol=1e-12):
        return 0
    lagged = _table_value(np.maximum(t - H, 0.0))
    assert np.allclose(ours["lag.u"], lagged, rtol=0, atol=1e-12), "cosim's recorded input is neither"
    return 1


def test_outputs_agree_with_cosim_compare(runs):
    proc = _run("compare", runs["cosim"], runs["fmpy"], "--map", "u=lag.u", "y=lag.y",
                "--signals", "lag.y", "--json", cwd=runs["dir"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(proc.stdout)
    assert [s["name"] for s in report["signals"]] == ["lag.y"] and report["passed"]
    # and with no time margin, a round-off floor only
    strict = _run("compare", runs["cosim"], runs["fmpy"], "--map", "u=lag.u", "y=lag.y",
                  "--signals", "lag.y", "--rel-time-margin", "0", "--value-margin", "0",
                  "--abs-margin", "1e-14", cwd=runs["dir"])
    assert strict.returncode == 0, strict.stdout


def test_all_signals_agree_within_one_step_time_margin(runs):
    proc = _run("compare", runs["cosim"], runs["fmpy"], "--map", "u=lag.u", "y=lag.y",
                "--time-margin", str(H), "--json", cwd=runs["dir"])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert {s["name"] for s in json.loads(proc.stdout)["signals"]} == {"lag.u", "lag.y"}


def test_they_agree_to_round_off_on_the_same_grid(runs):
    ours, theirs = read_csv(runs["cosim"]), read_csv(runs["fmpy"], name_map={"u": "lag.u", "y": "lag.y"})
    assert len(ours) == len(theirs) == round(STOP / H) + 1
    assert np.allclose(ours["time"], theirs["time"], rtol=0, atol=1e-12)
    assert np.max(np.abs(ours["lag.y"] - theirs["lag.y"])) < 1e-14


def test_the_one_step_difference_in_recorded_inputs(runs):
    """FMPy's row t_n+1 shows u(t_n) (applied over the step just done); cosim's shows its source now."""
    theirs = read_csv(runs["fmpy"], name_map={"u": "lag.u", "y": "lag.y"})
    t = theirs["time"].to_numpy()
    assert np.allclose(theirs["lag.u"], _table_value(np.maximum(t - H, 0.0)), rtol=0, atol=1e-12)
    assert theirs.loc[np.isclose(t, 0.50), "lag.u"].item() == 0.0
    assert theirs.loc[np.isclose(t, 0.51), "lag.u"].item() == 1.0

    shift = _input_shift(runs)
    ours = read_csv(runs["cosim"])
    assert ours.loc[np.isclose(ours["time"], 0.50), "lag.u"].item() == (1.0 if shift == 0 else 0.0)
    default = compare_results(runs["cosim"], runs["fmpy"], name_map={"u": "lag.u", "y": "lag.y"},
                              signals=["lag.u"])
    if shift == 0:  # the step at 0.5 s and the ramp's corners are one step apart
        assert not default.passed
        assert default["lag.u"].worst_time == pytest.approx(0.5)
    else:
        assert default.passed

    # against the input table itself, FMPy's recorded input needs a time margin of one step
    table = _write(runs["dir"] / "table_as_reference.csv", INPUT_CSV.replace("u", "lag.u"))
    # (on the ramp the lag is slope * h = 0.02, so the value margin must be below 1 % of the range)
    tight = dict(signals=["lag.u"], rel_time_margin=0.0, value_margin=0.001)
    strict = compare_results(theirs, table, **tight)
    assert not strict.passed and 1.0 < strict["lag.u"].worst_time <= 1.5 + H
    assert compare_results(theirs, table, time_margin=H, **tight).passed
    assert compare_results(ours, table, time_margin=shift * H, **tight).passed


def test_output_is_the_exact_zero_order_hold_response(runs):
    """Both masters reproduce y_n+1 = u_n + (y_n - u_n) exp(-h/tau) with u_n the table at t_n."""
    ours = read_csv(runs["cosim"])
    t = ours["time"].to_numpy()
    expected = np.zeros_like(t)
    decay = math.exp(-H / TAU)
    for n in range(t.size - 1):
        u_n = _table_value(n * H)
        expected[n + 1] = u_n + (expected[n] - u_n) * decay
    reference = pd.DataFrame({"time": t, "lag.y": expected})
    assert_results_match(ours, reference, signals=["lag.y"], rel_time_margin=0.0, value_margin=0.0,
                         abs_margin=1e-12)
    assert_results_match(runs["fmpy"], reference, name_map={"y": "lag.y"}, signals=["lag.y"],
                         rel_time_margin=0.0, value_margin=0.0, abs_margin=1e-12)


def test_a_wrong_time_constant_is_caught(runs, tmp_path):
    """The comparison is not vacuous: the same system with tau = 0.25 fails against FMPy's result."""
    work = runs["dir"]
    proc = _run("run", "system.toml", "--out", tmp_path / "slow", "--quiet", "--set", "lag.tau=0.25",
                cwd=work)
    assert proc.returncode == 0, proc.stderr
    compared = _run("compare", tmp_path / "slow" / "result.csv", runs["fmpy"], "--map", "u=lag.u",
                    "y=lag.y", "--time-margin", str(H), "--plot", tmp_path / "plots", cwd=work)
    assert compared.returncode == 1, compared.stdout + compared.stderr
    assert [p.name for p in (tmp_path / "plots").iterdir()] == ["lag.y.png"]


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path
