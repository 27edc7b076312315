"""Evaluation, claims, figures and report.md on synthetic results; the CLI on a real scenario."""

from __future__ import annotations

import json
from pathlib import Path
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from scenarios import claims as cl
from scenarios import evaluation as ev
from scenarios.definitions import ASPHALT_SEEDS, CONFIGURATIONS, SCENARIOS
from scenarios.report import Report, finish, summary_lines


def _frame(t: np.ndarray, **signals: np.ndarray) -> pd.DataFrame:
    df = pd.DataFrame({f"plant.{k}": v for k, v in signals.items()}, index=pd.Index(t, name="time"))
    return df


def _bump_like(scale: float, stop: bool = False) -> pd.DataFrame:
    t = np.arange(12001) * 1e-3
    pulse = np.where(t > 5.0, np.exp(-(t - 5.0) * 2.0) * np.sin(2 * np.pi * 2.0 * (t - 5.0)), 0.0)
    zeros = np.zeros_like(t)
    sig = {"driver_accel_x": 0.2 * scale * pulse, "driver_accel_y": zeros, "driver_accel_z": scale * pulse,
           "cabin_accel_z": scale * pulse, "cabin_roll_accel": zeros, "cabin_pitch_accel": 0.3 * scale * pulse,
           "cabin_heave": 0.01 * scale * pulse, "chassis_heave": zeros, "cabin_roll": zeros, "chassis_roll": zeros,
           "cabin_pitch": 0.002 * scale * pulse, "chassis_pitch": zeros, "actuator_power": 100 * pulse}
    for c in ("fl", "fr", "rl", "rr"):
        sig[f"stroke_{c}"] = 0.03 * scale * pulse
        sig[f"bumpstop_force_{c}"] = np.where(stop & (np.abs(pulse) > 0.9), 1000.0, 0.0)
    return _frame(t, **sig)


def test_settling_time():
    t = np.arange(10001) * 1e-3
    y = np.where(t >= 2.0, (t - 2.0) * np.exp(-(t - 2.0) / 0.5), 0.0)
    ts = ev.settling_time(t, y, 2.0, 10.0, fraction=0.1)
    # peak at tau = 0.5 (value 0.5/e); last exceedance of 10 % of it solves tau exp(-2 tau) = 0.0184
    tau = np.linspace(0.6, 5, 100000)
    expect = tau[np.flatnonzero(tau * np.exp(-2 * tau) > 0.1 * 0.5 * np.exp(-1))[-1]]
    assert ts == pytest.approx(expect, abs=2e-3)
    assert math.isnan(ev.settling_time(t, t, 0.0, 5.0))   # still growing: not settled


def test_io_leakage_on_synthetic_steps():
    t = np.arange(25001) * 1e-3
    def resp(t0):
        return np.where(t >= t0, np.exp(-(t - t0) * 5.0), 0.0)
    frame = _frame(t, cabin_accel_z=resp(10.0) + 0.05 * resp(20.0), cabin_roll_accel=2.0 * resp(15.0),
                   cabin_pitch_accel=0.5 * resp(20.0) + 0.1 * resp(10.0),
                   cabin_heave=np.zeros_like(t), chassis_heave=np.zeros_like(t))
    m = ev.io_leakage(frame)
    assert m["io_peak_heave_heave"] == pytest.approx(1.0)
    assert m["io_leak_heave_pitch"] == pytest.approx(0.1 / 0.5)
    assert m["io_leak_pitch_heave"] == pytest.approx(0.05)
    assert m["io_leak_roll_heave"] == pytest.approx(0.0, abs=1e-9)
    assert m["io_level_time_heave"] == 0.0


def test_psd_peak_ignores_noise_and_finds_resonance():
    f = np.linspace(0.25, 50, 200)
    base = 1e-3 / f**2
    rng = np.random.default_rng(1)
    noisy = base * 10 ** (0.1 * rng.standard_normal(f.size))
    assert math.isnan(ev.psd_peak(f, noisy, (16, 25)))
    res = noisy * (1 + 30 / (1 + ((f - 9.5) / 0.4) ** 2))
    assert ev.psd_peak(f, res, (6.5, 12)) == pytest.approx(9.5, abs=0.3)


