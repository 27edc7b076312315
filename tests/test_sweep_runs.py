"""Sweeps on a real local Dask cluster: results equal single `cosim run`s, failures are rows, resuming.

The systems are real FMUs: the example oscillator (pythonfmu FMI 2 + pythonfmu3 FMI 3), the faulty
test FMUs (error status, NaN output, crashes in an isolated process and in-process), and the cabin
bump scenario (our plant and controller, C).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import cosim
from conftest import EXAMPLE, ROOT, TEST_FMUS, cosim_cli

BUMP = ROOT / "scenarios" / "systems" / "bump_20kmh_active_ds4000.toml"
STUDY = """
[study]
name = "osc"
metrics = ["final", "summary"]

[[vary]]
name = "position.x0"
values = [0.5, 2.0]

[[vary]]
name = "velocity.omega"
values = [3.0, 6.283185307179586]

[[vary]]
name = "experiment.stop"
values = [0.5]
"""


def _drop_times(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=["wall_time_s", "stepping_time_s", "metrics_time_s"])


def _single_run(system: Path, out: Path, values: dict) -> pd.DataFrame:
    args = ["run", str(system), "--out", str(out), "--quiet"]
    for name, value in values.items():
        if name == "experiment.stop":
            args += ["--stop-time", repr(value)]
        else:
            args += ["--set", f"{name}={value!r}"]
    proc = cosim_cli(*args)
    assert proc.returncode == 0, proc.stderr
    return cosim.read_result_csv(out / "result.csv")


def test_sweep_equals_single_cosim_runs(oscillator_dir, tmp_path):
    (tmp_path / "study.toml").write_text(STUDY)
    df = cosim.sweep(oscillator_dir / "system.toml", tmp_path / "study.toml", workers=2, out=tmp_path / "out")
    assert list(df["run"]) == [0, 1, 2, 3] and (df["status"] == "ok").all(), df[["status", "error"]]
    assert list(df.columns[:4]) == ["run", "position.x0", "velocity.omega", "experiment.stop"]
    for _, row in df.iterrows():
        values = {k: row[k] for k in ("position.x0", "velocity.omega", "experiment.stop")}
        single = _single_run(oscillator_dir / "system.toml", tmp_path / f"single{row['run']}", values)
        assert single.index[-1] == 0.5
        assert row["final.position.x"] == single["position.x"].iloc[-1]     # bit for bit
        assert row["final.velocity.v"] == single["velocity.v"].iloc[-1]
        assert row["position.x.max"] == single["position.x"].max()
        assert row["position.x.rms"] == pytest.approx(((single["position.x"] ** 2).mean()) ** 0.5, rel=1e-15)
    # physics: x(0) = x0 scales the whole solution of the linear oscillator
    a, b = df.iloc[0], df.iloc[2]   # x0 = 0.5 and 2.0, same omega
    assert b["final.position.x"] == pytest.approx(4 * a["final.position.x"], rel=1e-12)
    # the table on disk is the returned one, in Parquet and CSV
    disk = pd.read_parquet(tmp_path / "out" / "results.parquet")
    pd.testing.assert_frame_equal(disk, df)
    csv = pd.read_csv(tmp_path / "out" / "results.csv", keep_default_na=False, na_values=[""])
    assert list(csv.columns) == list(df.columns) and len(csv) == 4
    assert df["key"].str.len().eq(32).all() and df["key"].nunique() == 4


def test_run_keys_follow_content_not_paths(oscillator_dir, tmp_path):
    from cosim.sweep.driver import Session
    from cosim.sweep.study import study_from_data
    import tomllib

    study = study_from_data(tomllib.loads(STUDY))
    moved = tmp_path / "moved"
    shutil.copytree(oscillator_dir, moved)
    with Session(oscillator_dir / "system.toml", study) as a, Session(moved / "system.toml", study) as b:
        assert a.keys(study.points) == b.keys(study.points)
    (moved / "system.toml").write_text((moved / "system.toml").read_text().replace("interval = 0.01",
                                                                                     "interval = 0.02"))
    with Session(moved / "system.toml", study) as c, Session(oscillator_dir / "system.toml", study) as a:
        assert not set(c.keys(study.points)) & set(a.keys(study.points))


def test_a_sessions_scratch_folder_is_marked_for_the_stale_cleanup(oscillator_dir):
    """A killed sweep leaves its folder behind; the owner marker lets a later cosim process remove it."""
    import json
    import tomllib

    from cosim.fmu import OWNER_MARKER
    from cosim.sweep.driver import Session
    from cosim.sweep.study import study_from_data

    with Session(oscillator_dir / "system.toml", study_from_data(tomllib.loads(STUDY))) as session:
        folder = session._tmp
        assert folder.name.startswith("cosim-sweep-base-")
        assert json.loads((folder / OWNER_MARKER).read_text())["pid"] == os.getpid()
    assert not folder.exists()


# ---------------------------------------------------------------------------------------------
# failing runs are rows
# ---------------------------------------------------------------------------------------------

FAILING_SYSTEM = """
[experiment]
stop = 1.0
step = 0.01
max_steps = 500

