"""How much do the asphalt conclusions depend on the road realisation? Every seed, side by side.

The paper's measured road is not published; ours is ISO 8608 class A, and one realisation of a random
road should not decide a claim. The report therefore runs the asphalt scenario with ``ASPHALT_SEEDS``
(same class, speed, coherence and duration; ``definitions.realisations``) and grades its claims on the
mean; this module turns those runs into the per-seed table. The road amplitude itself does not matter
as long as no bump stop is reached (the system is then linear and every RCI scales with it), so only
the realisation is varied.

    python -m scenarios.sensitivity --seeds 8 --out results/asphalt_seeds   # or: cosim report --asphalt-seeds 8
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Mapping

import numpy as np
import pandas as pd

from .claims import reduction
from .definitions import ASPHALT_SEED, MIN_REALISATIONS, base_scenario, seed_of

__all__ = ["COLUMNS", "seed_table", "seed_table_markdown", "main"]

COLUMNS = {"air_vs_steel": ("steel", "air"), "active_vs_air": ("air", "active_ds4000"),
           "ds4000_vs_ds0": ("active_ds0", "active_ds4000")}
CONFIGS = ("steel", "air", "active_ds0", "active_ds4000")


def seed_table(metrics: Mapping[tuple[str, str], Mapping[str, float]],
               scenario: str = "asphalt_85kmh") -> pd.DataFrame | None:
    """One row per road realisation with all four configurations: their RCI and the three reductions."""
    rows = []
    names = [scenario] + sorted({s for s, _ in metrics if s != scenario and base_scenario(s) == scenario})
    for s in names:
        if not all("rci" in metrics.get((s, c), {}) for c in CONFIGS):
            continue
        row: dict[str, float] = {"seed": float(seed_of(s) or 0), **{c: metrics[(s, c)]["rci"] for c in CONFIGS}}
        for col, (before, after) in COLUMNS.items():
            row[col] = reduction(row[before], row[after])
        rows.append(row)
    return pd.DataFrame(rows) if rows else None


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
        stats.append(f"{np.mean(v):.1f} % (range {np.min(v):.1f} to {np.max(v):.1f} %, s.d. {np.std(v, ddof=1):.1f})"
                     if v.size > 1 else f"{v[0]:.1f} %")
    lines.append(f"| **mean** | | | | | {stats[0]} | {stats[1]} | {stats[2]} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    from .report import run_report

    parser = argparse.ArgumentParser(prog="python -m scenarios.sensitivity",
                                     description="Run the asphalt scenario with several road seeds and tabulate them.")
    parser.add_argument("--seeds", type=int, default=MIN_REALISATIONS,
                        help=f"road realisations in all, the main one included (default {MIN_REALISATIONS})")
    parser.add_argument("--out", type=Path, default=Path("results") / "asphalt_seeds",
                        help="report folder: runs, system files and road CSVs are kept there")
    parser.add_argument("--cab", default="rigid", help="cab model (definitions.CAB_MODELS)")
    args = parser.parse_args(argv)
    report = run_report(args.out, ["asphalt_85kmh"], asphalt_seeds=args.seeds, cab_model=args.cab, quiet=False,
                        command=f"python -m scenarios.sensitivity --seeds {args.seeds} --out {args.out}")
    table = seed_table(report.metrics)
    if table is None:
        print("no complete realisation", file=sys.stderr)
        return 1
    print("\n".join(seed_table_markdown(table)))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
