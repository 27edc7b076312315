"""Run the paper's scenarios, compute the metrics, draw the figures, write ``report.md``.

``run_report(out, scenarios=None, configurations=None, cab_model="rigid", asphalt_seeds=5)`` is what
``cosim report`` and ``cosim scenario NAME`` call; ``run_comparison(out)`` (``cosim report --cab both``)
runs it for the rigid and the twisting cab and puts the claims side by side. Layout of ``out``::

    report.md           figures, metrics table per scenario, the paper's claims with bands and verdicts
    metrics.csv         every metric of every run, road realisations included (columns seed, cab_model)
    claims.json         the claims table as data
    fig*.png            the figures (paper Figs. 2-8)
    systems/            the system files and input CSVs (roads, manoeuvres, test steps) that ran
    runs/<case>/result.csv (+ .json sidecar)   every plant interface signal at 1 kHz

Provenance: each run is a system file of ``systems/`` with the cab model's plant parameters and the
recorded outputs written into it, its sidecar points at the input CSV next to it, and
``cosim run systems/<case>.toml`` inside the report folder reproduces ``runs/<case>/result.csv`` bit for
bit; every metric and figure can be recomputed from the folder alone.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, cast

import pandas as pd

from .claims import ClaimOutcome, check_claims, reduction
from .definitions import (CAB_MODELS, CONFIGURATIONS, MIN_REALISATIONS, SCENARIOS, Configuration, Scenario, ScenarioInputs,
                          base_scenario, case_name, cases, realisations, seed_of)
from .evaluation import KEY_SIGNALS, P, evaluate
from .systems import system_path, system_toml, write_inputs

__all__ = ["Report", "run_case", "run_cases", "run_report", "run_comparison", "write_markdown", "write_comparison",
           "summary_lines", "comparison_lines", "prepare_systems", "report_outputs", "REPORT_OUTPUTS",
           "METRIC_COLUMNS"]

#: Metrics shown in the per-scenario tables of report.md (all of them go to metrics.csv).
METRIC_COLUMNS: dict[str, list[tuple[str, str, float, str]]] = {
    # key: (metric, header, scale, format)
    "common": [("rci", "RCI [m/s²]", 1.0, ".4f"), ("a_wx_rms", "a_wx", 1.0, ".4f"), ("a_wy_rms", "a_wy", 1.0, ".4f"),
               ("a_wz_rms", "a_wz", 1.0, ".4f"), ("a_wz_vdv", "VDV_z [m/s^1.75]", 1.0, ".3f"),
               ("stroke_peak", "peak stroke [mm]", 1000.0, ".1f"), ("bumpstop_contacts", "stop contacts", 1.0, ".0f"),
               ("bumpstop_duration", "stop time [ms]", 1000.0, ".0f"), ("power_peak", "P peak [kW]", 1e-3, ".2f"),
               ("power_mean_signed", "P mean [W]", 1.0, ".0f"), ("power_dyn_peak", "P dyn. peak [kW]", 1e-3, ".3f")],
    "io": [("io_leak_heave_roll", "heave→roll", 100.0, ".1f"), ("io_leak_heave_pitch", "heave→pitch", 100.0, ".1f"),
           ("io_leak_roll_heave", "roll→heave", 100.0, ".1f"), ("io_leak_roll_pitch", "roll→pitch", 100.0, ".1f"),
           ("io_leak_pitch_heave", "pitch→heave", 100.0, ".1f"), ("io_leak_pitch_roll", "pitch→roll", 100.0, ".1f"),
           ("io_level_time_heave", "level heave [s]", 1.0, ".2f"), ("io_level_time_roll", "level roll [s]", 1.0, ".2f"),
           ("io_level_time_pitch", "level pitch [s]", 1.0, ".2f")],
    "braking": [("pitch_rel_rms_braking", "rms cab-chassis pitch [deg]", 180 / math.pi, ".3f"),
                ("pitch_cabin_peak", "peak cabin pitch [deg]", 180 / math.pi, ".2f"),
                ("pitch_chassis_peak", "peak chassis pitch [deg]", 180 / math.pi, ".2f"),
                ("pitch_cabin_p2p_standstill", "cabin p-p after stop [deg]", 180 / math.pi, ".2f"),
                ("pitch_cabin_rockback", "cabin rock-back [deg]", 180 / math.pi, ".2f")],
    "dlc": [("roll_chassis_peak", "chassis roll peak [deg]", 180 / math.pi, ".2f"),
            ("roll_cabin_peak", "cabin roll peak [deg]", 180 / math.pi, ".2f"),
            ("roll_overshoot", "overshoot [%]", 100.0, ".1f"),
            ("roll_rel_peak_fraction", "peak cab-chassis [% of chassis]", 100.0, ".1f")],
    "asphalt": [("roll_accel_band_0p5_3hz", "roll acc. 0.5-3 Hz [rad/s²]", 1.0, ".4f"),
                ("roll_psd_freq_9hz", "PSD max ~9 Hz", 1.0, ".1f"),
                ("roll_psd_prominence_9hz", "its prominence [dec]", 1.0, ".2f"),
                ("roll_psd_freq_20hz", "PSD max ~20 Hz", 1.0, ".1f"),
                ("roll_psd_prominence_20hz", "its prominence [dec]", 1.0, ".2f")],
}

#: What we found out about a claim's outcome, by claim id and verdict. Written from the runs of
#: 2026-12-16 (`cosim report --cab both`: three-section frame, five asphalt seeds); a note is shown only
#: while its verdict holds, so a changed model cannot leave a stale explanation behind.
NOTES: dict[str, dict[str, str]] = {
    "3": {"MISS": (
        "Our active cab (d_s = 4000) does not reach its bump stops at either speed: the peak stroke is "
        "about 38 mm at 20 km/h and 32 mm at 30 km/h against 40 mm free travel. At 30 km/h the bump passes "
        "in 0.17 s instead of 0.25 s and the tyres, axles and chassis suspension filter more of it: the "
        "chassis heave under the cab peaks at 41 mm instead of 53 mm, so the stroke is smaller too. The "
        "paper's model touches its stops at 20 km/h already (spikes at 5.2 and 5.4 s), which depends on its"
        " unpublished stop travel and tyre/axle filtering. We did not shorten the plant's free travel to "
        "recreate the spikes (that would be tuning to the claim); with d_s = 0 the stops are hit at both "
        "speeds, as the paper says.")},
    "5b": {"MISS": (
        "On every road seed d_s = 0 is better than d_s = 4000 (by about 20 %). In our plant the 9 Hz roll "
        "resonance is a chassis mode (frame torsion, with axle hop beside it). The cabin sits on it as a "
        "passenger, so the passive damper d_s is mainly a path that carries the 7-25 Hz chassis motion into "
        "the cab (driver acceleration r.m.s. in 7-12 Hz: vertical 0.029 m/s^2 with d_s = 0 against 0.061 "
        "m/s^2 with d_s = 4000, lateral 0.077 against 0.097 m/s^2), while the actuators (10 Hz bandwidth) "
        "cannot damp it either way. In the paper's 44-DOF model these resonances apparently involve the cab"
        " suspension itself, so damping them pays off; our reduced chassis cannot reproduce that without "
        "guessing its mode shapes, and a cab that twists does not either (see the comparison with the "
        "warping cab). Both active variants beat the air cab clearly (claim 5), and on the bump d_s = 4000 "
        "is far better than d_s = 0 (claim 11).")},
    "6": {"MISS": (
        "The peak power is within the band (about 0.6 kW, summed over the four actuators, against the "
        "paper's 3.5 kW), but nearly all of it is the static weight the actuators carry (docs/assumptions.md "
        "§1.4 option (a)) times the stroke rate: with preloaded springs carrying it the peak is about 0.05 kW "
        "and the mean positive power a few watts, so the dynamic part misses the band by an order of "
        "magnitude. Our road is ISO class A, the smoothest class (docs/assumptions.md §3.2); the power grows "
        "linearly with the road amplitude (class B doubles it), and on the 6 cm bump the peak is 5.2 kW "
        "(1.6 kW dynamic). What the paper's 3.5 kW likely includes: docs/assumptions.md §7.")},
    "2b": {"info": (
        "With d_s = 4000 the front stroke peaks at -37.7 mm at 5.20 s and +33.9 mm at 5.45 s, the times of "
        "the paper's spikes (5.2 and 5.4 s), but 2.3 mm short of our 40 mm free travel [assumption: "
        "docs/assumptions.md §5], so no contact; with d_s = 0 the stops are hit at 5.17 and 5.38 s. What-if, not used"
        " for any band: with 36 mm free travel (`--set plant.bumpstop_free_travel=0.036`, the calibration "
        "fmus/README.md mentions) the active cab touches its stops twice (68 ms), the air cab too (84 ms), "
        "and the RCI reduction is 29.5 % instead of 31.8 %.")},
    "7": {"MISS": (
        "Heave levels in about 2.9 s and pitch in 4.6 s, but roll needs 6.4 s to come back within 10 % of its "
        "peak deviation. That follows from the Table I gains: the slowest closed-loop roll pole has "
        "tau = 2.61 s (controller/README.md) and a first-order decay to 10 % takes 2.3 tau = 6.0 s. So with "
        "the paper's own I_phi = 70 000 N m/(rad s) the roll mode does not level in 5 s under our reading "
        "of \"levelled\" (the 10 % threshold is an [assumption]); the paper's sentence holds for heave and "
        "pitch. No gain was changed.")},
    "4": {"MISS": (
        "Just outside the band: averaged over the five road seeds the air cab is 20.4 % better than the "
        "steel cab (paper: 11 %; 3 of 5 seeds inside the 5-20 % band, the main seed at 19.8 %), mostly in the "
        "vertical direction (27 % at the cab CG). Our passive cabs are docs/assumptions.md §5 assumptions "
        "(steel 45 kN/m, 6.7 kN s/m; air 15 kN/m, 4 kN s/m, both with a 150 kN m/rad roll stabiliser); the "
        "paper's are not published, and a softer air cab or a stiffer steel cab than the paper's widens the "
        "gap. Not tuned.")},
    "5c": {"MISS": (
        "The 9 Hz peak (frame torsion and axle hop, 9.2-9.5 Hz) is strong in every seed (2.6 decades). Near "
        "20 Hz our frame's modes (second torsion 20.0 Hz, bending 19.9 Hz) show in the active d_s = 0 cab roll"
        " acceleration only as a weak local maximum at 19.0-19.8 Hz, 0.31 decades on average (0.14-0.56 "
        "over the seeds, one seed above the 0.5-decade threshold); the air cab, which has the stabiliser "
        "and softer springs, shows it more clearly (0.66 decades). In our plant the second torsion mode "
        "warps the mount plane, which a rigid cab does not feel in roll, and the warping cab's torsion "
        "mode sits at 11.5 Hz and does not enter the rigid-body roll either.")},
}

#: Explanations that hold only for one cab model (they override ``NOTES``).
NOTES_BY_CAB: dict[str, dict[str, dict[str, str]]] = {"warp": {}}

_WARP_SMALL = (
    "The twisting cab changes the RCIs by about 1 % at most: with 1.0 MN m/rad the cab's own torsion "
    "stiffness is, in corner terms, about 50 times the four springs' (3.2 MN/m against 60 kN/m per "
    "corner), so the frame's twist at the mounts goes into the corner strokes, not into the cab "
    "(warp r.m.s. 3e-5 rad on asphalt), and the warp pattern is orthogonal to the cab's heave, roll and "
    "pitch (docs/assumptions.md §5).")

#: Why a claim's verdict or number changes from the rigid to the twisting cab, by claim id and
#: (rigid verdict, warp verdict); written from the runs named in ``NOTES``. Claims with identical
#: numbers (symmetric inputs, standstill steps, braking) need none.
CHANGES: dict[str, dict[tuple[str, str], str]] = {
    "4": {("MISS", "MISS"): _WARP_SMALL},
    "5": {("PASS", "PASS"): "0.7 points better: the active d_s = 4000 cab's vertical driver acceleration drops by "
                            "1.6 % (the air cab's by 0.6 %). " + _WARP_SMALL},
    "5b": {("MISS", "MISS"): (
        "Still missed, by 20.1 % instead of 21.9 %. A twisting cab adds a path d_s can damp, but also one it "
        "excites: the dampers carry the frame's torsion into the cab's warp. What-if with the softest cab of "
        "the stated range (0.5 MN m/rad, warp mode at 8.2 Hz next to the 9 Hz frame torsion): every RCI "
        "rises and d_s = 4000 is 29.5 % worse than d_s = 0, so a softer cab widens the miss. " + _WARP_SMALL)},
    "5c": {("MISS", "MISS"): "Identical: the PSD is of the cab's rigid-body roll acceleration, which the warp "
                             "pattern does not enter."},
    "5d": {("PASS", "PASS"): _WARP_SMALL},
    "6": {("MISS", "MISS"): "Identical to the printed digits: the warp takes no actuator power (eq. 9)."},
    "9": {("PASS", "PASS"): "Only the passive air cab's relative roll changes (82.5 % to 85.7 % of the chassis "
                            "peak): its front stabiliser now also acts on the cab's twist. The active cab, "
                            "which has no stabiliser, is unchanged."},
    "9b": {("PASS", "PASS"): "As claim 9 (air cab 83.1 % to 86.3 %)."},
}


def _kind(scenario: str) -> str:
    for k in ("io", "braking", "dlc", "asphalt"):
        if scenario.startswith(k):
            return k
    return "bump"


@dataclass
class Report:
    out: Path
    runs: dict[tuple[str, str], pd.DataFrame] = field(default_factory=dict)
    metrics: dict[tuple[str, str], dict[str, float]] = field(default_factory=dict)
    meta: dict[tuple[str, str], dict] = field(default_factory=dict)
    failed: dict[tuple[str, str], str] = field(default_factory=dict)
    claims: list[ClaimOutcome] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    wall_time: float = 0.0
    command: str = ""
    cab_model: str = "rigid"


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------------
# What a report run records, and the system files it runs
# ---------------------------------------------------------------------------------------------------

#: Plant diagnostics the metrics need besides the interface (the static corner loads: dynamic power).
EXTRA_SIGNALS = ["static_load_front", "static_load_rear"]
#: The twisting cab's own state (local variables of the plant, recorded by name).
WARP_SIGNALS = ["cabin_warp", "cabin_warp_rate"]


def _interface_signals() -> list[str]:
    """Every input and output of the published plant interface (fmus/cabin_plant/interface.toml)."""
    import tomllib

    from fmus.interface import INTERFACE_FILE

    return [v["name"] for v in tomllib.loads(INTERFACE_FILE.read_text(encoding="utf-8"))["variables"]]


def report_outputs(cab_model: str = "rigid") -> list[str]:
    """What a report run records at 1 kHz: all plant interface signals (road inputs, commands, strokes,
    stroke rates, accelerations, angles, forces, power), the static loads, the cab model's extra
    state, and the controller's modal inputs; enough to recompute every metric and figure."""
    names = _interface_signals() + EXTRA_SIGNALS + (WARP_SIGNALS if CAB_MODELS[cab_model].get("cab_warp") else [])
    return [P + n for n in names] + ["controller.uC_*", "controller.uA_*"]


