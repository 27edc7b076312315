"""Chassis manoeuvre profiles: emergency braking, double lane changes, constant braking and cornering.

Each profile is defined analytically (piecewise-linear longitudinal acceleration, piecewise sine
lateral acceleration) and integrated in closed form, so speed, distance, lateral velocity and offset
are exact at every sample and independent of dt. Sign convention (docs/assumptions.md §0): x forward, y left;
braking gives a_x < 0, a lane change to the left starts with a_y > 0.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .road import time_grid

__all__ = [
    "LongitudinalManoeuvre",
    "LateralManoeuvre",
    "piecewise_linear_motion",
    "emergency_braking",
    "constant_braking",
    "sine_lane_change",
    "double_lane_change_sine",
    "double_lane_change_iso3888",
    "double_lane_change",
    "constant_cornering",
    "ISO3888_1_SECTIONS",
]

# [paper §V-D] initial speed of the emergency braking test, 85 km/h.
V_85 = 85.0 / 3.6


class LongitudinalManoeuvre(NamedTuple):
    """Chassis longitudinal motion: a_x (m/s^2, <0 braking), speed (m/s), distance since t = 0 (m)."""

    time: np.ndarray
    accel_x: np.ndarray
    speed: np.ndarray
    distance: np.ndarray


class LateralManoeuvre(NamedTuple):
    """Chassis lateral motion: acceleration (m/s^2, +left), lateral velocity (m/s), offset (m)."""

    time: np.ndarray
    accel_y: np.ndarray
    velocity_y: np.ndarray
    offset_y: np.ndarray


# ---------------------------------------------------------------------------------------------------
# Longitudinal
# ---------------------------------------------------------------------------------------------------


def piecewise_linear_motion(
    t: np.ndarray,
    knots: list[tuple[float, float, float]],
    v0: float = 0.0,
    x0: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Acceleration, velocity and position for an acceleration made of linear segments, exactly.

    ``knots`` is a list of ``(t_start, a_start, a_end)``; a segment runs linearly from ``a_start`` to
    ``a_end`` until the next segment starts, and the last segment holds ``a_start`` for ever (its
    ``a_end`` is ignored). Before the first segment a = 0. Jumps between segments are allowed, which is
    how the abrupt drop at standstill is represented. Closed-form integration keeps v and x exact
    whatever the sample time.
    """
    t = np.asarray(t, dtype=float)
    starts = [k[0] for k in knots]
    if any(b <= a for a, b in zip(starts, starts[1:], strict=False)):
        raise ValueError("segment start times must be strictly increasing")
    a = np.zeros_like(t)
    v = np.full_like(t, float(v0))
    x = x0 + v0 * t
    for i, (ts, a_s, a_e) in enumerate(knots):
        last = i + 1 == len(knots)
        te = math.inf if last else starts[i + 1]
        slope = 0.0 if last else (a_e - a_s) / (te - ts)
        d = np.clip(np.minimum(t, te) - ts, 0.0, None)  # time spent inside the segment so far
        inside = (t >= ts) & (t < te)
        a = np.where(inside, a_s + slope * d, a)
        v = v + a_s * d + 0.5 * slope * d**2
        x = x + 0.5 * a_s * d**2 + slope * d**3 / 6.0
        if not last:
            # velocity gained in the segment keeps adding distance afterwards
            dv_total = a_s * (te - ts) + 0.5 * slope * (te - ts) ** 2
            x = x + dv_total * np.clip(t - te, 0.0, None)
    return a, v, x


def _longitudinal(
    t: np.ndarray, knots: list[tuple[float, float, float]], v0: float, t_stop: float | None
) -> LongitudinalManoeuvre:
    a, v, x = piecewise_linear_motion(t, knots, v0=v0)
    if t_stop is not None:
        # Standstill: the brake force collapses to what is needed to hold the truck (zero on a flat
        # road), so the deceleration drops abruptly; this step excites the rock-back pitch oscillation.
        _, _, x_stop = piecewise_linear_motion(np.array([t_stop]), knots, v0=v0)
        stopped = t >= t_stop
        a = np.where(stopped, 0.0, a)
        v = np.where(stopped, 0.0, np.maximum(v, 0.0))
        x = np.where(stopped, x_stop[0], x)
    return LongitudinalManoeuvre(t, a, v, x)


