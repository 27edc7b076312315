"""Example FMU (FMI 3.0 co-simulation, exported with pythonfmu3): v' = -omega^2 x.

v(t+h) = v(t) - h*omega^2*x(t) with x held over the step.
"""
from pythonfmu3 import Fmi3Causality, Fmi3Slave, Fmi3Variability, Float64


class velocity(Fmi3Slave):
    description = "velocity integrator v' = -omega^2 x"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.omega = 6.283185307179586
        self.v0 = 0.0
        self.x = 0.0
        self.v = 0.0
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("omega", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.fixed, description="angular frequency [rad/s]"))
        self.register_variable(Float64("v0", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed,
                                       description="initial velocity [m/s]"))
        self.register_variable(Float64("x", causality=Fmi3Causality.input, description="position [m]"))
        self.register_variable(Float64("v", causality=Fmi3Causality.output, description="velocity [m/s]"))

    def exit_initialization_mode(self):
        self.v = self.v0

    def do_step(self, current_time, step_size):
        self.v = self.v - step_size * self.omega ** 2 * self.x
        return True