[components.bad]
fmu = "faulty.fmu"
parameters = {{ fail_time = 1e9, mode = 0 }}

[components.crash]
fmu = "crashy.fmu"
{isolate}
parameters = {{ fail_time = 1e9, mode = 0 }}

[[connections]]
from = "bad.y"
to = "crash.u"

[outputs]
variables = ["bad.y", "crash.y"]
"""

POINTS = [  # (bad.fail_time, bad.mode, crash.fail_time, crash.mode, experiment.stop) -> words in the error
    ((1e9, 0, 1e9, 0, 1.0), ""),
    ((0.5, 0, 1e9, 0, 1.0), "deliberate failure"),                     # the FMU returns an error status
    ((0.5, 1, 1e9, 0, 1.0), "output bad.y became nan at t=0.51 s"),    # NaN output
    ((1e9, 0, 0.5, 0, 1.0), "crashed with SIGSEGV"),                   # the isolated FMU segfaults
    ((1e9, 0, 1e9, 0, 10.0), "max_steps"),                             # the step-limit guard refuses
    ((1e9, 0, 1e9, 0, 0.5), ""),
]


@pytest.fixture(scope="module")
def crashy_fmu(tmp_path_factory) -> Path:
    dest = tmp_path_factory.mktemp("crashy")
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(TEST_FMUS / "crashy.py"), "-d", str(dest)],
                   check=True, stdout=subprocess.DEVNULL)
    return dest / "crashy.fmu"


def _failing_dir(tmp_path: Path, third_party_fmus, crashy_fmu: Path, isolate: bool) -> Path:
    d = tmp_path / ("iso" if isolate else "inproc")
    d.mkdir()
    shutil.copy(third_party_fmus["faulty"], d / "faulty.fmu")
    shutil.copy(crashy_fmu, d / "crashy.fmu")
    (d / "system.toml").write_text(FAILING_SYSTEM.format(isolate="isolate = true\ntimeout = 30.0" if isolate else ""))
    return d


def _list_study(points: list[tuple]) -> str:
    names = ["bad.fail_time", "bad.mode", "crash.fail_time", "crash.mode", "experiment.stop"]
    text = '[study]\nmetrics = ["final"]\n[design]\ntype = "list"\n'
    for p in points:
        text += "[[design.points]]\n" + "".join(f'"{n}" = {v!r}\n' for n, v in zip(names, p, strict=True))
    return text


def test_each_kind_of_failure_is_a_row_and_the_sweep_goes_on(tmp_path, third_party_fmus, crashy_fmu):
    d = _failing_dir(tmp_path, third_party_fmus, crashy_fmu, isolate=True)
    (d / "study.toml").write_text(_list_study([p for p, _ in POINTS]))
    proc = cosim_cli("sweep", "system.toml", "study.toml", "--workers", "2", "--out", "out", cwd=d, timeout=600)
    assert proc.returncode == 0, proc.stderr
    df = pd.read_parquet(d / "out" / "results.parquet")
    assert len(df) == len(POINTS)
    for (_, words), (_, row) in zip(POINTS, df.iterrows(), strict=True):
        if words:
            assert row["status"] == "failed" and words in row["error"], (words, row["error"])
            assert "\n" not in row["error"]
        else:
            assert row["status"] == "ok" and row["error"] == "", row["error"]
            assert row["final.bad.y"] == pytest.approx(row["experiment.stop"])   # y = u + t, u = 0
    assert f"{len(POINTS)} of {len(POINTS)} runs done, 4 failed" in proc.stderr
    # --strict turns failed rows into exit 1 (everything is already done: nothing runs again)
    again = cosim_cli("sweep", "system.toml", "study.toml", "--out", "out", "--strict", cwd=d, timeout=300)
    assert again.returncode == 1 and "6 already done" in again.stderr, again.stderr


def test_an_fmu_that_crashes_its_worker_is_a_row(tmp_path, third_party_fmus, crashy_fmu):
    d = _failing_dir(tmp_path, third_party_fmus, crashy_fmu, isolate=False)
    study = _list_study([(1e9, 0, 0.5, 0, 1.0), (1e9, 0, 1e9, 0, 1.0)])
    df = cosim.sweep(d / "system.toml", _toml(study), workers=1)
    assert list(df["status"]) == ["failed", "ok"], df[["status", "error"]]
    assert "worker process died" in df["error"][0] and "isolate = true" in df["error"][0]


def test_a_crash_inside_a_batch_fails_that_run_only(tmp_path, third_party_fmus, crashy_fmu, monkeypatch):
    """Runs travel in batches; a batch whose worker dies is re-run one run per task, so the runs around
    the crashing one keep their results."""
    from cosim.sweep import driver
    monkeypatch.setattr(driver, "TASKS_PER_WORKER", 1)   # 6 runs on 1 worker: one batch of 6
    assert driver.batch_size(6, 1) == 6
    d = _failing_dir(tmp_path, third_party_fmus, crashy_fmu, isolate=False)
    fine, crash = (1e9, 0, 1e9, 0, 1.0), (1e9, 0, 0.5, 0, 1.0)
    df = cosim.sweep(d / "system.toml", _toml(_list_study([fine, fine, crash, fine, fine, fine])), workers=1)
    assert list(df["status"]) == ["ok", "ok", "failed", "ok", "ok", "ok"], df[["status", "error"]]
    assert "worker process died" in df["error"][2]
    assert (df.loc[df["status"] == "ok", "final.bad.y"] == 1.0).all()


def _toml(text: str) -> dict:
    import tomllib
    return tomllib.loads(text)


# ---------------------------------------------------------------------------------------------
# resuming, interrupting
# ---------------------------------------------------------------------------------------------

SLOW_STUDY = """
[study]
name = "slow"
metrics = ["final"]
[[vary]]
name = "position.x0"
range = [0.1, 1.2]
count = 12
[[vary]]
name = "experiment.stop"
values = [20.0]
"""   # ~0.3 s a run: the signal arrives with most runs still to do (at 2 s they all ended before it)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_interrupt_keeps_what_is_done_and_the_rerun_does_the_rest(oscillator_dir, tmp_path, sig):
    (tmp_path / "study.toml").write_text(SLOW_STUDY)
    exe = shutil.which("cosim") or sys.executable
    cmd = ([exe] if exe.endswith("cosim") else [exe, "-m", "cosim"]) + [
        "sweep", str(oscillator_dir / "system.toml"), "study.toml", "--workers", "1", "--out", "out"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    journal = tmp_path / "out" / "journal.jsonl"
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and len(journal.read_text().splitlines()) >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        os.kill(proc.pid, sig)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, (proc.returncode, err)
    assert "Traceback" not in err, err
    assert "interrupted:" in err and "run the same command again" in err, err
    first = pd.read_parquet(tmp_path / "out" / "results.parquet")
    done = len(first)
    assert 2 <= done < 12 and (first["status"] == "ok").all()
    rerun = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    assert f"12 runs (grid), {done} already done" in rerun.stderr, rerun.stderr
    full = pd.read_parquet(tmp_path / "out" / "results.parquet")
    assert list(full["run"]) == list(range(12)) and (full["status"] == "ok").all()
    again = full[full["run"].isin(first["run"])].reset_index(drop=True)
    pd.testing.assert_frame_equal(_drop_times(again), _drop_times(first).reset_index(drop=True))
    # the journal has each run once: nothing finished was run again
    assert len((tmp_path / "out" / "journal.jsonl").read_text().splitlines()) == 12


# ---------------------------------------------------------------------------------------------
# the cabin: FMU reuse on the workers, the scenario generator, the cabin metrics
# ---------------------------------------------------------------------------------------------


def test_reused_fmus_give_the_same_table_as_fresh_ones(tmp_path):
    study = {"study": {"metrics": ["rci", "strokes", "bumpstops", "power"]}, "set": {"experiment.stop": 6.0},
             "vary": [{"name": "plant.active_damper_rate", "values": [0.0, 4000.0]}]}
    reused = cosim.sweep(BUMP, study, workers=1)
    fresh = cosim.sweep(BUMP, {**study, "study": {**study["study"], "reuse_fmus": False}}, workers=1)
    assert (reused["status"] == "ok").all(), reused["error"]
    pd.testing.assert_frame_equal(_drop_times(reused).drop(columns="key"), _drop_times(fresh).drop(columns="key"))
    assert reused["rci"][0] > reused["rci"][1] > 0   # the active damper lowers the bump's RCI
    assert reused["bumpstop_contacts"][0] >= 1 and reused["bumpstop_contacts"][1] == 0


def test_metric_functions_that_ask_for_arrays_get_them_and_the_same_numbers(tmp_path):
    """The cabin metrics read a run as ``ResultArrays`` in a sweep (no DataFrame made); from the run's
    DataFrame they give the very same numbers. A metric function that does not ask gets the DataFrame."""
    from cosim.results.result import ResultArrays
    from cosim.sweep.plugins import RunInfo, takes_arrays
    from cosim.sweep.worker import _Tables
    import scenarios.study as study

    assert all(takes_arrays(f) for f in (study.cabin, study.rci, study.strokes, study.bumpstops, study.attitude,
                                         study.power))
    system = cosim.load_system(BUMP)
    system.set("plant.active_damper_rate", 1500.0)
    result = system.run(stop_time=7.0)
    tables = _Tables(result)
    assert isinstance(tables.for_metric(study.cabin), ResultArrays)
    info = RunInfo(values={}, system_name=BUMP.stem)
    from_arrays = study.cabin(tables.for_metric(study.cabin), info)
    df = tables.for_metric(lambda result, run: {})   # a function that does not ask for arrays
    assert isinstance(df, pd.DataFrame)
    from_frame = study.cabin(df, info)
    assert from_arrays == from_frame and from_arrays["rci"] > 0 and "bumpstop_contacts" in from_arrays
    # a result whose rows the DataFrame took, or one on disk: the DataFrame, for every metric function
    assert isinstance(_Tables(result).for_metric(study.cabin), pd.DataFrame)


def test_the_generic_metrics_give_the_same_numbers_from_arrays_and_from_the_frame():
    """``final`` and ``summary`` read a sweep's arrays; integer columns included, the very same floats as from
    the run's DataFrame."""
    from cosim.sweep.plugins import RunInfo, final_values, summary, takes_arrays

    assert takes_arrays(final_values) and takes_arrays(summary)
    comp = cosim.PythonComponent("c", outputs={"y": 0.0, "n": 0},
                                 step=lambda t, h, inputs, state: {"y": (t + h) ** 2 / 3, "n": round((t + h) / h)})
    result = cosim.System.from_components([comp], stop=1.0, step=0.01).run()
    arrays = result.arrays()
    assert arrays is not None
    info = RunInfo(values={})
    from_arrays = (final_values(arrays, info), summary(arrays, info))
    df = result.df
    assert df["c.n"].dtype.kind == "i"
    assert from_arrays == (final_values(df, info), summary(df, info)) and len(from_arrays[1]) == 4 * len(df.columns)


