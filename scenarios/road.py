"""Road inputs for the tractor's four wheels: trapezoid bump, ISO 8608 random road, and their CSV.

Everything is generated in the spatial domain first (a profile z(x) per track) and then sampled along
the wheel paths x(t) = x0 + v t, so a profile is reusable for any speed and the rear axle simply sees
z(x - L). Time grids are built from integer step counts (t = n dt), never by accumulating dt.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np

__all__ = [
    "WHEEL_COLUMNS",
    "ISO8608_CLASSES",
    "N0",
    "WheelHeights",
    "time_grid",
    "trapezoid_bump",
    "trapezoid_bump_integral",
    "bump_wheel_heights",
    "iso8608_psd",
    "isotropic_correlation",
    "TwoTrackProfile",
    "iso8608_two_track",
    "iso8608_wheel_heights",
    "filtered_noise_track",
    "filtered_noise_wheel_heights",
    "write_road_csv",
    "read_road_csv",
]

# Column names of the plant's four road-height inputs, in the order used everywhere here.
WHEEL_COLUMNS: tuple[str, str, str, str] = (
    "road_front_left",
    "road_front_right",
    "road_rear_left",
    "road_rear_right",
)

# [assumption: docs/assumptions.md §5, typical 4x2 tractor] distance front axle -> rear axle.
DEFAULT_WHEELBASE = 3.6
# [assumption: docs/assumptions.md §3.4 example] lateral distance between the left and right wheel tracks.
DEFAULT_TRACK_WIDTH = 2.0

# ISO 8608 reference spatial frequency n0 = 0.1 cycles/m [src: ISO 8608 via docs/assumptions.md §3.1].
N0 = 0.1
# ISO 8608 class geometric means G_d(n0) in m^3 [src: ISO 8608 via docs/assumptions.md §3.1].
ISO8608_CLASSES: dict[str, float] = {
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
}


class WheelHeights(NamedTuple):
    """Road height under each tractor wheel (m, +up) on a common time grid (s)."""

    time: np.ndarray
    front_left: np.ndarray
    front_right: np.ndarray
    rear_left: np.ndarray
    rear_right: np.ndarray

    def as_array(self) -> np.ndarray:
        """The four wheel series as an (n, 4) array in ``WHEEL_COLUMNS`` order."""
        return np.column_stack([self.front_left, self.front_right, self.rear_left, self.rear_right])


def time_grid(duration: float, dt: float) -> np.ndarray:
    """Time samples 0, dt, ..., duration as n*dt (integer counting, so no drift over long runs)."""
    if dt <= 0 or duration < 0:
        raise ValueError(f"need dt > 0 and duration >= 0, got dt={dt}, duration={duration}")
    steps = int(round(duration / dt))
    if abs(steps * dt - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"duration {duration} s is not a whole number of steps of {dt} s")
    return np.arange(steps + 1) * dt


# ---------------------------------------------------------------------------------------------------
# Trapezoid bump (paper §V-B)
# ---------------------------------------------------------------------------------------------------


def _check_bump(length: float, height: float, ramp: float) -> None:
    if length <= 0 or ramp <= 0 or 2 * ramp > length:
        raise ValueError(
            f"bump needs 0 < 2*ramp <= length, got length={length} m, ramp={ramp} m"
        )


def trapezoid_bump(
    x: np.ndarray, length: float = 1.4, height: float = 0.06, ramp: float = 0.6
) -> np.ndarray:
    """Height of a symmetric trapezoid bump starting at x = 0 (paper §V-B: 1.4 m long, 6 cm high).

    Ramps of ``ramp`` metres up and down leave a plateau of ``length - 2 ramp`` (0.2 m by default).
    """
    _check_bump(length, height, ramp)
    x = np.asarray(x, dtype=float)
    up = np.clip(x / ramp, 0.0, 1.0)
    down = np.clip((length - x) / ramp, 0.0, 1.0)
    return height * np.minimum(up, down)


def trapezoid_bump_integral(
    x: np.ndarray, length: float = 1.4, height: float = 0.06, ramp: float = 0.6
) -> np.ndarray:
    """Exact running integral of ``trapezoid_bump`` from -inf to x (m^2); used for footprint averaging."""
    _check_bump(length, height, ramp)
    x = np.asarray(x, dtype=float)
    plateau = length - 2 * ramp
    s = height / ramp
    a1 = np.clip(x, 0.0, ramp)
    area = 0.5 * s * a1**2
    area = area + height * np.clip(x - ramp, 0.0, plateau)
    d = np.clip(x - ramp - plateau, 0.0, ramp)
    area = area + height * d - 0.5 * s * d**2
    return area


def bump_wheel_heights(
    speed: float = 20.0 / 3.6,
    *,
    duration: float = 12.0,
    dt: float = 1e-3,
    t_front: float = 5.0,
    wheelbase: float = DEFAULT_WHEELBASE,
    length: float = 1.4,
    height: float = 0.06,
    ramp: float = 0.6,
    contact_patch: float = 0.0,
) -> WheelHeights:
    """Four wheel heights for a constant-speed pass over a bump that spans both tracks.

    The front axle reaches the bump's start at ``t_front`` (it starts ``speed * t_front`` metres
    before it); the rear axle follows ``wheelbase / speed`` later. ``t_front = 5 s`` is an
    [assumption] consistent with the paper's bump-stop spikes at 5.2 and 5.4 s at 20 km/h.
    ``contact_patch > 0`` averages the profile over a tyre footprint of that length (exact, from the
    profile's integral), a simple stand-in for tyre enveloping; docs/assumptions.md §3.5 suggests 0.2-0.3 m
    [assumption]. Off by default so the bump geometry reaches the plant exactly.
    """
    if speed <= 0:
        raise ValueError(f"speed must be positive, got {speed}")
    t = time_grid(duration, dt)
    x_front = speed * (t - t_front)
    x_rear = x_front - wheelbase

    def profile(x: np.ndarray) -> np.ndarray:
        if contact_patch <= 0:
            return trapezoid_bump(x, length, height, ramp)
        half = 0.5 * contact_patch
        upper = trapezoid_bump_integral(x + half, length, height, ramp)
        lower = trapezoid_bump_integral(x - half, length, height, ramp)
        return (upper - lower) / contact_patch

    z_front = profile(x_front)
    z_rear = profile(x_rear)
    # Symmetric bump: left and right tracks are identical (paper §V-B).
    return WheelHeights(t, z_front, z_front.copy(), z_rear, z_rear.copy())


# ---------------------------------------------------------------------------------------------------
# ISO 8608 random road
# ---------------------------------------------------------------------------------------------------


def _resolve_gd(road_class: str | None, gd_n0: float | None) -> float:
    if gd_n0 is not None:
        if gd_n0 <= 0:
            raise ValueError(f"G_d(n0) must be positive, got {gd_n0}")
        return float(gd_n0)
    if road_class is None:
        raise ValueError("give a road_class ('A'..'H') or gd_n0")
    try:
        return ISO8608_CLASSES[road_class.upper()]
    except KeyError:
        raise ValueError(f"unknown ISO 8608 class {road_class!r}; expected one of A..H") from None


def iso8608_psd(n: np.ndarray, gd_n0: float, waviness: float = 2.0, n0: float = N0) -> np.ndarray:
    """One-sided displacement PSD G_d(n) = G_d(n0) (n/n0)^-w in m^3 (n in cycles/m)."""
    n = np.asarray(n, dtype=float)
    return gd_n0 * (n / n0) ** (-waviness)


def isotropic_correlation(
    n: np.ndarray, track_width: float = DEFAULT_TRACK_WIDTH, waviness: float = 2.0
) -> np.ndarray:
    """Left/right correlation ratio of an isotropic surface, rho(n) = 2^(1-nu)/Gamma(nu) x^nu K_nu(x).

    x = 2 pi n B and nu = w/2 (Dodds & Robson 1973; Kamash & Robson 1978, docs/assumptions.md §3.4); for w = 2
    this is x K_1(x). The coherence is rho^2. Real roads are less coherent than isotropy predicts, which
    is why the generators take rho as a pluggable function.
    """
    n = np.asarray(n, dtype=float)
    nu = 0.5 * waviness
    if nu <= 0:
        raise ValueError(f"waviness must be positive, got {waviness}")
    x = 2.0 * math.pi * np.abs(n) * track_width
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        import scipy.special as sp   # imported here: keeps `cosim --help` fast
        rho = 2.0 ** (1.0 - nu) / sp.gamma(nu) * x**nu * sp.kv(nu, x)
    # x -> 0 limit is 1; for large x, K_nu underflows to 0 and the product to nan/0.
    rho = np.where(x == 0.0, 1.0, rho)
    return np.nan_to_num(rho, nan=0.0, posinf=0.0, neginf=0.0)


class TwoTrackProfile(NamedTuple):
    """Left and right road profiles (m) on a common longitudinal grid x (m)."""

    x: np.ndarray
    left: np.ndarray
    right: np.ndarray


def iso8608_two_track(
    length: float,
    *,
    road_class: str | None = "A",
    gd_n0: float | None = None,
    waviness: float = 2.0,
    dx: float = 0.01,
    n_min: float = 0.011,
    n_max: float = 2.83,
    track_width: float = DEFAULT_TRACK_WIDTH,
    correlation: Callable[[np.ndarray], np.ndarray] | None = None,
    seed: int = 0,
) -> TwoTrackProfile:
    """Two parallel ISO 8608 tracks as a sum of sinusoids in space, left/right correlated by rho(n).

    Lines sit on the harmonic grid n_k = k / L_p (L_p >= length, a whole number of dx), with amplitude
    A_k = sqrt(2 G_d(n_k) dn) and uniform random phase; the right track mixes the left phase and an
    independent one as rho cos(.+phi) + sqrt(1-rho^2) cos(.+psi) (docs/assumptions.md §3.4), so both keep G_d and
    their cross-PSD is rho G_d. On that grid the sum of sinusoids is evaluated exactly by one inverse
    FFT. Only lines inside [n_min, n_max] (default: the ISO 8608 classification band) are used.
    ``correlation`` maps n (cycles/m) to rho; default isotropic with ``track_width`` and ``waviness``.
    The default dx = 0.01 m keeps linear interpolation along the wheel path within 0.3 % in amplitude
    at the shortest wavelength (0.35 m).
    """
    gd = _resolve_gd(road_class, gd_n0)
    if length <= 0 or dx <= 0:
        raise ValueError(f"need length > 0 and dx > 0, got length={length}, dx={dx}")
    if not 0 < n_min < n_max:
        raise ValueError(f"need 0 < n_min < n_max, got {n_min}, {n_max}")
    if n_max >= 0.5 / dx:
        raise ValueError(f"n_max={n_max} c/m is not below the grid's Nyquist {0.5 / dx} c/m; lower dx")
    n_samples = int(math.ceil(length / dx)) + 1
    n_fft = n_samples + (n_samples % 2)  # even, so the Nyquist bin is a single real bin we leave empty
    period = n_fft * dx
    k = np.arange(n_fft // 2 + 1)
    n = k / period
    dn = 1.0 / period
    active = (n >= n_min) & (n <= n_max) & (k > 0) & (k < n_fft // 2)
    if not np.any(active):
        raise ValueError("no spectral line falls inside [n_min, n_max]; make the profile longer")

    rng = np.random.default_rng(seed)
    phi = rng.uniform(0.0, 2.0 * math.pi, size=k.size)
    psi = rng.uniform(0.0, 2.0 * math.pi, size=k.size)
    amp = np.zeros(k.size)
    amp[active] = np.sqrt(2.0 * iso8608_psd(n[active], gd, waviness) * dn)
    if correlation is None:
        rho = isotropic_correlation(n, track_width, waviness)
    else:
        rho = np.asarray(correlation(n), dtype=float)
        if rho.shape != n.shape:
            raise ValueError("correlation(n) must return an array shaped like n")
    rho = np.where(active, rho, 0.0)
    if np.any(np.abs(rho) > 1.0 + 1e-12):
        raise ValueError("correlation(n) must stay within [-1, 1]")
    rho = np.clip(rho, -1.0, 1.0)

    # irfft: x_j = (1/N) sum_k X_k e^{2 pi i k j / N}, so the line A cos(2 pi n_k x + phase)
    # is the bin X_k = N A/2 e^{i phase}.
    left_spec = 0.5 * n_fft * amp * np.exp(1j * phi)
    right_spec = 0.5 * n_fft * amp * (rho * np.exp(1j * phi) + np.sqrt(1.0 - rho**2) * np.exp(1j * psi))
    left = np.fft.irfft(left_spec, n=n_fft)[:n_samples]
    right = np.fft.irfft(right_spec, n=n_fft)[:n_samples]
    x = np.arange(n_samples) * dx
    return TwoTrackProfile(x, left, right)


def iso8608_wheel_heights(
    speed: float = 85.0 / 3.6,
    *,
    duration: float = 60.0,
    dt: float = 1e-3,
    road_class: str | None = "A",
    gd_n0: float | None = None,
    waviness: float = 2.0,
    wheelbase: float = DEFAULT_WHEELBASE,
    track_width: float = DEFAULT_TRACK_WIDTH,
    correlation: Callable[[np.ndarray], np.ndarray] | None = None,
    seed: int = 0,
    dx: float = 0.01,
    n_min: float = 0.011,
    n_max: float = 2.83,
) -> WheelHeights:
    """Four wheel heights for a constant-speed run over a two-track ISO 8608 road.

    The road is long enough that the rear axle starts on it at x = 0 while the front axle is at
    x = wheelbase; the rear wheels see z(x - L) of their own track, i.e. exactly what the front wheels
    saw L / v earlier. Default class A at 85 km/h is the paper's "reasonably smooth asphalt"
    [assumption: docs/assumptions.md §3.2, Múčka 2018].
    """
    if speed <= 0:
        raise ValueError(f"speed must be positive, got {speed}")
    if speed * n_max >= 0.5 / dt:
        raise ValueError(
            f"the road's shortest wavelength passes at {speed * n_max:.1f} Hz, above the Nyquist "
            f"frequency {0.5 / dt:.1f} Hz of dt={dt} s; use a smaller dt or a lower n_max"
        )
    t = time_grid(duration, dt)
    x_rear = speed * t
    x_front = x_rear + wheelbase
    road = iso8608_two_track(
        float(x_front[-1]) + 2 * dx,
        road_class=road_class,
        gd_n0=gd_n0,
        waviness=waviness,
        dx=dx,
        n_min=n_min,
        n_max=n_max,
        track_width=track_width,
        correlation=correlation,
        seed=seed,
    )
    fl = np.interp(x_front, road.x, road.left)
    fr = np.interp(x_front, road.x, road.right)
    rl = np.interp(x_rear, road.x, road.left)
    rr = np.interp(x_rear, road.x, road.right)
    return WheelHeights(t, fl, fr, rl, rr)


def filtered_noise_track(
    speed: float = 85.0 / 3.6,
    *,
    duration: float = 60.0,
    dt: float = 1e-3,
    road_class: str | None = "A",
    gd_n0: float | None = None,
    n_c: float = 0.01,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """One ISO 8608 (w = 2) track as time-domain filtered white noise; returns ``(t, z)``.

    Model z' = -2 pi n_c v z + b xi, stepped by Euler-Maruyama with xi_k ~ N(0, 1) / sqrt(dt). For
    n >> n_c its one-sided PSD is 2 b^2 / (2 pi f)^2, which equals G_d(f/v)/v = G_d(n0) n0^2 v / f^2 only
    for b = 2 pi n0 sqrt(G_d(n0) v / 2): the factor 2 that is often missed (docs/assumptions.md §3.3). n_c =
    0.01 c/m is a low-cut that keeps the profile bounded [src: docs/assumptions.md §3.3]. This is the form to use
    inside a streaming generator; the sinusoid sum is the more exact offline path.
    """
    if speed <= 0:
        raise ValueError(f"speed must be positive, got {speed}")
    gd = _resolve_gd(road_class, gd_n0)
    t = time_grid(duration, dt)
    a = 2.0 * math.pi * n_c * speed
    b = 2.0 * math.pi * N0 * math.sqrt(gd * speed / 2.0)
    pole = 1.0 - a * dt
    if not 0.0 < pole < 1.0:
        raise ValueError(f"dt={dt} s is too coarse for the low-cut n_c={n_c} c/m at {speed} m/s")
    rng = np.random.default_rng(seed)
    kicks = b * math.sqrt(dt) * rng.standard_normal(t.size)
    # Start from the recursion's stationary distribution (variance b^2 dt / (1 - pole^2)) so the
    # record has no run-in transient of the 1/(2 pi n_c v) low-cut time constant.
    kicks[0] = math.sqrt(b * b * dt / (1.0 - pole * pole)) * rng.standard_normal()
    # z_{k+1} = pole z_k + kick_k, a first-order recursion; run it as a linear filter.
    import scipy.signal as sg
    z = sg.lfilter([1.0], [1.0, -pole], kicks)
    return t, z


def filtered_noise_wheel_heights(
    speed: float = 85.0 / 3.6,
    *,
    duration: float = 60.0,
    dt: float = 1e-3,
    road_class: str | None = "A",
    gd_n0: float | None = None,
    n_c: float = 0.01,
    wheelbase: float = DEFAULT_WHEELBASE,
    identical_tracks: bool = False,
    seed: int = 0,
) -> WheelHeights:
    """Four wheel heights from the filtered-noise track, the rear axle delayed by wheelbase / v.

    Left and right are independent tracks (no coherence) unless ``identical_tracks``; the white-noise
    path cannot impose rho(n) cheaply, so use ``iso8608_wheel_heights`` when roll input matters.
    The delay uses a run-in of wheelbase / v before t = 0 so the rear wheels start on real road; it is
    exact when wheelbase / (v dt) is an integer and linearly interpolated otherwise.
    """
    delay = wheelbase / speed
    run_in_steps = int(math.ceil(delay / dt))
    run_in = run_in_steps * dt
    tracks = []
    for side in range(1 if identical_tracks else 2):
        _, z = filtered_noise_track(
            speed,
            duration=duration + run_in,
            dt=dt,
            road_class=road_class,
            gd_n0=gd_n0,
            n_c=n_c,
            seed=seed + side,
        )
        tracks.append(z)
    if identical_tracks:
        tracks.append(tracks[0])
    t = time_grid(duration, dt)
    t_long = np.arange(tracks[0].size) * dt - run_in
    front = [z[run_in_steps:] for z in tracks]
    rear = [np.interp(t - delay, t_long, z) for z in tracks]
    return WheelHeights(t, front[0], front[1], rear[0], rear[1])


# ---------------------------------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------------------------------


def write_road_csv(
    path: str | os.PathLike[str],
    wheels: WheelHeights | None = None,
    *,
    time: np.ndarray | None = None,
    manoeuvre_ax: np.ndarray | None = None,
    manoeuvre_ay: np.ndarray | None = None,
) -> Path:
    """Write an input table for the master: ``time`` first, the four road columns, optional manoeuvre.

    Floats are written with ``repr`` (shortest string that reads back bit-identical). The file is
    written to a temporary name and renamed, so a crash never leaves a half-written table. With
    ``wheels=None`` the road columns are zero (a manoeuvre on a flat road); ``time`` is then required.
    """
    if wheels is not None:
        t = np.asarray(wheels.time, dtype=float)
        if time is not None and not np.array_equal(np.asarray(time, dtype=float), t):
            raise ValueError("time differs from wheels.time")
        road = wheels.as_array()
    else:
        if time is None:
            raise ValueError("give wheels or time")
        t = np.asarray(time, dtype=float)
        road = np.zeros((t.size, 4))
    columns = ["time", *WHEEL_COLUMNS]
    data = [t, *road.T]
    for name, series in (("manoeuvre_ax", manoeuvre_ax), ("manoeuvre_ay", manoeuvre_ay)):
        if series is not None:
            series = np.asarray(series, dtype=float)
            if series.shape != t.shape:
                raise ValueError(f"{name} has {series.size} samples, time has {t.size}")
            columns.append(name)
            data.append(series)
    for name, series in zip(columns, data, strict=True):
        if not np.all(np.isfinite(series)):
            raise ValueError(f"column {name} contains non-finite values")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("time must be strictly increasing")

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = zip(*(s.tolist() for s in data), strict=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(",".join(columns) + "\n")
            fh.writelines(",".join(map(repr, row)) + "\n" for row in rows)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def read_road_csv(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read a table written by ``write_road_csv`` back into ``{column: array}`` (exact floats)."""
    with open(path, newline="") as fh:
        header = fh.readline().strip().split(",")
        if not header or header[0] != "time":
            raise ValueError(f"{path}: first column must be 'time', got {header[:1]}")
        body = np.loadtxt(fh, delimiter=",", ndmin=2, dtype=float)
    if body.size and body.shape[1] != len(header):
        raise ValueError(f"{path}: {body.shape[1]} values per row but {len(header)} columns")
    if body.size == 0:
        body = np.zeros((0, len(header)))
    return {name: body[:, i].copy() for i, name in enumerate(header)}
