"""SIGINT, SIGTERM and SIGHUP during a ``cosim`` command: the run ends as an interruption, reason recorded.

Only the command line installs these handlers (a library must not take over its host's signals).
The master sees an ordinary exception: the handler raises :class:`Interrupted`, a
``KeyboardInterrupt`` naming the signal, and the master's interruption path flushes the rows so far
and writes the sidecar with ``complete: false`` and ``error: "interrupted by SIGTERM"``. The command
exits with 128 + the signal number (130 for SIGINT, 143 for SIGTERM), as a shell reports a process
ended by that signal, after one line ``error: interrupted by SIGTERM; rows up to t=... s kept in ...``.

Two cases need more than a raising handler:

* An FMU whose code is Python (pythonfmu) runs in the main thread, so the exception is raised inside
  its ``doStep``; the FMU catches it and returns an error status, and the master reports an FMU
  failure. :func:`recording` turns a failure that follows a signal back into the interruption it was
  (message and sidecar).
* A native FMU call that does not return: Python runs a handler only between bytecodes of the main
  thread, so a watchdog thread, woken through ``signal.set_wakeup_fd``, gives the command
  ``COSIM_SIGNAL_GRACE`` seconds (default 5) to finish after a signal. If it does not, the watchdog
  finishes the run's observers as the master would (the rows recorded so far written, the sidecar
  ``complete: false``; the compiled loop's unfinished chunk is in C and lost), records the
  interruption in the sidecar and ends the process.

A signal that arrives while a row is being recorded or a block written is raised when that code
returns, so no row is half filled or written twice; once the interruption is raised, further
signals do not interrupt the clean-up.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

from .errors import SimulationError

#: the signals a command handles; others keep their default action
HANDLED = ("SIGINT", "SIGTERM", "SIGHUP")
GRACE_ENV = "COSIM_SIGNAL_GRACE"
DEFAULT_GRACE_S = 5.0
#: how long the command waits for the watchdog that claimed the report to end the process, before going on
WATCHDOG_REPORT_S = 30.0
#: code not to interrupt half-way, as (module, qualified function name or None for all of the module):
#: filling a row, handing a block of rows to the observers, the writers' hand-over and sidecar.
#: A signal arriving there is raised when the outermost such frame returns.
ATOMIC_CODE = frozenset({("cosim.master", "_RowWriter.__call__"), ("cosim.observers", "ObserverGroup.row"),
                         ("cosim.observers", "ObserverGroup.extend"), ("cosim.observers", "ObserverGroup.flush"),
                         ("cosim.results.writers", None), ("cosim.recorder", None)})


class Interrupted(KeyboardInterrupt):
    """The command was ended by a signal; ``exit_code`` is 128 + the signal number."""

    def __init__(self, signum: int, detail: str = "") -> None:
        self.signum = signum
        self.signal_name = signal.Signals(signum).name
        self.exit_code = 128 + signum
        super().__init__(f"interrupted by {self.signal_name}{detail}")   # detail starts with its separator

    def __str__(self) -> str:
        return str(self.args[0])


class _State:
    def __init__(self, grace: float) -> None:
        self.grace = grace
        self.received: int | None = None     # the first signal
        self.raised = False                  # the interruption has been raised in the main thread
        self.deferred = False                # it waits for atomic code to return
        self.sidecar: Path | None = None     # the running command's sidecar, for the watchdog
        self.sidecar_before: tuple | None = None   # its identity before the run (a stale one is not ours)
        self.done = threading.Event()        # the command has finished (the watchdog stands down)
        self.report = threading.Lock()       # who reports the interruption: the command, or the watchdog


_state: _State | None = None


def received() -> int | None:
    """The signal number received during the current command, if any."""
    return _state.received if _state is not None else None


def _atomic_frame(frame):
    """The outermost frame of :data:`ATOMIC_CODE` on the stack, or None."""
    found = None
    while frame is not None:
        module = frame.f_globals.get("__name__")
        if (module, None) in ATOMIC_CODE or (module, frame.f_code.co_qualname) in ATOMIC_CODE:
            found = frame
        frame = frame.f_back
    return found


def _untraced(frame, event, arg):   # global trace function while a deferred signal waits: trace nothing new
    return None


def _raise(signum: int) -> None:
    assert _state is not None
    _state.raised = True
    raise Interrupted(signum)


def _defer(frame, signum: int) -> None:
    """Raise the interruption when ``frame`` returns (a trace function on that frame only)."""
    own_tracer = sys.gettrace() is None

    def on_return(f, event, arg):
        if event == "return":
            f.f_trace = None
            if own_tracer:
                sys.settrace(None)
            if _state is not None and not _state.raised:
                _raise(signum)
        return on_return
    frame.f_trace_lines = False
    frame.f_trace = on_return
    if own_tracer:   # frame trace functions only run while tracing is on
        sys.settrace(_untraced)


def _handler(signum: int, frame) -> None:
    state = _state
    if state is None:   # pragma: no cover - the handler is only installed together with the state
        raise Interrupted(signum)
    if state.received is None:
        state.received = signum
    if state.raised or state.deferred:
        return
    atomic = _atomic_frame(frame)
    if atomic is not None:
        state.deferred = True
        _defer(atomic, signum)
        return
    _raise(signum)


def _grace() -> float:
    try:
        return max(0.0, float(os.environ.get(GRACE_ENV, DEFAULT_GRACE_S)))
    except ValueError:
        return DEFAULT_GRACE_S


def _identity(path: Path) -> tuple | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def mark_sidecar(sidecar: Path, interrupted: Interrupted, error: str | None = None,
                 before: tuple | None = None, extra: dict | None = None) -> dict | None:
    """Record the interruption in a run's sidecar (``interrupted``, and ``error`` if given); its new content.

    ``before`` is the sidecar's identity before the run: a sidecar still identical to it is an
    earlier run's (the run was interrupted before writing its own) and is left alone.
    """
    if before is not None and _identity(sidecar) == before:
        return None
    try:
        meta = json.loads(sidecar.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(meta, dict) or meta.get("complete") is True:
        return meta if isinstance(meta, dict) else None
    meta["interrupted"] = interrupted.signal_name
    meta.update(extra or {})
    if error is not None or not meta.get("error"):
        meta["error"] = error or str(interrupted)
    from .results.writers import write_json_atomic

    write_json_atomic(sidecar, meta)
    return meta


def _finish_running(message: str) -> bool:
    """End the run the main thread is stuck in (inside a component call): its rows so far delivered to the
    observers and each finished with ``complete: false`` and ``message``, as the master would. True if done.

    Not when the main thread is stuck in the row hand-over itself (a write that blocks).
    """
    import gc
    import time as _time

    from .master import Execution
    from .observers import RunOutcome

    ident = threading.main_thread().ident
    main = sys._current_frames().get(ident) if ident is not None else None
    if _atomic_frame(main) is not None:
        return False
    done = False
    for ex in [obj for obj in gc.get_objects() if isinstance(obj, Execution) and obj.observers.started]:
        exp = ex.spec.experiment
        try:
            ex.observers.flush()
            ex.observers.finish(RunOutcome(complete=False, steps_done=ex.steps_done,
                                           last_time=exp.start + ex.steps_done * exp.step,
                                           wall_time_s=_time.perf_counter() - ex.wall0, error=message,
                                           extra={"stepping": ex.stepping} if ex.stepping else {}))
            done = True
        except Exception:   # the emergency record below still says what happened
            return False
    return done


def _watchdog(reader: socket.socket, state: _State) -> None:
    """Woken by a handled signal: the command gets ``grace`` seconds to finish, else it is ended.

    The wakeup fd receives the number of every signal with a Python handler (also others'
    handlers, e.g. SIGCHLD): only ours count.
    """
    ours = {int(getattr(signal, name)) for name in HANDLED if hasattr(signal, name)}
    while True:
        try:
            data = reader.recv(64)
        except OSError:
            return
        if not data:
            return
        hits = [number for number in data if number in ours]
        if hits:
            break
    if state.done.wait(state.grace) or not state.report.acquire(blocking=False):
        return   # the command finished (and reports the interruption itself): one error line, not two
    signum = state.received or hits[0]
    interrupted = Interrupted(signum)
    message = f"{interrupted}: a component call did not return within {state.grace:g} s of the signal"
    try:
        finished = _finish_running(f"{message}, so the process was ended")
        message += ", so the process was ended" + ("" if finished else "; rows after the last block written are lost")
        where = ""
        sidecar, before = state.sidecar, state.sidecar_before   # once: the main thread clears it when its run ends
        if sidecar is not None:
            meta = mark_sidecar(sidecar, interrupted, message, before)
            where = _kept(meta, sidecar.with_suffix(".csv"))
        os.write(2, f"error: {message}{where}\n".encode())
    except BaseException as exc:  # noqa: BLE001 - whatever failed here, the process still ends (it may hang else)
        os.write(2, f"error: {message}, so the process was ended (recording it failed: {exc!r})\n".encode())
    finally:
        os._exit(interrupted.exit_code)


@contextlib.contextmanager
def handling() -> Iterator[None]:
    """Handle SIGINT/SIGTERM/SIGHUP for the duration of one command (main thread only; else a no-op)."""
    global _state
    if threading.current_thread() is not threading.main_thread() or _state is not None:
        yield
        return
    state = _State(_grace())
    reader, writer = socket.socketpair()
    writer.setblocking(False)
    previous = {}
    old_fd = -1
    try:
        old_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
        _state = state
        for name in HANDLED:
            number = getattr(signal, name, None)
            if number is None or signal.getsignal(number) is signal.SIG_IGN:
                continue   # ignored by the parent (nohup, a background job): keep it so
            previous[number] = signal.signal(number, _handler)
        thread = threading.Thread(target=_watchdog, args=(reader, state), name="cosim-signal-watchdog",
                                  daemon=True)
        thread.start()
        yield
    finally:
        if not state.report.acquire(blocking=False):   # the watchdog's grace ran out just now: it reports and
            threading.Event().wait(WATCHDOG_REPORT_S)   # ends the process (os._exit); this thread stays silent
        state.done.set()
        for number, old in previous.items():
            signal.signal(number, old)
        signal.set_wakeup_fd(old_fd)
        _state = None
        writer.close()   # the watchdog's recv returns b"" and it ends
        reader.close()


def _last_time(csv_path: Path) -> float | None:
    """The time of the last row written to a result CSV (read from its end), None if there is none."""
    try:
        with open(csv_path, "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 65536))
            lines = f.read().decode("utf-8", "replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines[1:] if len(lines) > 1 else []):
        try:
            return float(line.split(",", 1)[0])
        except ValueError:
            continue
    return None


def _kept(meta: dict | None, csv_path: Path) -> str:
    if meta is None:
        return ""
    t = _last_time(csv_path)
    if t is None:
        return f"; {csv_path} has no rows yet (marked incomplete)"
    return f"; rows up to t={t:.6g} s kept in {csv_path} (marked incomplete)"


@contextlib.contextmanager
def recording(sidecar: Path) -> Iterator[None]:
    """Around one run writing ``sidecar``: an interruption is recorded there and named with its time.

    A :class:`SimulationError` after a signal (an FMU that caught the interruption and returned an
    error) is reported as the interruption, with the FMU's message kept in the sidecar.
    """
    csv_path = sidecar.with_suffix(".csv")
    before = _identity(sidecar)
    if _state is not None:
        _state.sidecar, _state.sidecar_before = sidecar, before
    try:
        yield
    except Interrupted as exc:
        meta = mark_sidecar(sidecar, exc, before=before)
        raise Interrupted(exc.signum, _kept(meta, csv_path)) from None
    except SimulationError as exc:
        signum = received()
        if signum is None:
            raise
        interrupted = Interrupted(signum)
        who = f"while component {exc.component!r} was running" if exc.component else "during a component call"
        t = f" at t={exc.time:.6g} s" if exc.time is not None else ""
        step = f" (step {exc.step})" if exc.step is not None else ""
        reported = " / ".join(line.strip() for line in str(exc).split("; results so far kept")[0].splitlines())
        meta = mark_sidecar(sidecar, interrupted, f"{interrupted} {who}{t}{step}; the component then "
                                                   f"reported: {reported}", before)
        raise Interrupted(signum, f" {who}{t}{step}{_kept(meta, csv_path)}") from None
    finally:
        if _state is not None:
            _state.sidecar = None
