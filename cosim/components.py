"""Component adapters: one interface for FMUs (FMI 2/3, co-simulation) and plain Python components.

The master talks to every component through the same few calls (``Component``). The FMU adapters:

* ``FmuComponent``: everything FMI 2 and FMI 3, co-simulation and Model Exchange share: extraction,
  loading, instantiation, log messages, start values, the initialization calls, input/output
  transfer and statuses. Every FMI call goes through ``cosim.fmi`` (prototypes, status rules,
  ``--debug`` trace): ``call()`` outside the hot path, prebuilt ``(function, arguments)`` pairs on
  buffers allocated once in the hot path, whose status is looked at only when it is not OK.
* ``Fmi2Component`` / ``Fmi3Component``: co-simulation; only ``do_step`` (and the terminate
  request it may carry) differs between the versions.
* ``cosim.me.ModelExchangeComponent``: Model Exchange under the master's integrator.
"""

from __future__ import annotations

import collections
import ctypes
import logging
import math
import os
import shutil
from abc import ABC, abstractmethod
from ctypes import POINTER, byref, c_bool, c_char, c_char_p, c_double, c_int, c_size_t, c_uint8, c_void_p
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, cast

import numpy as np

from . import fmi, transfer
from .errors import CosimError, SimulationError, TerminationRequested
from .fmi import DISCARD, OK, WARNING, FmiLibrary, LogChannel, severity, status_name
from .fmitypes import BUS_DTYPE, DISCRETE_KINDS, KINDS, TextTable, parse_binary, value_problem
from .fmu import FmuInfo, Variable, binary_entry, check_binary, extract_fmu, owned_temp_dir, platforms_in, size_holders

log = logging.getLogger("cosim.fmu")

__all__ = ["KINDS", "BUS_DTYPE", "DISCRETE_KINDS", "Component", "PythonComponent", "FmuComponent", "NativeStepping"]

