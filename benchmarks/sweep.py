"""Throughput of `cosim sweep` on Dask against a shell loop of `cosim run`, side by side in one run.

    python benchmarks/sweep.py [--runs 64] [--loop-runs 64] [--workers 1,2] [--report] [--report-scenario S ...]
                               [--report-repeats 3]

The study: the 12 s bump scenario with the active cab (scenarios/systems/bump_20kmh_active_ds4000.toml),
a Latin hypercube over the corner damper d_s and the heave skyhook gain (64 runs, seed 1), each run
evaluated with the cabin metrics (RCI, strokes, bump stops, power: what `cosim report` computes).

Printed, all from this one invocation:

* runs/s of the sweep with each worker count (the cluster started and the workers warmed up before
  the clock starts; start-up printed separately), and the scaling from 1 to 2 workers;
* the same runs as a shell loop of `cosim run` processes (one process per run, as a user without
  the sweep would do; --loop-runs of them, the rate is per run), and the sweep's speed-up over it;
* per-run overhead with one worker: the wall time per run minus the run's own stepping phase (from
  the first to the last step, recording included), i.e. scheduling, set-up, FMU instantiation,
  initialization, metrics and the table, as a share of the stepping phase;
* with --report: `cosim report` (every scenario, or --report-scenario ones) with --jobs 1 and --jobs 2,
  alternately --report-repeats times (3), the medians.

Not a test: the numbers depend on the machine and on what else runs on it; compare the rows of one run.
"""

from __future__ import annotations

import argparse
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SYSTEM = ROOT / "scenarios" / "systems" / "bump_20kmh_active_ds4000.toml"
STUDY = {
    "study": {"name": "bench", "metrics": ["cabin"]},
    "design": {"type": "lhs", "runs": 64, "seed": 1},
    "vary": [{"name": "plant.active_damper_rate", "range": [0.0, 6000.0]},
             {"name": "controller.d_z", "range": [20000.0, 50000.0]}],
}


def _cosim() -> list[str]:
    exe = Path(sys.executable).with_name("cosim")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "cosim"]


def sweep_rate(study, workers: int) -> dict:
    from cosim.sweep.driver import Session
    from cosim.sweep.engine import Engine

    t0 = time.perf_counter()
    with Engine(workers=workers, quiet=True) as engine:
        session = Session(SYSTEM, study, engine=engine)
        session.evaluate(study.points[:workers])   # start-up: workers import, load the FMUs once
        started = time.perf_counter() - t0
        t1 = time.perf_counter()
        df = session.evaluate(study.points)
        wall = time.perf_counter() - t1
        session.close()
    ok = df[df["status"] == "ok"]
    return {"workers": workers, "runs": len(df), "failed": int((df["status"] != "ok").sum()), "wall": wall,
            "rate": len(df) / wall, "startup": started, "run_wall": float(ok["wall_time_s"].mean()),
            "stepping": float(ok["stepping_time_s"].mean()), "metrics": float(ok["metrics_time_s"].mean()),
            "rci": ok["rci"].round(12).tolist() if "rci" in ok else []}


def loop_rate(study, count: int) -> dict:
    """The first ``count`` runs of the study as `cosim run` processes in a shell loop."""
    with tempfile.TemporaryDirectory(prefix="cosim-bench-loop-") as tmp:
        lines = []
        for i, point in enumerate(study.points[:count]):
            sets = " ".join(f"--set {shlex.quote(f'{k}={v!r}')}" for k, v in point.items())
            lines.append(f"{shlex.join(_cosim())} run {shlex.quote(str(SYSTEM))} {sets} --quiet "
                         f"--out {shlex.quote(f'{tmp}/run{i}')}")
        script = Path(tmp) / "loop.sh"
        script.write_text("set -e\n" + "\n".join(lines) + "\n")
        t0 = time.perf_counter()
        subprocess.run(["bash", str(script)], check=True)
        wall = time.perf_counter() - t0
    return {"runs": count, "wall": wall, "rate": count / wall}


