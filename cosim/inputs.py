"""External inputs: CSV tables and constants, sampled on the master's step grid in chunks.

Semantics: the value applied for the step from t_n to t_n+1 is the table's value at t_n
(linear interpolation or hold = last row with time <= t_n); before the first row and after the
last row the end values are held. A time stamp given on two consecutive rows is an event: the
later row is the value from that time on. Columns driving inputs of a discrete type (integers,
Enumeration, Boolean, String, Binary) are always held, whatever the table's interpolation, and read
exactly: integers as written (no detour through floats), Booleans as 0/1/true/false, Strings as
text, Binary as hex (``0x00ff`` or ``00ff``).

The reader is strict on purpose: a table read wrong is a wrong answer without an error. So the
file is comma-separated with '.' decimals, every row has exactly as many fields as the header,
header names are unique, the time and mapped columns hold finite numbers, time never decreases
and no time stamp appears on more than two rows; anything else is a one-line error naming the
file, the line and the likely cause (decimal commas, a ';' separator, a trailing ',').
Values are read in the units of the inputs they drive (times in s); a header that names another unit
cosim knows ("Time [ms]", "F [kN]") is an error with the factor, since nothing is converted.
"""

from __future__ import annotations

import csv
import difflib
import io
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import repeat
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np
import pandas as pd

from .errors import CosimError
from .fmitypes import BUS_DTYPE, TextTable, kind_of, parse_binary, start_ids, value_problem
from .system import InputTable
from .units import UnitDef, UnitMismatch, conversion, lookup

CHUNK = 4096  # steps sampled at once: bounded memory, no per-step interpolation call

#: a decimal number as cosim reads it: optional sign, digits with an optional '.', optional exponent
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_DECIMAL_COMMA = re.compile(r"[+-]?\d*,\d+(?:[eE][+-]?\d+)?")
#: other separators a header may use instead of ','
_OTHER_SEPARATORS = {";": "';'", "\t": "a tab"}
#: rows one time stamp may have: two make an event (the later row wins), more are ambiguous
MAX_ROWS_PER_TIME = 2


@dataclass
class CsvTable:
    """A CSV file's header and data rows, checked for shape (not yet for values)."""

    path: Path
    names: list[str]
    rows: list[str]                # the text of each data row
    lines: Sequence[int]           # the file's line number of each data row (the header is line 1 or later)
    numbers: np.ndarray | None     # all cells as float64 when the whole table parsed as numbers (fast path)
    _cells: np.ndarray | None = None

    @property
    def cells(self) -> np.ndarray:
        """(rows, columns) of str cells, stripped (split on demand: the slow path)."""
        if self._cells is None:
            where = str(self.path)
            rows = [_split(line, number, where, self.path.name) for number, line in zip(self.lines, self.rows,
                                                                                        strict=True)]
            self._cells = np.array(rows, dtype=str).reshape(len(rows), len(self.names))
        return self._cells

    def column(self, name: str) -> np.ndarray:
        return self.cells[:, self.names.index(name)]

    def floats(self, name: str) -> np.ndarray:
        """A checked column as float64 (correctly rounded: round-trip exact for repr-written values)."""
        if self.numbers is not None:
            return self.numbers[:, self.names.index(name)].copy()
        return self.column(name).astype(np.float64)


def _decode(path: Path, where: str) -> str:
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise CosimError(f"{where}: {path} is a directory, not a CSV file; name the table file") from None
    except OSError as exc:
        raise CosimError(f"{where}: cannot read {path} ({exc.strerror or exc}); check the path and its "
                         "permissions") from None
    nul = data.find(b"\0")
    if nul >= 0:
        raise CosimError(f"{where}: {path.name} is not a text file (binary data at byte {nul}); "
                         "give a comma-separated CSV table")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _split(line: str, number: int, where: str, name: str) -> list[str]:
    try:
        cells = next(csv.reader([line], skipinitialspace=True, strict=True))
    except csv.Error as exc:
        raise CosimError(f"{where}: line {number} of {name} has malformed quoting ({exc}); "
                         "quote whole fields with '\"'") from None
    return [cell.strip() for cell in cells]


