"""SSP 1.0 (System Structure and Parameterization): import an .ssp as a system, export a system as .ssp.

The route to other tools: an exported archive holds the FMUs (``resources/``), the components,
their parameter values (inline ``ssv:ParameterSet`` named ``initialValues``), the connections
(with ``ssc:LinearTransformation`` for scale/offset and unit conversion) and the default
experiment. CSV input tables and constants have no SSP 1.0 equivalent: export turns each
``[[inputs]]`` entry into a small generic table FMU (``cosim.table_fmu``) with connections to the
inputs it drives, so an exported system runs the same everywhere.

Timing of the table FMUs: after ``doStep(t, h)`` they output the table at ``t + h`` (during
initialization: at the start time), and the exported Gauss-Seidel order steps them after every
other component. So a component stepping from t_n sees the table's value at t_n, as with
``[[inputs]]`` in cosim, both under Gauss-Seidel and under Jacobi (ecospy exchanges values at
the communication points like Jacobi). Measured on the paper scenarios: the inputs reach the
plant bit for bit in cosim and in ecospy. Two things still differ between masters, neither from
the tables: initialization of an algebraic loop (plant force feed-through with the controller;
the masters make different numbers and kinds of passes, a transient of ~1e-3 of the range that
decays in about a second), and ecospy's ``get_real`` after a step reads outputs after the next
inputs were set, so a direct-feedthrough output (e.g. an acceleration fed by the manoeuvre
input) shows the input at t_n+1 there, while the coupling itself is the same.

Units and mappings. Connectors carry the FMUs' units (``ssc:Real unit="mm"``, defined in
``ssd:Units``). A connection between variables of different units holds the whole transform cosim
applies (unit conversion, mapping sign and scale, explicit scale/offset) as its
``ssc:LinearTransformation`` and says ``suppressUnitConversion="true"``, so a master converts
exactly once whether it reads units or not; importing a foreign SSP without that flag, cosim
converts units first and applies the transformation after, as SSP 1.0 says.

The cabin-cosim annotation (``ssc:Annotation type="org.cabin-cosim"``, elements in the namespace
``urn:org.cabin-cosim:ssp:1``, prefix ``cosim``) keeps what SSP 1.0 cannot say, so that cosim
re-imports the system it exported and runs it bit for bit:

* on the root: ``step``, ``algorithm``, ``order`` (also readable by older cosim) and
  ``cosim:System version="1" connections="<digest>"`` with one ``cosim:Connection from to scale
  offset`` per connection and input column *as the system file names them* (interface names of
  mapped components) and ``cosim:Outputs [interval]`` with the recorded ``cosim:Variable`` patterns;
* on a component: ``cosim:Component`` with ``interface``, ``solver``, ``solver_step``,
  ``tolerance``, ``isolate``, ``timeout``, ``logging``, ``guards``, ``step_multiple`` where they
  differ from the defaults, and ``mapping="resources/<name>.mapping.toml"`` (the mapping file,
  with its interface file next to it when it is not an installed one).

If another tool edits the SSD's connections, the digest no longer matches and cosim uses the SSD
as it is (FMU names, no mappings), with a warning. ``export_notes`` lists what other masters will
not see (Model Exchange only FMUs, the settings above, interface names).
"""

from __future__ import annotations

import atexit
import math
import shutil
import tempfile
import zipfile
import zlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence, cast

from .errors import CosimError, ValidationError
from .fmu import FmuInfo, load_fmu_info, owned_temp_dir
from .system import (ComponentSpec, Connection, Experiment, InputTable, Outputs, ResolvedSystem, SystemSpec,
                     split_name)

if TYPE_CHECKING:
    import numpy as np

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

_TYPE_TAGS = {"real": "Real", "int": "Integer", "bool": "Boolean", "string": "String"}
PARAMETER_SET = "initialValues"


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


# ---------------------------------------------------------------------------------------------
# import
# ---------------------------------------------------------------------------------------------

