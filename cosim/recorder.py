"""Recorder: streams rows to CSV in fixed-size blocks, with a JSON sidecar that says if the run completed.

CSV: one header row, ``time`` first, ``component.variable`` names, shortest round-trip floats
(``repr``). The sidecar is written (atomically) with ``complete: false`` before the first row
and rewritten with ``complete: true`` only after the last row is flushed, so a crash never
leaves a result that looks complete.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time as _time
from pathlib import Path

import numpy as np
import pandas as pd

from . import __version__

BLOCK_ROWS = 1024


def write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)


class CsvRecorder:
    """Rows of floats into a CSV; integer/boolean columns are written as integers."""

    def __init__(self, csv_path: Path, columns: list[str], integer_columns: set[int] | None = None) -> None:
        self.csv_path = Path(csv_path)
        self.sidecar_path = self.csv_path.with_suffix(".json")
        self.columns = ["time"] + list(columns)
        self.integer_columns = {i + 1 for i in (integer_columns or set())}
        self.block = np.empty((BLOCK_ROWS, len(self.columns)))
        self.fill = 0
        self.rows_written = 0
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.csv_path, "w", encoding="utf-8", newline="\n")
        self._file.write(",".join(self.columns) + "\n")
        self.meta: dict = {}

    def row(self) -> np.ndarray:
        """The next row to fill in place (flushes a full block first)."""
        if self.fill == BLOCK_ROWS:
            self.flush()
        r = self.block[self.fill]
        self.fill += 1
        return r

    def extend(self, rows: np.ndarray) -> None:
        """Append whole rows (from the compiled stepping loop), flushing full blocks."""
        i = 0
        while i < len(rows):
            if self.fill == BLOCK_ROWS:
                self.flush()
            take = min(BLOCK_ROWS - self.fill, len(rows) - i)
            self.block[self.fill:self.fill + take] = rows[i:i + take]
            self.fill += take
            i += take

    def flush(self) -> None:
        if not self.fill:
            return
        rows = self.block[: self.fill].tolist()
        if self.integer_columns:
            ints = sorted(self.integer_columns)
            lines = []
            for r in rows:
                cells = [repr(v) for v in r]
                for i in ints:
                    if abs(r[i]) < 9.0e15:   # integer-valued columns; beyond that floats print as floats
                        cells[i] = str(int(r[i]))
                lines.append(",".join(cells))
        else:
            lines = [",".join(map(repr, r)) for r in rows]
        self._file.write("\n".join(lines) + "\n")
        self._file.flush()
        self.rows_written += self.fill
        self.fill = 0

    def start(self, meta: dict) -> None:
        self.meta = dict(meta)
        self.meta.update({
            "tool": "cosim", "version": __version__, "python": sys.version.split()[0],
            "platform": platform.platform(), "created": _time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "result": self.csv_path.name, "columns": self.columns, "complete": False,
        })
        write_json_atomic(self.sidecar_path, self.meta)

    def finish(self, *, complete: bool, **extra) -> dict:
        self.flush()
        self._file.close()
        self.meta.update(extra)
        self.meta["complete"] = complete
        self.meta["rows"] = self.rows_written
        write_json_atomic(self.sidecar_path, self.meta)
        return self.meta


class Result:
    """One run's result: the CSV on disk, its sidecar, and the same data as a pandas DataFrame."""

    def __init__(self, csv_path: Path | str, meta: dict | None = None) -> None:
        self.csv_path = Path(csv_path)
        self.sidecar_path = self.csv_path.with_suffix(".json")
        self.meta = meta if meta is not None else (
            json.loads(self.sidecar_path.read_text()) if self.sidecar_path.exists() else {})
        self._df: pd.DataFrame | None = None

    @property
    def complete(self) -> bool:
        return bool(self.meta.get("complete", False))

    @property
    def df(self) -> pd.DataFrame:
        """DataFrame indexed by ``time``; columns ``component.variable``."""
        if self._df is None:
            self._df = read_result_csv(self.csv_path)
        return self._df

    def to_pandas(self) -> pd.DataFrame:
        return self.df

    def __getitem__(self, name: str) -> pd.Series:
        return self.df[name]

    def __repr__(self) -> str:
        state = "complete" if self.complete else "INCOMPLETE"
        return f"<Result {self.csv_path} {state}, {self.meta.get('rows', '?')} rows>"


def read_result_csv(path: Path | str) -> pd.DataFrame:
    if int(pd.__version__.split(".")[0]) >= 3:   # pandas 3 parses floats round-trip by default
        df = pd.read_csv(path)
    else:
        df = pd.read_csv(path, float_precision="round_trip")
    return df.set_index("time")


class CsvResultObserver:
    """The observer side of :class:`CsvRecorder` (cosim.observers protocol): CSV + sidecar in ``csv_path``.

    Deletes an old result at construction, so a run that fails before its first row leaves none.
    Every block of rows is written and flushed when it arrives (the master delivers at least every
    half second). After ``finish``, ``result`` is the run's :class:`Result`.
    """

    def __init__(self, csv_path: Path | str) -> None:
        self.csv_path = Path(csv_path)
        self.result_path: Path | None = None
        self.recorder: CsvRecorder | None = None
        self.result: Result | None = None
        for old in (self.csv_path.with_suffix(".json"), self.csv_path):
            old.unlink(missing_ok=True)

    def start(self, info) -> None:
        self.recorder = CsvRecorder(self.csv_path, list(info.columns[1:]), {i - 1 for i in info.integer_columns})
        self.recorder.start(info.metadata)
        self.result_path = self.csv_path

    def rows(self, block: np.ndarray) -> None:
        assert self.recorder is not None
        self.recorder.extend(block)
        self.recorder.flush()

    def progress(self, steps_done: int, n_steps: int, elapsed_s: float) -> None:
        pass

    def finish(self, outcome) -> None:
        assert self.recorder is not None
        extra = {"steps_done": outcome.steps_done, "last_time": outcome.last_time,
                 "wall_time_s": outcome.wall_time_s}
        if outcome.error is not None:
            extra["error"] = outcome.error
        if outcome.terminated is not None:
            extra["terminated"] = outcome.terminated
        meta = self.recorder.finish(complete=outcome.complete, **extra, **outcome.extra)
        self.result = Result(self.csv_path, meta)
