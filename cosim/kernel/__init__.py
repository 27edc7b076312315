"""The compiled stepping loop: the master's fixed-step loop in C for systems of CS and rk4 ME FMUs.

``KernelLoop.create(plan, components, bus, external, once_values)`` binds it when every component
offers ``Component.native_stepping()`` (in-process FMI 2 / FMI 3 co-simulation FMUs) or
``Component.native_me(step)`` (in-process Model Exchange FMUs under ``solver = "rk4"``), every
input is real, outputs are real (Model Exchange components may also have integer and boolean ones)
and every recorded column comes from the bus or is read once; otherwise (CVODE, isolation, Python
components, integer/boolean inputs, Float32, other integer widths, texts, 64-bit integer columns) the
Python loop runs. Everything the C loop does comes from the :class:`cosim.plan.StepPlan` and from
those two descriptions; it reports FMI failures through the component's public ``raise_status``.
FMI 3 values go through guarded buffers (cosim.transfer): an FMU that writes past the values its
model description declares stops the chunk (FAIL_OVERRUN) before the bus is touched.

A Model Exchange component's step runs in C (``me_step.h``, the same operations as cosim/me.py's
``do_step``) until it needs Python: an event to locate or handle, a status to act on. The chunk
then ends (``FAIL_ME``); the component's ``resume_step`` goes on from that point and the master
finishes the step in Python (``PythonLoop.complete_step``) before the next chunk. Both loops give
bit-identical results (tested). Set ``COSIM_KERNEL=0`` to force the Python loop.
"""

from __future__ import annotations

import ctypes
import logging
import os
from ctypes import POINTER, Structure, c_double, c_int, c_long, c_void_p
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import CosimError
from ..fmitypes import BUS_DTYPE
from ..me import NativeMe
from ..transfer import CHECK_BYTES, GuardedBuffer, overrun_message

SOURCE = Path(__file__).with_name("kernel.c")
HEADERS = (Path(__file__).with_name("me_step.h"),)   # included by kernel.c (part of the build's hash)
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off"]
CHUNK = 4096   # the most steps per call (bounds the row buffer)

FAIL_SET, FAIL_STEP, FAIL_GET, FAIL_TERMINATE, FAIL_NONFINITE, FAIL_BOUNDS = 1, 2, 3, 4, 5, 6
FAIL_ME, FAIL_GET_INT, FAIL_GET_BOOL, FAIL_OVERRUN = 7, 8, 9, 10
#: the FMI function each failure code stands for, by FMI major version
FUNCTIONS = {FAIL_SET: {2: "fmi2SetReal", 3: "fmi3SetFloat64"}, FAIL_STEP: {2: "fmi2DoStep", 3: "fmi3DoStep"},
             FAIL_GET: {2: "fmi2GetReal", 3: "fmi3GetFloat64"},
             FAIL_GET_INT: {2: "fmi2GetInteger", 3: "fmi3GetInt32"},
             FAIL_GET_BOOL: {2: "fmi2GetBoolean", 3: "fmi3GetBoolean"}}
#: the bus kinds as numbered in KPlan.rec_kind
REC_KINDS = ("real", "int", "bool")

log = logging.getLogger("cosim.kernel")


class KMe(Structure):
    _fields_ = [("fmi", c_int), ("instance", c_void_p),
                ("set_time", c_void_p), ("set_x", c_void_p), ("get_dx", c_void_p), ("get_z", c_void_p),
                ("completed", c_void_p), ("nx", c_long), ("nz", c_long), ("needs_completed", c_int),
                ("dt", c_double), ("diverged", c_double), ("x", c_void_p), ("xa", c_void_p), ("xs", c_void_p), ("k", c_void_p),
                ("z", c_void_p), ("zpos", c_void_p), ("enter_flag", c_void_p), ("term_flag", c_void_p),
                ("next_event", c_double), ("substeps", c_long), ("reason", c_int), ("status", c_int * 3),
                ("time", c_double), ("t0", c_double), ("t1", c_double)]


