"""Drive one co-simulation FMU by hand (tests, linearisation) through cosim's own adapters.

:class:`FmuRunner` sets and reads variables by name, steps, simulates with per-step inputs, and
reads or perturbs the continuous states of FMUs built by ``cosim.fmubuild`` through serialized FMU
states (the snapshot header written by ``glue/fmi_glue.c`` publishes where the states live). Every
FMI call goes through :func:`cosim.components.fmu_component`, so logging (the one process-wide
FMI 2 logger), status checks and error messages are the master's: a failed call raises
:class:`cosim.errors.SimulationError` quoting the FMU's message.
"""

from __future__ import annotations

import itertools
import struct
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from ..components import fmu_component
from ..fmu import load_fmu_info

#: mirrors SnapHeader in glue/fmi_glue.c: magic, total, vars, state sizes, n_steps, start_time, time,
#: nx, x_offset, glue_state, base_time, n_base, h_sub
SNAP_HEADER = struct.Struct("<8sQQQQddQQqdQd")
_TIME, _NX, _X_OFFSET = 6, 7, 8

Inputs = Callable[[int, float], "Mapping[str, float] | None"]
_NAMES = itertools.count(1)


class FmuRunner:
    """One co-simulation FMU instance: values by name, lifecycle, stepping, FMU-state snapshots."""

    def __init__(self, fmu: str | Path, instance_name: str | None = None, logging_on: bool = False,
                 start_time: float = 0.0, stop_time: float = 1e9):
        self.path = Path(fmu)
        self.info = load_fmu_info(self.path)
        # a name of its own: FMI 2 log messages are routed to their instance by name
        self.comp = fmu_component(instance_name or f"fmu{next(_NAMES)}", self.info, logging_on=logging_on)
        self.time = start_time
        self._closed = False
        try:
            self.comp.instantiate(start_time, stop_time)
            self.comp.bind({}, {}, {})
        except Exception:
            self.close()
            raise

    @property
    def fmu(self):
        """fmpy's object for the instance (FMU2Slave / FMU3Slave), for calls the adapter does not make."""
        return self.comp.fmu

    @property
    def messages(self) -> list[str]:
        """The FMU's most recent log messages (with logging off: its errors and refusals only)."""
        return list(self.comp.messages)

    def errors(self) -> list[str]:
        return self.messages

    # -- values by name ------------------------------------------------------------------------
    def vr(self, name: str) -> int:
        try:
            return self.info.variables[name].value_reference
        except KeyError:
            raise KeyError(f"{self.path.name} has no variable {name!r}") from None

    def set(self, **values) -> None:
        self.comp.set_start_values(values)

    def get(self, *names: str) -> list:
        return self.comp.get_values(names)

    def get1(self, name: str):
        return self.get(name)[0]

    # -- lifecycle -----------------------------------------------------------------------------
    def enter_init(self, **values) -> None:
        self.set(**values)
        self.comp.enter_initialization()

    def exit_init(self) -> None:
        self.comp.exit_initialization()

    def initialize(self, **values) -> None:
        """Set parameters/inputs by name, run the initialization phase, enter step mode."""
        self.enter_init(**values)
        self.exit_init()

    def step(self, h: float) -> None:
        self.comp.do_step(self.time, h)
        self.time += h  # only for the next call's communication point; the FMU counts steps itself

    def simulate(self, n_steps: int, h: float, outputs: list[str], inputs: Inputs | None = None) -> np.ndarray:
        """Step ``n_steps`` times; return an array (n_steps+1, 1+len(outputs)) with time first.

        ``inputs(k, t) -> dict | None`` sets inputs by name before step k (at t = t0 + k h).
        """
        reals = [self.info.variables[n] for n in outputs]
        res = np.empty((n_steps + 1, len(outputs) + 1))
        buf = np.zeros(len(outputs))
        fast = all(v.kind == "real" for v in reals)
        if fast:   # outputs read into a buffer by the adapter's raw calls, as in the master
            self.comp.bind({}, {"real": reals}, {"real": buf})
        t0 = self.time

        def read(row: int, t: float) -> None:
            if fast:
                self.comp.read_outputs()
                res[row, 1:] = buf
            else:
                res[row, 1:] = self.get(*outputs)
            res[row, 0] = t

        try:
            read(0, t0)
            for k in range(n_steps):
                t = t0 + k * h
                values = inputs(k, t) if inputs is not None else None
                if values:
                    self.set(**values)
                self.comp.do_step(t, h)
                read(k + 1, t0 + (k + 1) * h)
        finally:
            if fast:
                self.comp.bind({}, {}, {})
        self.time = t0 + n_steps * h
        return res

    # -- states via serialized FMU state -------------------------------------------------------
    def snapshot(self) -> bytes:
        f = self.fmu
        if self.comp.fmi_major == 2:
            st = f.getFMUstate()
            blob = f.serializeFMUstate(st)
            f.freeFMUstate(st)
        else:
            st = f.getFMUState()
            blob = f.serializeFMUState(st)
            f.freeFMUState(st)
        return bytes(blob)

    def restore(self, blob: bytes) -> None:
        f = self.fmu
        if self.comp.fmi_major == 2:
            st = f.deSerializeFMUstate(blob)
            f.setFMUstate(st)
            f.freeFMUstate(st)
        else:
            st = f.deserializeFMUState(blob)
            f.setFMUState(st)
            f.freeFMUState(st)
        self.time = SNAP_HEADER.unpack_from(blob)[_TIME]

    @staticmethod
    def states_of(blob: bytes) -> np.ndarray:
        hdr = SNAP_HEADER.unpack_from(blob)
        return np.frombuffer(blob, dtype="<f8", count=hdr[_NX], offset=hdr[_X_OFFSET]).copy()

    @staticmethod
    def with_states(blob: bytes, x) -> bytes:
        hdr = SNAP_HEADER.unpack_from(blob)
        nx, off = hdr[_NX], hdr[_X_OFFSET]
        b = bytearray(blob)
        b[off:off + 8 * nx] = np.asarray(x, dtype="<f8").tobytes()
        return bytes(b)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.comp.terminate()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
