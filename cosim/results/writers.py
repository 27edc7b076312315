"""Result writers: observers that stream a run's rows to CSV or Parquet, or keep them in memory.

The master hands every observer blocks of recorded rows (``rows``); a file writer copies each
block into a queue and returns at once. A background thread formats and writes: the CSV text
comes from a compiled formatter that runs with the GIL released, so writing overlaps with
stepping. Crash safety (CSV): the header is written before the first row, and a row handed over
is written to the file within ``flush_s`` (0.25 s) of wall time, so a process that dies (a
segfault in an in-process FMU, ``os._exit``) loses at most the rows of the last fraction of a
second that the master handed over. Rows are always written whole, so a run that ends with an
error never leaves a truncated last line.

Sidecar (``result.json`` beside ``result.csv`` / ``result.parquet``): written with
``"complete": false`` before the first row, rewritten after the last row is written, so a crash
never leaves a result that looks complete.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import threading
import time as _time
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import SimulationError
from ..fmitypes import BIT_COLUMNS
from ..observers import ObserverBase, RunInfo, RunOutcome
from .csvformat import RowFormatter, header


def write_json_atomic(path: Path, data: dict) -> None:
    """``path`` replaced in one step by ``data`` as JSON. The temporary file is this thread's own: the signal
    watchdog may mark a sidecar while the main thread finishes the same run (two writers of one name: the
    second one's replace found its file gone); whichever replaces last wins, both are whole files."""
    path = Path(path)
    tmp = path.with_name(f"{path.name}.{os.getpid()}-{threading.get_ident()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def start_meta(info: RunInfo, result_name: str | None, fmt: str) -> dict[str, Any]:
    """The sidecar as it is before the first row."""
    meta = dict(info.metadata)
    meta.update({
        "tool": "cosim", "version": __version__, "python": sys.version.split()[0],
        "platform": platform.platform(), "created": _time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "result": result_name, "format": fmt, "columns": list(info.columns), "complete": False,
    })
    formats = {c: info.format_of(i) for i, c in enumerate(info.columns) if info.format_of(i) not in ("real", "int")}
    if formats:   # how readers get these columns back (cosim.fmitypes column formats)
        meta["column_formats"] = formats
    return meta


def finish_meta(meta: dict[str, Any], outcome: RunOutcome, rows: int, write_error: str | None) -> dict[str, Any]:
    """The sidecar after the last row: how the run ended."""
    meta.update(outcome.extra)
    if outcome.error is not None:
        meta["error"] = outcome.error
    if write_error is not None:
        meta["write_error"] = write_error
    if outcome.terminated is not None:
        meta["terminated"] = outcome.terminated
    meta.update({"steps_done": outcome.steps_done, "last_time": outcome.last_time,
                 "wall_time_s": outcome.wall_time_s})
    meta["complete"] = bool(outcome.complete and write_error is None)
    meta["rows"] = rows
    return meta


class _Queue:
    """Blocks handed over by the master, waiting for the writer thread; bounded in rows."""

    def __init__(self, batch_rows: int, max_rows: int, flush_s: float | None) -> None:
        self.batch_rows = batch_rows
        self.max_rows = max_rows
        self.flush_s = flush_s
        self.blocks: list[np.ndarray] = []
        self.n_rows = 0
        self.closing = False
        self.error: BaseException | None = None
        self.cond = threading.Condition()

    def put(self, block: np.ndarray) -> None:
        with self.cond:
            while self.n_rows >= self.max_rows and self.error is None:   # back-pressure: bounded memory
                self.cond.wait()
            self.blocks.append(block)
            self.n_rows += len(block)
            if len(self.blocks) == 1 or self.n_rows >= self.batch_rows:   # start the flush clock, or write now
                self.cond.notify_all()

    def close(self) -> None:
        with self.cond:
            self.closing = True
            self.cond.notify_all()

    def take(self) -> tuple[list[np.ndarray], bool]:
        """The next batch: when it is full, ``flush_s`` after its first row arrived, or at close."""
        deadline = None
        with self.cond:
            while not self.closing and self.n_rows < self.batch_rows:
                if not self.blocks:
                    self.cond.wait()
                    continue
                if self.flush_s is not None:
                    now = _time.monotonic()
                    deadline = deadline or now + self.flush_s
                    if now >= deadline:
                        break
                    self.cond.wait(deadline - now)
                else:
                    self.cond.wait()
            blocks, self.blocks, self.n_rows = self.blocks, [], 0
            self.cond.notify_all()
            return blocks, self.closing


class StreamingWriter(ObserverBase):
    """A result file written by a background thread; subclasses say how a batch of rows is written."""

    format = ""
    suffix = ""
    batch_rows = 4096
    flush_s: float | None = 0.25

    def __init__(self, path: Path | str, *, sidecar: bool = True, max_queued_rows: int = 1 << 16) -> None:
        self.path = Path(path)
        self.sidecar_path = self.path.with_suffix(".json") if sidecar else None
        self.max_queued_rows = max_queued_rows
        self.meta: dict[str, Any] = {}
        self.rows_written = 0
        self.info: RunInfo | None = None
        self._queue: _Queue | None = None
        self._thread: threading.Thread | None = None

    @property
    def result_path(self) -> Path:
        """Quoted by the master in the message of a failed run ("results so far kept in ...")."""
        return self.path

    # -- observer hooks -------------------------------------------------------------------------
    def start(self, info: RunInfo) -> None:
        self.info = info
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.meta = start_meta(info, self.path.name, self.format)
        if self.sidecar_path is not None:
            write_json_atomic(self.sidecar_path, self.meta)
        self._open(info)
        self._queue = _Queue(self.batch_rows, max(self.max_queued_rows, self.batch_rows), self.flush_s)
        self._thread = threading.Thread(target=self._run, name=f"cosim-writer-{self.path.name}", daemon=True)
        self._thread.start()

    def rows(self, block: np.ndarray) -> None:
        queue = self._queue
        if queue is None or not len(block):
            return
        if queue.error is not None:
            raise SimulationError(f"writing {self.path} failed: {_describe(queue.error)}")
        queue.put(np.array(block, dtype=np.float64, copy=True))   # the master reuses its block

    def finish(self, outcome: RunOutcome) -> None:
        if self._queue is None:   # never started: nothing written, nothing to finish
            return
        self._queue.close()
        if self._thread is not None:
            self._thread.join()
        error = self._queue.error
        try:
            self._close()
        except OSError as exc:
            error = error or exc
        self.meta = finish_meta(self.meta, outcome, self.rows_written, _describe(error) if error else None)
        if self.sidecar_path is not None:
            try:
                write_json_atomic(self.sidecar_path, self.meta)
            except OSError:   # finish must not raise; the sidecar still says complete: false
                pass
        self._queue = None

    # -- the writer thread ----------------------------------------------------------------------
    def _run(self) -> None:
        queue = self._queue
        assert queue is not None
        while True:
            blocks, closing = queue.take()
            if blocks and queue.error is None:
                data = blocks[0] if len(blocks) == 1 else np.concatenate(blocks)
                try:
                    self._write(data)
                    self.rows_written += len(data)
                except BaseException as exc:   # reported by the next rows() and in the sidecar
                    with queue.cond:
                        queue.error = exc
                        queue.cond.notify_all()
            if closing:
                return

    # -- what a format implements ---------------------------------------------------------------
    def _open(self, info: RunInfo) -> None:
        raise NotImplementedError

    def _write(self, data: np.ndarray) -> None:
        raise NotImplementedError

    def _close(self) -> None:
        raise NotImplementedError

    def result(self):
        from .result import Result
        return Result(self.path, self.meta)


class CsvWriter(StreamingWriter):
    """``result.csv``: header, ``time`` first, repr floats, integers as integers; crash-safe streaming."""

    format = "csv"
    suffix = ".csv"

    def __init__(self, path: Path | str, *, sidecar: bool = True, compiled: bool = True,
                 max_queued_rows: int = 1 << 16) -> None:
        super().__init__(path, sidecar=sidecar, max_queued_rows=max_queued_rows)
        self.compiled = compiled
        self._fd: int | None = None

    def _open(self, info: RunInfo) -> None:
        self._format = RowFormatter(len(info.columns), info.integer_columns, compiled=self.compiled,
                                    formats=info.column_formats, texts=info.texts)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        _write_all(self._fd, memoryview(header(info.columns)))   # on the OS before the first step

    def _write(self, data: np.ndarray) -> None:
        assert self._fd is not None
        _write_all(self._fd, self._format(data))

    def _close(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)


class ParquetWriter(StreamingWriter):
    """``result.parquet``: one column per signal, zstd: float64 (reals), int64 (integers up to Int64,
    Booleans, Enumerations), uint64 (UInt64), string (String), binary (Binary).

    Floats use byte-stream-split encoding, which roughly halves what zstd alone achieves on
    simulation signals. Parquet keeps its index in a footer written at the end: a process that
    crashes mid-run leaves no readable file (use CSV when an in-process FMU may crash).
    """

    format = "parquet"
    suffix = ".parquet"
    batch_rows = 1 << 16      # rows per row group
    flush_s = None

    def _open(self, info: RunInfo) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        self._pa = pa
        self._texts = info.texts
        self._formats = [info.format_of(i) for i in range(len(info.columns))]
        types = {"real": pa.float64(), "int": pa.int64(), "int64": pa.int64(), "uint64": pa.uint64(),
                 "string": pa.string(), "binary": pa.binary()}
        self._schema = pa.schema([pa.field(c, types[f]) for c, f in zip(info.columns, self._formats, strict=True)])
        floats = [c for c, f in zip(info.columns, self._formats, strict=True) if f == "real"]
        self._pq = pq.ParquetWriter(self.path, self._schema, compression="zstd",
                                    use_dictionary=[c for c, f in zip(info.columns, self._formats, strict=True)
                                                    if f != "real"],
                                    column_encoding={c: "BYTE_STREAM_SPLIT" for c in floats})

    def _write(self, data: np.ndarray) -> None:
        pa = self._pa
        cols = np.ascontiguousarray(data.T)
        arrays = [pa.array(column_values(cols[i], f.name, fmt, self._texts))
                  for i, (f, fmt) in enumerate(zip(self._schema, self._formats, strict=True))]
        self._pq.write_table(pa.Table.from_arrays(arrays, schema=self._schema), row_group_size=len(data))

    def _close(self) -> None:
        if getattr(self, "_pq", None) is not None:
            writer, self._pq = self._pq, None
            writer.close()


def integer_column(values: np.ndarray, name: str) -> np.ndarray:
    """An integer/boolean column as int64 (truncated like the CSV's ``int``); non-finite is an error."""
    if not np.all(np.isfinite(values)):
        raise SimulationError(f"column {name}: non-finite value in an integer column cannot be stored in Parquet")
    return np.trunc(values).astype(np.int64)


def column_values(values: np.ndarray, name: str, fmt: str, texts: Any) -> Any:
    """A column's values from the rows as its format says (cosim.fmitypes): floats, integers, the
    integers whose bits the rows hold, or the Strings / Binaries whose ids they hold."""
    if fmt == "real":
        return values
    if fmt == "int":
        return integer_column(values, name)
    if fmt in BIT_COLUMNS:
        return np.ascontiguousarray(values).view(BIT_COLUMNS[fmt])
    return [texts[int(i)] for i in values]


PREALLOCATE_VALUES = 2 ** 26   # 512 MB of float64: above it, MemoryWriter does not reserve the run's rows


class MemoryWriter(ObserverBase):
    """Keeps the rows in memory (``System.run(out=None)``): nothing is written.

    The rows go into one array sized for the run's expected rows (a copy per block, none at the
    end); a run with more rows than expected keeps the extra blocks and joins them at the end.
    """

    def __init__(self) -> None:
        self.blocks: list[np.ndarray] = []
        self.info: RunInfo | None = None
        self.meta: dict[str, Any] = {}
        self.rows_kept = 0
        self._buffer: np.ndarray | None = None

    def start(self, info: RunInfo) -> None:
        self.info = info
        self.meta = start_meta(info, None, "memory")
        expected = info.n_steps // max(info.record_every, 1) + 2
        if expected * len(info.columns) <= PREALLOCATE_VALUES:   # a huge run grows block by block
            # column-major: the DataFrame of the result (results.result.frame) uses it without a copy
            self._buffer = np.empty((expected, len(info.columns)), dtype=np.float64, order="F")

    def rows(self, block: np.ndarray) -> None:
        block = np.asarray(block, dtype=np.float64)
        n, buf = len(block), self._buffer
        if not self.blocks and buf is not None and block.ndim == 2 and block.shape[1] == buf.shape[1] \
                and self.rows_kept + n <= len(buf):
            buf[self.rows_kept:self.rows_kept + n] = block
        else:
            if not self.blocks and buf is not None:
                self.blocks.append(buf[:self.rows_kept])
            self.blocks.append(np.array(block, dtype=np.float64, copy=True))
        self.rows_kept += n

    def finish(self, outcome: RunOutcome) -> None:
        if self.info is None:
            return
        self.meta = finish_meta(self.meta, outcome, self.rows_kept, None)

    def data(self) -> np.ndarray:
        n = len(self.info.columns) if self.info is not None else 0
        if not self.blocks:
            return self._buffer[:self.rows_kept] if self._buffer is not None else np.empty((0, n))
        if len(self.blocks) > 1:
            self.blocks = [np.concatenate(self.blocks)]
        return self.blocks[0]

    def result(self, path: Path | str | None = None, meta: dict | None = None):
        """The rows as a Result; ``path`` and ``meta``: of a file written alongside by another writer."""
        from .result import Result
        info = self.info
        columns = list(info.columns) if info is not None else []
        ints = info.integer_columns if info is not None else frozenset()
        formats = [info.format_of(i) for i in range(len(columns))] if info is not None else []
        return Result(path, self.meta if meta is None else meta, columns=columns, data=self.data(),
                      integer_columns=ints, formats=formats, texts=info.texts if info is not None else None)


WRITERS: dict[str, type[StreamingWriter]] = {w.format: w for w in (CsvWriter, ParquetWriter)}


def file_writer(fmt: str, out_dir: Path | str, result_name: str = "result") -> StreamingWriter:
    """The writer for ``[outputs] format`` / ``--format``: ``out_dir/result_name.csv`` or ``.parquet``."""
    cls = WRITERS[fmt]
    return cls(Path(out_dir) / f"{result_name}{cls.suffix}")


def _write_all(fd: int, data: memoryview) -> None:
    while len(data):
        n = os.write(fd, data)   # releases the GIL
        data = data[n:]


def _describe(exc: BaseException) -> str:
    if isinstance(exc, OSError):
        return f"{exc.strerror or exc}" + (f": {exc.filename}" if exc.filename else "")
    return f"{type(exc).__name__}: {exc}" if not isinstance(exc, SimulationError) else str(exc)
