"""The system description: TOML (or Python) in, immutable-ish data out, every problem reported at once.

Loading is separate from running: ``load_system`` parses and checks the file, ``validate``
opens the FMUs and checks names, causalities, types and steps; the master only runs data that
passed both.
"""

from __future__ import annotations

import difflib
import fnmatch
import math
import tomllib
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from .components import Component
from .errors import CosimError, ValidationError
from .fmu import FmuInfo, Variable, check_binary, load_fmu_info

ALGORITHMS = ("gauss-seidel", "jacobi")
INTERPOLATIONS = ("linear", "hold")
BUILTIN_PREFIX = "builtin:"


@dataclass
class Experiment:
    start: float = 0.0
    stop: float = 1.0
    step: float = 1e-3
    algorithm: str = "gauss-seidel"
    order: list[str] | None = None

    @property
    def n_steps(self) -> int:
        """Number of base steps; t_n = start + n*step (integer counting, never t += h)."""
        return int(round((self.stop - self.start) / self.step))


@dataclass
class ComponentSpec:
    name: str
    fmu: str | None = None                 # as written in the file
    fmi_version: str | None = None         # selects the variant of a builtin FMU
    parameters: dict[str, Any] = field(default_factory=dict)
    start: dict[str, Any] = field(default_factory=dict)
    step_multiple: int = 1
    isolate: bool = False
    logging: bool = True
    interface: str | None = None           # "cs" | "me"; None: co-simulation if the FMU has it (cosim.me)
    solver: str | None = None              # Model Exchange: "rk4" (default) or "cvode"
    solver_step: float | None = None       # rk4 substep [s]; None: communication step / 10
    tolerance: float | None = None         # cvode relative tolerance; None: 1e-6
    timeout: float | None = None           # isolate = true: watchdog per call [s]; None: 60 (cosim.isolation)
    mapping: str | dict | None = None      # interface names -> this FMU's names (cosim.mapping)
    guards: bool = True                    # false: no run-time plausibility bounds for this component
    instance: Component | None = None      # a ready component (Python API, tests)
    base_dir: Path = field(default_factory=Path.cwd)

    def resolve_path(self) -> Path:
        """The FMU file: a path relative to the system file, or a builtin from an installed plugin."""
        if self.fmu is None:
            raise CosimError(f"component {self.name!r} has no 'fmu' (give a path to an .fmu file)")
        if self.fmu.startswith(BUILTIN_PREFIX):
            return resolve_builtin(self.fmu[len(BUILTIN_PREFIX):], self.fmi_version or "2.0")
        p = Path(self.fmu).expanduser()
        return p if p.is_absolute() else (self.base_dir / p)


@dataclass
class Connection:
    source: str
    target: str
    scale: float = 1.0
    offset: float = 0.0

    @property
    def is_affine(self) -> bool:
        return self.scale != 1.0 or self.offset != 0.0


@dataclass
class InputTable:
    """Either a CSV file with columns mapped onto inputs, or one constant driving one input."""

    file: Path | None = None
    mapping: dict[str, str] = field(default_factory=dict)   # csv column -> component.variable
    time_column: str = "time"
    interpolation: str = "linear"
    constant: float | None = None
    target: str | None = None
    label: str = "inputs"


@dataclass
class Outputs:
    variables: list[str] = field(default_factory=lambda: ["*"])
    interval: float | None = None   # None: every base step


@dataclass
class SystemSpec:
    experiment: Experiment
    components: dict[str, ComponentSpec]
    connections: list[Connection] = field(default_factory=list)
    inputs: list[InputTable] = field(default_factory=list)
    outputs: Outputs = field(default_factory=Outputs)
    path: Path | None = None
    source_text: str | None = None
    extra_problems: list[str] = field(default_factory=list)   # found before validation (e.g. --set)

    def where(self, needle: str) -> str:
        """' (line N)' of the first line in the system file mentioning ``needle``, for messages."""
        if not self.source_text:
            return ""
        for i, line in enumerate(self.source_text.splitlines(), start=1):
            if needle in line:
                return f" (line {i})"
        return ""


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
# TOML parsing
# ---------------------------------------------------------------------------------------------

_TOP_KEYS = {"experiment", "components", "connections", "inputs", "outputs"}
_COMPONENT_KEYS = {"fmu", "fmi_version", "parameters", "start", "step_multiple", "isolate", "logging", "mapping"}
_COMPONENT_KEYS |= {"interface", "solver", "solver_step", "tolerance", "timeout"}   # cosim.me, cosim.isolation
_COMPONENT_KEYS |= {"guards"}   # cosim.mapping: plausible ranges of the interface


