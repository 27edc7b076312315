"""The master with real third-party FMUs: pythonfmu (FMI 2.0) and pythonfmu3 (FMI 3.0) in one loop."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import SimulationError

OMEGA = 2 * math.pi


def symplectic_euler(h: float, n: int, x0: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The exact discrete solution of Gauss-Seidel position -> velocity with ZOH inputs."""
    x, v = np.empty(n + 1), np.empty(n + 1)
    x[0], v[0] = x0, 0.0
    for k in range(n):
        x[k + 1] = x[k] + h * v[k]
        v[k + 1] = v[k] - h * OMEGA**2 * x[k + 1]
    return x, v


def test_fmi2_fmi3_loop_reproduces_analytic_oscillator(oscillator_dir, loop):
    res = cosim.run(oscillator_dir / "system.toml", out=oscillator_dir / "out")
    assert res.meta["stepping"] == loop
    df = res.df
    t = df.index.to_numpy()
    assert res.complete and t[-1] == 2.0
    # continuous solution x = cos(wt), v = -w sin(wt): first-order method, h = 1 ms
    assert np.max(np.abs(df["position.x"] - np.cos(OMEGA * t))) < 0.01
    assert np.max(np.abs(df["velocity.v"] + OMEGA * np.sin(OMEGA * t))) < 0.01 * OMEGA
    # and the discrete solution exactly (same arithmetic, to rounding)
    x, v = symplectic_euler(1e-3, 2000)
    assert np.allclose(df["position.x"], x[::10], atol=1e-12)
    assert np.allclose(df["velocity.v"], v[::10], atol=1e-11)


def test_loop_converges_with_first_order(oscillator_dir, loop):
    errors = []
    for h in (2e-3, 1e-3, 5e-4):
        df = cosim.load_system(oscillator_dir / "system.toml").run(step=h, out=oscillator_dir / f"o{h}").df
        t = df.index.to_numpy()
        errors.append(np.max(np.abs(df["position.x"] - np.cos(OMEGA * t))))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    # symplectic Euler is first order: halving the step halves the position error
    assert all(1.9 < r < 2.1 for r in ratios), ratios


def test_jacobi_differs_from_gauss_seidel_by_one_step_delay(oscillator_dir, loop):
    res = cosim.load_system(oscillator_dir / "system.toml").run(algorithm="jacobi", out=oscillator_dir / "j")
    assert res.meta["stepping"] == loop
    df = res.df
    h, n = 1e-3, 2000
    x, v = np.empty(n + 1), np.empty(n + 1)
    x[0], v[0] = 1.0, 0.0
    for k in range(n):   # both read the other's value from t_k: explicit Euler
        x[k + 1] = x[k] + h * v[k]
        v[k + 1] = v[k] - h * OMEGA**2 * x[k]
    assert np.allclose(df["position.x"], x[::10], atol=1e-12)


def test_set_parameter_from_python(oscillator_dir, loop):
    system = cosim.load_system(oscillator_dir / "system.toml")
    system.set("position.x0", 2.0)
    res = system.run(stop_time=0.5, out=oscillator_dir / "p")
    assert res.df["position.x"].iloc[0] == 2.0
    assert res.meta["components"]["position"]["start"] == {"x0": 2.0}


def test_sidecar_records_provenance(oscillator_dir, loop):
    res = cosim.run(oscillator_dir / "system.toml", out=oscillator_dir / "out")
    meta = json.loads(res.sidecar_path.read_text())
    assert meta["complete"] is True and meta["stepping"] == loop
    assert meta["components"]["position"]["fmi_version"] == "2.0"
    assert meta["components"]["velocity"]["fmi_version"] == "3.0"
    assert meta["components"]["position"]["guid"]
    assert meta["components"]["velocity"]["instantiation_token"]
    assert meta["step"] == 0.001 and meta["version"] == cosim.__version__ and meta["wall_time_s"] > 0
    assert meta["columns"][0] == "time"


def _faulty_system(tmp_path, fmu, mode: int) -> cosim.System:
    (tmp_path / "f.toml").write_text(f"""
[experiment]
stop = 1.0
step = 0.01
[components.f]
fmu = "{fmu}"
parameters = {{ fail_time = 0.5, mode = {mode} }}
[outputs]
variables = ["f.y"]
""")
    return cosim.load_system(tmp_path / "f.toml")


def test_fmu_error_status_stops_run_with_component_time_and_step(tmp_path, third_party_fmus, loop):
    with pytest.raises(SimulationError) as err:   # faulty_real exchanges reals only: both loops can run it
        _faulty_system(tmp_path, third_party_fmus["faulty_real"], 0).run(out=tmp_path / "o")
    msg = str(err.value)
    assert "'f'" in msg and "fmi2DoStep" in msg and "t=0.5" in msg and "step 51" in msg
    assert "fail_time reached" in msg       # the FMU's own log message
    meta = json.loads((tmp_path / "o" / "result.json").read_text())
    assert meta["complete"] is False and meta["steps_done"] == 50 and meta["stepping"] == loop
    rows = (tmp_path / "o" / "result.csv").read_text().splitlines()
    assert len(rows) == 1 + 51 and rows[-1].startswith("0.5,")


def test_fmu_nan_output_stops_run_naming_variable(tmp_path, third_party_fmus, loop):
    with pytest.raises(SimulationError) as err:
        _faulty_system(tmp_path, third_party_fmus["faulty_real"], 1).run(out=tmp_path / "o")
    msg = str(err.value)
    assert "f.y" in msg and "nan" in msg and "t=0.51" in msg
    meta = json.loads((tmp_path / "o" / "result.json").read_text())
    assert meta["complete"] is False and meta["stepping"] == loop


def test_fmu_logging_survives_fmpy_simulate_fmu_in_the_same_process(tmp_path, third_party_fmus):
    """fmpy.simulate_fmu leaves fmpy's global logger proxy pointing at freed callbacks; cosim must
    re-arm it, or the next FMU that logs crashes the process (run in a child to contain a crash)."""
    import subprocess
    import sys
    script = f"""
import gc, fmpy, cosim, pathlib
fmu = r"{third_party_fmus['faulty']}"
d = pathlib.Path(r"{tmp_path}")
(d / "s.toml").write_text('[experiment]\\nstop = 1.0\\nstep = 0.01\\n[components.f]\\nfmu = "' + fmu +
                          '"\\nparameters = {{ fail_time = 0.5 }}\\n')
for attempt in range(2):   # cosim first (its callbacks exist), then fmpy, then cosim again
    try:
        cosim.run(d / "s.toml", out=d / "o")
    except cosim.SimulationError as exc:
        print("OK", exc)
    fmpy.simulate_fmu(fmu, validate=False, stop_time=0.1, output_interval=0.01, logger=lambda *a: None,
                      debug_logging=True)
    gc.collect()
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.count("OK") == 2 and "fail_time reached" in proc.stdout


def test_closed_loop_scenario_runs_are_bit_for_bit_deterministic(tmp_path, loop):
    """Same inputs, same outputs: two runs of a paper scenario write byte-identical CSVs."""
    system = Path(__file__).resolve().parents[1] / "scenarios" / "systems" / "bump_20kmh_active_ds4000.toml"
    a = cosim.load_system(system).run(stop_time=3.0, out=tmp_path / "a")
    b = cosim.load_system(system).run(stop_time=3.0, out=tmp_path / "b")
    assert a.meta["stepping"] == loop and a.csv_path.read_bytes() == b.csv_path.read_bytes()
