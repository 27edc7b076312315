"""The execution plan: everything the stepping loops need, decided once before time zero.

``build_plan(resolved, components)`` turns a resolved system and its created components into a
frozen :class:`StepPlan`: where every output sits on the per-kind signal bus, where every input
takes its value from (bus index, scale, offset), the external input schedule, what each recorded
column is, and the plausibility bounds of every real output. Both stepping loops, the Python loop
(``cosim.master``) and the C loop (``cosim.kernel``), read only this plan and the components'
public interface, so there is one description of what a step does and the loops cannot drift apart.

The bus: one array per kind (``cosim.fmitypes.KINDS``: real, int, uint, bool, string, binary).
Component outputs come first, component by component in declaration order, each component's
outputs of a kind contiguous (the component reads them straight into that slice; an array's
elements consecutive, row-major); then the CSV columns and constants of the external inputs, and
the start values of array inputs that are driven element by element but not completely. Input
value j of a component, of one kind, gets ``bus[sources[j]] * scales[j] + offsets[j]`` (multiplied
and added only where some scale or offset is not the identity, exactly as written). An input's
kind is the kind of the bus its values come from (an Int8 input driven by a UInt64 output reads
the uint bus; the adapter converts, checking the range: ``cosim.fmitypes``).

Names: an array variable ``y`` of shape (3,) has the elements ``y[1]``, ``y[2]``, ``y[3]``
(``m[1,1]``, ``m[1,2]``, ... for 2-D: 1-based, row-major); a whole-array connection is one route
per element.
"""

from __future__ import annotations

import fnmatch
import math
import re
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from .components import KINDS, Component
from .errors import CosimError
from .fmitypes import INTEGER_COLUMNS, column_format
from .fmu import Variable, parse_element
from .system import InputTable, ResolvedSystem, split_name

Route = tuple[str, int, float, float]   # (bus kind, bus index, scale, offset)


def _split(full: str) -> tuple[str, str]:
    parts = split_name(full)
    assert parts is not None, full   # the resolver only hands over component.variable names
    return parts


def _frozen(d: Mapping) -> Mapping:
    return MappingProxyType(dict(d))


@dataclass(frozen=True)
class InputRoute:
    """A component's routed inputs of one kind: value j = bus[sources[j]] * scales[j] + offsets[j].

    ``variables`` holds each input once; its values (all elements of an array) are consecutive."""

    kind: str
    variables: tuple[Variable, ...]
    sources: tuple[int, ...]
    scales: tuple[float, ...]
    offsets: tuple[float, ...]

    @property
    def affine(self) -> bool:
        """True if any input needs the multiply-add (else a plain copy, bit for bit the source)."""
        return any(s != 1.0 for s in self.scales) or any(o != 0.0 for o in self.offsets)


@dataclass(frozen=True)
class ComponentPlan:
    """One component's place in the plan."""

    name: str
    step_multiple: int
    outputs: Mapping[str, tuple[Variable, ...]]   # kind -> its outputs (the FMU's own names), in bus order
    output_start: Mapping[str, int]               # kind -> bus index of the first of them
    inputs: Mapping[str, InputRoute]              # kind -> routed inputs (kinds without inputs absent)
    input_origins: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))   # input -> source

    def output_slice(self, kind: str) -> slice:
        start = self.output_start[kind]
        return slice(start, start + sum(v.size for v in self.outputs[kind]))


@dataclass(frozen=True)
class CsvFeed:
    """A CSV table whose ``columns`` are written to ``bus_index`` (of bus ``kind``) at every step.

    Real columns are interpolated as the table says; every other kind is held (last row with
    time <= t). A table driving inputs of several kinds is one feed per kind."""

    table: InputTable
    columns: tuple[str, ...]
    bus_index: tuple[int, ...]
    kind: str = "real"
    types: tuple[str, ...] = ()    # the FMI type of the input each column drives (how its text is read)


@dataclass(frozen=True)
class ConstantFeed:
    value: object      # float, int, bool, str (String, Binary as hex)
    kind: str
    bus_index: int


