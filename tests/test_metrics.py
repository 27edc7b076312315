"""Scenario metrics: strokes, bump-stop contacts, actuator power, and the whole-table function."""

import math

import numpy as np
import pandas as pd
import pytest

from scenarios import metrics
from scenarios.comfort import rci


def test_power_metrics_on_synthetic_series():
    # P = 1000 sin(2 pi t) + 200 over whole periods: signed mean 200, peak 1200,
    # positive part mean: integral of max(0, 1000 sin + 200) / T
    t = np.linspace(0.0, 10.0, 100_001)
    p = 1000.0 * np.sin(2 * math.pi * t) + 200.0
    m = metrics.actuator_power_metrics(t, p)
    assert m["power_peak"] == pytest.approx(1200.0, rel=1e-6)
    assert m["power_peak_positive"] == pytest.approx(1200.0, rel=1e-6)
    assert m["power_mean_signed"] == pytest.approx(200.0, rel=1e-6)
    r = 0.2  # closed form for mean of max(0, sin(x) + r) over a period
    a = math.asin(r)
    expected = 1000.0 * ((2 * math.cos(a) + r * (math.pi + 2 * a)) / (2 * math.pi))
    assert m["power_mean_positive"] == pytest.approx(expected, rel=1e-5)
    # pure regeneration: negative peak counts for |P|, positive mean is zero
    m = metrics.actuator_power_metrics(t, -np.abs(p))
    assert m["power_peak"] == pytest.approx(1200.0, rel=1e-6)
    assert m["power_peak_positive"] == 0.0
    assert m["power_mean_positive"] == 0.0


def test_power_mean_is_time_weighted_on_uneven_grid():
    t = np.array([0.0, 0.1, 10.0])
    p = np.array([100.0, 100.0, 100.0])
    assert metrics.actuator_power_metrics(t, p)["power_mean_signed"] == pytest.approx(100.0)


def test_bump_stop_contacts_count_and_duration():
    dt = 1e-3
    t = np.arange(0, 10_000) * dt
    f = np.zeros_like(t)
    f[1000:1050] = 5000.0  # 50 ms
    f[2000:2001] = 20.0  # one sample: 1 ms
    f[3000:3100] = -800.0  # 100 ms, force sign does not matter
    f[4000:4010] = 0.5  # below the 1 N threshold: noise
    count, duration = metrics.bump_stop_contacts(t, f)
    assert count == 3
    assert duration == pytest.approx(0.151, abs=1e-9)
    assert metrics.bump_stop_contacts(t, np.zeros_like(t)) == (0, 0.0)
    # contact running to the end of the record
    f2 = np.zeros(10)
    f2[7:] = 100.0
    assert metrics.bump_stop_contacts(np.arange(10) * 0.1, f2) == (1, pytest.approx(0.3))


def test_peak_strokes():
    s = np.column_stack([np.linspace(-0.01, 0.02, 50), -0.05 * np.ones(50), np.zeros(50), 0.03 * np.sin(np.arange(50))])
    m = metrics.peak_strokes(s)
    assert m["stroke_max_fl"] == pytest.approx(0.02)
    assert m["stroke_min_fl"] == pytest.approx(-0.01)
    assert m["stroke_peak_fr"] == pytest.approx(0.05)
    assert m["stroke_peak"] == pytest.approx(0.05)
    with pytest.raises(ValueError):
        metrics.peak_strokes(np.zeros((5, 3)))


def _synthetic_result(fs=1000.0, seconds=20.0, prefix="plant."):
    t = np.arange(int(seconds * fs) + 1) / fs
    w = 2 * math.pi
    data = {
        "time": t,
        prefix + "driver_accel_x": math.sqrt(2) * np.sin(w * 1.0 * t),
        prefix + "driver_accel_y": np.zeros_like(t),
        prefix + "driver_accel_z": math.sqrt(2) * np.sin(w * 6.3 * t),
        prefix + "cabin_roll_accel": 0.5 * np.sin(w * 2.0 * t),
        prefix + "cabin_pitch_accel": 0.2 * np.sin(w * 3.0 * t),
        prefix + "actuator_power": 1000.0 * np.sin(w * 0.5 * t),
    }
    for i, c in enumerate(metrics.CORNERS):
        data[prefix + f"stroke_{c}"] = 0.01 * (i + 1) * np.sin(w * 1.5 * t)
        force = np.zeros_like(t)
        force[(t > 10.0) & (t < 10.2)] = 1e4 if c == "fl" else 0.0
        data[prefix + f"bumpstop_force_{c}"] = force
    return pd.DataFrame(data)


