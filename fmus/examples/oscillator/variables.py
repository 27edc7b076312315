"""Variable table of the toolchain's example model: a damped mass-spring oscillator."""

from cosim.fmubuild import Boolean, Integer, Real

IDENTIFIER = "oscillator"
DESCRIPTION = "Damped mass-spring oscillator driven by a force input (toolchain example)"
DEFAULT_EXPERIMENT = dict(startTime=0.0, stopTime=2.0, stepSize=1e-3)
INTERNAL_STEP = "h_internal"   # RK4 substep; any communication step (a last shorter substep if needed)

VARIABLES = [
    Real("mass", "parameter", start=1.0, unit="kg", min=0.0, description="moving mass",
         source="assumption: example value"),
    Real("stiffness", "parameter", start=400.0, unit="N/m", min=0.0, description="spring rate",
         source="assumption: example value"),
    Real("damping", "parameter", start=2.0, unit="N.s/m", min=0.0, description="damper rate",
         source="assumption: example value"),
    Real("x0", "parameter", start=0.01, unit="m", description="initial displacement",
         source="assumption: example value"),
    Real("h_internal", "parameter", start=1e-4, unit="s", min=1e-7, max=1e-2,
         description="fixed internal RK4 substep", source="assumption: example value"),
    Integer("n_substeps_per_output", "parameter", start=1, min=1, description="unused example Integer",
            source="assumption: example value"),
    Boolean("enable_force", "parameter", start=True, description="apply the force input",
            source="assumption: example value"),
    Real("force", "input", start=0.0, unit="N", description="external force, + along x"),
    Real("x", "output", unit="m", description="displacement"),
    Real("v", "output", unit="m/s", description="velocity"),
    Real("energy", "output", unit="J", description="kinetic + potential energy"),
    Integer("steps_taken", "output", description="internal substeps since start"),
    Boolean("moving_right", "output", description="v > 0"),
]