@dataclass(frozen=True)
class ExternalSchedule:
    """External inputs: applied at t_n for the step from t_n (cosim.inputs samples the tables)."""

    csv: tuple[CsvFeed, ...]
    constants: tuple[ConstantFeed, ...]


@dataclass(frozen=True)
class RecordSource:
    """Where recorded column ``column`` of a row (0 is time) comes from.

    ``source``: ``"bus"`` reads ``bus[kind][index]``; ``"once"`` is read from the component after
    initialization (an undriven input or a parameter cannot change); ``"read"`` asks the component
    for ``variable`` at every row. With ``affine`` the value is ``x * scale + offset``.
    """

    column: int
    source: str
    kind: str = "real"
    index: int = -1
    component: str = ""
    variable: str = ""
    scale: float = 1.0
    offset: float = 0.0
    affine: bool = False
    element: int = -1          # "once" / "read" of an array: the element's row-major position
    format: str = "real"       # how the value is stored in the row (cosim.fmitypes column formats)


@dataclass(frozen=True)
class BoundInfo:
    """One side of a guard, as the user wrote it (display name and units) for the error message."""

    name: str          # component.variable as the user knows it (an interface name if mapped)
    limit: float       # in the user's units
    scale: float       # user value = scale * FMU value + offset
    offset: float
    source: str        # "FMI min", "FMI max", or what the resolver says (e.g. "interface range")
    side: str          # "below" or "above"

    def message(self, fmu_value: float) -> str:
        value = self.scale * fmu_value + self.offset
        shown, limit = f"{value:.6g}", f"{self.limit:.6g}"
        if shown == limit:   # just past the limit: show every digit rather than "1 above its limit 1"
            shown = repr(value)
        return f"implausible: {self.name} = {shown} {self.side} its limit {limit} ({self.source})"


@dataclass(frozen=True)
class OutputBounds:
    """Run-time guards over the component outputs of the real bus (FMU units; -inf/+inf: none)."""

    lower: np.ndarray
    upper: np.ndarray
    lower_info: tuple[BoundInfo | None, ...]
    upper_info: tuple[BoundInfo | None, ...]

    @property
    def active(self) -> np.ndarray:
        """Bus indices with at least one finite bound (the only ones a loop needs to compare)."""
        return np.flatnonzero(np.isfinite(self.lower) | np.isfinite(self.upper))

    def violation(self, values: np.ndarray) -> tuple[int, str] | None:
        """(bus index, message) of the first output outside its bounds, or None (NaN is not this check's)."""
        bad = np.flatnonzero((values < self.lower) | (values > self.upper))
        if not bad.size:
            return None
        i = int(bad[0])
        x = float(values[i])
        info = self.lower_info[i] if x < self.lower[i] else self.upper_info[i]
        assert info is not None
        return i, info.message(x)


@dataclass(frozen=True)
class StepPlan:
    """Everything both stepping loops do, as data (see the module docstring)."""

    start: float
    step: float
    n_steps: int
    algorithm: str                               # "gauss-seidel" | "jacobi"
    components: tuple[ComponentPlan, ...]        # declaration order
    order: tuple[int, ...]                       # stepping order, indices into ``components``
    bus_size: Mapping[str, int]                  # kind -> entries
    n_real_outputs: int                          # the first n entries of the real bus are component outputs
    real_output_names: tuple[str, ...]           # "component.variable" of each of them
    external: ExternalSchedule
    columns: tuple[str, ...]                     # recorded columns, "time" first
    integer_columns: frozenset[int]              # indices into ``columns`` of integer/boolean columns
    record_every: int                            # a row every this many base steps
    record: tuple[RecordSource, ...]             # one per column after "time"
    bounds: OutputBounds
    column_formats: tuple[str, ...] = ()         # per column (time first): cosim.fmitypes column formats
    #: the plan holds start values (undriven elements of arrays driven element by element): it is not
    #: the plan of a run of the same system with other start values (``cosim.api.RunCache``)
    start_dependent: bool = False

    @property
    def jacobi(self) -> bool:
        return self.algorithm == "jacobi"

    @property
    def multirate(self) -> bool:
        return any(c.step_multiple != 1 for c in self.components)

    def time(self, n: int) -> float:
        """t_n = start + n * step (integer counting, never accumulated)."""
        return self.start + n * self.step

    def due(self, n: int) -> tuple[int, ...]:
        """The components stepping from t_n, in stepping order."""
        return tuple(i for i in self.order if n % self.components[i].step_multiple == 0)

    def output_name(self, index: int) -> str:
        return self.real_output_names[index] if index < len(self.real_output_names) else f"bus[{index}]"


