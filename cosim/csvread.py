"""Lenient reader for result CSVs written by other tools, returning a DataFrame with a ``time`` column.

Our own recorder writes a strict format (one header row, ``time`` first, ``component.variable``
names, round-trip floats). Other masters and exporters differ in small ways; this reader accepts:

- ``time``, ``Time``, ``"time"`` or ``time [s]`` as the time column (moved to the front, named ``time``),
- quoted names (``"plant.z"``) and surrounding whitespace,
- type or unit suffixes separated by whitespace: ``x [REAL]``, ``n [Integer]``, ``z [m]``,
  ``v (m/s)`` (an array index written without a space, ``r[1]``, is part of the name and kept),
- ``,`` / ``", "`` / ``;`` / tab / whitespace separators, a decimal comma with ``;``, trailing
  separators, ``#`` comment lines,
- libcosim's ``Time, StepCount, x [Real]`` layout (``StepCount`` is dropped),
- FMPy's ``write_csv`` layout (quoted names, ``"time"``, ``True``/``False`` booleans),
- a name map for renamed signals.

Every problem the user can fix (empty file, no header, no time column, a cell that is not a
number, time running backwards) is a :class:`cosim.errors.CosimError` whose one-line message names
the file, the line and the fix.
"""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Mapping
from os import PathLike
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.errors import CosimError

__all__ = ["read_csv", "normalize_name", "apply_name_map", "TIME"]

TIME = "time"

_TIME_ALIASES = ("time", "t")  # in order of preference
_DROP_COLUMNS = {"stepcount", "step_count"}
# a suffix separated by whitespace: "x [REAL]", "z [m]", "v (m/s)"; not "r[1]" (array index)
_SUFFIX = re.compile(r"\s+[\[(]([^\])]*)[\])]\s*$")
_TRUE = {"true", "t", "yes"}
_FALSE = {"false", "f", "no"}


def normalize_name(raw: str) -> str:
    """Strip quotes, whitespace and a space-separated ``[TYPE]``/``[unit]`` suffix from a column name.

    The suffix carries no identity (libcosim adds the FMI type, some tools the unit), so two files
    naming the same signal ``x [REAL]`` and ``x`` must compare as the same column.
    """
    name = raw.strip().strip('"').strip("'").strip()
    while True:
        match = _SUFFIX.search(name)
        if match is None:
            break
        name = name[: match.start()].rstrip()
    return name.strip('"').strip()


def apply_name_map(frame: pd.DataFrame, name_map: Mapping[str, str] | None, *,
                   source: str = "data") -> pd.DataFrame:
    """Rename columns ``old -> new`` where present; refuse a rename that would duplicate a column."""
    if not name_map:
        return frame
    renames = {old: new for old, new in name_map.items() if old in frame.columns and old != new}
    for old, new in renames.items():
        if new in frame.columns and new not in renames:
            raise CosimError(
                f"{source}: cannot rename column '{old}' to '{new}': a column '{new}' already exists; "
                f"drop one of the two mappings or columns")
    return frame.rename(columns=renames)


def _sniff_separator(header: str) -> str:
    counts = {sep: header.count(sep) for sep in (",", ";", "\t")}
    best = max(counts, key=lambda sep: counts[sep])
    if counts[best] == 0:
        return "," if " " not in header.strip() else r"\s+"
    return best


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _to_float(series: pd.Series, column: str, line_numbers: list[int], source: str) -> np.ndarray:
    """Convert one text column to float64; booleans become 0/1; anything else is a clear error."""
    text = series.astype(str).str.strip().str.strip('"')
    lowered = text.str.lower()
    text = text.mask(lowered.isin(_TRUE), "1").mask(lowered.isin(_FALSE), "0")
    text = text.mask(lowered.isin({"", "nan"}), "nan")
    if not text.str.contains("_", regex=False).any():   # numpy reads "1_0" as 10: not a number here
        try:  # numpy parses each cell with the exact (round-trip) decimal conversion
            return text.to_numpy(dtype=str).astype(np.float64)
        except ValueError:
            pass
    values = pd.to_numeric(text.str.replace("_", " ", regex=False), errors="coerce").to_numpy(dtype=float)
    bad = np.isnan(values) & ~text.str.lower().isin({"nan", "inf", "-inf", "+inf"}).to_numpy()
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        cell = series.iloc[row]
        raise NotNumeric(f"{source}:{line_numbers[row]}: column '{column}' has {cell!r}, "
                         f"which is not a number; {_number_hint(cell)}")
    return values


def _number_hint(cell) -> str:
    if isinstance(cell, str) and len(cell.strip().split()) > 1 and all(_is_number(p) for p in cell.strip().split()):
        return "array-valued cells are not supported; write one column per element"
    if isinstance(cell, str) and re.fullmatch(r"[+-]?\d*[.,]\d+([.,]\d+)+", cell.strip()):
        return "thousands separators or mixed decimal separators? write plain numbers with one decimal separator"
    if isinstance(cell, str) and re.fullmatch(r"[+-]?\d*,\d+([eE][+-]?\d+)?", cell.strip()):
        return "decimal comma? use '.' as decimal separator (or ';' between fields)"
    return "every data cell must be a number (or true/false)"


