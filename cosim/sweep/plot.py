"""``--plot``: every metric against every varied number, one scatter panel each, in one PNG."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

#: at most this many metrics are drawn (the first ones of the table; the table has them all)
MAX_METRICS = 6


def plot_table(df: pd.DataFrame, names: list[str], path: Path, metrics: list[str] | None = None) -> Path:
    """A grid of scatter plots: rows = metrics, columns = varied quantities (numeric ones); failed runs marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .driver import FIRST, LAST, STATUS

    ok = df[df["status"] == "ok"]
    xs = [n for n in names if pd.api.types.is_numeric_dtype(df[n])] or names[:1]
    skip = set(FIRST + names + STATUS + LAST)
    ys = metrics or [c for c in df.columns if c not in skip and pd.api.types.is_numeric_dtype(df[c])
                     and ok[c].notna().any() and ok[c].nunique() > 1][:MAX_METRICS]
    ys = ys or [c for c in df.columns if c not in skip][:1]
    fig, axes = plt.subplots(max(len(ys), 1), max(len(xs), 1), figsize=(3.2 * max(len(xs), 1),
                             2.4 * max(len(ys), 1)), squeeze=False, constrained_layout=True)
    failed = df[df["status"] != "ok"]
    for r, y in enumerate(ys):
        for c, x in enumerate(xs):
            ax = axes[r][c]
            ax.scatter(ok[x], ok[y], s=12, color="tab:blue")
            if not failed.empty and x in failed:
                for xv in failed[x]:
                    ax.axvline(xv, color="tab:red", alpha=0.3, lw=0.8)
            if r == len(ys) - 1:
                ax.set_xlabel(x)
            if c == 0:
                ax.set_ylabel(y)
            ax.grid(alpha=0.3)
    fig.suptitle(f"{len(ok)} runs" + (f", {len(failed)} failed (red lines)" if len(failed) else ""))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
