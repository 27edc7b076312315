"""What FMU log messages cost per communication step, for each ``logging`` setting.

    python benchmarks/fmu_logging.py [--steps 20000] [--repeat 3] [--fmi 2]

The FMU is tests/fmus/stepper.c (y = u + t) made chatty: it logs one message on each of its three
FMI calls per step (set, doStep, get). "honours categories" is a well-behaved FMU that logs only
what fmi2SetDebugLogging / fmi3SetDebugLogging enabled; "ignores categories" logs every message
whatever it is told. Rows:

* ``logging = false``: loggingOn = false, nothing passes to Python;
* ``logging = true`` (default): only warnings and errors: the FMU's status categories are enabled,
  the rest is dropped in C before Python sees it;
* every message to Python, not shown: what ``logging = true`` did before (each message a Python
  call that ends in a disabled debug log record);
* ``logging = "all"``: every message logged (here to a handler that writes to /dev/null);
* ``--debug``: the same plus a trace line per FMI call.

Each row runs the adapter's own loop (write inputs, step, read outputs) in this process; µs/step.
Not a test: the numbers depend on the machine and its load; compare rows, not absolute values.
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from cosim.components import fmu_component  # noqa: E402
from cosim.fmu import load_fmu_info  # noqa: E402

_spec = importlib.util.spec_from_file_location("c_fmu", ROOT / "tests" / "fmus" / "c_fmu.py")
c_fmu = importlib.util.module_from_spec(_spec)
sys.modules["c_fmu"] = c_fmu
_spec.loader.exec_module(c_fmu)

H = 1e-3


def run(fmu: Path, steps: int, chatty: int, setting, *, everything_to_python: bool = False) -> float:
    info = load_fmu_info(fmu)
    comp = fmu_component("s", info, logging_on=setting)
    comp.instantiate(0.0, steps * H)
    bus = np.zeros(1)
    comp.bind({"real": [info.variables["u"]]}, {"real": [info.variables["y"]]}, {"real": bus})
    comp.set_start_values({"chatty": chatty})
    comp.enter_initialization()
    comp.exit_initialization()
    if everything_to_python:   # "all" for the FMU, but its messages end in a disabled debug record
        comp._logger.setLevel(logging.NOTSET)
    write, step, read = comp.write_inputs, comp.do_step, comp.read_outputs
    t0 = time.perf_counter()
    for n in range(steps):
        write()
        step(n * H, H)
        read()
    dt = (time.perf_counter() - t0) / steps
    comp.terminate()
    return dt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--fmi", type=int, default=2, choices=(2, 3))
    args = ap.parse_args()
    out = logging.getLogger("cosim")
    sink = logging.FileHandler(os.devnull)
    sink.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    out.addHandler(sink)
    out.propagate = False
    with tempfile.TemporaryDirectory() as d:
        fmu = c_fmu.build_stepper(Path(d), args.fmi)
        rows = [("logging = false", False, {}), ("logging = true (default)", True, {}),
                ("every message to Python, not shown (the old default)", "all", {"everything_to_python": True}),
                ('logging = "all"', "all", {}), ("--debug (messages and call trace)", "debug", {})]
        results: dict[str, list[float]] = {}
        for label, setting, extra in rows:
            for chatty in (0, 1, 2):
                samples = []
                for _ in range(args.repeat):
                    if setting == "debug":
                        out.setLevel(logging.DEBUG)
                    try:
                        samples.append(run(fmu, args.steps, chatty, True if setting == "debug" else setting, **extra))
                    finally:
                        out.setLevel(logging.NOTSET)
                results.setdefault(label, []).append(statistics.median(samples) * 1e6)
    print(f"one FMI {args.fmi} CS FMU, {args.steps} steps, median of {args.repeat}; µs per step "
          "(3 FMI calls, one message each when chatty)")
    print(f"{'setting':54} {'quiet FMU':>10} {'honours':>10} {'ignores':>10}")
    print(f"{'':54} {'':>10} {'categories':>10} {'categories':>10}")
    for label, values in results.items():
        print(f"{label:54} " + " ".join(f"{v:10.2f}" for v in values))


if __name__ == "__main__":
    main()
