"""The plant FMU in real clients: fmpy validate + simulate_fmu, ecospy (FMI 2 and 3), libcosimpy
(FMI 2) all give the same outputs as our direct driver."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.compare import compare_signals
from cosim.fmubuild.runner import FmuRunner
from fmus.registry import cabin_plant

START = dict(configuration=2, initial_cabin_heave=0.01, initial_cabin_roll=0.01, manoeuvre_ax=-2.0,
             road_front_left=0.0)
SIGNALS = ["cabin_heave", "cabin_roll", "cabin_pitch", "stroke_fl", "driver_accel_z"]
N, H = 1000, 1e-3


@pytest.fixture(scope="module")
def reference():
    with FmuRunner(cabin_plant("2.0")) as r:
        r.initialize(**START)
        return r.simulate(N, H, SIGNALS)


def _check(t, cols, reference):
    for i, name in enumerate(SIGNALS):
        np.testing.assert_allclose(cols[i], reference[:, i + 1], rtol=1e-10, atol=1e-12, err_msg=name)
        v = compare_signals(t, cols[i], reference[:, 0], reference[:, i + 1], name=name)
        assert v.passed, v


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmpy_validate_and_simulate(version, reference):
    path = cabin_plant(version)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.coSimulation.modelIdentifier == "cabin_plant"
    res = simulate_fmu(str(path), stop_time=N * H, step_size=H, output_interval=H, start_values=START,
                       output=SIGNALS)
    _check(res["time"], [res[n] for n in SIGNALS], reference)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_ecospy(version, reference):
    ecospy = pytest.importorskip("ecospy")
    ss = ecospy.EcosSimulationStructure()
    ss.add_model("plant", str(cabin_plant(version)))
    ss.add_parameter_set("start", {f"plant::{k}": v for k, v in START.items()})
    sim = ecospy.EcosSimulation(structure=ss, step_size=H)
    try:
        sim.init(parameter_set="start")
        rows = [[sim.get_real(f"plant::{n}") for n in SIGNALS]]
        for _ in range(N):
            sim.step()
            rows.append([sim.get_real(f"plant::{n}") for n in SIGNALS])
        sim.terminate()
    finally:
        sim.free()
        ss.free()
    rows = np.array(rows)
    _check(reference[:, 0], rows.T, reference)


def test_libcosimpy_fmi2(reference):
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    path = str(cabin_plant("2.0"))
    vr = {v.name: v.valueReference for v in read_model_description(path).modelVariables}
    ex = CosimExecution.from_step_size(step_size=int(H * 1e9))
    idx = ex.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name="plant"))
    for k, v in START.items():
        if k == "configuration":
            ex.integer_initial_value(idx, vr[k], v)
        else:
            ex.real_initial_value(idx, vr[k], v)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    vrs = [vr[n] for n in SIGNALS]
    rows = []
    for _ in range(N):
        ex.step()
        rows.append(obs.last_real_values(idx, vrs))
    rows = np.array(rows)
    _check(reference[1:, 0], rows.T, reference[1:])


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_cosim_run_matches(version, reference, tmp_path):
    import cosim

    params = {k: v for k, v in START.items() if k not in ("manoeuvre_ax", "road_front_left")}
    system = tmp_path / "plant.toml"
    system.write_text(f"""
[experiment]
start = 0.0
stop = {N * H}
step = {H}

[components.plant]
fmu = "builtin:cabin_plant"
fmi_version = "{version}"
parameters = {{ {", ".join(f"{k} = {v}" for k, v in params.items())} }}

[[inputs]]
constant = {START["manoeuvre_ax"]}
to = "plant.manoeuvre_ax"

[outputs]
variables = [{", ".join(f'"plant.{n}"' for n in SIGNALS)}]
""")
    df = cosim.load_system(system).run().df
    assert len(df) == N + 1
    _check(df.index.to_numpy(), [df[f"plant.{n}"].to_numpy() for n in SIGNALS], reference)
