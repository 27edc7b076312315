"""The compiled stepping loop gives exactly what the Python loop gives: results, errors, partial CSVs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import cosim
from cosim import SimulationError

ROOT = Path(__file__).resolve().parents[1]


def run_both(system: Path, monkeypatch, tmp_path: Path, **kw):
    out = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("COSIM_KERNEL", flag)
        try:
            res = cosim.load_system(system).run(out=tmp_path / flag, **kw)
            out[flag] = (res, None)
        except SimulationError as exc:
            out[flag] = (None, exc)
    monkeypatch.delenv("COSIM_KERNEL")
    return out


@pytest.mark.parametrize("case", ["bump_20kmh_active_ds4000", "braking_85kmh_air", "dlc_sine_85kmh_active_ds0"])
def test_paper_scenarios_are_bit_identical(case, monkeypatch, tmp_path):
    out = run_both(ROOT / "scenarios" / "systems" / f"{case}.toml", monkeypatch, tmp_path, stop_time=6.0)
    (compiled, _), (python, _) = out["1"], out["0"]
    assert compiled.meta["stepping"] == "compiled" and python.meta["stepping"] == "python"
    assert compiled.csv_path.read_bytes() == python.csv_path.read_bytes()


def test_jacobi_multirate_fmi2_fmi3_loop_is_bit_identical(oscillator_dir, monkeypatch, tmp_path):
    text = (oscillator_dir / "system.toml").read_text().replace('fmu = "velocity.fmu"',
                                                               'fmu = "velocity.fmu"\nstep_multiple = 4')
    (oscillator_dir / "mr.toml").write_text(text)
    for alg in ("jacobi", "gauss-seidel"):
        out = run_both(oscillator_dir / "mr.toml", monkeypatch, tmp_path / alg, algorithm=alg)
        assert out["1"][0].meta["stepping"] == "compiled"
        assert out["1"][0].csv_path.read_bytes() == out["0"][0].csv_path.read_bytes()


@pytest.mark.parametrize("mode", [0, 1])
def test_failures_give_the_same_error_and_partial_csv(mode, third_party_fmus, monkeypatch, tmp_path):
    shutil.copy(third_party_fmus["faulty_real"], tmp_path / "f.fmu")
    (tmp_path / "in.csv").write_text("time,u\n0,0\n1,1\n")
    (tmp_path / "s.toml").write_text(f"""
[experiment]
stop = 1.0
step = 0.01
[components.f]
fmu = "f.fmu"
parameters = {{ fail_time = 0.5, mode = {mode} }}
[[inputs]]
file = "in.csv"
[inputs.map]
u = "f.u"
""")
    out = run_both(tmp_path / "s.toml", monkeypatch, tmp_path)
    (_, e1), (_, e0) = out["1"], out["0"]
    assert e1 is not None and e0 is not None
    assert str(e1).replace(str(tmp_path / "1"), "X") == str(e0).replace(str(tmp_path / "0"), "X")
    assert ("fmi2DoStep" in str(e1)) if mode == 0 else ("f.y became nan" in str(e1))
    assert (tmp_path / "1" / "result.csv").read_bytes() == (tmp_path / "0" / "result.csv").read_bytes()
    for flag, stepping in (("1", "compiled"), ("0", "python")):
        meta = json.loads((tmp_path / flag / "result.json").read_text())
        assert meta["complete"] is False and meta["stepping"] == stepping


def test_the_kernel_reads_no_private_attribute():
    """Everything the C loop gets comes from the StepPlan and Component.native_stepping()/raise_status()."""
    import ast
    tree = ast.parse((ROOT / "cosim" / "kernel" / "__init__.py").read_text())
    private = [f"line {node.lineno}: .{node.attr}" for node in ast.walk(tree)
               if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
               and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))]
    assert private == []


def test_a_kernel_that_does_not_compile_is_a_visible_warning(probe_fmus, tmp_path, cli):
    import os
    import subprocess
    import sys
    from test_master_algorithm import probe_system
    path = probe_system(tmp_path, probe_fmus[2], {"a": {}})
    env = {**os.environ, "CC": "false", "COSIM_CACHE": str(tmp_path / "cache")}   # a compiler that always fails
    env.pop("COSIM_KERNEL", None)
    proc = subprocess.run([sys.executable, "-m", "cosim", "run", str(path), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "WARNING cosim.kernel: the compiled stepping loop is unavailable: compiling kernel.c failed" in proc.stderr
    assert "falling back to the Python loop, ~100x slower" in proc.stderr
    assert json.loads((tmp_path / "out" / "result.json").read_text())["stepping"] == "python"
