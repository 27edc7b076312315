"""Model Exchange FMUs under rk4 in the compiled loop give byte for byte what the Python loop gives.

Every case runs twice (COSIM_KERNEL=1 and 0) and compares the result CSVs byte for byte, or the
error messages and the partial CSVs: state events (the bouncing ball, tests/fmus/me_ball), time
events, step events, integer and boolean outputs, a terminate request, a stiff model that
diverges, an input the FMU refuses, Jacobi and multi-rate with a co-simulation FMU, third-party
exporters (CasADi, pythonfmu3) and the CasADi truck in closed loop with our controller. The
mass chain (benchmarks/models/me_chain, 20 states) is the benchmark model of benchmarks/me_kernel.py.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import SimulationError
from cosim.fmubuild import ensure_fmu

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
CHAIN = ROOT / "benchmarks" / "models" / "me_chain"
HAS_CASADI = importlib.util.find_spec("casadi") is not None


def _module(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(name, module)   # (dataclasses look their module up there)
    spec.loader.exec_module(module)
    return module


me_build = _module("me_build", HERE / "fmus" / "me_build.py")
c_fmu = _module("c_fmu", HERE / "fmus" / "c_fmu.py")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("me_kernel_fmus")
    out = {f"ball{v}": me_build.build_ball(dest, v) for v in (2, 3)}
    for v in (2, 3):
        out[f"chain{v}"] = dest / f"me_chain{v}.fmu"
        shutil.copyfile(ensure_fmu(CHAIN, f"{v}.0"), out[f"chain{v}"])
        out[f"stiff{v}"] = c_fmu.build_stiff(dest, v)   # its own FMI glue (tests/fmus/me_stiff.c)
    return out


def write_system(tmp_path: Path, fmu: Path, *, stop: float = 1.0, step: float = 0.001, extra: str = "",
                 parameters: str = "", tail: str = "", name: str = "system.toml") -> Path:
    shutil.copy(fmu, tmp_path / fmu.name)
    path = tmp_path / name
    path.write_text(f"""[experiment]
stop = {stop}
step = {step}

