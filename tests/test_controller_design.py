"""Design-module regression tests: every number here is a [derived] value of docs/assumptions.md §1.4 / §10."""

import numpy as np
import pytest

from controller import design as d
from controller.reference import ReferenceController, zero_inputs

P = d.CabinParameters()


def test_spring_coupling_matrix_matches_domain():
    expected = np.array([[4, 0, 0.4], [0, 1.2544, 0], [0.4, 0, 4.3664]])
    np.testing.assert_allclose(d.spring_coupling_matrix(P), expected, atol=1e-12)
    Gt = d.spring_compensation_matrix(P)
    np.testing.assert_allclose(np.diag(Gt), 0.0)
    np.testing.assert_allclose(Gt + np.diag(np.diag(d.spring_coupling_matrix(P))), expected, atol=1e-12)


def test_spring_coupling_matches_paper_eq7_closed_form_with_typo_fixed():
    l_f, l_r, b_l, b_r = 0.7, 1.3, 0.5, 0.62   # asymmetric, so every entry is exercised
    p = P.replace(l_f=l_f, l_r=l_r, b_l=b_l, b_r=b_r)
    c = b_l * l_r - b_l * l_f + b_r * l_f - b_r * l_r
    eq7 = np.array([[4, 2 * (b_l - b_r), 2 * (l_r - l_f)],
                    [2 * (b_l - b_r), 2 * (b_l**2 + b_r**2), c],
                    [2 * (l_r - l_f), c, 2 * (l_r**2 + l_f**2)]])
    np.testing.assert_allclose(d.spring_coupling_matrix(p), eq7, atol=1e-12)


def test_allocation_first_columns_are_pseudo_inverse():
    A = d.allocation_matrix(P)
    np.testing.assert_allclose(A[:, :3], np.linalg.pinv(d.modal_matrix(P)), atol=1e-12)
    assert np.linalg.det(d.augmented_allocation_matrix(P)) == pytest.approx(9.3184, abs=1e-9)
    expected = np.array([[0.27404, 0.44643, -0.24038, -0.25], [0.27404, -0.44643, -0.24038, 0.25],
                         [0.22596, 0.44643, 0.24038, 0.25], [0.22596, -0.44643, 0.24038, -0.25]])
    np.testing.assert_allclose(A, expected, atol=5e-6)
    # the allocation reproduces the modal input and never twists the cabin (eq. 9)
    u = np.array([1234.0, -567.0, 890.0])
    F = A[:, :3] @ u
    np.testing.assert_allclose(d.modal_matrix(P) @ F, u, atol=1e-9)
    assert abs(F[1] + F[2] - F[3] - F[0]) < 1e-9


def test_stroke_to_modal_inverts_corner_matrix():
    q = np.array([0.01, -0.02, 0.015])
    np.testing.assert_allclose(d.stroke_to_modal_matrix(P) @ (d.corner_matrix(P) @ q), q, atol=1e-15)
    # sign convention: a nose-down pitch shortens the front strokes; a positive roll extends the left
    s = d.corner_matrix(P) @ np.array([0.0, 0.0, 0.01])
    assert s[0] < 0 and s[1] < 0 and s[2] > 0 and s[3] > 0
    s = d.corner_matrix(P) @ np.array([0.0, 0.01, 0.0])
    assert s[0] > 0 and s[2] > 0 and s[1] < 0 and s[3] < 0


def test_static_actuator_forces_option_a():
    F = d.static_actuator_forces(P)
    np.testing.assert_allclose(F, [3495, 3495, 2882, 2882], atol=0.5)
    assert F.sum() == pytest.approx(P.m * P.g)


def test_modal_stiffness_and_frequencies():
    np.testing.assert_allclose(d.passive_modal_stiffness(P), [240000, 75264, 261984], atol=1e-6)
    np.testing.assert_allclose(d.active_stiffness(P), [0, 124736, -61984], atol=1e-6)
    np.testing.assert_allclose(d.natural_frequencies_hz(P), [2.16, 2.15, 2.15], atol=5e-3)
    np.testing.assert_allclose(d.skyhook_damping_ratios(P), [0.99, 1.35, 1.69], atol=5e-3)


