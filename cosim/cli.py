"""The ``cosim`` command line: run, validate, info, compare, plus subcommands from installed plugins.

Every user error is one line ``error: ...`` and exit code 2 (``--debug`` shows the traceback).
Plugins add subcommands through the ``cosim.commands`` entry-point group: each entry point, named
after its command, is a ``register(subparsers)`` function that adds a subparser with
``set_defaults(func=...)``. Commands outside this module (``compare`` and the plugins) are imported
only when they are the command being run, so ``cosim --help`` and ``--version`` start in a
fraction of a second; the top-level help takes each plugin's one-line help from its source.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import logging
import os
import signal
import sys
import tomllib
import warnings
from importlib.metadata import entry_points
from pathlib import Path
from typing import Callable

from . import __version__, signals
from .errors import CosimError, CosimWarning, ValidationError
from .results import FORMATS


def __getattr__(name: str):
    if name == "Progress":   # the progress bar observer (cosim.observers), under its old name
        from .observers import ProgressBar
        return ProgressBar
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _parse_set(items: list[str]) -> dict[str, object]:
    values: dict[str, object] = {}
    for item in items or []:
        if "=" not in item:
            raise CosimError(f"--set {item!r}: write it as component.variable=VALUE")
        name, text = item.split("=", 1)
        name = name.strip()
        if "." not in name:
            raise CosimError(f"--set {item!r}: the name must be component.variable")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        values[name] = value
    return values


def cmd_run(args: argparse.Namespace) -> int:
    from .api import load_system

    system = load_system(args.system)
    for name, value in _parse_set(args.set).items():
        system.set(name, value)
    out = Path(args.out) if args.out else Path("out") / Path(args.system).stem
    from .observers import ProgressBar, RealTimePacer   # numpy: only when a run needs it

    observers: list = [] if args.quiet else [ProgressBar()]
    if args.realtime is not None:
        if not args.realtime > 0:
            raise CosimError(f"--realtime {args.realtime:g}: the factor must be > 0 (1 = wall-clock speed)")
        observers.append(RealTimePacer(args.realtime))
    with signals.recording(out / "result.json"):   # a signal: recorded in the sidecar, named with its time
        result = system.run(stop_time=args.stop_time, step=args.step, algorithm=args.algorithm, out=out,
                            observers=observers, format=args.format)
    meta = result.meta
    if meta.get("terminated"):
        term = meta["terminated"]
        print(f"note: component {term['component']!r} ended the simulation at t={term['time']:.6g} s"
              + (f": {term['reason']}" if term.get("reason") else ""), file=sys.stderr)
    if not args.quiet:
        print(f"{meta['rows']} rows, {meta['steps_done']} steps of {meta['step']:g} s in {meta['wall_time_s']:.2f} s "
              f"wall time -> {result.path}")
        if "realtime" in meta:
            rt = meta["realtime"]
            print(f"real time x{rt['factor']:g}: lateness p99 {rt['lateness_s']['p99'] * 1e3:.3g} ms, "
                  f"max {rt['lateness_s']['max'] * 1e3:.3g} ms, {rt['overruns']} overrun(s) of {rt['points']}")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from .api import load_system

    system = load_system(args.system)
    for name, value in _parse_set(args.set).items():
        system.set(name, value)
    resolved = system.validate(stop_time=args.stop_time, step=args.step)
    spec = resolved.spec
    print(f"{args.system}: OK — {len(spec.components)} components, {len(spec.connections)} connections, "
          f"{spec.experiment.n_steps} steps, order {' -> '.join(resolved.order)} ({spec.experiment.algorithm})")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from .fmu import describe, load_fmu_info
    from .system import BUILTIN_PREFIX, resolve_builtin

    target = args.fmu
    path = resolve_builtin(target[len(BUILTIN_PREFIX):], args.fmi_version) if target.startswith(BUILTIN_PREFIX) \
        else Path(target)
    print(describe(load_fmu_info(path)))
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from .fmu import load_fmu_info
    from .mapping import check_against_interface, interface_names, load_interface, load_mapping, starter_mapping
    from .system import BUILTIN_PREFIX, resolve_builtin

    info = load_fmu_info(resolve_builtin(args.fmu[len(BUILTIN_PREFIX):], args.fmi_version)
                         if args.fmu.startswith(BUILTIN_PREFIX) else args.fmu)
    mapping = load_mapping(args.mapping, Path.cwd()) if args.mapping else None
    ref = args.interface or (mapping.interface if mapping else None)
    if ref is None:
        names = interface_names()
        if len(names) != 1:
            raise CosimError("which interface? give --interface NAME (installed: "
                             f"{', '.join(names) or 'none'}) or a path to an interface .toml")
        ref = names[0]
    base = mapping.path.parent if mapping and mapping.path else Path.cwd()
    interface = load_interface(ref, base)
    problems, notes, guesses = check_against_interface(info.variables, info.units, interface, mapping)
    print(f"{info.path.name} (FMI {info.fmi_version}, {info.model_name}) against interface {interface.name!r}"
          + (f" through {mapping.path}" if mapping and mapping.path else ""))
    for p in problems:
        print(f"  PROBLEM  {p}")
    for n in notes:
        print(f"  note     {n}")
    print(f"{len(problems)} problem(s), {len(notes)} note(s)")
    if problems:
        where = Path(args.write_mapping).resolve().parent if args.write_mapping else Path.cwd()
        written_ref = str(ref) if ref in interface_names() or interface.path is None \
            else os.path.relpath(str(interface.path), str(where))
        text = starter_mapping(interface, info.variables, guesses, mapping, written_ref)
        if args.write_mapping:
            Path(args.write_mapping).write_text(text)
            print(f"starter mapping written to {args.write_mapping}: complete it, then "
                  f"`cosim check {args.fmu} --mapping {args.write_mapping}`")
        elif not mapping:
            print("\nstarter mapping (save it, replace the TODOs, check the guesses, pass it with --mapping):\n")
            print(text)
        if args.probe:
            print("probe skipped: fix the problems above first (the experiments need every required name)")
        return 1
    if args.probe:
        from .probe import run_probe
        return run_probe(info, args, interface)
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from .api import load_system
    from .ssp import export_notes, export_ssp, ssp_summary

    system = load_system(args.system)
    for name, value in _parse_set(args.set).items():
        system.set(name, value)
    resolved = system.validate(stop_time=args.stop_time, step=args.step)
    out = export_ssp(resolved, args.out)
    for note in export_notes(resolved):
        print(f"warning: {note}", file=sys.stderr)
    print(f"wrote {out} ({ssp_summary(out)})")   # counted in the archive as written
    return 0


def _plugin_commands() -> list:
    return list(entry_points(group="cosim.commands"))


def _lazy_commands() -> dict[str, tuple[Callable, str]]:
    """Commands registered only when used: name -> (register(subparsers), one-line help)."""
    commands: dict[str, tuple[Callable, str]] = {
        "compare": (lambda sub: importlib.import_module("cosim.compare").register(sub),
                    "compare a result CSV with a reference CSV inside a tolerance tube"),
        "sweep": (lambda sub: importlib.import_module("cosim.sweep.cli").register(sub),
                  "a parameter study: many runs on Dask, one table of metrics"),
        "linearize": (lambda sub: importlib.import_module("cosim.linearize").register(sub),
                      "state-space model (A, B, C, D) of an FMU at an operating point"),
    }
    for ep in _plugin_commands():
        if ep.name not in commands:
            commands[ep.name] = (lambda sub, ep=ep: ep.load()(sub), _static_help(ep.value) or
                                 f"plugin command ({ep.value}); `cosim {ep.name} -h` for its options")
    return commands


def _static_help(target: str) -> str | None:
    """The ``help=`` literal of the ``add_parser`` call in a plugin's register function, read without importing it."""
    module, _, func = target.partition(":")
    try:
        spec = importlib.util.find_spec(module)
        tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8")) if spec and spec.origin else None
    except (ImportError, OSError, SyntaxError, ValueError):
        return None
    for node in ast.walk(tree) if tree else ():
        if isinstance(node, ast.FunctionDef) and node.name == func:
            for call in ast.walk(node):
                if isinstance(call, ast.Call) and getattr(call.func, "attr", None) == "add_parser":
                    for kw in call.keywords:
                        if kw.arg == "help" and isinstance(kw.value, ast.Constant) and isinstance(kw.value.value, str):
                            return kw.value.value
    return None


