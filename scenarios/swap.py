"""The paper's scenarios on any plant: ``cosim scenario NAME --plant FMU`` and ``cosim report --plant FMU``.

Runs the selected scenarios twice: with our plant (every configuration asked for, as ``cosim
scenario`` always does) and with the given plant FMU in its place (through its mapping, with our
controller: the active cab is the only configuration another plant can play, the plant's own
suspension being its own). Writes, into the output directory::

    ours/         our runs, metrics and report.md (claims) as `cosim scenario` writes them
    plant/        the other plant's runs (runs/<case>/result.csv) and metrics.csv
    systems/      the system files of the other plant's runs (our files with only the plant changed)
    comparison.md the metrics side by side, per scenario, and the overlaid figures (swap_*.png)

A metric that needs an output the plant does not have is "n/a (no ... output)", never an empty
cell; bump-stop contacts of a plant without stop forces are counted from its strokes against
the free travel its mapping states (``[properties] free_travel``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from .definitions import CONFIGURATIONS, SCENARIOS, Configuration, Scenario, cases
from .evaluation import P
from .metrics import CORNERS, stroke_contacts, unavailable_metrics
from .systems import PlantSwap, write_swapped_systems

if TYPE_CHECKING:
    from .report import Report

__all__ = ["plant_swap", "run_swap", "Comparison", "comparison_lines", "write_comparison", "OVERLAY"]

#: Signals overlaid per kind of scenario (ours and theirs on the same axes).
OVERLAY: dict[str, list[str]] = {
    "bump": ["driver_accel_z", "cabin_pitch", "stroke_fl", "stroke_rl"],
    "asphalt": ["driver_accel_z", "driver_accel_y", "cabin_roll_accel", "stroke_fl"],
    "braking": ["cabin_pitch", "chassis_pitch", "stroke_fl", "stroke_rl"],
    "dlc": ["cabin_roll", "chassis_roll", "stroke_fl", "stroke_fr"],
    "io": ["cabin_accel_z", "cabin_roll_accel", "cabin_pitch_accel", "stroke_fl"],
}
#: Rows of the side-by-side table: (metric, label, scale, format).
ROWS: list[tuple[str, str, float, str]] = [
    ("rci", "RCI [m/s²]", 1.0, ".4f"), ("a_wz_rms", "a_wz [m/s²]", 1.0, ".4f"),
    ("a_wx_rms", "a_wx [m/s²]", 1.0, ".4f"), ("a_wy_rms", "a_wy [m/s²]", 1.0, ".4f"),
    ("stroke_peak", "peak stroke [mm]", 1000.0, ".1f"), ("bumpstop_contacts", "stop contacts", 1.0, ".0f"),
    ("power_peak", "P peak [kW]", 1e-3, ".2f"), ("pitch_cabin_peak", "peak cabin pitch [deg]", 180 / math.pi, ".2f"),
    ("roll_cabin_peak", "peak cabin roll [deg]", 180 / math.pi, ".2f"),
]


def _kind(scenario: str) -> str:
    return next((k for k in ("io", "braking", "dlc", "asphalt") if scenario.startswith(k)), "bump")


def plant_swap(fmu: str | Path, mapping: str | Path | None = None, *, solver: str | None = None,
               solver_step: float | None = None, tolerance: float | None = None, isolate: bool = False,
               notes: list[str] | None = None) -> tuple[PlantSwap, dict]:
    """The plant to swap in, checked before any run (the resolver of ``cosim check``): (plant, properties)."""
    from cosim.errors import CosimError
    from cosim.fmu import load_fmu_info
    from cosim.mapping import load_interface, load_mapping, mapping_interface, resolve

    fmu = Path(fmu).resolve()
    info = load_fmu_info(fmu)
    m = load_mapping(str(Path(mapping).resolve()), Path.cwd()) if mapping else None
    interface = mapping_interface(m, Path.cwd()) if m and m.interface else load_interface("cabin_plant")
    res = resolve(m, info.variables, info.units, interface)
    if res.problems:
        raise CosimError(f"{fmu.name}: {len(res.problems)} mapping problem(s), the first: {res.problems[0]} (run "
                         f"`cosim check {fmu}" + (f" --mapping {mapping}" if mapping else "") + "` for all of them)")
    props = dict(m.properties) if m else {}
    controller: dict[str, object] = {}
    if props.get("carry_static_weight") is False:
        controller["carry_static_weight"] = False
    elif "carry_static_weight" not in props and notes is not None:
        notes.append(f"{fmu.name}: the mapping does not say who carries the cab's weight; our controller carries it "
                     "(carry_static_weight = true). `cosim check --probe` measures it; state it in the mapping's "
                     "[properties]")
    plant = PlantSwap(fmu=fmu, mapping=Path(mapping).resolve() if mapping else None, solver=solver,
                      solver_step=solver_step, tolerance=tolerance, isolate=isolate, controller=controller,
                      interface=interface.name if interface is not None else "", names=tuple(res.aliases))
    return plant, props


@dataclass
class Comparison:
    plant: PlantSwap
    ours: "Report"
    theirs: "Report"
    properties: dict = field(default_factory=dict)
    config: dict[str, str] = field(default_factory=dict)          # scenario -> our configuration theirs plays
    missing: dict[str, dict[str, str]] = field(default_factory=dict)   # scenario -> metric start -> n/a reason
    notes: list[str] = field(default_factory=list)


def _their_cases(selected: list[tuple[Scenario, Configuration]]) -> list[tuple[Scenario, Configuration]]:
    """One controlled configuration per scenario (active d_s = 4000 if it is among them)."""
    out = []
    scenarios = {sc.name: sc for sc, _ in selected}
    for s in scenarios.values():
        controlled = [c for sc, c in selected if sc.name == s.name and c.controlled]
        if not controlled:
            controlled = [CONFIGURATIONS[c] for c in s.configurations if CONFIGURATIONS[c].controlled]
        if controlled:
            out.append((s, next((c for c in controlled if c.name == "active_ds4000"), controlled[0])))
    return out


def _stroke_contacts(cmp: Comparison, scenario: Scenario, key: tuple[str, str]) -> None:
    """Contacts from the strokes against the mapping's free travel, where the plant has no stop forces."""
    travel = cmp.properties.get("free_travel")
    df = cmp.theirs.runs.get(key)
    if travel is None or df is None or any(P + f"bumpstop_force_{c}" in df.columns for c in CORNERS):
        return
    t = df.index.to_numpy(dtype=float)
    sel = (t >= scenario.window[0] - 1e-12) & (t <= scenario.window[1] + 1e-12)
    strokes = {c: df[P + f"stroke_{c}"].to_numpy()[sel] for c in CORNERS if P + f"stroke_{c}" in df.columns}
    if strokes:
        count, duration = stroke_contacts(t[sel], strokes, float(travel))
        cmp.theirs.metrics[key].update(bumpstop_contacts=float(count), bumpstop_duration=duration)
        note = (f"{cmp.plant.label} has no bump-stop force outputs; its stop contacts are counted as |stroke| > "
                f"free_travel = {float(travel) * 1e3:g} mm (mapping)")
        if note not in cmp.notes:
            cmp.notes.append(note)


