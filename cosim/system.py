"""The system description: TOML (or Python) in, immutable data out, every problem reported at once.

Loading is separate from running: ``load_system_spec`` parses and checks the file against the
schema table (``cosim.schema``: every key, type and default), ``validate`` opens the FMUs and
checks names, causalities, types and steps; the master only runs data that passed both. Specs
are frozen: an override (``--set``, ``--step``, ``System.set``) makes a new spec
(``spec.replace(...)``, ``with_experiment``, ``with_component``, ``with_outputs``), so a spec
never changes under a run that uses it.
"""

from __future__ import annotations

import difflib
import fnmatch
import math
import re
import tomllib
import warnings
from dataclasses import dataclass, field, fields, replace
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Mapping, Sequence, cast

from .components import Component
from .errors import CosimError, CosimWarning, ValidationError
from .fmitypes import KINDS, TYPES, convert_problem, kind_of, value_problem
from .fmu import FmuInfo, Variable, check_binary, load_fmu_info, parse_element, size_holders, sized
from .schema import (ALGORITHMS, COMPONENT, CONNECTION, EXPERIMENT, INPUT, INTERPOLATIONS, MAX_STEPS, OUTPUT,
                     SYSTEM_FILE, Bad, FrozenDict, Section, check_file, freeze)

__all__ = ["ALGORITHMS", "INTERPOLATIONS", "BUILTIN_PREFIX", "MAX_STEPS", "Experiment", "ComponentSpec",
           "Connection", "InputTable", "Outputs", "SystemSpec", "ResolvedSystem", "parse_system",
           "load_system_spec", "validate", "derive_order", "split_name", "builtin_names", "resolve_builtin"]

BUILTIN_PREFIX = "builtin:"


def _freeze(obj: Any, *names: str) -> None:
    """Collections given to a frozen spec become read-only (lists -> tuples, dicts -> FrozenDict)."""
    for name in names:
        object.__setattr__(obj, name, freeze(getattr(obj, name)))


@dataclass(frozen=True)
class Experiment:
    start: float = 0.0
    stop: float = 1.0
    step: float = 1e-3                       # NaN: not given (an SSP file carries none)
    algorithm: str = "gauss-seidel"
    order: Sequence[str] | None = None       # a tuple
    max_steps: int = MAX_STEPS
    extras: Mapping[str, Any] = field(default_factory=FrozenDict)   # schema keys without a field

    def __post_init__(self) -> None:
        _freeze(self, "order", "extras")

    @property
    def n_steps(self) -> int:
        """Number of base steps; t_n = start + n*step (integer counting, never t += h)."""
        return int(round((self.stop - self.start) / self.step))


@dataclass(frozen=True)
class ComponentSpec:
    name: str
    fmu: str | None = None                 # as written in the file
    fmi_version: str | None = None         # selects the variant of a builtin FMU
    parameters: Mapping[str, Any] = field(default_factory=FrozenDict)
    start: Mapping[str, Any] = field(default_factory=FrozenDict)
    step_multiple: int = 1
    isolate: bool = False
    logging: bool | str = True             # True | False | "all" (cosim.schema LOGGING)
    interface: str | None = None           # "cs" | "me"; None: co-simulation if the FMU has it (cosim.me)
    solver: str | None = None              # Model Exchange: "rk4" (default) or "cvode"
    solver_step: float | None = None       # rk4 substep [s]; None: communication step / 10
    tolerance: float | None = None         # cvode relative tolerance; None: 1e-6
    timeout: float | None = None           # isolate = true: watchdog per call [s]; None: 60 (cosim.isolation)
    mapping: str | Mapping | None = None   # interface names -> this FMU's names (cosim.mapping)
    guards: bool = True                    # false: no run-time bounds (FMI min/max, interface ranges) here
    instance: Component | None = None      # a ready component (Python API, tests)
    base_dir: Path = field(default_factory=Path.cwd)
    extras: Mapping[str, Any] = field(default_factory=FrozenDict)

    def __post_init__(self) -> None:
        _freeze(self, "parameters", "start", "mapping", "extras")

    def resolve_path(self) -> Path:
        """The FMU file: a path relative to the system file, or a builtin from an installed plugin."""
        if self.fmu is None:
            raise CosimError(f"component {self.name!r} has no 'fmu' (give a path to an .fmu file)")
        if self.fmu.startswith(BUILTIN_PREFIX):
            return resolve_builtin(self.fmu[len(BUILTIN_PREFIX):], self.fmi_version or "2.0")
        p = Path(self.fmu).expanduser()
        return p if p.is_absolute() else (self.base_dir / p)


@dataclass(frozen=True)
class Connection:
    source: str
    target: str
    scale: float = 1.0
    offset: float = 0.0
    extras: Mapping[str, Any] = field(default_factory=FrozenDict)

    def __post_init__(self) -> None:
        _freeze(self, "extras")

    @property
    def is_affine(self) -> bool:
        return self.scale != 1.0 or self.offset != 0.0


@dataclass(frozen=True)
class InputTable:
    """Either a CSV file with columns mapped onto inputs, or one constant driving one input."""

    file: Path | None = None
    mapping: Mapping[str, str] = field(default_factory=FrozenDict)   # csv column -> component.variable
    time_column: str = "time"
    interpolation: str = "linear"
    constant: float | int | bool | str | None = None   # of the input's type (cosim.fmitypes.value_problem)
    target: str | None = None
    label: str = "inputs"
    extras: Mapping[str, Any] = field(default_factory=FrozenDict)

    def __post_init__(self) -> None:
        _freeze(self, "mapping", "extras")