def import_ssp(path: Path | str, *, extract_to: Path | None = None, step: float | None = None) -> SystemSpec:
    """Read an .ssp archive (or an unpacked directory with SystemStructure.ssd) into a SystemSpec.

    Every value that is not what SSP 1.0 says it is (a number that is not one, an unknown
    boolean) is reported at once, one line each, naming the file, the element and the attribute.
    """
    path = Path(path)
    root_dir = _unpack(path, extract_to)
    ssd = root_dir / "SystemStructure.ssd"
    if not ssd.exists():
        raise CosimError(f"{root_dir} has no SystemStructure.ssd")
    label = f"{path}/SystemStructure.ssd"
    root = _parse_xml(ssd, label)
    system = root.find("ssd:System", NS)
    if system is None:
        raise CosimError(f"{label}: no <ssd:System> element")
    if system.find("ssd:Elements/ssd:System", NS) is not None:
        raise CosimError(f"{label}: nested sub-systems are not supported (flatten the system)")
    problems: list[str] = []
    components = {}
    for comp in system.findall("ssd:Elements/ssd:Component", NS):
        spec = _component(comp, root_dir, path, label, problems)
        if spec is not None:
            components[spec.name] = spec
    connections = [_unsuppress(c, el, components) if el.get("suppressUnitConversion") in ("true", "1") else c
                   for el in system.findall("ssd:Connections/ssd:Connection", NS)
                   if (c := _connection(el, label, problems)) is not None]
    experiment = _experiment(root, label, step, problems)
    if problems:
        raise ValidationError(problems)
    result = SystemSpec(experiment=experiment, components=components, connections=connections, outputs=Outputs(),
                        path=path)
    return _read_cosim_annotation(root, system, result, root_dir)   # cabin-cosim's own export: the system as it was


def _unpack(path: Path, extract_to: Path | None) -> Path:
    """The directory holding SystemStructure.ssd: ``path`` itself, or the archive extracted."""
    if not path.exists():
        raise CosimError(f"SSP file not found: {path}")
    if path.is_dir():
        return path
    if not zipfile.is_zipfile(path):
        raise CosimError(f"{path} is not an SSP archive (not a zip file)")
    if extract_to is None:
        root_dir = owned_temp_dir("ssp")   # marked: a killed run's folder is removed by a later run
        atexit.register(shutil.rmtree, root_dir, ignore_errors=True)   # the FMUs are used until exit
    else:
        root_dir = Path(extract_to)
    try:
        with zipfile.ZipFile(path) as z:
            if "SystemStructure.ssd" not in z.namelist():
                raise CosimError(f"{path} has no SystemStructure.ssd at its top level (not an SSP archive)")
            z.extractall(root_dir)
    except (zipfile.BadZipFile, EOFError, zlib.error) as exc:   # a bad CRC, a truncated or corrupted member
        raise CosimError(f"{path}: damaged SSP archive ({exc}); export or download it again") from None
    return root_dir


def _parse_xml(file: Path, label: str) -> ET.Element:
    try:
        return ET.parse(file).getroot()
    except ET.ParseError as exc:
        raise CosimError(f"{label}: malformed XML: {exc}") from None
    except OSError as exc:
        raise CosimError(f"{label}: cannot read it ({exc.strerror or exc})") from None


def _tag(el: ET.Element) -> str:
    """'<ssv:Real>' for messages."""
    uri, _, local = el.tag.rpartition("}")
    prefix = next((p for p, u in NS.items() if u == uri.lstrip("{")), None)
    return f"<{prefix}:{local}>" if prefix else f"<{local}>"


def _number(el: ET.Element, attr: str, default: float, where: str, problems: list[str]) -> float:
    """A finite xs:double attribute; a bad one is reported with file, element and attribute."""
    raw = el.get(attr)
    return default if raw is None else _float(raw, f"{_tag(el)} {attr}={raw!r}", default, where, problems)


def _float(raw: str, what: str, default: float, where: str, problems: list[str]) -> float:
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        problems.append(f"{where}: {what} is not a finite number")
        return default
    return value


