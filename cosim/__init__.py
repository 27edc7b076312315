"""cosim: a small, generic fixed-step co-simulation master for FMI 2.0 / 3.0 FMUs.

This package knows nothing about trucks: it runs any FMUs described in a TOML system file.
The public names below are imported on first use, so ``cosim --version`` does not pay for
numpy, pandas or fmpy.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "System": "api", "load_system": "api", "run": "api",
    "Component": "components", "PythonComponent": "components",
    "CosimError": "errors", "SimulationError": "errors", "ValidationError": "errors",
    "Result": "results", "read_result_csv": "results",
}


def __getattr__(name: str) -> Any:
    if name == "sweep":   # the package, callable: cosim.sweep(system, study) runs a parameter study
        import importlib
        return importlib.import_module(f"{__name__}.sweep")
    if name in _LAZY:
        import importlib
        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY, "sweep"])


__all__ = ["System", "load_system", "run", "Component", "PythonComponent", "CosimError", "SimulationError",
           "ValidationError", "Result", "read_result_csv", "sweep", "__version__"]
