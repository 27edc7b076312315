"""The one place where cosim talks to FMU binaries: prototypes, loading, log messages, statuses, trace.

* **Prototypes as data.** ``PROTOTYPES[2]`` / ``PROTOTYPES[3]`` declare every FMI function cosim may
  call (return type, argument types), for co-simulation and Model Exchange. The get/set pairs are
  generated from one table of FMI types (``TYPES``), so a new type is one line there. We declare
  them ourselves instead of using fmpy's FMU classes because fmpy exposes its raw ctypes functions
  only through a private attribute (``_functions``) and its public methods add a Python wrapper and
  a list conversion to every call: the per-step hot path needs the bare ctypes function on
  preallocated buffers. fmpy is still used for reading model descriptions and for CVODE.
* **Loading** (``FmiLibrary``): a binary that does not load, or lacks a function its interface
  needs, is a one-line ``CosimError`` naming the FMU, the binary and ``dlerror``'s text.
* **Log messages** (``LogChannel``): a small C helper (``fmi_log.c``) formats FMI 2's printf-style
  messages and passes only those at or above a status threshold to Python; the rest cost one
  ``vsnprintf``. The last message is always kept, for error reports. Without a C compiler a
  Python fallback does the same (FMI 2 messages then keep their printf placeholders).
* **Statuses** (``status_name``, ``severity``, ``worst``): OK < Warning < Discard < Error < Fatal;
  never combine statuses with ``|`` (Warning | Discard = 3 would read as Error).
* **Trace**: with the ``cosim.fmi`` logger at DEBUG (``--debug``) every FMI call is logged with its
  arguments in short, its status and its duration (``function()`` wraps the ctypes function; the
  untraced hot path is the bare function).
"""

from __future__ import annotations

import atexit
import ctypes
import logging
import os
import sys
import time
import weakref
from ctypes import (POINTER, CFUNCTYPE, Structure, c_bool, c_char, c_char_p, c_double, c_float, c_int,
                    c_int8, c_int16, c_int32, c_int64, c_longlong, c_size_t, c_uint, c_uint8, c_uint16,
                    c_uint32, c_uint64, c_void_p)
from pathlib import Path
from typing import Any, Callable

from .errors import CosimError

log = logging.getLogger("cosim.fmi")

# ---------------------------------------------------------------------------------------------
# statuses
# ---------------------------------------------------------------------------------------------

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = 0, 1, 2, 3, 4, 5
STATUS_NAMES = {OK: "OK", WARNING: "Warning", DISCARD: "Discard", ERROR: "Error", FATAL: "Fatal",
                PENDING: "Pending"}
#: How bad each status is. Pending (FMI 2 asynchronous doStep, which cosim never requests) counts as
#: an error; an unknown value as fatal (the FMU is not following the standard).
_SEVERITY = {OK: 0, WARNING: 1, DISCARD: 2, ERROR: 3, PENDING: 3, FATAL: 4}


def status_name(status: int) -> str:
    return STATUS_NAMES.get(status, f"unknown status {status}")


def severity(status: int) -> int:
    """0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal (an unknown status is fatal)."""
    return _SEVERITY.get(status, 4)


def worst(*statuses: int) -> int:
    """The most severe of several statuses (not their bitwise OR)."""
    return max(statuses, key=severity)


# ---------------------------------------------------------------------------------------------
# prototypes
# ---------------------------------------------------------------------------------------------

_S, _P = c_int, c_void_p              # status, instance
_VR2, _VR3 = POINTER(c_uint), POINTER(c_uint32)
_REAL_P = POINTER(c_double)


class Fmi2Callbacks(Structure):
    """fmi2CallbackFunctions; the memory functions point straight at the C library (no Python)."""

    _fields_ = [("logger", c_void_p), ("allocateMemory", c_void_p), ("freeMemory", c_void_p),
                ("stepFinished", c_void_p), ("componentEnvironment", c_void_p)]