def test_worker_keeps_one_extraction_per_fmu(tmp_path):
    """Run several points in one worker process and count extractions (the cache, not a claim)."""
    import tomllib

    from cosim.sweep.driver import Session
    from cosim.sweep.engine import Engine
    from cosim.sweep.study import study_from_data
    from cosim.sweep.worker import worker_stats

    study = study_from_data(tomllib.loads('[set]\n"experiment.stop" = 0.5\n[[vary]]\nname = '
                                          '"plant.active_damper_rate"\nvalues = [0.0, 1000.0, 2000.0, 3000.0]\n'))
    with Engine(workers=1, quiet=True) as engine:
        session = Session(BUMP, study, engine=engine)
        df = session.evaluate(study.points)
        stats = list(engine.client.run(worker_stats).values())[0]
        session.close()
    assert (df["status"] == "ok").all(), df["error"]
    assert stats["extractions"] == 2 and stats["reused_opens"] == 2 * 4 - 2, stats   # plant + controller


def test_the_extractions_of_gone_workers_are_removed_and_only_those(tmp_path):
    """Each worker process extracts into ``<hash>-<pid>``; the next worker removes those of dead processes."""
    from cosim.sweep import worker

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    folder = tmp_path / "unzipped"
    gone, alive, mine, other = (folder / f"abc-{dead.pid}", folder / f"abc-{os.getppid()}",
                                folder / f"abc-{os.getpid()}", folder / "notes")
    for d in (gone, alive, mine, other):
        d.mkdir(parents=True)
    worker._remove_dead_extractions(folder)
    assert not gone.exists() and alive.exists() and mine.exists() and other.exists()