def run_swap(out: Path | str, plant: PlantSwap, properties: dict, scenarios: list[str] | None = None,
             configurations: list[str] | None = None, *, stop_time: float | None = None, quiet: bool = False,
             command: str = "", notes: list[str] | None = None, asphalt_seeds: int = 1,
             cab_model: str = "rigid") -> Comparison:
    """Our runs (``cosim report`` of the selection, into ``out/ours``) and the other plant's, evaluated
    the same way; then the comparison files."""
    from .report import REPORT_OUTPUTS, Report, run_cases, run_report

    out = Path(out)
    selected = cases(scenarios, configurations)
    ours = run_report(out / "ours", scenarios, configurations, stop_time=stop_time, quiet=quiet, command=command,
                      asphalt_seeds=asphalt_seeds, cab_model=cab_model)
    theirs_cases = _their_cases(selected)
    systems = write_swapped_systems(out / "systems", theirs_cases, plant)
    recorded = [o for o in REPORT_OUTPUTS if not o.startswith(P) or o[len(P):] in plant.names]
    theirs = run_cases(theirs_cases, out / "plant", stop_time=stop_time, quiet=quiet, systems_dir=systems,
                       report=Report(out=out / "plant", command=command), outputs=recorded)
    cmp = Comparison(plant=plant, ours=ours, theirs=theirs, properties=properties,
                     config={s.name: c.name for s, c in theirs_cases}, notes=list(notes or []))
    for s, c in theirs_cases:
        if (s.name, c.name) in theirs.runs:
            _stroke_contacts(cmp, s, (s.name, c.name))
            cmp.missing[s.name] = unavailable_metrics(theirs.runs[(s.name, c.name)].columns, P,
                                                      properties.get("free_travel"))
            if "bumpstop" in cmp.missing[s.name] and not any("free_travel" in n for n in cmp.notes):
                cmp.notes.append(f"{plant.label} has no bump-stop force outputs: give free_travel (m) in its mapping's "
                                 "[properties] to count its stop contacts as |stroke| > free_travel")
    (out / "plant").mkdir(parents=True, exist_ok=True)
    rows = [{"scenario": s, "configuration": c, "plant": plant.fmu.name, **m} for (s, c), m in theirs.metrics.items()]
    if rows:
        pd.DataFrame(rows).to_csv(out / "plant" / "metrics.csv", index=False)
    write_comparison(cmp, out)
    return cmp


# ---------------------------------------------------------------------------------------------------
# tables and figures
# ---------------------------------------------------------------------------------------------------


def _cell(m: dict | None, metric: str, scale: float, fmt: str, missing: dict[str, str]) -> str:
    if m is None:
        return "–"
    if metric in m and isinstance(m[metric], float) and math.isfinite(m[metric]):
        return format(m[metric] * scale, fmt)
    reason = next((r for k, r in missing.items() if metric.startswith(k)), None)
    return reason or "–"


