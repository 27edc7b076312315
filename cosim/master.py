"""The fixed-step master: initialization per the FMI state machine, then Gauss-Seidel or Jacobi stepping.

What a step does is data: :mod:`cosim.plan` builds one frozen ``StepPlan`` before time zero, and
both stepping loops execute it, the Python loop here and the compiled loop in :mod:`cosim.kernel`
(in-process CS FMUs and rk4 Model Exchange FMUs exchanging reals; a Model Exchange event hands its
step back to the Python loop). Results, recording and progress go to observers
(:mod:`cosim.observers`): the master knows nothing about files.

When a value written by one component is seen by another
---------------------------------------------------------
Time is counted in base steps: t_n = start + n*step. A component with step multiple k steps at
every n with n % k == 0, from t_n to t_n + k*step, and its outputs hold in between.

* Jacobi: all components due at n read their inputs from the bus as it was at t_n (every
  output sampled at t_n), then all step. A value a component computes over [t_n, t_n+1] is seen
  by the others when they step from t_n+1: **one step later**.
* Gauss-Seidel: components step one after another in the stated (or derived) order; each reads
  its inputs just before it steps. A component later in the order sees the outputs an earlier
  one computed in the **same step** (its value at t_n+1); an earlier one sees a later one's
  outputs one step later. In a feedback loop the first component in the order therefore sees
  its partner with one step delay, the second with none.
* External inputs (CSV, constants) are applied at t_n for the step from t_n: the value the
  table has at t_n (linear interpolation or hold).
* Initialization: after start values are set and all components are in initialization mode,
  outputs are read and inputs set along the order until the bus stops changing (at least as
  many passes as there are components, at most 100), so initial values propagate through any
  acyclic chain and algebraic loops reach their fixed point before the first step; the recorded
  row at the start time is taken after exiting initialization.
* After every step the component outputs on the real bus are checked: a NaN/inf, or a value
  outside its bounds (the FMI-declared min/max of the output, tightened by the resolver's
  ``output_bounds``), records that step's row and stops the run with an error.
* A terminate request (a component's ``do_step`` raises ``TerminationRequested``: FMI 2 Discard
  with fmi2Terminated, FMI 3 terminateSimulation) ends the run **after the step in which it was
  made is completed by every component due in it**: under Gauss-Seidel the components after the
  requester in the order still read their inputs and step (seeing its outputs at t_n+1, as in any
  step); under Jacobi the others step from their inputs at t_n as always. Every component is then
  at t_n+1; that row is recorded (whatever the recording interval), the run is complete, and the
  outcome says ``terminated = {component, time, reason}``. A second request in the same step is
  not reported separately; a failure in that step (an error status, NaN, a bound) still fails the
  run. Both loops do exactly this.
"""

from __future__ import annotations

import logging
import math
import time as _time
from dataclasses import dataclass
from typing import Any, Callable, Sequence, cast

import numpy as np

from .components import BUS_DTYPE, KINDS, Component
from .errors import SimulationError, TerminationRequested
from .fmitypes import BIT_COLUMNS, TextTable, cell, start_ids
from .inputs import CsvSource, ExternalInputs, HeldSource
from .kernel import CHUNK as KERNEL_CHUNK, FAIL_BOUNDS, FAIL_ME, FAIL_NONFINITE, FAIL_TERMINATE, KernelLoop
from .observers import Observer, ObserverGroup, RunInfo, RunOutcome
from .plan import ComponentPlan, StepPlan, build_plan
from .system import ResolvedSystem, can_revalidate

ProgressCallback = Callable[[int, int, float], None]
SMALL_GATHER = 8          # up to this many inputs of a kind: element copies beat one np.take call
PROGRESS_EVERY = 1024     # Python loop: observers' progress every this many steps (unless one asks otherwise)
FIRST_CHUNK = 1           # compiled loop: steps in the first chunk; later ones (x4 at most) aim at CHUNK_S
CHUNK_S = 0.05

log = logging.getLogger("cosim")


