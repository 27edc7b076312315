"""Model Exchange FMUs (FMI 2.0 and 3.0) integrated by the master: accuracy, events, options.

The accuracy and event tests run under both stepping loops (the ``loop`` fixture): rk4 components
step in the compiled loop unless COSIM_KERNEL=0 (tests/test_me_kernel.py: byte-identical results).

FMUs: me_ball.c compiled here as FMI 2.0 and FMI 3.0 ME (bouncing ball with a state event, a
first-order lag, a ramp started by a time event, optional step events), a damped oscillator
exported by CasADi's DaeBuilder as FMI 3.0 ME (a third-party exporter), and me_stiff.c
(x' = -1e4 (x - u), too stiff for rk4's default substep).
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import cosim
from conftest import cosim_cli

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("me_build", HERE / "fmus" / "me_build.py")
me_build = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(me_build)
_spec = importlib.util.spec_from_file_location("c_fmu", HERE / "fmus" / "c_fmu.py")
c_fmu = importlib.util.module_from_spec(_spec)
sys.modules["c_fmu"] = c_fmu
_spec.loader.exec_module(c_fmu)

G, E, H0 = 9.81, 0.7, 1.0
T_SWITCH = 0.3337


@pytest.fixture(scope="module")
def me_fmus(tmp_path_factory) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("me_fmus")
    fmus = {"ball2": me_build.build_ball(dest, 2), "ball3": me_build.build_ball(dest, 3)}
    if importlib.util.find_spec("casadi"):   # optional; built in its own process (keeps casadi out of this one)
        subprocess.run([sys.executable, "-c", "import sys; sys.path.insert(0, sys.argv[1]); import me_build; "
                        "from pathlib import Path; me_build.build_casadi_oscillator(Path(sys.argv[2]))",
                        str(HERE / "fmus"), str(dest)], check=True, stdout=subprocess.DEVNULL)
        fmus["casadi"] = dest / "casadi_osc.fmu"
    subprocess.run([sys.executable, "-m", "pythonfmu3", "build", "-f", str(HERE / "fmus" / "lag_me3.py"),
                    "-d", str(dest)], check=True, stdout=subprocess.DEVNULL)
    fmus["pythonfmu3"] = dest / "lag_me3.fmu"
    return fmus


def system(tmp_path: Path, fmu: Path, *, stop: float = 2.0, step: float = 0.01, extra: str = "",
           parameters: str = "", inputs: str = "", name: str = "system.toml") -> Path:
    shutil.copy(fmu, tmp_path / fmu.name)
    text = f"""[experiment]
stop = {stop}
step = {step}

[components.m]
fmu = "{fmu.name}"
{extra}
{f"parameters = {{ {parameters} }}" if parameters else ""}
{inputs}
"""
    path = tmp_path / name
    path.write_text(text)
    return path


def run_cli(path: Path, out: str = "out") -> pd.DataFrame:
    proc = cosim_cli("run", path.name, "--out", out, "--quiet", cwd=path.parent)
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((path.parent / out / "result.json").read_text())
    assert meta["stepping"] == expected_loop(meta), meta["stepping"]
    return pd.read_csv(path.parent / out / "result.csv")


def expected_loop(meta: dict) -> str:
    """rk4 components step in the compiled loop unless COSIM_KERNEL=0 (the ``loop`` fixture) says otherwise."""
    python = os.environ.get("COSIM_KERNEL") == "0" or any(
        c.get("solver") == "cvode" or c.get("isolated") for c in meta["components"].values())
    return "python" if python else "compiled"


def ball_height(t: np.ndarray) -> np.ndarray:
    """Analytic bouncing ball: free fall from H0, each impact reverses v times E."""
    h = np.empty_like(t)
    impacts = impact_times(30)   # they accumulate (Zeno) at 2.56 s: keep runs shorter than that
    for i, ti in enumerate(t):
        if ti < impacts[0]:
            h[i] = H0 - 0.5 * G * ti**2
            continue
        k = int(np.searchsorted(impacts, ti, side="right")) - 1
        v_up = G * impacts[0] * E ** (k + 1)
        s = ti - impacts[k]
        h[i] = v_up * s - 0.5 * G * s**2
    return h


def impact_times(n: int) -> list[float]:
    t = [math.sqrt(2 * H0 / G)]
    v = G * t[0]
    for _ in range(n - 1):
        v *= E
        t.append(t[-1] + 2 * v / G)
    return t


# ---- accuracy ----------------------------------------------------------------------------------

@pytest.mark.parametrize("version", [2, 3])
def test_rk4_error_falls_with_fourth_power_of_substep(tmp_path, me_fmus, version, loop):
    """x' = (u - x)/tau, u = 1: x = 1 - exp(-t/tau); no events (g = 0, switch after the stop)."""
    errors = []
    for i, dt in enumerate((0.02, 0.01, 0.005)):
        path = system(tmp_path, me_fmus[f"ball{version}"], stop=1.0, step=0.1, extra=f"solver_step = {dt}",
                      parameters="g = 0.0, t_switch = 100.0, tau = 0.1", name=f"s{i}.toml",
                      inputs='[[inputs]]\nconstant = 1.0\nto = "m.u"')
        df = run_cli(path, f"o{i}") if i == 0 else cosim.run(path, out=tmp_path / f"o{i}").df.reset_index()
        t = df["time"].to_numpy()
        errors.append(np.max(np.abs(df["m.x"] - (1 - np.exp(-t / 0.1)))))
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert errors[0] < 1e-5
    assert all(14 < r < 18 for r in ratios), (errors, ratios)