def _table(cmp: Comparison, scenario: str) -> tuple[list[str], list[list[str]]]:
    ours = [c for c in SCENARIOS[scenario].configurations if (scenario, c) in cmp.ours.metrics]
    key = (scenario, cmp.config.get(scenario, ""))
    theirs = cmp.theirs.metrics.get(key)
    header = ["metric"] + [f"ours: {c}" for c in ours] + [f"{cmp.plant.label} ({key[1]})"]
    body = []
    missing = cmp.missing.get(scenario, {})
    for metric, label, scale, fmt in ROWS:
        row_ours = [_cell(cmp.ours.metrics[(scenario, c)], metric, scale, fmt, {}) for c in ours]
        row_theirs = _cell(theirs, metric, scale, fmt, missing) if key in cmp.theirs.metrics else \
            f"failed: {cmp.theirs.failed.get(key, 'not run')}"
        if all(v == "–" for v in row_ours) and row_theirs == "–":
            continue
        body.append([label, *row_ours, row_theirs])
    return header, body


def comparison_lines(cmp: Comparison) -> list[str]:
    """The console table: per scenario, our configurations and the other plant side by side."""
    lines: list[str] = []
    for scenario in dict.fromkeys(s for s, _ in list(cmp.ours.metrics) + list(cmp.theirs.metrics)):
        header, body = _table(cmp, scenario)
        widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
        lines.append(f"{SCENARIOS[scenario].title}: our plant against {cmp.plant.fmu.name}, both with our controller")
        for row in [header, *body]:
            lines.append("  " + "  ".join(v.ljust(w) if i == 0 else v.rjust(w) for i, (v, w) in
                                          enumerate(zip(row, widths, strict=True))))
    for key, msg in cmp.theirs.failed.items():
        lines.append(f"  FAILED {cmp.plant.label} {key[0]}/{key[1]}: {msg}")
    lines += [f"  note: {n}" for n in cmp.notes]
    return lines


def _overlay(cmp: Comparison, scenario: str, out: Path) -> Path | None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    config = cmp.config.get(scenario)
    if config is None:
        return None
    mine, theirs = cmp.ours.runs.get((scenario, config)), cmp.theirs.runs.get((scenario, config))
    if mine is None or theirs is None:
        return None
    from cosim.mapping import load_interface

    units = {n: v.unit for n, v in load_interface(cmp.plant.interface).variables.items()}
    signals = OVERLAY[_kind(scenario)]
    fig, axes = plt.subplots(len(signals), 1, figsize=(8, 2.0 * len(signals)), sharex=True)
    for ax, sig in zip(axes, signals, strict=True):
        ax.plot(mine.index, mine[P + sig], "k-", lw=1.0, label=f"our plant ({config})")
        if P + sig in theirs.columns:
            ax.plot(theirs.index, theirs[P + sig], "r--", lw=1.0, label=cmp.plant.label)
        else:
            ax.text(0.5, 0.5, f"{cmp.plant.label}: n/a (no {sig} output)", transform=ax.transAxes, ha="center")
        ax.set_ylabel(f"{sig} [{units.get(sig) or '-'}]", fontsize=8)
        ax.set_xlim(*SCENARIOS[scenario].window)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title(f"{SCENARIOS[scenario].title}: our plant and {cmp.plant.fmu.name}, our controller", fontsize=9)
    axes[-1].set_xlabel("time [s]")
    path = out / f"swap_{scenario}.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_comparison(cmp: Comparison, out: Path) -> Path:
    """comparison.md with one table and one overlaid figure per scenario."""
    out.mkdir(parents=True, exist_ok=True)
    lines = [f"# The paper's scenarios on {cmp.plant.fmu.name}", "",
             f"Plant `{cmp.plant.fmu}`" + (f" through `{cmp.plant.mapping}`" if cmp.plant.mapping else
                                            " (interface names)") + ", with our controller"
             + (f" ({', '.join(f'{k} = {v}' for k, v in cmp.plant.controller.items())})" if cmp.plant.controller
                else "") + f", against our plant. Generated by `{cmp.ours.command}`.", ""]
    for scenario in dict.fromkeys(s for s, _ in list(cmp.ours.metrics) + list(cmp.theirs.metrics)):
        header, body = _table(cmp, scenario)
        lines += [f"## {SCENARIOS[scenario].title}", "", "| " + " | ".join(header) + " |",
                  "|---|" + "---:|" * (len(header) - 1)]
        lines += ["| " + " | ".join(v.replace("|", "\\|") for v in row) + " |" for row in body]
        fig = _overlay(cmp, scenario, out)
        lines += ["", f"![{fig.name}]({fig.name})" if fig else "", ""]
    if cmp.notes:
        lines += ["## Notes", ""] + [f"* {n}" for n in cmp.notes] + [""]
    lines += ["Our runs with the paper's claims: `ours/report.md`; the other plant's runs: `plant/runs/`, its system "
              "files: `systems/`.", ""]
    path = out / "comparison.md"
    path.write_text("\n".join(lines), encoding="utf-8")
    return path
