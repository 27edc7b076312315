"""Opening FMU archives: every way an FMU file can be unusable becomes one clear CosimError."""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import socket
import stat
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping
from xml.etree import ElementTree

import fmpy
from fmpy.model_description import ModelDescription, ScalarVariable, read_model_description

from .errors import CosimError
from .fmitypes import TYPES, kind_of, parse_binary

SUPPORTED = "FMI 2.0 and FMI 3.0 co-simulation and Model Exchange"

#: The FMI type names of each version mapped onto the master's bus kinds (cosim.fmitypes is the table).
TYPE_KIND = {name: t.kind for name, t in TYPES.items()}


@dataclass(frozen=True)
class Variable:
    """The facts about one FMU variable that the master needs (resolved once, at load)."""

    name: str
    value_reference: int
    type: str          # FMI type name as in the model description (Real, Float64, Integer, ...)
    kind: str          # bus kind (cosim.fmitypes): real | int | uint | bool | string | binary | other
    causality: str     # parameter | calculatedParameter | input | output | local | independent
    variability: str   # constant | fixed | tunable | discrete | continuous
    initial: str | None
    start: object
    unit: str | None
    description: str | None
    min: float | None = None   # the declared range (outputs: the default run-time guard of cosim.plan)
    max: float | None = None
    shape: tuple[int, ...] = ()   # FMI 3 arrays: the size of each dimension (() for a scalar)
    dimensions: tuple[tuple[int | None, int | None], ...] = ()   # (fixed size, or value reference of its size)
    items: tuple[int, ...] | None = None   # Enumeration: the values of its items
    relative: bool = False     # relativeQuantity: a difference (10 degC of difference are 10 K: no unit offset)

    @property
    def size(self) -> int:
        """Number of values (FMI 3 nValues): the product of the shape, 1 for a scalar."""
        n = 1
        for d in self.shape:
            n *= d
        return n

    @property
    def is_array(self) -> bool:
        return bool(self.dimensions)

    def element_offset(self, index: tuple[int, ...]) -> int | None:
        """The row-major position of element ``index`` (1-based, one per dimension), or None if outside."""
        if len(index) != len(self.shape) or not all(1 <= i <= d for i, d in zip(index, self.shape, strict=True)):
            return None
        pos = 0
        for i, d in zip(index, self.shape, strict=True):
            pos = pos * d + (i - 1)
        return pos

    def element_names(self) -> list[str]:
        """``name[1]``, ``name[2]``, ... (2-D: ``name[1,1]``, ``name[1,2]``, ...): row-major, 1-based."""
        if not self.dimensions:
            return [self.name]
        import itertools
        return [f"{self.name}[{','.join(str(i + 1) for i in index)}]"
                for index in itertools.product(*(range(d) for d in self.shape))]

    @property
    def is_settable_before_init(self) -> bool:
        """FMI 2 §3.2.3 / FMI 3 §2.4.7: which variables may get a start value in Instantiated."""
        if self.causality in ("input", "structuralParameter"):
            return True
        if self.variability == "constant":
            return False
        return self.initial in ("exact", "approx")


_ELEMENT = re.compile(r"^(.+)\[([0-9]+(?:\s*,\s*[0-9]+)*)\]$")


def parse_element(name: str) -> tuple[str, tuple[int, ...] | None]:
    """``"y[2]"`` -> ``("y", (2,))``, ``"m[1,3]"`` -> ``("m", (1, 3))``; other names -> ``(name, None)``.

    (A variable whose own name ends in brackets, FMI 2 style ``x[1]``, is looked up by its name first.)"""
    m = _ELEMENT.match(name)
    if m is None:
        return name, None
    return m.group(1), tuple(int(x) for x in m.group(2).split(","))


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


def _to_variable(v: ScalarVariable, fmi3: bool = False) -> Variable:
    kind = kind_of(v.type)
    dimensions = tuple((d.start, d.valueReference) for d in getattr(v, "dimensions", None) or ())
    shape = tuple(int(n) for n in (v.shape or ())) if dimensions else ()
    start = v.start
    if isinstance(start, str):
        start = _parse_start(start, kind, bool(dimensions))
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
        shape=shape, dimensions=dimensions, items=_items(v) if v.type == "Enumeration" else None,
        relative=bool(getattr(v.declaredType, "relativeQuantity", False)) if v.declaredType is not None else False,
    )


def _items(v: ScalarVariable) -> tuple[int, ...] | None:
    items = getattr(v.declaredType, "items", None) if v.declaredType is not None else None
    try:
        return tuple(int(i.value) for i in items) if items else None
    except (TypeError, ValueError):
        return None


