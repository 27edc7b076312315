"""Build the typed test FMUs: typed.c (one input and output of every FMI type) and arrays3.c (arrays).

The model descriptions are written here from a table of variables (any FMI 2 / FMI 3 type,
``<Dimension>`` elements, an enumeration type), and the C file is compiled with fmpy's FMI headers
(the flags of ``tests/fmus/c_fmu.py``).
"""

from __future__ import annotations

import subprocess
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path
from xml.sax.saxutils import quoteattr

import fmpy

HERE = Path(__file__).resolve().parent
HEADERS = Path(fmpy.__file__).resolve().parent / "c-code"
CFLAGS = ["-std=c99", "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Werror"]   # as tests/fmus/c_fmu.py

#: the C enum order of typed.c: input vr = 1 + 2t, output vr = 2 + 2t
TYPED3 = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
          "Boolean", "Enumeration", "String", "Binary")
#: the FMI 2 types of typed.c, with the C slot they use
TYPED2 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "Enumeration": "Enumeration",
          "String": "String"}
ENUM_ITEMS = (("off", 1), ("on", 2), ("auto", 3))


@dataclass(frozen=True)
class TVar:
    name: str
    vr: int
    type: str                       # FMI type name of the version built
    causality: str
    variability: str
    start: object = None            # scalar, or a sequence (arrays: row-major); Binary: bytes
    dims: tuple = ()                # ints (fixed sizes) or "vr:N" (the size held by value reference N)
    initial: str | None = None
    declared: str | None = None     # declaredType (Enumeration: "Mode")


def _start_text(v: TVar) -> str:
    def one(x: object) -> str:
        if isinstance(x, bool):
            return "true" if x else "false"
        if isinstance(x, bytes):
            return x.hex()
        return repr(x) if isinstance(x, float) else str(x)
    if isinstance(v.start, (list, tuple)):
        return " ".join(one(x) for x in v.start)
    return one(v.start)


def _dims(v: TVar) -> str:
    return "".join(f'<Dimension valueReference="{d[3:]}"/>' if isinstance(d, str) else f'<Dimension start="{d}"/>'
                   for d in v.dims)


def _v3(v: TVar) -> str:
    attrs = f'name="{v.name}" valueReference="{v.vr}" causality="{v.causality}" variability="{v.variability}"'
    if v.initial:
        attrs += f' initial="{v.initial}"'
    if v.declared:
        attrs += f' declaredType="{v.declared}"'
    inner = _dims(v)
    if v.start is not None and v.type in ("String", "Binary"):   # one <Start> per element
        starts = v.start if isinstance(v.start, (list, tuple)) else (v.start,)
        inner += "".join(f"<Start value={quoteattr(_start_text(replace(v, start=x)))}/>" for x in starts)
    elif v.start is not None:
        attrs += f" start={quoteattr(_start_text(v))}"
    return f"<{v.type} {attrs}>{inner}</{v.type}>" if inner else f"<{v.type} {attrs}/>"


def _v2(v: TVar) -> str:
    attrs = f'name="{v.name}" valueReference="{v.vr}" causality="{v.causality}" variability="{v.variability}"'
    if v.initial:
        attrs += f' initial="{v.initial}"'
    inner = (f' declaredType="{v.declared}"' if v.declared else "") + \
        (f" start={quoteattr(_start_text(v))}" if v.start is not None else "")
    return f"<ScalarVariable {attrs}><{v.type}{inner}/></ScalarVariable>"


def model_description(identifier: str, version: int, variables: list[TVar]) -> str:
    enum = any(v.type == "Enumeration" for v in variables)
    items = "".join(f'<Item name="{n}" value="{x}"/>' for n, x in ENUM_ITEMS)
    if version == 2:
        types = f'<TypeDefinitions><SimpleType name="Mode"><Enumeration>{items}</Enumeration></SimpleType>' \
                "</TypeDefinitions>" if enum else ""
        index = {v.vr: i + 1 for i, v in enumerate(variables)}
        outputs = "".join(f'<Unknown index="{index[v.vr]}"/>' for v in variables if v.causality == "output")
        initial = "".join(f'<Unknown index="{index[v.vr]}"/>' for v in variables
                          if v.causality == "output" and v.initial == "calculated")
        initial = f"<InitialUnknowns>{initial}</InitialUnknowns>" if initial else ""
        return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" '
                f'modelName="{identifier}" guid="{{{identifier}-2}}" generationTool="cabin-cosim tests">'
                f'<CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>'
                f"{types}<ModelVariables>{''.join(_v2(v) for v in variables)}</ModelVariables>"
                f"<ModelStructure><Outputs>{outputs}</Outputs>{initial}</ModelStructure></fmiModelDescription>\n")
    types = f'<TypeDefinitions><EnumerationType name="Mode">{items}</EnumerationType></TypeDefinitions>' \
        if enum else ""
    rows = ['<Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>']
    rows += [_v3(v) for v in variables]
    structure = "".join(f'<Output valueReference="{v.vr}"/>' for v in variables if v.causality == "output")
    structure += "".join(f'<InitialUnknown valueReference="{v.vr}"/>' for v in variables
                         if v.causality == "output" and v.initial == "calculated")
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0" '
            f'modelName="{identifier}" instantiationToken="{{{identifier}-3}}" generationTool="cabin-cosim tests">'
            f'<CoSimulation modelIdentifier="{identifier}" canHandleVariableCommunicationStepSize="true"/>'
            f"{types}<ModelVariables>{''.join(rows)}</ModelVariables><ModelStructure>{structure}</ModelStructure>"
            "</fmiModelDescription>\n")


