"""Bridge from the master's recorder calls to the result writers (``cosim.results``).

The writers are observers (``cosim.observers``: ``start``, ``rows`` blocks, ``finish``). Until
the master calls observers itself, it creates one ``CsvRecorder`` per run and fills rows in
place (``row``) or hands whole blocks (``extend``, from the compiled loop); this class collects
those into blocks and passes them on to the writer chosen by ``recording(...)`` (``System.run``
sets it: CSV, Parquet or memory; CSV when nothing is set). Rows are handed on at least every
``HANDOVER_S`` of wall time, so the writer's crash-safe streaming sees them in time.
"""

from __future__ import annotations

import time as _time
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .errors import SimulationError
from .observers import ObserverBase, RunInfo, RunOutcome
from .results import Result, read_result_csv, write_json_atomic  # noqa: F401  (re-exported)
from .results.writers import WRITERS, MemoryWriter

BLOCK_ROWS = 1024
HANDOVER_S = 0.2

# (format or None for memory, list that collects the recorders created) while System.run runs
_SINK: ContextVar[tuple[str | None, list] | None] = ContextVar("cosim_result_sink", default=None)


@contextmanager
def recording(fmt: str | None) -> Iterator[list["CsvRecorder"]]:
    """Runs inside this context record to ``fmt`` ("csv", "parquet") or, with None, to memory."""
    created: list[CsvRecorder] = []
    token = _SINK.set((fmt, created))
    try:
        yield created
    finally:
        _SINK.reset(token)


class CsvRecorder:
    """The master's recorder: rows in blocks, handed to a result writer (CSV unless told otherwise)."""

    def __init__(self, csv_path: Path, columns: list[str], integer_columns: set[int] | None = None) -> None:
        sink = _SINK.get()
        fmt = sink[0] if sink is not None else "csv"
        self.columns = ["time"] + list(columns)
        self.integer_columns = frozenset(i + 1 for i in (integer_columns or set()))
        self.writer: ObserverBase
        if fmt is None:
            self.writer = MemoryWriter()
            self.csv_path = Path("<in memory>")
        else:
            cls = WRITERS[fmt]
            self.writer = cls(Path(csv_path).with_suffix(cls.suffix))
            self.csv_path = self.writer.path
        self.sidecar_path = self.csv_path.with_suffix(".json")
        self.block = np.empty((BLOCK_ROWS, len(self.columns)))
        self.fill = 0
        self._handed = _time.monotonic()
        self.meta: dict[str, Any] = {}
        if sink is not None:
            sink[1].append(self)

    def row(self) -> np.ndarray:
        """The next row to fill in place (hands the rows before it on when the block is full or old)."""
        if self.fill == BLOCK_ROWS or (self.fill and _time.monotonic() - self._handed > HANDOVER_S):
            self.flush()
        r = self.block[self.fill]
        self.fill += 1
        return r

    def extend(self, rows: np.ndarray) -> None:
        """Whole rows (from the compiled stepping loop)."""
        self.flush()
        self.writer.rows(rows)

    def flush(self) -> None:
        if self.fill:
            n, self.fill = self.fill, 0
            self._handed = _time.monotonic()
            self.writer.rows(self.block[:n])

    @property
    def rows_written(self) -> int:
        return int(getattr(self.writer, "rows_written", getattr(self.writer, "rows_kept", 0)))

    def start(self, meta: dict) -> None:
        info = RunInfo(columns=tuple(self.columns), integer_columns=self.integer_columns,
                       start_time=float(meta.get("start_time", 0.0)), step=float(meta.get("step", 0.0)),
                       n_steps=int(meta.get("n_steps", 0)), record_every=int(meta.get("record_every", 1)),
                       metadata=dict(meta))
        self.writer.start(info)

    def finish(self, *, complete: bool, error: str | None = None, steps_done: int = 0, last_time: float = 0.0,
               wall_time_s: float = 0.0, terminated: dict | None = None, **extra: Any) -> dict:
        write_error = None
        try:
            self.flush()
        except SimulationError as exc:   # the writer failed earlier; its error goes to the sidecar
            write_error = exc
        self.writer.finish(RunOutcome(complete=complete, steps_done=steps_done, last_time=last_time,
                                      wall_time_s=wall_time_s, error=error, terminated=terminated, extra=extra))
        self.meta = getattr(self.writer, "meta", {})
        if complete and (write_error is not None or self.meta.get("write_error")):
            raise write_error or SimulationError(f"writing {self.csv_path} failed: {self.meta['write_error']}")
        return self.meta

    def result(self) -> Result:
        return self.writer.result()  # type: ignore[attr-defined]
