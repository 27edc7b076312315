"""`cosim scenario` / `cosim report --jobs N` run their cases on the sweep engine, with identical results."""

from __future__ import annotations

from conftest import cosim_cli


def _csvs(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*.csv"))}


def test_parallel_cases_write_byte_identical_results(tmp_path):
    runs = {}
    for jobs in ("1", "2"):
        out = tmp_path / f"jobs{jobs}"
        proc = cosim_cli("scenario", "bump_20kmh", "--stop-time", "6", "--jobs", jobs, "--out", str(out),
                         timeout=900)
        assert proc.returncode == 0, proc.stderr
        runs[jobs] = (proc, _csvs(out))
    sequential, parallel = runs["1"][1], runs["2"][1]
    assert "4 runs in this process and 1 worker process" in runs["2"][0].stderr and "dashboard" in runs["2"][0].stderr
    assert "worker process" not in runs["1"][0].stderr
    names = {str(p) for p in sequential}
    assert {"metrics.csv", "runs/bump_20kmh_air/result.csv", "runs/bump_20kmh_active_ds4000/result.csv"} <= names
    assert sequential.keys() == parallel.keys()
    for name in sequential:
        assert sequential[name] == parallel[name], name   # byte for byte: every result CSV and metrics.csv
    # the console summary is the same too (RCI per configuration, claims)
    pick = lambda text: [ln for ln in text.splitlines() if "RCI" in ln and "vs air" in ln]  # noqa: E731
    assert pick(runs["1"][0].stdout) == pick(runs["2"][0].stdout) and pick(runs["1"][0].stdout)


def test_jobs_must_be_positive(tmp_path):
    proc = cosim_cli("scenario", "bump_20kmh", "--jobs", "0", "--out", str(tmp_path / "x"))
    assert proc.returncode == 2 and proc.stderr.strip().splitlines()[-1].startswith("error: --jobs 0"), proc.stderr


def test_the_default_starts_workers_only_for_enough_cases(tmp_path, monkeypatch):
    """Without --jobs: one worker per core, but none for a handful of cases (a cluster's start would cost more
    than the workers save); the full report's 44 cases get every core of this machine."""
    from cosim.sweep import engine
    from scenarios import report

    monkeypatch.setattr(engine, "default_workers", lambda: 4)
    assert [report.default_jobs(n) for n in (1, 4, 15, 16, 24, 44, 200)] == [1, 1, 1, 2, 3, 4, 4]
    proc = cosim_cli("scenario", "bump_20kmh", "--stop-time", "2", "--out", str(tmp_path / "x"))
    assert proc.returncode == 0 and "worker process" not in proc.stderr, proc.stderr   # 4 cases: in-process


def _report_files(root):
    """Every file of a report folder by relative path, report.md without its Generated line (time, command);
    a run's JSON sidecar only by name (it records its folder, the time and the wall time)."""
    files = {p.relative_to(root): p.read_bytes() if p.name != "result.json" else b""
             for p in sorted(root.rglob("*")) if p.is_file()}
    md = files.pop(next(p for p in files if str(p) == "report.md")).decode().splitlines()
    return files, [line for line in md if not line.startswith("Generated ")]


def test_parallel_report_writes_the_same_folder_figures_included(tmp_path):
    """--jobs 2 draws the figures as engine tasks on the cluster the cases ran on: same PNGs byte for byte,
    same report.md, metrics.csv, claims.json and result CSVs as --jobs 1."""
    from scenarios.figures import FIGURES

    folders = {}
    for jobs in ("1", "2"):
        out = tmp_path / f"jobs{jobs}"
        proc = cosim_cli("report", "--scenario", "bump_20kmh,io_small", "--config", "air,active_ds4000",
                         "--stop-time", "6", "--jobs", jobs, "--quiet", "--out", str(out), timeout=600)
        assert proc.returncode == 0, proc.stderr
        folders[jobs] = _report_files(out)
    (files1, md1), (files2, md2) = folders["1"], folders["2"]
    pngs = {str(p) for p in files1 if p.suffix == ".png"}
    assert pngs == {"fig2_io_test.png", *next(f.files for f in FIGURES if ("bump_20kmh", "air") in f.cases)}
    assert {"metrics.csv", "claims.json", "runs/io_small_active_ds4000/result.csv"} <= {str(p) for p in files1}
    assert files1.keys() == files2.keys()
    for name in files1:
        assert files1[name] == files2[name], name
    assert md1 == md2 and any("fig3_bump_20kmh_heave.png" in line for line in md1)


class _InProcessEngine:
    """What all_figures needs of an Engine: map yielding (index, value or exception), out of order."""

    def map(self, fn, calls, names=None, scatter=False, local=False):
        calls = list(calls)
        for i in reversed(range(len(calls))):
            try:
                yield i, fn(*calls[i])
            except Exception as exc:  # noqa: BLE001 - as the engine does
                yield i, exc


def test_figures_as_tasks_keep_the_table_order_and_raise_a_failed_one(tmp_path):
    import numpy as np
    import pandas as pd
    import pytest

    from scenarios.figures import FIGURES, all_figures

    t = np.arange(0.0, 12.0, 0.01)
    frame = pd.DataFrame({f"plant.{n}": np.sin(t) for n in ("cabin_accel_z", "cabin_roll_accel",
                                                             "cabin_pitch_accel", "cabin_pitch", "chassis_pitch")},
                         index=pd.Index(t, name="time"))
    runs = {("braking_85kmh", "air"): frame, ("io_small", "active_ds4000"): frame}
    here = all_figures(runs, {}, tmp_path / "here")
    there = all_figures(runs, {}, tmp_path / "there", engine=_InProcessEngine())
    assert [p.name for p in here] == [p.name for p in there] == ["fig2_io_test.png", "fig7_braking_85kmh_pitch.png"]
    assert all(a.read_bytes() == b.read_bytes() for a, b in zip(here, there, strict=True))
    assert all(p.name in {n for f in FIGURES for n in f.files} for p in here)
    runs[("braking_85kmh", "air")] = frame.assign(**{"plant.cabin_pitch": "not a number"})
    with pytest.raises(TypeError):
        all_figures(runs, {}, tmp_path / "broken", engine=_InProcessEngine())


def test_parallel_report_lists_failed_runs(tmp_path):
    """On the shared engine too, a run that fails is listed in report.md (here: no system files at all)."""
    from scenarios.report import run_report

    report = run_report(tmp_path / "out", ["bump_20kmh"], ["air", "steel"], quiet=True,
                        systems_dir=tmp_path / "nowhere", jobs=2)
    assert set(report.failed) == {("bump_20kmh", "air"), ("bump_20kmh", "steel")} and not report.figures
    text = (tmp_path / "out" / "report.md").read_text()
    assert "### Runs that failed" in text and "`bump_20kmh` / `steel`: " in text and "system file not found" in text


def test_both_cab_models_share_one_cluster_with_the_same_results(tmp_path):
    """--cab both with --jobs 2: one cluster start for the two reports, and the files of --jobs 1."""
    runs = {}
    for jobs in ("1", "2"):
        out = tmp_path / f"jobs{jobs}"
        proc = cosim_cli("scenario", "bump_20kmh", "--config", "air,active_ds4000", "--stop-time", "2", "--cab", "both",
                         "--jobs", jobs, "--out", str(out), timeout=900)
        assert proc.returncode == 0, proc.stderr
        runs[jobs] = (proc, _csvs(out))
    assert runs["2"][0].stderr.count("dask: local cluster") == 1, runs["2"][0].stderr
    assert "dask" not in runs["1"][0].stderr
    first, second = runs["1"][1], runs["2"][1]
    assert {"rigid/metrics.csv", "warp/metrics.csv", "warp/runs/bump_20kmh_air/result.csv"} <= {str(p) for p in first}
    assert first.keys() == second.keys() and all(first[k] == second[k] for k in first)
