"""Process isolation: ``isolate = true`` runs a component's adapter in a child process.

The parent keeps a proxy with the same ``Component`` interface. A crash of the FMU (a signal
such as SIGSEGV or SIGABRT, or the process exiting) or a call that does not return within the
watchdog time (``timeout``, seconds, default ``DEFAULT_TIMEOUT``) kills the child and ends the
run with a ``SimulationError`` naming the component and the time; the master adds the step,
keeps the results so far and marks them incomplete.

System-file keys of a component::

    isolate = true          # default false
    timeout = 60.0          # s, watchdog per call (instantiation gets at least 60 s); only with isolate

Data path: the exchanged values live in one shared-memory block (a memory-mapped temporary
file, unlinked at creation, inherited by the child), so a communication step is one round trip
on a Unix socket: the parent sends ``(t, h)``, the child writes the inputs it finds in shared
memory into the FMU, steps, reads the outputs into shared memory and answers with one byte.
Everything else (instantiation, start values, ``get_values``) is a pickled call.
"""

from __future__ import annotations

import mmap
import os
import logging
import pickle
import select
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time as _time
import traceback
from pathlib import Path
from typing import Any, Iterable, Mapping, cast

import numpy as np

from .components import BUS_DTYPE, KINDS, Component
from .errors import CosimError, SimulationError, TerminationRequested
from .fmu import FmuInfo, owned_temp_dir
from .me import AdapterOptions, fmu_adapter

log = logging.getLogger("cosim.isolation")

#: seconds a call may take before the watchdog kills the child (``timeout`` in the system file).
DEFAULT_TIMEOUT = 60.0
#: instantiation also starts the child's interpreter and loads the FMU: it gets at least this long.
MIN_START_TIMEOUT = 60.0
#: Either side polls for the other's message this long before sleeping in the kernel: waking a
#: process on another (virtual) CPU can cost tens of microseconds, more than a short step.
SPIN_S = 1e-4
#: The same for the child waiting for its next request (the parent may be busy with the others).
CHILD_SPIN_S = 1e-4

_HEADER = struct.Struct("<IB")     # frame length (after the length field), kind
_STEP = struct.Struct("<IBBdd")    # frame: length, kind, write inputs first?, t, h
_READ = struct.Struct("<IBB")      # frame: length, kind, write inputs first?

#: The child's entry: this package's modules without its __init__ (which imports pandas, the API, ...),
#: so that the child starts in a fraction of the time.
_BOOT = """import sys, types
pkg = types.ModuleType("cosim"); pkg.__path__ = [sys.argv[1]]; sys.modules["cosim"] = pkg
from cosim.isolation import _child_main
_child_main(sys.argv[2:])
"""

CALL, STEP, READ, EXIT = 1, 2, 3, 4                      # parent -> child
OK, RESULT, FAILED, USER_ERROR, TERMINATED = 10, 11, 12, 13, 14   # child -> parent


def create_component(name: str, info: FmuInfo, spec: Any) -> Component:
    """The component for an FMU as the system file describes it: CS or ME, in-process or isolated."""
    options = AdapterOptions.of(spec)
    if getattr(spec, "isolate", False):
        return IsolatedComponent(name, info, options, timeout=getattr(spec, "timeout", None) or DEFAULT_TIMEOUT)
    return fmu_adapter(name, info, options)


def _layout(info: FmuInfo) -> tuple[dict[str, int], dict[str, int], dict[str, int], int]:
    """Byte offsets of the input and output regions per kind, sized for every variable of that kind."""
    cap = {k: sum(1 for v in info.variables.values() if v.kind == k) for k in KINDS}
    off_in, off_out, pos = {}, {}, 0
    for k in KINDS:
        size = np.dtype(BUS_DTYPE[k]).itemsize * cap[k]
        size = (size + 7) // 8 * 8
        off_in[k], pos = pos, pos + size
        off_out[k], pos = pos, pos + size
    return cap, off_in, off_out, max(pos, 8)


