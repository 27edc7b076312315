"""Per-step cost of process isolation (``isolate = true``) on two trivial FMUs.

    python benchmarks/isolation_overhead.py [--steps 10000] [--repeat 3] [--spin-us 100]

The system of benchmarks/master_overhead.py (an integrator and a gain in a loop, FMI 2 CS,
built by our toolchain) runs in-process, with one component isolated and with both isolated.
Set-up (instantiation, and for isolated components the child's start) is subtracted with a
one-step run. Prints µs/step each way, the ratio, and the cost per isolated component-step
(one socket round trip with the values in shared memory), with both sides polling briefly for
the other's message (cosim.isolation.SPIN_S, CHILD_SPIN_S) and without (sleeping in the kernel at once).
Not a test: the numbers depend on the machine and its load; take the best of a few repeats.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cosim  # noqa: E402
import cosim.isolation  # noqa: E402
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
    ap.add_argument("--spin-us", type=float, default=cosim.isolation.SPIN_S * 1e6,
                    help="polling time before sleeping, µs (default: cosim.isolation.SPIN_S)")
    args = ap.parse_args()
    integ, gain = build("2.0")
    h = 1e-3
    print(f"{args.steps} steps, 2 FMI 2.0 CS FMUs (integrator + gain), best of {args.repeat}")
    compiled = min(per_step(integ, gain, args.steps, h, ()) for _ in range(args.repeat)) * 1e6
    print(f"  {'in-process, compiled loop':26s} {compiled:8.2f} µs/step")
    # an isolated component runs under the Python loop, so that is the baseline for the cost
    os.environ["COSIM_KERNEL"] = "0"
    base = min(per_step(integ, gain, args.steps, h, ()) for _ in range(args.repeat)) * 1e6
    print(f"  {'in-process, Python loop':26s} {base:8.1f} µs/step")
    for spin in (args.spin_us, 0.0):
        cosim.isolation.SPIN_S = cosim.isolation.CHILD_SPIN_S = spin * 1e-6
        one = min(per_step(integ, gain, args.steps, h, ("gain",)) for _ in range(args.repeat)) * 1e6
        two = min(per_step(integ, gain, args.steps, h, ("integ", "gain")) for _ in range(args.repeat)) * 1e6
        for label, us in ((f"gain isolated, spin {spin:g} µs", one), (f"both isolated, spin {spin:g} µs", two)):
            print(f"  {label:26s} {us:8.1f} µs/step   ratio {us / base:5.2f}")
        print(f"  -> isolation cost per isolated component and step: {one - base:.1f} µs (one), "
              f"{(two - base) / 2:.1f} µs (each of two)")


if __name__ == "__main__":
    main()
