"""Typed transfer between the master's bus and an FMU: one call per FMI type, conversions, guarded memory.

``io_calls`` turns the variables an adapter exchanges (per bus kind, ``cosim.fmitypes``) into
prebuilt calls ``(function, args, name, detail, before, after)``: one ``fmi2Get{T}`` /
``fmi3Set{T}`` per FMI type, moving every value of every variable of that type at once, with
nValues the total number of elements (FMI 3 arrays, sized from the model description and the
structural parameters). ``before`` (writes) converts the bus values into the FMI type's buffer,
checking ranges (cosim never wraps, clips or rounds silently: ``cosim.fmitypes``); ``after``
(reads) checks the buffer and converts into the bus. Both are None when the bus is the FMI buffer
(FMI 2 Real and Boolean: the hot path of the paper's systems stays one bare ctypes call).

Memory safety does not depend on the FMU (FMI 3): every buffer an FMU reads or writes is a
:class:`GuardedBuffer`, in memory of its own, sized from the model description, followed by slack
filled with a canary pattern and an inaccessible guard page. A binary that writes more values than
its model description declares (its arrays are larger, a structural parameter it ignored) writes
into the slack, which is checked after every read: a one-line error, cosim's memory untouched. A
write beyond the slack hits the guard page (SIGSEGV, which ``isolate = true`` turns into a clean
error) instead of anything cosim owns; reads past the end see the canary.
"""

from __future__ import annotations

import ctypes
import functools
import mmap
from ctypes import POINTER, c_char_p, c_size_t, c_uint, c_uint8, c_void_p
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from . import fmi
from .fmitypes import TYPES, TextTable

PAGE = mmap.PAGESIZE
CHECK_BYTES = 32          # slack checked after each call (a contiguous overrun always touches it first)
MIN_SLACK = 256           # at least this much slack before the guard page
_CANARY = b"\xa5" * CHECK_BYTES

Call = tuple   # (function, args, name, detail, before | None, after | None)

_libc: Any = None


def _mprotect(address: int, length: int) -> None:
    global _libc
    if _libc is None:
        _libc = ctypes.CDLL(None, use_errno=True)
        _libc.mprotect.argtypes = [c_void_p, c_size_t, ctypes.c_int]
        _libc.mprotect.restype = ctypes.c_int
    if _libc.mprotect(address, length, 0) != 0:   # PROT_NONE
        raise OSError(ctypes.get_errno(), "mprotect of a guard page failed")


