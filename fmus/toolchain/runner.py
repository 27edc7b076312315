"""A small direct FMU driver on top of FMPy (FMI 2 and 3 co-simulation) for tests and tools.

It captures the FMU's log messages, resolves names once, steps with preallocated buffers and
can read/perturb the continuous states of our own FMUs through serialized FMU states (the
snapshot header written by fmi_glue.c publishes where the states live).
"""

from __future__ import annotations

import ctypes
import shutil
import struct
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException

SNAP_HEADER = struct.Struct("<8sQQQQddQQqq")  # mirrors SnapHeader in fmi_glue.c


class FmuRunner:
    """Instantiate one co-simulation FMU, set values by name, step, read outputs."""

    def __init__(self, fmu: str | Path, instance_name: str = "instance", logging_on: bool = False):
        self.path = Path(fmu)
        self.md = read_model_description(str(self.path))
        self.version = 3 if self.md.fmiVersion.startswith("3") else 2
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.unzipdir = extract(str(self.path))
        self.messages: list[tuple[int, str]] = []
        kwargs = dict(guid=self.md.guid, unzipDirectory=self.unzipdir,
                      modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name)
        if self.version == 2:
            from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                                   fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

            self.fmu = FMU2Slave(**kwargs)

            def logger(env, name, status, category, message):
                self.messages.append((status, message.decode("utf-8", "replace")))

            cb = fmi2CallbackFunctions()
            cb.logger = fmi2CallbackLoggerTYPE(logger)
            libc = ctypes.CDLL(None)
            libc.calloc.restype = ctypes.c_void_p
            libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
            libc.free.argtypes = [ctypes.c_void_p]
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: libc.calloc(n, s))
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: libc.free(p))
            self._cb = cb
            self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        else:
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(**kwargs)

            def log3(env, status, category, message):
                self.messages.append((status, message.decode("utf-8", "replace")))

            self.fmu.instantiate(loggingOn=logging_on, logMessage=log3)
        self.time = 0.0
        self._closed = False

    # -- values by name ------------------------------------------------------------------------
    def vr(self, name: str) -> int:
        try:
            return self.vars[name].valueReference
        except KeyError:
            raise KeyError(f"{self.path.name} has no variable {name!r}") from None

    def set(self, **values) -> None:
        for name, value in values.items():
            v = self.vars[name]
            if v.type in ("Real", "Float64"):
                (self.fmu.setReal if self.version == 2 else self.fmu.setFloat64)([v.valueReference], [float(value)])
            elif v.type in ("Integer", "Int32"):
                (self.fmu.setInteger if self.version == 2 else self.fmu.setInt32)([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean([v.valueReference], [bool(value)])
            else:
                raise TypeError(f"{name}: unsupported type {v.type}")

    def get(self, *names: str) -> list:
        out = []
        for name in names:
            v = self.vars[name]
            if v.type in ("Real", "Float64"):
                out += (self.fmu.getReal if self.version == 2 else self.fmu.getFloat64)([v.valueReference])
            elif v.type in ("Integer", "Int32"):
                out += (self.fmu.getInteger if self.version == 2 else self.fmu.getInt32)([v.valueReference])
            else:
                out += self.fmu.getBoolean([v.valueReference])
        return out

    def get1(self, name: str):
        return self.get(name)[0]

    # -- lifecycle -----------------------------------------------------------------------------
    def enter_init(self, start_time: float = 0.0, **values) -> None:
        self.set(**values)
        if self.version == 2:
            self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode(**({"startTime": start_time} if self.version == 3 else {}))
        self.time = start_time

    def exit_init(self) -> None:
        self.fmu.exitInitializationMode()

    def initialize(self, start_time: float = 0.0, **values) -> None:
        """Set parameters/inputs by name, run the initialization phase, enter step mode."""
        self.enter_init(start_time, **values)
        self.exit_init()

    def step(self, h: float) -> None:
        self.fmu.doStep(self.time, h)
        self.time += h  # only for the next call's communication point; the FMU counts steps itself

    def simulate(self, n_steps: int, h: float, outputs: list[str], inputs=None) -> np.ndarray:
        """Step ``n_steps`` times; return an array (n_steps+1, 1+len(outputs)) with time first.

        ``inputs(k, t) -> dict | None`` sets Real inputs by name before step k.
        """
        vrs = (ctypes.c_uint32 * len(outputs))(*[self.vr(n) for n in outputs])
        buf = (ctypes.c_double * len(outputs))()
        res = np.empty((n_steps + 1, len(outputs) + 1))
        t0 = self.time
        if self.version == 2:
            get = lambda: self.fmu.fmi2GetReal(self.fmu.component, vrs, len(outputs), buf)  # noqa: E731
        else:
            get = lambda: self.fmu.fmi3GetFloat64(self.fmu.component, vrs, len(outputs), buf, len(outputs))  # noqa: E731
        get()
        res[0, 0] = t0
        res[0, 1:] = buf
        for k in range(n_steps):
            t = t0 + k * h
            if inputs is not None:
                vals = inputs(k, t)
                if vals:
                    self.set(**vals)
            self.fmu.doStep(t, h)
            get()
            res[k + 1, 0] = t0 + (k + 1) * h
            res[k + 1, 1:] = buf
        self.time = t0 + n_steps * h
        return res

    # -- states via serialized FMU state -------------------------------------------------------
    def snapshot(self) -> bytes:
        if self.version == 2:
            st = self.fmu.getFMUstate()
            blob = self.fmu.serializeFMUstate(st)
            self.fmu.freeFMUstate(st)
        else:
            st = self.fmu.getFMUState()
            blob = self.fmu.serializeFMUState(st)
            self.fmu.freeFMUState(st)
        return bytes(blob)

    def restore(self, blob: bytes) -> None:
        if self.version == 2:
            st = self.fmu.deSerializeFMUstate(blob)
            self.fmu.setFMUstate(st)
            self.fmu.freeFMUstate(st)
        else:
            st = self.fmu.deserializeFMUState(blob)
            self.fmu.setFMUState(st)
            self.fmu.freeFMUState(st)
        hdr = SNAP_HEADER.unpack_from(blob)
        self.time = hdr[6]

    @staticmethod
    def states_of(blob: bytes) -> np.ndarray:
        hdr = SNAP_HEADER.unpack_from(blob)
        nx, off = hdr[7], hdr[8]
        return np.frombuffer(blob, dtype="<f8", count=nx, offset=off).copy()

    @staticmethod
    def with_states(blob: bytes, x: np.ndarray) -> bytes:
        hdr = SNAP_HEADER.unpack_from(blob)
        nx, off = hdr[7], hdr[8]
        b = bytearray(blob)
        b[off:off + 8 * nx] = np.asarray(x, dtype="<f8").tobytes()
        return bytes(b)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self.fmu.terminate()
        except (FMICallException, Exception):
            pass
        try:
            self.fmu.freeInstance()
        except Exception:
            pass
        shutil.rmtree(self.unzipdir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def errors(self) -> list[str]:
        return [m for s, m in self.messages if s >= 3]
