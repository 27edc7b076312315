"""Plain-Python reference of the discrete-time modal controller: the same equations as the C model.

Used by the tests to check the FMU sample by sample, and handy for quick studies without an FMU.

Timing (identical in the FMU): sample k uses the inputs at t_k and produces the command held over
[t_k, t_k+1). In the FMU, ``fmi*DoStep(t_k, h)`` computes sample k from the inputs set before it, so the
outputs read after that doStep are the command for the interval that starts at t_k (a controller-first
Gauss-Seidel master applies it without delay; a Jacobi master sees one sample of delay, like a real ECU).
Before the first doStep, the outputs hold a *preview* of sample 0 computed from the initial inputs.

Per sample:

1. q = P s, qdot = P sdot, with P = pinv(R) = G_s^-1 T the least-squares map from the four strokes.
2. Accelerations a_x, a_y through a first-order low-pass (cut-off f_c, default 10 Hz) discretised with
   the bilinear (Tustin) transform pre-warped at f_c: y_k = a y_k-1 + b (u_k + u_k-1),
   t = tan(pi f_c h), b = t / (1 + t), a = (1 - t) / (1 + t). The filter starts in steady state (y = u_0).
3. Integral of q by the trapezoidal rule, xi_k = xi_k-1 + h/2 (q_k + q_k-1), xi_0 = 0 (integration starts
   at the first sample).
4. u^C = -I xi - (c_mode - c_s diag G_s) q - d_sky v_abs + u_test         (eq. 18, typo-fixed)
   w~  = [-m g, h m y^, -h m x^]                                          (eq. 15, pitch sign fixed)
   u^A = c_s G~_s q - w~ + u^C  [+ d_s G~_s qdot if compensate_damping]    (eq. 13)
   F   = T~^-1[:, :3] u^A                                                 (eq. 10, anti-twist)
5. Anti-windup by conditional integration: if a corner force exceeds the limit, the integrator update of
   mode j is rejected when its change of u^C_j pushes any saturated corner further into saturation
   (sign(T~^-1[i, j] du_j) == sign(F_i)); F is then recomputed and clipped to +-force_limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .design import (CabinParameters, active_stiffness, allocation_matrix, integral_gains,
                     skyhook_gains, spring_compensation_matrix, stroke_to_modal_matrix)

INPUTS = ("stroke_fl", "stroke_fr", "stroke_rl", "stroke_rr",
          "stroke_rate_fl", "stroke_rate_fr", "stroke_rate_rl", "stroke_rate_rr",
          "cabin_heave_velocity", "cabin_roll_rate", "cabin_pitch_rate",
          "chassis_accel_x", "chassis_accel_y",
          "test_force_heave", "test_moment_roll", "test_moment_pitch")
OUTPUTS = ("force_cmd_fl", "force_cmd_fr", "force_cmd_rl", "force_cmd_rr",
           "uC_heave", "uC_roll", "uC_pitch", "uA_heave", "uA_roll", "uA_pitch")


def lowpass_coefficients(cutoff_hz: float, sample_time: float) -> tuple[float, float]:
    """(a, b) of the pre-warped Tustin first-order low-pass; cutoff <= 0 means no filter (a=0, b=0.5)."""
    if cutoff_hz <= 0.0:
        return 0.0, 0.5
    t = math.tan(math.pi * cutoff_hz * sample_time)
    return (1.0 - t) / (1.0 + t), t / (1.0 + t)


@dataclass
class ReferenceController:
    """Discrete modal controller; call :meth:`step` once per sample with a dict of :data:`INPUTS`."""

    params: CabinParameters = field(default_factory=CabinParameters)
    sample_time: float = 1e-3
    skyhook_on: bool = True
    feedforward_on: bool = True
    carry_static_weight: bool = True     # docs/assumptions.md §1.4 option (a); False for option (b) plants
    compensate_damping: bool = False     # extension: also cancel the off-diagonal d_s terms

    def __post_init__(self):
        p = self.params
        if not (0.0 < p.lowpass_cutoff_hz * self.sample_time < 0.5 or p.lowpass_cutoff_hz <= 0.0):
            raise ValueError("lowpass_cutoff_hz must be below the Nyquist frequency 0.5 / sample_time")
        self.P = stroke_to_modal_matrix(p)
        self.Gt = spring_compensation_matrix(p)
        self.A = allocation_matrix(p)[:, :3]
        self.kI = integral_gains(p)
        self.kC = active_stiffness(p)
        self.kD = skyhook_gains(p)
        self.lp_a, self.lp_b = lowpass_coefficients(p.lowpass_cutoff_hz, self.sample_time)
        self.reset()

    def reset(self) -> None:
        self.first = True
        self.xi = np.zeros(3)
        self.q_prev = np.zeros(3)
        self.acc_in_prev = np.zeros(2)
        self.acc_f_prev = np.zeros(2)

    def _compute(self, u: dict):
        """One sample from the current state; returns (outputs, new state tuple) without committing."""
        p, h = self.params, self.sample_time
        s = np.array([u[k] for k in INPUTS[0:4]], dtype=float)
        sd = np.array([u[k] for k in INPUTS[4:8]], dtype=float)
        v = np.array([u[k] for k in INPUTS[8:11]], dtype=float)
        acc = np.array([u[k] for k in INPUTS[11:13]], dtype=float)
        test = np.array([u[k] for k in INPUTS[13:16]], dtype=float)
        q = self.P @ s
        qd = self.P @ sd
        if self.first:
            acc_f = acc.copy()
            xi_new = self.xi.copy()
        else:
            acc_f = self.lp_a * self.acc_f_prev + self.lp_b * (acc + self.acc_in_prev)
            xi_new = self.xi + 0.5 * h * (q + self.q_prev)
        sky = self.kD * v if self.skyhook_on else np.zeros(3)
        w = np.array([-p.m * p.g if self.carry_static_weight else 0.0,
                      p.h * p.m * acc_f[1] if self.feedforward_on else 0.0,
                      -p.h * p.m * acc_f[0] if self.feedforward_on else 0.0])
        comp = p.c_s * (self.Gt @ q)
        if self.compensate_damping:
            comp = comp + p.d_s * (self.Gt @ qd)

        def forces(xi):
            uC = -self.kI * xi - self.kC * q - sky + test
            uA = comp - w + uC
            return uC, uA, self.A @ uA

        uC, uA, F = forces(xi_new)
        Fmax = p.force_limit
        if Fmax > 0.0 and np.any(np.abs(F) > Fmax):
            du = -self.kI * (xi_new - self.xi)
            sat = np.abs(F) > Fmax
            reject = np.array([np.any(sat & (self.A[:, j] * du[j] * F > 0.0)) for j in range(3)])
            if np.any(reject):
                xi_new = np.where(reject, self.xi, xi_new)
                uC, uA, F = forces(xi_new)
            F = np.clip(F, -Fmax, Fmax)
        out = dict(zip(OUTPUTS, np.r_[F, uC, uA].tolist(), strict=True))
        return out, (xi_new, q, acc, acc_f)

    def preview(self, u: dict) -> dict:
        """Outputs the next :meth:`step` would give for these inputs, without advancing the state."""
        return self._compute(u)[0]

    def step(self, u: dict) -> dict:
        """Compute sample k from the inputs at t_k and advance the state."""
        out, (xi, q, acc, acc_f) = self._compute(u)
        self.xi, self.q_prev, self.acc_in_prev, self.acc_f_prev = xi, q, acc, acc_f
        self.first = False
        return out


def zero_inputs() -> dict:
    """All inputs zero (cabin at nominal height, at rest)."""
    return {k: 0.0 for k in INPUTS}
