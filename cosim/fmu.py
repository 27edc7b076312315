"""Opening FMU archives: every way an FMU file can be unusable becomes one clear CosimError."""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import fmpy
from fmpy.model_description import ModelDescription, ScalarVariable, read_model_description

from .errors import CosimError

SUPPORTED = "FMI 2.0 and FMI 3.0 co-simulation and Model Exchange"

#: The FMI type names of each version mapped onto the master's three transfer types.
TYPE_KIND = {
    "Real": "real", "Float64": "real", "Float32": "real",
    "Integer": "int", "Int32": "int", "Int16": "int", "Int8": "int",
    "UInt32": "int", "UInt16": "int", "UInt8": "int", "Int64": "int", "UInt64": "int",
    "Enumeration": "int",
    "Boolean": "bool",
    "String": "string",
}


@dataclass(frozen=True)
class Variable:
    """The facts about one FMU variable that the master needs (resolved once, at load)."""

    name: str
    value_reference: int
    type: str          # FMI type name as in the model description (Real, Float64, Integer, ...)
    kind: str          # real | int | bool | string
    causality: str     # parameter | calculatedParameter | input | output | local | independent
    variability: str   # constant | fixed | tunable | discrete | continuous
    initial: str | None
    start: object
    unit: str | None
    description: str | None
    min: float | None = None   # the declared range (outputs: the default run-time guard of cosim.plan)
    max: float | None = None

    @property
    def is_settable_before_init(self) -> bool:
        """FMI 2 §3.2.3 / FMI 3 §2.4.7: which variables may get a start value in Instantiated."""
        if self.causality == "input":
            return True
        if self.variability == "constant":
            return False
        return self.initial in ("exact", "approx")


@dataclass
class FmuInfo:
    """A validated FMU archive: path, model description and variables by name."""

    path: Path
    model_description: ModelDescription
    variables: dict[str, Variable]

    @property
    def fmi_version(self) -> str:
        return self.model_description.fmiVersion

    @property
    def token(self) -> str:
        """The FMI 2 GUID or FMI 3 instantiation token."""
        return self.model_description.guid

    @property
    def model_identifier(self) -> str:
        md = self.model_description
        return (md.coSimulation or md.modelExchange).modelIdentifier

    @property
    def model_name(self) -> str:
        return self.model_description.modelName

    @property
    def units(self) -> dict:
        """The FMU's UnitDefinitions as cosim.units.UnitDef by name."""
        from .units import units_of
        return units_of(self.model_description)


def _platform_dir(fmi_version: str) -> str:
    return fmpy.platform_tuple if fmi_version.startswith("3") else fmpy.platform


def _unit_of(v: ScalarVariable) -> str | None:
    if v.unit:
        return v.unit
    if v.declaredType is not None and getattr(v.declaredType, "unit", None):
        return v.declaredType.unit
    return None


#: FMI 3 types the adapters exchange (others would need their own get/set calls).
FMI3_TRANSFER = {"Float64", "Int32", "Boolean", "String"}


def _to_variable(v: ScalarVariable, fmi3: bool = False) -> Variable:
    kind = TYPE_KIND.get(v.type, "other")
    if fmi3 and v.type not in FMI3_TRANSFER:
        kind = "other"   # Float32, Int8..Int64, UInt*, Enumeration: not exchanged (cannot be connected)
    start = v.start
    if isinstance(start, str) and kind in ("real", "int", "bool"):
        start = _parse_start(start, kind)
    initial = v.initial
    if initial is None:  # defaults of FMI 2 table "initial" / FMI 3 same rules
        if v.causality in ("parameter",) and v.variability in ("fixed", "tunable"):
            initial = "exact"
        elif v.causality == "input":
            initial = None
        elif v.causality in ("output", "local") and start is not None:
            initial = "exact" if v.variability in ("constant",) else "approx"
        elif v.causality == "calculatedParameter":
            initial = "calculated"
    return Variable(
        name=v.name, value_reference=int(v.valueReference), type=v.type, kind=kind,
        causality=v.causality, variability=v.variability, initial=initial, start=start,
        unit=_unit_of(v), description=v.description,
        min=_limit(v, "min") if kind == "real" else None, max=_limit(v, "max") if kind == "real" else None,
    )


def _limit(v: ScalarVariable, which: str) -> float | None:
    """The variable's declared min or max (its own, else its declared type's), as a float."""
    text = getattr(v, which, None)
    if text is None and v.declaredType is not None:
        text = getattr(v.declaredType, which, None)
    try:
        return None if text is None else float(str(text).split()[0])
    except (ValueError, IndexError):
        return None


def _parse_start(text: str, kind: str) -> object:
    first = text.split()[0] if text.split() else text
    try:
        if kind == "real":
            return float(first)
        if kind == "int":
            return int(first)
        return first.lower() in ("true", "1")
    except ValueError:
        return text


def check_fmu_file(path: Path) -> None:
    """Raise a CosimError if ``path`` is not even a readable FMU archive."""
    if not path.exists():
        raise CosimError(f"FMU not found: {path} (check the path; relative paths are relative to the system file)")
    if path.is_dir():
        raise CosimError(f"{path} is a directory, not an .fmu archive (zip it or point to the .fmu file)")
    if not zipfile.is_zipfile(path):
        raise CosimError(f"{path} is not an FMU: it is not a zip archive (an .fmu must be a zip file; was it copied completely?)")
    with zipfile.ZipFile(path) as archive:
        names = set(archive.namelist())
    if "modelDescription.xml" not in names:
        raise CosimError(f"{path} is a zip archive but has no modelDescription.xml at its top level (not an FMU; re-export it)")


