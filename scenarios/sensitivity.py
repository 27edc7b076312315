"""How much do the asphalt conclusions depend on the one road realisation? Rerun it with other seeds.

The paper's measured road is not published; ours is one ISO 8608 class A realisation (seed 8608). The
RCI ratios between configurations (claims 4, 5, 5b) should not hinge on that choice. This reruns the
asphalt scenario for other seeds (same class, speed, coherence and duration) and reports the spread
of the reductions. The road amplitude itself does not matter as long as no bump stop is reached
(then the system is linear and every RCI scales with it), so only the realisation is varied.

    python -m scenarios.sensitivity --seeds 5          # or: cosim report --asphalt-seeds 5
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from . import road
from .claims import reduction
from .definitions import ASPHALT_DURATION, ASPHALT_SEED, ASPHALT_SPEED, CONFIGURATIONS, SCENARIOS, STEP, \
    ScenarioInputs
from .evaluation import evaluate
from .systems import system_path, system_toml, write_inputs

__all__ = ["asphalt_seed_study", "seed_table_markdown", "main"]

COLUMNS = {"air_vs_steel": ("steel", "air"), "active_vs_air": ("air", "active_ds4000"),
           "ds4000_vs_ds0": ("active_ds0", "active_ds4000")}


def _scenario_for(seed: int):
    def make() -> ScenarioInputs:
        wheels = road.iso8608_wheel_heights(ASPHALT_SPEED, duration=ASPHALT_DURATION, dt=STEP, road_class="A",
                                            seed=seed)
        return ScenarioInputs(time=wheels.time, plant=dict(zip(road.WHEEL_COLUMNS, wheels.as_array().T)))

    return replace(SCENARIOS["asphalt_85kmh"], make_inputs=make)


def asphalt_seed_study(seeds: list[int], out: Path | None = None, quiet: bool = False) -> pd.DataFrame:
    """One row per seed: RCI of every configuration and the three reductions (percent, + = better)."""
    from .report import REPORT_OUTPUTS, run_case

    rows = []
    with tempfile.TemporaryDirectory(prefix="cosim-seeds-") as tmp:
        for i, seed in enumerate(seeds, start=1):
            scenario = _scenario_for(seed)
            sys_dir = Path(tmp) / f"seed{seed}"
            inputs = scenario.inputs()
            write_inputs(scenario, sys_dir, inputs)
            row: dict[str, float] = {"seed": seed}
            for name in scenario.configurations:
                config = CONFIGURATIONS[name]
                system_path(scenario.name, name, sys_dir).write_text(system_toml(scenario, config, inputs))
                if not quiet:
                    print(f"[seed {i}/{len(seeds)}: {seed}] asphalt_85kmh / {name}", file=sys.stderr, flush=True)
                result = run_case(scenario, config, Path(out or tmp) / f"seed{seed}", systems_dir=sys_dir,
                                  outputs=REPORT_OUTPUTS)
                row[name] = evaluate(scenario, config, result.df)["rci"]
            for col, (before, after) in COLUMNS.items():
                row[col] = reduction(row[before], row[after])
            rows.append(row)
    return pd.DataFrame(rows)


def seed_table_markdown(table: pd.DataFrame) -> list[str]:
    lines = ["| seed | RCI steel | RCI air | RCI active d_s = 0 | RCI active d_s = 4000 | air vs steel | "
             "active vs air | d_s = 4000 vs 0 |", "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for _, r in table.iterrows():
        mark = " (main run)" if int(r["seed"]) == ASPHALT_SEED else ""
        lines.append(f"| {int(r['seed'])}{mark} | {r['steel']:.4f} | {r['air']:.4f} | {r['active_ds0']:.4f} | "
                     f"{r['active_ds4000']:.4f} | {r['air_vs_steel']:.1f} % | {r['active_vs_air']:.1f} % | "
                     f"{r['ds4000_vs_ds0']:.1f} % |")
    stats = []
    for col in COLUMNS:
        v = table[col].to_numpy(dtype=float)
        stats.append(f"{np.mean(v):.1f} % (range {np.min(v):.1f} to {np.max(v):.1f} %)")
    lines.append(f"| **mean** | | | | | {stats[0]} | {stats[1]} | {stats[2]} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scenarios.sensitivity",
                                     description="Rerun the asphalt scenario with other road seeds.")
    parser.add_argument("--seeds", type=int, default=5, help="number of seeds besides the main one (default 5)")
    parser.add_argument("--out", type=Path, help="keep the runs here (default: a temporary directory)")
    args = parser.parse_args(argv)
    seeds = [ASPHALT_SEED] + [ASPHALT_SEED + k for k in range(1, args.seeds + 1)]
    table = asphalt_seed_study(seeds, args.out)
    print("\n".join(seed_table_markdown(table)))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
