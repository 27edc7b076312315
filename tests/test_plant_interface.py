"""The plant FMU offers every variable of the published cabin plant interface (names, causality,
units), in both FMI versions, and its README interface table lists them."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from fmpy import read_model_description

from fmus.interface import INTERFACE_FILE
from fmus.registry import cabin_plant

README = Path(__file__).resolve().parents[1] / "fmus" / "README.md"


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmu_offers_the_published_interface(version):
    spec = tomllib.loads(INTERFACE_FILE.read_text())
    md = read_model_description(str(cabin_plant(version)))
    have = {v.name: v for v in md.modelVariables}
    problems = []
    for item in spec["variables"]:
        v = have.get(item["name"])
        if v is None:
            problems.append(f"missing {item['name']}")
            continue
        if v.causality != item["causality"]:
            problems.append(f"{item['name']}: causality {v.causality} != {item['causality']}")
        if item.get("unit") and (v.unit or v.declaredType and v.declaredType.unit) != item["unit"]:
            problems.append(f"{item['name']}: unit {v.unit} != {item['unit']}")
    assert problems == []


def test_readme_interface_table_lists_every_input_and_output():
    text = README.read_text()
    md = read_model_description(str(cabin_plant("2.0")))
    missing = [v.name for v in md.modelVariables if v.causality in ("input", "output") and f"| `{v.name}` |" not in text]
    assert missing == []
