"""The documentation runs as written: every Python block of README.md and the docstring examples.

Run from a scratch directory that sees the repository's ``scenarios/``, ``examples/`` and
``tests/`` (as a fresh clone does), so whatever the examples write lands there.
"""

from __future__ import annotations

import doctest
import importlib
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BLOCKS = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), re.S)
DOCTEST_MODULES = ["cosim.api"]


@pytest.fixture()
def clone_dir(tmp_path, monkeypatch):
    for name in ("scenarios", "examples", "tests"):
        (tmp_path / name).symlink_to(ROOT / name)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_the_readme_has_python_examples():
    assert len(BLOCKS) >= 2


def test_readme_python_blocks_run_in_order(clone_dir):
    """As a reader types them: one session, block after block (later blocks use earlier names)."""
    namespace: dict = {"__name__": "__readme__"}
    for index, block in enumerate(BLOCKS):
        exec(compile(block, f"README.md python block {index + 1}", "exec"), namespace)


def test_the_api_example_writes_what_it_says(clone_dir):
    api = next(b for b in BLOCKS if "to_parquet" in b)
    exec(compile(api, "README.md", "exec"), {"__name__": "__readme__"})
    assert (clone_dir / "out" / "bump" / "result.parquet").exists()
    assert (clone_dir / "out" / "bump" / "result.json").exists()
    assert (clone_dir / "out" / "bump" / "signals.png").stat().st_size > 1000
    assert sorted(p.name for p in clone_dir.iterdir()) == ["examples", "out", "scenarios", "tests"]


@pytest.mark.parametrize("module", DOCTEST_MODULES)
def test_docstring_examples(clone_dir, module):
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