def test_evaluate_dispatches_per_scenario():
    s, c = SCENARIOS["bump_20kmh"], CONFIGURATIONS["air"]
    m = ev.evaluate(s, c, _bump_like(1.0))
    assert m["window_start"] == s.window[0] and m["rci"] > 0
    assert "io_leak_heave_pitch" not in m
    m = ev.evaluate(SCENARIOS["dlc_sine_85kmh"], c, _bump_like(1.0))
    assert "roll_overshoot" not in m     # no chassis roll in the fake: the lane-change metrics are skipped
    t = np.arange(20001) * 1e-3
    phiv = np.where(t > 5, np.sin(np.pi * (t - 5) / 3), 0.0) * (t < 8)
    frame = _frame(t, driver_accel_z=0 * t, chassis_roll=0.02 * phiv, cabin_roll=0.022 * phiv)
    m = ev.evaluate(SCENARIOS["dlc_sine_85kmh"], c, frame)
    assert m["roll_overshoot"] == pytest.approx(0.1, rel=1e-6)
    assert m["roll_rel_peak_fraction"] == pytest.approx(0.1, rel=1e-6)


def _metrics_for_all_claims() -> dict:
    r = {}
    io = {f"io_leak_{a}_{b}": (1.0 if a == b else 0.02) for a in ("heave", "roll", "pitch")
          for b in ("heave", "roll", "pitch")}
    io.update(io_level_time_heave=2.9, io_level_time_roll=4.0, io_level_time_pitch=3.0)
    r[("io_small", "active_ds4000")] = dict(io)
    r[("io_large", "active_ds4000")] = dict(io)
    r[("bump_20kmh", "air")] = {"rci": 0.55}
    r[("bump_20kmh", "active_ds4000")] = {"rci": 0.37, "bumpstop_contacts": 2, "bumpstop_duration": 0.01,
                                          "stroke_peak": 0.04}
    r[("bump_20kmh", "active_ds0")] = {"rci": 0.8, "bumpstop_contacts": 4, "bumpstop_duration": 0.2}
    r[("bump_30kmh", "active_ds4000")] = {"bumpstop_duration": 0.05, "stroke_peak": 0.041}
    for k, seed in enumerate(ASPHALT_SEEDS):     # five road realisations, slightly different
        s = "asphalt_85kmh" if k == 0 else f"asphalt_85kmh_seed{seed}"
        f = 1.0 + 0.01 * k
        r[(s, "steel")] = {"rci": 0.20 * f}
        r[(s, "air")] = {"rci": 0.18, "roll_psd_prominence_20hz": 0.8, "roll_accel_band_0p5_3hz": 0.15}
        r[(s, "active_ds0")] = {"rci": 0.16, "roll_psd_prominence_9hz": 1.0, "roll_psd_freq_9hz": 9.5,
                                "roll_psd_prominence_20hz": 0.7, "roll_psd_freq_20hz": 20.5}
        r[(s, "active_ds4000")] = {"rci": 0.135 * f, "roll_accel_band_0p5_3hz": 0.04, "power_peak": 3500.0 * f,
                                   "power_mean_signed": 1.0, "power_mean_positive": 80.0, "power_dyn_peak": 2000.0,
                                   "power_dyn_mean_signed": -3.0, "power_abs_sum_peak": 4000.0}
    r[("braking_85kmh", "air")] = {"bumpstop_contacts": 3, "pitch_rel_rms_braking": 0.04,
                                   "pitch_cabin_p2p_standstill": 0.08}
    r[("braking_85kmh", "active_ds4000")] = {"bumpstop_contacts": 0, "pitch_rel_rms_braking": 0.005,
                                             "pitch_cabin_p2p_standstill": 0.04}
    for s in ("dlc_sine_85kmh", "dlc_iso3888_32kmh"):
        r[(s, "active_ds4000")] = {"roll_overshoot": 0.1, "roll_rel_peak_fraction": 0.3, "roll_chassis_peak": 0.02}
        r[(s, "air")] = {"roll_rel_peak_fraction": 0.8}
    return r