def _field_count_problem(cells: list[str], width: int, number: int, where: str, name: str) -> str:
    n = len(cells)
    fields = f"line {number} of {name} has {n} field{'s' if n != 1 else ''} but the header has {width}"
    if n < width:
        return f"{where}: {fields}; fill in the missing values (every row needs one value per column)"
    if not cells[-1] and all(not c for c in cells[width:]):
        return f"{where}: {fields}; a trailing ','? remove it (or name the extra column in the header)"
    return (f"{where}: {fields}; decimal commas? use '.' as decimal separator and ',' only between fields "
            "(or name the extra column in the header)")


def _header_problem(header: str, names: list[str], number: int, where: str, name: str) -> str | None:
    if len(names) == 1:
        for sep, shown in _OTHER_SEPARATORS.items():
            if sep in header:
                return (f"{where}: the header of {name} (line {number}) is separated by {shown}; cosim reads "
                        "comma-separated tables with '.' as decimal separator: write ',' between fields")
    for i, col in enumerate(names):
        if not col:
            return (f"{where}: column {i + 1} of {name} has no name in the header (line {number})"
                    + ("; a trailing ','? remove it" if i == len(names) - 1 else "; name every column"))
    seen: dict[str, int] = {}
    for i, col in enumerate(names):
        if col in seen:
            return (f"{where}: column {col!r} appears twice in the header of {name} (columns {seen[col] + 1} "
                    f"and {i + 1}); rename one")
        seen[col] = i
    return None


def _check_widths(rows: list[str], lines: Sequence[int], width: int, quoted: bool, where: str, name: str) -> None:
    """An error for the first row with more or fewer fields than the header."""
    if not quoted and (not rows or set(map(str.count, rows, repeat(","))) == {width - 1}):
        return   # the common case at C speed: the fields are what ',' splits
    for number, line in zip(lines, rows, strict=True):
        cells = _split(line, number, where, name)
        if len(cells) != width:
            raise CosimError(_field_count_problem(cells, width, number, where, name))


def _all_numbers(rows: list[str], body: str | None, width: int, quoted: bool) -> np.ndarray | None:
    """Every cell as float64 through pandas' C parser when all are finite numbers, else None.

    ``body`` is the text of the data rows when it is exactly them (no blank lines), to save a join.
    """
    if not rows or quoted:
        return None
    try:
        frame = pd.read_csv(io.StringIO(body if body is not None else "\n".join(rows)), header=None,
                            names=range(width), dtype=np.float64,
                            engine="c", keep_default_na=False, na_values=[], skipinitialspace=True,
                            skip_blank_lines=False)
    except (ValueError, pd.errors.ParserError):
        return None
    values = frame.to_numpy(dtype=np.float64)
    if values.shape != (len(rows), width) or not np.isfinite(values).all():
        return None
    return values


def _text_rows(text: str) -> tuple[list[str], Sequence[int], str | None]:
    """The non-blank lines, their line numbers (1-based) and, without blank lines, the text after the header."""
    if "\r" in text:
        text = text.replace("\r\n", "\n")
    rows = text.split("\n")
    while rows and (not rows[-1] or rows[-1].isspace()):
        rows.pop()
    if all(rows) and not any(map(str.isspace, rows)):
        return rows, range(1, len(rows) + 1), text.split("\n", 1)[1] if len(rows) > 1 else None
    numbered = [(n, line) for n, line in enumerate(rows, start=1) if line and not line.isspace()]
    return [line for _, line in numbered], [n for n, _ in numbered], None


_cache: dict[tuple, CsvTable] = {}   # the last table read: validation, then the run, read it once


def _file_stamp(path: Path | None) -> tuple | None:
    """What identifies a file's present content (device, inode, size, mtime); None if it cannot be read."""
    try:
        st = os.stat(path) if path is not None else None
    except OSError:
        return None
    return (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns) if st is not None else None


