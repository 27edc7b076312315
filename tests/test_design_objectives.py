"""Tuning objectives and constraints (controller/objectives.py) on our plant: Table I and a changed parameter set.

These are the functions ``cosim tune`` will hand to the sweep engine; here they run one candidate at
a time. Table I on our plant: bump RCI 0.377 m/s^2 (the figure of the README), no bump-stop contact,
commands within the 10 kN limit, heave levelled in 2.9 s, roll in 6.4 s: Table I itself misses the
5 s levelling in roll by this measure (back within 10 % of the peak), so that constraint binds first.
"""

from __future__ import annotations

import math

import pytest

from controller.design import CabinParameters, fmu_parameters
from controller.objectives import Plant, constraints, evaluate_design, objective


@pytest.fixture(scope="module")
def table1(tmp_path_factory):
    return evaluate_design(Plant(), None, tmp_path_factory.mktemp("table1"))


def test_table_I_on_our_plant(table1):
    r = table1
    print("\n" + ", ".join(f"{k} {v:.4g}" for k, v in r.items()))
    assert r["bump_rci"] == pytest.approx(0.3773, abs=5e-4)
    assert 0.05 < r["asphalt_rci"] < 0.3
    assert r["bump_stop_contacts"] == 0
    assert 0 < r["bump_force_peak"] < r["force_limit"] == 10_000.0
    assert r["bump_power_peak"] > r["bump_power_mean"] > 0
    assert r["io_level_time_heave"] < 5.0 < r["io_level_time_roll"]
    ok = constraints(r)
    assert ok["no bump-stop contact on the bump"] and ok["actuator force within its limit"]
    assert not ok["levelled within 5 s (heave, roll)"]
    assert objective(r) == pytest.approx(r["bump_rci"] + r["asphalt_rci"])


def test_constraints_see_a_weaker_actuator_and_softer_gains(tmp_path, table1):
    """A 4 kN force limit saturates; softer stiffness and more skyhook change RCI and levelling."""
    p = CabinParameters().replace(force_limit=4000.0, c_z=180_000.0, d_z=45_000.0)
    r = evaluate_design(Plant(), fmu_parameters(p), tmp_path, stop_times={"asphalt_85kmh": 10.0})
    assert not constraints(r)["actuator force within its limit"]
    assert r["bump_force_peak"] == pytest.approx(4000.0)
    assert r["bump_rci"] != pytest.approx(table1["bump_rci"], rel=1e-3)
    assert r["io_level_time_heave"] != pytest.approx(table1["io_level_time_heave"], rel=1e-3)
    assert not math.isnan(r["asphalt_power_mean"])
