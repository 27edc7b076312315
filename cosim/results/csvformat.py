"""CSV text for blocks of recorded rows, byte for byte what ``repr`` prints, fast and without the GIL.

Floats are written in the shortest form that reads back bit-exactly, exactly as Python's
``repr`` writes them (``0.1``, ``1e-05``, ``1e+16``, ``-0.0``, ``nan``, ``inf``); integer and
boolean columns as integers below 9e15 (beyond that a float column's form). The compiled
formatter (``csvfmt.c``, Schubfach shortest digits, built with gcc on first use) costs about
0.03 us per value instead of repr's 0.4 us and runs with the GIL released, so a writer thread
formats while the master steps. Without a C compiler the same text comes from ``repr``.
"""

from __future__ import annotations

import ctypes
import logging
import math
import threading
from pathlib import Path
from typing import Iterable

import numpy as np

SOURCE = Path(__file__).with_name("csvfmt.c")
CFLAGS = ["-std=gnu99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror"]
Q_MIN, Q_MAX = -1074, 971       # binary exponents of doubles, v = c 2^q
K_MIN, K_MAX = -324, 292        # the decimal exponents they need
INT_LIMIT = 9.0e15              # integer columns print as integers below this magnitude

_lib: ctypes.CDLL | None = None
_lib_failed = False
_lock = threading.Lock()


def _ge_pow10(num: int, den: int, k: int) -> bool:
    """num/den >= 10^k, exactly."""
    return num * 10 ** -k >= den if k < 0 else num >= den * 10 ** k


def _floor_log10(num: int, den: int) -> int:
    """floor(log10(num/den)) for positive integers, exactly (a float estimate, then corrected)."""
    k = math.floor(math.log10(num) - math.log10(den))
    while not _ge_pow10(num, den, k):
        k -= 1
    while _ge_pow10(num, den, k + 1):
        k += 1
    return k


def _floor_log2_pow10(e: int) -> int:
    """floor(log2(10^e)), exactly (10^e is a power of two only for e = 0)."""
    return (10 ** e).bit_length() - 1 if e >= 0 else -(10 ** -e).bit_length()


def tables() -> tuple[np.ndarray, np.ndarray]:
    """The formatter's tables, computed exactly with Python integers.

    ``g``: for each k, 10^-k = beta 2^r with 2^125 <= beta < 2^126 and g = floor(beta) + 1, as
    (high, low) 64-bit halves. ``kh``: for each q, k = floor(log10(2^q)) (regular spacing) or
    floor(log10(3/4 2^q)) (a power of two: the gap below is half the gap above) and the shift
    h = q + floor(log2(10^-k)) + 2 that scales 4c to the 127-bit fixed point of g.
    """
    g = np.empty(2 * (K_MAX - K_MIN + 1), np.uint64)
    for i, k in enumerate(range(K_MIN, K_MAX + 1)):
        r = _floor_log2_pow10(-k) - 125
        if k <= 0:   # 10^-k an integer
            n = 10 ** -k
            floor_beta = n >> r if r >= 0 else n << -r
        else:
            floor_beta = (1 << -r) // 10 ** k
        assert 2 ** 125 <= floor_beta < 2 ** 126
        gi = floor_beta + 1
        g[2 * i], g[2 * i + 1] = gi >> 64, gi & (2 ** 64 - 1)
    kh = np.empty(4 * (Q_MAX - Q_MIN + 1), np.int16)
    for j, q in enumerate(range(Q_MIN, Q_MAX + 1)):
        two_q = (1 << q, 1) if q >= 0 else (1, 1 << -q)
        for slot, (num, den) in ((0, two_q), (2, (3 * two_q[0], 4 * two_q[1]))):
            k = _floor_log10(num, den)
            h = q + _floor_log2_pow10(-k) + 2
            assert 1 <= h <= 6   # (4c + 2) << h stays below 2^61
            kh[4 * j + slot], kh[4 * j + slot + 1] = k, h
    return g, kh


def library() -> ctypes.CDLL | None:
    """The compiled formatter, built and initialized once; None (with a warning) without a compiler."""
    global _lib, _lib_failed
    with _lock:
        if _lib is None and not _lib_failed:
            try:
                from ..native import compile_shared
                lib = ctypes.CDLL(str(compile_shared(SOURCE, "csvfmt", CFLAGS, subdir="csvfmt")))
            except Exception as exc:   # no gcc, no writable cache: slower, same bytes
                logging.getLogger("cosim").warning(
                    "compiled CSV formatter unavailable (%s); results are formatted in Python (slower)", exc)
                _lib_failed = True
                return None
            lib.csvfmt_rows.restype = ctypes.c_size_t
            lib.csvfmt_rows.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_size_t, ctypes.c_void_p,
                                        ctypes.c_void_p]
            lib.csvfmt_bound.restype = ctypes.c_size_t
            lib.csvfmt_bound.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
            g, kh = tables()
            lib.csvfmt_init(g.ctypes.data_as(ctypes.c_void_p), kh.ctypes.data_as(ctypes.c_void_p))
            _lib = lib
        return _lib


class RowFormatter:
    """Formats blocks of rows for one file; keeps its output buffer between calls."""

    def __init__(self, n_columns: int, integer_columns: Iterable[int] = frozenset(), *,
                 compiled: bool = True) -> None:
        self.n_columns = n_columns
        self.integer_columns = sorted(integer_columns)
        self.is_int = np.zeros(n_columns, np.uint8)
        self.is_int[self.integer_columns] = 1
        self.lib = library() if compiled else None
        self.buf = np.empty(0, np.uint8)

    def __call__(self, block: np.ndarray) -> memoryview:
        """CSV lines for ``block`` (n rows x n_columns), each ending in a newline."""
        if self.lib is None:
            return memoryview(python_rows(block, self.integer_columns))
        block = np.ascontiguousarray(block, dtype=np.float64)
        need = self.lib.csvfmt_bound(len(block), self.n_columns)
        if len(self.buf) < need:
            self.buf = np.empty(max(need, 2 * len(self.buf)), np.uint8)
        n = self.lib.csvfmt_rows(block.ctypes.data, len(block), self.n_columns, self.is_int.ctypes.data,
                                 self.buf.ctypes.data)   # ctypes releases the GIL for the call
        return self.buf.data[:n]


def python_rows(block: np.ndarray, integer_columns: Iterable[int] = ()) -> bytes:
    """The reference: ``repr`` of every value, integers as ``str(int(v))`` below 9e15."""
    rows = np.asarray(block, dtype=np.float64).tolist()
    ints = sorted(integer_columns)
    lines = []
    for r in rows:
        cells = [repr(v) for v in r]
        for i in ints:
            if abs(r[i]) < INT_LIMIT:
                cells[i] = str(int(r[i]))
        lines.append(",".join(cells))
    return ("\n".join(lines) + "\n").encode() if lines else b""


def header(columns: list[str] | tuple[str, ...]) -> bytes:
    return (",".join(columns) + "\n").encode()