def _views(buffer, offsets: Mapping[str, int], counts: Mapping[str, int]) -> dict[str, np.ndarray]:
    return {k: np.frombuffer(buffer, BUS_DTYPE[k], counts[k], offsets[k]) for k in KINDS}


def _signal_name(number: int) -> str:
    try:
        name = signal.Signals(number).name
    except ValueError:
        return f"signal {number}"
    meaning = {"SIGSEGV": "segmentation fault", "SIGABRT": "abort", "SIGBUS": "bus error",
               "SIGFPE": "floating-point exception", "SIGILL": "illegal instruction", "SIGKILL": "killed"}
    return f"{name} ({meaning[name]})" if name in meaning else name


class IsolatedComponent(Component):
    """Proxy for an adapter running in a child process, watched by a watchdog."""

    def __init__(self, name: str, info: FmuInfo, options: AdapterOptions | None = None, *,
                 timeout: float = DEFAULT_TIMEOUT) -> None:
        super().__init__()
        self.name = name
        self.info = info
        self.variables = info.variables
        self.options = options or AdapterOptions()
        self.timeout = float(timeout)
        self.proc: subprocess.Popen | None = None
        self.sock: socket.socket | None = None
        self._dead: str | None = None      # why the child is gone
        self._closed = False
        self._dirty = False                # inputs in shared memory not yet written into the FMU
        self._fresh = False                # outputs in shared memory are current
        self._frame = bytearray(_STEP.size)
        self._reply = bytearray(1 << 16)
        self._reply_view = memoryview(self._reply)
        self._log_file: Any = None
        self._saved_level: int | None = None

    # -- the child ------------------------------------------------------------------------------
    def _spawn(self) -> None:
        self._cap, self._off_in, self._off_out, size = _layout(self.info)
        shm_dir = "/dev/shm" if os.path.isdir("/dev/shm") else None
        self._shm_file = tempfile.TemporaryFile(dir=shm_dir, prefix="cosim-")
        self._shm_file.truncate(size)
        self._shm: mmap.mmap | None = mmap.mmap(self._shm_file.fileno(), size)
        parent_sock, child_sock = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self._log_file = tempfile.TemporaryFile(prefix=f"cosim-{self.name}-", suffix=".log")
        fds = (child_sock.fileno(), self._shm_file.fileno())
        # the child extracts the FMU below a directory the parent owns (and marks: a later run removes
        # it if this one is killed), so a crashed child leaves nothing
        self._child_tmp = str(owned_temp_dir(f"isolated-{self.name}"))
        env = {**os.environ, "TMPDIR": self._child_tmp}
        debug = "1" if logging.getLogger("cosim").isEnabledFor(logging.DEBUG) else "0"
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", _BOOT, str(Path(__file__).resolve().parent), str(fds[0]), str(fds[1]), str(size),
                 repr(CHILD_SPIN_S), debug],
                pass_fds=fds, stdin=subprocess.DEVNULL, stdout=self._log_file, stderr=self._log_file, env=env)
        except OSError as exc:
            raise CosimError(f"component {self.name!r}: cannot start the isolated process ({exc})") from None
        finally:
            child_sock.close()
        self.sock = parent_sock   # blocking; the watchdog waits with poll()
        self._poller = select.poll()
        self._poller.register(self.sock, select.POLLIN)
        self._wait_s = self.timeout

    def _child_output(self) -> str:
        """The last line the child printed (Python's fatal-error report, the FMU's last words)."""
        if self._log_file is None:
            return ""
        try:
            self._log_file.flush()
            self._log_file.seek(0)
            lines = [ln.strip() for ln in self._log_file.read().decode(errors="replace").splitlines() if ln.strip()]
        except (OSError, ValueError):
            return ""
        lines = [ln for ln in lines if not ln.startswith(("File ", "Traceback", "Current thread", "Thread 0x"))]
        return f" (its last output: {lines[-1][:200]})" if lines else ""

    def _died(self, what: str, t: float | None, say_time: bool = True) -> SimulationError:
        code = None
        if self.proc is not None:
            try:
                code = self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                code = self.proc.wait()
        if code is not None and code < 0:
            how = f"crashed with {_signal_name(-code)}"
        elif code is not None:
            how = f"exited with code {code}"
        else:
            how = "disappeared"
        when = f" at t={t:.6g} s" if t is not None and say_time else ""
        self._dead = how
        self._release()
        return SimulationError(f"component {self.name!r}: the FMU's isolated process {how} during {what}{when}"
                               f"{self._child_output()}", component=self.name, time=t)

    def _hung(self, what: str, t: float | None, timeout: float, say_time: bool = True) -> SimulationError:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
        self._dead = "killed by the watchdog"
        self._release()
        when = f" at t={t:.6g} s" if t is not None and say_time else ""
        return SimulationError(f"component {self.name!r}: {what}{when} did not return within the watchdog time of "
                               f"{timeout:g} s; its isolated process was killed (raise components.{self.name}.timeout "
                               "if the FMU is just slow)", component=self.name, time=t)

    # -- transport ------------------------------------------------------------------------------
    def _send(self, data, what: str, t: float | None) -> None:
        if self._dead is not None:
            raise SimulationError(f"component {self.name!r}: its isolated process is gone ({self._dead})",
                                  component=self.name, time=t)
        assert self.sock is not None
        try:
            self.sock.sendall(data)
        except (BrokenPipeError, ConnectionResetError):
            raise self._died(what, t) from None

    def _recv_exact(self, view: memoryview, what: str, t: float | None) -> None:
        got = 0
        n = len(view)
        sock = self.sock
        assert sock is not None
        deadline = _time.monotonic() + self._wait_s
        while got < n:
            remaining = deadline - _time.monotonic()
            if remaining <= 0 or not self._poller.poll(remaining * 1000.0):
                raise self._hung(what, t, self._wait_s)
            try:
                k = sock.recv_into(view[got:], n - got)
            except ConnectionResetError:
                k = 0
            if k == 0:
                raise self._died(what, t)
            got += k

    def _answer(self, what: str, t: float | None) -> object:
        """Wait for the child's answer to one request; raise what the child raised."""
        head = self._reply_view[: _HEADER.size]
        self._recv_exact(head, what, t)
        length, kind = _HEADER.unpack_from(self._reply)
        body_len = length - 1
        if kind == OK and body_len == 0:
            return None
        if body_len > len(self._reply):
            self._reply = bytearray(body_len)
            self._reply_view = memoryview(self._reply)
        body = self._reply_view[:body_len]
        self._recv_exact(body, what, t)
        payload = pickle.loads(body)
        if kind == RESULT:
            return payload
        raise self._error_of(kind, payload, t)

    def _error_of(self, kind: int, payload: tuple, t: float | None) -> Exception:
        """The exception a FAILED / USER_ERROR / TERMINATED frame from the child stands for."""
        if kind == TERMINATED:   # the child read the outputs after the step: they are in shared memory
            end, reason = payload
            self.sim_time = end
            self._dirty, self._fresh = False, True
            return TerminationRequested(self.name, end, reason)
        message, err_time = payload
        if kind == USER_ERROR:
            return CosimError(message)
        return SimulationError(message, component=self.name, time=err_time if err_time is not None else t)

    def _call(self, method: str, *args, t: float | None = None, timeout: float | None = None) -> object:
        body = pickle.dumps((method, args), protocol=pickle.HIGHEST_PROTOCOL)
        self._wait_s = self.timeout if timeout is None else timeout
        try:
            self._send(_HEADER.pack(len(body) + 1, CALL) + body, method, t)
            return self._answer(method, t)
        finally:
            self._wait_s = self.timeout

    # -- Component interface ------------------------------------------------------------------
    def instantiate(self, start_time: float, stop_time: float) -> None:
        self.sim_time = start_time
        self._spawn()
        opts = {k: getattr(self.options, k) for k in ("interface", "solver", "solver_step", "tolerance", "logging")}
        if self.options.logging == "all":   # its messages, replayed here (until terminate)
            fmu_log = logging.getLogger(f"cosim.fmu.{self.name}")
            self._saved_level = fmu_log.level
            fmu_log.setLevel(logging.DEBUG)
        self._call("create", self.name, str(self.info.path), opts, timeout=max(self.timeout, MIN_START_TIMEOUT))
        self._call("instantiate", start_time, stop_time, timeout=max(self.timeout, MIN_START_TIMEOUT))

    def _prepare_io(self) -> None:
        counts_in = {k: len(self.in_vars[k]) for k in KINDS}
        counts_out = {k: len(self.out_vars[k]) for k in KINDS}
        self._in_shm = _views(self._shm, self._off_in, counts_in)
        self._out_shm = _views(self._shm, self._off_out, counts_out)
        for k in KINDS:
            self.in_buf[k] = self._in_shm[k]     # the master gathers inputs straight into shared memory
        self._copy_out = [(self._out_shm[k], self.out_buf[k]) for k in KINDS if counts_out[k]]
        self._call("bind", {k: [v.name for v in self.in_vars[k]] for k in KINDS},
                   {k: [v.name for v in self.out_vars[k]] for k in KINDS}, self._off_in, self._off_out)

    def set_start_values(self, values: Mapping[str, object]) -> None:
        self._call("set_start_values", dict(values), t=self.sim_time)

    def enter_initialization(self) -> None:
        self._call("enter_initialization", t=self.sim_time)

    def exit_initialization(self) -> None:
        self._call("exit_initialization", t=self.sim_time)
        self._fresh = False

    def write_inputs(self) -> None:
        # the inputs are already in shared memory; the child writes them into the FMU with the next request
        self._dirty = True
        self._fresh = False

    def read_outputs(self) -> None:
        if not self._fresh:
            _READ.pack_into(self._frame, 0, _READ.size - 4, READ, self._dirty)
            self._send(memoryview(self._frame)[: _READ.size], "reading the outputs", self.sim_time)
            self._answer("reading the outputs", self.sim_time)
            self._dirty = False
            self._fresh = True
        for src, dst in self._copy_out:
            np.copyto(dst, src)

    def do_step(self, t: float, h: float) -> None:
        _STEP.pack_into(self._frame, 0, _STEP.size - 4, STEP, self._dirty, t, h)
        sock = self.sock
        assert sock is not None   # instantiate() opened it
        try:
            sock.sendall(self._frame)
        except (BrokenPipeError, ConnectionResetError, OSError):
            raise self._died(f"doStep from t={t:.6g} s (h={h:.6g} s)", t, say_time=False) from None
        self._answer_step(t, h)
        self._dirty = False
        self._fresh = True
        self.sim_time = t + h

    def _wait_step_reply(self, head: memoryview, t: float, h: float) -> int:
        """Spin briefly for the answer, then sleep in poll() until it comes or the watchdog fires."""
        sock = self.sock
        assert sock is not None
        clock = _time.perf_counter
        end = clock() + SPIN_S
        try:
            while clock() < end:   # (SPIN_S is read at each call: benchmarks change it)
                try:
                    return sock.recv_into(head, _HEADER.size, socket.MSG_DONTWAIT)
                except BlockingIOError:
                    os.sched_yield()   # the child may be waiting for this CPU
            if not self._poller.poll(self.timeout * 1000.0):
                raise self._hung(f"doStep from t={t:.6g} s (h={h:.6g} s)", t, self.timeout, say_time=False)
            return sock.recv_into(head, _HEADER.size)
        except ConnectionResetError:
            return 0

    def _answer_step(self, t: float, h: float) -> None:
        # the common case (one byte frame "OK") without building the 'what' string
        head = self._reply_view[: _HEADER.size]
        sock = self.sock
        assert sock is not None
        try:
            k = sock.recv_into(head, _HEADER.size, socket.MSG_DONTWAIT)
        except BlockingIOError:
            k = self._wait_step_reply(head, t, h)
        except ConnectionResetError:
            k = 0
        if k == _HEADER.size:
            length, kind = _HEADER.unpack_from(self._reply)
            if kind == OK and length == 1:
                return
        if k == 0:
            raise self._died(f"doStep from t={t:.6g} s (h={h:.6g} s)", t, say_time=False)
        if k < _HEADER.size:
            self._recv_exact(head[k:], f"doStep(t={t:.6g}, h={h:.6g})", t)
        # an error frame: let the general path read it
        length, kind = _HEADER.unpack_from(self._reply)
        body = self._reply_view[: length - 1]
        self._recv_exact(body, f"doStep(t={t:.6g}, h={h:.6g})", t)
        raise self._error_of(kind, pickle.loads(body), t)

    def get_values(self, names: Iterable[str]) -> list[object]:
        return cast(list, self._call("get_values", list(names), t=self.sim_time))

    def provenance(self) -> dict:
        entry = dict(cast(dict, self._call("provenance")))
        entry.update({"isolated": True, "timeout": self.timeout})
        return entry

    def terminate(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._dead is None and self.sock is not None:
            try:
                self._call("terminate", timeout=min(self.timeout, 10.0))
                self.sock.sendall(_HEADER.pack(1, EXIT))
            except Exception:   # the run's own error is what matters; free the child anyway
                pass
        if self.proc is not None and self.proc.poll() is None:
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._release()
        if self._log_file is not None:
            self._replay_child_log()
            self._log_file.close()
            self._log_file = None
        if self._saved_level is not None:
            logging.getLogger(f"cosim.fmu.{self.name}").setLevel(self._saved_level)

    def _replay_child_log(self) -> None:
        """What the child logged, on the parent's loggers at the same levels; anything else at debug level."""
        try:
            self._log_file.seek(0)
            text = self._log_file.read().decode(errors="replace")
        except (OSError, ValueError):
            return
        for line in text.splitlines():
            level_name, _, rest = line.partition(" ")
            level = logging.getLevelName(level_name)
            name, sep, message = rest.partition(": ")
            if isinstance(level, int) and sep and name.startswith("cosim"):
                logging.getLogger(name).log(level, "%s (isolated)", message)
            elif line.strip():
                log.debug("[%s, isolated] %s", self.name, line)

    def _release(self) -> None:
        if self.sock is not None:
            self.sock.close()
        if getattr(self, "_child_tmp", None) and (self.proc is None or self.proc.poll() is not None):
            shutil.rmtree(self._child_tmp, ignore_errors=True)
        for attr in ("_in_shm", "_out_shm", "_copy_out"):
            if hasattr(self, attr):
                delattr(self, attr)
        self.in_buf = {k: np.array(v) for k, v in self.in_buf.items()}   # drop views before unmapping
        shm = getattr(self, "_shm", None)
        if shm is not None:
            try:
                shm.close()
            except BufferError:   # a view is still alive somewhere; the mapping goes with the process
                pass
            self._shm_file.close()
            self._shm = None


# ---------------------------------------------------------------------------------------------
# the child process
# ---------------------------------------------------------------------------------------------

class _Child:
    def __init__(self, sock_fd: int, shm_fd: int, size: int) -> None:
        self.sock = socket.socket(fileno=sock_fd)
        self.shm = mmap.mmap(shm_fd, size)
        self.adapter: Component | None = None
        self.in_shm: dict[str, np.ndarray] = {}
        self._ok = _HEADER.pack(1, OK)
        self._buf = bytearray(1 << 16)
        self._view = memoryview(self._buf)

    def send(self, kind: int, payload: object = None) -> None:
        body = b"" if kind == OK else pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
        self.sock.sendall(_HEADER.pack(len(body) + 1, kind) + body)

    # -- calls ----------------------------------------------------------------------------------
    def create(self, name: str, path: str, opts: dict) -> None:
        from .fmu import load_fmu_info
        self.adapter = fmu_adapter(name, load_fmu_info(path), AdapterOptions(**opts))

    def bind(self, inputs: dict, outputs: dict, off_in: dict, off_out: dict) -> None:
        a = self.adapter
        assert a is not None, "create() comes first"
        var = a.variables
        in_vars = {k: [var[n] for n in names] for k, names in inputs.items()}
        out_vars = {k: [var[n] for n in names] for k, names in outputs.items()}
        self.in_shm = _views(self.shm, off_in, {k: len(v) for k, v in in_vars.items()})
        out_views = _views(self.shm, off_out, {k: len(v) for k, v in out_vars.items()})
        a.bind(in_vars, out_vars, out_views)   # the adapter reads outputs straight into shared memory
        self.copy_in = [(a.in_buf[k], self.in_shm[k]) for k in KINDS if len(in_vars[k])]

    def write(self) -> None:
        for dst, src in self.copy_in:
            np.copyto(dst, src)
        assert self.adapter is not None
        self.adapter.write_inputs()

    def _receive(self) -> memoryview | None:
        """The next whole request frame (length field included), or None when the parent is gone."""
        buf, view, sock = self._buf, self._view, self.sock
        # requests and answers alternate, so one read usually holds exactly one whole request
        clock = _time.perf_counter
        end = clock() + CHILD_SPIN_S
        while True:
            try:
                got = sock.recv_into(buf, 0, socket.MSG_DONTWAIT)
                break
            except BlockingIOError:
                if clock() > end:
                    got = sock.recv_into(buf)
                    break
                os.sched_yield()
        while 0 < got < 4:
            k = sock.recv_into(view[got:])
            got = got + k if k else 0
        if got == 0:
            return None
        total = struct.unpack_from("<I", buf)[0] + 4
        if total > len(buf):   # a big pickled call: a bigger buffer, keeping what arrived
            bigger = bytearray(total)
            bigger[:got] = view[:got]
            self._buf, self._view = buf, view = bigger, memoryview(bigger)
        while got < total:
            k = sock.recv_into(view[got:total])
            if k == 0:
                return None
            got += k
        return view[:total]

    def _handle(self, kind: int, body: memoryview) -> bool:
        """Serve one request; False for EXIT."""
        a: Any = self.adapter
        if kind == STEP:
            write, t, h = struct.unpack_from("<Bdd", body)
            if write:
                self.write()
            try:
                a.do_step(t, h)
            except TerminationRequested:   # a clean end: the outputs after the step are valid
                a.read_outputs()
                raise
            a.read_outputs()
            self.sock.sendall(self._ok)
        elif kind == READ:
            if body[0]:
                self.write()
            a.read_outputs()
            self.sock.sendall(self._ok)
        elif kind == CALL:
            method, args = pickle.loads(bytes(body))
            target = self if method in ("create", "bind") else a
            self.send(RESULT, getattr(target, method)(*args))
        return kind != EXIT

    def serve(self) -> None:
        while True:
            frame = self._receive()
            if frame is None:
                return
            try:
                if not self._handle(frame[4], frame[_HEADER.size:]):
                    return
            except TerminationRequested as request:
                self.send(TERMINATED, (request.time, request.reason))
            except SimulationError as exc:
                self.send(FAILED, (str(exc), exc.time))
            except CosimError as exc:
                self.send(USER_ERROR, (str(exc), None))
            except Exception as exc:   # a bug or an FMU library raising: report it, keep serving
                traceback.print_exc()
                name = getattr(self.adapter, "name", "?")
                self.send(FAILED, (f"component {name!r}: unexpected error in its isolated process: "
                                   f"{type(exc).__name__}: {exc}", getattr(self.adapter, "sim_time", None)))


def _child_main(argv: list[str]) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the parent's to handle
    debug = len(argv) > 4 and argv[4] == "1"   # the parent runs with --debug: trace and log everything here too
    logging.basicConfig(level=logging.DEBUG if debug else logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:   # die with the parent even when hung inside the FMU (Linux)
        import ctypes
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)   # PR_SET_PDEATHSIG
    except Exception:
        pass
    global CHILD_SPIN_S
    CHILD_SPIN_S = float(argv[3]) if len(argv) > 3 else CHILD_SPIN_S
    child = _Child(int(argv[0]), int(argv[1]), int(argv[2]))
    try:
        child.serve()
    finally:
        if child.adapter is not None:
            child.adapter.terminate()


if __name__ == "__main__":
    _child_main(sys.argv[1:])