def _value(el: ET.Element, where: str, problems: list[str]) -> object | None:
    """The value of an <ssv:Real/Integer/Boolean/String/Enumeration value="..."> element."""
    tag, raw = el.tag.split("}")[-1], el.get("value")
    if raw is None:
        return None
    if tag == "Real":
        return _number(el, "value", math.nan, where, problems)
    if tag in ("Integer", "Enumeration"):
        try:
            return int(raw.strip())
        except ValueError:
            problems.append(f"{where}: {_tag(el)} value={raw!r} is not an integer")
            return None
    if tag == "Boolean":
        if raw.strip() not in ("true", "false", "1", "0"):
            problems.append(f"{where}: {_tag(el)} value={raw!r} is not a boolean (true, false, 1 or 0)")
            return None
        return raw.strip() in ("true", "1")
    return raw


def _component(comp: ET.Element, root_dir: Path, path: Path, label: str, problems: list[str]) -> ComponentSpec | None:
    name, source = comp.get("name"), comp.get("source")
    if not name or not source:
        problems.append(f"{label}: an <ssd:Component> needs name and source attributes")
        return None
    start: dict[str, object] = {}
    for binding in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        values = binding.find("ssd:ParameterValues", NS)
        where = f"{label}: component {name!r}"
        if values is not None:
            pset = values.find("ssv:ParameterSet", NS)
        elif binding.get("source"):
            where = f"{path}/{binding.get('source')}"
            pset = _parse_xml(root_dir / str(binding.get("source")), where)
        else:
            pset = None
        for p in (pset.findall("ssv:Parameters/ssv:Parameter", NS) if pset is not None else ()):
            for child in p:
                value = _value(child, f"{where}, parameter {p.get('name')!r}", problems)
                if value is not None:
                    start[str(p.get("name"))] = value
    return ComponentSpec(name=name, fmu=source, base_dir=root_dir, start=start)


