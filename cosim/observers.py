"""Observers watch a run without changing it: recorder, progress, real-time pacing, guards.

The master calls every observer in the order given: ``start`` once after the components are
instantiated and before initialization, ``rows`` with every block of recorded rows (the row at
the start time included), ``progress`` now and then (and right before the first step), and
``finish`` exactly once at the end for every observer whose ``start`` was called, whether the run
completed, failed, was interrupted or was ended by a component's terminate request. An observer
may stop the run by raising :class:`~cosim.errors.SimulationError` from ``rows`` or ``progress``
(a guard does); the master then finishes every observer with ``complete = False`` and that error.

Rows reach observers in blocks of at most ``BLOCK_ROWS``, at least every ``FLUSH_S`` seconds of
wall time while rows are pending (so a writer can be crash-safe) and at the end.

Optional members an observer may have (the master looks them up with ``getattr``):

* ``progress_every: int`` (read after ``start``): call ``progress`` exactly every this many base
  steps, and deliver pending rows right after it; the compiled loop then runs in chunks of that
  many steps. The real-time pacer sets it.
* ``summary() -> dict``: fields merged into ``RunOutcome.extra`` before ``finish`` (the pacer's
  lateness statistics reach the sidecar this way).
* ``result_path``: where this observer keeps the results; quoted in the error message of a
  failed run ("results so far kept in ...").
"""

from __future__ import annotations

import array
import logging
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol, Sequence, runtime_checkable

import numpy as np

BLOCK_ROWS = 1024
FLUSH_S = 0.5

log = logging.getLogger("cosim")


@dataclass(frozen=True)
class RunInfo:
    """What an observer knows before the first row."""

    columns: tuple[str, ...]            # recorded columns, "time" first, then "component.variable"
    integer_columns: frozenset[int]     # indices into ``columns`` of integer/boolean columns
    start_time: float
    step: float                         # base communication step [s]
    n_steps: int
    record_every: int                   # a row every this many base steps
    metadata: dict[str, Any]            # provenance for the sidecar (system, components, step, order, ...)
    #: per column (time first): how its values are stored in the rows (cosim.fmitypes column formats:
    #: real, int, int64/uint64 as the integer's bits, string/binary as ids into ``texts``); () = real/int
    column_formats: tuple[str, ...] = ()
    texts: Any = None                   # the run's cosim.fmitypes.TextTable (String and Binary values)

    def format_of(self, column: int) -> str:
        if self.column_formats:
            return self.column_formats[column]
        return "int" if column in self.integer_columns else "real"


@dataclass(frozen=True)
class RunOutcome:
    """How a run ended; ``finish`` gets it once."""

    complete: bool
    steps_done: int
    last_time: float
    wall_time_s: float
    error: str | None = None                        # the message of the failure or interruption
    terminated: dict[str, Any] | None = None        # {component, time, reason} of a terminate request
    extra: dict[str, Any] = field(default_factory=dict)   # more sidecar fields (stepping, init_passes, ...)


@runtime_checkable
class Observer(Protocol):
    def start(self, info: RunInfo) -> None:
        """Called once, before initialization and the first row."""

    def rows(self, block: np.ndarray) -> None:
        """Recorded rows (shape (n, len(columns)), time first); the array is reused after the call."""

    def progress(self, steps_done: int, n_steps: int, elapsed_s: float) -> None:
        """Called at least every few thousand steps and once at the end of a run that completed."""

    def finish(self, outcome: RunOutcome) -> None:
        """Called exactly once (if ``start`` was); must not raise."""


class ObserverBase:
    """Convenience base: every hook does nothing."""

    def start(self, info: RunInfo) -> None:
        pass

    def rows(self, block: np.ndarray) -> None:
        pass

    def progress(self, steps_done: int, n_steps: int, elapsed_s: float) -> None:
        pass

    def finish(self, outcome: RunOutcome) -> None:
        pass


