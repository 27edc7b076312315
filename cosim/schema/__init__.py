"""The system file's keys in one table (types, defaults, one-line docs); checking and the README derive from it.

A file format is a :class:`Document` of :class:`Section` s; a section is a tuple of :class:`Key` s
plus an optional ``rules`` function for checks across keys. ``Section.check(data, path, report)``
returns the converted values with defaults filled in and calls ``report(path, message)`` once per
problem: an unknown key (with a did-you-mean), a value of the wrong type, a missing required key.
Nothing is guessed: booleans must be TOML booleans, numbers finite, choices spelled exactly.

Adding a key is one line in its section's tuple below, e.g. in ``COMPONENT``::

    Key("limits", Table(), None, "limits per variable"),

The parsed value reaches the spec object's field of the same name (``Key.attr`` when the TOML
name is not a Python name, e.g. ``from``), or its ``extras`` mapping when it has no such field
(``ComponentSpec.extras["limits"]``); the README reference and the unknown-key suggestions pick
it up by themselves. ``Section.with_key`` / ``Document.with_section`` derive variants. The
README's system-file reference is ``python -m cosim.schema --markdown`` (a test compares).
Other files (mapping files, study files) declare their own sections and ``Document`` the same way.
"""

from __future__ import annotations

import difflib
import math
import re
import sys
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Iterable

from ..results import FORMATS

# ---------------------------------------------------------------------------------------------
# read-only collections for the frozen specs
# ---------------------------------------------------------------------------------------------


class FrozenDict(dict):
    """A dict that refuses changes (a ``dict`` still for isinstance, JSON, pickling and ``{**d}``)."""

    __slots__ = ()

    def _refuse(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError("this mapping is read-only (specs are immutable: make a new one with dataclasses.replace)")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _refuse

    def __reduce__(self) -> tuple:
        return (FrozenDict, (dict(self),))

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(sorted(self.items(), key=lambda kv: str(kv[0]))))

    def __repr__(self) -> str:
        return f"FrozenDict({dict.__repr__(self)})"


