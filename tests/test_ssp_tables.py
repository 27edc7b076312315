"""SSP export of systems with [[inputs]]: CSV tables and constants become generic table FMUs.

Timing under test: a component stepping from t_n sees the table's value at t_n, as with
[[inputs]] in cosim. The table FMU outputs the value at t + h after doStep(t, h) (at the start
time during initialization) and steps after its consumers in the exported Gauss-Seidel order, so
the exported system gives the same inputs under Gauss-Seidel and Jacobi, in cosim and in ecospy
(which exchanges values at communication points, like Jacobi).
"""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import cosim
from conftest import cosim_cli
from cosim.compare import assert_results_match
from cosim.inputs import CsvSource
from cosim.system import InputTable
from cosim.table_fmu import write_table_fmu

ROOT = Path(__file__).resolve().parents[1]
BUMP = ROOT / "scenarios" / "systems" / "bump_20kmh_active_ds4000.toml"

#: first row after the start (values held before it), an event at 0.25 (the later row wins),
#: a last row before the stop (held after it)
TABLE = "time,load,other\n0.15,0.5,7\n0.25,1.0,7\n0.25,3.0,8\n0.5,2.0,9\n0.8,-1.0,10\n"


def _csv_source(path: Path, interpolation: str, columns=("load", "other")) -> CsvSource:
    return CsvSource(InputTable(file=path, mapping={c: f"x.{c}" for c in columns}, interpolation=interpolation),
                     list(columns))


@pytest.mark.parametrize("interpolation", ["linear", "hold"])
def test_table_fmu_plays_back_like_cosim_inputs(tmp_path, interpolation):
    """Raw FMI calls: the outputs after doStep(t, h) are cosim.inputs' values at t + h, bit for bit,
    also when the master accumulates t += h (10 000 steps: ~1e-12 s of round-off, snapped away)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.validation import validate_fmu

    # TABLE stretched tenfold: rows at 1.5, 2.5 (event), 5, 8 s
    (tmp_path / "in.csv").write_text("time,load,other\n1.5,0.5,7\n2.5,1.0,7\n2.5,3.0,8\n5,2.0,9\n8,-1.0,10\n")
    src = _csv_source(tmp_path / "in.csv", interpolation)
    fmu = write_table_fmu(tmp_path / "t.fmu", src.time, {"load": src.values[:, 0], "other": src.values[:, 1]},
                          interpolation=interpolation)
    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as z:
        assert {"sources/table.c", "resources/table.csv", "modelDescription.xml"} <= set(z.namelist())
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    assert [v.name for v in md.modelVariables if v.causality == "output"] == ["load", "other"]
    h, n = 0.001, 10_000
    grid = h * np.arange(n + 1, dtype=float)
    expected = src.sample(grid)
    unzipped = extract(str(fmu), str(tmp_path / "unzipped"))
    for accumulate in (False, True):   # ecospy passes t += h; the FMU snaps onto start + n*h
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="cosim_table", instanceName="t")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        got = [s.getReal([vr["load"], vr["other"]])]
        s.exitInitializationMode()
        t = 0.0
        for k in range(n):
            s.doStep(currentCommunicationPoint=t if accumulate else k * h, communicationStepSize=h)
            t += h
            got.append(s.getReal([vr["load"], vr["other"]]))
        assert s.getReal([vr["time"]])[0] == grid[-1]
        s.terminate()
        s.freeInstance()
        assert np.array_equal(np.array(got), expected), (interpolation, accumulate)
    # the end values hold outside the table; at the event (2.5 s: 1.0, then 3.0) the later row wins
    assert expected[0, 0] == 0.5 and expected[-1, 0] == -1.0
    assert expected[2500, 0] == 3.0
    assert np.isclose(expected[2600, 0], 3.0 if interpolation == "hold" else 2.96, rtol=0, atol=1e-12)
    assert np.isclose(expected[2000, 0], 0.5 if interpolation == "hold" else 0.75, rtol=0, atol=1e-12)


def _tampered(src: Path, dest: Path, edit) -> Path:
    """A copy of an FMU archive with ``edit(name, data) -> data`` applied to every entry."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            zout.writestr(item, edit(item.filename, zin.read(item)))
    return dest