def _number(value: Any, what: str, problems: list[str]) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        problems.append(f"{what} must be a number, got {value!r}")
        return None
    if not math.isfinite(value):
        problems.append(f"{what} must be finite, got {value!r}")
        return None
    return float(value)


def parse_system(data: dict, *, base_dir: Path, path: Path | None = None, text: str | None = None) -> SystemSpec:
    """Turn parsed TOML into a SystemSpec; every structural problem is collected, then raised together."""
    problems: list[str] = []
    for key in data:
        if key not in _TOP_KEYS:
            near = difflib.get_close_matches(key, _TOP_KEYS, n=1)
            problems.append(f"unknown section [{key}]" + (f"; did you mean [{near[0]}]?" if near else "")
                            + f" (sections: {', '.join(sorted(_TOP_KEYS))})")

    exp_data = data.get("experiment", {})
    experiment = Experiment()
    if not isinstance(exp_data, dict):
        problems.append("[experiment] must be a table with start, stop, step")
        exp_data = {}
    for key in exp_data:
        if key not in {"start", "stop", "step", "algorithm", "order"}:
            problems.append(f"unknown key experiment.{key} (known: start, stop, step, algorithm, order)")
    if "stop" not in exp_data:
        problems.append("[experiment] needs 'stop' (the stop time in seconds)")
    if "step" not in exp_data:
        problems.append("[experiment] needs 'step' (the communication step in seconds)")
    for key in ("start", "stop", "step"):
        if key in exp_data:
            v = _number(exp_data[key], f"experiment.{key}", problems)
            if v is not None:
                setattr(experiment, key, v)
    alg = exp_data.get("algorithm", "gauss-seidel")
    if alg not in ALGORITHMS:
        problems.append(f"experiment.algorithm {alg!r} is not known (use one of: {', '.join(ALGORITHMS)})")
    else:
        experiment.algorithm = alg
    if "order" in exp_data:
        order = exp_data["order"]
        if not (isinstance(order, list) and all(isinstance(o, str) for o in order)):
            problems.append("experiment.order must be a list of component names")
        else:
            experiment.order = list(order)

    components: dict[str, ComponentSpec] = {}
    comp_data = data.get("components", {})
    if not isinstance(comp_data, dict) or not comp_data:
        problems.append("the system has no components (add a [components.NAME] table with fmu = \"file.fmu\")")
        comp_data = {}
    for name, c in comp_data.items():
        if not isinstance(c, dict):
            problems.append(f"components.{name} must be a table")
            continue
        if "." in name:
            problems.append(f"component name {name!r} must not contain '.'")
        for key in c:
            if key not in _COMPONENT_KEYS:
                near = difflib.get_close_matches(key, _COMPONENT_KEYS, n=1)
                problems.append(f"unknown key components.{name}.{key}" + (f"; did you mean {near[0]!r}?" if near else ""))
        spec = ComponentSpec(name=name, base_dir=base_dir)
        if "fmu" not in c:
            problems.append(f"components.{name} needs fmu = \"path/to/file.fmu\" (relative to the system file)")
        elif not isinstance(c["fmu"], str):
            problems.append(f"components.{name}.fmu must be a string path")
        else:
            spec.fmu = c["fmu"]
        if "fmi_version" in c:
            spec.fmi_version = str(c["fmi_version"])
        for table in ("parameters", "start"):
            if table in c:
                if not isinstance(c[table], dict):
                    problems.append(f"components.{name}.{table} must be a table of name = value")
                else:
                    setattr(spec, table, dict(c[table]))
        if "step_multiple" in c:
            sm = c["step_multiple"]
            if isinstance(sm, bool) or not isinstance(sm, int) or sm < 1:
                problems.append(f"components.{name}.step_multiple must be a positive integer, got {sm!r} "
                                "(the component steps every N base steps)")
            else:
                spec.step_multiple = sm
        if "mapping" in c:
            if not isinstance(c["mapping"], (str, dict)):
                problems.append(f"components.{name}.mapping must be a mapping file path or a table")
            else:
                spec.mapping = c["mapping"]
        from .me import parse_adapter_keys
        parse_adapter_keys(name, c, spec, problems)
        spec.isolate = bool(c.get("isolate", False))
        spec.logging = bool(c.get("logging", True))
        if not isinstance(c.get("guards", True), bool):
            problems.append(f"components.{name}.guards must be true or false (false: no run-time plausibility checks)")
        spec.guards = c.get("guards", True) is not False
        components[name] = spec

    connections: list[Connection] = []
    conn_data = data.get("connections", [])
    if not isinstance(conn_data, list):
        problems.append("connections must be an array of tables: [[connections]] from = \"a.y\" to = \"b.u\"")
        conn_data = []
    for i, c in enumerate(conn_data):
        label = f"connection #{i + 1}"
        if not isinstance(c, dict) or "from" not in c or "to" not in c:
            problems.append(f"{label} needs both from = \"component.output\" and to = \"component.input\"")
            continue
        extra = set(c) - {"from", "to", "scale", "offset"}
        if extra:
            problems.append(f"{label}: unknown keys {', '.join(sorted(extra))} (known: from, to, scale, offset)")
        scale = _number(c.get("scale", 1.0), f"{label} scale", problems)
        offset = _number(c.get("offset", 0.0), f"{label} offset", problems)
        connections.append(Connection(str(c["from"]), str(c["to"]), scale if scale is not None else 1.0,
                                      offset if offset is not None else 0.0))

    inputs: list[InputTable] = []
    in_data = data.get("inputs", [])
    if isinstance(in_data, dict):
        in_data = [in_data]
    if not isinstance(in_data, list):
        problems.append("inputs must be an array of tables: [[inputs]] file = \"table.csv\" with [inputs.map]")
        in_data = []
    for i, t in enumerate(in_data):
        label = f"inputs #{i + 1}"
        if not isinstance(t, dict):
            problems.append(f"{label} must be a table")
            continue
        extra = set(t) - {"file", "map", "time_column", "interpolation", "constant", "to"}
        if extra:
            problems.append(f"{label}: unknown keys {', '.join(sorted(extra))} "
                            "(known: file, map, time_column, interpolation, constant, to)")
        table = InputTable(label=label)
        if "file" in t:
            fp = Path(str(t["file"])).expanduser()
            table.file = fp if fp.is_absolute() else base_dir / fp
            table.label = f"{label} ({t['file']})"
            mp = t.get("map", {})
            if not isinstance(mp, dict) or not mp:
                problems.append(f"{label}: a file input needs [inputs.map] with column = \"component.input\" entries")
            else:
                table.mapping = {str(k): str(v) for k, v in mp.items()}
            table.time_column = str(t.get("time_column", "time"))
            interp = t.get("interpolation", "linear")
            if interp not in INTERPOLATIONS:
                problems.append(f"{label}: interpolation {interp!r} is not known (use 'linear' or 'hold')")
            else:
                table.interpolation = interp
        elif "constant" in t:
            v = _number(t["constant"], f"{label} constant", problems)
            table.constant = v
            if "to" not in t:
                problems.append(f"{label}: a constant input needs to = \"component.input\"")
            else:
                table.target = str(t["to"])
        else:
            problems.append(f"{label} needs either file = \"table.csv\" (with [inputs.map]) or constant = VALUE with to = \"c.u\"")
        inputs.append(table)

    outputs = Outputs()
    out_data = data.get("outputs", {})
    if not isinstance(out_data, dict):
        problems.append("[outputs] must be a table with variables = [...] and optional interval")
        out_data = {}
    if "variables" in out_data:
        vs = out_data["variables"]
        if isinstance(vs, str):
            vs = [vs]
        if not (isinstance(vs, list) and all(isinstance(v, str) for v in vs)):
            problems.append("outputs.variables must be a list of names or globs like \"plant.*\"")
        else:
            outputs.variables = list(vs)
    if "interval" in out_data:
        outputs.interval = _number(out_data["interval"], "outputs.interval", problems)

    spec = SystemSpec(experiment=experiment, components=components, connections=connections,
                      inputs=inputs, outputs=outputs, path=path, source_text=text)
    if problems:
        raise ValidationError([f"{path or 'system'}: {p}" for p in problems])
    return spec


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