class _Stepper:
    """One component in the Python loop, with its input gathering derived from its ComponentPlan."""

    __slots__ = ("index", "name", "component", "k", "small", "gathers")

    def __init__(self, index: int, cp: ComponentPlan, component: Component, bus: dict[str, np.ndarray]) -> None:
        self.index, self.name, self.component, self.k = index, cp.name, component, cp.step_multiple
        self.small: list[tuple] = []     # (bus, buf, ((dst, src), ...), scales | None, offsets | None)
        self.gathers: list[tuple] = []   # (bus, src indices, buf, scales | None, offsets | None)
        for kind, route in cp.inputs.items():
            buf = component.in_buf[kind]
            affine = route.affine
            if len(route.sources) <= SMALL_GATHER:
                self.small.append((bus[kind], buf, tuple(enumerate(route.sources)),
                                   route.scales if affine else None, route.offsets if affine else None))
            else:
                self.gathers.append((bus[kind], np.asarray(route.sources, np.intp), buf,
                                     np.asarray(route.scales, float) if affine else None,
                                     np.asarray(route.offsets, float) if affine else None))

    def gather(self) -> None:
        for bus, buf, pairs, scales, offsets in self.small:
            if scales is None:
                for j, i in pairs:
                    buf[j] = bus[i]
            else:
                for j, i in pairs:
                    buf[j] = bus[i] * scales[j] + offsets[j]
        for bus, idx, buf, scale, offset in self.gathers:
            np.take(bus, idx, out=buf)
            if scale is not None:
                buf *= scale
                buf += offset


class _RowWriter:
    """Assembles recorded rows from the plan's record sources into the observers' row block.

    Each value is stored as its column format says (``cosim.fmitypes.cell``): floats, the bits of
    Int64/UInt64 values, ids of String/Binary values in the run's text table."""

    def __init__(self, plan: StepPlan, bus: dict[str, np.ndarray], components: dict[str, Component],
                 observers: ObserverGroup, texts: TextTable) -> None:
        self.observers = observers
        self.components = components
        self.texts = texts
        plain: dict[tuple[str, Any], tuple[list[int], list[int]]] = {}
        self.affine: list[tuple] = []              # (column, bus, index, scale, offset)
        self.read: dict[str, list[tuple]] = {}     # comp -> [(name, column, transform, element, format)]
        self.once_sources: dict[str, list[tuple]] = {}
        self.once_columns, self.once_values = np.zeros(0, np.intp), np.zeros(0)   # read after initialization
        for r in plan.record:
            if r.source == "bus" and r.affine:
                self.affine.append((r.column, bus[r.kind], r.index, r.scale, r.offset))
            elif r.source == "bus":
                cols, idx = plain.setdefault((r.kind, BIT_COLUMNS.get(r.format)), ([], []))
                cols.append(r.column)
                idx.append(r.index)
            else:
                (self.once_sources if r.source == "once" else self.read).setdefault(r.component, []).append(
                    (r.variable, r.column, (r.scale, r.offset) if r.affine else None, r.element, r.format))
        self.plain = [(np.asarray(c, np.intp), bus[k], np.asarray(i, np.intp), view)
                      for (k, view), (c, i) in plain.items()]

    def _cells(self, component: Component, entries: list[tuple]) -> list[np.float64]:
        values = component.get_values([e[0] for e in entries])
        out = []
        for v, (_, _, tf, element, fmt) in zip(values, entries, strict=True):
            if element >= 0:
                v = v[element]   # type: ignore[index]
            if tf:
                v = float(v) * tf[0] + tf[1]   # type: ignore[arg-type]
            out.append(cell(fmt, v, self.texts))
        return out

    def read_once(self) -> dict[int, float]:
        """Read the columns that cannot change (after initialization); column -> value (as the row stores it)."""
        cols: list[int] = []
        cells: list[np.float64] = []
        for comp, entries in self.once_sources.items():
            cols += [e[1] for e in entries]
            cells += self._cells(self.components[comp], entries)
        self.once_columns, self.once_values = np.asarray(cols, np.intp), np.asarray(cells, np.float64)
        return dict(zip(cols, cells, strict=True))

    def __call__(self, t: float) -> None:
        row = self.observers.row()
        row[0] = t
        for cols, bus, idx, view in self.plain:
            if view is None:
                row[cols] = bus[idx]
            else:
                row.view(view)[cols] = bus[idx]
        for col, bus, i, scale, offset in self.affine:
            row[col] = bus[i] * scale + offset
        if self.once_columns.size:
            row[self.once_columns] = self.once_values
        for comp, entries in self.read.items():
            row[[e[1] for e in entries]] = self._cells(self.components[comp], entries)


