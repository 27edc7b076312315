"""Run the paper's scenarios, compute the metrics, draw the figures, write ``report.md``.

``run_report(out, scenarios=None, configurations=None)`` is what ``cosim report`` and
``cosim scenario NAME`` call. Layout of ``out``::

    report.md           figures, metrics table per scenario, the paper's claims with bands and verdicts
    metrics.csv         every metric of every run (one row per scenario and configuration)
    claims.json         the claims table as data
    fig*.png            the figures (paper Figs. 2-8)
    runs/<case>/result.csv (+ .json sidecar)   the raw co-simulation results, 1 kHz
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping

import pandas as pd

from .claims import ClaimOutcome, check_claims, reduction
from .definitions import CONFIGURATIONS, SCENARIOS, Configuration, Scenario, case_name, cases
from .evaluation import KEY_SIGNALS, P, evaluate
from .systems import SYSTEMS_DIR, system_path

__all__ = ["Report", "run_case", "run_cases", "run_report", "write_markdown", "summary_lines", "METRIC_COLUMNS"]

#: Metrics shown in the per-scenario tables of report.md (all of them go to metrics.csv).
METRIC_COLUMNS: dict[str, list[tuple[str, str, float, str]]] = {
    # key: (metric, header, scale, format)
    "common": [("rci", "RCI [m/s²]", 1.0, ".4f"), ("a_wx_rms", "a_wx", 1.0, ".4f"), ("a_wy_rms", "a_wy", 1.0, ".4f"),
               ("a_wz_rms", "a_wz", 1.0, ".4f"), ("a_wz_vdv", "VDV_z [m/s^1.75]", 1.0, ".3f"),
               ("stroke_peak", "peak stroke [mm]", 1000.0, ".1f"), ("bumpstop_contacts", "stop contacts", 1.0, ".0f"),
               ("bumpstop_duration", "stop time [ms]", 1000.0, ".0f"), ("power_peak", "P peak [kW]", 1e-3, ".2f"),
               ("power_mean_signed", "P mean [W]", 1.0, ".0f")],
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
                ("roll_psd_peak_9hz", "PSD peak ~9 Hz", 1.0, ".1f"),
                ("roll_psd_peak_20hz", "PSD peak ~20 Hz", 1.0, ".1f")],
}

#: What we found out about a claim's outcome, by claim id and verdict. Written from the runs of
#: 2026-12-13 (plant with the three-section frame); a note is shown only while its verdict holds, so a
#: changed model cannot leave a stale explanation behind.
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
        "In our plant the 9 Hz roll resonance is a chassis mode (frame torsion). The cabin sits on it as a "
        "passenger, so the passive damper d_s is mainly a path that carries the 7-25 Hz chassis motion into"
        " the cab (driver acceleration r.m.s. in 7-12 Hz: vertical 0.029 m/s^2 with d_s = 0 against 0.060 "
        "m/s^2 with d_s = 4000, lateral 0.077 against 0.097 m/s^2), while the actuators (10 Hz bandwidth) "
        "cannot damp it either way. In the paper's 44-DOF model these resonances apparently involve the cab"
        " suspension itself, so damping them pays off; our reduced chassis cannot reproduce that without "
        "guessing its mode shapes. Both active variants beat the air cab clearly (claim 5), and on the bump"
        " d_s = 4000 is far better than d_s = 0 (claim 11).")},
    "6": {"PASS": (
        "Our asphalt peak power (about 0.5 kW, summed over the four actuators) is within the band but about"
        " 7 times below the paper's 3.5 kW. The paper's measured road is unknown; ISO class A is the "
        "smoothest ISO class (typical of good roads, docs/assumptions.md §3.2). Because the actuators carry the "
        "static weight (docs/assumptions.md §1.4 option (a)), the power is dominated by that force times the stroke "
        "rate and grows about linearly with the road amplitude: the same road at class B (twice as rough) "
        "gives a 1.1 kW peak (RCI exactly twice). On the bump the peak is about 5 kW.")},
    "2b": {"info": (
        "With d_s = 4000 the front stroke peaks at -37.7 mm at 5.20 s and +33.9 mm at 5.45 s, the times of "
        "the paper's spikes (5.2 and 5.4 s), but 2.3 mm short of our 40 mm free travel [assumption: "
        "docs/assumptions.md §5], so no contact; with d_s = 0 the stops are hit at 5.17 and 5.38 s. What-if, not used"
        " for any band: with 36 mm free travel (`--set plant.bumpstop_free_travel=0.036`, the calibration "
        "fmus/README.md mentions) the active cab touches its stops twice (68 ms), the air cab too (84 ms), "
        "and the RCI reduction is 29.5 % instead of 31.8 %.")},
    "7": {"PASS": (
        "Heave levels in about 3 s. The roll mode takes longer than 5 s to come back within 10 % (its "
        "slowest closed-loop pole has tau = 2.6 s with the Table I gains, controller/README.md), pitch "
        "about 4.6 s; the paper's sentence is read as the heave levelling.")},
    "4": {"PASS": (
        "Inside the band, but at its upper edge: the air cab is about 20 % better than the steel cab "
        "(paper: 11 %), and with other road seeds the reduction reaches 20-22 % (see the sensitivity "
        "table), i.e. just outside. Our passive cabs are docs/assumptions.md §5 assumptions (steel 45 kN/m, 6.7 kN "
        "s/m; air 15 kN/m, 4 kN s/m, both with a 150 kN m/rad roll stabiliser); the paper's are not "
        "published.")},
    "5c": {"MISS": (
        "The 9 Hz peak (frame torsion, axle hop) is strong in every configuration. Near 20 Hz our frame's "
        "modes (second torsion 20.0 Hz, bending 19.9 Hz) show in the active d_s = 0 cab roll acceleration "
        "only as a weak bump (about 0.3 decades, below the 0.5-decade prominence the check asks for); the "
        "air cab shows a clear 20.0 Hz peak. The active d_s = 0 spectrum has a peak near 23 Hz, outside the "
        "18-22 Hz band, which we do not count as the paper's 20 Hz resonance.")},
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
    seed_table: pd.DataFrame | None = None


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


#: What the report records of each run (1 kHz): the signals its metrics and figures use, not all of
#: ``plant.*`` (which the system files record for a user's own ``cosim run``), to keep results small.
REPORT_OUTPUTS = [P + s for s in KEY_SIGNALS] + ["controller.force_cmd_*", "controller.uC_*", "controller.uA_*"]


def run_case(scenario: Scenario, config: Configuration, out: Path, *, stop_time: float | None = None,
             progress: Callable | None = None, systems_dir: Path | None = None,
             outputs: list[str] | None = None):
    """Run one system file and return the cosim ``Result`` (CSV in ``out/runs/<case>/``).

    ``outputs`` replaces the file's ``[outputs] variables``; names of components the system does not
    have (the controller in a passive run) are dropped.
    """
    import cosim

    system = cosim.load_system(system_path(scenario.name, config.name, systems_dir))
    if outputs is not None:
        system.spec.outputs.variables = [o for o in outputs if o.split(".")[0] in system.spec.components]
    return system.run(out=Path(out) / "runs" / case_name(scenario.name, config.name), stop_time=stop_time,
                      progress=progress)


def _keep(df: pd.DataFrame) -> pd.DataFrame:
    wanted = [P + s for s in KEY_SIGNALS] + [c for c in df.columns if c.startswith("controller.")]
    return df[[c for c in wanted if c in df.columns]].copy()


def run_cases(selected: Iterable[tuple[Scenario, Configuration]], out: Path, *, stop_time: float | None = None,
              quiet: bool = False, systems_dir: Path | None = None, report: Report | None = None,
              outputs: list[str] | None = None) -> Report:
    """Run the cases one after another (progress on stderr), evaluate each; failures are kept, not hidden."""
    from cosim.cli import Progress
    from cosim.errors import CosimError

    report = report or Report(out=Path(out))
    selected = list(selected)
    t_all = time.perf_counter()
    for i, (s, c) in enumerate(selected, start=1):
        key = (s.name, c.name)
        if not quiet:
            _log(f"[{i}/{len(selected)}] {s.name} / {c.name} ({(stop_time or s.duration):g} s simulated) ...")
        t0 = time.perf_counter()
        try:
            result = run_case(s, c, out, stop_time=stop_time, progress=None if quiet else Progress(),
                              systems_dir=systems_dir, outputs=outputs or REPORT_OUTPUTS)
            df = result.df
            report.meta[key] = dict(result.meta)
            report.metrics[key] = evaluate(s, c, df)
            report.runs[key] = _keep(df)
        except Exception as exc:  # noqa: BLE001 - a failed run or evaluation is listed, never hidden
            text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            report.failed[key] = text if isinstance(exc, CosimError) else f"{type(exc).__name__}: {text}"
            if not quiet:
                _log(f"    FAILED: {report.failed[key]}")
            continue
        if not quiet:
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


def summary_lines(report: Report) -> list[str]:
    """The console summary: RCI per configuration and scenario with the change against air, then claims."""
    lines: list[str] = []
    by_scenario: dict[str, list[str]] = {}
    for (s, c) in report.metrics:
        by_scenario.setdefault(s, []).append(c)
    for s, configs in by_scenario.items():
        lines.append(f"{SCENARIOS[s].title}")
        air = report.metrics.get((s, "air"), {}).get("rci")
        for c in configs:
            m = report.metrics[(s, c)]
            if "rci" not in m:
                continue
            vs = f"  {-reduction(air, m['rci']):+6.1f} % vs air" if air and air > 1e-6 and c != "air" else ""
            stops = f"  bump-stop contacts {m.get('bumpstop_contacts', 0):.0f}" if "bumpstop_contacts" in m else ""
            lines.append(f"  {c:<15} RCI {m['rci']:.4f} m/s^2{vs}{stops}")
    ran = [o for o in report.claims if o.verdict != "not run"]
    cut = [o for o in report.claims if o.ours == "not run in full"]
    if cut:
        lines.append(f"{len(cut)} claim(s) not checked: their runs were cut short by --stop-time")
    if ran:
        lines.append("Paper claims (docs/assumptions.md §7):")
        for o in ran:
            note = f"; {o.note}" if o.note and o.passed is not None else ""
            lines.append(f"  [{o.verdict:>4}] {o.claim.id:<3} {o.claim.test}: {o.ours}{note}  (band: {o.claim.band})")
    for key, msg in report.failed.items():
        lines.append(f"  FAILED {key[0]}/{key[1]}: {msg}")
    return lines


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def write_markdown(report: Report) -> Path:
    """report.md: the claims table first, then one section per scenario with its metrics and figures."""
    out = report.out
    fig_names = [p.name for p in report.figures]
    lines = ["# cabin-cosim: reproduction of Evers et al., ACC 2009 (§V)", ""]
    lines.append(f"Generated {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} by `{report.command}` "
                 f"({len(report.metrics)} runs, {report.wall_time:.0f} s).")
    fmus: dict[str, str] = {}
    for meta in report.meta.values():
        for name, comp in meta.get("components", {}).items():
            fmus.setdefault(name, f"`{Path(str(comp.get('fmu', '?'))).name}` (FMI {comp.get('fmi_version', '?')}, "
                                  f"GUID {comp.get('guid', '?')})")
    if fmus:
        lines.append("FMUs: " + "; ".join(f"{n} {d}" for n, d in fmus.items()) + ".")
    lines.append("Communication step and controller sample time 1 ms; comfort channels evaluated at 1 kHz. "
                 "Bands are the agreed reading of the paper's claims, not tuning targets: no parameter was "
                 "changed to meet them.")
    lines.append("")
    ran = [o for o in report.claims if o.verdict != "not run"]
    graded = [o for o in ran if o.passed is not None]
    lines.append("## The paper's claims against ours")
    lines.append("")
    not_run = [o for o in report.claims if o.verdict == "not run" and o.ours == "not run"]
    cut = [o for o in report.claims if o.ours == "not run in full"]
    if cut:
        lines.append(f"⚠ {len(cut)} claim(s) not checked because their runs were cut short with --stop-time "
                     f"({', '.join(o.claim.id for o in cut)}).")
        lines.append("")
    if graded:
        lines.append(f"**{sum(o.passed for o in graded)} of {len(graded)} bands met.**")
        lines.append("")
    if ran:
        lines.append("| # | test | paper | band | ours | verdict |")
        lines.append("|---|---|---|---|---|---|")
    for o in ran:
        verdict = {"PASS": "✅ pass", "MISS": "❌ **missed**", "info": "info", "not run": "not run"}[o.verdict]
        ours = o.ours + (f" ({o.note})" if o.note else "")
        lines.append(f"| {o.claim.id} | {_md_escape(o.claim.test)} | {_md_escape(o.claim.paper)} | "
                     f"{_md_escape(o.claim.band)} | {_md_escape(ours)} | {verdict} |")
    lines.append("")
    if not_run:
        lines.append(f"{len(not_run)} more claim(s) need scenarios that were not run here "
                     f"({', '.join(o.claim.id for o in not_run)}); `cosim report` runs them all.")
        lines.append("")
    missed = [o for o in graded if not o.passed]
    if missed:
        lines.append("### Missed bands")
        lines.append("")
        for o in missed:
            lines.append(f"* **{o.claim.id} ({o.claim.test})**: {o.ours}. "
                         + NOTES.get(o.claim.id, {}).get("MISS", "Not explained yet."))
        lines.append("")
    remarks = [o for o in ran if o.passed is not False and o.verdict in NOTES.get(o.claim.id, {})]
    if remarks:
        lines.append("### Remarks")
        lines.append("")
        for o in remarks:
            lines.append(f"* **{o.claim.id} ({o.claim.test})**: {NOTES[o.claim.id][o.verdict]}")
        lines.append("")
    if report.failed:
        lines.append("### Runs that failed")
        lines.append("")
        for (s, c), msg in report.failed.items():
            lines.append(f"* `{s}` / `{c}`: {_md_escape(msg)}")
        lines.append("")

    scenario_names = list(dict.fromkeys([s for s, _ in report.metrics] + [s for s, _ in report.failed]))
    for s in scenario_names:
        sc = SCENARIOS[s]
        lines.append(f"## {sc.title}")
        lines.append("")
        lines.append(f"Paper {sc.paper}. System files: "
                     + ", ".join(f"`scenarios/systems/{case_name(s, c)}.toml`" for c in sc.configurations)
                     + f". Evaluation window {sc.window[0]:g}–{sc.window[1]:g} s.")
        lines.append("")
        for a in sc.assumptions:
            lines.append(f"* [assumption] {a}")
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
                lines.append("I/O leakage in % of the response mode's reaction to its own step (peak |Δ acceleration| "
                             "within 5 s of the step); levelling time = back within 10 % of the peak relative "
                             "deviation.")
                lines.append("")
        for name in fig_names:
            io_figure = name.startswith("fig2_io") and s == next((x for x in scenario_names if x.startswith("io_")), "")
            if f"_{s}_" in name or io_figure:
                lines.append(f"![{name}]({name})")
                lines.append("")
    if report.seed_table is not None and len(report.seed_table):
        from .sensitivity import seed_table_markdown

        lines.append("## Asphalt: sensitivity to the road realisation")
        lines.append("")
        lines.append("The asphalt run rests on one ISO 8608 class A realisation (seed 8608). The same scenario "
                     "with other seeds (`python -m scenarios.sensitivity`) shows how much the RCI reductions "
                     "(percent, + = lower RCI) depend on it:")
        lines.append("")
        lines += seed_table_markdown(report.seed_table)
        lines.append("")
    lines.append("## Files")
    lines.append("")
    lines.append("* `metrics.csv`: every metric of every run; `claims.json`: the table above as data.")
    lines.append("* `runs/<scenario>_<configuration>/result.csv`: the raw 1 kHz results (with a JSON sidecar).")
    lines.append("")
    path = out / "report.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def write_tables(report: Report) -> list[Path]:
    out = report.out
    rows = [{"scenario": s, "configuration": c, **m} for (s, c), m in report.metrics.items()]
    paths = []
    if rows:
        p = out / "metrics.csv"
        pd.DataFrame(rows).to_csv(p, index=False)
        paths.append(p)
    p = out / "claims.json"
    p.write_text(json.dumps([{"id": o.claim.id, "test": o.claim.test, "paper": o.claim.paper, "band": o.claim.band,
                              "ours": o.ours, "note": o.note, "verdict": o.verdict} for o in report.claims],
                            indent=2) + "\n", encoding="utf-8")
    paths.append(p)
    return paths


def finish(report: Report) -> Report:
    """Claims, figures, tables and report.md for whatever has run."""
    from .figures import all_figures

    report.out.mkdir(parents=True, exist_ok=True)
    report.claims = check_claims(report.metrics)
    report.figures = all_figures(report.runs, report.metrics, report.out)
    write_tables(report)
    write_markdown(report)
    return report


def _seed_study(report: Report, extra_seeds: int, quiet: bool) -> None:
    from .definitions import ASPHALT_SEED
    from .sensitivity import COLUMNS, asphalt_seed_study

    configs = SCENARIOS["asphalt_85kmh"].configurations
    if not all(("asphalt_85kmh", c) in report.metrics for c in configs):
        return
    main = {"seed": ASPHALT_SEED, **{c: report.metrics[("asphalt_85kmh", c)]["rci"] for c in configs}}
    for col, (before, after) in COLUMNS.items():
        main[col] = reduction(main[before], main[after])
    seeds = [ASPHALT_SEED + k for k in range(1, extra_seeds + 1)]
    others = asphalt_seed_study(seeds, report.out / "runs" / "asphalt_seeds", quiet=quiet)
    report.seed_table = pd.concat([pd.DataFrame([main]), others], ignore_index=True)


def run_report(out: Path | str, scenarios: list[str] | None = None, configurations: list[str] | None = None, *,
               stop_time: float | None = None, quiet: bool = False, command: str = "",
               systems_dir: Path | None = None, asphalt_seeds: int = 0) -> Report:
    """Run the selected scenarios (default: all) and write the report into ``out``.

    ``asphalt_seeds > 0`` reruns the asphalt scenario with that many other road seeds and adds the
    spread of the RCI reductions to the report (only for full-length runs of all four configurations).
    """
    out = Path(out)
    report = Report(out=out, command=command or "scenarios.report.run_report")
    run_cases(cases(scenarios, configurations), out, stop_time=stop_time, quiet=quiet,
              systems_dir=systems_dir or SYSTEMS_DIR, report=report)
    if asphalt_seeds > 0 and stop_time is None:
        _seed_study(report, asphalt_seeds, quiet)
    return finish(report)
