"""Result writers driven directly through the observer protocol (start, rows, finish).

CSV streams from a background thread: the header is in the file before the first row, rows
handed over appear in the file by themselves (no further call) within the flush interval, the
sidecar says ``complete: false`` until the end; a write error stops the run at the next
``rows`` and is in the sidecar; Parquet and memory give the same frame as the CSV read back.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.errors import SimulationError
from cosim.observers import Observer, RunInfo, RunOutcome
from cosim.results import CsvWriter, MemoryWriter, ParquetWriter, Result
from cosim.results.csvformat import python_rows

COLUMNS = ("time", "a.x", "a.n", "b.flag", "b.y")
INTS = frozenset({2, 3})


def _info(**meta) -> RunInfo:
    return RunInfo(columns=COLUMNS, integer_columns=INTS, start_time=0.0, step=0.01, n_steps=999,
                   record_every=1, metadata={"system": "test", "step": 0.01, **meta})


def _rows(n: int, first: int = 0) -> np.ndarray:
    i = np.arange(first, first + n)
    return np.column_stack([i * 0.01, np.sin(i * 0.1) * 1e-3, i % 7 - 3, i % 2, np.exp(-i * 1e-3) * 1e20])


def _done(n: int, complete: bool = True, error: str | None = None) -> RunOutcome:
    return RunOutcome(complete=complete, steps_done=n - 1, last_time=(n - 1) * 0.01, wall_time_s=0.1, error=error,
                      extra={"stepping": "python"})


def _wait_for(predicate, limit_s: float = 5.0) -> float:
    t0 = time.monotonic()
    while not predicate():
        assert time.monotonic() - t0 < limit_s, "the writer thread never wrote"
        time.sleep(0.02)
    return time.monotonic() - t0


def test_writers_are_observers():
    for w in (CsvWriter("x.csv"), ParquetWriter("x.parquet"), MemoryWriter()):
        assert isinstance(w, Observer)


def test_csv_streams_header_first_then_rows_by_itself_and_the_sidecar_last(tmp_path):
    w = CsvWriter(tmp_path / "r" / "result.csv")
    w.start(_info())
    path = tmp_path / "r" / "result.csv"
    assert path.read_bytes() == (",".join(COLUMNS) + "\n").encode()   # on disk before the first row
    assert json.loads((tmp_path / "r" / "result.json").read_text())["complete"] is False
    block = _rows(10)
    w.rows(block)
    block[:] = np.nan   # the master reuses its block: the writer must have copied it
    waited = _wait_for(lambda: path.stat().st_size > len(",".join(COLUMNS)) + 1)
    assert waited < 3.0   # flush interval 0.25 s, generous for a loaded machine
    assert path.read_bytes().endswith(python_rows(_rows(10), INTS))
    assert json.loads((tmp_path / "r" / "result.json").read_text())["complete"] is False
    w.rows(_rows(5000, 10))
    w.finish(_done(5010))
    text = path.read_bytes()
    assert text == (",".join(COLUMNS) + "\n").encode() + python_rows(_rows(5010), INTS)
    meta = json.loads((tmp_path / "r" / "result.json").read_text())
    assert meta["complete"] is True and meta["rows"] == 5010 and meta["format"] == "csv"
    assert meta["columns"] == list(COLUMNS) and meta["system"] == "test" and meta["stepping"] == "python"


def test_a_failed_run_keeps_whole_rows_and_says_incomplete(tmp_path):
    w = CsvWriter(tmp_path / "result.csv")
    w.start(_info())
    for first in range(0, 3000, 7):   # many odd-sized blocks
        w.rows(_rows(7, first))
    w.finish(_done(3003, complete=False, error="component 'a' failed at t=30 s"))
    text = (tmp_path / "result.csv").read_bytes()
    assert text.endswith(b"\n") and text.count(b"\n") == 3004
    df = Result(tmp_path / "result.csv").df
    assert len(df) == 3003 and df.index[-1] == _rows(1, 3002)[0, 0]
    meta = json.loads((tmp_path / "result.json").read_text())
    assert meta["complete"] is False and meta["error"] == "component 'a' failed at t=30 s" and meta["rows"] == 3003


def test_bounded_queue_keeps_order(tmp_path):
    w = CsvWriter(tmp_path / "result.csv", max_queued_rows=16)
    w.start(_info())
    for first in range(0, 2000, 3):
        w.rows(_rows(3, first))
    w.finish(_done(2001))
    assert (tmp_path / "result.csv").read_bytes().split(b"\n", 1)[1] == python_rows(_rows(2001), INTS)


def test_a_write_error_stops_the_run_and_is_in_the_sidecar(tmp_path):
    w = CsvWriter("/dev/full", sidecar=False)   # every write fails with ENOSPC
    with pytest.raises(OSError):
        w.start(_info())   # the header already cannot be written
    w = CsvWriter(tmp_path / "result.csv")
    w.start(_info())
    full = os.open("/dev/full", os.O_WRONLY)
    os.dup2(full, w._fd)   # the disk fills up under the open file
    os.close(full)
    w.rows(_rows(10))
    _wait_for(lambda: w._queue.error is not None)
    with pytest.raises(SimulationError, match="No space left on device"):
        w.rows(_rows(10, 10))
    w.finish(_done(20))
    meta = json.loads((tmp_path / "result.json").read_text())
    assert meta["complete"] is False and "No space left" in meta["write_error"]


def test_finish_without_start_writes_nothing(tmp_path):
    w = CsvWriter(tmp_path / "result.csv")
    w.finish(_done(0, complete=False, error="instantiation failed"))
    assert not list(tmp_path.iterdir())


def test_parquet_memory_and_csv_give_the_same_frame(tmp_path):
    data = _rows(70_000)   # more than one row group
    data[5, 4] = np.nan
    data[6, 1] = -0.0
    results = {}
    for name, w in (("csv", CsvWriter(tmp_path / "c" / "result.csv")),
                    ("parquet", ParquetWriter(tmp_path / "p" / "result.parquet")), ("memory", MemoryWriter())):
        w.start(_info())
        for first in range(0, len(data), 4097):
            w.rows(data[first:first + 4097])
        w.finish(_done(len(data)))
        results[name] = w.result()
    frames = {k: r.df for k, r in results.items()}
    pd.testing.assert_frame_equal(frames["csv"], frames["parquet"])
    pd.testing.assert_frame_equal(frames["csv"], frames["memory"])
    assert frames["parquet"]["a.n"].dtype == np.int64 and frames["parquet"]["b.y"].dtype == np.float64
    assert np.signbit(frames["memory"]["a.x"].iloc[6])
    meta = json.loads((tmp_path / "p" / "result.json").read_text())
    assert meta["format"] == "parquet" and meta["complete"] is True and meta["rows"] == len(data)
    assert results["memory"].in_memory and results["memory"].meta["rows"] == len(data)
    assert results["memory"].path is None and not (tmp_path / "m").exists()


def test_result_writes_the_same_csv_and_parquet_later(tmp_path):
    w = MemoryWriter()
    w.start(_info())
    w.rows(_rows(300))
    w.finish(_done(300))
    mem = w.result()
    direct = CsvWriter(tmp_path / "direct.csv")
    direct.start(_info())
    direct.rows(_rows(300))
    direct.finish(_done(300))
    later = mem.to_csv(tmp_path / "later" / "result.csv")
    assert later.path.read_bytes() == (tmp_path / "direct.csv").read_bytes()
    assert json.loads(later.sidecar_path.read_text())["complete"] is True
    pq = mem.to_parquet(tmp_path / "later" / "result.parquet")
    pd.testing.assert_frame_equal(pq.df, mem.df)
    again = Result(tmp_path / "later" / "result.parquet").to_csv(tmp_path / "again.csv")   # file -> file
    assert again.path.read_bytes() == later.path.read_bytes()


def test_plot_draws_one_panel_per_signal(tmp_path):
    w = MemoryWriter()
    w.start(_info())
    w.rows(_rows(200))
    w.finish(_done(200))
    fig = w.result().plot(["a.*", "b.y"], path=tmp_path / "p.png")
    assert [ax.get_ylabel() for ax in fig.axes] == ["a.x", "a.n", "b.y"]
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(KeyError, match="no recorded signal 'c.z'"):
        w.result().plot("c.z")


def test_an_empty_run_writes_a_header_only(tmp_path):
    w = CsvWriter(tmp_path / "result.csv")
    w.start(_info())
    w.finish(_done(0, complete=False, error="stopped"))
    assert (tmp_path / "result.csv").read_text() == ",".join(COLUMNS) + "\n"
    assert Result(tmp_path / "result.csv").df.empty


def test_csv_paths_are_path_like(tmp_path):
    assert isinstance(CsvWriter(str(tmp_path / "x.csv")).path, Path)


def test_memory_rows_past_the_expected_count_and_reused_blocks_keep_every_row(tmp_path):
    """MemoryWriter reserves the run's expected rows (n_steps 999: 1001); more rows go on in blocks."""
    data = _rows(1600)
    w, ref = MemoryWriter(), CsvWriter(tmp_path / "ref.csv")
    for writer in (w, ref):
        writer.start(_info())
    scratch = np.empty((400, len(COLUMNS)))   # a stepping loop refills one buffer per block
    for first in range(0, len(data), 400):
        scratch[:] = data[first:first + 400]
        w.rows(scratch)
        ref.rows(data[first:first + 400])
    scratch[:] = np.nan
    for writer in (w, ref):
        writer.finish(_done(len(data)))
    pd.testing.assert_frame_equal(w.result().df, ref.result().df)
    assert w.result().meta["rows"] == len(data)


def test_two_threads_writing_one_sidecar_both_succeed(tmp_path):
    """The signal watchdog may mark a sidecar while the main thread finishes the run: with one temporary name
    the second replace found its file gone (FileNotFoundError in the watchdog, seen under load)."""
    import json
    import threading

    from cosim.results.writers import write_json_atomic

    path = tmp_path / "result.json"
    errors: list[BaseException] = []

    def write(who: str) -> None:
        try:
            for i in range(300):
                write_json_atomic(path, {"writer": who, "i": i})
        except BaseException as exc:  # noqa: BLE001 - collected for the assertion
            errors.append(exc)

    threads = [threading.Thread(target=write, args=(w,)) for w in ("main", "watchdog")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert json.loads(path.read_text())["i"] == 299 and [p.name for p in tmp_path.iterdir()] == ["result.json"]
