"""Variable table of a linear state-space test FMU (co-simulation, RK4 inside): x' = A x + B u, y = C x + D u.

Three states, two inputs, two outputs; every matrix entry is a parameter (a11 ... d22), so the
linearisation tests (tests/test_linearize.py) compare against matrices they choose themselves.
"""

from cosim.fmubuild import Real

IDENTIFIER = "linear_ss_cs"
DESCRIPTION = "linear state-space system x' = A x + B u, y = C x + D u (3 states, 2 inputs, 2 outputs)"
DEFAULT_EXPERIMENT = dict(startTime=0.0, stopTime=1.0, stepSize=1e-3)
INTERNAL_STEP = "h_internal"

_T = "assumption: test value"
_DEFAULTS = {"a": [[0.0, 1.0, 0.0], [-40.0, -2.0, 0.5], [0.0, 0.0, -8.0]],
             "b": [[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]],
             "c": [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
             "d": [[0.0, 0.0], [0.0, 0.3]]}

VARIABLES = [
    *[Real(f"{m}{i + 1}{j + 1}", "parameter", start=v, description=f"{m.upper()}[{i + 1},{j + 1}]", source=_T)
      for m, rows in _DEFAULTS.items() for i, row in enumerate(rows) for j, v in enumerate(row)],
    Real("h_internal", "parameter", start=1e-4, unit="s", min=1e-7, max=1e-2, description="RK4 substep",
         source=_T),
    Real("u1", "input", start=0.0, description="input 1"),
    Real("u2", "input", start=0.0, description="input 2"),
    Real("y1", "output", description="output 1"),
    Real("y2", "output", description="output 2"),
]
