"""The execution plan: everything the stepping loops need, decided once before time zero.

``build_plan(resolved, components)`` turns a resolved system and its created components into a
frozen :class:`StepPlan`: where every output sits on the per-kind signal bus, where every input
takes its value from (bus index, scale, offset), the external input schedule, what each recorded
column is, and the plausibility bounds of every real output. Both stepping loops, the Python loop
(``cosim.master``) and the C loop (``cosim.kernel``), read only this plan and the components'
public interface, so there is one description of what a step does and the loops cannot drift apart.

The bus: one array per transfer kind (``real``, ``int``, ``bool``). Component outputs come first,
component by component in declaration order, each component's outputs of a kind contiguous (the
component reads them straight into that slice); then the CSV columns and constants of the external
inputs. Input j of a component, of one kind, gets ``bus[sources[j]] * scales[j] + offsets[j]``
(multiplied and added only where some scale or offset is not the identity, exactly as written).
"""

from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import numpy as np

from .components import KINDS, Component
from .errors import CosimError
from .fmu import Variable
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
    """A component's routed inputs of one kind: value j = bus[sources[j]] * scales[j] + offsets[j]."""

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

    def output_slice(self, kind: str) -> slice:
        start = self.output_start[kind]
        return slice(start, start + len(self.outputs[kind]))


@dataclass(frozen=True)
class CsvFeed:
    """A CSV table whose ``columns`` are written to ``bus_index`` (real bus) at every step."""

    table: InputTable
    columns: tuple[str, ...]
    bus_index: tuple[int, ...]


@dataclass(frozen=True)
class ConstantFeed:
    value: float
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
    routes = {c.target: (*slots[c.source], c.scale, c.offset) for c in resolved.connections}
    external = _external_schedule(resolved, routes, bus_size)
    plans = tuple(_component_plan(name, resolved, outputs[name], starts[name], routes) for name in names)
    columns, integer_columns = _record_columns(resolved, slots)
    record = tuple(_record_source(i + 1, full, resolved, slots, routes) for i, full in enumerate(columns[1:]))
    record_every = 1 if spec.outputs.interval is None else max(1, int(round(spec.outputs.interval / exp.step)))
    real_names = [""] * n_real
    for full, (kind, i) in slots.items():
        if kind == "real":
            real_names[i] = full
    return StepPlan(
        start=exp.start, step=exp.step, n_steps=exp.n_steps, algorithm=exp.algorithm,
        components=plans, order=tuple(names.index(n) for n in resolved.order),
        bus_size=_frozen(bus_size), n_real_outputs=n_real, real_output_names=tuple(real_names),
        external=external, columns=columns, integer_columns=integer_columns, record_every=record_every,
        record=record, bounds=_output_bounds(resolved, plans, slots, n_real))


def _output_layout(names: list[str], components: Mapping[str, Component]):
    """Component outputs on the bus: outputs and first bus index per component and kind, full name ->
    (kind, index), bus sizes."""
    bus_size = {k: 0 for k in KINDS}
    outputs: dict[str, dict[str, list[Variable]]] = {}
    starts: dict[str, dict[str, int]] = {}
    slots: dict[str, tuple[str, int]] = {}
    for name in names:
        per_kind: dict[str, list[Variable]] = {k: [] for k in KINDS}
        starts[name] = dict(bus_size)
        for var in components[name].variables.values():   # the FMU's own names, no aliases
            if var.causality == "output" and var.kind in KINDS:
                slots[f"{name}.{var.name}"] = (var.kind, bus_size[var.kind] + len(per_kind[var.kind]))
                per_kind[var.kind].append(var)
        for k in KINDS:
            bus_size[k] += len(per_kind[k])
        outputs[name] = per_kind
    return outputs, starts, slots, bus_size


def _external_schedule(resolved: ResolvedSystem, routes: dict[str, Route], bus_size: dict[str, int]):
    """CSV columns and constants get bus entries after the component outputs; route them to their inputs."""
    targets = resolved.input_targets   # mapped (interface) input -> (real input, scale, offset)

    def route(target: str, kind: str, index: int) -> None:
        real, s, o = targets.get(target, (target, 1.0, 0.0))
        routes[real] = (kind, index, s, o)

    csv: list[CsvFeed] = []
    constants: list[ConstantFeed] = []
    for table in resolved.spec.inputs:
        if table.file is not None:
            cols = tuple(table.mapping)
            first = bus_size["real"]
            bus_size["real"] += len(cols)
            for j, col in enumerate(cols):
                route(table.mapping[col], "real", first + j)
            csv.append(CsvFeed(table, cols, tuple(range(first, first + len(cols)))))
        elif table.target is not None:
            tc, tv = _split(table.target)
            kind = resolved.variables[tc][tv].kind
            i = bus_size[kind]
            bus_size[kind] += 1
            route(table.target, kind, i)
            constants.append(ConstantFeed(float(table.constant or 0.0), kind, i))
    return ExternalSchedule(tuple(csv), tuple(constants))


