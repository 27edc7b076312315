"""``cosim tune``: per-mode gains and d_s beyond Table I, searched on the Dask sweep engine (issue 16 point 4).

    cosim tune [--trials 60] [--workers 2 | --scheduler tcp://HOST:PORT] [--out results/tune] [--seed 0]

A candidate is the nine eq. 18 gains (skyhook d, stiffness c, integral I for heave, roll and pitch) and the
corner damper d_s of the active cab. It is judged on three runs of the ``active_ds4000`` configuration
with the controller set to its gains and the plant's damper to its d_s: the 20 km/h bump, the class-A
asphalt and the small I/O step test (controller/objectives.py: the figures, the paper's constraints, the
objectives). The runs go through :class:`cosim.sweep.Session` (the ``cabin`` scenario generator, the
``cabin`` and ``commands`` metrics), so the cluster and the FMUs on its workers stay warm between batches.

Optimiser: optuna's TPE sampler (multivariate, constant liar for batches of parallel trials) on the
worse of the bump and asphalt RCI relative to Table I's (:func:`objectives.rci_ratio`), or with
``--objectives rci+power`` also on the peak actuator power (a Pareto front), with the constraints as
optuna constraint values (``Trial.set_constraint``, met when <= 0). Table I is the first trial. Resumable: the optuna study lives in ``OUT/optuna.journal`` and every finished run in
``OUT/runs.jsonl`` (keyed by the sweep engine's run keys), so the same command again continues where an
interrupted one stopped and re-uses every run already done.

Output in ``OUT``: ``tuned.toml`` (a parameter set as ``cosim design -o`` writes it, plus a ``[plant]``
table with the tuned damper), ``trials.csv`` (every candidate: gains, figures, constraints, peak and mean
power), ``report.md`` (tuned against Table I on every paper scenario, side by side) and ``pareto.png``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, cast

import pandas as pd

from .design import GAIN_FIELDS, CabinParameters, fmu_parameters
from .objectives import (ASPHALT, BUMP, CONFIG, IO, constraint_values, figures, power_peak, rci_ratio)

GAINS = tuple(g for mode in GAIN_FIELDS.values() for g in mode)
TUNING_SCENARIOS = (BUMP, ASPHALT, IO)
#: the plant parameter of the corner damper the active configurations set (scenarios/definitions.py)
DAMPER = "plant.active_damper_rate"
#: the I/O test needs only the heave (t = 10 s) and roll (15 s) steps and their levelling windows
TUNING_STOP = {IO: 20.0}
STUDY_NAME = "cosim-tune"
GOAL = 0.85    # issue 16: at least 15 % lower RCI than Table I on the bump and on the asphalt
#: what optuna can minimise: the worse RCI ratio against Table I, the peak actuator power [W]
OBJECTIVES = {"rci": "rci_ratio", "power": "power_peak"}


@dataclass(frozen=True)
class Settings:
    """What a tuning searches and how: stored with the optuna study so that a resumed run matches."""

    trials: int = 60
    factor: float = 4.0                        # gains within [Table I / factor, Table I x factor], log scale
    d_s: tuple[float, float] = (0.0, 8000.0)   # N s/m, linear
    seed: int = 0
    stop_times: Mapping[str, float] = field(default_factory=lambda: dict(TUNING_STOP))
    report_stop: float | None = None           # cut the report's runs (quick look)
    objectives: tuple[str, ...] = ("rci",)     # what optuna minimises (OBJECTIVES); ("rci", "power"): a front

    def space(self) -> dict[str, tuple[float, float, bool]]:
        base = table_i()
        out = {g: (base[g] / self.factor, base[g] * self.factor, True) for g in GAINS}
        out["d_s"] = (float(self.d_s[0]), float(self.d_s[1]), False)
        return out

    def key(self) -> dict[str, Any]:
        """The settings a resumed run must share (the budget and the report may change)."""
        return {"factor": self.factor, "d_s": list(self.d_s), "stop_times": dict(sorted(self.stop_times.items())),
                "objectives": list(self.objectives)}


def table_i() -> dict[str, float]:
    """Table I's gains and the recommended configuration's damper, as a candidate."""
    from scenarios.definitions import CONFIGURATIONS, PLANT_ACTIVE_DAMPING_PARAMETER

    p = CabinParameters()
    return {**{g: float(getattr(p, g)) for g in GAINS},
            "d_s": float(cast(float, CONFIGURATIONS[CONFIG].plant_parameters[PLANT_ACTIVE_DAMPING_PARAMETER]))}


def points(candidate: Mapping[str, float], scenarios: Iterable[str], stop_times: Mapping[str, float],
           cut: float | None = None) -> list[dict[str, Any]]:
    """The sweep points (one run per scenario) of one candidate."""
    from scenarios.definitions import get_scenario

    base: dict[str, Any] = {f"controller.{g}": float(candidate[g]) for g in GAINS}
    base.update({"controller.d_s": float(candidate["d_s"]), DAMPER: float(candidate["d_s"])})
    out = []
    for s in scenarios:
        stop = float(stop_times.get(s, get_scenario(s).duration))
        out.append({**base, "scenario.scenario": s, "experiment.stop": min(stop, cut) if cut else stop})
    return out


class Evaluator:
    """Runs candidates' points on a sweep session; every finished run is kept in a journal and re-used."""

    def __init__(self, engine: Any, journal: Path) -> None:
        from cosim.sweep.driver import Session, read_journal
        from cosim.sweep.study import study_from_data

        first = points(table_i(), [BUMP], {BUMP: 0.5})[0]
        study = study_from_data({"study": {"name": "tune", "metrics": ["cabin", "commands"]},
                                 "scenario": {"generator": "cabin", "inputs": {"configuration": CONFIG}},
                                 "design": {"type": "list", "points": [first]}})
        self.session = Session(None, study, engine=engine, quiet=True)
        self.journal = journal
        self.done = read_journal(journal)
        self.runs = 0          # runs done by this process (not from the journal)

    def rows(self, pts: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """One row per point, in order (the sweep engine's rows: status, error, metrics)."""
        keys = self.session.keys(pts)
        todo: list[tuple[int, Mapping[str, Any]]] = [(i, p) for i, (p, k) in enumerate(zip(pts, keys, strict=True))
                                                     if k not in self.done]
        if todo:
            self.journal.parent.mkdir(parents=True, exist_ok=True)
            with open(self.journal, "a", encoding="utf-8") as fh:
                for row in self.session.run(todo):
                    fh.write(json.dumps(row, default=repr) + "\n")
                    fh.flush()
                    self.done[row["key"]] = row
                    self.runs += 1
        return [self.done[k] for k in keys]

    def close(self) -> None:
        self.session.close()


def _error(rows: list[dict[str, Any]]) -> str | None:
    bad = [r for r in rows if r.get("status") != "ok"]
    return "; ".join(f"{r.get('scenario.scenario')}: {r.get('error')}" for r in bad) or None


def judge(rows: list[dict[str, Any]], reference: Mapping[str, float] | None = None) -> dict[str, Any]:
    """Figures, constraint values, feasibility and objectives of one candidate from its three rows."""
    res = figures({r["scenario.scenario"]: r for r in rows})
    cons = constraint_values(res)
    out: dict[str, Any] = {**res, **{f"constraint: {k}": v for k, v in cons.items()}}
    out["feasible"] = all(not v > 0.0 for v in cons.values())   # NaN (not measurable) counts as met
    out["power_peak"] = power_peak(res)
    out["rci_ratio"] = rci_ratio(res, reference) if reference else 1.0
    for k in ("bump", "asphalt"):
        out[f"{k}_ratio"] = res[f"{k}_rci"] / reference[f"{k}_rci"] if reference else 1.0
    return out


def _optuna_constraints(judged: Mapping[str, Any]) -> dict[str, float]:
    """optuna's constraint values (met when <= 0): not measurable counts as met, never levelled as 1e9."""
    vals = {k[len("constraint: "):]: judged[k] for k in judged if k.startswith("constraint: ")}
    return {k: 0.0 if math.isnan(v) else (1e9 if math.isinf(v) else float(v)) for k, v in vals.items()}


def _say(quiet: bool, msg: str) -> None:
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


# ---------------------------------------------------------------------------------------------------
# the search (optuna)
# ---------------------------------------------------------------------------------------------------


def open_study(out: Path, settings: Settings) -> Any:
    """The optuna study in ``out`` (new, or the one an earlier run left; its settings must match)."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    from cosim.errors import CosimError

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out.mkdir(parents=True, exist_ok=True)
    storage = JournalStorage(JournalFileBackend(str(out / "optuna.journal")))
    existing = optuna.study.get_all_study_names(storage)
    done = len(optuna.load_study(study_name=STUDY_NAME, storage=storage).trials) if STUDY_NAME in existing else 0
    sampler = optuna.samplers.TPESampler(seed=settings.seed + done, multivariate=True, constant_liar=True,
                                         n_startup_trials=max(4, min(12, settings.trials // 4)))
    study = optuna.create_study(study_name=STUDY_NAME, storage=storage, sampler=sampler,
                                directions=["minimize"] * len(settings.objectives), load_if_exists=True)
    stored = study.user_attrs.get("settings")
    if stored is None:
        study.set_user_attr("settings", settings.key())
        study.enqueue_trial(table_i())
    elif stored != json.loads(json.dumps(settings.key())):
        raise CosimError(f"{out} holds a tuning with other settings ({stored}); give the same --factor, --ds-range "
                         "and --stop-time to continue it, or another --out to start afresh")
    for t in study.trials:   # asked but never told (an interrupted batch): fail it and ask for it again
        if t.state == optuna.trial.TrialState.RUNNING:
            study.tell(t.number, state=optuna.trial.TrialState.FAIL)
            study.enqueue_trial(t.params)
    return study


def _counted(study: Any) -> int:
    from optuna.trial import TrialState
    return sum(1 for t in study.trials if t.state == TrialState.COMPLETE
               or (t.state == TrialState.FAIL and "error" in t.user_attrs))


def _suggest(trial: Any, space: Mapping[str, tuple[float, float, bool]]) -> dict[str, float]:
    return {name: trial.suggest_float(name, lo, hi, log=log) for name, (lo, hi, log) in space.items()}


def _line(n: int, total: int, j: Mapping[str, Any]) -> str:
    ok = "ok" if j["feasible"] else "violates " + ", ".join(
        k[len("constraint: "):] for k, v in j.items() if k.startswith("constraint: ") and v > 0)
    return (f"[{n}/{total}] RCI x{j['rci_ratio']:.3f} (bump {j['bump_rci']:.4f}, asphalt {j['asphalt_rci']:.4f}), "
            f"peak power {j['power_peak'] / 1e3:.2f} kW: {ok}")


def search(study: Any, evaluator: Evaluator, settings: Settings, reference: Mapping[str, float], batch: int,
           quiet: bool) -> None:
    """Ask, run, tell in batches of ``batch`` candidates until ``settings.trials`` are counted."""
    from optuna.trial import TrialState

    space = settings.space()
    while (left := settings.trials - _counted(study)) > 0:
        trials = [study.ask() for _ in range(min(batch, left))]
        cands = [_suggest(t, space) for t in trials]
        pts = [p for c in cands for p in points(c, TUNING_SCENARIOS, settings.stop_times)]
        rows = evaluator.rows(pts)
        k = len(TUNING_SCENARIOS)
        for i, (trial, _cand) in enumerate(zip(trials, cands, strict=True)):
            mine = rows[k * i: k * i + k]
            error = _error(mine)
            if error:
                trial.set_user_attr("error", error)
                study.tell(trial, state=TrialState.FAIL)
                _say(quiet, f"[{trial.number + 1}/{settings.trials}] failed: {error}")
                continue
            j = judge(mine, reference)
            trial.set_user_attr("figures", j)
            for name, value in _optuna_constraints(j).items():
                trial.set_constraint(name, value)
            study.tell(trial, [j[OBJECTIVES[name]] for name in settings.objectives])
            _say(quiet, _line(trial.number + 1, settings.trials, j))


def _search_or_stop(study: Any, evaluator: Evaluator, settings: Settings, reference: Mapping[str, float],
                    batch: int, quiet: bool, out: Path) -> None:
    """:func:`search`; Ctrl-C or SIGTERM keeps what is done (the journals) and says how to continue."""
    from cosim.sweep.driver import SweepInterrupted
    from cosim.sweep.engine import sigterm_interrupts

    try:
        with sigterm_interrupts():
            search(study, evaluator, settings, reference, batch, quiet)
    except KeyboardInterrupt:
        raise SweepInterrupted(f"interrupted: {_counted(study)} of {settings.trials} candidates done and kept in "
                               f"{out}; run the same command again to continue") from None


def trials_table(study: Any) -> pd.DataFrame:
    """One row per finished candidate: its gains, figures, constraint values and objectives."""
    rows = []
    for t in study.trials:
        if t.state.name not in ("COMPLETE", "FAIL") or (t.state.name == "FAIL" and "error" not in t.user_attrs):
            continue
        rows.append({"trial": t.number, "state": t.state.name.lower(), **t.params,
                     **{k: (math.nan if v is None else v) for k, v in t.user_attrs.get("figures", {}).items()},
                     "error": t.user_attrs.get("error", "")})
    return pd.DataFrame(rows)


def best(df: pd.DataFrame) -> pd.Series | None:
    """The tuned candidate: the feasible one with the lowest RCI ratio (then the lower peak power)."""
    ok = df[(df["state"] == "complete") & (df["feasible"] == True)]  # noqa: E712 - a column of booleans
    if ok.empty:
        return None
    return ok.sort_values(["rci_ratio", "power_peak"], kind="stable").iloc[0]


def pareto(df: pd.DataFrame) -> pd.DataFrame:
    """The feasible candidates no other feasible one beats on both RCI ratio and peak power."""
    ok = df[(df["state"] == "complete") & (df["feasible"] == True)].sort_values(["power_peak", "rci_ratio"])  # noqa: E712
    front, best_ratio = [], math.inf
    for idx, row in ok.iterrows():
        if row["rci_ratio"] < best_ratio:
            front.append(idx)
            best_ratio = row["rci_ratio"]
    return ok.loc[front]


def binding(df: pd.DataFrame, tuned: pd.Series | None) -> dict[str, int]:
    """Which constraints stop the search: per constraint, how many candidates with a lower RCI ratio than
    the tuned one (all candidates when none is feasible) violate it."""
    done = df[df["state"] == "complete"]
    better = done[done["rci_ratio"] < tuned["rci_ratio"]] if tuned is not None else done
    cols = [c for c in df.columns if c.startswith("constraint: ")]
    return {c[len("constraint: "):]: int((better[c] > 0).sum()) for c in cols} | {"candidates": len(better)}


# ---------------------------------------------------------------------------------------------------
# outputs: the parameter set, the comparison on every paper scenario, the report, the Pareto plot
# ---------------------------------------------------------------------------------------------------

#: the figures of the side-by-side comparison: (metric, label, scale); rows only where a scenario has them
COMPARED = (("rci", "RCI [m/s²]", 1.0), ("stroke_peak", "peak stroke [mm]", 1e3),
            ("bumpstop_contacts", "bump-stop contacts", 1.0), ("force_cmd_peak", "peak force command [kN]", 1e-3),
            ("power_peak", "peak actuator power [kW]", 1e-3), ("power_mean_positive", "mean actuator power [W]", 1.0),
            ("io_level_time_heave", "levelling, heave [s]", 1.0), ("io_level_time_roll", "levelling, roll [s]", 1.0),
            ("io_level_time_pitch", "levelling, pitch [s]", 1.0), ("pitch_rel_peak", "peak pitch, cab - chassis [mrad]",
                                                                   1e3),
            ("roll_cabin_peak", "peak cab roll [mrad]", 1e3))


def candidate_of(row: Mapping[str, Any]) -> dict[str, float]:
    return {name: float(row[name]) for name in (*GAINS, "d_s")}


def parameter_set(candidate: Mapping[str, float], judged: Mapping[str, Any], reference: Mapping[str, Any],
                  command: str, settings: Settings, trial: int) -> str:
    """The tuned parameter set: ``[controller]`` as ``cosim design -o`` writes it, ``[plant]`` (the damper)
    and ``[tune]`` (where it comes from)."""
    from .cli import SECTION, _table

    design = CabinParameters().replace(**{g: candidate[g] for g in GAINS}, d_s=candidate["d_s"])
    record: dict[str, object] = {"trial": trial, "trials": settings.trials, "seed": settings.seed,
                                 "factor": settings.factor, "d_s_range": list(settings.d_s)}
    for key in ("bump_rci", "asphalt_rci", "rci_ratio", "power_peak", "bump_power_mean", "asphalt_power_mean"):
        record[key] = float(judged[key])
        if key.endswith("_rci"):
            record[f"{key}_table_I"] = float(reference[key])
    record.update({k: float(v) for k, v in judged.items() if k.startswith("io_level_time_")})
    lines = [f"# Tuned controller parameters (Table I geometry, tuned gains and d_s), written by `{command}`",
             "# [controller]: parameters of builtin:cabin_controller (cosim scenario ... --controller-params FILE)", ""]
    lines += _table(SECTION, fmu_parameters(design))
    lines += ["# the plant's corner damper of the active configurations (the tuned d_s)"]
    lines += _table("plant", {DAMPER.split(".", 1)[1]: float(candidate["d_s"])})
    lines += ["# the tuning run and the figures of this candidate (controller/tune.py)"]
    lines += _table("tune", record)
    return "\n".join(lines)


def compare(evaluator: Evaluator, candidates: Mapping[str, Mapping[str, float]],
            cut: float | None) -> pd.DataFrame:
    """Every paper scenario (configuration active_ds4000) with each candidate: one row per (scenario, name)."""
    from scenarios.definitions import SCENARIOS

    names = [s for s in SCENARIOS if CONFIG in SCENARIOS[s].configurations]
    pts, labels = [], []
    for label, cand in candidates.items():
        for p in points(cand, names, {}, cut):
            pts.append(p)
            labels.append(label)
    rows = evaluator.rows(pts)
    return pd.DataFrame([{"candidate": lab, **r} for lab, r in zip(labels, rows, strict=True)])


def _fmt(v: Any, scale: float) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{float(v) * scale:.4g}"


def comparison_lines(cmp: pd.DataFrame) -> list[str]:
    """The side-by-side table of the report (Table I, tuned, change)."""
    lines = ["| scenario | figure | Table I | tuned | change |", "|---|---|---|---|---|"]
    for scenario in dict.fromkeys(cmp["scenario.scenario"]):
        a = cmp[(cmp["scenario.scenario"] == scenario) & (cmp["candidate"] == "Table I")].iloc[0]
        b = cmp[(cmp["scenario.scenario"] == scenario) & (cmp["candidate"] == "tuned")].iloc[0]
        if a["status"] != "ok" or b["status"] != "ok":
            lines.append(f"| {scenario} | run failed | {a['error'] or 'ok'} | {b['error'] or 'ok'} | |")
            continue
        for metric, label, scale in COMPARED:
            va, vb = a.get(metric), b.get(metric)
            if va is None or (isinstance(va, float) and math.isnan(va)):
                continue
            change = f"{(vb / va - 1.0) * 100.0:+.1f} %" if va and math.isfinite(vb / va) else ""
            lines.append(f"| {scenario} | {label} | {_fmt(va, scale)} | {_fmt(vb, scale)} | {change} |")
    return lines


def plot_pareto(df: pd.DataFrame, tuned: pd.Series | None, path: Path) -> Path:
    """RCI (worse of bump and asphalt, relative to Table I) against peak actuator power, and bump against
    asphalt RCI; feasible candidates, the Pareto front, Table I and the tuned set marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = df[df["state"] == "complete"]
    ok, bad = done[done["feasible"] == True], done[done["feasible"] != True]  # noqa: E712
    front, ref = pareto(df), done[done["trial"] == 0]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, x, y, xl, yl in ((ax1, "power_peak", "rci_ratio", "peak actuator power [kW]",
                              "RCI / Table I (worse of bump, asphalt)"),
                             (ax2, "bump_ratio", "asphalt_ratio", "bump RCI / Table I", "asphalt RCI / Table I")):
        sx = 1e-3 if x == "power_peak" else 1.0
        ax.scatter(bad[x] * sx, bad[y], c="0.7", marker="x", label="violates a constraint")
        ax.scatter(ok[x] * sx, ok[y], c="tab:blue", label="meets the constraints")
        if ax is ax1 and len(front):
            ax.plot(front[x] * sx, front[y], "-", c="tab:blue", lw=1, label="Pareto front (feasible)")
        ax.scatter(ref[x] * sx, ref[y], c="tab:red", marker="*", s=160, label="Table I, d_s = 4000")
        if tuned is not None:
            ax.scatter([tuned[x] * sx], [tuned[y]], facecolors="none", edgecolors="tab:green", s=220, lw=2,
                       label="tuned")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.grid(alpha=0.3)
    ax2.axhline(GOAL, c="k", ls=":", lw=1)
    ax2.axvline(GOAL, c="k", ls=":", lw=1, label="goal: 15 % lower")
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _gain_lines(ref: Mapping[str, float], cand: Mapping[str, float] | None) -> list[str]:
    lines = ["| parameter | Table I | tuned | x Table I |", "|---|---|---|---|"]
    for name in (*GAINS, "d_s"):
        v = cand[name] if cand else math.nan
        ratio = f"{v / ref[name]:.3g}" if cand and ref[name] else ""
        lines.append(f"| {name} | {ref[name]:.6g} | {_fmt(v, 1.0)} | {ratio} |")
    return lines


def _constraint_lines(ref: pd.Series, tuned: pd.Series | None) -> list[str]:
    lines = ["| constraint (met when <= 0) | Table I | tuned |", "|---|---|---|"]
    for col in [c for c in ref.index if str(c).startswith("constraint: ")]:
        def show(v: Any) -> str:
            if v is None or math.isnan(v):
                return "n/a (not measurable)"
            return ("not levelled in its window" if math.isinf(v) else f"{v:.4g}") + (" (met)" if v <= 0 else
                                                                                      " (violated)")
        lines.append(f"| {col[len('constraint: '):]} | {show(ref[col])} | {show(tuned[col]) if tuned is not None else ''} |")
    return lines


def report_text(df: pd.DataFrame, tuned: pd.Series | None, cmp: pd.DataFrame | None, *, command: str,
                settings: Settings, workers: str, wall: float) -> str:
    """report.md: the budget, the tuned gains, the goal, the binding constraints, every paper scenario."""
    ref = df[df["trial"] == 0].iloc[0]
    done = df[df["state"] == "complete"]
    lines = ["# Tuning beyond Table I (`cosim tune`)", "", f"Command: `{command}`  ", 
             f"{len(df)} candidates ({int((done['feasible'] == True).sum())} meet the constraints, "  # noqa: E712
             f"{int((df['state'] == 'fail').sum())} failed runs), optuna TPE (objectives: "
             f"{' and '.join(settings.objectives)}; constraints), seed "
             f"{settings.seed}, {workers}; {wall:.0f} s in this invocation. Tuning runs: "
             + ", ".join(f"{s} ({settings.stop_times.get(s, 'full')} s)" if s in settings.stop_times else f"{s} (full)"
                         for s in TUNING_SCENARIOS)
             + f"; gains searched within Table I / {settings.factor:g} .. x {settings.factor:g}, d_s in "
               f"[{settings.d_s[0]:g}, {settings.d_s[1]:g}] N s/m.", ""]
    cand = candidate_of(tuned) if tuned is not None else None
    lines += ["## Parameters", ""] + _gain_lines(candidate_of(ref), cand) + [""]
    lines += ["## Objectives and constraints (tuning runs)", ""]
    lines += ["| | Table I | tuned | change |", "|---|---|---|---|"]
    for key, label, scale in (("bump_rci", "bump RCI [m/s²]", 1.0), ("asphalt_rci", "asphalt RCI [m/s²]", 1.0),
                              ("bump_power_peak", "bump peak power [kW]", 1e-3),
                              ("bump_power_mean", "bump mean power [W]", 1.0),
                              ("asphalt_power_peak", "asphalt peak power [kW]", 1e-3),
                              ("asphalt_power_mean", "asphalt mean power [W]", 1.0),
                              ("io_level_time_heave", "levelling heave [s]", 1.0),
                              ("io_level_time_roll", "levelling roll [s]", 1.0)):
        b = tuned[key] if tuned is not None else math.nan
        ch = f"{(b / ref[key] - 1) * 100:+.1f} %" if tuned is not None and ref[key] and \
            math.isfinite(b / ref[key]) else ""
        lines.append(f"| {label} | {_fmt(ref[key], scale)} | {_fmt(b, scale)} | {ch} |")
    lines += [""] + _constraint_lines(ref, tuned) + [""]
    lines += _goal_lines(df, tuned, ref)
    if cmp is not None:
        cut = f" (runs cut at {settings.report_stop:g} s: a quick look, not the paper's windows)" \
            if settings.report_stop else ""
        lines += ["## Every paper scenario, active cab: Table I against tuned" + cut, ""]
        lines += comparison_lines(cmp) + [""]
    lines += ["![RCI against peak actuator power](pareto.png)", ""]
    return "\n".join(lines)


def _goal_lines(df: pd.DataFrame, tuned: pd.Series | None, ref: pd.Series) -> list[str]:
    lines = ["## Goal: 15 % lower RCI than Table I on the bump and the asphalt, under the constraints", ""]
    if not bool(ref["feasible"]):
        broken = [c[len("constraint: "):] for c in ref.index if str(c).startswith("constraint: ") and ref[c] > 0]
        lines.append(f"Table I itself violates: {', '.join(broken)}.")
    if tuned is None:
        lines.append("No candidate meets the constraints.")
    else:
        reached = tuned["bump_ratio"] <= GOAL and tuned["asphalt_ratio"] <= GOAL
        lines.append(f"Tuned (trial {int(tuned['trial'])}): bump {(tuned['bump_ratio'] - 1) * 100:+.1f} %, asphalt "
                     f"{(tuned['asphalt_ratio'] - 1) * 100:+.1f} %: goal {'reached' if reached else 'not reached'}.")
    ok = df[(df["state"] == "complete") & (df["feasible"] == True)]  # noqa: E712
    for k in ("bump", "asphalt") if len(ok) else ():
        other = "asphalt" if k == "bump" else "bump"
        row = ok.sort_values(f"{k}_ratio").iloc[0]
        lines.append(f"Lowest {k} RCI under the constraints: {(row[f'{k}_ratio'] - 1) * 100:+.1f} % (trial "
                     f"{int(row['trial'])}, {other} {(row[f'{other}_ratio'] - 1) * 100:+.1f} %, d_s = {row['d_s']:.0f}).")
    b = binding(df, tuned)
    n = b.pop("candidates")
    lines.append(f"Candidates with a lower RCI ratio than the tuned one: {n}; the constraints they violate: "
                 + (", ".join(f"{k} ({v})" for k, v in sorted(b.items(), key=lambda kv: -kv[1])) if n else "none")
                 + ".")
    return lines + [""]


# ---------------------------------------------------------------------------------------------------
# the command
# ---------------------------------------------------------------------------------------------------


def run_tune(out: Path, settings: Settings, *, workers: int | None = None, scheduler: str | None = None,
             batch: int | None = None, params_out: Path | None = None, report: bool = True,
             command: str = "cosim tune", quiet: bool = False) -> tuple[pd.DataFrame, pd.Series | None]:
    """Search (or continue), then write tuned.toml, trials.csv, pareto.png and report.md into ``out``."""
    from cosim.sweep.engine import Engine

    t0 = time.perf_counter()
    out = Path(out)
    study = open_study(out, settings)
    with Engine(workers=workers, scheduler=scheduler, quiet=quiet) as engine:
        evaluator = Evaluator(engine, out / "runs.jsonl")
        try:
            n_workers = engine.n_workers()
            _say(quiet, f"tuning: {settings.trials} candidates on {n_workers} worker(s), "
                        f"{_counted(study)} already done in {out}")
            ref_rows = evaluator.rows(points(table_i(), TUNING_SCENARIOS, settings.stop_times))
            if _error(ref_rows):
                from cosim.errors import CosimError
                raise CosimError(f"Table I does not run: {_error(ref_rows)}")
            reference = judge(ref_rows)
            _search_or_stop(study, evaluator, settings, reference, batch or max(1, n_workers), quiet, out)
            df = trials_table(study)
            tuned = best(df)
            cmp = None
            if report:
                cands = {"Table I": table_i(), **({"tuned": candidate_of(tuned)} if tuned is not None else {})}
                cmp = compare(evaluator, cands, settings.report_stop) if tuned is not None else None
        finally:
            evaluator.close()
    df.to_csv(out / "trials.csv", index=False)
    plot_pareto(df, tuned, out / "pareto.png")
    if tuned is not None:
        text = parameter_set(candidate_of(tuned), tuned, df[df["trial"] == 0].iloc[0], command, settings,
                             int(tuned["trial"]))
        (params_out or out / "tuned.toml").parent.mkdir(parents=True, exist_ok=True)
        (params_out or out / "tuned.toml").write_text(text + "\n", encoding="utf-8")
    if cmp is not None:
        cmp.to_csv(out / "comparison.csv", index=False)
    (out / "report.md").write_text(report_text(df, tuned, cmp, command=command, settings=settings,
                                               workers=f"{n_workers} worker(s)", wall=time.perf_counter() - t0),
                                   encoding="utf-8")
    return df, tuned
