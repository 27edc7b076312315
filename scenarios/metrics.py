"""Scenario metrics from a co-simulation result: comfort, strokes, bump-stop contacts, actuator power.

``compute_metrics`` turns one result table (a DataFrame with a ``time`` column or time index, plant
variables named ``<prefix>driver_accel_x`` etc.) into a flat ``{metric: float}`` dict, one row of the
report's metrics table. The building blocks take plain numpy arrays so they can be tested alone.
"""

from __future__ import annotations

import difflib
import functools
import math
from typing import Callable, Mapping, cast

import numpy as np
import pandas as pd

from cosim.results.result import ResultArrays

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
    "Columns",
]


class Columns:
    """A result table's time and columns as float arrays, each taken from pandas at most once.

    An evaluation reads some thirty columns and a pandas column lookup costs 20-40 us, so a sweep of
    thousands of runs spent more on lookups than on the filters. A table of float64 columns only (an
    in-memory result, a CSV read back) is one 2-D block: every column is then a view of it. Time is
    the ``time`` column, else the index. A ``cosim.results.ResultArrays`` (what a sweep gives metric
    functions that ask for arrays) is used as it is: no pandas at all.
    """

    def __init__(self, frame: "pd.DataFrame | ResultArrays") -> None:
        self._steps: np.ndarray | None = None
        if isinstance(frame, ResultArrays):
            self.frame = None
            self.names = frozenset(frame.names)
            self._arrays: dict[str, np.ndarray] = frame.columns()
            self.time: np.ndarray = frame.time
            return
        self.frame = frame
        names = [str(c) for c in frame.columns.tolist()]
        self.names = frozenset(names)
        self._arrays = {}
        if len(self.names) == len(names):
            # a frame of one float64 block gives it as it is (no copy); one of float and integer columns
            # a float copy, once, with the values a column lookup converts to; any other kind of column:
            # not a float block, the columns are then taken one by one
            block = frame.to_numpy(copy=False)
            if block.dtype == np.float64 and block.ndim == 2:
                self._arrays = dict(zip(names, block.T, strict=True))
        self.time = cast(np.ndarray, self.get("time")) if "time" in self.names \
            else np.asarray(frame.index, dtype=float)

    @property
    def steps(self) -> np.ndarray:
        """``np.diff(time)``, taken once: the window check, the grid check and the bump stops all need it."""
        if self._steps is None:
            self._steps = np.diff(self.time)
        return self._steps

    def __contains__(self, name: object) -> bool:
        return name in self.names

    def get(self, name: str) -> np.ndarray | None:
        """The column as a float array, None if the table has none of that name."""
        if name not in self.names:
            return None
        if name not in self._arrays:
            assert self.frame is not None   # (arrays hold every column)
            self._arrays[name] = self.frame[name].to_numpy(dtype=float)
        return self._arrays[name]


def columns_of(table: "pd.DataFrame | ResultArrays | Columns") -> Columns:
    return table if isinstance(table, Columns) else Columns(table)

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
    return _contacts(_held_times(np.diff(t), bool(contact[-1])), contact)


def _held_times(step: np.ndarray, last_needed: bool = True) -> np.ndarray:
    """The time each sample stands for: to the next sample (``step``: the time differences), the last one
    the median step; that median (a sort of the steps) only when ``last_needed`` (the last sample counts)."""
    held = np.empty(step.size + 1)
    held[:-1] = step
    held[-1] = (float(np.median(step)) if step.size else 0.0) if last_needed else math.nan
    return held


def _contacts(held: np.ndarray, contact: np.ndarray) -> tuple[int, float]:
    """(number of contacts, their duration) of the samples in ``contact`` (a boolean array)."""
    starts = int(np.count_nonzero(contact[1:] > contact[:-1])) + int(contact[0])
    return starts, float(np.sum(held[contact]))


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


def _is_uniform(step: np.ndarray) -> bool:
    """Whether time steps ``step`` (``np.diff`` of the time) are all the same (to 1e-6 of their mean)."""
    if step.size < 2:
        return True
    return bool(np.max(np.abs(step - step.mean())) <= 1e-6 * step.mean())