REPORT_OUTPUTS = report_outputs()


def _with_cab(config: Configuration, cab_model: str) -> Configuration:
    extra = CAB_MODELS[cab_model]
    return replace(config, plant_parameters={**config.plant_parameters, **extra}) if extra else config


def _report_toml(scenario: Scenario, config: Configuration, inputs, outputs: list[str], cab_model: str) -> str:
    """The committed system file's text with the report's cab model and recorded outputs written in."""
    keep = [o for o in outputs if config.controlled or not o.startswith("controller.")]
    lines = []
    for line in system_toml(scenario, config, inputs).splitlines():
        if line.startswith("# Run: cosim run scenarios/systems/"):
            line = (f"# Report copy (cab model {cab_model!r}, outputs as recorded). Run it inside the report "
                    f"folder: cosim run systems/{case_name(scenario.name, config.name)}.toml")
        elif line.startswith("variables = ["):
            line = "variables = [" + ", ".join(f'"{o}"' for o in keep) + "]"
        lines.append(line)
    return "\n".join(lines) + "\n"


def prepare_systems(selected: list[tuple[Scenario, Configuration]], directory: Path, cab_model: str = "rigid") -> None:
    """Write the system files and input CSVs of ``selected`` into ``directory`` (the report's systems/)."""
    directory.mkdir(parents=True, exist_ok=True)
    outputs = report_outputs(cab_model)
    inputs: dict[str, ScenarioInputs] = {}
    for s, c in selected:
        if s.name not in inputs:
            inputs[s.name] = s.inputs()
            write_inputs(s, directory, inputs[s.name])
        text = _report_toml(s, _with_cab(c, cab_model), inputs[s.name], outputs, cab_model)
        system_path(s.name, c.name, directory).write_text(text, encoding="utf-8")


