"""`cosim build` subcommand and concurrent builds of the FMU toolchain (cosim.fmubuild)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from cosim.errors import CosimError
from fmus import cli

EXAMPLE = Path(__file__).resolve().parents[1] / "fmus" / "examples" / "oscillator"


def _parser():
    p = argparse.ArgumentParser(prog="cosim")
    sub = p.add_subparsers(dest="command")
    cli.register(sub)
    return p


def test_build_command_copies_fmus(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("COSIM_FMU_BUILD_DIR", str(tmp_path / "cache"))
    args = _parser().parse_args(["build", "oscillator", "--fmi", "both", "--out", str(tmp_path / "out")])
    assert args.func(args) == 0
    for name in ("oscillator.fmu", "oscillator_fmi3.fmu"):
        assert validate_fmu(str(tmp_path / "out" / name)) == []
    assert "oscillator FMI 3.0" in capsys.readouterr().out
    # a model directory given by path works as well
    args = _parser().parse_args(["build", str(EXAMPLE), "--fmi", "2"])
    assert args.func(args) == 0


def test_build_command_resolves_other_entry_points(tmp_path, monkeypatch):
    from importlib.metadata import entry_points

    others = [ep.name for ep in entry_points(group="cosim.fmus") if ep.name not in cli.MODEL_DIRS]
    if not others:
        pytest.skip("no other cosim.fmus entry points installed")
    assert others[0] in [name for name, _ in [cli._resolve(others[0], cli._entry_points())]]


def test_build_command_unknown_model(tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_FMU_BUILD_DIR", str(tmp_path))
    args = _parser().parse_args(["build", "no_such_model"])
    with pytest.raises(CosimError, match="unknown model 'no_such_model'"):
        args.func(args)


def test_concurrent_builds_are_safe(tmp_path):
    env = dict(os.environ, COSIM_FMU_BUILD_DIR=str(tmp_path))
    code = ("import sys; from pathlib import Path; from cosim.fmubuild import ensure_fmu; "
            f"print(ensure_fmu(Path({str(EXAMPLE)!r}), '3.0', force=True))")
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(3)]
    outs = [p.communicate(timeout=120)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert len(set(outs)) == 1
    assert validate_fmu(outs[0]) == []
    leftovers = [p for p in Path(outs[0]).parent.iterdir() if p.name.startswith(".")]
    assert leftovers == []
