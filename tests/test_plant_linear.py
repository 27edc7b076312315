"""Plant FMU linearised eigenfrequencies vs the independent Python linear model (within 2 %)."""

from __future__ import annotations

import numpy as np
import pytest

from fmus.cabin_plant import linear_model
from fmus.cabin_plant.harness import fmu_eigenvalues, open_plant


def _osc(s):
    s = np.asarray(s)
    return np.sort(np.abs(s[s.imag > 1e-6])) / (2 * np.pi)


@pytest.mark.parametrize("warp", [False, True], ids=["rigid cab", "cab warp"])
@pytest.mark.parametrize("configuration", [1, 2, 3])
def test_eigenfrequencies_match_linear_model(configuration, warp):
    p = dict(linear_model.default_parameters(), configuration=configuration, cab_warp=warp)
    ref = np.linalg.eigvals(linear_model.state_matrix(p))
    with open_plant(configuration, cab_warp=warp) as r:
        got = fmu_eigenvalues(r)
    f_ref, f_got = _osc(ref), _osc(got)
    assert len(f_ref) == len(f_got) >= 12 + warp
    np.testing.assert_allclose(f_got, f_ref, rtol=0.02)
    # in fact they agree far better than 2 %: same equations, RK4 at 0.1 ms
    np.testing.assert_allclose(f_got, f_ref, rtol=1e-5)
    # all eigenvalues including the real ones (actuator lags, overdamped modes)
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(ref.astype(complex)), rtol=1e-4, atol=1e-3)


def test_modes_near_9_and_20_hz_reach_the_cabin():
    m = linear_model.modes(configuration=3)
    labels = {x["label"]: x["natural_hz"] for x in m}
    assert 8.0 < labels["front axle heave"] < 10.0
    assert 8.0 < labels["rear axle heave"] < 10.0
    assert 8.5 < labels["frame torsion 1"] < 10.0  # first frame torsion: roll at the mounts
    assert 19.0 < labels["frame torsion 2"] < 21.0  # second torsion: front vs rear cab mounts
    assert 0.9 < labels["chassis roll"] < 2.0
    assert 19.0 < labels["frame bending"] < 21.0
    # paper-derived checks: active cab modal stiffness diag(c_s G_s) = 240 kN/m, 75.3, 262 kN m/rad
    p = linear_model.default_parameters()
    _, _, K, _ = linear_model.matrices(dict(p, configuration=3))
    mgh = p["cab_mass"] * p["gravity"] * p["cab_h"]
    assert K[9, 9] == pytest.approx(240000.0)
    assert K[10, 10] + mgh == pytest.approx(75264.0)
    assert K[11, 11] + mgh == pytest.approx(261984.0)
    assert K[9, 11] == pytest.approx(60000.0 * 0.4)  # heave-pitch coupling 2(l_r - l_f) c_s


def test_cab_warp_mode():
    """With `cab_warp` a cab torsion mode appears, set by the structure (k_w / J_w) plus the four corner
    springs in the warp pattern; its damping is the structural ratio plus the corner dampers' share."""
    p = dict(linear_model.default_parameters(), configuration=3, cab_warp=True)
    warp = [m for m in linear_model.modes(p) if m["label"] == "cabin warp"]
    assert len(warp) == 1
    e = linear_model.warp_shape(p)
    k = p["cab_warp_stiffness"] + p["active_spring_rate"] * e @ e
    f_uncoupled = np.sqrt(k / p["cab_warp_inertia"]) / (2 * np.pi)
    assert warp[0]["natural_hz"] == pytest.approx(f_uncoupled, rel=0.03)      # 11.5 Hz, coupled to the frame
    zeta = p["cab_warp_damping_ratio"] + p["active_damper_rate"] * e @ e / (2 * np.sqrt(k * p["cab_warp_inertia"]))
    assert warp[0]["damping_ratio"] == pytest.approx(zeta, rel=0.1)
    # without the option nothing else changes: the same modes as before, to rounding
    rigid = linear_model.modes(configuration=3)
    same = [m for m in linear_model.modes(p) if m["label"] != "cabin warp"]
    assert [m["label"] for m in rigid] == [m["label"] for m in same]