def emergency_braking(
    v0: float = V_85,
    *,
    t_brake: float = 5.0,
    ramp: float = 0.4,
    peak_decel: float = 5.5,
    mean_decel: float | None = 5.0,
    duration: float = 15.0,
    dt: float = 1e-3,
) -> LongitudinalManoeuvre:
    """Full braking from 85 km/h at t = 5 s (paper §V-D), stopping abruptly at standstill.

    The deceleration rises linearly over ``ramp`` seconds to ``peak_decel`` (pneumatic brake build-up,
    0.3-0.5 s to about 5.5 m/s^2 [assumption: docs/assumptions.md §4.3]) and then eases off linearly so that
    the mean over the whole stop equals ``mean_decel`` (paper: "approximately 5 m/s^2"); with
    ``mean_decel=None`` it holds ``peak_decel`` instead. The stop then lasts v0 / mean_decel exactly
    (4.72 s, standstill at t = 9.72 s, 57.0 m after brake onset with the defaults; paper: standstill at
    t = 10 s).
    The easing-off is an [assumption] standing in for fade and the driver's modulation; it is what
    reconciles a 5.5 m/s^2 build-up with a 5 m/s^2 mean.
    """
    if v0 <= 0 or ramp < 0 or peak_decel <= 0:
        raise ValueError("need v0 > 0, ramp >= 0 and peak_decel > 0")
    t = time_grid(duration, dt)
    lost_in_ramp = 0.5 * peak_decel * ramp
    if lost_in_ramp >= v0:
        raise ValueError("the truck stops during the brake build-up ramp; shorten the ramp")
    if mean_decel is None:
        stop_time = ramp + (v0 - lost_in_ramp) / peak_decel
        end_decel = peak_decel
    else:
        if mean_decel <= 0:
            raise ValueError(f"mean_decel must be positive, got {mean_decel}")
        stop_time = v0 / mean_decel
        if stop_time <= ramp:
            raise ValueError("mean_decel too high for this ramp")
        # area under a(t): ramp triangle + trapezoid from peak to end = v0
        end_decel = 2.0 * (v0 - lost_in_ramp) / (stop_time - ramp) - peak_decel
        if end_decel > peak_decel + 1e-12:
            raise ValueError(
                f"mean_decel={mean_decel} needs more than peak_decel={peak_decel}; raise peak_decel"
            )
        if end_decel < 0:
            raise ValueError(
                f"mean_decel={mean_decel} cannot be reached with peak_decel={peak_decel} "
                f"and ramp={ramp} (the deceleration would have to become negative)"
            )
    t_stop = t_brake + stop_time
    knots = [(t_brake, 0.0, -peak_decel)] if ramp > 0 else []
    knots.append((t_brake + ramp, -peak_decel, -end_decel))
    knots.append((t_stop, 0.0, 0.0))
    return _longitudinal(t, knots, v0, t_stop)


def constant_braking(
    decel: float,
    v0: float = V_85,
    *,
    t_start: float = 5.0,
    ramp: float = 0.5,
    duration: float = 15.0,
    dt: float = 1e-3,
    stop_at_standstill: bool = True,
) -> LongitudinalManoeuvre:
    """Ramp to a constant deceleration and hold it: the steady state that the pitch feed-forward
    must cancel (docs/assumptions.md §1.5-5). Pick v0 large enough (or ``stop_at_standstill=False``) when the
    test needs the deceleration to last."""
    if decel < 0:
        raise ValueError("decel is a deceleration magnitude, give it >= 0")
    t = time_grid(duration, dt)
    knots = [(t_start, 0.0, -decel)] if ramp > 0 else []
    knots.append((t_start + ramp, -decel, -decel))
    t_stop = None
    if stop_at_standstill and decel > 0:
        lost_in_ramp = 0.5 * decel * ramp
        if lost_in_ramp >= v0:
            # standstill during the ramp: v0 = decel/ramp * tau^2 / 2
            t_stop = t_start + math.sqrt(2.0 * v0 * ramp / decel)
        else:
            t_stop = t_start + ramp + (v0 - lost_in_ramp) / decel
            knots.append((t_stop, 0.0, 0.0))
    return _longitudinal(t, knots, v0, t_stop)


# ---------------------------------------------------------------------------------------------------
# Lateral
# ---------------------------------------------------------------------------------------------------


