"""The paper's scenarios on another tool's plant: `cosim scenario NAME --plant FMU --mapping M`.

Runs the bump with our plant and with the third-party plants (examples/thirdparty/) and checks that
the table puts them side by side, that the other plant's numbers are its own (recomputed from its
result file), and that metrics it cannot give say why instead of staying empty.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import cosim_cli, load_module as _load
from scenarios.metrics import stroke_contacts, unavailable_metrics

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
MAPPING = TP / "pythonfmu_plant_mapping.toml"



@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    return _load("thirdparty_build_swap", TP / "build.py").build_all(tmp_path_factory.mktemp("swap_fmus"))


def _row(stdout: str, label: str) -> list[str]:
    line = next(line for line in stdout.splitlines() if line.strip().startswith(label))
    return re.split(r"\s{2,}", line.strip())[1:]


def test_bump_on_the_pythonfmu_plant_next_to_ours(fmus, tmp_path):
    out = tmp_path / "out"
    proc = cosim_cli("scenario", "bump_20kmh", "--plant", str(fmus["pythonfmu"]), "--mapping", str(MAPPING),
                     "--config", "air", "--config", "active_ds4000", "--out", str(out), "--quiet", timeout=900)
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "ours: air" in proc.stdout and "ours: active_ds4000" in proc.stdout and "CabPlantPy (active_ds4000)" in proc.stdout
    ours_air, ours_active, theirs = (float(x) for x in _row(proc.stdout, "RCI"))
    assert ours_active == pytest.approx(0.3773, abs=1e-4)       # the README's number for our plant
    # the other plant's RCI is computed from its own result, the same way as ours
    from scenarios.definitions import SCENARIOS
    from scenarios.metrics import compute_metrics
    df = pd.read_csv(out / "plant" / "runs" / "bump_20kmh_active_ds4000" / "result.csv")
    assert compute_metrics(df, window=SCENARIOS["bump_20kmh"].window)["rci"] == pytest.approx(theirs, abs=1e-4)
    assert 0.2 < theirs < ours_air                               # the reduced plant, actively controlled
    # no bump-stop forces in that plant: contacts from the strokes against the mapping's free travel
    assert _row(proc.stdout, "stop contacts")[-1] == "0"
    assert "counted as |stroke| > free_travel = 40 mm (mapping)" in proc.stdout
    text = (out / "comparison.md").read_text()
    assert "| RCI [m/s²] |" in text and (out / "swap_bump_20kmh.png").stat().st_size > 10_000
    assert (out / "ours" / "report.md").exists() and "rci" in pd.read_csv(out / "plant" / "metrics.csv").columns
    # the other plant's system file is ours with only the plant changed
    import tomllib
    theirs_sys = tomllib.loads((out / "systems" / "bump_20kmh_active_ds4000.toml").read_text())
    ours_sys = tomllib.loads((ROOT / "scenarios" / "systems" / "bump_20kmh_active_ds4000.toml").read_text())
    assert theirs_sys["connections"] == ours_sys["connections"] and theirs_sys["experiment"] == ours_sys["experiment"]
    assert theirs_sys["components"]["controller"] == ours_sys["components"]["controller"]
    assert theirs_sys["components"]["plant"]["mapping"] == str(MAPPING)


def test_model_exchange_plant_without_mapping_marks_what_it_lacks(fmus, tmp_path):
    proc = cosim_cli("scenario", "bump_20kmh", "--plant", str(fmus["casadi"]), "--solver", "rk4", "--solver-step",
                     "0.001", "--config", "active_ds4000", "--stop-time", "6", "--out", str(tmp_path / "o"),
                     "--quiet", timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert _row(proc.stdout, "stop contacts")[-1] == "n/a (no bump-stop force output)"
    assert "give free_travel (m) in its mapping's [properties]" in proc.stdout
    assert "the mapping does not say who carries the cab's weight" in proc.stdout


def test_a_plant_with_mapping_problems_is_refused_before_any_run(fmus, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(MAPPING.read_text().replace('stroke_fr = "defl_2"', 'stroke_fr = "defl_1"'))
    proc = cosim_cli("scenario", "bump_20kmh", "--plant", str(fmus["pythonfmu"]), "--mapping", str(bad),
                     "--out", str(tmp_path / "o"), "--quiet")
    assert proc.returncode == 2 and proc.stderr.startswith("error: CabPlantPy.fmu: 1 mapping problem(s), the first: "
                                                            "'defl_1' plays 'stroke_fl' and 'stroke_fr'")
    assert not (tmp_path / "o").exists()


def test_mapping_without_plant_is_an_error(tmp_path):
    proc = cosim_cli("scenario", "bump_20kmh", "--mapping", str(MAPPING), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "--mapping belongs to --plant FMU" in proc.stderr


def test_unavailable_metrics_say_which_output_is_missing():
    cols = ["plant.driver_accel_z", "plant.stroke_fl", "plant.stroke_fr"]
    na = unavailable_metrics(cols)
    assert na["bumpstop"] == "n/a (no bump-stop force output)" and na["power"] == "n/a (no actuator power output)"
    assert "rci" not in na and "stroke" not in na
    assert "bumpstop" not in unavailable_metrics(cols, free_travel=0.04)   # counted from the strokes instead


def test_stroke_contacts_against_the_free_travel():
    t = np.arange(0.0, 1.0, 0.001)
    s = {"fl": 0.05 * np.sin(2 * np.pi * 2 * t), "fr": np.zeros_like(t)}    # +-50 mm, twice a second
    count, duration = stroke_contacts(t, s, 0.04)
    assert count == 4                                      # two peaks and two troughs beyond 40 mm
    assert duration == pytest.approx((np.pi - 2 * np.arcsin(0.8)) / np.pi, abs=3e-3)   # 4 lobes of (pi - 2 asin 0.8) / (4 pi) s
