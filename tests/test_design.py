"""Redesign of the controller for another cabin (controller/design.py, ``cosim design``, ``--controller-params``).

The redesign keeps the closed-loop modal poles that Table I gives on the nominal cabin and takes
geometry, mass and springs from the identified plant. On our plant it must give Table I back; on a
third-party plant with another geometry it must decouple better than Table I (I/O test leakage);
the bump and asphalt RCI of both are printed and compared (short runs here; full runs in
``python benchmarks/design_thirdparty.py``).
"""

from __future__ import annotations

import importlib.util
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from controller.design import (CabinParameters, FMU_FIELDS, closed_loop_poles, fmu_parameters, place_gains, redesign,
                               target_poles)

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
GAINS = ("d_z", "c_z", "I_z", "d_phi", "c_phi", "I_phi", "d_theta", "c_theta", "I_theta")
#: another geometry (pythonfmu plant parameters): S further forward, wider mounts, lower CG
GEOMETRY = dict(l_front=0.70, l_rear=1.40, b_left=0.65, b_right=0.65, h_cg=0.80)


def test_redesign_of_the_nominal_cabin_is_table_I():
    p = CabinParameters()
    d, notes = redesign(p)
    assert notes == []
    for g in GAINS:
        assert getattr(d, g) == pytest.approx(getattr(p, g), rel=1e-12), g


def test_gains_place_the_nominal_poles_on_another_cabin():
    other = CabinParameters(l_f=0.75, l_r=1.35, b_l=0.62, b_r=0.58, h=0.85, m=1650.0, J_x=1350.0, J_y=1900.0,
                            c_s=45000.0, d_s=3000.0)
    d, _ = redesign(other)
    target = target_poles(d_s=other.d_s)
    got = closed_loop_poles(d, include_pendulum=True)
    for mode in target:
        np.testing.assert_allclose(np.sort_complex(got[mode]), np.sort_complex(target[mode]), rtol=1e-9)
    # Table I's gains on that cabin put the poles elsewhere (what the redesign corrects)
    table1 = closed_loop_poles(other.replace(**{g: getattr(CabinParameters(), g) for g in GAINS}),
                               include_pendulum=True)
    assert not np.allclose(np.sort_complex(table1["pitch"]), np.sort_complex(target["pitch"]), rtol=0.05)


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
    r = cli("design", "--plant", "builtin:cabin_plant", "--set", "configuration=3", "-o", str(out), timeout=300)
    assert r.returncode == 0, r.stderr
    assert "carry_static_weight = true" in r.stdout
    data = tomllib.loads(out.read_text())
    ctl = data["controller"]
    for k, v in fmu_parameters(CabinParameters()).items():
        assert ctl[k] == pytest.approx(v, rel=1e-6), k
    assert data["identified"]["linearization"] == "states"
    s = cli("scenario", "bump_20kmh", "--config", "active_ds4000", "--controller-params", str(out),
            "--stop-time", "0.5", "--quiet", "--out", str(tmp_path / "sc"), timeout=300)
    assert s.returncode in (0, 1), s.stderr     # 1: claims not graded on a cut run
    system = (tmp_path / "sc" / "systems" / "bump_20kmh_active_ds4000.toml").read_text()
    assert f"I_theta = {ctl['I_theta']!r}" in system and "carry_static_weight = true" in system
    bad = cli("scenario", "bump_20kmh", "--controller-params", str(tmp_path / "nope.toml"), "--quiet")
    assert bad.returncode == 2 and bad.stderr.startswith("error: parameter set not found")


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def test_redesign_decouples_better_on_another_geometry(tmp_path):
    """pythonfmu plant with another geometry: identified, redesigned, both controllers run (short runs)."""
    from controller.identify import identify_cabin
    from controller.objectives import Plant, evaluate_design
    from cosim.mapping import load_mapping

    fmu = _load("design_tp_build2", TP / "build.py").build_pythonfmu(tmp_path / "fmu")
    mapping = TP / "pythonfmu_plant_mapping.toml"
    ident = identify_cabin(fmu, mapping=load_mapping(mapping, ROOT), parameters=GEOMETRY, settle=1.0)
    assert ident.values()["l_f"] == pytest.approx(0.70, rel=1e-6) and ident.values()["h"] == pytest.approx(0.8, rel=1e-5)
    design, _ = redesign(ident.params)
    plant = Plant(fmu, str(mapping), GEOMETRY)
    stops = {"bump_20kmh": 9.0, "asphalt_85kmh": 10.0, "io_small": 25.0}   # io: all three steps (leak ratios)
    res = {label: evaluate_design(plant, ctl, tmp_path / label, stop_times=stops)
           for label, ctl in (("table1", None), ("redesign", fmu_parameters(design, ident.carry_static_weight)))}
    print()
    for k in ("bump_rci", "asphalt_rci", "io_leak_heave_pitch", "bump_power_peak", "bump_force_peak"):
        print(f"{k:22s} Table I {res['table1'][k]:10.4f}   redesign {res['redesign'][k]:10.4f}")
    # decoupling: the heave step leaks into pitch half as much (measured 0.19 -> 0.09)
    assert res["redesign"]["io_leak_heave_pitch"] < 0.6 * res["table1"]["io_leak_heave_pitch"]
    # comfort: the same modal poles give about the same RCI; not lower (measured +1.8 % bump, +4 % asphalt,
    # controller/README.md "Redesign for another plant" says why)
    for k in ("bump_rci", "asphalt_rci"):
        assert res["redesign"][k] == pytest.approx(res["table1"][k], rel=0.08)


def test_cosim_design_bad_input_is_one_line(cli, tmp_path):
    from cosim.fmubuild import ensure_fmu

    other = ensure_fmu(Path(__file__).resolve().parent / "fmus" / "linear_ss_cs", "2.0")
    for plant, needle in (("nope.fmu", "plant FMU not found"), (str(other), "lacks force_cmd_fl")):
        r = cli("design", "--plant", plant, "-o", str(tmp_path / "p.toml"))
        assert r.returncode == 2 and r.stderr.startswith("error: ") and needle in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "p.toml").exists()
