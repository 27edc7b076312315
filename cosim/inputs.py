"""External inputs: CSV tables and constants, sampled on the master's step grid in chunks.

Semantics: the value applied for the step from t_n to t_n+1 is the table's value at t_n
(linear interpolation or hold = last row with time <= t_n); before the first row and after the
last row the end values are held. A time stamp given on two consecutive rows is an event: the
later row is the value from that time on.

The reader is strict on purpose: a table read wrong is a wrong answer without an error. So the
file is comma-separated with '.' decimals, every row has exactly as many fields as the header,
header names are unique, the time and mapped columns hold finite numbers, time never decreases
and no time stamp appears on more than two rows; anything else is a one-line error naming the
file, the line and the likely cause (decimal commas, a ';' separator, a trailing ',').
"""

from __future__ import annotations

import csv
import difflib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import CosimError
from .system import InputTable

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
    """A CSV file's header and data cells, checked for shape (not yet for values)."""

    path: Path
    names: list[str]
    rows: list[list[str]]
    lines: list[int]          # the file's line number of each data row (the header is line 1 or later)

    def column(self, name: str) -> list[str]:
        i = self.names.index(name)
        return [row[i] for row in self.rows]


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


def read_table(path: Path, where: str) -> CsvTable:
    """The header and cells of a CSV table; a :class:`CosimError` on the first shape problem."""
    path = Path(path)
    if not path.exists():
        raise CosimError(f"{where}: CSV file not found: {path} (paths are relative to the system file)")
    text = _decode(path, where)
    numbered = [(n, line) for n, line in enumerate(text.replace("\r\n", "\n").split("\n"), start=1)
                if line.strip()]
    if not numbered:
        raise CosimError(f"{where}: {path.name} is empty (it needs a header row with a time column)")
    header_number, header = numbered[0]
    names = [cell.strip().strip('"') for cell in _split(header, header_number, where, path.name)]
    problem = _header_problem(header, names, header_number, where, path.name)
    if problem:
        raise CosimError(problem)
    rows, lines = [], []
    for number, line in numbered[1:]:
        cells = _split(line, number, where, path.name)
        if len(cells) != len(names):
            raise CosimError(_field_count_problem(cells, len(names), number, where, path.name))
        rows.append(cells)
        lines.append(number)
    return CsvTable(path, names, rows, lines)


def _time_column(names: list[str], wanted: str) -> str | None:
    if wanted in names:
        return wanted
    for c in names:
        if c.lower() == wanted.lower():
            return c
    return None


def _value_problem(csv_table: CsvTable, col: str, where: str) -> str | None:
    """The first cell of ``col`` that is not a finite number, as a message (None when all are)."""
    cells = csv_table.column(col)
    bad = [i for i, cell in enumerate(cells) if not _NUMBER.fullmatch(cell)]
    if not bad:
        values = np.array(cells, dtype=str).astype(np.float64)
        bad = list(np.flatnonzero(~np.isfinite(values)))
        if not bad:
            return None
        why = "is not a finite number (too large for a double)"
    else:
        why = "is not a number"
    i = int(bad[0])
    cell = cells[i]
    if not cell:
        what, hint = "is empty", "fill it or remove the row"
    elif cell.lower().lstrip("+-") in ("nan", "inf", "infinity"):
        what, hint = f"{cell!r} is not a finite number", "give a finite value"
    elif _DECIMAL_COMMA.fullmatch(cell):
        what, hint = f"{cell!r} is not a number", "decimal comma? use '.' as decimal separator"
    else:
        what, hint = f"{cell!r} {why}", "write plain numbers such as 0.25 or 1e-3"
    more = f" (and {len(bad) - 1} more rows)" if len(bad) > 1 else ""
    return (f"{where}: line {csv_table.lines[i]} of {csv_table.path.name}, column {col!r}: {what}{more}; "
            f"{hint}")


def _time_problem(t: np.ndarray, lines: list[int], where: str, name: str) -> str | None:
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


def check_csv_table(table: InputTable) -> list[str]:
    """Every problem of a CSV input table, as messages (empty list when fine)."""
    assert table.file is not None
    try:
        csv_table = read_table(table.file, table.label)
    except CosimError as exc:
        return [str(exc)]
    tcol, problems = _columns_problems(csv_table, table)
    cols = ([tcol] if tcol else []) + [c for c in table.mapping if c in csv_table.names and c != tcol]
    for col in cols:
        problem = _value_problem(csv_table, col, table.label)
        if problem:
            problems.append(problem)
    if tcol is not None and not problems:
        t = np.array(csv_table.column(tcol), dtype=str).astype(np.float64)
        problem = _time_problem(t, csv_table.lines, table.label, csv_table.path.name)
        if problem:
            problems.append(problem)
    return problems


class CsvSource:
    """One CSV table feeding some bus entries; sampled per chunk of steps."""

    def __init__(self, table: InputTable, columns: list[str]) -> None:
        problems = check_csv_table(table)
        if problems:
            raise CosimError(problems[0])
        assert table.file is not None
        csv_table = read_table(table.file, table.label)
        tcol = _time_column(csv_table.names, table.time_column)
        assert tcol is not None

        def floats(col: str) -> np.ndarray:   # numpy's correctly rounded conversion: round-trip exact
            return np.array(csv_table.column(col), dtype=str).astype(np.float64)
        self.time = floats(tcol)
        self.values = np.column_stack([floats(c) for c in columns]) if columns else np.zeros((len(self.time), 0))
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
    """All CSV tables and constants, writing into their slice of the real bus at each step."""

    def __init__(self, sources: list[tuple[CsvSource, np.ndarray]], constants: list[tuple[float, int]],
                 t0: float, h: float) -> None:
        self.sources = sources          # (source, bus indices)
        self.constants = constants      # (value, bus index)
        self.t0, self.h = t0, h
        self._chunk_start = -1
        self._chunks: list[np.ndarray] = []

    def apply(self, n: int, bus: np.ndarray) -> None:
        """Write the input values at t_n into ``bus``."""
        if not self.sources:
            return
        start = n - n % CHUNK
        if start != self._chunk_start:
            times = self.t0 + self.h * np.arange(start, start + CHUNK, dtype=float)
            self._chunks = [src.sample(times) for src, _ in self.sources]
            self._chunk_start = start
        row = n - start
        for (_, idx), chunk in zip(self.sources, self._chunks, strict=True):
            bus[idx] = chunk[row]

    def apply_constants(self, bus: np.ndarray) -> None:
        for value, i in self.constants:
            bus[i] = value
