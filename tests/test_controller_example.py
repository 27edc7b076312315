"""The example system controller/examples/braking.toml through the installed ``cosim`` CLI, as a user runs it."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "controller" / "examples" / "braking.toml"


def cosim_cli(*args):
    exe = shutil.which("cosim")
    cmd = [exe, *args] if exe else [sys.executable, "-m", "cosim", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def test_braking_example_runs_and_cabin_follows_chassis(tmp_path):
    res = cosim_cli("run", str(EXAMPLE), "--out", str(tmp_path), "--quiet")
    assert res.returncode == 0, res.stderr
    df = pd.read_csv(tmp_path / "result.csv").set_index("time")
    rel = (df["plant.cabin_pitch"] - df["plant.chassis_pitch"]).to_numpy()
    assert df["plant.chassis_pitch"].iloc[-1] > 0.01          # braking pitches the chassis nose-down
    assert abs(rel[-1]) < 1e-4 and np.max(np.abs(rel)) > 1e-3
    forces = df[[f"ctl.force_cmd_{c}" for c in ("fl", "fr", "rl", "rr")]].iloc[0].to_numpy()
    assert forces.sum() == pytest.approx(1300 * 9.81, rel=1e-9)   # option (a): the actuators carry m g
    assert forces[0] > 3494.8 + 1000 and forces[2] < 2881.7 - 1000  # braking from t = 0: nose-up feed-forward


@pytest.mark.parametrize("step", ["0.002", "0.0005"])
def test_wrong_communication_step_is_a_clear_error(tmp_path, step):
    res = cosim_cli("run", str(EXAMPLE), "--out", str(tmp_path), "--quiet", "--step", step, "--stop-time", "0.1")
    assert res.returncode == 2
    msg = res.stdout + res.stderr
    assert "ctl" in msg and ("sample_time" in msg or "integer multiple" in msg), msg
    assert "Traceback" not in msg
