"""Manoeuvre profiles: emergency braking, double lane changes, constant braking and cornering."""

import math

import numpy as np
import pytest

from scenarios import manoeuvres as mv

V85 = 85.0 / 3.6


def _numeric_integral(t, y, y0=0.0):
    return y0 + np.concatenate(([0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))))


def test_emergency_braking_matches_paper():
    b = mv.emergency_braking()
    t = b.time
    i_stop = int(np.argmax(b.speed <= 0.0))
    t_stop = t[i_stop]
    assert 9.7 <= t_stop <= 10.0
    braking_distance = b.distance[-1] - b.distance[np.searchsorted(t, 5.0)]
    assert 55.0 <= braking_distance <= 60.0
    # mean deceleration over the stop ~ 5 m/s^2 and peak ~ 5.5 m/s^2
    mean = V85 / (t_stop - 5.0)
    assert mean == pytest.approx(5.0, abs=0.05)
    assert -b.accel_x.min() == pytest.approx(5.5, abs=1e-9)
    # nothing before t = 5 s, the build-up ramp lasts 0.4 s
    assert np.all(b.accel_x[t < 5.0] == 0.0)
    assert np.all(b.speed[t <= 5.0] == pytest.approx(V85))
    assert b.accel_x[np.searchsorted(t, 5.2)] == pytest.approx(-2.75, abs=0.02)
    # abrupt drop at standstill: from ~-4.9 to 0 in one step; the truck stays stopped
    assert b.accel_x[i_stop - 1] < -4.5
    assert np.all(b.accel_x[i_stop:] == 0.0)
    assert np.all(b.speed[i_stop:] == 0.0)
    assert np.all(np.diff(b.distance) >= 0.0)


def test_braking_integration_consistent():
    b = mv.emergency_braking(dt=1e-4, duration=12.0)
    v = np.maximum(_numeric_integral(b.time, b.accel_x, V85), 0.0)
    np.testing.assert_allclose(b.speed, v, atol=1e-8)
    x = _numeric_integral(b.time, b.speed)
    np.testing.assert_allclose(b.distance, x, atol=1e-6)


@pytest.mark.parametrize("ramp", [0.3, 0.5])
def test_braking_ramp_range(ramp):
    b = mv.emergency_braking(ramp=ramp)
    t_stop = b.time[np.argmax(b.speed <= 0.0)]
    assert 9.7 <= t_stop <= 10.0
    assert 55.0 <= b.distance[-1] - 5.0 * V85 <= 60.0


def test_braking_without_mean_target_holds_peak():
    b = mv.emergency_braking(mean_decel=None)
    stop = b.time[np.argmax(b.speed <= 0.0)]
    assert stop == pytest.approx(5.0 + 0.4 + (V85 - 0.5 * 5.5 * 0.4) / 5.5, abs=1.5e-3)
    with pytest.raises(ValueError):
        mv.emergency_braking(mean_decel=9.0)


def test_constant_braking():
    c = mv.constant_braking(3.0, v0=50.0, duration=15.0)
    assert c.accel_x[-1] == pytest.approx(-3.0)
    assert c.speed[-1] == pytest.approx(50.0 - 3.0 * (15.0 - 5.0 - 0.25))
    stopped = mv.constant_braking(4.0, v0=10.0)
    assert stopped.speed[-1] == 0.0 and stopped.accel_x[-1] == 0.0
    assert stopped.time[np.argmax(stopped.speed <= 0)] == pytest.approx(5.0 + 0.5 + (10.0 - 1.0) / 4.0, abs=1.5e-3)


def test_sine_lane_change_closed_form():
    t = np.linspace(0.0, 10.0, 100_001)
    a, v, y = mv.sine_lane_change(t, 2.0, 3.0, 1.5)
    assert v[-1] == pytest.approx(0.0, abs=1e-12)
    assert y[-1] == pytest.approx(1.5 * 9.0 / (2 * math.pi))
    np.testing.assert_allclose(v, _numeric_integral(t, a), atol=1e-7)
    np.testing.assert_allclose(y, _numeric_integral(t, v), atol=1e-7)


def test_double_lane_change_sine_variant():
    d = mv.double_lane_change("sine")
    assert d.accel_y.max() == pytest.approx(2.0, rel=1e-3)
    assert d.accel_y.min() == pytest.approx(-2.0, rel=1e-3)
    assert d.offset_y.max() == pytest.approx(3.5, rel=1e-9)
    assert d.velocity_y[-1] == pytest.approx(0.0, abs=1e-12)
    assert d.offset_y[-1] == pytest.approx(0.0, abs=1e-9)
    # each lane change lasts sqrt(2 pi Y / A) = 3.32 s
    active = d.time[np.abs(d.accel_y) > 0]
    assert active[0] == pytest.approx(5.0, abs=2e-3)
    assert active[-1] - active[0] == pytest.approx(2 * math.sqrt(2 * math.pi * 3.5 / 2.0) + 1.5, abs=3e-3)


def test_double_lane_change_iso_geometry_variant():
    speed = 32.0 / 3.6
    d = mv.double_lane_change("iso3888", speed=speed)
    # first transition (30 m) peaks at 2 m/s^2, the 25 m return at ~2.9 m/s^2
    t_out = 5.0 + 15.0 / speed
    first = (d.time >= t_out) & (d.time <= t_out + 30.0 / speed)
    assert np.max(np.abs(d.accel_y[first])) == pytest.approx(2.0, abs=0.01)
    assert np.max(np.abs(d.accel_y)) == pytest.approx(2.9, abs=0.03)
    # the side lane centre line is 3.5 + 0.05 b = 3.63 m out, reached at the end of the transition
    assert d.offset_y.max() == pytest.approx(3.5 + 0.05 * 2.55, rel=1e-9)
    side = (d.time >= t_out + 30.0 / speed) & (d.time <= t_out + 55.0 / speed)
    np.testing.assert_allclose(d.offset_y[side], 3.6275, atol=1e-9)
    assert d.velocity_y[-1] == pytest.approx(0.0, abs=1e-12)
    assert d.offset_y[-1] == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError):
        mv.double_lane_change("moose")


def test_constant_cornering():
    c = mv.constant_cornering(2.0, t_start=1.0, ramp=1.0, duration=5.0)
    assert np.all(c.accel_y[c.time < 1.0] == 0.0)
    assert c.accel_y[c.time >= 2.0] == pytest.approx(2.0)
    assert c.accel_y[np.searchsorted(c.time, 1.5)] == pytest.approx(1.0, abs=1e-9)
    assert c.velocity_y[-1] == pytest.approx(1.0 + 2.0 * 3.0)


def test_piecewise_linear_motion_jump_and_hold():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    a, v, x = mv.piecewise_linear_motion(t, [(1.0, 0.0, 2.0), (2.0, 2.0, 2.0), (3.0, -1.0, 0.0)], v0=1.0)
    np.testing.assert_allclose(a, [0.0, 0.0, 2.0, -1.0, -1.0])
    np.testing.assert_allclose(v, [1.0, 1.0, 2.0, 4.0, 3.0])
    # x: 1 m/s drift plus 1/3 (ramp) + 1*1 + 1*1 (after ramp at 1 m/s gained) ...
    np.testing.assert_allclose(x[:3], [0.0, 1.0, 2.0 + 1.0 / 3.0])
    with pytest.raises(ValueError):
        mv.piecewise_linear_motion(t, [(2.0, 0, 0), (1.0, 0, 0)])