def _limit(v: ScalarVariable, which: str) -> float | None:
    """The variable's declared min or max (its own, else its declared type's), as a float."""
    text = getattr(v, which, None)
    if text is None and v.declaredType is not None:
        text = getattr(v.declaredType, which, None)
    try:
        return None if text is None else float(str(text).split()[0])
    except (ValueError, IndexError):
        return None


def _parse_start(text: str, kind: str, array: bool = False) -> object:
    """A start value from the model description's text (arrays: a tuple of the values, row-major)."""
    if kind == "string":
        return text
    if kind == "binary":
        data = parse_binary(text)
        return text if data is None else data
    if kind not in ("real", "int", "uint", "bool"):
        return text
    parts = text.split() or [text]
    try:
        values = [_parse_one(p, kind) for p in (parts if array else parts[:1])]
    except ValueError:
        return text
    return tuple(values) if array else values[0]


def _parse_one(text: str, kind: str) -> object:
    if kind == "real":
        return float(text)
    if kind in ("int", "uint"):
        return int(text)
    return text.lower() in ("true", "1")


def _entry_names(archive: zipfile.ZipFile) -> list[str]:
    """Entry names with Windows separators normalised (archives zipped on Windows may use ``\\``)."""
    return [n.replace("\\", "/") for n in archive.namelist()]


def _open_archive(path: Path) -> zipfile.ZipFile:
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise CosimError(f"{path}: the zip archive is damaged ({exc}); re-copy or re-export the FMU") from None


def check_fmu_file(path: Path) -> None:
    """Raise a CosimError if ``path`` is not even a readable FMU archive."""
    if not path.exists():
        raise CosimError(f"FMU not found: {path} (check the path; relative paths are relative to the system file)")
    if path.is_dir():
        raise CosimError(f"{path} is a directory, not an .fmu archive (zip it or point to the .fmu file)")
    if not zipfile.is_zipfile(path):
        raise CosimError(f"{path} is not an FMU: it is not a zip archive (an .fmu must be a zip file; was it copied completely?)")
    with _open_archive(path) as archive:
        names = set(_entry_names(archive))
    if "modelDescription.xml" not in names:
        raise CosimError(f"{path} is a zip archive but has no modelDescription.xml at its top level (not an FMU; re-export it)")


#: fmiVersion values cosim runs: "2.0", and "3.0" with optional minor/patch/suffix (FMI 3 schema).
_FMI_VERSION = re.compile(r"^(2\.0|3\.(0|[1-9][0-9]*)(\.(0|[1-9][0-9]*))?(-.+)?)$")


def _check_fmi_version(path: Path) -> None:
    """A clear message for a missing or malformed fmiVersion before fmpy parses the rest."""
    try:
        with _open_archive(path) as archive:
            data = archive.read(next(n for n in archive.namelist() if n.replace("\\", "/") == "modelDescription.xml"))
        _, root = next(ElementTree.iterparse(io.BytesIO(data), events=("start",)))   # the root element only
    except (ElementTree.ParseError, zipfile.BadZipFile, zlib.error, EOFError, StopIteration, ValueError) as exc:
        raise CosimError(f"{path}: cannot read modelDescription.xml ({exc}); the FMU is malformed, re-export it") from None
    version = root.get("fmiVersion")
    if root.tag != "fmiModelDescription":
        raise CosimError(f"{path}: modelDescription.xml has root element <{root.tag}>, not <fmiModelDescription> "
                         "(not an FMU model description; re-export it)")
    if version is None:
        raise CosimError(f"{path}: modelDescription.xml has no fmiVersion attribute (it must say \"2.0\" or \"3.0\"; "
                         "re-export the FMU)")
    if version.strip().startswith("1."):
        raise CosimError(f"{path} is an FMI {version.strip()} FMU; cosim supports {SUPPORTED} (re-export as FMI 2.0 or 3.0)")
    if not _FMI_VERSION.match(version):
        raise CosimError(f"{path}: modelDescription.xml declares fmiVersion {version!r}, which is not an FMI version "
                         f"cosim knows (\"2.0\" or \"3.0\"; cosim supports {SUPPORTED})")


