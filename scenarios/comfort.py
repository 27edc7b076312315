"""ISO 2631-1 whole-body vibration weightings and comfort measures (RCI, r.m.s., VDV, MTVV).

The weightings are built from the analog definition of ISO 2631-1 Annex A (parameters as in ISO 8041,
docs/assumptions.md §2.1) so that every number can be re-derived from one table; the digital filters are
per-section pre-warped bilinear biquads (docs/assumptions.md §2.3, option 1), which also suit a streaming/FMU
evaluator. All signals are uniformly sampled numpy arrays; time runs along the last axis.
"""

from __future__ import annotations

import ctypes
import functools
import logging
import math
from pathlib import Path
from typing import Literal, NamedTuple, Sequence

import numpy as np
import scipy.fft
import scipy.signal as sg

__all__ = [
    "WEIGHTINGS",
    "K_FACTORS",
    "WeightingParameters",
    "analog_sections",
    "weighting_response",
    "weighting_magnitude",
    "weighting_sos",
    "apply_weighting",
    "WeightingFilter",
    "rms",
    "running_rms",
    "vdv",
    "mtvv",
    "crest_factor",
    "vibration_total_value",
    "rci",
    "welch_psd",
    "band_rms",
    "weighted_rms_from_psd",
]


class WeightingParameters(NamedTuple):
    """One row of the ISO 8041 / ISO 2631-1 Annex A table; ``None`` stands for an infinite frequency."""

    f1: float
    f2: float
    f3: float | None
    f4: float | None
    q4: float | None
    f5: float | None
    q5: float | None
    f6: float | None
    q6: float | None
    k: float


# [src: ISO 8041 parameter table as reproduced in the Larson Davis HVM200 manual and E. Zechmann's
# whole_body_filter.m; transcribed in docs/assumptions.md §2.1]. Wb is from ISO 2631-4 (rail), same source.
WEIGHTINGS: dict[str, WeightingParameters] = {
    "Wk": WeightingParameters(0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91, 1.0),
    "Wd": WeightingParameters(0.4, 100.0, 2.0, 2.0, 0.63, None, None, None, None, 1.0),
    "We": WeightingParameters(0.4, 100.0, 1.0, 1.0, 0.63, None, None, None, None, 1.0),
    "Wc": WeightingParameters(0.4, 100.0, 8.0, 8.0, 0.63, None, None, None, None, 1.0),
    "Wj": WeightingParameters(0.4, 100.0, None, None, None, 3.75, 0.91, 5.32, 0.91, 1.0),
    "Wf": WeightingParameters(0.08, 0.63, None, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80, 1.0),
    "Wb": WeightingParameters(0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.9, 4.0, 0.95, 1.024),
}

# Multiplying factors k (x, y, z) of ISO 2631-1 clauses 7 and 8 [src: ISO 2631-1 values as coded in
# Zechmann's whole_body_filter.m, transcribed in docs/assumptions.md §2.4]. Rotational factors are in m/rad.
K_FACTORS: dict[str, tuple[float, float, float]] = {
    "seated_health": (1.4, 1.4, 1.0),
    "seated_comfort": (1.0, 1.0, 1.0),
    "seated_comfort_rotational": (0.63, 0.4, 0.2),
    "seated_comfort_backrest": (0.8, 0.5, 0.4),
    "seated_comfort_feet": (0.25, 0.25, 0.4),
    "standing_comfort": (1.0, 1.0, 1.0),
}

# Band-limiting filters are second-order Butterworth (ISO 2631-1 Annex A): Q1 = Q2 = 1/sqrt(2).
_Q_BAND = 1.0 / math.sqrt(2.0)


def _params(name: str) -> WeightingParameters:
    try:
        return WEIGHTINGS[name]
    except KeyError:
        raise ValueError(
            f"unknown weighting {name!r}; expected one of {', '.join(WEIGHTINGS)}"
        ) from None


