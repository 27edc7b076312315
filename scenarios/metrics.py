"""Scenario metrics from a co-simulation result: comfort, strokes, bump-stop contacts, actuator power.

``compute_metrics`` turns one result table (a DataFrame with a ``time`` column or time index, plant
variables named ``<prefix>driver_accel_x`` etc.) into a flat ``{metric: float}`` dict, one row of the
report's metrics table. The building blocks take plain numpy arrays so they can be tested alone.
"""

from __future__ import annotations

import math
import difflib
from typing import Mapping

import numpy as np
import pandas as pd

from . import comfort

__all__ = [
    "CORNERS",
    "METRIC_NEEDS",
    "peak_strokes",
    "bump_stop_contacts",
    "stroke_contacts",
    "unavailable_metrics",
    "actuator_power_metrics",
    "uniform_resample",
    "compute_metrics",
]

CORNERS: tuple[str, str, str, str] = ("fl", "fr", "rl", "rr")


def peak_strokes(strokes: Mapping[str, np.ndarray] | np.ndarray) -> dict[str, float]:
    """Largest extension (+), compression (-) and |stroke| per corner, in m.

    Kept separate per direction because the bump-stop travel need not be symmetric. ``strokes`` is
    ``{corner: series}`` or an (n, 4) array in ``CORNERS`` order.
    """
    if not isinstance(strokes, Mapping):
        arr = np.asarray(strokes, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != len(CORNERS):
            raise ValueError("stroke array must be (n, 4) in fl, fr, rl, rr order")
        strokes = {c: arr[:, i] for i, c in enumerate(CORNERS)}
    out: dict[str, float] = {}
    overall = 0.0
    for corner, series in strokes.items():
        s = np.asarray(series, dtype=float)
        if s.size == 0:
            raise ValueError(f"stroke series for {corner} is empty")
        out[f"stroke_max_{corner}"] = float(np.max(s))
        out[f"stroke_min_{corner}"] = float(np.min(s))
        out[f"stroke_peak_{corner}"] = float(np.max(np.abs(s)))
        overall = max(overall, out[f"stroke_peak_{corner}"])
    out["stroke_peak"] = overall
    return out


def bump_stop_contacts(
    time: np.ndarray, force: np.ndarray, threshold: float = 1.0
) -> tuple[int, float]:
    """Number of separate bump-stop contacts and their total duration (s) from a bump-stop force.

    A contact is a run of samples with |force| > ``threshold`` (N; 1 N by default [assumption] so that
    solver noise around zero does not count). Each sample in contact is credited with the time to the
    next sample (the last sample with the median step), so a one-sample touch still has a duration.
    """
    t = np.asarray(time, dtype=float)
    f = np.asarray(force, dtype=float)
    if t.shape != f.shape or t.ndim != 1:
        raise ValueError("time and force must be 1-D arrays of the same length")
    if t.size == 0:
        return 0, 0.0
    contact = np.abs(f) > threshold
    rising = np.flatnonzero(contact & ~np.r_[False, contact[:-1]])
    step = np.diff(t)
    last_step = float(np.median(step)) if step.size else 0.0
    held = np.r_[step, last_step]
    return int(rising.size), float(np.sum(held[contact]))


def stroke_contacts(time: np.ndarray, strokes: Mapping[str, np.ndarray], free_travel: float) -> tuple[int, float]:
    """Contacts of the cab with its stops (any corner) from the strokes, for a plant without stop forces.

    A contact lasts while some |stroke| exceeds ``free_travel`` (the mapping states it); counted and
    timed as ``bump_stop_contacts`` counts a force above its threshold.
    """
    if not strokes:
        raise ValueError("no strokes to count contacts from")
    beyond = np.max([np.abs(np.asarray(s, dtype=float)) for s in strokes.values()], axis=0) - float(free_travel)
    return bump_stop_contacts(np.asarray(time, dtype=float), np.maximum(beyond, 0.0), threshold=0.0)


#: The plant outputs a metric needs (any one of them), by the start of the metric's name; a plant
#: without them gets "n/a (no ... output)" for that metric instead of an empty cell.
METRIC_NEEDS: dict[str, tuple[str, ...]] = {
    "rci": ("driver_accel_x", "driver_accel_y", "driver_accel_z"),
    "a_wx": ("driver_accel_x",), "a_wy": ("driver_accel_y",), "a_wz_cg": ("cabin_accel_z",), "a_wz": ("driver_accel_z",),
    "stroke": tuple(f"stroke_{c}" for c in CORNERS),
    "bumpstop": tuple(f"bumpstop_force_{c}" for c in CORNERS),
    "power": ("actuator_power",),
    "cabin_roll_accel": ("cabin_roll_accel",), "cabin_pitch_accel": ("cabin_pitch_accel",),
    "roll_accel": ("cabin_roll_accel",), "roll_psd": ("cabin_roll_accel",),
    "io_peak": ("cabin_accel_z", "cabin_roll_accel", "cabin_pitch_accel"),
    "io_leak": ("cabin_accel_z", "cabin_roll_accel", "cabin_pitch_accel"),
    "io_level": ("cabin_heave", "cabin_roll", "cabin_pitch"),
    "pitch": ("cabin_pitch", "chassis_pitch"), "roll": ("cabin_roll", "chassis_roll"),
}
_NEED_TEXT = {"bumpstop": "bump-stop force", "power": "actuator power", "stroke": "stroke"}


def unavailable_metrics(columns, prefix: str = "plant.", free_travel: float | None = None) -> dict[str, str]:
    """{metric name start: "n/a (no ... output)"} for the metrics this result's plant outputs cannot give."""
    have = {str(c)[len(prefix):] for c in columns if str(c).startswith(prefix)}
    out: dict[str, str] = {}
    for key, needs in METRIC_NEEDS.items():
        if any(n in have for n in needs):
            continue
        if key == "bumpstop" and free_travel is not None and any(f"stroke_{c}" in have for c in CORNERS):
            continue   # counted from the strokes against the free travel instead
        out[key] = f"n/a (no {_NEED_TEXT.get(key, ' / '.join(needs))} output)"
    return out


def _time_mean(t: np.ndarray, y: np.ndarray) -> float:
    """Time-weighted mean (trapezoid rule), so uneven output grids do not bias the average."""
    if t.size < 2:
        return float(y[0]) if y.size else math.nan
    return float(np.trapezoid(y, t) / (t[-1] - t[0]))


def actuator_power_metrics(time: np.ndarray, power: np.ndarray) -> dict[str, float]:
    """Peak |P|, peak positive P, mean signed P and mean positive part of actuator power, in W.

    The signed mean is what an ideal regenerating actuator nets (the paper's "average 0 W"); the mean
    of the positive part is what one without regeneration draws (docs/assumptions.md §6). ``power`` is the
    summed mechanical power of all actuators, +consumed [assumption: docs/assumptions.md §7 item 6].
    """
    t = np.asarray(time, dtype=float)
    p = np.asarray(power, dtype=float)
    if t.shape != p.shape or t.ndim != 1 or t.size == 0:
        raise ValueError("time and power must be non-empty 1-D arrays of the same length")
    return {
        "power_peak": float(np.max(np.abs(p))),
        "power_peak_positive": float(max(0.0, np.max(p))),
        "power_mean_signed": _time_mean(t, p),
        "power_mean_positive": _time_mean(t, np.maximum(p, 0.0)),
    }


def uniform_resample(t: np.ndarray, y: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation onto t0 + n/fs, because the digital weightings need a uniform grid."""
    t = np.asarray(t, dtype=float)
    steps = int(math.floor((t[-1] - t[0]) * fs + 1e-9))
    tu = t[0] + np.arange(steps + 1) / fs
    return tu, np.interp(tu, t, np.asarray(y, dtype=float))


def _time_and_frame(result: pd.DataFrame) -> tuple[np.ndarray, pd.DataFrame]:
    if "time" in result.columns:
        return result["time"].to_numpy(dtype=float), result
    return np.asarray(result.index, dtype=float), result


def _is_uniform(t: np.ndarray) -> bool:
    if t.size < 3:
        return True
    step = np.diff(t)
    return bool(np.max(np.abs(step - step.mean())) <= 1e-6 * step.mean())


def compute_metrics(
    result: pd.DataFrame,
    prefix: str = "plant.",
    *,
    window: tuple[float, float] | None = None,
    discard: float = 5.0,
    fs: float | None = None,
    bump_stop_threshold: float = 1.0,
    comfort_method: str = "iir",
) -> dict[str, float]:
    """All scenario metrics of one result table, as a flat ``{name: float}`` dict.

    Columns are looked up as ``prefix + variable`` for the plant variables ``driver_accel_x/_y/_z``,
    ``cabin_roll_accel``, ``cabin_pitch_accel``, ``stroke_fl..rr``, ``bumpstop_force_fl..rr`` and
    ``actuator_power``; absent ones are skipped (their metrics are not in the dict), but a table
    with none of them raises ``KeyError`` naming close matches. ``window=(t0, t1)`` is in the result's
    own time (absolute seconds); without it everything after ``t_first + discard`` is evaluated. The
    comfort channels are weighted over the whole record before windowing (filter transients stay out),
    at the record's own rate if the grid is uniform and at least 500 Hz, else after linear
    interpolation onto ``fs`` (default 1 kHz; docs/assumptions.md §2.3). Strokes, bump stops and power use the
    same window. Bump-stop totals are summed over the corners.
    """
    t, frame = _time_and_frame(result)
    if t.size < 2:
        raise ValueError("result needs at least two time samples")
    if np.any(np.diff(t) <= 0):
        raise ValueError("result time must be strictly increasing")
    t_first = float(t[0])
    t0, t1 = (t_first + discard, float(t[-1])) if window is None else window
    if t1 <= t0:
        raise ValueError(f"evaluation window ({t0}, {t1}) is empty")
    in_window = (t >= t0 - 1e-12) & (t <= t1 + 1e-12)
    if not np.any(in_window):
        raise ValueError(
            f"evaluation window ({t0}, {t1}) s lies outside the result ({t_first}, {t[-1]}) s"
        )

    def col(name: str) -> np.ndarray | None:
        key = prefix + name
        return frame[key].to_numpy(dtype=float) if key in frame.columns else None

    wanted = (
        [f"driver_accel_{a}" for a in "xyz"]
        + ["cabin_roll_accel", "cabin_pitch_accel", "actuator_power"]
        + [f"stroke_{c}" for c in CORNERS]
        + [f"bumpstop_force_{c}" for c in CORNERS]
    )
    if not any(prefix + w in frame.columns for w in wanted):
        hints = difflib.get_close_matches(prefix + "driver_accel_z", list(map(str, frame.columns)), n=3)
        raise KeyError(
            f"no plant variables with prefix {prefix!r} in the result (expected e.g. "
            f"{prefix}driver_accel_z); close matches: {hints or 'none'}"
        )

    out: dict[str, float] = {"window_start": float(t0), "window_end": float(t1)}

    # --- comfort (ISO 2631-1) -------------------------------------------------------------------
    own_rate = (t.size - 1) / (t[-1] - t[0])
    # Weight on the record's own grid when it is uniform and fast enough for the IIR weightings
    # (>= 500 Hz, docs/assumptions.md §2.3); otherwise interpolate onto a uniform grid at fs (1 kHz default).
    # Upsampling a decimated record cannot restore what was lost above its Nyquist frequency.
    direct = _is_uniform(t) and (own_rate >= 500.0 or comfort_method == "fft")
    rate = own_rate if direct else float(fs or 1000.0)
    out["comfort_fs"] = rate

    def weighted(series: np.ndarray, weighting: str) -> np.ndarray:
        tt, yy = (t, series) if direct else uniform_resample(t, series, rate)
        aw = comfort.apply_weighting(weighting, yy, rate, method=comfort_method)  # type: ignore[arg-type]
        sel = (tt >= t0 - 1e-12) & (tt <= t1 + 1e-12)
        return aw[sel]

    axis_weights = {"x": "Wd", "y": "Wd", "z": "Wk"}
    mean_square = 0.0
    have_translational = False
    for axis, weighting in axis_weights.items():
        a = col(f"driver_accel_{axis}")
        if a is None:
            continue
        aw = weighted(a, weighting)
        have_translational = True
        mean_square += float(np.mean(aw * aw))
        out[f"a_w{axis}_rms"] = float(comfort.rms(aw))
        out[f"a_w{axis}_vdv"] = float(comfort.vdv(aw, rate))
        out[f"a_w{axis}_mtvv"] = comfort.mtvv(aw, rate)
        out[f"a_w{axis}_crest"] = float(comfort.crest_factor(aw))
    if have_translational:
        # RCI = paper eq. 17 corrected = ISO 2631-1 vibration total value with k = 1 (docs/assumptions.md §2.5)
        out["rci"] = math.sqrt(mean_square)
    for name in ("cabin_roll_accel", "cabin_pitch_accel"):
        a = col(name)
        if a is None:
            continue
        aw = weighted(a, "We")
        sel = in_window
        out[f"{name}_rms"] = float(comfort.rms(a[sel]))
        out[f"{name}_we_rms"] = float(comfort.rms(aw))

    # --- strokes and bump stops -------------------------------------------------------------------
    strokes = {c: s[in_window] for c in CORNERS if (s := col(f"stroke_{c}")) is not None}
    if strokes:
        out.update(peak_strokes(strokes))
    forces = []
    for c in CORNERS:
        f = col(f"bumpstop_force_{c}")
        if f is None:
            continue
        forces.append(np.abs(f[in_window]))
        count, duration = bump_stop_contacts(t[in_window], f[in_window], bump_stop_threshold)
        out[f"bumpstop_contacts_{c}"] = float(count)
        out[f"bumpstop_duration_{c}"] = duration
        out[f"bumpstop_force_peak_{c}"] = float(np.max(np.abs(f[in_window])))
    if forces:
        # contact events of the cab: any corner on its stop (both front corners hitting at once is one event)
        count, duration = bump_stop_contacts(t[in_window], np.max(forces, axis=0), bump_stop_threshold)
        out["bumpstop_contacts"] = float(count)
        out["bumpstop_duration"] = duration

    # --- actuator power ---------------------------------------------------------------------------
    p = col("actuator_power")
    if p is not None:
        out.update(actuator_power_metrics(t[in_window], p[in_window]))
    return out
