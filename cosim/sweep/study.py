"""The study file: what a parameter study varies, how it picks the runs, which metrics each run gets.

Declared with the system file's schema machinery (``cosim.schema``), so unknown keys get a
did-you-mean and every message names ``file:line``; the README's study reference is
``python -m cosim.sweep.study --markdown``. A study becomes a list of *points* (one dict of varied
values per run) by its design: a full grid, an explicit list, or a Latin hypercube / Sobol sample
(``scipy.stats.qmc``) with a seed, so the same file always gives the same runs.
"""

from __future__ import annotations

import itertools
import math
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from ..errors import CosimError, ValidationError
from ..schema import (REQUIRED, Bad, Boolean, Choice, Document, FrozenDict, Integer, Key, Section, String,
                      StringList, Table, Type, check_file, label, locate, markdown, shown)

DESIGNS = ("grid", "list", "lhs", "sobol")
SCALES = ("linear", "log")
#: varied names with this prefix are experiment settings (the rest are component.variable or scenario.input)
EXPERIMENT_PREFIX = "experiment."
SCENARIO_PREFIX = "scenario."
#: experiment settings a study may vary or fix, and the ``System.run`` keyword each one is
EXPERIMENT_KEYS = {"stop": "stop_time", "step": "step", "algorithm": "algorithm"}


@dataclass(frozen=True)
class Scalars(Type):
    """A non-empty array of TOML scalars (numbers, strings, booleans) of one kind."""

    doc: str = field(default="non-empty array of values", kw_only=True)

    def convert(self, value: Any) -> tuple:
        if not isinstance(value, list) or any(isinstance(v, (list, dict)) for v in value):
            raise Bad(f"must be an array of values, got {shown(value)}")
        if not value:
            raise Bad("is empty: give at least one value")
        return tuple(value)


@dataclass(frozen=True)
class Range(Type):
    """``[low, high]`` with low < high (finite numbers)."""

    doc: str = field(default="[low, high], low < high", kw_only=True)

    def convert(self, value: Any) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) != 2 or \
                any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
            raise Bad(f"must be two numbers [low, high], got {shown(value)}")
        lo, hi = value
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise Bad(f"must be finite, got {value!r}")
        if not lo < hi:
            raise Bad(f"= {value!r} is an empty range: low must be below high")
        return float(lo), float(hi)


@dataclass(frozen=True)
class Points(Type):
    """``[[design.points]]``: one table of ``name = value`` per run."""

    doc: str = field(default="array of tables name = value", kw_only=True)

    def convert(self, value: Any) -> tuple:
        if not isinstance(value, list) or not all(isinstance(p, dict) for p in value):
            raise Bad(f"must be an array of tables ([[design.points]]), got {shown(value)}")
        for i, p in enumerate(value):
            for k, v in _flatten(p).items():
                if isinstance(v, (list, dict)):
                    raise Bad(f"#{i + 1} {k} must be a single value, got {shown(v)}")
        return tuple(FrozenDict(_flatten(p)) for p in value)