class KComp(Structure):
    _fields_ = [("fmi", c_int), ("k", c_int), ("instance", c_void_p),
                ("set_real", c_void_p), ("get_real", c_void_p), ("do_step", c_void_p),
                ("n_in", c_long), ("in_vr", c_void_p), ("in_buf", c_void_p), ("in_src", c_void_p),
                ("in_scale", c_void_p), ("in_offset", c_void_p), ("in_affine", c_int),
                ("n_out", c_long), ("out_vr", c_void_p), ("out_buf", c_void_p),
                ("get_int", c_void_p), ("get_bool", c_void_p), ("n_out_int", c_long), ("n_out_bool", c_long),
                ("out_vr_int", c_void_p), ("out_vr_bool", c_void_p), ("out_buf_int", c_void_p),
                ("out_buf_bool", c_void_p), ("bool_tmp", c_void_p), ("me", POINTER(KMe)),
                ("n_in_vr", c_long), ("n_out_vr", c_long), ("out_stage", c_void_p), ("out_check", c_void_p),
                ("check_len", c_long), ("int_tmp", c_void_p)]


class KPlan(Structure):
    _fields_ = [("comps", c_void_p), ("order", c_void_p), ("n_order", c_long), ("jacobi", c_int),
                ("bus", c_void_p), ("n_check", c_long), ("t0", c_double), ("h", c_double),
                ("n_ext", c_long), ("ext_idx", c_void_p),
                ("record_every", c_long), ("n_cols", c_long), ("rec_src", c_void_p), ("rec_scale", c_void_p),
                ("rec_offset", c_void_p), ("rec_affine", c_void_p), ("rec_kind", c_void_p),
                ("bus_int", c_void_p), ("bus_bool", c_void_p),
                ("n_bounded", c_long), ("bound_idx", c_void_p), ("bound_lo", c_void_p), ("bound_hi", c_void_p)]


class KResult(Structure):
    _fields_ = [("what", c_int), ("comp", c_int), ("status", c_int), ("step", c_long),
                ("steps_done", c_long), ("rows", c_long)]


_LIB = None
_LOAD_FAILED = False


def library():
    """The compiled kernel, or None when disabled (COSIM_KERNEL=0) or it cannot be built (a warning)."""
    global _LIB, _LOAD_FAILED
    if os.environ.get("COSIM_KERNEL", "1") == "0" or _LOAD_FAILED:
        return None
    if _LIB is None:
        try:
            from ..native import compile_shared
            # COSIM_KERNEL_CFLAGS: extra flags, e.g. "-fsanitize=address" for the memory checks of the tests
            flags = CFLAGS + os.environ.get("COSIM_KERNEL_CFLAGS", "").split()
            path = compile_shared(SOURCE, "cosim_kernel", flags, subdir="kernel", include_dirs=[SOURCE.parent],
                                  extra_hash=b"".join(h.read_bytes() for h in HEADERS))
            lib = ctypes.CDLL(str(path))
        except (CosimError, OSError) as exc:
            _LOAD_FAILED = True
            log.warning("the compiled stepping loop is unavailable: %s; falling back to the Python loop, "
                        "~100x slower", exc)
            return None
        fn = lib.cosim_kernel_run
        fn.restype = c_int
        fn.argtypes = [POINTER(KPlan), c_long, c_long, c_void_p, c_void_p, POINTER(KResult)]
        _LIB = lib
    return _LIB


def _array(values, dtype) -> np.ndarray:
    """A C-contiguous array with at least one element (C gets a valid pointer even when empty)."""
    a = np.ascontiguousarray(values, dtype)
    return a if a.size else np.zeros(1, dtype)


def native_of(plan, cp, component):
    """The component's description for the C loop: NativeMe (Model Exchange, rk4), NativeStepping or None."""
    me = component.native_me(cp.step_multiple * plan.step)
    return me if me is not None else component.native_stepping()


def eligible(plan, components: Mapping) -> bool:
    """Whether the compiled loop can run this plan (see the module docstring)."""
    if plan.n_steps == 0:
        return False
    for cp in plan.components:
        native = native_of(plan, cp, components[cp.name])
        if native is None or set(cp.inputs) - {"real"} or not _kernel_types(cp, native.fmi_major):
            return False
        if any(cp.outputs[k] for k in ("int", "bool")) and not isinstance(native, NativeMe):
            return False   # integer/boolean outputs: only the Model Exchange description has their getters
    return all((r.source == "once" or (r.source == "bus" and r.kind in REC_KINDS)) and r.format in ("real", "int")
               for r in plan.record)


