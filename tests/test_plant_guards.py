"""Run-time guards from the interface: plausible ranges, converted to the FMU's own units and names.

The interface publishes a plausible range per output (fmus/cabin_plant/interface.toml, ``range``
with its reason); validation turns them into ``ResolvedSystem.output_bounds`` of the FMU variables
that play them, through the mapping (unit conversion and sign), so the master's guard compares the
raw FMU values every step. ``guards = false`` on a component turns them off.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

import cosim
from cosim import PythonComponent, System, ValidationError
from cosim.mapping import load_interface
from cosim.system import Connection

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
IFACE = Path(__file__).parent / "data" / "interfaces" / "mini_plant.toml"


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def pythonfmu_plant(tmp_path_factory) -> Path:
    return _load("thirdparty_build_plant_guards", TP / "build.py").build_pythonfmu(tmp_path_factory.mktemp("guard_fmus"))


def test_every_required_output_of_the_cabin_interface_has_a_range_with_a_reason():
    iface = load_interface("cabin_plant")
    for v in iface.variables.values():
        if v.causality == "output":
            assert v.range is not None and v.range[0] < 0 < v.range[1] and v.range_reason, v.name


def test_bounds_are_converted_through_the_mapping(pythonfmu_plant):
    """stroke in m -> defl_1 in mm; pitch + nose down in rad -> theta_cab + nose up in deg (scale -1)."""
    system = cosim.load_system(TP / "bump_20kmh_pythonfmu.toml")
    system.spec.components["plant"].fmu = str(pythonfmu_plant)
    bounds = system.validate().output_bounds
    lo, hi, source = bounds["plant.defl_1"]
    assert (lo, hi) == pytest.approx((-150.0, 150.0), rel=1e-12)
    assert "plausible range of stroke_fl" in source and "-0.15 to 0.15 m" in source and "guards = false" in source
    lo, hi, _ = bounds["plant.theta_cab"]
    assert (lo, hi) == pytest.approx((-math.degrees(0.5), math.degrees(0.5)), rel=1e-12)
    lo, hi, _ = bounds["plant.F_act_1"]                                   # N -> kN
    assert (lo, hi) == pytest.approx((-100.0, 100.0), rel=1e-12)
    # inputs and the controller (no interface) get none from the interface
    assert not any(k.startswith("controller.") or k.startswith("plant.F_cmd") for k in bounds)
    assert len([k for k in bounds if k.startswith("plant.")]) == 30       # every mapped output (34 - 4 stops)


def test_guards_false_turns_them_off(pythonfmu_plant):
    system = cosim.load_system(TP / "bump_20kmh_pythonfmu.toml")
    system.spec.components["plant"].fmu = str(pythonfmu_plant)
    system.spec.components["plant"].guards = False
    assert system.validate().output_bounds == {}


def test_guards_key_in_the_system_file(tmp_path):
    from cosim.system import parse_system
    spec = parse_system({"experiment": {"stop": 1.0, "step": 0.1},
                         "components": {"p": {"fmu": "x.fmu", "guards": False}}}, base_dir=tmp_path)
    assert spec.components["p"].guards is False
    with pytest.raises(ValidationError, match="components.p.guards must be true or false"):
        parse_system({"experiment": {"stop": 1.0, "step": 0.1},
                      "components": {"p": {"fmu": "x.fmu", "guards": "no"}}}, base_dir=tmp_path)


def test_an_offset_and_a_negative_scale_swap_the_ends(tmp_path):
    (tmp_path / "mini.toml").write_text(IFACE.read_text().replace('description = "corner stroke, + extension"',
                                                                  'description = "corner stroke, + extension"\n'
                                                                  'range = [-0.1, 0.3]\nrange_reason = "test"'))
    plant = PythonComponent("plant", inputs={"f": 0.0}, outputs={"s1": 0.0, "theta": 0.0},
                            units={"f": "kN", "s1": "mm", "theta": "deg"}, step=lambda t, h, i, s: {})
    src = PythonComponent("ctrl", outputs={"force": 0.0}, units={"force": "N"}, step=lambda t, h, i, s: {})
    system = System.from_components([src, plant], [Connection("ctrl.force", "plant.force")], stop=0.2, step=0.1)
    system.spec.components["plant"].mapping = {"interface": str(tmp_path / "mini.toml"), "variables": {
        "force": "f", "stroke": {"name": "s1", "scale": -2.0, "offset": 0.01}, "pitch": {"name": "theta"}}}
    lo, hi, _ = system.validate().output_bounds["plant.s1"]
    # interface = -2 * (0.001 * s1) + 0.01  ->  s1 = (interface - 0.01) / -0.002
    assert (lo, hi) == pytest.approx(((0.3 - 0.01) / -0.002, (-0.1 - 0.01) / -0.002))


@pytest.mark.xfail(strict=True, reason="the master's guard mechanism (wip/core) is not on main yet: the bounds "
                                       "above exist, nothing checks them during the run")
def test_an_unstable_closed_loop_is_stopped_by_the_guards(pythonfmu_plant, tmp_path):
    """The pitch rate with the FMU's own sign: the closed loop goes unstable on the bump; the stroke
    guard (0.15 m) stops it at about 5.3 s instead of letting it run to 0.3 m strokes."""
    mapping = (TP / "pythonfmu_plant_mapping.toml").read_text().replace(
        'cabin_pitch_rate = { name = "q_cab", scale = -1.0 }', 'cabin_pitch_rate = "q_cab"')
    (tmp_path / "wrong.toml").write_text(mapping)
    system = cosim.load_system(TP / "bump_20kmh_pythonfmu.toml")
    plant = system.spec.components["plant"]
    plant.fmu, plant.mapping = str(pythonfmu_plant), str(tmp_path / "wrong.toml")
    with pytest.raises(cosim.SimulationError, match="implausible") as err:
        system.run(stop_time=8.0, out=tmp_path / "run")
    assert "defl_" in str(err.value) and 5.0 < err.value.time < 6.0
    meta = cosim.Result(tmp_path / "run" / "result.csv").meta
    assert meta["complete"] is False
