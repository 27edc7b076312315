"""Build the co-simulation test FMU cs_probe.c as FMI 2.0 and FMI 3.0 (cosim's compiler wrapper, fmpy's FMI headers).

cs_probe.c writes its own FMI entry points instead of using cosim.fmubuild's glue: it must do what
the glue's co-simulation side does not (ask to terminate from doStep, return a plain Discard).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import fmpy

from cosim.native import compile_library

HERE = Path(__file__).resolve().parent
HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"

# name, causality, start, extra attributes (value reference = position, as the VR_ enum in cs_probe.c)
VARIABLES = [
    ("u", "input", 0.0, ""),
    ("y", "output", None, ""),
    ("clock", "output", None, ""),
    ("count", "output", None, ""),
    ("ramp", "output", None, ' min="-1" max="1"'),
    ("gain", "parameter", 1.0, ""),
    ("bias", "parameter", 0.0, ""),
    ("rate", "parameter", 0.0, ""),
    ("terminate_at", "parameter", 1e300, ""),
    ("error_at", "parameter", 1e300, ""),
    ("nan_at", "parameter", 1e300, ""),
    ("discard_at", "parameter", 1e300, ""),
    ("sleep_s", "parameter", 0.0, ""),
]


def _attrs(name: str, causality: str) -> str:
    if causality == "parameter":
        return f'name="{name}" causality="parameter" variability="fixed" initial="exact"'
    if causality == "input":
        return f'name="{name}" causality="input" variability="continuous"'
    return f'name="{name}" causality="output" variability="continuous" initial="calculated"'


def _md2(identifier: str) -> str:
    rows = []
    for vr, (name, caus, start, extra) in enumerate(VARIABLES):
        inner = (f' start="{start!r}"' if start is not None else "") + extra
        rows.append(f'    <ScalarVariable {_attrs(name, caus)} valueReference="{vr}"><Real{inner}/></ScalarVariable>')
    outputs = "".join(f'<Unknown index="{i + 1}"/>' for i, v in enumerate(VARIABLES) if v[1] == "output")
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="{{cs-probe-2}}" generationTool="cabin-cosim tests">
  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure><Outputs>{outputs}</Outputs></ModelStructure>
</fmiModelDescription>
"""


def _md3(identifier: str) -> str:
    rows = ['    <Float64 name="time" causality="independent" variability="continuous" valueReference="999"/>']
    for vr, (name, caus, start, extra) in enumerate(VARIABLES):
        inner = (f' start="{start!r}"' if start is not None else "") + extra
        rows.append(f'    <Float64 {_attrs(name, caus)} valueReference="{vr}"{inner}/>')
    outputs = "".join(f'<Output valueReference="{vr}"/>' for vr, v in enumerate(VARIABLES) if v[1] == "output")
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{identifier}" instantiationToken="{{cs-probe-3}}"
  generationTool="cabin-cosim tests">
  <CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
{chr(10).join(rows)}
  </ModelVariables>
  <ModelStructure>{outputs}</ModelStructure>
</fmiModelDescription>
"""


def build_probe(dest: Path, fmi_version: int) -> Path:
    """cs_probe.c compiled into an FMI ``fmi_version`` co-simulation FMU ``dest/cs_probe<version>.fmu``."""
    identifier = f"cs_probe{fmi_version}"
    platform = fmpy.platform if fmi_version == 2 else fmpy.platform_tuple
    so = dest / f"{identifier}.so"
    compile_library([HERE / "cs_probe.c"], so, ["-std=c99", "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror",
                                                 f"-DFMI_VERSION={fmi_version}"], include_dirs=[HEADERS])
    fmu = dest / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", _md2(identifier) if fmi_version == 2 else _md3(identifier))
        z.write(so, f"binaries/{platform}/{identifier}.so")
        z.write(HERE / "cs_probe.c", "sources/cs_probe.c")
    so.unlink()
    return fmu
