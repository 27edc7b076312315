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
    assert "4 runs on 2 worker processes" in runs["2"][0].stderr and "dashboard" in runs["2"][0].stderr
    assert "worker processes" not in runs["1"][0].stderr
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
