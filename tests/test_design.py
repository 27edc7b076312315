"""Redesign of the controller for another cabin (controller/design.py, ``cosim design``, ``--controller-params``).

The redesign takes geometry, mass and springs from the identified plant and places the gains by a rule:
"poles" (default) keeps the closed-loop modal poles Table I gives on the nominal cabin (with the plant's
dampers), "nominal" those with the nominal cabin's dampers, "active" the active loop's dynamics per unit
modal mass. On our plant each must give Table I back; on a third-party
plant with another geometry each must decouple better than Table I (I/O test leakage); the bump and
asphalt RCI are printed and compared (short runs here; full runs in
``python benchmarks/design_thirdparty.py``; no rule lowers them, controller/README.md says why).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from controller.design import (RULES, CabinParameters, FMU_FIELDS, closed_loop_poles, fmu_parameters, integral_gains,
                               modal_mass, pendulum_stiffness, place_gains, redesign, skyhook_gains, target_poles,
                               total_modal_stiffness)
from tests.conftest import load_module as _load

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
GAINS = ("d_z", "c_z", "I_z", "d_phi", "c_phi", "I_phi", "d_theta", "c_theta", "I_theta")
#: another geometry (pythonfmu plant parameters): S further forward, wider mounts, lower CG
GEOMETRY = dict(l_front=0.70, l_rear=1.40, b_left=0.65, b_right=0.65, h_cg=0.80)


@pytest.mark.parametrize("rule", list(RULES))
def test_redesign_of_the_nominal_cabin_is_table_I(rule):
    p = CabinParameters()
    d, notes = redesign(p, rule=rule)
    assert notes == []
    for g in GAINS:
        assert getattr(d, g) == pytest.approx(getattr(p, g), rel=1e-12), g


def test_gains_place_the_nominal_poles_on_another_cabin():
    other = OTHER
    d, _ = redesign(other)
    target = target_poles(d_s=other.d_s)
    got = closed_loop_poles(d, include_pendulum=True)
    for mode in target:
        np.testing.assert_allclose(np.sort_complex(got[mode]), np.sort_complex(target[mode]), rtol=1e-9)
    # rule "nominal": the nominal cabin's poles with its own dampers (d_s 4000), reached with the plant's (3000)
    d_nom, _ = redesign(other, rule="nominal")
    got, target = closed_loop_poles(d_nom, include_pendulum=True), target_poles(d_s=CabinParameters().d_s)
    for mode in target:
        np.testing.assert_allclose(np.sort_complex(got[mode]), np.sort_complex(target[mode]), rtol=1e-9)
    assert np.all(skyhook_gains(d_nom) > skyhook_gains(d))     # the plant's dampers do less: more skyhook
    # Table I's gains on that cabin put the poles elsewhere (what the redesign corrects)
    table1 = closed_loop_poles(other.replace(**{g: getattr(CabinParameters(), g) for g in GAINS}),
                               include_pendulum=True)
    assert not np.allclose(np.sort_complex(table1["pitch"]), np.sort_complex(target["pitch"]), rtol=0.05)


#: another cabin: heavier, other geometry, other springs and dampers
OTHER = CabinParameters(l_f=0.75, l_r=1.35, b_l=0.62, b_r=0.58, h=0.85, m=1650.0, J_x=1350.0, J_y=1900.0,
                        c_s=45000.0, d_s=3000.0)


def test_active_rule_keeps_the_active_loop_per_unit_modal_mass():
    """Rule "active": d_sky / M, (c - m g h) / M and I / M as on the nominal cabin, whatever the dampers."""
    nominal = CabinParameters()
    d, notes = redesign(OTHER, rule="active")
    assert notes == []
    M, M0 = modal_mass(OTHER), modal_mass(nominal)
    np.testing.assert_allclose(skyhook_gains(d) / M, skyhook_gains(nominal) / M0, rtol=1e-9)
    np.testing.assert_allclose((total_modal_stiffness(d) - pendulum_stiffness(OTHER)) / M,
                               (total_modal_stiffness(nominal) - pendulum_stiffness(nominal)) / M0, rtol=1e-9)
    np.testing.assert_allclose(integral_gains(d) / M, integral_gains(nominal) / M0, rtol=1e-9)
    # the active loop (passive dampers left out) has the nominal active loop's poles
    got, target = closed_loop_poles(d, d_s=0.0, include_pendulum=True), target_poles(d_s=0.0)
    for mode in target:
        np.testing.assert_allclose(np.sort_complex(got[mode]), np.sort_complex(target[mode]), rtol=1e-9)
    # dampers that do more (stiffer, or wider apart: d_s G_jj) take no skyhook away; rule "poles"
    # (d_sky = M sum(p) - d_s G_jj) gives the wider cab less roll skyhook
    for changed in (OTHER.replace(d_s=8000.0), OTHER.replace(b_l=0.75, b_r=0.75)):
        np.testing.assert_allclose(skyhook_gains(redesign(changed, rule="active")[0]), skyhook_gains(d), rtol=1e-12)
    wider, narrow = (redesign(c, rule="poles")[0] for c in (OTHER.replace(b_l=0.75, b_r=0.75), OTHER))
    assert wider.d_phi < narrow.d_phi - 0.5 * OTHER.d_s * 4 * (0.75 ** 2 - 0.6 ** 2)


def test_unknown_rule_is_refused():
    with pytest.raises(ValueError, match="unknown redesign rule 'nope'; one of poles, nominal, active"):
        redesign(CabinParameters(), rule="nope")


def test_skyhook_gain_is_clipped_when_the_dampers_overdamp():
    d, notes = place_gains(CabinParameters(d_s=20000.0), target_poles())
    assert d.d_z == 0.0 and any("heave" in n and "clipped" in n for n in notes)


def test_parameter_set_names_are_controller_fmu_parameters():
    from cosim.fmubuild import load_model
    from controller.registry import MODEL_DIR

    names = {v.name for v in load_model(MODEL_DIR).variables if v.causality == "parameter"}
    params = fmu_parameters(CabinParameters(), carry_static_weight=False)
    assert set(params) <= names and set(FMU_FIELDS) <= names
    assert params["carry_static_weight"] is False


def test_cosim_design_on_our_plant_and_the_scenario_option(cli, tmp_path):
    out = tmp_path / "params.toml"
    r = cli("design", "--plant", "builtin:cabin_plant", "--set", "configuration=3", "--rule", "active", "-o", str(out),
            timeout=300)
    assert r.returncode == 0, r.stderr
    assert "carry_static_weight = true" in r.stdout
    data = tomllib.loads(out.read_text())
    ctl = data["controller"]
    for k, v in fmu_parameters(CabinParameters()).items():
        assert ctl[k] == pytest.approx(v, rel=1e-6), k
    assert data["identified"]["linearization"] == "states"
    assert data["design"]["rule"] == "active" and "d_s = 0" in data["design"]["target"]
    s = cli("scenario", "bump_20kmh", "--config", "active_ds4000", "--controller-params", str(out),
            "--stop-time", "0.5", "--quiet", "--out", str(tmp_path / "sc"), timeout=300)
    assert s.returncode in (0, 1), s.stderr     # 1: claims not graded on a cut run
    system = (tmp_path / "sc" / "systems" / "bump_20kmh_active_ds4000.toml").read_text()
    assert f"I_theta = {ctl['I_theta']!r}" in system and "carry_static_weight = true" in system
    bad = cli("scenario", "bump_20kmh", "--controller-params", str(tmp_path / "nope.toml"), "--quiet")
    assert bad.returncode == 2 and bad.stderr.startswith("error: parameter set not found")



def test_redesign_decouples_better_on_another_geometry(tmp_path):
    """pythonfmu plant with another geometry: identified, redesigned by each rule, all run with Table I (short runs)."""
    from controller.identify import identify_cabin
    from controller.objectives import Plant, evaluate_design
    from cosim.mapping import load_mapping

    fmu = _load("design_tp_build2", TP / "build.py").build_pythonfmu(tmp_path / "fmu")
    mapping = TP / "pythonfmu_plant_mapping.toml"
    ident = identify_cabin(fmu, mapping=load_mapping(mapping, ROOT), parameters=GEOMETRY, settle=1.0)
    assert ident.values()["l_f"] == pytest.approx(0.70, rel=1e-6) and ident.values()["h"] == pytest.approx(0.8, rel=1e-5)
    plant = Plant(fmu, str(mapping), GEOMETRY)
    stops = {"bump_20kmh": 9.0, "asphalt_85kmh": 10.0, "io_small": 25.0}   # io: all three steps (leak ratios)
    cands = {"table1": None, **{rule: fmu_parameters(redesign(ident.params, rule=rule)[0], ident.carry_static_weight)
                                for rule in RULES}}
    res = {label: evaluate_design(plant, ctl, tmp_path / label, stop_times=stops) for label, ctl in cands.items()}
    print()
    for k in ("bump_rci", "asphalt_rci", "io_leak_heave_pitch", "io_leak_pitch_heave", "bump_power_peak",
              "bump_force_peak"):
        print(f"{k:22s} " + "   ".join(f"{label} {r[k]:10.4f}" for label, r in res.items()))
    for rule in RULES:
        # decoupling: the heave step leaks into pitch half as much (measured 0.19 -> 0.09), pitch into heave less
        assert res[rule]["io_leak_heave_pitch"] < 0.6 * res["table1"]["io_leak_heave_pitch"], rule
        assert res[rule]["io_leak_pitch_heave"] < res["table1"]["io_leak_pitch_heave"], rule
        # comfort: about Table I's, not lower (full runs: +1.6..1.8 % bump, +3.5..3.9 % asphalt; Table I's own
        # heave-pitch decoupling error shields the driver from the chassis pitch, controller/README.md)
        for k in ("bump_rci", "asphalt_rci"):
            assert res[rule][k] == pytest.approx(res["table1"][k], rel=0.08), (rule, k)


def test_cosim_design_bad_input_is_one_line(cli, tmp_path):
    from cosim.fmubuild import ensure_fmu

    other = ensure_fmu(Path(__file__).resolve().parent / "fmus" / "linear_ss_cs", "2.0")
    for plant, needle in (("nope.fmu", "plant FMU not found"), (str(other), "lacks force_cmd_fl")):
        r = cli("design", "--plant", plant, "-o", str(tmp_path / "p.toml"))
        assert r.returncode == 2 and r.stderr.startswith("error: ") and needle in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "p.toml").exists()