def _connection(c: ET.Element, label: str, problems: list[str]) -> Connection | None:
    ends = [c.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector")]
    if not all(ends):
        problems.append(f"{label}: an <ssd:Connection> needs startElement, startConnector, endElement and "
                        "endConnector (connectors of the system itself are not supported)")
        return None
    source, target = f"{ends[0]}.{ends[1]}", f"{ends[2]}.{ends[3]}"
    scale, offset = 1.0, 0.0
    lt = c.find("ssc:LinearTransformation", NS)
    if lt is not None:
        where = f"{label}: connection {source} -> {target}"
        scale = _number(lt, "factor", 1.0, where, problems)
        offset = _number(lt, "offset", 0.0, where, problems)
    return Connection(source, target, scale, offset)


def _experiment(root: ET.Element, label: str, step: float | None, problems: list[str]) -> Experiment:
    start, stop = 0.0, 1.0
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        start = _number(de, "startTime", 0.0, label, problems)
        stop = _number(de, "stopTime", start + 1.0, label, problems)
    settings: dict = {}
    for a in root.iter(_q("ssc", "Annotation")):
        if a.get("type") == "org.cabin-cosim":   # our own export: keep the master settings too
            alg, order, ann_step = a.find("algorithm"), a.find("order"), a.find("step")
            if alg is not None and alg.text:
                settings["algorithm"] = alg.text.strip()
            if order is not None and order.text:
                settings["order"] = order.text.split()
            if step is None and ann_step is not None and ann_step.text:
                raw = ann_step.text.strip()
                settings["step"] = _float(raw, f"<step>{raw}</step>", math.nan,
                                          f"{label}: annotation org.cabin-cosim", problems)
    if step is not None:
        settings["step"] = step
    # SSP carries no step size: NaN, and validation asks for --step
    return Experiment(start=start, stop=stop, **{"step": math.nan, **settings})


# ---------------------------------------------------------------------------------------------
# export
# ---------------------------------------------------------------------------------------------

def _value_element(parent: ET.Element, kind: str, value: bool | int | float | str) -> None:
    tag = _TYPE_TAGS.get(kind, "Real")
    if kind == "bool":
        text = "true" if value else "false"
    elif kind == "real":
        text = repr(float(value))
    else:
        text = str(value)
    ET.SubElement(parent, _q("ssv", tag), value=text)


@dataclass
class _TableComponent:
    """One [[inputs]] entry as a table FMU in the exported system."""

    name: str
    info: FmuInfo
    connections: list[Connection]
    targets: list[tuple[str, str]] = field(default_factory=list)   # (output, target as the system file names it)


def _split(full: str) -> tuple[str, str]:
    """A resolved name's component and variable (validation made sure it has both)."""
    parts = split_name(full)
    assert parts is not None, full
    return parts


def _table_name(i: int, taken: set[str]) -> str:
    name = f"inputs_{i}"
    while name in taken:
        name += "_"
    taken.add(name)
    return name


#: what one [[inputs]] entry becomes: output names, time, columns, interpolation, targets, description
#: (the types cosim.table_fmu.write_table_fmu takes)
_TableData = tuple[list[str], "Sequence[float] | np.ndarray", "Mapping[str, Sequence[float] | np.ndarray]", str,
                   list[str], str]


def _csv_table(table: InputTable) -> _TableData:
    """A CSV table's mapped columns, values exactly as cosim.inputs reads them."""
    from .inputs import CsvSource
    from .table_fmu import output_names

    cols = list(table.mapping)
    src = CsvSource(table, cols)
    names = output_names(cols)
    columns = {n: src.values[:, j] for j, n in enumerate(names)}
    file_name = table.file.name if table.file is not None else "?"
    return (names, src.time, columns, table.interpolation, [table.mapping[c] for c in cols],
            f"{table.label}: {file_name}")


def _input_tables(resolved: ResolvedSystem, build_dir: Path,
                  start_values: dict[str, dict]) -> list[_TableComponent]:
    """Every [[inputs]] entry as a table FMU in ``build_dir``, with its connections in the FMUs' own names.

    A CSV table keeps its mapped columns (values exactly as cosim.inputs reads them) and its
    interpolation; a real constant becomes a one-row table; an integer or boolean constant
    becomes the start value of the input it drives (added to ``start_values``).
    """
    from .table_fmu import write_table_fmu

    spec = resolved.spec
    taken = set(spec.components)
    tables: list[_TableComponent] = []

    def target_of(full: str) -> tuple[str, float, float]:   # mapped (interface) name -> FMU's own
        return resolved.input_targets.get(full, (full, 1.0, 0.0))

    for i, table in enumerate(spec.inputs, start=1):
        data: _TableData
        if table.file is not None:
            data = _csv_table(table)
        elif table.target is not None and table.constant is not None:
            comp, var = _split(target_of(table.target)[0])
            kind = resolved.infos[comp].variables[var].kind if comp in resolved.infos else "real"
            if kind != "real":
                c = table.constant
                start_values.setdefault(comp, {})[var] = int(c) if kind in ("int", "uint") else \
                    bool(c) if kind == "bool" else c
                continue
            data = (["value"], [spec.experiment.start], {"value": [float(table.constant)]}, "hold", [table.target],
                    f"{table.label}: constant {table.constant!r}")
        else:
            continue
        names, time, columns, interpolation, targets, description = data
        name = _table_name(i, taken)
        path = write_table_fmu(build_dir / f"{name}.fmu", time, columns, interpolation=interpolation,
                               description=description)
        connections = []
        for out_name, target in zip(names, targets, strict=True):
            real, scale, offset = target_of(target)
            connections.append(Connection(f"{name}.{out_name}", real, scale, offset))
        tables.append(_TableComponent(name, load_fmu_info(path), connections, list(zip(names, targets, strict=True))))
    return tables


@dataclass(frozen=True)
class SspSummary:
    """What an SSP archive holds, counted in the archive itself (``cosim export`` prints it)."""

    path: Path
    components: int
    connections: int
    fmus: int          # FMU files under resources/
    tables: int        # of the components, table FMUs made from [[inputs]] (generated by cosim)

    def __str__(self) -> str:
        tables = f", {self.tables} of them input tables" if self.tables else ""
        return f"{self.components} FMUs{tables}, {self.connections} connections"


def ssp_summary(path: Path | str) -> SspSummary:
    """Count the components, connections and FMU files of an .ssp archive as written."""
    path = Path(path)
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
        fmus = sum(1 for n in z.namelist() if n.startswith("resources/") and n.endswith(".fmu"))
        tables = 0
        for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
            source = comp.get("source") or ""
            if source in z.namelist():
                with zipfile.ZipFile(z.open(source)) as fmu:
                    md = ET.fromstring(fmu.read("modelDescription.xml"))
                tables += md.get("modelName") == "cosim_table"
    return SspSummary(path, len(root.findall("ssd:System/ssd:Elements/ssd:Component", NS)),
                      len(root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)), fmus, tables)