def test_claims_pass_on_paper_like_numbers():
    outcomes = cl.check_claims(_metrics_for_all_claims())
    verdicts = {o.claim.id: o.verdict for o in outcomes}
    assert verdicts.pop("2b") == "info"
    assert verdicts.pop("1b") == "info"   # holds by linearity: reported, not graded
    assert set(verdicts.values()) == {"PASS"}, verdicts
    bump = next(o for o in outcomes if o.claim.id == "2")
    assert bump.ours.startswith("32.7 %")


def _asphalt_keys(r):
    return sorted({s for s, _ in r if s.startswith("asphalt")})


def test_claims_miss_and_not_run():
    r = _metrics_for_all_claims()
    r[("bump_20kmh", "active_ds4000")]["rci"] = 0.50          # only 9 % better
    for s in _asphalt_keys(r):
        r[(s, "active_ds0")]["roll_psd_prominence_20hz"] = 0.2
        r[(s, "active_ds4000")]["power_dyn_peak"] = 40.0      # the static weight made the power
    r[("io_large", "active_ds4000")]["io_level_time_roll"] = 6.4
    del r[("braking_85kmh", "air")]
    outcomes = {o.claim.id: o for o in cl.check_claims(r)}
    verdicts = {k: o.verdict for k, o in outcomes.items()}
    assert verdicts["2"] == "MISS" and verdicts["5c"] == "MISS" and verdicts["6"] == "MISS"
    assert verdicts["7"] == "MISS" and "roll 6.40 s" in outcomes["7"].ours and "over 5 s: roll" in outcomes["7"].note
    assert "without the static weight (preloaded springs): peak mean 0.04 kW" in outcomes["6"].ours
    assert verdicts["8a"] == verdicts["8b"] == "not run"
    assert cl.reduction(0.5, 0.4) == pytest.approx(20.0)


def test_random_road_claims_are_graded_on_the_mean_over_the_seeds():
    r = _metrics_for_all_claims()
    keys = _asphalt_keys(r)
    # one realisation far outside the band does not decide claim 4; the mean (and spread) does
    r[(keys[1], "air")]["rci"] = 0.20 * 0.70           # 30 % better than steel in that seed alone
    o = {x.claim.id: x for x in cl.check_claims(r)}["4"]
    assert o.verdict == "PASS", o.ours
    assert "range" in o.ours and "5 road seeds" in o.ours and "4 of 5 seeds in the band" in o.note
    # the mean itself outside the band is a miss
    for s in keys:
        r[(s, "air")]["rci"] = 0.20 * 0.70
    assert {x.claim.id: x.verdict for x in cl.check_claims(r)}["4"] == "MISS"
    # fewer realisations than MIN_REALISATIONS: reported, not graded
    few = {k: v for k, v in _metrics_for_all_claims().items() if k[0] not in keys[2:]}
    o = {x.claim.id: x for x in cl.check_claims(few)}
    assert all(o[c].verdict == "info" for c in ("4", "5", "5b", "5c", "5d", "6"))
    assert "graded only over >= 5 road seeds" in o["4"].note


