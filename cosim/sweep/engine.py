"""Running many independent calls on Dask distributed: a local cluster or an existing scheduler.

``Engine(workers=N)`` starts a ``LocalCluster`` of N single-threaded worker processes (default:
one per core); ``Engine(scheduler="tcp://host:8786")`` (or ``DASK_SCHEDULER_ADDRESS``) joins an
existing cluster and fails within ``connect_timeout`` seconds if it cannot reach it. ``map``
yields ``(index, value)`` as calls complete, a failed call as ``(index, exception)``, with one
progress bar over all of them. Interrupting (Ctrl-C, SIGTERM) cancels what has not finished;
what has is already yours. Used by ``cosim sweep`` and by ``cosim report --jobs``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import pickle
import signal
import sys
import threading
import time
import uuid
from typing import Any, Callable, Iterable, Iterator, Sequence

from ..errors import CosimError

#: how long joining an existing scheduler may take before it is called unreachable [s]
CONNECT_TIMEOUT = 10.0
#: how long closing waits for a background start to end [s] (a start that hangs must not hang the command)
START_WAIT_S = 120.0
#: a worker that dies during a call (an in-process FMU that crashes it) is retried this often on
#: another worker before the call counts as failed (local clusters; a remote scheduler keeps its own)
ALLOWED_FAILURES = 1


def default_workers() -> int:
    """One worker per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:   # not on Linux
        return max(1, os.cpu_count() or 1)


def scheduler_address(given: str | None) -> str | None:
    """``--scheduler``, else ``DASK_SCHEDULER_ADDRESS``; ``host:port`` gets ``tcp://``."""
    address = given or os.environ.get("DASK_SCHEDULER_ADDRESS") or None
    if address and "://" not in address:
        address = "tcp://" + address
    return address