def read_table(path: Path, where: str) -> CsvTable:
    """The header and rows of a CSV table; a :class:`CosimError` on the first shape problem."""
    path = Path(path)
    if not path.exists():
        raise CosimError(f"{where}: CSV file not found: {path} (paths are relative to the system file)")
    stamp = _file_stamp(path)
    key = (str(path.resolve()), *stamp) if stamp is not None else None
    if key in _cache:
        return _cache[key]
    table = _read_table(path, where)
    _cache.clear()
    if key is not None:
        _cache[key] = table
    return table


def _read_table(path: Path, where: str) -> CsvTable:
    text = _decode(path, where)
    rows, lines, body = _text_rows(text)
    if not rows:
        raise CosimError(f"{where}: {path.name} is empty (it needs a header row with a time column)")
    names = [cell.strip().strip('"') for cell in _split(rows[0], lines[0], where, path.name)]
    problem = _header_problem(rows[0], names, lines[0], where, path.name)
    if problem:
        raise CosimError(problem)
    rows, lines = rows[1:], lines[1:]
    quoted = '"' in text
    _check_widths(rows, lines, len(names), quoted, where, path.name)
    return CsvTable(path, names, rows, lines, _all_numbers(rows, body, len(names), quoted))


def _time_column(names: list[str], wanted: str) -> str | None:
    if wanted in names:
        return wanted
    for c in names:
        if c.lower() == wanted.lower():
            return c
    return None


def _finite_number(cell: str) -> bool:
    cell = cell.strip()
    return bool(_NUMBER.fullmatch(cell)) and math.isfinite(float(cell))


def _bad_cells(cells: np.ndarray) -> np.ndarray:
    """Indices of the cells that are not finite numbers as cosim reads them (fast when there are none)."""
    try:
        values = cells.astype(np.float64)
    except ValueError:
        return np.array([i for i, cell in enumerate(cells) if not _finite_number(cell)], dtype=int)
    # numpy reads like float(): also "nan", "inf", "1_000"; none of them is a table value
    return np.flatnonzero(~np.isfinite(values) | (np.char.find(cells, "_") >= 0))


def _value_problem(csv_table: CsvTable, col: str, where: str) -> str | None:
    """The first cell of ``col`` that is not a finite number, as a message (None when all are)."""
    if csv_table.numbers is not None:
        return None   # every cell is a finite number
    cells = csv_table.column(col)
    bad = _bad_cells(cells)
    if not bad.size:
        return None
    i = int(bad[0])
    cell = str(cells[i]).strip()
    if not cell:
        what, hint = "the cell is empty", "fill it or remove the row"
    elif cell.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        what, hint = f"{cell!r} is not a finite number", "give a finite value"
    elif _DECIMAL_COMMA.fullmatch(cell):
        what, hint = f"{cell!r} is not a number", "decimal comma? use '.' as decimal separator"
    elif _NUMBER.fullmatch(cell):
        what, hint = f"{cell!r} is too large for a double", "give a value below 1.8e308"
    else:
        what, hint = f"{cell!r} is not a number", "write plain numbers such as 0.25 or 1e-3"
    more = f" (and {bad.size - 1} more rows)" if bad.size > 1 else ""
    return (f"{where}: line {csv_table.lines[i]} of {csv_table.path.name}, column {col!r}: {what}{more}; "
            f"{hint}")


def _time_problem(t: np.ndarray, lines: Sequence[int], where: str, name: str) -> str | None:
    if t.size == 0:
        return f"{where}: {name} has a header but no data rows"
    dec = np.flatnonzero(np.diff(t) < 0)
    if dec.size:
        i = int(dec[0]) + 1
        return (f"{where}: time decreases at line {lines[i]} of {name} ({float(t[i - 1])!r} -> {float(t[i])!r}); "
                "sort the table by time")
    same = np.flatnonzero((t[MAX_ROWS_PER_TIME:] == t[:-MAX_ROWS_PER_TIME]))
    if same.size:
        i = int(same[0])
        return (f"{where}: time {float(t[i])!r} appears on more than {MAX_ROWS_PER_TIME} rows of {name} (lines "
                f"{lines[i]}-{lines[i + MAX_ROWS_PER_TIME]}); a time given twice is an event (the later row "
                "wins), more rows with one time are ambiguous: remove the middle ones")
    return None