# ---------------------------------------------------------------------------------------------
# building the plan
# ---------------------------------------------------------------------------------------------

def build_plan(resolved: ResolvedSystem, components: Mapping[str, Component]) -> StepPlan:
    """The plan for ``resolved`` with its ``components`` (created; their variables are known)."""
    spec = resolved.spec
    exp = spec.experiment
    names = list(spec.components)
    outputs, starts, slots, bus_size = _output_layout(names, components)
    n_real = bus_size["real"]
    routes: dict[str, Route] = {}
    origins: dict[str, str] = {}
    for c in resolved.connections:
        for src, dst in _element_pairs(resolved, c.source, c.target):
            kind, index = slots[src]
            routes[dst] = (kind, index, c.scale, c.offset)
            origins[dst] = src
    external, start_dependent = _external_schedule(resolved, routes, origins, bus_size, components)
    plans = tuple(_component_plan(name, resolved, components[name], outputs[name], starts[name], routes, origins)
                  for name in names)
    columns, formats = _record_columns(resolved, slots)
    record = tuple(_record_source(i + 1, full, formats[i + 1], resolved, slots, routes)
                   for i, full in enumerate(columns[1:]))
    record_every = 1 if spec.outputs.interval is None else max(1, int(round(spec.outputs.interval / exp.step)))
    real_names = [""] * n_real
    for full, (kind, i) in slots.items():
        if kind == "real":
            real_names[i] = full
    integer_columns = frozenset(i for i, f in enumerate(formats) if f in INTEGER_COLUMNS)
    return StepPlan(
        start=exp.start, step=exp.step, n_steps=exp.n_steps, algorithm=exp.algorithm,
        components=plans, order=tuple(names.index(n) for n in resolved.order),
        bus_size=_frozen(bus_size), n_real_outputs=n_real, real_output_names=tuple(real_names),
        external=external, columns=columns, integer_columns=integer_columns, record_every=record_every,
        record=record, bounds=_output_bounds(resolved, plans, slots, n_real), column_formats=formats,
        start_dependent=start_dependent)


def _output_layout(names: list[str], components: Mapping[str, Component]) -> tuple[
        dict[str, dict[str, list[Variable]]], dict[str, dict[str, int]], dict[str, tuple[str, int]], dict[str, int]]:
    """Component outputs on the bus: outputs and first bus index per component and kind, full name of
    every value (scalars and array elements) -> (kind, index), bus sizes."""
    bus_size = {k: 0 for k in KINDS}
    outputs: dict[str, dict[str, list[Variable]]] = {}
    starts: dict[str, dict[str, int]] = {}
    slots: dict[str, tuple[str, int]] = {}
    for name in names:
        per_kind: dict[str, list[Variable]] = {k: [] for k in KINDS}
        starts[name] = dict(bus_size)
        for var in components[name].variables.values():   # the FMU's own names, no aliases
            if var.causality == "output" and var.kind in KINDS:
                for j, element in enumerate(var.element_names()):
                    slots[f"{name}.{element}"] = (var.kind, bus_size[var.kind] + j)
                bus_size[var.kind] += var.size
                per_kind[var.kind].append(var)
        outputs[name] = per_kind
    return outputs, starts, slots, bus_size


def _variable(resolved: ResolvedSystem, full: str) -> tuple[Variable, int]:
    """The variable a value's name belongs to and the value's row-major position in it (-1: a scalar)."""
    comp, name = _split(full)
    found = resolved.variables[comp].get(name)
    if found is not None:
        return found, -1
    base, index = parse_element(name)
    var = resolved.variables[comp][base]
    position = var.element_offset(index) if index is not None else None
    assert position is not None, full   # validated
    return var, position


def _values_of(comp: str, var: Variable) -> list[str]:
    return [f"{comp}.{e}" for e in var.element_names()]