@pytest.mark.skipif(not importlib.util.find_spec("casadi"), reason="casadi not installed")
def test_casadi_fmi3_me_oscillator_with_rk4_and_cvode(tmp_path, me_fmus, loop):
    """x'' = -k x - c x' + u (k = 4, c = 0.2, u = 1) from x = 1: the analytic damped response."""
    w = math.sqrt(4.0 - 0.01)
    inputs = '[[inputs]]\nconstant = 1.0\nto = "m.u"'
    rk4 = run_cli(system(tmp_path, me_fmus["casadi"], inputs=inputs, name="rk4.toml"), "rk4")
    cvode = run_cli(system(tmp_path, me_fmus["casadi"], inputs=inputs, extra='solver = "cvode"\ntolerance = 1e-6',
                           name="cvode.toml"), "cvode")
    tight = cosim.run(system(tmp_path, me_fmus["casadi"], inputs=inputs, extra='solver = "cvode"\ntolerance = 1e-9',
                             name="tight.toml"), out=tmp_path / "tight").df.reset_index()
    t = rk4["time"].to_numpy()
    exact = 0.25 + 0.75 * np.exp(-0.1 * t) * (np.cos(w * t) + 0.1 / w * np.sin(w * t))
    err_rk4 = np.max(np.abs(rk4["m.x"] - exact))
    err_cvode = np.max(np.abs(cvode["m.x"] - exact))
    err_tight = np.max(np.abs(tight["m.x"] - exact))
    assert err_rk4 < 1e-9                      # substep 1 ms: RK4's error ~ (w dt)^4
    assert err_cvode < 2e-5                    # within a few tolerances of 1e-6 over 2 s
    assert err_tight < err_cvode / 10 and err_tight < 1e-7
    meta = json.loads((tmp_path / "cvode" / "result.json").read_text())
    assert meta["complete"] and meta["components"]["m"]["interface"] == "model exchange"
    assert meta["components"]["m"]["solver"] == "cvode" and meta["components"]["m"]["fmi_version"] == "3.0"


@pytest.mark.parametrize("solver", ["rk4", "cvode"])
def test_pythonfmu3_me_lag(tmp_path, me_fmus, solver, loop):
    """A Model Exchange FMU written in Python (pythonfmu3, FMI 3.0): x' = (u - x)/tau, u = 1."""
    df = run_cli(system(tmp_path, me_fmus["pythonfmu3"], stop=1.0, extra=f'solver = "{solver}"',
                        inputs='[[inputs]]\nconstant = 1.0\nto = "m.u"'))
    t = df["time"].to_numpy()
    err = np.max(np.abs(df["m.x"] - (1 - np.exp(-t / 0.1))))
    assert err < (1e-9 if solver == "rk4" else 1e-5), err


# ---- events ------------------------------------------------------------------------------------