class Engine:
    """A Dask client on a local or a remote cluster, open for as many ``map`` calls as needed."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None, *, quiet: bool = False,
                 connect_timeout: float = CONNECT_TIMEOUT, log: Callable[[str], None] | None = None,
                 preload: Sequence[str] = ()) -> None:
        """``preload``: modules each local worker imports as it starts (within ``start``, not at its first
        call: a caller that starts the engine in the background gets that done meanwhile)."""
        if workers is not None and workers < 1:
            raise CosimError(f"--workers {workers}: give at least 1 worker")
        self.address = scheduler_address(scheduler)
        self.workers = workers
        self.quiet = quiet
        self.connect_timeout = connect_timeout
        self.log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
        self.preload = list(preload)
        self.client: Any = None
        self.cluster: Any = None
        self._starting: threading.Thread | None = None
        self._start_error: BaseException | None = None
        self._ready = threading.Event()   # set at the very end of a start that worked

    # -- the cluster ------------------------------------------------------------------------------
    def __enter__(self) -> "Engine":
        self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def start(self) -> None:
        import dask
        from distributed import Client, LocalCluster

        logging.getLogger("distributed").setLevel(logging.ERROR)
        if self.address:
            if self.workers is not None:
                raise CosimError("--workers applies to the local cluster; an existing scheduler (--scheduler or "
                                 "DASK_SCHEDULER_ADDRESS) has its own workers")
            try:
                self.client = Client(self.address, timeout=self.connect_timeout)
            except (OSError, TimeoutError) as exc:
                raise CosimError(f"cannot reach the Dask scheduler at {self.address} within "
                                 f"{self.connect_timeout:g} s ({type(exc).__name__}: {str(exc).splitlines()[0][:120]});"
                                 " check the address and that `dask scheduler` runs there, or leave out --scheduler "
                                 "(and DASK_SCHEDULER_ADDRESS) to run on this machine") from None
            where = f"scheduler {self.address}, {len(self.client.scheduler_info()['workers'])} workers"
        else:
            n = self.workers or default_workers()
            # one call per worker thread at a time: a worker that dies then takes only its own call with it
            with dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
                                  "distributed.scheduler.worker-saturation": 1.0, **_start_method(),
                                  # Dask's default of 65536 returns every freed block to the system, so each
                                  # run's arrays fault their pages in again: ~1 ms of system time per run
                                  "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                            dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
                                            **({"preload": self.preload} if self.preload else {}))
                self.client = Client(self.cluster)
            # Ctrl-C in a terminal reaches the whole process group: the local workers leave it to this
            # process, which cancels the calls and closes the cluster (no tracebacks from each worker)
            self.install(_IgnoreSigint())
            where = f"local cluster, {n} worker process{'es' if n > 1 else ''} x 1 thread"
        if not self.quiet:
            self.log(f"dask: {where}; dashboard: {self.dashboard()}")
        self._ready.set()

    def start_in_background(self) -> None:
        """``start`` in a thread: the caller goes on (``map(local=True)`` runs calls here meanwhile, the
        workers join when ``ready``); ``wait_started`` joins it, ``close`` too. A start that fails is kept
        (``start_error``) and raised by ``wait_started``."""
        def start() -> None:
            try:
                self.start()
            except BaseException as exc:  # noqa: BLE001 - given to whoever waits for the start
                self._start_error = exc

        self._starting = threading.Thread(target=start, name="cosim-engine-start", daemon=True)
        self._starting.start()

    def ready(self) -> bool:
        """Whether the engine is up (its start, in the background or not, has ended well)."""
        return self._ready.is_set()

    @property
    def start_error(self) -> BaseException | None:
        """Why a background start failed (None: it did not, or has not ended yet)."""
        return self._start_error

    def wait_started(self) -> None:
        """Wait for a background start; raise what it raised."""
        if self._starting is not None:
            self._starting.join()
        if self._start_error is not None:
            raise self._start_error

    def dashboard(self) -> str:
        try:
            import bokeh  # noqa: F401 - the dashboard needs it
        except ImportError:
            return "not available (pip install 'bokeh>=3.1')"
        link = getattr(self.client, "dashboard_link", None)
        return link or "not available"

    def close(self) -> None:
        if self._starting is not None:   # a background start: let it finish, then close what it made
            self._starting.join(START_WAIT_S)
        self._ready.clear()
        client, cluster, self.client, self.cluster = self.client, self.cluster, None, None
        with contextlib.suppress(Exception):
            if client is not None:
                client.close(timeout=10)
        with contextlib.suppress(Exception):
            if cluster is not None:
                cluster.close(timeout=20)

    def n_workers(self) -> int:
        return len(self.client.scheduler_info()["workers"]) if self.client else 0

    def install(self, plugin: Any) -> None:
        """A worker plugin on every worker, present and future (its bytes travel once per worker)."""
        from distributed.diagnostics.plugin import WorkerPlugin

        if not isinstance(plugin, WorkerPlugin):   # a plain object with setup/teardown and a name
            plugin = _Plugin(plugin)
        self.client.register_plugin(plugin, name=plugin.name)

    def uninstall(self, name: str) -> None:
        with contextlib.suppress(Exception):
            self.client.unregister_worker_plugin(name)

    # -- calls ------------------------------------------------------------------------------------
    def map(self, fn: Callable[..., Any], calls: Iterable[tuple], *, names: Iterable[str] | None = None,
            progress: Callable[[int, int, float], None] | None = None,
            scatter: bool = False, local: bool = False) -> Iterator[tuple[int, Any]]:
        """``fn(*args)`` for every ``args`` of ``calls``; yields ``(i, value or exception)`` as they finish.

        ``scatter`` sends each call's arguments straight to a worker, call by call (the first calls start
        while the later ones' data is still on its way): for large data (frames), which would otherwise
        travel inside the task graph through the scheduler. ``local``: this process takes calls too, from
        the start, while the engine may still be starting (``cosim.sweep.sharing``; ``names`` unused).
        """
        from distributed import as_completed

        calls = list(calls)
        if local:
            from .sharing import map_shared
            yield from map_shared(self, fn, calls, scatter=scatter, progress=progress)
            return
        keys = list(names) if names is not None else [None] * len(calls)
        # in the given order (higher priority first), so an interrupted study has done its first runs
        futures = [self._submit(fn, args, key=k, priority=len(calls) - i, scatter=scatter)
                   for i, (args, k) in enumerate(zip(calls, keys, strict=True))]
        index = {f.key: i for i, f in enumerate(futures)}
        t0 = time.perf_counter()
        done = 0
        try:
            for future in as_completed(futures):
                try:
                    value = unwrap(future.result())
                except Exception as exc:  # noqa: BLE001 - the caller decides what a failed call is
                    value = exc
                done += 1
                if progress is not None:
                    progress(done, len(calls), time.perf_counter() - t0)
                yield index[future.key], value
        finally:
            pending = [f for f in futures if not f.done()]
            if pending:
                with contextlib.suppress(Exception):
                    self.client.cancel(pending)

    def _submit(self, fn: Callable[..., Any], args: tuple, *, key: str | None, priority: int, scatter: bool) -> Any:
        """One call as a future (of ``_guarded``: its value, or what it raised as ``_Raised``); its arguments
        scattered first (one piece, to one worker) if asked."""
        key = key or f"{getattr(fn, '__name__', 'call')}-{uuid.uuid4().hex}"   # named after the function
        if scatter:
            return self.client.submit(_apply, fn, self.client.scatter([args], hash=False)[0], key=key, pure=False,
                                      priority=priority)
        return self.client.submit(_guarded, fn, *args, key=key, pure=False, priority=priority)


def _start_method() -> dict[str, str]:
    """Local workers forked from a fork server where there is one (POSIX): it imports Dask, numpy and pandas
    once, each worker starts from that copy (not a fresh interpreter importing them again, as with spawn)
    and exits without an interpreter shutdown. Safe, unlike a plain fork: the server has no threads.
    ``DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD`` still decides if set."""
    import multiprocessing

    if os.environ.get("DASK_DISTRIBUTED__WORKER__MULTIPROCESSING_METHOD") or \
            "forkserver" not in multiprocessing.get_all_start_methods():
        return {}
    return {"distributed.worker.multiprocessing-method": "forkserver"}


class _Raised:
    """What a call raised, returned as its value: the worker then logs no "Compute Failed" with a traceback
    for a call the caller reports as failed in one line of its own (a report's case, a figure)."""

    __slots__ = ("exc",)

    def __init__(self, exc: BaseException) -> None:
        self.exc = exc


def _guarded(fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)`` on a worker; an exception it raises comes back as ``_Raised`` (as its text when it
    cannot travel: an exception that does not pickle)."""
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - the caller decides what a failed call is
        try:
            pickle.dumps(exc)
        except Exception:  # noqa: BLE001 - anything that stops it from travelling
            exc = RuntimeError(f"{type(exc).__name__}: {exc}")
        return _Raised(exc)


def unwrap(value: Any) -> Any:
    """A call's value as the caller sees it: what it raised, or what it returned."""
    return value.exc if isinstance(value, _Raised) else value


def _apply(fn: Callable[..., Any], args: tuple) -> Any:
    """``_guarded(fn, *args)`` with ``args`` scattered as one piece (``Engine.map(scatter=True)``)."""
    return _guarded(fn, *args)


class _IgnoreSigint:
    name = "cosim-ignore-sigint"

    def setup(self, worker: Any) -> None:
        with contextlib.suppress(ValueError):   # not the main thread: nothing to do
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    def teardown(self, worker: Any) -> None:
        return None


def _plugin_class() -> type:
    from distributed.diagnostics.plugin import WorkerPlugin

    class Plugin(WorkerPlugin):
        def __init__(self, inner: Any) -> None:
            self.inner, self.name = inner, inner.name

        def setup(self, worker: Any) -> None:
            self.inner.setup(worker)

        def teardown(self, worker: Any) -> None:
            self.inner.teardown(worker)

    return Plugin


def _Plugin(inner: Any) -> Any:   # noqa: N802 - built on first use, so importing this module needs no Dask
    return _plugin_class()(inner)


@contextlib.contextmanager
def sigterm_interrupts() -> Iterator[None]:
    """SIGTERM ends a sweep like Ctrl-C (KeyboardInterrupt), so what is done is kept."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