def test_table_fmu_checks_its_token_and_state_machine(tmp_path):
    """One binary serves every table, so each archive carries its token in resources/instantiationToken.txt
    and the binary compares the GUID it is given with it; calls out of order are refused (the one glue's
    state machine), and a refused call leaves the table usable."""
    import re

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from cosim.errors import SimulationError
    from cosim.fmubuild.runner import FmuRunner

    fmu = write_table_fmu(tmp_path / "t.fmu", [0.0, 1.0], {"a": [0.0, 2.0]}, interpolation="linear")
    md = read_model_description(str(fmu))
    with zipfile.ZipFile(fmu) as z:
        assert z.read("resources/instantiationToken.txt").decode().strip() == md.guid
    # a wrong GUID: fmi2Instantiate returns NULL
    unzipped = extract(str(fmu), str(tmp_path / "u"))
    slave = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=unzipped,
                      modelIdentifier="cosim_table", instanceName="t")
    with pytest.raises(Exception, match="(?i)instantiat"):
        slave.instantiate()
    slave.freeLibrary()
    # the model description's GUID edited (or the token file), through cosim's adapter: a clear message
    wrong_md = _tampered(fmu, tmp_path / "wrong_md.fmu", lambda n, d: re.sub(
        rb'guid="\{.', b'guid="{x', d) if n == "modelDescription.xml" else d)
    with pytest.raises(SimulationError, match="does not match .*instantiationToken.txt"):
        FmuRunner(wrong_md)
    wrong_token = _tampered(fmu, tmp_path / "wrong_token.fmu",
                            lambda n, d: b"{other}\n" if n == "resources/instantiationToken.txt" else d)
    with pytest.raises(SimulationError, match="does not match"):
        FmuRunner(wrong_token)
    # the state machine
    with FmuRunner(fmu) as r:
        with pytest.raises(SimulationError, match="must not be called in state Instantiated"):
            r.get1("a")
        with pytest.raises(SimulationError, match="must not be called in state Instantiated"):
            r.step(0.25)
        r.enter_init()
        assert r.get1("a") == 0.0
        with pytest.raises(SimulationError, match="InitializationMode"):
            r.step(0.25)
        r.exit_init()
        with pytest.raises(SimulationError, match="'interpolation'.*cannot be set in state StepMode"):
            r.set(interpolation=1)
        with FmuRunner(fmu) as fresh, pytest.raises(SimulationError, match="'interpolation'.*above its maximum"):
            fresh.set(interpolation=2)
        r.time = 0.5
        with pytest.raises(SimulationError, match="Discard.*does not match the FMU time"):
            r.step(0.25)
        r.time = 0.0
        assert r.simulate(4, 0.25, ["a"])[:, 1].tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]   # still usable
        r.fmu.terminate()
        with pytest.raises(SimulationError, match="must not be called in state Terminated"):
            r.step(0.25)


