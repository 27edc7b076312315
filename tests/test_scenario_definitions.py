"""Scenario definitions and the system-file generator: inputs exact, files current, TOML valid."""

from __future__ import annotations

import math

import numpy as np
import pytest

import cosim
from scenarios import definitions as d
from scenarios import systems
from scenarios.road import read_road_csv


def test_every_scenario_is_consistent():
    for s in d.SCENARIOS.values():
        assert s.configurations, s.name
        for c in s.configurations:
            assert c in d.CONFIGURATIONS
        assert 0.0 <= s.window[0] < s.window[1] <= s.duration + 1e-9, s.name
        assert round(s.duration / d.STEP) * d.STEP == pytest.approx(s.duration, abs=1e-9)
        if s.test_stop_time is not None:
            assert s.window[0] < s.test_stop_time <= s.duration


def test_paper_configurations():
    steel, air = d.CONFIGURATIONS["steel"], d.CONFIGURATIONS["air"]
    a0, a4 = d.CONFIGURATIONS["active_ds0"], d.CONFIGURATIONS["active_ds4000"]
    assert not steel.controlled and not air.controlled
    assert a0.controlled and a4.controlled
    assert a0.plant_parameters[d.PLANT_ACTIVE_DAMPING_PARAMETER] == 0.0
    assert a4.plant_parameters[d.PLANT_ACTIVE_DAMPING_PARAMETER] == 4000.0
    # the controller's d_s describes the plant it drives; 1 ms sampling = communication step
    assert a4.controller_parameters == {"sample_time": 1e-3, "d_s": 4000.0}


def test_cases_filter_and_unknown_names():
    assert [(s.name, c.name) for s, c in d.cases(["bump_20kmh"], ["air", "active_ds4000"])] == [
        ("bump_20kmh", "air"), ("bump_20kmh", "active_ds4000")]
    with pytest.raises(KeyError, match="did you mean 'bump_20kmh'"):
        d.get_scenario("bump_20kmhh")
    with pytest.raises(KeyError, match="did you mean"):
        d.cases(["bump_20kmh"], ["actve_ds4000"])


def test_sparse_indices_keep_knots_of_piecewise_linear_signals():
    t = np.arange(1001) * 1e-3
    y = np.interp(t, [0.0, 0.2, 0.5, 0.503, 1.0], [0.0, 0.0, 1.0, 0.0, 0.0])
    idx = systems.sparse_indices(t, [y], None)
    assert list(np.round(t[idx], 9)) == [0.0, 0.2, 0.5, 0.503, 1.0]
    assert np.max(np.abs(np.interp(t, t[idx], y[idx]) - y)) < 1e-15


@pytest.mark.parametrize("name", ["bump_20kmh", "bump_30kmh", "braking_85kmh"])
def test_knot_tables_reproduce_the_generator_exactly(name, tmp_path):
    s = d.SCENARIOS[name]
    inputs = s.inputs()
    (path,) = systems.write_inputs(s, tmp_path, inputs)
    table = read_road_csv(path)
    assert table["time"].size < 20          # a handful of knots, not 12 000 samples
    for col, y in inputs.plant.items():
        again = np.interp(inputs.time, table["time"], table[col])
        assert np.max(np.abs(again - y)) < 1e-12, col


def test_bump_table_geometry():
    table = read_road_csv(systems.SYSTEMS_DIR / "bump_20kmh_inputs.csv")
    v = 20 / 3.6
    t = table["time"]
    z = table["road_front_left"]
    assert z.max() == pytest.approx(0.06)
    up = t[np.flatnonzero(z > 0.0599)[0]] - 5.0
    assert up == pytest.approx(0.6 / v, abs=1e-3)         # ramp 0.6 m -> 0.108 s
    rear = t[np.flatnonzero(table["road_rear_left"] > 0)[0] - 1]
    assert rear - 5.0 == pytest.approx(3.6 / v, abs=1e-3)  # wheelbase delay 0.648 s
    np.testing.assert_array_equal(table["road_front_left"], table["road_front_right"])


def test_smooth_tables_within_their_tolerance(tmp_path):
    for name in ("dlc_sine_85kmh", "dlc_iso3888_32kmh"):
        s = d.SCENARIOS[name]
        inputs = s.inputs()
        (path,) = systems.write_inputs(s, tmp_path, inputs)
        table = read_road_csv(path)
        again = np.interp(inputs.time, table["time"], table["manoeuvre_ay"])
        assert np.max(np.abs(again - inputs.plant["manoeuvre_ay"])) <= s.input_tolerance
        assert np.max(np.abs(inputs.plant["manoeuvre_ay"])) <= 3.0    # 2 m/s^2 out, 2.9 back (ISO)


