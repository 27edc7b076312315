"""Run-time guards from the interface: its plausible ranges stop a run that leaves them.

The interface publishes a plausible range per output (fmus/cabin_plant/interface.toml, ``range``
with its reason); validation turns them into ``ResolvedSystem.output_bounds`` in the interface's
names and units, and the master's plan converts them through the mapping (unit conversion, sign,
offset) into bounds of the FMU's own values, checked every step (tests/test_guards.py covers the
mechanism). ``guards = false`` on a component turns every bound of it off.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import cosim
from cosim import PythonComponent, System, ValidationError
from cosim.mapping import load_interface
from cosim.system import Connection
from tests.conftest import load_module as _load

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
IFACE = Path(__file__).parent / "data" / "interfaces" / "mini_plant.toml"



@pytest.fixture(scope="module")
def pythonfmu_plant(tmp_path_factory) -> Path:
    return _load("thirdparty_build_plant_guards", TP / "build.py").build_pythonfmu(tmp_path_factory.mktemp("guard_fmus"))


def test_every_required_output_of_the_cabin_interface_has_a_range_with_a_reason():
    iface = load_interface("cabin_plant")
    for v in iface.variables.values():
        if v.causality == "output":
            assert v.range is not None and v.range[0] < 0 < v.range[1] and v.range_reason, v.name


def test_bounds_come_from_the_interface_in_its_names_and_units(pythonfmu_plant):
    system = cosim.load_system(TP / "bump_20kmh_pythonfmu.toml")
    system.spec = system.spec.with_component("plant", fmu=str(pythonfmu_plant))
    bounds = system.validate().output_bounds
    lo, hi, source = bounds["plant.stroke_fl"]
    assert (lo, hi) == (-0.15, 0.15)
    assert source.startswith("cabin_plant interface range -0.15 to 0.15 m: a cab corner travels")
    assert source.endswith("guards = false on the component turns it off")
    assert bounds["plant.cabin_pitch"][:2] == (-0.5, 0.5) and bounds["plant.actuator_force_fl"][:2] == (-1e5, 1e5)
    # outputs only, only the mapped component (the controller has no interface)
    assert not any(k.startswith("controller.") or k.startswith("plant.force_cmd") for k in bounds)
    assert len(bounds) == 30       # every mapped output (34 - 4 bump stops the plant has not)


def _plan_bounds(system) -> dict[str, tuple[float, float]]:
    from cosim.plan import build_plan
    resolved = system.validate()
    plan = build_plan(resolved, {n: c.instance for n, c in resolved.spec.components.items()})
    return {name: (float(plan.bounds.lower[i]), float(plan.bounds.upper[i]), plan.bounds.lower_info[i])
            for i, name in enumerate(plan.real_output_names)}


def test_the_master_converts_them_into_the_fmus_units(tmp_path):
    """interface = scale * (unit conversion of fmu) + offset, inverted: mm, a negative scale and an offset."""
    (tmp_path / "mini.toml").write_text(IFACE.read_text().replace('description = "corner stroke, + extension"',
                                                                  'description = "corner stroke, + extension"\n'
                                                                  'range = [-0.1, 0.3]\nrange_reason = "test"'))
    plant = PythonComponent("plant", inputs={"f": 0.0}, outputs={"s1": 0.0, "theta": 0.0},
                            units={"f": "kN", "s1": "mm", "theta": "deg"}, step=lambda t, h, i, s: {})
    src = PythonComponent("ctrl", outputs={"force": 0.0}, units={"force": "N"}, step=lambda t, h, i, s: {})
    system = System.from_components([src, plant], [Connection("ctrl.force", "plant.force")], stop=0.2, step=0.1)
    system.spec = system.spec.with_component("plant", mapping={"interface": str(tmp_path / "mini.toml"), "variables": {
        "force": "f", "stroke": {"name": "s1", "scale": -2.0, "offset": 0.01}, "pitch": {"name": "theta"}}})
    lo, hi, info = _plan_bounds(system)["plant.s1"]
    # interface = -2 * (0.001 * s1) + 0.01  ->  s1 = (interface - 0.01) / -0.002
    assert (lo, hi) == pytest.approx(((0.3 - 0.01) / -0.002, (-0.1 - 0.01) / -0.002))
    # s1 = -200 mm is below the FMU's lower bound, which is the interface's upper limit (negative scale)
    assert info.message(-200.0).startswith("implausible: plant.stroke = 0.41 above its limit 0.3 (mini_plant "
                                           "interface range -0.1 to 0.3 m: test;")
    system.spec = system.spec.with_component("plant", guards=False)
    assert _plan_bounds(system)["plant.s1"][:2] == (-math.inf, math.inf)


def test_guards_key_in_the_system_file(tmp_path):
    from cosim.system import parse_system
    spec = parse_system({"experiment": {"stop": 1.0, "step": 0.1},
                         "components": {"p": {"fmu": "x.fmu", "guards": False}}}, base_dir=tmp_path)
    assert spec.components["p"].guards is False
    with pytest.raises(ValidationError, match="guards"):
        parse_system({"experiment": {"stop": 1.0, "step": 0.1},
                      "components": {"p": {"fmu": "x.fmu", "guards": "no"}}}, base_dir=tmp_path)


def test_an_unstable_closed_loop_is_stopped_by_the_guards(pythonfmu_plant, tmp_path):
    """The pitch rate with the FMU's own sign: the closed loop goes unstable on the bump; the stroke
    guard (0.15 m) stops it at about 5.3 s instead of letting it run to 0.3 m strokes. The message
    names the interface name and unit; the results so far are kept, marked incomplete."""
    mapping = (TP / "pythonfmu_plant_mapping.toml").read_text().replace(
        'cabin_pitch_rate = { name = "q_cab", scale = -1.0 }', 'cabin_pitch_rate = "q_cab"')
    (tmp_path / "wrong.toml").write_text(mapping)
    system = cosim.load_system(TP / "bump_20kmh_pythonfmu.toml")
    system.spec = system.spec.with_component("plant", fmu=str(pythonfmu_plant), mapping=str(tmp_path / "wrong.toml"))
    with pytest.raises(cosim.SimulationError) as err:
        system.run(stop_time=8.0, out=tmp_path / "run")
    msg = str(err.value)
    print(msg)
    assert msg.startswith("implausible: plant.stroke_") and "its limit" in msg and "cabin_plant interface range" in msg
    assert 5.0 < err.value.time < 6.0 and "\n" not in msg
    meta = cosim.Result(tmp_path / "run" / "result.csv").meta
    assert meta["complete"] is False
    # the same run with guards = false goes on: strokes past 0.15 m, the unstable answer the guard refused
    system.spec = system.spec.with_component("plant", guards=False)
    df = system.run(stop_time=6.0, out=tmp_path / "unguarded").df
    assert df[[f"plant.stroke_{c}" for c in ("fl", "fr", "rl", "rr")]].abs().max().max() > 0.15