def test_generator_study_runs_the_paper_case_at_its_nominal_inputs(tmp_path):
    from scenarios.study import cabin_scenarios

    path = cabin_scenarios.generate({"scenario": "bump_20kmh", "configuration": "active_ds4000"}, tmp_path)
    assert path.read_bytes() == BUMP.read_bytes()   # the committed file is what the generator writes
    generated = cosim.sweep(None, {
        "study": {"metrics": ["cabin"]}, "set": {"experiment.stop": 7.0},
        "scenario": {"generator": "cabin", "inputs": {"scenario": "bump_20kmh", "configuration": "active_ds4000"}},
        "vary": [{"name": "scenario.speed", "values": [20.0, 30.0]}]}, workers=2)
    direct = cosim.sweep(BUMP, {"study": {"metrics": ["cabin"]}, "set": {"experiment.stop": 7.0},
                                "design": {"type": "list", "points": [{"plant.active_damper_rate": 4000.0}]}},
                         workers=1)
    assert (generated["status"] == "ok").all(), generated["error"]
    assert generated["rci"][0] == direct["rci"][0]
    assert generated["rci"][1] != generated["rci"][0]   # another speed, another bump passage
    from scenarios.study import scenario_of
    fast, _ = scenario_of({"scenario": "bump_20kmh", "speed": 30.0})
    assert fast.window[1] < scenario_of({"scenario": "bump_20kmh"})[0].window[1]   # faster: passes sooner


