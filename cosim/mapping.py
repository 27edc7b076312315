"""Published interfaces and name/unit mappings, so another tool's FMU can stand in for ours.

An *interface* (TOML) lists the variables a component must offer: name, causality, unit,
meaning. A *mapping* says, for one FMU, which of its variables plays each interface variable:

    interface = "cabin_plant"                        # entry point in cosim.interfaces, or a path
    [variables]
    stroke_fl = "s1"                                 # rename; units convert automatically
    cabin_pitch = { name = "theta", scale = -1.0 }   # interface = scale * fmu + offset
    road_front_left = { name = "zr1", unit = "mm" }  # the FMU's unit when it declares none

In the system file the component then answers to the interface names (``plant.stroke_fl``);
connections, inputs, start values and recorded columns use them, converted on the way.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path

from .errors import CosimError, a
from .fmu import Variable
from .units import UnitDef, UnitMismatch, conversion, lookup


@dataclass(frozen=True)
class InterfaceVariable:
    name: str
    causality: str            # input | output | parameter
    unit: str | None
    type: str = "Real"
    description: str = ""
    sign: str = ""
    required: bool = True


@dataclass
class Interface:
    name: str
    variables: dict[str, InterfaceVariable]
    description: str = ""
    path: Path | None = None


def interface_names() -> list[str]:
    return sorted(ep.name for ep in entry_points(group="cosim.interfaces"))


def load_interface(ref: str | Path, base_dir: Path | None = None) -> Interface:
    """An interface by entry-point name (group ``cosim.interfaces``) or TOML path."""
    path: Path | None = None
    ref_s = str(ref)
    for ep in entry_points(group="cosim.interfaces"):
        if ep.name == ref_s:
            path = Path(ep.load()())
            break
    if path is None:
        p = Path(ref_s).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if not p.exists():
            known = interface_names()
            near = difflib.get_close_matches(ref_s, known, n=1)
            raise CosimError(f"unknown interface {ref_s!r}" + (f"; did you mean {near[0]!r}?" if near else "")
                             + f" (installed: {', '.join(known) or 'none'}; or give a path to an interface .toml)")
        path = p
    if path.is_dir():
        raise CosimError(f"{path} is a directory; give the interface .toml file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise CosimError(f"{path}: malformed TOML: {exc}") from None
    variables = {}
    for entry in data.get("variables", []):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
            raise CosimError(f"{path}: every [[variables]] entry needs name = \"...\"")
        v = InterfaceVariable(name=entry["name"], causality=entry.get("causality", "output"),
                              unit=entry.get("unit"), type=entry.get("type", "Real"),
                              description=entry.get("description", ""), sign=entry.get("sign", ""),
                              required=bool(entry.get("required", True)))
        variables[v.name] = v
    return Interface(name=data.get("name", path.stem), variables=variables,
                     description=data.get("description", ""), path=path)


@dataclass(frozen=True)
class MappedVariable:
    """One interface name played by an FMU variable: interface = scale * fmu + offset."""

    alias: str
    target: str
    scale: float = 1.0
    offset: float = 0.0
    unit: str | None = None   # the FMU variable's unit, if the mapping declares it


@dataclass
class Mapping:
    variables: dict[str, MappedVariable] = field(default_factory=dict)
    interface: str | None = None
    path: Path | None = None


def parse_mapping(data: dict, *, path: Path | None = None) -> Mapping:
    """Mapping from a parsed TOML table (a file, or a component's inline ``mapping`` table)."""
    problems = []
    where = f"{path}: " if path else ""
    table = data.get("variables", {k: v for k, v in data.items() if k != "interface"})
    if not isinstance(table, dict):
        raise CosimError(f"{where}[variables] must be a table of interface_name = \"fmu_name\" entries")
    out: dict[str, MappedVariable] = {}
    for alias, spec in table.items():
        if isinstance(spec, str):
            out[alias] = MappedVariable(alias, spec)
        elif isinstance(spec, dict) and isinstance(spec.get("name"), str):
            extra = set(spec) - {"name", "scale", "offset", "unit"}
            if extra:
                problems.append(f"{where}mapping of {alias!r}: unknown keys {', '.join(sorted(extra))} "
                                "(known: name, scale, offset, unit)")
            scale = spec.get("scale", 1.0)
            offset = spec.get("offset", 0.0)
            if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                       for x in (scale, offset)) or scale == 0:
                problems.append(f"{where}mapping of {alias!r}: scale must be a non-zero number and offset a number")
                continue
            out[alias] = MappedVariable(alias, spec["name"], float(scale), float(offset), spec.get("unit"))
        else:
            problems.append(f"{where}mapping of {alias!r} must be \"fmu_name\" or {{ name = \"fmu_name\", "
                            "scale = ..., offset = ..., unit = ... }}")
    if problems:
        raise CosimError("; ".join(problems))
    return Mapping(variables=out, interface=data.get("interface"), path=path)


