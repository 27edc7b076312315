"""Calls shared between a Dask cluster and the calling process (``Engine.map(local=True)``).

On a machine of two cores a cluster of two worker processes leaves the calling process idle and
costs two worker starts (each imports Dask, numpy, pandas and what the calls need) before the
first call runs. Sharing the calls instead: this process takes the next call whenever it is free,
from the first moment on, and each worker gets the next one as soon as it has finished one, once the
cluster is up. The calls are the same functions either way, so where one ran does not change its
value; values are yielded as ``(index, value or exception)`` as they finish, as ``Engine.map`` does.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from typing import Any, Callable, Iterator

#: how long the calling process waits for the cluster's next value before looking again [s] (Ctrl-C works)
POLL_S = 0.2


class SharedCalls:
    """The calls not yet taken, handed out in order to this process and to the workers."""

    def __init__(self, engine: Any, fn: Callable[..., Any], calls: list[tuple], *, scatter: bool) -> None:
        self.engine, self.fn, self.calls, self.scatter = engine, fn, calls, scatter
        self.lock = threading.Lock()
        self.next = 0
        self.stopped = False
        self.finished: queue.SimpleQueue[tuple[int, Any]] = queue.SimpleQueue()
        self.futures: list[Any] = []

    def take(self) -> int | None:
        """The index of the next call nobody has taken, None when there is none (or after ``stop``)."""
        with self.lock:
            if self.stopped or self.next >= len(self.calls):
                return None
            self.next += 1
            return self.next - 1

    def feed(self, slots: int) -> None:
        """Give the cluster up to ``slots`` calls (one per worker: the next follows when one finishes)."""
        for _ in range(slots):
            if not self._send():
                return

    def _send(self) -> bool:
        i = self.take()
        if i is None:
            return False
        try:
            future = self.engine._submit(self.fn, self.calls[i], key=None, priority=len(self.calls) - i,
                                         scatter=self.scatter)
        except Exception as exc:  # noqa: BLE001 - the cluster went away: that call fails, the rest run here
            self.finished.put((i, exc))
            return False
        self.futures.append(future)
        future.add_done_callback(lambda f, i=i: self._done(i, f))   # Dask calls it in a thread of its own
        return True

    def _done(self, i: int, future: Any) -> None:
        try:
            value = future.result()
        except BaseException as exc:  # noqa: BLE001 - a failed call is a value (KilledWorker, cancelled, ...)
            value = exc
        self.finished.put((i, value))
        self._send()

    def stop(self) -> None:
        """Hand out nothing more; cancel what the cluster has not finished."""
        with self.lock:
            self.stopped = True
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
    engine.when_started(lambda: shared.feed(max(1, engine.n_workers())))
    t0, done = time.perf_counter(), 0

    def delivered(item: tuple[int, Any]) -> tuple[int, Any]:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, len(calls), time.perf_counter() - t0)
        return item

    try:
        while done < len(calls):
            with contextlib.suppress(queue.Empty):
                while True:   # what the workers finished meanwhile
                    yield delivered(shared.finished.get_nowait())
            if done == len(calls):
                break
            i = shared.take()
            if i is not None:
                try:
                    value = fn(*calls[i])
                except Exception as exc:  # noqa: BLE001 - the caller decides what a failed call is
                    value = exc
                yield delivered((i, value))
                continue
            with contextlib.suppress(queue.Empty):   # all taken: wait for the workers' last ones
                yield delivered(shared.finished.get(timeout=POLL_S))
    finally:
        shared.stop()
