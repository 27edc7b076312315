"""Model Exchange FMUs (FMI 2 and 3) as co-simulation components: the master integrates them.

Between two communication points the inputs are held constant and the FMU's continuous states
are integrated with either

* ``solver = "rk4"``: classical Runge-Kutta, fixed substep ``solver_step`` (default: the
  component's communication step / 10, i.e. ten substeps per step); deterministic and cheap;
* ``solver = "cvode"``: fmpy's CVODE (BDF, Newton with dense Jacobian), adaptive with relative
  tolerance ``tolerance``, for stiff plants.

Events are handled the way the FMI ME state machine asks (FMI 2 §3.1, FMI 3 §3.1):

* **time events**: the integration stops exactly at ``nextEventTime``;
* **state events**: a change of domain of an event indicator (``z > 0`` vs ``z <= 0``) within a
  substep is located by bisection of RK4 sub-steps from the substep's start (``rk4``), or by
  CVODE's own root finding (``cvode``), to the right of the crossing;
* **step events**: ``completedIntegratorStep`` after every accepted (sub)step may ask for event
  mode.

System-file keys of a component (all optional; their table is ``cosim.schema.COMPONENT``)::

    interface = "me"        # "cs" | "me"; default: co-simulation if the FMU has it, else Model Exchange
    solver = "rk4"          # "rk4" (default) | "cvode"
    solver_step = 1e-4      # rk4 substep [s]; default: the component's communication step / 10
    tolerance = 1e-6        # cvode relative tolerance (absolute: tolerance x state nominal); default 1e-6

At an event the FMU enters event mode, ``newDiscreteStates`` / ``updateDiscreteStates`` is
iterated until no more discrete-state updates are needed, and continuous-time mode resumes with
the (possibly re-initialised) states. A change of a discrete (integer or boolean) input at a
communication point is also an event. The hot path (RK4 stages, indicator checks) calls the raw
ctypes functions on buffers allocated once, as the co-simulation adapters do.
"""

from __future__ import annotations

import ctypes
import logging
import math
from ctypes import POINTER, byref, c_bool, c_double, c_int, c_size_t, c_void_p
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import fmi
from .components import DISCRETE_KINDS, FmuComponent, fmu_component
from .errors import CosimError, TerminationRequested
from .fmi import WARNING, Fmi2EventInfo
from .fmu import FmuInfo
from .schema import INTERFACES, SOLVERS  # noqa: F401  (the system-file choices live in one table)

#: rk4's default number of substeps per communication step.
DEFAULT_SUBSTEPS = 10
DEFAULT_TOLERANCE = 1e-6
#: at most this many ``newDiscreteStates`` rounds at one event instant.
MAX_EVENT_ITERATIONS = 100
#: at most this many events at one instant (an event chattering in place would never advance).
MAX_EVENTS_PER_INSTANT = 100

@dataclass(frozen=True)
class AdapterOptions:
    """How an FMU is wrapped: which interface, and for Model Exchange, which integrator."""

    interface: str | None = None      # "cs" | "me"; None: co-simulation if the FMU has it, else ME
    solver: str = "rk4"
    solver_step: float | None = None  # rk4 substep [s]; None: communication step / DEFAULT_SUBSTEPS
    tolerance: float = DEFAULT_TOLERANCE
    logging: bool = True   # the spec's True | False | "all" passes through ``of`` (the adapters' categories)

    @classmethod
    def of(cls, spec: Any) -> "AdapterOptions":
        """The options of a ComponentSpec (or anything with the same attributes)."""
        return cls(interface=getattr(spec, "interface", None), solver=getattr(spec, "solver", None) or "rk4",
                   solver_step=getattr(spec, "solver_step", None),
                   tolerance=getattr(spec, "tolerance", None) or DEFAULT_TOLERANCE,
                   logging=getattr(spec, "logging", True))


def chosen_interface(info: FmuInfo, interface: str | None) -> str:
    md = info.model_description
    if interface is None:
        return "cs" if md.coSimulation is not None else "me"
    return interface