def test_report_on_synthetic_runs(tmp_path):
    runs = {("bump_20kmh", c): _bump_like(s, stop=(c == "active_ds0"))
            for c, s in (("steel", 1.3), ("air", 1.0), ("active_ds0", 1.2), ("active_ds4000", 0.7))}
    report = Report(out=tmp_path, command="test")
    for key, df in runs.items():
        report.runs[key] = df
        report.metrics[key] = ev.evaluate(SCENARIOS[key[0]], CONFIGURATIONS[key[1]], df)
    report.failed[("braking_85kmh", "air")] = "plant: simulated failure"
    finish(report)
    text = (tmp_path / "report.md").read_text()
    assert "| 2 | bump 20 km/h |" in text and "✅ pass" in text
    assert "![fig3_bump_20kmh_heave.png](fig3_bump_20kmh_heave.png)" in text
    assert "`braking_85kmh` / `air`: plant: simulated failure" in text
    assert "passive air springs" in text          # metrics table row
    for name in ("fig3_bump_20kmh_heave.png", "fig4_bump_20kmh_pitch.png", "fig3b_bump_20kmh_stops.png"):
        assert (tmp_path / name).stat().st_size > 5000
    table = pd.read_csv(tmp_path / "metrics.csv")
    assert len(table) == 4 and {"scenario", "configuration", "rci"} <= set(table.columns)
    claims = json.loads((tmp_path / "claims.json").read_text())
    assert {c["id"]: c["verdict"] for c in claims}["2"] == "PASS"
    lines = summary_lines(report)
    assert any("active_ds4000" in line and "-30.0 % vs air" in line for line in lines)
    assert any("FAILED braking_85kmh/air" in line for line in lines)


