"""Units: FMI unit definitions (base-unit exponents, factor, offset) and conversion between them.

A value v in unit U is ``factor_U * v + offset_U`` in SI base units. Two units convert into each
other when their exponent vectors (kg, m, s, A, K, mol, cd, rad) are equal; otherwise it is a
dimension mismatch, an error before time zero. Units an FMU names but does not define are looked
up in a small table of common engineering units, so exports without UnitDefinitions still convert.
The same table is the unit vocabulary of the FMUs built by ``cosim.fmubuild`` (their UnitDefinitions
are written from it), so the master and our generator cannot disagree about a unit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fmpy.model_description import ModelDescription

DIMENSIONS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class UnitDef:
    name: str
    exponents: tuple[int, ...]   # in the order of DIMENSIONS
    factor: float = 1.0
    offset: float = 0.0

    def dimension_text(self) -> str:
        parts = [f"{d}^{e}" if e != 1 else d for d, e in zip(DIMENSIONS, self.exponents, strict=True) if e]
        return "·".join(parts) or "1"


def _u(name: str, factor: float = 1.0, offset: float = 0.0, **exp: int) -> UnitDef:
    return UnitDef(name, tuple(exp.get(d, 0) for d in DIMENSIONS), factor, offset)


_DEG = math.pi / 180.0
#: Common units, used when an FMU names a unit without defining it.
KNOWN_UNITS: dict[str, UnitDef] = {u.name: u for u in [
    _u("1"), _u(""),
    _u("m", m=1), _u("mm", 1e-3, m=1), _u("cm", 1e-2, m=1), _u("km", 1e3, m=1),
    _u("s", s=1), _u("ms", 1e-3, s=1), _u("min", 60.0, s=1), _u("h", 3600.0, s=1),
    _u("kg", kg=1), _u("g", 1e-3, kg=1), _u("t", 1e3, kg=1),
    _u("rad", rad=1), _u("deg", _DEG, rad=1),
    _u("rad/s", rad=1, s=-1), _u("deg/s", _DEG, rad=1, s=-1), _u("rpm", 2 * math.pi / 60, rad=1, s=-1),
    _u("rad/s2", rad=1, s=-2), _u("deg/s2", _DEG, rad=1, s=-2),
    _u("m/s", m=1, s=-1), _u("mm/s", 1e-3, m=1, s=-1), _u("km/h", 1 / 3.6, m=1, s=-1),
    _u("m/s2", m=1, s=-2), _u("mm/s2", 1e-3, m=1, s=-2), _u("g_n", 9.80665, m=1, s=-2),
    _u("N", kg=1, m=1, s=-2), _u("kN", 1e3, kg=1, m=1, s=-2),
    _u("N.m", kg=1, m=2, s=-2), _u("Nm", kg=1, m=2, s=-2), _u("kN.m", 1e3, kg=1, m=2, s=-2),
    _u("N/m", kg=1, s=-2), _u("kN/m", 1e3, kg=1, s=-2), _u("N/mm", 1e3, kg=1, s=-2),
    _u("N.s/m", kg=1, s=-1), _u("kN.s/m", 1e3, kg=1, s=-1),
    _u("N.m/rad", kg=1, m=2, s=-2, rad=-1), _u("N.m.s/rad", kg=1, m=2, s=-1, rad=-1),
    _u("kg.m2", kg=1, m=2),
    _u("W", kg=1, m=2, s=-3), _u("kW", 1e3, kg=1, m=2, s=-3), _u("J", kg=1, m=2, s=-2),
    _u("Pa", kg=1, m=-1, s=-2), _u("bar", 1e5, kg=1, m=-1, s=-2),
    _u("K", K=1), _u("degC", 1.0, 273.15, K=1),
    _u("Hz", s=-1), _u("1/s", s=-1), _u("N/m2", kg=1, m=-1, s=-2), _u("A", A=1), _u("V", kg=1, m=2, s=-3, A=-1),
]}
KNOWN_UNITS["m/s^2"] = _u("m/s^2", m=1, s=-2)
KNOWN_UNITS["rad/s^2"] = _u("rad/s^2", rad=1, s=-2)


def units_of(md: ModelDescription) -> dict[str, UnitDef]:
    """The FMU's own UnitDefinitions (only those with a BaseUnit)."""
    out: dict[str, UnitDef] = {}
    for unit in md.unitDefinitions or []:
        b = unit.baseUnit
        if unit.name is None or b is None:
            continue
        out[unit.name] = UnitDef(unit.name, tuple(int(getattr(b, d) or 0) for d in DIMENSIONS),
                                 float(b.factor if b.factor is not None else 1.0),
                                 float(b.offset if b.offset is not None else 0.0))
    return out


def lookup(name: str | None, defined: dict[str, UnitDef] | None = None) -> UnitDef | None:
    """The definition of unit ``name``: the FMU's own first, then the table of common units."""
    if name is None:
        return None
    if defined and name in defined:
        return defined[name]
    return KNOWN_UNITS.get(name)


class UnitMismatch(ValueError):
    """Units of different dimensions (e.g. N to m): the connection cannot be made."""


def conversion(src: UnitDef, dst: UnitDef, relative: bool = False) -> tuple[float, float]:
    """(scale, offset) with value_in_dst = scale * value_in_src + offset.

    ``relative``: the value is a difference (FMI ``relativeQuantity``), so the units' offsets cancel:
    a difference of 10 degC is 10 K, not 283.15 K.
    """
    if src.exponents != dst.exponents:
        raise UnitMismatch(f"{src.name or '1'} [{src.dimension_text()}] cannot be converted to "
                           f"{dst.name or '1'} [{dst.dimension_text()}]")
    scale = src.factor / dst.factor
    offset = 0.0 if relative else (src.offset - dst.offset) / dst.factor
    return scale, offset
