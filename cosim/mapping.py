"""Published interfaces and name/unit mappings, so another tool's FMU can stand in for ours.

An *interface* (TOML) lists the variables a component must offer: name, causality, unit,
meaning, and optionally a plausible range, words that help guessing (``keywords``), properties
a mapping may state, and the behavioural expectations ``cosim check --probe`` tests
(``[probe]``, see cosim.probe). A *mapping* says, for one FMU, which of its variables plays each
interface variable:

    interface = "cabin_plant"                        # entry point in cosim.interfaces, or a path
    [variables]
    stroke_fl = "s1"                                 # rename; units convert automatically
    cabin_pitch = { name = "theta", scale = -1.0 }   # interface = scale * fmu + offset
    road_front_left = { name = "zr1", unit = "mm" }  # the FMU's unit when it declares none
    stroke_fr = { name = "s2", confirmed = false }   # a guess: a problem until someone checks it
    [properties]
    free_travel = 0.04                               # facts about the plant the interface asks for

In the system file the component then answers to the interface names (``plant.stroke_fl``);
connections, inputs, start values and recorded columns use them, converted on the way.

``resolve`` is the one resolver: ``cosim check`` and ``validate``/``run`` both call it, so the same
mistake gives the same message. It can not pass a mapping it cannot vouch for: an unknown unit
(with or without a scale), a dimension mismatch, a variable without a unit where the interface
has one, one FMU variable playing two names, and unconfirmed guesses are all problems.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Callable

from .errors import CosimError, ValidationError
from .errors import a as _a
from .fmu import Variable
from .units import KNOWN_UNITS, UnitDef, UnitMismatch, conversion, lookup

#: What a starter mapping writes for a name nobody has mapped yet.
TODO = "TODO"
_ENTRY_KEYS = ("name", "scale", "offset", "unit", "confirmed")
_KINDS = {"Real": "real", "Float64": "real", "Integer": "int", "Boolean": "bool", "String": "string"}


@dataclass(frozen=True)
class InterfaceVariable:
    name: str
    causality: str            # input | output | parameter
    unit: str | None
    type: str = "Real"
    description: str = ""
    sign: str = ""
    required: bool = True
    keywords: tuple[str, ...] = ()                 # other words tools use for it (guessing)
    range: tuple[float, float] | None = None       # plausible values, interface unit (run-time guards)
    range_reason: str = ""


@dataclass(frozen=True)
class InterfaceProperty:
    """A fact about the component a mapping may state (``[properties]``), e.g. a free travel."""

    name: str
    type: str = "Real"        # Real | Boolean
    unit: str | None = None
    description: str = ""


@dataclass
class Interface:
    name: str
    variables: dict[str, InterfaceVariable]
    description: str = ""
    path: Path | None = None
    properties: dict[str, InterfaceProperty] = field(default_factory=dict)
    probe: dict[str, Any] = field(default_factory=dict)   # [probe] table, read by cosim.probe


def interface_names() -> list[str]:
    return sorted(ep.name for ep in entry_points(group="cosim.interfaces"))


def _interface_path(ref: str, base_dir: Path | None) -> Path:
    for ep in entry_points(group="cosim.interfaces"):
        if ep.name == ref:
            return Path(ep.load()())
    p = Path(ref).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    if not p.exists():
        known = interface_names()
        near = difflib.get_close_matches(ref, known, n=1)
        raise CosimError(f"unknown interface {ref!r}" + (f"; did you mean {near[0]!r}?" if near else "")
                         + f" (installed: {', '.join(known) or 'none'}; or give a path to an interface .toml)")
    if p.is_dir():
        raise CosimError(f"{p} is a directory; give the interface .toml file")
    return p


def _is_text(v: Any) -> bool:
    return isinstance(v, str)


def _is_texts(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


#: what each key of an interface file may hold: the one place its format is checked (value test, wording)
_INTERFACE_KEYS: dict[str, dict[str, tuple[Callable[[Any], bool], str]]] = {
    "": {"name": (_is_text, "a string"), "version": (_is_text, "a string"), "description": (_is_text, "a string"),
         "variables": (lambda v: isinstance(v, list), "an array of tables ([[variables]])"),
         "properties": (lambda v: isinstance(v, list), "an array of tables ([[properties]])"),
         "probe": (lambda v: isinstance(v, dict), "a table ([probe])")},
    "variables": {"name": (_is_text, "a string"),
                  "causality": (lambda v: v in ("input", "output", "parameter"), '"input", "output" or "parameter"'),
                  "unit": (_is_text, "a unit name (a string)"),
                  "type": (lambda v: v in _KINDS, " or ".join(f'"{k}"' for k in _KINDS)),
                  "description": (_is_text, "a string"), "sign": (_is_text, "a string"),
                  "required": (lambda v: isinstance(v, bool), "true or false"),
                  "keywords": (_is_texts, "a list of strings"),
                  "range": (lambda v: True, "[low, high]"),   # checked by _range
                  "range_reason": (_is_text, "a string")},
    "properties": {"name": (_is_text, "a string"), "type": (lambda v: v in ("Real", "Boolean"), '"Real" or "Boolean"'),
                   "unit": (_is_text, "a unit name (a string)"), "description": (_is_text, "a string")},
}


def _interface_problems(data: dict, path: Path) -> list[str]:
    """Every key of an interface file that is unknown or holds the wrong kind of value, one line each."""
    out = _table_problems(data, "", f"{path}")
    for section in ("variables", "properties"):
        entries = data.get(section)
        for i, entry in enumerate(entries if isinstance(entries, list) else []):
            where = f"{path}: [[{section}]] #{i + 1}"
            if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
                out.append(f"{where} needs name = \"...\"")
            else:
                out.extend(_table_problems(entry, section, f"{where} ({entry['name']!r})"))
    return out


def _table_problems(table: dict, section: str, where: str) -> list[str]:
    rules, out = _INTERFACE_KEYS[section], []
    for key, value in table.items():
        if key not in rules:
            near = difflib.get_close_matches(key, list(rules), n=1)
            out.append(f"{where}: unknown key {key!r}" + (f"; did you mean {near[0]!r}?" if near else "")
                       + f" (known: {', '.join(rules)})")
        elif not rules[key][0](value):
            out.append(f"{where}: {key} must be {rules[key][1]}")
    return out


def _range(entry: dict, path: Path) -> tuple[float, float] | None:
    r = entry.get("range")
    if r is None:
        return None
    ok = isinstance(r, list) and len(r) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                      and math.isfinite(x) for x in r) and r[0] < r[1]
    if not ok:
        raise CosimError(f"{path}: variable {entry['name']!r}: range must be [low, high] with low < high")
    return float(r[0]), float(r[1])


def load_interface(ref: str | Path, base_dir: Path | None = None) -> Interface:
    """An interface by entry-point name (group ``cosim.interfaces``) or TOML path."""
    path = _interface_path(str(ref), base_dir)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise CosimError(f"{path}: malformed TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise CosimError(f"{path}: not a UTF-8 text file (byte {exc.start}); an interface file is TOML text") from None
    if problems := _interface_problems(data, path):
        raise ValidationError(problems)
    variables = {}
    for entry in data.get("variables", []):
        v = InterfaceVariable(name=entry["name"], causality=entry.get("causality", "output"),
                              unit=entry.get("unit"), type=entry.get("type", "Real"),
                              description=entry.get("description", ""), sign=entry.get("sign", ""),
                              required=bool(entry.get("required", True)),
                              keywords=tuple(entry.get("keywords", ())), range=_range(entry, path),
                              range_reason=entry.get("range_reason", ""))
        variables[v.name] = v
    properties = {}
    for entry in data.get("properties", []):
        properties[entry["name"]] = InterfaceProperty(entry["name"], entry.get("type", "Real"), entry.get("unit"),
                                                      entry.get("description", ""))
    return Interface(name=data.get("name", path.stem), variables=variables, description=data.get("description", ""),
                     path=path, properties=properties, probe=dict(data.get("probe", {})))


@dataclass(frozen=True)
class MappedVariable:
    """One interface name played by an FMU variable: interface = scale * fmu + offset."""

    alias: str
    target: str
    scale: float = 1.0
    offset: float = 0.0
    unit: str | None = None   # the FMU variable's unit, if the mapping declares it
    confirmed: bool = True    # False: a guess nobody has checked yet (a problem until edited)


@dataclass
class Mapping:
    variables: dict[str, MappedVariable] = field(default_factory=dict)
    interface: str | None = None
    path: Path | None = None
    properties: dict[str, Any] = field(default_factory=dict)


def _entry(alias: str, spec: Any, where: str, problems: list[str]) -> MappedVariable | None:
    if isinstance(spec, str):
        return MappedVariable(alias, spec)
    if not (isinstance(spec, dict) and isinstance(spec.get("name"), str)):
        problems.append(f"{where}mapping of {alias!r} must be \"fmu_name\" or {{ name = \"fmu_name\", "
                        "scale = ..., offset = ..., unit = ... }")
        return None
    extra = set(spec) - set(_ENTRY_KEYS)
    if extra:
        problems.append(f"{where}mapping of {alias!r}: unknown keys {', '.join(sorted(extra))} "
                        f"(known: {', '.join(_ENTRY_KEYS)})")
    scale, offset = spec.get("scale", 1.0), spec.get("offset", 0.0)
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
               for x in (scale, offset)) or scale == 0:
        problems.append(f"{where}mapping of {alias!r}: scale must be a non-zero number and offset a number")
        return None
    confirmed = spec.get("confirmed", True)
    if not isinstance(confirmed, bool):
        problems.append(f"{where}mapping of {alias!r}: confirmed must be true or false")
        return None
    unit = spec.get("unit")
    if unit is not None and not isinstance(unit, str):
        problems.append(f"{where}mapping of {alias!r}: unit must be a unit name like \"mm\"")
        return None
    return MappedVariable(alias, spec["name"], float(scale), float(offset), unit, confirmed)


def parse_mapping(data: dict, *, path: Path | None = None) -> Mapping:
    """Mapping from a parsed TOML table (a file, or a component's inline ``mapping`` table)."""
    problems: list[str] = []
    where = f"{path}: " if path else ""
    table = data.get("variables", {k: v for k, v in data.items() if k not in ("interface", "properties")})
    if not isinstance(table, dict):
        raise CosimError(f"{where}[variables] must be a table of interface_name = \"fmu_name\" entries")
    properties = data.get("properties", {})
    if not isinstance(properties, dict):
        raise CosimError(f"{where}[properties] must be a table of name = value")
    out: dict[str, MappedVariable] = {}
    for alias, spec in table.items():
        entry = _entry(alias, spec, where, problems)
        if entry is not None:
            out[alias] = entry
    if problems:
        raise CosimError("; ".join(problems))
    return Mapping(variables=out, interface=data.get("interface"), path=path, properties=dict(properties))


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


def mapping_interface(mapping: Mapping, base_dir: Path) -> Interface | None:
    """The interface a mapping names (relative paths from the mapping file's folder), or None."""
    if not mapping.interface:
        return None
    return load_interface(mapping.interface, mapping.path.parent if mapping.path else base_dir)


# ---------------------------------------------------------------------------------------------
# the resolver (cosim check and validate/run)
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Alias:
    """What the master needs to route an interface name: the real variable and the transform."""

    target: Variable
    scale: float      # interface value = scale * fmu value + offset
    offset: float
    unit: str | None = None   # a unit the mapping declares (used when there is no interface)


@dataclass
class Resolution:
    """The alias table of one FMU under a mapping, with every problem and note found on the way."""

    aliases: dict[str, Alias] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    interface: Interface | None = None


def _same_unit(a: UnitDef, b: UnitDef) -> bool:
    return a.exponents == b.exponents and math.isclose(a.factor, b.factor, rel_tol=1e-12) and a.offset == b.offset


def _unknown_unit(unit: str, units: dict[str, UnitDef]) -> str:
    near = difflib.get_close_matches(unit, list(KNOWN_UNITS) + list(units), n=1, cutoff=0.5)
    return (f"unknown unit {unit!r}" + (f" (did you mean {near[0]!r}?)" if near else "")
            + ": neither the FMU's unit definitions nor cosim's common units know it; write a known unit "
            "name (mm, deg/s, kN, ...) in the mapping")


def _fmu_unit(m: MappedVariable, var: Variable, units: dict[str, UnitDef], where: str,
              problems: list[str], notes: list[str]) -> tuple[bool, str | None]:
    """(ok, the unit of the FMU variable): the FMU's own, or the mapping's where the FMU's says nothing."""
    if m.unit is None:
        return True, var.unit
    declared = lookup(var.unit, units) if var.unit else None
    given = lookup(m.unit, units)
    if given is None:
        problems.append(f"{where}: {_unknown_unit(m.unit, units)}")
        return False, None
    if var.unit and declared is None:
        notes.append(f"{where}: the FMU's unit {var.unit!r} is unknown; the mapping's {m.unit!r} is used")
    elif declared is not None and not _same_unit(declared, given):
        problems.append(f"{where}: the mapping says unit {m.unit!r} but the FMU declares {var.unit!r} for "
                        f"{var.name!r}; remove unit (the FMU's {var.unit} converts automatically; if the FMU's "
                        "declaration is wrong, correct it with scale)")
        return False, None
    return True, m.unit


def _unit_transform(iv: InterfaceVariable, var: Variable, fmu_unit: str | None, units: dict[str, UnitDef],
                    where: str, problems: list[str], notes: list[str]) -> tuple[float, float] | None:
    """(scale, offset) from the FMU's unit to the interface's; None (problem noted) when impossible."""
    if not iv.unit or iv.unit == "1":
        return 1.0, 0.0
    if not fmu_unit:
        problems.append(f"{where}: {var.name!r} declares no unit and the mapping gives none; the interface wants "
                        f"{iv.unit}: say which (unit = \"{iv.unit}\" if its values are in {iv.unit})")
        return None
    if fmu_unit == iv.unit:
        return 1.0, 0.0
    src, dst = lookup(fmu_unit, units), lookup(iv.unit)
    if src is None or dst is None:
        problems.append(f"{where}: {_unknown_unit(fmu_unit if src is None else iv.unit, units)}")
        return None
    try:
        s, o = conversion(src, dst, relative=var.relative)
    except UnitMismatch as exc:
        problems.append(f"{where}: unit dimension mismatch: {exc}")
        return None
    notes.append(f"unit: {iv.name!r} converts from {fmu_unit} to {iv.unit} (× {s:g}" + (f" + {o:g}" if o else "") + ")")
    return s, o


def _resolve_entry(m: MappedVariable, variables: dict[str, Variable], units: dict[str, UnitDef],
                   interface: Interface | None, res: Resolution) -> None:
    where = f"{m.alias!r} -> {m.target!r}"
    iv = interface.variables.get(m.alias) if interface else None
    if interface is not None and iv is None:
        near = difflib.get_close_matches(m.alias, list(interface.variables), n=1)
        res.problems.append(f"{m.alias!r} is not in interface {interface.name!r}"
                            + (f"; did you mean {near[0]!r}?" if near else ""))
        return
    if m.target in (TODO, ""):
        res.problems.append(f"{m.alias!r} is not mapped yet ({m.target or 'empty'}): name the FMU variable that plays "
                            "it" + (f" ({iv.causality}, {iv.unit or '-'}: {iv.description})" if iv else ""))
        return
    var = variables.get(m.target)
    if var is None:
        near = _near_variables(m.target, variables, iv)
        res.problems.append(f"{where}: the FMU has no variable {m.target!r}"
                            + (f"; did you mean {', '.join(map(repr, near))}?" if near else ""))
        return
    if m.alias in variables and m.alias != m.target:
        res.problems.append(f"{where}: {m.alias!r} is already a variable of the FMU; map it to itself or pick "
                            "another name")
        return
    if not m.confirmed:
        res.problems.append(f"{where}: unconfirmed guess (confirmed = false): check that {m.target!r} "
                            f"({var.description or 'no description'}) is the "
                            + (f"{iv.description} [{iv.unit or '-'}, {iv.sign or 'sign as the interface'}]" if iv
                               else "variable meant") + ", then delete confirmed = false")
    ok, fmu_unit = _fmu_unit(m, var, units, where, res.problems, res.notes)
    scale, offset = m.scale, m.offset
    if not ok:   # the name still resolves (the problem is reported once, not again by every use of it)
        res.aliases[m.alias] = Alias(target=var, scale=scale, offset=offset)
        return
    if iv is not None:
        if iv.causality in ("input", "output") and var.causality != iv.causality:
            res.problems.append(f"{where}: the interface needs {_a(iv.causality)}, {m.target!r} is {_a(var.causality)}")
            return
        if _KINDS.get(iv.type, "real") != var.kind:
            res.problems.append(f"{where}: the interface needs {_a(iv.type)} variable, {m.target!r} is of type {var.type}")
            return
        if var.kind == "real":
            tf = _unit_transform(iv, var, fmu_unit, units, where, res.problems, res.notes)
            if tf is None:
                res.aliases[m.alias] = Alias(target=var, scale=scale, offset=offset)
                return
            scale, offset = m.scale * tf[0], m.scale * tf[1] + m.offset
    res.aliases[m.alias] = Alias(target=var, scale=scale, offset=offset, unit=m.unit if iv is None else None)


def _near_variables(name: str, variables: dict[str, Variable], iv: InterfaceVariable | None) -> list[str]:
    pool = [v.name for v in variables.values() if iv is None or v.causality == iv.causality] or list(variables)
    return difflib.get_close_matches(name, pool, n=3, cutoff=0.5)


def _entries(mapping: Mapping | None, variables: dict[str, Variable],
             interface: Interface | None) -> dict[str, MappedVariable]:
    """The mapping's entries plus, under an interface, every interface name the FMU has by itself."""
    entries = dict(mapping.variables) if mapping else {}
    if interface is not None:
        for name in interface.variables:
            if name not in entries and name in variables:
                entries[name] = MappedVariable(name, name)
    return entries


def resolve(mapping: Mapping | None, variables: dict[str, Variable], units: dict[str, UnitDef],
            interface: Interface | None) -> Resolution:
    """Every interface name (or mapped name) of one FMU: its variable, transform, problems and notes."""
    res = Resolution(interface=interface)
    entries = _entries(mapping, variables, interface)
    for m in entries.values():
        _resolve_entry(m, variables, units, interface, res)
    by_target: dict[str, list[str]] = {}
    for m in entries.values():
        if m.target in variables:
            by_target.setdefault(m.target, []).append(m.alias)
    for target, names in by_target.items():
        if len(names) > 1:
            res.problems.append(f"{target!r} plays {' and '.join(map(repr, names))}: one FMU variable can play only "
                                "one interface name (which one is it?)")
    if interface is not None:
        for name, iv in interface.variables.items():
            if name not in entries:
                label = "missing" if iv.required else "missing (optional)"
                (res.problems if iv.required else res.notes).append(
                    f"{label}: {iv.causality} {name!r} [{iv.unit or '-'}] {iv.description}")
        res.problems.extend(_property_problems(mapping, interface))
    return res


def _property_problems(mapping: Mapping | None, interface: Interface) -> list[str]:
    out = []
    for key, value in (mapping.properties if mapping else {}).items():
        prop = interface.properties.get(key)
        if prop is None:
            near = difflib.get_close_matches(key, list(interface.properties), n=1)
            out.append(f"properties.{key} is not a property of interface {interface.name!r}"
                       + (f"; did you mean {near[0]!r}?" if near else "")
                       + f" (properties: {', '.join(interface.properties) or 'none'})")
        elif prop.type == "Boolean" and not isinstance(value, bool):
            out.append(f"properties.{key} must be true or false ({prop.description})")
        elif prop.type == "Real" and (isinstance(value, bool) or not isinstance(value, (int, float))
                                      or not math.isfinite(value)):
            out.append(f"properties.{key} must be a number in {prop.unit or '1'} ({prop.description})")
    return out


def alias_variable(alias: str, a: Alias, interface: Interface | None) -> Variable:
    """The Variable the rest of the system sees under the interface name."""
    v = a.target
    if interface and alias in interface.variables:
        unit = interface.variables[alias].unit
    else:   # no interface: the unit the mapping declares for the FMU variable, else the FMU's own
        unit = a.unit or v.unit
    # (the FMU's min/max are in its units: the interface's ranges bound aliases, plausibility_bounds)
    return replace(v, name=alias, unit=unit, min=None, max=None)   # an array stays an array (shape, sizes)


def plausibility_bounds(component: str, aliases: dict[str, Alias],
                        interface: Interface | None) -> dict[str, tuple[float, float, str]]:
    """The interface's plausible ranges of a component's outputs, for the master's run-time guards.

    ``{"comp.interface_name": (low, high, source)}`` in the interface's units: the master converts
    them through the mapping (cosim.plan), so a stroke range of +-0.15 m bounds an FMU stroke in mm
    at +-150, and its "implausible" message names the interface name and unit.
    """
    out: dict[str, tuple[float, float, str]] = {}
    if interface is None:
        return out
    for name, a in aliases.items():
        iv = interface.variables.get(name)
        if iv is None or iv.range is None or a.target.causality != "output" or a.target.kind != "real":
            continue
        source = (f"{interface.name} interface range {iv.range[0]:g} to {iv.range[1]:g}"
                  + (f" {iv.unit}" if iv.unit else "") + (f": {iv.range_reason}" if iv.range_reason else "")
                  + "; guards = false on the component turns it off")
        out[f"{component}.{name}"] = (iv.range[0], iv.range[1], source)
    return out


# ---------------------------------------------------------------------------------------------
# cosim check: coverage, extras, guesses, starter mapping
# ---------------------------------------------------------------------------------------------

def check_against_interface(variables: dict[str, Variable], units: dict[str, UnitDef], interface: Interface,
                            mapping: Mapping | None) -> tuple[list[str], list[str], dict[str, "Guess"]]:
    """(problems, notes, guesses) of an FMU against an interface, optionally through a mapping."""
    res = resolve(mapping, variables, units, interface)
    notes = list(res.notes)
    used = {a.target.name for a in res.aliases.values()}
    if mapping:
        used |= {m.target for m in mapping.variables.values()}
    for v in variables.values():
        if v.causality in ("input", "output") and v.name not in used:
            notes.append(f"extra {v.causality}: {v.name!r} [{v.unit or '-'}] is not part of the interface")
    unresolved = [n for n in interface.variables if n not in res.aliases]
    guesses = guess_mapping(interface, variables, units, unresolved, taken=used)
    problems = [p + (f" — guess: {guesses[name].target!r} (see the starter mapping)"
                     if (name := _missing_name(p)) in guesses else "") for p in res.problems]
    return problems, notes, guesses


def _missing_name(problem: str) -> str | None:
    m = re.match(r"missing: \w+ '([^']+)'", problem)
    return m.group(1) if m else None


@dataclass(frozen=True)
class Guess:
    target: str
    score: float
    shared: tuple[str, ...]       # the words name/description have in common
    unit: str | None = None       # a unit read from the description (the FMU declares none)
    flip: bool = False            # the description names the opposite direction (scale = -1?)


_STOP = {"the", "of", "at", "a", "an", "in", "on", "to", "from", "and", "or", "is", "by", "its", "for", "with",
         "sum", "over", "as", "be", "this", "that", "it"}
_OPPOSITE = {"up": "down", "down": "up", "left": "right", "right": "left", "forward": "backward",
             "backward": "forward", "extension": "compression", "compression": "extension"}


def _words(text: str) -> list[str]:
    text = re.sub(r"([a-z])([A-Z])", r"\1 \2", text or "")
    text = re.sub(r"([A-Za-z])(\d)|(\d)([A-Za-z])", lambda m: " ".join(g for g in m.groups() if g), text)
    return [w for w in re.split(r"[^a-z0-9]+", text.lower()) if w and w not in _STOP]


def _tokens(*texts: str, pairs: bool = True) -> set[str]:
    """Words of names and descriptions, plus the initials of adjacent word pairs (front left -> fl)."""
    out: set[str] = set()
    for text in texts:
        words = _words(text)
        out.update(words)
        if pairs:
            out.update(a[0] + b[0] for a, b in zip(words, words[1:], strict=False) if a.isalpha() and b.isalpha())
    return out


def _interface_tokens(iv: InterfaceVariable) -> tuple[set[str], set[str]]:
    """(name words, all words) of an interface variable; only its name's last two words give initials."""
    name = _tokens(iv.name.replace("_", " "), pairs=False)
    last = _words(iv.name.replace("_", " "))[-2:]
    if len(last) == 2 and all(w.isalpha() for w in last):
        name.add(last[0][0] + last[1][0])
    return name, name | _tokens(iv.description, " ".join(iv.keywords), pairs=False)


def _fmu_tokens(v: Variable) -> set[str]:
    """Words of an FMU variable; a legend in its description ("1 FL 2 FR 3 RL") names its own number only."""
    desc = v.description or ""
    legend = dict(re.findall(r"\b(\d+)\s*[=:]?\s*([A-Za-z]{2,3})\b", desc))
    number = re.search(r"(\d+)$", v.name)
    if len(legend) < 2 or number is None:
        return _tokens(v.name, desc)
    tokens = _tokens(v.name, re.sub(r"\b\d+\s*[=:]?\s*[A-Za-z]{2,3}\b", " ", desc))
    if number.group(1) in legend:
        tokens.add(legend[number.group(1)].lower())
    return tokens


def _unit_in(description: str | None) -> UnitDef | None:
    for m in re.finditer(r"[\[(]\s*([A-Za-z][A-Za-z0-9/.^*]*)\s*[\])]", description or ""):
        u = KNOWN_UNITS.get(m.group(1))
        if u is not None:
            return u
    return None


def _compatible(iv: InterfaceVariable, v: Variable, units: dict[str, UnitDef]) -> tuple[bool, UnitDef | None]:
    """Same causality and kind, and a unit of the same dimension (declared, or read from the description)."""
    if v.causality != iv.causality or v.kind != _KINDS.get(iv.type, "real"):
        return False, None
    want = lookup(iv.unit) if iv.unit else None
    have = lookup(v.unit, units) if v.unit else None
    described = None
    if have is None and not v.unit:
        described = have = _unit_in(v.description)
    if want is None or have is None:
        return not v.unit or have is not None or want is None, described
    return have.exponents == want.exponents, described


def _flipped(iv: InterfaceVariable, v: Variable) -> bool:
    mine = set(_words(iv.sign + " " + iv.description))
    theirs = set(_words(v.description or ""))
    return any(w in mine and _OPPOSITE[w] in theirs and w not in theirs for w in _OPPOSITE)


def _shared(mine: set[str], theirs: set[str]) -> set[str]:
    """Common words, one per word of theirs; an abbreviation of three letters or more counts (cab ~ cabin)."""
    out = set()
    for t in theirs:
        if t in mine:
            out.add(t)
        elif len(t) >= 3 and t.isalpha():
            longer = sorted(m for m in mine if m.startswith(t) and m.isalpha())
            if longer:
                out.add(longer[0])
    return out


def guess_mapping(interface: Interface, variables: dict[str, Variable], units: dict[str, UnitDef],
                  names: list[str], taken: set[str] | frozenset[str] = frozenset()) -> dict[str, Guess]:
    """Best guesses for ``names``: each FMU variable at most once, only of compatible causality and unit.

    A guess scores the words its name and description share with the interface variable's name,
    description and keywords (rare words weigh more, words of the interface name twice); the best
    pairs are taken first (ties in declaration order, so corners 1..4 follow fl, fr, rl, rr), and one
    FMU variable is never guessed for two names.
    """
    name_tokens, all_tokens = {}, {}
    for n in names:
        name_tokens[n], all_tokens[n] = _interface_tokens(interface.variables[n])
    df: dict[str, int] = {}
    for toks in all_tokens.values():
        for t in toks:
            df[t] = df.get(t, 0) + 1
    pairs = []
    order = {name: i for i, name in enumerate(variables)}
    for n in names:
        iv = interface.variables[n]
        for v in variables.values():
            if v.name in taken:
                continue
            ok, described = _compatible(iv, v, units)
            if not ok:
                continue
            shared = _shared(all_tokens[n], _fmu_tokens(v))
            if not shared:
                continue
            score = sum((2.0 if t in name_tokens[n] else 1.0) / df.get(t, 1) for t in shared)
            pairs.append((round(score, 3), order[v.name], n, v, tuple(sorted(shared)), described))
    guesses: dict[str, Guess] = {}
    used: set[str] = set()
    for score, _, n, v, common, described in sorted(pairs, key=lambda p: (-p[0], p[1])):
        if n in guesses or v.name in used or score < 0.6:
            continue
        words = tuple(w for w in common if len(w) > 2 or w in name_tokens[n])
        guesses[n] = Guess(v.name, score, words, described.name if described else None,
                           _flipped(interface.variables[n], v))
        used.add(v.name)
    return guesses


def starter_mapping(interface: Interface, variables: dict[str, Variable], guesses: dict[str, Guess],
                    mapping: Mapping | None = None, ref: str | None = None) -> str:
    """A mapping file for the FMU author to complete: every interface name, guesses marked unconfirmed.

    ``ref`` is how the file names the interface (an installed name, or a path from the mapping's folder).
    """
    lines = [f"# mapping of this FMU onto interface {interface.name!r}: interface = scale * fmu + offset",
             "# Replace every TODO. A guess has confirmed = false: check it (name, sign, unit), then delete",
             "# confirmed = false; `cosim check` counts it as a problem until then. Then run `cosim check --probe`.",
             f'interface = "{ref or interface.name}"', "", "[variables]"]
    given = mapping.variables if mapping else {}
    for name, iv in interface.variables.items():
        about = f"{iv.causality}, {iv.unit or '-'}: {iv.description}"
        if name in given:
            lines.append(f"{name} = {_entry_text(given[name])}   # {about}")
        elif name in variables:
            lines.append(f'{name} = "{name}"   # {about}')
        elif name in guesses:
            g = guesses[name]
            extra = (f', unit = "{g.unit}"' if g.unit else "") + (", scale = -1.0" if g.flip else "")
            why = f"guess from the words {', '.join(g.shared)}" + ("; its description names the opposite "
                                                                   "direction, hence scale = -1.0" if g.flip else "")
            lines.append(f'{name} = {{ name = "{g.target}"{extra}, confirmed = false }}   # {why}; {about}')
        else:
            lines.append(f'{name} = "{TODO}"   # {about}' + ("" if iv.required else " (optional: delete the line "
                                                                                 "if the FMU has none)"))
    if interface.properties:
        lines += ["", "[properties]   # facts about the plant the interface asks for (delete what does not apply)"]
        for p in interface.properties.values():
            lines.append(f"# {p.name} = ...   # {p.type}{', ' + p.unit if p.unit else ''}: {p.description}")
    return "\n".join(lines) + "\n"


def _entry_text(m: MappedVariable) -> str:
    if (m.scale, m.offset, m.unit, m.confirmed) == (1.0, 0.0, None, True):
        return f'"{m.target}"'
    parts = [f'name = "{m.target}"'] + ([f"scale = {m.scale!r}"] if m.scale != 1.0 else []) \
        + ([f"offset = {m.offset!r}"] if m.offset else []) + ([f'unit = "{m.unit}"'] if m.unit else []) \
        + ([] if m.confirmed else ["confirmed = false"])
    return "{ " + ", ".join(parts) + " }"


def _toml_scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


def mapping_toml(mapping: Mapping, interface_ref: str | None) -> str:
    """A mapping as a TOML file (e.g. inside an exported .ssp), entries exactly as parsed."""
    lines = ["# written by cosim (cosim.mapping.mapping_toml)"]
    if interface_ref:
        lines.append(f"interface = {_toml_scalar(interface_ref)}")
    lines += ["", "[variables]"] + [f"{alias} = {_entry_text(m)}" for alias, m in mapping.variables.items()]
    if mapping.properties:
        lines += ["", "[properties]"] + [f"{k} = {_toml_scalar(v)}" for k, v in mapping.properties.items()]
    return "\n".join(lines) + "\n"