@dataclass(frozen=True)
class Outputs:
    variables: Sequence[str] = ("*",)        # a tuple
    interval: float | None = None            # None: every base step
    format: str = "csv"                      # result file format, one of cosim.results.FORMATS
    extras: Mapping[str, Any] = field(default_factory=FrozenDict)

    def __post_init__(self) -> None:
        _freeze(self, "variables", "extras")


@dataclass(frozen=True)
class SystemSpec:
    experiment: Experiment
    components: Mapping[str, ComponentSpec]
    connections: Sequence[Connection] = ()
    inputs: Sequence[InputTable] = ()
    outputs: Outputs = field(default_factory=Outputs)
    path: Path | None = None
    source_text: str | None = None
    extra_problems: Sequence[str] = ()      # found before validation (e.g. --set)
    #: experiment keys given by an override, and how messages call them: {"step": "--step"}
    origins: Mapping[str, str] = field(default_factory=FrozenDict)

    def __post_init__(self) -> None:
        _freeze(self, "components", "connections", "inputs", "extra_problems", "origins")

    def where(self, needle: str) -> str:
        """' (line N)' of the first line in the system file mentioning ``needle``, for messages."""
        if not self.source_text:
            return ""
        for i, line in enumerate(self.source_text.splitlines(), start=1):
            if needle in line:
                return f" (line {i})"
        return ""

    # -- new specs from this one (specs are immutable) --------------------------------------------
    def replace(self, **changes: Any) -> "SystemSpec":
        return replace(self, **changes)

    def with_experiment(self, **changes: Any) -> "SystemSpec":
        return replace(self, experiment=replace(self.experiment, **changes))

    def with_outputs(self, **changes: Any) -> "SystemSpec":
        return replace(self, outputs=replace(self.outputs, **changes))

    def with_component(self, name: str, **changes: Any) -> "SystemSpec":
        """A spec with component ``name`` changed (``ComponentSpec`` fields as keywords)."""
        if name not in self.components:
            raise CosimError(f"no component {name!r}" + _suggest(name, list(self.components)))
        return replace(self, components={**self.components, name: replace(self.components[name], **changes)})


# ---------------------------------------------------------------------------------------------
# builtin FMUs from installed plugins
# ---------------------------------------------------------------------------------------------

def builtin_names() -> list[str]:
    return sorted(ep.name for ep in entry_points(group="cosim.fmus"))


def resolve_builtin(name: str, fmi_version: str) -> Path:
    """Ask the plugin that registered ``name`` in the ``cosim.fmus`` entry-point group for its FMU."""
    for ep in entry_points(group="cosim.fmus"):
        if ep.name == name:
            provider = ep.load()
            return Path(provider(fmi_version))
    known = builtin_names()
    hint = difflib.get_close_matches(name, known, n=1)
    raise CosimError(f"unknown builtin FMU {name!r}" + (f"; did you mean {hint[0]!r}?" if hint else "")
                     + f" (installed: {', '.join(known) or 'none'})")


# ---------------------------------------------------------------------------------------------
# TOML parsing: the schema table checks every key (cosim.schema); here the values become specs
# ---------------------------------------------------------------------------------------------

def parse_system(data: Any, *, base_dir: Path, path: Path | None = None, text: str | None = None) -> SystemSpec:
    """Turn parsed TOML into a SystemSpec; every structural problem is collected, then raised together."""
    sections = check_file(SYSTEM_FILE, data, name=str(path) if path else "system", text=text)
    components = {n: _build(ComponentSpec, COMPONENT, v, name=n, base_dir=base_dir)
                  for n, v in sections["components"].items()}
    return SystemSpec(experiment=_build(Experiment, EXPERIMENT, sections["experiment"]),
                      components=components,
                      connections=tuple(_build(Connection, CONNECTION, v) for v in sections["connections"]),
                      inputs=tuple(_input_table(v, i, base_dir) for i, v in enumerate(sections["inputs"])),
                      outputs=_build(Outputs, OUTPUT, sections["outputs"]), path=path, source_text=text)


def _build(cls: Any, section: Section, values: dict[str, Any], **fixed: Any) -> Any:
    """A spec object from a section's checked values: a key fills the field of its name, else ``extras``."""
    names = {f.name for f in fields(cls)}
    kwargs, extras = dict(fixed), {}
    for key in section.keys:
        value = values[key.name]
        if key.field in names:
            kwargs[key.field] = value
        elif value is not None:
            extras[key.name] = value
    return cls(**kwargs, extras=extras)


def _input_table(values: dict[str, Any], index: int, base_dir: Path) -> InputTable:
    label = f"inputs #{index + 1}"
    if values["file"] is not None:
        label += f" ({values['file']})"
        fp = Path(values["file"]).expanduser()
        values = {**values, "file": fp if fp.is_absolute() else base_dir / fp}
    return _build(InputTable, INPUT, values, label=label)


