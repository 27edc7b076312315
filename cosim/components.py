"""Component adapters: one interface for FMI 2 CS, FMI 3 CS and plain Python components.

The master talks to every component through the same few calls; the FMU adapters turn each
into exactly one FMI call per variable type, on buffers allocated once (no per-step objects).
"""

from __future__ import annotations

import collections
import ctypes
import logging
import math
import shutil
import tempfile
import weakref
from abc import ABC, abstractmethod
from dataclasses import dataclass
from ctypes import POINTER, byref, c_bool, c_double, c_int, c_int32, c_uint
from pathlib import Path
from typing import Callable, Iterable, Mapping

import numpy as np

from .errors import CosimError, SimulationError
from .fmu import FmuInfo, Variable, check_binary

log = logging.getLogger("cosim.fmu")

KINDS = ("real", "int", "bool")
#: numpy dtype of the master's signal bus for each transfer kind.
BUS_DTYPE = {"real": np.float64, "int": np.int32, "bool": np.int32}

STATUS_NAMES = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


@dataclass(frozen=True)
class NativeStepping:
    """What the compiled loop needs to step an FMU without Python: its instance and three C functions."""

    fmi_major: int
    instance: int      # the FMU instance pointer
    set_real: int      # fmi2SetReal / fmi3SetFloat64
    get_real: int      # fmi2GetReal / fmi3GetFloat64
    do_step: int       # fmi2DoStep / fmi3DoStep


class Component(ABC):
    """What the master needs from anything it steps.

    Call order (enforced by the master): ``instantiate`` → ``set_start_values`` →
    ``enter_initialization`` → (``write_inputs``/``read_outputs``)* → ``exit_initialization`` →
    (``write_inputs`` → ``do_step`` → ``read_outputs``)* → ``terminate``.
    """

    name: str
    variables: dict[str, Variable]

    def __init__(self) -> None:
        self.in_vars: dict[str, list[Variable]] = {k: [] for k in KINDS}
        self.out_vars: dict[str, list[Variable]] = {k: [] for k in KINDS}
        self.in_buf: dict[str, np.ndarray] = {k: np.zeros(0, BUS_DTYPE[k]) for k in KINDS}
        self.out_buf: dict[str, np.ndarray] = {k: np.zeros(0, BUS_DTYPE[k]) for k in KINDS}
        self.sim_time = 0.0

    def bind(self, inputs: Mapping[str, list[Variable]], outputs: Mapping[str, list[Variable]],
             output_views: Mapping[str, np.ndarray]) -> None:
        """Fix the exchanged variables once: inputs get own buffers, outputs write into bus views."""
        for k in KINDS:
            self.in_vars[k] = list(inputs.get(k, []))
            self.out_vars[k] = list(outputs.get(k, []))
            self.in_buf[k] = np.zeros(len(self.in_vars[k]), BUS_DTYPE[k])
            self.out_buf[k] = output_views[k] if k in output_views else np.zeros(0, BUS_DTYPE[k])
        self._prepare_io()

    def _prepare_io(self) -> None:
        """Hook for adapters to build ctypes pointers for the bound buffers."""

    @abstractmethod
    def instantiate(self, start_time: float, stop_time: float) -> None: ...

    @abstractmethod
    def set_start_values(self, values: Mapping[str, object]) -> None: ...

    @abstractmethod
    def enter_initialization(self) -> None: ...

    @abstractmethod
    def exit_initialization(self) -> None: ...

    @abstractmethod
    def write_inputs(self) -> None: ...

    @abstractmethod
    def read_outputs(self) -> None: ...

    @abstractmethod
    def do_step(self, t: float, h: float) -> None: ...

    @abstractmethod
    def get_values(self, names: Iterable[str]) -> list[object]: ...

    def terminate(self) -> None:
        """Release the instance; must be safe to call in any state, twice."""

    def provenance(self) -> dict:
        return {"kind": type(self).__name__}

    def native_stepping(self) -> "NativeStepping | None":
        """C entry points for the compiled stepping loop, or None if this component cannot use it."""
        return None

    def native_me(self, step: float):
        """Model Exchange: C entry points and buffers for the compiled loop (cosim.me.NativeMe), or None."""
        return None

    def fail(self, message: str) -> SimulationError:
        return SimulationError(message, component=self.name, time=self.sim_time)