def _cosim(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "cosim", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


def test_cli_rejects_unknown_scenario_with_a_hint():
    proc = _cosim("scenario", "bump_20")
    assert proc.returncode == 2
    assert "did you mean 'bump_20kmh'" in proc.stderr and "Traceback" not in proc.stderr
    proc = _cosim("report", "--scenario", "bump_20kmh", "--config", "activ")
    assert proc.returncode == 2 and "unknown configuration 'activ'" in proc.stderr


def test_main_job_bump_air_vs_active(tmp_path):
    """The README's first command: bump at 20 km/h, RCI of air vs active printed, CSV + PNG written."""
    out = tmp_path / "bump"
    proc = _cosim("scenario", "bump_20kmh", "--config", "air,active_ds4000", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "air             RCI" in proc.stdout and "active_ds4000   RCI" in proc.stdout
    assert "% vs air" in proc.stdout and "bump 20 km/h" in proc.stdout
    assert (out / "runs" / "bump_20kmh_air" / "result.csv").exists()
    assert (out / "fig3_bump_20kmh_heave.png").exists() and (out / "report.md").exists()
    assert "[2/2] bump_20kmh / active_ds4000" in proc.stderr


def test_python_dash_m_scenarios_alias(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "scenarios", "bump", "--config", "air", "--out", str(tmp_path),
                           "--stop-time", "2", "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    text = (tmp_path / "report.md").read_text()
    assert "passive air springs" in text
    assert "not checked because their runs were cut short" in text and "bands met" not in text


def test_seed_study_helpers():
    from scenarios import sensitivity as se
    from scenarios.definitions import realisations

    runs = realisations("asphalt_85kmh")
    assert len(runs) == 5 and runs[1].name == "asphalt_85kmh_seed8609" and "seed 8609" in runs[1].assumptions[2]
    a = runs[0].inputs().plant["road_front_left"]
    b = runs[1].inputs().plant["road_front_left"]
    assert a.shape == b.shape and not np.allclose(a, b)
    assert len(realisations("bump_20kmh")) == 1
    metrics = {("asphalt_85kmh", "steel"): {"rci": 0.2}, ("asphalt_85kmh", "air"): {"rci": 0.18},
               ("asphalt_85kmh", "active_ds0"): {"rci": 0.1}, ("asphalt_85kmh", "active_ds4000"): {"rci": 0.12},
               ("asphalt_85kmh_seed8609", "steel"): {"rci": 0.2}, ("asphalt_85kmh_seed8609", "air"): {"rci": 0.16},
               ("asphalt_85kmh_seed8609", "active_ds0"): {"rci": 0.1},
               ("asphalt_85kmh_seed8609", "active_ds4000"): {"rci": 0.12}}
    table = se.seed_table(metrics)
    lines = se.seed_table_markdown(table)
    assert "8608 (main run)" in lines[2] and lines[3].startswith("| 8609 |")
    assert "15.0 % (range 10.0 to 20.0 %, s.d. 7.1)" in lines[-1]


def test_a_failing_run_is_listed_not_hidden(tmp_path):
    from scenarios.definitions import cases
    from scenarios.report import run_cases

    report = run_cases(cases(["bump_20kmh"], ["air"]), tmp_path, quiet=True, systems_dir=tmp_path / "nowhere")
    assert list(report.failed) == [("bump_20kmh", "air")]
    assert "system file not found" in report.failed[("bump_20kmh", "air")]
    assert not report.metrics


def test_report_folder_is_self_contained(tmp_path):
    """Provenance: a report run keeps its system file, its inputs and every interface signal, so a metric
    is recomputed from the folder alone and the case reruns from it bit for bit."""
    from scenarios.metrics import compute_metrics
    from scenarios.report import run_report

    out = tmp_path / "report"
    run_report(out, ["bump_20kmh"], ["active_ds4000"], quiet=True, cab_model="warp")
    case = "bump_20kmh_active_ds4000"
    sidecar = json.loads((out / "runs" / case / "result.json").read_text())
    inputs = [i["file"] for i in sidecar["inputs"]]
    assert inputs and all(Path(f).parent == out / "systems" and Path(f).exists() for f in inputs)
    assert "cab_warp = true" in (out / "systems" / f"{case}.toml").read_text()
    # every metric input is in the record: RCI and the power without the static weight, recomputed
    row = pd.read_csv(out / "metrics.csv").set_index("scenario").loc["bump_20kmh"]
    df = pd.read_csv(out / "runs" / case / "result.csv").set_index("time")
    m = compute_metrics(df, window=(row["window_start"], row["window_end"]))
    assert m["rci"] == pytest.approx(row["rci"], rel=1e-12)
    sel = (df.index >= row["window_start"]) & (df.index <= row["window_end"])
    static = {"fl": "front", "fr": "front", "rl": "rear", "rr": "rear"}
    p_dyn = sum((df[f"plant.actuator_force_{c}"] - df[f"plant.static_load_{s}"]) * df[f"plant.stroke_rate_{c}"]
                for c, s in static.items())
    assert np.abs(p_dyn[sel]).max() == pytest.approx(row["power_dyn_peak"], rel=1e-12)
    p = sum(df[f"plant.actuator_force_{c}"] * df[f"plant.stroke_rate_{c}"] for c in static)
    np.testing.assert_allclose(p, df["plant.actuator_power"], rtol=1e-9, atol=1e-6)
    assert {"plant.road_front_left", "plant.cabin_warp", "controller.uC_heave"} <= set(df.columns)
    # the system file of the folder reruns the case bit for bit
    proc = _cosim("run", f"systems/{case}.toml", "--out", str(tmp_path / "again"), "--quiet", cwd=out)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "again" / "result.csv").read_bytes() == (out / "runs" / case / "result.csv").read_bytes()


def test_claims_side_by_side(tmp_path):
    from scenarios.report import CHANGES, comparison_lines, write_comparison

    a = Report(out=tmp_path / "rigid", command="test", cab_model="rigid")
    b = Report(out=tmp_path / "warp", command="test", cab_model="warp")
    a.claims = cl.check_claims(_metrics_for_all_claims())
    r = _metrics_for_all_claims()
    r[("bump_20kmh", "active_ds4000")]["rci"] = 0.50
    b.claims = cl.check_claims(r)
    lines = comparison_lines({"rigid": a, "warp": b})
    row = next(line for line in lines if line.startswith("| 2 |"))
    assert "✅ pass" in row and "❌ **missed**" in row
    assert row.endswith(CHANGES.get("2", {}).get(("PASS", "MISS"), "verdict changed; not explained yet") + " |")
    assert next(line for line in lines if line.startswith("| 8a |")).endswith("identical to the printed digits |")
    path = write_comparison(tmp_path, {"rigid": a, "warp": b})
    assert "rigid: 16 of 16 bands met; warp: 15 of 16" in path.read_text()
    data = json.loads((tmp_path / "comparison.json").read_text())
    assert {d["id"]: d["warp"]["verdict"] for d in data}["2"] == "MISS"
