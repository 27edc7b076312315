"""A real Dask cluster on localhost: `dask scheduler` and two `dask worker` processes, joined with --scheduler.

The table must equal the LocalCluster one and single `cosim run`s of the same values. The workers
run in another directory with their own FMU cache, and the study's files reach them by content hash.
"""

from __future__ import annotations

import hashlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import cosim
from conftest import ROOT, cosim_cli

BUMP = ROOT / "scenarios" / "systems" / "bump_20kmh_active_ds4000.toml"
STUDY = """
[study]
name = "cluster"
metrics = ["rci", "strokes", "final"]
[set]
"experiment.stop" = 5.5
[[vary]]
name = "plant.active_damper_rate"
values = [1000.0, 4000.0]
[[vary]]
name = "controller.d_z"
values = [20000.0, 35000.0]
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask(*args: str, cwd: Path, env: dict) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "dask", *args]   # this interpreter's dask, so the workers import this cosim
    return subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


@pytest.fixture()
def cluster(tmp_path):
    """A scheduler and two single-threaded workers on free ports; always torn down."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    elsewhere = tmp_path / "workers"
    elsewhere.mkdir()
    env = {**os.environ, "COSIM_SWEEP_CACHE": str(elsewhere / "cache")}
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard", cwd=elsewhere, env=env)]
    try:
        from distributed import Client
        deadline = time.monotonic() + 120
        client = None
        while client is None:
            try:
                client = Client(address, timeout=5)
            except OSError:
                assert time.monotonic() < deadline and procs[0].poll() is None, procs[0].stderr.read()
                time.sleep(0.5)
        for n in (1, 2):
            procs.append(_dask("worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                               "--name", f"w{n}", cwd=elsewhere, env=env))
        client.wait_for_workers(2, timeout=180)
        client.close()
        yield address, elsewhere / "cache"
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


def _comparable(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=["wall_time_s", "stepping_time_s", "metrics_time_s"])


def test_existing_cluster_gives_the_local_table_and_single_runs(cluster, tmp_path):
    address, worker_cache = cluster
    (tmp_path / "study.toml").write_text(STUDY)
    remote = cosim_cli("sweep", str(BUMP), "study.toml", "--scheduler", address, "--out", "remote", cwd=tmp_path,
                       timeout=900)
    assert remote.returncode == 0, remote.stderr
    assert f"scheduler {address}, 2 workers" in remote.stderr, remote.stderr
    local = cosim_cli("sweep", str(BUMP), "study.toml", "--workers", "2", "--out", "local", cwd=tmp_path, timeout=900)
    assert local.returncode == 0, local.stderr
    a = pd.read_parquet(tmp_path / "remote" / "results.parquet")
    b = pd.read_parquet(tmp_path / "local" / "results.parquet")
    assert (a["status"] == "ok").all(), a["error"]
    pd.testing.assert_frame_equal(_comparable(a), _comparable(b))
    # the FMUs reached the remote workers by content hash, into their own cache
    plant = cosim.load_system(BUMP).spec.components["plant"].resolve_path()
    digest = hashlib.sha256(plant.read_bytes()).hexdigest()[:32]
    assert (worker_cache / "files" / f"{digest}.fmu").read_bytes() == plant.read_bytes()
    # and each row is what a single `cosim run` of its values gives
    for _, row in a.iterrows():
        out = tmp_path / f"single{row['run']}"
        proc = cosim_cli("run", str(BUMP), "--stop-time", "5.5", "--quiet", "--out", str(out),
                         "--set", f"plant.active_damper_rate={row['plant.active_damper_rate']!r}",
                         "--set", f"controller.d_z={row['controller.d_z']!r}")
        assert proc.returncode == 0, proc.stderr
        single = cosim.read_result_csv(out / "result.csv")
        assert row["final.plant.stroke_fl"] == single["plant.stroke_fl"].iloc[-1]
        assert row["stroke_peak_fl"] == single.loc[4.0:, "plant.stroke_fl"].abs().max()