def freeze(value: Any) -> Any:
    """Dicts to FrozenDict and lists to tuples, recursively (other values unchanged)."""
    if isinstance(value, dict):
        return value if type(value) is FrozenDict and all(_frozen(v) for v in value.values()) else \
            FrozenDict({k: freeze(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)):
        return tuple(freeze(v) for v in value)
    return value


def _frozen(value: Any) -> bool:
    return not isinstance(value, (dict, list)) or type(value) is FrozenDict


# ---------------------------------------------------------------------------------------------
# value types
# ---------------------------------------------------------------------------------------------


class Bad(Exception):
    """A value that does not fit its key's type; the message completes "<key> ..."."""


def toml_type(value: Any) -> str:
    """The TOML name of a parsed value's type, with its article, for messages."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return "a date/time" if type(value).__module__ == "datetime" else f"a {type(value).__name__}"


def _a(noun: str) -> str:
    """'an integer', 'a number', '"x"' (a quoted literal takes no article)."""
    if noun[:1] in "\"'[{(":
        return noun
    return f"{'an' if noun[:1].lower() in 'aeiou' else 'a'} {noun}"


def shown(value: Any) -> str:
    """A value as a message shows it: short, with its TOML type."""
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{text} ({toml_type(value)})"


@dataclass(frozen=True)
class Type:
    """A key's type: ``convert`` returns the value to store or raises :class:`Bad`; ``doc`` names it."""

    doc: str = field(default="any TOML value", kw_only=True)

    def convert(self, value: Any) -> Any:
        return freeze(value)


@dataclass(frozen=True)
class Number(Type):
    doc: str = field(default="number", kw_only=True)
    positive: bool = False

    def convert(self, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise Bad(f"must be {_a(self.doc)}, got {shown(value)}")
        if not math.isfinite(value):
            raise Bad(f"must be a finite {self.doc}, got {value!r}")
        if self.positive and value <= 0:
            raise Bad(f"must be {_a(self.doc)}, got {value!r}")
        return float(value)


@dataclass(frozen=True)
class Integer(Type):
    doc: str = field(default="integer", kw_only=True)
    minimum: int | None = None

    def __post_init__(self) -> None:
        if self.doc == "integer" and self.minimum is not None:
            object.__setattr__(self, "doc", f"integer >= {self.minimum}")

    def convert(self, value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or \
                (self.minimum is not None and value < self.minimum):
            raise Bad(f"must be {_a(self.doc)}, got {shown(value)}")
        return value


@dataclass(frozen=True)
class Boolean(Type):
    doc: str = field(default="true | false", kw_only=True)

    def convert(self, value: Any) -> bool:
        if not isinstance(value, bool):
            raise Bad(f"must be true or false (a TOML boolean, without quotes), got {shown(value)}")
        return value


@dataclass(frozen=True)
class String(Type):
    doc: str = field(default="string", kw_only=True)

    def convert(self, value: Any) -> str:
        if not isinstance(value, str):
            raise Bad(f"must be {_a(self.doc)}, got {shown(value)}")
        return value


def _toml_literal(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return f'"{value}"' if isinstance(value, str) else repr(value)


def _either(options: tuple) -> str:
    """'"a", "b" or "c"'."""
    shown_ = [_toml_literal(o) for o in options]
    return shown_[0] if len(shown_) == 1 else ", ".join(shown_[:-1]) + " or " + shown_[-1]


@dataclass(frozen=True)
class Choice(Type):
    """One of a few values, spelled exactly and of the same TOML type (``true`` is not ``1``)."""

    options: tuple = ()
    doc: str = field(default="", kw_only=True)

    def __post_init__(self) -> None:
        if not self.doc:
            object.__setattr__(self, "doc", " | ".join(_toml_literal(o) for o in self.options))

    def convert(self, value: Any) -> Any:
        for option in self.options:
            if type(value) is type(option) and value == option:
                return value
        hint = ""
        if isinstance(value, str):
            near = difflib.get_close_matches(value, [o for o in self.options if isinstance(o, str)], n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            if any(isinstance(o, bool) for o in self.options):
                hint += "; true and false are written without quotes"
        raise Bad(f"= {value!r} is not known{hint} (use {_either(self.options)})")


@dataclass(frozen=True)
class StringList(Type):
    """An array of strings (a single string is taken as a one-element array); stored as a tuple."""

    doc: str = field(default="array of strings", kw_only=True)
    single_ok: bool = True

    def convert(self, value: Any) -> tuple[str, ...]:
        if isinstance(value, str) and self.single_ok:
            return (value,)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise Bad(f"must be {_a(self.doc)}, got {shown(value)}")
        return tuple(value)


@dataclass(frozen=True)
class Table(Type):
    """A table of ``name = value`` (values of ``values``' type, any TOML value if None); a FrozenDict."""

    doc: str = field(default="table", kw_only=True)
    values: Type | None = None
    nonempty: bool = False

    def convert(self, value: Any) -> FrozenDict:
        if not isinstance(value, dict):
            raise Bad(f"must be {_a(self.doc)}, got {shown(value)}")
        if self.nonempty and not value:
            raise Bad(f"must be a non-empty {self.doc}")
        if self.values is None:
            return freeze(value)
        out = {}
        for k, v in value.items():
            try:
                out[k] = self.values.convert(v)
            except Bad as exc:
                raise Bad(f"entry {k!r} {exc}") from None
        return FrozenDict(out)


@dataclass(frozen=True)
class AnyOf(Type):
    """The first of several types that accepts the value."""

    types: tuple[Type, ...] = ()
    doc: str = field(default="", kw_only=True)

    def __post_init__(self) -> None:
        if not self.doc:
            object.__setattr__(self, "doc", " or ".join(t.doc for t in self.types))

    def convert(self, value: Any) -> Any:
        for t in self.types:
            try:
                return t.convert(value)
            except Bad:
                continue
        raise Bad(f"must be {_a(self.doc)}, got {shown(value)}")


# ---------------------------------------------------------------------------------------------
# keys, sections, documents
# ---------------------------------------------------------------------------------------------


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: the default of a key that must be given
REQUIRED: Any = _Required()

#: a path into the parsed file: ("components", "plant", "isolate"), ("connections", 1, "scale")
Path_ = tuple


def label(path: Iterable[Any]) -> str:
    """``("connections", 1, "scale")`` -> ``"connections #2.scale"`` (the way messages name places)."""
    out = ""
    for part in path:
        if isinstance(part, int):
            out += f" #{part + 1}"
        else:
            out += ("." if out else "") + str(part)
    return out


@dataclass(frozen=True)
class Key:
    """One key of a section: TOML name, type, default (REQUIRED if it must be given), one-line doc."""

    name: str
    type: Type
    default: Any = None
    doc: str = ""
    attr: str | None = None          # the spec field, when the TOML name is not a Python name
    default_doc: str | None = None   # how the docs show the default, when not the value itself

    @property
    def field(self) -> str:
        return self.attr or self.name

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def default_text(self) -> str:
        if self.default_doc is not None:
            return self.default_doc
        if self.required:
            return "required"
        return "—" if self.default is None else _toml_literal(self.default)


#: rules(values, given, path, report): checks across the keys of one table; ``values`` holds the
#: keys given with a valid value, ``given`` every key given (valid or not).
Rules = Callable[[dict, frozenset, tuple, Callable[[tuple, str], None]], None]


@dataclass(frozen=True)
class Section:
    """A table's keys. ``form``: "table" (``[name]``), "array" (``[[name]]``), "named" (``[name.NAME]``)."""

    name: str
    keys: tuple[Key, ...]
    doc: str = ""
    form: str = "table"
    rules: Rules | None = None   # checks across the keys of one table (see Rules)
    missing: str | None = None   # the message when the section is absent or empty (None: optional)

    def key(self, name: str) -> Key:
        for k in self.keys:
            if k.name == name:
                return k
        raise KeyError(name)

    def with_key(self, key: Key) -> "Section":
        """This section with one more key (or a key replaced by name)."""
        return replace(self, keys=tuple(k for k in self.keys if k.name != key.name) + (key,))

    @property
    def names(self) -> list[str]:
        return [k.name for k in self.keys]

    def check(self, data: Any, path: tuple, report: Callable[[tuple, str], None]) -> dict[str, Any] | None:
        """Converted values of one table (every key, defaults filled in); None if ``data`` is no table."""
        if not isinstance(data, dict):
            report(path, f"{self.header(path)} must be a table, got {shown(data)}")
            return None
        values: dict[str, Any] = {}
        meant: set[str] = set()   # keys a misspelt one stands for: reported once, as the unknown key
        for name, raw in data.items():
            key = next((k for k in self.keys if k.name == name), None)
            if key is None:
                absent = [k for k in self.names if k not in data]
                near = _near(str(name), self.names, absent)
                report(path + (name,), unknown(f"key {label(path + (str(name),))}", str(name), self.names, near=near))
                meant.update(n for n in near if n in absent)
                continue
            try:
                values[name] = key.type.convert(raw)
            except Bad as exc:
                report(path + (name,), f"{label(path + (name,))} {exc}")
        for key in self.keys:
            if key.required and key.name not in data and key.name not in meant:
                report(path, f"{self.header(path)} needs {key.name} = ... ({key.doc})")
        if self.rules is not None:
            self.rules(values, frozenset(data) | meant, path,
                       lambda where, message: None if where[len(path):len(path) + 1] in {(k,) for k in meant}
                       else report(where, message))
        return {k.name: values.get(k.name, k.default) for k in self.keys}

    def header(self, path: tuple) -> str:
        if self.form == "array":
            return f"[[{self.name}]]" + (f" #{path[-1] + 1}" if path and isinstance(path[-1], int) else "")
        return f"[{label(path)}]"

    def check_all(self, data: Any, report: Callable[[tuple, str], None]) -> Any:
        """The whole section in its form: a dict of values, a list of them, or a dict name -> values."""
        path: tuple = (self.name,)
        if data is None or (self.form != "table" and not data):
            if self.missing:
                report(path, self.missing)
            data = {} if self.form != "array" else []
        if self.form == "table":
            return self.check(data, path, report)
        if self.form == "array":
            if isinstance(data, dict):   # a single [name] table is one entry
                data = [data]
            if not isinstance(data, list):
                report(path, f"{self.name} must be an array of tables ([[{self.name}]]), got {shown(data)}")
                return []
            return [self.check(item, path + (i,), report) for i, item in enumerate(data)]
        if not isinstance(data, dict):
            report(path, f"[{self.name}] must be a table of [{self.name}.NAME] tables, got {shown(data)}")
            return {}
        return {name: self.check(item, path + (name,), report) for name, item in data.items()}


def _near(name: str, known: list[str], absent: list[str] | None = None) -> list[str]:
    """The one name a misspelt ``name`` most likely means: first one of the ``absent`` keys ('setp' is the
    missing step, not the stop given; 'ot' the missing to), else any known one."""
    return (difflib.get_close_matches(name, absent or [], n=1, cutoff=0.5)
            or difflib.get_close_matches(name, known, n=1, cutoff=0.6))


def unknown(what: str, name: str, known: list[str], show: Callable[[str], str] = repr,
            near: list[str] | None = None) -> str:
    """'unknown key x.y; did you mean 'z'? (known: ...)'."""
    near = _near(name, known) if near is None else near
    return f"unknown {what}" + (f"; did you mean {show(near[0])}?" if near else "") + f" (known: {', '.join(known)})"


@dataclass(frozen=True)
class Document:
    """A whole file: its top-level sections."""

    name: str
    sections: tuple[Section, ...]

    def section(self, name: str) -> Section:
        for s in self.sections:
            if s.name == name:
                return s
        raise KeyError(name)

    def with_section(self, section: Section) -> "Document":
        return replace(self, sections=tuple(s for s in self.sections if s.name != section.name) + (section,))

    def check(self, data: Any, report: Callable[[tuple, str], None]) -> dict[str, Any]:
        """Every section checked; unknown top-level names reported. Values per section (see check_all)."""
        names = [s.name for s in self.sections]
        if not isinstance(data, dict):
            report((), f"the {self.name} must be a table of sections, got {shown(data)}")
            data = {}
        for key in data:
            if key not in names:
                report((str(key),), unknown(f"section [{key}]", str(key), names, lambda n: f"[{n}]"))
        return {s.name: s.check_all(data.get(s.name), report) for s in self.sections}


def check_file(document: Document, data: Any, *, name: str, text: str | None = None) -> dict[str, Any]:
    """``document.check`` for one file; raise ValidationError with ``name:line: message`` lines if any."""
    from ..errors import ValidationError
    problems: list[str] = []

    def report(where: tuple, message: str) -> None:
        line = locate(text, where)
        problems.append(f"{name}:{line}: {message}" if line else f"{name}: {message}")

    values = document.check(data, report)
    if problems:
        raise ValidationError(problems)
    return values


# ---------------------------------------------------------------------------------------------
# where in the file: line numbers for messages
# ---------------------------------------------------------------------------------------------

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?")
_KEY = re.compile(r"^\s*([A-Za-z0-9_-]+|\"[^\"]*\")\s*=")


def locate(text: str | None, path: tuple) -> int | None:
    """The line (1-based) that defines ``path`` in TOML ``text``, or None if not found (inline tables)."""
    if not text:
        return None
    counts: dict[tuple, int] = {}
    current: tuple = ()
    for number, line in enumerate(text.splitlines(), start=1):
        m = _HEADER.match(line)
        if m:
            current = _header_path(m.group(2), m.group(1) == "[[", counts)
            if current == path:
                return number
            continue
        k = _KEY.match(line)
        if k and current + (k.group(1).strip('"'),) == path:
            return number
    return None


def _header_path(dotted: str, array: bool, counts: dict[tuple, int]) -> tuple:
    parts: list[Any] = []
    for name in (p.strip().strip('"') for p in dotted.split(".")):
        parts.append(name)
        prefix = tuple(parts)
        if prefix in counts and not (array and len(parts) == len(dotted.split("."))):
            parts.append(counts[prefix])
    if array:
        prefix = tuple(parts)
        counts[prefix] = counts.get(prefix, -1) + 1
        parts.append(counts[prefix])
    return tuple(parts)


# ---------------------------------------------------------------------------------------------
# documentation
# ---------------------------------------------------------------------------------------------

_FORMS = {"table": "[{}]", "array": "[[{}]]", "named": "[{}.NAME]"}


def markdown(document: Document) -> str:
    """The reference of a document's keys as Markdown tables, one per section."""
    out: list[str] = []
    for s in document.sections:
        out += [f"**`{_FORMS[s.form].format(s.name)}`** {s.doc}", "", "| key | type | default | meaning |",
                "|---|---|---|---|"]
        for k in s.keys:
            default = k.default_text() if k.default_doc is not None or k.required or k.default is None \
                else f"`{k.default_text()}`"
            out.append(f"| `{k.name}` | {_escape(k.type.doc)} | {_escape(default)} | {_escape(k.doc)} |")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _escape(text: str) -> str:
    return text.replace("|", "\\|")


# ---------------------------------------------------------------------------------------------
# the system file
# ---------------------------------------------------------------------------------------------

ALGORITHMS = ("gauss-seidel", "jacobi")
INTERPOLATIONS = ("linear", "hold")
INTERFACES = ("cs", "me")
SOLVERS = ("rk4", "cvode")
LOGGING = (True, False, "all")
#: the default limit on the number of base steps of one run (``experiment.max_steps``): 1e9 steps
#: are about 12 days of simulated time at 1 kHz and take at least a quarter of an hour of master
#: overhead alone; a result recording every step would need tens of GB per column.
MAX_STEPS = 1_000_000_000

POSITIVE = Number(doc="positive number", positive=True)
NAME = String(doc='string "component.variable"')

EXPERIMENT = Section("experiment", doc="the time grid and the coupling scheme", keys=(
    Key("start", Number(), 0.0, "start time [s]"),
    Key("stop", Number(), REQUIRED, "stop time [s]; stop - start must be a multiple of step"),
    Key("step", POSITIVE, REQUIRED, "the base communication step [s]"),
    Key("algorithm", Choice(ALGORITHMS), "gauss-seidel",
        "Gauss-Seidel: in order, each sees the values just computed; Jacobi: all from the last point"),
    Key("order", StringList(single_ok=False), None, "Gauss-Seidel order: every component once",
        default_doc="topological along the connections"),
    Key("max_steps", Integer(minimum=1), MAX_STEPS,
        "refuse longer runs: a guard against a result that fills the disk (raise it on purpose)",
        default_doc="1000000000"),
))


def _component_rules(values: dict, given: frozenset, path: tuple, report: Callable[[tuple, str], None]) -> None:
    where = label(path)
    if "." in str(path[-1]):
        report(path, f"component name {path[-1]!r} must not contain '.' (variables are named component.variable)")
    if "timeout" in given and values.get("isolate") is not True:
        report(path + ("timeout",), f"{where}.timeout only applies with isolate = true (the watchdog of the "
               "child process); add isolate = true or remove it")
    if "solver_step" in given and values.get("solver") == "cvode":
        report(path + ("solver_step",), f"{where}.solver_step applies to solver = \"rk4\" only "
               "(CVODE chooses its own steps; use tolerance)")


COMPONENT = Section("components", form="named", rules=_component_rules,
                    doc="one table per component; NAME is how connections and outputs call it",
                    missing='the system has no components (add a [components.NAME] table with fmu = "file.fmu")',
                    keys=(
    Key("fmu", String(doc='path or "builtin:NAME"'), REQUIRED,
        "the FMU file, relative to the system file, or a builtin FMU of an installed plugin"),
    Key("fmi_version", Choice(("2.0", "3.0")), None, "the variant of a builtin FMU", default_doc='"2.0"'),
    Key("parameters", Table(), FrozenDict(), "values of variables with causality = parameter", default_doc="{ }"),
    Key("start", Table(), FrozenDict(), "start values of other variables (inputs, exact/approx outputs, locals)",
        default_doc="{ }"),
    Key("step_multiple", Integer(minimum=1), 1, "steps every N base steps (multi-rate)"),
    Key("logging", Choice(LOGGING), True,
        'true: the FMU\'s warnings and errors reach the log (and error messages); false: none; "all": every '
        "category, debug included"),
    Key("mapping", AnyOf((String(doc="file path"), Table())), None,
        "answer to a published interface's names: a mapping file or an inline table"),
    Key("guards", Boolean(), True, "false: no run-time bounds for this component (its FMI min/max, the plausible "
        "ranges of its mapping's interface)"),
    Key("isolate", Boolean(), False, "run the FMU in a child process; a crash or hang ends the run cleanly"),
    Key("timeout", POSITIVE, None, "with isolate = true: the watchdog per call [s]", default_doc="60"),
    Key("interface", Choice(INTERFACES), None, "co-simulation or Model Exchange (integrated by the master)",
        default_doc="cs if the FMU has it, else me"),
    Key("solver", Choice(SOLVERS), None, "Model Exchange: fixed-substep RK4 or adaptive CVODE",
        default_doc='"rk4"'),
    Key("solver_step", POSITIVE, None, "Model Exchange, rk4: the substep [s]", default_doc="the step / 10"),
    Key("tolerance", POSITIVE, None, "Model Exchange, cvode: relative tolerance", default_doc="1e-6"),
))

CONNECTION = Section("connections", form="array", doc="an output drives an input", keys=(
    Key("from", NAME, REQUIRED, "an output", attr="source"),
    Key("to", NAME, REQUIRED, "an input; each input has exactly one source", attr="target"),
    Key("scale", Number(), 1.0, "to = scale * from + offset (real variables), after unit conversion"),
    Key("offset", Number(), 0.0, "see scale"),
))


def _input_rules(values: dict, given: frozenset, path: tuple, report: Callable[[tuple, str], None]) -> None:
    where = label(path)
    if ("file" in given) == ("constant" in given):
        report(path, f"{where} needs either file = \"table.csv\" (with [inputs.map]) or constant = VALUE with "
               f"to = \"component.input\", not {'both' if 'file' in given else 'neither'}")
        return
    kind, needs, alien = ("file", "map", ("to",)) if "file" in given else \
        ("constant", "to", ("map", "time_column", "interpolation"))
    if needs not in given:
        what = "[inputs.map] with column = \"component.input\" entries" if needs == "map" else \
            "to = \"component.input\""
        report(path, f"{where}: a {kind} input needs {what}")
    for key in (k for k in alien if k in given):
        report(path + (key,), f"{where}.{key} does not apply to a {kind} input; remove it")


INPUT = Section("inputs", form="array", rules=_input_rules,
                doc="a CSV table (file + map) or a constant (constant + to) driving inputs", keys=(
    Key("file", String(doc="CSV path"), None, "a table: a time column, then columns mapped onto inputs"),
    Key("map", Table(doc='table of column = "component.input"', values=String(), nonempty=True), None,
        "with file ([inputs.map]): the input each column drives", attr="mapping"),
    Key("time_column", String(), "time", "with file: the time column (case-insensitive)"),
    Key("interpolation", Choice(INTERPOLATIONS), "linear", "with file: linear, or hold (last row with time <= t)"),
    Key("constant", AnyOf((Integer(), Number(), Boolean(), String()), doc="number, boolean or string"), None,
        "a constant of the input's type instead of a table (Boolean: true/false, Binary: a hex string)"),
    Key("to", NAME, None, "with constant: the input it drives", attr="target"),
))

OUTPUT = Section("outputs", doc="what the result records", keys=(
    Key("variables", StringList(doc="array of names or globs"), ("*",),
        "globs match outputs and inputs; exact names may be any variable", default_doc="all outputs"),
    Key("interval", POSITIVE, None, "recording interval [s], a multiple of step", default_doc="every step"),
    Key("format", Choice(FORMATS), "csv", "result file: result.csv, or result.parquet (`cosim run --format` overrides)"),
))

SYSTEM_FILE = Document("system file", (EXPERIMENT, COMPONENT, CONNECTION, INPUT, OUTPUT))


def main(argv: list[str]) -> int:
    """``python -m cosim.schema --markdown``: print the system-file reference (the README's block)."""
    if argv != ["--markdown"]:
        print("usage: python -m cosim.schema --markdown   (the system-file reference of the README)",
              file=sys.stderr)
        return 2
    sys.stdout.write(markdown(SYSTEM_FILE))
    return 0


__all__ = ["FrozenDict", "freeze", "Bad", "Type", "Number", "Integer", "Boolean", "String", "Choice",
           "StringList", "Table", "AnyOf", "REQUIRED", "Key", "Section", "Document", "check_file", "label", "locate",
           "markdown", "unknown", "shown", "toml_type", "SYSTEM_FILE", "EXPERIMENT", "COMPONENT", "CONNECTION",
           "INPUT", "OUTPUT", "MAX_STEPS"]