def _with_realisations(selected: list[tuple[Scenario, Configuration]], count: int) -> list[tuple[Scenario, Configuration]]:
    """The selected cases, then the other road realisations of the stochastic ones (``count`` in all)."""
    extra = []
    for name in dict.fromkeys(s.name for s, _ in selected):
        for r in realisations(name, count)[1:]:
            extra += [(r, c) for s, c in selected if s.name == name]
    return list(selected) + extra


# ---------------------------------------------------------------------------------------------------
# Running
# ---------------------------------------------------------------------------------------------------


def run_case(scenario: Scenario, config: Configuration, out: Path, *, stop_time: float | None = None,
             progress: Callable | None = None, systems_dir: Path | None = None,
             outputs: list[str] | None = None):
    """Run one system file and return the cosim ``Result`` (CSV in ``out/runs/<case>/``).

    ``outputs`` replaces the file's ``[outputs] variables``; names of components the system does not
    have (the controller in a passive run) are dropped. The rows also stay in memory, so ``result.df``
    is the frame the CSV reads back as without reading it (a failed run's ``SimulationError.result``
    likewise).
    """
    import cosim

    system = cosim.load_system(system_path(scenario.name, config.name, systems_dir))
    if outputs is not None:
        system.spec = system.spec.with_outputs(variables=[o for o in outputs
                                                          if o.split(".")[0] in system.spec.components])
    return system.run(out=Path(out) / "runs" / case_name(scenario.name, config.name), stop_time=stop_time,
                      progress=progress, keep=True)


