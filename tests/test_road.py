"""Road generators: bump geometry, ISO 8608 PSD and coherence, axle delays, CSV round trip."""

import itertools
import math

import numpy as np
import pytest
import scipy.signal as sg

from scenarios import road
from scenarios.comfort import welch_psd

V20 = 20.0 / 3.6
V85 = 85.0 / 3.6


# --- bump --------------------------------------------------------------------------------------


def test_bump_profile_geometry_exact():
    x = np.array([-1.0, 0.0, 0.3, 0.6, 0.7, 0.8, 1.1, 1.4, 2.0])
    z = road.trapezoid_bump(x)
    np.testing.assert_allclose(z, [0, 0, 0.03, 0.06, 0.06, 0.06, 0.03, 0, 0], atol=1e-15)
    xs = np.linspace(-0.5, 2.0, 250_001)
    zs = road.trapezoid_bump(xs)
    plateau = xs[zs >= 0.06 - 1e-12]
    assert plateau[-1] - plateau[0] == pytest.approx(0.2, abs=2e-5)
    assert zs.max() == pytest.approx(0.06, abs=1e-15)
    # area of the trapezoid = h (L + plateau) / 2, and the exact integral agrees
    assert road.trapezoid_bump_integral(np.array([5.0]))[0] == pytest.approx(0.06 * 1.6 / 2, rel=1e-12)
    assert np.trapezoid(zs, xs) == pytest.approx(0.048, rel=1e-8)


def test_bump_parameters_exposed_and_checked():
    z = road.trapezoid_bump(np.array([0.5]), length=2.0, height=0.1, ramp=1.0)
    assert z[0] == pytest.approx(0.05)
    with pytest.raises(ValueError):
        road.trapezoid_bump(np.array([0.0]), length=1.0, ramp=0.6)


def test_bump_wheel_heights_timing_and_ramp_velocity():
    dt = 1e-4
    w = road.bump_wheel_heights(V20, duration=8.0, dt=dt, t_front=5.0)
    t = w.time
    assert t[1] - t[0] == pytest.approx(dt)
    # front axle meets the bump at exactly t_front; left == right
    first = t[np.argmax(w.front_left > 0)]
    assert first == pytest.approx(5.0, abs=dt * 1.01)
    np.testing.assert_array_equal(w.front_left, w.front_right)
    np.testing.assert_array_equal(w.rear_left, w.rear_right)
    # ramp-up 0.108 s, plateau 0.036 s, ramp-down 0.108 s (docs/assumptions.md §3.5)
    on_plateau = t[w.front_left >= 0.06 - 1e-12]
    assert on_plateau[0] - 5.0 == pytest.approx(0.6 / V20, abs=2 * dt)
    assert on_plateau[-1] - on_plateau[0] == pytest.approx(0.2 / V20, abs=2 * dt)
    # vertical velocity on the ramp: 10 % slope * 5.556 m/s = 0.556 m/s
    vel = np.gradient(w.front_left, t)
    ramp = (t > 5.01) & (t < 5.09)
    np.testing.assert_allclose(vel[ramp], 0.1 * V20, rtol=1e-9)
    assert 0.1 * V20 == pytest.approx(0.556, abs=1e-3)
    # rear axle: the same signal, wheelbase / v later
    delay = 3.6 / V20
    shifted = np.interp(t - delay, t, w.front_left, left=0.0)
    np.testing.assert_allclose(w.rear_left, shifted, atol=1e-10)
    first_rear = t[np.argmax(w.rear_left > 0)]
    assert first_rear - first == pytest.approx(delay, abs=2 * dt)


def test_bump_contact_patch_smooths_but_keeps_area():
    w0 = road.bump_wheel_heights(V20, duration=8.0, dt=1e-3)
    w1 = road.bump_wheel_heights(V20, duration=8.0, dt=1e-3, contact_patch=0.25)
    # averaging a plateau of 0.2 m over 0.25 m lowers the peak; the passed area is unchanged
    assert w1.front_left.max() < 0.06
    assert np.trapezoid(w1.front_left, w1.time) == pytest.approx(np.trapezoid(w0.front_left, w0.time), rel=1e-6)
    # the response starts half a patch earlier
    assert w1.time[np.argmax(w1.front_left > 0)] == pytest.approx(5.0 - 0.125 / V20, abs=2e-3)


def test_time_grid_is_integer_counted():
    t = road.time_grid(100.0, 1e-3)
    assert t.size == 100_001
    assert t[-1] == 100.0
    assert t[12345] == 12345 * 1e-3
    with pytest.raises(ValueError):
        road.time_grid(1.0005, 1e-3)


# --- ISO 8608 ----------------------------------------------------------------------------------


def _band_ratios(n, psd, target, edges):
    out = []
    for lo, hi in itertools.pairwise(edges):
        m = (n >= lo) & (n < hi)
        out.append(np.mean(psd[m]) / np.mean(target[m]))
    return np.array(out)


