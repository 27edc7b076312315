"""Table FMUs: a CSV table (or a constant) packed as a small generic FMI 2.0 co-simulation FMU.

SSP 1.0 has no way to say "drive these inputs from this CSV file", so ``cosim export`` turns
each ``[[inputs]]`` table into one of these FMUs. The model (``table.c`` + ``variables.py``) is
built with the one glue of :mod:`cosim.fmubuild`; its binary is the same for every table (compiled
on first use, cached by source hash). The table travels in the FMU's ``resources/table.csv``, the
model description, generated per table from the same variable table, names its columns, and each
archive's own token (``resources/instantiationToken.txt``) is checked at instantiation.

Timing (see ``table.c``): after ``doStep(t, h)`` the outputs hold the table's value at
``t + h``; during initialization, the value at the start time. In a master that exchanges
values at communication points (Jacobi, ecospy, or Gauss-Seidel with the table stepping after
its consumers) a consumer stepping from t_n therefore sees the table at t_n, as
``cosim.inputs`` gives it.
"""

from __future__ import annotations

import functools
import hashlib
import uuid
from dataclasses import replace
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..errors import CosimError
from ..fmubuild import Real, compile_binary, load_model, package, source_hash
from ..fmubuild.spec import ModelSpec

MODEL_DIR = Path(__file__).resolve().parent
MODEL_IDENTIFIER = "cosim_table"
INTERPOLATION_CODES = {"linear": 0, "hold": 1}


@functools.lru_cache(maxsize=1)
def _spec() -> tuple[ModelSpec, str]:
    spec = load_model(MODEL_DIR)
    return spec, source_hash(spec)


def binary() -> Path:
    """The compiled table FMU binary (FMI 2.0) for this platform, built on first use (cached by source hash)."""
    spec, digest = _spec()
    try:
        return compile_binary(spec, 2, digest=digest)
    except CosimError as exc:
        raise CosimError(f"exporting CSV inputs as table FMUs needs the table FMU binary: {exc}") from None


def _csv_text(time: np.ndarray, columns: Sequence[np.ndarray], names: Sequence[str]) -> str:
    """The table in shortest round-trip form: strtod reads back exactly these doubles."""
    # the C side only counts the header's fields: keep separators out of the names
    lines = [",".join(["time", *(n.replace(",", "_").replace("\n", "_").replace("\r", "_") for n in names)])]
    data = np.column_stack([np.asarray(time, float), *[np.asarray(c, float) for c in columns]])
    for row in data.tolist():
        lines.append(",".join(repr(v) for v in row))
    return "\n".join(lines) + "\n"


def _table_spec(names: Sequence[str], interpolation: int, description: str) -> ModelSpec:
    """The model's variable table with this table's columns and start value: its model description."""
    spec, _ = _spec()
    (interp,) = spec.variables
    columns = [Real(n, "output", description=f"column {n!r} of resources/table.csv", dependencies=())
               for n in names]
    return replace(spec.with_dynamic_outputs(columns), description=description,
                   variables=(replace(interp, start=interpolation),))


def output_names(columns: Sequence[str]) -> list[str]:
    """FMU output names for table columns: the column names, kept clear of 'time' and 'interpolation'."""
    names, seen = [], {"time", "interpolation"}
    for col in columns:
        name = col or "column"
        while name in seen:
            name += "_"
        seen.add(name)
        names.append(name)
    return names


def write_table_fmu(out: Path | str, time: Sequence[float] | np.ndarray,
                    columns: Mapping[str, Sequence[float] | np.ndarray], *,
                    interpolation: str = "linear", description: str = "table") -> Path:
    """Write an FMU playing back ``columns`` (output name -> values) over ``time``."""
    if interpolation not in INTERPOLATION_CODES:
        raise CosimError(f"table FMU: interpolation {interpolation!r} is not known (linear or hold)")
    names = list(columns)
    if not names:
        raise CosimError("table FMU: a table needs at least one column")
    if output_names(names) != names:
        raise CosimError(f"table FMU: column names {names} clash with 'time'/'interpolation' or each other "
                         "(use output_names())")
    times = np.asarray(time, float)
    if times.ndim != 1 or times.size == 0 or np.any(np.diff(times) < 0) or not np.all(np.isfinite(times)):
        raise CosimError("table FMU: time must be a non-empty, non-decreasing sequence of finite numbers")
    cols = [np.asarray(columns[n], float) for n in names]
    if any(c.shape != times.shape or not np.all(np.isfinite(c)) for c in cols):
        raise CosimError("table FMU: every column needs one finite value per time stamp")
    so = binary()
    csv = _csv_text(times, cols, names)
    code = INTERPOLATION_CODES[interpolation]
    h = hashlib.sha256(so.read_bytes())
    h.update(csv.encode())
    h.update(f"{code}\0{description}\0{chr(0).join(names)}".encode())
    token = "{" + str(uuid.UUID(h.hexdigest()[:32])) + "}"
    resources = {"table.csv": csv,
                 "table.cfg": f"interpolation = {code}\n",   # the parameter's start value, for the binary
                 "instantiationToken.txt": token + "\n"}    # what the binary checks the given token against
    return package(_table_spec(names, code, description), 2, so, Path(out), token=token, digest=_spec()[1],
                   resources=resources)