def load_mapping(ref: str | dict, base_dir: Path) -> Mapping:
    if isinstance(ref, dict):
        return parse_mapping(ref)
    path = Path(ref).expanduser()
    if not path.is_absolute():
        path = base_dir / path
    if not path.exists():
        raise CosimError(f"mapping file not found: {path} (paths are relative to the system file)")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise CosimError(f"{path}: malformed TOML: {exc} (fix the syntax at that line)") from None
    except UnicodeDecodeError as exc:
        raise CosimError(f"{path}: not a UTF-8 text file (byte {exc.start}); a mapping file is TOML text") from None
    return parse_mapping(data, path=path)


@dataclass(frozen=True)
class Alias:
    """What the master needs to route an interface name: the real variable and the transform."""

    target: Variable
    scale: float      # interface value = scale * fmu value + offset
    offset: float
    unit: str | None = None   # a unit the mapping declares (used when there is no interface)


def resolve_aliases(component: str, mapping: Mapping, variables: dict[str, Variable],
                    units: dict[str, UnitDef], interface: Interface | None,
                    problems: list[str]) -> dict[str, Alias]:
    """Check a mapping against an FMU's variables and build the alias table (problems appended)."""
    aliases: dict[str, Alias] = {}
    for alias, m in mapping.variables.items():
        where = f"components.{component}.mapping: {alias!r} -> {m.target!r}"
        var = variables.get(m.target)
        if var is None:
            near = difflib.get_close_matches(m.target, list(variables), n=3, cutoff=0.5)
            problems.append(f"{where}: the FMU has no variable {m.target!r}"
                            + (f"; did you mean {', '.join(map(repr, near))}?" if near else ""))
            continue
        if alias in variables and alias != m.target:
            problems.append(f"{where}: {alias!r} is already a variable of the FMU; map it to itself or pick another name")
            continue
        scale, offset = m.scale, m.offset
        iface_var = interface.variables.get(alias) if interface else None
        if interface is not None and iface_var is None:
            near = difflib.get_close_matches(alias, list(interface.variables), n=1)
            problems.append(f"{where}: {alias!r} is not in interface {interface.name!r}"
                            + (f"; did you mean {near[0]!r}?" if near else ""))
            continue
        if iface_var is not None and var.kind == "real":
            fmu_unit = m.unit or var.unit
            if iface_var.unit and fmu_unit and fmu_unit != iface_var.unit:
                src, dst = lookup(fmu_unit, units), lookup(iface_var.unit)
                if src is None or dst is None:
                    if m.scale == 1.0 and m.offset == 0.0:
                        problems.append(f"{where}: cannot convert unit {fmu_unit!r} to {iface_var.unit!r} "
                                        "(unknown unit; give scale/offset explicitly)")
                        continue
                else:
                    try:
                        su, ou = conversion(src, dst)
                    except UnitMismatch as exc:
                        problems.append(f"{where}: unit dimension mismatch: {exc}")
                        continue
                    scale, offset = m.scale * su, m.scale * ou + m.offset
            if iface_var.causality in ("input", "output") and var.causality != iface_var.causality:
                problems.append(f"{where}: the interface needs {a(iface_var.causality)}, {m.target!r} is "
                                f"{a(var.causality)}")
                continue
        aliases[alias] = Alias(target=var, scale=scale, offset=offset,
                               unit=m.unit if iface_var is None else None)
    return aliases


