"""``python -m scenarios NAME`` (one scenario) or ``python -m scenarios report ...`` (the whole report).

The same commands as ``cosim scenario`` / ``cosim report``, also in a checkout whose entry points are
not installed.
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    from cosim.errors import CosimError, ValidationError

    from .cli import register, register_scenario

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] not in ("report", "scenario") and not argv[0].startswith("-"):
        argv = ["scenario", *argv]
    parser = argparse.ArgumentParser(prog="python -m scenarios",
                                     description="The paper's scenarios: `NAME` runs one, `report` runs all.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    register(sub)
    register_scenario(sub)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except ValidationError as exc:
        for problem in exc.problems:
            print(f"error: {problem}", file=sys.stderr)
        return exc.exit_code
    except CosimError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
