"""Rows of a model's variable table: :func:`Real`, :func:`Integer`, :func:`Boolean`.

A model's ``variables.py`` lists its variables with these; value references are assigned in table
order (1, 2, ...; 0 is ``time``), so the table is the single source of truth for both model
descriptions and the generated C header. Units are those of :data:`cosim.units.KNOWN_UNITS`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from ..units import KNOWN_UNITS

CAUSALITIES = ("parameter", "calculatedParameter", "input", "output", "local")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
INITIALS = ("exact", "approx", "calculated")
SOURCE_KINDS = ("paper", "src", "assumption", "derived")
TYPES = ("Real", "Integer", "Boolean")

_FMI_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$|^der\([A-Za-z_][A-Za-z0-9_]*\)$")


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
    initial: str | None = None  # None: the FMI default for the causality
    derivative: str | None = None  # Model Exchange: this variable is the derivative of that state
    event_indicator: bool = False  # Model Exchange: this Real is an event indicator (crossing zero)
    dependencies: tuple[str, ...] | None = None  # outputs: the inputs they depend on (None: undeclared)
    extra: dict = field(default_factory=dict)

    @property
    def c_name(self) -> str:
        """The field name in the generated ``ModelVars`` struct (``der(h)`` -> ``der_h``)."""
        m = re.fullmatch(r"der\((\w+)\)", self.name)
        return f"der_{m.group(1)}" if m else self.name

    @property
    def source_kind(self) -> str | None:
        if not self.source:
            return None
        return self.source.split(":", 1)[0].strip()

    @property
    def effective_initial(self) -> str | None:
        """The ``initial`` attribute that applies (FMI 2/3 defaults when none is given)."""
        if self.initial is not None:
            return self.initial
        if self.causality == "parameter":
            return "exact"
        if self.causality in ("output", "calculatedParameter", "local"):
            return "calculated"
        return None

    def check(self) -> list[str]:
        """Return the problems of this entry (empty when it is valid)."""
        p = self._check_kind()
        p += self._check_start()
        if self.causality == "parameter" and self.source_kind not in SOURCE_KINDS:
            p.append(f"{self.name}: parameters need source='paper|src|assumption|derived: ...'")
        if self.unit is not None and self.unit not in KNOWN_UNITS:
            p.append(f"{self.name}: unit {self.unit!r} unknown; add it to cosim/units.py KNOWN_UNITS")
        if self.type == "Boolean" and (self.min is not None or self.max is not None):
            p.append(f"{self.name}: Boolean variables take no min/max")
        if (self.derivative is not None or self.event_indicator) and \
                (self.type != "Real" or self.variability != "continuous"):
            p.append(f"{self.name}: derivatives and event indicators are continuous Real variables")
        return p

    def _check_kind(self) -> list[str]:
        p = []
        if not _FMI_NAME.match(self.name) or self.name == "time":
            p.append(f"{self.name!r}: name must be a C identifier other than 'time' (or der(<identifier>))")
        if self.name.startswith("der(") and self.derivative is None:
            p.append(f"{self.name}: a der(...) name needs derivative='<state>'")
        if self.type not in TYPES:
            p.append(f"{self.name}: unknown type {self.type!r}")
        if self.causality not in CAUSALITIES:
            p.append(f"{self.name}: unknown causality {self.causality!r}")
        if self.variability not in VARIABILITIES:
            p.append(f"{self.name}: unknown variability {self.variability!r}")
        if self.initial is not None and self.initial not in INITIALS:
            p.append(f"{self.name}: unknown initial {self.initial!r} (exact, approx, calculated)")
        if self.type != "Real" and self.variability == "continuous":
            p.append(f"{self.name}: {self.type} variables cannot be continuous (use discrete)")
        if self.causality == "parameter" and self.variability not in ("fixed", "tunable"):
            p.append(f"{self.name}: parameters must be fixed or tunable")
        return p

    def _check_start(self) -> list[str]:
        p = []
        needs_start = self.causality in ("parameter", "input") or self.effective_initial in ("exact", "approx")
        if needs_start and self.start is None:
            p.append(f"{self.name}: {self.causality}s with initial={self.effective_initial} need a start value"
                     if self.causality not in ("parameter", "input") else
                     f"{self.name}: {self.causality}s need a start value")
        if not needs_start and self.start is not None:
            p.append(f"{self.name}: {self.causality}s are calculated and take no start value "
                     "(give initial='exact' for a state with a start value)")
        if self.start is not None and self.type != "Boolean":
            if self.min is not None and self.start < self.min:
                p.append(f"{self.name}: start {self.start} below min {self.min}")
            if self.max is not None and self.start > self.max:
                p.append(f"{self.name}: start {self.start} above max {self.max}")
        return p


def _default_variability(causality: str, continuous: str) -> str:
    return "fixed" if causality == "parameter" else continuous


def Real(name, causality, variability=None, *, start=None, unit=None, description="", min=None,
         max=None, source=None, initial=None, derivative=None, event_indicator=False, dependencies=None,
         **extra) -> Var:
    """A Real (FMI 3 Float64) variable; variability defaults to fixed for parameters."""
    return Var(name, "Real", causality, variability or _default_variability(causality, "continuous"),
               None if start is None else float(start), unit, description, min, max, source, initial,
               derivative, event_indicator, None if dependencies is None else tuple(dependencies), extra)


def Integer(name, causality, variability=None, *, start=None, unit=None, description="", min=None,
            max=None, source=None, initial=None, dependencies=None, **extra) -> Var:
    """An Integer (FMI 3 Int32) variable."""
    return Var(name, "Integer", causality, variability or _default_variability(causality, "discrete"),
               None if start is None else int(start), unit, description, min, max, source, initial,
               None, False, None if dependencies is None else tuple(dependencies), extra)


def Boolean(name, causality, variability=None, *, start=None, description="", source=None, initial=None,
            dependencies=None, **extra) -> Var:
    """A Boolean variable."""
    return Var(name, "Boolean", causality, variability or _default_variability(causality, "discrete"),
               None if start is None else bool(start), None, description, None, None, source, initial,
               None, False, None if dependencies is None else tuple(dependencies), extra)