def alias_variable(alias: str, a: Alias, interface: Interface | None) -> Variable:
    """The Variable the rest of the system sees under the interface name."""
    v = a.target
    if interface and alias in interface.variables:
        unit = interface.variables[alias].unit
    else:   # no interface: the unit the mapping declares for the FMU variable, else the FMU's own
        unit = a.unit or v.unit
    return Variable(name=alias, value_reference=v.value_reference, type=v.type, kind=v.kind,
                    causality=v.causality, variability=v.variability, initial=v.initial, start=v.start,
                    unit=unit, description=v.description)


# ---------------------------------------------------------------------------------------------
# cosim check
# ---------------------------------------------------------------------------------------------

def check_against_interface(variables: dict[str, Variable], units: dict[str, UnitDef], interface: Interface,
                            mapping: Mapping | None) -> tuple[list[str], list[str], dict[str, str]]:
    """(problems, notes, best guesses) of an FMU against an interface, optionally through a mapping."""
    problems: list[str] = []
    notes: list[str] = []
    guesses: dict[str, str] = {}
    mapped = mapping.variables if mapping else {}
    used = set()
    for name, iv in interface.variables.items():
        m = mapped.get(name)
        target = m.target if m else name
        var = variables.get(target)
        if var is None:
            candidates = [v for v in variables.values() if v.causality == iv.causality]
            near = difflib.get_close_matches(name, [v.name for v in candidates], n=1, cutoff=0.4)
            if near:
                guesses[name] = near[0]
            label = "missing" if iv.required else "missing (optional)"
            (problems if iv.required else notes).append(
                f"{label}: {iv.causality} {name!r} [{iv.unit or '-'}] {iv.description}"
                + (f" — maybe {near[0]!r}?" if near else ""))
            continue
        used.add(target)
        if iv.causality in ("input", "output") and var.causality != iv.causality:
            problems.append(f"wrong causality: {name!r} must be {a(iv.causality)}; {target!r} is {a(var.causality)}")
        fmu_unit = (m.unit if m and m.unit else None) or var.unit
        if iv.unit and fmu_unit and fmu_unit != iv.unit:
            src, dst = lookup(fmu_unit, units), lookup(iv.unit)
            if src is None or dst is None:
                if not (m and (m.scale != 1.0 or m.offset != 0.0)):
                    problems.append(f"unit: {name!r} is in {fmu_unit!r}, the interface wants {iv.unit!r}, and "
                                    "the unit is unknown (give scale/offset in the mapping)")
            else:
                try:
                    s, o = conversion(src, dst)
                    notes.append(f"unit: {name!r} converts from {fmu_unit} to {iv.unit} (× {s:g}"
                                 + (f" + {o:g}" if o else "") + ")")
                except UnitMismatch as exc:
                    problems.append(f"unit dimension mismatch: {name!r}: {exc}")
        elif iv.unit and not fmu_unit:
            notes.append(f"unit: {target!r} declares no unit; assumed {iv.unit} (declare unit = ... in the mapping "
                         "if it is not)")
    extra = [v for v in variables.values() if v.causality in ("input", "output") and v.name not in used]
    for v in extra:
        notes.append(f"extra {v.causality}: {v.name!r} [{v.unit or '-'}] is not part of the interface")
    return problems, notes, guesses


def starter_mapping(interface: Interface, variables: dict[str, Variable], guesses: dict[str, str]) -> str:
    """A mapping file for the FMU author to complete: every interface name with the best guess."""
    lines = [f"# mapping of this FMU onto interface {interface.name!r}: interface = scale * fmu + offset",
             "# complete the names marked TODO; units convert automatically where both sides declare them",
             f'interface = "{interface.name}"', "", "[variables]"]
    for name, iv in interface.variables.items():
        if name in variables:
            target, todo = name, ""
        elif name in guesses:
            target, todo = guesses[name], "   # guessed: check"
        else:
            target, todo = "TODO", "   # TODO: which FMU variable?"
        lines.append(f'{name} = "{target}"{todo}   # {iv.causality}, {iv.unit or "-"}: {iv.description}')
    return "\n".join(lines) + "\n"