def export_ssp(resolved: ResolvedSystem, out: Path | str) -> Path:
    """Write a resolved system as an .ssp archive (FMUs copied into resources/).

    ``[[inputs]]`` become table FMUs (``inputs_1``, ...; see the module docstring for timing).
    """
    spec = resolved.spec
    for name, c in spec.components.items():
        if c.instance is not None or name not in resolved.infos:
            raise CosimError(f"component {name!r} is not an FMU; only FMU systems can be exported as SSP")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cosim-export-") as build_dir:
        return _export(resolved, out, Path(build_dir))


def _export(resolved: ResolvedSystem, out: Path, build_dir: Path) -> Path:
    spec = resolved.spec
    start_values = {name: dict(values) for name, values in resolved.start_values.items()}
    tables = _input_tables(resolved, build_dir, start_values)
    infos = {**{name: resolved.infos[name] for name in spec.components}, **{t.name: t.info for t in tables}}
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0",
                      name=(spec.path.stem if spec.path else "system"), generationTool="cabin-cosim")
    system = ET.SubElement(root, _q("ssd", "System"), name="root")
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    files: dict[str, Path] = {}
    units_used: dict[str, object] = {}
    extra_files: dict[str, bytes] = {}
    for name, info in infos.items():
        source = f"resources/{name}.fmu"
        files[source] = info.path
        comp = _component_element(elements, name, source, info, start_values.get(name, {}), units_used)
        if name in spec.components:
            _component_annotation(comp, spec.components[name], extra_files)
    conns = ET.SubElement(system, _q("ssd", "Connections"))
    for c in [*resolved.connections, *(c for t in tables for c in t.connections)]:
        sc, sv = _split(c.source)
        tc, tv = _split(c.target)
        el = ET.SubElement(conns, _q("ssd", "Connection"), attrib={
            "startElement": sc, "startConnector": sv, "endElement": tc, "endConnector": tv,
            **_suppress_conversion(infos, sc, sv, tc, tv)})
        if c.is_affine:
            # + 0.0: an inverted mapping's -0.0 is written as 0.0
            ET.SubElement(el, _q("ssc", "LinearTransformation"), factor=repr(c.scale + 0.0),
                          offset=repr(c.offset + 0.0))
    _units_element(root, units_used)
    exp = spec.experiment
    ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(exp.start), stopTime=repr(exp.stop))
    annotations = ET.SubElement(root, _q("ssd", "Annotations"))
    ann = ET.SubElement(annotations, _q("ssc", "Annotation"), type="org.cabin-cosim")
    ET.SubElement(ann, "step").text = repr(exp.step)
    ET.SubElement(ann, "algorithm").text = exp.algorithm
    # the tables step last: their consumers see the value at t_n when stepping from t_n (module docstring)
    ET.SubElement(ann, "order").text = " ".join([*resolved.order, *(t.name for t in tables)])
    _system_annotation(ann, resolved, tables, conns)
    ET.indent(root)
    _write_archive(out, root, files, extra_files)
    return out


