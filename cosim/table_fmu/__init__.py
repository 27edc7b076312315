"""Table FMUs: a CSV table (or a constant) packed as a small generic FMI 2.0 co-simulation FMU.

SSP 1.0 has no way to say "drive these inputs from this CSV file", so ``cosim export`` turns
each ``[[inputs]]`` table into one of these FMUs. The binary is the same for every table
(``table.c``, compiled once per source hash and cached); the table travels in the FMU's
``resources/table.csv`` and the model description, generated per table, names its columns.

Timing (see ``table.c``): after ``doStep(t, h)`` the outputs hold the table's value at
``t + h``; during initialization, the value at the start time. In a master that exchanges
values at communication points (Jacobi, ecospy, or Gauss-Seidel with the table stepping after
its consumers) a consumer stepping from t_n therefore sees the table at t_n, as
``cosim.inputs`` gives it.
"""

from __future__ import annotations

import hashlib
import os
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import CosimError

SOURCE = Path(__file__).with_name("table.c")
MODEL_IDENTIFIER = "cosim_table"
INTERPOLATION_CODES = {"linear": 0, "hold": 1}
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
          "-ffp-contract=off"]   # no fused multiply-add: the same arithmetic as numpy.interp


def _fmpy_platform() -> tuple[str, str]:
    import fmpy
    return fmpy.platform, fmpy.sharedLibraryExtension


def _headers() -> Path:
    import fmpy
    return Path(os.path.dirname(fmpy.__file__)) / "c-code"


def binary() -> Path:
    """The compiled table FMU binary for this platform, built on first use (cached by source hash)."""
    from ..native import compile_shared
    platform, _ext = _fmpy_platform()
    headers = b"".join((_headers() / h).read_bytes()
                       for h in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"))
    try:
        return compile_shared(SOURCE, MODEL_IDENTIFIER, CFLAGS, include_dirs=[_headers()],
                              subdir=f"table_fmu/{platform}", extra_hash=headers)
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


def _model_description(names: Sequence[str], interpolation: int, guid: str, description: str) -> bytes:
    md = ET.Element("fmiModelDescription", fmiVersion="2.0", modelName=MODEL_IDENTIFIER, guid=guid,
                    description=description, generationTool="cabin-cosim (cosim.table_fmu)",
                    variableNamingConvention="flat", numberOfEventIndicators="0")
    cs = ET.SubElement(md, "CoSimulation", modelIdentifier=MODEL_IDENTIFIER,
                       canHandleVariableCommunicationStepSize="true",
                       canBeInstantiatedOnlyOncePerProcess="false",
                       canNotUseMemoryManagementFunctions="true",
                       canGetAndSetFMUstate="false", canSerializeFMUstate="false")
    files = ET.SubElement(cs, "SourceFiles")
    ET.SubElement(files, "File", name="table.c")
    cats = ET.SubElement(md, "LogCategories")
    ET.SubElement(cats, "Category", name="logStatusError")
    ET.SubElement(cats, "Category", name="logAll")
    mv = ET.SubElement(md, "ModelVariables")
    v = ET.SubElement(mv, "ScalarVariable", name="time", valueReference="0", causality="local",
                      variability="continuous", initial="calculated",
                      description="table time of the current outputs")
    ET.SubElement(v, "Real")
    for k, name in enumerate(names, start=1):
        v = ET.SubElement(mv, "ScalarVariable", name=name, valueReference=str(k), causality="output",
                          variability="continuous", initial="calculated",
                          description=f"column {name!r} of resources/table.csv")
        ET.SubElement(v, "Real")
    v = ET.SubElement(mv, "ScalarVariable", name="interpolation", valueReference=str(len(names) + 1),
                      causality="parameter", variability="fixed", initial="exact",
                      description="0: linear between rows, 1: hold the last row with time <= t")
    ET.SubElement(v, "Integer", start=str(interpolation))
    ms = ET.SubElement(md, "ModelStructure")
    outs = ET.SubElement(ms, "Outputs")
    for k in range(len(names)):
        ET.SubElement(outs, "Unknown", index=str(k + 2), dependencies="")
    init = ET.SubElement(ms, "InitialUnknowns")
    for k in range(len(names)):
        ET.SubElement(init, "Unknown", index=str(k + 2))
    ET.indent(md)
    return ET.tostring(md, xml_declaration=True, encoding="UTF-8")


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


def write_table_fmu(out: Path | str, time: Sequence[float], columns: dict[str, Sequence[float]], *,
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
    time = np.asarray(time, float)
    if time.ndim != 1 or time.size == 0 or np.any(np.diff(time) < 0) or not np.all(np.isfinite(time)):
        raise CosimError("table FMU: time must be a non-empty, non-decreasing sequence of finite numbers")
    cols = [np.asarray(columns[n], float) for n in names]
    if any(c.shape != time.shape or not np.all(np.isfinite(c)) for c in cols):
        raise CosimError("table FMU: every column needs one finite value per time stamp")
    so = binary()
    platform, ext = _fmpy_platform()
    csv = _csv_text(time, cols, names)
    code = INTERPOLATION_CODES[interpolation]
    h = hashlib.sha256(so.read_bytes())
    h.update(csv.encode())
    h.update(f"{code}\0{description}\0{chr(0).join(names)}".encode())
    guid = "{" + str(uuid.UUID(h.hexdigest()[:32])) + "}"
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", _model_description(names, code, guid, description))
        z.write(so, f"binaries/{platform}/{MODEL_IDENTIFIER}{ext}")
        z.write(SOURCE, "sources/table.c")
        z.writestr("resources/table.csv", csv)
        z.writestr("resources/table.cfg", f"interpolation = {code}\n")   # the parameter's start value
    os.replace(tmp, out)
    return out
