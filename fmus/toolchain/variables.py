"""Variable-table entries for models built by the cabin-cosim FMU toolchain.

A model's ``variables.py`` lists its variables with :func:`Real`, :func:`Integer` and
:func:`Boolean`; value references are assigned in table order (1, 2, ...; 0 is ``time``), so the
table is the single source of truth for both model descriptions and the generated C header.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
SOURCE_KINDS = ("paper", "src", "assumption", "derived")

# unit name -> (factor, {base unit: exponent}); FMI BaseUnit attributes kg m s A K mol cd rad.
UNITS: dict[str, tuple[float, dict[str, int]]] = {
    "s": (1.0, {"s": 1}),
    "Hz": (1.0, {"s": -1}),
    "1/s": (1.0, {"s": -1}),
    "m": (1.0, {"m": 1}),
    "mm": (1e-3, {"m": 1}),
    "m/s": (1.0, {"m": 1, "s": -1}),
    "m/s2": (1.0, {"m": 1, "s": -2}),
    "rad": (1.0, {"rad": 1}),
    "deg": (math.pi / 180.0, {"rad": 1}),
    "rad/s": (1.0, {"rad": 1, "s": -1}),
    "rad/s2": (1.0, {"rad": 1, "s": -2}),
    "kg": (1.0, {"kg": 1}),
    "kg.m2": (1.0, {"kg": 1, "m": 2}),
    "N": (1.0, {"kg": 1, "m": 1, "s": -2}),
    "kN": (1e3, {"kg": 1, "m": 1, "s": -2}),
    "N.m": (1.0, {"kg": 1, "m": 2, "s": -2}),
    "N/m": (1.0, {"kg": 1, "s": -2}),
    "N/m2": (1.0, {"kg": 1, "m": -1, "s": -2}),
    "N.s/m": (1.0, {"kg": 1, "s": -1}),
    "N.m/rad": (1.0, {"kg": 1, "m": 2, "s": -2, "rad": -1}),
    "N.m.s/rad": (1.0, {"kg": 1, "m": 2, "s": -1, "rad": -1}),
    "W": (1.0, {"kg": 1, "m": 2, "s": -3}),
    "J": (1.0, {"kg": 1, "m": 2, "s": -2}),
}

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class Var:
    """One row of a model's variable table."""

    name: str
    type: str  # "Real" | "Integer" | "Boolean"
    causality: str
    variability: str
    start: float | int | bool | None = None
    unit: str | None = None
    description: str = ""
    min: float | None = None
    max: float | None = None
    source: str | None = None  # for parameters: "paper: ...", "src: ...", "assumption: ..."
    extra: dict = field(default_factory=dict)

    @property
    def source_kind(self) -> str | None:
        if not self.source:
            return None
        return self.source.split(":", 1)[0].strip()

    def check(self) -> list[str]:
        """Return the problems of this entry (empty when it is valid)."""
        p = []
        if not _NAME.match(self.name) or self.name == "time":
            p.append(f"{self.name!r}: name must be a C identifier other than 'time'")
        if self.type not in ("Real", "Integer", "Boolean"):
            p.append(f"{self.name}: unknown type {self.type!r}")
        if self.causality not in CAUSALITIES:
            p.append(f"{self.name}: unknown causality {self.causality!r}")
        if self.variability not in VARIABILITIES:
            p.append(f"{self.name}: unknown variability {self.variability!r}")
        if self.type != "Real" and self.variability == "continuous":
            p.append(f"{self.name}: {self.type} variables cannot be continuous (use discrete)")
        if self.causality == "parameter" and self.variability not in ("fixed", "tunable"):
            p.append(f"{self.name}: parameters must be fixed or tunable")
        if self.causality in ("parameter", "input") and self.start is None:
            p.append(f"{self.name}: {self.causality}s need a start value")
        if self.causality in ("output", "calculatedParameter", "local") and self.start is not None:
            p.append(f"{self.name}: {self.causality}s are calculated and take no start value")
        if self.causality == "parameter":
            if self.source_kind not in SOURCE_KINDS:
                p.append(f"{self.name}: parameters need source='paper|src|assumption|derived: ...'")
        if self.unit is not None and self.unit not in UNITS:
            p.append(f"{self.name}: unit {self.unit!r} unknown; add it to fmus/toolchain/variables.py UNITS")
        if self.type == "Boolean" and (self.min is not None or self.max is not None):
            p.append(f"{self.name}: Boolean variables take no min/max")
        if self.start is not None and self.type != "Boolean":
            if self.min is not None and self.start < self.min:
                p.append(f"{self.name}: start {self.start} below min {self.min}")
            if self.max is not None and self.start > self.max:
                p.append(f"{self.name}: start {self.start} above max {self.max}")
        return p


def Real(name, causality, variability=None, *, start=None, unit=None, description="", min=None,
         max=None, source=None, **extra) -> Var:
    """A Real (FMI 3 Float64) variable; variability defaults to fixed for parameters."""
    if variability is None:
        variability = "fixed" if causality == "parameter" else "continuous"
    return Var(name, "Real", causality, variability, None if start is None else float(start), unit,
               description, min, max, source, extra)


def Integer(name, causality, variability=None, *, start=None, unit=None, description="", min=None,
            max=None, source=None, **extra) -> Var:
    """An Integer (FMI 3 Int32) variable."""
    if variability is None:
        variability = "fixed" if causality == "parameter" else "discrete"
    return Var(name, "Integer", causality, variability, None if start is None else int(start), unit,
               description, min, max, source, extra)


def Boolean(name, causality, variability=None, *, start=None, description="", source=None,
            **extra) -> Var:
    """A Boolean variable."""
    if variability is None:
        variability = "fixed" if causality == "parameter" else "discrete"
    return Var(name, "Boolean", causality, variability, None if start is None else bool(start), None,
               description, None, None, source, extra)