class NotNumeric(CosimError):
    """A data cell that is not a number (its column may still be left out of a comparison)."""


def _fast_numbers(data_lines, separator: str, n_fields: int, width: int,
                  decimal: str = ".") -> list[np.ndarray] | None:
    """All-numeric, rectangular files (the common case) through pandas' C parser; else ``None``."""
    if separator == r"\s+":
        return None
    try:  # pandas >= 3 parses floats round-trip exactly by default (tested)
        table = pd.read_csv(io.StringIO("\n".join(line for _, line in data_lines)), header=None,
                            names=range(n_fields), sep=separator, skipinitialspace=True,
                            dtype=np.float64, engine="c", keep_default_na=False, decimal=decimal,
                            na_values=["", "nan", "NaN", "NAN"])
    except (ValueError, TypeError, pd.errors.ParserError):
        return None
    if table.shape != (len(data_lines), n_fields):
        return None
    if table.isna().to_numpy().any():
        # short rows are padded with NaN: make sure every NaN was written as such
        if any(line.count(separator) != n_fields - 1 for _, line in data_lines):
            return None
        if not table.iloc[:, width:].isna().all().all():
            return None
    return [table.iloc[:, i].to_numpy(dtype=np.float64) for i in range(width)]


def _split_rows(data_lines, separator: str) -> list[list[str]]:
    if separator == r"\s+":
        return [line.split() for _, line in data_lines]
    return list(csv.reader((line for _, line in data_lines), delimiter=separator, skipinitialspace=True))


def _shape_problem(number: int, row: list[str], width: int, separator: str, source: str) -> str | None:
    """A row that does not fit the header; trailing empty fields (trailing separators) are fine."""
    if len(row) == width or (len(row) > width and all(not cell.strip() for cell in row[width:])):
        return None
    fields = f"{source}:{number}: row has {len(row)} values but the header names {width} columns"
    if len(row) > width and separator == ",":
        return f"{fields}; decimal commas? use '.' as decimal separator (or ';' between fields)"
    return f"{fields}; check the separator and that every row is complete"


def _careful_numbers(data_lines, separator: str, names: list[str], source: str,
                     decimal: str = ".", keep_text: bool = False) -> tuple[list[np.ndarray], dict[str, str]]:
    """Cell-by-cell parsing with a message naming the line and column of the first problem.

    With ``keep_text`` a column with cells that are not numbers is kept as text and its message
    returned by name (the caller decides whether that column matters); else it is an error.
    """
    rows = _split_rows(data_lines, separator)
    width = len(names)
    for (number, _), row in zip(data_lines, rows, strict=True):
        problem = _shape_problem(number, row, width, separator, source)
        if problem:
            raise CosimError(problem)
        del row[width:]
    table = pd.DataFrame(rows, columns=range(width), dtype=str)
    if decimal != ".":
        table = table.apply(lambda column: column.str.replace(decimal, ".", regex=False))
    line_numbers = [number for number, _ in data_lines]
    values, text_columns = [], {}
    for i in range(width):
        try:
            values.append(_to_float(table.iloc[:, i], names[i], line_numbers, source))
        except NotNumeric as exc:
            if not keep_text:
                raise
            text_columns[names[i]] = str(exc)
            values.append(table.iloc[:, i].str.strip().str.strip('"').to_numpy(dtype=object))
    return values, text_columns


def _all_rows_fit(data_lines, separator: str, n_fields: int) -> bool:
    """Every row has exactly the header's number of fields (else pandas would shift columns)."""
    if separator == r"\s+":
        return False
    for _, line in data_lines:
        if '"' in line:
            if len(next(csv.reader([line], delimiter=separator))) != n_fields:
                return False
        elif line.count(separator) != n_fields - 1:
            return False
    return True


def _decimal_separator(data_lines, separator: str, source: str) -> str:
    """',' in a ';'-separated file is a decimal comma; a file that mixes it with '.' is ambiguous."""
    if separator != ";":
        return "."
    comma = next((number for number, line in data_lines if "," in line), None)
    if comma is None:
        return "."
    dot = next((number for number, line in data_lines if "." in line), None)
    if dot is not None:
        raise CosimError(f"{source}:{max(comma, dot)}: decimal commas (line {comma}) and decimal points "
                         f"(line {dot}) in one ';'-separated file; use one decimal separator throughout")
    return ","


def _numbered_lines(file: Path, source: str) -> list[tuple[int, str]]:
    """The file's non-blank, non-comment lines with their line numbers."""
    if file.is_dir():
        inside = file / "result.csv"
        hint = f"did you mean {inside}?" if inside.is_file() else "give the CSV file inside it"
        raise CosimError(f"{source}: is a directory, not a CSV file; {hint}")
    if not file.is_file():
        raise CosimError(f"{source}: file not found; check the path")
    data = file.read_bytes()
    if b"\0" in data:
        raise CosimError(f"{source}: is not a text file (binary data at byte {data.index(0)}); "
                         "give a CSV result file")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    numbered = [(number, line) for number, line in enumerate(text.splitlines(), start=1)
                if line.strip() and not line.lstrip().startswith("#")]
    if not numbered:
        raise CosimError(f"{source}: file is empty; expected a header row (time, names...) and data rows")
    return numbered


