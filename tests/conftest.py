"""Shared fixtures: real third-party FMUs built once per session, and the CLI as a user runs it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "oscillator"
TEST_FMUS = Path(__file__).resolve().parent / "fmus"


def _build(script: Path, tool: str, dest: Path) -> Path:
    subprocess.run([sys.executable, "-m", tool, "build", "-f", str(script), "-d", str(dest)], check=True,
                   stdout=subprocess.DEVNULL)
    return dest / (script.stem + ".fmu")


@pytest.fixture(scope="session")
def third_party_fmus(tmp_path_factory) -> dict[str, Path]:
    """position.fmu (FMI 2, pythonfmu), velocity.fmu (FMI 3, pythonfmu3), faulty.fmu (FMI 2)."""
    dest = tmp_path_factory.mktemp("fmus")
    return {
        "position": _build(EXAMPLE / "position.py", "pythonfmu", dest),
        "velocity": _build(EXAMPLE / "velocity.py", "pythonfmu3", dest),
        "faulty": _build(TEST_FMUS / "faulty.py", "pythonfmu", dest),
        "faulty_real": _build(TEST_FMUS / "faulty_real.py", "pythonfmu", dest),
    }


@pytest.fixture()
def oscillator_dir(tmp_path, third_party_fmus) -> Path:
    """A copy of the example system with its FMUs, in a fresh directory."""
    shutil.copy(EXAMPLE / "system.toml", tmp_path / "system.toml")
    for name in ("position", "velocity"):
        shutil.copy(third_party_fmus[name], tmp_path / f"{name}.fmu")
    return tmp_path


def cosim_cli(*args: str, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run the installed ``cosim`` entry point exactly as a user would."""
    exe = shutil.which("cosim")
    cmd = [exe, *args] if exe else [sys.executable, "-m", "cosim", *args]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)


@pytest.fixture()
def cli():
    return cosim_cli
