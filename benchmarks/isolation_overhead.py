"""Per-step cost of process isolation (``isolate = true``) on two trivial FMUs.

    python benchmarks/isolation_overhead.py [--steps 10000] [--repeat 3]

The system of benchmarks/master_overhead.py (an integrator and a gain in a loop, FMI 2 CS,
built by our toolchain) runs in-process, with one component isolated and with both isolated.
Set-up (instantiation, and for isolated components the child's start) is subtracted with a
one-step run. Prints µs/step each way, the ratio, and the cost per isolated component-step
(one socket round trip with the values in shared memory). Not a test: the numbers depend on
the machine and its load; take the best of a few repeats.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cosim  # noqa: E402
from benchmarks.master_overhead import build, system_toml  # noqa: E402


def isolated_toml(integ: Path, gain: Path, steps: int, h: float, isolate: tuple[str, ...]) -> str:
    text = system_toml(integ, gain, steps, h, "gauss-seidel")
    for name, fmu in (("integ", integ), ("gain", gain)):
        if name in isolate:
            text = text.replace(f'[components.{name}]\nfmu = "{fmu}"', f'[components.{name}]\nfmu = "{fmu}"\nisolate = true')
    return text


def per_step(integ: Path, gain: Path, steps: int, h: float, isolate: tuple[str, ...]) -> float:
    with tempfile.TemporaryDirectory() as d:
        walls = []
        for n in (steps, 1):
            p = Path(d) / f"s{n}.toml"
            p.write_text(isolated_toml(integ, gain, n, h, isolate))
            system = cosim.load_system(p)
            t = time.perf_counter()
            res = system.run(out=Path(d) / f"o{n}")
            walls.append(time.perf_counter() - t)
            assert res.complete
    return (walls[0] - walls[1]) / (steps - 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    integ, gain = build("2.0")
    h = 1e-3
    cases = {"in-process": (), "gain isolated": ("gain",), "both isolated": ("integ", "gain")}
    best = {}
    for label, isolate in cases.items():
        best[label] = min(per_step(integ, gain, args.steps, h, isolate) for _ in range(args.repeat)) * 1e6
    base = best["in-process"]
    print(f"{args.steps} steps, 2 FMI 2.0 CS FMUs (integrator + gain), best of {args.repeat}")
    for label, us in best.items():
        print(f"  {label:14s} {us:8.1f} µs/step   ratio {us / base:5.2f}")
    print(f"  isolation cost per isolated component and step: "
          f"{best['gain isolated'] - base:.1f} µs (one), {(best['both isolated'] - base) / 2:.1f} µs (each of two)")


if __name__ == "__main__":
    main()