def _columns_problems(csv_table: CsvTable, table: InputTable) -> tuple[str | None, list[str]]:
    """The time column's name (None if missing) and the problems of missing columns."""
    names, name = csv_table.names, csv_table.path.name
    shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
    problems = []
    tcol = _time_column(names, table.time_column)
    if tcol is None:
        problems.append(f"{table.label}: no time column {table.time_column!r} in {name} "
                        f"(columns: {shown}); add one or set time_column")
    for col in table.mapping:
        if col not in names:
            near = difflib.get_close_matches(col, names, n=1)
            problems.append(f"{table.label}: column {col!r} not in {name}"
                            + (f"; did you mean {near[0]!r}?" if near else f" (columns: {shown})"))
    return tcol, problems


#: a column header that names its unit, "Time [s]", "F [kN]" (a space before the bracket: "y[1]" is an element)
_HEADER_UNIT = re.compile(r"^.*\S\s+\[([^\]]+)\]$")


def header_unit(name: str) -> UnitDef | None:
    """The unit a column header names ("F [kN]" -> kN), if cosim knows that unit (else None)."""

    match = _HEADER_UNIT.match(name)
    return lookup(match.group(1).strip()) if match else None


def header_unit_problems(table: InputTable,
                         targets: Mapping[str, tuple[str, str | None, dict[str, UnitDef] | None]]) -> list[str]:
    """Headers that name a unit other than the one cosim reads the column in: cosim does not convert table
    values, so "Time [ms]" would be read as seconds and "F [kN]" as newtons.

    ``targets``: column -> (input it drives, that input's unit, its FMU's unit definitions)."""
    assert table.file is not None
    problems = []
    wanted = {c: (target, lookup(unit, defined)) for c, (target, unit, defined) in targets.items() if unit}
    time_col = _time_column(read_table(table.file, table.label).names, table.time_column)
    for col, (target, dst) in [(time_col, ("time", lookup("s"))), *wanted.items()]:
        src = header_unit(col) if col else None
        if src is None or dst is None:
            continue
        try:
            factor, offset = conversion(src, dst)
        except UnitMismatch as exc:
            problems.append(f"{table.label}: column {col!r} is in {src.name} but {target} is in {dst.name} ({exc})")
            continue
        if (factor, offset) != (1.0, 0.0):
            what = "cosim reads times in s" if target == "time" else f"{target} is in {dst.name}"
            problems.append(f"{table.label}: column {col!r} is in {src.name} and {what}; cosim does not convert "
                            f"table values: convert the column to {dst.name} (x {factor:g}"
                            + (f" + {offset:g}" if offset else "") + ")")
    return problems


def check_csv_table(table: InputTable, types: Mapping[str, str] | None = None,
                    numeric: Iterable[str] | None = None) -> list[str]:
    """Every problem of a CSV input table, as messages (empty list when fine).

    ``types``: column -> FMI type of the input it drives; columns of discrete types are checked by
    ``check_held_columns`` instead of as numbers (``numeric``: only these mapped columns are numbers)."""
    assert table.file is not None
    try:
        csv_table = read_table(table.file, table.label)
    except CosimError as exc:
        return [str(exc)]
    tcol, problems = _columns_problems(csv_table, table)
    held = {c for c, t in (types or {}).items() if kind_of(t) != "real"}
    if numeric is not None:
        held |= set(table.mapping) - set(numeric)
    cols = ([tcol] if tcol else []) + [c for c in table.mapping if c in csv_table.names and c != tcol
                                       and c not in held]
    for col in cols:
        problem = _value_problem(csv_table, col, table.label)
        if problem:
            problems.append(problem)
    if tcol is not None and not problems:
        t = csv_table.floats(tcol)
        problem = _time_problem(t, csv_table.lines, table.label, csv_table.path.name)
        if problem:
            problems.append(problem)
    return problems