def _keep(df: pd.DataFrame) -> pd.DataFrame:
    wanted = [P + s for s in KEY_SIGNALS] + [c for c in df.columns if c.startswith("controller.")]
    return df[[c for c in wanted if c in df.columns]].copy()


def _run_and_evaluate(s: Scenario, c: Configuration, out: Path, stop_time: float | None, progress: Callable | None,
                      systems_dir: Path | None, outputs: list[str] | None) -> tuple[dict, dict, pd.DataFrame | None]:
    """One case: run it (CSV in ``out/runs/<case>/``) and evaluate it; (sidecar, metrics, kept signals)."""
    result = run_case(s, c, out, stop_time=stop_time, progress=progress, systems_dir=systems_dir, outputs=outputs)
    df = result.df
    return dict(result.meta), evaluate(s, c, df), (_keep(df) if s.name in SCENARIOS else None)


def _failure(exc: BaseException) -> str:
    from cosim.errors import CosimError

    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text if isinstance(exc, CosimError) else f"{type(exc).__name__}: {text}"


def _case_line(i: int, n: int, case: tuple[Scenario, Configuration], outcome: object) -> str:
    s, c = case
    if isinstance(outcome, BaseException):
        return f"[{i}/{n}] {s.name} / {c.name}: FAILED: {_failure(outcome)}"
    m = outcome[1]  # type: ignore[index]
    return f"[{i}/{n}] {s.name} / {c.name}: " + (f"RCI {m['rci']:.4f} m/s^2" if "rci" in m else "done")


def _record(report: Report, key: tuple[str, str], outcome: object) -> None:
    if isinstance(outcome, BaseException):
        report.failed[key] = _failure(outcome)
        return
    meta, metrics, kept = cast(tuple[dict, dict, "pd.DataFrame | None"], outcome)
    report.meta[key] = meta
    report.metrics[key] = metrics
    if kept is not None:
        report.runs[key] = kept


def _engine(jobs: int, n_cases: int, quiet: bool) -> Any:
    """The local Dask cluster (cosim.sweep's engine) for ``jobs`` parallel jobs over ``n_cases`` cases, not
    started: ``jobs - 1`` worker processes, this process being the other job (``Engine.map(local=True)``:
    it runs cases from the first moment, while the workers start, and one worker start fewer is paid)."""
    from cosim.sweep.engine import Engine

    # the workers import what the cases and figures need while they start, not at their first task
    return Engine(workers=max(1, min(jobs, n_cases) - 1), quiet=quiet, log=_log,
                  preload=("scenarios.report", "scenarios.figures"))


@contextlib.contextmanager
def _cluster(given: Any, jobs: int, n_cases: int, quiet: bool) -> Iterator[Any]:
    """``given`` (an engine started or starting, left open), else ``_engine`` started in the background here
    (its workers start while this process already runs cases) and closed at the end."""
    if given is not None:
        yield given
        return
    engine = _engine(jobs, n_cases, quiet)
    engine.start_in_background()
    try:
        yield engine
    finally:
        engine.close()


