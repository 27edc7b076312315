"""cosim: a small, generic fixed-step co-simulation master for FMI 2.0 / 3.0 FMUs.

This package knows nothing about trucks: it runs any FMUs described in a TOML system file.
"""

__version__ = "0.1.0"

from .api import System, load_system, run  # noqa: E402
from .components import Component, PythonComponent  # noqa: E402
from .errors import CosimError, SimulationError, ValidationError  # noqa: E402
from .recorder import Result, read_result_csv  # noqa: E402
from .sweep import sweep  # noqa: E402  (cosim.sweep(...): the function; cosim.sweep.* modules stay importable)

__all__ = ["System", "load_system", "run", "Component", "PythonComponent", "CosimError", "SimulationError",
           "ValidationError", "Result", "read_result_csv", "sweep", "__version__"]
