"""``cosim tune`` (controller/tune.py) end to end on a reduced budget: real FMUs, a real Dask local cluster,
the real CLI in a subprocess.

Six candidates (Table I first) with the bump and the asphalt cut at 8 s and the I/O test at 20 s; the
report's runs of every paper scenario cut at 2 s. Table I misses the 5 s roll levelling (6.4 s,
tests/test_design_objectives.py), so on optuna's constrained objective any candidate that meets every
constraint improves on it; the tuned set is such a candidate, the best of them on the RCI ratio, and its
figures are checked again by running it one case after another without the engine. (Lower RCI than
Table I on both roads under the constraints is the issue's goal, which a full tuning does not reach
either: README, Tuning beyond Table I.) A larger budget on the same --out continues the journals.
"""

from __future__ import annotations

import math
import subprocess
import sys
import tomllib

import pandas as pd
import pytest

from controller.cli import load_parameter_set
from controller.design import GAIN_FIELDS, CabinParameters
from controller.objectives import Plant, constraints, evaluate_design

STOPS = {"bump_20kmh": 8.0, "asphalt_85kmh": 8.0, "io_small": 20.0}

QUICK = ["--trials", "6", "--workers", "2", "--seed", "3", "--factor", "2",
         "--stop-time", "bump_20kmh=8", "--stop-time", "asphalt_85kmh=8", "--report-stop-time", "2", "--quiet"]


def _tune(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim", "tune", *args], capture_output=True, text=True,
                          timeout=600)


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune")
    proc = _tune("--out", str(out), *QUICK)
    return out, proc


def test_short_tuning_meets_the_constraints_table_I_misses(tuned):
    out, proc = tuned
    assert proc.returncode == 0, proc.stdout + proc.stderr
    df = pd.read_csv(out / "trials.csv")
    assert len(df) == 6 and (df["state"] == "complete").all(), df
    ref = df[df["trial"] == 0].iloc[0]
    assert ref["rci_ratio"] == 1.0 and not ref["feasible"]          # Table I: roll levels in more than 5 s
    assert ref["constraint: levelled within 5 s (heave, roll)"] > 0
    ok = df[df["feasible"]]
    assert len(ok) >= 1
    best = ok.sort_values("rci_ratio").iloc[0]                     # what tuned.toml holds
    assert best["bump_stop_contacts"] == 0
    assert max(best["io_level_time_heave"], best["io_level_time_roll"]) <= 5.0
    assert max(best[f"{k}_force_peak"] for k in ("bump", "asphalt", "io")) < 10_000.0
    assert best["rci_ratio"] == pytest.approx(max(best["bump_rci"] / ref["bump_rci"],
                                                  best["asphalt_rci"] / ref["asphalt_rci"]))
    for k in ("bump", "asphalt"):                                  # power reported for every candidate
        assert (df[f"{k}_power_peak"] > df[f"{k}_power_mean"]).all() and (df[f"{k}_power_mean"] > 0).all()
    # gains inside the searched box, d_s inside its range
    p = CabinParameters()
    for g in (g for mode in GAIN_FIELDS.values() for g in mode):
        assert (df[g] >= getattr(p, g) / 2 - 1e-6).all() and (df[g] <= getattr(p, g) * 2 + 1e-6).all()
    assert ((df["d_s"] >= 0) & (df["d_s"] <= 8000)).all()

    # the parameter set: the format of `cosim design -o` (read by --controller-params), plus the damper
    params = load_parameter_set(out / "tuned.toml")
    data = tomllib.loads((out / "tuned.toml").read_text())
    assert params["c_z"] == pytest.approx(best["c_z"]) and params["I_phi"] == pytest.approx(best["I_phi"])
    assert params["d_s"] == pytest.approx(best["d_s"]) == data["plant"]["active_damper_rate"]
    assert params["m"] == p.m and params["force_limit"] == p.force_limit
    assert data["tune"]["trial"] == best["trial"]
    assert "tuned (trial" in proc.stdout


