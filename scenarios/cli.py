"""``cosim report`` and ``cosim scenario``: the paper's evaluation from the command line.

    cosim scenario bump_20kmh                 # one scenario, all its configurations -> results/bump_20kmh/
    cosim report                              # every scenario -> results/report.md
    cosim report --scenario asphalt_85kmh --config air --config active_ds4000
    cosim report --update-references         # regenerate tests/data/reference/ on purpose
    cosim scenario bump_20kmh --plant MyPlant.fmu --mapping my_mapping.toml   # another tool's plant, next to ours

Both are plugins of the ``cosim`` CLI (entry points in pyproject.toml, group ``cosim.commands``);
``python -m scenarios ...`` runs the same commands without the entry points.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from .definitions import CAB_MODELS, CONFIGURATIONS, MIN_REALISATIONS, SCENARIOS

__all__ = ["ALIASES", "register", "register_scenario", "run", "run_scenario", "resolve_scenarios"]

#: Short names a user may type.
ALIASES: dict[str, list[str]] = {
    "io": ["io_small", "io_large"],
    "bump": ["bump_20kmh"],
    "asphalt": ["asphalt_85kmh"],
    "braking": ["braking_85kmh"],
    "dlc": ["dlc_sine_85kmh", "dlc_iso3888_32kmh"],
    "lane-change": ["dlc_sine_85kmh", "dlc_iso3888_32kmh"],
}


def resolve_scenarios(names: list[str] | None) -> list[str] | None:
    """Expand aliases and comma lists; unknown names raise CosimError with a suggestion."""
    from cosim.errors import CosimError

    if not names:
        return None
    out: list[str] = []
    for item in names:
        for name in filter(None, (n.strip() for n in item.split(","))):
            if name in ALIASES:
                out += ALIASES[name]
            elif name in SCENARIOS:
                out.append(name)
            else:
                import difflib

                near = difflib.get_close_matches(name, list(SCENARIOS) + list(ALIASES), n=1)
                raise CosimError(f"unknown scenario {name!r}" + (f"; did you mean {near[0]!r}?" if near else "")
                                 + f" (scenarios: {', '.join(SCENARIOS)}; aliases: {', '.join(ALIASES)})")
    return list(dict.fromkeys(out))


def _configs(names: list[str] | None) -> list[str] | None:
    from cosim.errors import CosimError

    if not names:
        return None
    out = []
    for item in names:
        for name in filter(None, (n.strip() for n in item.split(","))):
            if name not in CONFIGURATIONS:
                import difflib

                near = difflib.get_close_matches(name, list(CONFIGURATIONS), n=1)
                raise CosimError(f"unknown configuration {name!r}" + (f"; did you mean {near[0]!r}?" if near else "")
                                 + f" (configurations: {', '.join(CONFIGURATIONS)})")
            out.append(name)
    return out


def _prebuild(quiet: bool) -> None:
    """Build (first use) or find the cached plant and controller FMUs, saying so, before any run."""
    import time

    from cosim.errors import CosimError
    from cosim.system import resolve_builtin

    for name in ("cabin_plant", "cabin_controller"):
        t0 = time.perf_counter()
        try:
            path = resolve_builtin(name, "2.0")
        except CosimError:
            raise
        except Exception as exc:  # a compiler error, a missing model directory
            raise CosimError(f"building the {name} FMU failed: {exc} (try `cosim build {name} --force`)") from None
        if not quiet:
            took = time.perf_counter() - t0
            print(f"FMU {name}: {path}" + (f" (built in {took:.1f} s)" if took > 0.5 else " (cached)"),
                  file=sys.stderr, flush=True)


def _swap(args: argparse.Namespace, scenarios: list[str] | None, out: Path, command: str, seeds: int) -> int:
    """``--plant FMU``: the scenarios on that plant and on ours, side by side (scenarios.swap)."""
    from cosim.errors import CosimError

    from .swap import comparison_lines, plant_swap, run_swap

    if args.cab == "both":
        raise CosimError("--plant compares with one of our cab models: give --cab rigid or --cab warp")
    notes: list[str] = []
    plant, properties = plant_swap(args.plant, args.mapping, solver=args.solver, solver_step=args.solver_step,
                                   tolerance=args.tolerance, isolate=args.isolate, notes=notes)
    _prebuild(args.quiet)
    cmp = run_swap(out, plant, properties, scenarios, _configs(args.configurations), stop_time=args.stop_time,
                   quiet=args.quiet, command=command, notes=notes, cab_model=args.cab,
                   asphalt_seeds=args.asphalt_seeds if args.asphalt_seeds is not None else seeds)
    for line in comparison_lines(cmp):
        print(line)
    print(f"comparison: {out / 'comparison.md'}; our report: {out / 'ours' / 'report.md'}; "
          f"{plant.label}'s runs: {out / 'plant' / 'runs'}/<case>/result.csv")
    return 1 if cmp.theirs.failed or cmp.ours.failed else 0


def _report(args: argparse.Namespace, scenarios: list[str] | None, out: Path, command: str,
            seeds: int = MIN_REALISATIONS) -> int:
    from cosim.errors import CosimError

    from .report import comparison_lines, run_comparison, run_report, summary_lines

    if getattr(args, "plant", None):
        return _swap(args, scenarios, out, command, seeds)
    if getattr(args, "mapping", None):
        raise CosimError("--mapping belongs to --plant FMU (the mapping of that plant onto the interface)")
    configs = _configs(args.configurations)
    seeds = args.asphalt_seeds if args.asphalt_seeds is not None else seeds
    _prebuild(args.quiet)
    kwargs = dict(stop_time=args.stop_time, quiet=args.quiet, command=command, asphalt_seeds=seeds,
                  jobs=_jobs(args.jobs))
    if args.cab == "both":
        reports = run_comparison(out, scenarios, configs, **kwargs)
        for report in reports.values():
            print("\n".join(summary_lines(report)))
        print("\n".join(comparison_lines(reports)))
        print(f"report: {out / 'report.md'} (claims side by side); full reports in "
              + ", ".join(str(out / m / "report.md") for m in reports))
        return 1 if any(r.failed for r in reports.values()) else 0
    report = run_report(out, scenarios, configs, cab_model=args.cab, **kwargs)
    for line in summary_lines(report):
        print(line)
    print(f"report: {out / 'report.md'}; figures: {len(report.figures)} PNG in {out}; "
          f"results: {out / 'runs'}/<case>/result.csv; system files and inputs: {out / 'systems'}")
    return 1 if report.failed else 0


def run(args: argparse.Namespace) -> int:
    """``cosim report``."""
    scenarios = resolve_scenarios(args.scenario)
    if args.update_references:
        from .references import REFERENCE_DIR, update_references

        _prebuild(args.quiet)
        written = update_references(scenarios, _configs(args.configurations), quiet=args.quiet)
        print(f"wrote {len(written)} reference files to {REFERENCE_DIR}")
        return 0
    command = "cosim report " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["report"] \
        else "cosim report"
    return _report(args, scenarios, Path(args.out), command.strip())


def run_scenario(args: argparse.Namespace) -> int:
    """``cosim scenario NAME``."""
    scenarios = resolve_scenarios([args.name])
    out = Path(args.out) if args.out else Path("results") / (args.name + (f"_{Path(args.plant).stem}" if args.plant else ""))
    command = "cosim scenario " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if sys.argv[1:2] == ["scenario"] \
        else f"cosim scenario {args.name}" + (f" --out {args.out}" if args.out else "")
    with _controller_parameters(getattr(args, "controller_params", None)):
        return _report(args, scenarios, out, command.strip(), seeds=1)


class _controller_parameters:
    """``--controller-params FILE`` (a parameter set of ``cosim design`` or ``cosim tune``): its ``[controller]``
    table overrides the controller parameters of every controlled configuration while the command runs, its
    ``[plant]`` table (``cosim tune``: the corner damper) their plant parameters."""

    def __init__(self, path: str | None) -> None:
        self.path, self.saved = path, dict(CONFIGURATIONS)

    def __enter__(self):
        if self.path:
            import dataclasses

            from controller.cli import load_parameter_set, load_plant_parameters

            values = load_parameter_set(self.path)
            plant = load_plant_parameters(self.path)   # cosim tune: the tuned corner damper
            for name, c in self.saved.items():
                if c.controlled:
                    CONFIGURATIONS[name] = dataclasses.replace(
                        c, controller_parameters={**c.controller_parameters, **values},
                        plant_parameters={**c.plant_parameters, **plant})
        return self

    def __exit__(self, *exc) -> None:
        CONFIGURATIONS.update(self.saved)


def _jobs(jobs: int | None) -> int | None:
    """--jobs as given (checked); None: the report's default for its number of cases (report.default_jobs)."""
    from cosim.errors import CosimError

    if jobs is not None and jobs < 1:
        raise CosimError(f"--jobs {jobs}: give at least 1 (1 runs the cases one after another)")
    return jobs


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", action="append", dest="configurations", metavar="NAME",
                   help=f"only these configurations (repeatable or comma list; {', '.join(CONFIGURATIONS)})")
    p.add_argument("--stop-time", type=float, help="cut every run at this time [s] (quick look; bands need full runs)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--jobs", type=int, metavar="N", help="run the cases as N parallel jobs: this process and N-1 "
                   "worker processes (default: one per core, at most one per 8 cases: fewer run in this process "
                   "alone, where a worker's start would cost more than it saves; results are identical to --jobs 1, "
                   "which runs them one after another)")
    p.add_argument("--cab", choices=[*CAB_MODELS, "both"], default="rigid",
                   help="cab model: rigid (the paper's Assumption 1, default), warp (a cab that twists), or both "
                        "(two reports and the claims side by side)")
    p.add_argument("--asphalt-seeds", type=int, metavar="N",
                   help=f"road realisations of the asphalt scenario, the main one included (report default "
                        f"{MIN_REALISATIONS}, the number its claims are graded over; scenario default 1)")
    g = p.add_argument_group("another plant", "run the scenarios on another tool's plant FMU too, side by side with "
                                              "ours (with our controller; see README, Swap in your own plant)")
    g.add_argument("--plant", metavar="FMU", help="the plant FMU (check it first: cosim check FMU --probe)")
    g.add_argument("--mapping", metavar="FILE", help="its mapping onto the cabin plant interface")
    g.add_argument("--solver", choices=["rk4", "cvode"], help="Model Exchange plant: the master's solver")
    g.add_argument("--solver-step", type=float, metavar="S", help="rk4 substep [s] (default: step / 10)")
    g.add_argument("--tolerance", type=float, metavar="TOL", help="cvode relative tolerance")
    g.add_argument("--isolate", action="store_true", help="run the plant in a child process")