def _element_pairs(resolved: ResolvedSystem, source: str, target: str) -> list[tuple[str, str]]:
    """(source value, target value) of a connection: one per element for whole arrays (same shape)."""
    (sc, _), (tc, _) = _split(source), _split(target)
    var, position = _variable(resolved, source)
    if position < 0 and var.is_array:
        tvar, _ = _variable(resolved, target)
        return list(zip(_values_of(sc, var), _values_of(tc, tvar), strict=True))
    return [(source, target)]


def _external_schedule(resolved: ResolvedSystem, routes: dict[str, Route], origins: dict[str, str],
                       bus_size: dict[str, int], components: Mapping[str, Component]) -> tuple[ExternalSchedule, bool]:
    """CSV columns and constants get bus entries after the component outputs; route them to their inputs.

    Then the undriven elements of array inputs that are driven element by element hold their start
    values (constants): the adapter sets whole arrays. Also returns whether there are such constants."""
    targets = resolved.input_targets   # mapped (interface) input -> (real input, scale, offset)

    def route(target: str, kind: str, origin: str) -> int:
        real, s, o = targets.get(target, (target, 1.0, 0.0))
        index = bus_size[kind]
        bus_size[kind] += 1
        routes[real] = (kind, index, s, o)
        origins[real] = origin
        return index

    csv: list[CsvFeed] = []
    constants: list[ConstantFeed] = []
    for table in resolved.spec.inputs:
        if table.file is not None:
            by_kind: dict[str, list[tuple[str, int, str]]] = {}
            for col in table.mapping:
                var = _target_variable(resolved, table.mapping[col])
                by_kind.setdefault(var.kind, []).append(
                    (col, route(table.mapping[col], var.kind, f"{table.label} column {col!r}"), var.type))
            for kind, feeds in by_kind.items():
                cols, idx, types = (tuple(x) for x in zip(*feeds, strict=True))
                csv.append(CsvFeed(table, cols, idx, kind, types))
        elif table.target is not None:
            var = _target_variable(resolved, table.target)
            value = float(table.constant or 0.0) if var.kind == "real" else table.constant
            constants.append(ConstantFeed(value, var.kind, route(table.target, var.kind, f"{table.label} constant")))
    partial = _partial_arrays(resolved, routes, bus_size, components)
    return ExternalSchedule(tuple(csv), tuple(constants + partial)), bool(partial)


def _target_variable(resolved: ResolvedSystem, target: str) -> Variable:
    real, _, _ = resolved.input_targets.get(target, (target, 1.0, 0.0))
    return _variable(resolved, real)[0]


def _partial_arrays(resolved: ResolvedSystem, routes: dict[str, Route], bus_size: dict[str, int],
                    components: Mapping[str, Component]) -> list[ConstantFeed]:
    """Constants for the undriven elements of array inputs driven element by element (their start values)."""
    feeds = []
    for name, comp in components.items():
        for var in comp.variables.values():
            if var.causality != "input" or not var.is_array:
                continue
            values = _values_of(name, var)
            driven = [routes[v][0] for v in values if v in routes]
            if not driven or len(driven) == len(values):
                continue
            if len(set(driven)) > 1:
                raise CosimError(f"input {name}.{var.name}: its elements are driven by values of different kinds "
                                 f"({', '.join(sorted(set(driven)))}); drive them all from one kind of output")
            given = resolved.start_values.get(name, {}).get(var.name, var.start)
            start = [x for x in _flat(given)] if isinstance(given, (list, tuple)) else [given] * var.size
            for j, v in enumerate(values):
                if v not in routes:
                    kind = driven[0]
                    routes[v] = (kind, bus_size[kind], 1.0, 0.0)
                    feeds.append(ConstantFeed(_start_of(start, j, kind), kind, bus_size[kind]))
                    bus_size[kind] += 1
    return feeds


def _flat(value: object) -> list:
    """A (nested, row-major) start value as a flat list."""
    if isinstance(value, (list, tuple)):
        return [x for v in value for x in _flat(v)]
    return [value]