class PythonLoop:
    """The stepping loop in Python: any component, any signal kind; the reference for the C loop."""

    def __init__(self, ex: "Execution") -> None:
        self.ex = ex
        plan = ex.plan
        self.steppers = [_Stepper(i, cp, ex.components[cp.name], ex.bus) for i, cp in enumerate(plan.components)]
        self.order = [self.steppers[i] for i in plan.order]
        active = plan.bounds.active
        self.bounded = ((active, plan.bounds.lower[active], plan.bounds.upper[active]) if active.size else None)

    def out_of_bounds(self) -> bool:
        assert self.bounded is not None
        idx, lo, hi = self.bounded
        x = self.ex.bus["real"].take(idx)
        return bool((x < lo).any() or (x > hi).any())

    def run(self, n_first: int, n_stop: int) -> None:
        """Steps n_first .. n_stop - 1; a terminate request completes its step and returns."""
        ex, plan = self.ex, self.ex.plan
        t0, h, jacobi, multirate, order = plan.start, plan.step, plan.jacobi, plan.multirate, self.order
        external, bus_real, record = ex.external, ex.bus["real"], ex.record
        has_external = external.active
        real_out = bus_real[: plan.n_real_outputs]
        record_every, rows = plan.record_every, ex.observers
        paced = rows.progress_every is not None
        progress_every = rows.progress_every or PROGRESS_EVERY
        isfinite, clock, bounded = math.isfinite, _time.perf_counter, self.bounded is not None
        done = n = n_first
        try:
            for n in range(n_first, n_stop):
                t = t0 + n * h
                if has_external:
                    external.apply(n, bus_real)
                due = [p for p in order if n % p.k == 0] if multirate else order
                if jacobi:
                    for p in due:
                        p.gather()
                        p.component.write_inputs()
                    for p in due:
                        p.component.do_step(t, p.k * h)
                        p.component.read_outputs()
                else:
                    for p in due:
                        p.gather()
                        c = p.component
                        c.write_inputs()
                        c.do_step(t, p.k * h)
                        c.read_outputs()
                done = n + 1
                if not isfinite(real_out @ real_out) or (bounded and self.out_of_bounds()):
                    self.stop_if_implausible(done)   # any NaN/inf (overflow is re-checked there) or bound
                if done % record_every == 0:
                    external.apply(done, bus_real)
                    record(t0 + done * h)
                if done % progress_every == 0:
                    ex.progress(done)
                    if paced:
                        rows.flush()
                if rows.fill and clock() >= rows.deadline:
                    rows.flush()
        except TerminationRequested as req:
            ex.steps_done = done
            self.complete_step(n, self._index_of(req.component), req)
            return
        except BaseException:
            ex.steps_done = done
            raise
        ex.steps_done = done

    def stop_if_implausible(self, done: int) -> None:
        """Record the step's row and raise if an output is NaN/inf or outside its bounds."""
        exc = self.ex.output_failure(done)
        if exc is not None:
            self.ex.external.apply(done, self.ex.bus["real"])
            self.ex.record(self.ex.plan.time(done))
            raise exc

    def _index_of(self, component: str) -> int:
        for s in self.steppers:
            if s.name == component:
                return s.index
        raise SimulationError(f"a terminate request names an unknown component {component!r}")

    def complete_step(self, n: int, index: int, req: TerminationRequested | None = None) -> None:
        """Finish step n after component ``index`` stepped in it, as the loop above would.

        With ``req`` that component asked to terminate (see the module docstring); without, the compiled
        loop handed the step over (a Model Exchange event), and a later request in it ends the run the same way.
        """
        ex, plan = self.ex, self.ex.plan
        due = [self.steppers[i] for i in plan.due(n)]
        pos = next(j for j, p in enumerate(due) if p.index == index)
        t = plan.time(n)
        due[pos].component.read_outputs()
        for p in due[pos + 1:]:
            if not plan.jacobi:
                p.gather()
                p.component.write_inputs()
            try:
                p.component.do_step(t, p.k * plan.step)
            except TerminationRequested as later:
                req = req or later   # the first request is the one reported; this component completed its step too
            p.component.read_outputs()
        done = n + 1
        ex.steps_done = done
        self.stop_if_implausible(done)
        if req is not None or done % plan.record_every == 0:
            ex.external.apply(done, ex.bus["real"])
            ex.record(plan.time(done))
        if req is not None:
            ex.terminated = req