def load_system_spec(path: Path | str) -> SystemSpec:
    """Read a TOML system file (errors name the file and line)."""
    path = Path(path)
    if not path.exists():
        raise CosimError(f"system file not found: {path}")
    if path.suffix.lower() in (".ssp", ".ssd") or (path.is_dir() and (path / "SystemStructure.ssd").exists()):
        from .ssp import import_ssp
        return import_ssp(path.parent if path.suffix.lower() == ".ssd" else path)
    if path.is_dir():
        raise CosimError(f"{path} is a directory; give the system .toml file")
    text = path.read_text(encoding="utf-8", errors="replace")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CosimError(f"{path}: malformed TOML: {exc} (fix the syntax at that line)") from None
    return parse_system(data, base_dir=path.resolve().parent, path=path, text=text)


# ---------------------------------------------------------------------------------------------
# Semantic validation against the FMUs
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ResolvedSystem:
    """A spec whose names all resolve, ready for the master.

    ``connections`` use the FMUs' own variable names with the effective scale/offset (explicit,
    unit conversion and mapping transforms composed); ``variables`` also hold mapped (interface)
    names, which ``aliases`` route to the real variables.
    """

    spec: SystemSpec
    variables: Mapping[str, Mapping[str, Variable]]
    infos: Mapping[str, FmuInfo]
    order: Sequence[str]                                                          # a tuple
    connections: Sequence[Connection] = ()
    aliases: Mapping[str, Mapping[str, Any]] = field(default_factory=FrozenDict)   # comp -> alias -> Alias
    start_values: Mapping[str, Mapping[str, Any]] = field(default_factory=FrozenDict)  # comp -> real name -> value
    input_targets: Mapping[str, tuple[str, float, float]] = field(default_factory=FrozenDict)  # full -> (real, s, o)
    #: run-time guards (cosim.plan): "comp.name" -> (low, high, source) in that name's units (cosim.mapping:
    #: the interfaces' plausible ranges), and the components with guards = false (no bounds at all)
    output_bounds: Mapping[str, tuple[float, float, str]] = field(default_factory=FrozenDict)
    unguarded: frozenset[str] = frozenset()
    warnings: Sequence[str] = ()    # allowed, but often a wrong answer (cosim.errors.CosimWarning), a tuple
    #: driven inputs ("comp.name", interface names too) -> what drives them (a connection's source, a table)
    driven: Mapping[str, str] = field(default_factory=FrozenDict)

    def __post_init__(self) -> None:
        _freeze(self, "variables", "infos", "order", "connections", "aliases", "start_values", "input_targets",
                "output_bounds", "warnings", "driven")

    def real_name(self, full: str) -> tuple[str, float, float]:
        """(component.real_variable, scale, offset) with interface value = scale * real + offset."""
        comp, var = full.split(".", 1)
        a = self.aliases.get(comp, {}).get(var)
        if a is None:
            return full, 1.0, 0.0
        return f"{comp}.{a.target.name}", a.scale, a.offset


def _suggest(name: str, options: list[str]) -> str:
    near = difflib.get_close_matches(name, options, n=3, cutoff=0.5)
    return f"; did you mean {', '.join(repr(n) for n in near)}?" if near else ""


def _a(word: str) -> str:
    """'an input', 'a parameter'."""
    return f"{'an' if word[:1].lower() in 'aeiou' else 'a'} {word}"


def split_name(full: str) -> tuple[str, str] | None:
    if "." not in full:
        return None
    comp, var = full.split(".", 1)
    return comp, var


def derive_order(spec: SystemSpec) -> list[str]:
    """Gauss-Seidel order: the given order, else topological on the connections.

    Feedback loops are broken at the component declared first (it steps first and sees the
    other components' outputs from the previous communication point).
    """
    names = list(spec.components)
    if spec.experiment.order:
        return list(spec.experiment.order)
    index = {n: i for i, n in enumerate(names)}
    edges: dict[str, set[str]] = {n: set() for n in names}   # source -> targets
    indeg: dict[str, set[str]] = {n: set() for n in names}   # target -> sources
    for c in spec.connections:
        s, t = split_name(c.source), split_name(c.target)
        if not s or not t or s[0] not in index or t[0] not in index or s[0] == t[0]:
            continue
        edges[s[0]].add(t[0])
        indeg[t[0]].add(s[0])
    remaining = set(names)
    order: list[str] = []
    while remaining:
        ready = sorted((n for n in remaining if not (indeg[n] & remaining)), key=index.__getitem__)
        pick = ready[0] if ready else min(remaining, key=index.__getitem__)
        order.append(pick)
        remaining.discard(pick)
    return order


def validate(spec: SystemSpec) -> ResolvedSystem:
    """Open every FMU and check the whole system; raise ValidationError listing every problem.

    The spec is not changed (it is frozen); the result holds it with everything resolved.
    """
    return _Validation(spec).run()


def revalidate(resolved: ResolvedSystem, spec: SystemSpec) -> ResolvedSystem:
    """``validate(spec)`` for a spec that ``can_revalidate`` from ``resolved`` (the caller checks; ``cosim.api.
    RunCache`` does): the checks of its parameter and start values only (the variable takes a value, type,
    range, shape, not a driven input), with the same messages; the rest is ``resolved``'s.

    A parameter study runs one system with thousands of value sets; validating and planning it
    anew each time cost a tenth of a 12 s run's stepping.
    """
    check = _Validation(spec)
    check.variables = cast(dict, resolved.variables)   # read only: lookups, no new names
    check.infos, check.aliases, check.driven = dict(resolved.infos), cast(dict, resolved.aliases), dict(resolved.driven)
    for name, c in spec.components.items():
        if name in check.variables:
            check.check_values(name, c)
    check.check_driven_starts()
    check.collapse_missing()
    if check.problems:
        raise ValidationError([check.prefix + p for p in check.problems])
    return replace(resolved, spec=spec, start_values=check.start_values())