class Fmi2EventInfo(Structure):
    _fields_ = [("newDiscreteStatesNeeded", c_int), ("terminateSimulation", c_int),
                ("nominalsOfContinuousStatesChanged", c_int), ("valuesOfContinuousStatesChanged", c_int),
                ("nextEventTimeDefined", c_int), ("nextEventTime", c_double)]


#: FMI type name -> C type of one value, per FMI version. The get/set functions are named after the
#: type (``fmi2GetReal``, ``fmi3SetUInt16``); Enumeration values travel as Integer / Int64.
TYPES: dict[int, dict[str, Any]] = {
    2: {"Real": c_double, "Integer": c_int, "Boolean": c_int, "String": c_char_p},
    3: {"Float32": c_float, "Float64": c_double, "Int8": c_int8, "UInt8": c_uint8, "Int16": c_int16,
        "UInt16": c_uint16, "Int32": c_int32, "UInt32": c_uint32, "Int64": c_int64, "UInt64": c_uint64,
        "Boolean": c_bool, "String": c_char_p},
}
#: Types whose get/set functions have prototypes of their own (declared below): Binary (sizes and values).
OWN_PROTOTYPES: dict[int, tuple[str, ...]] = {2: (), 3: ("Binary",)}
#: Every type that has get/set functions, in the order cosim calls them.
TRANSFER_ORDER = {major: (*TYPES[major], *OWN_PROTOTYPES[major]) for major in TYPES}
#: The FMI type whose functions carry a type that has none of its own.
TRANSFER_TYPE = {2: {"Enumeration": "Integer"}, 3: {"Enumeration": "Int64"}}
#: The master's bus kinds (cosim.components.KINDS) and the FMI type each travels as.
KIND_TYPE = {2: {"real": "Real", "int": "Integer", "bool": "Boolean", "string": "String"},
             3: {"real": "Float64", "int": "Int32", "bool": "Boolean", "string": "String"}}


def transfer_type(major: int, fmi_type: str) -> str | None:
    """The FMI type name whose get/set functions exchange variables of ``fmi_type`` (None: none)."""
    t = TRANSFER_TYPE[major].get(fmi_type, fmi_type)
    return t if t in TRANSFER_ORDER[major] else None