def _run_parallel(selected: list[tuple[Scenario, Configuration]], out: Path, report: Report, engine: Any, *,
                  stop_time: float | None, quiet: bool, systems_dir: Path | None, outputs: list[str] | None) -> None:
    """The cases shared between this process and ``engine``'s workers (it may still be starting: they join
    when it is up), recorded in case order, so report.md, metrics.csv and every
    result CSV are the same as from a sequential run."""
    from cosim.cli import Progress

    outcomes: dict[int, object] = {}
    calls = [(s, c, out, stop_time, None, systems_dir, outputs) for s, c in selected]
    shown = 0
    for i, outcome in engine.map(_run_and_evaluate, calls, progress=None if quiet else Progress(delay=0.0),
                                 local=True):
        outcomes[i] = outcome
        while not quiet and shown in outcomes:   # one line per case, in case order as they are known
            _log(_case_line(shown + 1, len(selected), selected[shown], outcomes[shown]))
            shown += 1
    for i, (s, c) in enumerate(selected):
        _record(report, (s.name, c.name), outcomes[i])


def run_cases(selected: Iterable[tuple[Scenario, Configuration]], out: Path, *, stop_time: float | None = None,
              quiet: bool = False, systems_dir: Path | None = None, report: Report | None = None,
              outputs: list[str] | None = REPORT_OUTPUTS, jobs: int = 1, engine: Any = None) -> Report:
    """Run the cases (progress on stderr), evaluate each; failures are kept, not hidden.

    ``jobs`` > 1 runs them as that many parallel jobs, this process one of them (identical results), with
    the workers of ``engine`` if given (a ``cosim.sweep.engine.Engine``, started or starting, left open),
    else of a cluster of its own started in the background. Road realisations
    (``<scenario>_seed<N>``) are evaluated but their time series are not kept in memory (figures
    use the main realisation).
    """
    from cosim.cli import Progress

    report = report or Report(out=Path(out))
    selected = list(selected)
    t_all = time.perf_counter()
    if jobs > 1 and len(selected) > 1:
        with _cluster(engine, jobs, len(selected), quiet) as engine:
            if not quiet:
                n = engine.workers or jobs - 1
                _log(f"{len(selected)} runs in this process and {n} worker process{'es' if n > 1 else ''} ...")
            _run_parallel(selected, out, report, engine, stop_time=stop_time, quiet=quiet, systems_dir=systems_dir,
                          outputs=outputs)
        if engine.start_error is not None and not quiet:
            _log(f"note: the worker processes did not start ({_failure(engine.start_error)}): every case ran here")
        report.wall_time += time.perf_counter() - t_all
        return report
    for i, (s, c) in enumerate(selected, start=1):
        key = (s.name, c.name)
        if not quiet:
            _log(f"[{i}/{len(selected)}] {s.name} / {c.name} ({(stop_time or s.duration):g} s simulated) ...")
        t0 = time.perf_counter()
        try:
            outcome: object = _run_and_evaluate(s, c, out, stop_time, None if quiet else Progress(), systems_dir,
                                                outputs)
        except Exception as exc:  # noqa: BLE001 - a failed run or evaluation is listed, never hidden
            outcome = exc
        _record(report, key, outcome)
        if not quiet:
            if key in report.failed:
                _log(f"    FAILED: {report.failed[key]}")
                continue
            m = report.metrics[key]
            rci = f"RCI {m['rci']:.4f} m/s^2" if "rci" in m else ""
            _log(f"    done in {time.perf_counter() - t0:.1f} s  {rci}")
    report.wall_time += time.perf_counter() - t_all
    return report


# ---------------------------------------------------------------------------------------------------
# Text output
# ---------------------------------------------------------------------------------------------------


def _fmt(value: float | None, scale: float, spec: str) -> str:
    if value is None:
        return "–"
    if isinstance(value, float) and not math.isfinite(value):
        return "n/a"
    return format(value * scale, spec)


def _claim_lines(report: Report) -> list[str]:
    ran = [o for o in report.claims if o.verdict != "not run"]
    cut = [o for o in report.claims if o.ours == "not run in full"]
    lines = []
    if cut:
        lines.append(f"{len(cut)} claim(s) not checked: their runs were cut short by --stop-time")
    if ran:
        lines.append(f"Paper claims (docs/assumptions.md §7), cab model {report.cab_model!r}:")
        for o in ran:
            note = f"; {o.note}" if o.note and o.passed is not None else ""
            lines.append(f"  [{o.verdict:>4}] {o.claim.id:<3} {o.claim.test}: {o.ours}{note}  (band: {o.claim.band})")
    return lines


def summary_lines(report: Report) -> list[str]:
    """The console summary: RCI per configuration and scenario with the change against air, then claims."""
    lines: list[str] = []
    by_scenario: dict[str, list[str]] = {}
    for (s, c) in report.metrics:
        if s in SCENARIOS:
            by_scenario.setdefault(s, []).append(c)
    for s, configs in by_scenario.items():
        n = len({x for x, _ in report.metrics if base_scenario(x) == s})
        lines.append(f"{SCENARIOS[s].title}" + (f" (main road seed; {n} seeds in the claims)" if n > 1 else ""))
        air = report.metrics.get((s, "air"), {}).get("rci")
        for c in configs:
            m = report.metrics[(s, c)]
            if "rci" not in m:
                continue
            vs = f"  {-reduction(air, m['rci']):+6.1f} % vs air" if air and air > 1e-6 and c != "air" else ""
            stops = f"  bump-stop contacts {m.get('bumpstop_contacts', 0):.0f}" if "bumpstop_contacts" in m else ""
            lines.append(f"  {c:<15} RCI {m['rci']:.4f} m/s^2{vs}{stops}")
    lines += _claim_lines(report)
    for key, msg in report.failed.items():
        lines.append(f"  FAILED {key[0]}/{key[1]}: {msg}")
    return lines


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