@lru_cache(maxsize=64)
def _load_cached(path_str: str, mtime_ns: int, size: int) -> FmuInfo:
    path = Path(path_str)
    check_fmu_file(path)
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain Exceptions on broken XML
        raise CosimError(f"{path}: cannot read modelDescription.xml ({exc}); the FMU is malformed, re-export it") from exc
    version = md.fmiVersion or "?"
    if version.startswith("1"):
        raise CosimError(f"{path} is an FMI {version} FMU; cosim supports {SUPPORTED} (re-export as FMI 2.0 or 3.0)")
    if not (version.startswith("2") or version.startswith("3")):
        raise CosimError(f"{path} declares fmiVersion {version!r}; cosim supports {SUPPORTED}")
    if md.coSimulation is None and md.modelExchange is None:   # Model Exchange runs under cosim.me
        only = " (only Scheduled Execution)" if getattr(md, "scheduledExecution", None) else ""
        raise CosimError(f"{path} has no co-simulation or Model Exchange interface{only}; cosim supports "
                         f"{SUPPORTED} (re-export it with co-simulation enabled)")
    variables: dict[str, Variable] = {}
    for v in md.modelVariables:
        variables[v.name] = _to_variable(v, fmi3=version.startswith("3"))
    return FmuInfo(path=path, model_description=md, variables=variables)


def load_fmu_info(path: Path | str) -> FmuInfo:
    """Read and check an FMU's model description (cached per file state)."""
    path = Path(path).resolve()
    if not path.exists():
        check_fmu_file(path)
    stat = path.stat()
    return _load_cached(str(path), stat.st_mtime_ns, stat.st_size)


def platforms_in(path: Path) -> list[str]:
    """The ``binaries/<platform>`` folders present in the archive (FMI 2 and FMI 3 names)."""
    with zipfile.ZipFile(path) as archive:
        found = {n.split("/")[1] for n in archive.namelist()
                 if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[1] and not n.endswith("/") }
    return sorted(found)


def has_sources(path: Path) -> bool:
    with zipfile.ZipFile(path) as archive:
        return any(n.startswith("sources/") and not n.endswith("/") for n in archive.namelist())


def check_binary(info: FmuInfo) -> None:
    """Raise if the FMU has no binary for this machine's platform."""
    platform = _platform_dir(info.fmi_version)
    identifier = info.model_identifier
    ext = fmpy.sharedLibraryExtension
    expected = f"binaries/{platform}/{identifier}{ext}"
    with zipfile.ZipFile(info.path) as archive:
        names = set(archive.namelist())
    if expected not in names:
        present = platforms_in(info.path) or ["none"]
        hint = " (it ships sources/: rebuild it with `fmpy compile`)" if has_sources(info.path) else ""
        raise CosimError(
            f"{info.path.name} has no binary for this platform ({platform}): expected {expected}, "
            f"platforms present: {', '.join(present)}{hint}")


def describe(info: FmuInfo) -> str:
    """Human-readable summary for ``cosim info``: variables, capabilities, platforms."""
    md = info.model_description
    cs = md.coSimulation
    lines = [
        f"FMU          {info.path}",
        f"model        {md.modelName}",
        f"FMI version  {md.fmiVersion}",
        f"token        {md.guid}",
        f"generated by {md.generationTool or '-'}",
        "interfaces   " + ", ".join(k for k, v in (("co-simulation", md.coSimulation),
                                                     ("model exchange", md.modelExchange)) if v),
        "platforms    " + (", ".join(platforms_in(info.path)) or "none") + (" + sources" if has_sources(info.path) else ""),
    ]
    if md.defaultExperiment is not None:
        de = md.defaultExperiment
        lines.append(f"default exp. start={de.startTime} stop={de.stopTime} step={de.stepSize} tol={de.tolerance}")
    if cs is not None:
        caps = []
        for attr in ("canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate", "canSerializeFMUstate",
                     "providesDirectionalDerivative", "canInterpolateInputs", "needsExecutionTool"):
            val = getattr(cs, attr, None)
            if val is not None:
                caps.append(f"{attr}={'yes' if val else 'no'}")
        if getattr(cs, "fixedInternalStepSize", None):
            caps.append(f"fixedInternalStepSize={cs.fixedInternalStepSize}")
        lines.append("capabilities " + (", ".join(caps) or "-"))
    lines.append("")
    header = f"{'name':32} {'causality':20} {'variability':11} {'type':8} {'unit':8} {'start':>12}  description"
    lines.append(header)
    lines.append("-" * len(header))
    order = {"parameter": 0, "calculatedParameter": 1, "input": 2, "output": 3, "local": 4, "independent": 5}
    for v in sorted(info.variables.values(), key=lambda v: (order.get(v.causality, 9), v.name)):
        start = "" if v.start is None else str(v.start)
        lines.append(f"{v.name:32} {v.causality:20} {v.variability:11} {v.type:8} {(v.unit or ''):8} {start:>12}  {v.description or ''}")
    return "\n".join(lines)
