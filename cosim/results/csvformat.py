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
from typing import Any, Iterable, Sequence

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


#: per column format (cosim.fmitypes): the formatter's mode (0-3 compiled; text columns are formatted in Python)
MODES = {"real": 0, "int": 1, "int64": 2, "uint64": 3, "string": 4, "binary": 5}


def formats_of(n_columns: int, integer_columns: Iterable[int] = (), formats: Sequence[str] = ()) -> tuple[str, ...]:
    """Column formats; without them, integer columns are "int" and the rest "real"."""
    if formats:
        return tuple(formats)
    ints = set(integer_columns)
    return tuple("int" if i in ints else "real" for i in range(n_columns))


class RowFormatter:
    """Formats blocks of rows for one file; keeps its output buffer between calls.

    ``formats`` (cosim.fmitypes column formats) say how each column's values are stored; String
    columns are written quoted (RFC 4180: a quote inside is doubled), Binary as ``0x`` and hex digits, both from
    the run's ``texts`` table."""

    def __init__(self, n_columns: int, integer_columns: Iterable[int] = frozenset(), *,
                 compiled: bool = True, formats: Sequence[str] = (), texts: Any = None) -> None:
        self.n_columns = n_columns
        self.integer_columns = sorted(integer_columns)
        self.formats = formats_of(n_columns, integer_columns, formats)
        self.texts = texts
        self.is_int = np.array([MODES[f] for f in self.formats], np.uint8) if n_columns else np.zeros(0, np.uint8)
        text = any(f in ("string", "binary") for f in self.formats)
        self.lib = library() if compiled and not text else None
        self.buf = np.empty(0, np.uint8)

    def __call__(self, block: np.ndarray) -> memoryview:
        """CSV lines for ``block`` (n rows x n_columns), each ending in a newline."""
        if self.lib is None:
            return memoryview(python_rows(block, self.integer_columns, self.formats, self.texts))
        block = np.ascontiguousarray(block, dtype=np.float64)
        need = self.lib.csvfmt_bound(len(block), self.n_columns)
        if len(self.buf) < need:
            self.buf = np.empty(max(need, 2 * len(self.buf)), np.uint8)
        n = self.lib.csvfmt_rows(block.ctypes.data, len(block), self.n_columns, self.is_int.ctypes.data,
                                 self.buf.ctypes.data)   # ctypes releases the GIL for the call
        return self.buf.data[:n]


def python_rows(block: np.ndarray, integer_columns: Iterable[int] = (), formats: Sequence[str] = (),
                texts: Any = None) -> bytes:
    """The reference: ``repr`` of every value, integers as ``str(int(v))`` below 9e15; int64/uint64
    columns from their bits, String and Binary values from ``texts``."""
    block = np.asarray(block, dtype=np.float64)
    rows = block.tolist()
    ints = sorted(integer_columns)
    special = [(i, f) for i, f in enumerate(formats) if f in ("int64", "uint64", "string", "binary")]
    bits = {i: block[:, i].view(np.int64 if f == "int64" else np.uint64).tolist() for i, f in special
            if f in ("int64", "uint64")}
    lines = []
    for n, r in enumerate(rows):
        cells = [repr(v) for v in r]
        for i in ints:
            if abs(r[i]) < INT_LIMIT:
                cells[i] = str(int(r[i]))
        for i, f in special:
            cells[i] = str(bits[i][n]) if i in bits else text_cell(f, texts[int(r[i])])
        lines.append(",".join(cells))
    return ("\n".join(lines) + "\n").encode() if lines else b""


def text_cell(fmt: str, value: Any) -> str:
    """A String as a quoted CSV field, a Binary as 0x and hex digits."""
    if fmt == "binary":
        return "0x" + bytes(value).hex()
    return '"' + str(value).replace('"', '""') + '"'


def header(columns: list[str] | tuple[str, ...]) -> bytes:
    """The header line; names with a comma or a quote (2-D array elements, ``m[1,2]``) are quoted."""
    return (",".join(text_cell("string", c) if ("," in c or '"' in c) else c for c in columns) + "\n").encode()
