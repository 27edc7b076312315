"""Variable table of the Model Exchange test FMU (built by cosim.fmubuild for FMI 2.0 and 3.0).

States: a bouncing ball (h, v; state event on impact, e = restitution), a first-order lag
x' = (u + boost - x)/tau (analytic solution for the convergence tests), and ramp' = level where
level steps from 0 to 1 at the time event t_switch. step_every > 0 asks for event mode after every
step_every-th completed integrator step (step events, counted in step_events). The integer input
boost is discrete: the glue refuses it in continuous-time mode, like a strict FMU.
"""

from cosim.fmubuild import Integer, Real

IDENTIFIER = "me_ball"
DESCRIPTION = "bouncing ball, first-order lag and a ramp with a time event (Model Exchange test FMU)"
INTERFACES = ("me",)
HOOKS = ("completed_step",)

_T = "assumption: test value"

VARIABLES = [
    Real("h", "output", start=1.0, initial="exact", description="ball height"),
    Real("der(h)", "local", derivative="h", description="dh/dt"),
    Real("v", "output", start=0.0, initial="exact", description="ball velocity"),
    Real("der(v)", "local", derivative="v", description="dv/dt"),
    Real("x", "output", start=0.0, initial="exact", description="lag state"),
    Real("der(x)", "local", derivative="x", description="dx/dt"),
    Real("ramp", "output", start=0.0, initial="exact", description="integral of level"),
    Real("der(ramp)", "local", derivative="ramp", description="d ramp/dt"),
    Real("u", "input", start=1.0, description="lag input"),
    Real("g", "parameter", start=9.81, description="gravity", source=_T),
    Real("e", "parameter", start=0.7, description="restitution", source=_T),
    Real("tau", "parameter", start=0.1, min=1e-9, description="lag time constant", source=_T),
    Real("t_switch", "parameter", start=0.3337, description="time event: level 0 -> 1", source=_T),
    Real("level", "output", "discrete", description="0 before t_switch, 1 after"),
    Real("t_bounce", "output", "discrete", description="time of the last impact (-1: none yet)"),
    Real("t_event", "output", "discrete", description="time the level switched (-1: not yet)"),
    Integer("bounces", "output", description="impacts so far"),
    Integer("step_every", "parameter", start=0, min=0, description="step event every n completed steps (0: none)",
            source=_T),
    Integer("step_events", "output", description="step events so far"),
    Real("z", "local", event_indicator=True, description="impact indicator: h while falling or below 0, else 1"),
    Integer("boost", "input", start=0, description="discrete input added to u"),
]