def test_the_parameter_set_gives_the_same_figures_run_one_by_one(tuned, tmp_path):
    """The written set through objectives.evaluate_design (one run after another in this process, no Dask):
    the same RCI, levelling and force figures as the engine's rows, so the constraints really hold."""
    out, proc = tuned
    assert proc.returncode == 0, proc.stderr
    data = tomllib.loads((out / "tuned.toml").read_text())
    res = evaluate_design(Plant(parameters=data["plant"]), load_parameter_set(out / "tuned.toml"), tmp_path,
                          stop_times=STOPS)
    row = pd.read_csv(out / "trials.csv").set_index("trial").loc[int(data["tune"]["trial"])]
    for key in ("bump_rci", "asphalt_rci", "io_level_time_heave", "io_level_time_roll", "bump_force_peak",
                "bump_power_peak", "asphalt_power_mean", "bump_stop_contacts"):
        assert res[key] == pytest.approx(row[key], rel=1e-9), key
    assert all(constraints(res).values())

    report = (out / "report.md").read_text()
    for scenario in ("io_small", "io_large", "bump_20kmh", "bump_30kmh", "asphalt_85kmh", "braking_85kmh",
                     "dlc_sine_85kmh", "dlc_iso3888_32kmh"):
        assert f"| {scenario} | RCI" in report
    assert "Table I itself violates: levelled within 5 s (heave, roll)" in report
    assert (out / "pareto.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_larger_budget_continues_the_journal(tuned):
    """--trials 7 on the same --out: the six candidates and their runs come from the journals, one new
    candidate runs (three runs), and the table has seven rows in the same order."""
    out, first = tuned
    assert first.returncode == 0, first.stderr
    before = pd.read_csv(out / "trials.csv")
    runs = (out / "runs.jsonl").read_text().count("\n")
    more = list(QUICK)
    more[more.index("--trials") + 1] = "7"
    proc = _tune("--out", str(out), *more, "--no-report")
    assert proc.returncode == 0, proc.stderr
    after = pd.read_csv(out / "trials.csv")
    assert len(after) == 7
    pd.testing.assert_frame_equal(after.iloc[:6][before.columns], before, check_dtype=False)
    assert (out / "runs.jsonl").read_text().count("\n") == runs + 3


@pytest.mark.parametrize("args, message", [
    (["--trials", "0"], "--trials 0: give at least 1"),
    (["--factor", "1"], "--factor 1.0: give a factor above 1"),
    (["--ds-range", "5000,100"], "--ds-range '5000,100': need 0 <= LOW < HIGH"),
    (["--stop-time", "braking_85kmh=3"], "--stop-time 'braking_85kmh=3': give SCENARIO=SECONDS"),
    (["--stop-time", "bump_20kmh=soon"], "is not a number of seconds"),
])
def test_bad_options_are_one_line_errors(tmp_path, args, message):
    proc = _tune("--out", str(tmp_path / "t"), *args)
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: ") and message in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert not (tmp_path / "t").exists()


def test_continuing_with_other_settings_is_refused(tuned, tmp_path):
    out, _ = tuned
    other = list(QUICK)
    other[other.index("--factor") + 1] = "3"
    proc = _tune("--out", str(out), *other)
    assert proc.returncode == 2 and "holds a tuning with other settings" in proc.stderr, proc.stderr
    assert math.isfinite(pd.read_csv(out / "trials.csv")["rci_ratio"].iloc[0])


def test_cosim_scenario_runs_the_tuned_set_with_its_damper(tuned, tmp_path):
    """--controller-params applies [controller] and the [plant] damper: the bump RCI of the tuning run."""
    out, proc = tuned
    assert proc.returncode == 0, proc.stderr
    data = tomllib.loads((out / "tuned.toml").read_text())
    run = subprocess.run([sys.executable, "-m", "cosim", "scenario", "bump_20kmh", "--controller-params",
                          str(out / "tuned.toml"), "--config", "active_ds4000", "--stop-time", "8", "--jobs", "1",
                          "--quiet", "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    row = pd.read_csv(out / "trials.csv").set_index("trial").loc[int(data["tune"]["trial"])]
    assert f"RCI {row['bump_rci']:.4f} m/s^2" in run.stdout, run.stdout