@pytest.mark.parametrize("version,solver", [(2, "rk4"), (3, "rk4"), (2, "cvode"), (3, "cvode")])
def test_bouncing_ball_state_events_are_located(tmp_path, me_fmus, version, solver, loop):
    df = run_cli(system(tmp_path, me_fmus[f"ball{version}"], extra=f'solver = "{solver}"'))
    t = df["time"].to_numpy()
    tol = 1e-9 if solver == "rk4" else 1e-4   # RK4 is exact for the parabola: only the bisection tolerance
    assert np.max(np.abs(df["m.h"] - ball_height(t))) < tol * 10
    n = int(df["m.bounces"].iloc[-1])
    assert n == 4   # impacts at 0.45, 1.08, 1.52, 1.84 s in [0, 2]
    expected = impact_times(n)
    # t_bounce holds the time of the last impact: check each one where it first appears
    for k, te in enumerate(expected, start=1):
        first = df.loc[df["m.bounces"] == k, "m.t_bounce"].iloc[0]
        assert abs(first - te) < tol, (k, first, te)
    assert (df["m.h"] > -1e-9).all()


@pytest.mark.parametrize("version,solver", [(2, "rk4"), (3, "cvode")])
def test_time_event_is_hit_exactly(tmp_path, me_fmus, version, solver, loop):
    df = run_cli(system(tmp_path, me_fmus[f"ball{version}"], extra=f'solver = "{solver}"', parameters="g = 0.0"))
    t = df["time"].to_numpy()
    assert set(df["m.t_event"].iloc[35:]) == {T_SWITCH}     # the event ran at t_switch, not at a grid point
    assert (df.loc[t < T_SWITCH, "m.level"] == 0).all() and (df.loc[t > T_SWITCH, "m.level"] == 1).all()
    # ramp' = level: integrating exactly up to the event gives max(0, t - t_switch)
    tol = 1e-12 if solver == "rk4" else 1e-6
    assert np.max(np.abs(df["m.ramp"] - np.maximum(0.0, t - T_SWITCH))) < tol


def test_step_events_from_completed_integrator_step(tmp_path, me_fmus, loop):
    path = system(tmp_path, me_fmus["ball2"], stop=1.0, step=0.01,
                  parameters="g = 0.0, t_switch = 100.0, step_every = 3")
    result = cosim.run(path, out=tmp_path / "o")
    assert result.meta["stepping"] == loop
    df = result.df
    # 100 steps of 10 RK4 substeps, event mode after every third completed step
    assert df["m.step_events"].iloc[-1] == 1000 // 3


def test_isolated_me_fmu_gives_identical_results(tmp_path, me_fmus):
    inproc = run_cli(system(tmp_path, me_fmus["ball3"], name="a.toml"), "a")
    isolated = run_cli(system(tmp_path, me_fmus["ball3"], extra="isolate = true", name="b.toml"), "b")
    assert inproc.equals(isolated)
    meta = json.loads((tmp_path / "b" / "result.json").read_text())
    assert meta["components"]["m"]["isolated"] is True


# ---- system-file keys --------------------------------------------------------------------------

