"""Test FMU (FMI 2.0 CS, pythonfmu) that segfaults after ``crash_after`` seconds of wall time.

For the crash-safe result streaming test: it runs in process (no isolation), so its crash takes
the master down. ``wall`` is the wall time since instantiation at the end of each step (the age
of a row when the crash comes is ``crash_after - wall``); each step sleeps ``step_sleep`` seconds.
"""
import os
import signal
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class wallclock_crash(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.crash_after = 3.0
        self.step_sleep = 0.001
        self.wall = 0.0
        self.t0 = time.monotonic()
        self.register_variable(Real("crash_after", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("step_sleep", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("wall", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        time.sleep(self.step_sleep)
        self.wall = time.monotonic() - self.t0
        if self.wall > self.crash_after:
            os.kill(os.getpid(), signal.SIGSEGV)
        return True