def _start_of(start: list, j: int, kind: str) -> object:
    value = start[j] if j < len(start) and start[j] is not None else None
    if value is None:
        return "" if kind == "string" else b"" if kind == "binary" else 0.0 if kind == "real" else 0
    return float(value) if kind == "real" else value


def _component_plan(name: str, resolved: ResolvedSystem, component: Component,
                    outputs: dict[str, list[Variable]], start: dict[str, int], routes: dict[str, Route],
                    origins: dict[str, str]) -> ComponentPlan:
    """The component's inputs per kind: each input variable once, its values in order (arrays: all elements)."""
    per_var: dict[str, dict[int, tuple[str, int, float, float]]] = {}
    for target, (kind, i, s, o) in routes.items():   # connections first, then external inputs
        tc, tv = _split(target)
        if tc == name:
            var, position = _variable(resolved, target)
            per_var.setdefault(var.name, {})[max(position, 0)] = (kind, i, s, o)
    rows: dict[str, list[tuple[Variable, int, float, float]]] = {k: [] for k in KINDS}
    for var_name, values in per_var.items():
        var = component.variables[var_name]
        kinds = {k for k, _, _, _ in values.values()}
        if len(kinds) != 1 or len(values) != var.size:
            raise CosimError(f"input {name}.{var_name}: {len(values)} of its {var.size} values are routed, from "
                             f"{', '.join(sorted(kinds))} (internal error: an incomplete plan)")
        for position in range(var.size):
            kind, i, s, o = values[position]
            rows[kind].append((var, i, s, o))
    inputs = {}
    for kind, r in rows.items():
        if r:
            variables = tuple(dict.fromkeys(v for v, _, _, _ in r))   # each once, in order
            inputs[kind] = InputRoute(kind, variables, *(tuple(col) for col in list(zip(*r, strict=True))[1:]))
    own = {t.split(".", 1)[1]: src for t, src in origins.items() if _split(t)[0] == name}
    return ComponentPlan(name=name, step_multiple=resolved.spec.components[name].step_multiple,
                         outputs=_frozen({k: tuple(v) for k, v in outputs.items()}),
                         output_start=_frozen(start), inputs=_frozen(inputs), input_origins=_frozen(own))


def _record_columns(resolved: ResolvedSystem, slots: dict[str, tuple[str, int]]):
    """Columns to record: globs match outputs and inputs (an array by its name, ``*.y``, or element by
    element, ``*.y[1]``); exact names may name any variable (a whole array: all its elements). Returns
    the columns and their formats."""
    spec = resolved.spec
    variables = resolved.variables
    candidates = [(f"{name}.{e}", f"{name}.{var.name}") for name in spec.components for var in variables[name].values()
                  if var.causality in ("output", "input") and var.kind in KINDS for e in var.element_names()]
    columns: list[str] = []
    for pattern in spec.outputs.variables or ["*"]:
        if pattern == "*":
            matched = [c for c, _ in candidates if c in slots]
        elif any(ch in pattern for ch in "*?[") and not _is_element(resolved, pattern):
            match = re.compile(fnmatch.translate(pattern)).match   # one compiled glob for every candidate
            matched = [c for c, whole in candidates if match(c) or match(whole)]
        else:
            var, position = _variable(resolved, pattern)
            matched = _values_of(_split(pattern)[0], var) if position < 0 and var.is_array else [pattern]
        columns += [m for m in matched if m not in columns]
    formats = ("real", *(column_format(_variable(resolved, c)[0].type) for c in columns))
    return ("time", *columns), formats


def _is_element(resolved: ResolvedSystem, pattern: str) -> bool:
    """True if ``pattern`` names one value exactly (``c.y[2]``; brackets there are not a glob)."""
    parts = split_name(pattern)
    if parts is None or parts[0] not in resolved.variables:
        return False
    comp, name = parts
    if name in resolved.variables[comp]:
        return True
    base, index = parse_element(name)
    var = resolved.variables[comp].get(base)
    return var is not None and index is not None and var.element_offset(index) is not None


