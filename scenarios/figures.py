"""Figures in the spirit of the paper's Figs. 2-8 (PNG, matplotlib Agg backend).

Every function takes the runs as ``{(scenario, configuration): DataFrame}`` (time index, ``plant.*``
columns), draws what is available and returns the paths written; a figure whose runs are missing is
skipped. Line styles follow the paper: passive air dashed, active d_s = 4000 solid, chassis dotted.
``FIGURES`` lists the report's figures as data (drawing function, the runs it reads, its files), so
``all_figures`` can draw them here or as tasks of a ``cosim.sweep.engine.Engine``, each sent only its runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from .definitions import CONFIGURATIONS, SCENARIOS  # noqa: E402
from .evaluation import P, roll_accel_psd  # noqa: E402

__all__ = ["all_figures", "FIGURES", "Figure", "render", "fig_io", "fig_bump", "fig_asphalt_overview",
           "fig_roll_psd", "fig_braking"]

Runs = Mapping[tuple[str, str], pd.DataFrame]
Metrics = Mapping[tuple[str, str], Mapping[str, float]]
DPI = 110


def _t(df: pd.DataFrame) -> np.ndarray:
    return np.asarray(df.index, dtype=float)


def _style(config: str) -> dict:
    c = CONFIGURATIONS[config]
    return {"linestyle": c.line_style, "color": c.color, "label": c.label, "linewidth": 1.2}


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _has(df: pd.DataFrame, *names: str) -> bool:
    return all(P + n in df.columns for n in names)


def fig_io(runs: Runs, out: Path) -> list[Path]:
    """Fig. 2: cabin heave, roll and pitch accelerations for the small (a) and large (b) steps."""
    cols = [s for s in ("io_small", "io_large") if (s, "active_ds4000") in runs]
    if not cols:
        return []
    fig, axes = plt.subplots(3, len(cols), figsize=(5.5 * len(cols), 7), sharex=True, squeeze=False)
    rows = [("cabin_accel_z", "heave acc. [m/s$^2$]"), ("cabin_roll_accel", "roll acc. [rad/s$^2$]"),
            ("cabin_pitch_accel", "pitch acc. [rad/s$^2$]")]
    for j, s in enumerate(cols):
        df = runs[(s, "active_ds4000")]
        t = _t(df)
        sel = t >= 8.0
        for i, (name, label) in enumerate(rows):
            ax = axes[i][j]
            if P + name in df.columns:
                ax.plot(t[sel], df[P + name].to_numpy()[sel], "k-", lw=1.0)
            for ts in (10.0, 15.0, 20.0):
                ax.axvline(ts, color="0.8", lw=0.8, zorder=0)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0][j].set_title(f"({'ab'[j]}) {SCENARIOS[s].title}", fontsize=9)
        axes[-1][j].set_xlabel("time [s]")
    fig.suptitle("I/O test at standstill (d_s = 4000): steps in u^C_z, u^C_phi, u^C_theta at 10, 15, 20 s",
                 fontsize=10)
    return [_save(fig, out / "fig2_io_test.png")]


def fig_bump(runs: Runs, out: Path, scenario: str = "bump_20kmh") -> list[Path]:
    """Figs. 3-4: cabin heave and pitch response on the bump, plus strokes and bump-stop forces."""
    configs = [c for c in ("air", "active_ds4000", "steel", "active_ds0") if (scenario, c) in runs]
    if not configs:
        return []
    s = SCENARIOS[scenario]
    t_lo, t_hi = s.window[0], min(s.window[1], s.window[0] + 5.0)
    paths = []
    panels = {
        "heave": [("cabin_accel_z", "cabin heave acc. [m/s$^2$]", 1.0),
                  ("cabin_heave", "cabin heave [mm]", 1000.0)],
        "pitch": [("cabin_pitch_accel", "cabin pitch acc. [rad/s$^2$]", 1.0),
                  ("cabin_pitch", "cabin pitch [deg]", 180.0 / math.pi)],
        "stops": [("stroke_fl", "stroke front left [mm]", 1000.0),
                  ("bumpstop_force_fl", "bump-stop force fl [kN]", 1e-3),
                  ("stroke_rl", "stroke rear left [mm]", 1000.0)],
    }
    numbers = {"heave": "fig3", "pitch": "fig4", "stops": "fig3b"}
    for key, rows in panels.items():
        fig, axes = plt.subplots(len(rows), 1, figsize=(7, 2.4 * len(rows)), sharex=True, squeeze=False)
        for i, (name, label, scale) in enumerate(rows):
            ax = axes[i][0]
            for c in configs:
                df = runs[(scenario, c)]
                if P + name not in df.columns:
                    continue
                t = _t(df)
                sel = (t >= t_lo) & (t <= t_hi)
                style = _style(c)
                if c in ("steel", "active_ds0"):
                    style.update(linewidth=0.8, alpha=0.7)
                ax.plot(t[sel], scale * df[P + name].to_numpy()[sel], **style)
            for te in s.events.values():
                ax.axvline(te, color="0.85", lw=0.8, zorder=0)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0][0].legend(fontsize=7, loc="upper right")
        axes[0][0].set_title(f"{s.title}: {key}", fontsize=10)
        axes[-1][0].set_xlabel("time [s]")
        paths.append(_save(fig, out / f"{numbers[key]}_{scenario}_{key}.png"))
    return paths


def fig_asphalt_overview(metrics: Metrics, out: Path,
                         scenario: str = "asphalt_85kmh") -> list[Path]:
    """Fig. 5: RCI per configuration on asphalt, relative to the passive air cab."""
    configs = [c for c in ("steel", "air", "active_ds0", "active_ds4000") if (scenario, c) in metrics
               and "rci" in metrics[(scenario, c)]]
    if not configs:
        return []
    rci = [metrics[(scenario, c)]["rci"] for c in configs]
    air = metrics.get((scenario, "air"), {}).get("rci")
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    bars = ax.bar([CONFIGURATIONS[c].label.replace(", ", "\n") for c in configs], rci,
                  color=[CONFIGURATIONS[c].color for c in configs])
    for b, v in zip(bars, rci, strict=True):
        text = f"{v:.3f}" + (f"\n{100 * v / air:.0f} % of air" if air else "")
        ax.annotate(text, (b.get_x() + b.get_width() / 2, v), ha="center", va="bottom", fontsize=8)
    ax.set_ylabel("RCI [m/s$^2$]")
    ax.set_ylim(0, 1.25 * max(rci))
    ax.set_title(f"{SCENARIOS[scenario].title}: ride comfort index", fontsize=10)
    ax.tick_params(axis="x", labelsize=8)
    ax.grid(axis="y", alpha=0.3)
    return [_save(fig, out / f"fig5_{scenario}_rci.png")]


def fig_roll_psd(runs: Runs, out: Path, scenario: str = "asphalt_85kmh") -> list[Path]:
    """Fig. 6: PSD of the cabin roll acceleration (air dash-dotted, d_s = 0 dashed, d_s = 4000 solid)."""
    paper_style = {"air": "-.", "active_ds0": "--", "active_ds4000": "-", "steel": ":"}
    configs = [c for c in ("air", "active_ds0", "active_ds4000", "steel") if (scenario, c) in runs]
    if not configs:
        return []
    fig, ax = plt.subplots(figsize=(7, 4))
    for c in configs:
        psd = roll_accel_psd(runs[(scenario, c)], SCENARIOS[scenario].window)
        if psd is None:
            continue
        f, p = psd
        sel = (f >= 0.25) & (f <= 50.0)
        style = _style(c)
        style["linestyle"] = paper_style[c]
        ax.loglog(f[sel], p[sel], **style)
    for fr in (9.0, 20.0):
        ax.axvline(fr, color="0.8", lw=0.8, zorder=0)
    ax.axvspan(0.5, 3.0, color="0.93", zorder=0)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("roll acc. PSD [(rad/s$^2$)$^2$/Hz]")
    ax.set_title(f"{SCENARIOS[scenario].title}: cabin roll acceleration", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return [_save(fig, out / f"fig6_{scenario}_roll_psd.png")]


def _attitude(runs: Runs, out: Path, scenario: str, angle: str, number: str) -> list[Path]:
    configs = [c for c in ("air", "active_ds4000", "steel", "active_ds0") if (scenario, c) in runs]
    if not configs:
        return []
    s = SCENARIOS[scenario]
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.2), sharex=True)
    chassis_drawn = False
    for c in configs:
        df = runs[(scenario, c)]
        if not _has(df, f"cabin_{angle}", f"chassis_{angle}"):
            continue
        t = _t(df)
        style = _style(c)
        if c in ("steel", "active_ds0"):
            style.update(linewidth=0.8, alpha=0.6)
        style["label"] = "cabin - " + style["label"]
        axes[0].plot(t, np.degrees(df[P + f"cabin_{angle}"].to_numpy()), **style)
        if not chassis_drawn:
            axes[0].plot(t, np.degrees(df[P + f"chassis_{angle}"].to_numpy()), color="k", linestyle=":",
                         label=f"chassis ({CONFIGURATIONS[c].name} run)", lw=1.2)
            chassis_drawn = True
        rel_style = dict(style)
        rel_style.pop("label")
        axes[1].plot(t, np.degrees(df[P + f"cabin_{angle}"].to_numpy() - df[P + f"chassis_{angle}"].to_numpy()),
                     **rel_style)
        if _has(df, "bumpstop_force_fl") and c == "air":
            f = sum(np.abs(df[P + f"bumpstop_force_{k}"].to_numpy()) for k in ("fl", "fr", "rl", "rr")
                    if P + f"bumpstop_force_{k}" in df.columns)
            hit = np.asarray(f > 1.0)
            if np.any(hit):
                axes[1].plot(t[hit], np.zeros(hit.sum()), "|", color="tab:blue", ms=8, label="air: bump stop")
                axes[1].legend(fontsize=7)
    for te in s.events.values():
        for ax in axes:
            ax.axvline(te, color="0.85", lw=0.8, zorder=0)
    sign = "+ nose down" if angle == "pitch" else "+ left up"
    axes[0].set_ylabel(f"absolute {angle} [deg] ({sign})")
    axes[1].set_ylabel(f"cabin - chassis {angle} [deg]")
    axes[1].set_xlabel("time [s]")
    axes[0].legend(fontsize=7)
    axes[0].set_title(f"{s.title}: {angle}", fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.3)
    return [_save(fig, out / f"{number}_{scenario}_{angle}.png")]


def fig_braking(runs: Runs, out: Path, scenario: str = "braking_85kmh") -> list[Path]:
    """Fig. 7: absolute pitch of the cabin (air dashed, active solid) and of the chassis (dotted)."""
    return _attitude(runs, out, scenario, "pitch", "fig7")


Key = tuple[str, str]
#: the configurations a figure of one scenario compares, in the order it draws them
_ALL = ("air", "active_ds4000", "steel", "active_ds0")


@dataclass(frozen=True)
class Figure:
    """One figure of the report as data, so it can be drawn here or on another process with only its inputs.

    ``draw(data, out, **kwargs)`` gets the runs (or, with ``uses_metrics``, the metrics) of ``cases`` that
    exist, nothing else; ``files`` are the PNG names it writes when its data is there.
    """

    draw: Callable[..., list[Path]]
    cases: tuple[Key, ...]
    files: tuple[str, ...]
    kwargs: tuple[tuple[str, str], ...] = ()
    uses_metrics: bool = False

    def inputs(self, runs: Runs, metrics: Metrics) -> dict:
        """The part of ``runs`` (or ``metrics``) this figure reads: the only data sent with it."""
        source: Mapping = metrics if self.uses_metrics else runs
        return {k: source[k] for k in self.cases if k in source}

    def render(self, data: Mapping, out: Path) -> list[Path]:
        """Draw it from ``data`` (what ``inputs`` gave) into ``out``; the paths written."""
        return self.draw(data, Path(out), **dict(self.kwargs))


def _cases(scenario: str, configs: tuple[str, ...] = _ALL) -> tuple[Key, ...]:
    return tuple((scenario, c) for c in configs)


def _bump(s: str) -> Figure:
    return Figure(fig_bump, _cases(s), (f"fig3_{s}_heave.png", f"fig4_{s}_pitch.png", f"fig3b_{s}_stops.png"),
                  (("scenario", s),))


def _roll(s: str, number: str) -> Figure:
    return Figure(_attitude, _cases(s), (f"{number}_{s}_roll.png",),
                  (("scenario", s), ("angle", "roll"), ("number", number)))


#: Every figure of the report, in the order report.md lists them.
FIGURES: tuple[Figure, ...] = (
    Figure(fig_io, _cases("io_small", ("active_ds4000",)) + _cases("io_large", ("active_ds4000",)),
           ("fig2_io_test.png",)),
    _bump("bump_20kmh"),
    _bump("bump_30kmh"),
    Figure(fig_asphalt_overview, _cases("asphalt_85kmh"), ("fig5_asphalt_85kmh_rci.png",), uses_metrics=True),
    Figure(fig_roll_psd, _cases("asphalt_85kmh"), ("fig6_asphalt_85kmh_roll_psd.png",)),
    Figure(fig_braking, _cases("braking_85kmh"), ("fig7_braking_85kmh_pitch.png",)),
    _roll("dlc_sine_85kmh", "fig8"),
    _roll("dlc_iso3888_32kmh", "fig8b"),
)


def render(figure: Figure, data: Mapping, out: Path) -> list[Path]:
    """One row of ``FIGURES`` (a module-level function, so an engine task names it by reference)."""
    return figure.render(data, out)


def all_figures(runs: Runs, metrics: Metrics, out: Path, engine: Any = None) -> list[Path]:
    """Every figure the runs allow, into ``out``: here, or with ``engine`` (a ``cosim.sweep.engine.Engine``)
    one task per figure, each sent only the runs it draws. A figure whose runs are missing is skipped; one
    that fails to draw raises, as it would here (after the others are drawn)."""
    out = Path(out)
    if engine is None:
        return [p for f in FIGURES for p in f.render(f.inputs(runs, metrics), out)]
    calls = [(f, f.inputs(runs, metrics), out) for f in FIGURES]
    # frames straight to a worker; this process draws figures too
    drawn: dict[int, Any] = dict(engine.map(render, calls, scatter=True, local=True))
    for i in range(len(FIGURES)):
        if isinstance(drawn[i], BaseException):
            raise drawn[i]
    return [p for i in range(len(FIGURES)) for p in drawn[i]]
