"""Variable table of a linear state-space test FMU (Model Exchange): x' = A x + B u, y = C x + D u.

The same system as ``linear_ss_cs`` (three states, two inputs, two outputs, every matrix entry a
parameter), as Model Exchange: the importer integrates, ``cosim linearize`` reads the derivatives.
"""

from cosim.fmubuild import Real

IDENTIFIER = "linear_ss_me"
DESCRIPTION = "linear state-space system x' = A x + B u, y = C x + D u (Model Exchange)"
INTERFACES = ("me",)
DEFAULT_EXPERIMENT = dict(startTime=0.0, stopTime=1.0, stepSize=1e-3)

_T = "assumption: test value"
_DEFAULTS = {"a": [[0.0, 1.0, 0.0], [-40.0, -2.0, 0.5], [0.0, 0.0, -8.0]],
             "b": [[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]],
             "c": [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
             "d": [[0.0, 0.0], [0.0, 0.3]]}

VARIABLES = [
    *[Real(f"{m}{i + 1}{j + 1}", "parameter", start=v, description=f"{m.upper()}[{i + 1},{j + 1}]", source=_T)
      for m, rows in _DEFAULTS.items() for i, row in enumerate(rows) for j, v in enumerate(row)],
    *[r for i in (1, 2, 3) for r in (Real(f"x{i}", "output", start=0.0, initial="exact", description=f"state {i}"),
                                     Real(f"der(x{i})", "local", derivative=f"x{i}", description=f"dx{i}/dt"))],
    Real("u1", "input", start=0.0, description="input 1"),
    Real("u2", "input", start=0.0, description="input 2"),
    Real("y1", "output", description="output 1"),
    Real("y2", "output", description="output 2"),
]