def test_iso8608_classes_and_psd():
    assert road.ISO8608_CLASSES["A"] == 16e-6
    assert road.ISO8608_CLASSES["C"] == 256e-6  # not the 1.6e-4 of some public code
    keys = list(road.ISO8608_CLASSES)
    ratios = [road.ISO8608_CLASSES[b] / road.ISO8608_CLASSES[a] for a, b in itertools.pairwise(keys)]
    np.testing.assert_allclose(ratios, 4.0)
    assert road.iso8608_psd(np.array([0.2]), 16e-6)[0] == pytest.approx(4e-6)


def test_isotropic_correlation_values():
    n = np.array([0.0, 0.01, 0.03, 0.05, 0.1, 0.2, 0.3, 0.6])
    rho = road.isotropic_correlation(n, 2.0)
    # docs/assumptions.md §3.4: 0.98, 0.88, 0.77, 0.50, 0.18, 0.06, ~0 for B = 2 m
    np.testing.assert_allclose(rho[:7], [1.0, 0.98, 0.88, 0.77, 0.50, 0.18, 0.06], atol=0.006)
    assert abs(rho[7]) < 0.005
    # general nu form reduces to x K1(x) for w = 2, and is finite for other waviness values
    from scipy.special import k1
    x = 2 * math.pi * 0.07 * 2.0
    assert road.isotropic_correlation(np.array([0.07]))[0] == pytest.approx(x * k1(x), rel=1e-12)
    r3 = road.isotropic_correlation(np.array([0.0, 0.05, 0.5, 50.0]), 2.0, waviness=3.0)
    assert r3[0] == 1.0 and np.all(np.isfinite(r3)) and np.all(np.diff(r3) < 0)


def test_sum_of_sinusoids_psd_and_rms_class_a():
    w = road.iso8608_wheel_heights(V85, duration=120.0, dt=1e-3, seed=3)
    fs = 1000.0
    # r.m.s. height of class A over the classification band: 3.8 mm (docs/assumptions.md §3.1)
    assert np.std(w.front_left) == pytest.approx(3.8e-3, rel=0.1)
    for series in (w.front_left, w.front_right, w.rear_left):
        f, p = welch_psd(series, fs, segment_seconds=20.0)
        n = f[1:] / V85
        g = p[1:] * V85  # temporal -> spatial PSD, G_d(n) = v G_z(f)
        target = road.iso8608_psd(n, 16e-6)
        ratios = _band_ratios(n, g, target, np.geomspace(0.05, 2.5, 9))
        assert np.all(np.abs(ratios - 1) < 0.15), ratios


