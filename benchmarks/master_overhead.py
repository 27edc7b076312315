"""Per-step master overhead for two connected trivial FMUs, side by side in one process.

cosim steps systems of CS FMUs in its compiled loop (cosim/kernel/); COSIM_KERNEL=0 rows show the
Python loop it falls back to (Model Exchange, isolation, Python components, integer signals).

    python benchmarks/master_overhead.py [--steps 200000] [--repeat 3] [--kernel-factor 10]

The FMUs (built by our toolchain from benchmarks/models/) do almost nothing (an Euler substep,
a gain), so the time per communication step is the master's own cost. Peers on the same FMUs
in the same run: a raw-ctypes loop with preallocated buffers (the floor for a Python master),
fmpy's FMU2Slave get/set loop, fmpy.simulate_fmu-style convenience calls, and ecospy (C++
master) where installed. The cosim rows time the stepping phase alone (an observer notes the
progress calls right before the first and after the last step), like the peers' loops, and the
compiled loop runs --kernel-factor times more steps so its total is long enough to time. Prints
µs/step and the ratio to cosim. Not a test: the numbers depend on the machine and its load; compare
ratios within one run, not absolute values.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim.fmubuild import ensure_fmu  # noqa: E402

import cosim  # noqa: E402
from cosim.observers import ObserverBase  # noqa: E402


def build(version: str) -> tuple[Path, Path]:
    return (ensure_fmu(ROOT / "benchmarks/models/integrator", version),
            ensure_fmu(ROOT / "benchmarks/models/gain", version))


def system_toml(integ: Path, gain: Path, steps: int, h: float, algorithm: str) -> str:
    stop = steps * h
    return f"""
[experiment]
stop = {stop!r}
step = {h!r}
algorithm = "{algorithm}"
order = ["integ", "gain"]
[components.integ]
fmu = "{integ}"
[components.gain]
fmu = "{gain}"
[[connections]]
from = "integ.x"
to = "gain.u"
[[connections]]
from = "gain.y"
to = "integ.u"
[outputs]
variables = ["integ.x"]
interval = {stop!r}
"""


class StepTimer(ObserverBase):
    """Observer timing the stepping phase alone: from the progress call right before the first step
    to the one after the last (instantiation, initialization and teardown excluded)."""

    def __init__(self) -> None:
        self.first: float | None = None
        self.last = 0.0

    def progress(self, steps_done: int, n_steps: int, elapsed_s: float) -> None:
        now = time.perf_counter()
        if self.first is None:
            self.first = now
        self.last = now

    @property
    def seconds(self) -> float:
        assert self.first is not None
        return self.last - self.first


def bench_cosim(integ: Path, gain: Path, steps: int, h: float, algorithm: str = "gauss-seidel",
                kernel: bool = True) -> float:
    os.environ["COSIM_KERNEL"] = "1" if kernel else "0"
    try:
        return _bench_cosim(integ, gain, steps, h, algorithm, kernel)
    finally:
        os.environ.pop("COSIM_KERNEL", None)


def _bench_cosim(integ: Path, gain: Path, steps: int, h: float, algorithm: str, kernel: bool) -> float:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "s.toml"
        p.write_text(system_toml(integ, gain, steps, h, algorithm))
        timer = StepTimer()
        res = cosim.load_system(p).run(out=d, observers=[timer])
        assert res.complete and res.meta["stepping"] == ("compiled" if kernel else "python")
        return timer.seconds / steps


def _slaves(integ: Path, gain: Path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    out = []
    for p, name in ((integ, "integ"), (gain, "gain")):
        md = read_model_description(str(p))
        d = extract(str(p))
        s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        vrs = {v.name: v.valueReference for v in md.modelVariables}
        out.append((s, vrs))
    return out


def bench_fmpy_slave(integ: Path, gain: Path, steps: int, h: float) -> float:
    """fmpy's FMU2Slave convenience getters/setters (a list in, a list out per call)."""
    (a, va), (b, vb) = _slaves(integ, gain)
    x_vr, ua_vr, ub_vr, y_vr = [va["x"]], [va["u"]], [vb["u"]], [vb["y"]]
    t0 = time.perf_counter()
    for n in range(steps):
        t = n * h
        a.setReal(ua_vr, b.getReal(y_vr))
        a.doStep(t, h)
        b.setReal(ub_vr, a.getReal(x_vr))
        b.doStep(t, h)
    dt = (time.perf_counter() - t0) / steps
    for s in (a, b):
        s.terminate()
        s.freeInstance()
    return dt