def test_export_counts_what_it_writes(tmp_path):
    """`cosim export` reports the components and connections of the archive it wrote, table FMUs and
    their connections included (the bump scenario: plant, controller and the road table; 17 + 4)."""
    import re

    proc = cosim_cli("export", str(BUMP), "bump.ssp", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    with zipfile.ZipFile(tmp_path / "bump.ssp") as z:
        ssd = z.read("SystemStructure.ssd").decode()
        fmus = [n for n in z.namelist() if n.endswith(".fmu")]
    components, connections = len(re.findall(r"<ssd:Component ", ssd)), len(re.findall(r"<ssd:Connection ", ssd))
    resolved = cosim.load_system(BUMP).validate()
    road_columns = sum(len(t.mapping) for t in resolved.spec.inputs)
    assert (components, connections, len(fmus)) == (3, 21, 3)
    assert connections == len(resolved.connections) + road_columns
    assert f"({components} FMUs, 1 of them input tables, {connections} connections)" in proc.stdout, proc.stdout


SYSTEM = """
[experiment]
stop = 1.0
step = 0.01
algorithm = "{algorithm}"

[components.f]
fmu = "faulty.fmu"
mapping = {{ variables = {{ load = {{ name = "u", scale = 0.5, offset = 1.0 }} }} }}

[components.g]
fmu = "faulty.fmu"

[[inputs]]
file = "in.csv"
interpolation = "{interpolation}"
[inputs.map]
load = "f.load"

[[inputs]]
constant = 2.5
to = "g.u"

[outputs]
variables = ["f.y", "g.y", "f.u", "g.u"]
"""


def _system(tmp_path: Path, fmus, interpolation: str, algorithm: str) -> Path:
    """faulty.fmu (y = u + t + h) twice: f driven from a CSV column through a mapping
    (f.u = 2 load - 2), g from a constant."""
    shutil.copy(fmus["faulty"], tmp_path / "faulty.fmu")
    (tmp_path / "in.csv").write_text(TABLE)
    path = tmp_path / f"s_{algorithm}.toml"
    path.write_text(SYSTEM.format(interpolation=interpolation, algorithm=algorithm))
    return path


@pytest.mark.parametrize("interpolation", ["linear", "hold"])
def test_csv_system_exports_and_runs_identically_in_cosim_and_ecospy(tmp_path, third_party_fmus, interpolation):
    system = _system(tmp_path, third_party_fmus, interpolation, "gauss-seidel")
    proc = cosim_cli("export", system.name, "s.ssp", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    with zipfile.ZipFile(tmp_path / "s.ssp") as z:
        assert {"resources/f.fmu", "resources/g.fmu", "resources/inputs_1.fmu", "resources/inputs_2.fmu"} \
            <= set(z.namelist())
        ssd = z.read("SystemStructure.ssd").decode()
    # the mapping's affine transform travels as a LinearTransformation onto the FMU's own input
    assert 'startElement="inputs_1" startConnector="load" endElement="f" endConnector="u"' in ssd
    assert 'factor="2.0" offset="-2.0"' in ssd and "<order>f g inputs_1 inputs_2</order>" in ssd

    # (1) cosim on the .ssp (Gauss-Seidel, tables last) == cosim on the TOML, bit for bit
    ours = cosim.run(system, out=tmp_path / "toml").df
    imported = cosim.load_system(tmp_path / "s.ssp")
    imported.spec = imported.spec.with_outputs(variables=["f.y", "g.y", "f.u", "g.u"])   # SSP carries no output list
    ssp = imported.run(out=tmp_path / "ssp").df
    assert np.array_equal(ours.index, ssp.index)
    for col in ("f.y", "g.y", "f.u", "g.u"):
        assert np.array_equal(ours[col].to_numpy(), ssp[col].to_numpy()), col
    # the plant sees the table at t_n for the step from t_n: y(t_n+1) = u(t_n) + t_n+1
    src = _csv_source(tmp_path / "in.csv", interpolation, ["load"])
    t = ours.index.to_numpy()
    assert np.allclose(ours["f.y"].to_numpy()[1:], 2 * src.sample(t[:-1])[:, 0] - 2 + t[1:], rtol=0, atol=1e-12)
    assert np.allclose(ours["g.y"].to_numpy()[1:], 2.5 + t[1:], rtol=0, atol=1e-12)

    # (2) ecospy on the .ssp == cosim Jacobi on the TOML: inputs bit for bit; y = u + t + h only up to
    # round-off, because ecospy accumulates t += h where cosim counts t_n = n*h
    ecospy = pytest.importorskip("ecospy")
    jacobi = cosim.run(_system(tmp_path, third_party_fmus, interpolation, "jacobi"), out=tmp_path / "j").df
    names = ["f::u", "g::u", "f::y", "g::y"]
    rows = []
    with ecospy.EcosSimulation(ssp_path=str(tmp_path / "s.ssp"), step_size=0.01) as sim:
        sim.init(parameter_set="initialValues")
        rows.append([sim.get_real(n) for n in names])
        for _ in range(100):
            sim.step(1)
            rows.append([sim.get_real(n) for n in names])
        sim.terminate()
    eco = pd.DataFrame(rows, columns=[n.replace("::", ".") for n in names], index=jacobi.index)
    for col in ("f.u", "g.u"):
        assert np.array_equal(eco[col].to_numpy(), jacobi[col].to_numpy()), col
    for col in ("f.y", "g.y"):
        assert np.allclose(eco[col].to_numpy(), jacobi[col].to_numpy(), rtol=0, atol=1e-13), col


def test_export_names_tables_clear_of_components(tmp_path, third_party_fmus):
    """A component already called inputs_1 keeps its name; the table gets another."""
    shutil.copy(third_party_fmus["faulty"], tmp_path / "faulty.fmu")
    (tmp_path / "in.csv").write_text("time,u\n0,1\n1,2\n")
    (tmp_path / "s.toml").write_text('[experiment]\nstop = 1.0\nstep = 0.1\n'
                                     '[components.inputs_1]\nfmu = "faulty.fmu"\n'
                                     '[[inputs]]\nfile = "in.csv"\n[inputs.map]\nu = "inputs_1.u"\n')
    assert cosim_cli("export", "s.toml", "s.ssp", cwd=tmp_path).returncode == 0
    with zipfile.ZipFile(tmp_path / "s.ssp") as z:
        assert {"resources/inputs_1.fmu", "resources/inputs_1_.fmu"} <= set(z.namelist())
    a = cosim.run(tmp_path / "s.toml", out=tmp_path / "a").df
    b = cosim.run(tmp_path / "s.ssp", out=tmp_path / "b").df
    assert np.array_equal(a["inputs_1.y"].to_numpy(), b["inputs_1.y"].to_numpy())


#: the bump: front axle meets it at 5 s, the rear axle leaves it at 5.9 s; 2 s of settling
BUMP_STOP = 8.0
BUMP_SIGNALS = ["plant.stroke_fl", "plant.stroke_rl", "plant.cabin_pitch", "plant.cabin_heave",
                "plant.driver_accel_z", "controller.force_cmd_fl", "controller.force_cmd_rl"]
ROADS = ["plant.road_front_left", "plant.road_front_right", "plant.road_rear_left", "plant.road_rear_right"]


def test_paper_scenario_exports_and_runs_in_ecospy(tmp_path):
    """bump_20kmh_active_ds4000: plant and controller FMUs (builtin:), road from a CSV table.

    The road reaches the plant bit for bit in all three runs. The plant and controller differ only
    in the first few hundred milliseconds, from initialization: plant (force feed-through) and
    controller form an algebraic loop that the masters' initialization passes do not solve
    exactly, and the passes differ: cosim makes as many Gauss-Seidel passes as there are
    components (one more with the table FMU), ecos as many Jacobi passes. Measured (8 s, fraction of
    each signal's range): cosim on the .ssp vs cosim on the TOML <= 4.6e-5 (force_cmd_rl; bit-identical
    when the TOML run gets an idle third component, checked below); ecospy vs cosim Jacobi <= 3.9e-3
    at t = 0 (driver_accel_z), <= 1.7e-4 after 1 s, <= 2.3e-5 over the bump (4.9 to 6.5 s).
    """
    ecospy = pytest.importorskip("ecospy")
    proc = cosim_cli("export", str(BUMP), "bump.ssp", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    with zipfile.ZipFile(tmp_path / "bump.ssp") as z:
        assert "<order>controller plant inputs_1</order>" in z.read("SystemStructure.ssd").decode()
        z.extract("resources/inputs_1.fmu", tmp_path)

    def toml_run(name: str, **kwargs) -> pd.DataFrame:
        system = cosim.load_system(BUMP)
        system.spec = system.spec.with_outputs(variables=[*BUMP_SIGNALS, *ROADS])
        return system.run(stop_time=BUMP_STOP, out=tmp_path / name, **kwargs).df

    # cosim on the .ssp vs cosim on the TOML (Gauss-Seidel)
    gs = toml_run("gs")
    imported = cosim.load_system(tmp_path / "bump.ssp")
    imported.spec = imported.spec.with_outputs(variables=[*BUMP_SIGNALS, *ROADS])
    ssp = imported.run(stop_time=BUMP_STOP, out=tmp_path / "ssp").df
    for col in ROADS:
        assert np.array_equal(ssp[col].to_numpy(), gs[col].to_numpy()), col
    assert ssp["plant.road_front_left"].max() == 0.06
    assert_results_match(ssp, gs, BUMP_SIGNALS, value_margin=1e-4, rel_time_margin=0.0)
    # ... and the only difference is the number of initialization passes: with an idle table FMU as a
    # third component the TOML run is bit-identical to the .ssp run
    system = cosim.load_system(BUMP)
    idle_fmu = cosim.system.ComponentSpec(name="idle", fmu=str(tmp_path / "resources" / "inputs_1.fmu"))
    system.spec = system.spec.with_outputs(variables=[*BUMP_SIGNALS, *ROADS]) \
        .replace(components={**system.spec.components, "idle": idle_fmu}) \
        .with_experiment(order=["controller", "plant", "idle"])
    idle = system.run(stop_time=BUMP_STOP, out=tmp_path / "idle").df
    for col in BUMP_SIGNALS:
        assert np.array_equal(ssp[col].to_numpy(), idle[col].to_numpy()), col

    # ecospy on the .ssp vs cosim Jacobi on the TOML
    jacobi = toml_run("jacobi", algorithm="jacobi")
    names = [c.replace(".", "::", 1) for c in [*BUMP_SIGNALS, *ROADS]]
    n = int(round(BUMP_STOP / 0.001))
    rows = []
    with ecospy.EcosSimulation(ssp_path=str(tmp_path / "bump.ssp"), step_size=0.001) as sim:
        sim.init(parameter_set="initialValues")
        rows.append([sim.get_real(v) for v in names])
        for _ in range(n):
            sim.step(1)
            rows.append([sim.get_real(v) for v in names])
        sim.terminate()
    eco = pd.DataFrame(rows, columns=[*BUMP_SIGNALS, *ROADS])
    eco.insert(0, "time", jacobi.index.to_numpy())
    for col in ROADS:
        assert np.array_equal(eco[col].to_numpy(), jacobi[col].to_numpy()), col
    assert_results_match(eco, jacobi, BUMP_SIGNALS, value_margin=5e-3, rel_time_margin=0.0)
    late = eco["time"].to_numpy() >= 1.0
    assert_results_match(eco[late], jacobi[jacobi.index >= 1.0], BUMP_SIGNALS, value_margin=5e-4,
                         rel_time_margin=0.0)
    t = eco["time"].to_numpy()
    for col in BUMP_SIGNALS:   # over the bump, relative to the whole run's range
        y = jacobi[col].to_numpy()
        window = (t >= 4.9) & (t <= 6.5)
        assert np.max(np.abs(eco[col].to_numpy() - y)[window]) <= 1e-4 * np.ptp(y), col


INT_SLAVE = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Integer, Real


class counter(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.n = 0
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Integer("n", causality=Fmi2Causality.input))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = self.n * 10.0 + self.u
        return True
'''


def test_integer_constant_becomes_a_start_value_and_real_constant_a_table(tmp_path):
    """Table FMUs carry reals; an integer constant input travels as the input's start value."""
    import subprocess
    import sys
    (tmp_path / "counter.py").write_text(INT_SLAVE)
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", "counter.py", "-d", "."], cwd=tmp_path,
                   check=True, stdout=subprocess.DEVNULL)
    (tmp_path / "s.toml").write_text('[experiment]\nstop = 0.5\nstep = 0.1\n[components.c]\nfmu = "counter.fmu"\n'
                                     '[[inputs]]\nconstant = 3\nto = "c.n"\n'
                                     '[[inputs]]\nconstant = 0.25\nto = "c.u"\n')
    assert cosim_cli("export", "s.toml", "s.ssp", cwd=tmp_path).returncode == 0
    with zipfile.ZipFile(tmp_path / "s.ssp") as z:
        names = set(z.namelist())
        ssd = z.read("SystemStructure.ssd").decode()
    assert "resources/inputs_2.fmu" in names and "resources/inputs_1.fmu" not in names
    assert 'name="n"' in ssd and 'value="3"' in ssd
    a = cosim.run(tmp_path / "s.toml", out=tmp_path / "a").df
    b = cosim.run(tmp_path / "s.ssp", out=tmp_path / "b").df
    assert np.array_equal(a["c.y"].to_numpy(), b["c.y"].to_numpy()) and a["c.y"].iloc[-1] == 30.25
    ecospy = pytest.importorskip("ecospy")
    with ecospy.EcosSimulation(ssp_path=str(tmp_path / "s.ssp"), step_size=0.1) as sim:
        sim.init(parameter_set="initialValues")
        sim.step(5)
        assert sim.get_real("c::y") == 30.25
        sim.terminate()


def test_table_fmu_rebuilds_from_its_sources(tmp_path):
    """sources/table.c is enough for fmpy's build (cmake) to make the binary again."""
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    from fmpy import extract, simulate_fmu
    from fmpy.build import build_platform_binary

    fmu = write_table_fmu(tmp_path / "t.fmu", [0.0, 1.0], {"a": [0.0, 2.0]})
    unzipped = Path(extract(str(fmu), str(tmp_path / "u")))
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped.resolve(), build_dir=tmp_path / "build")
    result = simulate_fmu(str(unzipped), stop_time=1.0, output_interval=0.25)
    assert np.allclose(result["a"], [0.0, 0.5, 1.0, 1.5, 2.0])


def test_swapped_third_party_plant_exports_with_unit_conversion(tmp_path):
    """examples/thirdparty: the pythonfmu plant (mm, own names) behind a mapping file. The road table
    drives its own inputs through LinearTransformation factor 1000 (m -> mm); without a force
    feed-through there is no algebraic loop, and ecospy matches cosim Jacobi bit for bit."""
    import subprocess
    import sys
    ecospy = pytest.importorskip("ecospy")
    tp = ROOT / "examples" / "thirdparty"
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(tp / "pythonfmu_plant.py"),
                    "-d", str(tmp_path / "build")], check=True, stdout=subprocess.DEVNULL)
    for name in ("bump_20kmh_pythonfmu.toml", "pythonfmu_plant_mapping.toml"):
        shutil.copy(tp / name, tmp_path / name)
    text = (tmp_path / "bump_20kmh_pythonfmu.toml").read_text()
    csv = (ROOT / "scenarios" / "systems" / "bump_20kmh_inputs.csv").as_posix()
    (tmp_path / "bump_20kmh_pythonfmu.toml").write_text(
        text.replace('"../../scenarios/systems/bump_20kmh_inputs.csv"', f'"{csv}"'))
    proc = cosim_cli("export", "bump_20kmh_pythonfmu.toml", "tp.ssp", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    ssd = zipfile.ZipFile(tmp_path / "tp.ssp").read("SystemStructure.ssd").decode()
    assert 'startConnector="road_front_left" endElement="plant" endConnector="z_road_1"' in ssd
    assert '<ssc:LinearTransformation factor="1000.0" offset="0.0" />' in ssd

    stop = 7.0
    system = cosim.load_system(tmp_path / "bump_20kmh_pythonfmu.toml")
    signals = ["plant.z_road_1", "plant.z_road_3", "plant.defl_1", "plant.defl_3", "controller.force_cmd_fl",
               "controller.force_cmd_rl"]
    system.spec = system.spec.with_outputs(variables=signals)
    jacobi = system.run(stop_time=stop, algorithm="jacobi", out=tmp_path / "j").df
    assert jacobi["plant.z_road_1"].max() == 60.0   # mm
    rows = []
    with ecospy.EcosSimulation(ssp_path=str(tmp_path / "tp.ssp"), step_size=0.001) as sim:
        sim.init(parameter_set="initialValues")
        rows.append([sim.get_real(s.replace(".", "::", 1)) for s in signals])
        for _ in range(int(round(stop / 0.001))):
            sim.step(1)
            rows.append([sim.get_real(s.replace(".", "::", 1)) for s in signals])
        sim.terminate()
    eco = np.array(rows)
    for k, col in enumerate(signals):
        assert np.array_equal(eco[:, k], jacobi[col].to_numpy()), col


@pytest.mark.parametrize("scenario", ["asphalt_85kmh_active_ds4000", "braking_85kmh_active_ds4000",
                                      "dlc_iso3888_32kmh_active_ds4000", "dlc_sine_85kmh_active_ds4000",
                                      "io_small_active_ds4000"])
def test_every_paper_scenario_family_exports_and_runs_in_ecospy(tmp_path, scenario):
    """Whole runs: every plant input fed from a table reaches the plant bit for bit in ecospy and in
    cosim Jacobi; the corner strokes (states) agree within 1e-2 of their range (measured <= 3.5e-3,
    io_small, from the initialization transient; <= 6e-4 after 1 s). Outputs with a direct
    feed-through of a table input (driver and chassis accelerations in braking) are not compared:
    ecospy's get_real reads them after the next inputs are set (cosim.ssp docstring)."""
    ecospy = pytest.importorskip("ecospy")
    toml = ROOT / "scenarios" / "systems" / f"{scenario}.toml"
    proc = cosim_cli("export", str(toml), "s.ssp", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    system = cosim.load_system(toml)
    inputs = [t for table in system.spec.inputs for t in table.mapping.values()]
    strokes = [f"plant.stroke_{c}" for c in ("fl", "fr", "rl", "rr")]
    system.spec = system.spec.with_outputs(variables=[*inputs, *strokes], interval=None)
    jacobi = system.run(algorithm="jacobi", out=tmp_path / "j").df
    names = [v.replace(".", "::", 1) for v in [*inputs, *strokes]]
    rows = []
    with ecospy.EcosSimulation(ssp_path=str(tmp_path / "s.ssp"), step_size=system.spec.experiment.step) as sim:
        sim.init(parameter_set="initialValues")
        rows.append([sim.get_real(v) for v in names])
        for _ in range(system.spec.experiment.n_steps):
            sim.step(1)
            rows.append([sim.get_real(v) for v in names])
        sim.terminate()
    eco = pd.DataFrame(rows, columns=[*inputs, *strokes])
    for col in inputs:
        assert np.array_equal(eco[col].to_numpy(), jacobi[col].to_numpy()), col
    eco.insert(0, "time", jacobi.index.to_numpy())
    assert_results_match(eco, jacobi, strokes, value_margin=1e-2, rel_time_margin=0.0)