def _parse_cell(text: str, type_name: str) -> object:
    """One CSV cell as a value of an input of ``type_name`` (raises ValueError)."""
    kind = kind_of(type_name)
    text = text.strip()
    if kind in ("int", "uint"):
        try:
            return int(text)
        except ValueError:
            x = float(text)
            if not x.is_integer():
                raise
            return int(x)
    if kind == "bool":
        low = text.lower()
        if low in ("1", "true", "1.0"):
            return True
        if low in ("0", "false", "0.0"):
            return False
        raise ValueError(text)
    if kind == "binary":
        data = parse_binary(text)
        if data is None:
            raise ValueError(text)
        return data
    return text   # String


def check_held_columns(table: InputTable, types: Mapping[str, str], items: Mapping[str, tuple | None]) -> list[str]:
    """Columns driving discrete inputs: each cell must be a value of its input's type (ranges included)."""
    assert table.file is not None
    try:
        csv_table = read_table(table.file, table.label)
    except CosimError as exc:
        return [str(exc)]
    problems = []
    for col, type_name in types.items():
        if col not in csv_table.names:
            continue   # reported by check_csv_table
        for line, text in zip(csv_table.lines, csv_table.column(col).tolist(), strict=True):
            try:
                value = _parse_cell(text, type_name)
            except ValueError:
                what = {"bool": "true/false or 1/0", "binary": "hex digits"}.get(kind_of(type_name), "an integer")
                problems.append(f"{table.label}: column {col!r} has {text!r} at line {line} of "
                                f"{csv_table.path.name}, but its input is {type_name} and needs {what}")
                break
            problem = value_problem(type_name, value, items.get(col)) if kind_of(type_name) != "string" else None
            if problem:
                problems.append(f"{table.label}: column {col!r} = {text} at line {line} of {csv_table.path.name} "
                                f"{problem} (the type of the input it drives)")
                break
    return problems


def _checked_table(table: InputTable, types: Mapping[str, str] | None,
                   numeric: Iterable[str]) -> tuple[CsvTable, np.ndarray]:
    """The table (raising its first problem) and its time column, for a source to sample."""
    problems = check_csv_table(table, types, numeric=numeric)
    if problems:
        raise CosimError(problems[0])
    assert table.file is not None
    csv_table = read_table(table.file, table.label)
    tcol = _time_column(csv_table.names, table.time_column)
    assert tcol is not None
    return csv_table, csv_table.floats(tcol)


class HeldSource:
    """CSV columns driving inputs of discrete types: exact values, held (last row with time <= t).

    The values are those the bus carries (integers, 0/1, ids of Strings and Binaries in ``texts``)."""

    def __init__(self, table: InputTable, columns: list[str], types: list[str], texts: TextTable) -> None:
        csv_table, self.time = _checked_table(table, dict(zip(columns, types, strict=True)), numeric=())
        kind = kind_of(types[0]) if types else "int"
        cols = []
        for col, type_name in zip(columns, types, strict=True):
            values = [start_ids(kind, _parse_cell(t, type_name), texts) for t in csv_table.column(col).tolist()]
            cols.append(np.asarray(values, dtype=BUS_DTYPE[kind]))
        self.values = np.column_stack(cols) if cols else np.zeros((len(self.time), 0), BUS_DTYPE[kind])
        self.columns = columns

    def sample(self, times: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self.time, times + 1e-12 * np.maximum(1.0, np.abs(times)), side="right") - 1
        return self.values[np.clip(idx, 0, len(self.time) - 1)]