def can_revalidate(resolved: ResolvedSystem, spec: SystemSpec) -> bool:
    """Whether ``revalidate`` may stand for ``validate``: only values differ, none of them sizes an array, not an
    SSP file (whose driven start values are warnings, not problems)."""
    if str(spec.path or "").lower().endswith((".ssp", ".ssd")) or not differs_only_in_values(resolved.spec, spec):
        return False
    for name, c in spec.components.items():
        info = resolved.infos.get(name)
        if info is not None and any(k in c.start or k in c.parameters for k in size_holders(info)):
            return False
    return True


#: ComponentSpec fields that may differ between runs ``revalidate`` checks (ready instances: compared apart)
VALUE_FIELDS = ("parameters", "start", "instance")


def differs_only_in_values(a: SystemSpec, b: SystemSpec) -> bool:
    """Whether ``b`` is ``a`` with other parameter and start values of the same names (ready instances:
    the same object, or instances of the same parsed FMU)."""
    if a is b:
        return True
    if any(getattr(a, f.name) != getattr(b, f.name) for f in fields(SystemSpec) if f.name != "components"):
        return False
    if a.components.keys() != b.components.keys():
        return False
    for name, ca in a.components.items():
        cb = b.components[name]
        if ca.start.keys() != cb.start.keys() or ca.parameters.keys() != cb.parameters.keys():
            return False
        if not _same_instance(ca.instance, cb.instance):
            return False
        if any(getattr(ca, f.name) != getattr(cb, f.name) for f in fields(ComponentSpec) if f.name not in VALUE_FIELDS):
            return False
    return True


def _same_instance(x: Any, y: Any) -> bool:
    if x is y:
        return True
    info_x, info_y = getattr(x, "info", None), getattr(y, "info", None)
    return info_x is not None and info_x is info_y and type(x) is type(y)


def check_experiment(spec: SystemSpec, problems: list[str]) -> bool:
    """Times and steps of the experiment (after overrides); True when the step grid is usable."""
    exp = spec.experiment
    origins = spec.origins

    def name(key: str) -> str:
        return origins.get(key, f"experiment.{key}")

    if math.isnan(exp.step) and "step" not in origins:
        problems.append("the experiment has no step size (an SSP file carries none): give --step H")
        return False
    ok = True
    for key in ("start", "stop", "step", "max_steps"):
        try:
            EXPERIMENT.key(key).type.convert(getattr(exp, key))
        except Bad as exc:
            problems.append(f"{name(key)} {exc}")
            ok = False
    if not ok:
        return False
    if exp.stop <= exp.start:
        problems.append(f"{name('stop')} ({exp.stop:g}) must be after {name('start')} ({exp.start:g})")
        return False
    span = exp.stop - exp.start
    ratio = span / exp.step
    if not math.isfinite(ratio) or ratio > exp.max_steps + 0.5:
        count = "more than 1e308" if not math.isfinite(ratio) else f"{ratio:.3g}" if ratio > 1e12 else \
            f"{round(ratio)}"
        problems.append(f"experiment: {count} steps (stop - start = {span:g} s, step {exp.step:g} s) exceed the "
                        f"limit of {exp.max_steps} steps per run (experiment.max_steps); choose a longer step "
                        "or a shorter experiment, or raise max_steps")
        return False
    if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
        problems.append(f"experiment: stop - start = {span:g} s is not a multiple of step {exp.step:g} s "
                        "(choose a stop time on the step grid)")
        return False
    if round(ratio) < 1:
        problems.append(f"experiment.step {exp.step:g} s is longer than the experiment ({span:g} s)")
        return False
    return True


#: this many unknown names of one component are reported as one problem, not one line each
MANY_MISSING = 4


