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


def load_module(name: str, path: Path):
    """A Python file that is not in a package (a build script, a helper of tests/fmus) as module ``name``."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module   # (its dataclasses look their module up)
    spec.loader.exec_module(module)
    return module


def load_test_module(name: str):
    """A helper module of tests/fmus (not a package) by file name."""
    return load_module(name, TEST_FMUS / f"{name}.py")


@pytest.fixture(scope="session")
def typed_fmus(tmp_path_factory) -> dict[str, Path]:
    """tests/fmus/typed.c (FMI 2 and 3: one input and output of every type) and arrays3.c (FMI 3 arrays:
    all of them, and a real-only variant the compiled loop runs)."""
    typed = load_test_module("typed_fmu")
    dest = tmp_path_factory.mktemp("typed")
    return {"typed2": typed.build_typed(dest, 2), "typed3": typed.build_typed(dest, 3),
            "arrays3": typed.build_arrays(dest), "arrays3r": typed.build_arrays(dest, real_only=True,
                                                                                identifier="arrays3r")}


def fmpy_columns(result) -> dict[str, list]:
    """fmpy.simulate_fmu's structured result under cosim's column names (arrays: ``name[i]`` /
    ``name[i,j]``, row-major, 1-based) as Python values (Booleans as 0/1), for exact comparison."""
    import numpy as np
    cols: dict[str, list] = {}
    for name in result.dtype.names[1:]:
        data = result[name]
        for idx in np.ndindex(*data.shape[1:]):
            label = name + (f"[{','.join(str(i + 1) for i in idx)}]" if idx else "")
            column = data[(slice(None),) + idx]
            cols[label] = [int(x) if column.dtype == bool else x.item() for x in column]
    return cols


def assert_same_as_fmpy(df, component: str, result) -> None:
    """Every value fmpy recorded is the value cosim recorded, bit for bit (floats compared as float64
    bytes: a Float32 both read is the same float32 widened)."""
    import numpy as np
    cols = fmpy_columns(result)
    assert df.index.tolist() == result["time"].tolist()
    assert cols, "fmpy recorded nothing"
    for name, values in cols.items():
        ours = df[f"{component}.{name}"].tolist()
        assert [int(x) if isinstance(x, bool) else x for x in ours] == values, name
        if isinstance(values[0], float):
            assert np.asarray(ours, np.float64).tobytes() == np.asarray(values, np.float64).tobytes(), name
