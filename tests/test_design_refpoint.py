"""Where the controller's modal coordinates sit: ``redesign(x_ref=..., x_sense=...)``, ``cosim design --reference``.

The paper decouples about the CG. ``x_ref`` moves the whole modal origin (sensing and forces) along x;
``x_sense`` senses the strokes' heave at another point while the forces stay about x_ref (controller FMU
parameter ``x_sense``, 0 = the paper). Rule ``--reference mounts`` senses the heave at the centre of the
mounts (the mean stroke). On the pythonfmu plant with another geometry (mounts 0.35 m behind the CG) it
must beat Table I on the decoupling and on the bump RCI (full runs in
``python benchmarks/design_thirdparty.py``; controller/README.md).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from controller import design
from controller.design import CabinParameters, redesign, reference_points
from tests.conftest import load_module as _load

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
GEOMETRY = dict(l_front=0.70, l_rear=1.40, b_left=0.65, b_right=0.65, h_cg=0.80)
CAB = CabinParameters(l_f=0.70, l_r=1.40, b_l=0.65, b_r=0.65, h=0.80)
MATRICES = (design.stroke_to_modal_matrix, design.spring_compensation_matrix, design.allocation_matrix,
            design.active_stiffness, design.passive_modal_damping, design.static_actuator_forces)


def test_reference_cg_and_zero_offsets_are_the_design_about_the_cg():
    base, _ = redesign(CAB)
    x_ref, x_sense = reference_points(CAB, "cg")
    for kw in (dict(x_ref=0.0), dict(x_ref=0.0, x_sense=0.0), dict(x_ref=x_ref, x_sense=x_sense)):
        d, _ = redesign(CAB, **kw)
        assert d == base, kw
    for f in MATRICES:   # x_sense = 0 takes the paper's formulas: bit for bit
        assert np.array_equal(f(base), f(base.replace(x_sense=0.0)))
    assert "x_sense" not in design.fmu_parameters(base)


def test_shifted_origin_is_the_cabin_seen_from_there():
    d, _ = redesign(CAB, x_ref=-0.2)
    assert (d.l_f, d.l_r) == pytest.approx((0.9, 1.2)) and d.J_y == pytest.approx(CAB.J_y + CAB.m * 0.04)
    # Table I's l_f, l_r on this cab are the same cab seen from 0.24 m behind its CG
    assert design.corner_matrix(CabinParameters())[:, 2] == pytest.approx(design.corner_matrix(
        design.shift_reference(CAB.replace(l_r=1.38), -0.24))[:, 2])
    with pytest.raises(ValueError, match="not between the front and rear mounts"):
        redesign(CAB, x_ref=0.8)


def test_mounts_sense_the_mean_stroke_and_place_the_poles():
    x_ref, x_sense = reference_points(CAB, "mounts")
    assert (x_ref, x_sense) == (0.0, pytest.approx(-0.35))
    d, notes = redesign(CAB, x_ref=x_ref, x_sense=x_sense)
    assert notes == [] and d.x_sense == pytest.approx(-0.35) and (d.l_f, d.l_r) == (CAB.l_f, CAB.l_r)
    np.testing.assert_allclose(design.stroke_to_modal_matrix(d)[0], [0.25] * 4, rtol=1e-12)
    # forces (and the static split) still about the CG
    np.testing.assert_array_equal(design.allocation_matrix(d), design.allocation_matrix(CAB))
    # strokes R_s q_s: the sensing rows reproduce the cab's strokes of any motion
    q = np.array([0.01, 0.02, 0.03])
    q_s = design.stroke_to_modal_matrix(d) @ design.corner_matrix(CAB) @ q
    assert q_s == pytest.approx([q[0] - x_sense * q[2], q[1], q[2]])
    # the compensation cancels the springs' cross terms in the sensed coordinates
    loads = -CAB.c_s * design.sensed_spring_matrix(d) + CAB.c_s * design.spring_compensation_matrix(d)
    assert np.allclose(loads - np.diag(np.diag(loads)), 0.0, atol=1e-9)
    target, got = design.target_poles(d_s=CAB.d_s), design.achieved_poles(d, "poles")
    for mode in target:
        np.testing.assert_allclose(np.sort_complex(got[mode]), np.sort_complex(target[mode]), rtol=1e-9)
    assert design.fmu_parameters(d)["x_sense"] == pytest.approx(-0.35)
    with pytest.raises(ValueError, match="unknown reference point 'seat'; one of cg, mounts"):
        reference_points(CAB, "seat")


def test_fmu_senses_where_the_reference_does():
    """The C controller with x_sense against the Python reference, sample by sample (random inputs)."""
    from controller.reference import INPUTS, OUTPUTS, ReferenceController
    from controller.registry import cabin_controller
    from cosim.fmubuild.runner import FmuRunner

    d, _ = redesign(CAB, x_sense=-0.35)
    rng = np.random.default_rng(3)
    scale = np.r_[[0.02] * 4, [0.2] * 4, [0.2, 0.1, 0.1], [3.0, 3.0], [2000.0, 1000.0, 1000.0]]
    x = rng.normal(size=(400, len(INPUTS))) * scale
    ref = ReferenceController(d)
    r = FmuRunner(cabin_controller("2.0"), instance_name="ctl", start_time=0.0)
    try:
        r.enter_init(**design.fmu_parameters(d))
        r.set(**dict(zip(INPUTS, x[0], strict=True)))     # sample 0's inputs before the first step
        r.exit_init()
        worst = 0.0
        for row in x:
            u = dict(zip(INPUTS, row, strict=True))
            r.set(**u)
            r.step(1e-3)
            o = ref.step(u)
            exp = np.array([o[n] for n in OUTPUTS])
            worst = max(worst, float(np.max(np.abs(np.array(r.get(*OUTPUTS)) - exp) / (1.0 + np.abs(exp)))))
    finally:
        r.close()
    assert worst < 1e-9
    # and it is not the paper's controller: the same inputs give other commands without x_sense
    plain = ReferenceController(d.replace(x_sense=0.0))
    u = dict(zip(INPUTS, x[0], strict=True))
    a, b = plain.step(u), ReferenceController(d).step(u)
    assert not np.allclose([a[n] for n in OUTPUTS[:4]], [b[n] for n in OUTPUTS[:4]])



def test_reference_mounts_beats_table_I_on_another_geometry(cli, tmp_path):
    """`cosim design --reference mounts` on the pythonfmu plant with another geometry, run against Table I."""
    from controller.cli import load_parameter_set
    from controller.objectives import Plant, evaluate_design

    fmu = _load("refpoint_tp_build", TP / "build.py").build_pythonfmu(tmp_path / "fmu")
    mapping = TP / "pythonfmu_plant_mapping.toml"
    out = tmp_path / "mounts.toml"
    sets = [a for k, v in GEOMETRY.items() for a in ("--set", f"{k}={v}")]
    r = cli("design", "--plant", str(fmu), "--mapping", str(mapping), *sets, "--settle", "1.0",
            "--reference", "mounts", "-o", str(out), timeout=600)
    assert r.returncode == 0, r.stderr
    assert "heave sensed -0.35 m from it" in r.stdout
    data = tomllib.loads(out.read_text())
    assert data["design"]["reference"] == "mounts" and data["controller"]["x_sense"] == pytest.approx(-0.35, rel=1e-5)
    assert data["design"]["stroke_to_modal"][0] == pytest.approx([0.25] * 4)
    plant = Plant(fmu, str(mapping), GEOMETRY)
    stops = {"bump_20kmh": 9.0, "asphalt_85kmh": 10.0, "io_small": 25.0}   # io: all three steps (leak ratios)
    res = {label: evaluate_design(plant, ctl, tmp_path / label, stop_times=stops)
           for label, ctl in (("table1", None), ("mounts", load_parameter_set(out)))}
    print()
    for k in ("bump_rci", "asphalt_rci", "io_leak_heave_pitch", "io_leak_pitch_heave", "bump_power_peak"):
        print(f"{k:22s} " + "   ".join(f"{label} {v[k]:10.4f}" for label, v in res.items()))
    t1, m = res["table1"], res["mounts"]
    # full runs: leak heave -> pitch 0.191 -> 0.088, pitch -> heave 0.104 -> 0.099; bump RCI -3.8 %
    # (these short runs: -3.7 %)
    assert m["io_leak_heave_pitch"] < 0.6 * t1["io_leak_heave_pitch"]
    assert m["io_leak_pitch_heave"] < t1["io_leak_pitch_heave"]
    assert m["bump_rci"] < 0.99 * t1["bump_rci"]
    assert m["asphalt_rci"] < t1["asphalt_rci"]     # short run: -4 % (full: -4.6 %)