def check_options(name: str, spec: Any, info: FmuInfo) -> list[str]:
    """Problems with a component's interface / solver keys against its FMU (for ``validate``)."""
    md = info.model_description
    problems = []
    interface = getattr(spec, "interface", None)
    if interface == "cs" and md.coSimulation is None:
        problems.append(f"components.{name}.interface = \"cs\": {info.path.name} has no co-simulation interface "
                        "(it is Model Exchange only; remove the key or use interface = \"me\")")
    if interface == "me" and md.modelExchange is None:
        problems.append(f"components.{name}.interface = \"me\": {info.path.name} has no Model Exchange interface "
                        "(remove the key to run it as co-simulation)")
    if chosen_interface(info, interface) == "cs":
        given = [k for k in ("solver", "solver_step", "tolerance") if getattr(spec, k, None) is not None]
        if given:
            problems.append(f"components.{name}: {', '.join(given)} {'applies' if len(given) == 1 else 'apply'} "
                            "only to Model Exchange FMUs; "
                            f"{info.path.name} runs as co-simulation (its own solver); remove the key(s) "
                            "or set interface = \"me\"")
    return problems


def fmu_adapter(name: str, info: FmuInfo, options: AdapterOptions | None = None) -> FmuComponent:
    """The in-process adapter for this FMU: co-simulation (FMI 2/3) or Model Exchange under a solver."""
    options = options or AdapterOptions()
    if chosen_interface(info, options.interface) == "cs":
        return fmu_component(name, info, logging_on=options.logging)
    return ModelExchangeComponent(name, info, options)


@dataclass(frozen=True)
class NativeMe:
    """What the compiled loop needs to run a Model Exchange adapter's rk4 steps in C (``native_me``).

    Function addresses, sizes, the substep, and the addresses of the adapter's own buffers: the C loop
    (cosim/kernel/me_step.h, the same operations as ``do_step``) integrates in them, so wherever it
    stops (an event, a status to act on: NATIVE_STOPS) Python's ``resume_step`` goes on from there.
    """

    fmi_major: int
    instance: int
    set_real: int                   # fmi2SetReal / fmi3SetFloat64 (inputs)
    get_real: int                   # fmi2GetReal / fmi3GetFloat64 (outputs)
    get_integer: int                # fmi2GetInteger / fmi3GetInt32
    get_boolean: int                # fmi2GetBoolean / fmi3GetBoolean
    set_time: int
    set_states: int                 # SetContinuousStates
    get_derivatives: int            # fmi2GetDerivatives / fmi3GetContinuousStateDerivatives
    get_event_indicators: int
    completed_integrator_step: int
    n_states: int
    n_indicators: int
    needs_completed: bool           # call CompletedIntegratorStep after every substep
    substep: float                  # [s]
    diverged: float                 # a state of this magnitude (or NaN) has diverged (DIVERGED)
    states: int                     # x (n_states doubles)
    substep_start: int              # xa: x at the start of the current substep
    stage: int                      # xs: the RK4 stage state
    derivatives: int                # K: k1..k4, 4 rows of n_states doubles
    indicators: int                 # z (n_indicators doubles)
    domains: int                    # zpos: z > 0 since the last event or input (n_indicators bytes)
    enter_flag: int                 # CompletedIntegratorStep's enterEventMode (fmi2Boolean int / bool)
    terminate_flag: int             # and its terminateSimulation


#: where the compiled loop stops inside a Model Exchange step (numbered from 1 in this order in
#: cosim/kernel/me_step.h): a bad status of GetEventIndicators after the inputs were set; a time
#: event due; an indicator that changed domain in a substep; CompletedIntegratorStep asking for
#: event mode or termination or returning a bad status; a bad status in an RK4 stage's derivative
#: evaluation, in putting the FMU at a substep's end, of SetTime (no states) or of GetEventIndicators
#: after a substep; a diverged state.
NATIVE_STOPS = ("inputs", "time", "crossed", "completed", "derivatives", "put", "set_time", "indicators",
                "diverged")


class _NoInput:
    """fmpy's CVodeSolver re-applies inputs in its root function; ours are held constant."""

    @staticmethod
    def apply(t: float) -> None:
        return None


#: a continuous state beyond this magnitude has diverged (no physical state gets near it, and its
#: square would overflow the master's finiteness check).
DIVERGED = 1e150