def _component_plan(name: str, resolved: ResolvedSystem, outputs: dict[str, list[Variable]],
                    start: dict[str, int], routes: dict[str, Route]) -> ComponentPlan:
    rows: dict[str, list[tuple[Variable, int, float, float]]] = {k: [] for k in KINDS}
    for target, (kind, i, s, o) in routes.items():   # connections first, then external inputs
        tc, tv = _split(target)
        if tc == name:
            rows[kind].append((resolved.variables[name][tv], i, s, o))
    inputs = {k: InputRoute(k, *(tuple(col) for col in zip(*r, strict=True))) for k, r in rows.items() if r}
    return ComponentPlan(name=name, step_multiple=resolved.spec.components[name].step_multiple,
                         outputs=_frozen({k: tuple(v) for k, v in outputs.items()}),
                         output_start=_frozen(start), inputs=_frozen(inputs))


def _record_columns(resolved: ResolvedSystem, slots: dict[str, tuple[str, int]]):
    """Columns to record: globs match outputs and inputs; exact names may name any variable."""
    spec = resolved.spec
    variables = resolved.variables
    candidates = [f"{name}.{var.name}" for name in spec.components for var in variables[name].values()
                  if var.causality in ("output", "input") and var.kind in KINDS]
    columns: list[str] = []
    for pattern in spec.outputs.variables or ["*"]:
        if pattern == "*":
            matched = [c for c in candidates if c in slots]
        elif any(ch in pattern for ch in "*?["):
            matched = [c for c in candidates if fnmatch.fnmatchcase(c, pattern)]
        else:
            matched = [pattern]
        columns += [m for m in matched if m not in columns]
    integer = frozenset(i + 1 for i, full in enumerate(columns)
                        if variables[_split(full)[0]][_split(full)[1]].kind in ("int", "bool"))
    return ("time", *columns), integer


def _record_source(column: int, full: str, resolved: ResolvedSystem, slots: dict[str, tuple[str, int]],
                   routes: dict[str, Route]) -> RecordSource:
    """Outputs from the bus; inputs as their source's value now; mapped names in interface units."""
    comp, var_name = _split(full)
    var = resolved.variables[comp][var_name]
    scale, offset, affine = 1.0, 0.0, False
    alias = resolved.aliases.get(comp, {}).get(var_name)
    if alias is not None:   # a mapped (interface) name: recorded in interface units
        real = f"{comp}.{alias.target.name}"
        if real in slots:
            return RecordSource(column, "bus", *slots[real], scale=alias.scale, offset=alias.offset, affine=True)
        if real in routes:
            kind, i, s, o = routes[real]   # the FMU gets s*bus+o; its interface value is scale*that+offset
            return RecordSource(column, "bus", kind, i, scale=alias.scale * s, offset=alias.scale * o + alias.offset,
                                affine=True)
        scale, offset, affine = alias.scale, alias.offset, True   # read below, then converted
        var_name = alias.target.name
        full = real
    if full in slots:
        return RecordSource(column, "bus", *slots[full])
    if full in routes and var.causality == "input":
        kind, i, s, o = routes[full]   # an input is recorded as the value it has at the row's time
        return RecordSource(column, "bus", kind, i, scale=s, offset=o, affine=True)
    # an undriven input or a parameter cannot change during the run: read it once
    once = var.causality in ("input", "parameter") and var.kind != "string"
    return RecordSource(column, "once" if once else "read", var.kind, component=comp, variable=var_name,
                        scale=scale, offset=offset, affine=affine)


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
        for j, var in enumerate(cp.outputs["real"]):
            name = f"{cp.name}.{var.name}"
            if var.min is not None and math.isfinite(var.min):
                tighten(cp.output_start["real"] + j, True, var.min, BoundInfo(name, var.min, 1.0, 0.0, "FMI min", "below"))
            if var.max is not None and math.isfinite(var.max):
                tighten(cp.output_start["real"] + j, False, var.max, BoundInfo(name, var.max, 1.0, 0.0, "FMI max", "above"))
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
