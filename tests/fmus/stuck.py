"""Test FMU (FMI 2.0 CS, pythonfmu) that gets stuck in native code at ``stuck_time``: y = u + t before.

At the first step reaching ``stuck_time`` its doStep locks a mutex it already holds (through ctypes),
so the call never returns and no Python code runs in that thread: the case where only a signal
watchdog can end the run. Used by tests/test_signals.py.
"""
import ctypes

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class stuck(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.stuck_time = 1e9
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("stuck_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time + step_size > self.stuck_time + 1e-12:
            libc = ctypes.CDLL(None)
            mutex = ctypes.create_string_buffer(64)   # all zeros: PTHREAD_MUTEX_INITIALIZER (glibc)
            libc.pthread_mutex_lock(mutex)
            libc.pthread_mutex_lock(mutex)            # a default mutex locked twice: blocks for ever
        self.y = self.u + current_time + step_size
        return True