def test_asphalt_table_keeps_the_road_spectrum():
    table = read_road_csv(systems.SYSTEMS_DIR / "asphalt_85kmh_inputs.csv")
    assert np.diff(table["time"]).max() == pytest.approx(2e-3)
    rms = float(np.std(table["road_front_left"]))
    assert 1.5e-3 < rms < 8e-3    # class A, band-limited: a few mm (docs/assumptions.md §3.1: 3.8 mm)
    # the rear track is the front track delayed by wheelbase / v
    v = 85 / 3.6
    lag = int(round(3.6 / v / 2e-3))
    a, b = table["road_front_left"][:-lag], table["road_rear_left"][lag:]
    assert np.corrcoef(a, b)[0, 1] > 0.99


def _same(fresh, committed) -> bool:
    if fresh.read_bytes() == committed.read_bytes():
        return True
    if fresh.suffix != ".csv":
        return False
    # a last-digit difference of the FFT road on another numpy build is not a stale file
    a, b = read_road_csv(fresh), read_road_csv(committed)
    return a.keys() == b.keys() and all(np.allclose(a[k], b[k], rtol=1e-6, atol=1e-12) for k in a)


def test_committed_system_files_are_current(tmp_path):
    fresh = systems.write_systems(tmp_path)
    stale = [p.name for p in fresh if not _same(p, systems.SYSTEMS_DIR / p.name)]
    assert not stale, f"regenerate with `python -m scenarios.systems`: {stale}"
    committed = {p.name for p in systems.SYSTEMS_DIR.iterdir()}
    assert {p.name for p in fresh} == committed


def test_system_toml_structure():
    s, c = d.SCENARIOS["io_small"], d.CONFIGURATIONS["active_ds4000"]
    spec = cosim.load_system(systems.system_path(s.name, c.name)).spec
    assert spec.experiment.step == 1e-3 and spec.experiment.stop == 25.0
    assert spec.experiment.order == ("controller", "plant")
    targets = {conn.target for conn in spec.connections}
    assert {f"plant.force_cmd_{k}" for k in ("fl", "fr", "rl", "rr")} <= targets
    assert "controller.cabin_roll_rate" in targets
    (table,) = spec.inputs
    assert table.interpolation == "hold"
    assert set(table.mapping.values()) == {"controller.test_force_heave", "controller.test_moment_roll",
                                           "controller.test_moment_pitch"}
    passive = cosim.load_system(systems.system_path("bump_20kmh", "air")).spec
    assert list(passive.components) == ["plant"] and not passive.connections
    assert passive.components["plant"].parameters == {d.PLANT_CONFIGURATION_PARAMETER: d.PLANT_AIR}


def test_every_system_file_validates_against_the_fmus():
    for s, c in d.cases():
        resolved = cosim.load_system(systems.system_path(s.name, c.name)).validate()
        assert resolved.order == (("controller", "plant") if c.controlled else ("plant",))


def test_check_command_reports_stale_files(tmp_path, capsys):
    assert systems.main(["--out", str(tmp_path), "bump_20kmh"]) == 0
    assert systems.main(["--check", "--out", str(tmp_path), "bump_20kmh"]) == 0
    (tmp_path / "bump_20kmh_air.toml").write_text("# edited\n")
    assert systems.main(["--check", "--out", str(tmp_path), "bump_20kmh"]) == 1
    assert "bump_20kmh_air.toml" in capsys.readouterr().err


def test_io_test_inputs_are_held_steps():
    inputs = d.SCENARIOS["io_large"].inputs()
    assert list(inputs.controller_times) == [0.0, 10.0, 15.0, 20.0]
    assert list(inputs.controller["test_force_heave"]) == [0.0, 5000.0, 5000.0, 5000.0]
    assert list(inputs.controller["test_moment_pitch"]) == [0.0, 0.0, 0.0, 5000.0]
    assert not math.isnan(d.SCENARIOS["braking_85kmh"].events["standstill"])
    assert d.SCENARIOS["braking_85kmh"].events["standstill"] == pytest.approx(9.723, abs=2e-3)