def _header(header_number: int, header: str, source: str) -> tuple[str, list[str], dict[str, str], int]:
    """Separator, normalised names (trailing empty ones dropped), stripped suffixes, number of fields."""
    separator = _sniff_separator(header)
    if separator == r"\s+":
        raw_names = header.split()
    else:
        raw_names = next(csv.reader([header], delimiter=separator, skipinitialspace=True))
    if raw_names and all(_is_number(name) for name in raw_names if name.strip()):
        raise CosimError(f"{source}:{header_number}: the first row is numbers, not column names; "
                         f"add a header row such as 'time,component.variable,...'")
    names = [normalize_name(name) for name in raw_names]
    suffixes = {normalize_name(raw): raw.strip().strip('"')[len(normalize_name(raw)):].strip()
                for raw in raw_names if raw.strip().strip('"') != normalize_name(raw)}
    # trailing separators give empty, unnamed header fields: drop them (and the empty cells below)
    n_fields = len(names)
    while names and names[-1] == "":
        names.pop()
    if any(name == "" for name in names):
        position = names.index("") + 1
        raise CosimError(f"{source}:{header_number}: column {position} has no name; "
                         f"name every column in the header row")
    seen: dict[str, int] = {}
    for name in names:
        seen[name] = seen.get(name, 0) + 1
    duplicates = [name for name, count in seen.items() if count > 1]
    if duplicates:
        raise CosimError(f"{source}: column name(s) {', '.join(map(repr, duplicates))} appear more than "
                         f"once (after stripping quotes and type suffixes); make names unique")
    return separator, names, suffixes, n_fields


def _check_time(time: np.ndarray, line_numbers: list[int], source: str) -> None:
    if np.isnan(time).any():
        row = int(np.flatnonzero(np.isnan(time))[0])
        raise CosimError(f"{source}:{line_numbers[row]}: time is empty or NaN; every row needs a time")
    backwards = np.flatnonzero(np.diff(time) < 0)
    if backwards.size:
        row = int(backwards[0]) + 1
        raise CosimError(f"{source}:{line_numbers[row]}: time goes backwards "
                         f"({float(time[row - 1])!r} -> {float(time[row])!r}); rows must be in time order")


def read_csv(path: str | PathLike, name_map: Mapping[str, str] | None = None, *,
             keep_text: bool = False) -> pd.DataFrame:
    """Read a result CSV from any common tool into a DataFrame whose first column is ``time``.

    ``name_map`` renames signals after the names have been normalised (``{"old": "new"}``).
    The returned frame's ``attrs`` hold ``source`` (the path) and ``suffixes`` (stripped type or unit
    suffixes by column, for reporting). A cell that is not a number is an error, unless
    ``keep_text``: then its column is kept as text and ``attrs["text_columns"]`` maps its (renamed)
    name to the message, for the caller to raise if that column is used.
    """
    source = str(path)
    numbered = _numbered_lines(Path(path), source)
    header_number, header = numbered[0]
    separator, names, suffixes, n_fields = _header(header_number, header, source)
    data_lines = numbered[1:]
    if not data_lines:
        raise CosimError(f"{source}: has a header but no data rows; was the run aborted before the "
                         f"first output?")
    lowered = [name.lower() for name in names]
    time_index = next((lowered.index(alias) for alias in _TIME_ALIASES if alias in lowered), None)
    if time_index is None:
        shown = ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")
        raise CosimError(f"{source}: no time column (found: {shown}); name the time column 'time'")

    line_numbers = [number for number, _ in data_lines]
    # "0,5;1,25": a decimal comma (spreadsheet exports in many locales) when ";" separates
    decimal = _decimal_separator(data_lines, separator, source)
    values = (_fast_numbers(data_lines, separator, n_fields, len(names), decimal)
              if _all_rows_fit(data_lines, separator, n_fields) else None)
    text_columns: dict[str, str] = {}
    if values is None:
        values, text_columns = _careful_numbers(data_lines, separator, names, source, decimal, keep_text)
    if names[time_index] in text_columns:
        raise CosimError(text_columns[names[time_index]])
    columns: dict[str, np.ndarray] = {TIME: values[time_index]}
    for i, name in enumerate(names):
        if i != time_index and lowered[i] not in _DROP_COLUMNS:
            columns[name] = values[i]
    frame = pd.DataFrame(columns)
    _check_time(frame[TIME].to_numpy(), line_numbers, source)

    frame = apply_name_map(frame, name_map, source=source)
    renamed = dict(name_map or {})
    frame.attrs["source"] = source
    frame.attrs["suffixes"] = suffixes
    frame.attrs["text_columns"] = {renamed.get(name, name): message for name, message in text_columns.items()}
    return frame