@dataclass
class PlanStore:
    """Keeps the step plan of a run with the resolved system it was built for; a later run uses it only
    if its system has the same parsed FMUs and ``can_revalidate`` from that one (differs only in values,
    none sizing arrays), so runs that share a store, also from several threads, never step with another
    system's plan."""

    kept: tuple[ResolvedSystem, StepPlan] | None = None

    def plan_for(self, resolved: ResolvedSystem) -> StepPlan | None:
        kept = self.kept
        if kept is None:
            return None
        base = kept[0]
        same_fmus = base.infos.keys() == resolved.infos.keys() and all(
            base.infos[n] is resolved.infos[n] for n in base.infos)   # a re-read FMU file is another FMU
        return kept[1] if base is resolved or (same_fmus and can_revalidate(base, resolved.spec)) else None


class Execution:
    """One run of a resolved system, reported to ``observers`` (cosim.observers); ``run()`` -> RunOutcome."""

    INIT_MAX_PASSES = 100

    def __init__(self, resolved: ResolvedSystem, observers: Sequence[Observer] = (), *,
                 overrides: dict[str, object] | None = None, plans: PlanStore | None = None) -> None:
        self.resolved = resolved
        self.plans = plans
        self.spec = resolved.spec
        self.observers = ObserverGroup(observers)
        self.overrides = overrides or {}
        self.components: dict[str, Component] = {}
        self.texts = TextTable()                  # the run's String and Binary values (the bus holds ids)
        self._plan: StepPlan | None = None
        self.steps_done = 0
        self.stepping: str | None = None          # "compiled" | "python", once stepping starts
        self.init_passes: int | None = None
        self.terminated: TerminationRequested | None = None
        self._last_progress = -1
        self.wall0 = 0.0

    @property
    def plan(self) -> StepPlan:
        assert self._plan is not None, "the plan is built when the run starts"
        return self._plan

    # -- the run --------------------------------------------------------------------------------
    def run(self) -> RunOutcome:
        self.wall0 = _time.perf_counter()
        try:
            self._set_up()
            self._initialize()
            self._step()
            self.observers.flush()
        except BaseException as exc:
            self._finish_failed(exc)
            raise
        finally:
            for comp in self.components.values():
                comp.terminate()
        return self._finish_complete()

    def _set_up(self) -> None:
        from .isolation import create_component
        exp = self.spec.experiment
        for name, c in self.spec.components.items():
            # CS or ME adapter, in-process or (isolate = true) in a child process; or a ready instance
            self.components[name] = c.instance if c.instance is not None else \
                create_component(name, self.resolved.infos[name], c)
        for name in self.spec.components:
            self.components[name].instantiate(exp.start, exp.start + exp.n_steps * exp.step)
        self._plan = plan = self._plan_of_run()
        self.bus = {k: np.zeros(plan.bus_size[k], BUS_DTYPE[k]) for k in KINDS}
        for cp in plan.components:   # outputs are views on the bus, inputs per-component buffers
            comp = self.components[cp.name]
            comp.texts, comp.input_origins = self.texts, cp.input_origins
            comp.bind({k: list(r.variables) for k, r in cp.inputs.items()},
                      {k: list(v) for k, v in cp.outputs.items()},
                      {k: self.bus[k][cp.output_slice(k)] for k in KINDS})
        self.external = self._external_inputs(plan)
        self.record = _RowWriter(plan, self.bus, self.components, self.observers, self.texts)
        self.loop = PythonLoop(self)
        self.observers.start(RunInfo(columns=plan.columns, integer_columns=plan.integer_columns,
                                     start_time=plan.start, step=plan.step, n_steps=plan.n_steps,
                                     record_every=plan.record_every, metadata=self._metadata(),
                                     column_formats=plan.column_formats, texts=self.texts))

    def _plan_of_run(self) -> StepPlan:
        """The plan: built, or the one of an earlier run of the same system (``plans``: its keeper)."""
        store = self.plans
        plan = store.plan_for(self.resolved) if store is not None else None
        if plan is None:
            plan = build_plan(self.resolved, self.components)
            if store is not None and not plan.start_dependent:
                store.kept = (self.resolved, plan)   # one assignment: a reader sees a whole pair
        return plan

    def _external_inputs(self, plan: StepPlan) -> ExternalInputs:
        """CSV tables (real columns interpolated, other kinds held) and constants, on the bus."""
        ext = plan.external
        real = [f for f in ext.csv if f.kind == "real"]
        held = [(HeldSource(f.table, list(f.columns), list(f.types), self.texts), self.bus[f.kind],
                 np.asarray(f.bus_index)) for f in ext.csv if f.kind != "real"]
        external = ExternalInputs(
            [(CsvSource(f.table, list(f.columns)), np.asarray(f.bus_index)) for f in real],
            [(cast(float, c.value), c.bus_index) for c in ext.constants if c.kind == "real"], plan.start, plan.step, held=held)
        for feed in ext.constants:
            self.bus[feed.kind][feed.bus_index] = start_ids(feed.kind, feed.value, self.texts)
        return external

    def _initialize(self) -> None:
        """FMI 2 §4.2.4, FMI 3 §4.2.1 state machines; then the row at the start time."""
        order = [s.component for s in self.loop.order]
        for name in self.spec.components:
            values = self.resolved.start_values.get(name, {})
            if values:
                self.components[name].set_start_values(values)
        for name in self.spec.components:
            self.components[name].enter_initialization()
        self.external.apply_once(0, self.bus["real"])
        self.external.apply_constants(self.bus["real"])
        for comp in order:
            comp.read_outputs()
        self._propagate_initial_values()
        for comp in order:
            comp.exit_initialization()
        for comp in order:
            comp.read_outputs()
        t0 = self.plan.start
        bad = self._nonfinite_output()
        if bad:
            raise SimulationError(f"output {bad[0]} is {bad[1]} after initialization (t={t0:g} s); "
                                  "check its parameters and start values", component=bad[0].split('.')[0],
                                  time=t0, step=0)
        exc = self.output_failure(0)
        if exc is not None:
            raise exc
        self.once_values = self.record.read_once()
        self.record(t0)

    def _propagate_initial_values(self) -> None:
        """Set inputs / read outputs along the order until the bus stops changing.

        An acyclic chain settles after as many passes as it has components; an algebraic loop
        (direct feedthrough both ways) is iterated to its fixed point, so the result does not
        depend on how many components the system happens to have.
        """
        order = self.loop.order
        previous = {k: v.copy() for k, v in self.bus.items() if v.size}   # (most kinds have no values)
        for n_pass in range(1, self.INIT_MAX_PASSES + 1):
            for p in order:
                p.gather()
                p.component.write_inputs()
                p.component.read_outputs()
            if n_pass >= len(order) and all(np.array_equal(self.bus[k], before, equal_nan=True)
                                            for k, before in previous.items()):
                self.init_passes = n_pass
                return
            for k, before in previous.items():
                before[:] = self.bus[k]
        self.init_passes = self.INIT_MAX_PASSES
        log.warning("initial values did not settle after %d passes (an algebraic loop that does not converge?); "
                    "starting from the last pass", self.INIT_MAX_PASSES)

    def _step(self) -> None:
        plan = self.plan
        self.progress(0)   # right before the first step (a pacer starts its schedule here)
        kernel = KernelLoop.create(plan, self.components, self.bus, self.external, self.once_values)
        self.stepping = "compiled" if kernel is not None else "python"
        if kernel is not None:
            self._run_kernel(kernel)
        else:
            self.loop.run(0, plan.n_steps)
        if self._last_progress != self.steps_done:
            self.progress(self.steps_done)

    def progress(self, done: int) -> None:
        self._last_progress = done
        self.observers.progress(done, self.plan.n_steps, _time.perf_counter() - self.wall0)

    # -- the compiled loop ------------------------------------------------------------------------
    def _run_kernel(self, kernel: KernelLoop) -> None:
        """Chunks of steps in C: small enough that rows and progress reach observers in time."""
        n_steps, rows = self.plan.n_steps, self.observers
        paced = rows.progress_every
        n, count = 0, paced or FIRST_CHUNK
        while n < n_steps:
            count = min(count, n_steps - n, KERNEL_CHUNK)
            started = _time.perf_counter()
            res = kernel.run(n, count)
            if res.rows:
                rows.extend(kernel.rows[: res.rows])
            if res.what == FAIL_ME:   # a Model Exchange step needs Python: it finishes the step here
                if not self._kernel_handback(kernel, res):
                    return
                n = self.steps_done
                continue
            if res.what:
                self._kernel_stopped(kernel, res)
                return
            n = self.steps_done = res.steps_done
            self.progress(n)
            if paced:
                rows.flush()
            else:
                rows.flush_if_due()
                took = _time.perf_counter() - started
                count = max(1, min(KERNEL_CHUNK, 4 * count, int(count * CHUNK_S / took) if took > 0 else 4 * count))

    def _kernel_handback(self, kernel: KernelLoop, res) -> bool:
        """Step res.step in Python from where the compiled loop stopped; False if the run ended (terminate)."""
        self.steps_done = res.step
        try:
            kernel.resume(res)   # the component's own do_step code from there on (or its error)
        except TerminationRequested as req:
            self.loop.complete_step(res.step, res.comp, req)
            return False
        self.loop.complete_step(res.step, res.comp)
        return self.terminated is None

    def _kernel_stopped(self, kernel: KernelLoop, res) -> None:
        """A chunk that ended early: an output check (row recorded), a failure, or a terminate request."""
        if res.what in (FAIL_NONFINITE, FAIL_BOUNDS):
            self.steps_done = res.steps_done
            exc = self.output_failure(res.steps_done)
            assert exc is not None
            raise exc
        self.steps_done = res.step
        comp = kernel.component_of(res)
        if res.what == FAIL_TERMINATE:   # FMI 3 terminateSimulation from doStep
            t_end = self.plan.time(res.step) + self.plan.components[res.comp].step_multiple * self.plan.step
            req = TerminationRequested(comp.name, t_end, _last_log_message(comp))
        else:
            try:
                kernel.raise_failure(res)   # raises; a Discard may be an FMI 2 terminate request
            except TerminationRequested as exc:
                req = exc
        self.loop.complete_step(res.step, res.comp, req)

    # -- output checks ----------------------------------------------------------------------------
    def _nonfinite_output(self) -> tuple[str, float] | None:
        real = self.bus["real"][: self.plan.n_real_outputs]
        bad = np.flatnonzero(~np.isfinite(real))
        if not bad.size:
            return None
        i = int(bad[0])
        return self.plan.output_name(i), float(real[i])

    def output_failure(self, done: int) -> SimulationError | None:
        """The error for a NaN/inf output or one outside its bounds after ``done`` steps, or None."""
        t = self.plan.time(done)
        bad = self._nonfinite_output()
        if bad is not None:
            return SimulationError(f"output {bad[0]} became {bad[1]} at t={t:.6g} s (step {done}); "
                                   "the run stopped there", component=bad[0].split(".")[0], time=t, step=done)
        found = self.plan.bounds.violation(self.bus["real"][: self.plan.n_real_outputs])
        if found is None:
            return None
        index, message = found
        when = f"at t={t:.6g} s (step {done})" if done else f"after initialization (t={t:g} s)"
        return SimulationError(f"{message} {when}; the run stopped there",
                               component=self.plan.output_name(index).split(".")[0], time=t, step=done)

    # -- the end --------------------------------------------------------------------------------
    def _extra(self) -> dict:
        extra: dict = {"stepping": self.stepping} if self.stepping else {}
        if self.init_passes is not None:
            extra["init_passes"] = self.init_passes
        try:
            extra.update(self.observers.summary())
        except Exception as exc:   # statistics must not hide how the run ended
            log.error("observer summary failed: %s", exc)
        return extra

    def _finish_failed(self, exc: BaseException) -> None:
        n_steps = self.spec.experiment.n_steps
        if isinstance(exc, SimulationError) and exc.step is None:
            exc.step = self.steps_done + 1
            exc.args = (f"{exc.args[0]} (step {self.steps_done + 1} of {n_steps})",)
        error = (str(exc) or type(exc).__name__) if isinstance(exc, (SimulationError, KeyboardInterrupt)) \
            else f"{type(exc).__name__}: {exc}"
        try:
            self.observers.flush()   # the rows up to the failure (the failing step's included) are kept
        except Exception as secondary:
            log.error("delivering the last rows failed too: %s", secondary)
        exp = self.spec.experiment
        outcome = RunOutcome(complete=False, steps_done=self.steps_done,
                             last_time=exp.start + self.steps_done * exp.step,
                             wall_time_s=_time.perf_counter() - self.wall0, error=error, extra=self._extra())
        try:
            self.observers.finish(outcome)
        except Exception as secondary:   # the run's own error is the one to report
            log.error("finishing the observers after a failure failed too: %s", secondary)
        path = self.observers.result_path
        if isinstance(exc, SimulationError) and path:
            exc.result_path = path
            exc.args = (f"{exc.args[0]}; results so far kept in {path} (marked incomplete)",)

    def _finish_complete(self) -> RunOutcome:
        req = self.terminated
        terminated = None if req is None else {"component": req.component, "time": req.time, "reason": req.reason}
        outcome = RunOutcome(complete=True, steps_done=self.steps_done, last_time=self.plan.time(self.steps_done),
                             wall_time_s=_time.perf_counter() - self.wall0, terminated=terminated,
                             extra=self._extra())
        self.observers.finish(outcome)
        return outcome

    def _metadata(self) -> dict:
        spec = self.spec
        exp = spec.experiment
        comps = {}
        for name, c in spec.components.items():
            entry = self.components[name].provenance()
            entry.update({"step_multiple": c.step_multiple, "parameters": c.parameters, "start": c.start})
            over = {k.split(".", 1)[1]: v for k, v in self.overrides.items() if k.split(".", 1)[0] == name}
            if over:
                entry["overrides"] = over
            comps[name] = entry
        return {
            "system": str(spec.path) if spec.path else None,
            "start_time": exp.start, "stop_time": exp.stop, "step": exp.step, "n_steps": exp.n_steps,
            "algorithm": exp.algorithm, "order": self.resolved.order,
            "record_every": self.plan.record_every,
            "components": comps,
            "connections": [{"from": c.source, "to": c.target, "scale": c.scale, "offset": c.offset}
                            for c in spec.connections],
            "effective_connections": [{"from": c.source, "to": c.target, "scale": c.scale, "offset": c.offset}
                                      for c in self.resolved.connections],
            "inputs": [{"file": str(t.file) if t.file else None, "map": t.mapping, "interpolation": t.interpolation,
                        "constant": t.constant, "to": t.target} for t in spec.inputs],
            **({"warnings": list(self.resolved.warnings)} if self.resolved.warnings else {}),
        }


def _last_log_message(component: Component) -> str:
    """The FMU's last log message (the only reason FMI 3 terminateSimulation carries), or ''."""
    return component.last_log_message()