def _chosen_command(argv: list[str]) -> str | None:
    """The subcommand named in ``argv`` (the first word that is not a top-level option)."""
    return next((a for a in argv if not a.startswith("-")), None)


def _add_run(sub) -> None:
    """``cosim run``: a system file run."""
    p = sub.add_parser("run", help="run a system file")
    p.add_argument("system", help="system description (TOML, or an SSP .ssp archive)")
    p.add_argument("--stop-time", type=float, help="override experiment.stop [s]")
    p.add_argument("--step", type=float, help="override experiment.step [s]")
    p.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], help="override experiment.algorithm")
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", default=[],
                   help="set a parameter or start value (repeatable)")
    p.add_argument("--out", metavar="DIR", help="result directory (default: out/<system name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--format", choices=list(FORMATS), help="result file format (default: [outputs] format, else csv)")
    p.add_argument("--realtime", nargs="?", const=1.0, type=float, metavar="FACTOR",
                   help="pace simulated time to the wall clock x FACTOR (default 1), for hardware in the loop; "
                        "lateness statistics go to the sidecar")
    p.set_defaults(func=cmd_run)


def _add_validate(sub) -> None:
    """``cosim validate``: a system file checked."""
    p = sub.add_parser("validate", help="check a system file and its FMUs; report every problem")
    p.add_argument("system")
    p.add_argument("--stop-time", type=float)
    p.add_argument("--step", type=float)
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", default=[])
    p.set_defaults(func=cmd_validate)