class ObserverGroup:
    """The master's side of the protocol: fan-out to every observer, and the block of pending rows."""

    def __init__(self, observers: Sequence[Observer], clock: Callable[[], float] = time.perf_counter) -> None:
        self.observers = list(observers)
        self.started: list[Observer] = []
        self.clock = clock
        self.block = np.empty((0, 0))
        self.fill = 0
        self.deadline = 0.0
        self.progress_every: int | None = None

    def start(self, info: RunInfo) -> None:
        self.block = np.empty((BLOCK_ROWS, len(info.columns)))
        self.fill = 0
        for obs in self.observers:
            obs.start(info)
            self.started.append(obs)   # finished at the end (an observer whose start raised is not)
        wanted = [int(w) for w in (getattr(o, "progress_every", None) for o in self.observers) if w]
        self.progress_every = max(1, min(wanted)) if wanted else None
        self.deadline = self.clock() + FLUSH_S

    def row(self) -> np.ndarray:
        """The next row to fill in place (delivers a full block first)."""
        if self.fill == BLOCK_ROWS:
            self.flush()
        r = self.block[self.fill]
        self.fill += 1
        return r

    def extend(self, rows: np.ndarray) -> None:
        """Append whole rows (from the compiled loop); whole blocks of them go out as they are, without
        a copy into the pending block (an observer may not keep the array: it is reused either way)."""
        i = 0
        while i < len(rows):
            if self.fill == BLOCK_ROWS:
                self.flush()
            whole = (len(rows) - i) // BLOCK_ROWS * BLOCK_ROWS
            if self.fill == 0 and whole:
                self._deliver(rows[i:i + whole])
                i += whole
                continue
            take = min(BLOCK_ROWS - self.fill, len(rows) - i)
            self.block[self.fill:self.fill + take] = rows[i:i + take]
            self.fill += take
            i += take

    def flush(self) -> None:
        """Deliver the pending rows to every observer."""
        if not self.fill:
            self.deadline = self.clock() + FLUSH_S
            return
        block = self.block[: self.fill]
        self.fill = 0
        self._deliver(block)

    def _deliver(self, block: np.ndarray) -> None:
        self.deadline = self.clock() + FLUSH_S
        for obs in self.observers:
            obs.rows(block)

    def flush_if_due(self) -> None:
        if self.fill and self.clock() >= self.deadline:
            self.flush()

    def progress(self, steps_done: int, n_steps: int, elapsed_s: float) -> None:
        for obs in self.observers:
            obs.progress(steps_done, n_steps, elapsed_s)

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for obs in self.started:
            fn = getattr(obs, "summary", None)
            if fn is not None:
                out.update(fn())
        return out

    @property
    def result_path(self) -> str | None:
        for obs in self.observers:
            path = getattr(obs, "result_path", None)
            if path is not None:
                return str(path)
        return None

    def finish(self, outcome: RunOutcome) -> None:
        """Finish every started observer, even if one of them raises (the first exception is re-raised)."""
        first: BaseException | None = None
        for obs in self.started:
            try:
                obs.finish(outcome)
            except Exception as exc:   # a broken observer must not keep the others from closing their files
                log.error("observer %s failed to finish: %s", type(obs).__name__, exc)
                first = first or exc
        self.started = []
        if first is not None:
            raise first


# ---------------------------------------------------------------------------------------------
# progress
# ---------------------------------------------------------------------------------------------

