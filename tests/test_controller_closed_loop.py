"""Closed loop: controller FMU + plant FMU (builtin:cabin_plant, active configuration) in the cosim master.

Each test prints the figures it measures (run ``pytest -s tests/test_controller_closed_loop.py``).
Standstill unless a road is given; the chassis is free (it reacts to the actuator forces).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import scipy.signal as sg

import cosim
from controller import design

CORNERS = design.CORNERS
SENSORS = ([f"stroke_{c}" for c in CORNERS] + [f"stroke_rate_{c}" for c in CORNERS]
           + ["cabin_heave_velocity", "cabin_roll_rate", "cabin_pitch_rate", "chassis_accel_x", "chassis_accel_y"])
H = 1e-3
P = design.CabinParameters()


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(float(v)) if isinstance(v, float) else repr(v)


def system_text(*, stop, fmi_version="2.0", plant=None, ctl=None, inputs_file=None, input_map=None,
                interpolation="hold", outputs=("plant.*", "ctl.*"), algorithm="gauss-seidel",
                accel_x_scale=1.0):
    """A plant + controller system file; sensors and force commands are connected name to name."""
    lines = ["[experiment]", "start = 0.0", f"stop = {stop!r}", f"step = {H!r}", f'algorithm = "{algorithm}"',
             'order = ["ctl", "plant"]', ""]
    for name, builtin, params in (("plant", "cabin_plant", plant or {}), ("ctl", "cabin_controller", ctl or {})):
        lines += [f"[components.{name}]", f'fmu = "builtin:{builtin}"', f'fmi_version = "{fmi_version}"']
        if params:
            lines.append(f"[components.{name}.parameters]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in params.items()]
        lines.append("")
    for n in SENSORS:
        lines += ["[[connections]]", f'from = "plant.{n}"', f'to = "ctl.{n}"']
        if n == "chassis_accel_x" and accel_x_scale != 1.0:
            lines.append(f"scale = {accel_x_scale!r}")
        lines.append("")
    for c in CORNERS:
        lines += ["[[connections]]", f'from = "ctl.force_cmd_{c}"', f'to = "plant.force_cmd_{c}"', ""]
    if inputs_file:
        lines += ["[[inputs]]", f'file = "{inputs_file}"', f'interpolation = "{interpolation}"', "[inputs.map]"]
        lines += [f'{col} = "{target}"' for col, target in input_map.items()]
        lines.append("")
    lines += ["[outputs]", "variables = [" + ", ".join(f'"{o}"' for o in outputs) + "]", ""]
    return "\n".join(lines)


def run(tmp_path, name, *, stop, signals=None, interpolation="hold", **kw):
    """Run the closed loop; ``signals`` maps 'component.input' -> (times, values). Returns the DataFrame."""
    d = tmp_path / name
    d.mkdir()
    input_map = None
    if signals:
        times = np.unique(np.concatenate([np.asarray(t, float) for t, _ in signals.values()]))
        cols = {"time": times}
        input_map = {}
        for i, (target, (t, v)) in enumerate(signals.items()):
            col = f"u{i}"
            if interpolation == "hold":   # piecewise constant: value at the last breakpoint <= time
                idx = np.searchsorted(np.asarray(t, float), times, side="right") - 1
                cols[col] = np.asarray(v, float)[np.clip(idx, 0, None)]
            else:
                cols[col] = np.interp(times, t, v)
            input_map[col] = target
        pd.DataFrame(cols).to_csv(d / "inputs.csv", index=False, float_format="%.17g")
    (d / "system.toml").write_text(system_text(stop=stop, inputs_file="inputs.csv" if signals else None,
                                               input_map=input_map, interpolation=interpolation, **kw))
    res = cosim.load_system(d / "system.toml").run(out=d / "out")
    assert res.complete
    return res.df


def step_signal(t_step, value, stop):
    """0 before t_step, ``value`` from the first grid point after it (t_step is placed between samples)."""
    return [0.0, t_step, stop + 1.0], [0.0, value, value]


def modal_relative(df):
    """q = pinv(R) strokes: relative heave, roll, pitch of the cabin w.r.t. the chassis."""
    s = df[[f"plant.stroke_{c}" for c in CORNERS]].to_numpy()
    return s @ design.stroke_to_modal_matrix(P).T


def window(df, t0, t1):
    return df[(df.index >= t0) & (df.index <= t1)]


# --------------------------------------------------------------------------------------------- attitude

def test_braking_no_steady_relative_pitch_and_feedforward_sign(tmp_path):
    stop = 10.0
    sig = {"plant.manoeuvre_ax": step_signal(0.5005, -5.0, stop)}
    out = ["plant.cabin_pitch", "plant.chassis_pitch", "plant.stroke_*", "ctl.uA_pitch"]
    runs = {"feed-forward on": {}, "feed-forward off": {"ctl": {"feedforward_on": False}},
            "paper sign (eq. 15 as printed)": {"accel_x_scale": -1.0}}
    stats = {}
    for label, kw in runs.items():
        df = run(tmp_path, label.split()[0] + str(len(stats)), stop=stop, signals=sig, outputs=out, **kw)
        rel = (df["plant.cabin_pitch"] - df["plant.chassis_pitch"]).to_numpy()
        q_pitch = modal_relative(df)[:, 2]
        np.testing.assert_allclose(q_pitch, rel, atol=2e-4)   # strokes and angles tell the same story
        t = df.index.to_numpy()
        steady = float(np.mean(np.abs(rel[t >= 9.0])))
        peak = float(np.max(np.abs(rel)))
        rms = float(np.sqrt(np.mean(rel[(t >= 0.5) & (t <= 5.0)] ** 2)))
        stats[label] = (steady, peak, rms, float(df["plant.chassis_pitch"].iloc[-1]))
        print(f"braking -5 m/s2, {label:32s}: relative pitch steady (9-10 s) {steady:.2e} rad, "
              f"peak {peak:.4f} rad, rms(0.5-5 s) {rms:.4f} rad; chassis pitch {stats[label][3]:.4f} rad")
    on, off, wrong = stats["feed-forward on"], stats["feed-forward off"], stats["paper sign (eq. 15 as printed)"]
    assert on[0] < 1e-4 and on[0] < 0.01 * on[1]           # no steady relative pitch
    assert on[3] > 0.01                                   # the chassis did pitch nose-down
    assert on[2] < 0.5 * off[2] < wrong[2]                # correct sign cancels, the printed sign doubles


def test_lateral_acceleration_no_steady_relative_roll(tmp_path):
    stop = 12.0
    sig = {"plant.manoeuvre_ay": step_signal(0.5005, 2.0, stop)}
    out = ["plant.cabin_roll", "plant.chassis_roll", "plant.stroke_*"]
    stats = {}
    for label, kw in {"feed-forward on": {}, "feed-forward off": {"ctl": {"feedforward_on": False}}}.items():
        df = run(tmp_path, label.split()[1], stop=stop, signals=sig, outputs=out, **kw)
        rel = (df["plant.cabin_roll"] - df["plant.chassis_roll"]).to_numpy()
        t = df.index.to_numpy()
        steady = float(np.mean(np.abs(rel[t >= stop - 1.0])))
        peak = float(np.max(np.abs(rel)))
        rms = float(np.sqrt(np.mean(rel[(t >= 0.5) & (t <= 6.0)] ** 2)))
        stats[label] = (steady, peak, rms, float(df["plant.chassis_roll"].iloc[-1]))
        print(f"lateral +2 m/s2, {label}: relative roll steady {steady:.2e} rad, peak {peak:.5f} rad, "
              f"rms(0.5-6 s) {rms:.5f} rad; chassis roll {stats[label][3]:.4f} rad")
    on, off = stats["feed-forward on"], stats["feed-forward off"]
    assert on[0] < 1e-4 and on[0] < 0.05 * off[1]
    assert abs(on[3]) > 0.005                              # the chassis did roll
    assert on[2] < 0.5 * off[2]


# --------------------------------------------------------------------------------------------- levelling

@pytest.mark.parametrize("load", [2000.0, -3000.0])
def test_cabin_levels_within_5s_after_static_load_change(tmp_path, load):
    """A constant external heave force (e.g. a payload change) is levelled out by the integral action."""
    stop = 8.0
    t_step = 0.5005
    df = run(tmp_path, f"level{int(load)}", stop=stop, signals={"ctl.test_force_heave": step_signal(t_step, load, stop)},
             outputs=["plant.stroke_*", "plant.cabin_heave", "ctl.uC_heave"])
    q = modal_relative(df)
    t = df.index.to_numpy()
    z = q[:, 0]
    peak = float(np.max(np.abs(z)))
    tol = max(0.05 * peak, 2e-4)
    outside = np.nonzero(np.abs(z) > tol)[0]
    t_level = float(t[outside[-1]] - t_step) if len(outside) else 0.0
    # the static deflection without integral action would be load / c_z
    print(f"load step {load:+.0f} N: peak heave {peak * 1e3:.2f} mm (load/c_z = {abs(load) / P.c_z * 1e3:.2f} mm), "
          f"levelled to within {tol * 1e3:.2f} mm after {t_level:.2f} s; final {z[-1] * 1e6:.1f} um; "
          f"max |roll| {np.max(np.abs(q[:, 1])):.1e} rad, |pitch| {np.max(np.abs(q[:, 2])):.1e} rad")
    assert t_level < 5.0
    assert abs(z[-1]) < 1e-4
    assert np.sign(np.mean(z[(t > t_step) & (t < t_step + 0.5)])) == np.sign(load)


def test_anti_windup_when_the_actuators_cannot_carry_the_cabin(tmp_path):
    """A cabin 800 kg heavier than designed with 5 kN actuators: the front corners saturate for good.

    With the controller's conditional integration the integrators stop (bounded commands); a controller
    that does not know the limit (force_limit = 0) winds up without bound while the plant clips.
    """
    plant = {"cab_mass": 2100.0, "actuator_force_limit": 5000.0}
    res = {}
    for label, limit in (("anti-windup", 5000.0), ("no limit in the controller", 0.0)):
        df = run(tmp_path, f"aw{int(limit)}", stop=10.0, plant=plant, ctl={"force_limit": limit},
                 outputs=["plant.stroke_*", "plant.actuator_force_*", "ctl.uC_heave", "ctl.force_cmd_*"])
        late = window(df, 5.0, 10.0)
        drift = float(late["ctl.uC_heave"].iloc[-1] - late["ctl.uC_heave"].iloc[0])
        res[label] = (drift, float(df["ctl.force_cmd_fl"].max()), float(df["plant.actuator_force_fl"].max()),
                      float(modal_relative(df)[-1, 0]))
        print(f"saturated actuators, {label:26s}: u^C_z drift 5-10 s {drift:8.1f} N, max command fl "
              f"{res[label][1]:.0f} N, delivered {res[label][2]:.0f} N, final heave {res[label][3] * 1e3:.1f} mm")
    aw, free = res["anti-windup"], res["no limit in the controller"]
    assert abs(aw[0]) < 10.0 and aw[1] <= 5000.0 + 1e-6
    assert free[0] > 1000.0 and free[1] > 7000.0


# --------------------------------------------------------------------------------------------- comfort

def wk_sos(fs):
    """ISO 2631-1 Wk weighting (docs/assumptions.md §2.1) as second-order sections, bilinear pre-warped per section."""
    w = lambda f: 2 * math.pi * f  # noqa: E731
    q = 1 / math.sqrt(2)
    secs = [([1, 0, 0], [1, w(0.4) / q, w(0.4) ** 2], 0.4),
            ([0, 0, w(100) ** 2], [1, w(100) / q, w(100) ** 2], 100.0),
            ([0, w(12.5) ** 2 / w(12.5), w(12.5) ** 2], [1, w(12.5) / 0.63, w(12.5) ** 2], 12.5),
            ([1, w(2.37) / 0.91, w(2.37) ** 2], [1, w(3.35) / 0.91, w(3.35) ** 2], math.sqrt(2.37 * 3.35))]
    rows = []
    for b, a, fc in secs:
        bz, az = sg.bilinear(b, a, fs=math.pi * fc / math.tan(math.pi * fc / fs))
        rows.append(np.r_[bz / az[0], az / az[0]])
    return np.array(rows)


def random_road(stop, speed=85 / 3.6, seed=7, Gd=16e-6, wheelbase=3.6):
    """ISO 8608-like road: white road velocity (G_d(n) ~ n^-2), independent left/right tracks, rear delayed."""
    rng = np.random.default_rng(seed)
    dt = H
    n = int(round((stop + 1.0) / dt)) + 1
    t = np.arange(n) * dt
    # G_d(n) = Gd (n/n0)^-2 with n0 = 0.1 cycles/m: height rate in time is white with PSD 4 pi^2 Gd n0^2 v
    sigma = math.sqrt(4 * math.pi ** 2 * Gd * 0.01 * speed / (2 * dt))
    delay = int(round(wheelbase / speed / dt))
    out = {}
    for side in ("left", "right"):
        v = rng.normal(scale=sigma, size=n + delay)
        z = np.cumsum(v) * dt
        z = sg.sosfiltfilt(sg.butter(1, 0.1, "highpass", fs=1 / dt, output="sos"), z)   # no drift
        out[f"plant.road_front_{side}"] = (t, z[delay:])
        out[f"plant.road_rear_{side}"] = (t, z[:n])
    return out


def test_skyhook_lowers_weighted_heave_acceleration_on_random_road(tmp_path):
    stop = 12.0
    road = random_road(stop)
    out = ["plant.cabin_accel_z", "plant.driver_accel_z", "plant.stroke_*", "plant.bumpstop_force_*"]
    res = {}
    for label, sky in (("skyhook on", True), ("skyhook off", False)):
        df = run(tmp_path, label.split()[1], stop=stop, signals=road, interpolation="linear", outputs=out,
                 ctl={"skyhook_on": sky})
        t = df.index.to_numpy()
        a = df["plant.cabin_accel_z"].to_numpy()
        aw = sg.sosfilt(wk_sos(1 / H), a)
        keep = t >= 2.0
        res[label] = (float(np.sqrt(np.mean(aw[keep] ** 2))), float(np.sqrt(np.mean(a[keep] ** 2))),
                      float(np.max(np.abs(df[[f"plant.bumpstop_force_{c}" for c in CORNERS]].to_numpy()))),
                      float(np.max(np.abs(df[[f"plant.stroke_{c}" for c in CORNERS]].to_numpy()))))
        print(f"random road 85 km/h, {label}: Wk-weighted cabin heave acc {res[label][0]:.4f} m/s2 rms, "
              f"unweighted {res[label][1]:.4f} m/s2, max stroke {res[label][3] * 1e3:.1f} mm, "
              f"max bump-stop force {res[label][2]:.0f} N")
    on, off = res["skyhook on"], res["skyhook off"]
    print(f"skyhook on/off weighted heave acceleration ratio = {on[0] / off[0]:.3f}")
    assert on[0] < 0.9 * off[0]


# --------------------------------------------------------------------------------------------- I/O step test

MODAL_OUT = ["plant.cabin_accel_z", "plant.cabin_roll_accel", "plant.cabin_pitch_accel"]
TEST_INPUTS = ["ctl.test_force_heave", "ctl.test_moment_roll", "ctl.test_moment_pitch"]


def io_step_matrix(tmp_path, amplitude, ctl=None, plant=None, tag=""):
    """3x3 matrix of peak modal accelerations x modal mass; column j = response to a step on input j."""
    stop = 2.0
    M = design.modal_mass(P)
    out = np.zeros((3, 3))
    for j, target in enumerate(TEST_INPUTS):
        df = run(tmp_path, f"io{tag}{j}{int(amplitude)}", stop=stop, ctl=ctl, plant=plant,
                 signals={target: step_signal(0.5005, amplitude, stop)}, outputs=MODAL_OUT + ["plant.stroke_*"])
        w = window(df, 0.5, stop)
        acc = w[MODAL_OUT].to_numpy()
        acc = acc - df[MODAL_OUT].to_numpy()[df.index < 0.5].mean(axis=0)
        out[:, j] = M * np.max(np.abs(acc), axis=0)
    return out


@pytest.mark.parametrize("amplitude", [1000.0, 5000.0])
def test_modal_step_moves_mainly_its_own_mode(tmp_path, amplitude):
    """Paper Fig. 2: a step on each external modal input (standstill, d_s = 4000)."""
    A = io_step_matrix(tmp_path, amplitude)
    ratio = A / np.diag(A)[None, :]
    names = ("heave", "roll", "pitch")
    print(f"\nI/O step test, amplitude {amplitude:.0f} N / N m: peak |M_i a_i| / peak |M_j a_j| "
          "(rows: response mode i, columns: input mode j)")
    for i in range(3):
        print(f"  {names[i]:5s} " + "  ".join(f"{ratio[i, j]:8.4f}" for j in range(3)))
    print("  diagonal peaks M_j a_j / amplitude: " + ", ".join(f"{A[j, j] / amplitude:.3f}" for j in range(3)))
    for j in range(3):   # the step reaches its own mode (peak reduced by the 10 Hz actuator lag and damping)
        assert 0.3 * amplitude < A[j, j] < 1.1 * amplitude
    off = ratio[~np.eye(3, dtype=bool)]
    assert np.all(off < 0.1)
    # roll is decoupled by symmetry (b_l = b_r): roll neither leaks nor receives
    assert ratio[1, 0] < 1e-3 and ratio[1, 2] < 1e-3 and ratio[0, 1] < 1e-3 and ratio[2, 1] < 1e-3


def test_heave_pitch_leakage_comes_from_passive_damping(tmp_path):
    """docs/assumptions.md §1.5-4: the uncompensated d_s G~_s qdot (0.4 d_s = 1600 N s/m) is the heave<->pitch leakage.

    With d_s = 0 the leakage almost vanishes; compensating the damper terms through the 10 Hz actuators
    removes only part of it (the passive damper acts at once, the compensation lags).
    """
    base = io_step_matrix(tmp_path, 1000.0, tag="b")
    comp = io_step_matrix(tmp_path, 1000.0, ctl={"compensate_damping": True}, tag="c")
    no_damper = io_step_matrix(tmp_path, 1000.0, ctl={"d_s": 0.0}, plant={"active_damper_rate": 0.0}, tag="z")
    leak = {k: (m[2, 0] / m[0, 0], m[0, 2] / m[2, 2]) for k, m in
            (("d_s = 4000 (paper)", base), ("d_s = 4000 + damper compensation", comp), ("d_s = 0", no_damper))}
    for k, (hp, ph) in leak.items():
        print(f"{k:34s}: heave->pitch {hp:.4f}, pitch->heave {ph:.4f}")
    assert leak["d_s = 0"][0] < 0.5 * leak["d_s = 4000 (paper)"][0]
    assert leak["d_s = 4000 + damper compensation"][0] < leak["d_s = 4000 (paper)"][0]


# --------------------------------------------------------------------------------------------- other masters

@pytest.mark.parametrize("fmi_version", ["2.0", "3.0"])
def test_ecospy_runs_the_closed_loop_like_cosim(tmp_path, fmi_version):
    """Same braking run in ecospy and in cosim (Jacobi: ecospy exchanges values after all models stepped)."""
    ecospy = pytest.importorskip("ecospy")
    from controller.registry import cabin_controller
    from fmus.registry import cabin_plant

    stop, n_brake = 5.0, 501          # braking from t = 0.501 s, as step_signal(0.5005, ...) on the 1 ms grid
    sig = ["plant.cabin_pitch", "plant.chassis_pitch", "plant.stroke_fl", "plant.stroke_rr", "ctl.force_cmd_fl",
           "ctl.force_cmd_rr", "ctl.uA_pitch"]
    ss = ecospy.EcosSimulationStructure()
    ss.add_model("plant", str(cabin_plant(fmi_version)))
    ss.add_model("ctl", str(cabin_controller(fmi_version)))
    for n in SENSORS:
        ss.make_real_connection(f"plant::{n}", f"ctl::{n}")
    for c in CORNERS:
        ss.make_real_connection(f"ctl::force_cmd_{c}", f"plant::force_cmd_{c}")
    sim = ecospy.EcosSimulation(structure=ss, step_size=H)
    rows = []
    try:
        sim.init()
        rows.append([sim.get_real(s.replace(".", "::")) for s in sig])
        for k in range(int(round(stop / H))):
            if k == n_brake:
                sim.set_real("plant::manoeuvre_ax", -5.0)
            sim.step(1)
            rows.append([sim.get_real(s.replace(".", "::")) for s in sig])
        assert sim.get_time() == pytest.approx(stop)
        sim.terminate()
    finally:
        sim.free()
    eco = np.array(rows)
    df = run(tmp_path, "cosim", stop=stop, signals={"plant.manoeuvre_ax": step_signal(0.5005, -5.0, stop)},
             outputs=sig, algorithm="jacobi", fmi_version=fmi_version)
    ref = df[sig].to_numpy()
    assert ref.shape == eco.shape
    span = np.max(np.abs(ref), axis=0)
    dev = np.max(np.abs(eco - ref), axis=0) / span
    print(f"ecospy vs cosim (FMI {fmi_version}, Jacobi): max deviation / signal range = "
          + ", ".join(f"{s} {d:.1e}" for s, d in zip(sig, dev, strict=True)))
    assert np.all(dev < 1e-3)
    rel = eco[:, 0] - eco[:, 1]
    assert abs(rel[-1]) < 5e-3 and np.max(np.abs(rel)) > 5e-3   # ecospy sees the same braking response