def report_time(jobs: int, scenarios: list[str]) -> float:
    with tempfile.TemporaryDirectory(prefix="cosim-bench-report-") as tmp:
        cmd = [*_cosim(), "report", "--jobs", str(jobs), "--quiet", "--out", tmp]
        for s in scenarios:
            cmd += ["--scenario", s]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode not in (0, 1):   # 1: a claim outside its band, still a full report
            raise SystemExit(f"cosim report failed: {proc.stderr}")
    return wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=64)
    parser.add_argument("--loop-runs", type=int, default=None, help="runs of the shell loop (default: --runs)")
    parser.add_argument("--workers", default="1,2", help="worker counts, comma separated")
    parser.add_argument("--report", action="store_true", help="also time cosim report --jobs 1 and --jobs 2")
    parser.add_argument("--report-scenario", action="append", default=[], metavar="S")
    parser.add_argument("--report-repeats", type=int, default=3,
                        help="--jobs 1 and --jobs 2 alternately this often; medians (default 3)")
    args = parser.parse_args(argv)

    from cosim.sweep.study import study_from_data

    study = study_from_data({**STUDY, "design": {**STUDY["design"], "runs": args.runs}})
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the start", flush=True)
    results = [sweep_rate(study, int(w)) for w in args.workers.split(",")]
    loop = loop_rate(study, args.loop_runs or args.runs)
    print(f"\n{args.runs}-run sweep of {SYSTEM.name} (12 s simulated per run, cabin metrics), one invocation:")
    print(f"{'':<28}{'runs/s':>8}{'wall [s]':>10}{'start-up [s]':>14}{'per run [s]':>13}{'stepping [s]':>14}")
    for r in results:
        print(f"{'sweep, ' + str(r['workers']) + ' worker(s)':<28}{r['rate']:>8.2f}{r['wall']:>10.1f}"
              f"{r['startup']:>14.1f}{r['run_wall']:>13.3f}{r['stepping']:>14.3f}"
              + (f"   {r['failed']} failed" if r["failed"] else ""))
    print(f"{'shell loop of cosim run':<28}{loop['rate']:>8.2f}{loop['wall']:>10.1f}{'':>14}"
          f"{loop['wall'] / loop['runs']:>13.3f}   ({loop['runs']} runs)")
    base = results[0]
    if len(results) > 1:
        print(f"scaling {results[0]['workers']} -> {results[-1]['workers']} workers: "
              f"{results[-1]['rate'] / base['rate']:.2f}x")
    print(f"sweep ({results[-1]['workers']} workers) vs shell loop: {results[-1]['rate'] / loop['rate']:.1f}x faster")
    per_run = base["wall"] / base["runs"] * base["workers"]
    overhead = per_run - base["stepping"]
    print(f"per-run overhead ({base['workers']} worker): {per_run:.3f} s per run - {base['stepping']:.3f} s stepping "
          f"= {overhead * 1e3:.0f} ms ({100 * overhead / base['stepping']:.1f} % of the stepping phase), of which")
    engine = per_run - base["run_wall"]
    setup = base["run_wall"] - base["stepping"] - base["metrics"]
    for what, t in (("the engine (scheduling, transfer, table)", engine),
                    ("cosim's set-up of each run (validate, instantiate, initialize, input CSV)", setup),
                    ("the cabin metrics (ISO 2631 weighting, strokes, power, ...)", base["metrics"])):
        print(f"  {t * 1e3:6.0f} ms ({100 * t / base['stepping']:5.1f} %)  {what}")
    same = all(r["rci"] == base["rci"] for r in results)
    print(f"identical RCI in every configuration: {same}")
    if args.report:
        times: dict[int, list[float]] = {1: [], 2: []}
        for _ in range(max(1, args.report_repeats)):   # alternately: a busy spell of the machine hits both
            for jobs in (1, 2):
                times[jobs].append(report_time(jobs, args.report_scenario))
        t1, t2 = statistics.median(times[1]), statistics.median(times[2])
        what = " ".join(f"--scenario {s}" for s in args.report_scenario) or "(every scenario)"
        runs = lambda ts: ", ".join(f"{t:.1f}" for t in ts)  # noqa: E731
        print(f"cosim report {what}, median of {len(times[1])}: --jobs 1 {t1:.1f} s ({runs(times[1])}), "
              f"--jobs 2 {t2:.1f} s ({runs(times[2])}): {t1 / t2:.2f}x")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