def _flatten(table: Mapping, prefix: str = "") -> dict[str, Any]:
    """``{plant: {k: 1}}`` (TOML's dotted keys) -> ``{"plant.k": 1}``; quoted "plant.k" stays as it is."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _vary_rules(values: dict, given: frozenset, path: tuple, report: Callable[[tuple, str], None]) -> None:
    where = label(path)
    if "values" in given and "range" in given:
        report(path, f"{where} needs either values = [...] or range = [low, high] (with count for a grid), not both")
    for key in ("count", "scale", "integer"):
        if key in given and "range" not in given:
            report(path + (key,), f"{where}.{key} applies to range = [low, high] only; remove it")
    lo_hi = values.get("range")
    if values.get("scale") == "log" and lo_hi and lo_hi[0] <= 0:
        report(path + ("range",), f"{where}.range = {list(lo_hi)!r} with scale = \"log\" needs low > 0")


STUDY = Section("study", doc="what every run gets", keys=(
    Key("name", String(), None, "a label for the study (printed; `cosim sweep` writes to out/NAME/ by default)",
        default_doc="the study file's name"),
    Key("metrics", StringList(), ("final",), "metric functions (entry-point group cosim.metrics) every run gets; "
        "`cosim sweep --list-metrics` shows the installed ones", default_doc='["final"]'),
    Key("metric_options", Table(), FrozenDict(), "passed to the metric functions (e.g. window = [4.0, 12.0])",
        default_doc="{ }"),
    Key("reuse_fmus", Boolean(), True, "workers keep each FMU extracted and its library loaded across runs "
        "(re-instantiated per run); false: a fresh extraction per run"),
))

def _scenario_rules(values: dict, given: frozenset, path: tuple, report: Callable[[tuple, str], None]) -> None:
    if given and "generator" not in given:
        report(path, '[scenario] needs generator = "NAME" (a scenario generator of the entry-point group '
               'cosim.scenarios, e.g. "cabin"; `cosim sweep --list-metrics` lists them)')


SCENARIO = Section("scenario", doc="a system generated per run by a registered scenario generator",
                   rules=_scenario_rules, keys=(
    Key("generator", String(), None, "a generator of the entry-point group cosim.scenarios (e.g. \"cabin\")"),
    Key("inputs", Table(), FrozenDict(), "its fixed inputs; vary others as scenario.NAME", default_doc="{ }"),
))

SET = Section("set", doc="values every run gets (like --set)", keys=(
    Key('"component.variable"', Type(doc="any value"), None, 'e.g. "plant.bumpstop_free_travel" = 0.036 (quoted) '
        "or plant.bumpstop_free_travel = 0.036; also experiment.stop = T or scenario.NAME = value"),
))

VARY = Section("vary", form="array", rules=_vary_rules, doc="one varied quantity", keys=(
    Key("name", String(doc='"component.variable", "experiment.stop" or "scenario.NAME"'), REQUIRED,
        "a parameter or start value, an experiment setting, or a generator input"),
    Key("values", Scalars(), None, "the values it takes (grid, list), or the choices a sample picks from"),
    Key("range", Range(), None, "the interval a sample (lhs, sobol) draws from, or a grid spans with count"),
    Key("count", Integer(minimum=1), None, "grid with range: this many points from low to high"),
    Key("scale", Choice(SCALES), "linear", "range: uniform in the value or in its logarithm"),
    Key("integer", Boolean(), False, "range: round to whole numbers"),
))

DESIGN = Section("design", doc="how the runs are chosen", keys=(
    Key("type", Choice(DESIGNS), "grid", "grid: every combination; list: the points given; lhs / sobol: a "
        "Latin hypercube / scrambled Sobol sample of runs points"),
    Key("runs", Integer(minimum=1), None, "lhs, sobol: number of runs (sobol: a power of two)"),
    Key("seed", Integer(), 0, "lhs, sobol: the sample's seed (same seed, same runs)"),
    Key("points", Points(), None, "list: [[design.points]] tables of name = value, one per run"),
))

STUDY_FILE = Document("study file", (STUDY, SCENARIO, SET, VARY, DESIGN))


@dataclass(frozen=True)
class Varied:
    name: str
    values: tuple | None = None
    range: tuple[float, float] | None = None
    count: int | None = None
    scale: str = "linear"
    integer: bool = False
    line: str = ""   # "file:line: " for messages about it


@dataclass(frozen=True)
class Study:
    """A parsed study: the fixed settings, the varied quantities and the points (one per run)."""

    name: str
    path: Path | None
    metrics: tuple[str, ...]
    metric_options: Mapping[str, Any]
    reuse_fmus: bool
    generator: str | None
    generator_inputs: Mapping[str, Any]
    fixed: Mapping[str, Any]
    varied: tuple[Varied, ...]
    design: str
    points: tuple[Mapping[str, Any], ...]
    lines: Mapping[str, str] = field(default_factory=FrozenDict)   # name -> "file:line: " prefix

    @property
    def names(self) -> list[str]:
        return list(dict.fromkeys([v.name for v in self.varied] + [k for p in self.points for k in p]))

    def where(self, name: str) -> str:
        return self.lines.get(name, f"{self.path}: " if self.path else "")


def load_study(path: Path | str) -> Study:
    """Read and check a study file; every problem is a ``file:line: message`` in one ValidationError."""
    path = Path(path)
    if not path.is_file():
        raise CosimError(f"study file not found: {path}" if not path.exists() else f"{path} is not a file")
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CosimError(f"{path}: malformed TOML: {exc} (fix the syntax at that line)") from None
    return study_from_data(data, name=str(path), text=text, path=path)


def study_from_data(data: Mapping[str, Any], *, name: str = "study", text: str | None = None,
                    path: Path | None = None) -> Study:
    """A study from parsed TOML (``cosim.sweep`` also takes a dict)."""
    raw_set = data.get("set") if isinstance(data, Mapping) else None
    data = {k: v for k, v in data.items() if k != "set"} if isinstance(data, Mapping) else data
    values = check_file(STUDY_FILE, data, name=name, text=text)
    problems: list[str] = []

    def where(p: tuple) -> str:
        line = locate(text, p)
        return f"{name}:{line}: " if line else f"{name}: "

    fixed = _flatten(raw_set) if isinstance(raw_set, dict) else {}
    if raw_set is not None and not isinstance(raw_set, dict):
        problems.append(f"{where(('set',))}[set] must be a table of name = value, got {shown(raw_set)}")
    varied = tuple(Varied(**{k: v[k] for k in ("name", "values", "range", "count", "scale", "integer")},
                          line=where(("vary", i, "name"))) for i, v in enumerate(values["vary"]))
    lines = {v.name: v.line for v in varied}
    seen: set[str] = set()
    for v in varied:
        if v.name in seen:
            problems.append(f"{v.line}{v.name} is varied twice; give it one [[vary]] table")
        seen.add(v.name)
        if v.name in fixed:
            problems.append(f"{v.line}{v.name} is both varied and fixed in [set]; remove one")
    design = values["design"]
    points: tuple = ()
    try:
        points = tuple(make_points(varied, design, where))
    except ValidationError as exc:
        problems += exc.problems
    if problems:
        raise ValidationError(problems)
    scenario = values["scenario"]
    given_scenario = scenario["generator"] is not None
    return Study(name=values["study"]["name"] or (path.stem if path else "study"), path=path,
                 metrics=tuple(values["study"]["metrics"]), metric_options=values["study"]["metric_options"],
                 reuse_fmus=values["study"]["reuse_fmus"],
                 generator=scenario["generator"] if given_scenario else None,
                 generator_inputs=scenario["inputs"] if given_scenario else FrozenDict(),
                 fixed=FrozenDict(fixed), varied=varied, design=design["type"], points=points,
                 lines=FrozenDict(lines))


# ---------------------------------------------------------------------------------------------
# designs
# ---------------------------------------------------------------------------------------------


def make_points(varied: tuple[Varied, ...], design: Mapping[str, Any],
                where: Callable[[tuple], str]) -> list[dict[str, Any]]:
    """The runs of a design, in a fixed order (grid: the first varied quantity changes slowest)."""
    kind = design["type"]
    problems: list[str] = []
    for key in ("runs", "seed", "points"):
        applies = {"runs": ("lhs", "sobol"), "seed": ("lhs", "sobol"), "points": ("list",)}[key]
        if design.get(key) is not None and key != "seed" and kind not in applies:
            problems.append(f"{where(('design', key))}design.{key} applies to type = "
                            f"{' or '.join(repr(a) for a in applies)} only, not {kind!r}; remove it")
    for v in varied:
        if kind != "list" and v.values is None and v.range is None:
            problems.append(f"{v.line}{v.name} needs values = [...] or range = [low, high] (with count for a grid)")
    if problems:
        raise ValidationError(problems)
    if kind == "grid":
        return _grid(varied, where)
    if kind == "list":
        return _list(varied, design, where)
    return _sample(varied, design, where)


def _grid(varied: tuple[Varied, ...], where: Callable[[tuple], str]) -> list[dict[str, Any]]:
    if not varied:
        raise ValidationError([f"{where(('design', 'type'))}a grid design needs at least one [[vary]] table "
                               "(zero runs)"])
    axes, problems = [], []
    for v in varied:
        if v.values is not None:
            axes.append(list(v.values))
        elif v.count is None:
            problems.append(f"{v.line}{v.name}: a grid over range = [low, high] needs count = N (points from low "
                            "to high), or give values = [...]")
        else:
            axes.append([_from_unit(v, k / (v.count - 1) if v.count > 1 else 0.5) for k in range(v.count)])
    if problems:
        raise ValidationError(problems)
    return [dict(zip([v.name for v in varied], combo, strict=True)) for combo in itertools.product(*axes)]


def _list(varied: tuple[Varied, ...], design: Mapping[str, Any], where: Callable[[tuple], str]) -> list[dict]:
    points = design.get("points")
    if not points:
        raise ValidationError([f"{where(('design', 'type'))}a list design needs [[design.points]] tables, one per "
                               "run (zero runs)"])
    names = [v.name for v in varied]
    problems = []
    for v in varied:
        if v.range is not None:
            problems.append(f"{v.line}{v.name}: range does not apply to a list design (the points give the values)")
    keys = list(points[0])
    for i, p in enumerate(points):
        if names and set(p) != set(names):
            missing, extra = sorted(set(names) - set(p)), sorted(set(p) - set(names))
            problems.append(f"{where(('design', 'points', i))}design.points #{i + 1}: "
                            + "; ".join(([f"missing {', '.join(missing)}"] if missing else [])
                                        + ([f"{', '.join(extra)} not in any [[vary]]"] if extra else [])))
        elif not names and set(p) != set(keys):
            problems.append(f"{where(('design', 'points', i))}design.points #{i + 1} names {sorted(p)}, the first "
                            f"point {sorted(keys)}: every point gives the same names")
        for v in varied:
            if v.values is not None and v.name in p and p[v.name] not in v.values:
                problems.append(f"{where(('design', 'points', i))}design.points #{i + 1}: {v.name} = {p[v.name]!r} "
                                f"is not one of its values {list(v.values)!r}")
    if problems:
        raise ValidationError(problems)
    return [dict(p) for p in points]


def _sample(varied: tuple[Varied, ...], design: Mapping[str, Any], where: Callable[[tuple], str]) -> list[dict]:
    from scipy.stats import qmc

    kind, runs, seed = design["type"], design.get("runs"), design["seed"]
    if runs is None:
        raise ValidationError([f"{where(('design', 'type'))}a {kind} design needs runs = N (the number of runs)"])
    if not varied:
        raise ValidationError([f"{where(('design', 'type'))}a {kind} design needs at least one [[vary]] table"])
    if kind == "sobol" and runs & (runs - 1):
        lower = 1 << (runs.bit_length() - 1)
        raise ValidationError([f"{where(('design', 'runs'))}design.runs = {runs}: a Sobol sample needs a power of "
                               f"two to keep its balance (use {lower} or {lower * 2}), or type = \"lhs\""])
    d = len(varied)
    if kind == "lhs":
        unit = qmc.LatinHypercube(d=d, seed=seed).random(runs)
    else:
        unit = qmc.Sobol(d=d, scramble=True, seed=seed).random_base2(int(math.log2(runs)))
    return [{v.name: _from_unit(v, float(u[j])) for j, v in enumerate(varied)} for u in unit]


def _from_unit(v: Varied, u: float) -> Any:
    """A point of [0, 1] onto the quantity: its range (linear or log, maybe rounded) or one of its values."""
    if v.values is not None:
        return v.values[min(int(u * len(v.values)), len(v.values) - 1)]
    assert v.range is not None
    lo, hi = v.range
    x = math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))) if v.scale == "log" else lo + u * (hi - lo)
    return int(round(x)) if v.integer else float(x)


def main(argv: list[str]) -> int:
    """``python -m cosim.sweep.study --markdown``: the study-file reference of the README."""
    if argv != ["--markdown"]:
        print("usage: python -m cosim.sweep.study --markdown   (the study-file reference of the README)",
              file=sys.stderr)
        return 2
    sys.stdout.write(markdown(STUDY_FILE))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main(sys.argv[1:]))