def bench_raw_ctypes(integ: Path, gain: Path, steps: int, h: float) -> float:
    """The floor for a Python master: raw fmi2 functions on preallocated ctypes buffers."""
    (a, va), (b, vb) = _slaves(integ, gain)
    fa, fb = a._functions, b._functions
    ca, cb = a.component, b.component
    vr = {k: (ctypes.c_uint * 1)(v) for k, v in (("x", va["x"]), ("ua", va["u"]), ("ub", vb["u"]), ("y", vb["y"]))}
    buf = (ctypes.c_double * 1)()
    get_a, set_a, step_a = fa["fmi2GetReal"], fa["fmi2SetReal"], fa["fmi2DoStep"]
    get_b, set_b, step_b = fb["fmi2GetReal"], fb["fmi2SetReal"], fb["fmi2DoStep"]
    t0 = time.perf_counter()
    for n in range(steps):
        t = n * h
        get_b(cb, vr["y"], 1, buf)
        set_a(ca, vr["ua"], 1, buf)
        step_a(ca, t, h, 1)
        get_a(ca, vr["x"], 1, buf)
        set_b(cb, vr["ub"], 1, buf)
        step_b(cb, t, h, 1)
    dt = (time.perf_counter() - t0) / steps
    for s in (a, b):
        s.terminate()
        s.freeInstance()
    return dt


def bench_ecospy(integ: Path, gain: Path, steps: int, h: float) -> float | None:
    try:
        from ecospy import EcosSimulation, EcosSimulationStructure
    except Exception:
        return None
    try:
        ss = EcosSimulationStructure()
        ss.add_model("integ", str(integ))
        ss.add_model("gain", str(gain))
        ss.make_real_connection("integ::x", "gain::u")
        ss.make_real_connection("gain::y", "integ::u")
        with EcosSimulation(structure=ss, step_size=h) as sim:
            sim.init()
            t0 = time.perf_counter()
            sim.step(steps)
            dt = (time.perf_counter() - t0) / steps
            sim.terminate()
        return dt
    except Exception as exc:  # e.g. libtbb12 missing
        print(f"ecospy not measured: {exc}", file=sys.stderr)
        return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--kernel-factor", type=int, default=10,
                    help="the compiled loop runs this many times more steps (its total is otherwise too short to time)")
    args = ap.parse_args()
    ks = args.steps * args.kernel_factor
    h = 1e-3
    integ2, gain2 = build("2.0")
    integ3, gain3 = build("3.0")
    cases = {
        "cosim Gauss-Seidel, FMI 2": lambda: bench_cosim(integ2, gain2, ks, h),
        "cosim Jacobi, FMI 2": lambda: bench_cosim(integ2, gain2, ks, h, "jacobi"),
        "cosim Gauss-Seidel, FMI 3": lambda: bench_cosim(integ3, gain3, ks, h),
        "cosim Python loop (COSIM_KERNEL=0), FMI 2": lambda: bench_cosim(integ2, gain2, args.steps, h, kernel=False),
        "cosim Python loop (COSIM_KERNEL=0), FMI 3": lambda: bench_cosim(integ3, gain3, args.steps, h, kernel=False),
        "raw ctypes loop, FMI 2 (floor)": lambda: bench_raw_ctypes(integ2, gain2, args.steps, h),
        "fmpy FMU2Slave get/set loop, FMI 2": lambda: bench_fmpy_slave(integ2, gain2, args.steps, h),
        "ecospy (C++), FMI 2": lambda: bench_ecospy(integ2, gain2, args.steps, h),
        "ecospy (C++), FMI 3": lambda: bench_ecospy(integ3, gain3, args.steps, h),
    }
    results = {}
    for name, fn in cases.items():
        samples = [fn() for _ in range(args.repeat)]
        if any(s is None for s in samples):
            results[name] = None
            continue
        results[name] = statistics.median(samples)
    ref = results["cosim Gauss-Seidel, FMI 2"]
    print(f"two connected trivial FMUs, {args.steps} steps of {h} s ({ks} for the compiled loop), "
          f"median of {args.repeat}; cosim rows: the stepping phase alone (timed by an observer)")
    print(f"{'master':44} {'µs/step':>9} {'vs cosim':>9}")
    for name, v in results.items():
        if v is None:
            print(f"{name:44} {'n/a':>9}")
        else:
            print(f"{name:44} {v * 1e6:9.2f} {v / ref:9.2f}")


if __name__ == "__main__":
    main()
