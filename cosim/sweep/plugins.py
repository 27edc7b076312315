"""What other packages plug into a sweep: metric functions and scenario generators, by entry point.

* ``cosim.metrics``: ``NAME = "module:function"``, ``function(result, run) -> {metric: float}`` where
  ``result`` is the run's DataFrame (indexed by time, columns ``component.variable``) and ``run`` a
  :class:`RunInfo`. cosim registers two generic ones (``final``, ``summary``); ``scenarios`` registers
  the cabin's (RCI, strokes, bump stops, attitude, actuator power).
* ``cosim.scenarios``: ``NAME = "module:object"``, an object with ``inputs`` (``{name: doc}``, what a
  study may fix or vary as ``scenario.NAME``) and ``generate(inputs, directory) -> Path`` that writes a
  system file (and its input files) for those inputs and returns its path. cosim never imports the
  packages that provide them; it finds them through the entry points.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Callable, Mapping, Protocol

import pandas as pd

from ..errors import CosimError
from ..results.result import ResultArrays

METRICS_GROUP = "cosim.metrics"
SCENARIOS_GROUP = "cosim.scenarios"


@dataclass(frozen=True)
class RunInfo:
    """What a metric function knows about the run besides its result table."""

    values: Mapping[str, Any]                    # the varied values of this run, by their study names
    system_name: str = ""                        # stem of the system file (e.g. "bump_20kmh_active_ds4000")
    generator: str | None = None                 # the scenario generator, if the system was generated
    generator_inputs: Mapping[str, Any] = field(default_factory=dict)   # all its inputs, fixed and varied
    options: Mapping[str, Any] = field(default_factory=dict)            # the study's metric_options
    meta: Mapping[str, Any] = field(default_factory=dict)               # the run's sidecar data


MetricFunction = Callable[[Any, RunInfo], Mapping[str, float]]   # (DataFrame or ResultArrays, run) -> metrics


def takes_arrays(function: Any) -> bool:
    """Whether a metric function asks for the run as ``cosim.results.ResultArrays`` (its attribute
    ``takes_arrays = True``): it then gets the arrays whenever the rows are in memory as floats, and the
    DataFrame otherwise, so it must read both. The arrays spare each run the making of its DataFrame."""
    return getattr(function, "takes_arrays", False) is True


class Generator(Protocol):
    inputs: Mapping[str, str]

    def generate(self, inputs: Mapping[str, Any], directory: Path) -> Path: ...


def _group(group: str) -> dict[str, Any]:
    return {ep.name: ep for ep in entry_points(group=group)}


def _load(group: str, name: str, what: str) -> Any:
    found = _group(group)
    if name not in found:
        near = difflib.get_close_matches(name, list(found), n=1)
        raise CosimError(f"unknown {what} {name!r}" + (f"; did you mean {near[0]!r}?" if near else "")
                         + f" (installed, entry-point group {group}: {', '.join(sorted(found)) or 'none'})")
    try:
        return found[name].load()
    except Exception as exc:   # a broken plugin: say which, do not crash
        raise CosimError(f"{what} {name!r} ({found[name].value}) failed to load: {exc}") from None


_LOADED: dict[tuple[str, str], Any] = {}


def load_metric(name: str) -> MetricFunction:
    """The metric function of that name (looked up once per process: entry points are slow to scan)."""
    if (METRICS_GROUP, name) not in _LOADED:
        _LOADED[(METRICS_GROUP, name)] = _load(METRICS_GROUP, name, "metric function")
    return _LOADED[(METRICS_GROUP, name)]


def load_generator(name: str) -> Generator:
    if (SCENARIOS_GROUP, name) not in _LOADED:
        _LOADED[(SCENARIOS_GROUP, name)] = _load(SCENARIOS_GROUP, name, "scenario generator")
    return _LOADED[(SCENARIOS_GROUP, name)]


def installed(group: str = METRICS_GROUP) -> dict[str, str]:
    """``{name: "module:object"}`` of a group (``cosim sweep --list-metrics``)."""
    return {n: ep.value for n, ep in sorted(_group(group).items())}


# ---------------------------------------------------------------------------------------------
# cosim's generic metric functions
# ---------------------------------------------------------------------------------------------


def final_values(result: "pd.DataFrame | ResultArrays", run: RunInfo) -> dict[str, float]:
    """The last recorded value of every column (``final.<column>``)."""
    if isinstance(result, ResultArrays):
        return {f"final.{n}": float(v) for n, v in zip(result.names, result.values[-1], strict=True)} \
            if len(result) else {}
    if result.empty:
        return {}
    last = result.iloc[-1]
    return {f"final.{c}": float(last[c]) for c in result.columns if _numeric(result[c])}


def summary(result: "pd.DataFrame | ResultArrays", run: RunInfo) -> dict[str, float]:
    """Minimum, maximum, mean and r.m.s. of every column over the run (``<column>.min`` ...)."""
    columns = result.columns() if isinstance(result, ResultArrays) else \
        {c: result[c].to_numpy(dtype=float) for c in result.columns if _numeric(result[c])}
    out: dict[str, float] = {}
    for c, y in columns.items():
        out.update({f"{c}.min": float(y.min()), f"{c}.max": float(y.max()), f"{c}.mean": float(y.mean()),
                    f"{c}.rms": float(math.sqrt((y * y).mean()))})
    return out


#: the generic metrics read arrays when a sweep has them (``takes_arrays``): no DataFrame per run
final_values.takes_arrays = summary.takes_arrays = True   # type: ignore[attr-defined]


def _numeric(series: pd.Series) -> bool:
    return pd.api.types.is_numeric_dtype(series) or pd.api.types.is_bool_dtype(series)