[components.m]
fmu = "{fmu.name}"
{extra}
{f"parameters = {{ {parameters} }}" if parameters else ""}
{tail}
""")
    return path


def run_both(path: Path, monkeypatch, tmp_path: Path, **kw) -> dict[str, tuple]:
    """{"compiled" | "python": (Result or None, SimulationError or None, csv bytes)}."""
    out = {}
    for flag, loop in (("1", "compiled"), ("0", "python")):
        monkeypatch.setenv("COSIM_KERNEL", flag)
        result = error = None
        try:
            result = cosim.load_system(path).run(out=tmp_path / loop, **kw)
        except SimulationError as exc:
            error = exc
        meta = json.loads((tmp_path / loop / "result.json").read_text())
        assert meta["stepping"] == loop, meta.get("stepping")
        out[loop] = (result, error, (tmp_path / loop / "result.csv").read_bytes())
    monkeypatch.delenv("COSIM_KERNEL")
    return out


def assert_identical(out: dict[str, tuple], tmp_path: Path) -> None:
    (_, e1, csv1), (_, e0, csv0) = out["compiled"], out["python"]
    assert (e1 is None) == (e0 is None), (e1, e0)
    if e1 is not None:
        assert str(e1).replace(str(tmp_path / "compiled"), "OUT") == str(e0).replace(str(tmp_path / "python"), "OUT")
        assert (e1.component, e1.time, e1.step) == (e0.component, e0.time, e0.step)
    assert csv1 == csv0
    assert len(csv1.splitlines()) > 2


# ---- events ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("version", [2, 3])
def test_bouncing_ball_state_and_time_events(fmus, monkeypatch, tmp_path, version):
    """Impacts (state events, located by bisection in Python) and the level switch (a time event)."""
    out = run_both(write_system(tmp_path, fmus[f"ball{version}"], stop=2.0, step=0.01), monkeypatch, tmp_path)
    assert_identical(out, tmp_path)
    df = out["compiled"][0].df
    assert df["m.bounces"].iloc[-1] == 4 and df["m.t_event"].iloc[-1] == 0.3337
    t1 = (2 * 1.0 / 9.81) ** 0.5   # analytic: free fall from 1 m, each impact reverses the velocity x 0.7
    assert df["m.t_bounce"].iloc[-1] == pytest.approx(t1 * (1 + 2 * (0.7 + 0.7**2 + 0.7**3)), abs=1e-9)


@pytest.mark.parametrize("version", [2, 3])
def test_ball_with_a_driven_input_and_step_events(fmus, monkeypatch, tmp_path, version):
    """An input from a table (the indicators' domains are re-read after it is set) and step events
    from CompletedIntegratorStep (every third substep asks for event mode)."""
    (tmp_path / "u.csv").write_text("time,u\n0,0\n0.5,2\n1,-1\n")
    path = write_system(tmp_path, fmus[f"ball{version}"], stop=1.0, step=0.01, parameters="step_every = 3",
                        tail='[[inputs]]\nfile = "u.csv"\n[inputs.map]\nu = "m.u"\n')
    out = run_both(path, monkeypatch, tmp_path)
    assert_identical(out, tmp_path)
    df = out["compiled"][0].df
    assert df["m.step_events"].iloc[-1] >= 1000 // 3 and df["m.bounces"].iloc[-1] == 1   # (+ event substeps)


@pytest.mark.parametrize("version", [2, 3])
def test_chain_time_events_and_integer_boolean_outputs(fmus, monkeypatch, tmp_path, version):
    path = write_system(tmp_path, fmus[f"chain{version}"], parameters="t_tick = 0.0123")
    out = run_both(path, monkeypatch, tmp_path)
    assert_identical(out, tmp_path)
    df = out["compiled"][0].df
    assert df["m.ticks"].iloc[-1] == 81 and df["m.phase"].iloc[-1] == 1
    assert set(df["m.phase"].unique()) == {0, 1}


def test_chain_terminate_request_at_a_time_event(fmus, monkeypatch, tmp_path):
    path = write_system(tmp_path, fmus["chain3"], parameters="t_stop = 0.4567")
    out = run_both(path, monkeypatch, tmp_path)
    assert_identical(out, tmp_path)
    result, error, csv = out["compiled"]
    assert error is None and result.complete, error
    assert result.meta["terminated"]["component"] == "m" and result.meta["terminated"]["time"] == 0.4567
    assert csv.splitlines()[-1].split(b",")[0] == b"0.457"   # the step of the request is completed


# ---- failures --------------------------------------------------------------------------------------

@pytest.mark.parametrize("version", [2, 3])
def test_stiff_chain_diverges_with_the_same_error(fmus, monkeypatch, tmp_path, version):
    """stiffness 1e10 N/m at the default substep (0.1 ms): rk4 is unstable and the states overflow."""
    out = run_both(write_system(tmp_path, fmus[f"chain{version}"], parameters="stiffness = 1e10"), monkeypatch,
                   tmp_path)
    assert_identical(out, tmp_path)
    error = out["compiled"][1]
    assert error is not None and re.search(r"continuous state '[xv]\d+' (reached \S+ \(it diverges\)|became)",
                                           str(error)), error
    assert "set a smaller components.m.solver_step" in str(error)


@pytest.mark.parametrize("version", [2, 3])
def test_hand_written_stiff_fmu_diverges_or_terminates_the_same(fmus, monkeypatch, tmp_path, version):
    """tests/fmus/me_stiff.c (x' = -1e4 (x - u)): diverges at the default substep; with a small substep
    it runs until its time event t_stop asks to end the run."""
    tail = '[[inputs]]\nconstant = 0.5\nto = "m.u"\n'
    out = run_both(write_system(tmp_path, fmus[f"stiff{version}"], step=0.01, tail=tail, name="a.toml"),
                   monkeypatch, tmp_path / "a")
    assert_identical(out, tmp_path / "a")
    assert "continuous state 'x' reached" in str(out["compiled"][1])
    out = run_both(write_system(tmp_path, fmus[f"stiff{version}"], step=0.01, tail=tail, extra="solver_step = 1e-5",
                                parameters="t_stop = 0.305", name="b.toml"), monkeypatch, tmp_path / "b")
    assert_identical(out, tmp_path / "b")
    result = out["compiled"][0]
    assert result.meta["terminated"]["time"] == 0.305 and result.df.index[-1] == pytest.approx(0.31)
    assert result.df["m.x"].iloc[-1] == pytest.approx(0.5 + 0.5 * np.exp(-1e4 * 0.305), abs=1e-12)


def test_an_input_the_fmu_refuses_gives_the_same_error(fmus, monkeypatch, tmp_path):
    (tmp_path / "f.csv").write_text("time,f\n0,0\n1,3e6\n")   # the force input's max is 1e6 N
    path = write_system(tmp_path, fmus["chain2"], tail='[[inputs]]\nfile = "f.csv"\n[inputs.map]\nf = "m.force"\n')
    out = run_both(path, monkeypatch, tmp_path)
    assert_identical(out, tmp_path)
    assert "fmi2SetReal (force) returned Error" in str(out["compiled"][1])


# ---- algorithms, other components ------------------------------------------------------------------

@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("version", [2, 3])
def test_with_a_co_simulation_fmu_multirate(fmus, probe_fmus, monkeypatch, tmp_path, algorithm, version):
    """The chain (every second step, ticks) and a CS probe feeding back its last mass' position as the force."""
    shutil.copy(probe_fmus[version], tmp_path / "probe.fmu")
    path = write_system(tmp_path, fmus[f"chain{version}"], stop=0.5, parameters="t_tick = 0.05",
                        extra="step_multiple = 2", tail="""
[components.p]
fmu = "probe.fmu"
parameters = { gain = -2000.0 }

[[connections]]
from = "m.x10"
to = "p.u"

[[connections]]
from = "p.y"
to = "m.force"
""")
    text = path.read_text().replace("[experiment]\n", f'[experiment]\nalgorithm = "{algorithm}"\n')
    path.write_text(text)
    out = run_both(path, monkeypatch, tmp_path)
    assert_identical(out, tmp_path)
    df = out["compiled"][0].df
    assert df["m.ticks"].iloc[-1] == 10 and np.abs(df["p.y"]).max() > 0


def test_a_terminate_request_of_a_later_component_after_a_model_exchange_event(fmus, probe_fmus, monkeypatch,
                                                                                tmp_path):
    """The probe (after the chain in the order) asks to terminate in the step that ends at the chain's tick
    (0.3 s): the chain hands that step over to Python, which completes it with the probe's request."""
    shutil.copy(probe_fmus[2], tmp_path / "probe.fmu")
    path = write_system(tmp_path, fmus["chain2"], stop=0.5, parameters="t_tick = 0.1", tail="""
[components.p]
fmu = "probe.fmu"
parameters = { terminate_at = 0.2995 }

[[connections]]
from = "m.x10"
to = "p.u"
""")
    out = run_both(path, monkeypatch, tmp_path)
    assert_identical(out, tmp_path)
    result, error, csv = out["compiled"]
    assert error is None and result.meta["terminated"]["component"] == "p", error
    assert csv.splitlines()[-1].split(b",")[0] == b"0.3" and result.df["m.ticks"].iloc[-1] == 3


@pytest.fixture(scope="module")
def third_party_me(tmp_path_factory) -> dict[str, Path]:
    dest = tmp_path_factory.mktemp("me_kernel_tp")
    out = {}
    subprocess.run([sys.executable, "-m", "pythonfmu3", "build", "-f", str(HERE / "fmus" / "lag_me3.py"),
                    "-d", str(dest)], check=True, stdout=subprocess.DEVNULL)
    out["pythonfmu3"] = dest / "lag_me3.fmu"
    if HAS_CASADI:   # built in their own processes (keeps casadi out of this one)
        subprocess.run([sys.executable, "-c", "import sys; sys.path.insert(0, sys.argv[1]); import me_build; "
                        "from pathlib import Path; me_build.build_casadi_oscillator(Path(sys.argv[2]))",
                        str(HERE / "fmus"), str(dest)], check=True, stdout=subprocess.DEVNULL)
        out["casadi"] = dest / "casadi_osc.fmu"
        subprocess.run([sys.executable, str(ROOT / "examples" / "thirdparty" / "build.py"), str(dest)], check=True,
                       stdout=subprocess.DEVNULL)
        out["truck"] = dest / "CabPlantCasadi.fmu"
    return out


@pytest.mark.parametrize("name", ["pythonfmu3", "casadi"])
def test_third_party_exporters(third_party_me, monkeypatch, tmp_path, name):
    if name not in third_party_me:
        pytest.skip("casadi not installed")
    path = write_system(tmp_path, third_party_me[name], stop=2.0, step=0.01,
                        tail='[[inputs]]\nconstant = 1.0\nto = "m.u"\n')
    out = run_both(path, monkeypatch, tmp_path)
    assert_identical(out, tmp_path)


@pytest.mark.skipif(not HAS_CASADI, reason="casadi not installed")
def test_casadi_truck_with_our_controller(third_party_me, monkeypatch, tmp_path):
    """examples/thirdparty/bump_20kmh_casadi.toml (FMI 3 ME plant, rk4 at 0.1 ms) over the bump."""
    system = cosim.load_system(ROOT / "examples" / "thirdparty" / "bump_20kmh_casadi.toml")
    system.spec = system.spec.with_component("plant", fmu=str(third_party_me["truck"]))
    out = {}
    for flag, loop in (("1", "compiled"), ("0", "python")):
        monkeypatch.setenv("COSIM_KERNEL", flag)
        result = system.run(stop_time=6.0, out=tmp_path / loop)
        assert result.complete and result.meta["stepping"] == loop
        out[loop] = result.csv_path.read_bytes()
    assert out["compiled"] == out["python"]


# ---- which loop, and the description the C loop gets ------------------------------------------------

def test_cvode_isolation_and_discrete_inputs_stay_in_python(fmus, monkeypatch, tmp_path):
    monkeypatch.setenv("COSIM_KERNEL", "1")
    for i, extra in enumerate(['solver = "cvode"', "isolate = true"]):
        path = write_system(tmp_path, fmus["ball3"], stop=0.1, step=0.01, extra=extra, name=f"s{i}.toml")
        assert cosim.load_system(path).run(out=tmp_path / f"o{i}").meta["stepping"] == "python"
    source = cosim.PythonComponent("src", outputs={"k": 0})
    from cosim.fmu import load_fmu_info
    from cosim.me import fmu_adapter
    plant = fmu_adapter("m", load_fmu_info(fmus["ball2"]))
    system = cosim.System.from_components([source, plant], [("src.k", "m.boost")], stop=0.1, step=0.01)
    assert system.run(out=tmp_path / "o3").meta["stepping"] == "python"


@pytest.mark.parametrize("version", [2, 3])
def test_native_me_describes_the_adapter(fmus, version):
    from cosim.fmu import load_fmu_info
    from cosim.me import AdapterOptions, NativeMe, fmu_adapter
    comp = fmu_adapter("m", load_fmu_info(fmus[f"ball{version}"]))
    comp.instantiate(0.0, 1.0)
    try:
        assert comp.native_stepping() is None   # never stepped as co-simulation
        native = comp.native_me(0.01)
        assert isinstance(native, NativeMe) and native.fmi_major == version
        assert (native.n_states, native.n_indicators, native.needs_completed) == (4, 1, True)
        assert native.substep == 0.001 and native.states == comp.x.ctypes.data
        assert all(getattr(native, f) for f in ("set_time", "set_states", "get_derivatives", "get_event_indicators",
                                                "completed_integrator_step", "get_integer", "instance"))
    finally:
        comp.terminate()
    cvode = fmu_adapter("m", load_fmu_info(fmus[f"ball{version}"]), AdapterOptions(solver="cvode"))
    cvode.instantiate(0.0, 1.0)
    try:
        assert cvode.native_me(0.01) is None
    finally:
        cvode.terminate()


def test_stop_numbers_are_the_same_in_c_and_python():
    from cosim.me import NATIVE_STOPS
    header = (ROOT / "cosim" / "kernel" / "me_step.h").read_text()
    enum = dict(re.findall(r"ME_([A-Z0-9_]+) = (\d+)", header))
    assert {name.lower(): int(v) for name, v in enum.items() if name != "GO"} == \
        {name: i + 1 for i, name in enumerate(NATIVE_STOPS)}


# ---- memory ----------------------------------------------------------------------------------------

ASAN = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True).stdout.strip()


@pytest.mark.skipif(not os.path.isabs(ASAN), reason="gcc has no AddressSanitizer runtime")
def test_compiled_model_exchange_under_address_sanitizer(fmus, probe_fmus, tmp_path):
    """The kernel built with -fsanitize=address runs events, int/bool outputs, a hand-over and a failure."""
    shutil.copy(probe_fmus[3], tmp_path / "probe.fmu")
    systems = [write_system(tmp_path, fmus["ball3"], stop=2.0, step=0.01, parameters="step_every = 7", name="a.toml"),
               write_system(tmp_path, fmus["chain3"], stop=0.6, parameters="t_tick = 0.01", extra="step_multiple = 3",
                            name="b.toml", tail='[components.p]\nfmu = "probe.fmu"\n[[connections]]\n'
                                              'from = "p.y"\nto = "m.force"\n[[connections]]\nfrom = "m.x1"\nto = "p.u"\n'),
               write_system(tmp_path, fmus["chain2"], parameters="stiffness = 1e10", name="c.toml")]
    script = ("import sys, cosim\n"
              "for i, path in enumerate(sys.argv[1:]):\n"
              "    try:\n"
              "        r = cosim.load_system(path).run(out=path + '.out')\n"
              "        print(path, r.meta['stepping'])\n"
              "    except cosim.SimulationError as exc:\n"
              "        print(path, 'failed', exc)\n")
    env = {**os.environ, "LD_PRELOAD": ASAN, "ASAN_OPTIONS": "detect_leaks=0", "COSIM_KERNEL": "1",
           "COSIM_KERNEL_CFLAGS": "-fsanitize=address -fno-omit-frame-pointer -g", "COSIM_CACHE": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, "-c", script, *map(str, systems)], capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0 and "AddressSanitizer" not in proc.stderr, proc.stderr[-4000:]
    lines = proc.stdout.splitlines()
    assert lines[0].endswith("compiled") and lines[1].endswith("compiled") and "diverges" in lines[2], proc.stdout
    built = list((tmp_path / "cache" / "kernel").rglob("*.so"))   # the instrumented kernel was built and used
    assert len(built) == 1 and b"__asan_report_store8" in built[0].read_bytes()