def test_gd_overrides_class_and_class_scales_psd():
    a = road.iso8608_two_track(500.0, road_class="A", seed=1)
    b = road.iso8608_two_track(500.0, road_class="B", seed=1)
    c = road.iso8608_two_track(500.0, gd_n0=64e-6, road_class="A", seed=1)
    np.testing.assert_allclose(b.left, 2.0 * a.left, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(b.left, c.left)
    with pytest.raises(ValueError):
        road.iso8608_two_track(100.0, road_class="Z")


def test_seed_reproducible():
    a = road.iso8608_two_track(300.0, seed=7)
    b = road.iso8608_two_track(300.0, seed=7)
    c = road.iso8608_two_track(300.0, seed=8)
    np.testing.assert_array_equal(a.left, b.left)
    np.testing.assert_array_equal(a.right, b.right)
    assert not np.array_equal(a.left, c.left)


def test_left_right_coherence_follows_isotropic_model():
    dx = 0.05
    prof = road.iso8608_two_track(30_000.0, dx=dx, seed=5)
    nseg = 2000  # 100 m segments -> 0.01 c/m resolution, ~600 averages
    n, coh = sg.coherence(prof.left, prof.right, fs=1 / dx, nperseg=nseg)
    model = road.isotropic_correlation(n, 2.0) ** 2
    # Welch coherence has an upward bias of about (1 - gamma^2)^2 / K for K averages; allow for it
    for lo, hi in [(0.02, 0.04), (0.04, 0.07), (0.07, 0.12), (0.12, 0.2), (0.2, 0.3)]:
        m = (n >= lo) & (n < hi)
        assert np.mean(coh[m]) == pytest.approx(np.mean(model[m]), abs=0.03), (lo, hi)
    high = (n > 0.6) & (n < 2.5)
    assert np.mean(coh[high]) < 0.01
    # both tracks keep the target PSD
    n2, p_right = sg.welch(prof.right, fs=1 / dx, nperseg=nseg)
    band = (n2 >= 0.05) & (n2 <= 2.5)
    ratio = np.mean(p_right[band] / road.iso8608_psd(n2[band], 16e-6))
    assert ratio == pytest.approx(1.0, abs=0.1)


def test_pluggable_correlation():
    fully = road.iso8608_two_track(200.0, correlation=lambda n: np.ones_like(n), seed=2)
    np.testing.assert_allclose(fully.left, fully.right, atol=1e-15)
    none = road.iso8608_two_track(2000.0, correlation=lambda n: np.zeros_like(n), seed=2)
    assert abs(np.corrcoef(none.left, none.right)[0, 1]) < 0.3
    with pytest.raises(ValueError):
        road.iso8608_two_track(200.0, correlation=lambda n: 2 * np.ones_like(n))


def test_rear_axle_sees_front_profile_delayed():
    # 24 m/s makes the wheelbase delay exactly 150 steps of 1 ms, so no time interpolation is needed
    w = road.iso8608_wheel_heights(24.0, duration=10.0, dt=1e-3, seed=4)
    steps = 150
    for front, rear in ((w.front_left, w.rear_left), (w.front_right, w.rear_right)):
        np.testing.assert_allclose(rear[steps:], front[:-steps], rtol=0, atol=1e-12)
    assert not np.allclose(w.front_left, w.rear_left)


def test_filtered_noise_psd_with_factor_two_fix():
    t, z = road.filtered_noise_track(V85, duration=600.0, dt=1e-3, seed=11)
    f, p = welch_psd(z, 1000.0, segment_seconds=20.0)
    f, p = f[1:], p[1:]
    target = road.iso8608_psd(f / V85, 16e-6) / V85  # G_z(f) = G_d(f/v) / v
    ratios = _band_ratios(f, p, target, np.geomspace(1.0, 12.0, 6))
    assert np.all(np.abs(ratios - 1) < 0.15), ratios
    # the same in the spatial domain, band-averaged
    ratios = _band_ratios(f / V85, p * V85, road.iso8608_psd(f / V85, 16e-6), np.geomspace(0.05, 2.5, 7))
    assert np.all(np.abs(ratios - 1) < 0.15), ratios


def test_filtered_noise_wheels_delay_and_tracks():
    w = road.filtered_noise_wheel_heights(V85, duration=5.0, dt=1e-3, seed=1)
    delay = 3.6 / V85
    t = w.time
    later = t >= delay + 0.002
    np.testing.assert_allclose(w.rear_left[later], np.interp(t[later] - delay, t, w.front_left), atol=1e-12)
    assert not np.allclose(w.front_left, w.front_right)
    same = road.filtered_noise_wheel_heights(V85, duration=5.0, dt=1e-3, identical_tracks=True)
    np.testing.assert_array_equal(same.front_left, same.front_right)


# --- CSV ---------------------------------------------------------------------------------------


def test_csv_round_trip_exact(tmp_path):
    w = road.iso8608_wheel_heights(V85, duration=2.0, dt=1e-3, seed=9)
    ax = np.sin(w.time) * 1.2345678901234567
    path = road.write_road_csv(tmp_path / "sub" / "road.csv", w, manoeuvre_ax=ax)
    header = path.read_text().splitlines()[0]
    assert header == "time,road_front_left,road_front_right,road_rear_left,road_rear_right,manoeuvre_ax"
    back = road.read_road_csv(path)
    np.testing.assert_array_equal(back["time"], w.time)
    np.testing.assert_array_equal(back["road_rear_right"], w.rear_right)
    np.testing.assert_array_equal(back["manoeuvre_ax"], ax)
    assert not list(path.parent.glob("*.tmp"))


def test_csv_flat_road_with_manoeuvre(tmp_path):
    t = road.time_grid(1.0, 0.01)
    ay = 2.0 * np.sin(t)
    path = road.write_road_csv(tmp_path / "dlc.csv", time=t, manoeuvre_ax=0 * t, manoeuvre_ay=ay)
    back = road.read_road_csv(path)
    assert list(back) == ["time", *road.WHEEL_COLUMNS, "manoeuvre_ax", "manoeuvre_ay"]
    assert np.all(back["road_front_left"] == 0)
    np.testing.assert_array_equal(back["manoeuvre_ay"], ay)
    with pytest.raises(ValueError):
        road.write_road_csv(tmp_path / "bad.csv", time=t, manoeuvre_ay=ay[:-1])
    with pytest.raises(ValueError):
        road.write_road_csv(tmp_path / "bad.csv")


def test_filtered_noise_starts_stationary_and_checks_aliasing():
    # many short records: the spread at t = 0 equals the spread at the end (no run-in transient)
    starts = np.array([road.filtered_noise_track(V85, duration=3.0, seed=s)[1][[0, -1]] for s in range(400)])
    assert np.std(starts[:, 0]) == pytest.approx(np.std(starts[:, 1]), rel=0.15)
    with pytest.raises(ValueError, match="Nyquist"):
        road.iso8608_wheel_heights(V85, duration=1.0, dt=0.01)


def test_class_a_velocity_psd_is_white_at_85_kmh():
    # docs/assumptions.md §3.1: G_zdot = (2 pi n0)^2 G_d(n0) v = 1.49e-4 (m/s)^2/Hz for class A at 85 km/h
    w = road.iso8608_wheel_heights(V85, duration=120.0, dt=1e-3, seed=6)
    zdot = np.gradient(w.front_left, w.time)
    f, p = welch_psd(zdot, 1000.0, segment_seconds=10.0)
    band = (f >= 2.0) & (f <= 40.0)
    assert np.mean(p[band]) == pytest.approx(1.49e-4, rel=0.1)
