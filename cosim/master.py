"""The fixed-step master: initialization per the FMI state machine, then Gauss-Seidel or Jacobi stepping.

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
"""

from __future__ import annotations

import fnmatch
import math
import time as _time
from pathlib import Path
from typing import Callable

import numpy as np

from .components import BUS_DTYPE, KINDS, Component
from .errors import SimulationError
from .fmu import Variable
from .inputs import CsvSource, ExternalInputs
from .kernel import CHUNK as KERNEL_CHUNK, FAIL_NONFINITE, KernelLoop
from .recorder import CsvRecorder, Result
from .system import ResolvedSystem, split_name

ProgressCallback = Callable[[int, int, float], None]
SMALL_GATHER = 8


class _Plan:
    """How one component's inputs are gathered from the bus (fixed before time zero)."""

    __slots__ = ("component", "k", "gathers", "small")

    def __init__(self, component: Component, k: int) -> None:
        self.component = component
        self.k = k
        self.gathers: list[tuple] = []   # (bus, src_idx, dst_buf, scale|None, offset|None)
        self.small: list[tuple] = []     # (bus, dst_buf, ((dst, src), ...), scales|None, offsets|None)


class Execution:
    """One run of a resolved system."""

    def __init__(self, resolved: ResolvedSystem, out_dir: Path | str, *,
                 overrides: dict[str, object] | None = None,
                 progress: ProgressCallback | None = None,
                 result_name: str = "result") -> None:
        self.resolved = resolved
        self.spec = resolved.spec
        self.out_dir = Path(out_dir)
        self.progress = progress
        self.result_name = result_name
        self.overrides = overrides or {}
        self.components: dict[str, Component] = {}

    # -- set-up -------------------------------------------------------------------------------
    def _create_components(self) -> None:
        from .isolation import create_component
        for name, c in self.spec.components.items():
            if c.instance is not None:
                self.components[name] = c.instance
            else:
                # FMU logging stays on so that error messages reach the user; `logging = false` mutes it.
                # CS or ME adapter, in-process or (isolate = true) in a child process
                self.components[name] = create_component(name, self.resolved.infos[name], c)

    def _layout(self) -> None:
        """Place every output on a per-kind bus; route connections and external inputs."""
        spec = self.spec
        variables = self.resolved.variables
        bus_size = {k: 0 for k in KINDS}
        self.out_slots: dict[str, dict[str, tuple[str, int]]] = {}   # comp -> var -> (kind, bus index)
        outputs_by_comp: dict[str, dict[str, list[Variable]]] = {}
        for name in spec.components:
            per_kind = {k: [] for k in KINDS}
            slots = {}
            for var in self.components[name].variables.values():   # the FMU's own names, no aliases
                if var.causality == "output" and var.kind in KINDS:
                    slots[var.name] = (var.kind, bus_size[var.kind] + len(per_kind[var.kind]))
                    per_kind[var.kind].append(var)
            for k in KINDS:
                bus_size[k] += len(per_kind[k])
            outputs_by_comp[name] = per_kind
            self.out_slots[name] = slots
        self.n_component_real_outputs = bus_size["real"]

        # external inputs get bus entries after the component outputs
        routes: dict[str, tuple[str, int, float, float]] = {}   # target -> (kind, src index, scale, offset)
        for c in self.resolved.connections:
            sc, sv = split_name(c.source)
            kind, idx = self.out_slots[sc][sv]
            routes[c.target] = (kind, idx, c.scale, c.offset)
        targets = self.resolved.input_targets   # mapped (interface) input -> (real input, scale, offset)

        def external_route(target: str, kind: str, index: int) -> None:
            real, s, o = targets.get(target, (target, 1.0, 0.0))
            routes[real] = (kind, index, s, o)
        csv_sources: list[tuple[CsvSource, np.ndarray]] = []
        constants: list[tuple[float, int, str]] = []
        for table in spec.inputs:
            if table.file is not None:
                cols = list(table.mapping)
                src = CsvSource(table, cols)
                idx = np.arange(bus_size["real"], bus_size["real"] + len(cols))
                bus_size["real"] += len(cols)
                for col, i in zip(cols, idx):
                    external_route(table.mapping[col], "real", int(i))
                csv_sources.append((src, idx))
            elif table.target is not None:
                tc, tv = split_name(table.target)
                kind = variables[tc][tv].kind
                i = bus_size[kind]
                bus_size[kind] += 1
                external_route(table.target, kind, i)
                constants.append((float(table.constant), i, kind))

        self.routes = routes
        self.bus = {k: np.zeros(bus_size[k], BUS_DTYPE[k]) for k in KINDS}
        self.external = ExternalInputs(csv_sources, [(v, i) for v, i, k in constants if k == "real"],
                                       spec.experiment.start, spec.experiment.step)
        for v, i, k in constants:
            self.bus[k][i] = v

        # bind outputs as views on the bus, inputs as per-component buffers
        offsets = {k: 0 for k in KINDS}
        self.plans: dict[str, _Plan] = {}
        self.input_slots: dict[str, dict[str, tuple[str, int]]] = {}
        for name in spec.components:
            comp = self.components[name]
            views = {}
            for k in KINDS:
                n = len(outputs_by_comp[name][k])
                views[k] = self.bus[k][offsets[k]:offsets[k] + n]
                offsets[k] += n
            in_vars = {k: [] for k in KINDS}
            src = {k: [] for k in KINDS}
            scale = {k: [] for k in KINDS}
            offset = {k: [] for k in KINDS}
            for target, (kind, i, s, o) in routes.items():
                tc, tv = split_name(target)
                if tc != name:
                    continue
                in_vars[kind].append(variables[name][tv])
                src[kind].append(i)
                scale[kind].append(s)
                offset[kind].append(o)
            comp.bind(in_vars, outputs_by_comp[name], views)
            plan = _Plan(comp, spec.components[name].step_multiple)
            self.input_slots[name] = {}
            for k in KINDS:
                if not in_vars[k]:
                    continue
                sc = np.asarray(scale[k], float)
                of = np.asarray(offset[k], float)
                affine = bool(np.any(sc != 1.0) or np.any(of != 0.0))
                if len(src[k]) <= SMALL_GATHER:
                    # element copies beat one np.take call for a handful of values
                    plan.small.append((self.bus[k], comp.in_buf[k], tuple(zip(range(len(src[k])), src[k])),
                                       tuple(scale[k]) if affine else None, tuple(offset[k]) if affine else None))
                else:
                    plan.gathers.append((self.bus[k], np.asarray(src[k], np.intp), comp.in_buf[k],
                                         sc if affine else None, of if affine else None))
                for j, var in enumerate(in_vars[k]):
                    self.input_slots[name][var.name] = (k, j)
            self.plans[name] = plan

    def _recording_plan(self) -> None:
        """Columns to record: globs match outputs and inputs; exact names may name any variable."""
        spec = self.spec
        variables = self.resolved.variables
        patterns = spec.outputs.variables or ["*"]
        candidates = []
        for name in spec.components:
            for var in variables[name].values():
                if var.causality in ("output", "input") and var.kind in KINDS:
                    candidates.append(f"{name}.{var.name}")
        columns: list[str] = []
        seen = set()
        for pattern in patterns:
            if pattern == "*":
                matched = [c for c in candidates if split_name(c)[1] in self.out_slots[split_name(c)[0]]]
            elif any(ch in pattern for ch in "*?["):
                matched = [c for c in candidates if fnmatch.fnmatchcase(c, pattern)]
            else:
                matched = [pattern]
            for m in matched:
                if m not in seen:
                    seen.add(m)
                    columns.append(m)
        self.columns = columns
        self.rec_bus: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        cols_by_kind: dict[str, list[int]] = {k: [] for k in KINDS}
        idx_by_kind: dict[str, list[int]] = {k: [] for k in KINDS}
        self.rec_inputs: list[tuple[int, np.ndarray, int]] = []
        self.rec_extra: dict[str, tuple[list[str], list[int]]] = {}
        self.rec_static_names: dict[str, tuple[list[str], list[int]]] = {}
        self.rec_static: list[tuple[int, float]] = []   # (column, value), read after initialization
        self.rec_tf: dict[int, tuple[float, float]] = {}    # column -> mapping transform of a value read
        integer_cols = set()
        for col_i, full in enumerate(columns):
            comp, var_name = split_name(full)
            var = variables[comp][var_name]
            if var.kind in ("int", "bool"):
                integer_cols.add(col_i)
            alias = self.resolved.aliases.get(comp, {}).get(var_name)
            if alias is not None:   # a mapped (interface) name: recorded in interface units
                real = alias.target.name
                if real in self.out_slots[comp]:
                    kind, i = self.out_slots[comp][real]
                    self.rec_inputs.append((col_i + 1, self.bus[kind], i, alias.scale, alias.offset))
                    continue
                if f"{comp}.{real}" in self.routes:
                    kind, i, s_, o_ = self.routes[f"{comp}.{real}"]
                    # the FMU gets s_*bus+o_; its interface value is scale*that+offset
                    self.rec_inputs.append((col_i + 1, self.bus[kind], i, alias.scale * s_,
                                            alias.scale * o_ + alias.offset))
                    continue
                self.rec_tf[col_i + 1] = (alias.scale, alias.offset)   # read below, then converted
                var_name = real
            if var_name in self.out_slots[comp]:
                kind, i = self.out_slots[comp][var_name]
                cols_by_kind[kind].append(col_i + 1)
                idx_by_kind[kind].append(i)
            elif f"{comp}.{var_name}" in self.routes and var.causality == "input":
                # an input is recorded as the value it has at the row's time (its source's value now)
                kind, i, scale, offset = self.routes[f"{comp}.{var_name}"]
                self.rec_inputs.append((col_i + 1, self.bus[kind], i, scale, offset))
            elif var.causality in ("input", "parameter") and var.kind != "string":
                # an undriven input or a parameter cannot change during the run: read it once
                names, cols = self.rec_static_names.setdefault(comp, ([], []))
                names.append(var_name)
                cols.append(col_i + 1)
            else:
                names, cols = self.rec_extra.setdefault(comp, ([], []))
                names.append(var_name)
                cols.append(col_i + 1)
        for k in KINDS:
            if cols_by_kind[k]:
                self.rec_bus[k] = (np.asarray(cols_by_kind[k], np.intp), np.asarray(idx_by_kind[k], np.intp))
        self.integer_columns = integer_cols
        if spec.outputs.interval is None:
            self.record_every = 1
        else:
            self.record_every = max(1, int(round(spec.outputs.interval / spec.experiment.step)))

    # -- stepping helpers -----------------------------------------------------------------------
    @staticmethod
    def _gather(plan: _Plan) -> None:
        for bus, buf, pairs, scales, offsets in plan.small:
            if scales is None:
                for j, i in pairs:
                    buf[j] = bus[i]
            else:
                for j, i in pairs:
                    buf[j] = bus[i] * scales[j] + offsets[j]
        for bus, idx, buf, scale, offset in plan.gathers:
            np.take(bus, idx, out=buf)
            if scale is not None:
                buf *= scale
                buf += offset

    def _record(self, t: float) -> None:
        row = self.recorder.row()
        row[0] = t
        for k, (cols, idx) in self.rec_bus.items():
            row[cols] = self.bus[k][idx]
        for col, bus, i, scale, offset in self.rec_inputs:
            row[col] = bus[i] * scale + offset
        for col, value in self.rec_static:
            row[col] = value
        for comp, (names, cols) in self.rec_extra.items():
            for col, value in zip(cols, self.components[comp].get_values(names)):
                s, o = self.rec_tf.get(col, (1.0, 0.0))
                row[col] = float(value) * s + o if col in self.rec_tf else float(value)

    def _raise_nonfinite(self, step_done: int) -> None:
        """The error for a NaN/inf output after ``step_done`` steps (the row is already recorded)."""
        bad = self._nonfinite_output()
        t = self.spec.experiment.start + step_done * self.spec.experiment.step
        raise SimulationError(f"output {bad[0]} became {bad[1]} at t={t:.6g} s (step {step_done}); "
                              "the run stopped there", component=bad[0].split(".")[0], time=t, step=step_done)

    def _nonfinite_output(self) -> tuple[str, float] | None:
        real = self.bus["real"][: self.n_component_real_outputs]
        bad = np.flatnonzero(~np.isfinite(real))
        if not bad.size:
            return None
        i = int(bad[0])
        for comp, slots in self.out_slots.items():
            for var, (kind, j) in slots.items():
                if kind == "real" and j == i:
                    return f"{comp}.{var}", float(real[i])
        return f"bus[{i}]", float(real[i])

    INIT_MAX_PASSES = 100

    def _propagate_initial_values(self, order: list[_Plan]) -> None:
        """Set inputs / read outputs along the order until the bus stops changing.

        An acyclic chain settles after as many passes as it has components; an algebraic loop
        (direct feedthrough both ways) is iterated to its fixed point, so the result does not
        depend on how many components the system happens to have.
        """
        previous = {k: v.copy() for k, v in self.bus.items()}
        for n_pass in range(1, self.INIT_MAX_PASSES + 1):
            for plan in order:
                self._gather(plan)
                plan.component.write_inputs()
                plan.component.read_outputs()
            if n_pass >= len(order) and all(np.array_equal(self.bus[k], previous[k], equal_nan=True)
                                            for k in self.bus):
                self.init_passes = n_pass
                return
            for k in self.bus:
                previous[k][:] = self.bus[k]
        self.init_passes = self.INIT_MAX_PASSES
        import logging
        logging.getLogger("cosim").warning(
            "initial values did not settle after %d passes (an algebraic loop that does not converge?); "
            "starting from the last pass", self.INIT_MAX_PASSES)

    # -- the run --------------------------------------------------------------------------------
    def run(self) -> Result:
        spec = self.spec
        exp = spec.experiment
        t0, h, n_steps = exp.start, exp.step, exp.n_steps
        stop = t0 + n_steps * h
        wall0 = _time.perf_counter()
        step_done = 0
        self.recorder = None
        for old in (self.out_dir / f"{self.result_name}.json", self.out_dir / f"{self.result_name}.csv"):
            old.unlink(missing_ok=True)   # a failure before the first row must not leave an old result behind
        try:
            self._create_components()
            for name in spec.components:
                self.components[name].instantiate(t0, stop)
            self._layout()
            self._recording_plan()
            csv_path = self.out_dir / f"{self.result_name}.csv"
            self.recorder = CsvRecorder(csv_path, self.columns, self.integer_columns)
            self.recorder.start(self._metadata())
            order = [self.plans[n] for n in self.resolved.order]

            # ---- initialization (FMI 2 §4.2.4, FMI 3 §4.2.1 state machines) ----
            for name in spec.components:
                values = self.resolved.start_values.get(name, {})
                if values:
                    self.components[name].set_start_values(values)
            for name in spec.components:
                self.components[name].enter_initialization()
            self.external.apply(0, self.bus["real"])
            self.external.apply_constants(self.bus["real"])
            for plan in order:
                plan.component.read_outputs()
            self._propagate_initial_values(order)
            for plan in order:
                plan.component.exit_initialization()
            for plan in order:
                plan.component.read_outputs()
            bad = self._nonfinite_output()
            if bad:
                raise SimulationError(f"output {bad[0]} is {bad[1]} after initialization (t={t0:g} s); "
                                      "check its parameters and start values", component=bad[0].split('.')[0],
                                      time=t0, step=0)
            for comp, (names, cols) in self.rec_static_names.items():
                for col, v in zip(cols, self.components[comp].get_values(names)):
                    s, o = self.rec_tf.get(col, (1.0, 0.0))
                    self.rec_static.append((col, float(v) * s + o if col in self.rec_tf else float(v)))
            self._record(t0)

            # ---- stepping ----
            jacobi = exp.algorithm == "jacobi"
            multirate = any(p.k != 1 for p in order)
            gather = self._gather
            external = self.external
            bus_real = self.bus["real"]
            real_out = bus_real[: self.n_component_real_outputs]
            record_every = self.record_every
            progress = self.progress
            isfinite = math.isfinite
            has_external = bool(external.sources)
            kernel = KernelLoop.create(self) if n_steps else None
            self.used_kernel = kernel is not None
            n = 0
            while kernel is not None and n < n_steps:   # the compiled loop, in chunks of steps
                count = min(KERNEL_CHUNK, n_steps - n)
                res = kernel.run(n, count)
                if res.rows:
                    self.recorder.extend(kernel.rows[: res.rows])
                if res.what == FAIL_NONFINITE:
                    step_done = res.steps_done
                    self._raise_nonfinite(step_done)
                if res.what:
                    step_done = res.step
                    kernel.raise_failure(res)
                step_done = res.steps_done
                n += count
                if progress is not None:
                    progress(step_done, n_steps, _time.perf_counter() - wall0)
            for n in range(n_steps if kernel is None else 0):
                t = t0 + n * h
                if has_external:
                    external.apply(n, bus_real)
                due = [p for p in order if n % p.k == 0] if multirate else order
                if jacobi:
                    for p in due:
                        gather(p)
                        p.component.write_inputs()
                    for p in due:
                        p.component.do_step(t, p.k * h)
                        p.component.read_outputs()
                else:
                    for p in due:
                        gather(p)
                        c = p.component
                        c.write_inputs()
                        c.do_step(t, p.k * h)
                        c.read_outputs()
                step_done = n + 1
                if not isfinite(real_out @ real_out):   # any NaN/inf (overflow is re-checked below)
                    if self._nonfinite_output():
                        external.apply(step_done, bus_real)
                        self._record(t0 + step_done * h)
                        self._raise_nonfinite(step_done)
                if step_done % record_every == 0:
                    external.apply(step_done, bus_real)
                    self._record(t0 + step_done * h)
                if progress is not None and (step_done & 1023) == 0:
                    progress(step_done, n_steps, _time.perf_counter() - wall0)
        except (SimulationError, KeyboardInterrupt) as exc:
            wall = _time.perf_counter() - wall0
            if isinstance(exc, SimulationError) and exc.step is None:
                exc.step = step_done + 1
                exc.args = (f"{exc.args[0]} (step {step_done + 1} of {n_steps})",)
            if self.recorder is not None:
                self.recorder.finish(complete=False, error=str(exc) or type(exc).__name__,
                                     steps_done=step_done, last_time=t0 + step_done * h, wall_time_s=wall,
                                     stepping="compiled" if getattr(self, "used_kernel", False) else "python")
                if isinstance(exc, SimulationError):
                    exc.result_path = str(self.recorder.csv_path)
                    exc.args = (f"{exc.args[0]}; results so far kept in {exc.result_path} (marked incomplete)",)
            raise
        except BaseException as exc:
            if self.recorder is not None:
                self.recorder.finish(complete=False, error=f"{type(exc).__name__}: {exc}", steps_done=step_done,
                                     last_time=t0 + step_done * h, wall_time_s=_time.perf_counter() - wall0)
            raise
        finally:
            for comp in self.components.values():
                comp.terminate()
        wall = _time.perf_counter() - wall0
        if progress is not None:
            progress(n_steps, n_steps, wall)
        meta = self.recorder.finish(complete=True, steps_done=n_steps, last_time=stop, wall_time_s=wall,
                                    init_passes=getattr(self, "init_passes", None),
                                    stepping="compiled" if getattr(self, "used_kernel", False) else "python")
        return Result(self.recorder.csv_path, meta)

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
            "record_every": self.record_every,
            "components": comps,
            "connections": [{"from": c.source, "to": c.target, "scale": c.scale, "offset": c.offset}
                            for c in spec.connections],
            "effective_connections": [{"from": c.source, "to": c.target, "scale": c.scale, "offset": c.offset}
                                      for c in self.resolved.connections],
            "inputs": [{"file": str(t.file) if t.file else None, "map": t.mapping, "interpolation": t.interpolation,
                        "constant": t.constant, "to": t.target} for t in spec.inputs],
        }