def build(source: Path, dest: Path, version: int, variables: list[TVar], identifier: str,
          cflags: tuple[str, ...] = ()) -> Path:
    """Compile ``source`` and package it with its model description as ``dest/<identifier>.fmu``."""
    platform = fmpy.platform if version == 2 else fmpy.platform_tuple
    so = dest / f"{identifier}{fmpy.sharedLibraryExtension}"
    subprocess.run(["gcc", *CFLAGS, *cflags, f"-DFMI_VERSION={version}", f"-I{HEADERS}", "-o", str(so), str(source),
                    "-lm"], check=True)
    fmu = dest / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", model_description(identifier, version, variables))
        z.write(so, f"binaries/{platform}/{so.name}")
        z.write(source, f"sources/{source.name}")
    so.unlink()
    return fmu


# ---- typed.c ---------------------------------------------------------------------------------------

def _typed_start(t: str) -> object:
    return {"Float32": 0.0, "Float64": 0.0, "Boolean": False, "Enumeration": 1, "String": "hi",
            "Binary": b""}.get(t, 0)


def typed_variables(version: int) -> list[TVar]:
    """u_T (input) and y_T (output) for every type T of the version (value references of typed.c)."""
    names = TYPED3 if version == 3 else tuple(TYPED2)
    out = []
    for t in names:
        slot = TYPED3.index(t if version == 3 else TYPED2[t])
        cont = "continuous" if t in ("Float32", "Float64", "Real") else "discrete"
        declared = "Mode" if t == "Enumeration" else None
        out.append(TVar(f"u_{t}", 1 + 2 * slot, t, "input", cont, _typed_start(t), declared=declared))
        out.append(TVar(f"y_{t}", 2 + 2 * slot, t, "output", cont, initial="calculated", declared=declared))
    return out


def build_typed(dest: Path, version: int) -> Path:
    return build(HERE / "typed.c", dest, version, typed_variables(version), f"typed{version}")


# ---- arrays3.c -------------------------------------------------------------------------------------

ARRAYS = [
    TVar("n", 1, "UInt64", "structuralParameter", "fixed", 4),
    TVar("overrun", 2, "Int32", "parameter", "fixed", 0),
    TVar("u", 3, "Float64", "input", "continuous", (1.0, 2.0, 3.0), dims=(3,)),
    TVar("y", 4, "Float64", "output", "continuous", dims=(3,), initial="calculated"),
    TVar("offset2", 5, "Float64", "parameter", "fixed", (0.0,) * 6, dims=(2, 3)),
    TVar("m", 6, "Float64", "output", "continuous", dims=(2, 3), initial="calculated"),
    TVar("k", 7, "Int32", "input", "discrete", (0, 0), dims=(2,)),
    TVar("ki", 8, "Int32", "output", "discrete", dims=(2,), initial="calculated"),
    TVar("z", 9, "Float64", "output", "continuous", dims=("vr:1",), initial="calculated"),
    TVar("s", 10, "Float64", "output", "continuous", initial="calculated"),
    TVar("flags", 11, "Boolean", "output", "discrete", dims=(2,), initial="calculated"),
    TVar("overrun_after", 12, "Int32", "parameter", "fixed", 0),
    TVar("words", 13, "String", "input", "discrete", ("a", "b"), dims=(2,)),
    TVar("echo", 14, "String", "output", "discrete", dims=(2,), initial="calculated"),
]


def build_arrays(dest: Path, *, declared_y: int = 3, real_only: bool = False, identifier: str = "arrays3") -> Path:
    """arrays3.c; ``declared_y`` != 3 writes a model description whose y disagrees with the binary;
    ``real_only`` declares only its Float64 inputs and outputs (a system the compiled loop runs)."""
    variables = [TVar(v.name, v.vr, v.type, v.causality, v.variability, v.start, (declared_y,), v.initial)
                 if v.name == "y" else v for v in ARRAYS]
    if real_only:
        variables = [v for v in variables if v.type == "Float64" or v.causality in ("parameter", "structuralParameter")]
    return build(HERE / "arrays3.c", dest, 3, variables, identifier)