def _fmi2_prototypes() -> dict[str, tuple]:
    b = c_int   # fmi2Boolean
    p: dict[str, tuple] = {
        "fmi2GetTypesPlatform": (c_char_p, ()), "fmi2GetVersion": (c_char_p, ()),
        "fmi2SetDebugLogging": (_S, (_P, b, c_size_t, POINTER(c_char_p))),
        "fmi2Instantiate": (c_void_p, (c_char_p, c_int, c_char_p, c_char_p, POINTER(Fmi2Callbacks), b, b)),
        "fmi2FreeInstance": (None, (_P,)),
        "fmi2SetupExperiment": (_S, (_P, b, c_double, c_double, b, c_double)),
        "fmi2GetFMUstate": (_S, (_P, POINTER(c_void_p))), "fmi2SetFMUstate": (_S, (_P, c_void_p)),
        "fmi2FreeFMUstate": (_S, (_P, POINTER(c_void_p))),
        "fmi2SerializedFMUstateSize": (_S, (_P, c_void_p, POINTER(c_size_t))),
        "fmi2SerializeFMUstate": (_S, (_P, c_void_p, POINTER(c_char), c_size_t)),
        "fmi2DeSerializeFMUstate": (_S, (_P, POINTER(c_char), c_size_t, POINTER(c_void_p))),
        "fmi2GetDirectionalDerivative": (_S, (_P, _VR2, c_size_t, _VR2, c_size_t, _REAL_P, _REAL_P)),
        # co-simulation
        "fmi2SetRealInputDerivatives": (_S, (_P, _VR2, c_size_t, POINTER(c_int), _REAL_P)),
        "fmi2GetRealOutputDerivatives": (_S, (_P, _VR2, c_size_t, POINTER(c_int), _REAL_P)),
        "fmi2DoStep": (_S, (_P, c_double, c_double, b)),
        "fmi2GetStatus": (_S, (_P, c_int, POINTER(c_int))),
        "fmi2GetRealStatus": (_S, (_P, c_int, POINTER(c_double))),
        "fmi2GetIntegerStatus": (_S, (_P, c_int, POINTER(c_int))),
        "fmi2GetBooleanStatus": (_S, (_P, c_int, POINTER(c_int))),
        "fmi2GetStringStatus": (_S, (_P, c_int, POINTER(c_char_p))),
        # model exchange
        "fmi2NewDiscreteStates": (_S, (_P, POINTER(Fmi2EventInfo))),
        "fmi2CompletedIntegratorStep": (_S, (_P, b, POINTER(c_int), POINTER(c_int))),
        "fmi2SetTime": (_S, (_P, c_double)),
    }
    for name in ("EnterInitializationMode", "ExitInitializationMode", "Terminate", "Reset", "CancelStep",
                 "EnterEventMode", "EnterContinuousTimeMode"):
        p["fmi2" + name] = (_S, (_P,))
    for name in ("SetContinuousStates", "GetDerivatives", "GetEventIndicators", "GetContinuousStates",
                 "GetNominalsOfContinuousStates"):
        p["fmi2" + name] = (_S, (_P, _REAL_P, c_size_t))
    for t, ct in TYPES[2].items():
        p[f"fmi2Get{t}"] = p[f"fmi2Set{t}"] = (_S, (_P, _VR2, c_size_t, POINTER(ct)))
    return p


def _fmi3_prototypes() -> dict[str, tuple]:
    b = c_bool
    p: dict[str, tuple] = {
        "fmi3GetVersion": (c_char_p, ()),
        "fmi3SetDebugLogging": (_S, (_P, b, c_size_t, POINTER(c_char_p))),
        "fmi3InstantiateModelExchange": (c_void_p, (c_char_p, c_char_p, c_char_p, b, b, c_void_p, c_void_p)),
        "fmi3InstantiateCoSimulation": (c_void_p, (c_char_p, c_char_p, c_char_p, b, b, b, b, _VR3, c_size_t,
                                                   c_void_p, c_void_p, c_void_p)),
        "fmi3FreeInstance": (None, (_P,)),
        "fmi3EnterInitializationMode": (_S, (_P, b, c_double, c_double, b, c_double)),
        "fmi3GetBinary": (_S, (_P, _VR3, c_size_t, POINTER(c_size_t), POINTER(POINTER(c_uint8)), c_size_t)),
        "fmi3SetBinary": (_S, (_P, _VR3, c_size_t, POINTER(c_size_t), POINTER(POINTER(c_uint8)), c_size_t)),
        "fmi3GetFMUState": (_S, (_P, POINTER(c_void_p))), "fmi3SetFMUState": (_S, (_P, c_void_p)),
        "fmi3FreeFMUState": (_S, (_P, POINTER(c_void_p))),
        "fmi3SerializedFMUStateSize": (_S, (_P, c_void_p, POINTER(c_size_t))),
        "fmi3SerializeFMUState": (_S, (_P, c_void_p, POINTER(c_uint8), c_size_t)),
        "fmi3DeserializeFMUState": (_S, (_P, POINTER(c_uint8), c_size_t, POINTER(c_void_p))),
        "fmi3GetNumberOfContinuousStates": (_S, (_P, POINTER(c_size_t))),
        "fmi3GetDirectionalDerivative": (_S, (_P, _VR3, c_size_t, _VR3, c_size_t, _REAL_P, c_size_t, _REAL_P, c_size_t)),
        "fmi3GetNumberOfEventIndicators": (_S, (_P, POINTER(c_size_t))),
        # model exchange
        "fmi3UpdateDiscreteStates": (_S, (_P, *[POINTER(b)] * 5, _REAL_P)),
        "fmi3CompletedIntegratorStep": (_S, (_P, b, POINTER(b), POINTER(b))),
        "fmi3SetTime": (_S, (_P, c_double)),
        # co-simulation
        "fmi3DoStep": (_S, (_P, c_double, c_double, b, POINTER(b), POINTER(b), POINTER(b), _REAL_P)),
        "fmi3GetOutputDerivatives": (_S, (_P, _VR3, c_size_t, POINTER(c_int32), _REAL_P, c_size_t)),
    }
    for name in ("ExitInitializationMode", "EnterEventMode", "Terminate", "Reset", "EnterConfigurationMode",
                 "ExitConfigurationMode", "EnterContinuousTimeMode", "EnterStepMode"):
        p["fmi3" + name] = (_S, (_P,))
    for name in ("SetContinuousStates", "GetContinuousStateDerivatives", "GetEventIndicators",
                 "GetContinuousStates", "GetNominalsOfContinuousStates"):
        p["fmi3" + name] = (_S, (_P, _REAL_P, c_size_t))
    for t, ct in TYPES[3].items():
        p[f"fmi3Get{t}"] = p[f"fmi3Set{t}"] = (_S, (_P, _VR3, c_size_t, POINTER(ct), c_size_t))
    return p


