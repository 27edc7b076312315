"""The compiled stepping loop: the master's fixed-step loop in C for systems of CS FMUs.

``Execution`` uses it when every component is an in-process FMI 2 / FMI 3 co-simulation FMU
exchanging real values only, and every recorded column comes from the bus; otherwise (Model
Exchange, isolation, Python components, integer/boolean signals) the Python loop runs. Both do
the same operations in the same order and give bit-identical results (tested). Python still owns
initialization, CSV formatting, progress and error messages; the kernel runs chunks of steps.
Set ``COSIM_KERNEL=0`` to force the Python loop.
"""

from __future__ import annotations

import ctypes
import logging
import os
from ctypes import POINTER, Structure, c_double, c_int, c_long, c_void_p
from pathlib import Path

import numpy as np

from ..errors import CosimError

SOURCE = Path(__file__).with_name("kernel.c")
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off"]
CHUNK = 4096

FAIL_SET, FAIL_STEP, FAIL_GET, FAIL_TERMINATE, FAIL_NONFINITE = 1, 2, 3, 4, 5

log = logging.getLogger("cosim.kernel")


class KComp(Structure):
    _fields_ = [("fmi", c_int), ("k", c_int), ("instance", c_void_p),
                ("set_real", c_void_p), ("get_real", c_void_p), ("do_step", c_void_p),
                ("n_in", c_long), ("in_vr", c_void_p), ("in_buf", c_void_p), ("in_src", c_void_p),
                ("in_scale", c_void_p), ("in_offset", c_void_p), ("in_affine", c_int),
                ("n_out", c_long), ("out_vr", c_void_p), ("out_buf", c_void_p)]


class KResult(Structure):
    _fields_ = [("what", c_int), ("comp", c_int), ("status", c_int), ("step", c_long),
                ("steps_done", c_long), ("rows", c_long)]


_LIB = None
_LOAD_FAILED = False


def library():
    """The compiled kernel, or None when disabled or no compiler is available."""
    global _LIB, _LOAD_FAILED
    if os.environ.get("COSIM_KERNEL", "1") == "0" or _LOAD_FAILED:
        return None
    if _LIB is None:
        try:
            from ..native import compile_shared
            path = compile_shared(SOURCE, "cosim_kernel", CFLAGS, subdir="kernel")
            lib = ctypes.CDLL(str(path))
        except (CosimError, OSError) as exc:
            _LOAD_FAILED = True
            log.info("compiled stepping loop unavailable (%s); using the Python loop", exc)
            return None
        fn = lib.cosim_kernel_run
        fn.restype = c_int
        fn.argtypes = [POINTER(KComp), c_void_p, c_long, c_int, c_void_p, c_long, c_double, c_double, c_long,
                       c_long, c_long, c_void_p, c_void_p, c_long, c_long, c_void_p, c_void_p, c_void_p,
                       c_void_p, c_void_p, POINTER(KResult)]
        _LIB = lib
    return _LIB


def _addr(fn) -> int:
    return ctypes.cast(fn, c_void_p).value


