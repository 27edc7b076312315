"""Trivial benchmark model: y = -k u."""
from cosim.fmubuild import Real

IDENTIFIER = "bench_gain"
DESCRIPTION = "y = -k u, for measuring master overhead"
INTERNAL_STEP = "h_internal"
VARIABLES = [
    Real("k", "parameter", start=1.0, description="gain", source="assumption: benchmark"),
    Real("h_internal", "parameter", start=1e-3, unit="s", min=1e-9, description="substep",
         source="assumption: benchmark"),
    Real("u", "input", start=0.0, description="input"),
    Real("y", "output", description="-k u"),
]