PROTOTYPES: dict[int, dict[str, tuple]] = {2: _fmi2_prototypes(), 3: _fmi3_prototypes()}

#: What a binary must export to be used through an interface (checked at load: one clear error).
_LIFECYCLE = {2: ["Instantiate", "FreeInstance", "SetupExperiment", "EnterInitializationMode",
                  "ExitInitializationMode", "Terminate", "GetReal", "SetReal", "GetInteger", "SetInteger",
                  "GetBoolean", "SetBoolean"],
              3: ["FreeInstance", "EnterInitializationMode", "ExitInitializationMode", "Terminate",
                  "GetFloat64", "SetFloat64", "GetInt32", "SetInt32", "GetBoolean", "SetBoolean"]}
_ME = ["SetTime", "SetContinuousStates", "GetEventIndicators", "GetContinuousStates",
       "GetNominalsOfContinuousStates", "EnterEventMode", "EnterContinuousTimeMode", "CompletedIntegratorStep"]
REQUIRED: dict[tuple[int, str], list[str]] = {
    (2, "cs"): [f"fmi2{n}" for n in _LIFECYCLE[2] + ["DoStep"]],
    (3, "cs"): [f"fmi3{n}" for n in _LIFECYCLE[3] + ["InstantiateCoSimulation", "DoStep"]],
    (2, "me"): [f"fmi2{n}" for n in _LIFECYCLE[2] + _ME + ["GetDerivatives", "NewDiscreteStates"]],
    (3, "me"): [f"fmi3{n}" for n in _LIFECYCLE[3] + _ME + ["InstantiateModelExchange",
                                                            "GetContinuousStateDerivatives",
                                                            "UpdateDiscreteStates"]],
}


# ---------------------------------------------------------------------------------------------
# loading
# ---------------------------------------------------------------------------------------------

def _libc():
    libc = ctypes.CDLL(None)
    libc.dlclose.argtypes = [c_void_p]
    libc.dlclose.restype = c_int
    return libc


_LIBC = None


#: ELF e_machine numbers of common processors, for messages
_MACHINES = {3: "x86 (32-bit)", 8: "MIPS", 20: "PowerPC", 21: "PowerPC 64", 40: "ARM (32-bit)", 62: "x86-64",
             183: "AArch64 (ARM 64-bit)", 243: "RISC-V"}