def test_closed_loop_poles_heave():
    np.testing.assert_allclose(np.sort(d.closed_loop_poles(P, d_s=0.0)["heave"].real),
                               [-15.96, -10.0, -0.964], rtol=2e-3)
    np.testing.assert_allclose(np.sort(d.closed_loop_poles(P, d_s=4000.0)["heave"].real),
                               [-33.9, -4.24, -1.07], rtol=2e-3)


def test_closed_loop_time_constants_roll_pitch():
    for ds in (0.0, 4000.0):
        tau = d.slowest_time_constants(P, ds)
        assert tau["roll"] == pytest.approx(2.6, abs=0.06)
        assert 1.55 <= tau["pitch"] <= 1.75
        assert tau["heave"] < 1.1
        for poles in d.closed_loop_poles(P, ds).values():
            assert np.all(poles.real < 0)


def test_feedforward_cancels_inertial_moments():
    # braking (a_x < 0) gives the nose-down inertial moment M_y = -h m a_x > 0; -w~ must cancel it
    ax, ay = -5.0, 2.0
    inertial = np.array([0.0, P.h * P.m * ay, -P.h * P.m * ax])
    w = d.feedforward_disturbance(P, ax, ay)
    np.testing.assert_allclose((inertial - w)[1:], 0.0, atol=1e-9)
    assert -w[2] < 0    # the actuators push the nose up when braking


def test_reference_static_and_feedforward():
    ctl = ReferenceController(P, sample_time=1e-3)
    out = ctl.step(zero_inputs())
    np.testing.assert_allclose([out[f"force_cmd_{c}"] for c in d.CORNERS], d.static_actuator_forces(P),
                               atol=1e-9)
    u = zero_inputs()
    u["chassis_accel_x"] = -5.0
    for _ in range(500):
        out = ctl.step(u)
    assert out["uA_pitch"] == pytest.approx(-P.h * P.m * 5.0, rel=1e-6)
    # nose-up moment: the front actuators push harder, the rear ones less than static
    assert out["force_cmd_fl"] > 3496 and out["force_cmd_rl"] < 2881


def test_reference_lowpass_is_10hz():
    from controller.reference import lowpass_coefficients
    a, b = lowpass_coefficients(10.0, 1e-3)
    z = np.exp(1j * 2 * np.pi * 10.0 * 1e-3)
    H = b * (1 + 1 / z) / (1 - a / z)
    assert abs(H) == pytest.approx(1 / np.sqrt(2), rel=1e-12)   # pre-warped: exact -3 dB at 10 Hz
    assert a + 2 * b == pytest.approx(1.0)


def test_reference_anti_windup_freezes_integrator():
    ctl = ReferenceController(P.replace(force_limit=5000.0), sample_time=1e-3)
    u = zero_inputs()
    u["stroke_fl"] = u["stroke_fr"] = u["stroke_rl"] = u["stroke_rr"] = -0.05   # cabin 5 cm low
    for _ in range(2000):
        out = ctl.step(u)
    assert max(abs(out[f"force_cmd_{c}"]) for c in d.CORNERS) <= 5000.0 + 1e-9
    xi_frozen = ctl.xi.copy()
    ctl.step(u)
    np.testing.assert_allclose(ctl.xi, xi_frozen)   # saturated: heave integrator no longer winds up
    # without a limit it keeps integrating
    free = ReferenceController(P.replace(force_limit=0.0), sample_time=1e-3)
    for _ in range(2000):
        free.step(u)
    assert free.xi[0] < xi_frozen[0] - 0.05


def test_pendulum_term():
    assert d.pendulum_stiffness(P)[1] == pytest.approx(12370.4, abs=1.0)   # m g h ~ 12.4 kN m/rad
    with_pend = d.closed_loop_poles(P, 4000.0, include_pendulum=True)
    np.testing.assert_allclose(with_pend["heave"], d.closed_loop_poles(P, 4000.0)["heave"])
    for mode in ("roll", "pitch"):
        assert np.all(with_pend[mode].real < 0)