@lru_cache(maxsize=64)
def _load_cached(path_str: str, mtime_ns: int, size: int) -> FmuInfo:
    path = Path(path_str)
    check_fmu_file(path)
    _check_fmi_version(path)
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
    root = _model_description_root(path)
    for name, relative in _relative_quantities(root).items():   # (fmpy does not read the variable's own)
        if name in variables and variables[name].kind == "real":
            variables[name] = replace(variables[name], relative=relative)
    if version.startswith("3"):
        for name, starts in _text_array_starts(root).items():
            if name in variables:   # (fmpy keeps only the first <Start> of a String / Binary array)
                var = variables[name]
                variables[name] = replace(var, start=tuple(_parse_start(x, var.kind) for x in starts))
    return FmuInfo(path=path, model_description=md, variables=variables)


def _model_description_root(path: Path) -> ElementTree.Element:
    with _open_archive(path) as archive:
        data = archive.read(next(n for n in archive.namelist() if n.replace("\\", "/") == "modelDescription.xml"))
    return ElementTree.fromstring(data)


def _relative_quantities(root: ElementTree.Element) -> dict[str, bool]:
    """Variables that set ``relativeQuantity`` themselves (FMI 2 on ``<Real>``, FMI 3 on ``<Float64>`` /
    ``<Float32>``): a difference, so unit offsets (degC -> K) do not apply. It overrides the declared type's."""
    out: dict[str, bool] = {}
    for element in root.iterfind("ModelVariables/*"):
        typed = element.find("Real") if element.tag == "ScalarVariable" else element
        flag = typed.get("relativeQuantity") if typed is not None else None
        if flag is not None:
            out[element.get("name", "")] = flag.strip() in ("true", "1")
    return out


def _text_array_starts(root: ElementTree.Element) -> dict[str, list[str]]:
    """The start values of FMI 3 String and Binary arrays: one ``<Start value=...>`` per element."""
    out: dict[str, list[str]] = {}
    for element in root.iterfind("ModelVariables/*"):
        if element.tag in ("String", "Binary") and element.find("Dimension") is not None:
            starts = [s.get("value", "") for s in element.iterfind("Start")]
            if starts:
                out[element.get("name", "")] = starts
    return out


def sized(info: FmuInfo, values: Mapping[str, Any]) -> tuple[FmuInfo, list[str]]:
    """The FMU with its arrays sized from its structural parameters, and what is wrong with them.

    A ``<Dimension valueReference=...>`` takes the value given for that variable in ``values``
    (the component's parameters and start values), else its start value. A size must be a
    non-negative integer held by a structural parameter or a constant.
    """
    by_vr = {v.value_reference: v for v in info.variables.values()}
    problems: list[str] = []
    changed: dict[str, Variable] = {}
    for var in info.variables.values():
        if not any(vr is not None for _, vr in var.dimensions):
            continue
        shape = []
        for fixed, vr in var.dimensions:
            if vr is None:
                shape.append(int(fixed or 0))
                continue
            holder = by_vr.get(vr)
            size = values.get(holder.name, holder.start) if holder is not None else None
            if holder is None or holder.kind not in ("int", "uint") or \
                    holder.causality not in ("structuralParameter",) and holder.variability != "constant":
                problems.append(f"array {var.name!r}: its dimension refers to value reference {vr}, which is not a "
                                "structural parameter or constant of an integer type (the model description is "
                                "malformed; re-export the FMU)")
                break
            if isinstance(size, bool) or not isinstance(size, int) or size < 0:
                if holder.name not in values:   # (a value given in the system file is reported where it is given)
                    problems.append(f"array {var.name!r}: its size {holder.name} = {size!r} is not a non-negative "
                                    "integer (the model description is malformed; re-export the FMU)")
                break
            shape.append(size)
        else:
            if tuple(shape) != var.shape:
                changed[var.name] = replace(var, shape=tuple(shape))
    if not changed:
        return info, problems
    return FmuInfo(path=info.path, model_description=info.model_description,
                   variables={**info.variables, **changed}), problems


def size_holders(info: FmuInfo) -> dict[str, list[str]]:
    """Structural parameters that size arrays -> the arrays they size."""
    by_vr = {v.value_reference: v for v in info.variables.values()}
    out: dict[str, list[str]] = {}
    for var in info.variables.values():
        for _, vr in var.dimensions:
            holder = by_vr.get(vr) if vr is not None else None
            if holder is not None:
                out.setdefault(holder.name, []).append(var.name)
    return out


def load_fmu_info(path: Path | str) -> FmuInfo:
    """Read and check an FMU's model description (cached per file state)."""
    path = Path(path).resolve()
    if not path.exists():
        check_fmu_file(path)
    stat = path.stat()
    return _load_cached(str(path), stat.st_mtime_ns, stat.st_size)