def analog_sections(name: str) -> tuple[list[tuple[np.ndarray, np.ndarray, float]], float]:
    """Return the analog biquads ``(b, a, f_prewarp)`` of a weighting, and its gain K.

    Keeping the factors separate (rather than one polynomial) lets each be pre-warped at its own
    characteristic frequency when digitised, which is what keeps the IIR close to the analog curve.
    Polynomials are in descending powers of s; every section is padded to second order.
    """
    p = _params(name)
    w = lambda f: 2.0 * math.pi * f  # noqa: E731 - local shorthand
    sections: list[tuple[np.ndarray, np.ndarray, float]] = [
        # band-limiting high-pass  s^2 / (s^2 + w1 s/Q1 + w1^2)
        (np.array([1.0, 0.0, 0.0]), np.array([1.0, w(p.f1) / _Q_BAND, w(p.f1) ** 2]), p.f1),
        # band-limiting low-pass  w2^2 / (s^2 + w2 s/Q2 + w2^2)
        (np.array([0.0, 0.0, w(p.f2) ** 2]), np.array([1.0, w(p.f2) / _Q_BAND, w(p.f2) ** 2]), p.f2),
    ]
    if p.f4 is not None:
        # acceleration-velocity transition (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2), scaled by w4^2;
        # f3 = inf drops the numerator's s term (Wf).
        w4 = w(p.f4)
        num_s = 0.0 if p.f3 is None else w4**2 / w(p.f3)
        sections.append(
            (np.array([0.0, num_s, w4**2]), np.array([1.0, w4 / p.q4, w4**2]), p.f4)
        )
    if p.f5 is not None:
        assert p.q5 is not None and p.f6 is not None and p.q6 is not None   # an upward step has all four
        # upward step (s^2 + w5 s/Q5 + w5^2) / (s^2 + w6 s/Q6 + w6^2): unity gain at high frequency,
        # (f5/f6)^2 at DC. Normalising its DC gain to 1 instead is the classic Wk(1 Hz) = 0.97 bug.
        w5, w6 = w(p.f5), w(p.f6)
        sections.append(
            (
                np.array([1.0, w5 / p.q5, w5**2]),
                np.array([1.0, w6 / p.q6, w6**2]),
                math.sqrt(p.f5 * p.f6),
            )
        )
    return sections, p.k


def weighting_response(name: str, f: np.ndarray | float) -> np.ndarray:
    """Complex analog response W(j 2 pi f); the reference every digital form is checked against."""
    f = np.asarray(f, dtype=float)
    s = 2j * math.pi * f
    sections, k = analog_sections(name)
    h = np.full(f.shape, k, dtype=complex)
    for b, a, _ in sections:
        h *= np.polyval(b, s) / np.polyval(a, s)
    return h


def weighting_magnitude(name: str, f: np.ndarray | float) -> np.ndarray:
    """|W(j 2 pi f)| of weighting ``name`` (``"Wk"``, ``"Wd"``, ...) at frequencies ``f`` in Hz."""
    return np.abs(weighting_response(name, f))


def weighting_sos(name: str, fs: float) -> np.ndarray:
    """Digital weighting as second-order sections for ``scipy.signal.sosfilt`` at sample rate ``fs``.

    Each analog section goes through the bilinear transform pre-warped at its own characteristic
    frequency (f1, f2, f4, sqrt(f5 f6)); at fs = 1 kHz this stays within 0.1 dB of the analog curve
    up to 63 Hz (docs/assumptions.md §2.3). The gain K sits in the first section. Designed once per
    (weighting, rate) and copied out: a parameter study evaluates thousands of runs at the same rate.
    """
    return _weighting_sos(name, float(fs)).copy()


@functools.lru_cache(maxsize=64)
def _weighting_sos(name: str, fs: float) -> np.ndarray:
    if fs <= 0:
        raise ValueError(f"sample rate must be positive, got {fs}")
    sections, k = analog_sections(name)
    rows = []
    for b, a, fc in sections:
        if fc >= fs / 2:
            raise ValueError(
                f"{name}: section frequency {fc} Hz is not below the Nyquist frequency {fs / 2} Hz; "
                "resample to a higher rate (>= 500 Hz recommended)"
            )
        fs_warped = math.pi * fc / math.tan(math.pi * fc / fs)
        bz, az = sg.bilinear(b, a, fs=fs_warped)
        bz = np.pad(bz, (3 - len(bz), 0))
        az = np.pad(az, (3 - len(az), 0))
        rows.append(np.r_[bz / az[0], az / az[0]])
    sos = np.array(rows)
    sos[0, :3] *= k
    return sos