class ModelExchangeComponent(FmuComponent):
    """A Model Exchange FMU (FMI 2 or 3) integrated by the master between communication points.

    The FMI versions differ only in a few calls, bound once in ``_after_instantiate``
    (discrete-state update, state counts, the boolean type of the step flags).
    """

    interface = "me"

    def __init__(self, name: str, info: FmuInfo, options: AdapterOptions | None = None) -> None:
        options = options or AdapterOptions()
        super().__init__(name, info, logging_on=options.logging)
        if options.solver not in SOLVERS:
            raise CosimError(f"component {self.name!r}: solver {options.solver!r} is not known (use rk4 or cvode)")
        self.options = options
        self.solver = options.solver
        self._dt: float = options.solver_step or 0.0   # 0: communication step / DEFAULT_SUBSTEPS, set at the first step
        self._next_event = math.inf
        self._cvode: Any = None
        self._cb_error: tuple[int, str] | None = None
        self._cvode_needs_reset = False
        self._mode = "initialization"
        self._pending_termination: TerminationRequested | None = None
        self.n_events = {"time": 0, "state": 0, "step": 0, "input": 0}
        self.n_substeps = 0

    # -- set-up ---------------------------------------------------------------------------------
    def _after_instantiate(self) -> None:
        p = self._prefix = f"fmi{self.fmi_major}"
        f = self.lib.function
        self._set_time, self._set_x, self._get_x = f(p + "SetTime"), f(p + "SetContinuousStates"), \
            f(p + "GetContinuousStates")
        self._get_dx = f(p + ("GetDerivatives" if self.fmi_major == 2 else "GetContinuousStateDerivatives"))
        self._get_z, self._get_nominals = f(p + "GetEventIndicators"), f(p + "GetNominalsOfContinuousStates")
        self._enter_event, self._enter_ct = f(p + "EnterEventMode"), f(p + "EnterContinuousTimeMode")
        self._completed = f(p + "CompletedIntegratorStep")
        flag = getattr(self.info.model_description.modelExchange, "needsCompletedIntegratorStep", True)
        self._needs_completed = flag in (True, "true", "1")
        boolean = c_int if self.fmi_major == 2 else c_bool
        self._enter_flag, self._term_flag = boolean(0), boolean(0)
        self._completed_refs = (byref(self._enter_flag), byref(self._term_flag))
        md = self.info.model_description
        if self.fmi_major == 2:
            self._event_info = Fmi2EventInfo()
            self._event_info_ref = byref(self._event_info)
            self._new_discrete = f("fmi2NewDiscreteStates")
            self._update_discrete = self._update_discrete2
            counts = [md.numberOfContinuousStates, md.numberOfEventIndicators]
        else:
            self._flags = [c_bool(False) for _ in range(5)]
            self._next_time = c_double(0.0)
            self._update_refs = tuple(byref(b) for b in self._flags) + (byref(self._next_time),)
            self._update = f("fmi3UpdateDiscreteStates")
            self._update_discrete = self._update_discrete3
            counts = [self._fmu_count(what, declared) for what, declared in
                      (("ContinuousStates", md.numberOfContinuousStates),
                       ("EventIndicators", md.numberOfEventIndicators))]
        self._allocate(*counts)

    def _fmu_count(self, what: str, declared: int) -> int:
        """FMI 3: the FMU's own count (arrays may be sized by parameters); the declared one if it refuses."""
        fn = self.lib.function(f"fmi3GetNumberOf{what}")
        n = c_size_t(0)
        return n.value if fn is not None and fn(self.instance, byref(n)) <= 1 else declared

    def _allocate(self, nx: int, nz: int) -> None:
        self.nx, self.nz = nx, nz
        arr = lambda n: np.zeros(max(1, n), np.float64)  # noqa: E731  (never a zero-length pointer)
        self.x, self.xa, self.xs, self.xhi = arr(nx), arr(nx), arr(nx), arr(nx)
        self.K = np.zeros((4, max(1, nx)), np.float64)          # RK4 stage derivatives k1..k4 as rows
        self.k1, self.k2, self.k3, self.k4 = self.K
        self._weights = np.zeros(4, np.float64)
        self._weights_dt: float | None = None
        self._wcol = self._weights.reshape(4, 1)                 # (a view: broadcasts over the rows of K)
        self._KW = np.zeros((4, max(1, nx)), np.float64)         # the weighted stage derivatives
        self.z, self.zpos, self.ztmp = arr(nz), np.zeros(max(1, nz), np.bool_), np.zeros(max(1, nz), np.bool_)
        if nx == 0:
            self.x, self.xa, self.xs, self.xhi = (a[:0] for a in (self.x, self.xa, self.xs, self.xhi))
            self.K, self._KW = self.K[:, :0], self._KW[:, :0]
        if nz == 0:
            self.z, self.zpos, self.ztmp = self.z[:0], self.zpos[:0], self.ztmp[:0]
        ptr = lambda a: a.ctypes.data_as(POINTER(c_double))  # noqa: E731
        self._px, self._pxa, self._pxs, self._pxhi = ptr(self.x), ptr(self.xa), ptr(self.xs), ptr(self.xhi)
        self._pk = [ptr(k) for k in (self.k1, self.k2, self.k3, self.k4)]
        self._pz = ptr(self.z)

    def _prepare_io(self) -> None:
        super()._prepare_io()
        self._real_writes = [w for w, kind in zip(self._writes, self._write_kinds, strict=True) if kind == "real"]

    # -- checks ---------------------------------------------------------------------------------
    def _status(self, status: int, function: str, detail: str = "") -> None:
        if status:
            self._on_status(status, self._prefix + function, detail)

    # -- initialization -------------------------------------------------------------------------
    def exit_initialization(self) -> None:
        """FMI 2 and 3 ME: after exiting initialization the FMU is in event mode."""
        self.call(self._prefix + "ExitInitializationMode")
        self._event_iteration(self.sim_time)   # (a terminate request here is an error: still initializing)
        self._status(self._enter_ct(self.instance), "EnterContinuousTimeMode")
        self._mode = "continuous"
        self._state = "stepping"
        self._refresh_states()
        self._last_discrete_in = {k: self.in_buf[k].copy() for k in DISCRETE_KINDS}
        self._last_real_in = self.in_buf["real"].copy()

    def _refresh_states(self) -> None:
        if self.nx:
            self._status(self._get_x(self.instance, self._px, self.nx), "GetContinuousStates")
        if self.nz:
            self._status(self._get_z(self.instance, self._pz, self.nz), "GetEventIndicators")
            np.greater(self.z, 0.0, out=self.zpos)

    # -- events ---------------------------------------------------------------------------------
    def _update_discrete2(self) -> tuple[bool, bool, bool, bool, float]:
        ei = self._event_info
        self._status(self._new_discrete(self.instance, self._event_info_ref), "NewDiscreteStates")
        return (bool(ei.newDiscreteStatesNeeded), bool(ei.terminateSimulation),
                bool(ei.valuesOfContinuousStatesChanged), bool(ei.nextEventTimeDefined), float(ei.nextEventTime))

    def _update_discrete3(self) -> tuple[bool, bool, bool, bool, float]:
        # fmi3UpdateDiscreteStates(instance, discreteStatesNeedUpdate, terminateSimulation,
        #   nominalsOfContinuousStatesChanged, valuesOfContinuousStatesChanged, nextEventTimeDefined, nextEventTime)
        self._status(self._update(self.instance, *self._update_refs), "UpdateDiscreteStates")
        need, term, _nominals, values, defined = (b.value for b in self._flags)
        return need, term, values, defined, self._next_time.value

    def _terminate_request(self, t: float) -> Exception:
        if self._state != "stepping":
            return self.fail(f"component {self.name!r} asked to terminate the simulation during {self._state}"
                             f"{self._last_message()}")
        self.sim_time = t
        return self.termination(t)

    def _event_iteration(self, t: float) -> bool:
        """Iterate the discrete-state update at t; True if the continuous states were changed."""
        changed = False
        for _ in range(MAX_EVENT_ITERATIONS):
            need_more, terminate, values_changed, next_defined, next_time = self._update_discrete()
            if terminate:
                raise self._terminate_request(t)
            changed = changed or values_changed
            self._next_event = next_time if next_defined else math.inf
            if not need_more:
                return changed
        raise self.fail(f"component {self.name!r}: the event iteration at t={t:.6g} s did not converge in "
                        f"{MAX_EVENT_ITERATIONS} rounds of {self._prefix}"
                        f"{'NewDiscreteStates' if self.fmi_major == 2 else 'UpdateDiscreteStates'}")

    def _handle_event(self, t: float, kind: str) -> None:
        """The FMU is at time t with its states set: event mode, iteration, back to continuous time."""
        inst = self.instance
        self.n_events[kind] += 1
        self._status(self._enter_event(inst), "EnterEventMode")
        self._event_iteration(t)
        self._status(self._enter_ct(inst), "EnterContinuousTimeMode")
        self._refresh_states()
        self._cvode_needs_reset = True

    # -- inputs ---------------------------------------------------------------------------------
    def write_inputs(self) -> None:
        if self._mode != "continuous":
            super().write_inputs()   # initialization mode: everything may be set
            return
        discrete_changed = any(len(self.in_buf[k]) and not np.array_equal(self.in_buf[k], self._last_discrete_in[k])
                               for k in DISCRETE_KINDS)
        if discrete_changed:
            if not self._discrete_input_event():
                return
        else:
            self.write_calls(self._real_writes)
        if self.solver == "cvode" and len(self._last_real_in) and \
                not np.array_equal(self.in_buf["real"], self._last_real_in):
            self._last_real_in[:] = self.in_buf["real"]
            self._cvode_needs_reset = True   # the right-hand side jumped: restart the multistep history
        if self.nz and (discrete_changed or len(self._last_real_in)):
            # an input may move an event indicator across zero: that is not a crossing in time
            self._status(self._get_z(self.instance, self._pz, self.nz), "GetEventIndicators")
            np.greater(self.z, 0.0, out=self.zpos)

    def _discrete_input_event(self) -> bool:
        """Discrete inputs may only change in event mode: a change at a communication point is an event.

        False if the FMU asked to end the run there (``do_step`` then raises the request).
        """
        self.n_events["input"] += 1
        self._status(self._enter_event(self.instance), "EnterEventMode")
        super().write_inputs()
        try:
            self._event_iteration(self.sim_time)
        except TerminationRequested as request:
            self._pending_termination = request
            return False
        self._status(self._enter_ct(self.instance), "EnterContinuousTimeMode")
        for k in DISCRETE_KINDS:
            self._last_discrete_in[k][:] = self.in_buf[k]
        self._refresh_states()
        self._cvode_needs_reset = True
        return True

    # -- stepping -------------------------------------------------------------------------------
    def do_step(self, t: float, h: float) -> None:
        if self._pending_termination is not None:
            raise self._pending_termination
        if not self._dt:
            self._dt = h / DEFAULT_SUBSTEPS
        # a diverging state is reported by _check_states in words, not by numpy's overflow warnings
        with np.errstate(over="ignore", invalid="ignore"):
            self._advance(t, t + h)
        self.sim_time = t + h

    def _advance(self, t: float, t_end: float, pending: tuple[float, str | None] | None = None) -> None:
        """Integrate from t to t_end, handling every time, state and step event on the way.

        ``pending``: an integration from t already done, (reached, event kind) (``resume_step``).
        """
        eps = 1e-12 * max(1.0, abs(t_end))
        time = t
        events_here = 0
        integrate = self._integrate_rk4 if self.solver == "rk4" else self._integrate_cvode
        while True:
            if pending is None:
                te = self._next_event
                if te <= time + eps:
                    # a time event now (also one at the end of the step: outputs are read after it)
                    events_here = self._count_event(events_here, time, "time")
                    self._status(self._set_time(self.instance, time), "SetTime")
                    self._handle_event(time, "time")
                    continue
                if time >= t_end - eps:
                    break
                target = te if te < t_end - eps else t_end
                pending = integrate(time, target)
            reached, kind = pending
            pending = None
            if reached > time:
                events_here = 0
            time = reached
            if kind is not None:
                events_here = self._count_event(events_here, time, kind)
                self._handle_event(time, kind)

    def _count_event(self, events_here: int, time: float, kind: str) -> int:
        if events_here + 1 > MAX_EVENTS_PER_INSTANT:
            why = "nextEventTime does not advance" if kind == "time" else "the event indicators chatter"
            raise self.fail(f"component {self.name!r}: more than {MAX_EVENTS_PER_INSTANT} {kind} events at "
                            f"t={time:.6g} s ({why})")
        return events_here + 1

    def _derivatives(self, t: float, x_ptr, k_ptr) -> None:
        inst = self.instance
        s1 = self._set_time(inst, t)
        s2 = self._set_x(inst, x_ptr, self.nx)
        s3 = self._get_dx(inst, k_ptr, self.nx)
        if s1 or s2 or s3:   # each on its own: statuses are never combined with |
            self._derivative_statuses(t, s1, s2, s3)

    def _derivative_statuses(self, t: float, s1: int, s2: int, s3: int) -> None:
        detail = f" (t={t:.6g} s)"
        for status, fn in ((s1, "SetTime"), (s2, "SetContinuousStates"),
                           (s3, "GetDerivatives" if self.fmi_major == 2 else "GetContinuousStateDerivatives")):
            self._status(status, fn, detail)

    def _put(self, t: float, x_ptr) -> None:
        """Leave the FMU at (t, x)."""
        inst = self.instance
        s1 = self._set_time(inst, t)
        s2 = self._set_x(inst, x_ptr, self.nx) if self.nx else 0
        if s1 or s2:
            self._put_statuses(t, s1, s2)

    def _put_statuses(self, t: float, s1: int, s2: int) -> None:
        self._status(s1, "SetTime", f" (t={t:.6g} s)")
        self._status(s2, "SetContinuousStates", f" (t={t:.6g} s)")

    def _rk4(self, ta: float, dt: float, x_in: np.ndarray, x_in_ptr, x_out: np.ndarray, x_out_ptr,
             finish: bool = True) -> None:
        """One classical RK4 step from (ta, x_in) to x_out; with ``finish`` the FMU is left at (ta + dt, x_out)."""
        k1, k2, k3 = self.k1, self.k2, self.k3
        p1, p2, p3, p4 = self._pk
        xs, pxs = self.xs, self._pxs
        half = 0.5 * dt
        self._derivatives(ta, x_in_ptr, p1)
        np.multiply(k1, half, out=xs)
        xs += x_in
        self._derivatives(ta + half, pxs, p2)
        np.multiply(k2, half, out=xs)
        xs += x_in
        self._derivatives(ta + half, pxs, p3)
        np.multiply(k3, dt, out=xs)
        xs += x_in
        self._derivatives(ta + dt, pxs, p4)
        # x_out = x_in + dt/6 (k1 + 2 k2 + 2 k3 + k4)
        if dt != self._weights_dt:
            self._weights[:] = (dt / 6.0, dt / 3.0, dt / 3.0, dt / 6.0)
            self._weights_dt = dt
        # term by term, ((w1 k1 + w2 k2) + w3 k3) + w4 k4 + x_in: a BLAS dot product fuses multiply-adds in an
        # order that depends on the machine, and the compiled loop (cosim/kernel/me_step.h) does exactly this
        kw = self._KW
        np.multiply(self.K, self._wcol, out=kw)
        np.add(kw[0], kw[1], out=x_out)
        x_out += kw[2]
        x_out += kw[3]
        x_out += x_in
        if finish:
            self._put(ta + dt, x_out_ptr)

    def _crossed(self) -> bool:
        """Read the indicators at the FMU's current point: has any changed domain since zpos?"""
        self._status(self._get_z(self.instance, self._pz, self.nz), "GetEventIndicators")
        np.greater(self.z, 0.0, out=self.ztmp)
        return bool(np.any(self.ztmp != self.zpos))

    def _completed_step(self, t: float) -> bool:
        return self._completed_result(self._completed(self.instance, 1, *self._completed_refs), t)

    def _completed_result(self, st: int, t: float) -> bool:
        """CompletedIntegratorStep returned ``st`` (flags in _enter_flag/_term_flag): True if it asks for event mode."""
        self._status(st, "CompletedIntegratorStep")
        if self._term_flag.value:
            raise self._terminate_request(t)
        return bool(self._enter_flag.value)

    def _integrate_rk4(self, ta: float, tb: float) -> tuple[float, str | None]:
        """Fixed substeps from ta to tb; stops early at a state or step event. Returns (time, event kind)."""
        n = max(1, math.ceil((tb - ta) / self._dt - 1e-9))
        span = tb - ta
        x, px, xa, pxa = self.x, self._px, self.xa, self._pxa
        nz = self.nz
        # the FMU needs to be put at each substep's end only to look at it there
        every_point = bool(nz) or self._needs_completed
        for i in range(n):
            t0 = ta + span * i / n
            last = i == n - 1
            t1 = tb if last else ta + span * (i + 1) / n
            if self.nx:
                xa[:] = x
                self._rk4(t0, t1 - t0, xa, pxa, x, px, every_point or last)
            elif every_point or last:
                self._status(self._set_time(self.instance, t1), "SetTime")
            self.n_substeps += 1
            if nz and self._crossed():
                return self._state_event(t0, t1)
            if self._needs_completed and self._completed_step(t1):
                self._check_states(t0, t1)
                return t1, "step"
        self._check_states(ta, tb)
        return tb, None

    def _state_event(self, t0: float, t1: float) -> tuple[float, str]:
        """An indicator changed domain within the substep [t0, t1] (states xa at t0, x at t1)."""
        self._check_states(t0, t1)
        t_event = self._locate(t0, t1)
        if self._needs_completed:
            self._completed_step(t_event)
        return t_event, "state"

    def _check_states(self, ta: float, tb: float) -> None:
        """A diverging state under rk4 is almost always a substep too large for a stiff model: say so."""
        x = self.x
        if not x.size:
            return
        lo, hi = float(x.min()), float(x.max())   # (NaN propagates through both)
        if -DIVERGED < lo and hi < DIVERGED:
            return
        bad = int(np.flatnonzero(~(np.abs(x) < DIVERGED))[0])
        names = self._state_names()
        which = f" {names[bad]!r}" if bad < len(names) else f" number {bad}"
        value = x[bad]
        became = f"became {value}" if not math.isfinite(value) else f"reached {value:.3g} (it diverges)"
        default = self.options.solver_step is None
        raise self.fail(
            f"component {self.name!r}: continuous state{which} {became} between t={ta:.6g} s and "
            f"t={tb:.6g} s under solver = \"rk4\" with substep {self._dt:.3g} s"
            f"{' (the default: communication step / ' + str(DEFAULT_SUBSTEPS) + ')' if default else ''}; "
            f"the model is probably too stiff for that substep: set a smaller components.{self.name}.solver_step "
            f"(e.g. {self._dt / 10:.3g}) or solver = \"cvode\"")

    def _state_names(self) -> list[str]:
        try:
            return [d.variable.derivative.name for d in self.info.model_description.derivatives]
        except AttributeError:
            return []

    def _locate(self, t0: float, t1: float) -> float:
        """Bisect [t0, t1] (states xa at t0) to the first domain change; leave the FMU right of it."""
        xa, pxa, xhi, xs = self.xa, self._pxa, self.xhi, self.x
        xhi[:] = self.x
        lo, hi = t0, t1
        tol = max(1e-12, 4 * np.finfo(float).eps * abs(t1))
        for _ in range(200):
            if hi - lo <= tol:
                break
            mid = 0.5 * (lo + hi)
            if self.nx:
                self._rk4(t0, mid - t0, xa, pxa, xs, self._px)
            else:
                self._status(self._set_time(self.instance, mid), "SetTime")
            if self._crossed():
                hi = mid
                xhi[:] = xs
            else:
                lo = mid
        self.x[:] = xhi
        self._put(hi, self._px)
        return hi

    # -- CVODE ----------------------------------------------------------------------------------
    def _make_cvode(self, t: float):
        from fmpy.sundials import CVodeSolver

        inst = self.instance
        nx = self.nx

        def get_x(ptr, n):
            self._cb_status(self._get_x(inst, ptr, n), "GetContinuousStates")

        def set_x(ptr, n):
            self._cb_status(self._set_x(inst, ptr, n), "SetContinuousStates")

        def get_dx(ptr, n):
            self._cb_status(self._get_dx(inst, ptr, n), "GetDerivatives")

        def get_z(ptr, n):
            if n:
                self._cb_status(self._get_z(inst, ptr, n), "GetEventIndicators")

        def get_nominals(ptr, n):
            self._cb_status(self._get_nominals(inst, ptr, n), "GetNominalsOfContinuousStates")

        def set_time(tt):
            self._cb_status(self._set_time(inst, tt), "SetTime")

        self._cb_error = None
        solver = CVodeSolver(nx=nx, nz=self.nz, get_x=get_x, set_x=set_x, get_dx=get_dx, get_z=get_z,
                             get_nominals=get_nominals, set_time=set_time, input=_NoInput, startTime=t,
                             relativeTolerance=self.options.tolerance, maxNumSteps=100000)
        try:
            from fmpy.sundials.libraries import sundials_cvode
            stop = sundials_cvode.CVodeSetStopTime
            stop.argtypes = [c_void_p, c_double]
            stop.restype = c_int
            self._cvode_stop = stop
        except (ImportError, AttributeError):
            self._cvode_stop = None
        self._cvode_needs_reset = False
        return solver

    def _cb_status(self, status: int, function: str) -> None:
        # the first bad status inside a CVODE callback is raised once CVODE has returned
        if status > WARNING and self._cb_error is None:
            self._cb_error = (status, function)

    def _integrate_cvode(self, ta: float, tb: float) -> tuple[float, str | None]:
        if self._cvode is None:
            self._cvode = self._make_cvode(ta)
            self._cvode_x = np.ctypeslib.as_array(self._cvode.px, (self._cvode.nx,))
        elif self._cvode_needs_reset:
            self._cvode.reset(ta)
            self._cvode_needs_reset = False
        if self._cvode_stop is not None:
            self._cvode_stop(self._cvode.cvode_mem, tb)
        try:
            _, roots, t_ret = self._cvode.step(ta, tb)
            state_event = bool(np.any(roots))   # (a positive flag may also mean "reached tstop")
        except Exception as exc:   # CVODE failure (too much work, convergence, error test)
            raise self.fail(f"component {self.name!r}: CVODE failed between t={ta:.6g} s and {tb:.6g} s: {exc}") from None
        if self._cb_error is not None:
            status, function = self._cb_error
            self._cb_error = None
            self._status(status, function)
        if not state_event and abs(t_ret - tb) <= 1e-12 * max(1.0, abs(tb)):
            t_ret = tb
        self.n_substeps += 1
        # CVODE's last right-hand side was not necessarily at t_ret: put the FMU there
        self._put(t_ret, self._cvode.px)
        if self.nx:
            self.x[:] = self._cvode_x
        if state_event:
            if self._needs_completed:
                self._completed_step(t_ret)
            return t_ret, "state"
        if self._needs_completed and self._completed_step(t_ret):
            return t_ret, "step"
        return t_ret, None

    # -- the compiled loop (cosim/kernel) ---------------------------------------------------------
    def native_me(self, step: float) -> NativeMe | None:
        """C entry points and buffers for rk4 steps of ``step`` seconds in the compiled loop.

        None under CVODE, and under ``--debug`` (every call is traced: the Python loop makes them visible).
        """
        if self.solver != "rk4" or self.instance is None or self._lib is None or fmi.log.isEnabledFor(logging.DEBUG):
            return None
        p, a = self._prefix, self._lib.address
        io = (("fmi2SetReal", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean") if self.fmi_major == 2
              else ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3GetInt32", "fmi3GetBoolean"))
        set_real, get_real, get_integer, get_boolean = (a(n) for n in io)
        return NativeMe(
            fmi_major=self.fmi_major, instance=int(self.instance), set_real=set_real, get_real=get_real,
            get_integer=get_integer, get_boolean=get_boolean, set_time=a(p + "SetTime"),
            set_states=a(p + "SetContinuousStates"),
            get_derivatives=a(p + ("GetDerivatives" if self.fmi_major == 2 else "GetContinuousStateDerivatives")),
            get_event_indicators=a(p + "GetEventIndicators"), completed_integrator_step=a(p + "CompletedIntegratorStep"),
            n_states=self.nx, n_indicators=self.nz, needs_completed=self._needs_completed,
            substep=self._dt or step / DEFAULT_SUBSTEPS, diverged=DIVERGED,
            states=self.x.ctypes.data, substep_start=self.xa.ctypes.data, stage=self.xs.ctypes.data,
            derivatives=self.K.ctypes.data, indicators=self.z.ctypes.data, domains=self.zpos.ctypes.data,
            enter_flag=ctypes.addressof(self._enter_flag), terminate_flag=ctypes.addressof(self._term_flag))

    @property
    def next_event_time(self) -> float:
        """The FMU's next time event (inf: none), as of its last event iteration."""
        return self._next_event

    def resume_step(self, t: float, h: float, stop: str, statuses: tuple[int, int, int], time: float,
                    t0: float, t1: float) -> None:
        """Finish ``do_step(t, h)`` where the compiled loop stopped it (``stop``: one of NATIVE_STOPS).

        The C loop ran this step on this adapter's buffers up to there: ``time`` is where its current
        integration started, [t0, t1] the substep (for "derivatives" and "put" t0 is the calls' time),
        ``statuses`` the FMI statuses it got. From here on it is do_step's own code (a failure raises
        what the Python loop raises).
        """
        if not self._dt:
            self._dt = h / DEFAULT_SUBSTEPS
        with np.errstate(over="ignore", invalid="ignore"):
            pending = self._native_stop(stop, statuses, time, t0, t1)
            self._advance(time, t + h, pending)
        self.sim_time = t + h

    def _native_stop(self, stop: str, statuses: tuple[int, int, int], time: float, t0: float,
                     t1: float) -> tuple[float, str | None] | None:
        """What do_step does where the C loop stopped: raise, or the integration's (reached, kind), or None (a time event)."""
        s1, s2, s3 = statuses
        if stop in ("inputs", "indicators"):
            self._status(s1, "GetEventIndicators")
        elif stop == "derivatives":
            self._derivative_statuses(t0, s1, s2, s3)
        elif stop == "put":
            self._put_statuses(t0, s1, s2)
        elif stop == "set_time":
            self._status(s1, "SetTime")
        elif stop == "diverged":
            self._check_states(time, t1)
        elif stop == "crossed":
            return self._state_event(t0, t1)
        elif stop == "completed" and self._completed_result(s1, t1):   # (raises unless it asks for event mode)
            self._check_states(t0, t1)
            return t1, "step"
        elif stop == "time":
            return None
        raise CosimError(f"component {self.name!r}: the compiled loop stopped at {stop!r} with statuses {statuses}, "
                         "which do not fail as they should")

    # -- metadata -------------------------------------------------------------------------------
    def provenance(self) -> dict:
        entry = super().provenance()
        entry.update({"interface": "model exchange", "solver": self.solver})
        if self.solver == "rk4":
            entry["solver_step"] = self._dt or None   # None: communication step / DEFAULT_SUBSTEPS
            if not self._dt:
                entry["substeps_per_step"] = DEFAULT_SUBSTEPS
        else:
            entry["tolerance"] = self.options.tolerance
        return entry


#: the names of the earlier per-version classes
Fmi2MeComponent = Fmi3MeComponent = ModelExchangeComponent