def _component_element(elements: ET.Element, name: str, source: str, info: FmuInfo, values: dict,
                       units_used: dict[str, object]) -> ET.Element:
    """One FMU as an ssd:Component: its connectors (with units) and its start values as parameter bindings."""
    comp = ET.SubElement(elements, _q("ssd", "Component"), name=name, source=source,
                         type="application/x-fmu-sharedlibrary")
    connectors = ET.SubElement(comp, _q("ssd", "Connectors"))
    for var in info.variables.values():
        if var.causality in ("input", "output", "parameter") and var.kind in _TYPE_TAGS:
            con = ET.SubElement(connectors, _q("ssd", "Connector"), name=var.name, kind=var.causality)
            ET.SubElement(con, _q("ssc", _TYPE_TAGS[var.kind]), attrib=_connector_unit(var, info, units_used))
    if values:
        bindings = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
        binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
        pv = ET.SubElement(binding, _q("ssd", "ParameterValues"))
        pset = ET.SubElement(pv, _q("ssv", "ParameterSet"), version="1.0", name=PARAMETER_SET)
        params = ET.SubElement(pset, _q("ssv", "Parameters"))
        for var_name, value in values.items():
            p = ET.SubElement(params, _q("ssv", "Parameter"), name=var_name)
            _value_element(p, info.variables[var_name].kind, value)
    return comp


def _write_archive(out: Path, root: ET.Element, files: dict[str, Path], extra_files: dict[str, bytes]) -> None:
    """The .ssp zip, written beside ``out`` and moved into place (no half-written archive under its name)."""
    tmp = out.with_suffix(out.suffix + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ET.tostring(root, xml_declaration=True, encoding="UTF-8"))
        for arc, src in files.items():
            z.write(src, arc)
        for arc, data in extra_files.items():
            z.writestr(arc, data)
    shutil.move(tmp, out)


# ---------------------------------------------------------------------------------------------
# connector units and the cabin-cosim annotation (see the module docstring)
# ---------------------------------------------------------------------------------------------

ANNOTATION_TYPE = "org.cabin-cosim"
COSIM_NS = "urn:org.cabin-cosim:ssp:1"
ET.register_namespace("cosim", COSIM_NS)
#: ComponentSpec keys kept in the component annotation, with the type they are read back as.
_COMPONENT_OPTIONS: dict[str, type] = {"interface": str, "solver": str, "solver_step": float, "tolerance": float,
                                       "isolate": bool, "timeout": float, "logging": bool, "guards": bool,
                                       "step_multiple": int}


def _c(tag: str) -> str:
    return f"{{{COSIM_NS}}}{tag}"


def _connector_unit(var, info: FmuInfo, used: dict) -> dict[str, str]:
    """{"unit": name} for a real connector whose unit is defined (FMU definitions or common units)."""
    from .units import lookup

    if var.kind != "real" or not var.unit:
        return {}
    u = lookup(var.unit, info.units)
    if u is None:
        return {}
    used.setdefault(var.unit, u)
    return {"unit": var.unit}


def _units_element(root: ET.Element, used: dict) -> None:
    from .units import DIMENSIONS

    if not used:
        return
    units = ET.SubElement(root, _q("ssd", "Units"))
    for name, u in used.items():
        attrs = {d: str(e) for d, e in zip(DIMENSIONS, u.exponents, strict=True) if e}
        if u.factor != 1.0:
            attrs["factor"] = repr(u.factor)
        if u.offset != 0.0:
            attrs["offset"] = repr(u.offset)
        ET.SubElement(ET.SubElement(units, _q("ssc", "Unit"), name=name), _q("ssc", "BaseUnit"), attrib=attrs)


def _conversion(infos: dict[str, FmuInfo], sc: str, sv: str, tc: str, tv: str) -> tuple[float, float] | None:
    """The unit conversion an SSP tool would apply between two FMU variables, or None (none, or unknown)."""
    from .units import UnitMismatch, conversion, lookup

    a, b = infos[sc].variables.get(sv), infos[tc].variables.get(tv)
    if a is None or b is None or a.kind != "real" or not a.unit or not b.unit or a.unit == b.unit:
        return None
    ua, ub = lookup(a.unit, infos[sc].units), lookup(b.unit, infos[tc].units)
    if ua is None or ub is None:
        return None
    try:
        su, ou = conversion(ua, ub, relative=a.relative or b.relative)
    except UnitMismatch:
        return None
    return None if (su, ou) == (1.0, 0.0) else (su, ou)