def _kernel_types(cp, fmi_major: int) -> bool:
    """Only the types the C loop's calls move: Float64/Real (scalars and arrays), and for Model Exchange
    integer and boolean outputs scalar Int32 / Integer / FMI 2 Enumeration and Boolean (Float32 and
    other widths are converted in Python)."""
    if any(cp.outputs[k] for k in ("uint", "string", "binary")):
        return False
    real = list(cp.outputs["real"]) + (list(cp.inputs["real"].variables) if "real" in cp.inputs else [])
    if any(v.type not in ("Real", "Float64") for v in real):
        return False
    getters = ("Integer", "Enumeration", "Boolean") if fmi_major == 2 else ("Int32", "Boolean")
    return all(v.type in getters and not v.is_array for k in ("int", "bool") for v in cp.outputs[k])


class KernelLoop:
    """The C loop bound to one run: the plan's arrays, the components' entry points, the bus."""

    @classmethod
    def create(cls, plan, components: Mapping, bus: Mapping[str, np.ndarray], external,
               once_values: Mapping[int, float]) -> "KernelLoop | None":
        """The loop, or None if the plan needs the Python loop or no kernel is available."""
        if not eligible(plan, components):
            return None
        lib = library()
        if lib is None:
            return None
        return cls(plan, components, bus, external, once_values, lib)

    def __init__(self, plan, components: Mapping, bus: Mapping[str, np.ndarray], external,
                 once_values: Mapping[int, float], lib) -> None:
        self.plan = plan
        self.lib = lib
        self.components = [components[cp.name] for cp in plan.components]
        self.bus = bus
        self.external = external
        self.keep: list = list(bus.values())   # every array the C structs point into
        comps = (KComp * len(plan.components))()
        self.me: list[KMe | None] = []          # per component: its Model Exchange state, or None
        for kc, cp, comp in zip(comps, plan.components, self.components, strict=True):
            self.me.append(self._bind_component(kc, cp, native_of(plan, cp, comp)))
        self.comps = comps
        self.kplan = self._kplan(once_values)
        self.rows = np.empty((CHUNK // plan.record_every + 2, len(plan.columns)))
        self.result = KResult()

    def _ptr(self, values, dtype) -> int:
        a = _array(values, dtype)
        self.keep.append(a)
        return a.ctypes.data

    def _bind_component(self, kc: KComp, cp, native) -> KMe | None:
        kc.fmi, kc.k, kc.instance = native.fmi_major, cp.step_multiple, native.instance
        kc.set_real, kc.get_real = native.set_real, native.get_real
        route = cp.inputs.get("real")
        guarded = native.fmi_major == 3   # FMI 3: the FMU reads and writes guarded buffers (cosim.transfer)
        if route is not None:
            kc.n_in, kc.n_in_vr = len(route.sources), len(route.variables)
            kc.in_vr = self._ptr([v.value_reference for v in route.variables], np.uint32)
            kc.in_buf = self._guarded(kc.n_in) if guarded else self._ptr(np.zeros(kc.n_in), np.float64)
            kc.in_src = self._ptr(route.sources, np.int64)
            kc.in_scale, kc.in_offset = self._ptr(route.scales, np.float64), self._ptr(route.offsets, np.float64)
            kc.in_affine = int(route.affine)
        outs = cp.outputs["real"]
        kc.n_out, kc.n_out_vr = sum(v.size for v in outs), len(outs)
        kc.out_vr = self._ptr([v.value_reference for v in outs], np.uint32)
        kc.out_buf = self.bus["real"][cp.output_slice("real")].ctypes.data if outs else self._ptr([0.0], np.float64)
        if guarded and kc.n_out:
            kc.out_stage = self._guarded(kc.n_out)
            kc.out_check, kc.check_len = kc.out_stage + 8 * kc.n_out, CHECK_BYTES
        if not isinstance(native, NativeMe):
            kc.do_step = native.do_step
            return None
        kc.get_int, kc.get_bool = native.get_integer, native.get_boolean
        for kind, n_field, vr_field, buf_field in (("int", "n_out_int", "out_vr_int", "out_buf_int"),
                                                   ("bool", "n_out_bool", "out_vr_bool", "out_buf_bool")):
            outs = cp.outputs[kind]
            setattr(kc, n_field, len(outs))
            setattr(kc, vr_field, self._ptr([v.value_reference for v in outs], np.uint32))
            setattr(kc, buf_field, self.bus[kind][cp.output_slice(kind)].ctypes.data if outs
                    else self._ptr([0], BUS_DTYPE[kind]))
        kc.bool_tmp = self._ptr(np.zeros(len(cp.outputs["bool"])), np.bool_)
        kc.int_tmp = self._ptr(np.zeros(len(cp.outputs["int"])), np.int32)
        me = KMe(fmi=native.fmi_major, instance=native.instance, set_time=native.set_time, set_x=native.set_states,
                 get_dx=native.get_derivatives, get_z=native.get_event_indicators,
                 completed=native.completed_integrator_step, nx=native.n_states, nz=native.n_indicators,
                 needs_completed=int(native.needs_completed), dt=native.substep, diverged=native.diverged,
                 x=native.states,
                 xa=native.substep_start, xs=native.stage, k=native.derivatives, z=native.indicators,
                 zpos=native.domains, enter_flag=native.enter_flag, term_flag=native.terminate_flag)
        kc.me = ctypes.pointer(me)
        return me

    def _guarded(self, n: int) -> int:
        guard = GuardedBuffer(np.float64, n)
        self.keep.append(guard)
        return guard.address

    def _kplan(self, once_values: Mapping[int, float]) -> KPlan:
        plan = self.plan
        n_cols = len(plan.record)
        src, scale, offset = np.zeros(n_cols, np.int64), np.ones(n_cols), np.zeros(n_cols)
        affine, kinds = np.zeros(n_cols, np.int32), np.zeros(n_cols, np.int32)
        for j, r in enumerate(plan.record):
            if r.source == "once":   # constant columns: offset holds the value, flag 2
                offset[j], affine[j] = once_values[r.column], 2
            else:
                src[j], scale[j], offset[j], affine[j] = r.index, r.scale, r.offset, int(r.affine)
                kinds[j] = REC_KINDS.index(r.kind)
        active = plan.bounds.active
        kp = KPlan()
        kp.comps, kp.order, kp.n_order = ctypes.addressof(self.comps), self._ptr(plan.order, np.int32), len(plan.order)
        kp.jacobi, kp.bus, kp.n_check = int(plan.jacobi), self.bus["real"].ctypes.data, plan.n_real_outputs
        kp.t0, kp.h = plan.start, plan.step
        ext_idx = [i for feed in plan.external.csv for i in feed.bus_index]
        kp.n_ext, kp.ext_idx = len(ext_idx), self._ptr(ext_idx, np.int64)
        kp.record_every, kp.n_cols = plan.record_every, n_cols
        kp.rec_src, kp.rec_scale = self._ptr(src, np.int64), self._ptr(scale, np.float64)
        kp.rec_offset, kp.rec_affine = self._ptr(offset, np.float64), self._ptr(affine, np.int32)
        kp.rec_kind = self._ptr(kinds, np.int32)
        kp.bus_int, kp.bus_bool = self._ptr(self.bus["int"], np.int64), self._ptr(self.bus["bool"], np.int32)
        kp.n_bounded, kp.bound_idx = len(active), self._ptr(active, np.int64)
        kp.bound_lo = self._ptr(plan.bounds.lower[active], np.float64)
        kp.bound_hi = self._ptr(plan.bounds.upper[active], np.float64)
        return kp

    def external_rows(self, n_first: int, count: int) -> np.ndarray:
        """Input values at steps n_first .. n_first + count (count + 1 rows), as the Python loop has them."""
        ext = self.external
        if not ext.sources:
            return np.zeros((1, 1))
        times = ext.t0 + ext.h * np.arange(n_first, n_first + count + 1, dtype=float)
        return np.ascontiguousarray(np.hstack([src.sample(times) for src, _ in ext.sources]))

    def run(self, n_first: int, count: int) -> KResult:
        """Steps n_first .. n_first + count - 1 (count <= CHUNK); rows recorded land in ``self.rows``."""
        ext_values = self.external_rows(n_first, count)
        for comp, me in zip(self.components, self.me, strict=True):
            if me is not None:   # events are handled in Python: its next time event is current here
                me.next_event = comp.next_event_time
        self.lib.cosim_kernel_run(ctypes.byref(self.kplan), n_first, count, ext_values.ctypes.data,
                                  self.rows.ctypes.data, ctypes.byref(self.result))
        for comp, me in zip(self.components, self.me, strict=True):
            if me is not None and me.substeps:
                comp.n_substeps += me.substeps
                me.substeps = 0
        return self.result

    def component_of(self, res: KResult):
        return self.components[res.comp]

    def python_times(self, n: int, index: int, phase: str) -> None:
        """Give every component the ``sim_time`` the Python loop would have given it when component
        ``index`` stopped in step n, in ``phase`` "write" (inputs), "step" or "read" (outputs)."""
        plan = self.plan
        due = plan.due(n)
        done = set() if plan.jacobi and phase == "write" else set(due[:due.index(index)])
        if phase == "read":
            done.add(index)
        for i, (cp, comp) in enumerate(zip(plan.components, self.components, strict=True)):
            k = cp.step_multiple
            if i in done:
                comp.sim_time = plan.time(n) + k * plan.step
            elif n > 0:
                comp.sim_time = plan.time((n - 1) // k * k) + k * plan.step

    def resume(self, res: KResult) -> None:
        """A Model Exchange component stopped (FAIL_ME): its ``resume_step`` finishes its step (or raises)."""
        from ..me import NATIVE_STOPS
        plan = self.plan
        me = self.me[res.comp]
        assert me is not None
        comp = self.components[res.comp]
        stop = NATIVE_STOPS[me.reason - 1]
        self.python_times(res.step, res.comp, "write" if stop == "inputs" else "step")
        comp.resume_step(plan.time(res.step), plan.components[res.comp].step_multiple * plan.step, stop,
                         tuple(me.status), me.time, me.t0, me.t1)

    def raise_failure(self, res: KResult) -> None:
        """Have the failing component raise what the status of its FMI call means (as in the Python loop).

        For a Discard from doStep that is a TerminationRequested if the FMU asked to end the
        simulation (the adapter knows); FAIL_TERMINATE and the output checks are the caller's.
        """
        plan = self.plan
        comp = self.components[res.comp]
        cp = plan.components[res.comp]
        t = plan.time(res.step)
        h = cp.step_multiple * plan.step
        self.python_times(res.step, res.comp, {FAIL_SET: "write", FAIL_STEP: "step"}.get(res.what, "read"))
        fmi = self.comps[res.comp].fmi
        names = {FAIL_SET: cp.inputs["real"].variables if "real" in cp.inputs else (), FAIL_GET: cp.outputs["real"],
                 FAIL_GET_INT: cp.outputs["int"], FAIL_GET_BOOL: cp.outputs["bool"]}.get(res.what, ())
        detail = f"(t={t:.6g}, h={h:.6g})" if res.what == FAIL_STEP else \
            f" ({', '.join(v.name for v in names)})" if names else ""
        if res.what == FAIL_OVERRUN:
            outs = cp.outputs["real"]
            raise comp.fail(overrun_message(comp.name, FUNCTIONS[FAIL_GET][fmi],
                                            f" ({', '.join(v.name for v in outs)})", sum(v.size for v in outs)))
        if res.what in FUNCTIONS:
            comp.raise_status(res.status, FUNCTIONS[res.what][fmi], detail,
                              step=(t, h) if res.what == FAIL_STEP else None)
        raise comp.fail(f"component {comp.name!r}: the compiled stepping loop failed (code {res.what}, "
                        f"status {res.status})")