def test_sweep_plot(oscillator_dir, tmp_path):
    (tmp_path / "study.toml").write_text(STUDY)
    proc = cosim_cli("sweep", str(oscillator_dir / "system.toml"), "study.toml", "--workers", "1", "--plot",
                     "--out", "out", cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    png = tmp_path / "out" / "plot.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert "dashboard: " in proc.stderr and "progress 100%" in proc.stderr


def test_keep_results_writes_each_run(oscillator_dir, tmp_path):
    (tmp_path / "study.toml").write_text(STUDY)
    df = cosim.sweep(oscillator_dir / "system.toml", tmp_path / "study.toml", workers=1,
                     keep_results=tmp_path / "runs")
    dirs = sorted((tmp_path / "runs").iterdir())
    assert len(dirs) == 4
    last = cosim.read_result_csv(dirs[3] / "result.csv")
    assert last["position.x"].iloc[-1] == df["final.position.x"][3]
    assert EXAMPLE.exists()


def test_a_generated_study_resumes_from_its_journal(tmp_path):
    """Run keys of a generator study name the generator and its inputs, not the temporary file it writes:
    the second call finds both runs in the journal and runs nothing."""
    study = {"study": {"metrics": ["final"]}, "set": {"experiment.stop": 0.2},
             "scenario": {"generator": "cabin", "inputs": {"scenario": "bump_20kmh", "configuration": "active_ds4000"}},
             "vary": [{"name": "scenario.speed", "values": [20.0, 30.0]}]}
    first = cosim.sweep(None, study, workers=1, out=tmp_path)
    again = cosim.sweep(None, study, workers=1, out=tmp_path)
    assert (first["status"] == "ok").all(), first["error"]
    assert len((tmp_path / "journal.jsonl").read_text().splitlines()) == 2
    pd.testing.assert_frame_equal(first, again)


def test_local_workers_keep_the_default_malloc_trimming():
    """Dask sets MALLOC_TRIM_THRESHOLD_=65536 for its workers: every freed result block then goes back to the
    system and the next run faults its pages in again (~1 ms of system time per run of the bump scenario).
    The local cluster of cosim leaves glibc's own thresholds, in the workers and in this process."""
    from cosim.sweep.engine import Engine

    before = os.environ.get("MALLOC_TRIM_THRESHOLD_")
    with Engine(workers=1, quiet=True) as engine:
        seen = set(engine.client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_")).values())
    assert seen == {before} and os.environ.get("MALLOC_TRIM_THRESHOLD_") == before, seen
