"""Design of the modal cabin controller (Evers et al., ACC 2009): matrices, gains and closed-loop poles.

Everything here is plain numpy on a frozen :class:`CabinParameters`. The controller FMU (``controller/fmu``)
and the Python reference implementation (:mod:`controller.reference`) take their matrices from this module,
so the design and the implementation cannot drift apart. For another cabin (identified by
:mod:`controller.identify`), :func:`redesign` keeps every matrix a function of its parameters and places
the eq. 18 gains for the closed-loop modal poles Table I gives on the nominal cabin (rule "poles") or
so that the active loop has the dynamics per unit modal mass it has with Table I on the nominal cabin
(rule "active"; :func:`target_poles`, :func:`place_gains`); :func:`fmu_parameters` is the controller FMU's parameter set
(``cosim design``). The modal coordinates may sit elsewhere than the CG: ``x_ref`` moves the whole origin,
``x_sense`` only the point where the strokes' heave is sensed (:func:`shift_reference`,
:func:`reference_points`, ``cosim design --reference``).

Sign convention (docs/assumptions.md §0): x forward, y left, z up; roll phi > 0 lifts the left side; pitch theta > 0
puts the nose down. Corner order everywhere: fl, fr, rl, rr at (x, y) = (+l_f, +b_l), (+l_f, -b_r),
(-l_r, +b_l), (-l_r, -b_r) from point S. Modal coordinates q = [z - z_v - h, phi_s - phi_v, theta_s - theta_v].

Paper typos fixed here (docs/assumptions.md §1.5), each also marked at the line where it matters:

* eq. 7 / eq. 14, element (1,3): "2(l_r - l - f)" read as 2(l_r - l_f) (symmetry and G_s = sum r r^T).
* eq. 18, roll stiffness: "2 c_s (l_l^2 + b_r^2)" read as 2 c_s (b_l^2 + b_r^2) (roll diagonal of c_s G_s).
* eq. 15, pitch entry: w~_3 = -h m x^_v (not +h m x^_v), so that -w~ *cancels* the inertial pitch moment
  M_y = -h m a_x (braking, a_x < 0, pitches the nose down, theta > 0).
* Table I units: I_* in N/(m s) and N m/(rad s), c_phi/c_theta in N m/rad, d_phi/d_theta in N m s/rad.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

CORNERS = ("fl", "fr", "rl", "rr")
MODES = ("heave", "roll", "pitch")


@dataclass(frozen=True)
class CabinParameters:
    """Cabin geometry, passive suspension and controller gains (Table I of the paper, units corrected).

    Lengths in m, masses in kg, inertias in kg m^2 (about the CG), stiffness per corner in N/m, damping
    per corner in N s/m. Modal gains: heave in N/m, N s/m, N/(m s); roll/pitch in N m/rad, N m s/rad,
    N m/(rad s).
    """

    # geometry: S to the front/rear mounts (docs/assumptions.md §1.5-9: mounts, not cabin faces), S to left/right mounts
    l_f: float = 0.94
    l_r: float = 1.14
    b_l: float = 0.56
    b_r: float = 0.56
    h: float = 0.97            # CG height above the mount plane (point S)
    m: float = 1300.0
    J_x: float = 1100.0
    J_y: float = 1100.0
    g: float = 9.81
    # passive elements per corner
    c_s: float = 60_000.0
    d_s: float = 4000.0        # paper evaluates 0 and 4000; 4000 is the recommended configuration
    # eq. 18 gains (Table I); "d_z, d_phi, d_theta" of Table I are the skyhook gains d_sky
    I_z: float = 200_000.0
    I_phi: float = 70_000.0
    I_theta: float = 100_000.0
    c_z: float = 240_000.0
    c_phi: float = 200_000.0
    c_theta: float = 200_000.0
    d_z: float = 35_000.0
    d_phi: float = 40_000.0
    d_theta: float = 50_000.0
    # implementation choices [assumption]
    lowpass_cutoff_hz: float = 10.0   # feed-forward acceleration filter [paper: 10 Hz first order]
    force_limit: float = 10_000.0     # actuator force limit per corner, N (<= 0 disables the limit)
    # extension: the strokes' heave is sensed x_sense ahead of S (0: at S, the paper; redesign(x_sense=...))
    x_sense: float = 0.0

    def replace(self, **changes) -> "CabinParameters":
        """A copy with some fields changed (the dataclass is frozen)."""
        return dataclasses.replace(self, **changes)


def corner_positions(p: CabinParameters) -> np.ndarray:
    """(4, 2) array of corner (x, y) relative to S, order fl, fr, rl, rr."""
    return np.array([[p.l_f, p.b_l], [p.l_f, -p.b_r], [-p.l_r, p.b_l], [-p.l_r, -p.b_r]], dtype=float)


def corner_matrix(p: CabinParameters) -> np.ndarray:
    """(4, 3) matrix R with rows r_i = [1, y_i, -x_i]: corner stroke = R @ q (small angles).

    A positive pitch (nose down) shortens the front strokes, hence -x_i.
    """
    xy = corner_positions(p)
    return np.column_stack([np.ones(4), xy[:, 1], -xy[:, 0]])


def sensing_corner_matrix(p: CabinParameters) -> np.ndarray:
    """R about the sensing origin ``x_sense`` ahead of S: the rows the controller's stroke feedback uses.

    Heave is then sensed at that point (q_z(x_sense) = q_z - x_sense q_theta); roll and pitch are the same.
    Equal to :func:`corner_matrix` for x_sense = 0 (the paper).
    """
    if not p.x_sense:
        return corner_matrix(p)
    return corner_matrix(p.replace(l_f=p.l_f - p.x_sense, l_r=p.l_r + p.x_sense))


def sensed_spring_matrix(p: CabinParameters) -> np.ndarray:
    """R^T R_s: the spring load about S per sensed modal displacement (G_s of eq. 7 for x_sense = 0).

    Strokes are R_s q_s, so the springs load the cab with -c_s R^T R_s q_s: its off-diagonal part is what
    the compensation cancels and its diagonal what the springs already give each loop.
    """
    return corner_matrix(p).T @ sensing_corner_matrix(p)


def modal_matrix(p: CabinParameters, phi_s: float = 0.0, theta_s: float = 0.0) -> np.ndarray:
    """(3, 4) matrix T of eq. 4 mapping vertical corner forces to [F_z, M_x, M_y] about the CG."""
    T = corner_matrix(p).T.copy()
    T[1, :] += p.h * phi_s
    T[2, :] += p.h * theta_s
    return T


def spring_coupling_matrix(p: CabinParameters) -> np.ndarray:
    """G_s of eq. 7 as sum over the corners of r_i r_i^T, so u^S = -c_s G_s q - d_s G_s qdot.

    Typo fix eq. 7 (1,3): the paper prints 2(l_r - l - f); it is 2(l_r - l_f), as element (3,1).
    """
    R = corner_matrix(p)
    return R.T @ R


def spring_compensation_matrix(p: CabinParameters) -> np.ndarray:
    """G~_s of eq. 14: G_s with a zero diagonal (only the off-diagonal spring terms are cancelled).

    Typo fix eq. 14 (1,3): same as eq. 7, 2(l_r - l_f). With a sensing origin (x_sense), of R^T R_s.
    """
    G = sensed_spring_matrix(p)
    return G - np.diag(np.diag(G))


def augmented_allocation_matrix(p: CabinParameters) -> np.ndarray:
    """T~ of eq. 10: T at zero angles (Assumption 7) plus the anti-twist row of eq. 9."""
    warp = np.array([-1.0, 1.0, 1.0, -1.0])   # F_fr + F_rl - F_rr - F_fl = 0
    return np.vstack([modal_matrix(p), warp])


def allocation_matrix(p: CabinParameters) -> np.ndarray:
    """T~^-1 (4, 4): corner forces F = T~^-1 [u^A; 0]. Its first three columns equal pinv(T) (eq. 12)."""
    return np.linalg.inv(augmented_allocation_matrix(p))


def stroke_to_modal_matrix(p: CabinParameters) -> np.ndarray:
    """(3, 4) least-squares map from the four corner strokes to q: pinv(R) = G_s^-1 T.

    The four strokes over-determine q; the residual is the warp of the chassis/cabin (ignored). With a
    sensing origin (x_sense), pinv(R_s): heave at that point.
    """
    if p.x_sense:
        Rs = sensing_corner_matrix(p)
        return np.linalg.solve(Rs.T @ Rs, Rs.T)
    return np.linalg.solve(spring_coupling_matrix(p), modal_matrix(p))


def modal_mass(p: CabinParameters) -> np.ndarray:
    """[m, J_x, J_y]."""
    return np.array([p.m, p.J_x, p.J_y])


def passive_modal_stiffness(p: CabinParameters) -> np.ndarray:
    """diag(c_s G_s): the part of each modal stiffness the springs already provide (R^T R_s: x_sense)."""
    return p.c_s * np.diag(sensed_spring_matrix(p))


def passive_modal_damping(p: CabinParameters, d_s: float | None = None) -> np.ndarray:
    """diag(d_s G_s): passive damping per mode (the off-diagonal part is left uncompensated; R^T R_s: x_sense)."""
    d = p.d_s if d_s is None else d_s
    return d * np.diag(sensed_spring_matrix(p))


def total_modal_stiffness(p: CabinParameters) -> np.ndarray:
    """[c_z, c_phi, c_theta]: the closed-loop modal stiffness the design targets."""
    return np.array([p.c_z, p.c_phi, p.c_theta])


def integral_gains(p: CabinParameters) -> np.ndarray:
    """[I_z, I_phi, I_theta] of eq. 18."""
    return np.array([p.I_z, p.I_phi, p.I_theta])


def skyhook_gains(p: CabinParameters) -> np.ndarray:
    """[d_sky^z, d_sky^phi, d_sky^theta] (Table I's d_z, d_phi, d_theta)."""
    return np.array([p.d_z, p.d_phi, p.d_theta])


def active_stiffness(p: CabinParameters) -> np.ndarray:
    """Stiffness each loop of eq. 18 adds: c_mode - c_s diag(G_s) = [0, +124736, -61984] for Table I.

    Typo fix eq. 18 (roll): the paper prints 2 c_s (l_l^2 + b_r^2); it is 2 c_s (b_l^2 + b_r^2).
    """
    return total_modal_stiffness(p) - passive_modal_stiffness(p)


def feedforward_disturbance(p: CabinParameters, accel_x: float, accel_y: float) -> np.ndarray:
    """w~ of eq. 15 from (filtered) chassis accelerations; the controller applies -w~.

    Typo fix eq. 15 (pitch): w~_3 = -h m a_x, matching w_3 = -h F_x of eq. 4, so -w~ cancels it.
    """
    return np.array([-p.m * p.g, p.h * p.m * accel_y, -p.h * p.m * accel_x])


def static_actuator_forces(p: CabinParameters) -> np.ndarray:
    """Corner actuator forces at rest under docs/assumptions.md §1.4 option (a): T~^-1 [m g, 0, 0, 0]."""
    uA = -feedforward_disturbance(p, 0.0, 0.0)
    return allocation_matrix(p) @ np.r_[uA, 0.0]


def natural_frequencies_hz(p: CabinParameters) -> np.ndarray:
    """sqrt(c_mode / M) / 2 pi per mode (ignores the m g h pendulum term)."""
    return np.sqrt(total_modal_stiffness(p) / modal_mass(p)) / (2.0 * np.pi)


def skyhook_damping_ratios(p: CabinParameters) -> np.ndarray:
    """d_sky / (2 sqrt(c M)) per mode."""
    return skyhook_gains(p) / (2.0 * np.sqrt(total_modal_stiffness(p) * modal_mass(p)))


def pendulum_stiffness(p: CabinParameters) -> np.ndarray:
    """Destabilising m g h of the h*phi, h*theta entries of T (eq. 4): [0, 12 370, 12 370] N m/rad."""
    return np.array([0.0, p.m * p.g * p.h, p.m * p.g * p.h])


def characteristic_polynomials(p: CabinParameters, d_s: float | None = None,
                               include_pendulum: bool = False) -> np.ndarray:
    """(3, 4) coefficients of M s^3 + (d_sky + d_pass) s^2 + c s + I per mode (chassis fixed).

    ``include_pendulum`` lowers the roll/pitch stiffness by m g h (docs/assumptions.md §1.1).
    """
    c = total_modal_stiffness(p) - (pendulum_stiffness(p) if include_pendulum else 0.0)
    return np.column_stack([modal_mass(p), skyhook_gains(p) + passive_modal_damping(p, d_s), c,
                            integral_gains(p)])


def closed_loop_poles(p: CabinParameters, d_s: float | None = None,
                      include_pendulum: bool = False) -> dict[str, np.ndarray]:
    """Closed-loop poles per mode with the chassis fixed, fastest first.

    Heave, Table I: d_s = 0 gives -15.96, -10.0, -0.964; d_s = 4000 gives -33.9, -4.24, -1.07.
    """
    out = {}
    for mode, coeffs in zip(MODES, characteristic_polynomials(p, d_s, include_pendulum), strict=True):
        r = np.roots(coeffs)
        out[mode] = r[np.argsort(r.real)]
    return out


def slowest_time_constants(p: CabinParameters, d_s: float | None = None,
                           include_pendulum: bool = False) -> dict[str, float]:
    """-1 / max(Re(pole)) per mode: the levelling time constant."""
    return {k: float(-1.0 / np.max(v.real)) for k, v in closed_loop_poles(p, d_s, include_pendulum).items()}


# ---------------------------------------------------------------------------------------------
# redesign for another cabin: the same closed-loop modal poles as Table I on the nominal cabin
# ---------------------------------------------------------------------------------------------

#: CabinParameters fields that are parameters of the controller FMU under the same name
#: (controller/fmu/variables.py); lowpass_cutoff_hz and force_limit are the FMU's lowpass_cutoff, force_limit.
FMU_FIELDS = ("l_f", "l_r", "b_l", "b_r", "h", "m", "g", "c_s", "d_s", "I_z", "I_phi", "I_theta", "c_z", "c_phi",
              "c_theta", "d_z", "d_phi", "d_theta")
GAIN_FIELDS = {"heave": ("d_z", "c_z", "I_z"), "roll": ("d_phi", "c_phi", "I_phi"),
               "pitch": ("d_theta", "c_theta", "I_theta")}


#: the redesign rules of :func:`redesign` (the first is the default)
RULES = ("poles", "nominal", "active")


def target_poles(nominal: CabinParameters | None = None, d_s: float | None = None) -> dict[str, np.ndarray]:
    """Closed-loop modal poles of the Table I gains on the nominal cabin (chassis fixed, m g h included).

    ``d_s``: the corner damper counted in the poles (:func:`target_damper`; 0 gives the poles of the
    active loop alone, M s^3 + d_sky s^2 + (c - k_pend) s + I).
    """
    return closed_loop_poles(nominal or CabinParameters(), d_s=d_s, include_pendulum=True)


def place_gains(p: CabinParameters, poles: dict[str, np.ndarray],
                count_passive: bool = True) -> tuple[CabinParameters, list[str]]:
    """Gains of eq. 18 that put each mode of cabin ``p`` at ``poles``, and notes on any gain clipped at 0.

    Per mode M s^3 + (d_sky + d_pass) s^2 + (c - k_pend) s + I = M (s - p1)(s - p2)(s - p3): the
    skyhook gain supplies the damping the passive dampers do not, the stiffness loop the stiffness
    the m g h pendulum takes away, the integral gain the product of the poles. ``count_passive`` False
    leaves d_pass out (the poles are those of the active loop; the plant's dampers add to them).
    """
    M, k_pend = modal_mass(p), pendulum_stiffness(p)
    d_pass = passive_modal_damping(p) if count_passive else np.zeros(3)
    changes: dict[str, float] = {}
    notes: list[str] = []
    for j, mode in enumerate(MODES):
        a = M[j] * np.real(np.poly(poles[mode]))            # [M, M s2, M s1, M s0]
        d_sky, c, integral = a[1] - d_pass[j], a[2] + k_pend[j], a[3]
        if d_sky < 0:
            notes.append(f"{mode}: the passive dampers alone damp more than the target; skyhook gain clipped "
                         f"from {d_sky:.0f} to 0")
            d_sky = 0.0
        for name, value in zip(GAIN_FIELDS[mode], (d_sky, c, integral), strict=True):
            changes[name] = float(value)
    return p.replace(**changes), notes


def shift_reference(p: CabinParameters, x_ref: float) -> CabinParameters:
    """Cabin ``p`` described about a modal origin ``x_ref`` ahead of its CG (along x, on the mount plane).

    The controller's modal coordinates are then heave *at that point*, roll and pitch: the corners sit at
    x = l_f - x_ref and -(l_r + x_ref) from it (so R, pinv R, T~^-1, G_s, G~_s and the static split all
    follow from the shifted l_f, l_r, which is all the controller FMU takes), and the pitch inertia about
    it is J_y + m x_ref^2 (the diagonal of the mass matrix in those coordinates; the heave-pitch mass
    coupling m x_ref is left uncompensated, as the damper coupling is). h, the pendulum m g h and the
    feed-forward moments are the same about any point of the mount plane. Not carried over: the static
    weight, which the FMU applies at the origin (T~^-1 [m g, 0, 0, 0]), so the pitch integrator holds the
    moment m g x_ref at rest; and the skyhook, which acts on the plant's CG heave velocity. ``x_ref`` 0
    returns ``p`` itself (the design about the CG).
    """
    if x_ref == 0.0:
        return p
    if not (p.l_f - x_ref > 0.0 and p.l_r + x_ref > 0.0):
        raise ValueError(f"reference point x_ref = {x_ref:g} m is not between the front and rear mounts "
                         f"(-{p.l_r:g} .. {p.l_f:g} m from the CG)")
    return p.replace(l_f=p.l_f - x_ref, l_r=p.l_r + x_ref, J_y=p.J_y + p.m * x_ref ** 2)


def redesign(plant: CabinParameters, nominal: CabinParameters | None = None, rule: str = "poles",
             x_ref: float = 0.0, x_sense: float | None = None) -> tuple[CabinParameters, list[str]]:
    """Controller parameters for an identified cabin: its geometry, mass and springs (decoupling, compensation,
    feed-forward, static weight split follow from them) and the eq. 18 gains by ``rule``.

    Per mode (M modal mass, k_pend = m g h in roll and pitch, 0 in heave; index 0 the nominal cabin):

    * "poles" (default): the closed-loop poles Table I gives on the nominal cabin with the plant's d_s,
      passive damping counted: d_sky = M sum(p) - d_s G_jj, c = M sum(p_i p_k) + k_pend, I = -M p1 p2 p3.
      The same total damping per unit mass: a plant whose dampers do more (larger G_jj) gets less skyhook.
    * "nominal": the closed-loop poles of Table I on the nominal cabin with *its* dampers (d_s0 G0_jj):
      the same formulas, target total damping per unit mass (d_sky0 + d_s0 G0_jj) / M0, so a plant whose
      dampers do less per unit mass gets more skyhook. Same as "poles" when d_s = d_s0.
    * "active": the nominal cabin's *active loop* per unit modal mass. The active loop alone,
      M s^3 + d_sky s^2 + (c - k_pend) s + I, gets the poles it has on the nominal cabin, so
      d_sky = d_sky0 M/M0, c = (c0 - k_pend0) M/M0 + k_pend, I = I0 M/M0; the plant's dampers add
      d_s G_jj on top, as they do to Table I on the nominal cabin (which this returns exactly). Why:
      skyhook (absolute) and passive (relative) damping are not interchangeable for comfort. The cab's
      acceleration per chassis acceleration is (d_pass s^2 + c s + I) / (M s^3 + (d_sky + d_pass) s^2 + c s + I)
      (k_pend aside): d_sky is only in the denominator, d_pass in both. Divided by M, this rule keeps
      every term the controller sets at its nominal value; only d_pass / M is the plant's. Keeping
      Table I's damping ratio and frequency of the skyhook alone (zeta_sky = d_sky / 2 sqrt(c M),
      omega = sqrt(c / M)) gives the same gains: d_sky = 2 zeta_sky M omega.

    None beats Table I's RCI on the third-party plants about the CG (controller/README.md); Table I's
    own decoupling error there (its l_f, l_r: an origin 0.24 m behind the CG) senses the heave behind
    the CG, which is what lowers the RCI, and applies the forces there, which is what makes the I/O
    test leak. Sensing behind the CG with the forces about it (``x_sense``, rule "mounts" of
    :func:`reference_points`) beats Table I on both (benchmarks/design_thirdparty.py --refpoint-2d).

    ``x_ref`` moves the controller's modal origin ``x_ref`` ahead of the identified CG
    (:func:`shift_reference`; 0, the default, designs about the CG). ``x_sense`` (from the CG; None: at
    x_ref) senses the heave elsewhere: the forces still act about x_ref (T~^-1, the static split), the
    stroke feedback's heave is taken at x_sense (pinv R_s, the FMU's ``x_sense``), and the gains are
    placed for the modes in those coordinates, pitch inertia J_y + m x_sense^2 (:func:`reference_points`).
    """
    if x_sense is not None and x_sense != x_ref:
        shift_reference(plant, x_sense)   # the same range check
        plant = shift_reference(plant, x_ref).replace(x_sense=x_sense - x_ref, J_y=plant.J_y + plant.m * x_sense ** 2)
    else:
        plant = shift_reference(plant, x_ref)
    target = target_poles(nominal, d_s=target_damper(plant, rule, nominal))
    return place_gains(plant, target, count_passive=rule != "active")


#: where the controller's modal coordinates sit (cosim design --reference; the first is the default)
REFERENCES = ("cg", "mounts")


def reference_points(plant: CabinParameters, reference: str = "cg") -> tuple[float, float | None]:
    """(x_ref, x_sense) of :func:`redesign` for an identified cabin, from the CG (ValueError for an unknown one).

    * "cg" (default): everything about the identified CG, (0, None).
    * "mounts": forces about the CG, the strokes' heave sensed at the centre of the mounts,
      x_sense = (l_f - l_r) / 2 (the mean of the four strokes; where the corner springs couple no heave
      into pitch). The heave loop then holds the cab's height over that point of the chassis instead of
      over the CG; measured on the third-party plant whose mounts sit 0.35 m behind its CG, it lowers
      both RCIs below Table I's and keeps the decoupling of rule "cg" (controller/README.md).
    """
    if reference not in REFERENCES:
        raise ValueError(f"unknown reference point {reference!r}; one of {', '.join(REFERENCES)}")
    return (0.0, None) if reference == "cg" else (0.0, (plant.l_f - plant.l_r) / 2.0)


def target_damper(plant: CabinParameters, rule: str, nominal: CabinParameters | None = None) -> float:
    """The corner damper of the nominal cabin in the poles ``rule`` places (ValueError for an unknown rule)."""
    if rule not in RULES:
        raise ValueError(f"unknown redesign rule {rule!r}; one of {', '.join(RULES)}")
    return {"poles": plant.d_s, "nominal": (nominal or CabinParameters()).d_s, "active": 0.0}[rule]


def achieved_poles(design: CabinParameters, rule: str) -> dict[str, np.ndarray]:
    """The poles of ``design`` that ``rule`` places: the closed loop with the plant's dampers, or for rule
    "active" the active loop alone (chassis fixed, m g h included)."""
    return closed_loop_poles(design, d_s=0.0 if rule == "active" else None, include_pendulum=True)


def fmu_parameters(p: CabinParameters, carry_static_weight: bool = True) -> dict[str, object]:
    """The controller FMU's parameters for design ``p`` (a parameter set for scenario files)."""
    out: dict[str, object] = {name: float(getattr(p, name)) for name in FMU_FIELDS}
    out.update(lowpass_cutoff=float(p.lowpass_cutoff_hz), force_limit=float(p.force_limit),
               carry_static_weight=bool(carry_static_weight))
    if p.x_sense:       # only when used: the paper's parameter sets stay as they were
        out["x_sense"] = float(p.x_sense)
    return out


def summary(p: CabinParameters | None = None) -> str:
    """A human-readable design report (``python -m controller.design``)."""
    p = p or CabinParameters()
    np.set_printoptions(precision=5, suppress=True)
    lines = [
        "G_s =\n" + str(spring_coupling_matrix(p)),
        "G~_s =\n" + str(spring_compensation_matrix(p)),
        "T~^-1 =\n" + str(allocation_matrix(p)),
        f"det(T~) = {np.linalg.det(augmented_allocation_matrix(p)):.4f}",
        "stroke -> q (pinv R) =\n" + str(stroke_to_modal_matrix(p)),
        f"passive modal stiffness = {passive_modal_stiffness(p)}",
        f"active stiffness added  = {active_stiffness(p)}",
        f"static actuator forces  = {static_actuator_forces(p)} N",
        f"natural frequencies     = {natural_frequencies_hz(p)} Hz",
        f"skyhook damping ratios  = {skyhook_damping_ratios(p)}",
    ]
    for d in (0.0, 4000.0):
        for mode, poles in closed_loop_poles(p, d).items():
            lines.append(f"poles d_s={d:6.0f} {mode:5s}: {np.array2string(poles, precision=4)}")
        lines.append(f"slowest tau d_s={d:.0f}: " + ", ".join(
            f"{k} {v:.2f} s" for k, v in slowest_time_constants(p, d).items()))
        lines.append("  with the m g h pendulum term: " + ", ".join(
            f"{k} {v:.2f} s" for k, v in slowest_time_constants(p, d, include_pendulum=True).items()))
    return "\n".join(lines)


if __name__ == "__main__":
    print(summary())
