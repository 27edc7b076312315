"""Calls shared between a Dask cluster and the calling process (``Engine.map(local=True)``).

On a machine of two cores a cluster of two worker processes leaves the calling process idle and
costs two worker starts (each imports Dask, numpy, pandas and what the calls need) before the
first call runs. Sharing the calls instead: this process takes the next call whenever it is free,
from the first moment on, and once the cluster is up each worker has IN_FLIGHT calls: one running,
the next waiting at the scheduler, so a worker that finishes one starts the next at once while this
process is busy with its own. The calls are the same functions either way, so where one ran does not
change its value; values are yielded as ``(index, value or exception)`` as they finish, as
``Engine.map`` does.

Everything is handed out from the thread that iterates (never from Dask's callback thread, where a
blocking scatter would hold up every other callback): the callbacks only post finished values.
"""

from __future__ import annotations

import contextlib
import queue
import time
from typing import Any, Callable, Iterator

from .engine import unwrap

#: calls each worker holds (running + queued at the scheduler)
IN_FLIGHT = 2
#: how long the calling process waits for the cluster's next value before looking again [s] (Ctrl-C works)
POLL_S = 0.2


class SharedCalls:
    """The calls not yet taken, in order; the cluster's part of them and their finished values."""

    def __init__(self, engine: Any, fn: Callable[..., Any], calls: list[tuple], *, scatter: bool) -> None:
        self.engine, self.fn, self.calls, self.scatter = engine, fn, calls, scatter
        self.next = 0
        self.finished: queue.SimpleQueue[tuple[int, Any]] = queue.SimpleQueue()
        self.futures: list[Any] = []
        self.in_flight = 0
        self.slots = 0          # the cluster's share: IN_FLIGHT per worker once it is up
        self.cluster_failed: BaseException | None = None

    def take(self) -> int | None:
        """The index of the next call nobody has taken; None when there is none."""
        if self.next >= len(self.calls):
            return None
        self.next += 1
        return self.next - 1

    def top_up(self) -> None:
        """Give the cluster calls up to its slots (none before it is up, or after a submit failed)."""
        if not self.slots and self.cluster_failed is None and self.engine.ready():
            self.slots = IN_FLIGHT * max(1, self.engine.n_workers())
        while self.in_flight < self.slots and self.cluster_failed is None:
            i = self.take()
            if i is None:
                return
            try:
                future = self.engine._submit(self.fn, self.calls[i], key=None, priority=len(self.calls) - i,
                                             scatter=self.scatter)
                future.add_done_callback(lambda f, i=i: self._done(i, f))   # Dask calls it in a thread of its own
            except Exception as exc:  # noqa: BLE001 - the cluster went away: this process does the rest
                self.cluster_failed = exc
                self.next -= 1   # (the last taken: nobody else takes calls) this process runs it after all
                return
            self.futures.append(future)
            self.in_flight += 1

    def _done(self, i: int, future: Any) -> None:
        try:
            value = unwrap(future.result())
        except BaseException as exc:  # noqa: BLE001 - a failed call is a value (KilledWorker, cancelled, ...)
            value = exc
        self.finished.put((i, value))

    def stop(self) -> None:
        """Cancel what the cluster has not finished (an interrupted map)."""
        pending = [f for f in self.futures if not f.done()]
        if pending and self.engine.client is not None:
            with contextlib.suppress(Exception):
                self.engine.client.cancel(pending)


def map_shared(engine: Any, fn: Callable[..., Any], calls: list[tuple], *, scatter: bool = False,
               progress: Callable[[int, int, float], None] | None = None) -> Iterator[tuple[int, Any]]:
    """``fn(*args)`` for every ``args`` of ``calls``, here and on the engine's workers (see the module
    docstring); the engine may still be starting (``Engine.start_in_background``): its workers join when
    it is up, and if it never comes up everything runs here."""
    shared = SharedCalls(engine, fn, calls, scatter=scatter)
    t0, done = time.perf_counter(), 0

    def delivered(item: tuple[int, Any], remote: bool) -> tuple[int, Any]:
        nonlocal done
        done += 1
        shared.in_flight -= remote
        if progress is not None:
            progress(done, len(calls), time.perf_counter() - t0)
        return item

    try:
        while done < len(calls):
            shared.top_up()
            with contextlib.suppress(queue.Empty):
                while True:   # what the workers finished meanwhile
                    yield delivered(shared.finished.get_nowait(), True)
            if done == len(calls):
                break
            shared.top_up()
            i = shared.take()
            if i is not None:
                try:
                    value = fn(*calls[i])
                except Exception as exc:  # noqa: BLE001 - the caller decides what a failed call is
                    value = exc
                yield delivered((i, value), False)
                continue
            with contextlib.suppress(queue.Empty):   # all taken: wait for the workers' last ones
                yield delivered(shared.finished.get(timeout=POLL_S), True)
    finally:
        shared.stop()