class _Validation:
    """One validation: the FMUs' variables, mappings and every check, problems collected in order."""

    def __init__(self, spec: SystemSpec) -> None:
        self.spec = spec
        self.problems: list[str] = list(spec.extra_problems)
        self.variables: dict[str, dict[str, Variable]] = {}
        self.infos: dict[str, FmuInfo] = {}
        self.aliases: dict[str, dict] = {}
        self.driven: dict[str, str] = {}
        self.output_bounds: dict[str, tuple[float, float, str]] = {}
        self.missing: dict[str, list[tuple[int, str]]] = {}   # component -> (index in problems, unknown name)
        self.warnings: list[str] = []                          # allowed, but often a wrong answer (CosimWarning)

    @property
    def prefix(self) -> str:
        """How messages name the system file."""
        return f"{self.spec.path}: " if self.spec.path else ""

    def run(self) -> ResolvedSystem:
        spec = self.spec
        grid_ok = check_experiment(spec, self.problems)
        self.load_fmus()
        self.load_mappings()
        for name, c in spec.components.items():
            if name in self.variables:
                self.check_values(name, c)
            if grid_ok and c.step_multiple > 1 and spec.experiment.n_steps % c.step_multiple:
                self.problems.append(f"components.{name}.step_multiple = {c.step_multiple} does not divide the "
                                     f"{spec.experiment.n_steps} base steps of the experiment (choose a stop "
                                     "time on its step grid)")
        connections = [eff for c in spec.connections if (eff := self.check_connection(c)) is not None]
        for t in spec.inputs:
            self.check_input(t)
        self.check_driven_starts()
        self.check_order()
        self.check_outputs(grid_ok)
        self.collapse_missing()
        prefix = self.prefix
        if self.problems:
            raise ValidationError([prefix + p for p in self.problems])
        for text in self.warnings:
            warnings.warn(prefix + text, CosimWarning, stacklevel=3)
        return ResolvedSystem(warnings=tuple(prefix + w for w in self.warnings),
                              spec=spec, variables=self.variables, infos=self.infos, order=derive_order(spec),
                              connections=connections, aliases=self.aliases, start_values=self.start_values(),
                              input_targets=self.input_targets(), output_bounds=self.output_bounds,
                              unguarded=frozenset(n for n, c in spec.components.items() if not c.guards),
                              driven=self.driven)

    # -- the FMUs and their mappings ----------------------------------------------------------------
    def load_fmus(self) -> None:
        from .me import check_options
        for name, c in self.spec.components.items():
            if c.instance is not None:
                self.variables[name] = dict(c.instance.variables)
                continue
            try:
                info = load_fmu_info(c.resolve_path())
                check_binary(info)
            except CosimError as exc:
                self.problems.append(f"component {name!r}{self.spec.where('components.' + name)}: {exc}")
                continue
            info, problems = sized(info, {**c.parameters, **c.start})   # arrays sized by structural parameters
            self.problems.extend(f"component {name!r}: {p}" for p in problems)
            self.infos[name] = info
            self.variables[name] = dict(info.variables)
            self.problems.extend(check_options(name, c, info))

    def load_mappings(self) -> None:
        from .mapping import alias_variable, load_mapping, mapping_interface, plausibility_bounds, resolve
        for name, c in self.spec.components.items():
            if c.mapping is None or name not in self.variables:
                continue
            try:
                mapping = load_mapping(cast(Any, c.mapping), c.base_dir)   # a str or a (frozen) dict
                interface = mapping_interface(mapping, c.base_dir)
            except (CosimError, OSError, UnicodeError) as exc:   # OSError: a directory, an unreadable file
                self.problems.extend(f"component {name!r}: {p}" for p in (
                    exc.problems if isinstance(exc, ValidationError) else [str(exc)] if isinstance(exc, CosimError)
                    else [f"cannot read its mapping {c.mapping!r} ({getattr(exc, 'strerror', None) or exc}); "
                          "give a mapping .toml file"]))
                del self.variables[name]   # its names are unknown now: one line, not one per use of them
                continue
            res = resolve(mapping, self.variables[name], self.infos[name].units if name in self.infos else {},
                          interface)
            self.problems.extend(f"components.{name}.mapping: {p}" for p in res.problems)   # as cosim check says it
            self.aliases[name] = res.aliases
            self.variables[name].update({a: alias_variable(a, al, interface) for a, al in res.aliases.items()})
            self.output_bounds.update(plausibility_bounds(name, res.aliases, interface))

    # -- names -----------------------------------------------------------------------------------
    def lookup(self, full: str, role: str) -> Variable | None:
        spec, variables = self.spec, self.variables
        parts = split_name(full)
        if parts is None:
            self.problems.append(f"{role} {full!r}{spec.where(full)}: write it as \"component.variable\"")
            return None
        comp, var = parts
        if comp not in spec.components:
            self.problems.append(f"{role} {full!r}{spec.where(full)}: unknown component {comp!r}"
                                 + _suggest(comp, list(spec.components)))
            return None
        if comp not in variables:
            return None  # its FMU failed to load: already reported
        if var not in variables[comp]:
            base, index = parse_element(var)
            array = variables[comp].get(base) if index is not None else None
            if array is not None and array.is_array:
                return self._element(full, role, array, index)   # type: ignore[arg-type]
            self.missing.setdefault(comp, []).append((len(self.problems), var))
            self.problems.append(f"{role} {full!r}{spec.where(full)}: component {comp!r} has no variable {var!r}"
                                 + _suggest(var, list(variables[comp])))
            return None
        return variables[comp][var]

    def _element(self, full: str, role: str, array: Variable, index: tuple[int, ...]) -> Variable | None:
        """One element of an array, as a scalar variable of the array's type (for the checks)."""
        if array.element_offset(index) is None:
            names = array.element_names()
            span = f"{names[0]} .. {names[-1]}" if names else "none: it is empty"
            self.problems.append(f"{role} {full!r}{self.spec.where(full)}: {array.name} has shape "
                                 f"{list(array.shape)}; its elements are {span} (1-based, one index per dimension)")
            return None
        return replace(array, name=full.split(".", 1)[1], shape=(), dimensions=(), start=None)

    def collapse_missing(self) -> None:
        """Many unknown names of one component are one problem (most likely an interface's names, no mapping)."""
        drop: set[int] = set()
        for comp, found in self.missing.items():
            names = list(dict.fromkeys(var for _, var in found))
            if len(names) < MANY_MISSING:
                continue
            shown = ", ".join(map(repr, names[:5])) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
            hint = (f"if they are an interface's names, give it a mapping (components.{comp}.mapping; `cosim check "
                    "FMU --interface NAME --write-mapping map.toml` writes a starter)"
                    if self.spec.components[comp].mapping is None else "check them against its mapping")
            self.problems[found[0][0]] = (f"component {comp!r} has no variables {shown} ({len(names)} names the "
                                          f"system uses); {hint}")
            drop.update(i for i, _ in found[1:])
        self.problems = [p for i, p in enumerate(self.problems) if i not in drop]

    def check_values(self, name: str, c: ComponentSpec) -> None:
        """Parameters and start values: the variable exists, may take a value, and the value fits."""
        for table in ("parameters", "start"):
            for var_name, value in getattr(c, table).items():
                var = self.lookup(f"{name}.{var_name}", f"components.{name}.{table}")
                if var is None:
                    continue
                where = f"components.{name}.{table}.{var_name}"
                if table == "parameters" and var.causality not in ("parameter", "structuralParameter"):
                    self.problems.append(f"{where}: {var_name!r} is {_a(var.causality)}, not a parameter (put start "
                                         "values of other variables under 'start')")
                elif var.variability == "constant" or var.causality in ("calculatedParameter", "independent"):
                    self.problems.append(f"{where}: {_a(var.causality)} {var.variability} variable cannot be "
                                         "given a value")
                elif var.causality in ("output", "local") and var.initial not in ("exact", "approx"):
                    self.problems.append(f"{where}: {_a(var.causality)} with initial={var.initial} cannot be "
                                         "given a start value")
                problem = self.value_problem(name, var, value)
                if problem:
                    self.problems.append(f"{where} = {_short(value)}: {problem}")

    def check_driven_starts(self) -> None:
        """A start value (``start``, ``--set``, a sweep's varied name) of an input that a connection or an
        external input drives has no effect: the source overwrites it in initialization mode, so a study
        varying it would show no effect at all. Refused, naming the source; in an SSP file (whose tools often
        bind every input's initial value) a warning."""
        ssp = str(self.spec.path or "").lower().endswith((".ssp", ".ssd"))
        for name, c in self.spec.components.items():
            for var_name in c.start:
                full = f"{name}.{var_name}"
                # an element of a driven array too; a partly driven array keeps the start of its other elements
                source = self.driven.get(full) or self.driven.get(f"{name}.{parse_element(var_name)[0]}")
                if source is not None:
                    (self.warnings if ssp else self.problems).append(
                        f"start value {full} = {_short(c.start[var_name])} (components.{name}.start "
                        f"or --set): input {full!r} is driven by {source}, which overwrites it before time zero, so "
                        "it has no effect; change the source instead, or remove the start value")

    def value_problem(self, name: str, var: Variable, value: Any) -> str | None:
        """Why ``value`` cannot be the start value of ``var`` (type, range, array shape), or None."""
        from .components import start_values
        info = self.infos.get(name)
        major = 3 if info is not None and info.fmi_version.startswith("3") else 2
        if var.kind not in KINDS:
            return f"type {var.type} cannot be given a value"
        return start_values(var, value, major)[1]

    def check_target(self, full: str, what: str) -> Variable | None:
        """An input that a connection or an external input drives, once."""
        var = self.lookup(full, what)
        if var is None:
            return None
        if var.causality == "input" and full not in self.driven and self._overlap(full, var) is None:
            self.driven[full] = what   # the usual case first: no message to build (where() reads the file text)
            return var
        at = f"{what} -> {full!r}{self.spec.where(full)}"
        if var.causality == "output":
            self.problems.append(f"{at}: {full!r} is an output; an output cannot be driven (connect outputs "
                                 "to inputs)")
        elif var.causality in ("parameter", "calculatedParameter"):
            self.problems.append(f"{at}: {full!r} is a parameter; parameters are set under "
                                 "[components.NAME.parameters], not connected")
        elif var.causality != "input":
            self.problems.append(f"{at}: {full!r} has causality {var.causality}; only inputs can be driven")
        else:   # an input already driven, whole or in part
            other = self.driven.get(full) or self._overlap(full, var)
            self.problems.append(f"input {full!r}{self.spec.where(full)} is driven twice: by {other} "
                                 f"and by {what} (an input takes exactly one source)")
        return None

    def _overlap(self, full: str, var: Variable) -> str | None:
        """What already drives part of this input: an element of a whole array, or the array of an element."""
        comp, name = full.split(".", 1)
        base, index = parse_element(name)
        if index is not None and f"{comp}.{base}" in self.driven:
            return self.driven[f"{comp}.{base}"]
        if var.is_array:
            prefix = f"{full}["
            return next((by for key, by in self.driven.items() if key.startswith(prefix)), None)
        return None

    # -- connections, inputs, order, outputs --------------------------------------------------------
    def check_connection(self, c: Connection) -> Connection | None:
        """The effective connection (FMU names, composed transforms), or None after reporting why not."""
        where = self.spec.where
        src = self.lookup(c.source, "connection from")
        if src is not None and src.causality != "output":
            self.problems.append(f"connection from {c.source!r}{where(c.source)}: {c.source!r} is "
                                 f"{_a(src.causality)}, not an output (connections go from an output to an input)")
            src = None
        dst = self.check_target(c.target, f"connection {c.source!r}")
        if src is None or dst is None:
            return None
        pair = f"connection {c.source!r} -> {c.target!r}"
        problem = convert_problem(src.type, dst.type) or _shape_problem(c, src, dst)
        if problem:
            self.problems.append(f"{pair}{where(c.target)}: {problem}")
        elif c.is_affine and src.kind != "real":
            self.problems.append(f"{pair}: scale/offset only apply to real variables ({src.type} -> {dst.type} is "
                                 "passed on unchanged; remove scale and offset)")
        else:
            return _effective_connection(c, src, dst, self.spec, self.infos, self.aliases, self.problems,
                                         self.warnings)
        return None

    def check_input(self, t: InputTable) -> None:
        """A CSV table (a column per input: real columns interpolated, the others held and read exactly) or
        a constant of the input's type."""
        if t.file is not None:
            types: dict[str, str] = {}
            items: dict[str, tuple | None] = {}
            units: dict[str, tuple[str, str | None, dict | None]] = {}
            for col, target in t.mapping.items():
                var = self.check_target(target, f"{t.label} column {col!r}")
                if var is not None and var.is_array:
                    self.problems.append(f"{t.label} column {col!r} -> {target!r}: {target} is an array; a column "
                                         f"drives one element ({var.element_names()[0]}, ...)")
                elif var is not None and var.kind not in KINDS:
                    self.problems.append(f"{t.label} column {col!r} -> {target!r}: type {var.type} is not exchanged")
                elif var is not None:
                    types[col], items[col] = var.type, var.items
                    comp = target.split(".", 1)[0]
                    units[col] = (target, var.unit, self.infos[comp].units if comp in self.infos else None)
            from .inputs import check_csv_table, check_held_columns, header_unit_problems
            problems = check_csv_table(t, types)
            problems = problems or header_unit_problems(t, units)
            self.problems.extend(problems)
            held = {c: ty for c, ty in types.items() if kind_of(ty) != "real"}
            if held and not problems:
                self.problems.extend(check_held_columns(t, held, items))
        elif t.target is not None:
            var = self.check_target(t.target, f"{t.label} constant")
            if var is not None and var.is_array:
                self.problems.append(f"{t.label}: constant -> {t.target!r}: {t.target} is an array; a constant "
                                     f"drives one element ({var.element_names()[0]}, ...) or set it under start")
                return
            problem = value_problem(var.type, t.constant, var.items) if var is not None else None
            if problem:
                self.problems.append(f"{t.label}: constant {_short(t.constant)} -> {t.target!r} ({var.type}): "  # type: ignore[union-attr]
                                     f"{problem}")

    def check_order(self) -> None:
        order, names = self.spec.experiment.order, list(self.spec.components)
        if not order:
            return
        for o in order:
            if o not in names:
                self.problems.append(f"experiment.order names unknown component {o!r}" + _suggest(o, names))
        missing = [n for n in names if n not in order]
        if missing:
            self.problems.append(f"experiment.order misses {', '.join(missing)} (list every component once)")
        if len(set(order)) != len(order):
            self.problems.append("experiment.order lists a component twice")

    def check_outputs(self, grid_ok: bool) -> None:
        spec, variables = self.spec, self.variables
        interval, step = spec.outputs.interval, spec.experiment.step
        if interval is not None and grid_ok:
            r = interval / step
            if interval <= 0 or abs(r - round(r)) > 1e-9 * max(1.0, r):
                self.problems.append(f"outputs.interval {interval:g} s is not a positive multiple of the step "
                                     f"{step:g} s")
        all_names = [f"{c}.{e}" for c, vs in variables.items() for v in vs.values() for e in [v.name] + (
            v.element_names() if v.is_array else [])]
        for pattern in spec.outputs.variables:
            if pattern == "*":
                continue
            exact = split_name(pattern)
            var = variables.get(exact[0], {}).get(exact[1]) if exact else None
            if var is None and exact and exact[0] in variables and parse_element(exact[1])[1] is not None:
                base = variables[exact[0]].get(parse_element(exact[1])[0])
                if base is not None and base.is_array:
                    var = self.lookup(pattern, "outputs.variables")
                    if var is None:
                        continue
            if var is not None and var.kind not in KINDS:
                self.problems.append(f"outputs.variables: {pattern!r} is of type {var.type}, which cannot be "
                                     f"recorded (cosim records {', '.join(TYPES)})")
            elif var is None and len(variables) == len(spec.components) and \
                    not any(map(re.compile(fnmatch.translate(pattern)).match, all_names)):
                self.problems.append(f"outputs.variables: {pattern!r} matches no variable"
                                     + _suggest(pattern, all_names))

    # -- in the FMUs' own names ---------------------------------------------------------------------
    def start_values(self) -> dict[str, dict]:
        """Parameters and start values per component in the FMU's names (mapping transforms inverted)."""
        out: dict[str, dict] = {}
        for name, c in self.spec.components.items():
            values = {}
            for var_name, value in {**c.parameters, **c.start}.items():
                a = self.aliases.get(name, {}).get(var_name)
                if a is None:
                    values[var_name] = value
                elif a.target.kind == "real" and isinstance(value, (int, float)):
                    values[a.target.name] = (float(value) - a.offset) / a.scale
                else:
                    values[a.target.name] = value
            out[name] = values
        return out

    def input_targets(self) -> dict[str, tuple[str, float, float]]:
        """Driven interface inputs -> (real input, scale, offset) with fmu = (interface - offset) / scale."""
        out = {}
        for full in self.driven:
            comp, var = full.split(".", 1)
            a = self.aliases.get(comp, {}).get(var)
            if a is not None:
                out[full] = (f"{comp}.{a.target.name}", 1.0 / a.scale, -a.offset / a.scale)
        return out