def apply_weighting(
    name: str,
    signal: np.ndarray,
    fs: float,
    *,
    method: Literal["iir", "fft"] = "iir",
    axis: int = -1,
) -> np.ndarray:
    """Frequency-weight an acceleration signal sampled at ``fs``.

    ``"iir"`` (default) is the causal pre-warped filter, the same thing a streaming evaluator does; the
    first few seconds carry the 0.4 Hz high-pass transient, so discard them. ``"fft"`` multiplies by the
    exact complex W(j 2 pi f) after zero-padding to twice the length (offline, no warping, acausal
    wrap-around kept small by the padding).
    """
    x = np.asarray(signal, dtype=float)
    if method == "iir":
        return sg.sosfilt(weighting_sos(name, fs), x, axis=axis)
    if method == "fft":
        n = x.shape[axis]
        nfft = scipy.fft.next_fast_len(2 * n, real=True)
        spectrum = np.fft.rfft(x, n=nfft, axis=axis)
        h = weighting_response(name, np.fft.rfftfreq(nfft, d=1.0 / fs))
        shape = [1] * x.ndim
        shape[axis] = h.size
        y = np.fft.irfft(spectrum * h.reshape(shape), n=nfft, axis=axis)
        return np.take(y, np.arange(n), axis=axis)
    raise ValueError(f"method must be 'iir' or 'fft', got {method!r}")


WEIGHTING_SOURCE = Path(__file__).with_name("weighting.c")
#: no fused multiply-add: the compiled filter gives scipy.signal.sosfilt's floats
WEIGHTING_CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror"]


