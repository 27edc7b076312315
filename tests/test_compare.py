"""The tube comparator itself: what passes, what fails, and what the messages say."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from cosim.compare import (ComparisonReport, SignalResult, TubeOptions, assert_results_match,
                           compare_results, compare_signals)
from cosim.errors import CosimError


def step(t, at, low=0.0, high=1.0):
    return np.where(t >= at, high, low)


@pytest.fixture
def grid():
    return np.linspace(0.0, 10.0, 1001)  # h = 0.01 s, span 10 s: default time margin 0.02 s


def write(path, frame: pd.DataFrame) -> str:
    frame.to_csv(path, index=False)  # pandas writes shortest round-trip floats
    return str(path)


# --- compare_signals ------------------------------------------------------------------------------


def test_identical_passes(grid):
    y = np.sin(grid) + step(grid, 3.0)
    r = compare_signals(grid, y, grid, y, name="x")
    assert isinstance(r, SignalResult)
    assert r.passed and r.n_outside == 0 and r.fraction_outside == 0.0
    assert r.max_excess == 0.0 and r.tube_use == 0.0 and r.max_abs_error == 0.0
    assert r.message == ""


def test_default_tube_sizes(grid):
    y = 2.0 * np.sin(grid)
    r = compare_signals(grid, y, grid, y)
    assert r.time_margin == pytest.approx(0.002 * 10.0)
    assert r.value_margin == pytest.approx(0.01 * (y.max() - y.min()))
    assert TubeOptions() == TubeOptions(time_margin=0.0, rel_time_margin=0.002, value_margin=0.01,
                                        abs_margin=1e-9)


def test_small_time_shift_of_step_passes_inside_tube(grid):
    ref = step(grid, 5.0)
    res = step(grid, 5.01)  # one sample late, inside the 0.02 s time margin
    r = compare_signals(grid, res, grid, ref)
    assert r.passed, r.describe()
    # the pointwise error is the whole step height: only the tube makes it pass
    assert r.max_abs_error == pytest.approx(1.0)


def test_time_shift_of_step_fails_outside_tube(grid):
    ref = step(grid, 5.0)
    res = step(grid, 5.05)
    r = compare_signals(grid, res, grid, ref)
    assert not r.passed
    assert 5.0 < r.worst_time < 5.05
    assert r.max_excess == pytest.approx(1.0 - 0.01)
    # a wider time margin (absolute or relative) accepts the same shift
    assert compare_signals(grid, res, grid, ref, time_margin=0.06).passed
    assert compare_signals(grid, res, grid, ref, rel_time_margin=0.006).passed


def test_early_step_fails_too(grid):
    r = compare_signals(grid, step(grid, 4.9), grid, step(grid, 5.0))
    assert not r.passed and 4.9 <= r.worst_time < 5.0


def test_spike_fails_at_the_right_time(grid):
    ref = np.sin(grid)
    res = ref.copy()
    spike = 731  # t = 7.31 s
    res[spike] += 0.2
    r = compare_signals(grid, res, grid, ref, name="spiky")
    assert not r.passed
    assert r.n_outside == 1 and r.fraction_outside == pytest.approx(1 / 1001)
    assert r.worst_time == pytest.approx(7.31)
    assert r.worst_value == pytest.approx(res[spike])
    assert r.worst_lower <= ref[spike] <= r.worst_upper
    assert "t=7.31 s" in r.describe()


def test_value_deviation_inside_and_outside_margin(grid):
    ref = np.cos(grid)  # range 2: margin 0.02
    assert compare_signals(grid, ref + 0.015, grid, ref, rel_time_margin=0).passed
    r = compare_signals(grid, ref + 0.025, grid, ref, rel_time_margin=0)
    assert not r.passed and r.fraction_outside == 1.0
    assert r.max_excess == pytest.approx(0.005, rel=1e-4)
    assert r.tube_use == pytest.approx(1.25, rel=1e-4)


def test_tube_use_reports_how_close_a_passing_signal_came(grid):
    ref = np.cos(grid)
    r = compare_signals(grid, ref + 0.01, grid, ref, rel_time_margin=0)
    assert r.passed and r.tube_use == pytest.approx(0.5, rel=1e-4)


def test_different_grids_and_lengths(grid):
    coarse = np.linspace(0.0, 10.0, 137)  # not a divisor of the fine grid
    assert compare_signals(coarse, np.sin(coarse), grid, np.sin(grid)).passed
    assert compare_signals(grid, np.sin(grid), coarse, np.sin(coarse)).passed
    bad = np.sin(coarse) + np.where(np.abs(coarse - 6.0) < 0.05, 0.3, 0.0)
    r = compare_signals(coarse, bad, grid, np.sin(grid))
    assert not r.passed and abs(r.worst_time - 6.0) < 0.1


def test_step_on_different_grids(grid):
    coarse = np.arange(0.0, 10.0 + 1e-9, 0.025)
    assert compare_signals(coarse, step(coarse, 2.0), grid, step(grid, 2.0)).passed


def test_repeated_time_stamps_at_events():
    # reference with an event at t=1: two samples with the same time
    t_ref = np.array([0.0, 0.5, 1.0, 1.0, 1.5, 2.0])
    y_ref = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    t_res = np.array([0.0, 0.5, 1.002, 1.002, 1.5, 2.0])  # same event 2 ms later
    r = compare_signals(t_res, y_ref, t_ref, y_ref, time_margin=0.005)
    assert r.passed, r.describe()
    # without a time margin the vertical jump alone is the tube: still both samples at t=1 pass
    assert compare_signals(t_ref, y_ref, t_ref, y_ref, rel_time_margin=0.0).passed
    assert not compare_signals(t_res, y_ref, t_ref, y_ref, rel_time_margin=0.0).passed


def test_nan_in_result_fails_with_clear_message(grid):
    ref = np.sin(grid)
    res = ref.copy()
    res[400:403] = np.nan
    r = compare_signals(grid, res, grid, ref, name="plant.z")
    assert not r.passed and r.n_outside == 3
    assert "NaN" in r.message and "t=4 s" in r.message and "3 of 1001" in r.message
    assert math.isinf(r.max_abs_error)


def test_infinite_result_fails(grid):
    res = np.sin(grid)
    res[10] = np.inf
    r = compare_signals(grid, res, grid, np.sin(grid))
    assert not r.passed and "infinite" in r.message


def test_nan_in_reference_fails_naming_the_reference(grid):
    ref = np.sin(grid)
    ref[5] = np.nan
    r = compare_signals(grid, np.sin(grid), grid, ref)
    assert not r.passed and "reference" in r.message


def test_result_that_stops_early_fails(grid):
    r = compare_signals(grid[:600], np.sin(grid[:600]), grid, np.sin(grid))
    assert not r.passed and "ends at t=5.99 s" in r.message and "stop early" in r.message


def test_result_longer_than_reference_is_compared_on_the_overlap(grid):
    long = np.linspace(0.0, 20.0, 2001)
    r = compare_signals(long, np.sin(long), grid, np.sin(grid))
    assert r.passed and r.n_ignored > 0 and r.n_samples < long.size


def test_constant_signals_use_the_floor_and_magnitude():
    t = np.linspace(0, 1, 11)
    zero = np.zeros_like(t)
    assert compare_signals(t, zero + 1e-12, t, zero).passed      # round-off on an all-zero signal
    assert not compare_signals(t, zero + 1e-6, t, zero).passed
    assert compare_signals(t, zero + 1e-6, t, zero, abs_margin=1e-5).passed
    five = zero + 5.0  # constant non-zero: margin relative to |value|
    assert compare_signals(t, five * 1.005, t, five).passed
    assert not compare_signals(t, five * 1.02, t, five).passed


def test_zero_margins_mean_exact_match(grid):
    y = np.sin(grid)
    opts = dict(rel_time_margin=0.0, value_margin=0.0, abs_margin=0.0)
    assert compare_signals(grid, y, grid, y, **opts).passed
    assert not compare_signals(grid, y + 1e-15, grid, y, **opts).passed


def test_bad_times_and_options_are_errors(grid):
    y = np.sin(grid)
    with pytest.raises(CosimError, match="goes backwards"):
        compare_signals(grid[::-1], y, grid, y)
    with pytest.raises(CosimError, match="times but"):
        compare_signals(grid, y[:-1], grid, y)
    with pytest.raises(CosimError, match="no samples"):
        compare_signals(grid, y, [], [])
    with pytest.raises(CosimError, match="value_margin"):
        compare_signals(grid, y, grid, y, value_margin=-0.1)


def test_window_extrema_match_brute_force():
    """The vectorised window min/max equals a direct evaluation on a random, uneven grid."""
    rng = np.random.default_rng(1)
    t_ref = np.sort(rng.uniform(0, 10, 400))
    t_ref[100] = t_ref[101]  # an event
    y_ref = rng.normal(size=t_ref.size)
    from cosim.compare import _window_envelope
    t = rng.uniform(-0.5, 10.5, 300)
    for dt in (0.0, 0.013, 0.4, 3.0):
        low, high = _window_envelope(t_ref, y_ref, t, dt)
        for i in range(t.size):
            a, b = t[i] - dt, t[i] + dt
            inside = y_ref[(t_ref >= a) & (t_ref <= b)]
            ends = np.interp([a, b], t_ref, y_ref)
            values = np.concatenate([inside, ends])
            assert low[i] == values.min() and high[i] == values.max()


# --- compare_results / assert_results_match -------------------------------------------------------


@pytest.fixture
def frames(grid):
    ref = pd.DataFrame({"time": grid, "plant.z": np.sin(grid), "plant.v": np.cos(grid),
                        "ctrl.u": step(grid, 2.0)})
    return ref, ref.copy()


def test_compare_results_frames_and_paths(tmp_path, frames):
    ref, res = frames
    report = compare_results(res, ref)
    assert isinstance(report, ComparisonReport) and report.passed
    assert [s.name for s in report] == ["plant.z", "plant.v", "ctrl.u"]
    ref_csv, res_csv = write(tmp_path / "ref.csv", ref), write(tmp_path / "res.csv", res)
    report = compare_results(res_csv, ref_csv)
    assert report.passed and report.result_name == res_csv


def test_time_as_index(frames):
    ref, res = frames
    assert compare_results(res.set_index("time"), ref).passed


def test_signal_globs_and_not_compared(frames):
    ref, res = frames
    res = res.assign(extra=1.0)
    report = compare_results(res, ref, signals=["plant.*"])
    assert [s.name for s in report] == ["plant.z", "plant.v"]
    assert set(report.not_compared) == {"ctrl.u", "extra"}


def test_missing_signal_is_a_clear_error(frames):
    ref, res = frames
    res = res.rename(columns={"plant.v": "plant.vel"})
    with pytest.raises(CosimError, match=r"lacks 1 reference signal.*'plant\.v'.*closest: 'plant\.vel'.*--map"):
        compare_results(res, ref)


def test_glob_matching_nothing_is_a_clear_error(frames):
    ref, res = frames
    with pytest.raises(CosimError, match=r"'plant\.zz'.*did you mean plant\.z"):
        compare_results(res, ref, signals=["plant.zz"])


def test_name_map_renames_in_both(frames):
    ref, res = frames
    res = res.rename(columns={"plant.z": "body.heave"})
    assert compare_results(res, ref, name_map={"body.heave": "plant.z"}).passed


def test_unknown_tube_option_is_rejected(frames):
    ref, res = frames
    with pytest.raises(TypeError):
        compare_results(res, ref, value_tolerance=0.1)


def test_assert_results_match_message(tmp_path, frames, grid):
    ref, res = frames
    assert_results_match(res, ref)
    res.loc[500, "plant.z"] += 1.0
    res["plant.v"] = np.where(grid > 8.0, np.nan, res["plant.v"])
    with pytest.raises(AssertionError) as info:
        assert_results_match(res, ref, plot_dir=tmp_path / "plots")
    text = str(info.value)
    lines = text.splitlines()
    assert "2 of 3 signals outside the tube" in lines[0]
    assert any(line.strip().startswith("plant.z:") and "t=5 s" in line for line in lines)
    assert any(line.strip().startswith("plant.v:") and "NaN" in line for line in lines)
    assert "ctrl.u" not in text.split("plots:")[0]
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == ["plant.v.png", "plant.z.png"]


def test_incomplete_sidecar_is_reported(tmp_path, frames):
    ref, res = frames
    res_csv = write(tmp_path / "result.csv", res)
    (tmp_path / "result.json").write_text('{"complete": false, "error": "plant: NaN at t=3"}')
    report = compare_results(res_csv, ref)
    assert report.passed
    assert any("incomplete" in w and "NaN at t=3" in w for w in report.warnings)


def test_report_json_and_table(frames):
    ref, res = frames
    res.loc[100, "ctrl.u"] = 3.0
    report = compare_results(res, ref)
    data = report.to_dict()
    assert data["passed"] is False and data["n_failed"] == 1
    failing = [s for s in data["signals"] if not s["passed"]]
    assert failing[0]["name"] == "ctrl.u" and failing[0]["worst_time"] == pytest.approx(1.0)
    table = report.format_table()
    assert "FAIL" in table and table.count("pass") == 2
    import json
    assert json.loads(report.to_json())["signals"][0]["name"] == "plant.z"


def test_big_inputs_are_fast(grid):
    import time
    t = np.linspace(0, 100, 200_001)
    y = np.sin(t) + step(t, 50)
    start = time.perf_counter()
    r = compare_signals(t, y, t, y, rel_time_margin=0.01)  # window of ~2000 samples
    assert r.passed and time.perf_counter() - start < 2.0


def test_tube_bounds_on_demand(grid):
    ref = np.sin(grid)
    res = ref.copy()
    res[200] += 0.3
    r = compare_signals(grid, res, grid, ref)
    lower, upper, outside = r.tube()
    assert lower.shape == upper.shape == grid.shape
    assert np.all(lower <= ref) and np.all(ref <= upper)
    assert np.flatnonzero(outside).tolist() == [200] and r.n_outside == 1


def test_plot_every_signal_on_request(tmp_path, frames):
    ref, res = frames
    report = compare_results(res, ref)
    paths = report.plot(tmp_path, failing_only=False)
    assert sorted(p.name for p in paths) == ["ctrl.u.png", "plant.v.png", "plant.z.png"]
    assert all(p.stat().st_size > 1000 for p in paths)
    assert report.plot(tmp_path / "none") == []  # nothing failing, nothing written


def test_structured_arrays_and_run_results(tmp_path, frames):
    ref, res = frames
    structured = res.to_records(index=False)
    assert structured.dtype.names[0] == "time"
    assert compare_results(structured, ref).passed

    class RunResult:  # what `System.run` returns: the CSV and its sidecar on disk
        csv_path = tmp_path / "result.csv"

    res.to_csv(RunResult.csv_path, index=False)
    (tmp_path / "result.json").write_text('{"complete": false}')
    report = compare_results(RunResult(), ref)
    assert report.passed and report.result_name == str(RunResult.csv_path)
    assert any("incomplete" in w for w in report.warnings)
    with pytest.raises(CosimError, match="expected a CSV path"):
        compare_results(42, ref)


def test_time_stamps_that_differ_in_the_last_bits_meet_even_without_margin():
    t_ref = np.array([0.0, 0.1, 0.2, 0.3, 0.3, 0.4])
    y_ref = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 1.0])
    t_res = np.array([0.0, 0.1, 0.1 * 2, 0.1 * 3, 0.1 * 3, 0.4 - 1e-15])  # 0.1*3 = 0.30000000000000004
    r = compare_signals(t_res, y_ref, t_ref, y_ref, rel_time_margin=0.0, value_margin=0.0, abs_margin=0.0)
    assert r.passed, r.describe()


def test_tube_bounds_anywhere_agree_with_the_samples(grid):
    ref = step(grid, 5.0)
    r = compare_signals(grid, step(grid, 5.01), grid, ref)
    lower, upper, _ = r.tube()
    lo_again, up_again = r.tube_bounds(r.time)
    assert np.array_equal(lower, lo_again) and np.array_equal(upper, up_again)
    fine = r.drawing_times()
    assert fine[0] == grid[0] and fine[-1] == grid[-1] and fine.size > grid.size
    assert np.all(np.diff(fine) > 0)


def test_signal_options_override_the_tube_per_signal(frames):
    ref, res = frames
    res["plant.v"] = res["plant.v"] * 1.03  # 3 % off: outside the default 1 % of the range
    assert not compare_results(res, ref).passed
    report = compare_results(res, ref, signal_options={"plant.v": {"value_margin": 0.05}})
    assert report.passed and report["plant.v"].value_margin > report["plant.z"].value_margin
    with pytest.raises(TypeError, match="unknown tube option"):
        compare_results(res, ref, signal_options={"plant.v": {"tolerance": 0.05}})
    report = compare_results(ref, ref, signal_options={"nothing.*": {"value_margin": 0.05}})
    assert any("matches no compared signal" in w for w in report.warnings)


def test_deliberate_reference_update(tmp_path, frames, monkeypatch):
    ref, res = frames
    target = tmp_path / "refs" / "run_ref.csv"
    with pytest.raises(CosimError, match="COSIM_UPDATE_REFERENCES=1"):
        assert_results_match(res, target)
    assert assert_results_match(res, target, update=True) is None
    assert assert_results_match(res, target).passed
    changed = res.assign(**{"plant.z": res["plant.z"] + 1.0})
    with pytest.raises(AssertionError):
        assert_results_match(changed, target)
    monkeypatch.setenv("COSIM_UPDATE_REFERENCES", "1")
    assert_results_match(changed, target)
    monkeypatch.delenv("COSIM_UPDATE_REFERENCES")
    assert assert_results_match(changed, target).passed
    from cosim.csvread import read_csv
    assert np.array_equal(read_csv(target)["plant.z"], changed["plant.z"])  # round-trip exact
