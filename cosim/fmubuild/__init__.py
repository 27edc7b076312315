"""The one FMU build toolchain of cabin-cosim: one FMI 2.0 + 3.0 glue in C, one model-description
generator from one variable table, one build (through the one compiler wrapper, ``cosim.native``).

A model is a directory with ``variables.py`` (the table, see :mod:`cosim.fmubuild.spec`) and its C
file(s) implementing ``glue/model_api.h``. ``ensure_fmu(model_dir, "2.0" | "3.0")`` builds (once
per source hash) and returns the ``.fmu``. The truck FMUs, the CSV-table FMU (``cosim.table_fmu``),
the benchmark models and the test FMUs are all built this way. See ``cosim/fmubuild/README.md``.
"""

from ..native import CompileError
from .build import compile_binary, ensure_fmu, fmi_major, fmu_path, package, source_hash, token_from_hash
from .spec import ModelSpec, load_model
from .variables import Boolean, Integer, Real, Var

__all__ = ["Boolean", "CompileError", "Integer", "ModelSpec", "Real", "Var", "compile_binary", "ensure_fmu",
           "fmi_major", "fmu_path", "load_model", "package", "source_hash", "token_from_hash"]
