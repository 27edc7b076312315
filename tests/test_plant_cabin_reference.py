"""An independent scipy solve_ivp implementation of the cabin part (paper eq. 3/4), driven by the
chassis motion the FMU recorded at the four mounts, matches the FMU's cabin outputs in a tube."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from cosim.compare import compare_signals
from fmus.cabin_plant import linear_model
from fmus.cabin_plant.harness import open_plant

H = 1e-3
N = 3000
CORNERS = ("fl", "fr", "rl", "rr")


def bump(t, t0=0.2, v=20 / 3.6):
    s = (t - t0) * v
    return np.interp(s, [0.0, 0.6, 0.8, 1.4], [0.0, 0.06, 0.06, 0.0], left=0.0, right=0.0)


def scenario(k, t, base_cmd):
    te = t + H
    d = dict(road_front_left=bump(te), road_front_right=0.5 * bump(te - 0.05),
             road_rear_left=bump(te - 0.648), road_rear_right=0.5 * bump(te - 0.698),
             manoeuvre_ax=-3.0 if t >= 1.5 else 0.0, manoeuvre_ay=1.5 if t >= 2.0 else 0.0)
    if base_cmd is not None:
        f, b = base_cmd
        d.update(force_cmd_fl=f + (800.0 if t >= 1.0 else 0.0), force_cmd_fr=f,
                 force_cmd_rl=b, force_cmd_rr=b - (500.0 if t >= 1.2 else 0.0))
    return d


def cabin_rhs_factory(p, mount, mount_rate, inputs_at):
    """Cabin-only model: corner forces from stroke = cabin corner - recorded mount motion."""
    cs, ds, kstab, active = linear_model.corner_rates(p)
    m, Jx, Jy, h = p["cab_mass"], p["cab_Jx"], p["cab_Jy"], p["cab_h"]
    lf, lr, bl, br, g = p["cab_lf"], p["cab_lr"], p["cab_bl"], p["cab_br"], p["gravity"]
    xc = np.array([lf, lf, -lr, -lr])
    yc = np.array([bl, -br, bl, -br])
    pre = np.zeros(4) if active else linear_model.static_corner_loads(p)
    tau = 1.0 / (2 * np.pi * p["actuator_bandwidth"])
    free, k0, k1, rng = (p["bumpstop_free_travel"], p["bumpstop_rate_initial"], p["bumpstop_rate_final"],
                         p["bumpstop_progressive_range"])

    def stop(s):
        d = np.abs(s) - free
        f = np.where(d <= 0, 0.0, np.where(d <= rng, k0 * d + 0.5 * (k1 - k0) * d**2 / rng,
                                            k0 * rng + 0.5 * (k1 - k0) * rng + k1 * (d - rng)))
        return -np.sign(s) * f

    def rhs(t, y):
        z, ph, th, zd, phd, thd = y[:6]
        fa = y[6:]
        u, ud = mount(t), mount_rate(t)
        s = z + yc * ph - xc * th - u
        sd = zd + yc * phd - xc * thd - ud
        F = pre - cs * s - ds * sd + stop(s) + fa
        if kstab:
            rho = (s[0] - s[1]) / (bl + br)
            F = F + np.array([-1, 1, 0, 0]) * kstab * rho / (bl + br)
        inp = inputs_at(t)
        ax, ay = inp["manoeuvre_ax"], inp["manoeuvre_ay"]
        T = np.vstack([np.ones(4), h * ph + yc, h * th - xc])
        Fyf, Fyr, Fx = m * ay * lr / (lf + lr), m * ay * lf / (lf + lr), m * ax
        w = np.array([-m * g, lf * th * Fyf - lr * th * Fyr + h * (Fyf + Fyr),
                      lf * ph * Fyf - lr * ph * Fyr - (lf * th + h) * Fx])
        acc = (T @ F + w) / np.array([m, Jx, Jy])
        if active:
            cmd = np.array([inp.get(f"force_cmd_{c}", 0.0) for c in CORNERS])
            cmd = np.clip(cmd, -p["actuator_force_limit"], p["actuator_force_limit"])
        else:
            cmd = np.zeros(4)
        return np.concatenate([[zd, phd, thd], acc, (cmd - fa) / tau])
    return rhs, active, stop


@pytest.mark.parametrize("configuration", [2, 3])
def test_cabin_matches_independent_solve_ivp(configuration):
    names = ["cabin_heave", "cabin_roll", "cabin_pitch", "cabin_accel_z", "stroke_fl", "bumpstop_force_fl",
             *[f"mount_heave_{c}" for c in CORNERS], *[f"mount_heave_rate_{c}" for c in CORNERS],
             "actuator_force_fl"]
    with open_plant(configuration) as r:
        base = r.get("static_load_front", "static_load_rear") if configuration == 3 else None
        res = r.simulate(N, H, names, inputs=lambda k, t: scenario(k, t, base))
    t = res[:, 0]
    col = {n: res[:, i + 1] for i, n in enumerate(names)}
    # recorded chassis motion at the mounts, interpolated for the independent model
    mount_s = [CubicSpline(t, col[f"mount_heave_{c}"]) for c in CORNERS]
    rate_s = [CubicSpline(t, col[f"mount_heave_rate_{c}"]) for c in CORNERS]
    p = dict(linear_model.default_parameters(), configuration=configuration)

    segment_inputs = {}

    def inputs_at(tt):  # the manoeuvre/force inputs are constant between their switching times
        return segment_inputs["now"]

    rhs, active, stop = cabin_rhs_factory(p, lambda tt: np.array([s(tt) for s in mount_s]),
                                          lambda tt: np.array([s(tt) for s in rate_s]), inputs_at)
    y = np.zeros(10)
    if active:
        y[6:] = [base[0], base[0], base[1], base[1]]
    # integrate segment by segment so the input switches sit on segment boundaries
    edges = [0.0, 1.0, 1.2, 1.5, 2.0, N * H]
    Y = np.empty((N + 1, 10))
    Y[0] = y
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        ka, kb = round(a / H), round(b / H)
        segment_inputs["now"] = scenario(ka, ka * H, base)
        sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t[ka:kb + 1],
                        max_step=2e-3)
        Y[ka:kb + 1] = sol.y.T
        y = sol.y[:, -1]
    ref = {"cabin_heave": Y[:, 0], "cabin_roll": Y[:, 1], "cabin_pitch": Y[:, 2],
           "stroke_fl": Y[:, 0] + p["cab_bl"] * Y[:, 1] - p["cab_lf"] * Y[:, 2] - col["mount_heave_fl"],
           "actuator_force_fl": Y[:, 6]}
    assert np.abs(col["cabin_roll"]).max() > 1e-3 and np.abs(col["cabin_pitch"]).max() > 1e-3
    for name, yref in ref.items():
        verdict = compare_signals(t, col[name], t, yref, name=name, value_margin=0.01, abs_margin=1e-9)
        assert verdict.passed, verdict
        np.testing.assert_allclose(col[name], yref, atol=2e-3 * (np.ptp(yref) + 1e-12), err_msg=name)