def _add_info(sub) -> None:
    """``cosim info``: one FMU described."""
    p = sub.add_parser("info", help="describe an FMU: variables, capabilities, platforms")
    p.add_argument("fmu", help="path to an .fmu, or builtin:NAME")
    p.add_argument("--fmi-version", default="2.0", help="variant of a builtin FMU (2.0 or 3.0)")
    p.set_defaults(func=cmd_info)


def _add_export(sub) -> None:
    """``cosim export``: a system file as SSP."""
    p = sub.add_parser("export", help="export a system as an SSP 1.0 archive (.ssp) for other tools")
    p.add_argument("system", help="system file (TOML or SSP)")
    p.add_argument("out", help="the .ssp file to write")
    p.add_argument("--stop-time", type=float)
    p.add_argument("--step", type=float)
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", default=[])
    p.set_defaults(func=cmd_export)


def _add_check(sub) -> None:
    """``cosim check``: one FMU against an interface."""
    p = sub.add_parser("check", help="check an FMU against a published interface (e.g. the cabin plant's)")
    p.add_argument("fmu", help="path to the .fmu, or builtin:NAME")
    p.add_argument("--fmi-version", default="2.0", help="variant of a builtin FMU (2.0 or 3.0)")
    p.add_argument("--mapping", metavar="FILE", help="mapping file (interface names -> FMU names, units)")
    p.add_argument("--interface", metavar="NAME|FILE", help="interface name (installed) or .toml path")
    p.add_argument("--write-mapping", metavar="FILE", help="write the starter mapping file here")
    p.add_argument("--probe", action="store_true",
                   help="also run the interface's short open-loop experiments on the FMU (signs, corners, unit "
                        "factors, static weight, stiffness, modes); exit 1 on any finding")
    p.add_argument("--solver", choices=["rk4", "cvode"], help="with --probe: Model Exchange solver")
    p.add_argument("--solver-step", type=float, metavar="S", help="with --probe: rk4 substep [s]")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", default=[],
                   help="with --probe: a parameter of the FMU for the experiments (repeatable)")
    p.add_argument("--probe-out", metavar="DIR", help="with --probe: keep each experiment's result here")
    p.set_defaults(func=cmd_check)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The full parser; with ``argv``, commands from other modules are loaded only if ``argv`` runs them."""
    parser = argparse.ArgumentParser(prog="cosim", description="Fixed-step co-simulation of FMI 2.0 / 3.0 FMUs.")
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks and FMU debug log messages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_run(sub)
    _add_validate(sub)
    _add_info(sub)
    _add_export(sub)
    _add_check(sub)

    chosen = _chosen_command(argv) if argv is not None else None
    for name, (register, help_text) in _lazy_commands().items():
        if argv is not None and name != chosen:
            sub.add_parser(name, help=help_text, add_help=False)   # listed in --help; loaded when run
            continue
        try:
            register(sub)
        except Exception as exc:  # a broken plugin must not break the core commands
            logging.getLogger("cosim").warning("command %s failed to load: %s", name, exc)
    return parser


def _one_line(message: object) -> str:
    """A message on one line (an FMU's log text may carry newlines)."""
    return " / ".join(part.strip() for part in str(message).splitlines() if part.strip())


def _error(message: object) -> None:
    print(f"error: {_one_line(message)}", file=sys.stderr)


def _stdout_closed() -> int:
    """The reader of our output went away (``cosim compare ... | head``): end quietly, as a Unix tool does."""
    try:   # further writes (and the flush at exit) go nowhere instead of raising again
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return 128 + signal.SIGPIPE


def _run_command(args: argparse.Namespace) -> int:
    with signals.handling():
        code = int(args.func(args) or 0)
        sys.stdout.flush()   # a closed pipe shows up here, not at interpreter exit
    return code


_SHOW_WARNING = warnings.showwarning


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """cosim's own warnings as one ``warning:`` line (no source line); others as Python shows them."""
    if issubclass(category, CosimWarning):
        print(f"warning: {message}", file=sys.stderr)
    else:
        _SHOW_WARNING(message, category, filename, lineno, file, line)


def main(argv: list[str] | None = None) -> int:
    """Run one command; user errors are one ``error:`` line each and exit code 2 (see module docstring)."""
    argv = sys.argv[1:] if argv is None else argv
    if "--version" in argv and _chosen_command(argv) is None:   # without building every command's parser
        print(f"cosim {__version__}")
        return 0
    parser = build_parser(argv)
    debug = "--debug" in argv
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    logging.basicConfig(level=logging.DEBUG if args.debug else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    warnings.showwarning = _show_warning
    try:
        return _run_command(args)
    except ValidationError as exc:
        if debug:
            raise
        for problem in exc.problems:
            _error(problem)
        print(f"{len(exc.problems)} problem(s) found", file=sys.stderr)
        return exc.exit_code
    except CosimError as exc:
        if debug:
            raise
        _error(exc)
        return exc.exit_code
    except BrokenPipeError:
        return _stdout_closed()
    except OSError as exc:   # an output directory that cannot be written, a path that is a directory, ...
        if debug:
            raise
        where = f": {exc.filename}" if getattr(exc, "filename", None) else ""
        _error(f"{exc.strerror or exc}{where} (check the path and its permissions)")
        return 2
    except KeyboardInterrupt as exc:   # signals.Interrupted: SIGINT, SIGTERM, SIGHUP
        if debug:
            raise
        if isinstance(exc, signals.Interrupted):
            _error(exc)
            return exc.exit_code
        _error("interrupted; results so far are kept and marked incomplete")
        return 128 + signal.SIGINT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
