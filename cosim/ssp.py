"""SSP 1.0 (System Structure and Parameterization): import an .ssp as a system, export a system as .ssp.

The route to other tools: an exported archive holds the FMUs (``resources/``), the components,
their parameter values (inline ``ssv:ParameterSet`` named ``initialValues``), the connections
(with ``ssc:LinearTransformation`` for scale/offset and unit conversion) and the default
experiment. CSV input tables have no SSP 1.0 equivalent: export refuses systems that use them
(turn the table into an FMU first), so an exported system runs the same everywhere.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

from .errors import CosimError
from .system import (ComponentSpec, Connection, Experiment, Outputs, ResolvedSystem, SystemSpec, split_name)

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
    """Read an .ssp archive (or an unpacked directory with SystemStructure.ssd) into a SystemSpec."""
    path = Path(path)
    if not path.exists():
        raise CosimError(f"SSP file not found: {path}")
    if path.is_dir():
        root_dir = path
    else:
        if not zipfile.is_zipfile(path):
            raise CosimError(f"{path} is not an SSP archive (not a zip file)")
        root_dir = Path(extract_to or tempfile.mkdtemp(prefix="cosim-ssp-"))
        with zipfile.ZipFile(path) as z:
            if "SystemStructure.ssd" not in z.namelist():
                raise CosimError(f"{path} has no SystemStructure.ssd at its top level (not an SSP archive)")
            z.extractall(root_dir)
    ssd = root_dir / "SystemStructure.ssd"
    if not ssd.exists():
        raise CosimError(f"{root_dir} has no SystemStructure.ssd")
    try:
        tree = ET.parse(ssd)
    except ET.ParseError as exc:
        raise CosimError(f"{ssd}: malformed XML: {exc}") from None
    root = tree.getroot()
    system = root.find("ssd:System", NS)
    if system is None:
        raise CosimError(f"{ssd}: no <ssd:System> element")
    if system.find("ssd:Elements/ssd:System", NS) is not None:
        raise CosimError(f"{ssd}: nested sub-systems are not supported (flatten the system)")

    components: dict[str, ComponentSpec] = {}
    for comp in system.findall("ssd:Elements/ssd:Component", NS):
        name = comp.get("name")
        source = comp.get("source")
        if not name or not source:
            raise CosimError(f"{ssd}: a Component needs name and source")
        spec = ComponentSpec(name=name, fmu=source, base_dir=root_dir)
        for binding in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            values = binding.find("ssd:ParameterValues", NS)
            if values is not None:
                pset = values.find("ssv:ParameterSet", NS)
            elif binding.get("source"):
                pset = ET.parse(root_dir / binding.get("source")).getroot()
            else:
                pset = None
            if pset is None:
                continue
            for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
                for child in p:
                    tag = child.tag.split("}")[1]
                    raw = child.get("value")
                    if raw is None:
                        continue
                    value: object
                    if tag == "Real":
                        value = float(raw)
                    elif tag in ("Integer", "Enumeration"):
                        value = int(raw)
                    elif tag == "Boolean":
                        value = raw.lower() in ("true", "1")
                    else:
                        value = raw
                    spec.start[p.get("name")] = value
        components[name] = spec

    connections = []
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        scale, offset = 1.0, 0.0
        lt = c.find("ssc:LinearTransformation", NS)
        if lt is not None:
            scale = float(lt.get("factor", 1.0))
            offset = float(lt.get("offset", 0.0))
        connections.append(Connection(f"{c.get('startElement')}.{c.get('startConnector')}",
                                      f"{c.get('endElement')}.{c.get('endConnector')}", scale, offset))

    experiment = Experiment()
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        experiment.start = float(de.get("startTime", 0.0))
        experiment.stop = float(de.get("stopTime", experiment.start + 1.0))
    annotation_step = None
    for a in root.iter(_q("ssc", "Annotation")):
        if a.get("type") == "org.cabin-cosim":   # our own export: keep the master settings too
            annotation_step = a.find("step")
            alg, order = a.find("algorithm"), a.find("order")
            if alg is not None and alg.text:
                experiment.algorithm = alg.text.strip()
            if order is not None and order.text:
                experiment.order = order.text.split()
    if step is not None:
        experiment.step = step
    elif annotation_step is not None and annotation_step.text:
        experiment.step = float(annotation_step.text)
    else:
        experiment.step = float("nan")   # SSP carries no step size: validation asks for --step
    return SystemSpec(experiment=experiment, components=components, connections=connections, outputs=Outputs(),
                      path=path)


# ---------------------------------------------------------------------------------------------
# export
# ---------------------------------------------------------------------------------------------

def _value_element(parent: ET.Element, kind: str, value: object) -> None:
    tag = _TYPE_TAGS.get(kind, "Real")
    if kind == "bool":
        text = "true" if value else "false"
    elif kind == "real":
        text = repr(float(value))
    else:
        text = str(value)
    ET.SubElement(parent, _q("ssv", tag), value=text)


def export_ssp(resolved: ResolvedSystem, out: Path | str) -> Path:
    """Write a resolved system as an .ssp archive (FMUs copied into resources/)."""
    spec = resolved.spec
    if spec.inputs:
        raise CosimError("this system uses [[inputs]] (CSV tables or constants), which SSP 1.0 cannot express; "
                         "drive those inputs from an FMU to export it")
    for name, c in spec.components.items():
        if c.instance is not None or name not in resolved.infos:
            raise CosimError(f"component {name!r} is not an FMU; only FMU systems can be exported as SSP")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    root = ET.Element(_q("ssd", "SystemStructureDescription"), version="1.0",
                      name=(spec.path.stem if spec.path else "system"), generationTool="cabin-cosim")
    system = ET.SubElement(root, _q("ssd", "System"), name="root")
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    files: dict[str, Path] = {}
    for name in spec.components:
        info = resolved.infos[name]
        source = f"resources/{name}.fmu"
        files[source] = info.path
        comp = ET.SubElement(elements, _q("ssd", "Component"), name=name, source=source,
                             type="application/x-fmu-sharedlibrary")
        connectors = ET.SubElement(comp, _q("ssd", "Connectors"))
        for var in info.variables.values():
            if var.causality in ("input", "output", "parameter") and var.kind in _TYPE_TAGS:
                con = ET.SubElement(connectors, _q("ssd", "Connector"), name=var.name, kind=var.causality)
                ET.SubElement(con, _q("ssc", _TYPE_TAGS[var.kind]))
        values = resolved.start_values.get(name, {})
        if values:
            bindings = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            pv = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(pv, _q("ssv", "ParameterSet"), version="1.0", name=PARAMETER_SET)
            params = ET.SubElement(pset, _q("ssv", "Parameters"))
            for var_name, value in values.items():
                p = ET.SubElement(params, _q("ssv", "Parameter"), name=var_name)
                _value_element(p, info.variables[var_name].kind, value)
    conns = ET.SubElement(system, _q("ssd", "Connections"))
    for c in resolved.connections:
        sc, sv = split_name(c.source)
        tc, tv = split_name(c.target)
        el = ET.SubElement(conns, _q("ssd", "Connection"), startElement=sc, startConnector=sv, endElement=tc,
                           endConnector=tv)
        if c.is_affine:
            ET.SubElement(el, _q("ssc", "LinearTransformation"), factor=repr(c.scale), offset=repr(c.offset))
    exp = spec.experiment
    ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(exp.start), stopTime=repr(exp.stop))
    annotations = ET.SubElement(root, _q("ssd", "Annotations"))
    ann = ET.SubElement(annotations, _q("ssc", "Annotation"), type="org.cabin-cosim")
    ET.SubElement(ann, "step").text = repr(exp.step)
    ET.SubElement(ann, "algorithm").text = exp.algorithm
    ET.SubElement(ann, "order").text = " ".join(resolved.order)
    ET.indent(root)
    tmp = out.with_suffix(out.suffix + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ET.tostring(root, xml_declaration=True, encoding="UTF-8"))
        for arc, src in files.items():
            z.write(src, arc)
    shutil.move(tmp, out)
    return out