def archive_names(path: Path) -> frozenset[str]:
    """The archive's entry names (normalised), read once per file state: every adapter checks its binary."""
    st = Path(path).stat()
    return _archive_names(str(path), st.st_mtime_ns, st.st_size)


@lru_cache(maxsize=64)
def _archive_names(path: str, mtime_ns: int, size: int) -> frozenset[str]:
    with _open_archive(Path(path)) as archive:
        return frozenset(_entry_names(archive))


def platforms_in(path: Path) -> list[str]:
    """The ``binaries/<platform>`` folders present in the archive (FMI 2 and FMI 3 names)."""
    with _open_archive(path) as archive:
        found = {n.split("/")[1] for n in _entry_names(archive)
                 if n.startswith("binaries/") and n.count("/") >= 2 and n.split("/")[1] and not n.endswith("/")}
    return sorted(found)


def has_sources(path: Path) -> bool:
    with _open_archive(path) as archive:
        return any(n.startswith("sources/") and not n.endswith("/") for n in _entry_names(archive))


def binary_entry(info: FmuInfo, identifier: str | None = None) -> str:
    """The archive entry of this platform's binary (``binaries/<platform>/<identifier><ext>``)."""
    return f"binaries/{_platform_dir(info.fmi_version)}/{identifier or info.model_identifier}{fmpy.sharedLibraryExtension}"


#: (id of an FmuInfo, model identifier) -> that FmuInfo, whose archive has the binary: a sweep makes an
#: adapter per run, and the check's stat of the file was a third of making one
_BINARY_FOUND: dict[tuple[int, str], FmuInfo] = {}


def check_binary(info: FmuInfo, identifier: str | None = None) -> None:
    """Raise if the FMU has no binary for this machine's platform (checked once per parsed FMU)."""
    key = (id(info), identifier or "")
    if _BINARY_FOUND.get(key) is info:
        return
    _check_binary(info, identifier)
    if len(_BINARY_FOUND) >= 256:
        _BINARY_FOUND.clear()
    _BINARY_FOUND[key] = info


def _check_binary(info: FmuInfo, identifier: str | None) -> None:
    platform = _platform_dir(info.fmi_version)
    expected = binary_entry(info, identifier)
    if expected not in archive_names(info.path):
        present = platforms_in(info.path) or ["none"]
        hint = " (it ships sources/: rebuild it with `fmpy compile`)" if has_sources(info.path) else ""
        raise CosimError(
            f"{info.path.name} has no binary for this platform ({platform}): expected {expected}, "
            f"platforms present: {', '.join(present)}{hint}")


# ---------------------------------------------------------------------------------------------
# extraction
# ---------------------------------------------------------------------------------------------

def _is_link(member: zipfile.ZipInfo) -> bool:
    return stat.S_ISLNK(member.external_attr >> 16)


def _safe_entry(path: Path, member: zipfile.ZipInfo) -> str:
    """The normalised relative name of an entry; refuse anything that could land outside the folder."""
    name = member.filename.replace("\\", "/")
    parts = [p for p in name.split("/") if p not in ("", ".")]
    if name.startswith("/") or re.match(r"^[A-Za-z]:", name) or ".." in parts:
        raise CosimError(f"{path.name}: archive entry {member.filename!r} points outside the FMU (an absolute path "
                         "or '..'); refusing to extract it (re-zip the FMU with relative paths)")
    if _is_link(member):
        raise CosimError(f"{path.name}: archive entry {member.filename!r} is a symbolic link; cosim does not extract "
                         "links (re-zip the FMU with the files themselves)")
    return "/".join(parts)


def extract_fmu(path: Path, dest: Path) -> None:
    """Unpack an FMU archive into ``dest``: names with ``\\`` normalised, nothing outside ``dest``.

    Absolute entries, ``..`` components and symbolic links are refused with a one-line error
    (zipfile alone would silently rewrite the first two and write links as small text files).
    """
    root = dest.resolve()
    try:
        with _open_archive(path) as archive:
            for member in archive.infolist():
                rel = _safe_entry(path, member)
                if not rel:
                    continue
                target = root / rel
                if root not in target.parents:   # cannot happen after _safe_entry; kept as the last line of defence
                    raise CosimError(f"{path.name}: archive entry {member.filename!r} points outside the FMU")
                if member.is_dir() or member.filename.endswith("\\"):
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with archive.open(member) as src, open(target, "wb") as out:
                    shutil.copyfileobj(src, out)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, RuntimeError) as exc:
        raise CosimError(f"{path.name}: the archive cannot be unpacked ({exc}); it is damaged or uses a zip "
                         "feature other tools do not support (encryption, an unusual compression): re-export it") from None