def test_compute_metrics_of_result_table():
    df = _synthetic_result()
    m = metrics.compute_metrics(df, window=(5.0, 19.0))
    # RCI of x 1 Hz (1 m/s^2 rms) + z 6.3 Hz (1 m/s^2 rms) = sqrt(1.011^2 + 1.0544^2)
    assert m["rci"] == pytest.approx(math.hypot(1.0110, 1.0544), rel=2e-3)
    assert m["a_wz_rms"] == pytest.approx(1.0544, rel=2e-3)
    assert m["a_wz_crest"] == pytest.approx(math.sqrt(2), rel=1e-2)
    # 1 s window over 6.3 periods: the running r.m.s. ripples by ~1 % around the r.m.s.
    assert m["a_wz_mtvv"] == pytest.approx(1.0544, rel=2e-2)
    assert m["a_wz_vdv"] == pytest.approx(1.0544 * math.sqrt(2) * (3 * 14.0 / 8) ** 0.25, rel=1e-2)
    assert m["cabin_roll_accel_rms"] == pytest.approx(0.5 / math.sqrt(2), rel=1e-3)
    assert "cabin_pitch_accel_we_rms" in m
    assert m["stroke_peak"] == pytest.approx(0.04, rel=1e-3)
    assert m["bumpstop_contacts"] == 1.0
    assert m["bumpstop_contacts_fr"] == 0.0
    assert m["bumpstop_duration"] == pytest.approx(0.2, abs=2e-3)
    assert m["power_peak"] == pytest.approx(1000.0, rel=1e-4)
    assert m["power_mean_signed"] == pytest.approx(0.0, abs=1.0)
    assert m["power_mean_positive"] == pytest.approx(1000.0 / math.pi, rel=1e-3)
    # the same number as the comfort module gives directly
    direct = rci(df["plant.driver_accel_x"].to_numpy(), df["plant.driver_accel_y"].to_numpy(),
                 df["plant.driver_accel_z"].to_numpy(), 1000.0, window=(5.0, 19.0))
    assert m["rci"] == pytest.approx(direct, rel=1e-9)


def test_compute_metrics_prefix_time_index_and_missing_columns():
    df = _synthetic_result(prefix="truck.").set_index("time")
    df = df.drop(columns=["truck.actuator_power", "truck.driver_accel_y"])
    m = metrics.compute_metrics(df, prefix="truck.")
    assert m["window_start"] == 5.0
    assert "power_peak" not in m and "a_wy_rms" not in m
    assert m["rci"] == pytest.approx(math.hypot(1.0110, 1.0544), rel=3e-3)
    with pytest.raises(KeyError, match="truck.driver_accel_z"):
        metrics.compute_metrics(df, prefix="plant.")


def test_compute_metrics_resamples_uneven_grid():
    df = _synthetic_result(fs=2000.0)
    keep = np.ones(len(df), dtype=bool)
    keep[1::7] = False  # drop every 7th sample: uneven grid
    m = metrics.compute_metrics(df[keep].reset_index(drop=True), window=(5.0, 19.0), fs=1000.0)
    assert m["a_wz_rms"] == pytest.approx(1.0544, rel=3e-3)


def test_compute_metrics_window_validation():
    df = _synthetic_result(seconds=2.0)
    with pytest.raises(ValueError):
        metrics.compute_metrics(df, window=(5.0, 10.0))
    with pytest.raises(ValueError):
        metrics.compute_metrics(df, window=(1.0, 0.5))


def test_compute_metrics_upsamples_slow_record():
    df = _synthetic_result(fs=200.0)
    m = metrics.compute_metrics(df, window=(5.0, 19.0))
    assert m["comfort_fs"] == 1000.0
    assert m["a_wz_rms"] == pytest.approx(1.0544, rel=5e-3)
    assert metrics.compute_metrics(_synthetic_result())["comfort_fs"] == pytest.approx(1000.0)


def test_a_contact_at_the_last_sample_is_credited_the_median_step_next_to_a_nan_corner():
    """Each sample in contact stands for the time to the next one, the last the median step; a NaN force of
    another corner at that sample must not take it away (a NaN in the cab's maximum hid the contact)."""
    t = np.arange(0.0, 1.0001, 0.1)
    f = {c: np.zeros_like(t) for c in metrics.CORNERS}
    f["fl"][-1] = np.nan
    f["fr"][-3:] = 500.0
    df = pd.DataFrame({"time": t, **{f"plant.bumpstop_force_{c}": v for c, v in f.items()},
                       "plant.stroke_fl": np.zeros_like(t)})
    m = metrics.compute_metrics(df, window=(0.0, 1.0))
    assert m["bumpstop_contacts_fr"] == 1.0 and m["bumpstop_duration_fr"] == pytest.approx(0.3)
    assert metrics.bump_stop_contacts(t, f["fr"]) == (1, pytest.approx(0.3))
