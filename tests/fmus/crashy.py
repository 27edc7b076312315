"""Deliberately crashing test FMU (FMI 2.0 CS, pythonfmu) for the process-isolation tests.

At the first step that reaches ``fail_time`` it fails the hard way, by ``mode``:
0 segmentation fault (SIGSEGV), 1 abort (SIGABRT), 2 hang (sleeps for an hour),
3 the process exits (``os._exit(3)``). Before that, ``y = u + t``.
"""
import os
import signal
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class crashy(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_time = 1e9
        self.mode = 0
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("fail_time", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time + step_size > self.fail_time + 1e-12:
            if self.mode == 0:
                os.kill(os.getpid(), signal.SIGSEGV)
            elif self.mode == 1:
                os.abort()
            elif self.mode == 2:
                time.sleep(3600)
            else:
                os._exit(3)
        self.y = self.u + current_time + step_size
        return True
