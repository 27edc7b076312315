"""The compiled CSV formatter writes exactly what ``repr`` writes, and every cell reads back bit-exactly.

Property-based (hypothesis, arbitrary doubles: subnormals, huge, negative zero, integer-valued,
NaN, infinities) and on the families where shortest-digit algorithms go wrong: powers of two
(the gap below is half the gap above) and their neighbours, powers of ten and their neighbours,
the smallest subnormals, integers around 2^53, and random bit patterns.
"""

from __future__ import annotations

import math
import struct
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.results import csvformat
from cosim.results.csvformat import RowFormatter, python_rows

pytestmark = pytest.mark.skipif(csvformat.library() is None, reason="no C compiler: the Python formatter is used")


def _bits(x: float) -> int:
    return struct.unpack("<Q", struct.pack("<d", x))[0]


def _compiled(values, n_columns: int = 1, integer_columns: frozenset[int] = frozenset()) -> bytes:
    block = np.asarray(values, np.float64).reshape(-1, n_columns)
    return bytes(RowFormatter(n_columns, integer_columns)(block))


def _same_as_repr(values) -> None:
    block = np.asarray(values, np.float64).reshape(-1, 1)
    got, want = _compiled(block), python_rows(block)
    if got != want:
        bad = [(g, w) for g, w in zip(got.split(b"\n"), want.split(b"\n"), strict=True) if g != w]
        pytest.fail(f"{len(bad)} values differ from repr, e.g. {bad[:5]}")


@settings(max_examples=400, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True), min_size=1, max_size=40))
def test_every_double_prints_as_repr_and_reads_back_bit_exactly(values):
    text = _compiled(values).decode()
    assert text == python_rows(np.array(values).reshape(-1, 1)).decode()
    for v, cell in zip(values, text.splitlines(), strict=True):
        assert cell == repr(v)
        back = float(cell)
        assert (math.isnan(v) and math.isnan(back)) or _bits(back) == _bits(v)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(allow_nan=False, allow_infinity=False),
                          st.integers(-2 ** 62, 2 ** 62).map(float),
                          st.booleans().map(float),
                          st.floats(allow_nan=True, allow_infinity=True)), min_size=1, max_size=30))
def test_integer_columns_print_as_integers_below_9e15(rows):
    ints = frozenset({1, 2, 3})
    text = _compiled(rows, 4, ints).decode()
    assert text.encode() == python_rows(np.array(rows), ints)
    for row, line in zip(rows, text.splitlines(), strict=True):
        cells = line.split(",")
        assert cells[0] == repr(row[0])
        for v, cell in zip(row[1:], cells[1:], strict=True):
            assert cell == (str(int(v)) if abs(v) < 9e15 else repr(v))
            back = float(cell)
            assert (math.isnan(v) and math.isnan(back)) or (abs(v) < 9e15 and back == int(v)) or back == v


def test_powers_of_two_and_ten_and_their_neighbours():
    values = []
    for e in range(-1074, 1024):
        x = math.ldexp(1.0, e)
        values += [x, math.nextafter(x, 0.0), math.nextafter(x, math.inf), -x]
    for e in range(-323, 309):
        x = float(f"1e{e}")
        values += [x, math.nextafter(x, 0.0), math.nextafter(x, math.inf)]
    _same_as_repr(values)


def test_subnormals_integers_and_short_decimals():
    _same_as_repr(np.arange(1, 20001) * 5e-324)
    _same_as_repr(np.concatenate([np.arange(2 ** 53 - 3000, 2 ** 53 + 3000, dtype=np.float64),
                                  np.arange(0, 20000, dtype=np.float64), -np.arange(0, 2000, dtype=np.float64)]))
    _same_as_repr([float(f"{m}e{e}") for e in range(-330, 310, 3) for m in (1, 2, 5, 25, 125, 999, 12345,
                                                                             314159265358979, 99999999999999999)])
    _same_as_repr([0.0, -0.0, 0.1, 0.2, 0.3, 1 / 3, 2 / 3, 1e-4, 1e-5, 1e15, 1e16, 1e17, 0.30000000000000004,
                   1.7976931348623157e308, 2.2250738585072014e-308, 5e-324, math.pi, math.e])


def test_random_bit_patterns():
    rng = np.random.default_rng(20261216)
    _same_as_repr(rng.integers(0, 2 ** 64, 300_000, dtype=np.uint64).view(np.float64))
    _same_as_repr(rng.standard_normal(100_000) * 10.0 ** rng.integers(-30, 30, 100_000))


def _floor_log2(x: Fraction) -> int:
    k = x.numerator.bit_length() - x.denominator.bit_length()
    while Fraction(2) ** k > x:
        k -= 1
    while Fraction(2) ** (k + 1) <= x:
        k += 1
    return k


def test_the_tables_match_their_definition():
    """Recomputed with exact fractions: g = floor(10^-k / 2^r) + 1 with 2^125 <= 10^-k / 2^r < 2^126,
    k = floor(log10(2^q)) and floor(log10(3/4 2^q)), h = q + floor(log2(10^-k)) + 2."""
    g, kh = csvformat.tables()
    for i, k in enumerate(range(csvformat.K_MIN, csvformat.K_MAX + 1)):
        p = Fraction(10) ** -k
        r = _floor_log2(p) - 125
        beta = p / Fraction(2) ** r
        assert 2 ** 125 <= beta < 2 ** 126
        assert (int(g[2 * i]) << 64) | int(g[2 * i + 1]) == math.floor(beta) + 1
    for j, q in enumerate(range(csvformat.Q_MIN, csvformat.Q_MAX + 1)):
        for slot, x in ((0, Fraction(2) ** q), (2, Fraction(3, 4) * Fraction(2) ** q)):
            k, h = int(kh[4 * j + slot]), int(kh[4 * j + slot + 1])
            assert Fraction(10) ** k <= x < Fraction(10) ** (k + 1)
            assert h == q + _floor_log2(Fraction(10) ** -k) + 2


def test_the_python_fallback_writes_the_same_bytes():
    rng = np.random.default_rng(3)
    block = rng.standard_normal((50, 5))
    block[:, 2] = rng.integers(-5, 5, 50)
    assert bytes(RowFormatter(5, {2}, compiled=False)(block)) == bytes(RowFormatter(5, {2})(block))