# ---------------------------------------------------------------------------------------------
# Plain Python components (algorithm tests, glue, sources)
# ---------------------------------------------------------------------------------------------

StepFunction = Callable[[float, float, dict, dict], Mapping[str, float]]


class PythonComponent(Component):
    """A component defined by a Python function: for algorithm tests and small glue blocks.

    ``step(t, h, inputs, state) -> outputs`` advances from t to t+h using the inputs as set
    at t; ``initial(inputs, state) -> outputs`` (optional) gives the outputs during
    initialization, so direct feedthrough can be propagated before the first step.
    """

    def __init__(self, name: str, *, inputs: Mapping[str, float] | None = None,
                 outputs: Mapping[str, float] | None = None,
                 parameters: Mapping[str, float] | None = None,
                 step: StepFunction | None = None,
                 initial: Callable[[dict, dict], Mapping[str, float]] | None = None,
                 units: Mapping[str, str] | None = None) -> None:
        super().__init__()
        self.name = name
        self.variables = {}
        vr = 0
        for causality, table in (("input", inputs or {}), ("output", outputs or {}),
                                 ("parameter", parameters or {})):
            for var_name, start in table.items():
                kind = "bool" if isinstance(start, bool) else "int" if isinstance(start, int) else "real"
                self.variables[var_name] = Variable(
                    name=var_name, value_reference=vr, type={"real": "Real", "int": "Integer", "bool": "Boolean"}[kind],
                    kind=kind, causality=causality,
                    variability="fixed" if causality == "parameter" else "continuous" if kind == "real" else "discrete",
                    initial="exact" if causality != "input" else None, start=start,
                    unit=(units or {}).get(var_name), description=None)
                vr += 1
        self._step = step
        self._initial = initial
        self.values: dict[str, object] = {n: v.start for n, v in self.variables.items()}
        self.state: dict = {}
        self.calls: list[tuple] = []  # (method, time) trace for algorithm tests
        self._phase = "instantiated"

    def _inputs(self) -> dict:
        return {n: v for n, v in self.values.items() if self.variables[n].causality in ("input", "parameter")}

    def instantiate(self, start_time: float, stop_time: float) -> None:
        self.calls.append(("instantiate", start_time))
        self.sim_time = start_time

    def set_start_values(self, values: Mapping[str, object]) -> None:
        self.values.update(values)

    def enter_initialization(self) -> None:
        self.calls.append(("enter_initialization", self.sim_time))
        self._phase = "initialization"

    def exit_initialization(self) -> None:
        self.calls.append(("exit_initialization", self.sim_time))
        self._phase = "stepping"
        if self._initial is not None:
            self.values.update(self._initial(self._inputs(), self.state))

    def write_inputs(self) -> None:
        for k in KINDS:
            for var, value in zip(self.in_vars[k], self.in_buf[k]):
                self.values[var.name] = value.item()

    def read_outputs(self) -> None:
        if self._phase == "initialization" and self._initial is not None:
            self.values.update(self._initial(self._inputs(), self.state))
        for k in KINDS:
            buf = self.out_buf[k]
            for i, var in enumerate(self.out_vars[k]):
                buf[i] = self.values[var.name]

    def do_step(self, t: float, h: float) -> None:
        self.calls.append(("do_step", t))
        if self._step is not None:
            out = self._step(t, h, self._inputs(), self.state)
            if out is None:
                raise self.fail(f"component {self.name!r}: step function returned no outputs")
            self.values.update(out)
        self.sim_time = t + h

    def get_values(self, names: Iterable[str]) -> list[object]:
        return [self.values[n] for n in names]


# ---------------------------------------------------------------------------------------------
# FMU adapters
# ---------------------------------------------------------------------------------------------