class GuardedBuffer:
    """``n`` values of ``dtype`` at the start of private pages, then canary slack, then a guard page."""

    def __init__(self, dtype: Any, n: int) -> None:
        dtype = np.dtype(dtype)
        used = n * dtype.itemsize
        rw = -(-(used + MIN_SLACK) // PAGE) * PAGE
        self._mm = mmap.mmap(-1, rw + PAGE, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
        self._anchor = ctypes.c_char.from_buffer(self._mm)
        self.address = ctypes.addressof(self._anchor)
        _mprotect(self.address + rw, PAGE)
        self._mm[used:rw] = b"\xa5" * (rw - used)
        self.array = np.frombuffer(self._mm, dtype, count=n)
        self._check = np.frombuffer(self._mm, np.uint8, count=CHECK_BYTES, offset=used)
        self.n = n
        self.slack_bytes = rw - used

    def intact(self) -> bool:
        """False if something wrote past the ``n`` values (into the checked slack)."""
        return self._check.tobytes() == _CANARY

    def pointer(self, ctype: Any) -> Any:
        return ctypes.cast(self.address, POINTER(ctype))

    def ctypes_array(self, ctype: Any) -> Any:
        """A ctypes view of the values; it does not keep the pages alive: keep this buffer as long as it."""
        return (ctype * max(1, self.n)).from_address(self.address)


def vr_array(variables: Sequence[Any]) -> Any:
    return (c_uint * max(1, len(variables)))(*[v.value_reference for v in variables])


def _layout(variables: Sequence[Any]) -> list[int]:
    """The first element of each variable in a buffer holding them in order."""
    offsets, pos = [], 0
    for v in variables:
        offsets.append(pos)
        pos += v.size
    return offsets


def _selection(variables: Sequence[Any], offsets: Sequence[int]) -> slice | np.ndarray:
    """The elements of ``variables`` (at ``offsets``) in their kind's buffer: a slice when contiguous."""
    sizes = [v.size for v in variables]
    if offsets and all(offsets[i + 1] == offsets[i] + sizes[i] for i in range(len(offsets) - 1)):
        return slice(offsets[0], offsets[-1] + sizes[-1])   # consecutive (the usual case): no index array
    idx = np.concatenate([np.arange(o, o + n) for n, o in zip(sizes, offsets, strict=True)]) \
        if variables else np.zeros(0, np.intp)
    return idx.astype(np.intp)


def values_buffer(major: int, ctype: Any, n: int) -> tuple[Any, "GuardedBuffer | None"]:
    """A ctypes array of ``n`` values for one call outside the hot path (FMI 3: guarded; keep the guard)."""
    if major == 3:
        guard = GuardedBuffer(np.dtype(ctype) if ctype not in (c_char_p, c_void_p) else np.uintp, n)
        return guard.ctypes_array(ctype), guard
    return (ctype * max(1, n))(), None


def overrun_message(component: str, function: str, detail: str, n: int) -> str:
    return (f"component {component!r}: {function}{detail} wrote past the {n} value{'s' if n != 1 else ''} its "
            "model description declares: the binary's arrays are larger than its model description says (a model "
            "description that does not match its binary, or a structural parameter it ignored; re-export the "
            "FMU); the values landed in cosim's guard area, nothing else was overwritten")


class Group:
    """The variables of one kind that travel through one FMI type's get/set function."""

    def __init__(self, comp: Any, kind: str, fmi_type: str, variables: list, offsets: list[int],
                 buffer: np.ndarray, verb: str) -> None:
        self.comp, self.kind, self.fmi_type, self.variables = comp, kind, fmi_type, variables
        self.verb = verb
        self.major = comp.fmi_major
        self.name = f"fmi{self.major}{verb}{fmi_type}"
        self.n_values = sum(v.size for v in variables)
        self.sel = _selection(variables, offsets)
        self.buffer = buffer
        self.detail = f" ({', '.join(v.name for v in variables)})"

    @functools.cached_property
    def elements(self) -> list[str]:
        """Element names in buffer order, for messages (made when one is needed, not per run)."""
        return [e for v in self.variables for e in v.element_names()]

    def bus_view(self) -> np.ndarray | None:
        """The kind buffer's elements of this group as a view (None: they are not contiguous)."""
        return self.buffer[self.sel] if isinstance(self.sel, slice) else None

    def overrun(self) -> None:
        raise self.comp.fail(overrun_message(self.comp.name, self.name, self.detail, self.n_values))

    def out_of_range(self, position: int, value: Any, allowed: str) -> None:
        comp = self.comp
        element = self.elements[position]
        origin = getattr(comp, "input_origins", {}).get(element)
        source = f" (from {origin})" if origin else ""
        raise comp.fail(f"component {comp.name!r}: input {comp.name}.{element} = {value!r}{source} {allowed} at "
                        f"t={comp.sim_time:.6g} s: cosim converts values between types only when they fit "
                        "(no wrapping, clipping or rounding); limit the source or choose a wider input type")


# ---------------------------------------------------------------------------------------------
# numeric types
# ---------------------------------------------------------------------------------------------

def _int_check(group: Group, items: np.ndarray | None) -> Callable[[np.ndarray, np.ndarray], None]:
    lo, hi = TYPES[group.fmi_type].lo, TYPES[group.fmi_type].hi   # the transfer type's (FMI 2 Enumeration: int32)
    variable_items = [v.items for v in group.variables]

    def check(src: np.ndarray, dst: np.ndarray) -> None:
        if not np.array_equal(dst, src):
            for j, x in enumerate(src.tolist()):
                if not lo <= x <= hi:
                    group.out_of_range(j, x, f"is outside the range of {group.fmi_type} ({lo}..{hi})")
        if items is not None and not np.isin(src, items).all():
            for j, x in enumerate(src.tolist()):
                allowed = _items_of(group, j, variable_items)
                if allowed and x not in allowed:
                    group.out_of_range(j, x, "is not one of the values of its enumeration "
                                             f"({', '.join(map(str, allowed))})")
    return check


def _items_of(group: Group, position: int, variable_items: list) -> tuple[int, ...] | None:
    pos = 0
    for v, items in zip(group.variables, variable_items, strict=True):
        if position < pos + v.size:
            return items
        pos += v.size
    return None


def _float32_check(group: Group) -> Callable[[np.ndarray, np.ndarray], None]:
    hi = TYPES["Float32"].hi

    def check(src: np.ndarray, dst: np.ndarray) -> None:
        if np.isinf(dst).any():
            for j, (x, y) in enumerate(zip(src.tolist(), dst.tolist(), strict=True)):
                if np.isinf(y) and np.isfinite(x):
                    group.out_of_range(j, x, f"exceeds the range of Float32 (+-{hi:.6g})")
    return check


def _check_for(group: Group) -> Callable[[np.ndarray, np.ndarray], None] | None:
    t = group.fmi_type
    if t == "Float32":
        return _float32_check(group)
    if group.kind in ("int", "uint"):
        items = [i for v in group.variables if v.items for i in v.items]
        enum = any(v.items for v in group.variables)
        return _int_check(group, np.asarray(sorted(set(items)), np.int64) if enum else None)
    return None


def _source(group: Group) -> Callable[[], np.ndarray]:
    view = group.bus_view()
    if view is not None:
        return lambda: view
    buf, idx = group.buffer, group.sel
    return lambda: buf[idx]


def _numeric(group: Group) -> tuple[Any, Callable | None, Callable | None]:
    """(values pointer, before, after) of a numeric group."""
    ctype = fmi.TYPES[group.major][group.fmi_type]
    dtype = np.dtype(ctype)
    view = group.bus_view()
    if group.major == 2 and view is not None and dtype == view.dtype:
        return view.ctypes.data_as(POINTER(ctype)), None, None     # the bus is the FMI buffer
    if group.major == 3:
        guard: GuardedBuffer | None = GuardedBuffer(dtype, group.n_values)
        assert guard is not None
        fmi_values, ptr = guard.array, guard.pointer(ctype)
    else:
        guard, fmi_values = None, np.zeros(group.n_values, dtype)
        ptr = fmi_values.ctypes.data_as(POINTER(ctype))
    if group.verb == "Get":
        return ptr, None, _reader(group, fmi_values, guard)
    return ptr, _writer(group, fmi_values), None


def _reader(group: Group, fmi_values: np.ndarray, guard: GuardedBuffer | None) -> Callable[[], None]:
    view = group.bus_view()
    buf, idx = group.buffer, group.sel
    intact = guard.intact if guard is not None else (lambda: True)
    overrun = group.overrun
    if view is not None:
        def after() -> None:
            if not intact():
                overrun()
            np.copyto(view, fmi_values, casting="unsafe")
    else:
        def after() -> None:
            if not intact():
                overrun()
            buf[idx] = fmi_values
    return after


def _writer(group: Group, fmi_values: np.ndarray) -> Callable[[], None]:
    source = _source(group)
    if group.fmi_type == "Boolean" and group.major == 3:
        def before() -> None:
            np.not_equal(source(), 0, out=fmi_values)
        return before
    check = _check_for(group)
    if group.fmi_type == "Float32":
        def before_float32() -> None:
            src = source()
            with np.errstate(over="ignore"):   # a value beyond float32 becomes inf: the check names it
                np.copyto(fmi_values, src, casting="unsafe")
            check(src, fmi_values)   # type: ignore[misc]
        return before_float32

    def before_checked() -> None:
        src = source()
        np.copyto(fmi_values, src, casting="unsafe")
        if check is not None:
            check(src, fmi_values)
    return before_checked


# ---------------------------------------------------------------------------------------------
# String and Binary
# ---------------------------------------------------------------------------------------------

def _pointers(group: Group, ctype: Any) -> tuple[Any, GuardedBuffer | None]:
    """A ctypes array of n pointers (FMI 3: guarded)."""
    if group.major == 3:
        guard = GuardedBuffer(np.uintp, group.n_values)
        return guard.ctypes_array(ctype), guard
    return (ctype * max(1, group.n_values))(), None


def _strings(group: Group, texts: Callable[[], TextTable]) -> tuple[Any, Callable | None, Callable | None]:
    array, guard = _pointers(group, c_char_p)
    source = _source(group)
    buf, sel = group.buffer, group.sel
    n = group.n_values
    if group.verb == "Get":
        def after() -> None:
            if guard is not None and not guard.intact():
                group.overrun()
            table = texts()
            buf[sel] = [table.id(p.decode("utf-8", errors="replace") if p else "") for p in array[:n]]
        return array, None, after
    keep: list[bytes] = []

    def before() -> None:
        table = texts()
        keep[:] = [str(table[int(i)]).encode() for i in source()]
        for j, data in enumerate(keep):
            array[j] = data
    before.guards = (guard,)   # type: ignore[attr-defined]  # (the array points into the guard's pages)
    return array, before, None


def _binaries(group: Group, texts: Callable[[], TextTable]) -> tuple[tuple, Callable | None, Callable | None]:
    n = group.n_values
    size_guard = GuardedBuffer(np.uintp, n)
    sizes = size_guard.ctypes_array(c_size_t)
    values, value_guard = _pointers(group, c_void_p)
    assert value_guard is not None
    source = _source(group)
    buf, sel = group.buffer, group.sel
    pointers = (ctypes.cast(size_guard.address, POINTER(c_size_t)),
                ctypes.cast(value_guard.address, POINTER(POINTER(c_uint8))))
    if group.verb == "Get":
        def after() -> None:
            if not (size_guard.intact() and value_guard.intact()):
                group.overrun()
            table = texts()
            buf[sel] = [table.id(ctypes.string_at(values[j], sizes[j]) if values[j] else b"") for j in range(n)]
        return pointers, None, after
    keep: list[Any] = []

    def before() -> None:
        table = texts()
        data = [bytes(table[int(i)]) for i in source()]
        keep[:] = [ctypes.create_string_buffer(d, max(1, len(d))) for d in data]
        for j, (d, b) in enumerate(zip(data, keep, strict=True)):
            sizes[j] = len(d)
            values[j] = ctypes.addressof(b)
    before.guards = (size_guard, value_guard)   # type: ignore[attr-defined]  # (the arrays live in their pages)
    return pointers, before, None


# ---------------------------------------------------------------------------------------------
# the calls
# ---------------------------------------------------------------------------------------------

def groups(comp: Any, variables: Mapping[str, list], buffers: Mapping[str, np.ndarray], verb: str) -> list[Group]:
    """The groups of a direction: per kind, per FMI type in the order of ``cosim.fmi.TRANSFER_ORDER``."""
    out = []
    order = list(fmi.TRANSFER_ORDER[comp.fmi_major])
    for kind, vs in variables.items():
        if not vs:
            continue
        offsets = _layout(vs)
        by_type: dict[str, tuple[list, list[int]]] = {}
        for v, o in zip(vs, offsets, strict=True):
            t = fmi.transfer_type(comp.fmi_major, v.type)
            if t is None:
                raise comp.fail(f"component {comp.name!r}: {v.name} has type {v.type}, which cosim cannot exchange")
            entry = by_type.setdefault(t, ([], []))
            entry[0].append(v)
            entry[1].append(o)
        for t in sorted(by_type, key=order.index):
            out.append(Group(comp, kind, t, by_type[t][0], by_type[t][1], buffers[kind], verb))
    return out


def io_calls(comp: Any, variables: Mapping[str, list], buffers: Mapping[str, np.ndarray], verb: str,
             texts: Callable[[], TextTable]) -> tuple[list[Call], list[str]]:
    """The prebuilt calls moving ``variables`` (kind -> list) between ``buffers`` and the FMU, and the
    bus kind of each call."""
    calls, kinds = [], []
    major = comp.fmi_major
    for g in groups(comp, variables, buffers, verb):
        if g.n_values == 0:
            continue
        vrs = vr_array(g.variables)
        if g.fmi_type == "Binary":
            (sizes, values), before, after = _binaries(g, texts)
            args: tuple = (comp.instance, vrs, len(g.variables), sizes, values, g.n_values)
        else:
            ptr, before, after = _strings(g, texts) if g.fmi_type == "String" else _numeric(g)
            args = (comp.instance, vrs, len(g.variables), ptr) + ((g.n_values,) if major == 3 else ())
        calls.append((comp.lib.function(g.name), args, g.name, g.detail, before, after))
        kinds.append(g.kind)
    return calls, kinds