#: (file stamp, table, columns) -> (time, values) of checked tables: the runs of a study read one table
_SOURCES: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _source_arrays(table: InputTable, columns: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Time and value columns of a checked table, read and checked again only when the file changed."""
    stamp = _file_stamp(table.file)
    key = (stamp, table, tuple(columns))
    hit = _SOURCES.get(key) if stamp is not None else None
    if hit is None:
        csv_table, time = _checked_table(table, None, numeric=columns)
        values = (np.column_stack([csv_table.floats(c) for c in columns]) if columns
                  else np.zeros((len(time), 0)))
        hit = (time, values)
        for array in hit:   # shared by the runs: a write would be a bug, so it raises
            array.setflags(write=False)
        if stamp is not None:
            if len(_SOURCES) >= 16:
                _SOURCES.clear()
            _SOURCES[key] = hit
    return hit


class CsvSource:
    """One CSV table feeding some bus entries; sampled per chunk of steps."""

    def __init__(self, table: InputTable, columns: list[str]) -> None:
        self.time, self.values = _source_arrays(table, columns)
        self.hold = table.interpolation == "hold"
        self.columns = columns

    def sample(self, times: np.ndarray) -> np.ndarray:
        """Values at ``times`` (shape len(times) x ncols)."""
        if self.hold:
            idx = np.searchsorted(self.time, times + 1e-12 * np.maximum(1.0, np.abs(times)), side="right") - 1
            return self.values[np.clip(idx, 0, len(self.time) - 1)]
        out = np.empty((len(times), self.values.shape[1]))
        # at repeated time stamps (events) np.interp takes the later row: the value after the event
        for j in range(self.values.shape[1]):
            out[:, j] = np.interp(times, self.time, self.values[:, j])
        return out


class ExternalInputs:
    """All CSV tables and constants, writing into their slice of the real bus at each step; ``held``
    (tables driving inputs of discrete types) into their own kind's bus."""

    def __init__(self, sources: list[tuple[CsvSource, np.ndarray]], constants: list[tuple[float, int]],
                 t0: float, h: float, held: list[tuple[HeldSource, np.ndarray, np.ndarray]] | None = None) -> None:
        self.sources = sources          # (source, bus indices)
        self.constants = constants      # (value, bus index)
        self.held = held or []          # (source, bus of its kind, bus indices)
        self.t0, self.h = t0, h
        self._chunk_start = -1
        self._chunks: list[np.ndarray] = []
        self._held_chunks: list[np.ndarray] = []

    @property
    def active(self) -> bool:
        """Whether any table drives an input (constants are set once)."""
        return bool(self.sources or self.held)

    def apply(self, n: int, bus: np.ndarray) -> None:
        """Write the input values at t_n into ``bus`` (the real bus) and the held ones into theirs."""
        if not (self.sources or self.held):
            return
        start = n - n % CHUNK
        if start != self._chunk_start:
            times = self.t0 + self.h * np.arange(start, start + CHUNK, dtype=float)
            self._chunks = [src.sample(times) for src, _ in self.sources]
            self._held_chunks = [src.sample(times) for src, _, _ in self.held]
            self._chunk_start = start
        row = n - start
        for (_, idx), chunk in zip(self.sources, self._chunks, strict=True):
            bus[idx] = chunk[row]
        for (_, target, idx), chunk in zip(self.held, self._held_chunks, strict=True):
            target[idx] = chunk[row]

    def apply_once(self, n: int, bus: np.ndarray) -> None:
        """``apply`` for one step outside the stepping (initialization): only t_n is sampled, not its chunk
        (the compiled loop samples its own chunks; the Python loop samples this one when it gets there)."""
        times = self.t0 + self.h * np.arange(n, n + 1, dtype=float)   # the chunk's arithmetic for t_n
        for source, idx in self.sources:
            bus[idx] = source.sample(times)[0]
        for held, target, idx in self.held:
            target[idx] = held.sample(times)[0]

    def apply_constants(self, bus: np.ndarray) -> None:
        for value, i in self.constants:
            bus[i] = value
