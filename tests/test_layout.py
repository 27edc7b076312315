"""The layout stays honest: cosim/ is generic and never imports the truck packages."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

COSIM = Path(__file__).resolve().parents[1] / "cosim"
TRUCK = ("fmus", "controller", "scenarios")


def test_no_cosim_source_imports_a_truck_package():
    pattern = re.compile(rf"^\s*(from|import)\s+({'|'.join(TRUCK)})\b", re.M)
    offenders = [str(p) for p in COSIM.rglob("*.py") if pattern.search(p.read_text())]
    assert offenders == []


def test_importing_every_cosim_module_loads_no_truck_package():
    modules = sorted("cosim." + ".".join(p.relative_to(COSIM).with_suffix("").parts).replace(".__init__", "")
                     for p in COSIM.rglob("*.py") if p.name != "__main__.py")
    code = ("import importlib, sys\n"
            f"for m in {modules!r}: importlib.import_module(m.rstrip('.'))\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {TRUCK!r}))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
