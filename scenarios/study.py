"""The cabin scenarios in parameter studies: a scenario generator and metric functions for ``cosim sweep``.

Registered through entry points (pyproject.toml), so ``cosim`` finds them without importing this
package:

* ``cosim.scenarios``: ``cabin`` writes the system file of one paper scenario for a study's inputs
  (``scenario``, ``configuration``, ``speed`` in km/h for the bump and the asphalt, ``road_class``
  and ``seed`` for the asphalt, ``cab_model``), from the same definitions and writers as
  ``scenarios/systems/`` (at the nominal values the files are byte-identical to the committed ones).
* ``cosim.metrics``: ``cabin`` (every metric of ``evaluation.evaluate``, as ``cosim report``
  computes it), and its parts ``rci`` (ISO 2631-1 comfort), ``strokes`` (peak strokes),
  ``bumpstops`` (contacts, duration, forces), ``attitude`` (pitch and roll of cab and chassis) and
  ``power`` (actuator power). The scenario (window, events) comes from the generator's inputs, or
  from the system file's name when it is one of the paper's cases; otherwise the generic
  ``metrics.compute_metrics`` runs (window from the study's ``metric_options.window``).

    [scenario]
    generator = "cabin"
    inputs = { scenario = "bump_20kmh", configuration = "active_ds4000" }
    [[vary]]
    name = "scenario.speed"
    values = [10.0, 20.0, 30.0]
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import Any, Mapping

import pandas as pd

from cosim.results.result import ResultArrays

from . import road
from .definitions import (ASPHALT_DURATION, ASPHALT_SEED, CAB_MODELS, CONFIGURATIONS, SCENARIOS, STEP, Configuration, Scenario,
                          ScenarioInputs, _bump_events, _bump_inputs, _bump_window, case_name, get_configuration,
                          get_scenario)
from .evaluation import P, evaluate
from .metrics import Columns, compute_metrics
from .systems import system_path, system_toml, write_inputs

__all__ = ["CabinScenarios", "cabin_scenarios", "scenario_of", "cabin", "rci", "strokes", "bumpstops", "attitude",
           "power"]

INPUTS = {
    "scenario": f"a paper scenario ({', '.join(SCENARIOS)}); default bump_20kmh",
    "configuration": f"the cabin ({', '.join(CONFIGURATIONS)}); default active_ds4000",
    "speed": "vehicle speed [km/h] over the bump or the asphalt; default the scenario's",
    "road_class": f"ISO 8608 road class of the asphalt ({', '.join(road.ISO8608_CLASSES)}); default A",
    "seed": "the asphalt road's random seed; default the paper scenario's",
    "cab_model": f"cab model ({', '.join(CAB_MODELS)}); default rigid",
}
DEFAULTS = {"scenario": "bump_20kmh", "configuration": "active_ds4000", "cab_model": "rigid"}


def _nominal_speed(name: str) -> float | None:
    m = re.search(r"_(\d+)kmh$", name)
    return float(m.group(1)) if m else None


def scenario_of(inputs: Mapping[str, Any]) -> tuple[Scenario, Configuration]:
    """The scenario and configuration these generator inputs describe (ValueError if they do not fit)."""
    unknown = sorted(set(inputs) - set(INPUTS))
    if unknown:
        raise ValueError(f"unknown input(s) {', '.join(unknown)} (inputs: {', '.join(INPUTS)})")
    values = {**DEFAULTS, **inputs}
    try:
        base, config = get_scenario(str(values["scenario"])), get_configuration(str(values["configuration"]))
    except KeyError as exc:
        raise ValueError(str(exc).strip('"')) from None
    if config.name not in base.configurations:
        raise ValueError(f"scenario {base.name} runs {', '.join(base.configurations)}, not {config.name}")
    if values["cab_model"] not in CAB_MODELS:
        raise ValueError(f"cab_model {values['cab_model']!r} is not known ({', '.join(CAB_MODELS)})")
    extra = CAB_MODELS[values["cab_model"]]
    config = replace(config, plant_parameters={**config.plant_parameters, **extra}) if extra else config
    kind = base.name.split("_")[0]
    if kind not in ("bump", "asphalt") and ({"speed", "road_class", "seed"} & set(inputs)):
        raise ValueError(f"speed, road_class and seed apply to the bump and asphalt scenarios, not {base.name}")
    if kind == "bump" and {"road_class", "seed"} & set(inputs):
        raise ValueError("road_class and seed apply to the asphalt scenario; the bump is deterministic")
    speed = float(values.get("speed", _nominal_speed(base.name) or 0.0))
    if kind in ("bump", "asphalt") and speed <= 0:
        raise ValueError(f"speed must be positive, got {speed}")
    if kind == "bump" and speed != _nominal_speed(base.name):
        base = replace(base, make_inputs=_bump_inputs(speed), window=_bump_window(speed), events=_bump_events(speed))
    if kind == "asphalt" and ({"speed", "road_class", "seed"} & set(inputs)):
        base = replace(base, make_inputs=_asphalt(speed, str(values.get("road_class", "A")),
                                                  int(values.get("seed", ASPHALT_SEED))))
    return base, config


def _asphalt(speed_kmh: float, road_class: str, seed: int):
    if road_class.upper() not in road.ISO8608_CLASSES:
        raise ValueError(f"road_class {road_class!r} is not an ISO 8608 class ({', '.join(road.ISO8608_CLASSES)})")

    def make() -> ScenarioInputs:
        wheels = road.iso8608_wheel_heights(speed_kmh / 3.6, duration=ASPHALT_DURATION, dt=STEP,
                                            road_class=road_class, seed=seed)
        return ScenarioInputs(time=wheels.time, plant=dict(zip(road.WHEEL_COLUMNS, wheels.as_array().T, strict=True)))

    return make


class CabinScenarios:
    """The ``cabin`` scenario generator (entry point ``cosim.scenarios``)."""

    inputs = INPUTS

    def generate(self, inputs: Mapping[str, Any], directory: Path) -> Path:
        """Write the case's system file and input CSV(s) into ``directory``; the system file's path."""
        scenario, config = scenario_of(inputs)
        directory = Path(directory)
        data = scenario.inputs()
        write_inputs(scenario, directory, data)
        path = system_path(scenario.name, config.name, directory)
        path.write_text(system_toml(scenario, config, data), encoding="utf-8")
        return path


cabin_scenarios = CabinScenarios()


# ---------------------------------------------------------------------------------------------------
# metric functions
# ---------------------------------------------------------------------------------------------------

_CASES = {case_name(s.name, c): (s.name, c) for s in SCENARIOS.values() for c in s.configurations}
_LAST: dict[str, Any] = {"result": None, "run": None, "metrics": None}   # the last run's, for the parts


def _case(run: Any) -> tuple[Scenario, Configuration] | None:
    if getattr(run, "generator", None) == "cabin":
        return scenario_of(run.generator_inputs)
    hit = _CASES.get(getattr(run, "system_name", ""))
    return (get_scenario(hit[0]), get_configuration(hit[1])) if hit else None


def cabin(result: "pd.DataFrame | ResultArrays", run: Any) -> dict[str, float]:
    """Every metric of the run: ``evaluate`` for a paper case (its window), else ``compute_metrics``."""
    if _LAST["result"] is result and _LAST["run"] is run:
        return dict(_LAST["metrics"])
    frame = Columns(result)   # the arrays, or the frame's block and time index as they are: no copy
    options = dict(getattr(run, "options", {}) or {})
    case = _case(run)
    if case is not None:
        scenario, config = case
        if "window" in options:
            w0, w1 = (float(x) for x in options["window"])
            scenario = replace(scenario, window=(w0, w1))
        metrics = evaluate(scenario, config, frame)
    else:
        window = tuple(float(x) for x in options["window"]) if "window" in options else None
        metrics = compute_metrics(frame, prefix=str(options.get("prefix", P)), window=window)  # type: ignore[arg-type]
    _LAST.update(result=result, run=run, metrics=metrics)
    return dict(metrics)


def _part(result: pd.DataFrame, run: Any, prefixes: tuple[str, ...]) -> dict[str, float]:
    return {k: v for k, v in cabin(result, run).items() if k.startswith(prefixes)}



def rci(result: pd.DataFrame, run: Any) -> dict[str, float]:
    """ISO 2631-1 comfort: RCI and the weighted r.m.s., VDV, MTVV per axis (and at the cab CG)."""
    return _part(result, run, ("rci", "a_w"))


def strokes(result: pd.DataFrame, run: Any) -> dict[str, float]:
    """Peak corner strokes (extension, compression, |stroke|) and the overall peak."""
    return _part(result, run, ("stroke_",))


def bumpstops(result: pd.DataFrame, run: Any) -> dict[str, float]:
    """Bump-stop contacts, their duration and peak force, per corner and for the cab."""
    return _part(result, run, ("bumpstop_",))


def attitude(result: pd.DataFrame, run: Any) -> dict[str, float]:
    """Pitch and roll of cab and chassis (braking, lane changes, asphalt roll spectrum) and rotational comfort."""
    return _part(result, run, ("pitch_", "roll_", "cabin_roll_accel", "cabin_pitch_accel"))


def power(result: pd.DataFrame, run: Any) -> dict[str, float]:
    """Actuator power: peak, mean signed and positive, and the dynamic part (without the static load)."""
    return _part(result, run, ("power_",))


#: each reads the run's result as arrays (cosim.sweep.plugins.takes_arrays): no DataFrame per run
for _function in (cabin, rci, strokes, bumpstops, attitude, power):
    _function.takes_arrays = True   # type: ignore[attr-defined]
del _function