def _suppress_conversion(infos: dict[str, FmuInfo], sc: str, sv: str, tc: str, tv: str) -> dict[str, str]:
    """The exported factor already holds the unit conversion: tell SSP tools not to convert again."""
    return {"suppressUnitConversion": "true"} if _conversion(infos, sc, sv, tc, tv) else {}


def _unsuppress(connection: Connection, element: ET.Element, components: dict[str, ComponentSpec]) -> Connection:
    """A connection with suppressUnitConversion in cosim, which converts units itself: divide it out."""
    src, dst = split_name(connection.source), split_name(connection.target)
    if src is None or dst is None:
        return connection
    (sc, sv), (tc, tv) = src, dst
    try:
        infos = {n: load_fmu_info(components[n].resolve_path()) for n in (sc, tc)}
    except (CosimError, KeyError):
        return connection   # validation reports the missing component or FMU
    conv = _conversion(infos, sc, sv, tc, tv)
    if conv is None:
        return connection
    scale = connection.scale / conv[0]
    return Connection(connection.source, connection.target, scale, connection.offset - scale * conv[1])


def _option_text(value: object) -> str:
    return ("true" if value else "false") if isinstance(value, bool) else repr(value) if isinstance(value, float) \
        else str(value)


def _component_annotation(element: ET.Element, spec: ComponentSpec, files: dict[str, bytes]) -> None:
    """The component's cosim settings (Model Exchange, solver, isolation, ...) and its mapping."""
    from .mapping import interface_names, load_interface, load_mapping, mapping_toml

    default = ComponentSpec(name=spec.name)
    attrs = {k: _option_text(getattr(spec, k)) for k in _COMPONENT_OPTIONS
             if getattr(spec, k, None) is not None and getattr(spec, k) != getattr(default, k, None)}
    if spec.mapping is not None:
        mapping = load_mapping(cast(Any, spec.mapping), spec.base_dir)   # a path or a (frozen) table
        ref = mapping.interface
        if ref and ref not in interface_names():   # a file: it travels along
            iface = load_interface(ref, mapping.path.parent if mapping.path else spec.base_dir)
            files[f"resources/{spec.name}.interface.toml"] = Path(str(iface.path)).read_bytes()
            ref = f"{spec.name}.interface.toml"
        files[f"resources/{spec.name}.mapping.toml"] = mapping_toml(mapping, ref).encode()
        attrs["mapping"] = f"resources/{spec.name}.mapping.toml"
    if attrs:
        ann = ET.SubElement(ET.SubElement(element, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                            type=ANNOTATION_TYPE)
        ET.SubElement(ann, _c("Component"), attrib=attrs)


def _connections_digest(connections: ET.Element | None) -> str:
    """A fingerprint of the SSD's connections: an edit by another tool makes the annotation stale."""
    import hashlib

    items = [] if connections is None else [
        "|".join(c.get(k, "") for k in ("startElement", "startConnector", "endElement", "endConnector",
                                        "suppressUnitConversion"))
        + "|" + "|".join(lt.get(k, "") for lt in c.findall("ssc:LinearTransformation", NS) for k in ("factor", "offset"))
        for c in connections.findall("ssd:Connection", NS)]
    return hashlib.sha256("\n".join(items).encode()).hexdigest()[:16]


def _system_annotation(ann: ET.Element, resolved: ResolvedSystem, tables: list, connections: ET.Element) -> None:
    """The connections, inputs and recorded columns as the system file names them (interface names)."""
    spec = resolved.spec
    el = ET.SubElement(ann, _c("System"), version="1", connections=_connections_digest(connections))
    for c in spec.connections:
        ET.SubElement(el, _c("Connection"), {"from": c.source, "to": c.target, "scale": repr(c.scale),
                                             "offset": repr(c.offset)})
    for t in tables:
        for out, target in t.targets:
            ET.SubElement(el, _c("Connection"), {"from": f"{t.name}.{out}", "to": target})
    outputs = ET.SubElement(el, _c("Outputs"), attrib={"interval": repr(spec.outputs.interval)}
                            if spec.outputs.interval is not None else {})
    for pattern in spec.outputs.variables:
        ET.SubElement(outputs, _c("Variable")).text = pattern


def _component_options(system: ET.Element, spec: SystemSpec, root_dir: Path) -> SystemSpec:
    for comp in system.findall("ssd:Elements/ssd:Component", NS):
        el = comp.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION_TYPE}']/{_c('Component')}", NS)
        name = comp.get("name", "")
        if el is None or name not in spec.components:
            continue
        changes: dict[str, object] = {}
        for key, kind in _COMPONENT_OPTIONS.items():
            raw = el.get(key)
            if raw is not None:
                changes[key] = (raw.lower() == "true" if raw.lower() in ("true", "false") else raw) if kind is bool \
                    else kind(raw)
        if (mapping := el.get("mapping")) is not None:
            changes["mapping"] = str(root_dir / mapping)
        spec = spec.with_component(name, **changes)
    return spec