class ProgressBar(ObserverBase):
    """A progress bar on stderr that appears only for runs longer than a couple of seconds."""

    def __init__(self, stream=None, delay: float = 2.0) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.delay = delay
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.shown = False
        self.open_line = False
        self.last = 0.0
        self.last_decile = -1

    def __call__(self, done: int, total: int, elapsed: float) -> None:
        self.progress(done, total, elapsed)

    def progress(self, steps_done: int, n_steps: int, elapsed_s: float) -> None:
        done, total, elapsed = steps_done, n_steps, elapsed_s
        if (elapsed < self.delay and done < total) or done == 0:   # nothing to show before the first step
            return
        if done >= total and not self.shown:
            return
        frac = done / total if total else 1.0
        if self.tty:
            now = time.perf_counter()
            if now - self.last < 0.1 and done < total:
                return
            self.last = now
            width = 30
            bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
            eta = elapsed * (1 - frac) / frac if frac > 0 else 0.0
            self.stream.write(f"\r[{bar}] {frac * 100:5.1f}%  {elapsed:6.1f} s elapsed, ~{eta:5.1f} s left ")
            self.open_line = done < total
            if done >= total:
                self.stream.write("\n")
            self.stream.flush()
        else:
            decile = int(frac * 10)
            if decile != self.last_decile:
                self.last_decile = decile
                self.stream.write(f"progress {frac * 100:3.0f}% ({elapsed:.1f} s)\n")
                self.stream.flush()
        self.shown = True

    def finish(self, outcome: RunOutcome) -> None:
        if self.open_line:   # a run that stopped early: end the bar's line before any message
            self.stream.write("\n")
            self.stream.flush()
            self.open_line = False


class CallbackProgress(ObserverBase):
    """``progress(done, total, elapsed)`` of a plain callable (the Python API's ``progress=``)."""

    def __init__(self, callback: Callable[[int, int, float], None]) -> None:
        self.callback = callback

    def progress(self, steps_done: int, n_steps: int, elapsed_s: float) -> None:
        self.callback(steps_done, n_steps, elapsed_s)

    def finish(self, outcome: RunOutcome) -> None:
        fn = getattr(self.callback, "finish", None)
        if fn is not None:
            fn(outcome)


# ---------------------------------------------------------------------------------------------
# real-time pacing
# ---------------------------------------------------------------------------------------------

class RealTimePacer(ObserverBase):
    """Paces simulated time to the wall clock x ``factor`` (hardware in the loop).

    At every pacing point (a recorded row, or ``chunk_s`` of wall time if rows are further apart)
    it compares the wall clock with the schedule ``anchor + simulated time / factor`` and sleeps
    until the schedule if early; if late it records the lateness (an overrun: that point's deadline
    was missed). The schedule is absolute, so sleep jitter does not accumulate. ``summary()`` gives
    ``realtime = {factor, interval_s, points, overruns, lateness_s: {p50, p99, max}}`` for the sidecar;
    lateness is 0 for points reached on time.
    """

    def __init__(self, factor: float = 1.0, *, chunk_s: float = 0.01,
                 clock: Callable[[], float] = time.perf_counter, sleep: Callable[[float], None] = time.sleep) -> None:
        if not factor > 0:
            raise ValueError("the real-time factor must be > 0")
        self.factor = float(factor)
        self.chunk_s = chunk_s
        self.clock = clock
        self.sleep = sleep
        self.progress_every = 1
        self.h = 0.0
        self.anchor: float | None = None
        self.lateness = array.array("d")

    def start(self, info: RunInfo) -> None:
        self.h = info.step
        per_chunk = max(1, int(self.chunk_s * self.factor / info.step + 1e-9))
        self.progress_every = max(1, min(info.record_every, per_chunk))
        self.anchor = None
        self.lateness = array.array("d")

    def progress(self, steps_done: int, n_steps: int, elapsed_s: float) -> None:
        now = self.clock()
        sim = steps_done * self.h / self.factor
        if self.anchor is None:   # the first call, right before the first step: the schedule starts now
            self.anchor = now - sim
            return
        late = now - (self.anchor + sim)
        self.lateness.append(late if late > 0.0 else 0.0)
        if late < 0.0:
            self.sleep(-late)

    def summary(self) -> dict[str, Any]:
        lat = np.frombuffer(self.lateness, dtype=float) if len(self.lateness) else np.zeros(0)
        stats = ({"p50": float(np.percentile(lat, 50)), "p99": float(np.percentile(lat, 99)), "max": float(lat.max())}
                 if lat.size else {"p50": 0.0, "p99": 0.0, "max": 0.0})
        return {"realtime": {"factor": self.factor, "interval_s": self.progress_every * self.h / self.factor,
                             "points": int(lat.size), "overruns": int(np.count_nonzero(lat > 0.0)),
                             "lateness_s": stats}}
