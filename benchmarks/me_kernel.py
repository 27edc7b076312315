"""Model Exchange at compiled speed: cosim's rk4 path in C against the Python loop and a plain C loop.

    python benchmarks/me_kernel.py [--steps 20000] [--repeat 5] [--bump-stop 12] [--skip-bump]

(a) The CasADi truck (examples/thirdparty, FMI 3 Model Exchange, rk4 at 0.1 ms) with our controller
    over the 20 km/h bump, in the Python loop (COSIM_KERNEL=0) and in the compiled loop, beside our
    co-simulation plant in the same scenario (scenarios/systems/bump_20kmh_active_ds4000.toml):
    wall time of ``run()`` (recording the scenario's columns to CSV) and of the stepping alone.
(b) The issue's criterion: the mass chain (benchmarks/models/me_chain, FMI 2, 20 states) under rk4,
    10 substeps per 1 ms step, in cosim's compiled loop against a plain C RK4 loop on the same FMU
    binary (benchmarks/me_rk4_loop.c, compiled here: derivative evaluations and the RK4 update,
    nothing else), and cosim's Python loop for scale. Ratio compiled / plain C: the target is <= 2.

The stepping phase is timed by an observer (progress right before the first and after the last
step), as in benchmarks/master_overhead.py. Runs alternate and each figure is the best of --repeat
(the machine is shared: the minimum is the least disturbed); compare ratios within one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cosim  # noqa: E402
from cosim.fmubuild import ensure_fmu  # noqa: E402
from cosim.fmubuild.build import fmi_header_dir, platform_dir  # noqa: E402
from cosim.native import compiler  # noqa: E402

sys.path.insert(0, str(ROOT / "benchmarks"))
from master_overhead import StepTimer  # noqa: E402  (one stepping-phase timer for both benchmarks)

CHAIN = ROOT / "benchmarks" / "models" / "me_chain"
DRIVER = ROOT / "benchmarks" / "me_rk4_loop.c"
BUMP_CASADI = ROOT / "examples" / "thirdparty" / "bump_20kmh_casadi.toml"
BUMP_OURS = ROOT / "scenarios" / "systems" / "bump_20kmh_active_ds4000.toml"
H = 1e-3
SUBSTEPS = 10


def run_timed(system: cosim.System, loop: str, out: Path, **kw) -> tuple[float, float]:
    """(wall time of run(), stepping time) under ``loop`` ("compiled" | "python")."""
    os.environ["COSIM_KERNEL"] = "1" if loop == "compiled" else "0"
    try:
        timer = StepTimer()
        t0 = time.perf_counter()
        res = system.run(out=out, observers=[timer], **kw)
        wall = time.perf_counter() - t0
    finally:
        os.environ.pop("COSIM_KERNEL", None)
    assert res.complete and res.meta["stepping"] == loop, res.meta.get("stepping")
    return wall, timer.seconds


# ---- (a) the CasADi truck ----------------------------------------------------------------------------

def bump(tmp: Path, stop: float, repeat: int) -> None:
    subprocess.run([sys.executable, str(ROOT / "examples" / "thirdparty" / "build.py"), str(tmp)], check=True,
                   stdout=subprocess.DEVNULL)
    casadi = cosim.load_system(BUMP_CASADI)
    casadi.spec = casadi.spec.with_component("plant", fmu=str(tmp / "CabPlantCasadi.fmu"))
    ours = cosim.load_system(BUMP_OURS)
    cases = {"our CS plant (C, own RK4), compiled loop": (ours, "compiled"),
             "CasADi ME plant, compiled loop": (casadi, "compiled"),
             "CasADi ME plant, Python loop": (casadi, "python")}
    n_steps = int(round(stop / H))
    floor_cmd = plain_c(tmp, tmp / "CabPlantCasadi.fmu", n_steps)
    walls: dict[str, list[float]] = {k: [] for k in cases}
    steps: dict[str, list[float]] = {k: [] for k in cases}
    c_loop = []
    for r in range(repeat):
        for name, (system, loop) in cases.items():
            walls[name].append(run_timed(system, loop, tmp / f"bump{r}", stop_time=stop)[0])
            floor = cosim.System(system.spec.with_outputs(variables=["plant.stroke_fl"], interval=stop))
            steps[name].append(run_timed(floor, loop, tmp / f"floor{r}", stop_time=stop)[1])
        c_loop.append(plain_c_seconds(floor_cmd) * n_steps)
    ref_wall, ref_step = min(walls[next(iter(cases))]), min(steps[next(iter(cases))])
    print(f"(a) bump 20 km/h, {stop:g} s at 1 ms with our controller, best of {repeat}: run() recording the "
          "scenario's columns to CSV; stepping alone (one column, one row)")
    print(f"{'plant, stepping loop':52} {'run() s':>8} {'vs ours':>8} {'stepping s':>11} {'vs ours':>8}")
    for name in cases:
        wall, step = min(walls[name]), min(steps[name])
        print(f"{name:52} {wall:8.2f} {wall / ref_wall:8.2f} {step:11.3f} {step / ref_step:8.2f}")
    print(f"{'CasADi FMU alone: plain C RK4 loop (no controller)':52} {'':8} {'':8} {min(c_loop):11.3f} "
          f"{min(c_loop) / ref_step:8.2f}")


# ---- (b) 20 states, 10 substeps: compiled loop vs a plain C RK4 loop ---------------------------------

def plain_c(tmp: Path, fmu: Path, steps: int) -> list[str]:
    """The command that runs benchmarks/me_rk4_loop.c (compiled here) on the FMU's binary."""
    from fmpy import read_model_description
    exe = tmp / "me_rk4_loop"
    if not exe.exists():
        subprocess.run([compiler(), "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{fmi_header_dir()}",
                        "-o", str(exe), str(DRIVER), "-ldl", "-lm"], check=True)
    md = read_model_description(str(fmu))
    major = int(md.fmiVersion[0])
    with zipfile.ZipFile(fmu) as z:
        z.extractall(tmp / fmu.stem)
    so = tmp / fmu.stem / "binaries" / platform_dir(major) / f"{md.modelExchange.modelIdentifier}.so"
    return [str(exe), str(major), str(so), md.guid, str(md.numberOfContinuousStates), str(steps), str(H),
            str(SUBSTEPS), "1"]