def _binary_kind(path: Path) -> tuple[str, int | None]:
    """("elf", machine) / ("windows", None) / ("macos", None) / ("other", None) from a file's first bytes."""
    try:
        with open(path, "rb") as f:
            head = f.read(20)
    except OSError:
        return "other", None
    if head[:4] == b"\x7fELF" and len(head) >= 20:
        return "elf", int.from_bytes(head[18:20], "little" if head[5] == 1 else "big")
    if head[:2] == b"MZ":
        return "windows", None
    if head[:4] in (b"\xcf\xfa\xed\xfe", b"\xce\xfa\xed\xfe", b"\xca\xfe\xba\xbe"):
        return "macos", None
    return "other", None


def _architecture_hint(binary: Path) -> str:
    kind, machine = _binary_kind(binary)
    if kind == "windows":
        return "it is a Windows DLL"
    if kind == "macos":
        return "it is a macOS library"
    own_kind, own = _binary_kind(Path(sys.executable))
    if kind == "elf" and own_kind == "elf" and machine is not None and own is not None and machine != own:
        return (f"it is built for another processor: {_MACHINES.get(machine, f'ELF machine {machine}')}, "
                f"this machine is {_MACHINES.get(own, f'ELF machine {own}')}")
    return ""


def _load_hint(text: str, binary: Path) -> str:
    """A plain-words reason for a dlopen failure, from dlerror's text (and the file's header)."""
    if "invalid ELF header" in text or "file too short" in text or "not a dynamic executable" in text:
        return _architecture_hint(binary) or \
            "the file is not a shared library for this platform (damaged, or built for another system)"
    if "wrong ELF class" in text:
        return "it is built for a 32-bit/64-bit system other than this one"
    if "cannot open shared object file" in text:
        missing = text.split(":")[0].strip()
        if missing and Path(missing).name == binary.name:   # glibc's words for a binary of another processor
            return _architecture_hint(binary)
        if missing:
            if (binary.parent / missing).exists():
                return (f"a library it needs, {missing}, is in the same binaries folder but the binary does not "
                        "look there (rebuild it with -Wl,-rpath,'$ORIGIN')")
            return f"a library it needs, {missing}, is not installed on this machine and not shipped with the FMU"
    if "undefined symbol" in text:
        return "it needs a symbol that none of the loaded libraries provides (a missing or wrong dependency)"
    return ""


