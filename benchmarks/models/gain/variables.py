"""Trivial benchmark model: y = -k u."""
from cosim.fmubuild import Real

IDENTIFIER = "bench_gain"
DESCRIPTION = "y = -k u, for measuring master overhead"
INTERNAL_STEP = "h_internal"
VARIABLES = [
    # k = 0.1: the loop x' = -k x decays as exp(-k t); with k = 1 the state went subnormal after t = 708 s
    # (700 000 steps of 1 ms) and stayed there (Euler rounds h x to 0), so every later step paid the
    # CPU's subnormal penalty and the benchmark measured floating-point microcode, not the master.
    Real("k", "parameter", start=0.1, description="gain", source="assumption: benchmark"),
    Real("h_internal", "parameter", start=1e-3, unit="s", min=1e-9, description="substep",
         source="assumption: benchmark"),
    Real("u", "input", start=0.0, description="input"),
    Real("y", "output", description="-k u"),
]
