"""Identification of the cabin (controller/identify.py) from plants that follow the cabin plant interface.

Our plant (co-simulation, FMU-state linearisation), the pythonfmu plant through its mapping (mm,
deg, kN, pitch nose up; no FMU state, so pulse-response identification from fresh instances) and
the CasADi FMI 3 Model Exchange plant (directional derivatives). The third-party plants have our
Table I defaults, so each also runs as a variant with another geometry and mass: the pythonfmu
plant through its FMU parameters, the CasADi plant rebuilt with other defaults (its export ignores
parameter start values: ``fmpy.simulate_fmu(..., start_values={"cab_mass": 3000})`` gives the same
result as the default).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controller.design import CabinParameters
from controller.identify import OUTPUTS, cabin_from_model, identify_cabin, report
from cosim.errors import CosimError
from cosim.mapping import load_mapping
from tests.conftest import load_module as _load

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
MAPPING = TP / "pythonfmu_plant_mapping.toml"
TABLE1 = dict(l_f=0.94, l_r=1.14, b_l=0.56, b_r=0.56, h=0.97, m=1300.0, J_x=1100.0, J_y=1100.0, c_s=60000.0,
              d_s=4000.0)
#: a shorter, heavier cab on softer corners (pythonfmu names: lengths m, mass kg, k/c in kN/m, kN s/m)
VARIANT = dict(l_f=0.75, l_r=1.35, b_l=0.62, b_r=0.62, h=0.85, m=1650.0, J_x=1350.0, J_y=1900.0, c_s=45000.0,
               d_s=3000.0)
PY_NAMES = dict(l_f="l_front", l_r="l_rear", b_l="b_left", b_r="b_right", h="h_cg", m="m_cab", J_x="Jx_cab",
                J_y="Jy_cab", c_s="k_corner", d_s="c_corner")
PY_SCALE = dict(c_s=1e-3, d_s=1e-3)



def pythonfmu_parameters(values: dict[str, float]) -> dict[str, float]:
    return {PY_NAMES[k]: v * PY_SCALE.get(k, 1.0) for k, v in values.items()}


@pytest.fixture(scope="module")
def pythonfmu_plant(tmp_path_factory) -> Path:
    return _load("design_tp_build", TP / "build.py").build_pythonfmu(tmp_path_factory.mktemp("pyplant"))


def _check(ident, expected: dict[str, float], rtol: float = 0.01) -> None:
    got = ident.values()
    print("\n" + report(ident, expected))
    for k, v in expected.items():
        assert got[k] == pytest.approx(v, rel=rtol), k


def test_our_plant_gives_table_I():
    """Our plant sags into its bump stops with zero commands: one-step test, static split, then identified."""
    from fmus.registry import cabin_plant

    ident = identify_cabin(cabin_plant("2.0"), parameters={"configuration": 3})
    assert ident.linearization.method == "states"
    _check(ident, TABLE1)
    worst = max(abs(ident.values()[k] / v - 1) for k, v in TABLE1.items())
    assert worst < 1e-5          # measured ~1e-9
    assert ident.carry_static_weight and abs(ident.spring_share) < 1e-6
    assert max(abs(s) for s in ident.strokes.values()) < 1e-6
    np.testing.assert_allclose(list(ident.commands.values()), [3494.8125, 3494.8125, 2881.6875, 2881.6875], rtol=1e-6)
    assert all(r < 1e-6 for r in ident.residuals.values())


def test_pythonfmu_plant_through_its_mapping(pythonfmu_plant):
    mapping = load_mapping(MAPPING, ROOT)
    ident = identify_cabin(pythonfmu_plant, mapping=mapping, settle=1.0)
    assert ident.linearization.method == "identification"     # no FMU state: fresh instances
    _check(ident, TABLE1)
    variant = identify_cabin(pythonfmu_plant, mapping=mapping, settle=1.0,
                             parameters=pythonfmu_parameters(VARIANT))
    _check(variant, VARIANT)
    assert variant.carry_static_weight


def test_preloaded_springs_are_recognised(pythonfmu_plant):
    """spring_preload = true: the springs carry m g (docs/assumptions.md §1.4 option (b)) -> carry_static_weight false."""
    ident = identify_cabin(pythonfmu_plant, mapping=load_mapping(MAPPING, ROOT), settle=1.0,
                           parameters={"spring_preload": True})
    assert ident.spring_share == pytest.approx(1.0, abs=1e-6)
    assert not ident.carry_static_weight
    assert max(abs(v) for v in ident.commands.values()) < 1e-9


def test_casadi_model_exchange_plant_and_an_asymmetric_variant(tmp_path, monkeypatch):
    """Directional derivatives; the variant (b_l != b_r) does not start level, so the cab is levelled first."""
    casadi_plant = _load("design_casadi_plant", TP / "casadi_plant.py")
    ident = identify_cabin(casadi_plant.build_fmu(tmp_path / "default"))
    assert ident.linearization.method == "directional"
    _check(ident, TABLE1)
    variant = dict(VARIANT, b_l=0.66, b_r=0.58)
    names = dict(l_f="cab_lf", l_r="cab_lr", b_l="cab_bl", b_r="cab_br", h="cab_h", m="cab_mass", J_x="cab_Jx",
                 J_y="cab_Jy", c_s="spring_rate", d_s="damper_rate")
    params = dict(casadi_plant.PARAMETERS)
    for k, v in variant.items():
        params[names[k]] = (v, *params[names[k]][1:])
    monkeypatch.setattr(casadi_plant, "PARAMETERS", params)
    ident = identify_cabin(casadi_plant.build_fmu(tmp_path / "variant"))
    _check(ident, variant)
    assert any("actuators carry m g" in line for line in ident.history)
    assert max(abs(s) for s in ident.strokes.values()) < 5e-4


def test_missing_outputs_are_named():
    from cosim.linearize import Linearization

    lin = Linearization(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)),
                        inputs=["force_cmd_fl"], outputs=["stroke_fl"], states=["x"], method="states")
    with pytest.raises(CosimError, match="actuator_force_fl"):
        cabin_from_model(lin)
    assert "chassis_pitch" in OUTPUTS and isinstance(CabinParameters(), CabinParameters)