def _record_source(column: int, full: str, fmt: str, resolved: ResolvedSystem, slots: dict[str, tuple[str, int]],
                   routes: dict[str, Route]) -> RecordSource:
    """Outputs from the bus; inputs as their source's value now; mapped names in interface units."""
    comp, var_name = _split(full)
    var, position = _variable(resolved, full)
    scale, offset, affine = 1.0, 0.0, False
    alias = resolved.aliases.get(comp, {}).get(var_name)
    if alias is not None:   # a mapped (interface) name: recorded in interface units
        real = f"{comp}.{alias.target.name}"
        if real in slots:
            return RecordSource(column, "bus", *slots[real], scale=alias.scale, offset=alias.offset, affine=True,
                                format=fmt)
        if real in routes:
            kind, i, s, o = routes[real]   # the FMU gets s*bus+o; its interface value is scale*that+offset
            return RecordSource(column, "bus", kind, i, scale=alias.scale * s, offset=alias.scale * o + alias.offset,
                                affine=True, format=fmt)
        scale, offset, affine = alias.scale, alias.offset, True   # read below, then converted
        var_name = alias.target.name
        full = real
    if full in slots:
        return RecordSource(column, "bus", *slots[full], format=fmt)
    if full in routes and var.causality == "input":
        kind, i, s, o = routes[full]   # an input is recorded as the value it has at the row's time
        return RecordSource(column, "bus", kind, i, scale=s, offset=o, affine=kind == "real", format=fmt)
    # an undriven input or a parameter cannot change during the run: read it once
    once = var.causality in ("input", "parameter", "structuralParameter")
    return RecordSource(column, "once" if once else "read", var.kind, component=comp,
                        variable=var_name if position < 0 else var.name, scale=scale, offset=offset, affine=affine,
                        element=position, format=fmt)


def _output_bounds(resolved: ResolvedSystem, plans: tuple[ComponentPlan, ...], slots: dict[str, tuple[str, int]],
                   n_real: int) -> OutputBounds:
    """FMI-declared min/max of every real output, tightened by ``resolved.output_bounds``.

    ``resolved.output_bounds`` (optional): ``{"comp.var": (lo, hi, "source")}`` in the units of the
    name given (an interface name converts through its mapping; None or +-inf: no bound on that
    side); components named in ``resolved.unguarded`` (optional) are not checked at all.
    """
    lower, upper = np.full(n_real, -math.inf), np.full(n_real, math.inf)
    info: dict[bool, list[BoundInfo | None]] = {True: [None] * n_real, False: [None] * n_real}

    def tighten(i: int, is_lower: bool, x: float, why: BoundInfo) -> None:
        arr = lower if is_lower else upper
        if (x > arr[i]) if is_lower else (x < arr[i]):
            arr[i] = x
            info[is_lower][i] = why

    unguarded = set(getattr(resolved, "unguarded", ()) or ())
    for cp in plans:
        if cp.name in unguarded:
            continue
        j = cp.output_start["real"]
        for var in cp.outputs["real"]:
            for element in var.element_names():
                name = f"{cp.name}.{element}"
                if var.min is not None and math.isfinite(var.min):
                    tighten(j, True, var.min, BoundInfo(name, var.min, 1.0, 0.0, "FMI min", "below"))
                if var.max is not None and math.isfinite(var.max):
                    tighten(j, False, var.max, BoundInfo(name, var.max, 1.0, 0.0, "FMI max", "above"))
                j += 1
    for full, (lo, hi, source) in (getattr(resolved, "output_bounds", None) or {}).items():
        parts = split_name(full)
        if parts is None or parts[0] in unguarded:
            continue
        real, s, o = resolved.real_name(full)
        if slots.get(real, ("", 0))[0] != "real" or slots[real][1] >= n_real:
            raise CosimError(f"output bounds for {full!r}: not a real output of its component")
        for limit, side in ((lo, "below"), (hi, "above")):
            if limit is None or not math.isfinite(limit) or s == 0.0:
                continue
            # user value = s * x + o; a lower user limit bounds x from below when s > 0, from above when s < 0
            tighten(slots[real][1], (side == "below") == (s > 0), (limit - o) / s,
                    BoundInfo(full, float(limit), s, o, source, side))
    lower.setflags(write=False)
    upper.setflags(write=False)
    return OutputBounds(lower, upper, tuple(info[True]), tuple(info[False]))