#: the ISO 2631-1 weighting of each comfort channel (driver seat: x, y, z; cab rotations)
WEIGHTINGS = {"driver_accel_x": "Wd", "driver_accel_y": "Wd", "driver_accel_z": "Wk",
              "cabin_roll_accel": "We", "cabin_pitch_accel": "We"}


def _weighted_channels(channels: Mapping[str, np.ndarray], t: np.ndarray, rate: float, direct: bool,
                       method: str, window: tuple[float, float]) -> dict[str, np.ndarray]:
    """Each channel weighted over the whole record (filter transients stay out of the window), then cut
    to the window; the IIR weightings of all channels in one compiled pass (``comfort.apply_weightings``)."""
    if not channels:
        return {}
    names = list(channels)
    if direct:
        tt, rows = t, [channels[n] for n in names]
    else:
        tt = uniform_resample(t, channels[names[0]], rate)[0]
        rows = [uniform_resample(t, channels[n], rate)[1] for n in names]
    if method == "iir":
        weighted = comfort.apply_weightings([(WEIGHTINGS[n], y) for n, y in zip(names, rows, strict=True)], rate)
    else:
        weighted = [comfort.apply_weighting(WEIGHTINGS[n], y, rate, method=method)  # type: ignore[arg-type]
                    for n, y in zip(names, rows, strict=True)]
    sel = window_slice(tt, *window)
    return {n: aw[sel] for n, aw in zip(names, weighted, strict=True)}