class FmiLibrary:
    """One FMU binary, loaded with ctypes; its FMI functions get the prototypes declared above."""

    def __init__(self, binary: Path, major: int, *, fmu_name: str, entry: str, platforms: list[str],
                 owner: str = "") -> None:
        self.binary = binary
        self.major = major
        self.fmu_name = fmu_name
        self.owner = owner
        self._prototypes = PROTOTYPES[major]
        self._cache: dict[str, Any] = {}
        self._trace = log.isEnabledFor(logging.DEBUG)
        self._keeper: FmiLibrary | None = None   # another_user: the library that keeps the binary loaded
        try:
            self._dll: ctypes.CDLL | None = ctypes.CDLL(str(binary))
        except OSError as exc:
            text = str(exc).replace(str(binary.parent) + "/", "")
            hint = _load_hint(str(exc), binary)
            raise CosimError(f"{fmu_name}: its binary {entry} does not load: {text}"
                             f"{f' ({hint})' if hint else ''}; platforms in the archive: "
                             f"{', '.join(platforms) or 'none'}") from None
        if any(hasattr(self._dll, name) for name in EXPORTER_RELEASE):
            _RELEASE_AT_EXIT.add(str(binary))

    def another_user(self, owner: str) -> "FmiLibrary":
        """This loaded binary for another user, with this one's prototyped functions (a sweep's run does
        not look up and prototype some fifty functions again). Its ``close`` leaves the binary loaded:
        this one keeps it."""
        other = object.__new__(FmiLibrary)
        other.__dict__.update(self.__dict__)
        if len(self._cache) < len(self._prototypes):   # every function looked up once, for all users
            for name in self._prototypes:
                self.raw(name)
        other.owner, other._cache, other._trace = owner, dict(self._cache), log.isEnabledFor(logging.DEBUG)
        other._keeper = self
        return other

    def require(self, interface: str) -> None:
        """Raise if the binary lacks a function this interface needs (before anything is called)."""
        missing = [n for n in REQUIRED[(self.major, interface)] if self.raw(n) is None]
        if missing:
            what = "co-simulation" if interface == "cs" else "Model Exchange"
            raise CosimError(f"{self.fmu_name}: its binary does not export {', '.join(missing)}, which FMI "
                             f"{self.major} {what} needs (an incomplete or wrongly linked binary; re-export it)")

    def raw(self, name: str):
        """The bare ctypes function (prototype set), or None if the binary does not export it."""
        fn = self._cache.get(name)
        if fn is None and name not in self._cache:
            try:
                fn = getattr(self._dll, name)
            except AttributeError:
                fn = None
            if fn is not None:
                restype, argtypes = self._prototypes[name]
                fn.restype = restype
                fn.argtypes = list(argtypes)
            self._cache[name] = fn
        return fn

    def function(self, name: str):
        """The function to call: the bare ctypes function, or a tracing wrapper under ``--debug``."""
        fn = self.raw(name)
        if fn is None or not self._trace:
            return fn
        return _traced(name, fn, self.owner, self._prototypes[name][0])

    def address(self, name: str) -> int:
        """The C address of an exported function (for the compiled stepping loop)."""
        fn = self.raw(name)
        return int(ctypes.cast(fn, c_void_p).value or 0) if fn is not None else 0

    def close(self) -> None:
        """Unload the binary (after its instances are freed)."""
        global _LIBC
        dll, self._dll = self._dll, None
        self._cache.clear()
        if dll is not None and self._keeper is None:
            _release_exporter_state(dll)
            try:
                _LIBC = _LIBC or _libc()
                _LIBC.dlclose(dll._handle)   # ctypes documents _handle as the system handle
            except (OSError, AttributeError):
                pass


#: Non-FMI functions of some exporters' binaries that release process-wide state; cosim calls them
#: when it closes such a binary and, for binaries still loaded, at interpreter exit. pythonfmu
#: (0.6.4 .. 0.7.x): its binary keeps a global ``std::shared_ptr<PyState>`` that a C++ static
#: destructor frees at process exit, and its ``__attribute__((destructor))`` then assigns to that
#: destroyed pointer: a write into freed heap memory (valgrind: invalid read in
#: finalizePythonInterpreter from _dl_fini), seen as glibc's "corrupted double-linked list" at exit.
#: dlclose does not avoid it: the binary's STB_GNU_UNIQUE symbols (libstdc++ templates) make glibc
#: keep it loaded until exit. Its exported ``finalizePythonInterpreter`` releases the pointer while it
#: is still alive (with the interpreter already running it only joins a finished thread); calling it
#: again is a no-op, and a later fmi2Instantiate creates the state anew.
EXPORTER_RELEASE = ("finalizePythonInterpreter",)
#: binaries loaded in this process that export one of those functions
_RELEASE_AT_EXIT: set[str] = set()


def _release_exporter_state(dll: ctypes.CDLL) -> None:
    for name in EXPORTER_RELEASE:
        fn = getattr(dll, name, None)
        if fn is not None:
            fn.restype, fn.argtypes = None, []
            fn()


@atexit.register
def _release_at_exit() -> None:
    """Before the C exit handlers run: every such binary that is still loaded (RTLD_NOLOAD: none is loaded anew)."""
    for binary in sorted(_RELEASE_AT_EXIT):
        try:
            dll = ctypes.CDLL(binary, mode=os.RTLD_NOW | os.RTLD_NOLOAD)
        except OSError:   # unloaded by its dlclose: its state went with it
            continue
        _release_exporter_state(dll)


