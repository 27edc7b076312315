"""Identify the cabin of any plant that follows the cabin plant interface (fmus/cabin_plant/interface.toml).

What the controller design needs (controller/design.py, ``CabinParameters``): the corner geometry
l_f, l_r, b_l, b_r (the matrix T of eq. 2/6 and G_s), the cabin mass m and inertias J_x, J_y, the CG
height h above the mount plane, the corner spring rate c_s and damper rate d_s (for the cross-coupling
compensation c_s G~_s and the passive modal damping d_s diag G_s), and whether the springs carry the
static weight (the controller's ``carry_static_weight``). Nothing is read from the plant's parameters:
everything comes from its responses, through ``cosim.linearize`` (any FMU, any exporter, through a
mapping file).

**Why not static gains alone.** With equal corner springs the static force-to-stroke gain is
R (c_s R^T R)^-1 R^T = (projection onto the range of R) / c_s, and the range of R is spanned by
[1,1,1,1], [1,-1,1,-1], [1,1,-1,-1] whatever the geometry: a force pair at a corner compresses the
spring in parallel with it, so static gains give c_s (and the m g h pendulum) but not T. The
geometry is in the kinematics and in the rigid-body dynamics of the cabin, so the identification
uses the plant's linear model at its levelled operating point, evaluated at 24 frequencies
(0.3-16 Hz) for each of the inputs force_cmd_* and manoeuvre_ax/ay, and solves three linear
least-squares problems (each one exact for a rigid cabin on four linear corners, whatever the chassis):

1. kinematics, stroke rates against the cabin and chassis rates (warp w = [1,-1,-1,1] projected out):
   sdot_i - (zdot - zdot_V) = y_i (phidot - phidot_V) - x_i (thetadot - thetadot_V)  ->  b_l, b_r, l_f, l_r
2. heave: s m zdot = sum F_act,i - c_s sum s_i - d_s sum sdot_i                     ->  m, c_s, d_s
3. roll and pitch (eq. 3 linearised; sum of static corner forces = m g):
   s J_x phidot   - h m (g phidot / s + a_y)   =  sum  y_i G_i     with G_i = F_act,i - c_s s_i - d_s sdot_i
   s J_y thetadot - h m (g thetadot / s - a_x) = -sum  x_i G_i                          ->  J_x, J_y, h

with s = j omega and a_x, a_y the manoeuvre inputs (the inertial load of eq. 4). The residual of each
fit is reported: ~1e-8 for plants of that form (ours and the third-party ones); a large one means the
plant is not a rigid cabin on four equal linear corners. Needed outputs beyond the required ones:
``actuator_force_*`` and ``chassis_heave/roll/pitch`` (optional in the interface).

**Operating point.** The plant is linearised where the controller holds it: strokes 0 at rest. Start
from the actuator forces the plant reports at t = 0 (its own rest state; zero if it reports none),
settle, and if the strokes are not 0: identify there (m, geometry, J, h do not depend on where; c_s
may include bump stops), then try the two conventions of docs/assumptions.md §1.4, actuators carry the
weight (F = T~^-1 [m g, 0, 0, 0]) or the springs do (F = 0), keep the one that levels the cab, refine
by Newton steps in the linear range if neither does, and identify again there. ``spring_share`` is the
part of m g the springs carry at that point (0: option (a), 1: option (b)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

import numpy as np

from cosim.errors import CosimError
from cosim.linearize import Linearization, held_outputs, linearize, variable_names

from .design import CabinParameters, static_actuator_forces

CORNERS = ("fl", "fr", "rl", "rr")
FORCES = tuple(f"force_cmd_{c}" for c in CORNERS)
INPUTS = FORCES + ("manoeuvre_ax", "manoeuvre_ay")
STROKES = tuple(f"stroke_{c}" for c in CORNERS)
RATES = tuple(f"stroke_rate_{c}" for c in CORNERS)
ACTUATORS = tuple(f"actuator_force_{c}" for c in CORNERS)
CABIN = ("cabin_heave_velocity", "cabin_roll_rate", "cabin_pitch_rate")
CHASSIS = ("chassis_heave", "chassis_roll", "chassis_pitch")
OUTPUTS = STROKES + RATES + CABIN + ACTUATORS + CHASSIS
#: frequencies of the fit [Hz]: around the cabin modes (1-3 Hz) up to the actuator lag (10 Hz)
FREQUENCIES = np.logspace(math.log10(0.3), math.log10(16.0), 24)
LEVEL_TOLERANCE = 5e-4     # m: the cab counts as levelled when every stroke is within this
SETTLE = 5.0               # s: the cabin and chassis modes (>= 1 Hz, zeta >= 0.2) decay to < 1e-3
E_L, E_R = np.array([1.0, 0.0, 1.0, 0.0]), np.array([0.0, 1.0, 0.0, 1.0])
E_F, E_B = np.array([1.0, 1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0, 1.0])
WARP = np.array([1.0, -1.0, -1.0, 1.0]) / 2.0


@dataclass
class Identification:
    """The identified cabin, how well each relation fits, and where the plant was linearised."""

    params: CabinParameters             # geometry, m, J, h, g, c_s, d_s identified; gains still Table I
    spring_share: float                 # part of m g the springs carry at the levelled point
    residuals: dict[str, float]         # relative least-squares residual of each relation
    commands: dict[str, float]          # force commands that level the cab
    strokes: dict[str, float]           # strokes at that point (levelled: ~0)
    static_gain: np.ndarray             # DC force command -> stroke gain (4 x 4) at that point
    linearization: Linearization
    history: list[str] = field(default_factory=list)

    @property
    def carry_static_weight(self) -> bool:
        """The controller's parameter: True when the actuators must carry the weight (option (a))."""
        return self.spring_share < 0.5

    def values(self) -> dict[str, float]:
        p = self.params
        return dict(l_f=p.l_f, l_r=p.l_r, b_l=p.b_l, b_r=p.b_r, h=p.h, m=p.m, J_x=p.J_x, J_y=p.J_y, c_s=p.c_s,
                    d_s=p.d_s, g=p.g)


