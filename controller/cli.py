"""``cosim design``: controller parameters for a plant (a ``cosim.commands`` plugin of the controller package).

    cosim design --plant MyPlant.fmu [--mapping my_mapping.toml] [--set NAME=VALUE ...] -o params.toml

identifies the cabin (controller/identify.py), redesigns the controller for it (controller/design.py:
its geometry, mass and springs; gains by ``--rule``: "poles", the default, for the closed-loop modal
poles Table I gives on the nominal cabin with the plant's dampers counted, "nominal" with the nominal
cabin's dampers, "active" for the active loop's dynamics per unit modal mass of Table I on the nominal
cabin; ``--reference mounts`` senses the strokes' heave at the centre of the mounts instead of the CG)
and writes the controller FMU's parameters as a parameter set:

    cosim scenario bump_20kmh --plant MyPlant.fmu --mapping my_mapping.toml --controller-params params.toml

The file's ``[controller]`` table holds the FMU parameters; ``[identified]`` and ``[design]`` record
where they come from (identified values, fit residuals, target and achieved poles, the decoupling
matrices the FMU computes from the geometry).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from .design import (REFERENCES, RULES, CabinParameters, achieved_poles, allocation_matrix, closed_loop_poles, fmu_parameters,
                     redesign, reference_points, spring_compensation_matrix, static_actuator_forces, stroke_to_modal_matrix,
                     target_damper, target_poles)

#: the table of a parameter set that holds the controller FMU's parameters
SECTION = "controller"


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float, np.floating)):
        v = float(value)
        return repr(v) if math.isfinite(v) else '"nan"'
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, np.ndarray):
        value = value.tolist()
    return "[" + ", ".join(_toml(v) for v in value) + "]"


def _table(name: str, values: dict) -> list[str]:
    return [f"[{name}]", *[f"{k} = {_toml(v)}" for k, v in values.items()], ""]


def parameter_set_text(design: CabinParameters, ident, notes: list[str], command: str, rule: str = "poles",
                       reference: str = "cg") -> str:
    """The TOML text of a parameter set (deterministic)."""
    d_s = target_damper(design, rule)
    poles = achieved_poles(design, rule)
    target = target_poles(d_s=d_s)
    full = closed_loop_poles(design, include_pendulum=True)
    lines = [f"# Controller parameters for {Path(ident.linearization.fmu).name}, written by `{command}`",
             "# [controller]: parameters of builtin:cabin_controller (cosim scenario ... --controller-params FILE)", ""]
    lines += _table(SECTION, fmu_parameters(design, ident.carry_static_weight))
    lines += ["# the cabin as identified from the plant's responses (controller/identify.py)"]
    lines += _table("identified", {**ident.values(), "spring_share": ident.spring_share,
                                   "linearization": ident.linearization.method,
                                   **{f"residual_{k}": v for k, v in ident.residuals.items()},
                                   **{f"levelling_{k}": v for k, v in ident.commands.items()}})
    record: dict[str, object] = {"rule": rule, "reference": reference,
                                 "target": "Table I gains on the nominal cabin (chassis fixed, m g h "
                                 f"included), d_s = {d_s:.6g}", "notes": notes}
    for mode in poles:
        record[f"target_poles_{mode}"] = [f"{p:.6g}" for p in target[mode]]
        record[f"poles_{mode}"] = [f"{p:.6g}" for p in poles[mode]]
        record[f"poles_with_dampers_{mode}"] = [f"{p:.6g}" for p in full[mode]]
    record["allocation_Tt_inv"] = [list(r) for r in allocation_matrix(design)]
    record["stroke_to_modal"] = [list(r) for r in stroke_to_modal_matrix(design)]
    record["spring_compensation_Gt_s"] = [list(r) for r in spring_compensation_matrix(design)]
    record["static_commands"] = static_actuator_forces(design) if ident.carry_static_weight else np.zeros(4)
    lines += ["# where the gains come from, and the matrices the FMU computes from the geometry (for the record)"]
    lines += _table("design", record)
    return "\n".join(lines)


def load_parameter_set(path: str | Path) -> dict[str, object]:
    """The controller FMU parameters of a parameter set file (its ``[controller]`` table)."""
    from cosim.errors import CosimError

    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise CosimError(f"parameter set not found: {path} (write one with `cosim design --plant FMU -o FILE`)") from None
    except tomllib.TOMLDecodeError as exc:
        raise CosimError(f"{path}: malformed TOML: {exc}") from None
    table = data.get(SECTION)
    if not isinstance(table, dict) or not table:
        raise CosimError(f"{path}: no [{SECTION}] table of controller parameters")
    return dict(table)


def load_plant_parameters(path: str | Path) -> dict[str, object]:
    """The ``[plant]`` table of a parameter set (``cosim tune`` writes the tuned corner damper there); {} if none."""
    data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    table = data.get("plant", {})
    return dict(table) if isinstance(table, dict) else {}


def _values(items: list[str]) -> dict[str, object]:
    from cosim.linearize import _parse_values

    return _parse_values(items, "--set")


def cmd_design(args) -> int:
    import shlex
    import sys

    from cosim.errors import CosimError
    from cosim.mapping import load_mapping
    from cosim.system import BUILTIN_PREFIX, resolve_builtin

    from .identify import identify_cabin, report

    plant = resolve_builtin(args.plant[len(BUILTIN_PREFIX):], args.fmi_version) \
        if args.plant.startswith(BUILTIN_PREFIX) else Path(args.plant)
    if not Path(plant).exists():
        raise CosimError(f"plant FMU not found: {plant}")
    mapping = load_mapping(args.mapping, Path.cwd()) if args.mapping else None
    ident = identify_cabin(plant, mapping=mapping, parameters=_values(args.set), g=args.gravity,
                           settle=args.settle, method=args.method)
    print(report(ident))
    x_ref, x_sense = reference_points(ident.params, args.reference)
    design, notes = redesign(ident.params, rule=args.rule, x_ref=x_ref, x_sense=x_sense)
    if design.x_sense:
        print(f"reference {args.reference}: forces about the CG, heave sensed {design.x_sense:+.4g} m from it "
              "(controller parameter x_sense)")
    for note in notes:
        print(f"note: {note}")
    d_s = target_damper(design, args.rule)
    for mode, poles in achieved_poles(design, args.rule).items():
        print(f"poles {mode:5s}: {np.array2string(poles, precision=4)} (rule {args.rule}: Table I on the nominal "
              f"cabin, d_s = {d_s:.6g})")
    command = "cosim " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["design"] \
        else "cosim design"
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(parameter_set_text(design, ident, notes, command, args.rule, args.reference) + "\n")
    print(f"parameter set written to {out}: cosim scenario NAME --plant {args.plant} "
          + (f"--mapping {args.mapping} " if args.mapping else "") + f"--controller-params {out}")
    return 0


def register(subparsers):
    """``cosim design`` (entry point in pyproject.toml, group ``cosim.commands``)."""
    p = subparsers.add_parser(
        "design", help="identify a plant's cabin and write controller parameters for it",
        description="Linearise a plant that follows the cabin plant interface at its levelled rest point, identify "
                    "the cabin (geometry, mass, inertias, CG height, corner springs and dampers, static-load "
                    "convention) and redesign the controller for it: decoupling, compensation and feed-forward from "
                    "the identified cabin, gains by --rule from Table I on the nominal cabin.")
    p.add_argument("--plant", required=True, help="plant FMU (or builtin:cabin_plant)")
    p.add_argument("--mapping", metavar="FILE", help="mapping file of the plant onto the cabin plant interface")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="plant parameter (repeatable)")
    p.add_argument("--fmi-version", default="2.0", help="variant of a builtin plant (2.0 or 3.0)")
    p.add_argument("--gravity", type=float, default=9.81, help="g [m/s2] (default 9.81)")
    p.add_argument("--settle", type=float, default=5.0, help="settle time before each linearisation [s]")
    p.add_argument("--method", default="auto", help="linearisation method (see cosim linearize --help)")
    p.add_argument("--rule", choices=list(RULES), default="poles",
                   help="gain rule: poles (default) = the closed-loop poles of Table I on the nominal cabin, the "
                        "plant's dampers counted (less skyhook where they do more); nominal = the same with the nominal "
                        "cabin's dampers (d_s 4000 N s/m) in the target; active = the active loop's "
                        "dynamics per unit modal mass of Table I on the nominal cabin, the plant's dampers on top")
    p.add_argument("--reference", choices=list(REFERENCES), default="cg",
                   help="where the controller's heave is sensed: cg (default) = at the identified CG; mounts = at the "
                        "centre of the mounts (the mean stroke; forces still about the CG, pitch gains for the "
                        "inertia about that point; controller/README.md)")
    p.add_argument("-o", "--out", required=True, metavar="TOML", help="parameter set to write")
    p.set_defaults(func=cmd_design)
    return p


def _stop_times(items: list[str]) -> dict[str, float]:
    from cosim.errors import CosimError

    from .tune import TUNING_SCENARIOS, TUNING_STOP

    out = dict(TUNING_STOP)
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in TUNING_SCENARIOS:
            raise CosimError(f"--stop-time {item!r}: give SCENARIO=SECONDS with SCENARIO one of "
                             f"{', '.join(TUNING_SCENARIOS)}")
        try:
            out[name] = float(value)
        except ValueError:
            raise CosimError(f"--stop-time {item!r}: {value!r} is not a number of seconds") from None
        if not out[name] > 0:
            raise CosimError(f"--stop-time {item!r}: give a positive time")
    return out


def cmd_tune(args) -> int:
    import shlex
    import sys

    from cosim.errors import CosimError

    from .tune import Settings, run_tune

    if args.trials < 1:
        raise CosimError(f"--trials {args.trials}: give at least 1 (the first is Table I)")
    if not args.factor > 1.0:
        raise CosimError(f"--factor {args.factor}: give a factor above 1 (gains within Table I / F .. x F)")
    lo, _, hi = args.ds_range.partition(",")
    try:
        d_s = (float(lo), float(hi))
    except ValueError:
        raise CosimError(f"--ds-range {args.ds_range!r}: give LOW,HIGH in N s/m, e.g. 0,8000") from None
    if not 0.0 <= d_s[0] < d_s[1]:
        raise CosimError(f"--ds-range {args.ds_range!r}: need 0 <= LOW < HIGH")
    if args.report_stop_time is not None and not args.report_stop_time > 0:
        raise CosimError("--report-stop-time: give a positive time")
    settings = Settings(trials=args.trials, factor=args.factor, d_s=d_s, seed=args.seed,
                        stop_times=_stop_times(args.stop_time), report_stop=args.report_stop_time,
                        objectives=tuple(args.objectives.split("+")))
    command = "cosim " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:2] == ["tune"] \
        else "cosim tune"
    out = Path(args.out)
    df, tuned = run_tune(out, settings, workers=args.workers, scheduler=args.scheduler, batch=args.batch,
                         params_out=Path(args.params) if args.params else None, report=not args.no_report,
                         command=command, quiet=args.quiet)
    ref = df[df["trial"] == 0].iloc[0]
    if tuned is None:
        print(f"no candidate of {len(df)} meets the constraints; see {out / 'report.md'}")
        return 1
    print(f"tuned (trial {int(tuned['trial'])} of {len(df)}): bump RCI {tuned['bump_rci']:.4f} "
          f"({(tuned['bump_ratio'] - 1) * 100:+.1f} % against Table I {ref['bump_rci']:.4f}), asphalt RCI "
          f"{tuned['asphalt_rci']:.4f} ({(tuned['asphalt_ratio'] - 1) * 100:+.1f} % against {ref['asphalt_rci']:.4f}), "
          f"peak power {tuned['power_peak'] / 1e3:.2f} kW (Table I {ref['power_peak'] / 1e3:.2f} kW)")
    print(f"parameter set: {args.params or out / 'tuned.toml'}; report: {out / 'report.md'}; "
          f"Pareto plot: {out / 'pareto.png'}; every candidate: {out / 'trials.csv'}")
    return 0


def register_tune(subparsers):
    """``cosim tune`` (entry point in pyproject.toml, group ``cosim.commands``)."""
    p = subparsers.add_parser(
        "tune", help="search the controller gains and d_s for lower RCI under the paper's constraints",
        description="Search the per-mode gains (skyhook, stiffness, integral for heave, roll, pitch) and the corner "
                    "damper d_s for lower RCI on the 20 km/h bump and the class-A asphalt under the paper's "
                    "constraints (no bump-stop contact on the bump, levelling within 5 s in heave and roll, commands "
                    "within the force limit), with optuna (TPE with constraints; RCI against Table I and peak actuator "
                    "power, or RCI alone) on the Dask sweep engine. Resumable: the same command with the same --out continues.")
    p.add_argument("--trials", type=int, default=60, help="candidates in all, Table I the first (default 60)")
    p.add_argument("--out", default="results/tune", metavar="DIR",
                   help="journal, trials.csv, report.md, pareto.png, tuned.toml (default results/tune)")
    p.add_argument("-o", "--params", metavar="TOML", help="write the tuned parameter set here (default OUT/tuned.toml)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: one per core)")
    g.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="join an existing Dask cluster")
    p.add_argument("--batch", type=int, metavar="B", help="candidates run in parallel per round (default: workers)")
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    p.add_argument("--objectives", choices=["rci", "rci+power"], default="rci",
                   help="what optuna minimises: the worse of the bump and asphalt RCI against Table I (default), or "
                        "that and the peak actuator power (a multi-objective search along the Pareto front)")
    p.add_argument("--factor", type=float, default=4.0,
                   help="gains searched within Table I / F .. x F, log scale (default 4)")
    p.add_argument("--ds-range", default="0,8000", metavar="LOW,HIGH", help="d_s range [N s/m] (default 0,8000)")
    p.add_argument("--stop-time", action="append", default=[], metavar="SCENARIO=S",
                   help="cut a tuning scenario (bump_20kmh, asphalt_85kmh, io_small; io_small is cut at 20 s anyway)")
    p.add_argument("--report-stop-time", type=float, metavar="S",
                   help="cut the report's runs of every paper scenario at S (quick look)")
    p.add_argument("--no-report", action="store_true", help="skip the runs of every paper scenario")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_tune)
    return p