VERDICT_MD = {"PASS": "✅ pass", "MISS": "❌ **missed**", "info": "info", "not run": "not run"}


def _note(claim_id: str, verdict: str, cab_model: str) -> str | None:
    """Our explanation of a verdict, for this cab model (shown only while the verdict still holds)."""
    return NOTES_BY_CAB.get(cab_model, {}).get(claim_id, {}).get(verdict) or NOTES.get(claim_id, {}).get(verdict)


def _md_header(report: Report) -> list[str]:
    lines = ["# cabin-cosim: reproduction of Evers et al., ACC 2009 (§V)", ""]
    lines.append(f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `{report.command}` "
                 f"({len(report.metrics)} runs, {report.wall_time:.0f} s). Cab model: **{report.cab_model}** "
                 f"(plant parameters {CAB_MODELS[report.cab_model] or 'defaults'}).")
    fmus: dict[str, str] = {}
    for meta in report.meta.values():
        for name, comp in meta.get("components", {}).items():
            fmus.setdefault(name, f"`{Path(str(comp.get('fmu', '?'))).name}` (FMI {comp.get('fmi_version', '?')}, "
                                  f"GUID {comp.get('guid', '?')})")
    if fmus:
        lines.append("FMUs: " + "; ".join(f"{n} {d}" for n, d in fmus.items()) + ".")
    lines.append("Communication step and controller sample time 1 ms; comfort channels evaluated at 1 kHz. "
                 "Bands are the agreed reading of the paper's claims, not tuning targets: no parameter was "
                 f"changed to meet them. Claims on the random road are graded on the mean over {MIN_REALISATIONS} "
                 "road seeds, with the spread shown (docs/assumptions.md §7).")
    return lines + [""]


def _md_claims(report: Report) -> list[str]:
    ran = [o for o in report.claims if o.verdict != "not run"]
    graded = [o for o in ran if o.passed is not None]
    lines = ["## The paper's claims against ours", ""]
    not_run = [o for o in report.claims if o.verdict == "not run" and o.ours == "not run"]
    cut = [o for o in report.claims if o.ours == "not run in full"]
    if cut:
        lines += [f"⚠ {len(cut)} claim(s) not checked because their runs were cut short with --stop-time "
                  f"({', '.join(o.claim.id for o in cut)}).", ""]
    if graded:
        lines += [f"**{sum(bool(o.passed) for o in graded)} of {len(graded)} bands met.**", ""]
    if ran:
        lines += ["| # | test | paper | band | ours | verdict |", "|---|---|---|---|---|---|"]
    for o in ran:
        ours = o.ours + (f" ({o.note})" if o.note else "")
        lines.append(f"| {o.claim.id} | {_md_escape(o.claim.test)} | {_md_escape(o.claim.paper)} | "
                     f"{_md_escape(o.claim.band)} | {_md_escape(ours)} | {VERDICT_MD[o.verdict]} |")
    lines.append("")
    if not_run:
        lines += [f"{len(not_run)} more claim(s) need scenarios that were not run here "
                  f"({', '.join(o.claim.id for o in not_run)}); `cosim report` runs them all.", ""]
    missed = [o for o in graded if not o.passed]
    if missed:
        lines += ["### Missed bands", ""]
        for o in missed:
            lines.append(f"* **{o.claim.id} ({o.claim.test})**: {o.ours}. "
                         + (_note(o.claim.id, "MISS", report.cab_model) or "Not explained yet."))
        lines.append("")
    remarks = [o for o in ran if o.passed is not False and _note(o.claim.id, o.verdict, report.cab_model)]
    if remarks:
        lines += ["### Remarks", ""]
        lines += [f"* **{o.claim.id} ({o.claim.test})**: {_note(o.claim.id, o.verdict, report.cab_model)}"
                  for o in remarks]
        lines.append("")
    if report.failed:
        lines += ["### Runs that failed", ""]
        lines += [f"* `{s}` / `{c}`: {_md_escape(msg)}" for (s, c), msg in report.failed.items()]
        lines.append("")
    return lines


def _md_scenario(report: Report, s: str, fig_names: list[str], first_io: str) -> list[str]:
    sc = SCENARIOS[s]
    lines = [f"## {sc.title}", ""]
    lines.append(f"Paper {sc.paper}. System files: "
                 + ", ".join(f"`systems/{case_name(s, c)}.toml`" for c in sc.configurations)
                 + f" (in this folder). Evaluation window {sc.window[0]:g}–{sc.window[1]:g} s.")
    lines.append("")
    lines += [f"* [assumption] {a}" for a in sc.assumptions]
    lines.append("")
    cols = METRIC_COLUMNS["common"] + METRIC_COLUMNS.get(_kind(s), [])
    configs = [c for c in sc.configurations if (s, c) in report.metrics]
    if configs:
        present = [col for col in cols if any(col[0] in report.metrics[(s, c)] for c in configs)]
        lines.append("| configuration | " + " | ".join(h for _, h, _, _ in present) + " |")
        lines.append("|---|" + "---:|" * len(present))
        for c in configs:
            m = report.metrics[(s, c)]
            lines.append(f"| {CONFIGURATIONS[c].label} | "
                         + " | ".join(_fmt(m.get(k), sc_, f) for k, _, sc_, f in present) + " |")
        lines.append("")
        if _kind(s) == "io":
            lines += ["I/O leakage in % of the response mode's reaction to its own step (peak |Δ acceleration| "
                      "within 5 s of the step); levelling time = back within 10 % of the peak relative deviation, "
                      "measured until the next step of a coupled mode (heave and pitch) or the end of the run.", ""]
    for name in fig_names:
        if f"_{s}_" in name or (name.startswith("fig2_io") and s == first_io):
            lines += [f"![{name}]({name})", ""]
    return lines