class _FmuComponent(Component):
    """Shared part of the FMI 2 and FMI 3 adapters: extraction, logging, status checks."""

    fmi_major = 0

    def __init__(self, name: str, info: FmuInfo, *, logging_on: bool = True) -> None:
        super().__init__()
        check_binary(info)
        self.name = name
        self.info = info
        self.variables = info.variables
        self.logging_on = logging_on
        self.messages: collections.deque[str] = collections.deque(maxlen=20)
        self._unzip_dir = Path(tempfile.mkdtemp(prefix=f"cosim-{name}-"))
        self.fmu = None
        self.instance = None
        self._terminated = False
        self._state = "loaded"

    # -- logging ----------------------------------------------------------------------------
    def _record_message(self, status: int, category: str, message: str) -> None:
        text = message.strip()
        self.messages.append(text)
        # errors are repeated in the SimulationError message, so they are not printed twice
        level = logging.INFO if status >= 2 else logging.WARNING if status == 1 else logging.DEBUG
        log.log(level, "[%s] %s: %s", self.name, category, text)

    def _last_message(self) -> str:
        return f": {self.messages[-1]}" if self.messages else ""

    def _check(self, status: int, function: str, what: str = "") -> None:
        if status > 1:
            if status >= 3:   # after Error only freeing is allowed, after Fatal nothing (FMI 2 §2.1.3)
                self._failed_status = status
            where = f" at t={self.sim_time:.6g} s" if self._state == "stepping" else f" during {self._state}"
            raise self.fail(f"component {self.name!r}: {function}{what} returned "
                            f"{STATUS_NAMES.get(status, status)}{where}{self._last_message()}")

    def raise_status(self, status: int, function: str, detail: str = "") -> None:
        """Raise the error a non-OK status of ``function`` means (public: the compiled loop reports through it)."""
        self._check(status, function, detail)

    def native_stepping(self) -> "NativeStepping | None":
        f = getattr(self, "_fn", None)
        if f is None or self.instance is None:
            return None
        names = (("fmi2SetReal", "fmi2GetReal", "fmi2DoStep") if self.fmi_major == 2
                 else ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep"))
        if f.get(names[2]) is None:
            return None
        addr = [ctypes.cast(f[n], ctypes.c_void_p).value for n in names]
        return NativeStepping(self.fmi_major, int(ctypes.cast(self.instance, ctypes.c_void_p).value or 0), *addr)

    def _open(self, fmpy_class, model_identifier: str) -> None:
        """Extract the archive and load its library as fmpy's ``fmpy_class`` (FMU2Slave, FMU3Model, ...)."""
        from fmpy import extract
        extract(str(self.info.path), unzipdir=str(self._unzip_dir))
        self.fmu = fmpy_class(guid=self.info.token, unzipDirectory=str(self._unzip_dir),
                              modelIdentifier=model_identifier, instanceName=self.name)

    def _fmi3_log(self, env, status, category, message) -> None:
        """FMI 3 logMessage callback (not variadic, so no proxy: one per instance is safe)."""
        self._record_message(status, (category or b"").decode(errors="replace"),
                             (message or b"").decode(errors="replace"))

    # -- helpers ----------------------------------------------------------------------------
    def _vr_array(self, variables: list[Variable]):
        arr = (c_uint * max(1, len(variables)))(*[v.value_reference for v in variables])
        return arr

    def _group_start_values(self, values: Mapping[str, object]) -> dict[str, list[tuple[Variable, object]]]:
        groups: dict[str, list[tuple[Variable, object]]] = {"real": [], "int": [], "bool": [], "string": []}
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None:
                raise CosimError(f"component {self.name!r} has no variable {name!r}")
            if var.kind not in groups:
                raise CosimError(f"{self.name}.{name}: type {var.type} is not supported for start values")
            groups[var.kind].append((var, value))
        return groups

    def get_values(self, names: Iterable[str]) -> list[object]:
        names = list(names)
        out: list[object] = [None] * len(names)
        by_kind: dict[str, list[int]] = {}
        for i, n in enumerate(names):
            by_kind.setdefault(self.variables[n].kind, []).append(i)
        for kind, idx in by_kind.items():
            values = self._get_kind(kind, [self.variables[names[i]] for i in idx])
            for i, v in zip(idx, values):
                out[i] = v
        return out

    @abstractmethod
    def _get_kind(self, kind: str, variables: list[Variable]) -> list[object]: ...

    def terminate(self) -> None:
        if self._terminated:
            return
        self._terminated = True
        try:
            failed = getattr(self, "_failed_status", 0)
            if self.fmu is not None and self.instance is None:
                try:   # instantiation failed: the library is loaded all the same
                    self.fmu.freeLibrary()
                except Exception:
                    pass
            if self.fmu is not None and self.instance is not None and failed < 4:
                if self._state == "stepping" and not failed:
                    try:
                        self._terminate_call()
                    except Exception:  # terminating a failed FMU may fail again; free it anyway
                        pass
                try:
                    self._free_call()
                except Exception:
                    pass
        finally:
            self.instance = None
            shutil.rmtree(self._unzip_dir, ignore_errors=True)

    @abstractmethod
    def _terminate_call(self) -> None: ...

    @abstractmethod
    def _free_call(self) -> None: ...

    def provenance(self) -> dict:
        md = self.info.model_description
        return {
            "fmu": str(self.info.path),
            "model_name": md.modelName,
            "fmi_version": md.fmiVersion,
            "guid" if self.fmi_major == 2 else "instantiation_token": md.guid,
            "generation_tool": md.generationTool,
            "capabilities": {
                k: getattr(md.coSimulation, k, None)
                for k in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                          "canSerializeFMUstate", "canInterpolateInputs")
            },
        }