def _effective_connection(c: Connection, src: Variable, dst: Variable, spec: SystemSpec,
                          infos: dict[str, FmuInfo], aliases: dict[str, dict],
                          problems: list[str], warns: list[str]) -> Connection | None:
    """The connection between the FMUs' own variables with all transforms composed.

    value_to = scale * value_from + offset, where value_from passes through the source's mapping
    (to interface units), the unit conversion between the two sides, the connection's explicit
    scale/offset, and the target's mapping (back to the FMU's own units).
    """
    from .units import UnitMismatch, conversion, lookup

    sc, sv = c.source.split(".", 1)   # both resolved already
    tc, tv = c.target.split(".", 1)
    scale, offset = 1.0, 0.0
    a_src = aliases.get(sc, {}).get(sv)
    if a_src is not None:
        scale, offset = a_src.scale, a_src.offset
    if src.kind == "real" and src.unit and dst.unit and src.unit != dst.unit:
        # the FMU's own UnitDefinitions first (they also cover mapped names without an interface), then common units
        u_src = lookup(src.unit, infos[sc].units if sc in infos else None)
        u_dst = lookup(dst.unit, infos[tc].units if tc in infos else None)
        if u_src is None or u_dst is None:
            if not c.is_affine:
                problems.append(f"connection {c.source!r} -> {c.target!r}{spec.where(c.target)}: cannot convert "
                                f"{src.unit!r} to {dst.unit!r} (no unit definition; give scale/offset)")
                return None
        else:
            try:
                su, ou = conversion(u_src, u_dst, relative=src.relative or dst.relative)
            except UnitMismatch as exc:
                problems.append(f"connection {c.source!r} -> {c.target!r}{spec.where(c.target)}: unit dimension "
                                f"mismatch: {exc}")
                return None
            scale, offset = su * scale, su * offset + ou
            warns.extend(_double_conversion(c, src.unit, dst.unit, su))
    elif src.kind == "real" and src.unit and not dst.unit and not c.is_affine:
        warns.extend(_one_sided_unit(c, src, infos))
    scale, offset = c.scale * scale, c.scale * offset + c.offset
    a_dst = aliases.get(tc, {}).get(tv)
    if a_dst is not None:
        scale, offset = scale / a_dst.scale, (offset - a_dst.offset) / a_dst.scale
    src_real = f"{sc}.{a_src.target.name}" if a_src is not None else c.source
    dst_real = f"{tc}.{a_dst.target.name}" if a_dst is not None else c.target
    return Connection(src_real, dst_real, scale, offset)


