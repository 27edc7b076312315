"""The ``cosim`` command line: run, validate, info, compare, plus subcommands from installed plugins.

Every user error is one line ``error: ...`` and exit code 2 (``--debug`` shows the traceback).
Plugins add subcommands through the ``cosim.commands`` entry-point group: each entry point is a
``register(subparsers)`` function that adds a subparser with ``set_defaults(func=...)``.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import time
import tomllib
from importlib.metadata import entry_points
from pathlib import Path

from . import __version__, signals
from .errors import CosimError, ValidationError


class Progress:
    """A progress bar on stderr that appears only for runs longer than a couple of seconds."""

    def __init__(self, stream=sys.stderr, delay: float = 2.0) -> None:
        self.stream = stream
        self.delay = delay
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.shown = False
        self.last = 0.0
        self.last_decile = -1

    def __call__(self, done: int, total: int, elapsed: float) -> None:
        if elapsed < self.delay and done < total:
            return
        if done >= total and not self.shown:
            return
        frac = done / total if total else 1.0
        if self.tty:
            now = time.perf_counter()
            if now - self.last < 0.1 and done < total:
                return
            self.last = now
            width = 30
            bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
            eta = elapsed * (1 - frac) / frac if frac > 0 else 0.0
            self.stream.write(f"\r[{bar}] {frac * 100:5.1f}%  {elapsed:6.1f} s elapsed, ~{eta:5.1f} s left ")
            if done >= total:
                self.stream.write("\n")
            self.stream.flush()
        else:
            decile = int(frac * 10)
            if decile != self.last_decile:
                self.last_decile = decile
                self.stream.write(f"progress {frac * 100:3.0f}% ({elapsed:.1f} s)\n")
                self.stream.flush()
        self.shown = True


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
    progress = None if args.quiet else Progress()
    try:
        with signals.recording(out / "result.json"):
            result = system.run(stop_time=args.stop_time, step=args.step, algorithm=args.algorithm, out=out,
                                progress=progress)
    except BaseException:
        if progress is not None and progress.shown and progress.tty:
            progress.stream.write("\n")   # the error line starts on its own line, not after the bar
        raise
    meta = result.meta
    if not args.quiet:
        print(f"{meta['rows']} rows, {meta['n_steps']} steps of {meta['step']:g} s in {meta['wall_time_s']:.2f} s "
              f"wall time -> {result.csv_path}")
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

    info = load_fmu_info(args.fmu)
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
    if problems and not mapping:
        text = starter_mapping(interface, info.variables, guesses)
        if args.write_mapping:
            Path(args.write_mapping).write_text(text)
            print(f"starter mapping written to {args.write_mapping}: complete it, then "
                  f"`cosim check {args.fmu} --mapping {args.write_mapping}`")
        else:
            print("\nstarter mapping (save it, complete the TODOs, pass it with --mapping):\n")
            print(text)
    return 1 if problems else 0


def cmd_export(args: argparse.Namespace) -> int:
    from .api import load_system
    from .ssp import export_ssp, ssp_summary

    system = load_system(args.system)
    for name, value in _parse_set(args.set).items():
        system.set(name, value)
    resolved = system.validate(stop_time=args.stop_time, step=args.step)
    out = export_ssp(resolved, args.out)
    print(f"wrote {out} ({ssp_summary(out)})")   # counted in the archive as written
    return 0


def _plugin_commands() -> list:
    return list(entry_points(group="cosim.commands"))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="cosim", description="Fixed-step co-simulation of FMI 2.0 / 3.0 FMUs.")
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks and FMU debug log messages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("run", help="run a system file")
    p.add_argument("system", help="system description (TOML, or an SSP .ssp archive)")
    p.add_argument("--stop-time", type=float, help="override experiment.stop [s]")
    p.add_argument("--step", type=float, help="override experiment.step [s]")
    p.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], help="override experiment.algorithm")
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", default=[],
                   help="set a parameter or start value (repeatable)")
    p.add_argument("--out", metavar="DIR", help="result directory (default: out/<system name>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("validate", help="check a system file and its FMUs; report every problem")
    p.add_argument("system")
    p.add_argument("--stop-time", type=float)
    p.add_argument("--step", type=float)
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", default=[])
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("info", help="describe an FMU: variables, capabilities, platforms")
    p.add_argument("fmu", help="path to an .fmu, or builtin:NAME")
    p.add_argument("--fmi-version", default="2.0", help="variant of a builtin FMU (2.0 or 3.0)")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("export", help="export a system as an SSP 1.0 archive (.ssp) for other tools")
    p.add_argument("system", help="system file (TOML or SSP)")
    p.add_argument("out", help="the .ssp file to write")
    p.add_argument("--stop-time", type=float)
    p.add_argument("--step", type=float)
    p.add_argument("--set", action="append", metavar="COMP.VAR=VALUE", default=[])
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("check", help="check an FMU against a published interface (e.g. the cabin plant's)")
    p.add_argument("fmu", help="path to the .fmu")
    p.add_argument("--mapping", metavar="FILE", help="mapping file (interface names -> FMU names, units)")
    p.add_argument("--interface", metavar="NAME|FILE", help="interface name (installed) or .toml path")
    p.add_argument("--write-mapping", metavar="FILE", help="write the starter mapping file here")
    p.set_defaults(func=cmd_check)

    try:
        from .compare import register as register_compare
        register_compare(sub)
    except ImportError:
        pass

    for ep in _plugin_commands():
        try:
            ep.load()(sub)
        except Exception as exc:  # a broken plugin must not break the core commands
            logging.getLogger("cosim").warning("plugin command %s failed to load: %s", ep.name, exc)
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


def main(argv: list[str] | None = None) -> int:
    """Run one command; user errors are one ``error:`` line each and exit code 2 (see module docstring)."""
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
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