# ---------------------------------------------------------------------------------------------
# call trace (--debug)
# ---------------------------------------------------------------------------------------------

def _short(value: Any, n: int | None) -> str:
    obj = getattr(value, "_obj", None)   # byref(x)
    if obj is not None:
        return "&" + _short(obj, None)
    if isinstance(value, ctypes._SimpleCData):
        return _short(value.value, None)
    if isinstance(value, (ctypes.Array, ctypes._Pointer)):
        count = min(n if n is not None else (len(value) if isinstance(value, ctypes.Array) else 1), 4)
        try:
            items = [_short(value[i], None) for i in range(count)]
        except (ValueError, TypeError):
            return "<ptr>"
        more = ", ..." if n is not None and n > count else ""
        return "[" + ", ".join(items) + more + "]"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, bytes):
        text = value.decode(errors="replace")
        return repr(text if len(text) < 40 else text[:37] + "...")
    return repr(value) if value is not None else "NULL"


def _format_args(args: tuple) -> str:
    shown = []
    for i, a in enumerate(args[1:], start=1):   # the instance pointer says nothing
        n = args[i + 1] if i + 1 < len(args) and isinstance(args[i + 1], int) else None
        shown.append(_short(a, n))
    return ", ".join(shown)


def _traced(name: str, fn, owner: str, restype: Any):
    def call(*args):
        t0 = time.perf_counter()
        result = fn(*args)
        dt = time.perf_counter() - t0
        if restype is _S:
            outcome = status_name(result)
        elif restype is None:
            outcome = "done"
        else:
            outcome = _short(result, None) if result else "NULL"
        log.debug("[%s] %s(%s) -> %s (%.1f us)", owner, name, _format_args(args), outcome, dt * 1e6)
        return result
    call.__name__ = name
    return call


# ---------------------------------------------------------------------------------------------
# log messages
# ---------------------------------------------------------------------------------------------

#: min_status that passes nothing.
SILENT = 99
#: The standard log categories of message statuses (FMI 2 §2.4.5 / FMI 3 §2.4.4 recommendations):
#: the only ones enabled by default.
STATUS_CATEGORIES = ("logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal",
                     "logStatusPending")


class LogEnv(Structure):
    """Mirrors LogEnv in fmi_log.c: one per instance, passed to the FMU as its environment."""

    _fields_ = [("sink", c_void_p), ("min_status", c_int), ("last_status", c_int),
                ("n_messages", c_longlong), ("n_passed", c_longlong), ("last", c_char * 1024)]


_SINK_TYPE = CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)
_FMI2_PY_LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p)
_FMI3_PY_LOGGER = CFUNCTYPE(None, c_void_p, c_int, c_char_p, c_char_p)
#: address of an instance's LogEnv -> weak reference to its receiver
_RECEIVERS: dict[int, Callable[[], Callable[[int, str, str], None] | None]] = {}


def _dispatch(env: int, status: int, category: bytes | None, message: bytes | None) -> None:
    ref = _RECEIVERS.get(env)
    receiver = ref() if ref is not None else None
    if receiver is not None:
        receiver(status, (category or b"").decode(errors="replace"), (message or b"").decode(errors="replace"))


def _py_deliver(env: int, status: int, category: bytes | None, message: bytes | None) -> None:
    """The fallback without the C helper: the same bookkeeping in Python."""
    if not env:
        return
    e = LogEnv.from_address(env)
    e.last = (message or b"")[:1023]
    e.last_status = status
    e.n_messages += 1
    if status >= e.min_status:
        e.n_passed += 1
        _dispatch(env, status, category, e.last)