def test_bad_solver_keys_are_reported_together(tmp_path, me_fmus):
    path = system(tmp_path, me_fmus["ball2"], extra='solver = "euler"\nsolver_step = -1\ninterface = "modelexchange"\n'
                                                   'timeout = 5')
    proc = cosim_cli("validate", path.name, cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    for needle in ("solver = 'euler' is not known", "solver_step must be a positive number",
                   "interface = 'modelexchange' is not known", "timeout only applies with isolate = true"):
        assert needle in proc.stderr, (needle, proc.stderr)


def test_solver_keys_on_a_co_simulation_fmu_are_an_error(tmp_path, third_party_fmus, me_fmus):
    shutil.copy(third_party_fmus["position"], tmp_path / "position.fmu")
    shutil.copy(me_fmus["ball2"], tmp_path / "ball.fmu")
    (tmp_path / "system.toml").write_text("""[experiment]
stop = 1.0
step = 0.01

[components.p]
fmu = "position.fmu"
solver = "cvode"

[components.b]
fmu = "ball.fmu"
interface = "cs"
""")
    proc = cosim_cli("validate", "system.toml", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "components.p: solver applies only to Model Exchange FMUs" in proc.stderr, proc.stderr
    assert "components.b.interface = \"cs\": ball.fmu has no co-simulation interface" in proc.stderr, proc.stderr


@pytest.mark.parametrize("version", [2, 3])
def test_discrete_input_change_is_an_event(tmp_path, me_fmus, version):
    """An integer input steps 0 -> 2 at t = 0.5 s; the FMU accepts it in event mode only."""
    from cosim.fmu import load_fmu_info
    from cosim.me import fmu_adapter

    def step(t, h, inputs, state):
        return {"k": 2 if t + h > 0.5 + 1e-12 else 0}   # m steps from 0.5 s with 2 (Gauss-Seidel)

    source = cosim.PythonComponent("src", outputs={"k": 0}, step=step)
    plant = fmu_adapter("m", load_fmu_info(me_fmus[f"ball{version}"]))
    system = cosim.System.from_components([source, plant], [("src.k", "m.boost")], stop=1.0, step=0.01,
                                          outputs=["m.x"])
    system.set("m.g", 0.0).set("m.t_switch", 100.0).set("m.u", 1.0)
    df = system.run(out=tmp_path / "o").df
    t = df.index.to_numpy()
    # x' = (u + boost - x)/tau: towards 1, then from t = 0.5 s towards 3
    x05 = 1 - math.exp(-0.5 / 0.1)
    exact = np.where(t <= 0.5, 1 - np.exp(-t / 0.1), 3 + (x05 - 3) * np.exp(-(t - 0.5) / 0.1))
    assert np.max(np.abs(df["m.x"].to_numpy() - exact)) < 1e-6
    assert plant.n_events["input"] == 1


# ---- stiff models ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def stiff_fmus(tmp_path_factory) -> dict[int, Path]:
    dest = tmp_path_factory.mktemp("stiff")
    return {v: c_fmu.build_stiff(dest, v) for v in (2, 3)}


@pytest.mark.parametrize("version", [2, 3])
def test_stiff_model_under_rk4_says_which_substep_and_what_to_do(tmp_path, stiff_fmus, version):
    """x' = -1e4 (x - u): rk4 with the default 1 ms substep diverges; the error names the fixes, which work."""
    inputs = '[[inputs]]\nconstant = 0.5\nto = "m.u"'
    proc = cosim_cli("run", system(tmp_path, stiff_fmus[version], stop=1.0, inputs=inputs).name, "--out", "o",
                     cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr   # no numpy overflow warnings either
    for needle in ("component 'm'", "continuous state 'x'", "solver = \"rk4\" with substep 0.001 s",
                   "(the default: communication step / 10)", "smaller components.m.solver_step", "solver = \"cvode\"",
                   "marked incomplete"):
        assert needle in lines[0], (needle, lines[0])
    # both suggestions give the exact solution x = u + (1 - u) exp(-1e4 t)
    for i, extra in enumerate(("solver_step = 1e-4", 'solver = "cvode"')):
        df = run_cli(system(tmp_path, stiff_fmus[version], stop=1.0, inputs=inputs, extra=extra, name=f"f{i}.toml"),
                     f"f{i}")
        t = df["time"].to_numpy()
        assert np.max(np.abs(df["m.x"] - (0.5 + 0.5 * np.exp(-1e4 * t)))) < 1e-5, extra


@pytest.mark.parametrize("version", [2, 3])
def test_model_exchange_terminate_request_at_a_time_event(stiff_fmus, version):
    """x' = -(x - u) asks to end the simulation at its time event t_stop = 0.305 s, between grid points."""
    from fmpy import simulate_fmu

    from cosim.errors import TerminationRequested
    from cosim.fmu import load_fmu_info
    from cosim.me import fmu_adapter

    info = load_fmu_info(stiff_fmus[version])
    comp = fmu_adapter("m", info)
    comp.instantiate(0.0, 1.0)
    bus = np.zeros(1)
    comp.bind({"real": [info.variables["u"]]}, {"real": [info.variables["x"]]}, {"real": bus})
    comp.set_start_values({"lambda": 1.0, "t_stop": 0.305, "u": 0.5})
    comp.enter_initialization()
    comp.exit_initialization()
    comp.in_buf["real"][0] = 0.5
    try:
        with pytest.raises(TerminationRequested) as request:
            for n in range(100):
                comp.write_inputs()
                comp.do_step(n * 0.01, 0.01)
                comp.read_outputs()
        comp.read_outputs()
    finally:
        comp.terminate()
    assert n == 30 and request.value.time == pytest.approx(0.305, abs=1e-12)   # the event, not the grid
    assert bus[0] == pytest.approx(0.5 + 0.5 * math.exp(-0.305), abs=1e-10)
    # fmpy (its own solver) ends at the same event with the same state
    ref = simulate_fmu(str(stiff_fmus[version]), stop_time=1.0, output_interval=0.01, output=["x"], validate=False,
                       start_values={"lambda": 1.0, "t_stop": 0.305, "u": 0.5})
    assert ref["time"][-1] == pytest.approx(0.305, abs=1e-9) and ref["x"][-1] == pytest.approx(bus[0], abs=1e-5)