#: FMI 2 instances by instance name, for the one process-wide logger below.
_LIVE_FMI2: dict[str, list] = {}
_FMI2_CALLBACKS = None
_FMI2_LOGGER = None


def _fmi2_dispatch(env, instance_name, status, category, message) -> None:
    name = (instance_name or b"").decode(errors="replace")
    text = (message or b"").decode(errors="replace")
    cat = (category or b"").decode(errors="replace")
    refs = _LIVE_FMI2.get(name, [])
    refs[:] = [r for r in refs if r() is not None and not r()._terminated]
    if refs:
        refs[-1]()._record_message(status, cat, text)
    else:
        log.log(logging.WARNING if status >= 1 else logging.DEBUG, "[%s] %s: %s", name, cat, text.strip())


def _fmi2_callbacks():
    """The one callbacks struct for every FMI 2 instance of the process, re-armed before each use.

    fmpy's logger proxy (which formats the printf-style message) keeps a single global pointer to
    a Python logger. A logger per instance leaves it dangling once that instance is freed, and so
    does ``fmpy.simulate_fmu``, whose callbacks die when it returns: the next FMU that logs then
    crashes the process. So there is exactly one logger, kept alive forever, dispatching by
    instance name, and the proxy is pointed back at it every time an instance is created.
    """
    global _FMI2_CALLBACKS, _FMI2_LOGGER
    from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                           fmi2CallbackLoggerTYPE)
    if _FMI2_CALLBACKS is None:
        from fmpy import calloc, free
        _FMI2_LOGGER = fmi2CallbackLoggerTYPE(_fmi2_dispatch)
        callbacks = fmi2CallbackFunctions()
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        _FMI2_CALLBACKS = callbacks
    _FMI2_CALLBACKS.logger = _FMI2_LOGGER   # the proxy replaces it below; reset so it never proxies itself
    try:
        from fmpy.logging import addLoggerProxy
        addLoggerProxy(byref(_FMI2_CALLBACKS))
    except Exception:  # without the proxy messages keep their printf placeholders
        pass
    return _FMI2_CALLBACKS


def register_fmi2_instance(component: "Component") -> None:
    """Route the FMU's log messages (by instance name) to ``component._record_message``."""
    _LIVE_FMI2.setdefault(component.name, []).append(weakref.ref(component))