def _one_sided_unit(c: Connection, src: Variable, infos: dict[str, FmuInfo]) -> list[str]:
    """A source with a unit into a target without one: the value passes unchanged, right only if the target
    means that unit. (A source without a unit into a target with one is read in the target's unit, as a CSV
    column is: the target says what it wants.)"""
    from .units import lookup

    comp = c.source.split(".", 1)[0]
    u = lookup(src.unit, infos[comp].units if comp in infos else None)
    if u is not None and not any(u.exponents) and u.factor == 1.0 and u.offset == 0.0:
        return []   # dimensionless: nothing to get wrong
    return [f"connection {c.source!r} -> {c.target!r}: {c.source!r} is in {src.unit!r} but {c.target!r} declares "
            f"no unit, so the value is passed unchanged; if {c.target!r} expects another unit, give the connection "
            "scale/offset"]


def _double_conversion(c: Connection, src_unit: str, dst_unit: str, factor: float) -> list[str]:
    """An explicit scale that equals the unit conversion cosim already applies (or its inverse)."""
    if c.scale == 1.0 or factor == 1.0 or not any(math.isclose(c.scale, f, rel_tol=1e-6)
                                                  for f in (factor, 1.0 / factor)):
        return []
    return [f"connection {c.source!r} -> {c.target!r}: scale = {c.scale:g} repeats the conversion {src_unit} -> "
            f"{dst_unit} (x{factor:.6g}) that cosim already applies, so the value is converted twice; remove "
            "scale (it applies after the unit conversion)"]


def _short(value: Any) -> str:
    """A value as the system file wrote it (frozen arrays are tuples: shown as TOML arrays)."""
    def toml(v: Any) -> Any:
        return [toml(x) for x in v] if isinstance(v, (list, tuple)) else v
    text = repr(toml(value))
    return text if len(text) <= 60 else text[:57] + "..."


def _shape_problem(c: Connection, src: Variable, dst: Variable) -> str | None:
    """Whole arrays connect to whole arrays of the same shape; elements and scalars to each other."""
    if src.is_array == dst.is_array and src.shape == dst.shape:
        return None
    def shape(v: Variable) -> str:
        return f"an array of shape {list(v.shape)}" if v.is_array else "a scalar"
    return (f"{c.source} is {shape(src)} and {c.target} is {shape(dst)}: connect whole arrays of the same shape, "
            f"or element by element (e.g. {c.source}[1] -> ...)" if src.is_array or dst.is_array else None)