def _read_cosim_annotation(root: ET.Element, system: ET.Element, spec: SystemSpec, root_dir: Path) -> SystemSpec:
    """cabin-cosim's own export: component settings, mappings, connections and outputs as they were."""
    import logging

    el = root.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION_TYPE}']/{_c('System')}", NS)
    if el is None:
        return spec
    if el.get("connections") != _connections_digest(system.find("ssd:Connections", NS)):
        logging.getLogger("cosim.ssp").warning(
            "%s: its connections were edited after cosim exported it; using them, not the mappings and "
            "connections cosim recorded in its annotation", spec.path)
        return spec
    spec = _component_options(system, spec, root_dir)
    where, problems = f"{spec.path}: annotation {ANNOTATION_TYPE}", cast(list[str], [])
    connections = [Connection(c.get("from", ""), c.get("to", ""), _number(c, "scale", 1.0, where, problems),
                              _number(c, "offset", 0.0, where, problems)) for c in el.findall(_c("Connection"))]
    outputs = el.find(_c("Outputs"))
    interval = None if outputs is None or outputs.get("interval") is None else \
        _number(outputs, "interval", 0.0, where, problems)
    if problems:
        raise ValidationError(problems)
    if outputs is None:
        return spec.replace(connections=connections)
    return spec.replace(connections=connections, outputs=Outputs(
        variables=[v.text or "" for v in outputs.findall(_c("Variable"))] or ["*"], interval=interval))


def export_notes(resolved: ResolvedSystem) -> list[str]:
    """What other SSP masters will not see or cannot do with this export (``cosim export`` prints them)."""
    from .me import chosen_interface

    notes = []
    for name, c in resolved.spec.components.items():
        info = resolved.infos.get(name)
        if info is None:
            continue
        md = info.model_description
        if md.coSimulation is None:
            notes.append(f"component {name!r} ({info.path.name}) is Model Exchange only: cosim integrates it "
                         f"({c.solver or 'rk4'}); a co-simulation master (ecospy, libcosim, OMSimulator's CS mode) "
                         "cannot run it")
        elif chosen_interface(info, c.interface) == "me":
            notes.append(f"component {name!r} runs as Model Exchange in cosim (interface = \"me\"); other masters "
                         "run its co-simulation interface")
        kept = [k for k in ("solver", "solver_step", "tolerance", "isolate", "timeout", "logging", "guards",
                            "step_multiple") if getattr(c, k, None) not in (None, getattr(ComponentSpec(name=name), k))]
        if kept:
            notes.append(f"component {name!r}: {', '.join(kept)} kept in the {ANNOTATION_TYPE} annotation; other "
                         "masters ignore it")
        if c.mapping is not None:
            notes.append(f"component {name!r} answers to its mapping's names in cosim only: the SSD connects the "
                         "FMU's own variables, with the unit conversion and sign in each connection's "
                         "LinearTransformation (suppressUnitConversion = true where the units differ)")
    return notes