class _LogFunctions:
    """The process-wide log entry points given to FMUs (kept alive for the life of the process)."""

    def __init__(self) -> None:
        self.sink = _SINK_TYPE(_dispatch)
        self.sink_address = ctypes.cast(self.sink, c_void_p).value
        self.native = True
        try:
            from .native import compile_shared
            lib = ctypes.CDLL(str(compile_shared(Path(__file__).with_name("fmi_log.c"), "cosim_fmi_log",
                                                 ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra",
                                                  "-Werror"], subdir="fmi_log")))
            self._lib = lib
            self.fmi2 = ctypes.cast(lib.cosim_fmi2_log, c_void_p).value
            self.fmi3 = ctypes.cast(lib.cosim_fmi3_log, c_void_p).value
        except (CosimError, OSError) as exc:
            logging.getLogger("cosim.fmu").warning(
                "FMU log messages go through Python (%s): FMI 2 messages keep their printf placeholders", exc)
            self.native = False
            self._py2 = _FMI2_PY_LOGGER(lambda env, _name, status, cat, msg: _py_deliver(env, status, cat, msg))
            self._py3 = _FMI3_PY_LOGGER(_py_deliver)
            self.fmi2 = ctypes.cast(self._py2, c_void_p).value
            self.fmi3 = ctypes.cast(self._py3, c_void_p).value
        libc = ctypes.CDLL(None)
        self.calloc = ctypes.cast(libc.calloc, c_void_p).value
        self.free = ctypes.cast(libc.free, c_void_p).value


_LOG_FUNCTIONS: _LogFunctions | None = None


def log_functions() -> _LogFunctions:
    global _LOG_FUNCTIONS
    if _LOG_FUNCTIONS is None:
        _LOG_FUNCTIONS = _LogFunctions()
    return _LOG_FUNCTIONS


class LogChannel:
    """One instance's log messages: its environment pointer, threshold and last message."""

    def __init__(self, receiver: Callable[[int, str, str], None], min_status: int) -> None:
        functions = log_functions()
        self.env = LogEnv()
        self.env.sink = functions.sink_address
        self.env.min_status = min_status
        self.address = ctypes.addressof(self.env)
        _RECEIVERS[self.address] = weakref.WeakMethod(receiver) if hasattr(receiver, "__self__") else \
            (lambda: receiver)
        self.fmi3_logger = functions.fmi3
        self.fmi2_callbacks = Fmi2Callbacks(logger=functions.fmi2, allocateMemory=functions.calloc,
                                            freeMemory=functions.free, stepFinished=None,
                                            componentEnvironment=self.address)

    @property
    def last_message(self) -> str:
        """The FMU's last log message, of any status (empty if it never logged)."""
        if not self.env.n_messages:
            return ""
        return self.env.last.decode(errors="replace").strip()

    @property
    def counts(self) -> tuple[int, int]:
        """(messages sent by the FMU, messages passed to the log)."""
        return int(self.env.n_messages), int(self.env.n_passed)

    def close(self, *, instance_freed: bool = True) -> None:
        """Stop routing messages to the component. An instance that could not be freed (after Fatal)
        may still call the logger: its environment then stays allocated for the life of the process."""
        _RECEIVERS.pop(self.address, None)
        if not instance_freed:
            _UNFREED.append(self)


#: log channels of instances that were never freed (their FMU may still use the environment)
_UNFREED: list[LogChannel] = []


def log_plan(setting: bool | str, categories: list[str], debug: bool) -> tuple[bool, list[str] | None, int]:
    """(loggingOn at instantiation, categories for SetDebugLogging or None, threshold) for a setting.

    ``True`` (default): warnings and errors only: the FMU's status categories if it declares any,
    else everything is switched on and the threshold drops the rest before Python sees it.
    ``"all"`` or ``--debug``: everything. ``False``: loggingOn = false; only errors still reach the
    adapter (for its error reports, not the log), and the last message is kept as always.
    """
    if setting is False:
        return False, None, ERROR
    if debug or setting == "all":
        return True, None, OK
    chosen = [c for c in categories if c in STATUS_CATEGORIES]
    return True, (chosen or None), WARNING
