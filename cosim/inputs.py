"""External inputs: CSV tables and constants, sampled on the master's step grid in chunks.

Semantics: the value applied for the step from t_n to t_n+1 is the table's value at t_n
(linear interpolation or hold = last row with time <= t_n); before the first row and after the
last row the end values are held. Columns driving inputs of a discrete type (integers,
Enumeration, Boolean, String, Binary) are always held, whatever the table's interpolation, and read
exactly: integers as written (no detour through floats), Booleans as 0/1/true/false, Strings as
text, Binary as hex (``0x00ff`` or ``00ff``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping

import numpy as np
import pandas as pd

from .errors import CosimError
from .fmitypes import BUS_DTYPE, TextTable, kind_of, parse_binary, start_ids, value_problem
from .system import InputTable

CHUNK = 4096  # steps sampled at once: bounded memory, no per-step interpolation call


def _read_csv(table: InputTable) -> pd.DataFrame:
    path = table.file
    assert path is not None
    if not Path(path).exists():
        raise CosimError(f"{table.label}: CSV file not found: {path} (paths are relative to the system file)")
    try:
        df = pd.read_csv(path, skipinitialspace=True)
    except pd.errors.EmptyDataError:
        raise CosimError(f"{table.label}: {path} is empty (it needs a header row with a time column)") from None
    except Exception as exc:
        raise CosimError(f"{table.label}: cannot read {path} as CSV ({exc})") from None
    df.columns = [str(c).strip().strip('"') for c in df.columns]
    return df


def _time_column(df: pd.DataFrame, wanted: str) -> str | None:
    if wanted in df.columns:
        return wanted
    for c in df.columns:
        if c.lower() == wanted.lower():
            return c
    return None


def check_csv_table(table: InputTable, types: Mapping[str, str] | None = None,
                    numeric: Iterable[str] | None = None) -> list[str]:
    """Every problem of a CSV input table, as messages (empty list when fine).

    ``types``: column -> FMI type of the input it drives; columns of discrete types are checked by
    ``check_held_columns`` instead of as numbers (``numeric``: only these mapped columns are numbers)."""
    try:
        df = _read_csv(table)
    except CosimError as exc:
        return [str(exc)]
    problems = []
    tcol = _time_column(df, table.time_column)
    if tcol is None:
        problems.append(f"{table.label}: no time column {table.time_column!r} in {table.file.name} "
                        f"(columns: {', '.join(df.columns[:8])}); add one or set time_column")
    for col in table.mapping:
        if col not in df.columns:
            import difflib
            near = difflib.get_close_matches(col, list(df.columns), n=1)
            problems.append(f"{table.label}: column {col!r} not in {table.file.name}"
                            + (f"; did you mean {near[0]!r}?" if near else f" (columns: {', '.join(df.columns[:8])})"))
    held = {c for c, t in (types or {}).items() if kind_of(t) != "real"}
    if numeric is not None:
        held |= set(table.mapping) - set(numeric)
    cols = ([tcol] if tcol else []) + [c for c in table.mapping if c in df.columns and c not in held]
    for col in cols:
        values = pd.to_numeric(df[col], errors="coerce").to_numpy(float)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            row = int(bad[0]) + 2  # header is line 1
            raw = df[col].iloc[bad[0]]
            problems.append(f"{table.label}: column {col!r} has a missing or non-numeric value ({raw!r}) at line {row} "
                            f"of {table.file.name} ({bad.size} such rows); fill or remove them")
    if tcol is not None and not problems:
        t = df[tcol].to_numpy(float)
        if t.size == 0:
            problems.append(f"{table.label}: {table.file.name} has a header but no data rows")
        else:
            dec = np.flatnonzero(np.diff(t) < 0)
            if dec.size:
                i = int(dec[0]) + 1
                problems.append(f"{table.label}: time decreases at line {i + 2} of {table.file.name} "
                                f"({t[i - 1]:g} -> {t[i]:g}); sort the table by time")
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
    try:
        df = _read_text(table, list(types))
    except CosimError as exc:
        return [str(exc)]
    problems = []
    file_name = table.file.name if table.file is not None else table.label
    for col, type_name in types.items():
        if col not in df.columns:
            continue   # reported by check_csv_table
        for line, text in enumerate(df[col].tolist(), start=2):
            try:
                value = _parse_cell(text, type_name)
            except ValueError:
                what = {"bool": "true/false or 1/0", "binary": "hex digits"}.get(kind_of(type_name), "an integer")
                problems.append(f"{table.label}: column {col!r} has {text!r} at line {line} of {file_name}, "
                                f"but its input is {type_name} and needs {what}")
                break
            problem = value_problem(type_name, value, items.get(col)) if kind_of(type_name) != "string" else None
            if problem:
                problems.append(f"{table.label}: column {col!r} = {text} at line {line} of {file_name} "
                                f"{problem} (the type of the input it drives)")
                break
    return problems


def _read_text(table: InputTable, columns: list[str]) -> pd.DataFrame:
    """The table with ``columns`` as text (exact values, empty strings kept)."""
    path = table.file
    assert path is not None
    try:
        df = pd.read_csv(path, skipinitialspace=True, dtype={c: str for c in columns}, keep_default_na=False)
    except Exception as exc:
        raise CosimError(f"{table.label}: cannot read {path} as CSV ({exc})") from None
    df.columns = [str(c).strip().strip('"') for c in df.columns]
    return df


class HeldSource:
    """CSV columns driving inputs of discrete types: exact values, held (last row with time <= t).

    The values are those the bus carries (integers, 0/1, ids of Strings and Binaries in ``texts``)."""

    def __init__(self, table: InputTable, columns: list[str], types: list[str], texts: TextTable) -> None:
        problems = check_csv_table(table, dict(zip(columns, types, strict=True)), numeric=())
        if problems:
            raise CosimError(problems[0])
        df = _read_text(table, columns)
        tcol = _time_column(df, table.time_column)
        self.time = pd.to_numeric(df[tcol]).to_numpy(float)
        kind = kind_of(types[0]) if types else "int"
        cols = []
        for col, type_name in zip(columns, types, strict=True):
            values = [start_ids(kind, _parse_cell(t, type_name), texts) for t in df[col].tolist()]
            cols.append(np.asarray(values, dtype=BUS_DTYPE[kind]))
        self.values = np.column_stack(cols) if cols else np.zeros((len(df), 0), BUS_DTYPE[kind])
        self.columns = columns

    def sample(self, times: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self.time, times + 1e-12 * np.maximum(1.0, np.abs(times)), side="right") - 1
        return self.values[np.clip(idx, 0, len(self.time) - 1)]


class CsvSource:
    """One CSV table feeding some bus entries; sampled per chunk of steps."""

    def __init__(self, table: InputTable, columns: list[str]) -> None:
        problems = check_csv_table(table, numeric=columns)
        if problems:
            raise CosimError(problems[0])
        df = _read_csv(table)
        tcol = _time_column(df, table.time_column)
        self.time = df[tcol].to_numpy(float)
        self.values = np.column_stack([df[c].to_numpy(float) for c in columns]) if columns else np.zeros((len(df), 0))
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

    def apply_constants(self, bus: np.ndarray) -> None:
        for value, i in self.constants:
            bus[i] = value