def _md_seeds(report: Report) -> list[str]:
    from .sensitivity import seed_table, seed_table_markdown

    table = seed_table(report.metrics)
    if table is None or len(table) < 2:
        return []
    return ["## Asphalt: every road realisation", "",
            f"The asphalt claims are graded on the mean over these {len(table)} ISO 8608 class A realisations "
            "(RCI per configuration; reductions in percent, + = lower RCI); the per-scenario table above shows "
            "the main seed.", "", *seed_table_markdown(table), ""]


def write_markdown(report: Report) -> Path:
    """report.md: the claims table first, then one section per scenario with its metrics and figures."""
    fig_names = [p.name for p in report.figures]
    scenario_names = [s for s in dict.fromkeys([s for s, _ in report.metrics] + [s for s, _ in report.failed])
                      if s in SCENARIOS]
    first_io = next((x for x in scenario_names if x.startswith("io_")), "")
    lines = _md_header(report) + _md_claims(report)
    for s in scenario_names:
        lines += _md_scenario(report, s, fig_names, first_io)
    lines += _md_seeds(report)
    lines += ["## Files", "",
              "* `metrics.csv`: every metric of every run (road realisations included); `claims.json`: the table "
              "above as data.",
              "* `systems/`: the system files and input CSVs that ran; `cosim run systems/<case>.toml` in this "
              "folder reruns a case.",
              "* `runs/<case>/result.csv`: every plant interface signal at 1 kHz (with a JSON sidecar that names "
              "the input file it used).", ""]
    path = report.out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def write_tables(report: Report) -> list[Path]:
    out = report.out
    rows = [{"scenario": s, "configuration": c, "seed": seed_of(s), "cab_model": report.cab_model, **m}
            for (s, c), m in report.metrics.items()]
    paths = []
    if rows:
        p = out / "metrics.csv"
        pd.DataFrame(rows).to_csv(p, index=False)
        paths.append(p)
    p = out / "claims.json"
    p.write_text(json.dumps([{"id": o.claim.id, "test": o.claim.test, "paper": o.claim.paper, "band": o.claim.band,
                              "ours": o.ours, "note": o.note, "verdict": o.verdict, "cab_model": report.cab_model}
                             for o in report.claims], indent=2) + "\n", encoding="utf-8")
    paths.append(p)
    return paths


def finish(report: Report, engine: Any = None) -> Report:
    """Claims, figures, tables and report.md for whatever has run; the figures as tasks of ``engine`` if given
    (the one the cases ran on: no second cluster start, and they are drawn in parallel)."""
    from .figures import all_figures

    report.out.mkdir(parents=True, exist_ok=True)
    report.claims = check_claims(report.metrics)
    report.figures = all_figures(report.runs, report.metrics, report.out, engine=engine)
    write_tables(report)
    write_markdown(report)
    return report


#: cases each worker must get before the default (no --jobs) starts a cluster: below that its start costs more
#: than the workers save (`cosim scenario bump_20kmh`, 4 cases: 2.8-3.8 s in-process, 3.6-5.2 s with --jobs 2,
#: this process and one worker; 7-8.4 s when it was two workers)
CASES_PER_WORKER = 8


