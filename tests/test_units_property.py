"""Properties of unit conversion: a -> b -> a gives the value back, conversions compose, and units of
different dimensions are refused (by ``conversion`` and, one level up, by system validation).

Units are drawn from the table of common units and generated freely (any exponents, factor and
offset), so the properties hold for an FMU's own UnitDefinitions too.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim import PythonComponent, System, ValidationError
from cosim.system import Connection
from cosim.units import DIMENSIONS, KNOWN_UNITS, UnitDef, UnitMismatch, conversion

TABLE = st.sampled_from(sorted(KNOWN_UNITS.values(), key=lambda u: u.name))
FACTORS = st.floats(min_value=1e-9, max_value=1e9) | st.floats(min_value=-1e9, max_value=-1e-9)
OFFSETS = st.floats(min_value=-1e4, max_value=1e4)
EXPONENTS = st.tuples(*[st.integers(-3, 3)] * len(DIMENSIONS))
VALUES = st.floats(min_value=-1e9, max_value=1e9)
PROPERTY = settings(max_examples=300, deadline=None)


@st.composite
def same_dimension(draw, n: int) -> list[UnitDef]:
    """n units of one dimension: table units of one dimension, or freely generated definitions."""
    if draw(st.booleans()):
        first = draw(TABLE)
        kin = [u for u in KNOWN_UNITS.values() if u.exponents == first.exponents]
        return [first, *(draw(st.sampled_from(kin)) for _ in range(n - 1))]
    exponents = draw(EXPONENTS)
    return [UnitDef(f"u{i}", exponents, draw(FACTORS), draw(OFFSETS)) for i in range(n)]


def close(a: float, b: float, *magnitudes: float) -> bool:
    """Equal up to a few rounding errors of the largest magnitude that entered the computation (and
    of an underflow: a subnormal intermediate keeps ~1e-323 absolute, times a factor ratio up to 1e18)."""
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b), *map(abs, magnitudes)) + 1e-290


@PROPERTY
@given(same_dimension(2), VALUES)
def test_a_to_b_to_a_returns_the_value(units, v):
    a, b = units
    s_ab, o_ab = conversion(a, b)
    s_ba, o_ba = conversion(b, a)
    mid = s_ab * v + o_ab
    back = s_ba * mid + o_ba
    assert close(back, v, s_ba * mid, o_ba)
    # the two directions are each other's inverse as affine maps
    assert close(s_ab * s_ba, 1.0)
    assert close(s_ba * o_ab + o_ba, 0.0, s_ba * o_ab, o_ba)


@PROPERTY
@given(same_dimension(1))
def test_a_unit_converts_to_itself_exactly(units):
    assert conversion(units[0], units[0]) == (1.0, 0.0)


@PROPERTY
@given(same_dimension(3), VALUES)
def test_conversions_compose(units, v):
    """a -> b then b -> c is a -> c: as (scale, offset) and on a value."""
    a, b, c = units
    s_ab, o_ab = conversion(a, b)
    s_bc, o_bc = conversion(b, c)
    s_ac, o_ac = conversion(a, c)
    assert close(s_bc * s_ab, s_ac)
    assert close(s_bc * o_ab + o_bc, o_ac, s_bc * o_ab, o_bc)
    assert close(s_bc * (s_ab * v + o_ab) + o_bc, s_ac * v + o_ac, s_bc * s_ab * v, s_bc * o_ab, o_bc)


@PROPERTY
@given(st.one_of(st.tuples(TABLE, TABLE),
                 st.tuples(EXPONENTS, EXPONENTS, FACTORS, FACTORS).map(
                     lambda d: (UnitDef("p", d[0], d[2]), UnitDef("q", d[1], d[3])))))
def test_units_of_different_dimensions_do_not_convert(pair):
    a, b = pair
    if a.exponents == b.exponents:
        conversion(a, b)   # same dimension: converts, whatever the names
        return
    with pytest.raises(UnitMismatch) as err:
        conversion(a, b)
    assert f"[{a.dimension_text()}] cannot be converted to" in str(err.value)
    assert str(err.value).endswith(f"[{b.dimension_text()}]")


def _system(src_unit: str, dst_unit: str, scale: float, offset: float) -> System:
    src = PythonComponent("src", outputs={"y": 1.0}, units={"y": src_unit},
                          initial=lambda i, s: {"y": 1.0}, step=lambda t, h, i, s: {"y": 1.0})
    dst = PythonComponent("dst", inputs={"u": 0.0}, outputs={"z": 0.0}, units={"u": dst_unit},
                          step=lambda t, h, i, s: {"z": i["u"]})
    return System.from_components([src, dst], [Connection("src.y", "dst.u", scale, offset)], stop=0.2, step=0.1)


@settings(max_examples=100, deadline=None)
@given(TABLE, TABLE, st.floats(min_value=-1e3, max_value=1e3), OFFSETS)
def test_validation_composes_the_unit_conversion_with_the_connection_or_refuses_it(a, b, scale, offset):
    """value_to = scale * (unit conversion of value_from) + offset; other dimensions: one-line ValidationError."""
    if not a.name or not b.name:   # "" is "no unit": nothing to convert
        return
    system = _system(a.name, b.name, scale, offset)
    if a.exponents != b.exponents:
        with pytest.raises(ValidationError) as err:
            system.validate()
        assert "unit dimension mismatch" in str(err.value) and "\n" not in str(err.value)
        return
    (conn,) = system.validate().connections
    su, ou = conversion(a, b) if a.name != b.name else (1.0, 0.0)
    assert close(conn.scale, scale * su)
    assert close(conn.offset, scale * ou + offset, scale * ou, offset)
