"""Variable table of the modal cabin controller FMU (Evers et al., ACC 2009; see controller/README.md).

Defaults equal controller.design.CabinParameters (a test checks it). Inputs and outputs use the
plant interface's names, so the master connects them name to name.
"""

from cosim.fmubuild import Boolean, Real

IDENTIFIER = "cabin_controller"
DESCRIPTION = ("Modal cabin controller: I/O decoupling with anti-twist allocation, off-diagonal spring "
               "compensation, attitude feed-forward, and skyhook + stiffness + integral loop per mode")
DEFAULT_EXPERIMENT = dict(startTime=0.0, stopTime=10.0, stepSize=1e-3)
# a sampled controller: one sample per communication step, which must equal sample_time (FMI 3
# fixedInternalStepSize, canHandleVariableCommunicationStepSize = false); another step is refused
# with Discard before anything is computed, so the next right step works
INTERNAL_STEP = "sample_time"
COMMUNICATION_STEP = "internal"

_T1 = "paper: Table I"


def _p(name, start, unit, description, source=_T1, **kw):
    return Real(name, "parameter", start=start, unit=unit, description=description, source=source, **kw)


VARIABLES = [
    # ---- geometry and cabin (Table I) --------------------------------------------------------
    _p("l_f", 0.94, "m", "S to the front mounts/actuators (x = +l_f)", min=1e-3),
    _p("l_r", 1.14, "m", "S to the rear mounts/actuators (x = -l_r)", min=1e-3),
    _p("b_l", 0.56, "m", "S to the left mounts (y = +b_l)", min=1e-3),
    _p("b_r", 0.56, "m", "S to the right mounts (y = -b_r)", min=1e-3),
    _p("x_sense", 0.0, "m", "extension: the strokes' heave is sensed x_sense ahead of S (0: at S, the paper)",
       source="assumption: controller/README.md, reference point (cosim design --reference)"),
    _p("h", 0.97, "m", "cabin CG height above S (mount plane), used by the feed-forward"),
    _p("m", 1300.0, "kg", "cabin mass", min=0.0),
    _p("g", 9.81, "m/s2", "gravitational acceleration", source="assumption: standard value"),
    _p("c_s", 60000.0, "N/m", "passive spring per corner (for the off-diagonal compensation)", min=0.0),
    _p("d_s", 4000.0, "N.s/m", "passive damper per corner (used only with compensate_damping)", min=0.0,
       source="paper: Table I (0 or 4000)"),
    # ---- eq. 18 gains -------------------------------------------------------------------------
    _p("I_z", 200000.0, None, "heave integral gain [N/(m s)] (Table I says Nm/s)", min=0.0),
    _p("I_phi", 70000.0, None, "roll integral gain [N m/(rad s)] (Table I says Nm/s)", min=0.0),
    _p("I_theta", 100000.0, None, "pitch integral gain [N m/(rad s)] (Table I says Nm/s)", min=0.0),
    _p("c_z", 240000.0, "N/m", "total heave stiffness"),
    _p("c_phi", 200000.0, "N.m/rad", "total roll stiffness (Table I says N/rad)"),
    _p("c_theta", 200000.0, "N.m/rad", "total pitch stiffness (Table I says N/rad)"),
    _p("d_z", 35000.0, "N.s/m", "heave skyhook damping d_sky^z", min=0.0),
    _p("d_phi", 40000.0, "N.m.s/rad", "roll skyhook damping d_sky^phi (Table I says Ns/rad)", min=0.0),
    _p("d_theta", 50000.0, "N.m.s/rad", "pitch skyhook damping d_sky^theta (Table I says Ns/rad)", min=0.0),
    # ---- implementation -----------------------------------------------------------------------
    _p("lowpass_cutoff", 10.0, "Hz", "cut-off of the first-order low-pass on a_x, a_y (<= 0: no filter)",
       source="paper: 10 Hz first-order low-pass (eq. 15)"),
    _p("force_limit", 10000.0, "N", "actuator force limit per corner, with anti-windup (<= 0: none)",
       source="assumption: docs/assumptions.md §5, 5-10 kN"),
    _p("sample_time", 1e-3, "s", "controller sample time = the only accepted communication step",
       min=1e-6, max=1.0, source="assumption: 1 kHz, docs/assumptions.md §8"),
    Boolean("skyhook_on", "parameter", start=True, description="skyhook damping on the absolute rates",
            source="paper: eq. 18"),
    Boolean("feedforward_on", "parameter", start=True, description="attitude feed-forward -w~ of a_x, a_y",
            source="paper: eq. 15 (pitch sign fixed)"),
    Boolean("carry_static_weight", "parameter", start=True,
            description="actuators carry m g (docs/assumptions.md §1.4 option (a)); false for plants with preloaded springs",
            source="paper: eq. 13/15, -w~_1 = +m g"),
    Boolean("compensate_damping", "parameter", start=False,
            description="extension: also cancel the off-diagonal passive damper terms d_s G~_s qdot",
            source="assumption: off in the paper (energy), docs/assumptions.md §1.5 item 4"),
    # ---- inputs (plant interface names) --------------------------------------------------------
    *[Real(f"stroke_{c}", "input", start=0.0, unit="m",
           description=f"corner stroke {c}, + = extension, 0 at nominal height") for c in ("fl", "fr", "rl", "rr")],
    *[Real(f"stroke_rate_{c}", "input", start=0.0, unit="m/s", description=f"corner stroke rate {c}")
      for c in ("fl", "fr", "rl", "rr")],
    Real("cabin_heave_velocity", "input", start=0.0, unit="m/s", description="absolute cabin heave velocity, + up"),
    Real("cabin_roll_rate", "input", start=0.0, unit="rad/s", description="absolute cabin roll rate, + left up"),
    Real("cabin_pitch_rate", "input", start=0.0, unit="rad/s", description="absolute cabin pitch rate, + nose down"),
    Real("chassis_accel_x", "input", start=0.0, unit="m/s2", description="chassis acceleration at the mounts, + forward"),
    Real("chassis_accel_y", "input", start=0.0, unit="m/s2", description="chassis acceleration at the mounts, + left"),
    Real("test_force_heave", "input", start=0.0, unit="N", description="external modal test input added to u^C_z"),
    Real("test_moment_roll", "input", start=0.0, unit="N.m", description="external modal test input added to u^C_phi"),
    Real("test_moment_pitch", "input", start=0.0, unit="N.m", description="external modal test input added to u^C_theta"),
    # ---- outputs ---------------------------------------------------------------------------------
    *[Real(f"force_cmd_{c}", "output", unit="N", description=f"actuator force command {c}, + up on the cabin")
      for c in ("fl", "fr", "rl", "rr")],
    Real("uC_heave", "output", unit="N", description="modal controller input u^C_z (eq. 18 + test input)"),
    Real("uC_roll", "output", unit="N.m", description="modal controller input u^C_phi"),
    Real("uC_pitch", "output", unit="N.m", description="modal controller input u^C_theta"),
    Real("uA_heave", "output", unit="N", description="modal actuator input u^A_z (eq. 13, before saturation)"),
    Real("uA_roll", "output", unit="N.m", description="modal actuator input u^A_phi"),
    Real("uA_pitch", "output", unit="N.m", description="modal actuator input u^A_theta"),
]