# ---------------------------------------------------------------------------------------------
# the three least-squares problems on the frequency responses
# ---------------------------------------------------------------------------------------------

def _responses(lin: Linearization, freqs: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Complex responses H[output] (inputs x frequencies) of the model, and s = j omega."""
    import control

    s = 2j * np.pi * freqs
    H = np.asarray(control.frequency_response(lin.ss(), 2 * np.pi * freqs).complex)
    H = H.reshape(len(lin.outputs), len(lin.inputs), freqs.size)
    return {name: H[i] for i, name in enumerate(lin.outputs)}, np.broadcast_to(s, H.shape[1:])


def _lstsq(rows: list[np.ndarray], rhs: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """Real least squares of complex equations M theta = b.

    A first solve (columns scaled) sizes every equation by its largest term; equations at round-off
    level (an input that does not excite this relation, e.g. a_y in heave) are dropped, the others
    scaled to unit size, and the problem solved again, so every frequency and input counts alike.
    """
    M = np.concatenate([r.reshape(-1, r.shape[-1]) for r in rows])
    b = np.concatenate([v.reshape(-1) for v in rhs])

    def solve(w):
        Mr = np.vstack([(M * w[:, None]).real, (M * w[:, None]).imag])
        br = np.concatenate([(b * w).real, (b * w).imag])
        scale = np.max(np.abs(Mr), axis=0)
        scale[scale == 0] = 1.0
        theta = np.linalg.lstsq(Mr / scale, br, rcond=None)[0] / scale
        return theta, float(np.linalg.norm(Mr @ theta - br) / max(float(np.linalg.norm(br)), 1e-300))

    theta, _ = solve(np.ones(b.size))
    size = np.maximum(np.max(np.abs(M * theta[None, :]), axis=1), np.abs(b))
    keep = size > 1e-6 * size.max()
    return solve(np.where(keep, 1.0 / np.where(keep, size, 1.0), 0.0))


def _geometry(H, s) -> tuple[np.ndarray, float]:
    """b_l, b_r, l_f, l_r from the corner kinematics, the warp projected out."""
    P = np.eye(4) - np.outer(WARP, WARP)
    dz = H["cabin_heave_velocity"] - s * H["chassis_heave"]
    dphi = H["cabin_roll_rate"] - s * H["chassis_roll"]
    dth = H["cabin_pitch_rate"] - s * H["chassis_pitch"]
    sd = np.stack([H[r] for r in RATES])                        # (4, inputs, freqs)
    lhs = np.einsum("ij,j...->i...", P, sd - dz[None])
    cols = [np.einsum("ij,j->i", P, e)[:, None, None] * d[None] for e, d in
            ((E_L, dphi), (-E_R, dphi), (-E_F, dth), (E_B, dth))]
    M = np.stack(cols, axis=-1)                                  # (4, inputs, freqs, 4)
    return _lstsq([M], [lhs])


def _heave(H, s) -> tuple[np.ndarray, float]:
    """m, c_s, d_s from the heave equation of the cabin."""
    S = cast(np.ndarray, sum(H[n] for n in STROKES))
    Sd = cast(np.ndarray, sum(H[n] for n in RATES))
    F = cast(np.ndarray, sum(H[n] for n in ACTUATORS))
    M = np.stack([s * H["cabin_heave_velocity"], S, Sd], axis=-1)
    return _lstsq([M], [F])


def _rotation(H, s, lin, geo, m, c, d, g) -> tuple[np.ndarray, float]:
    """J_x, J_y, h from the roll and pitch equations (the m g h pendulum and the manoeuvre loads)."""
    b_l, b_r, l_f, l_r = geo
    G = {k: H[f"actuator_force_{k}"] - c * H[f"stroke_{k}"] - d * H[f"stroke_rate_{k}"] for k in CORNERS}
    a_x = np.array([1.0 if u == "manoeuvre_ax" else 0.0 for u in lin.inputs])[:, None]
    a_y = np.array([1.0 if u == "manoeuvre_ay" else 0.0 for u in lin.inputs])[:, None]
    vphi, vth = H["cabin_roll_rate"], H["cabin_pitch_rate"]
    zero = np.zeros_like(vphi)
    roll = np.stack([s * vphi, zero, -m * (g * vphi / s + a_y)], axis=-1)
    pitch = np.stack([zero, s * vth, -m * (g * vth / s - a_x)], axis=-1)
    roll_rhs = b_l * (G["fl"] + G["rl"]) - b_r * (G["fr"] + G["rr"])
    pitch_rhs = -(l_f * (G["fl"] + G["fr"]) - l_r * (G["rl"] + G["rr"]))
    return _lstsq([roll, pitch], [roll_rhs, pitch_rhs])


def cabin_from_model(lin: Linearization, g: float = 9.81,
                     freqs: np.ndarray = FREQUENCIES) -> tuple[CabinParameters, dict[str, float]]:
    """The cabin parameters (gains left at Table I) and the fit residuals from a linear plant model."""
    missing = [n for n in OUTPUTS if n not in lin.outputs] + [n for n in INPUTS if n not in lin.inputs]
    if missing:
        raise CosimError(f"the plant model lacks {', '.join(missing)}: the identification needs the interface's "
                         "force_cmd_*, manoeuvre_ax/ay, strokes, stroke rates, cabin rates and the optional "
                         "actuator_force_* and chassis_heave/roll/pitch (map them in the mapping file)")
    H, s = _responses(lin, freqs)
    geo, r_geo = _geometry(H, s)
    (m, c, d), r_heave = _heave(H, s)
    (Jx, Jy, h), r_rot = _rotation(H, s, lin, geo, m, c, d, g)
    p = CabinParameters(l_f=float(geo[2]), l_r=float(geo[3]), b_l=float(geo[0]), b_r=float(geo[1]), h=float(h),
                        m=float(m), J_x=float(Jx), J_y=float(Jy), g=g, c_s=float(c), d_s=float(d))
    return p, {"kinematics": r_geo, "heave": r_heave, "roll_pitch": r_rot}


# ---------------------------------------------------------------------------------------------
# the levelled operating point, and the whole procedure
# ---------------------------------------------------------------------------------------------

@dataclass
class _Plant:
    """How to start the plant: its FMU, mapping and the parameters the user gives."""

    fmu: Path
    mapping: object = None
    parameters: dict = field(default_factory=dict)
    settle: float = SETTLE
    method: str = "auto"

    g: float = 9.81

    def held(self, commands: np.ndarray, outputs, settle: float) -> dict[str, float]:
        return held_outputs(self.fmu, outputs, parameters=self.parameters, input_values=self._cmd(commands),
                            settle=settle, mapping=self.mapping)

    def strokes(self, commands: np.ndarray) -> np.ndarray:
        out = self.held(commands, STROKES, self.settle)
        return np.array([out[n] for n in STROKES])

    def initial_forces(self) -> np.ndarray:
        try:
            out = held_outputs(self.fmu, ACTUATORS, parameters=self.parameters, mapping=self.mapping)
        except CosimError:
            return np.zeros(4)
        return np.array([out[n] for n in ACTUATORS])

    def linearize(self, commands: np.ndarray) -> Linearization:
        return linearize(self.fmu, inputs=INPUTS, outputs=OUTPUTS, parameters=self.parameters,
                         input_values=self._cmd(commands), settle=self.settle, method=self.method,
                         mapping=self.mapping)

    @staticmethod
    def _cmd(commands: np.ndarray) -> dict[str, float]:
        return {n: float(v) for n, v in zip(FORCES, commands, strict=True)}


def _levelled(strokes: np.ndarray) -> bool:
    return bool(np.max(np.abs(strokes)) < LEVEL_TOLERANCE)


def _first_guess(plant: _Plant, log: list[str]) -> tuple[float, float] | None:
    """(m, spring share) from the cabin's heave acceleration over one step at nominal height, or None.

    Two starts at rest at nominal height, with all commands 0 and with all commands delta: the cab
    accelerates at a = (sum F_act + spring preloads - m g) / m, so m = 4 delta / (a_delta - a_0) and
    the springs' share of m g is (a_0 + g) / g. Only when the actuators start at the commanded force.
    """
    delta, h = 1000.0, 1e-3
    acc = []
    for F in (0.0, delta):
        start = plant.held(np.full(4, F), ACTUATORS + ("cabin_heave_velocity",), 0.0)
        if not np.allclose([start[n] for n in ACTUATORS], F, atol=1e-6 * delta):
            return None
        after = plant.held(np.full(4, F), ("cabin_heave_velocity",), h)
        acc.append((after["cabin_heave_velocity"] - start["cabin_heave_velocity"]) / h)
    m = 4 * delta / (acc[1] - acc[0])
    share = (acc[0] + plant.g) / plant.g
    share = 0.0 if share < 0.05 else 1.0 if share > 0.95 else share   # the two conventions of §1.4, else a mix
    log.append(f"one-step test at nominal height: m ~ {m:.1f} kg, springs carry ~{share * 100:.0f} % of m g")
    if not (m > 0 and math.isfinite(m)):
        raise CosimError(f"the one-step heave test gives m = {m:g} kg: the plant does not respond to force_cmd_* "
                         "as the interface says (+ pushes the cabin up)")
    return m, share


def _convention(plant: _Plant, params: CabinParameters, log: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Commands and strokes of the better of the two static-load conventions (docs/assumptions.md §1.4)."""
    best = None
    for label, F in (("actuators carry m g", static_actuator_forces(params)), ("springs carry m g", np.zeros(4))):
        s = plant.strokes(F)
        log.append(f"{label}: commands {np.round(F, 1).tolist()} N -> strokes {np.round(s * 1e3, 3).tolist()} mm")
        if best is None or np.max(np.abs(s)) < np.max(np.abs(best[1])):
            best = (F, s)
    assert best is not None
    return best


def _level(plant: _Plant, F0: np.ndarray, s0: np.ndarray, log: list[str]) -> np.ndarray:
    """Commands that level the cab: a first guess, the identified static split, then Newton steps."""
    guess = _first_guess(plant, log)
    if guess is not None:   # uniform support of the estimated weight: off the bump stops
        m, share = guess
        F = np.full(4, (1.0 - share) * m * plant.g / 4)
        s = plant.strokes(F)
        log.append(f"uniform commands {F[0]:.1f} N -> strokes {np.round(s * 1e3, 3).tolist()} mm")
    else:                   # actuators start where the plant says: identify where it settled
        F, s, share = F0, s0, None
    P = np.eye(4) - np.outer(WARP, WARP)          # no warp: what the controller's allocation commands
    for step in range(5):
        if _levelled(s):
            return F
        params, _ = cabin_from_model(plant.linearize(F), plant.g)
        if step == 0 and share is None:
            F, s = _convention(plant, params, log)
            continue
        # the static split of the identified geometry, then Newton steps (the cab is in its linear range)
        F = (1.0 - (share or 0.0)) * static_actuator_forces(params) if step == 0 else F - params.c_s * (P @ s)
        s = plant.strokes(F)
        log.append(f"commands {np.round(F, 1).tolist()} N -> strokes {np.round(s * 1e3, 3).tolist()} mm")
    if not _levelled(s):
        raise CosimError(f"could not level the cab (strokes {np.round(s * 1e3, 2).tolist()} mm); is the plant in "
                         "its active configuration? set its parameters with --set (" + "; ".join(log) + ")")
    return F


def identify_cabin(fmu: str | Path, *, mapping=None, parameters: dict | None = None, g: float = 9.81,
                   settle: float = SETTLE, method: str = "auto") -> Identification:
    """Linearise the plant at its levelled rest point and identify the cabin (see the module docstring)."""
    plant = _Plant(Path(fmu), mapping, dict(parameters or {}), settle, method, g)
    names = variable_names(plant.fmu, mapping)
    missing = [n for n in INPUTS if names.get(n) != "input"] + [n for n in OUTPUTS if names.get(n) != "output"]
    if missing:
        raise CosimError(f"{plant.fmu.name} lacks {', '.join(missing)}" + (" (through the mapping)" if mapping else "")
                         + ": the identification needs the cabin plant interface's force_cmd_*, manoeuvre_ax/ay, "
                         "strokes, stroke rates, cabin rates and the optional actuator_force_* and "
                         "chassis_heave/roll/pitch (map them in a mapping file: cosim check FMU --write-mapping)")
    log: list[str] = []
    F = plant.initial_forces()
    lin = plant.linearize(F)
    s = np.array([lin.operating_point["outputs"][n] for n in STROKES])
    log.append(f"start: commands {np.round(F, 1).tolist()} N (the plant's actuator forces at t = 0) -> strokes "
               f"{np.round(s * 1e3, 3).tolist()} mm after {settle:g} s")
    if not _levelled(s):
        F = _level(plant, F, s, log)
        lin = plant.linearize(F)
        s = np.array([lin.operating_point["outputs"][n] for n in STROKES])
    params, res = cabin_from_model(lin, g)
    forces = np.array([lin.operating_point["outputs"][n] for n in ACTUATORS])
    share = 1.0 - float(forces.sum()) / (params.m * g)
    rows, cols = [lin.outputs.index(n) for n in STROKES], [lin.inputs.index(n) for n in FORCES]
    # DC gain -C A^+ B + D: the pseudo-inverse ignores frozen states (a plant option switched off)
    dc = -lin.C[rows] @ np.linalg.pinv(lin.A) @ lin.B[:, cols] + lin.D[np.ix_(rows, cols)]
    return Identification(params=params, spring_share=share, residuals=res, commands=plant._cmd(F),
                          strokes={n: float(v) for n, v in zip(STROKES, s, strict=True)},
                          static_gain=dc, linearization=lin, history=log)


def report(ident: Identification, reference: dict[str, float] | None = None) -> str:
    """The identified values (and their deviation from a reference, e.g. the plant's own parameters)."""
    lines = [f"linearised by {ident.linearization.method} ({ident.linearization.accuracy})", *ident.history,
             f"{'':6}{'identified':>14}" + (f"{'reference':>14}{'deviation':>11}" if reference else "")]
    for k, v in ident.values().items():
        row = f"{k:6}{v:14.6g}"
        if reference and k in reference:
            row += f"{reference[k]:14.6g}{(v / reference[k] - 1) * 100 if reference[k] else 0.0:10.4f}%"
        lines.append(row)
    lines.append(f"springs carry {ident.spring_share * 100:.1f} % of m g -> carry_static_weight = "
                 f"{str(ident.carry_static_weight).lower()}")
    lines.append("fit residuals: " + ", ".join(f"{k} {v:.2e}" for k, v in ident.residuals.items()))
    return "\n".join(lines)


__all__ = ["Identification", "cabin_from_model", "identify_cabin", "report"]
