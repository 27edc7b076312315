"""External inputs: CSV tables and constants, sampled on the master's step grid in chunks.

Semantics: the value applied for the step from t_n to t_n+1 is the table's value at t_n
(linear interpolation or hold = last row with time <= t_n); before the first row and after the
last row the end values are held.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .errors import CosimError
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


def check_csv_table(table: InputTable) -> list[str]:
    """Every problem of a CSV input table, as messages (empty list when fine)."""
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
    cols = ([tcol] if tcol else []) + [c for c in table.mapping if c in df.columns]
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


class CsvSource:
    """One CSV table feeding some bus entries; sampled per chunk of steps."""

    def __init__(self, table: InputTable, columns: list[str]) -> None:
        problems = check_csv_table(table)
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
        for (src, idx), chunk in zip(self.sources, self._chunks):
            bus[idx] = chunk[row]

    def apply_constants(self, bus: np.ndarray) -> None:
        for value, i in self.constants:
            bus[i] = value