@dataclass
class ResolvedSystem:
    """A spec whose names all resolve, ready for the master.

    ``connections`` use the FMUs' own variable names with the effective scale/offset (explicit,
    unit conversion and mapping transforms composed); ``variables`` also hold mapped (interface)
    names, which ``aliases`` route to the real variables.
    """

    spec: SystemSpec
    variables: dict[str, dict[str, Variable]]
    infos: dict[str, FmuInfo]
    order: list[str]
    connections: list[Connection] = field(default_factory=list)
    aliases: dict[str, dict] = field(default_factory=dict)          # comp -> alias -> cosim.mapping.Alias
    start_values: dict[str, dict] = field(default_factory=dict)     # comp -> real name -> value
    input_targets: dict[str, tuple[str, float, float]] = field(default_factory=dict)  # full -> (real, s, o)
    #: run-time guards: "comp.fmu_var" -> (low, high, source), e.g. an interface's plausible ranges (cosim.mapping)
    output_bounds: dict[str, tuple[float, float, str]] = field(default_factory=dict)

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
        ready = sorted((n for n in remaining if not (indeg[n] & remaining)), key=index.get)
        pick = ready[0] if ready else min(remaining, key=index.get)
        order.append(pick)
        remaining.discard(pick)
    return order


def validate(spec: SystemSpec) -> ResolvedSystem:
    """Open every FMU and check the whole system; raise ValidationError listing every problem."""
    problems: list[str] = list(spec.extra_problems)
    exp = spec.experiment
    if math.isnan(exp.step):
        problems.append("the experiment has no step size (SSP files carry none): give --step H")
        exp.step = 1.0
    for key in ("start", "stop", "step"):
        if not math.isfinite(getattr(exp, key)):
            problems.append(f"experiment.{key} must be a finite number, got {getattr(exp, key)!r}")
    if not all(math.isfinite(getattr(exp, k)) for k in ("start", "stop", "step")):
        raise ValidationError([(f"{spec.path}: " if spec.path else "") + p for p in problems])
    if exp.step <= 0:
        problems.append(f"experiment.step must be > 0, got {exp.step}")
    if exp.stop <= exp.start:
        problems.append(f"experiment.stop ({exp.stop}) must be after experiment.start ({exp.start})")
    if exp.step > 0 and exp.stop > exp.start:
        ratio = (exp.stop - exp.start) / exp.step
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio):
            problems.append(f"experiment: stop - start = {exp.stop - exp.start:g} s is not a multiple of step "
                            f"{exp.step:g} s (choose a stop time on the step grid)")
        elif round(ratio) < 1:
            problems.append(f"experiment.step {exp.step:g} s is longer than the experiment ({exp.stop - exp.start:g} s)")

    variables: dict[str, dict[str, Variable]] = {}
    infos: dict[str, FmuInfo] = {}
    for name, c in spec.components.items():
        if c.instance is not None:
            variables[name] = c.instance.variables
            continue
        try:
            path = c.resolve_path()
            info = load_fmu_info(path)
            check_binary(info)
        except CosimError as exc:
            problems.append(f"component {name!r}{spec.where('components.' + name)}: {exc}")
            continue
        infos[name] = info
        variables[name] = info.variables
        from .me import check_options
        problems.extend(check_options(name, c, info))

    from .mapping import alias_variable, load_mapping, mapping_interface, plausibility_bounds, resolve
    aliases: dict[str, dict] = {}
    output_bounds: dict[str, tuple[float, float, str]] = {}
    for name, c in spec.components.items():
        if c.mapping is None or name not in variables:
            continue
        try:
            mapping = load_mapping(c.mapping, c.base_dir)
            interface = mapping_interface(mapping, c.base_dir)
        except CosimError as exc:
            problems.append(f"component {name!r}: {exc}")
            continue
        res = resolve(mapping, variables[name], infos[name].units if name in infos else {}, interface)
        problems.extend(f"components.{name}.mapping: {p}" for p in res.problems)   # the same words as cosim check
        aliases[name] = res.aliases
        variables[name] = {**variables[name], **{a: alias_variable(a, al, interface) for a, al in res.aliases.items()}}
        if getattr(c, "guards", True):
            output_bounds.update(plausibility_bounds(name, res.aliases, interface))

    def lookup(full: str, role: str) -> Variable | None:
        parts = split_name(full)
        if parts is None:
            problems.append(f"{role} {full!r}{spec.where(full)}: write it as \"component.variable\"")
            return None
        comp, var = parts
        if comp not in spec.components:
            problems.append(f"{role} {full!r}{spec.where(full)}: unknown component {comp!r}"
                            + _suggest(comp, list(spec.components)))
            return None
        if comp not in variables:
            return None  # its FMU failed to load: already reported
        if var not in variables[comp]:
            problems.append(f"{role} {full!r}{spec.where(full)}: component {comp!r} has no variable {var!r}"
                            + _suggest(var, list(variables[comp])))
            return None
        return variables[comp][var]

    for name, c in spec.components.items():
        if name not in variables:
            continue
        for table in ("parameters", "start"):
            for var_name, value in getattr(c, table).items():
                var = lookup(f"{name}.{var_name}", f"components.{name}.{table}")
                if var is None:
                    continue
                if table == "parameters" and var.causality not in ("parameter",):
                    problems.append(f"components.{name}.parameters.{var_name}: {var_name!r} is a {var.causality}, "
                                    "not a parameter (put start values of other variables under 'start')")
                elif var.variability == "constant" or var.causality in ("calculatedParameter", "independent"):
                    problems.append(f"components.{name}.{table}.{var_name}: {var.causality} {var.variability} "
                                    "variable cannot be given a value")
                elif var.causality in ("output", "local") and var.initial not in ("exact", "approx"):
                    problems.append(f"components.{name}.{table}.{var_name}: {var.causality} with initial="
                                    f"{var.initial} cannot be given a start value")
                if not _value_fits(var, value):
                    problems.append(f"components.{name}.{table}.{var_name} = {value!r} does not fit its type {var.type}")
        if c.step_multiple > 1 and exp.step > 0 and exp.n_steps % c.step_multiple:
            problems.append(f"components.{name}.step_multiple = {c.step_multiple} does not divide the "
                            f"{exp.n_steps} base steps of the experiment (choose a stop time on its step grid)")

    driven: dict[str, str] = {}

    def check_target(full: str, what: str) -> Variable | None:
        var = lookup(full, what)
        if var is None:
            return None
        if var.causality == "output":
            problems.append(f"{what} -> {full!r}{spec.where(full)}: {full!r} is an output; an output cannot be "
                            "driven (connect outputs to inputs)")
            return None
        if var.causality in ("parameter", "calculatedParameter"):
            problems.append(f"{what} -> {full!r}{spec.where(full)}: {full!r} is a parameter; parameters are set "
                            "under [components.NAME.parameters], not connected")
            return None
        if var.causality != "input":
            problems.append(f"{what} -> {full!r}{spec.where(full)}: {full!r} has causality {var.causality}; only "
                            "inputs can be driven")
            return None
        if full in driven:
            problems.append(f"input {full!r}{spec.where(full)} is driven twice: by {driven[full]} and by {what} "
                            "(an input takes exactly one source)")
            return None
        driven[full] = what
        return var

    resolved_connections: list[Connection] = []
    for c in spec.connections:
        what = f"connection {c.source!r}"
        src = lookup(c.source, "connection from")
        if src is not None and src.causality not in ("output",):
            problems.append(f"connection from {c.source!r}{spec.where(c.source)}: {c.source!r} is a {src.causality}, "
                            "not an output (connections go from an output to an input)")
            src = None
        dst = check_target(c.target, what)
        if src is not None and dst is not None:
            if src.kind != dst.kind:
                problems.append(f"connection {c.source!r} -> {c.target!r}{spec.where(c.target)}: type mismatch, "
                                f"{src.type} to {dst.type} (connect variables of the same type)")
            elif src.kind not in ("real", "int", "bool"):
                problems.append(f"connection {c.source!r} -> {c.target!r}: type {src.type} cannot be connected")
            elif c.is_affine and src.kind != "real":
                problems.append(f"connection {c.source!r} -> {c.target!r}: scale/offset only apply to real variables")
            else:
                eff = _effective_connection(c, src, dst, spec, infos, aliases, problems)
                if eff is not None:
                    resolved_connections.append(eff)

    for t in spec.inputs:
        if t.file is not None:
            for col, target in t.mapping.items():
                var = check_target(target, f"{t.label} column {col!r}")
                if var is not None and var.kind != "real":
                    problems.append(f"{t.label} column {col!r} -> {target!r}: only real inputs can come from a CSV table")
            from .inputs import check_csv_table
            problems.extend(check_csv_table(t))
        elif t.target is not None:
            var = check_target(t.target, f"{t.label} constant")
            if var is not None and var.kind not in ("real", "int", "bool"):
                problems.append(f"{t.label}: constant -> {t.target!r}: a {var.type} input cannot take a numeric "
                                "constant (set it under start instead)")
            elif var is not None and var.kind != "real" and t.constant is not None and not float(t.constant).is_integer():
                problems.append(f"{t.label}: constant {t.constant} -> {t.target!r}: an {var.type} input needs an "
                                "integer value")

    # start values and input targets in the FMUs' own names (mapping transforms inverted)
    start_values: dict[str, dict] = {}
    for name, c in spec.components.items():
        values = {}
        for var_name, value in {**c.parameters, **c.start}.items():
            a = aliases.get(name, {}).get(var_name)
            if a is None:
                values[var_name] = value
            elif a.target.kind == "real" and isinstance(value, (int, float)):
                values[a.target.name] = (float(value) - a.offset) / a.scale
            else:
                values[a.target.name] = value
        start_values[name] = values
    input_targets: dict[str, tuple[str, float, float]] = {}
    for full in driven:
        comp, var = full.split(".", 1)
        a = aliases.get(comp, {}).get(var)
        if a is not None:   # fmu = (interface - offset) / scale
            input_targets[full] = (f"{comp}.{a.target.name}", 1.0 / a.scale, -a.offset / a.scale)

    order = derive_order(spec)
    if exp.order:
        unknown = [o for o in exp.order if o not in spec.components]
        missing = [n for n in spec.components if n not in exp.order]
        for o in unknown:
            problems.append(f"experiment.order names unknown component {o!r}" + _suggest(o, list(spec.components)))
        if missing:
            problems.append(f"experiment.order misses {', '.join(missing)} (list every component once)")
        if len(set(exp.order)) != len(exp.order):
            problems.append("experiment.order lists a component twice")

    if spec.outputs.interval is not None and exp.step > 0:
        r = spec.outputs.interval / exp.step
        if spec.outputs.interval <= 0 or abs(r - round(r)) > 1e-9 * max(1.0, r):
            problems.append(f"outputs.interval {spec.outputs.interval:g} s is not a positive multiple of the step "
                            f"{exp.step:g} s")
    all_names = [f"{c}.{v}" for c, vs in variables.items() for v in vs]
    for pattern in spec.outputs.variables:
        if pattern == "*":
            continue
        exact = split_name(pattern)
        if exact and exact[0] in variables and exact[1] in variables[exact[0]] and \
                variables[exact[0]][exact[1]].kind not in ("real", "int", "bool"):
            problems.append(f"outputs.variables: {pattern!r} is of type {variables[exact[0]][exact[1]].type}, "
                            "which cannot be recorded (record Real, Integer or Boolean variables)")
            continue
        if not any(fnmatch.fnmatchcase(n, pattern) for n in all_names) and len(variables) == len(spec.components):
            problems.append(f"outputs.variables: {pattern!r} matches no variable" + _suggest(pattern, all_names))

    if problems:
        prefix = f"{spec.path}: " if spec.path else ""
        raise ValidationError([prefix + p for p in problems])
    return ResolvedSystem(spec=spec, variables=variables, infos=infos, order=order,
                          connections=resolved_connections, aliases=aliases, start_values=start_values,
                          input_targets=input_targets, output_bounds=output_bounds)


