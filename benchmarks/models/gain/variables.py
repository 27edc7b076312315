"""Trivial benchmark model: y = -k u."""
from fmus.toolchain.variables import Real

IDENTIFIER = "bench_gain"
DESCRIPTION = "y = -k u, for measuring master overhead"
VARIABLES = [
    Real("k", "parameter", start=1.0, description="gain", source="assumption: benchmark"),
    Real("h_internal", "parameter", start=1e-3, unit="s", min=1e-9, description="substep",
         source="assumption: benchmark"),
    Real("u", "input", start=0.0, description="input"),
    Real("y", "output", description="-k u"),
]
