"""``cosim sweep [SYSTEM.toml] STUDY.toml``: a parameter study on Dask, one table of metrics."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import CosimError


def cmd_sweep(args: argparse.Namespace) -> int:
    from .plugins import METRICS_GROUP, SCENARIOS_GROUP, installed

    if args.list_metrics:
        for group in (METRICS_GROUP, SCENARIOS_GROUP):
            print(f"{group}:")
            for name, value in installed(group).items():
                print(f"  {name:<12} {value}")
        return 0
    if not args.files or len(args.files) > 2:
        raise CosimError("give the study file, and the system file before it unless the study generates its "
                         "system: cosim sweep SYSTEM.toml STUDY.toml")
    from .driver import run_study
    from .study import load_study

    system, study_path = (None, args.files[0]) if len(args.files) == 1 else args.files
    study = load_study(study_path)
    out = Path(args.out) if args.out else Path("out") / study.name
    df = run_study(study, system, workers=args.workers, scheduler=args.scheduler, out=out,
                   keep_results=args.keep_results, quiet=args.quiet, plot=args.plot, retry_failed=args.retry_failed)
    return 1 if (df["status"] == "failed").any() and args.strict else 0


def register(sub: argparse._SubParsersAction) -> argparse.ArgumentParser:
    p = sub.add_parser("sweep", help="a parameter study: many runs on Dask, one table of metrics",
                       description="Run a study file's design (grid, list, Latin hypercube, Sobol) on a system, "
                                   "in parallel on a local Dask cluster or an existing one; write one row per run "
                                   "(varied values, metrics, status, error, wall time, run key) to results.parquet "
                                   "and results.csv. Re-running skips finished runs.")
    p.add_argument("files", nargs="*", metavar="[SYSTEM.toml] STUDY.toml",
                   help="the system file and the study file (only the study if it has a [scenario] generator)")
    p.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="join this Dask scheduler instead of starting one (default: $DASK_SCHEDULER_ADDRESS)")
    p.add_argument("--out", metavar="DIR", help="result directory (default: out/<study name>)")
    p.add_argument("--keep-results", metavar="DIR", help="also write each run's result CSV here (a directory the "
                   "workers can write)")
    p.add_argument("--plot", action="store_true", help="write plot.png: every metric against every varied value")
    p.add_argument("--retry-failed", action="store_true", help="run again the runs that failed last time")
    p.add_argument("--strict", action="store_true", help="exit 1 if any run failed")
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument("--list-metrics", action="store_true", help="list the installed metric functions and scenario "
                   "generators")
    p.set_defaults(func=cmd_sweep)
    return p
