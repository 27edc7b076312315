"""Scenario-specific metrics on top of ``metrics.compute_metrics``: I/O leakage, attitude tracking, PSD.

``evaluate(scenario, configuration, frame)`` returns one flat ``{metric: float}`` row per run:
the generic comfort/stroke/bump-stop/power metrics in the scenario's window, plus what the paper's
claim for that test needs (docs/assumptions.md §7). Signal names are the plant interface's (``plant.`` prefix).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TypeAlias, cast

import numpy as np
import pandas as pd
import scipy.signal as sg

from cosim.results.result import ResultArrays

from . import comfort
from .definitions import IO_STEP_TIMES, Configuration, Scenario
from .metrics import Columns, actuator_power_metrics, columns_of, compute_metrics, uniform_resample, window_slice

__all__ = ["P", "evaluate", "io_leakage", "settling_time", "roll_accel_psd", "psd_peak", "psd_prominence",
           "dynamic_power", "KEY_SIGNALS"]

P = "plant."
IO_INPUTS = ("heave", "roll", "pitch")
IO_RESPONSES = {"heave": "cabin_accel_z", "roll": "cabin_roll_accel", "pitch": "cabin_pitch_accel"}
IO_WINDOW = 5.0          # s after each step (the step spacing)
LEVEL_FRACTION = 0.10    # [assumption] "levelled" = back within 10 % of the peak deviation
#: Modes coupled to each other in the I/O test (heave <-> pitch through the uncompensated passive
#: damper, docs/assumptions.md §1.5 item 4; roll is decoupled). A mode's levelling is measured from its own
#: step until the next step of a mode coupled to it, or the end of the run, so a slow mode (roll)
#: gets a measured time instead of "more than 5 s".
IO_COUPLED = {"heave": ("pitch",), "roll": (), "pitch": ("heave",)}
PSD_SEGMENT = 4.0        # s, Welch segment of the roll-acceleration PSD (0.25 Hz resolution)
#: [assumption] "near 9 Hz" and "near 20 Hz" (paper §V-C): search bands for a PSD resonance peak.
RESONANCE_BANDS = {"9hz": (6.5, 12.0), "20hz": (18.0, 22.0)}   # around the modelled 9 / 20 Hz modes
#: [assumption] a resonance = a local maximum of the PSD with a prominence of at least 0.5 decades
#: (factor 3.2 above the higher of the minima on either side). The Welch estimate with 4 s segments
#: over 30 s (~14 averages) scatters by ~0.12 decades per bin, so smaller bumps are estimation noise.
RESONANCE_PROMINENCE_DECADES = 0.5

#: Signals kept from every run for figures and reference results.
KEY_SIGNALS = [
    "cabin_accel_z", "cabin_roll_accel", "cabin_pitch_accel",
    "driver_accel_x", "driver_accel_y", "driver_accel_z",
    "cabin_heave", "chassis_heave", "cabin_roll", "chassis_roll", "cabin_pitch", "chassis_pitch",
    "stroke_fl", "stroke_fr", "stroke_rl", "stroke_rr",
    "bumpstop_force_fl", "bumpstop_force_fr", "bumpstop_force_rl", "bumpstop_force_rr",
    "actuator_force_fl", "actuator_force_fr", "actuator_force_rl", "actuator_force_rr", "actuator_power",
    "stroke_rate_fl", "stroke_rate_fr", "stroke_rate_rl", "stroke_rate_rr", "static_load_front", "static_load_rear",
]


#: a result table, or its columns taken out once (``Columns``: what ``evaluate`` hands its parts)
Table: TypeAlias = "pd.DataFrame | ResultArrays | Columns"


def _time(frame: Table) -> np.ndarray:
    return columns_of(frame).time


def _col(frame: Table, name: str) -> np.ndarray | None:
    return columns_of(frame).get(P + name)


def settling_time(t: np.ndarray, y: np.ndarray, t0: float, t1: float, fraction: float = LEVEL_FRACTION) -> float:
    """Time after ``t0`` until ``|y - y(t0)|`` stays below ``fraction`` of its peak in [t0, t1).

    NaN when the deviation is still above the threshold at ``t1`` (not levelled in the window).
    """
    sel = (t >= t0 - 1e-12) & (t < t1 - 1e-12)
    tt, yy = t[sel], y[sel]
    if tt.size < 3:
        return math.nan
    dev = np.abs(yy - yy[0])
    peak = float(dev.max())
    if peak == 0.0:
        return 0.0
    above = np.flatnonzero(dev > fraction * peak)
    last = above[-1]
    if last >= tt.size - 1:
        return math.nan
    return float(tt[last + 1] - t0)


def io_leakage(frame: Table) -> dict[str, float]:
    """Peak modal acceleration responses to each test step and the leakage ratios.

    ``io_peak_<input>_<response>`` is the largest |change| of the response acceleration within
    5 s after the step of ``input`` (relative to its value just before the step).
    ``io_leak_<input>_<response>`` divides it by the response mode's reaction to its own step, so
    1 = as large as the intended response; the paper's "decoupling very accurate" means small.
    """
    frame = columns_of(frame)   # its columns taken out once
    t = _time(frame)
    out: dict[str, float] = {}
    for inp, t_step in zip(IO_INPUTS, IO_STEP_TIMES, strict=True):
        sel = (t >= t_step - 1e-12) & (t < t_step + IO_WINDOW - 1e-12)
        if not np.any(sel):
            continue    # run cut before this step
        before = np.flatnonzero(t < t_step - 1e-12)
        for resp, sig in IO_RESPONSES.items():
            y = _col(frame, sig)
            if y is None:
                continue
            ref = y[before[-1]] if before.size else 0.0
            out[f"io_peak_{inp}_{resp}"] = float(np.max(np.abs(y[sel] - ref)))
    for inp in IO_INPUTS:
        for resp in IO_INPUTS:
            own = out.get(f"io_peak_{resp}_{resp}")
            val = out.get(f"io_peak_{inp}_{resp}")
            if own and val is not None:
                out[f"io_leak_{inp}_{resp}"] = val / own
    # levelling after each step: the relative (stroke) displacement of the mode returns
    z, zv = _col(frame, "cabin_heave"), _col(frame, "chassis_heave")
    phi, phiv = _col(frame, "cabin_roll"), _col(frame, "chassis_roll")
    th, thv = _col(frame, "cabin_pitch"), _col(frame, "chassis_pitch")
    for inp, t_step, pair in zip(IO_INPUTS, IO_STEP_TIMES, ((z, zv), (phi, phiv), (th, thv)), strict=True):
        if pair[0] is None or pair[1] is None:
            continue
        rel = pair[0] - pair[1]
        sel = (t >= t_step) & (t < t_step + IO_WINDOW)
        if np.count_nonzero(sel) < 3:
            continue    # run cut before this step
        later = [ts for m, ts in zip(IO_INPUTS, IO_STEP_TIMES, strict=True) if ts > t_step and m in IO_COUPLED[inp]]
        t_end = min(later) if later else float(t[-1]) + 1e-9
        out[f"io_level_time_{inp}"] = settling_time(t, rel, t_step, t_end)
        out[f"io_level_peak_{inp}"] = float(np.max(np.abs(rel[sel] - rel[sel][0])))
    return out


def roll_accel_psd(frame: Table, window: tuple[float, float]) -> tuple[np.ndarray, np.ndarray] | None:
    """Welch PSD of the cabin roll acceleration in the window ((rad/s^2)^2/Hz), 4 s segments."""
    frame = columns_of(frame)   # its columns taken out once
    t = _time(frame)
    y = _col(frame, "cabin_roll_accel")
    if y is None:
        return None
    sel = window_slice(t, *window)
    tt = t[sel]
    if tt.size < 16:
        return None
    fs = (tt.size - 1) / (tt[-1] - tt[0])
    return comfort.welch_psd(y[sel], fs, segment_seconds=min(PSD_SEGMENT, (tt[-1] - tt[0]) / 2))


def psd_prominence(f: np.ndarray, psd: np.ndarray, band: tuple[float, float]) -> tuple[float, float]:
    """(prominence in decades, frequency) of the most prominent local maximum of log10(PSD) inside
    ``band``; (0, NaN) if the PSD has no local maximum there."""
    logp = np.log10(np.maximum(psd, 1e-300))
    peaks, props = sg.find_peaks(logp, prominence=0.0)
    inside = [(props["prominences"][i], f[p]) for i, p in enumerate(peaks) if band[0] <= f[p] <= band[1]]
    if not inside:
        return 0.0, math.nan
    prom, freq = max(inside)
    return float(prom), float(freq)


def psd_peak(f: np.ndarray, psd: np.ndarray, band: tuple[float, float],
             prominence: float = RESONANCE_PROMINENCE_DECADES) -> float:
    """Frequency of the most prominent local maximum of log10(PSD) inside ``band``; NaN if none."""
    prom, freq = psd_prominence(f, psd, band)
    return freq if prom >= prominence else math.nan


def dynamic_power(frame: Table, window: tuple[float, float]) -> dict[str, float]:
    """Actuator power without the static weight, and the sum of the four |powers|.

    ``power_dyn_*``: sum of (F_i - F_static,i) * stroke rate_i, the power the actuators would deliver if
    a preloaded spring carried the static corner load (docs/assumptions.md §1.4 option (b)); the static
    loads are the plant's ``static_load_front/rear``. ``power_abs_sum_peak``: peak of sum |F_i * stroke
    rate_i| (no cancellation between corners), another way a "peak power" can be counted. Empty when
    the record lacks the per-corner forces, stroke rates or static loads.
    """
    frame = columns_of(frame)   # its columns taken out once
    t = _time(frame)
    corners = ("fl", "fr", "rl", "rr")
    forces = [_col(frame, f"actuator_force_{c}") for c in corners]
    rates = [_col(frame, f"stroke_rate_{c}") for c in corners]
    static = [_col(frame, "static_load_front")] * 2 + [_col(frame, "static_load_rear")] * 2
    if any(x is None for x in forces + rates + static):
        return {}
    sel = window_slice(t, *window)   # the window first: the products only where they are evaluated
    f_w, f0_w, v_w = ([cast(np.ndarray, x)[sel] for x in xs] for xs in (forces, static, rates))
    p_dyn = cast(np.ndarray, sum((f - f0) * v for f, f0, v in zip(f_w, f0_w, v_w, strict=True)))
    p_abs = cast(np.ndarray, sum(np.abs(f * v) for f, v in zip(f_w, v_w, strict=True)))
    out = {f"power_dyn_{k[6:]}": v for k, v in actuator_power_metrics(t[sel], p_dyn).items()}
    out["power_abs_sum_peak"] = float(np.max(p_abs))
    return out


def _braking(frame: Table, scenario: Scenario) -> dict[str, float]:
    t = _time(frame)
    th, thv = _col(frame, "cabin_pitch"), _col(frame, "chassis_pitch")
    out: dict[str, float] = {}
    if th is None or thv is None:
        return out
    t_brake = scenario.events.get("brakes applied", 5.0)
    t_stop = scenario.events.get("standstill", 9.72)
    sel = t >= t_brake
    if np.count_nonzero(sel) < 2:
        return out      # run cut before the brakes are applied
    rel = th - thv
    out["pitch_rel_peak"] = float(np.max(np.abs(rel[sel])))
    out["pitch_rel_rms"] = float(np.sqrt(np.mean(rel[sel] ** 2)))
    out["pitch_chassis_peak"] = float(np.max(np.abs(thv[sel])))
    out["pitch_cabin_peak"] = float(np.max(np.abs(th[sel])))
    during = (t >= t_brake) & (t < t_stop)
    if np.any(during):
        out["pitch_rel_rms_braking"] = float(np.sqrt(np.mean(rel[during] ** 2)))
    after = (t >= t_stop) & (t < t_stop + 3.0)
    if np.any(after):
        out["pitch_cabin_p2p_standstill"] = float(np.ptp(th[after]))
        out["pitch_chassis_p2p_standstill"] = float(np.ptp(thv[after]))
        # rock-back: how far the nose swings up beyond its final rest attitude after the stop
        out["pitch_cabin_rockback"] = float(th[-1] - np.min(th[after]))
        out["pitch_chassis_rockback"] = float(thv[-1] - np.min(thv[after]))
    return out


def _lane_change(frame: Table, scenario: Scenario) -> dict[str, float]:
    t = _time(frame)
    phi, phiv = _col(frame, "cabin_roll"), _col(frame, "chassis_roll")
    out: dict[str, float] = {}
    if phi is None or phiv is None:
        return out
    sel = (t >= scenario.window[0]) & (t <= scenario.window[1])
    if np.count_nonzero(sel) < 2:
        return out
    chassis_peak = float(np.max(np.abs(phiv[sel])))
    cabin_peak = float(np.max(np.abs(phi[sel])))
    rel = phi[sel] - phiv[sel]
    out["roll_chassis_peak"] = chassis_peak
    out["roll_cabin_peak"] = cabin_peak
    if chassis_peak > 0:
        out["roll_overshoot"] = cabin_peak / chassis_peak - 1.0
        out["roll_rel_rms_fraction"] = float(np.sqrt(np.mean(rel**2))) / chassis_peak
        out["roll_rel_peak_fraction"] = float(np.max(np.abs(rel))) / chassis_peak
        c = np.corrcoef(phi[sel], phiv[sel])[0, 1] if np.std(phi[sel]) > 0 else math.nan
        out["roll_correlation"] = float(c)
    return out


def _asphalt(frame: Table, scenario: Scenario) -> dict[str, float]:
    out: dict[str, float] = {}
    psd = roll_accel_psd(frame, scenario.window)
    if psd is None:
        return out
    f, p = psd
    out["roll_accel_band_0p5_3hz"] = comfort.band_rms(f, p, 0.5, 3.0)
    for key, band in RESONANCE_BANDS.items():
        prom, freq = psd_prominence(f, p, band)
        out[f"roll_psd_prominence_{key}"] = prom
        out[f"roll_psd_freq_{key}"] = freq
        out[f"roll_psd_peak_{key}"] = freq if prom >= RESONANCE_PROMINENCE_DECADES else math.nan
    return out


def evaluate(scenario: Scenario, config: Configuration, frame: Table) -> dict[str, float]:
    """All metrics of one run (a result DataFrame with ``plant.*`` columns).

    A run cut short (``--stop-time``) is evaluated on the part of the window it covers, or on the
    whole run if it ends before the window starts; ``window_clipped = 1`` then says so.
    """
    frame = columns_of(frame)   # every part reads its columns from here (one pandas lookup each at most)
    t = frame.time
    w0, w1 = scenario.window
    clipped = w1 > t[-1] + 1e-9
    if clipped:
        w1 = float(t[-1])
        if w0 >= w1:
            w0 = float(t[0])
        scenario = replace(scenario, window=(w0, w1))
    out = compute_metrics(frame, prefix=P, window=scenario.window)
    # Second evaluation point (docs/assumptions.md §2.5): Wk-weighted vertical acceleration at the cabin CG, which
    # the paper's RCI may have used; the plant gives no x/y acceleration there.
    z_cg = _col(frame, "cabin_accel_z")
    if z_cg is not None:
        fs = 1000.0
        tu, zu = uniform_resample(t, z_cg, fs)   # identity on the 1 kHz records of the scenarios
        aw = comfort.apply_weightings([("Wk", zu)], fs)[0]
        sel = window_slice(tu, *scenario.window)
        out["a_wz_cg_rms"] = float(comfort.rms(aw[sel]))
    out.update(dynamic_power(frame, scenario.window))
    if clipped:
        out["window_clipped"] = 1.0
    name = scenario.name
    if name.startswith("io_"):
        out.update(io_leakage(frame))
    elif name.startswith("braking"):
        out.update(_braking(frame, scenario))
    elif name.startswith("dlc"):
        out.update(_lane_change(frame, scenario))
    elif name.startswith("asphalt"):
        out.update(_asphalt(frame, scenario))
    return out