def register(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "report", help="run the paper's scenarios and write figures, metrics and report.md",
        description="Run every scenario of the paper's evaluation (or those given), compute ISO 2631-1 "
                    "comfort metrics, draw the figures and write report.md with the paper's claims, our "
                    "numbers, the bands and pass/fail.")
    p.add_argument("--scenario", action="append", metavar="NAME",
                   help=f"only these scenarios (repeatable or comma list): {', '.join(SCENARIOS)}; "
                        f"aliases {', '.join(ALIASES)}")
    p.add_argument("--out", default="results", metavar="DIR", help="output directory (default: results)")
    p.add_argument("--update-references", action="store_true",
                   help="instead of a report, regenerate the regression references in tests/data/reference/")
    _common(p)
    p.set_defaults(func=run)
    return p


def register_scenario(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "scenario", help="run one scenario of the paper for its configurations and print the comparison",
        description="Run one scenario (e.g. bump_20kmh) for its configurations, print RCI per configuration "
                    "and the change against the passive air cab, and write CSV, PNG and report.md.")
    p.add_argument("name", help=f"scenario: {', '.join(SCENARIOS)} (aliases: {', '.join(ALIASES)})")
    p.add_argument("--out", metavar="DIR", help="output directory (default: results/NAME)")
    p.add_argument("--controller-params", metavar="TOML",
                   help="controller parameter set for the active configurations (written by `cosim design` or `cosim tune`)")
    _common(p)
    p.set_defaults(func=run_scenario)
    return p
