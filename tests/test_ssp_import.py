"""SSP import of archives written by hand (not by cosim): values are applied, and every attribute that is
not what SSP 1.0 says it is gives one line naming the file, the element and the attribute (exit 2)."""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import pytest

import cosim
from conftest import cosim_cli
from cosim.errors import ValidationError
from cosim.ssp import import_ssp

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="osc">
  <ssd:System name="root">
    <ssd:Elements>
      <ssd:Component name="position" source="resources/position.fmu">
        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="p"><ssv:Parameters>
            <ssv:Parameter name="x0"><ssv:Real value="X0"/></ssv:Parameter>
          </ssv:Parameters></ssv:ParameterSet>
        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="velocity" source="resources/velocity.fmu">
        <ssd:ParameterBindings><ssd:ParameterBinding source="resources/velocity.ssv"/></ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="position" startConnector="x" endElement="velocity" endConnector="x">
        <ssc:LinearTransformation factor="FACTOR" offset="OFFSET"/>
      </ssd:Connection>
      <ssd:Connection startElement="velocity" startConnector="v" endElement="position" endConnector="v"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="START" stopTime="STOP"/>
</ssd:SystemStructureDescription>
"""
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="v">
  <ssv:Parameters><ssv:Parameter name="omega"><ssv:Real value="OMEGA"/></ssv:Parameter></ssv:Parameters>
</ssv:ParameterSet>
"""
GOOD = {"X0": "2.0", "FACTOR": "1.0", "OFFSET": "0.0", "START": "0.0", "STOP": "0.5", "OMEGA": "6.283185307179586"}


def archive(directory: Path, third_party_fmus, name: str = "osc.ssp", edit=lambda ssd: ssd, **values: str) -> str:
    fill = {**GOOD, **values}
    ssd, ssv = edit(SSD), SSV
    for key, value in fill.items():
        ssd, ssv = ssd.replace(f'"{key}"', f'"{value}"'), ssv.replace(f'"{key}"', f'"{value}"')
    with zipfile.ZipFile(directory / name, "w") as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.writestr("resources/velocity.ssv", ssv)
        for fmu in ("position", "velocity"):
            z.write(third_party_fmus[fmu], f"resources/{fmu}.fmu")
    return name


def test_a_hand_written_archive_runs_with_its_values(tmp_path, third_party_fmus):
    name = archive(tmp_path, third_party_fmus)
    spec = import_ssp(tmp_path / name)
    assert spec.components["position"].start == {"x0": 2.0}
    assert spec.components["velocity"].start == {"omega": 6.283185307179586}
    assert spec.experiment.stop == 0.5
    df = cosim.run(tmp_path / name, step=0.001, out=tmp_path / "o").df
    assert df["position.x"].iloc[0] == 2.0 and len(df) == 501


@pytest.mark.parametrize("values, needle", [
    ({"FACTOR": "abc"}, "connection position.x -> velocity.x: <ssc:LinearTransformation> factor='abc' "
                        "is not a finite number"),
    ({"OFFSET": "1,5"}, "<ssc:LinearTransformation> offset='1,5' is not a finite number"),
    ({"STOP": "soon"}, "<ssd:DefaultExperiment> stopTime='soon' is not a finite number"),
    ({"START": "nan"}, "<ssd:DefaultExperiment> startTime='nan' is not a finite number"),
    ({"X0": "lots"}, "component 'position', parameter 'x0': <ssv:Real> value='lots' is not a finite number"),
    ({"OMEGA": "fast"}, "velocity.ssv, parameter 'omega': <ssv:Real> value='fast' is not a finite number"),
])
def test_non_numeric_attributes_are_one_line_each(tmp_path, third_party_fmus, values, needle):
    """They used to be ValueError tracebacks (exit 1)."""
    name = archive(tmp_path, third_party_fmus, **values)
    proc = cosim_cli("run", name, "--step", "0.001", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("error: ")]
    assert len(lines) == 1 and needle in lines[0] and lines[0].startswith(f"error: {name}/"), lines   # file named


def test_every_bad_attribute_at_once(tmp_path, third_party_fmus):
    name = archive(tmp_path, third_party_fmus, FACTOR="abc", STOP="soon", X0="lots", OMEGA="fast")
    proc = cosim_cli("validate", name, "--step", "0.001", cwd=tmp_path)
    assert proc.returncode == 2 and "4 problem(s) found" in proc.stderr, proc.stderr


@pytest.mark.parametrize("tag, raw, needle", [
    ("Integer", "1.5", "<ssv:Integer> value='1.5' is not an integer"),
    ("Boolean", "maybe", "<ssv:Boolean> value='maybe' is not a boolean (true, false, 1 or 0)"),
])
def test_integer_and_boolean_values_are_checked(tmp_path, third_party_fmus, tag, raw, needle):
    """A Boolean other than true/false/1/0 used to be read as false without a word."""
    name = archive(tmp_path, third_party_fmus, edit=lambda ssd: ssd.replace('<ssv:Real value="X0"/>',
                                                                            f'<ssv:{tag} value="{raw}"/>'))
    with pytest.raises(ValidationError, match=re.escape(needle)):
        import_ssp(tmp_path / name)


def test_connection_to_the_system_itself_is_a_clear_error(tmp_path, third_party_fmus):
    name = archive(tmp_path, third_party_fmus)
    with zipfile.ZipFile(tmp_path / name) as z:
        ssd = z.read("SystemStructure.ssd").decode().replace('startElement="velocity" ', "")
    (tmp_path / "unpacked").mkdir()
    with zipfile.ZipFile(tmp_path / name) as z:
        z.extractall(tmp_path / "unpacked")
    (tmp_path / "unpacked" / "SystemStructure.ssd").write_text(ssd)
    proc = cosim_cli("validate", "unpacked", "--step", "0.001", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "an <ssd:Connection> needs startElement, startConnector, endElement and endConnector" in proc.stderr


def test_a_broken_external_parameter_file(tmp_path, third_party_fmus):
    name = archive(tmp_path, third_party_fmus)
    (tmp_path / "u").mkdir()
    with zipfile.ZipFile(tmp_path / name) as z:
        z.extractall(tmp_path / "u")
    (tmp_path / "u" / "resources" / "velocity.ssv").write_text("<ssv:ParameterSet")
    proc = cosim_cli("validate", "u", "--step", "0.001", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "velocity.ssv: malformed XML" in proc.stderr, proc.stderr
    (tmp_path / "u" / "resources" / "velocity.ssv").unlink()
    proc = cosim_cli("validate", "u", "--step", "0.001", cwd=tmp_path)
    assert proc.returncode == 2 and "velocity.ssv: cannot read it" in proc.stderr, proc.stderr
