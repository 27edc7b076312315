"""First-order lag x' = (u - x)/tau as an FMI 3.0 Model Exchange FMU written with pythonfmu3."""
from typing import List

from pythonfmu3 import Fmi3Causality, Fmi3Initial, Fmi3SlaveBase, Fmi3Variability, Float64, ModelExchange


class lag_me3(Fmi3SlaveBase, ModelExchange):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = "x' = (u - x)/tau, Model Exchange"
        self.time = 0.0
        self.x = 0.0
        self.derx = 0.0
        self.u = 0.0
        self.tau = 0.1
        self.register_variable(Float64("time", causality=Fmi3Causality.independent, variability=Fmi3Variability.continuous))
        self.register_variable(Float64("x", causality=Fmi3Causality.output, start=0.0, variability=Fmi3Variability.continuous,
                                       initial=Fmi3Initial.exact))
        self.register_variable(Float64("derx", causality=Fmi3Causality.local, variability=Fmi3Variability.continuous,
                                       derivative=1))
        self.register_variable(Float64("u", causality=Fmi3Causality.input, start=0.0, variability=Fmi3Variability.continuous))
        self.register_variable(Float64("tau", causality=Fmi3Causality.parameter, start=0.1, variability=Fmi3Variability.fixed))

    def get_continuous_state_derivatives(self) -> List[float]:
        self.derx = (self.u - self.x) / self.tau
        return [self.derx]
