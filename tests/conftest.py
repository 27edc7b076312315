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


@pytest.fixture(scope="session")
def probe_fmus(tmp_path_factory) -> dict[int, Path]:
    """tests/fmus/cs_probe.c as FMI 2 and FMI 3 co-simulation FMUs (both stepping loops can run it)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("cs_build", TEST_FMUS / "cs_build.py")
    cs_build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cs_build)
    dest = tmp_path_factory.mktemp("probe")
    return {v: cs_build.build_probe(dest, v) for v in (2, 3)}


@pytest.fixture(params=["compiled", "python"])
def loop(request, monkeypatch) -> str:
    """Run the test under each stepping loop (COSIM_KERNEL=1 / 0); the sidecar must say which ran."""
    monkeypatch.setenv("COSIM_KERNEL", "1" if request.param == "compiled" else "0")
    return request.param