@functools.lru_cache(maxsize=1)
def _weighting_library() -> ctypes.CDLL | None:
    """weighting.c, compiled once per machine; None (the same results through scipy) without a compiler."""
    try:
        from cosim.native import compile_shared
        lib = ctypes.CDLL(str(compile_shared(WEIGHTING_SOURCE, "weighting", WEIGHTING_CFLAGS, subdir="weighting")))
    except Exception as exc:   # noqa: BLE001 - no gcc, no writable cache: scipy filters the same floats, slower
        logging.getLogger("scenarios").warning("compiled comfort weighting unavailable (%s); using scipy", exc)
        return None
    lib.weight_signals.restype = None
    lib.weight_signals.argtypes = [ctypes.c_size_t, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p,
                                   ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    return lib


def apply_weightings(signals: Sequence[tuple[str, np.ndarray]], fs: float) -> list[np.ndarray]:
    """``apply_weighting(name, x, fs)`` (IIR) of several 1-D signals of one length and rate, in one compiled
    pass over them (weighting.c): the same floats, a fraction of the time a parameter study spent on it."""
    xs = [np.ascontiguousarray(x, dtype=float) for _, x in signals]
    lib = _weighting_library()
    if lib is None or not xs or not xs[0].size or any(x.ndim != 1 or x.size != xs[0].size for x in xs):
        return [apply_weighting(name, x, fs) for (name, _), x in zip(signals, xs, strict=True)]
    sos = [_weighting_sos(name, float(fs)) for name, _ in signals]
    flat = np.ascontiguousarray(np.concatenate([s.ravel() for s in sos]))
    counts = np.array([len(s) for s in sos], dtype=np.uintp)
    ys = [np.empty_like(x) for x in xs]
    state = np.zeros(2 * int(counts.sum()))
    pointers = ctypes.c_void_p * len(xs)
    lib.weight_signals(len(xs), xs[0].size, flat.ctypes.data, counts.ctypes.data,
                       pointers(*[x.ctypes.data for x in xs]), pointers(*[y.ctypes.data for y in ys]), state.ctypes.data)
    return ys


class WeightingFilter:
    """Stateful IIR weighting for data that arrives in chunks (a live-metrics observer, an evaluator
    component): feeding the chunks one after another gives exactly ``apply_weighting(..., "iir")``."""

    def __init__(self, name: str, fs: float) -> None:
        self.name = name
        self.fs = float(fs)
        self.sos = weighting_sos(name, fs)
        self._state = np.zeros((self.sos.shape[0], 2))

    def reset(self) -> None:
        """Forget the past input (zero initial state), e.g. between runs."""
        self._state[:] = 0.0

    def __call__(self, chunk: np.ndarray) -> np.ndarray:
        y, self._state = sg.sosfilt(self.sos, np.asarray(chunk, dtype=float), zi=self._state)
        return y


def rms(signal: np.ndarray, axis: int = -1) -> np.ndarray:
    """Root mean square, the ISO 2631-1 basic evaluation method (valid for crest factor <= 9)."""
    x = np.asarray(signal, dtype=float)
    return np.sqrt(np.mean(x * x, axis=axis))


def running_rms(
    weighted: np.ndarray,
    fs: float,
    tau: float = 1.0,
    *,
    kind: Literal["linear", "exponential"] = "linear",
) -> np.ndarray:
    """Running r.m.s. of a weighted signal (ISO 2631-1 eq. 4 linear window, or ISO 8041 exponential).

    The linear form averages a_w^2 over the last ``tau`` seconds (shorter at the start of the record);
    the exponential form is a first-order low-pass of a_w^2 with time constant ``tau``.
    """
    x = np.asarray(weighted, dtype=float)
    if x.ndim != 1:
        raise ValueError("running_rms expects a 1-D signal")
    sq = x * x
    if kind == "linear":
        m = max(1, int(round(tau * fs)))
        csum = np.concatenate(([0.0], np.cumsum(sq)))
        idx = np.arange(1, sq.size + 1)
        lo = np.maximum(idx - m, 0)
        return np.sqrt((csum[idx] - csum[lo]) / (idx - lo))
    if kind == "exponential":
        alpha = 1.0 - math.exp(-1.0 / (tau * fs))
        mean_sq = sg.lfilter([alpha], [1.0, alpha - 1.0], sq)
        return np.sqrt(mean_sq)
    raise ValueError(f"kind must be 'linear' or 'exponential', got {kind!r}")


def mtvv(
    weighted: np.ndarray,
    fs: float,
    tau: float = 1.0,
    *,
    kind: Literal["linear", "exponential"] = "linear",
    full_window_only: bool = True,
) -> float:
    """Maximum transient vibration value: the peak of the running r.m.s. (tau = 1 s, ISO 2631-1 6.3.1).

    With ``full_window_only`` (linear kind) the first ``tau`` seconds, where the window is still
    filling, are left out so a single early sample cannot dominate.
    """
    m = max(1, int(round(tau * fs)))
    x = np.asarray(weighted, dtype=float)
    if kind == "linear" and full_window_only and x.ndim == 1 and x.size >= m:
        # the full windows only: running_rms(...)[m - 1:] without the filling part, and the square root of
        # the largest mean square (sqrt is monotone and correctly rounded: the same float)
        csum = np.concatenate(([0.0], np.cumsum(x * x)))
        return float(np.sqrt(np.max((csum[m:] - csum[:-m]) / m)))
    r = running_rms(x, fs, tau, kind=kind)
    if kind == "linear" and full_window_only and r.size >= m:
        r = r[m - 1 :]
    return float(np.max(r))


def vdv(weighted: np.ndarray, fs: float, axis: int = -1) -> np.ndarray:
    """Vibration dose value (integral of a_w^4 dt)^(1/4), m/s^1.75; sensitive to shocks, unlike r.m.s."""
    x2 = np.square(np.asarray(weighted, dtype=float))
    return np.sum(x2 * x2, axis=axis) ** 0.25 / fs**0.25   # x**4 would call pow() per sample: 10x slower


def crest_factor(weighted: np.ndarray, axis: int = -1) -> np.ndarray:
    """Peak over r.m.s. of a weighted signal; above 9 the r.m.s. method understates shocks (ISO 2631-1)."""
    x = np.asarray(weighted, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.max(np.abs(x), axis=axis) / rms(x, axis=axis)  # nan for an all-zero signal


def vibration_total_value(
    a_wx: float, a_wy: float, a_wz: float, k: tuple[float, float, float] = (1.0, 1.0, 1.0)
) -> float:
    """Combine per-axis weighted r.m.s. values: sqrt(sum k_i^2 a_wi^2) (ISO 2631-1 eq. 9)."""
    kx, ky, kz = k
    return float(math.sqrt((kx * a_wx) ** 2 + (ky * a_wy) ** 2 + (kz * a_wz) ** 2))


def _window_slice(n: int, fs: float, window: tuple[float, float] | None, discard: float) -> slice:
    """Sample range of an evaluation window given in seconds from the first sample."""
    if window is None:
        start = int(round(discard * fs))
        stop = n
    else:
        t0, t1 = window
        if t1 <= t0:
            raise ValueError(f"window end {t1} must be after its start {t0}")
        start = int(round(t0 * fs))
        stop = min(n, int(round(t1 * fs)) + 1)
    if start < 0 or start >= stop:
        raise ValueError(
            f"evaluation window selects no samples (record has {n} samples at {fs} Hz = "
            f"{n / fs:.3f} s)"
        )
    return slice(start, stop)


def rci(
    a_x: np.ndarray | None,
    a_y: np.ndarray | None,
    a_z: np.ndarray | None,
    fs: float,
    *,
    window: tuple[float, float] | None = None,
    discard: float = 5.0,
    k: tuple[float, float, float] = (1.0, 1.0, 1.0),
    method: Literal["iir", "fft"] = "iir",
) -> float:
    """Ride comfort index of the paper, eq. 17 corrected: sqrt(mean(a_wx^2 + a_wy^2 + a_wz^2)).

    This is the ISO 2631-1 vibration total value with k = 1 (Wd on x and y, Wk on z); a channel given as
    ``None`` counts as zero. The signals are weighted over the whole record and only then cut to the
    window, so the filter transient stays outside: ``window=(t0, t1)`` in seconds from the first sample,
    or else everything after the first ``discard`` seconds (0.4 Hz high-pass decays in ~0.56 s; 5 s
    default [assumption: docs/assumptions.md §2.3 recommends discarding 3-5 s]).
    """
    channels = [(a_x, "Wd", k[0]), (a_y, "Wd", k[1]), (a_z, "Wk", k[2])]
    lengths = {np.asarray(a).shape[-1] for a, _, _ in channels if a is not None}
    if not lengths:
        raise ValueError("rci needs at least one acceleration channel")
    if len(lengths) > 1:
        raise ValueError(f"acceleration channels differ in length: {sorted(lengths)}")
    n = lengths.pop()
    sel = _window_slice(n, fs, window, discard)
    total = 0.0
    for a, name, kk in channels:
        if a is None:
            continue
        aw = apply_weighting(name, np.asarray(a, dtype=float), fs, method=method)[sel]
        total += kk**2 * float(np.mean(aw * aw))
    return math.sqrt(total)


def welch_psd(
    signal: np.ndarray,
    fs: float,
    *,
    segment_seconds: float | None = None,
    nperseg: int | None = None,
    overlap: float = 0.5,
    detrend: Literal["constant", "linear"] | bool = "constant",
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD (Hann window) in units^2/Hz; returns ``(f, psd)``.

    Segment length defaults to 1/8 of the record (at least 256 samples) so a short run still averages
    several segments; give ``segment_seconds`` to fix the frequency resolution (1/segment_seconds Hz).
    """
    x = np.asarray(signal, dtype=float)
    if nperseg is None:
        if segment_seconds is not None:
            nperseg = int(round(segment_seconds * fs))
        else:
            nperseg = max(256, x.shape[-1] // 8)
    nperseg = min(nperseg, x.shape[-1])
    return sg.welch(
        x,
        fs=fs,
        window="hann",
        nperseg=nperseg,
        noverlap=int(overlap * nperseg),
        detrend=detrend,
        scaling="density",
    )


def band_rms(f: np.ndarray, psd: np.ndarray, f_lo: float, f_hi: float) -> float:
    """r.m.s. content of a one-sided PSD between ``f_lo`` and ``f_hi`` (Hz), sqrt(integral G df).

    For statements like "less roll-acceleration content between 0.5 and 3 Hz" (paper §V-C).
    """
    f = np.asarray(f, dtype=float)
    p = np.asarray(psd, dtype=float)
    if f_hi <= f_lo:
        raise ValueError(f"need f_lo < f_hi, got {f_lo}, {f_hi}")
    m = (f >= f_lo) & (f <= f_hi)
    if np.count_nonzero(m) < 2:
        raise ValueError(f"fewer than two PSD bins between {f_lo} and {f_hi} Hz; refine the PSD")
    return float(math.sqrt(np.trapezoid(p[m], f[m])))


def weighted_rms_from_psd(name: str, f: np.ndarray, psd: np.ndarray) -> float:
    """Weighted r.m.s. by spectral integration, sqrt(integral |W(f)|^2 G(f) df) (docs/assumptions.md §2.3 option 3).

    Independent of filter transients, so it is a cross-check of the time-domain path on long
    stationary runs such as the asphalt test.
    """
    f = np.asarray(f, dtype=float)
    p = np.asarray(psd, dtype=float)
    return float(math.sqrt(np.trapezoid(weighting_magnitude(name, f) ** 2 * p, f)))