STATUS_NAMES = fmi.STATUS_NAMES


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
    #: the run's String and Binary values (the bus carries ids into it); the master gives each run its own
    texts: TextTable = TextTable()
    #: input element -> where its value comes from ("a.y", a CSV column), for error messages
    input_origins: Mapping[str, str] = {}

    def __init__(self) -> None:
        self.in_vars: dict[str, list[Variable]] = {k: [] for k in KINDS}
        self.out_vars: dict[str, list[Variable]] = {k: [] for k in KINDS}
        self.in_buf: dict[str, np.ndarray] = {k: np.zeros(0, BUS_DTYPE[k]) for k in KINDS}
        self.out_buf: dict[str, np.ndarray] = {k: np.zeros(0, BUS_DTYPE[k]) for k in KINDS}
        self.sim_time = 0.0

    def bind(self, inputs: Mapping[str, list[Variable]], outputs: Mapping[str, list[Variable]],
             output_views: Mapping[str, np.ndarray]) -> None:
        """Fix the exchanged variables once: inputs get own buffers, outputs write into bus views.

        A variable's values (an array's elements, row-major) are consecutive in its kind's buffer;
        an input's kind is the kind of the bus its values come from (cosim.fmitypes)."""
        for k in KINDS:
            self.in_vars[k] = list(inputs.get(k, []))
            self.out_vars[k] = list(outputs.get(k, []))
            self.in_buf[k] = np.zeros(sum(v.size for v in self.in_vars[k]), BUS_DTYPE[k])
            self.out_buf[k] = output_views[k] if k in output_views else np.zeros(0, BUS_DTYPE[k])
        self._prepare_io()

    def _prepare_io(self) -> None:  # noqa: B027  (an optional hook, not an abstract method)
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

    def terminate(self) -> None:  # noqa: B027  (nothing to release by default)
        """Release the instance; must be safe to call in any state, twice."""

    def provenance(self) -> dict:
        return {"kind": type(self).__name__}

    def native_stepping(self) -> "NativeStepping | None":
        """C entry points for the compiled stepping loop, or None if this component cannot use it."""
        return None

    def native_me(self, step: float):
        """Model Exchange: C entry points and buffers for the compiled loop (cosim.me.NativeMe), or None."""
        return None

    def raise_status(self, status: int, function: str, detail: str = "", *,
                     step: tuple[float, float] | None = None) -> None:
        """Act on the status ``function`` returned: nothing for OK, a log line for Warning, else raise.

        Raises ``TerminationRequested`` when the status carries the FMU's request to end the run
        (FMI 2: ``fmi2DoStep`` Discard with ``fmi2Terminated``; ``step = (t, h)`` of that doStep gives
        the time of the request when the FMU does not report ``fmi2LastSuccessfulTime``),
        ``SimulationError`` otherwise.
        """
        if severity(status) > WARNING:
            raise self.fail(f"component {self.name!r}: {function}{detail} returned {status_name(status)} "
                            f"at t={self.sim_time:.6g} s")

    def termination(self, time: float) -> TerminationRequested:
        """The exception for this component's request to end the run at ``time`` (reason: its last log message)."""
        return TerminationRequested(self.name, time, self.last_log_message())

    def last_log_message(self) -> str:
        """The component's last log message ("" if none)."""
        return ""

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
                kind = "bool" if isinstance(start, bool) else "int" if isinstance(start, int) else \
                    "string" if isinstance(start, str) else "real"
                self.variables[var_name] = Variable(
                    name=var_name, value_reference=vr,
                    type={"real": "Real", "int": "Integer", "bool": "Boolean", "string": "String"}[kind],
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
            for var, value in zip(self.in_vars[k], self.in_buf[k], strict=True):
                self.values[var.name] = self.texts[int(value)] if k in ("string", "binary") else value.item()

    def read_outputs(self) -> None:
        if self._phase == "initialization" and self._initial is not None:
            self.values.update(self._initial(self._inputs(), self.state))
        for k in KINDS:
            buf = self.out_buf[k]
            for i, var in enumerate(self.out_vars[k]):
                value = self.values[var.name]
                buf[i] = self.texts.id(cast("str | bytes", value)) if k in ("string", "binary") else value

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

class FmuComponent(Component):
    """An FMU instance: what every FMI version and interface shares (see the module docstring)."""

    interface = "cs"    # "cs" | "me": which of the FMU's interfaces this adapter drives

    def __init__(self, name: str, info: FmuInfo, *, logging_on: bool | str = True) -> None:
        super().__init__()
        self.name = name
        self.info = info
        self.variables = info.variables
        self.fmi_major = 3 if info.fmi_version.startswith("3") else 2
        self.identifier = self._interface_description().modelIdentifier
        check_binary(info, self.identifier)
        self.logging_on = logging_on   # True (warnings and errors) | "all" | False
        self.messages: collections.deque[str] = collections.deque(maxlen=20)   # messages passed to the log
        self._recent: collections.deque[tuple[int, int, str]] = collections.deque(maxlen=4)   # (number, status, text)
        self._logger = logging.getLogger(f"cosim.fmu.{name}")
        self._unzip_dir: Path | None = None
        self._lib: FmiLibrary | None = None
        self._log: LogChannel | None = None
        self.instance: int | None = None
        self._terminated = False
        self._state = "loaded"
        self._failed = 0        # severity of a failing status: 3 Error (only freeing allowed), 4 Fatal (nothing)
        self._warned: set[str] = set()
        self._start_time = self._stop_time = 0.0
        self._saved_level: int | None = None

    @property
    def lib(self) -> FmiLibrary:
        """The loaded binary (after ``instantiate``)."""
        if self._lib is None:
            raise CosimError(f"component {self.name!r}: not instantiated")
        return self._lib

    @property
    def log_channel(self) -> LogChannel:
        if self._log is None:
            raise CosimError(f"component {self.name!r}: not instantiated")
        return self._log

    def _interface_description(self):
        md = self.info.model_description
        return md.coSimulation if self.interface == "cs" else md.modelExchange

    # -- FMI calls ------------------------------------------------------------------------------
    def call(self, function: str, *args, detail: str = "") -> int:
        """One FMI call outside the hot path on this instance; a non-OK status is acted on (raise_status)."""
        status = self.lib.function(function)(self.instance, *args)
        if status:
            self.raise_status(status, function, detail)
        return status

    def raise_status(self, status: int, function: str, detail: str = "", *,
                     step: tuple[float, float] | None = None) -> None:
        if function == "fmi2DoStep" and status == DISCARD:
            t0, t1 = (step[0], step[0] + step[1]) if step is not None else (self.sim_time, None)
            request = self._fmi2_termination(t0, t1)
            if request is not None:
                raise request
        self._on_status(status, function, detail)

    def _on_status(self, status: int, function: str, detail: str) -> None:
        """Warning: logged (once per function at WARNING); Discard, Error, Fatal: SimulationError."""
        level = severity(status)
        if level == OK:
            return
        where = f" at t={self.sim_time:.6g} s" if self._state == "stepping" else f" during {self._state}"
        if level == WARNING:
            first = function not in self._warned
            self._warned.add(function)
            self._logger.log(logging.WARNING if first else logging.DEBUG, "component %r: %s%s returned Warning%s%s%s",
                             self.name, function, detail, where, self._last_message(),
                             " (later Warnings of this call are logged at debug level)" if first else "")
            return
        if level >= 3:   # after Error only freeing is allowed, after Fatal nothing (FMI 2 §2.1.3, FMI 3 §2.3.1)
            self._failed = max(self._failed, level)
        raise self.fail(f"component {self.name!r}: {function}{detail} returned {status_name(status)}{where}"
                        f"{self._last_message()}")

    def _fmi2_termination(self, t0: float, t1: float | None) -> TerminationRequested | None:
        """After fmi2DoStep returned Discard: the FMU's request to end the run, if that is what it means."""
        flag, reached = c_int(0), c_double(math.nan)
        get_bool = self.lib.function("fmi2GetBooleanStatus")
        if get_bool is None or get_bool(self.instance, 3, byref(flag)) != OK or not flag.value:   # fmi2Terminated
            return None
        get_real = self.lib.function("fmi2GetRealStatus")
        end = t0 if t1 is None else t1
        if get_real is not None and get_real(self.instance, 2, byref(reached)) == OK:   # fmi2LastSuccessfulTime
            if math.isfinite(reached.value) and t0 <= reached.value <= (math.inf if t1 is None else t1):
                end = reached.value
        self.sim_time = end
        return self.termination(end)

    def last_log_message(self) -> str:
        return " ".join(self._log.last_message.split()) if self._log is not None else ""

    def _last_message(self) -> str:
        """': <the FMU's last message>' for error reports, with an error message it logged just before."""
        text = self.last_log_message()
        if not text:
            return ""
        n = self.log_channel.counts[0]
        before = [t for number, status, t in self._recent if status >= fmi.ERROR and n - 2 <= number < n and t != text]
        return ": " + "; ".join(before[-1:] + [text])

    # -- log messages ---------------------------------------------------------------------------
    def _on_message(self, status: int, category: str, text: str) -> None:
        text = " ".join(text.split())
        self.messages.append(text)
        self._recent.append((self.log_channel.counts[0], status, text))
        if self.logging_on is False:   # kept for error reports only
            return
        # errors are repeated in the SimulationError message, so by default they are not printed twice
        level = logging.INFO if status >= DISCARD else logging.WARNING if status == WARNING else logging.DEBUG
        self._logger.log(level, "[%s] %s: %s", self.name, category, text)

    def _set_log_categories(self, categories: list[str] | None) -> None:
        if not categories:
            return
        fn = self.lib.function(f"fmi{self.fmi_major}SetDebugLogging")
        if fn is None:
            return
        arr = (c_char_p * len(categories))(*[c.encode() for c in categories])
        status = fn(self.instance, True, len(categories), arr)
        if status:   # a logging nicety must not end the run
            self._logger.debug("[%s] SetDebugLogging(%s) returned %s", self.name, categories, status_name(status))

    # -- lifecycle ------------------------------------------------------------------------------
    def _load(self) -> None:
        """Extract the archive into a folder of our own and load the binary for this interface."""
        self._unzip_dir = owned_temp_dir(f"fmu-{self.name}")
        extract_fmu(self.info.path, self._unzip_dir)
        entry = binary_entry(self.info, self.identifier)
        self._lib = FmiLibrary(self._unzip_dir / entry, self.fmi_major, fmu_name=self.info.path.name, entry=entry,
                               platforms=platforms_in(self.info.path), owner=self.name)
        self.lib.require(self.interface)

    def instantiate(self, start_time: float, stop_time: float) -> None:
        self._load()
        self._start_time, self._stop_time = start_time, stop_time
        self.sim_time = start_time
        debug = log.isEnabledFor(logging.DEBUG)   # --debug
        declared = [c.name for c in self.info.model_description.logCategories]
        logging_on, categories, threshold = fmi.log_plan(self.logging_on, declared, debug)
        if self.logging_on == "all":   # the user asked for this FMU's every message: show them (until terminate)
            self._saved_level = self._logger.level
            self._logger.setLevel(logging.DEBUG)
        self._log = LogChannel(self._on_message, threshold)
        function, args = self._instantiate_args(logging_on)
        inst = self.lib.function(function)(*args)
        if not inst:
            raise self.fail(f"component {self.name!r}: {function} failed (returned NULL){self._last_message()}")
        self.instance = inst
        self._state = "instantiated"
        self._set_log_categories(categories)
        if self.fmi_major == 2:
            self.call("fmi2SetupExperiment", 0, 0.0, start_time, 1, stop_time)
        self._after_instantiate()

    def _instantiate_args(self, logging_on: bool) -> tuple[str, tuple]:
        name, token = self.name.encode(), self.info.token.encode()
        assert self._unzip_dir is not None
        resources = self._unzip_dir / "resources"
        if self.fmi_major == 2:
            kind = 1 if self.interface == "cs" else 0   # fmi2CoSimulation / fmi2ModelExchange
            return "fmi2Instantiate", (name, kind, token, resources.as_uri().encode(),
                                       byref(self.log_channel.fmi2_callbacks), False, logging_on)
        path = (str(resources) + os.sep).encode()
        if self.interface == "cs":
            return "fmi3InstantiateCoSimulation", (name, token, path, False, logging_on, False, False, None, 0,
                                                   self.log_channel.address, self.log_channel.fmi3_logger, None)
        return "fmi3InstantiateModelExchange", (name, token, path, False, logging_on, self.log_channel.address,
                                                self.log_channel.fmi3_logger)

    def _after_instantiate(self) -> None:
        """Hook: per-interface set-up once the instance exists."""

    # -- start values ---------------------------------------------------------------------------
    def set_start_values(self, values: Mapping[str, object]) -> None:
        """Parameters and start values (arrays: flat row-major or nested sequences of the right shape).

        FMI 3 structural parameters are set first, in Configuration Mode, so that the arrays they
        size have those sizes before anything else is set."""
        structural: dict[str, Any] = {}
        other: dict[str, Any] = {}
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None:
                raise CosimError(f"component {self.name!r} has no variable {name!r}")
            (structural if var.causality == "structuralParameter" and self.fmi_major == 3 else other)[name] = value
        if structural:
            self.call("fmi3EnterConfigurationMode")
            self._set_values(structural)
            self.call("fmi3ExitConfigurationMode")
        self._set_values(other)

    def _set_values(self, values: Mapping[str, object]) -> None:
        groups: dict[str, list[tuple[Variable, list]]] = {}
        for name, value in values.items():
            var = self.variables[name]
            fmi_type = fmi.transfer_type(self.fmi_major, var.type)
            if fmi_type is None:
                raise CosimError(f"{self.name}.{name}: type {var.type} is not supported for start values")
            flat, problem = start_values(var, value, self.fmi_major)
            if problem:
                raise CosimError(f"{self.name}.{name} = {value!r}: {problem}")
            groups.setdefault(fmi_type, []).append((var, flat))
        for fmi_type in fmi.TRANSFER_ORDER[self.fmi_major]:   # a fixed order: Real/Float64 before Integer ...
            items = groups.get(fmi_type)
            if items:
                self._set_typed(fmi_type, items)

    def _set_typed(self, fmi_type: str, items: list[tuple[Variable, list]]) -> None:
        variables = [v for v, _ in items]
        flat = [x for _, xs in items for x in xs]
        n = len(flat)
        if not n:
            return
        detail = f" ({', '.join(v.name for v in variables)})"
        fn, vrs = f"fmi{self.fmi_major}Set{fmi_type}", transfer.vr_array(variables)
        if fmi_type == "Binary":
            data = [bytes(x) for x in flat]
            keep = [ctypes.create_string_buffer(d, max(1, len(d))) for d in data]
            sizes, s_guard = transfer.values_buffer(3, c_size_t, n)
            ptrs, p_guard = transfer.values_buffer(3, c_void_p, n)
            for j, (d, b) in enumerate(zip(data, keep, strict=True)):
                sizes[j], ptrs[j] = len(d), ctypes.addressof(b)
            self.call(fn, vrs, len(variables), sizes, ctypes.cast(ptrs, POINTER(POINTER(c_uint8))), n, detail=detail)
            return
        ctype = fmi.TYPES[self.fmi_major][fmi_type]
        values_c, guard = transfer.values_buffer(self.fmi_major, ctype, n)
        keep_c: list[Any] = [_to_c(fmi_type, x) for x in flat]   # (String: the bytes must live through the call)
        for j, x in enumerate(keep_c):
            values_c[j] = x
        self.call(fn, vrs, len(variables), values_c, *((n,) if self.fmi_major == 3 else ()), detail=detail)

    def enter_initialization(self) -> None:
        if self.fmi_major == 2:
            self.call("fmi2EnterInitializationMode")
        else:
            self.call("fmi3EnterInitializationMode", False, 0.0, self._start_time, True, self._stop_time)
        self._state = "initialization"
        self._check_sizes()

    def _check_sizes(self) -> None:
        """Ask the binary the sizes of its arrays (their structural parameters) before any array is moved."""
        holders = size_holders(self.info) if self.fmi_major == 3 else {}
        if not holders:
            return
        names = list(holders)
        for name, actual in zip(names, self.get_values(names), strict=True):
            vr = self.variables[name].value_reference
            expected = {self.variables[a].shape[d] for a in holders[name]
                        for d, (_, ref) in enumerate(self.variables[a].dimensions) if ref == vr}
            if expected != {actual}:
                raise CosimError(
                    f"component {self.name!r}: cosim sized {', '.join(holders[name])} for {name} = "
                    f"{', '.join(map(str, sorted(expected)))}, but the binary reports {name} = {actual!r}: the "
                    "sizes its model description declares do not fit this binary (choose a size it supports, or "
                    "re-export the FMU); refused before the first step")

    def exit_initialization(self) -> None:
        self.call(f"fmi{self.fmi_major}ExitInitializationMode")
        self._state = "stepping"

    # -- transfer -------------------------------------------------------------------------------
    def _prepare_io(self) -> None:
        """Prebuilt calls per FMI type (cosim.transfer): (function, args, name, detail, before, after)."""
        texts = lambda: self.texts  # noqa: E731  (the master may give the run its own table after binding)
        self._writes, self._write_kinds = transfer.io_calls(self, self.in_vars, self.in_buf, "Set", texts)
        self._reads, _ = transfer.io_calls(self, self.out_vars, self.out_buf, "Get", texts)

    def write_inputs(self) -> None:
        for fn, args, name, detail, before, _ in self._writes:
            if before is not None:
                before()
            status = fn(*args)
            if status:
                self.raise_status(status, name, detail)

    def write_calls(self, calls: list) -> None:
        """Make some of the prebuilt input calls (Model Exchange: only the real ones in continuous time)."""
        for fn, args, name, detail, before, _ in calls:
            if before is not None:
                before()
            status = fn(*args)
            if status:
                self.raise_status(status, name, detail)

    def read_outputs(self) -> None:
        for fn, args, name, detail, _, after in self._reads:
            status = fn(*args)
            if status:
                self.raise_status(status, name, detail)
            if after is not None:
                after()

    def get_values(self, names: Iterable[str]) -> list[object]:
        """Current values by the FMU's own names; arrays as tuples (row-major), Binary as bytes."""
        names = list(names)
        out: list[object] = [None] * len(names)
        groups: dict[str | None, list[int]] = {}
        for i, n in enumerate(names):
            groups.setdefault(fmi.transfer_type(self.fmi_major, self.variables[n].type), []).append(i)
        for fmi_type, idx in groups.items():
            variables = [self.variables[names[i]] for i in idx]
            if fmi_type is None:
                raise CosimError(f"{self.name}.{variables[0].name}: type {variables[0].type} cannot be read")
            for i, v in zip(idx, self._get_typed(fmi_type, variables), strict=True):
                out[i] = v
        return out

    def _get_typed(self, fmi_type: str, variables: list[Variable]) -> list[object]:
        n = sum(v.size for v in variables)
        flat: list = []
        if n:
            fn, vrs, detail = f"fmi{self.fmi_major}Get{fmi_type}", transfer.vr_array(variables), \
                f" ({', '.join(v.name for v in variables)})"
            if fmi_type == "Binary":
                sizes, s_guard = transfer.values_buffer(3, c_size_t, n)
                ptrs, p_guard = transfer.values_buffer(3, c_void_p, n)
                self.call(fn, vrs, len(variables), sizes, ctypes.cast(ptrs, POINTER(POINTER(c_uint8))), n,
                          detail=detail)
                self._guard_check((s_guard, p_guard), fn, detail, n)
                flat = [ctypes.string_at(ptrs[j], sizes[j]) if ptrs[j] else b"" for j in range(n)]
            else:
                buf, guard = transfer.values_buffer(self.fmi_major, fmi.TYPES[self.fmi_major][fmi_type], n)
                self.call(fn, vrs, len(variables), buf, *((n,) if self.fmi_major == 3 else ()), detail=detail)
                self._guard_check((guard,), fn, detail, n)
                flat = [b.decode("utf-8", errors="replace") if b else "" for b in buf[:n]] if fmi_type == "String" \
                    else [bool(x) for x in buf[:n]] if fmi_type == "Boolean" else list(buf[:n])
        out, pos = [], 0
        for v in variables:
            values = flat[pos:pos + v.size]
            pos += v.size
            out.append(tuple(values) if v.is_array else values[0])
        return out

    def _guard_check(self, guards: tuple, function: str, detail: str, n: int) -> None:
        if any(g is not None and not g.intact() for g in guards):
            raise self.fail(transfer.overrun_message(self.name, function, detail, n))

    # -- the end --------------------------------------------------------------------------------
    def terminate(self) -> None:
        if self._terminated:
            return
        self._terminated = True
        p = f"fmi{self.fmi_major}"
        try:
            if self._lib is not None and self._failed < 4:   # after Fatal nothing may be called, not even free
                if self.instance is not None:
                    for function in ([p + "Terminate"] if self._state == "stepping" and not self._failed else []) \
                            + [p + "FreeInstance"]:
                        try:   # terminating a failed FMU may fail again; free it anyway
                            self.lib.function(function)(self.instance)
                        except Exception:
                            pass
                self._lib.close()
        finally:
            self.instance = None
            if self._log is not None:
                self._log.close(instance_freed=self._failed < 4)
            if self._saved_level is not None:
                self._logger.setLevel(self._saved_level)
            if self._unzip_dir is not None:
                shutil.rmtree(self._unzip_dir, ignore_errors=True)

    def provenance(self) -> dict:
        md = self.info.model_description
        return {
            "fmu": str(self.info.path),
            "model_name": md.modelName,
            "fmi_version": md.fmiVersion,
            "guid" if self.fmi_major == 2 else "instantiation_token": md.guid,
            "generation_tool": md.generationTool,
        }

    @property
    def fmu(self) -> "FmuCalls":
        """The instance's less common FMI calls by fmpy's method names (FMU state, reset, status)."""
        return FmuCalls(self)


class FmuCalls:
    """FMI calls the stepping adapter does not make itself, named as fmpy's FMU objects name them.

    For tools written against fmpy's ``FMU2Slave`` / ``FMU3Slave`` (cosim.fmubuild.FmuRunner, tests):
    FMU-state snapshots, reset, terminate and the FMI 2 status queries. Every call goes through the
    component's choke point (``FmuComponent.call``): a failing status raises ``SimulationError``.
    """

    def __init__(self, comp: FmuComponent) -> None:
        self.comp = comp
        self.p = f"fmi{comp.fmi_major}"

    def reset(self) -> None:
        self.comp.call(self.p + "Reset")
        self.comp._state = "instantiated"

    def terminate(self) -> None:
        self.comp.call(self.p + "Terminate")
        self.comp._state = "terminated"

    def getRealStatus(self, kind: int) -> float:
        value = c_double()
        self.comp.call("fmi2GetRealStatus", kind, byref(value))
        return value.value

    def getBooleanStatus(self, kind: int) -> bool:
        value = c_int()
        self.comp.call("fmi2GetBooleanStatus", kind, byref(value))
        return bool(value.value)

    # FMI 2 names / FMI 3 names of the same calls
    def getFMUstate(self) -> c_void_p:
        state = c_void_p()
        self.comp.call(self.p + ("GetFMUstate" if self.p == "fmi2" else "GetFMUState"), byref(state))
        return state

    def setFMUstate(self, state: c_void_p) -> None:
        self.comp.call(self.p + ("SetFMUstate" if self.p == "fmi2" else "SetFMUState"), state)

    def freeFMUstate(self, state: c_void_p) -> None:
        self.comp.call(self.p + ("FreeFMUstate" if self.p == "fmi2" else "FreeFMUState"), byref(state))

    def serializeFMUstate(self, state: c_void_p) -> bytes:
        size = c_size_t()
        v2 = self.p == "fmi2"
        self.comp.call(self.p + ("SerializedFMUstateSize" if v2 else "SerializedFMUStateSize"), state, byref(size))
        buf = ((c_char if v2 else c_uint8) * size.value)()
        self.comp.call(self.p + ("SerializeFMUstate" if v2 else "SerializeFMUState"), state, buf, size.value)
        return bytes(buf)

    def deSerializeFMUstate(self, blob: bytes) -> c_void_p:
        v2 = self.p == "fmi2"
        buf = ((c_char if v2 else c_uint8) * len(blob)).from_buffer_copy(blob)
        state = c_void_p()
        self.comp.call(self.p + ("DeSerializeFMUstate" if v2 else "DeserializeFMUState"), buf, len(blob),
                       byref(state))
        return state

    getFMUState, setFMUState, freeFMUState = getFMUstate, setFMUstate, freeFMUstate
    serializeFMUState, deserializeFMUState = serializeFMUstate, deSerializeFMUstate


def _to_c(fmi_type: str, value: Any) -> object:
    if fmi_type in ("Real", "Float64", "Float32"):
        return float(value)
    if fmi_type == "Boolean":
        return bool(value)
    if fmi_type == "String":
        return str(value).encode()
    return int(value)


def start_values(var: Variable, value: Any, fmi_major: int = 3) -> tuple[list, str | None]:
    """A start value as the flat list of its values (arrays row-major), or the reason it does not fit.

    Arrays take a sequence of the variable's shape (nested for 2-D, as TOML writes it) or a flat one
    of its size; Binary values are hex strings (``"0x00ff"``) or bytes."""
    if var.is_array:
        if not isinstance(value, (list, tuple, np.ndarray)):
            return [], f"{var.name} is an array of shape {list(var.shape)}: give an array of values (TOML [...], " \
                       "nested for 2-D)"
        try:
            arr = np.array(value, dtype=object)
        except ValueError:
            arr = None
        if arr is None or (arr.shape != var.shape and arr.ndim != 1) or arr.size != var.size:
            shape = "x".join(map(str, arr.shape)) if arr is not None else "ragged"
            return [], f"{var.name} has shape {'x'.join(map(str, var.shape)) or '0'} ({var.size} values), the " \
                       f"value given has {shape}"
        flat = arr.ravel().tolist()
    else:
        flat = [value]
    for x in flat:
        problem = value_problem(var.type, x, var.items, fmi_major)
        if problem:
            return [], f"{x!r} {problem}" if var.is_array else problem
    if var.kind == "binary":
        flat = [parse_binary(x) for x in flat]
    return flat, None


class CoSimComponent(FmuComponent):
    """A co-simulation FMU: it steps itself; ``do_step`` is the only per-version difference."""

    interface = "cs"

    def native_stepping(self) -> "NativeStepping | None":
        # under --debug every call is traced: the Python loop makes them all visible
        if self.instance is None or self._lib is None or fmi.log.isEnabledFor(logging.DEBUG):
            return None
        names = (("fmi2SetReal", "fmi2GetReal", "fmi2DoStep") if self.fmi_major == 2
                 else ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep"))
        return NativeStepping(self.fmi_major, int(self.instance), *[self._lib.address(n) for n in names])

    def provenance(self) -> dict:
        entry = super().provenance()
        entry["capabilities"] = {
            k: getattr(self.info.model_description.coSimulation, k, None)
            for k in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate",
                      "canSerializeFMUstate", "canInterpolateInputs")
        }
        return entry


class Fmi2Component(CoSimComponent):
    """FMI 2.0 co-simulation."""

    def _after_instantiate(self) -> None:
        self._do_step_fn = self.lib.function("fmi2DoStep")

    def do_step(self, t: float, h: float) -> None:
        status = self._do_step_fn(self.instance, t, h, 1)
        if status:
            self._step_status(status, t, h)
        self.sim_time = t + h

    def _step_status(self, status: int, t: float, h: float) -> None:
        if status == DISCARD:
            request = self._fmi2_termination(t, t + h)
            if request is not None:
                raise request
        self._on_status(status, "fmi2DoStep", f"(t={t:.6g}, h={h:.6g})")


class Fmi3Component(CoSimComponent):
    """FMI 3.0 co-simulation (no event mode, no early return)."""

    def _after_instantiate(self) -> None:
        self._do_step_fn = self.lib.function("fmi3DoStep")
        self._event_needed, self._terminate_flag, self._early_return = c_bool(False), c_bool(False), c_bool(False)
        self._last_time = c_double(0.0)
        self._step_refs = (byref(self._event_needed), byref(self._terminate_flag), byref(self._early_return),
                           byref(self._last_time))

    def do_step(self, t: float, h: float) -> None:
        a, b, c, d = self._step_refs
        status = self._do_step_fn(self.instance, t, h, True, a, b, c, d)
        if status or self._terminate_flag.value:
            self._step_status(status, t, h)
        self.sim_time = t + h

    def _step_status(self, status: int, t: float, h: float) -> None:
        if self._terminate_flag.value and severity(status) <= DISCARD:   # terminateSimulation: outputs valid at t+h
            self.sim_time = t + h
            raise self.termination(t + h)
        self._on_status(status, "fmi3DoStep", f"(t={t:.6g}, h={h:.6g})")


def fmu_component(name: str, info: FmuInfo, *, logging_on: bool | str = True) -> FmuComponent:
    """The co-simulation adapter for this FMU's FMI version."""
    cls = Fmi3Component if info.fmi_version.startswith("3") else Fmi2Component
    return cls(name, info, logging_on=logging_on)


def is_finite(x: float) -> bool:
    return math.isfinite(x)