# ---------------------------------------------------------------------------------------------
# temporary folders: our own, marked with their owner, cleaned when the owner is gone
# ---------------------------------------------------------------------------------------------

TEMP_PREFIX = "cosim-"
#: File in each of our temporary folders: who made it (pid, process start, host).
OWNER_MARKER = ".cosim-owner"
_STALE_CHECKED = False


def _process_start(pid: int) -> int | None:
    """The process's start time in clock ticks since boot (Linux), to tell a reused pid apart."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
        return int(fields[19])
    except (OSError, IndexError, ValueError):
        return None


def process_alive(pid: int) -> bool:
    """Whether a process of that pid exists on this host (another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _owner_alive(owner: dict) -> bool:
    pid = owner.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return True   # not ours to judge
    if not process_alive(pid):
        return False
    start = owner.get("start")
    return start is None or _process_start(pid) in (None, start)


def _read_owner(folder: Path) -> dict | None:
    """The marker of one of our folders, or None if this is not (recognisably) ours."""
    marker = folder / OWNER_MARKER
    try:
        st = marker.lstat()
        if not stat.S_ISREG(st.st_mode) or st.st_size > 4096:
            return None
        owner = json.loads(marker.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(owner, dict) or owner.get("tool") != "cabin-cosim" or owner.get("host") != socket.gethostname():
        return None
    return owner


def clean_stale_temp_dirs(tmp: Path | None = None) -> list[Path]:
    """Remove our temporary folders left by runs whose process is gone (killed): returns what was removed.

    Only directories named ``cosim-*`` owned by this user, with a marker written by cabin-cosim on
    this host whose process no longer exists (or whose pid now belongs to a later process).
    """
    base = Path(tmp or tempfile.gettempdir())
    removed: list[Path] = []
    try:
        entries = list(os.scandir(base))
    except OSError:
        return removed
    uid = os.getuid() if hasattr(os, "getuid") else None
    for entry in entries:
        try:
            if not entry.name.startswith(TEMP_PREFIX) or not entry.is_dir(follow_symlinks=False):
                continue
            if uid is not None and entry.stat(follow_symlinks=False).st_uid != uid:
                continue
        except OSError:
            continue
        owner = _read_owner(Path(entry.path))
        if owner is not None and not _owner_alive(owner):
            shutil.rmtree(entry.path, ignore_errors=True)
            removed.append(Path(entry.path))
    return removed


def owned_temp_dir(label: str) -> Path:
    """A new temporary folder ``cosim-<label>-*`` marked with this process as its owner.

    The first call of a process also removes stale folders of earlier, killed runs.
    """
    global _STALE_CHECKED
    if not _STALE_CHECKED:
        _STALE_CHECKED = True
        clean_stale_temp_dirs()
    safe = re.sub(r"[^A-Za-z0-9_.-]", "_", label)[:40]
    folder = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{safe}-"))
    pid = os.getpid()
    owner = {"tool": "cabin-cosim", "pid": pid, "start": _process_start(pid), "host": socket.gethostname()}
    (folder / OWNER_MARKER).write_text(json.dumps(owner))
    return folder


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
    header = f"{'name':32} {'causality':20} {'variability':11} {'type':12} {'unit':8} {'start':>12}  description"
    lines.append(header)
    lines.append("-" * len(header))
    order = {"structuralParameter": 0, "parameter": 0, "calculatedParameter": 1, "input": 2, "output": 3, "local": 4,
             "independent": 5}
    for v in sorted(info.variables.values(), key=lambda v: (order.get(v.causality, 9), v.name)):
        start = "" if v.start is None else " ".join(map(str, v.start)) if isinstance(v.start, tuple) else \
            ("0x" + v.start.hex() if isinstance(v.start, bytes) else str(v.start))
        lines.append(f"{v.name:32} {v.causality:20} {v.variability:11} {_type_text(info, v):12} {(v.unit or ''):8} "
                     f"{start:>12}  {v.description or ''}")
    return "\n".join(lines)


def _type_text(info: FmuInfo, v: Variable) -> str:
    """``Float64``, ``Float64[3]``, ``Float64[2,3]``, ``Float64[n]`` (sized by the structural parameter n)."""
    if not v.dimensions:
        return v.type
    by_vr = {x.value_reference: x.name for x in info.variables.values()}
    dims = [str(fixed) if vr is None else by_vr.get(vr, f"vr{vr}") for fixed, vr in v.dimensions]
    return f"{v.type}[{','.join(dims)}]"