def sine_lane_change(
    t: np.ndarray, t_start: float, period: float, amplitude: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One-period sine of lateral acceleration, a_y = A sin(2 pi tau / T) for 0 <= tau <= T.

    It ends with zero lateral velocity and an offset A T^2 / (2 pi) (docs/assumptions.md §4.2), which is why
    it is the building block of every lane change here. Returns (a_y, v_y, y), exact.
    """
    t = np.asarray(t, dtype=float)
    w = 2.0 * math.pi / period
    tau = np.clip(t - t_start, 0.0, period)
    inside = (t >= t_start) & (t <= t_start + period)
    a = np.where(inside, amplitude * np.sin(w * tau), 0.0)
    v = amplitude / w * (1.0 - np.cos(w * tau))
    y = amplitude / w * (tau - np.sin(w * tau) / w)
    return a, v, y


def double_lane_change_sine(
    speed: float = V_85,
    *,
    a_max: float = 2.0,
    offset: float = 3.5,
    t_start: float = 5.0,
    hold: float = 1.5,
    duration: float = 20.0,
    dt: float = 1e-3,
) -> LateralManoeuvre:
    """Double lane change as two mirrored one-period sine-acceleration lane changes (docs/assumptions.md §4.2).

    [assumption] The paper only gives a_y,max = 2 m/s^2. Each change lasts T = sqrt(2 pi Y / A)
    (3.32 s for 3.5 m at 2 m/s^2), the vehicle holds the side lane for ``hold`` seconds (1-2 s
    [assumption]) and comes back, ending at zero offset and zero lateral velocity. ``speed`` does not
    change the time history; it is kept for the record and the distance covered (78 m per change at
    85 km/h, longer than ISO 3888-1's 30 m transition, which is the point of this variant).
    """
    if a_max <= 0 or offset <= 0 or hold < 0 or speed <= 0:
        raise ValueError("need a_max > 0, offset > 0, hold >= 0 and speed > 0")
    t = time_grid(duration, dt)
    period = math.sqrt(2.0 * math.pi * offset / a_max)
    a1, v1, y1 = sine_lane_change(t, t_start, period, a_max)
    a2, v2, y2 = sine_lane_change(t, t_start + period + hold, period, -a_max)
    return LateralManoeuvre(t, a1 + a2, v1 + v2, y1 + y2)


# ISO 3888-1 section lengths in m [src: cone layout in Project Chrono demo_VEH_HMMWV_DoubleLaneChange
# and a CARLA/Mcity example, as transcribed in docs/assumptions.md §4.1]: entry, transition, side lane,
# transition, exit (two 15 m exit sections merged).
ISO3888_1_SECTIONS: dict[str, float] = {
    "entry": 15.0,
    "transition_out": 30.0,
    "side_lane": 25.0,
    "transition_back": 25.0,
    "exit": 30.0,
}


def double_lane_change_iso3888(
    speed: float = 32.0 / 3.6,
    *,
    vehicle_width: float = 2.55,
    t_start: float = 5.0,
    duration: float | None = None,
    dt: float = 1e-3,
) -> LateralManoeuvre:
    """ISO 3888-1 course driven at constant speed with sine-acceleration transitions.

    The 3.5 m offset is taken between the right-hand lane edges of lanes 1 and 3 [assumption; one of the
    two conventions in docs/assumptions.md §4.1], so the centre line moves 3.5 + 0.05 b (3.63 m for a 2.55 m
    wide truck [assumption: EU maximum width]). The truck enters section 1 at ``t_start``. Each
    transition of length L is a one-period sine of a_y with period L / v; at the default 32 km/h
    the 30 m transition peaks at 2.0 m/s^2 (the paper's value) and the 25 m return at 2.9 m/s^2.
    Small-angle kinematics: a_y is taken as the second derivative of the lateral offset.
    """
    if speed <= 0 or vehicle_width <= 0:
        raise ValueError("need speed > 0 and vehicle_width > 0")
    sec = ISO3888_1_SECTIONS
    lane1 = 1.1 * vehicle_width + 0.25
    lane3 = 1.2 * vehicle_width + 0.25
    offset = 3.5 + 0.5 * (lane3 - lane1)
    course_time = sum(sec.values()) / speed
    if duration is None:
        duration = round((t_start + course_time + 5.0) / dt) * dt
    t = time_grid(duration, dt)
    t_out = t_start + sec["entry"] / speed
    t_back = t_out + (sec["transition_out"] + sec["side_lane"]) / speed
    p_out = sec["transition_out"] / speed
    p_back = sec["transition_back"] / speed
    a_out = 2.0 * math.pi * offset / p_out**2
    a_back = 2.0 * math.pi * offset / p_back**2
    a1, v1, y1 = sine_lane_change(t, t_out, p_out, a_out)
    a2, v2, y2 = sine_lane_change(t, t_back, p_back, -a_back)
    return LateralManoeuvre(t, a1 + a2, v1 + v2, y1 + y2)


def double_lane_change(variant: str = "sine", **kwargs: float) -> LateralManoeuvre:
    """Either DLC variant of docs/assumptions.md §4.2 by name: ``"sine"`` (85 km/h) or ``"iso3888"`` (32 km/h)."""
    if variant == "sine":
        return double_lane_change_sine(**kwargs)
    if variant == "iso3888":
        return double_lane_change_iso3888(**kwargs)
    raise ValueError(f"unknown double lane change variant {variant!r}; use 'sine' or 'iso3888'")


def constant_cornering(
    a_y: float,
    *,
    t_start: float = 5.0,
    ramp: float = 1.0,
    duration: float = 15.0,
    dt: float = 1e-3,
) -> LateralManoeuvre:
    """Ramp to a constant lateral acceleration and hold it: steady cornering, the roll feed-forward
    test case. The lateral 'offset' of a steady turn grows without bound and is only bookkeeping."""
    t = time_grid(duration, dt)
    knots = [(t_start, 0.0, a_y)] if ramp > 0 else []
    knots.append((t_start + ramp, a_y, a_y))
    a, v, y = piecewise_linear_motion(t, knots)
    return LateralManoeuvre(t, a, v, y)
