"""Example FMU (FMI 2.0 co-simulation, exported with pythonfmu): x' = v.

Integrates its input v over each communication step with the input held (zero-order hold):
x(t+h) = x(t) + h*v(t). Together with velocity.py it forms a harmonic oscillator split in two.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class position(Fmi2Slave):
    description = "position integrator x' = v"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0 = 1.0
        self.v = 0.0
        self.x = 1.0
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                    description="initial position [m]"))
        self.register_variable(Real("v", causality=Fmi2Causality.input, description="velocity [m/s]"))
        self.register_variable(Real("x", causality=Fmi2Causality.output, description="position [m]"))

    def exit_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        self.x = self.x + step_size * self.v
        return True
