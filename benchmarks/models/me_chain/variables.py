"""Variable table of the mass-chain Model Exchange FMU (built by cosim.fmubuild for FMI 2.0 and 3.0).

N_MASSES equal masses in a line, each tied to its neighbours by a spring and a damper, the first to
a wall; a force input on the last. 2 x N_MASSES continuous states (positions and velocities), no
event indicators: the plain-rk4 workload of benchmarks/me_kernel.py (20 states). For the compiled
loop's tests it also has time events: every ``t_tick`` seconds (0: none) an event toggles ``phase``
and counts ``ticks``, and at ``t_stop`` the FMU asks to terminate. ``stiffness`` large enough makes
rk4 at the default substep diverge. Starts stretched: x_i = 1 mm * i.
"""

from cosim.fmubuild import Boolean, Integer, Real

IDENTIFIER = "me_chain"
DESCRIPTION = "chain of masses, springs and dampers (Model Exchange benchmark and test FMU)"
INTERFACES = ("me",)
N_MASSES = 10

_T = "assumption: benchmark value"

VARIABLES = [
    Real("force", "input", start=0.0, unit="N", min=-1e6, max=1e6, description="force on the last mass"),
    Real("mass", "parameter", start=1.0, unit="kg", min=1e-9, description="each mass", source=_T),
    Real("stiffness", "parameter", start=1e4, unit="N/m", min=0.0, description="each spring", source=_T),
    Real("damping", "parameter", start=2.0, unit="N.s/m", min=0.0, description="each damper", source=_T),
    Real("t_tick", "parameter", start=0.0, unit="s", min=0.0, description="time-event period (0: none)",
         source=_T),
    Real("t_stop", "parameter", start=1e300, unit="s", description="time event asking to terminate", source=_T),
    Integer("ticks", "output", description="time events so far"),
    Boolean("phase", "output", description="toggled at every tick"),
]
for _i in range(1, N_MASSES + 1):
    VARIABLES += [
        Real(f"x{_i}", "output", start=0.001 * _i, initial="exact", unit="m", description=f"position of mass {_i}"),
        Real(f"der(x{_i})", "local", unit="m/s", derivative=f"x{_i}", description=f"dx{_i}/dt"),
        Real(f"v{_i}", "local", start=0.0, initial="exact", unit="m/s", description=f"velocity of mass {_i}"),
        Real(f"der(v{_i})", "local", unit="m/s2", derivative=f"v{_i}", description=f"dv{_i}/dt"),
    ]
