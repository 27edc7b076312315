"""Shape of the code in cosim/: no function longer than MAX_LINES (ruff checks the complexity budget),
and CI runs exactly the README's test command, gates included.

The allowlist names the functions not split yet with their length today: they may shrink (then the
entry goes) but not grow, and no new function joins them.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COSIM = ROOT / "cosim"
MAX_LINES = 60
#: "path::qualified name" -> its length in lines today (def line to last line, docstring included)
ALLOWED: dict[str, int] = {}


def function_lengths() -> dict[str, int]:
    """Every function and method in cosim/ ("path::Class.method", nested ones too) -> its length in lines."""
    lengths: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str, path: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}{child.name}"
                if not isinstance(child, ast.ClassDef):
                    assert child.end_lineno is not None
                    lengths[f"{path}::{name}"] = child.end_lineno - child.lineno + 1
                visit(child, f"{name}.", path)
            else:
                visit(child, prefix, path)

    for file in sorted(COSIM.rglob("*.py")):
        visit(ast.parse(file.read_text(), filename=str(file)), "", file.relative_to(ROOT).as_posix())
    return lengths


def test_the_walk_finds_functions_methods_and_nested_ones():
    lengths = function_lengths()
    assert len(lengths) > 500
    assert "cosim/cli.py::build_parser" in lengths and "cosim/compare.py::TubeOptions.__post_init__" in lengths
    assert "cosim/compare.py::compare_signals.verdict" in lengths


def test_no_function_in_cosim_is_longer_than_60_lines():
    lengths = function_lengths()
    too_long = {name: n for name, n in lengths.items() if n > MAX_LINES and name not in ALLOWED}
    assert not too_long, f"split these (or, if it cannot be done now, add them to ALLOWED): {too_long}"


def test_the_allowlist_only_shrinks():
    lengths = function_lengths()
    for name, today in ALLOWED.items():
        assert name in lengths, f"{name} is gone: remove it from ALLOWED"
        assert lengths[name] <= today, f"{name} grew to {lengths[name]} lines (allowed {today}); split it"
        assert lengths[name] > MAX_LINES, f"{name} is {lengths[name]} lines now: remove it from ALLOWED"


def _readme_test_command() -> str:
    """The command under "# 2. install and run the tests" in the README's first code block."""
    text = (ROOT / "README.md").read_text()
    match = re.search(r"^# 2\. install and run the tests\n(.+)$", text, re.MULTILINE)
    assert match, "the README's test command (after '# 2. install and run the tests') is missing"
    return match.group(1).strip()


def test_ci_runs_the_readme_test_command_with_both_gates_before_pytest():
    """.ci/run is the README's command split at '&&' (apt-get quieted), in the same order."""
    readme = [part.strip() for part in _readme_test_command().split("&&")]
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if line.strip() and not line.lstrip().startswith(("#", "set ", "cd ", "export "))]
    quiet = [re.sub(r" -q+\b| >/dev/null", "", line).replace("python -m pip", "pip") for line in ci]
    assert quiet == readme, (ci, readme)
    steps = [part.split()[:4] for part in readme]
    pytest_step = next(i for i, step in enumerate(steps) if step[:3] == ["python", "-m", "pytest"])
    assert steps.index(["python", "-m", "ruff", "check"]) < steps.index(["python", "-m", "mypy", "cosim"]) < pytest_step