class KernelLoop:
    """The C loop bound to one Execution's components, bus and recording plan."""

    @classmethod
    def create(cls, execution) -> "KernelLoop | None":
        from ..components import Fmi2Component, Fmi3Component
        ex = execution
        if any(type(c) not in (Fmi2Component, Fmi3Component) for c in ex.components.values()):
            return None
        for c in ex.components.values():
            if any(c.in_vars[k] or c.out_vars[k] for k in ("int", "bool")):
                return None
        if ex.rec_extra or set(ex.rec_bus) - {"real"}:
            return None
        if any(bus is not ex.bus["real"] for _, bus, _, _, _ in ex.rec_inputs):
            return None
        lib = library()
        if lib is None:
            return None
        return cls(ex, lib)

    def __init__(self, ex, lib) -> None:
        self.ex = ex
        self.lib = lib
        self.names = list(ex.components)
        self.keep: list = []   # arrays the C structs point into
        comps = (KComp * len(self.names))()
        for i, name in enumerate(self.names):
            comp = ex.components[name]
            plan = ex.plans[name]
            kc = comps[i]
            kc.fmi = comp.fmi_major
            kc.k = plan.k
            kc.instance = comp.instance
            fn = comp._fn
            if comp.fmi_major == 2:
                kc.set_real, kc.get_real, kc.do_step = (_addr(fn["fmi2SetReal"]), _addr(fn["fmi2GetReal"]),
                                                        _addr(fn["fmi2DoStep"]))
            else:
                kc.set_real, kc.get_real, kc.do_step = (_addr(fn["fmi3SetFloat64"]), _addr(fn["fmi3GetFloat64"]),
                                                        _addr(fn["fmi3DoStep"]))
            src, scale, offset, affine = self._inputs_of(plan, comp)
            kc.n_in = len(comp.in_vars["real"])
            in_vr = np.array([v.value_reference for v in comp.in_vars["real"]] or [0], np.uint32)
            out_vr = np.array([v.value_reference for v in comp.out_vars["real"]] or [0], np.uint32)
            self.keep += [in_vr, out_vr, src, scale, offset]
            kc.in_vr, kc.in_buf = in_vr.ctypes.data, comp.in_buf["real"].ctypes.data
            kc.in_src, kc.in_scale, kc.in_offset, kc.in_affine = (src.ctypes.data, scale.ctypes.data,
                                                                  offset.ctypes.data, int(affine))
            kc.n_out = len(comp.out_vars["real"])
            kc.out_vr, kc.out_buf = out_vr.ctypes.data, comp.out_buf["real"].ctypes.data
        self.comps = comps
        self.order = np.array([self.names.index(n) for n in ex.resolved.order], np.int32)
        # recording plan: column j+1 of a row is bus[src[j]] (times scale, plus offset where affine)
        n_cols = len(ex.columns)
        rec_src = np.zeros(max(1, n_cols), np.int64)
        rec_scale = np.ones(max(1, n_cols))
        rec_offset = np.zeros(max(1, n_cols))
        rec_affine = np.zeros(max(1, n_cols), np.int32)
        if "real" in ex.rec_bus:
            cols, idx = ex.rec_bus["real"]
            rec_src[cols - 1] = idx
        for col, _bus, i, s, o in ex.rec_inputs:
            rec_src[col - 1], rec_scale[col - 1], rec_offset[col - 1], rec_affine[col - 1] = i, s, o, 1
        for col, value in ex.rec_static:   # constant columns: offset holds the value, flag 2
            rec_offset[col - 1], rec_affine[col - 1] = value, 2
        self.rec = (rec_src, rec_scale, rec_offset, rec_affine)
        self.n_cols = n_cols
        ext = ex.external
        self.ext_idx = (np.concatenate([idx for _, idx in ext.sources]).astype(np.int64)
                        if ext.sources else np.zeros(1, np.int64))
        self.n_ext = int(sum(len(idx) for _, idx in ext.sources))
        self.rows = np.empty((CHUNK // ex.record_every + 2, n_cols + 1))
        self.result = KResult()

    @staticmethod
    def _inputs_of(plan, comp):
        n = len(comp.in_vars["real"])
        src = np.zeros(max(1, n), np.int64)
        scale = np.ones(max(1, n))
        offset = np.zeros(max(1, n))
        affine = False
        for bus, buf, pairs, scales, offsets in plan.small:
            for j, i in pairs:
                src[j] = i
            if scales is not None:
                scale[:n], offset[:n], affine = scales, offsets, True
        for bus, idx, buf, sc, of in plan.gathers:
            src[:n] = idx
            if sc is not None:
                scale[:n], offset[:n], affine = sc, of, True
        return src, scale, offset, affine

    def external_rows(self, n_first: int, count: int) -> np.ndarray:
        """Input values at steps n_first .. n_first + count (count + 1 rows), as the Python loop has them."""
        ext = self.ex.external
        if not ext.sources:
            return np.zeros((1, 1))
        times = ext.t0 + ext.h * np.arange(n_first, n_first + count + 1, dtype=float)
        return np.ascontiguousarray(np.hstack([src.sample(times) for src, _ in ext.sources]))

    def run(self, n_first: int, count: int) -> KResult:
        ex = self.ex
        exp = ex.spec.experiment
        ext_values = self.external_rows(n_first, count)
        rec_src, rec_scale, rec_offset, rec_affine = self.rec
        self.lib.cosim_kernel_run(
            self.comps, self.order.ctypes.data, len(self.order), int(exp.algorithm == "jacobi"),
            ex.bus["real"].ctypes.data, ex.n_component_real_outputs, exp.start, exp.step, n_first, count,
            self.n_ext, self.ext_idx.ctypes.data, ext_values.ctypes.data, ex.record_every, self.n_cols,
            rec_src.ctypes.data, rec_scale.ctypes.data, rec_offset.ctypes.data, rec_affine.ctypes.data,
            self.rows.ctypes.data, ctypes.byref(self.result))
        return self.result

    def raise_failure(self, res: KResult) -> None:
        """Turn a failed chunk into the same SimulationError the Python loop raises."""
        ex = self.ex
        exp = ex.spec.experiment
        if res.what == FAIL_NONFINITE:
            return   # the caller reports it from the bus, as the Python loop does
        comp = ex.components[self.names[res.comp]]
        t = exp.start + res.step * exp.step
        comp.sim_time = t
        h = ex.plans[self.names[res.comp]].k * exp.step
        v2 = comp.fmi_major == 2
        if res.what == FAIL_SET:
            comp._check(res.status, "fmi2SetReal" if v2 else "fmi3SetFloat64",
                        f" ({', '.join(v.name for v in comp.in_vars['real'])})")
        elif res.what == FAIL_STEP:
            comp._check(res.status, "fmi2DoStep" if v2 else "fmi3DoStep", f"(t={t:.6g}, h={h:.6g})")
        elif res.what == FAIL_GET:
            comp._check(res.status, "fmi2GetReal" if v2 else "fmi3GetFloat64")
        elif res.what == FAIL_TERMINATE:
            raise comp.fail(f"component {comp.name!r} asked to terminate the simulation at t={t + h:.6g} s"
                            f"{comp._last_message()}")
        raise comp.fail(f"component {comp.name!r}: the compiled stepping loop failed (code {res.what})")
