"""Plant FMU behaviour: rest, symmetry, mirroring, energy, bump stops, manoeuvres, numerics, errors."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from cosim.errors import SimulationError
from cosim.fmubuild.runner import FmuRunner
from fmus.cabin_plant import linear_model
from fmus.cabin_plant.harness import open_plant
from fmus.registry import cabin_plant

STATE_OUT = ["cabin_heave", "cabin_roll", "cabin_pitch", "chassis_heave", "chassis_roll", "chassis_pitch",
             "stroke_fl", "stroke_fr", "stroke_rl", "stroke_rr"]


def bump(t, t0=0.2, v=20 / 3.6, height=0.06, ramp=0.6, plateau=0.2):
    """Trapezoidal bump (docs/assumptions.md §3.5) under a wheel that reaches it at t0."""
    s = (t - t0) * v
    return np.interp(s, [0.0, ramp, ramp + plateau, 2 * ramp + plateau], [0.0, height, height, 0.0], left=0.0, right=0.0)


def road_inputs(left, right=None, delay=3.6 / (20 / 3.6), h=1e-3):
    right = left if right is None else right

    def f(k, t):
        te = t + h  # value at the end of the step (first-order hold inside the FMU)
        return dict(road_front_left=left(te), road_front_right=right(te),
                    road_rear_left=left(te - delay), road_rear_right=right(te - delay))
    return f


@pytest.mark.parametrize("configuration", [1, 2, 3])
def test_rest_no_drift_and_static_loads(configuration):
    with open_plant(configuration) as r:
        out = STATE_OUT + ["corner_force_fl", "corner_force_fr", "corner_force_rl", "corner_force_rr",
                           "actuator_force_fl", "actuator_force_rl"]
        res = r.simulate(60000, 1e-3, out)
        expected = linear_model.static_corner_loads(linear_model.default_parameters())
        assert expected[0] == pytest.approx(3494.81, abs=0.01) and expected[2] == pytest.approx(2881.69, abs=0.01)
        assert np.abs(res[:, 1:11]).max() < 1e-12  # no drift over 60 s: strokes, heave, angles
        np.testing.assert_allclose(res[-1, 11:15], expected, rtol=1e-12)
        if configuration == 3:  # springs unloaded at nominal height, actuators carry the weight
            np.testing.assert_allclose(res[-1, 15:17], expected[[0, 2]], rtol=1e-12)
        else:
            assert np.all(res[:, 15:17] == 0.0)


def test_active_cab_without_weight_command_sinks():
    with open_plant(3, hold_weight=False) as r:
        res = r.simulate(2000, 1e-3, ["stroke_fl", "bumpstop_force_fl"])
    assert res[-1, 1] < -0.04 and res[-1, 2] > 0  # onto the compression stops (58 mm static sag)


@pytest.mark.parametrize("configuration", [2, 3])
def test_symmetric_road_gives_no_roll(configuration):
    with open_plant(configuration) as r:
        res = r.simulate(2500, 1e-3, ["cabin_roll", "chassis_roll", "cabin_heave", "cabin_pitch"],
                         inputs=road_inputs(bump))
    assert np.abs(res[:, 1:3]).max() < 1e-15
    assert np.abs(res[:, 3]).max() > 1e-3  # it did move


def test_mirrored_inputs_give_mirrored_outputs():
    left = lambda t: bump(t, height=0.03)  # noqa: E731
    right = lambda t: 0.3 * bump(t, t0=0.25, height=0.03)  # noqa: E731
    names = ["cabin_roll", "chassis_roll", "stroke_fl", "stroke_fr", "driver_accel_y", "cabin_heave",
             "cabin_pitch", "actuator_force_rl", "actuator_force_rr", "cabin_accel_z"]
    runs = []
    for lf, rt, ay in ((left, right, 0.5), (right, left, -0.5)):
        with open_plant(3) as r:
            base = road_inputs(lf, rt)
            cmd = r.get("static_load_rear")[0]

            def inputs(k, t, base=base, ay=ay, cmd=cmd):
                d = base(k, t)
                d.update(manoeuvre_ay=ay if t > 0.5 else 0.0,
                         force_cmd_rl=cmd + (200.0 if ay > 0 else 0.0), force_cmd_rr=cmd + (0.0 if ay > 0 else 200.0))
                return d
            runs.append(r.simulate(2000, 1e-3, names, inputs=inputs))
    a, b = runs
    for i, n in enumerate(names, start=1):
        if n in ("cabin_roll", "chassis_roll", "driver_accel_y"):
            np.testing.assert_allclose(a[:, i], -b[:, i], atol=1e-12, err_msg=n)
        elif n in ("stroke_fl", "actuator_force_rl"):
            np.testing.assert_allclose(a[:, i], b[:, i + 1], atol=1e-9, err_msg=n)
        elif n in ("stroke_fr", "actuator_force_rr"):
            np.testing.assert_allclose(a[:, i], b[:, i - 1], atol=1e-9, err_msg=n)
    assert np.abs(a[:, 1]).max() > 1e-4


@pytest.mark.parametrize("configuration", [1, 2])
def test_energy_never_increases_without_actuators(configuration):
    with open_plant(configuration, initial_cabin_heave=0.02, initial_cabin_roll=0.02,
                    initial_cabin_pitch=-0.01) as r:
        res = r.simulate(5000, 1e-3, ["total_energy", "cabin_heave", "bumpstop_force_fl"])
    e = res[:, 1]
    assert e[0] > 10.0
    assert np.all(np.diff(e) <= 1e-9 * e[0])  # monotone non-increasing (round-off allowance)
    assert e[-1] < 0.05 * e[0]


def test_energy_with_bumpstop_contact_never_increases():
    with open_plant(2, initial_cabin_heave=-0.05) as r:
        res = r.simulate(3000, 1e-3, ["total_energy", "bumpstop_force_fl"])
    assert res[:, 2].max() > 100.0  # stop was hit
    assert np.all(np.diff(res[:, 1]) <= 1e-9 * res[0, 1])


def test_bumpstop_force_zero_inside_free_travel_growing_beyond():
    strokes, forces = [], []
    for z in np.linspace(-0.06, 0.06, 25):
        with open_plant(3, initial_cabin_heave=float(z)) as r:
            s, f = r.get("stroke_fl", "bumpstop_force_fl")
        strokes.append(s)
        forces.append(f)
    strokes, forces = np.array(strokes), np.array(forces)
    inside = np.abs(strokes) <= 0.04
    assert np.all(forces[inside] == 0.0)
    comp, ext = strokes < -0.04, strokes > 0.04
    assert np.all(forces[comp] > 0) and np.all(forces[ext] < 0)  # pushes back towards nominal
    fc = forces[comp][np.argsort(-strokes[comp])]
    assert np.all(np.diff(fc) > 0)  # grows with penetration
    # progressive: at 10 mm penetration k0*d + (k1-k0) d^2/(2 r) = 5000 + 18000 N
    with open_plant(3, initial_cabin_heave=-0.05) as r:
        assert r.get1("bumpstop_force_fl") == pytest.approx(5e5 * 0.01 + 4.5e6 * 0.01**2 / (2 * 0.0125))


def test_braking_pitches_cab_nose_down_and_air_cab_hits_stops():
    with open_plant(2) as r:
        res = r.simulate(3000, 1e-3, ["cabin_pitch", "chassis_pitch", "stroke_fl", "bumpstop_force_fl"],
                         inputs=lambda k, t: {"manoeuvre_ax": -5.0} if k == 0 else None)
    assert res[-1, 1] > res[-1, 2] > 0  # nose down, cab more than chassis
    assert res[:, 3].min() < -0.04 and res[:, 4].max() > 0


def test_cornering_rolls_chassis_and_cab_outwards():
    with open_plant(1) as r:
        res = r.simulate(4000, 1e-3, ["chassis_roll", "cabin_roll"],
                         inputs=lambda k, t: {"manoeuvre_ay": 2.0} if k == 0 else None)
    # a_y > 0 (turning left): body leans right-side down = left side up = roll > 0
    assert res[-1, 1] > 0 and res[-1, 2] > res[-1, 1]
    assert np.degrees(res[-1, 1]) == pytest.approx(1.4, abs=0.5)  # ~0.7 deg/(m/s2) (docs/assumptions.md §4.4)


def test_halving_substep_rk4_order():
    finals = []
    for h in (5e-4, 2.5e-4, 1.25e-4):
        with open_plant(3, h_internal=h) as r:
            res = r.simulate(800, 1e-3, ["cabin_accel_z", "cabin_heave", "bumpstop_force_fl"],
                             inputs=road_inputs(lambda t: bump(t, height=0.03)))
            assert np.abs(res[:, 3]).max() == 0.0  # no stop contact: smooth right-hand side
            finals.append(res[:, 1:3])
    e1 = np.abs(finals[0] - finals[1]).max(axis=0)
    e2 = np.abs(finals[1] - finals[2]).max(axis=0)
    ratio = e1 / e2
    assert np.all((ratio > 12) & (ratio < 20)), ratio  # 2^4 = 16 for a 4th-order method


def test_deterministic_bit_for_bit():
    runs = []
    for _ in range(2):
        with open_plant(3) as r:
            runs.append(r.simulate(1000, 1e-3, ["cabin_accel_z", "driver_accel_y"],
                                   inputs=road_inputs(bump, lambda t: 0.5 * bump(t))))
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_any_communication_step_and_multiples_bit_identical(version):
    """What the plant declares is what it does: any step is taken (canHandleVariableCommunicationStepSize;
    FMI 3 fixedInternalStepSize = h_internal). Multiples of 0.1 ms are whole RK4 substeps, so 1 ms and
    5 ms steps give the same bits at common instants; other steps end with a shorter substep and agree
    with them to RK4 accuracy (also under fmpy's own master)."""
    md = read_model_description(str(cabin_plant(version)))
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    if version == "3.0":
        assert float(md.coSimulation.fixedInternalStepSize) == 1e-4
    start = dict(initial_cabin_heave=0.02, initial_cabin_roll=0.01, manoeuvre_ax=-1.0)
    names = ["cabin_heave", "cabin_roll", "stroke_fl", "driver_accel_z"]
    runs = {}
    for h, n in ((1e-3, 300), (5e-3, 60), (2.5e-4 + 1e-5, 1000)):
        with open_plant(2, version, **start) as r:
            runs[h] = r.simulate(n, h, names)
    np.testing.assert_array_equal(runs[1e-3][::5], runs[5e-3])
    odd = runs[2.5e-4 + 1e-5]
    for i, name in enumerate(names, start=1):   # the odd run at its own instants vs the 1 ms run, interpolated
        ref = np.interp(odd[:, 0], runs[1e-3][:, 0], runs[1e-3][:, i])
        grid = np.isclose(odd[:, 0] % 1e-3, 0.0, atol=1e-12) | np.isclose(odd[:, 0] % 1e-3, 1e-3, atol=1e-12)
        scale = np.abs(runs[1e-3][:, i]).max()
        assert grid.sum() == 21 and np.abs(odd[grid, i] - ref[grid]).max() < 1e-9 * scale, name   # measured <= 7e-13
    assert odd[-1, 0] == pytest.approx(0.26)
    res = simulate_fmu(str(cabin_plant(version)), stop_time=0.26, step_size=2.6e-4, output_interval=2.6e-4,
                       start_values=dict(start, configuration=2), output=["cabin_heave"])
    np.testing.assert_allclose(res["cabin_heave"], odd[:, 1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
@pytest.mark.parametrize("name,value,when,needle", [
    ("cab_mass", -1.0, "set", "'cab_mass'"),
    ("cab_mass", 0.0, "init", "'cab_mass' must be > 0"),
    ("actuator_bandwidth", 0.0, "init", "'actuator_bandwidth' must be > 0"),
    ("bumpstop_progressive_range", 0.0, "init", "'bumpstop_progressive_range'"),
    ("configuration", 7, "set", "'configuration'"),
    ("road_front_left", float("nan"), "set", "'road_front_left' set to NaN"),
])
def test_bad_parameters_and_inputs_give_error_status(version, name, value, when, needle):
    with FmuRunner(cabin_plant(version)) as r:
        if when == "set":
            with pytest.raises(SimulationError):
                r.set(**{name: value})
        else:
            r.set(**{name: value})
            with pytest.raises(SimulationError):
                r.initialize()
        assert any(needle in m for m in r.errors()), r.errors()


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_nan_input_during_run_is_rejected(version):
    with open_plant(3, version) as r:
        r.simulate(5, 1e-3, ["cabin_heave"])
        with pytest.raises(SimulationError):
            r.set(force_cmd_rr=float("nan"))
        assert any("'force_cmd_rr'" in m for m in r.errors())
        r.simulate(5, 1e-3, ["cabin_heave"])  # the bad value was not applied; still usable


def test_acceleration_outputs_are_consistent_with_velocities():
    names = ["cabin_heave_velocity", "cabin_roll_rate", "cabin_pitch_rate", "cabin_accel_z", "cabin_roll_accel",
             "cabin_pitch_accel", "driver_accel_x", "driver_accel_y", "driver_accel_z", "chassis_accel_x",
             "chassis_accel_y", "cabin_heave", "cabin_roll", "cabin_pitch"]
    with open_plant(3) as r:
        base = road_inputs(bump, lambda t: 0.5 * bump(t, t0=0.3))

        def inputs(k, t):
            d = base(k, t)
            d.update(manoeuvre_ax=-2.0 if t >= 0.1 else 0.0, manoeuvre_ay=1.0 if t >= 0.15 else 0.0)
            return d
        res = r.simulate(1500, 1e-3, names, inputs=inputs)
        p = dict(zip(("x", "y", "z", "h"), r.get("driver_x", "driver_y", "driver_z", "cab_h"), strict=True))
    c = {n: res[:, i + 1] for i, n in enumerate(names)}
    t = res[:, 0]
    # accelerations = central differences of the velocities (away from the input switching instants)
    for v, a in (("cabin_heave_velocity", "cabin_accel_z"), ("cabin_roll_rate", "cabin_roll_accel"),
                 ("cabin_pitch_rate", "cabin_pitch_accel")):
        fd = (c[v][2:] - c[v][:-2]) / (t[2:] - t[:-2])
        mask = np.ones(len(fd), bool)
        mask[95:160] = False  # manoeuvre steps at 0.1 s and 0.15 s make the acceleration jump
        err = np.abs(fd - c[a][1:-1])[mask].max()
        assert err < 0.01 * np.abs(c[a]).max(), (a, err)
    # driver point: a_P = a_CG + alpha x r_P, CG held at S horizontally (Assumption 3)
    np.testing.assert_allclose(c["driver_accel_z"],
                               c["cabin_accel_z"] + c["cabin_roll_accel"] * p["y"] - c["cabin_pitch_accel"] * p["x"],
                               atol=1e-9)
    np.testing.assert_allclose(c["driver_accel_x"],
                               c["chassis_accel_x"] + (p["h"] + p["z"]) * c["cabin_pitch_accel"], atol=1e-9)
    np.testing.assert_allclose(c["driver_accel_y"],
                               c["chassis_accel_y"] - (p["h"] + p["z"]) * c["cabin_roll_accel"], atol=1e-9)
    assert c["chassis_accel_x"][-1] == pytest.approx(-2.0, abs=0.05)  # braking seen at the mounts
    assert c["chassis_accel_y"][-1] == pytest.approx(1.0, abs=0.05)


def test_driver_accel_gravity_projection():
    with open_plant(2, driver_accel_gravity=True, initial_cabin_roll=0.01, initial_cabin_pitch=0.02) as g, \
            open_plant(2, initial_cabin_roll=0.01, initial_cabin_pitch=0.02) as k:
        ax_g, ay_g, roll, pitch = g.get("driver_accel_x", "driver_accel_y", "cabin_roll", "cabin_pitch")
        ax_k, ay_k = k.get("driver_accel_x", "driver_accel_y")
    assert ax_g - ax_k == pytest.approx(-9.81 * pitch) and ay_g - ay_k == pytest.approx(9.81 * roll)
