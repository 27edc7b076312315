"""End-to-end cost of writing results: the asphalt scenario with every column against the stepping floor.

    python benchmarks/end_to_end.py [--repeat 3] [--no-cli]

The class-A asphalt run (35 s at 1 kHz, active cab d_s = 4000, 72 columns) is run in-process
through ``System.run``, interleaved so that every ratio comes from the same moment of a shared
machine: recording every column to CSV, to Parquet and to memory (``out=None``), and recording
one column to memory (the stepping floor: instantiation, initialization and stepping, nearly
nothing written). Reported: the median wall time of ``System.run`` (validation to the last byte
on disk) and its ratio to the floor; the file sizes and the Parquet/CSV ratio, extrapolated
linearly to one simulated hour (the writers work in fixed blocks, so size is linear in rows); and
the wall times of ``cosim --version``, ``cosim scenario bump_20kmh`` and ``cosim report``.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SYSTEM = ROOT / "scenarios" / "systems" / "asphalt_85kmh_active_ds4000.toml"
FLOOR_COLUMN = "plant.driver_accel_z"


def _system(one_column: bool):
    import cosim
    system = cosim.load_system(SYSTEM)
    if one_column:
        system.spec = system.spec.with_outputs(variables=[FLOOR_COLUMN])
    return system


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)   # every thread of this process: the writer's too
    return r.ru_utime + r.ru_stime


def _timed_run(case: str, out: Path | None) -> tuple[float, float, object]:
    """(wall, CPU) seconds of System.run and its Result."""
    system = _system(case == "floor")
    fmt = "parquet" if case == "parquet" else "csv"
    c0, t0 = _cpu(), time.perf_counter()
    result = system.run(out=out, format=fmt)
    return time.perf_counter() - t0, _cpu() - c0, result


def in_process(repeat: int, work: Path) -> None:
    cases = ["floor", "csv", "parquet", "memory"]
    times: dict[str, list[tuple[float, float, float]]] = {c: [] for c in cases}
    results: dict[str, object] = {}
    _timed_run("floor", None)   # warm-up: FMUs built, kernel and formatter compiled, files cached
    for _ in range(repeat):
        for case in cases:
            out = work / case if case in ("csv", "parquet") else None
            wall, cpu, results[case] = _timed_run(case, out)
            times[case].append((wall, cpu, results[case].meta["wall_time_s"]))
    med = {c: [statistics.median(x[i] for x in times[c]) for i in range(3)] for c in cases}
    n_cols = len(results["csv"].meta["columns"])
    rows = results["csv"].meta["rows"]
    print(f"asphalt_85kmh_active_ds4000: {rows} rows x {n_cols} columns, {results['csv'].meta['stepping']} loop, "
          f"median of {repeat} interleaved runs")
    print(f"  {'case':38s} {'run() s':>8s} {'x floor':>8s} {'CPU s':>7s} {'x floor':>8s} {'master s':>9s}")
    labels = {"floor": f"floor: 1 column ({FLOOR_COLUMN}), memory", "csv": f"all {n_cols} columns -> CSV",
              "parquet": f"all {n_cols} columns -> Parquet", "memory": f"all {n_cols} columns -> memory"}
    f_wall, f_cpu, _ = med["floor"]
    for case in cases:
        wall, cpu, master = med[case]
        print(f"  {labels[case]:38s} {wall:8.3f} {wall / f_wall:8.2f} {cpu:7.3f} {cpu / f_cpu:8.2f} {master:9.3f}")
    print("  run() = System.run wall time (validation to the last byte on disk); CPU = all threads of the process;\n"
          "  master = the sidecar's wall_time_s (the master's loop, without validation and the writer's last flush)")
    csv_size = results["csv"].path.stat().st_size
    pq_size = results["parquet"].path.stat().st_size
    hour = 3600.0 / 35.0
    print(f"  CSV {csv_size / 1e6:.1f} MB, Parquet {pq_size / 1e6:.1f} MB for 35 s; one simulated hour: "
          f"CSV {csv_size * hour / 1e9:.2f} GB, Parquet {pq_size * hour / 1e9:.2f} GB "
          f"(Parquet = {100 * pq_size / csv_size:.1f} % of the CSV)")


def _cli() -> list[str]:
    exe = shutil.which("cosim")
    return [exe] if exe else [sys.executable, "-m", "cosim"]


def _child_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _wall(args: list[str], cwd: Path, n: int = 1) -> tuple[float, float]:
    """Best wall time and CPU time (user + sys of the process) of n runs of a command."""
    best_wall = best_cpu = float("inf")
    for _ in range(n):
        c0, t0 = _child_cpu(), time.perf_counter()
        subprocess.run(args if args[0] == sys.executable else [*_cli(), *args], cwd=cwd, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        best_wall = min(best_wall, time.perf_counter() - t0)
        best_cpu = min(best_cpu, _child_cpu() - c0)
    return best_wall, best_cpu


def commands(work: Path, report: bool) -> None:
    print("commands (wall s / CPU s of the process; best of 5 for the short ones):")
    for label, args, n in (("python -c pass (interpreter start-up)", [sys.executable, "-c", "pass"], 5),
                           ("cosim --version", ["--version"], 5), ("cosim --help", ["--help"], 5),
                           ("cosim scenario bump_20kmh", ["scenario", "bump_20kmh", "--out", str(work / "bump")], 1)):
        wall, cpu = _wall(args, work, n)
        print(f"  {label:40s} {wall:7.3f} / {cpu:6.3f}")
    if report:
        wall, cpu = _wall(["report", "--out", str(work / "report")], work)
        print(f"  {'cosim report':40s} {wall:7.1f} / {cpu:6.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-cli", action="store_true", help="skip the cosim command timings")
    ap.add_argument("--no-report", action="store_true", help="skip `cosim report` (it runs every scenario)")
    args = ap.parse_args()
    print(f"load average {' '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="cosim-e2e-") as tmp:
        work = Path(tmp)
        in_process(args.repeat, work)
        if not args.no_cli:
            commands(work, not args.no_report)


if __name__ == "__main__":
    main()
