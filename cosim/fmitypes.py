"""The FMI types cosim exchanges, as one table; every other rule about types is derived from it.

Each FMI 2 / FMI 3 variable type has a **bus kind** (the array of the master's signal bus its values
travel on), the exact range of values it can hold, and a **column format** (how a recorded value
is stored in a row and written). The bus kinds:

====== =========== ==================================================================
kind   bus dtype   FMI types
====== =========== ==================================================================
real   float64     Real (FMI 2), Float64, Float32
int    int64       Integer (FMI 2), Int8, UInt8, Int16, UInt16, Int32, UInt32, Int64, Enumeration
uint   uint64      UInt64
bool   int32       Boolean (0 / 1)
string int64       String (ids into the run's TextTable)
binary int64       Binary (ids into the run's TextTable)
====== =========== ==================================================================

Conversions (``convert_problem`` decides at validation, the adapters check at run time):

* A value travels on its *source's* kind and is converted once, when the target FMU gets it.
* real -> Float64 / Real: as is. real -> Float32: rounded to the nearest float32; a finite value
  beyond +-3.4028235e38 is a run-time error (it would become inf).
* int / uint -> any integer type: as is when it lies in the target type's range, else a run-time
  error naming the input, its source, the value, the range and the time (never wrapped or
  clipped). -> Enumeration: the value must also be one of the target's item values.
* Boolean, String and Binary connect only to their own type. Real and integer types do not mix
  (a real would have to be rounded): a validation error names both sides and the fix.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

FLOAT32_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class FmiType:
    """One FMI variable type (see the module docstring)."""

    name: str
    kind: str                 # bus kind
    lo: float | None = None   # the values the type can hold (None: no limit)
    hi: float | None = None
    column: str = "real"      # real | int (stored as a float, exact below 2^53) | int64 | uint64 | string | binary


def _int(name: str, bits: int, signed: bool, column: str = "int") -> FmiType:
    lo, hi = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if signed else (0, 2 ** bits - 1)
    return FmiType(name, "uint" if name == "UInt64" else "int", lo, hi, column)


#: Every FMI type cosim exchanges, by its name in model descriptions (FMI 2 and FMI 3).
TYPES: dict[str, FmiType] = {t.name: t for t in (
    FmiType("Real", "real"), FmiType("Float64", "real"),
    FmiType("Float32", "real", -FLOAT32_MAX, FLOAT32_MAX),
    _int("Integer", 32, True), _int("Int8", 8, True), _int("UInt8", 8, False), _int("Int16", 16, True),
    _int("UInt16", 16, False), _int("Int32", 32, True), _int("UInt32", 32, False),
    _int("Int64", 64, True, "int64"), _int("UInt64", 64, False, "uint64"),
    FmiType("Enumeration", "int", -(2 ** 63), 2 ** 63 - 1, "int64"),
    FmiType("Boolean", "bool", 0, 1, "int"),
    FmiType("String", "string", column="string"), FmiType("Binary", "binary", column="binary"),
)}

KINDS = ("real", "int", "uint", "bool", "string", "binary")
#: numpy dtype of the master's signal bus for each kind.
BUS_DTYPE = {"real": np.float64, "int": np.int64, "uint": np.uint64, "bool": np.int32,
             "string": np.int64, "binary": np.int64}
#: kinds whose values change only at events (Model Exchange: a change is an event; CSV: hold)
DISCRETE_KINDS = tuple(k for k in KINDS if k != "real")
#: kinds whose bus values are ids into the run's TextTable
TEXT_KINDS = ("string", "binary")
#: kinds that connect to each other (a value travels on its source's kind)
_COMPATIBLE = {"real": {"real"}, "int": {"int", "uint"}, "uint": {"int", "uint"}, "bool": {"bool"},
               "string": {"string"}, "binary": {"binary"}}
#: column formats whose values are integers
INTEGER_COLUMNS = frozenset({"int", "int64", "uint64"})
TEXT_COLUMNS = frozenset({"string", "binary"})

_WORDS = {"real": "a real", "int": "an integer", "uint": "an integer", "bool": "a Boolean", "string": "a String",
          "binary": "a Binary"}


def kind_of(type_name: str) -> str:
    """The bus kind of an FMI type ("other" for types cosim does not exchange, e.g. Clock)."""
    t = TYPES.get(type_name)
    return t.kind if t is not None else "other"


def type_range(type_name: str, fmi_major: int = 3) -> tuple[float | None, float | None]:
    """The values an FMI type can hold; FMI 2 Enumerations travel as 32-bit integers."""
    if type_name == "Enumeration" and fmi_major == 2:
        return TYPES["Integer"].lo, TYPES["Integer"].hi
    t = TYPES[type_name]
    return t.lo, t.hi


def column_format(type_name: str) -> str:
    t = TYPES.get(type_name)
    return t.column if t is not None else "real"


def convert_problem(source: str, target: str) -> str | None:
    """Why a variable of FMI type ``source`` cannot drive one of type ``target`` (None: it can).

    The sentence completes "connection A -> B: ..." and says what to do instead.
    """
    ks, kt = kind_of(source), kind_of(target)
    if "other" in (ks, kt):
        other = source if ks == "other" else target
        return f"type {other} is not exchanged by cosim (supported: {', '.join(TYPES)})"
    if kt in _COMPATIBLE[ks]:
        return None
    fix = {("real", "int"): "a real is never rounded to an integer implicitly: make the target a Float input, "
                            "or put a component between them that rounds as you intend",
           ("int", "real"): "integers do not drive reals implicitly: make the source a Float output, or put a "
                            "component between them that converts"}.get(
        (ks if ks != "uint" else "int", kt if kt != "uint" else "int"),
        f"{_WORDS[ks]} value cannot become {_WORDS[kt]} one: connect variables of compatible types "
        "(see 'Supported FMI types' in the README)")
    return f"type mismatch, {source} to {target}: {fix}"


def value_problem(type_name: str, value: Any, items: tuple[int, ...] | None = None,
                  fmi_major: int = 3) -> str | None:
    """Why ``value`` (a start value or a constant from TOML) cannot be given to this type, or None."""
    kind = kind_of(type_name)
    if kind == "real":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return "needs a number"
        lo, hi = type_range(type_name, fmi_major)
        if hi is not None and np.isfinite(value) and abs(float(value)) > hi:
            return f"is outside the range of {type_name} (+-{hi:.8g})"
        return None
    if kind in ("int", "uint"):
        if isinstance(value, bool) or not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
            return "needs an integer"
        lo, hi = type_range(type_name, fmi_major)
        if not lo <= int(value) <= hi:   # type: ignore[operator]
            return f"is outside the range of {type_name} ({lo}..{hi})"
        if items and int(value) not in items:
            return f"is not one of the enumeration's values ({', '.join(map(str, items))})"
        return None
    if kind == "bool":
        return None if isinstance(value, bool) or value in (0, 1) else "needs true or false"
    if kind == "string":
        return None if isinstance(value, str) else "needs a string"
    if kind == "binary":
        return None if parse_binary(value) is not None else 'needs a hex string, e.g. "0x00ff" or "00ff"'
    return f"type {type_name} cannot be given a value"


def parse_binary(value: Any) -> bytes | None:
    """A Binary value from TOML or CSV text: hex digits, optionally prefixed 0x (None: not hex)."""
    if isinstance(value, (bytes, bytearray)):
        return bytes(value)
    if not isinstance(value, str):
        return None
    text = value.strip()
    if text[:2].lower() == "0x":
        text = text[2:]
    try:
        return bytes.fromhex(text)
    except ValueError:
        return None


def binary_text(value: bytes) -> str:
    """How a Binary value is recorded: 0x and lowercase hex digits (0x for an empty value)."""
    return "0x" + value.hex()


class TextTable:
    """The String and Binary values of one run: the bus and the rows carry ids into this table.

    Values are appended once (``id``) and never removed, so an id handed to a writer thread stays
    valid; a String output that takes a new value every step grows the table by one entry per step.
    """

    def __init__(self) -> None:
        self.values: list[Any] = ["", b""]       # id 0: the empty String, id 1: the empty Binary
        self._ids: dict[tuple[type, Any], int] = {(str, ""): 0, (bytes, b""): 1}
        self._lock = threading.Lock()

    def id(self, value: str | bytes) -> int:
        key = (type(value), value)
        found = self._ids.get(key)
        if found is None:
            with self._lock:
                found = self._ids.get(key)
                if found is None:
                    found = len(self.values)
                    self.values.append(value)
                    self._ids[key] = found
        return found

    def __getitem__(self, index: int) -> Any:
        return self.values[index]

    def __len__(self) -> int:
        return len(self.values)


def start_ids(kind: str, value: Any, texts: TextTable) -> Any:
    """A start value or constant as it sits on the bus of ``kind`` (text kinds: its id)."""
    if kind == "string":
        return texts.id(str(value))
    if kind == "binary":
        data = parse_binary(value)
        return texts.id(data if data is not None else b"")
    if kind == "bool":
        return int(bool(value))
    return value


#: column formats stored as the bits of an integer in the row's float64 slot (exact over their whole range)
BIT_COLUMNS = {"int64": np.int64, "uint64": np.uint64}


def cell(fmt: str, value: Any, texts: TextTable) -> np.float64:
    """A recorded value as a row stores it: a float (real, int: exact below 2^53), the bits of an int64 /
    uint64, or the id of a String / Binary value in the run's TextTable."""
    if fmt in BIT_COLUMNS:
        return np.array([int(value)], BIT_COLUMNS[fmt]).view(np.float64)[0]
    if fmt == "string":
        return np.float64(texts.id(str(value)))
    if fmt == "binary":
        return np.float64(texts.id(bytes(value)))
    return np.float64(value)