def _effective_connection(c: Connection, src: Variable, dst: Variable, spec: SystemSpec,
                          infos: dict[str, FmuInfo], aliases: dict[str, dict],
                          problems: list[str]) -> Connection | None:
    """The connection between the FMUs' own variables with all transforms composed.

    value_to = scale * value_from + offset, where value_from passes through the source's mapping
    (to interface units), the unit conversion between the two sides, the connection's explicit
    scale/offset, and the target's mapping (back to the FMU's own units).
    """
    from .units import UnitMismatch, conversion, lookup

    sc, sv = split_name(c.source)
    tc, tv = split_name(c.target)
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
                su, ou = conversion(u_src, u_dst)
            except UnitMismatch as exc:
                problems.append(f"connection {c.source!r} -> {c.target!r}{spec.where(c.target)}: unit dimension "
                                f"mismatch: {exc}")
                return None
            scale, offset = su * scale, su * offset + ou
    scale, offset = c.scale * scale, c.scale * offset + c.offset
    a_dst = aliases.get(tc, {}).get(tv)
    if a_dst is not None:
        scale, offset = scale / a_dst.scale, (offset - a_dst.offset) / a_dst.scale
    src_real = f"{sc}.{a_src.target.name}" if a_src is not None else c.source
    dst_real = f"{tc}.{a_dst.target.name}" if a_dst is not None else c.target
    return Connection(src_real, dst_real, scale, offset)


def _value_fits(var: Variable, value: Any) -> bool:
    if var.kind == "real":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if var.kind == "int":
        return isinstance(value, int) and not isinstance(value, bool) or \
            (isinstance(value, float) and value.is_integer())
    if var.kind == "bool":
        return isinstance(value, bool) or value in (0, 1)
    if var.kind == "string":
        return isinstance(value, str)
    return False
