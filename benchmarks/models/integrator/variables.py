"""Trivial benchmark model: x' = u (one Euler substep per communication step)."""
from cosim.fmubuild import Real

IDENTIFIER = "bench_integrator"
DESCRIPTION = "x' = u, for measuring master overhead"
INTERNAL_STEP = "h_internal"
VARIABLES = [
    Real("h_internal", "parameter", start=1e-3, unit="s", min=1e-9, description="substep",
         source="assumption: benchmark"),
    Real("u", "input", start=0.0, description="rate"),
    Real("x", "output", description="integral of u"),
]
