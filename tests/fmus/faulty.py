"""Deliberately faulty test FMU (FMI 2.0 CS, pythonfmu): fails at ``fail_time`` in one of three ways.

mode 0: doStep returns an error status (pythonfmu: fmi2Fatal, the step raises); mode 1: output ``y`` turns NaN;
mode 2: doStep asks to end the simulation (pythonfmu: the step returns False, so fmi2DoStep returns
Discard with fmi2Terminated = true). Also has an Integer output ``count`` (steps taken) for
type-mismatch tests.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class faulty(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_time = 1e9
        self.mode = 0
        self.u = 0.0
        self.y = 0.0
        self.count = 0
        self.register_variable(Real("fail_time", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Integer("count", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.count += 1
        if current_time + step_size > self.fail_time + 1e-12:
            if self.mode == 0:
                self.log("deliberate failure: fail_time reached", Fmi2Status.error)
                raise RuntimeError("deliberate failure: fail_time reached")
            if self.mode == 2:
                self.log("deliberate stop: fail_time reached", Fmi2Status.warning)
                return False
            self.y = float("nan")
            return True
        self.y = self.u + current_time + step_size
        return True
