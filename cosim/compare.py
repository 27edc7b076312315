"""Do two results agree? Tube comparison of result signals against reference signals.

The rule, in the spirit of the FMI cross-check rules and csv-compare: around the reference curve
``R(t)`` (piecewise linear through its samples; a repeated time stamp is a vertical jump) we build a
tube. At a result sample ``(t, y)`` the tube is

    [ min R(s) - w ,  max R(s) + w ]   over   s in [t - dt, t + dt]

- ``dt``, the **time margin**, is ``max(time_margin, rel_time_margin * reference time span)``; it
  lets an event or a discontinuity happen slightly earlier or later without failing,
- ``w``, the **value margin**, is ``max(value_margin * reference range, abs_margin)`` (the range is
  ``max - min`` of the reference signal, or ``|value|`` for a constant one); it absorbs numerical
  noise and solver differences.

A signal passes when every result sample inside the reference's time span (widened by ``dt``) is
inside the tube, and the result covers that span. The minimum and maximum over each window are
exact for the piecewise-linear reference (the window's end points are interpolated, the reference
samples inside it are reduced), so the result does not depend on resampling. Result and reference
may use different time grids and lengths; the result is checked at its samples, and where two of them
are further apart than the tube's window (2 dt) also at the reference samples between them, reading
the result linearly between its samples as a plot draws it (a result recorded too sparsely to show
the reference cannot pass on the few samples that happen to lie on it).

Public API: :class:`TubeOptions` (the defaults), :func:`compare_signals`, :func:`compare_results`
(-> :class:`ComparisonReport` of :class:`SignalResult`), :func:`assert_results_match` (for tests;
also regenerates references on request), :func:`plot_signal` / :meth:`ComparisonReport.plot`, and
:func:`register` / :func:`run` for the ``cosim compare`` subcommand.
"""

from __future__ import annotations

import argparse
import difflib
import fnmatch
import json
import math
import os
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from os import PathLike
from pathlib import Path
from typing import cast

import numpy as np
import pandas as pd

from cosim.csvread import TIME, apply_name_map, read_csv
from cosim.errors import CosimError

#: the arrays of a signal that was not compared (None, typed as the array it stands for)
_NOT_KEPT = cast(np.ndarray, None)

__all__ = [
    "TubeOptions",
    "SignalResult",
    "ComparisonReport",
    "compare_signals",
    "compare_results",
    "assert_results_match",
    "plot_signal",
    "register",
    "run",
]


# --------------------------------------------------------------------------------------------------
# tube options: one table for the Python API defaults and the CLI flags


@dataclass(frozen=True)
class TubeOptions:
    """Size of the tolerance tube.

    time_margin:      half width of the time window, in seconds (absolute).
    rel_time_margin:  half width of the time window as a fraction of the reference's time span;
                      the larger of the two margins is used.
    value_margin:     tube half height as a fraction of the reference signal's range (max - min).
    abs_margin:       lower bound of the tube half height, in the signal's unit (so constant or
                      all-zero signals still tolerate round-off).
    """

    time_margin: float = 0.0
    rel_time_margin: float = 0.002
    value_margin: float = 0.01
    abs_margin: float = 1e-9

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise CosimError(f"tube option {item.name}={value!r} is not a number; "
                                 f"give a non-negative number")
            if not math.isfinite(value) or value < 0:
                raise CosimError(f"tube option {item.name}={value!r} must be a finite number >= 0")

    def effective_time_margin(self, span: float) -> float:
        """The time window half width in seconds for a reference spanning ``span`` seconds."""
        return max(float(self.time_margin), float(self.rel_time_margin) * float(span))

    def effective_value_margin(self, reference_values: np.ndarray) -> float:
        """The tube half height for one reference signal (finite values only)."""
        finite = reference_values[np.isfinite(reference_values)]
        if finite.size == 0:
            return float(self.abs_margin)
        spread = float(finite.max() - finite.min())
        scale = spread if spread > 0 else abs(float(finite[0]))
        return max(float(self.value_margin) * scale, float(self.abs_margin))


_TUBE_HELP = {
    "time_margin": ("--time-margin", "S", "time window half width in seconds"),
    "rel_time_margin": ("--rel-time-margin", "FRACTION",
                        "time window half width as a fraction of the reference time span "
                        "(the larger margin wins)"),
    "value_margin": ("--value-margin", "FRACTION",
                     "tube half height as a fraction of each reference signal's range"),
    "abs_margin": ("--abs-margin", "X", "smallest tube half height, in the signal's unit"),
}


# --------------------------------------------------------------------------------------------------
# results