class Fmi2Component(_FmuComponent):
    """FMI 2.0 co-simulation through fmpy's FMU2Slave, hot path on its raw ctypes functions."""

    fmi_major = 2

    def instantiate(self, start_time: float, stop_time: float) -> None:
        from fmpy.fmi2 import FMU2Slave

        self._open(FMU2Slave, self.info.model_identifier)

        callbacks = _fmi2_callbacks()
        register_fmi2_instance(self)
        self._callbacks = callbacks
        try:
            self.fmu.instantiate(callbacks=callbacks, loggingOn=self.logging_on)
        except Exception as exc:
            raise self.fail(f"component {self.name!r}: fmi2Instantiate failed{self._last_message()} ({exc})") from exc
        self.instance = self.fmu.component
        self._state = "instantiated"
        f = self.fmu._functions
        self._fn = f
        self._check(f["fmi2SetupExperiment"](self.instance, 0, 0.0, start_time, 1, stop_time),
                    "fmi2SetupExperiment")
        self.sim_time = start_time

    def set_start_values(self, values: Mapping[str, object]) -> None:
        groups = self._group_start_values(values)
        f = self._fn
        for kind, items in groups.items():
            if not items:
                continue
            vrs = self._vr_array([v for v, _ in items])
            n = len(items)
            if kind == "real":
                self._check(f["fmi2SetReal"](self.instance, vrs, n, (c_double * n)(*[float(x) for _, x in items])),
                            "fmi2SetReal", f" ({', '.join(v.name for v, _ in items)})")
            elif kind == "int":
                self._check(f["fmi2SetInteger"](self.instance, vrs, n, (c_int * n)(*[int(x) for _, x in items])),
                            "fmi2SetInteger", f" ({', '.join(v.name for v, _ in items)})")
            elif kind == "bool":
                self._check(f["fmi2SetBoolean"](self.instance, vrs, n, (c_int * n)(*[1 if x else 0 for _, x in items])),
                            "fmi2SetBoolean", f" ({', '.join(v.name for v, _ in items)})")
            else:
                arr = (ctypes.c_char_p * n)(*[str(x).encode() for _, x in items])
                self._check(f["fmi2SetString"](self.instance, vrs, n, arr), "fmi2SetString")

    def enter_initialization(self) -> None:
        self._check(self._fn["fmi2EnterInitializationMode"](self.instance), "fmi2EnterInitializationMode")
        self._state = "initialization"

    def exit_initialization(self) -> None:
        self._check(self._fn["fmi2ExitInitializationMode"](self.instance), "fmi2ExitInitializationMode")
        self._state = "stepping"

    def _prepare_io(self) -> None:
        f = self._fn
        self._io = []
        ptr = {"real": POINTER(c_double), "int": POINTER(c_int32), "bool": POINTER(c_int32)}
        setters = {"real": f["fmi2SetReal"], "int": f["fmi2SetInteger"], "bool": f["fmi2SetBoolean"]}
        getters = {"real": f["fmi2GetReal"], "int": f["fmi2GetInteger"], "bool": f["fmi2GetBoolean"]}
        self._writes = []
        self._reads = []
        for k in KINDS:
            if self.in_vars[k]:
                buf = self.in_buf[k]
                self._writes.append((setters[k], self._vr_array(self.in_vars[k]), len(buf),
                                     buf.ctypes.data_as(ptr[k]), k))
            if self.out_vars[k]:
                buf = self.out_buf[k]
                assert buf.flags["C_CONTIGUOUS"]
                self._reads.append((getters[k], self._vr_array(self.out_vars[k]), len(buf),
                                    buf.ctypes.data_as(ptr[k]), k))
        self._do_step = f["fmi2DoStep"]

    def write_inputs(self) -> None:
        inst = self.instance
        for fn, vrs, n, p, kind in self._writes:
            status = fn(inst, vrs, n, p)
            if status > 1:
                self._check(status, f"fmi2Set{ {'real': 'Real', 'int': 'Integer', 'bool': 'Boolean'}[kind] }".replace(" ", ""),
                            f" ({', '.join(v.name for v in self.in_vars[kind])})")

    def read_outputs(self) -> None:
        inst = self.instance
        for fn, vrs, n, p, kind in self._reads:
            status = fn(inst, vrs, n, p)
            if status > 1:
                self._check(status, "fmi2Get" + {"real": "Real", "int": "Integer", "bool": "Boolean"}[kind])

    def do_step(self, t: float, h: float) -> None:
        status = self._do_step(self.instance, t, h, 1)
        if status > 1:
            self._check(status, "fmi2DoStep", f"(t={t:.6g}, h={h:.6g})")
        self.sim_time = t + h

    def _get_kind(self, kind: str, variables: list[Variable]) -> list[object]:
        n = len(variables)
        vrs = self._vr_array(variables)
        if kind == "real":
            buf = (c_double * n)()
            self._check(self._fn["fmi2GetReal"](self.instance, vrs, n, buf), "fmi2GetReal")
        elif kind in ("int", "bool"):
            buf = (c_int * n)()
            fn = "fmi2GetInteger" if kind == "int" else "fmi2GetBoolean"
            self._check(self._fn[fn](self.instance, vrs, n, buf), fn)
        else:
            buf = (ctypes.c_char_p * n)()
            self._check(self._fn["fmi2GetString"](self.instance, vrs, n, buf), "fmi2GetString")
            return [b.decode() if b else "" for b in buf]
        return list(buf) if kind != "bool" else [bool(x) for x in buf]

    def _terminate_call(self) -> None:
        self._fn["fmi2Terminate"](self.instance)

    def _free_call(self) -> None:
        self._fn["fmi2FreeInstance"](self.instance)
        try:
            self.fmu.freeLibrary()
        except Exception:
            pass