def plain_c_seconds(cmd: list[str]) -> float:
    """Seconds per communication step of one run of the plain C loop."""
    return float(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.split()[0]) * 1e-6


def chain_system(tmp: Path, fmu: Path, steps: int) -> cosim.System:
    path = tmp / f"chain{steps}.toml"
    path.write_text(f"""[experiment]
stop = {steps * H!r}
step = {H!r}

[components.m]
fmu = "{fmu}"
solver = "rk4"
solver_step = {H / SUBSTEPS!r}

[outputs]
variables = ["m.x10"]
interval = {steps * H!r}
""")
    return cosim.load_system(path)


def criterion(tmp: Path, steps: int, repeat: int) -> None:
    fmu = ensure_fmu(CHAIN, "2.0")
    cmd = plain_c(tmp, fmu, steps)
    compiled_sys, python_sys = chain_system(tmp, fmu, steps), chain_system(tmp, fmu, max(100, steps // 20))
    c_loop, compiled, python = [], [], []
    for r in range(repeat):
        c_loop.append(plain_c_seconds(cmd))
        compiled.append(run_timed(compiled_sys, "compiled", tmp / f"c{r}")[1] / steps)
        if r < 2:
            python.append(run_timed(python_sys, "python", tmp / f"p{r}")[1] / max(100, steps // 20))
    floor = min(c_loop)
    n_evals = 4 * SUBSTEPS
    print(f"(b) mass chain, 20 states, rk4 with {SUBSTEPS} substeps per {H:g} s step ({n_evals} derivative "
          f"evaluations per step), FMI 2, {steps} steps, best of {repeat} (median in brackets)")
    print(f"{'loop':44} {'µs/step':>9} {'µs/eval':>8} {'vs plain C':>11}")
    for name, v in (("plain C RK4 loop (benchmarks/me_rk4_loop.c)", c_loop), ("cosim compiled loop", compiled),
                    ("cosim Python loop (COSIM_KERNEL=0)", python)):
        print(f"{name:44} {min(v) * 1e6:9.2f} {min(v) * 1e6 / n_evals:8.3f} {min(v) / floor:11.2f}"
              f"   ({statistics.median(v) * 1e6:.2f})")
    ratio = min(compiled) / floor
    print(f"criterion: compiled ME path / plain C RK4 = {ratio:.2f} (target <= 2): {'met' if ratio <= 2 else 'NOT met'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000, help="(b): communication steps per run")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--bump-stop", type=float, default=12.0, help="(a): simulated seconds")
    ap.add_argument("--skip-bump", action="store_true", help="only (b) (no casadi needed)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if not args.skip_bump:
            bump(tmp, args.bump_stop, max(1, min(args.repeat, 3)))
            print()
        criterion(tmp, args.steps, args.repeat)


if __name__ == "__main__":
    main()
