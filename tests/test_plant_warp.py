"""The cab warp (torsion) degree of freedom of the plant (`cab_warp = true`): statics, symmetry, what
excites it, what the strokes see, energy, and the paper's no-warp allocation (docs/assumptions.md §5)."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.errors import SimulationError
from cosim.fmubuild.runner import FmuRunner
from controller import design
from fmus.cabin_plant import linear_model
from fmus.cabin_plant.harness import open_plant
from fmus.registry import cabin_plant

CORNERS = ("fl", "fr", "rl", "rr")
STROKES = [f"stroke_{c}" for c in CORNERS]
MOUNTS = [f"mount_heave_{c}" for c in CORNERS]


def _bump(t, t0=0.2, v=20 / 3.6, height=0.03):
    s = (t - t0) * v
    return np.interp(s, [0.0, 0.6, 0.8, 1.4], [0.0, height, height, 0.0], left=0.0, right=0.0)


def _one_wheel(k, t):
    """A bump under the front left wheel only: twists the frame, so the cab mount plane warps."""
    return dict(road_front_left=float(_bump(t + 1e-3)))


@pytest.mark.parametrize("configuration", [1, 2, 3])
def test_rest_no_drift_with_warp(configuration):
    with open_plant(configuration, cab_warp=True) as r:
        res = r.simulate(20000, 1e-3, ["cabin_warp", "cabin_heave", "cabin_roll", *STROKES,
                                       "corner_force_fl", "corner_force_rl"])
    assert np.abs(res[:, 1:8]).max() < 1e-12   # the static corner loads are warp-free (l_r : l_f split)
    expected = linear_model.static_corner_loads(linear_model.default_parameters())
    np.testing.assert_allclose(res[-1, 8:10], expected[[0, 2]], rtol=1e-12)


@pytest.mark.parametrize("configuration", [2, 3])
def test_strokes_include_the_warp_and_it_is_only_excited_with_the_option(configuration):
    p = linear_model.default_parameters()
    runs = {}
    for warp in (False, True):
        with open_plant(configuration, cab_warp=warp) as r:
            res = r.simulate(1500, 1e-3, ["cabin_warp", "cabin_warp_rate", *STROKES, *MOUNTS], inputs=_one_wheel)
        runs[warp] = res
    rigid, flex = runs[False], runs[True]
    assert np.all(rigid[:, 1:3] == 0.0)        # frozen with the default (rigid cab of Assumption 1)
    gamma = flex[:, 1]
    assert np.abs(gamma).max() > 1e-5          # the frame twist reaches the flexible cab
    # the corner heights (stroke + mount) projected on the warp pattern give the warp coordinate
    np.testing.assert_allclose(linear_model.warp_from_strokes(p, flex[:, 3:7], flex[:, 7:11]), gamma,
                               atol=1e-12 * max(1.0, np.abs(gamma).max()))
    # and with the rigid cab that projection is zero: the strokes carry only the mount warp
    np.testing.assert_allclose(linear_model.warp_from_strokes(p, rigid[:, 3:7], rigid[:, 7:11]), 0.0, atol=1e-12)
    # the rate is the derivative of the angle
    fd = np.gradient(gamma, 1e-3)
    assert np.abs(fd - flex[:, 2])[5:-5].max() < 0.02 * np.abs(flex[:, 2]).max()


def test_symmetric_and_mirrored_inputs():
    both = lambda k, t: dict(road_front_left=float(_bump(t + 1e-3)), road_front_right=float(_bump(t + 1e-3)))  # noqa: E731
    with open_plant(3, cab_warp=True) as r:
        sym = r.simulate(1500, 1e-3, ["cabin_warp", "cabin_roll"], inputs=both)
    assert np.abs(sym[:, 1:3]).max() < 1e-15
    mirrored = lambda k, t: dict(road_front_right=float(_bump(t + 1e-3)))  # noqa: E731
    with open_plant(3, cab_warp=True) as r:
        a = r.simulate(1500, 1e-3, ["cabin_warp", "cabin_roll", "stroke_fl", "stroke_fr"], inputs=_one_wheel)
    with open_plant(3, cab_warp=True) as r:
        b = r.simulate(1500, 1e-3, ["cabin_warp", "cabin_roll", "stroke_fl", "stroke_fr"], inputs=mirrored)
    np.testing.assert_allclose(a[:, 1:3], -b[:, 1:3], atol=1e-14)     # warp and roll change sign
    np.testing.assert_allclose(a[:, 3], b[:, 4], atol=1e-12)           # fl <-> fr
    assert np.abs(a[:, 1]).max() > 1e-5


@pytest.mark.parametrize("configuration", [1, 2])
def test_energy_never_increases_with_warp(configuration):
    with open_plant(configuration, cab_warp=True, initial_cabin_roll=0.02, initial_cabin_heave=0.01) as r:
        res = r.simulate(3000, 1e-3, ["total_energy", "cabin_warp"], inputs=_one_wheel)
    e = res[1500:, 1]                              # after the road input has passed: passive decay
    assert np.all(np.diff(e) <= 1e-9 * e[0])
    assert np.abs(res[:, 2]).max() > 1e-6


def test_the_paper_allocation_does_not_warp_the_cab():
    """Eq. 9 is the no-warp row: the actuator patterns of T~^-1's first three columns put no generalised
    force on the warp coordinate, its fourth column (the warp pattern itself) does."""
    p = dict(linear_model.default_parameters(), configuration=3, cab_warp=True)
    _, _, _, B = linear_model.matrices(p)
    t_inv = design.allocation_matrix(design.CabinParameters())
    warp_row = B[linear_model.WARP]
    np.testing.assert_allclose(warp_row @ t_inv[:, :3], 0.0, atol=1e-15)
    assert abs(warp_row @ t_inv[:, 3]) > 0.1


def test_missing_warp_inertia_is_an_error():
    with FmuRunner(cabin_plant("2.0"), logging_on=True) as r:
        r.set(cab_warp=True, cab_warp_inertia=0.0)
        with pytest.raises(SimulationError):
            r.initialize()
        assert any("'cab_warp_inertia'" in m for m in r.errors())


def test_driver_point_sees_the_twist():
    """a_P gets warp_accel * (x_P - x_c)(y_P - y_c)/L vertically and -(h + z_P) * warp_accel (x_P - x_c)/L
    laterally; checked against the rigid-body formula plus that term."""
    names = ["driver_accel_z", "driver_accel_y", "cabin_accel_z", "cabin_roll_accel", "cabin_pitch_accel",
             "chassis_accel_y", "cabin_warp_rate"]
    with open_plant(3, cab_warp=True) as r:
        res = r.simulate(800, 1e-3, names, inputs=_one_wheel)
        x, y, z, h, lf, lr = r.get("driver_x", "driver_y", "driver_z", "cab_h", "cab_lf", "cab_lr")
    c = {n: res[:, i + 1] for i, n in enumerate(names)}
    warp_acc = np.gradient(c["cabin_warp_rate"], 1e-3)
    xr = (x - 0.5 * (lf - lr)) / (lf + lr)
    rigid_z = c["cabin_accel_z"] + c["cabin_roll_accel"] * y - c["cabin_pitch_accel"] * x
    rigid_y = c["chassis_accel_y"] - (h + z) * c["cabin_roll_accel"]
    scale = np.abs(warp_acc).max()
    assert scale > 1e-2
    inner = slice(5, -5)
    assert np.abs(c["driver_accel_z"] - rigid_z - warp_acc * xr * y)[inner].max() < 0.02 * scale * abs(xr * y)
    assert np.abs(c["driver_accel_y"] - rigid_y + (h + z) * warp_acc * xr)[inner].max() < 0.02 * scale * (h + z) * xr