@dataclass
class SignalResult:
    """The verdict for one signal, with the numbers that explain it.

    ``max_excess`` is how far the worst sample lies outside the tube (0 when all are inside);
    ``tube_use`` is the largest fraction of the value margin any sample uses (<= 1 inside, > 1
    outside, 0 when the result lies within the reference's window envelope everywhere);
    ``worst_time`` is where the worst excess happens (or, for a passing signal, where the tube is
    used most); ``max_abs_error`` is the plain pointwise ``max |y - R(t)|``, for information only
    (a step shifted in time has a large pointwise error but may well be inside the tube).
    """

    name: str
    passed: bool
    n_samples: int
    n_outside: int
    fraction_outside: float
    max_excess: float
    worst_time: float | None
    worst_value: float | None
    worst_lower: float | None
    worst_upper: float | None
    tube_use: float
    max_abs_error: float
    time_margin: float
    value_margin: float
    n_ignored: int = 0
    message: str = ""
    # the checked samples and the reference (views, not copies), kept for plotting and tube(); None when
    # the signal was not compared (missing, text): the default below
    time: np.ndarray = field(default=_NOT_KEPT, repr=False, compare=False)
    value: np.ndarray = field(default=_NOT_KEPT, repr=False, compare=False)
    reference_time: np.ndarray = field(default=_NOT_KEPT, repr=False, compare=False)
    reference_value: np.ndarray = field(default=_NOT_KEPT, repr=False, compare=False)

    _ARRAYS = ("time", "value", "reference_time", "reference_value")

    def tube(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(lower, upper, outside)`` at the checked samples ``self.time``.

        Recomputed on demand (cheap) rather than stored, so a report over many long signals stays
        small in memory.
        """
        if self.time is None or self.time.size == 0 or self.reference_time is None:
            empty = np.zeros(0)
            return empty, empty, np.zeros(0, dtype=bool)
        lower, upper, excess, _ = _tube_at(self.time, self.value, self.reference_time,
                                           self.reference_value, self.time_margin, self.value_margin)
        return lower, upper, excess > 0

    def tube_bounds(self, times) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` of the tube at any ``times`` (e.g. a fine grid, for drawing)."""
        times = np.asarray(times, dtype=float)
        dummy = np.zeros_like(times)
        lower, upper, _, _ = _tube_at(times, dummy, self.reference_time, self.reference_value,
                                      self.time_margin, self.value_margin)
        return lower, upper

    def drawing_times(self, limit: int = 200_000) -> np.ndarray:
        """Times at which the tube's corners lie: the samples, the reference samples and those
        shifted by the time margin (within the checked span); thinned to about ``limit`` points."""
        if self.time is None or self.time.size == 0:
            return np.zeros(0)
        t_ref = self.reference_time
        dt = self.time_margin
        times = np.unique(np.concatenate([self.time, t_ref, t_ref - dt, t_ref + dt]))
        times = times[(times >= self.time[0]) & (times <= self.time[-1])]
        if times.size > limit:
            times = times[:: int(math.ceil(times.size / limit))]
        return times

    def to_dict(self) -> dict:
        """JSON-ready summary (arrays left out; non-finite numbers become ``None``)."""
        out = {}
        for item in fields(self):
            if item.name in self._ARRAYS:
                continue
            value = getattr(self, item.name)
            if isinstance(value, (float, np.floating)):
                value = float(value) if math.isfinite(value) else None
            elif isinstance(value, np.integer):
                value = int(value)
            elif isinstance(value, np.bool_):
                value = bool(value)
            out[item.name] = value
        return out

    def describe(self) -> str:
        """One line: why the signal failed (or how close it came)."""
        if self.message:
            return f"{self.name}: {self.message}"
        share = f"{self.n_outside} of {self.n_samples} samples outside ({_percent(self.fraction_outside)})"
        if self.passed:
            where = "" if self.worst_time is None else f", closest at t={_num(self.worst_time)} s"
            return f"{self.name}: inside the tube, tube use {_percent(self.tube_use)}{where}"
        return (f"{self.name}: {share}, worst {_num(self.max_excess)} outside the tube at "
                f"t={_num(self.worst_time)} s: result {_num(self.worst_value)}, tube "
                f"[{_num(self.worst_lower)}, {_num(self.worst_upper)}]")


@dataclass
class ComparisonReport:
    """All signal verdicts of one result-vs-reference comparison."""

    signals: list[SignalResult]
    result_name: str
    reference_name: str
    options: TubeOptions
    warnings: list[str] = field(default_factory=list)
    not_compared: list[str] = field(default_factory=list)
    plots: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(signal.passed for signal in self.signals)

    @property
    def failures(self) -> list[SignalResult]:
        return [signal for signal in self.signals if not signal.passed]

    def __getitem__(self, name: str) -> SignalResult:
        for signal in self.signals:
            if signal.name == name:
                return signal
        raise KeyError(name)

    def __iter__(self):
        return iter(self.signals)

    def __len__(self) -> int:
        return len(self.signals)

    def tube_description(self) -> str:
        o = self.options
        dt = self.signals[0].time_margin if self.signals else o.effective_time_margin(0.0)
        return (f"time margin {_num(dt)} s (max of {_num(o.time_margin)} s and "
                f"{_num(o.rel_time_margin)} x span), value margin {_num(o.value_margin)} x range "
                f"(floor {_num(o.abs_margin)})")

    def summary(self) -> str:
        """One line verdict."""
        n_fail = len(self.failures)
        verdict = "all signals inside the tube" if n_fail == 0 else \
            f"{n_fail} of {len(self.signals)} signals outside the tube"
        return f"{self.result_name} vs {self.reference_name}: {verdict}"

    def format_table(self) -> str:
        """A fixed-width table, one row per signal."""
        header = ("signal", "result", "outside", "max excess", "worst at t [s]", "tube use", "margin")
        rows = []
        for s in self.signals:
            rows.append((
                s.name,
                "pass" if s.passed else "FAIL",
                _percent(s.fraction_outside),
                ("0" if not s.n_outside else _num(s.max_excess) if math.isfinite(s.max_excess)
                 else "n/a"),  # NaN samples: the note under the table says where
                "-" if s.worst_time is None else _num(s.worst_time),
                _percent(s.tube_use) if math.isfinite(s.tube_use) else "n/a",
                _num(s.value_margin),
            ))
        widths = [max(len(str(row[i])) for row in [header] + rows) for i in range(len(header))]
        lines = ["  ".join(str(cell).ljust(width) if i == 0 else str(cell).rjust(width)
                           for i, (cell, width) in enumerate(zip(row, widths, strict=True))).rstrip()
                 for row in [header] + rows]
        lines.insert(1, "  ".join("-" * width for width in widths))
        notes = [s.describe() for s in self.signals if s.message]
        text = "\n".join(lines)
        if notes:
            text += "\n\n" + "\n".join(notes)
        return text

    def failure_message(self) -> str:
        """Readable multi-line text naming every failing signal, where and by how much."""
        lines = [f"{self.summary()} ({self.tube_description()})"]
        lines += [f"  {signal.describe()}" for signal in self.failures]
        lines += [f"  warning: {warning}" for warning in self.warnings]
        if self.plots:
            lines.append(f"  plots: {', '.join(self.plots)}")
        return "\n".join(lines)

    def __str__(self) -> str:
        text = f"{self.summary()}\n{self.tube_description()}\n\n{self.format_table()}"
        if self.warnings:
            text += "\n\n" + "\n".join(f"warning: {warning}" for warning in self.warnings)
        return text

    def to_dict(self) -> dict:
        return {
            "passed": self.passed,
            "result": self.result_name,
            "reference": self.reference_name,
            "tube": asdict(self.options),
            "n_signals": len(self.signals),
            "n_failed": len(self.failures),
            "signals": [signal.to_dict() for signal in self.signals],
            "not_compared": list(self.not_compared),
            "warnings": list(self.warnings),
            "plots": list(self.plots),
        }

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    def plot(self, directory: str | PathLike, *, failing_only: bool = True) -> list[Path]:
        """Write one PNG per failing signal (or per signal) into ``directory``; return the paths."""
        out_dir = Path(directory)
        out_dir.mkdir(parents=True, exist_ok=True)
        chosen = self.failures if failing_only else self.signals
        paths = [plot_signal(signal, out_dir / f"{_file_stem(signal.name)}.png") for signal in chosen]
        self.plots = [str(path) for path in paths]
        return paths


# --------------------------------------------------------------------------------------------------
# the tube


def _range_reduce(values: np.ndarray, start: np.ndarray, stop: np.ndarray, op, empty: float) -> np.ndarray:
    """``op``-reduce ``values[start[i]:stop[i]]`` for every i (``empty`` for an empty range).

    Sparse-table idea, one level at a time: after k halvings ``table[j]`` holds the reduction of
    ``values[j : j + 2**k]``, so a range of length L with ``2**k <= L < 2**(k+1)`` is covered by two
    overlapping blocks. Levels are built in turn and only the current one is kept: O(M log W) time,
    O(M) memory, no Python loop over samples.
    """
    out = np.full(start.shape, empty, dtype=float)
    length = stop - start
    nonempty = length > 0
    if not nonempty.any():
        return out
    level = np.zeros(start.shape, dtype=int)
    level[nonempty] = np.frexp(length[nonempty].astype(float))[1] - 1  # floor(log2(L)), exact
    table = values.astype(float, copy=True)
    k, top = 0, int(level[nonempty].max())
    while True:
        chosen = np.flatnonzero(nonempty & (level == k))
        if chosen.size:
            out[chosen] = op(table[start[chosen]], table[stop[chosen] - (1 << k)])
        if k == top:
            return out
        half = 1 << k
        table = op(table[:-half], table[half:])
        k += 1


def _window_envelope(t_ref: np.ndarray, y_ref: np.ndarray, t: np.ndarray, dt: float):
    """Exact min and max of the piecewise-linear reference over ``[t - dt, t + dt]``."""
    a, b = t - dt, t + dt
    at_a = np.interp(a, t_ref, y_ref)
    at_b = np.interp(b, t_ref, y_ref)
    start = np.searchsorted(t_ref, a, side="left")
    stop = np.searchsorted(t_ref, b, side="right")
    low = np.minimum(np.minimum(at_a, at_b), _range_reduce(y_ref, start, stop, np.minimum, np.inf))
    high = np.maximum(np.maximum(at_a, at_b), _range_reduce(y_ref, start, stop, np.maximum, -np.inf))
    return low, high


def _time_slack(t0: float, t1: float) -> float:
    """A nanosecond-scale allowance added to every time comparison.

    Two tools rarely print the same time stamp to the last bit (``0.1 * 3`` vs ``0.3``, times
    written with 12 digits); with a zero time margin an event at "the same" time must still meet.
    """
    return 1e-9 * max(1.0, abs(float(t0)), abs(float(t1)))


def _tube_at(t, y, t_ref, y_ref, dt: float, w: float):
    """Tube bounds at the samples, how far each sample lies outside the tube (0 inside, inf for
    NaN), and how far outside the bare window envelope (the part of the value margin used)."""
    low, high = _window_envelope(t_ref, y_ref, t, dt + _time_slack(t_ref[0], t_ref[-1]))
    lower, upper = low - w, high + w
    finite = np.isfinite(y)
    with np.errstate(invalid="ignore"):
        excess = np.where(finite, np.maximum(np.maximum(lower - y, y - upper), 0.0), np.inf)
        beyond_envelope = np.where(finite, np.maximum(np.maximum(low - y, y - high), 0.0), np.inf)
    return lower, upper, excess, beyond_envelope


def _as_vector(values, what: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise CosimError(f"{what} is not numeric; pass numbers") from None
    if array.ndim != 1:
        raise CosimError(f"{what} must be one-dimensional, got shape {array.shape}")
    return array


def _check_time(time: np.ndarray, what: str) -> None:
    if time.size and not np.isfinite(time).all():
        raise CosimError(f"{what} time contains NaN or infinity; every sample needs a finite time")
    backwards = np.flatnonzero(np.diff(time) < 0)
    if backwards.size:
        i = int(backwards[0]) + 1
        raise CosimError(f"{what} time goes backwards at sample {i} ({float(time[i - 1])!r} -> {float(time[i])!r}); "
                         f"samples must be in time order (repeated times at events are fine)")


def _checked_inputs(name: str, t_res, y_res, t_ref, y_ref) -> tuple[np.ndarray, ...]:
    """The four vectors, checked for matching lengths, a non-empty reference and ordered times."""
    t_res, y_res = _as_vector(t_res, f"{name}: result time"), _as_vector(y_res, f"{name}: result values")
    t_ref, y_ref = _as_vector(t_ref, f"{name}: reference time"), _as_vector(y_ref, f"{name}: reference values")
    if t_res.size != y_res.size:
        raise CosimError(f"{name}: result has {t_res.size} times but {y_res.size} values")
    if t_ref.size != y_ref.size:
        raise CosimError(f"{name}: reference has {t_ref.size} times but {y_ref.size} values")
    if t_ref.size == 0:
        raise CosimError(f"{name}: the reference has no samples; nothing to compare against")
    _check_time(t_res, f"{name}: result")
    _check_time(t_ref, f"{name}: reference")
    return t_res, y_res, t_ref, y_ref


def _coverage_messages(t_res, t, y, t0: float, t1: float, reach: float) -> list[str]:
    """Non-finite result values, and a result that starts too late or ends too early (by more than ``reach``)."""
    messages = []
    finite = np.isfinite(y)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        kinds = "NaN" if np.isnan(y[bad]).all() else "NaN or infinite"
        messages.append(f"the result is {kinds} at {bad.size} of {t.size} samples, first at "
                        f"t={_num(t[bad[0]])} s")
    if t_res[0] > t0 + reach:
        messages.append(f"the result starts at t={_num(t_res[0])} s, after the reference start "
                        f"t={_num(t0)} s")
    if t_res[-1] < t1 - reach:
        messages.append(f"the result ends at t={_num(t_res[-1])} s, before the reference end "
                        f"t={_num(t1)} s (did the run stop early?)")
    return messages


def _with_gap_points(t: np.ndarray, y: np.ndarray, t_ref: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The result samples plus its linear interpolation at the reference samples inside its gaps wider
    than the tube's window (2 dt), in time order.

    Around a sample the tube spans the reference over [t - dt, t + dt]; where the result's samples are
    further apart, the reference between them would be judged by nothing (a result recorded every second
    "passes" a bump it never shows). There the result is read as it is drawn: linearly between samples.
    A result on the reference's grid, or a finer one, is judged at its own samples only.
    """
    if t.size < 2:
        return t, y
    wide = np.flatnonzero(np.diff(t) > 2 * dt)
    if not wide.size:
        return t, y
    lo = np.searchsorted(t_ref, t[wide], side="right")
    hi = np.searchsorted(t_ref, t[wide + 1], side="left")
    extra = np.concatenate([t_ref[a:b] for a, b in zip(lo, hi, strict=True)]) if (hi > lo).any() else t_ref[:0]
    if not extra.size:
        return t, y
    times = np.concatenate([t, extra])
    order = np.argsort(times, kind="stable")
    return times[order], np.concatenate([y, np.interp(extra, t, y)])[order]


def _outside_messages(other_problems: bool, t, t_res, n_own: int, n_finite_outside: int, n_outside: int,
                      max_excess: float, worst: int | None, dt: float) -> list[str]:
    """What else a failed signal's message says: the violations beside NaN or coverage problems, and that
    (and why) it was judged between its own samples."""
    messages = []
    if other_problems and n_finite_outside:   # NaN or coverage problems plus real violations: say both
        messages.append(f"{n_finite_outside} of {t.size} samples outside the tube, worst "
                        f"{_num(max_excess)} at t={_num(t[worst])} s")
    if t.size > n_own and n_outside:
        messages.append(f"judged also between the result's samples (linearly, at {t.size - n_own} reference "
                        f"times): its samples are up to {_num(float(np.diff(t_res).max()))} s apart, more than "
                        f"the tube's window of {_num(2 * dt)} s; record the result more often (outputs.interval)")
    return messages


def _worst_sample(excess, outside, use, tube_use: float) -> tuple[int | None, float]:
    """Index of the worst sample (largest finite excess, else the fullest use of the tube) and its excess."""
    if outside.any():
        finite_excess = np.where(np.isfinite(excess), excess, -1.0)
        worst = int(np.argmax(finite_excess)) if (finite_excess > 0).any() else int(np.argmax(outside))
        return worst, float(excess[worst]) if np.isfinite(excess[worst]) else math.inf
    if tube_use > 0:
        return int(np.argmax(use)), 0.0
    return None, 0.0


def _failed(message: str, size: int, common: dict, **numbers) -> SignalResult:
    """A failed signal that could not be judged sample by sample (no overlap, a broken reference)."""
    base = dict(passed=False, n_samples=size, n_outside=size, fraction_outside=1.0,
                max_excess=math.inf, worst_time=None, worst_value=None, worst_lower=None, worst_upper=None,
                tube_use=math.inf, max_abs_error=math.inf, message=message, **common)
    base.update(numbers)
    return SignalResult(**base)


def compare_signals(t_res, y_res, t_ref, y_ref, *, name: str = "signal",
                    time_margin: float = TubeOptions.time_margin,
                    rel_time_margin: float = TubeOptions.rel_time_margin,
                    value_margin: float = TubeOptions.value_margin,
                    abs_margin: float = TubeOptions.abs_margin) -> SignalResult:
    """Check one result signal against the tube around one reference signal.

    Times must be non-decreasing (a repeated time stamp marks an event); the two signals may use
    different grids and lengths (gaps in the result wider than the tube's window are judged at the
    reference samples inside them, by linear interpolation). NaN or infinite result values fail the
    signal with a message saying where; so does a result that stops before (or starts after) the
    reference span. Result
    samples outside the reference span are not judged (the reference says nothing there), whatever
    the time margin: so widening a margin can never turn a pass into a fail.
    """
    options = TubeOptions(time_margin, rel_time_margin, value_margin, abs_margin)
    t_res, y_res, t_ref, y_ref = _checked_inputs(name, t_res, y_res, t_ref, y_ref)
    t0, t1 = float(t_ref[0]), float(t_ref[-1])
    dt, w = options.effective_time_margin(t1 - t0), options.effective_value_margin(y_ref)
    common = dict(name=name, time_margin=dt, value_margin=w, reference_time=t_ref, reference_value=y_ref)

    def verdict(message: str, **numbers) -> SignalResult:
        return _failed(message, int(t_res.size), common, **numbers)

    bad_ref = ~np.isfinite(y_ref)
    if bad_ref.any():
        first = float(t_ref[np.flatnonzero(bad_ref)[0]])
        return verdict(f"the reference is NaN or infinite at {int(bad_ref.sum())} samples, first at "
                       f"t={_num(first)} s; fix or regenerate the reference",
                       n_samples=0, n_outside=0, fraction_outside=0.0)

    slack = _time_slack(t0, t1)
    inside_span = (t_res >= t0 - slack) & (t_res <= t1 + slack)
    n_ignored = int(t_res.size - inside_span.sum())
    t, y = (t_res, y_res) if n_ignored == 0 else (t_res[inside_span], y_res[inside_span])
    if t.size == 0:
        where = "no samples" if t_res.size == 0 else \
            f"samples only in t=[{_num(t_res[0])}, {_num(t_res[-1])}] s"
        return verdict(f"the result has {where} within the reference span t=[{_num(t0)}, {_num(t1)}] s",
                       n_samples=0, n_outside=0, fraction_outside=1.0, n_ignored=n_ignored)

    messages = _coverage_messages(t_res, t, y, t0, t1, dt + slack)   # at the result's own samples
    (t, y), n_own = _with_gap_points(t, y, t_ref, dt), int(t.size)   # n_own: the result's own samples
    lower, upper, excess, beyond_envelope = _tube_at(t, y, t_ref, y_ref, dt, w)
    finite, outside = np.isfinite(y), excess > 0
    n_outside = int(outside.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        use = beyond_envelope / w if w > 0 else np.where(beyond_envelope > 0, np.inf, 0.0)
    tube_use = float(use.max())
    max_abs_error = float(np.abs(y - np.interp(t, t_ref, y_ref)).max()) if finite.all() else math.inf
    worst, max_excess = _worst_sample(excess, outside, use, tube_use)
    messages += _outside_messages(bool(messages), t, t_res, n_own, int((outside & finite).sum()), n_outside,
                                  max_excess, worst, dt)
    pick = (lambda a: None) if worst is None else (lambda a: float(a[worst]))
    return SignalResult(
        passed=n_outside == 0 and not messages, n_samples=int(t.size), n_outside=n_outside,
        fraction_outside=n_outside / t.size, max_excess=max_excess,
        worst_time=pick(t), worst_value=pick(y), worst_lower=pick(lower), worst_upper=pick(upper),
        tube_use=tube_use, max_abs_error=max_abs_error, n_ignored=n_ignored,
        message="; ".join(messages), time=t, value=y, **common)


# --------------------------------------------------------------------------------------------------
# files and frames


def _load(source, what: str, name_map: Mapping[str, str] | None) -> tuple[pd.DataFrame, str, list[str]]:
    """A frame with a float ``time`` column first, its display name, and warnings."""
    warnings: list[str] = []
    if not isinstance(source, (str, PathLike, pd.DataFrame)) and hasattr(source, "csv_path"):
        # a run's Result: its CSV (and sidecar) on disk, else (in memory, Parquet) its frame
        csv_file = source.csv_path is not None and Path(source.csv_path).suffix == ".csv"
        source = source.csv_path if csv_file else source.df.reset_index()
    if isinstance(source, (str, PathLike)) and Path(source).suffix == ".parquet":
        from cosim.results import Result
        source = Result(source).df.reset_index()
    if isinstance(source, np.ndarray) and source.dtype.names:
        names = source.dtype.names
        if any(source[name].ndim > 1 for name in names):
            raise CosimError(f"{what}: structured array has array-valued fields; pass scalar fields only")
        source = pd.DataFrame({name: source[name] for name in names})
    if isinstance(source, pd.DataFrame):
        frame = _frame_with_time(source, what)
        label = str(source.attrs.get("source", f"<{what} DataFrame>"))
    elif isinstance(source, (str, PathLike)):
        frame = read_csv(source, keep_text=True)
        label = str(source)
        warnings += _sidecar_warnings(Path(source), what)
    else:
        raise CosimError(f"{what}: expected a CSV path, a pandas DataFrame, a structured array or a run "
                         f"Result, got {type(source).__name__}")
    text_columns = dict(frame.attrs.get("text_columns", {}))
    frame = apply_name_map(frame, name_map, source=label)
    renamed = dict(name_map or {})
    frame.attrs["text_columns"] = {renamed.get(name, name): message for name, message in text_columns.items()}
    return frame, label, warnings


def _frame_with_time(frame: pd.DataFrame, what: str) -> pd.DataFrame:
    columns = {str(column): column for column in frame.columns}
    lowered = {name.lower(): name for name in columns}
    if "time" in lowered:
        time_name = columns[lowered["time"]]
        out = frame.reset_index(drop=True)
        out = out[[time_name] + [c for c in out.columns if c != time_name]]
        out = out.rename(columns={time_name: TIME})
    elif frame.index.name is not None and str(frame.index.name).lower() in ("time", "t") or (
            frame.index.name is None and pd.api.types.is_float_dtype(frame.index)):
        out = frame.copy()
        out.index.name = None
        out.insert(0, TIME, frame.index.to_numpy(dtype=float))
        out = out.reset_index(drop=True)
    else:
        shown = ", ".join(list(columns)[:6])
        raise CosimError(f"{what}: DataFrame has no time column or time index (columns: {shown}); "
                         f"add a 'time' column or set the index to time")
    out.columns = [str(column) for column in out.columns]
    text_columns = {}
    for column in out.columns:
        if not pd.api.types.is_numeric_dtype(out[column]) and not pd.api.types.is_bool_dtype(out[column]):
            try:
                out[column] = pd.to_numeric(out[column])
            except (TypeError, ValueError):
                if column == TIME:
                    raise CosimError(f"{what}: the time column is not numeric; every sample needs a time") from None
                text_columns[column] = f"{what}: column '{column}' is not numeric"
    out.attrs["text_columns"] = text_columns
    return out


def _sidecar_warnings(csv_path: Path, what: str) -> list[str]:
    sidecar = csv_path.with_suffix(".json")
    if not sidecar.is_file():
        return []
    try:
        meta = json.loads(sidecar.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    if isinstance(meta, dict) and meta.get("complete") is False:
        reason = meta.get("error") or meta.get("reason") or meta.get("message")
        return [f"{what} {csv_path} is marked incomplete in {sidecar.name}"
                + (f": {reason}" if isinstance(reason, str) and reason else "")]
    return []


def _select(reference_names: list[str], patterns: Sequence[str] | None, reference_label: str) -> list[str]:
    if patterns is None:
        chosen = list(reference_names)
        if not chosen:
            raise CosimError(f"{reference_label} has no signal columns besides time; nothing to compare")
    else:
        if isinstance(patterns, str):
            patterns = [patterns]
        chosen, unmatched = [], []
        for pattern in patterns:
            hits = [name for name in reference_names if fnmatch.fnmatchcase(name, pattern)]
            if not hits:
                unmatched.append(pattern)
            chosen += [name for name in hits if name not in chosen]
        if unmatched:
            problems = []
            for pattern in unmatched:
                close = difflib.get_close_matches(pattern, reference_names, n=3)
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                problems.append(f"'{pattern}'{hint}")
            raise CosimError(f"signal pattern {', '.join(problems)} matches no column of "
                             f"{reference_label}; check the name or the glob")
    return chosen


def _check_present(chosen: list[str], result_names: list[str], result_label: str) -> None:
    missing = [name for name in chosen if name not in result_names]
    if missing:
        parts = []
        for name in missing[:5]:
            close = difflib.get_close_matches(name, result_names, n=1)
            parts.append(f"'{name}'" + (f" (closest: '{close[0]}')" if close else ""))
        more = f" and {len(missing) - 5} more" if len(missing) > 5 else ""
        raise CosimError(f"{result_label} lacks {len(missing)} reference signal(s): {', '.join(parts)}"
                         f"{more}; rename with --map OLD=NEW (name_map=) or limit with --signals")


def _refuse_text(chosen: list[str], *frames: pd.DataFrame) -> None:
    """A compared signal must be numeric; text columns outside the comparison are fine."""
    for frame in frames:
        text = frame.attrs.get("text_columns", {})
        for name in chosen:
            if name in text:
                raise CosimError(f"{text[name]}; signal '{name}' cannot be compared: leave it out with "
                                 f"--signals (signals=[...]) or fix the column")


def compare_results(result, reference, signals: Sequence[str] | str | None = None,
                    name_map: Mapping[str, str] | None = None, *,
                    signal_options: Mapping[str, Mapping[str, float]] | None = None,
                    **tube_options) -> ComparisonReport:
    """Compare every reference signal (or those matching the ``signals`` globs) with the result.

    ``result`` and ``reference`` are CSV paths (read leniently, see :mod:`cosim.csvread`),
    DataFrames with a ``time`` column or a time index, NumPy structured arrays with a ``time``
    field (FMPy's result type), or a run's ``Result`` (anything with a ``csv_path``).
    ``name_map`` (``{"old": "new"}``) renames columns in both, so a signal named differently by
    another tool can be matched. Tube options are the fields of :class:`TubeOptions`; an unknown
    keyword is a ``TypeError``. ``signal_options`` overrides them per signal:
    ``{"plant.bump_*": {"value_margin": 0.05}}`` (the first matching glob wins).
    """
    options = TubeOptions(**tube_options)
    per_signal = []
    for pattern, overrides in (signal_options or {}).items():
        unknown = set(overrides) - {item.name for item in fields(TubeOptions)}
        if unknown:
            raise TypeError(f"signal_options[{pattern!r}]: unknown tube option(s) {sorted(unknown)}; "
                            f"use {[item.name for item in fields(TubeOptions)]}")
        per_signal.append((pattern, TubeOptions(**{**asdict(options), **overrides})))

    res, res_label, warnings = _load(result, "result", name_map)
    ref, ref_label, ref_warnings = _load(reference, "reference", name_map)
    warnings += ref_warnings
    result_names = [c for c in res.columns if c != TIME]
    reference_names = [c for c in ref.columns if c != TIME]
    chosen = _select(reference_names, signals, ref_label)
    _refuse_text(chosen, ref)
    _check_present(chosen, result_names, res_label)
    _refuse_text(chosen, res)
    for pattern, _ in per_signal:
        if not any(fnmatch.fnmatchcase(name, pattern) for name in chosen):
            warnings.append(f"signal_options pattern {pattern!r} matches no compared signal")

    t_res = res[TIME].to_numpy(dtype=float)
    t_ref = ref[TIME].to_numpy(dtype=float)
    verdicts = []
    for name in chosen:
        tube = next((o for pattern, o in per_signal if fnmatch.fnmatchcase(name, pattern)), options)
        verdicts.append(compare_signals(t_res, res[name].to_numpy(dtype=float), t_ref,
                                        ref[name].to_numpy(dtype=float), name=name, **asdict(tube)))

    if t_ref.size and t_res.size and verdicts:
        dt = min(v.time_margin for v in verdicts)
        if t_res[-1] > t_ref[-1] + dt or t_res[0] < t_ref[0] - dt:
            warnings.append(f"the result spans t=[{_num(t_res[0])}, {_num(t_res[-1])}] s, the reference "
                            f"t=[{_num(t_ref[0])}, {_num(t_ref[-1])}] s; result samples outside the "
                            f"reference span were not compared")
    not_compared = [name for name in result_names if name not in chosen]
    return ComparisonReport(signals=verdicts, result_name=res_label, reference_name=ref_label,
                            options=options, warnings=warnings, not_compared=not_compared)


UPDATE_ENV = "COSIM_UPDATE_REFERENCES"


def assert_results_match(result, reference, signals: Sequence[str] | str | None = None,
                         name_map: Mapping[str, str] | None = None, *,
                         plot_dir: str | PathLike | None = None, update: bool | None = None,
                         signal_options: Mapping[str, Mapping[str, float]] | None = None,
                         **tube_options) -> ComparisonReport | None:
    """For tests: compare and raise ``AssertionError`` naming every failing signal, time and size.

    With ``plot_dir`` a PNG per failing signal is written there (and named in the message).
    Returns the report when everything passes.

    Regenerating a reference is deliberate: with ``update=True`` (or the environment variable
    ``COSIM_UPDATE_REFERENCES=1``, e.g. ``COSIM_UPDATE_REFERENCES=1 pytest tests/test_x.py``) the
    result is written to the reference path instead of compared, and ``None`` is returned. A
    missing reference file is an error that says how to create it.
    """
    if update is None:
        update = os.environ.get(UPDATE_ENV, "").strip().lower() in ("1", "true", "yes")
    if isinstance(reference, (str, PathLike)):
        if update:
            _write_reference(result, Path(reference), name_map)
            return None
        if not Path(reference).exists():
            raise CosimError(f"reference {reference} does not exist; create it deliberately with "
                             f"{UPDATE_ENV}=1 (or update=True) and review it before committing")
    elif update:
        raise CosimError("update=True needs the reference as a file path to write to")
    report = compare_results(result, reference, signals=signals, name_map=name_map,
                             signal_options=signal_options, **tube_options)
    if not report.passed:
        if plot_dir is not None:
            report.plot(plot_dir)
        raise AssertionError(report.failure_message())
    return report


def _write_reference(result, path: Path, name_map: Mapping[str, str] | None) -> None:
    """Our CSV format: one header row, time first, shortest round-trip floats."""
    frame, _, _ = _load(result, "result", name_map)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(path.name + ".tmp")
    frame.to_csv(temporary, index=False)  # pandas writes repr-exact floats
    temporary.replace(path)


# --------------------------------------------------------------------------------------------------
# plots


def plot_signal(signal: SignalResult, path: str | PathLike) -> Path:
    """Write a PNG: reference, tube bounds, result, violations marked, worst point circled.

    A failing signal gets a second panel zoomed on its worst point, where a shifted event or a
    short spike is visible at all.
    """
    from matplotlib.figure import Figure  # Agg canvas, no pyplot state, no display needed

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    zoom = (not signal.passed and signal.worst_time is not None and signal.time is not None
            and signal.time.size > 1)
    figure = Figure(figsize=(9, 7.5 if zoom else 4.8), dpi=100, layout="constrained")
    panels = figure.subplots(2, 1) if zoom else [figure.add_subplot()]
    for number, axes in enumerate(panels):
        _draw_signal(axes, signal, legend=number == 0)
        axes.set_xlabel("time [s]")
        axes.set_ylabel(signal.name)
        axes.grid(True, alpha=0.3)
    status = "pass" if signal.passed else "FAIL"
    panels[0].set_title(f"{signal.name}: {status}, {_percent(signal.fraction_outside)} of samples outside; "
                        f"margins dt={_num(signal.time_margin)} s, w={_num(signal.value_margin)}",
                        fontsize=10)
    if signal.message:
        panels[0].text(0.01, 0.01, signal.message, transform=panels[0].transAxes, fontsize=8,
                       color="tab:red", va="bottom", wrap=True)
    if zoom:
        t = signal.time
        span = float(t[-1] - t[0])
        half = max(10 * signal.time_margin, 0.02 * span, 5 * float(np.median(np.diff(t))) if t.size > 1 else 0)
        worst = cast(float, signal.worst_time)   # (zoom only with a worst point)
        lo, hi = worst - half, worst + half
        axes = panels[1]
        axes.set_xlim(lo, hi)
        window = (t >= lo) & (t <= hi)
        lower, upper, _ = signal.tube()
        values = np.concatenate([lower[window], upper[window], signal.value[window]])
        ref_window = (signal.reference_time >= lo) & (signal.reference_time <= hi)
        values = np.concatenate([values, signal.reference_value[ref_window]])
        values = values[np.isfinite(values)]
        if values.size:
            pad = 0.1 * max(float(values.max() - values.min()), signal.value_margin, 1e-300)
            axes.set_ylim(values.min() - pad, values.max() + pad)
        axes.set_title(f"zoom on the worst point, t={_num(signal.worst_time)} s: {_num(signal.max_excess)} "
                       f"outside the tube", fontsize=9)
    figure.savefig(path)
    return path


def _draw_signal(axes, signal: SignalResult, *, legend: bool) -> None:
    if signal.reference_time is not None:
        axes.plot(signal.reference_time, signal.reference_value, color="black", lw=1.2, label="reference")
    if signal.time is not None and signal.time.size:
        _, _, outside = signal.tube()
        fine = signal.drawing_times()
        lower, upper = signal.tube_bounds(fine)
        axes.plot(fine, lower, color="tab:green", lw=0.8, ls="--", label="tube lower")
        axes.plot(fine, upper, color="tab:green", lw=0.8, ls="--", label="tube upper")
        axes.fill_between(fine, lower, upper, color="tab:green", alpha=0.12, lw=0)
        axes.plot(signal.time, signal.value, color="tab:blue", lw=1.0, label="result")
        if outside.any():
            bad_t = signal.time[outside]
            bad_y = signal.value[outside]
            shown = np.isfinite(bad_y)
            axes.plot(bad_t[shown], bad_y[shown], "x", color="tab:red", ms=6,
                      label=f"outside ({signal.n_outside})")
            for t_nan in bad_t[~shown][:200]:
                axes.axvline(t_nan, color="tab:red", lw=0.5, alpha=0.5)
        if signal.worst_time is not None and signal.worst_value is not None and not signal.passed \
                and math.isfinite(signal.worst_value):
            axes.plot([signal.worst_time], [signal.worst_value], "o", mfc="none", mec="tab:red", ms=12,
                      label=f"worst at t={_num(signal.worst_time)} s")
    if legend:
        axes.legend(loc="best", fontsize=8)


def _file_stem(name: str) -> str:
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._")
    return stem or "signal"


# --------------------------------------------------------------------------------------------------
# formatting


def _num(value) -> str:
    if value is None:
        return "-"
    value = float(value)
    if not math.isfinite(value):
        return str(value)
    return f"{value:.6g}"


def _percent(fraction: float) -> str:
    if not math.isfinite(fraction):
        return "inf"
    if fraction == 0:
        return "0%"
    percent = 100.0 * fraction
    return f"{percent:.3g}%" if percent < 10 else f"{percent:.0f}%"


# --------------------------------------------------------------------------------------------------
# command line: `cosim compare`


def register(subparsers) -> argparse.ArgumentParser:
    """Add the ``compare`` subcommand to an ``argparse`` subparsers object."""
    parser = subparsers.add_parser(
        "compare",
        help="compare a result CSV with a reference CSV inside a tolerance tube",
        description=(
            "Compare RESULT.csv with REFERENCE.csv: every reference signal (or those matching "
            "--signals) must stay inside a tube around the reference (time margin for events, value "
            "margin relative to the signal's range). Exit 0: all inside; 1: some outside; 2: bad input."),
    )
    parser.add_argument("result", metavar="RESULT.csv", help="the result to check")
    parser.add_argument("reference", metavar="REFERENCE.csv", help="the reference it must match")
    parser.add_argument("--signals", nargs="+", action="extend", metavar="GLOB",
                        help="compare only reference columns matching these globs (default: all)")
    defaults = TubeOptions()
    for name, (flag, metavar, text) in _TUBE_HELP.items():
        parser.add_argument(flag, dest=name, type=float, metavar=metavar, default=getattr(defaults, name),
                            help=f"{text} (default: {getattr(defaults, name):g})")
    parser.add_argument("--map", nargs="+", action="extend", metavar="OLD=NEW", default=None,
                        help="rename column OLD to NEW in both files before matching")
    parser.add_argument("--plot", metavar="DIR", help="write one PNG per failing signal into DIR")
    parser.add_argument("--json", action="store_true", help="print a machine-readable JSON report")
    parser.set_defaults(func=run)
    return parser


def _parse_map(items: Iterable[str] | None) -> dict[str, str]:
    mapping: dict[str, str] = {}
    for item in items or []:
        old, sep, new = item.partition("=")
        if not sep or not old.strip() or not new.strip():
            raise CosimError(f"--map {item!r} is not OLD=NEW; write e.g. --map body.z=plant.z")
        mapping[old.strip()] = new.strip()
    return mapping


def run(args: argparse.Namespace) -> int:
    """Run ``cosim compare``: print the table (or JSON), return 0 when all pass, 1 otherwise."""
    tube = {name: getattr(args, name) for name in _TUBE_HELP}
    report = compare_results(args.result, args.reference, signals=args.signals,
                             name_map=_parse_map(args.map), **tube)
    if args.plot:
        report.plot(args.plot)
    if args.json:
        print(report.to_json())
    else:
        print(report)
        if report.plots:
            print(f"\nplots: {len(report.plots)} written to {args.plot}")
    if args.json and report.warnings:
        for warning in report.warnings:
            print(f"warning: {warning}", file=sys.stderr)
    return 0 if report.passed else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Standalone entry (``python -m cosim.compare ...``) with the same exit codes as ``cosim``."""
    parser = argparse.ArgumentParser(prog="cosim")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["compare", *(sys.argv[1:] if argv is None else argv)])
    try:
        return args.func(args)
    except CosimError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
