"""Run-time guards: outputs outside their FMI min/max (or bounds the resolver adds) stop the run, both loops."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

import cosim
from cosim import SimulationError
from cosim.master import Execution
from cosim.plan import build_plan
from cosim.recorder import CsvResultObserver
from test_master_algorithm import probe_system


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def probe(request, probe_fmus):
    return probe_fmus[request.param]


def run_resolved(resolved, out):
    rec = CsvResultObserver(out / "result.csv")
    Execution(resolved, [rec]).run()
    return rec.result


def test_fmi_max_stops_the_run_with_one_line_and_keeps_the_failing_row(loop, probe, tmp_path):
    path = probe_system(tmp_path, probe, {"a": {"rate": 1.0}}, stop=2.0, outputs=(["a.ramp"],))
    with pytest.raises(SimulationError) as err:
        cosim.load_system(path).run(out=tmp_path / "out")
    msg = str(err.value)
    assert msg.startswith("implausible: a.ramp = 1.1 above its limit 1 (FMI max) at t=1.1 s (step 11); "
                          "the run stopped there; results so far kept in ")
    assert "\n" not in msg and err.value.component == "a" and err.value.step == 11
    meta = json.loads((tmp_path / "out" / "result.json").read_text())
    assert meta["complete"] is False and meta["stepping"] == loop and meta["steps_done"] == 11
    assert meta["error"].startswith("implausible: a.ramp = 1.1")
    rows = (tmp_path / "out" / "result.csv").read_text().splitlines()
    assert len(rows) == 1 + 12 and rows[-1].split(",")[1] == "1.1"   # the row of the failing step is kept


def test_fmi_min_and_the_exact_limit_passes(loop, probe, tmp_path):
    path = probe_system(tmp_path, probe, {"a": {"rate": -1.0}}, stop=1.0)
    res = cosim.load_system(path).run(out=tmp_path / "ok")   # ramp reaches exactly -1 at t=1: allowed
    assert res.complete and res.df["a.ramp"].iloc[-1] == -1.0
    with pytest.raises(SimulationError, match=r"implausible: a.ramp = -1.1 below its limit -1 \(FMI min\) at t=1.1 s"):
        cosim.load_system(path).run(stop_time=2.0, out=tmp_path / "out")


def test_bounds_are_checked_after_initialization(loop, probe, tmp_path):
    path = probe_system(tmp_path, probe, {"a": {"rate": 1.0}}, stop=3.0, start=2.0)
    with pytest.raises(SimulationError, match=r"implausible: a.ramp = 2 above its limit 1 \(FMI max\) after "
                                              r"initialization \(t=2 s\)"):
        cosim.load_system(path).run(out=tmp_path / "out")


@pytest.mark.parametrize("scale", [1000.0, -1000.0])
def test_resolver_bounds_apply_in_the_users_units_through_a_mapping(loop, probe, tmp_path, scale):
    """``ResolvedSystem.output_bounds`` on an interface name: the limit is in interface units (mm here)."""
    path = probe_system(tmp_path, probe, {"a": {"rate": math.copysign(1.0, scale)}}, stop=1.0)
    text = path.read_text().replace("step_multiple = 1", "step_multiple = 1\n"
                                    f"mapping = {{ ramp_mm = {{ name = \"ramp\", scale = {scale} }} }}", 1)
    path.write_text(text)
    resolved = cosim.load_system(path).validate()
    object.__setattr__(resolved, "output_bounds", {"a.ramp_mm": (None, 350.0, "interface range")})
    with pytest.raises(SimulationError) as err:
        run_resolved(resolved, tmp_path / "out")
    assert str(err.value).startswith("implausible: a.ramp_mm = 400 above its limit 350 (interface range) at "
                                     "t=0.4 s (step 4)")
    object.__setattr__(resolved, "output_bounds", {"a.ramp_mm": (None, 300.0, "interface range")})
    with pytest.raises(SimulationError) as err:   # 1000 * (0.2 + 0.1) is just above 300: every digit shown
        run_resolved(resolved, tmp_path / "out2")
    assert str(err.value).startswith("implausible: a.ramp_mm = 300.00000000000006 above its limit 300 ")


def test_unguarded_components_are_not_checked(loop, probe, tmp_path):
    path = probe_system(tmp_path, probe, {"a": {"rate": 1.0}}, stop=2.0)
    resolved = cosim.load_system(path).validate()
    object.__setattr__(resolved, "unguarded", frozenset({"a"}))
    res = run_resolved(resolved, tmp_path / "out")
    assert res.complete and res.df["a.ramp"].iloc[-1] == 2.0


def test_the_plan_carries_bounds_over_the_real_bus(probe_fmus, tmp_path):
    path = probe_system(tmp_path, probe_fmus[2], {"a": {}, "b": {}}, [("a.y", "b.u")])
    resolved = cosim.load_system(path).validate()
    object.__setattr__(resolved, "output_bounds", {"b.y": (-5.0, None, "test")})
    comps = {n: SimpleNamespace(variables=resolved.infos[n].variables) for n in resolved.spec.components}
    plan = build_plan(resolved, comps)
    names = plan.real_output_names
    assert len(plan.bounds.lower) == plan.n_real_outputs == len(names) == 8
    bounds = {n: (lo, hi) for n, lo, hi in zip(names, plan.bounds.lower, plan.bounds.upper, strict=True)}
    assert bounds["a.ramp"] == bounds["b.ramp"] == (-1.0, 1.0)
    assert bounds["b.y"] == (-5.0, math.inf) and bounds["a.y"] == (-math.inf, math.inf)
    assert list(plan.bounds.active) == [names.index(n) for n in ("a.ramp", "b.y", "b.ramp")]
    with pytest.raises(ValueError):
        plan.bounds.lower[0] = 0.0   # the plan is frozen, its arrays too
    values = np.zeros(8)
    values[names.index("b.y")] = -6.0
    assert plan.bounds.violation(values) == (names.index("b.y"), "implausible: b.y = -6 below its limit -5 (test)")
