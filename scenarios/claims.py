"""The paper's headline claims (docs/assumptions.md §7) as checks with bands: what it says, what we get, pass/fail.

Each band is the one agreed in issue 6 (item 5) or, where marked, an [assumption] that turns a
qualitative sentence of the paper into a number. A band is a statement about the paper's claim, not a
target: the parameters are never tuned to meet it, and a missed band is reported as missed.

``check_claims(results)`` takes ``{(scenario, configuration): metrics}`` (from
``scenarios.evaluation.evaluate``) and returns one ``ClaimOutcome`` per claim; a claim whose runs are
missing is "not run" (``passed is None``).

Claims on the random road are graded on the **mean over its road realisations** (the scenario and
its ``<name>_seed<N>`` variants in ``results``, ``definitions.realisations``), with the spread shown;
with fewer than ``MIN_REALISATIONS`` of them they are only informative, so one realisation of a random
road never decides a claim (docs/assumptions.md §7).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from .definitions import MIN_REALISATIONS, base_scenario

__all__ = ["Claim", "ClaimOutcome", "CLAIMS", "check_claims", "reduction"]

Results = Mapping[tuple[str, str], Mapping[str, float]]


@dataclass(frozen=True)
class ClaimOutcome:
    claim: "Claim"
    ours: str
    passed: bool | None      # None: not run, or informative (no band)
    note: str = ""

    @property
    def verdict(self) -> str:
        if self.passed is None:
            return "not run" if self.ours.startswith("not run") else "info"
        return "PASS" if self.passed else "MISS"


@dataclass(frozen=True)
class Claim:
    id: str
    test: str
    paper: str
    band: str
    check: Callable[[Results], tuple[str, bool | None, str]]

    def evaluate(self, results: Results) -> ClaimOutcome:
        try:
            ours, passed, note = self.check(results)
        except _Missing as exc:
            return ClaimOutcome(self, "not run", None, f"needs {exc}")
        except _Clipped as exc:
            return ClaimOutcome(self, "not run in full", None, f"{exc} was cut short (--stop-time)")
        return ClaimOutcome(self, ours, passed, note)


class _Missing(Exception):
    pass


class _Clipped(Exception):
    pass


def _get(results: Results, scenario: str, config: str, metric: str) -> float:
    row = results.get((scenario, config))
    if row is None:
        raise _Missing(f"{scenario}/{config}")
    if row.get("window_clipped"):
        raise _Clipped(f"{scenario}/{config}")
    value = row.get(metric)
    if value is None:
        raise _Missing(f"{scenario}/{config}: {metric}")
    return float(value)


def reduction(before: float, after: float) -> float:
    """Relative decrease from ``before`` to ``after`` in percent (positive = lower = better RCI)."""
    return 100.0 * (before - after) / before


def _in(x: float, lo: float, hi: float) -> bool:
    return bool(math.isfinite(x) and lo <= x <= hi)


def _pct(x: float) -> str:
    return f"{x:.1f} %" if math.isfinite(x) else "n/a"


def _cg_note(r: Results, scenario: str, before: str, after: str) -> str:
    """The same comparison at the second evaluation point, for the reader (the band uses the RCI)."""
    vals = []
    for s in _realisations(r, scenario, (before, after)):
        a = r[(s, before)].get("a_wz_cg_rms")
        b = r[(s, after)].get("a_wz_cg_rms")
        if a and b is not None:
            vals.append(reduction(a, b))
    if not vals:
        return ""
    return f"cabin CG, vertical only: {_pct(float(np.mean(vals)))}" + (" (mean)" if len(vals) > 1 else "")


# ---- random roads: every realisation, graded on the mean ----------------------------------------------


def _realisations(r: Results, scenario: str, configs: tuple[str, ...]) -> list[str]:
    """The scenario and its seed variants that have runs of all ``configs`` (the scenario first)."""
    names = [scenario] + sorted({s for s, _ in r if s != scenario and base_scenario(s) == scenario})
    return [s for s in names if all((s, c) in r for c in configs)]


@dataclass(frozen=True)
class _Spread:
    values: tuple[float, ...]

    @property
    def mean(self) -> float:
        return float(np.mean(self.values))

    def text(self, fmt: Callable[[float], str]) -> str:
        if len(self.values) == 1:
            return fmt(self.values[0])
        return (f"mean {fmt(self.mean)} (range {fmt(min(self.values))} to {fmt(max(self.values))}, "
                f"{len(self.values)} road seeds)")

    def count(self, ok: Callable[[float], bool]) -> str:
        return f"{sum(bool(ok(v)) for v in self.values)} of {len(self.values)} seeds in the band"


def _over_seeds(r: Results, scenario: str, configs: tuple[str, ...],
                value: Callable[[Results, str], float]) -> _Spread:
    """``value(r, realisation)`` for every realisation with all ``configs``; _Missing if there is none."""
    names = _realisations(r, scenario, configs)
    if not names:
        _get(r, scenario, configs[0], "rci")        # raises the precise _Missing / _Clipped
        raise _Missing(f"{scenario}: {', '.join(configs)}")
    for s in names:
        for c in configs:
            if r[(s, c)].get("window_clipped"):
                raise _Clipped(f"{s}/{c}")
    return _Spread(tuple(value(r, s) for s in names))


def _graded(spread: _Spread, ok: bool) -> bool | None:
    """A band verdict on the mean, or informative (None) with too few realisations."""
    return ok if len(spread.values) >= MIN_REALISATIONS else None


def _few(spread: _Spread) -> str:
    n = len(spread.values)
    return "" if n >= MIN_REALISATIONS else (f"graded only over >= {MIN_REALISATIONS} road seeds "
                                               f"(`cosim report` runs {MIN_REALISATIONS}); {n} here")


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


# ---- the checks ------------------------------------------------------------------------------------


def _io_decoupling(r: Results) -> tuple[str, bool | None, str]:
    worst, where = 0.0, ""
    for s in ("io_small", "io_large"):
        for inp in ("roll", "pitch"):
            for resp in ("heave", "roll", "pitch"):
                if resp == inp:
                    continue
                v = _get(r, s, "active_ds4000", f"io_leak_{inp}_{resp}")
                if v > worst or not where:
                    worst, where = v, f"{inp} -> {resp} ({s})"
    return f"worst off-diagonal {_pct(100 * worst)}: {where}", worst < 0.10, ""


def _io_heave_interaction(r: Results) -> tuple[str, bool | None, str]:
    parts, changes = [], []
    for resp in ("roll", "pitch"):
        small = _get(r, "io_small", "active_ds4000", f"io_leak_heave_{resp}")
        large = _get(r, "io_large", "active_ds4000", f"io_leak_heave_{resp}")
        parts.append(f"heave -> {resp}: {_pct(100 * small)} small, {_pct(100 * large)} large")
        if max(small, large) > 1e-3:
            changes.append(abs(large - small) / max(small, large))
    change = max(changes) if changes else 0.0
    note = f"relative change between amplitudes {_pct(100 * change)}"
    ds0 = r.get(("io_small", "active_ds0"), {}).get("io_leak_heave_pitch")
    if ds0 is not None:
        note += (f"; with d_s = 0 heave -> pitch is {_pct(100 * ds0)}: the leakage comes from the uncompensated "
                 "off-diagonal damper term (docs/assumptions.md §1.5 item 4)")
    # informative: without stop contact or force saturation plant and controller are linear, so the
    # leakage ratio cannot depend on the step amplitude; a change would reveal a nonlinearity
    note += "; holds by linearity unless stops or force limits are reached, so it is not graded"
    return "; ".join(parts), None, note


def _levelling(r: Results) -> tuple[str, bool | None, str]:
    parts, ok, slow = [], True, []
    for mode in ("heave", "roll", "pitch"):
        times = {s: _get(r, s, "active_ds4000", f"io_level_time_{mode}") for s in ("io_small", "io_large")}
        worst = max(times.values(), key=lambda v: v if math.isfinite(v) else math.inf)
        ok = ok and math.isfinite(worst) and worst < 5.0
        parts.append(f"{mode} {worst:.2f} s" if math.isfinite(worst) else f"{mode} not levelled in the run")
        if not (math.isfinite(worst) and worst < 5.0):
            slow.append(mode)
    note = "slowest of the small and large steps" + (f"; over 5 s: {', '.join(slow)}" if slow else "")
    return ", ".join(parts), ok, note


def _bump_rci(r: Results) -> tuple[str, bool | None, str]:
    air = _get(r, "bump_20kmh", "air", "rci")
    act = _get(r, "bump_20kmh", "active_ds4000", "rci")
    red = reduction(air, act)
    return (f"{_pct(red)} lower (RCI air {air:.3f} -> active {act:.3f} m/s^2)", _in(red, 20.0, 45.0),
            _cg_note(r, "bump_20kmh", "air", "active_ds4000"))


def _bump_stops_touched(r: Results) -> tuple[str, bool | None, str]:
    n = _get(r, "bump_20kmh", "active_ds4000", "bumpstop_contacts")
    d = _get(r, "bump_20kmh", "active_ds4000", "bumpstop_duration")
    n0 = _get(r, "bump_20kmh", "active_ds0", "bumpstop_contacts")
    d0 = _get(r, "bump_20kmh", "active_ds0", "bumpstop_duration")
    s4 = r[("bump_20kmh", "active_ds4000")].get("stroke_peak", math.nan)
    return (f"d_s = 4000: {n:.0f} contacts, {1000 * d:.0f} ms, peak stroke {1000 * s4:.1f} mm; "
            f"d_s = 0: {n0:.0f} contacts, {1000 * d0:.0f} ms",
            None, "informative: the paper's spikes at 5.2 and 5.4 s are a calibration target of the plant's "
                  "bump stops (docs/assumptions.md §5)")


def _bump_30(r: Results) -> tuple[str, bool | None, str]:
    d20 = _get(r, "bump_20kmh", "active_ds4000", "bumpstop_duration")
    d30 = _get(r, "bump_30kmh", "active_ds4000", "bumpstop_duration")
    f20 = _get(r, "bump_20kmh", "active_ds4000", "stroke_peak")
    f30 = _get(r, "bump_30kmh", "active_ds4000", "stroke_peak")
    ok = d30 > d20 or (d30 == d20 == 0 and f30 > f20)
    return (f"bump-stop contact {1000 * d20:.0f} ms at 20 km/h, {1000 * d30:.0f} ms at 30 km/h; "
            f"peak stroke {1000 * f20:.1f} -> {1000 * f30:.1f} mm", ok, "")


def _bump_damping(r: Results) -> tuple[str, bool | None, str]:
    a0 = _get(r, "bump_20kmh", "active_ds0", "rci")
    a4 = _get(r, "bump_20kmh", "active_ds4000", "rci")
    return f"RCI d_s = 0: {a0:.3f}, d_s = 4000: {a4:.3f} m/s^2", a4 < a0, ""


ASPHALT = "asphalt_85kmh"


def _rci_reduction(before: str, after: str) -> Callable[[Results, str], float]:
    return lambda r, s: reduction(_get(r, s, before, "rci"), _get(r, s, after, "rci"))


def _rci_band(before: str, after: str, lo: float, hi: float) -> Callable[[Results], tuple[str, bool | None, str]]:
    def check(r: Results) -> tuple[str, bool | None, str]:
        red = _over_seeds(r, ASPHALT, (before, after), _rci_reduction(before, after))
        mean_rci = {c: float(np.mean([_get(r, s, c, "rci") for s in _realisations(r, ASPHALT, (before, after))]))
                    for c in (before, after)}
        ours = (f"{red.text(_pct)} lower (RCI {before} {mean_rci[before]:.4f} -> {after} {mean_rci[after]:.4f} "
                f"m/s^2{', means' if len(red.values) > 1 else ''})")
        band = lambda v: _in(v, lo, hi)  # noqa: E731
        return ours, _graded(red, band(red.mean)), _join(_few(red), red.count(band) if len(red.values) > 1 else "",
                                                         _cg_note(r, ASPHALT, before, after))

    return check


def _asphalt_damping(r: Results) -> tuple[str, bool | None, str]:
    red = _over_seeds(r, ASPHALT, ("active_ds0", "active_ds4000"), _rci_reduction("active_ds0", "active_ds4000"))
    vs_air = {c: _over_seeds(r, ASPHALT, ("air", c), _rci_reduction("air", c)).mean
              for c in ("active_ds0", "active_ds4000")}
    ours = (f"d_s = 4000 {red.text(_pct)} lower than d_s = 0 (vs air: d_s = 0 {_pct(vs_air['active_ds0'])}, "
            f"d_s = 4000 {_pct(vs_air['active_ds4000'])})")
    return ours, _graded(red, red.mean > 0.0), _join(_few(red), red.count(lambda v: v > 0.0)
                                                     if len(red.values) > 1 else "")


def _roll_resonances(r: Results) -> tuple[str, bool | None, str]:
    parts, ok, spreads = [], True, []
    for key, label in (("9hz", "9 Hz"), ("20hz", "20 Hz")):
        def prominence(r: Results, s: str, key: str = key) -> float:
            return _get(r, s, "active_ds0", f"roll_psd_prominence_{key}")

        prom = _over_seeds(r, ASPHALT, ("active_ds0",), prominence)
        freqs = [r[(s, "active_ds0")].get(f"roll_psd_freq_{key}", math.nan)
                 for s in _realisations(r, ASPHALT, ("active_ds0",))]
        fin = [f for f in freqs if math.isfinite(f)]
        where = f" at {min(fin):.1f}-{max(fin):.1f} Hz" if fin else ", no local maximum"
        parts.append(f"{label}: prominence {prom.text(lambda v: f'{v:.2f} dec')}{where}")
        ok = ok and prom.mean >= 0.5
        spreads.append(prom)
    air = [r[(s, "air")].get("roll_psd_prominence_20hz", math.nan) for s in _realisations(r, ASPHALT, ("air",))]
    note = _join(_few(spreads[0]), "peak = local maximum of the active d_s = 0 roll-acceleration PSD in 6.5-12 Hz "
                 "and 18-22 Hz; band: mean prominence >= 0.5 decades",
                 f"air cab 20 Hz prominence {np.mean(air):.2f} dec" if air else "")
    return "; ".join(parts), _graded(spreads[0], ok), note


def _roll_low_band(r: Results) -> tuple[str, bool | None, str]:
    def red(r: Results, s: str) -> float:
        return reduction(_get(r, s, "air", "roll_accel_band_0p5_3hz"),
                         _get(r, s, "active_ds4000", "roll_accel_band_0p5_3hz"))

    spread = _over_seeds(r, ASPHALT, ("air", "active_ds4000"), red)
    return (f"r.m.s. roll acceleration 0.5-3 Hz {spread.text(_pct)} lower than air", _graded(spread, spread.mean > 0.0),
            _few(spread))


def _power(r: Results) -> tuple[str, bool | None, str]:
    def metric(name: str) -> _Spread:
        return _over_seeds(r, ASPHALT, ("active_ds4000",), lambda r, s: _get(r, s, "active_ds4000", name))

    peak, mean, pos = metric("power_peak"), metric("power_mean_signed"), metric("power_mean_positive")
    kw = lambda v: f"{v / 1000:.2f} kW"  # noqa: E731
    ours = f"peak {peak.text(kw)}, mean signed {mean.mean:.0f} W, mean positive {pos.mean:.0f} W"
    ok = _in(peak.mean, 500.0, 10000.0) and abs(mean.mean) < 0.05 * peak.mean
    notes = [_few(peak), "sum of the four actuators [assumption]"]
    try:
        dyn, dyn_mean = metric("power_dyn_peak"), metric("power_dyn_mean_signed")
        ours += f"; without the static weight (preloaded springs): peak {dyn.text(kw)}, mean {dyn_mean.mean:.0f} W"
        ok = ok and _in(dyn.mean, 500.0, 10000.0) and abs(dyn_mean.mean) < 0.05 * dyn.mean
        notes.append(f"sum of |P_i| peaks at {kw(metric('power_abs_sum_peak').mean)}")
    except _Missing:
        notes.append("the dynamic part needs the per-corner forces, stroke rates and static loads")
    return ours, _graded(peak, ok), _join(*notes)


def _braking_stops(r: Results) -> tuple[str, bool | None, str]:
    air = _get(r, "braking_85kmh", "air", "bumpstop_contacts")
    act = _get(r, "braking_85kmh", "active_ds4000", "bumpstop_contacts")
    return f"bump-stop contacts: air {air:.0f}, active {act:.0f}", air > 0 and act == 0, ""


def _braking_follow(r: Results) -> tuple[str, bool | None, str]:
    air = _get(r, "braking_85kmh", "air", "pitch_rel_rms_braking")
    act = _get(r, "braking_85kmh", "active_ds4000", "pitch_rel_rms_braking")
    return (f"r.m.s. cabin - chassis pitch while braking: air {math.degrees(air):.2f} deg, "
            f"active {math.degrees(act):.2f} deg"), act < 0.5 * air, ""


def _braking_standstill(r: Results) -> tuple[str, bool | None, str]:
    air = _get(r, "braking_85kmh", "air", "pitch_cabin_p2p_standstill")
    act = _get(r, "braking_85kmh", "active_ds4000", "pitch_cabin_p2p_standstill")
    rb_air = r[("braking_85kmh", "air")].get("pitch_cabin_rockback", math.nan)
    rb_act = r[("braking_85kmh", "active_ds4000")].get("pitch_cabin_rockback", math.nan)
    return (f"cabin pitch peak-to-peak in 3 s after standstill: air {math.degrees(air):.2f} deg, "
            f"active {math.degrees(act):.2f} deg"), act < air, \
        (f"nose-up swing beyond the final rest attitude: air {math.degrees(rb_air):.2f} deg, "
         f"active {math.degrees(rb_act):.2f} deg")


def _dlc(scenario: str) -> Callable[[Results], tuple[str, bool | None, str]]:
    def check(r: Results) -> tuple[str, bool | None, str]:
        over = _get(r, scenario, "active_ds4000", "roll_overshoot")
        rel = _get(r, scenario, "active_ds4000", "roll_rel_peak_fraction")
        chassis = _get(r, scenario, "active_ds4000", "roll_chassis_peak")
        air_rel = _get(r, scenario, "air", "roll_rel_peak_fraction")
        ok = rel < 0.5 and 0.0 < over <= 0.5
        return (f"chassis peak {math.degrees(chassis):.2f} deg; active: overshoot {_pct(100 * over)}, "
                f"peak |cabin - chassis| {_pct(100 * rel)} of it (air {_pct(100 * air_rel)})"), ok, ""

    return check


CLAIMS: list[Claim] = [
    Claim("1a", "I/O step test", "decoupling very accurate for roll and pitch inputs",
          "off-diagonal acceleration response < 10 % of the diagonal one, roll and pitch inputs, both amplitudes",
          _io_decoupling),
    Claim("1b", "I/O step test", "small interaction for heave inputs, nearly the same for small and large steps",
          "informative: heave -> roll/pitch leakage at both amplitudes (equal by linearity without stop contact)",
          _io_heave_interaction),
    Claim("7", "I/O step test", "the cabin levels in under 5 s",
          "heave, roll and pitch each levelled (back within 10 % of the peak relative deviation [assumption]) "
          "< 5 s after their own step, both step sizes", _levelling),
    Claim("2", "bump 20 km/h", "RCI -32 % for active (d_s = 4000) vs passive air",
          "reduction between 20 % and 45 %", _bump_rci),
    Claim("2b", "bump 20 km/h", "bump stops just touched with d_s = 4000 (spikes at 5.2 and 5.4 s), "
          "unavoidable with d_s = 0", "informative", _bump_stops_touched),
    Claim("3", "bump 30 km/h", "at 30 km/h more passive damping would be needed to avoid the bump stops",
          "active d_s = 4000: longer bump-stop contact (or larger stroke) at 30 than at 20 km/h", _bump_30),
    Claim("11", "bump 20 km/h", "passive damping is highly desirable",
          "active RCI with d_s = 4000 lower than with d_s = 0", _bump_damping),
    Claim("4", "asphalt 85 km/h", "air cab 11 % better RCI than steel cab",
          "air better than steel by 5-20 % (mean over the road seeds)", _rci_band("steel", "air", 5.0, 20.0)),
    Claim("5", "asphalt 85 km/h", "active d_s = 4000 25 % better RCI than air",
          "active d_s = 4000 better than air by 15-40 % (mean over the road seeds)",
          _rci_band("air", "active_ds4000", 15.0, 40.0)),
    Claim("5b", "asphalt 85 km/h", "the improvement is largest with added passive damping",
          "active d_s = 4000 better than active d_s = 0 (mean over the road seeds)", _asphalt_damping),
    Claim("5c", "asphalt 85 km/h", "vehicle resonances at 9 and 20 Hz in the roll acceleration",
          "PSD peaks near 9 and 20 Hz in the active d_s = 0 roll acceleration (mean prominence over the road "
          "seeds)", _roll_resonances),
    Claim("5d", "asphalt 85 km/h", "roll PSD much lower in 0.5-3 Hz (no roll bar, skyhook)",
          "active d_s = 4000 has less 0.5-3 Hz roll-acceleration content than air (mean over the road seeds)",
          _roll_low_band),
    Claim("6", "asphalt 85 km/h", "actuator power peaks of 3.5 kW, average about 0 W",
          "peak of the order of kilowatts: 0.5-10 kW [assumption], |signed mean| < 5 % of the peak, both for "
          "the power as measured and without the static weight (mean over the road seeds)", _power),
    Claim("8a", "emergency braking", "the air cab dives into its bump stops, the active cab does not",
          "air: >= 1 bump-stop contact; active d_s = 4000: none", _braking_stops),
    Claim("8b", "emergency braking", "the active cab smoothly follows the chassis pitch",
          "r.m.s. relative pitch while braking, active < 50 % of air [assumption]", _braking_follow),
    Claim("8c", "emergency braking", "the pitch oscillation at standstill is greatly reduced",
          "cabin pitch peak-to-peak after standstill, active < air", _braking_standstill),
    Claim("9", "double lane change (sine, 85 km/h)", "active cabin roll follows the chassis with some overshoot",
          "peak |cabin - chassis roll| < 50 % of the chassis peak and cabin peak exceeds chassis peak by 0-50 % "
          "[assumption]", _dlc("dlc_sine_85kmh")),
    Claim("9b", "double lane change (ISO 3888-1, 32 km/h)", "as claim 9",
          "as claim 9 [assumption]", _dlc("dlc_iso3888_32kmh")),
]


def check_claims(results: Results) -> list[ClaimOutcome]:
    """Every claim against the measured metrics."""
    return [c.evaluate(results) for c in CLAIMS]