def compute_metrics(
    result: "pd.DataFrame | Columns",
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
    data = columns_of(result)
    t = data.time
    t0, t1, in_window = _evaluation_window(t, data.steps, window, discard)

    def col(name: str) -> np.ndarray | None:
        return data.get(prefix + name)

    wanted = [*WEIGHTINGS, "actuator_power", *(f"stroke_{c}" for c in CORNERS), *(f"bumpstop_force_{c}" for c in CORNERS)]
    if not any(prefix + w in data for w in wanted):
        hints = difflib.get_close_matches(prefix + "driver_accel_z", sorted(data.names), n=3)
        raise KeyError(
            f"no plant variables with prefix {prefix!r} in the result (expected e.g. "
            f"{prefix}driver_accel_z); close matches: {hints or 'none'}"
        )
    out: dict[str, float] = {"window_start": float(t0), "window_end": float(t1)}
    out.update(_comfort_metrics(col, t, data.steps, (t0, t1), in_window, fs, comfort_method))
    strokes = {c: s[in_window] for c in CORNERS if (s := col(f"stroke_{c}")) is not None}
    if strokes:
        out.update(peak_strokes(strokes))
    out.update(_bump_stop_metrics(col, data.steps[in_window.start:in_window.stop - 1], in_window,
                                  bump_stop_threshold))
    p = col("actuator_power")
    if p is not None:
        out.update(actuator_power_metrics(t[in_window], p[in_window]))
    return out


def window_slice(t: np.ndarray, t0: float, t1: float) -> slice:
    """The samples of an increasing time ``t`` with t0 <= t <= t1 (1e-12 s tolerance), as a slice: the
    columns cut with it are views, where a boolean mask copied each of them."""
    return slice(int(np.searchsorted(t, t0 - 1e-12, "left")), int(np.searchsorted(t, t1 + 1e-12, "right")))


def _evaluation_window(t: np.ndarray, steps: np.ndarray, window: tuple[float, float] | None,
                       discard: float) -> tuple[float, float, slice]:
    """(t0, t1, samples inside) of the evaluation window, checked against the record (``steps``: its
    time differences)."""
    if t.size < 2:
        raise ValueError("result needs at least two time samples")
    if np.any(steps <= 0):
        raise ValueError("result time must be strictly increasing")
    t_first = float(t[0])
    t0, t1 = (t_first + discard, float(t[-1])) if window is None else window
    if t1 <= t0:
        raise ValueError(f"evaluation window ({t0}, {t1}) is empty")
    in_window = window_slice(t, t0, t1)
    if in_window.stop <= in_window.start:
        raise ValueError(
            f"evaluation window ({t0}, {t1}) s lies outside the result ({t_first}, {t[-1]}) s"
        )
    return t0, t1, in_window


def _comfort_metrics(col: Callable[[str], np.ndarray | None], t: np.ndarray, steps: np.ndarray,
                     window: tuple[float, float], in_window: slice, fs: float | None,
                     method: str) -> dict[str, float]:
    """ISO 2631-1 comfort: per driver axis r.m.s., VDV, MTVV, crest factor; the RCI; cab rotations."""
    own_rate = (t.size - 1) / (t[-1] - t[0])
    # Weight on the record's own grid when it is uniform and fast enough for the IIR weightings
    # (>= 500 Hz, docs/assumptions.md §2.3); otherwise interpolate onto a uniform grid at fs (1 kHz default).
    # Upsampling a decimated record cannot restore what was lost above its Nyquist frequency.
    direct = _is_uniform(steps) and (own_rate >= 500.0 or method == "fft")
    rate = own_rate if direct else float(fs or 1000.0)
    out: dict[str, float] = {"comfort_fs": rate}
    weighted = _weighted_channels({name: a for name in WEIGHTINGS if (a := col(name)) is not None},
                                  t, rate, direct, method, window)
    mean_square = 0.0
    axes = [axis for axis in "xyz" if f"driver_accel_{axis}" in weighted]
    for axis in axes:
        aw = weighted[f"driver_accel_{axis}"]
        ms = float(np.mean(aw * aw))
        mean_square += ms
        out[f"a_w{axis}_rms"] = rms = math.sqrt(ms)   # comfort.rms and crest_factor, their mean square once
        out[f"a_w{axis}_vdv"] = float(comfort.vdv(aw, rate))
        out[f"a_w{axis}_mtvv"] = comfort.mtvv(aw, rate)
        out[f"a_w{axis}_crest"] = float(np.max(np.abs(aw))) / rms if rms > 0 else math.nan
    if axes:
        # RCI = paper eq. 17 corrected = ISO 2631-1 vibration total value with k = 1 (docs/assumptions.md §2.5)
        out["rci"] = math.sqrt(mean_square)
    for name in ("cabin_roll_accel", "cabin_pitch_accel"):
        if name in weighted:
            out[f"{name}_rms"] = float(comfort.rms(cast(np.ndarray, col(name))[in_window]))
            out[f"{name}_we_rms"] = float(comfort.rms(weighted[name]))
    return out


def _bump_stop_metrics(col: Callable[[str], np.ndarray | None], steps: np.ndarray, in_window: slice,
                       threshold: float) -> dict[str, float]:
    """Contacts, their duration and the peak force per corner, and the contact events of the cab
    (``steps``: the time differences inside the window)."""
    out: dict[str, float] = {}
    magnitudes = {c: np.abs(f[in_window]) for c in CORNERS if (f := col(f"bumpstop_force_{c}")) is not None}
    if not magnitudes:
        return out
    # contact events of the cab: any corner on its stop (both front corners hitting at once is one event)
    cab = functools.reduce(np.maximum, magnitudes.values())
    # the median step only if some corner is on its stop at the last sample (not the cab's maximum: a NaN
    # there would hide a corner that is)
    held = _held_times(steps, any(bool(m[-1] > threshold) for m in magnitudes.values()))
    for c, magnitude in magnitudes.items():
        count, duration = _contacts(held, magnitude > threshold)
        out[f"bumpstop_contacts_{c}"] = float(count)
        out[f"bumpstop_duration_{c}"] = duration
        out[f"bumpstop_force_peak_{c}"] = float(np.max(magnitude))
    count, duration = _contacts(held, cab > threshold)
    out["bumpstop_contacts"] = float(count)
    out["bumpstop_duration"] = duration
    return out
