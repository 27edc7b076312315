"""Build a small C test FMU (FMI 2.0 or 3.0, co-simulation or Model Exchange) from one source file.

The C file is compiled with the FMI headers fmpy ships and ``-DFMI_VERSION=2|3``; the model
description is written from a table of variables, so one source serves both versions.
"""

from __future__ import annotations

import subprocess
import zipfile
from dataclasses import dataclass
from pathlib import Path

import fmpy

HERE = Path(__file__).resolve().parent
HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"
CFLAGS = ["-std=c99", "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror"]


@dataclass(frozen=True)
class Var:
    name: str
    vr: int
    causality: str            # parameter | input | output | local
    variability: str          # fixed | tunable | discrete | continuous
    type: str = "real"        # real | int
    start: float | int | None = None
    initial: str | None = None
    derivative_of: int | None = None   # value reference of the state this is the derivative of


def _attrs(v: Var) -> str:
    a = f'name="{v.name}" valueReference="{v.vr}" causality="{v.causality}" variability="{v.variability}"'
    return a + (f' initial="{v.initial}"' if v.initial else "")


def _categories(names: tuple[str, ...]) -> str:
    if not names:
        return ""
    return "<LogCategories>" + "".join(f'<Category name="{n}"/>' for n in names) + "</LogCategories>"


def model_description(identifier: str, version: int, interface: str, variables: list[Var], *,
                      log_categories: tuple[str, ...] = (), event_indicators: int = 0) -> str:
    kind = "CoSimulation" if interface == "cs" else "ModelExchange"
    if version == 2:
        index = {v.vr: i + 1 for i, v in enumerate(variables)}
        rows = []
        for v in variables:
            tag = "Real" if v.type == "real" else "Integer"
            inner = (f' start="{v.start}"' if v.start is not None else "") + \
                (f' derivative="{index[v.derivative_of]}"' if v.derivative_of is not None else "")
            rows.append(f"<ScalarVariable {_attrs(v)}><{tag}{inner}/></ScalarVariable>")
        outputs = "".join(f'<Unknown index="{index[v.vr]}"/>' for v in variables if v.causality == "output")
        derivs = "".join(f'<Unknown index="{index[v.vr]}"/>' for v in variables if v.derivative_of is not None)
        structure = f"<Outputs>{outputs}</Outputs>" + (f"<Derivatives>{derivs}</Derivatives>" if derivs else "")
        return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" '
                f'modelName="{identifier}" guid="{{{identifier}-2}}" generationTool="cabin-cosim tests" '
                f'numberOfEventIndicators="{event_indicators}">'
                f'<{kind} modelIdentifier="{identifier}"/>{_categories(log_categories)}'
                f"<ModelVariables>{''.join(rows)}</ModelVariables><ModelStructure>{structure}</ModelStructure>"
                "</fmiModelDescription>\n")
    rows = ['<Float64 name="time" valueReference="999" causality="independent" variability="continuous"/>']
    for v in variables:
        tag = "Float64" if v.type == "real" else "Int32"
        extra = (f' start="{v.start}"' if v.start is not None else "") + \
            (f' derivative="{v.derivative_of}"' if v.derivative_of is not None else "")
        rows.append(f"<{tag} {_attrs(v)}{extra}/>")
    structure = "".join(f'<Output valueReference="{v.vr}"/>' for v in variables if v.causality == "output")
    structure += "".join(f'<ContinuousStateDerivative valueReference="{v.vr}"/>' for v in variables
                         if v.derivative_of is not None)
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0" '
            f'modelName="{identifier}" instantiationToken="{{{identifier}-3}}" generationTool="cabin-cosim tests">'
            f'<{kind} modelIdentifier="{identifier}"/>{_categories(log_categories)}'
            f"<ModelVariables>{''.join(rows)}</ModelVariables><ModelStructure>{structure}</ModelStructure>"
            "</fmiModelDescription>\n")


def build(source: Path, dest: Path, version: int, interface: str, variables: list[Var], *,
          identifier: str | None = None, log_categories: tuple[str, ...] = (), event_indicators: int = 0) -> Path:
    """Compile ``source`` and package it as ``dest/<identifier>.fmu``."""
    identifier = identifier or f"{source.stem}{version}"
    platform = fmpy.platform if version == 2 else fmpy.platform_tuple
    so = dest / f"{identifier}{fmpy.sharedLibraryExtension}"
    subprocess.run(["gcc", *CFLAGS, f"-DFMI_VERSION={version}", f"-I{HEADERS}", "-o", str(so), str(source), "-lm"],
                   check=True)
    fmu = dest / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", model_description(identifier, version, interface, variables,
                                                             log_categories=log_categories,
                                                             event_indicators=event_indicators))
        z.write(so, f"binaries/{platform}/{so.name}")
        z.write(source, f"sources/{source.name}")
    so.unlink()
    return fmu


# ---- the test FMUs built from this folder's C files ---------------------------------------------------

STATUS_CATEGORIES = ("logEvents", "logStatusWarning", "logStatusDiscard", "logStatusError", "logStatusFatal")

STEPPER = [
    Var("u", 0, "input", "continuous", start=0.0),
    Var("y", 1, "output", "continuous", initial="calculated"),
    Var("stop_time", 2, "parameter", "fixed", start=1e9, initial="exact"),
    Var("outcome", 3, "parameter", "fixed", "int", start=0, initial="exact"),
    Var("chatty", 4, "parameter", "fixed", "int", start=0, initial="exact"),
    Var("calls", 5, "local", "discrete", "int", initial="calculated"),
]

STIFF = [
    Var("x", 0, "output", "continuous", start=1.0, initial="exact"),
    Var("der(x)", 1, "local", "continuous", initial="calculated", derivative_of=0),
    Var("u", 2, "input", "continuous", start=0.0),
    Var("lambda", 3, "parameter", "fixed", start=10000.0, initial="exact"),
    Var("t_stop", 4, "parameter", "fixed", start=1e9, initial="exact"),
]


def build_stepper(dest: Path, version: int) -> Path:
    """stepper.c: y = u + t; at stop_time a terminate request or a chosen status; optional log chatter."""
    return build(HERE / "stepper.c", dest, version, "cs", STEPPER, log_categories=STATUS_CATEGORIES)


def build_stiff(dest: Path, version: int) -> Path:
    """me_stiff.c: x' = -lambda (x - u), Model Exchange, too stiff for rk4's default substep; stops at t_stop."""
    return build(HERE / "me_stiff.c", dest, version, "me", STIFF)