class Fmi3Component(_FmuComponent):
    """FMI 3.0 co-simulation through fmpy's FMU3Slave, hot path on its raw ctypes functions."""

    fmi_major = 3

    def instantiate(self, start_time: float, stop_time: float) -> None:
        from fmpy.fmi3 import FMU3Slave

        self._open(FMU3Slave, self.info.model_identifier)
        try:
            self.fmu.instantiate(loggingOn=self.logging_on, logMessage=self._fmi3_log)
        except Exception as exc:
            raise self.fail(f"component {self.name!r}: fmi3InstantiateCoSimulation failed{self._last_message()} ({exc})") from exc
        self.instance = self.fmu.component
        self._fn = self.fmu._functions
        self._state = "instantiated"
        self._start_time = start_time
        self._stop_time = stop_time
        self.sim_time = start_time
        self._event_needed = c_bool(False)
        self._terminate_flag = c_bool(False)
        self._early_return = c_bool(False)
        self._last_time = c_double(0.0)

    def set_start_values(self, values: Mapping[str, object]) -> None:
        groups = self._group_start_values(values)
        f = self._fn
        for kind, items in groups.items():
            if not items:
                continue
            vrs = self._vr_array([v for v, _ in items])
            n = len(items)
            names = f" ({', '.join(v.name for v, _ in items)})"
            if kind == "real":
                for var, _ in items:
                    if var.type != "Float64":
                        raise CosimError(f"{self.name}.{var.name}: FMI 3 type {var.type} is not supported (Float64, Int32, Boolean are)")
                self._check(f["fmi3SetFloat64"](self.instance, vrs, n, (c_double * n)(*[float(x) for _, x in items]), n),
                            "fmi3SetFloat64", names)
            elif kind == "int":
                self._check(f["fmi3SetInt32"](self.instance, vrs, n, (c_int32 * n)(*[int(x) for _, x in items]), n),
                            "fmi3SetInt32", names)
            elif kind == "bool":
                self._check(f["fmi3SetBoolean"](self.instance, vrs, n, (c_bool * n)(*[bool(x) for _, x in items]), n),
                            "fmi3SetBoolean", names)
            else:
                arr = (ctypes.c_char_p * n)(*[str(x).encode() for _, x in items])
                self._check(f["fmi3SetString"](self.instance, vrs, n, arr, n), "fmi3SetString", names)

    def enter_initialization(self) -> None:
        self._check(self._fn["fmi3EnterInitializationMode"](self.instance, False, 0.0, self._start_time,
                                                           True, self._stop_time),
                    "fmi3EnterInitializationMode")
        self._state = "initialization"

    def exit_initialization(self) -> None:
        self._check(self._fn["fmi3ExitInitializationMode"](self.instance), "fmi3ExitInitializationMode")
        self._state = "stepping"

    def _prepare_io(self) -> None:
        f = self._fn
        self._writes = []
        self._reads = []
        self._bool_tmp_in = None
        self._bool_tmp_out = None
        for k in ("real", "int"):
            ptr = POINTER(c_double) if k == "real" else POINTER(c_int32)
            setter = f["fmi3SetFloat64"] if k == "real" else f["fmi3SetInt32"]
            getter = f["fmi3GetFloat64"] if k == "real" else f["fmi3GetInt32"]
            if self.in_vars[k]:
                buf = self.in_buf[k]
                self._writes.append((setter, self._vr_array(self.in_vars[k]), len(buf), buf.ctypes.data_as(ptr), k))
            if self.out_vars[k]:
                buf = self.out_buf[k]
                self._reads.append((getter, self._vr_array(self.out_vars[k]), len(buf), buf.ctypes.data_as(ptr), k))
        if self.in_vars["bool"]:
            self._bool_tmp_in = np.zeros(len(self.in_vars["bool"]), np.bool_)
            self._bool_in_args = (self._vr_array(self.in_vars["bool"]), len(self._bool_tmp_in),
                                  self._bool_tmp_in.ctypes.data_as(POINTER(c_bool)))
        if self.out_vars["bool"]:
            self._bool_tmp_out = np.zeros(len(self.out_vars["bool"]), np.bool_)
            self._bool_out_args = (self._vr_array(self.out_vars["bool"]), len(self._bool_tmp_out),
                                   self._bool_tmp_out.ctypes.data_as(POINTER(c_bool)))
        self._do_step_fn = f["fmi3DoStep"]
        self._step_refs = (byref(self._event_needed), byref(self._terminate_flag),
                           byref(self._early_return), byref(self._last_time))

    def write_inputs(self) -> None:
        inst = self.instance
        for fn, vrs, n, p, kind in self._writes:
            status = fn(inst, vrs, n, p, n)
            if status > 1:
                self._check(status, "fmi3SetFloat64" if kind == "real" else "fmi3SetInt32",
                            f" ({', '.join(v.name for v in self.in_vars[kind])})")
        if self._bool_tmp_in is not None:
            np.not_equal(self.in_buf["bool"], 0, out=self._bool_tmp_in)
            vrs, n, p = self._bool_in_args
            self._check(self._fn["fmi3SetBoolean"](inst, vrs, n, p, n), "fmi3SetBoolean")

    def read_outputs(self) -> None:
        inst = self.instance
        for fn, vrs, n, p, kind in self._reads:
            status = fn(inst, vrs, n, p, n)
            if status > 1:
                self._check(status, "fmi3GetFloat64" if kind == "real" else "fmi3GetInt32")
        if self._bool_tmp_out is not None:
            vrs, n, p = self._bool_out_args
            self._check(self._fn["fmi3GetBoolean"](inst, vrs, n, p, n), "fmi3GetBoolean")
            self.out_buf["bool"][:] = self._bool_tmp_out

    def do_step(self, t: float, h: float) -> None:
        a, b, c, d = self._step_refs
        status = self._do_step_fn(self.instance, t, h, True, a, b, c, d)
        if status > 1:
            self._check(status, "fmi3DoStep", f"(t={t:.6g}, h={h:.6g})")
        if self._terminate_flag.value:
            raise self.fail(f"component {self.name!r} asked to terminate the simulation at t={t + h:.6g} s"
                            f"{self._last_message()}")
        self.sim_time = t + h

    def _get_kind(self, kind: str, variables: list[Variable]) -> list[object]:
        n = len(variables)
        vrs = self._vr_array(variables)
        if kind == "real":
            buf = (c_double * n)()
            self._check(self._fn["fmi3GetFloat64"](self.instance, vrs, n, buf, n), "fmi3GetFloat64")
        elif kind == "int":
            buf = (c_int32 * n)()
            self._check(self._fn["fmi3GetInt32"](self.instance, vrs, n, buf, n), "fmi3GetInt32")
        elif kind == "bool":
            buf = (c_bool * n)()
            self._check(self._fn["fmi3GetBoolean"](self.instance, vrs, n, buf, n), "fmi3GetBoolean")
        else:
            buf = (ctypes.c_char_p * n)()
            self._check(self._fn["fmi3GetString"](self.instance, vrs, n, buf, n), "fmi3GetString")
            return [b.decode() if b else "" for b in buf]
        return list(buf)

    def _terminate_call(self) -> None:
        self._fn["fmi3Terminate"](self.instance)

    def _free_call(self) -> None:
        self._fn["fmi3FreeInstance"](self.instance)
        try:
            self.fmu.freeLibrary()
        except Exception:
            pass


def fmu_component(name: str, info: FmuInfo, *, logging_on: bool = True) -> _FmuComponent:
    """The adapter for this FMU's FMI version."""
    if info.fmi_version.startswith("3"):
        return Fmi3Component(name, info, logging_on=logging_on)
    return Fmi2Component(name, info, logging_on=logging_on)


def is_finite(x: float) -> bool:
    return math.isfinite(x)