def default_jobs(n_cases: int) -> int:
    """Jobs for ``n_cases`` when none are asked for: one per core, as many as get CASES_PER_WORKER cases each."""
    from cosim.sweep.engine import default_workers

    return max(1, min(default_workers(), n_cases // CASES_PER_WORKER))


def report_cases(scenarios: list[str] | None, configurations: list[str] | None, stop_time: float | None,
                 asphalt_seeds: int = MIN_REALISATIONS) -> list[tuple[Scenario, Configuration]]:
    """The cases a report runs: the selection, and the other road realisations of its stochastic scenarios
    (full-length runs only)."""
    selected = cases(scenarios, configurations)
    return _with_realisations(selected, max(1, asphalt_seeds)) if stop_time is None else selected


def run_report(out: Path | str, scenarios: list[str] | None = None, configurations: list[str] | None = None, *,
               stop_time: float | None = None, quiet: bool = False, command: str = "",
               systems_dir: Path | None = None, asphalt_seeds: int = MIN_REALISATIONS,
               cab_model: str = "rigid", jobs: int | None = 1, engine: Any = None) -> Report:
    """Run the selected scenarios (default: all) and write the report into ``out``.

    The system files and inputs are written into ``out/systems/`` first (with ``cab_model``'s plant
    parameters) and run from there; ``systems_dir`` runs existing system files instead (then the
    cab model must be the default); ``jobs`` > 1 runs the cases in parallel, None as ``default_jobs`` says,
    with the workers of ``engine`` if given (started or starting, left open: ``run_comparison`` shares one).
    A stochastic scenario (the asphalt) runs with ``asphalt_seeds``
    road realisations in all (full-length runs only; at least ``MIN_REALISATIONS`` grade its claims).
    """
    if cab_model not in CAB_MODELS:
        raise ValueError(f"unknown cab model {cab_model!r} (known: {', '.join(CAB_MODELS)})")
    if systems_dir is not None and CAB_MODELS[cab_model]:
        raise ValueError("a cab model other than the default needs the report's own system files (no systems_dir)")
    out = Path(out)
    report = Report(out=out, command=command or "scenarios.report.run_report", cab_model=cab_model)
    selected = report_cases(scenarios, configurations, stop_time, asphalt_seeds)
    jobs = default_jobs(len(selected)) if jobs is None else jobs
    # the report's own system files (outputs in them), or existing ones run with the report's outputs
    outputs = None if systems_dir is None else report_outputs(cab_model)
    systems = out / "systems" if systems_dir is None else systems_dir

    def prepare() -> None:
        if systems_dir is None:
            prepare_systems(selected, systems, cab_model)

    if jobs <= 1 or len(selected) < 2:
        prepare()
        run_cases(selected, out, stop_time=stop_time, quiet=quiet, systems_dir=systems, report=report,
                  outputs=outputs)
        return finish(report)
    # one cluster for the cases and the figures; its workers start while the system files are written
    with _cluster(engine, jobs, len(selected), quiet) as engine:
        prepare()
        run_cases(selected, out, stop_time=stop_time, quiet=quiet, systems_dir=systems, report=report,
                  outputs=outputs, jobs=jobs, engine=engine)
        return finish(report, engine)


# ---------------------------------------------------------------------------------------------------
# Rigid against twisting cab
# ---------------------------------------------------------------------------------------------------


def run_comparison(out: Path | str, scenarios: list[str] | None = None, configurations: list[str] | None = None, *,
                   cab_models: tuple[str, ...] = ("rigid", "warp"), **kwargs) -> dict[str, Report]:
    """``run_report`` for each cab model into ``out/<cab model>/``, then the claims side by side in
    ``out/report.md`` (and ``out/comparison.json``); with ``jobs`` > 1 both reports share one cluster."""
    out = Path(out)
    jobs = kwargs.pop("jobs", 1)
    n = len(report_cases(scenarios, configurations, kwargs.get("stop_time"),
                         kwargs.get("asphalt_seeds", MIN_REALISATIONS)))
    jobs = default_jobs(n) if jobs is None else jobs
    both = _cluster(None, jobs, n, bool(kwargs.get("quiet"))) if jobs > 1 else contextlib.nullcontext()
    with both as engine:   # one cluster for both reports
        reports = {m: run_report(out / m, scenarios, configurations, cab_model=m, jobs=jobs, engine=engine, **kwargs)
                   for m in cab_models}
    write_comparison(out, reports)
    return reports


def _change(claim_id: str, before: ClaimOutcome, after: ClaimOutcome) -> str:
    text = CHANGES.get(claim_id, {}).get((before.verdict, after.verdict))
    if text:
        return text
    if (before.ours, before.note) == (after.ours, after.note):
        return "identical to the printed digits"
    if before.verdict == after.verdict:
        return "same verdict"
    return "verdict changed; not explained yet"


def comparison_lines(reports: dict[str, Report]) -> list[str]:
    """The claims of two cab models side by side, with our explanation of each change."""
    (ma, a), (mb, b) = list(reports.items())[:2]
    by_id = {o.claim.id: o for o in b.claims}
    lines = [f"| # | test | paper | band | {ma} cab: ours | | {mb} cab: ours | | what changed and why |",
             "|---|---|---|---|---|---|---|---|---|"]
    for o in a.claims:
        p = by_id.get(o.claim.id)
        if p is None or (o.verdict == "not run" and p.verdict == "not run"):
            continue
        cells = [o.claim.id, o.claim.test, o.claim.paper, o.claim.band, o.ours, VERDICT_MD[o.verdict], p.ours,
                 VERDICT_MD[p.verdict], _change(o.claim.id, o, p)]
        lines.append("| " + " | ".join(_md_escape(c) for c in cells) + " |")
    return lines


def write_comparison(out: Path, reports: dict[str, Report]) -> Path:
    (ma, a), (mb, b) = list(reports.items())[:2]
    count = lambda r: (sum(bool(o.passed) for o in r.claims if o.passed is not None),  # noqa: E731
                       sum(o.passed is not None for o in r.claims))
    lines = ["# cabin-cosim: the paper's claims with a rigid and with a twisting cab", "",
             f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `{a.command}`. Two full "
             f"reports: [{ma}]({ma}/report.md) (plant parameters {CAB_MODELS[ma] or 'defaults'}) and "
             f"[{mb}]({mb}/report.md) ({CAB_MODELS[mb] or 'defaults'}); the cab models are described in "
             "docs/assumptions.md §5. Same scenarios, seeds, controller and bands; no parameter tuned to a band.",
             "", f"**{ma}: {count(a)[0]} of {count(a)[1]} bands met; {mb}: {count(b)[0]} of {count(b)[1]}.**", "",
             *comparison_lines(reports), ""]
    out.mkdir(parents=True, exist_ok=True)
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    data = [{"id": o.claim.id, **{m: {"ours": x.ours, "verdict": x.verdict, "note": x.note}
                                  for m, x in ((ma, o), (mb, next(q for q in b.claims if q.claim.id == o.claim.id)))},
             "change": _change(o.claim.id, o, next(q for q in b.claims if q.claim.id == o.claim.id))}
            for o in a.claims]
    (out / "comparison.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return path
