"""Third-party plant FMUs swap in for ours: the bump scenario with our controller FMU and

(i)   a pythonfmu plant (FMI 2.0 CS) with its own names, mm / deg / kN and pitch + nose up, through
      examples/thirdparty/pythonfmu_plant_mapping.toml,
(ii)  a CasADi plant exported as FMI 3.0 Model Exchange (integrated by the master, cosim.me),
(iii) an independent scipy solve_ivp solution of the same equations, closed loop with the
      controller's Python reference (examples/thirdparty/reference.py),

agree within a tight tube (cosim.compare), in the interface's names and units. The equations are
in examples/thirdparty/README.md.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from conftest import cosim_cli
import cosim
from cosim.compare import assert_results_match, compare_results
from tests.conftest import load_module as _load   # a unique module name: no clash with PyPI's build

ROOT = Path(__file__).resolve().parents[1]
TP = ROOT / "examples" / "thirdparty"
SCENARIO = ROOT / "scenarios" / "systems" / "bump_20kmh_active_ds4000.toml"
MAPPING = TP / "pythonfmu_plant_mapping.toml"


tp_build = _load("thirdparty_build", TP / "build.py")
tp_reference = _load("thirdparty_reference", TP / "reference.py")

#: the bump: front axle meets it at 5 s, rear axle leaves it at 5.9 s; 3 s of settling after that
STOP = 9.0
CORNERS = ("fl", "fr", "rl", "rr")
COMPARED = [f"plant.stroke_{c}" for c in CORNERS] + ["plant.driver_accel_z", "plant.cabin_pitch",
                                                     "plant.cabin_pitch_rate", "plant.cabin_heave_velocity"] \
    + [f"controller.force_cmd_{c}" for c in CORNERS]
#: tube: 1e-4 of each signal's range, no time slack (same equations, same sampling). Measured
#: deviations from solve_ivp: <= 5e-8 of the range for the pythonfmu plant (RK4 at 1 ms), ~5e-13 for
#: the CasADi ME plant under the master's RK4 (0.1 ms), ~1e-5 under CVODE (tolerance 1e-8); README.md
TUBE = dict(value_margin=1e-4, abs_margin=1e-12, time_margin=0.0, rel_time_margin=0.0)


@pytest.fixture(scope="session")
def tp_fmus(tmp_path_factory) -> dict[str, Path]:
    return tp_build.build_all(tmp_path_factory.mktemp("thirdparty_fmus"))


def _run(system_file: Path, fmu: Path | None, out: Path, **changes) -> pd.DataFrame:
    system = cosim.load_system(system_file)
    if fmu is not None:
        changes = {"fmu": str(fmu), **changes}
    system.spec = system.spec.with_component("plant", **changes)
    result = system.run(stop_time=STOP, out=out)
    assert result.complete
    return result.df


@pytest.fixture(scope="session")
def run_pythonfmu(tp_fmus, tmp_path_factory) -> pd.DataFrame:
    return _run(TP / "bump_20kmh_pythonfmu.toml", tp_fmus["pythonfmu"], tmp_path_factory.mktemp("run_py"))


@pytest.fixture(scope="session")
def run_casadi(tp_fmus, tmp_path_factory) -> pd.DataFrame:
    return _run(TP / "bump_20kmh_casadi.toml", tp_fmus["casadi"], tmp_path_factory.mktemp("run_ca"))


@pytest.fixture(scope="session")
def run_ours(tmp_path_factory) -> pd.DataFrame:
    return _run(SCENARIO, None, tmp_path_factory.mktemp("run_ours"))


@pytest.fixture(scope="session")
def reference_df() -> pd.DataFrame:
    return tp_reference.simulate(stop=STOP)


def _max_dev(a: pd.DataFrame, b: pd.DataFrame, column: str) -> tuple[float, float]:
    """(max |a - b|, range of b) on the common time grid."""
    x, y = a[column].to_numpy(), b[column].reindex(a.index, method="nearest", tolerance=1e-9).to_numpy()
    return float(np.nanmax(np.abs(x - y))), float(np.nanmax(y) - np.nanmin(y))


def _print_deviations(label: str, a: pd.DataFrame, b: pd.DataFrame) -> None:
    for column in COMPARED:
        dev, span = _max_dev(a, b, column)
        print(f"{label:28s} {column:34s} max dev {dev:.3e} (range {span:.4g}, {dev / span:.1e} of it)")


# ------------------------------------------------------------------------------------------------
# the system files are the scenario's with only the plant swapped


@pytest.mark.parametrize("name", ["pythonfmu", "casadi"])
def test_system_files_reuse_the_scenario_wiring(name):
    ours = tomllib.loads(SCENARIO.read_text())
    theirs = tomllib.loads((TP / f"bump_20kmh_{name}.toml").read_text())
    assert theirs["experiment"] == ours["experiment"]
    assert theirs["components"]["controller"] == ours["components"]["controller"]
    assert theirs["connections"] == ours["connections"]
    assert theirs["outputs"] == ours["outputs"]
    assert [i["map"] for i in theirs["inputs"]] == [i["map"] for i in ours["inputs"]]
    assert (TP / theirs["inputs"][0]["file"]).resolve() == (SCENARIO.parent / ours["inputs"][0]["file"]).resolve()


def test_default_parameters_are_the_same_in_all_three(tp_fmus):
    from fmpy import read_model_description
    p = tp_reference.Params()
    py = {v.name: float(v.start) for v in read_model_description(str(tp_fmus["pythonfmu"])).modelVariables
          if v.causality == "parameter" and v.type == "Real"}
    ca = {v.name: float(v.start) for v in read_model_description(str(tp_fmus["casadi"])).modelVariables
          if v.causality == "parameter"}
    triples = [  # reference, pythonfmu (its units), casadi
        (p.m, py["m_cab"], ca["cab_mass"]), (p.J_x, py["Jx_cab"], ca["cab_Jx"]), (p.J_y, py["Jy_cab"], ca["cab_Jy"]),
        (p.h, py["h_cg"], ca["cab_h"]), (p.l_f, py["l_front"], ca["cab_lf"]), (p.l_r, py["l_rear"], ca["cab_lr"]),
        (p.b_l, py["b_left"], ca["cab_bl"]), (p.b_r, py["b_right"], ca["cab_br"]),
        (p.c_s, 1e3 * py["k_corner"], ca["spring_rate"]), (p.d_s, 1e3 * py["c_corner"], ca["damper_rate"]),
        (p.g, py["g_acc"], ca["gravity"]), (p.f_act, py["f_actuator"], ca["actuator_bandwidth"]),
        (p.f_ch, py["f_chassis"], ca["chassis_frequency"]), (p.zeta_ch, py["zeta_chassis"], ca["chassis_damping_ratio"]),
        (p.wheelbase, py["wheelbase"], ca["wheelbase"]), (p.track, py["track"], ca["track"]),
        (p.a_S, py["x_S"], ca["cab_S_behind_front_axle"]),
        (p.x_P, py["x_drv"], ca["driver_x"]), (p.y_P, py["y_drv"], ca["driver_y"]), (p.z_P, py["z_drv"], ca["driver_z"]),
    ]
    for ref, a, b in triples:
        assert ref == pytest.approx(a, rel=1e-15) and ref == pytest.approx(b, rel=1e-15)
    # both model descriptions pass fmpy's validation (units defined); no parameter left out
    assert len(ca) == len(triples) and len(py) == len(triples) + 1    # + h_int


# ------------------------------------------------------------------------------------------------
# cosim check


def test_check_pythonfmu_plant_without_mapping_lists_missing_and_prints_starter(tp_fmus, tmp_path):
    proc = cosim_cli("check", str(tp_fmus["pythonfmu"]), cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    out = proc.stdout
    for name in ["force_cmd_fl", "road_front_left", "manoeuvre_ax"]:
        assert f"PROBLEM  missing: input '{name}'" in out
    for name in ["stroke_fl", "stroke_rate_rr", "cabin_pitch_rate", "driver_accel_z"]:
        assert f"PROBLEM  missing: output '{name}'" in out
    assert "extra input: 'F_cmd_1' [kN]" in out and "extra output: 'q_cab' [deg/s]" in out
    # the starter mapping is printed, one line per interface name
    assert 'interface = "cabin_plant"' in out and "force_cmd_fl = " in out
    assert sum(1 for line in out.splitlines() if line.startswith("stroke_")) == 8   # stroke_* and stroke_rate_*


def test_check_pythonfmu_plant_with_mapping_has_no_problems(tp_fmus):
    proc = cosim_cli("check", str(tp_fmus["pythonfmu"]), "--mapping", str(MAPPING))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 problem(s)" in proc.stdout
    # the units the FMU declares are converted, not assumed
    assert "'stroke_fl' converts from mm to m" in proc.stdout
    assert "'cabin_pitch_rate' converts from deg/s to rad/s" in proc.stdout
    assert "'force_cmd_fl' converts from kN to N" in proc.stdout


def test_check_casadi_plant_uses_the_interface_names(tp_fmus):
    proc = cosim_cli("check", str(tp_fmus["casadi"]))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "0 problem(s)" in proc.stdout


# ------------------------------------------------------------------------------------------------
# the mapping converts units and flips the pitch sign


def test_mapping_converts_units_exactly(run_pythonfmu):
    df = run_pythonfmu
    assert np.allclose(df["plant.stroke_fl"], df["plant.defl_1"] * 1e-3, rtol=1e-14, atol=0)
    assert np.allclose(df["plant.stroke_rate_rr"], df["plant.defl_rate_4"] * 1e-3, rtol=1e-14, atol=0)
    assert np.allclose(df["plant.force_cmd_fl"], df["plant.F_cmd_1"] * 1e3, rtol=1e-14, atol=0)
    assert np.allclose(df["plant.road_rear_left"], df["plant.z_road_3"] * 1e-3, rtol=1e-14, atol=1e-18)
    assert np.allclose(df["plant.cabin_roll_rate"], np.radians(df["plant.p_cab"]), rtol=1e-14, atol=0)
    # the controller's commands reach the FMU in kN
    assert np.allclose(df["plant.F_cmd_2"] * 1e3, df["controller.force_cmd_fr"], rtol=1e-14, atol=0)
    assert df["plant.road_front_left"].max() == pytest.approx(0.06)     # m, the 6 cm bump
    assert df["plant.z_road_1"].max() == pytest.approx(60.0)            # mm in the FMU


def test_pitch_sign_flip(run_pythonfmu, run_ours):
    py, ours = run_pythonfmu, run_ours
    # the FMU's own pitch is nose up; the mapped one nose down (scale = -1 after deg -> rad)
    assert np.allclose(py["plant.cabin_pitch"], -np.radians(py["plant.theta_cab"]), rtol=1e-14, atol=0)
    assert np.allclose(py["plant.cabin_pitch_rate"], -np.radians(py["plant.q_cab"]), rtol=1e-14, atol=0)
    assert np.allclose(py["plant.chassis_pitch"], -np.radians(py["plant.theta_frame"]), rtol=1e-14, atol=0)
    # the same motion has the same sign as in our plant: the front axle climbs the bump first,
    # so chassis and cabin pitch nose up (< 0 in the interface) ...
    t = ours.index.to_numpy()
    on_bump = (t > 5.0) & (t < 5.25)
    for df in (py, ours):
        assert df["plant.chassis_pitch"][on_bump].min() < -1e-3
        assert df["plant.chassis_pitch"][on_bump].max() <= 1e-12
    assert py["plant.theta_frame"][on_bump].max() > 0.05        # deg, nose up positive in the FMU
    # ... and over the whole bump the mapped cabin pitch follows ours (different chassis models,
    # so not equal, but strongly correlated; with the sign wrong it would be about -0.9)
    window = (t > 4.9) & (t < 8.0)
    for signal in ("plant.cabin_pitch", "plant.cabin_pitch_rate", "plant.chassis_pitch"):
        r = np.corrcoef(py[signal][window], ours[signal][window])[0, 1]
        print(f"correlation with our plant, {signal}: {r:.3f}")
        assert r > 0.8, signal


# ------------------------------------------------------------------------------------------------
# agreement of the three implementations


def test_pythonfmu_plant_matches_solve_ivp_reference(run_pythonfmu, reference_df):
    _print_deviations("pythonfmu vs solve_ivp", run_pythonfmu, reference_df)
    assert_results_match(run_pythonfmu.reset_index(), reference_df.reset_index(), signals=COMPARED, **TUBE)


def test_casadi_me_plant_matches_solve_ivp_reference(run_casadi, reference_df):
    _print_deviations("casadi ME vs solve_ivp", run_casadi, reference_df)
    assert_results_match(run_casadi.reset_index(), reference_df.reset_index(), signals=COMPARED, **TUBE)


def test_pythonfmu_and_casadi_plants_match_each_other(run_pythonfmu, run_casadi):
    _print_deviations("pythonfmu vs casadi ME", run_pythonfmu, run_casadi)
    assert_results_match(run_pythonfmu.reset_index(), run_casadi.reset_index(), signals=COMPARED, **TUBE)


def test_the_bump_is_a_real_excitation(reference_df):
    """The agreement is not trivial: strokes of ~3 cm, driver accelerations of ~3 m/s2, no bump stop."""
    df = reference_df
    assert 0.02 < df["plant.stroke_fl"].abs().max() < 0.04        # inside the 40 mm free travel
    assert 2.0 < df["plant.driver_accel_z"].abs().max() < 5.0
    assert 0.005 < df["plant.cabin_pitch"].abs().max() < 0.02
    before = df.loc[:4.999]
    assert before["plant.stroke_fl"].abs().max() < 1e-12          # at rest before the bump (static weight on the actuators)
    after = df.loc[8.5:]
    assert after["plant.stroke_fl"].abs().max() < 2e-3            # levelled again


def test_a_wrong_sign_would_be_caught(run_pythonfmu, reference_df):
    """The tube is tight enough to see a mapping mistake: the pitch rate with the FMU's own sign."""
    wrong = run_pythonfmu.reset_index().copy()
    wrong["plant.cabin_pitch_rate"] = np.radians(wrong["plant.q_cab"])
    report = compare_results(wrong, reference_df.reset_index(), signals=["plant.cabin_pitch_rate"], **TUBE)
    assert not report.passed


def test_casadi_me_plant_under_cvode_matches_too(tp_fmus, tmp_path, reference_df):
    """The same ME FMU under the master's adaptive solver (fmpy's CVODE) instead of RK4."""
    df = _run(TP / "bump_20kmh_casadi.toml", tp_fmus["casadi"], tmp_path, solver="cvode", solver_step=None,
              tolerance=1e-8)
    _print_deviations("casadi ME (cvode) vs solve_ivp", df, reference_df)
    assert_results_match(df.reset_index(), reference_df.reset_index(), signals=COMPARED, **TUBE)


def test_ride_comfort_index_agrees(run_pythonfmu, run_casadi, reference_df, run_ours):
    """RCI (ISO 2631-1 weighted driver accelerations, scenarios.metrics) from each implementation."""
    from scenarios.metrics import compute_metrics
    window = (4.0, STOP)
    rci = {name: compute_metrics(df.reset_index(), window=window)["rci"]
           for name, df in [("pythonfmu", run_pythonfmu), ("casadi", run_casadi), ("solve_ivp", reference_df),
                            ("our plant", run_ours)]}
    print("RCI over 4-9 s [m/s2]:", {k: round(v, 6) for k, v in rci.items()})
    assert rci["pythonfmu"] == pytest.approx(rci["solve_ivp"], rel=1e-6)
    assert rci["casadi"] == pytest.approx(rci["solve_ivp"], rel=1e-6)
    # our full plant (flexible chassis, axles, tyres) on the same bump: same order of magnitude
    assert 0.5 < rci["our plant"] / rci["solve_ivp"] < 2.0


def test_user_flow_from_the_command_line(tp_fmus, tmp_path, reference_df):
    """As a user does it: FMUs in examples/thirdparty/build/, then `cosim run` on the system file
    (the CasADi system runs the same way; the API runs above cover it)."""
    import shutil
    tree = tmp_path / "examples" / "thirdparty"
    (tree / "build").mkdir(parents=True)
    (tmp_path / "scenarios" / "systems").mkdir(parents=True)
    shutil.copy(SCENARIO.parent / "bump_20kmh_inputs.csv", tmp_path / "scenarios" / "systems")
    for name in ("bump_20kmh_pythonfmu.toml", "bump_20kmh_casadi.toml", MAPPING.name):
        shutil.copy(TP / name, tree)
    for fmu in tp_fmus.values():
        shutil.copy(fmu, tree / "build")
    system = tree / "bump_20kmh_pythonfmu.toml"
    proc = cosim_cli("run", str(system), "--stop-time", "5.2", "--out", str(tmp_path / "out"), "--quiet")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    df = pd.read_csv(tmp_path / "out" / "result.csv")
    assert df["plant.stroke_fl"].abs().max() > 0.005 and "plant.defl_1" in df.columns
    # and `cosim compare` against the solve_ivp solution (cut to the same span)
    reference_df.loc[:5.2].to_csv(tmp_path / "reference.csv")
    proc = cosim_cli("compare", str(tmp_path / "out" / "result.csv"), str(tmp_path / "reference.csv"),
                     "--signals", "plant.stroke_*", "plant.driver_accel_z", "plant.cabin_pitch",
                     "--value-margin", "1e-4", "--rel-time-margin", "0")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "all signals inside the tube" in proc.stdout


def test_static_load_convention_of_the_plant_is_a_controller_parameter(tp_fmus, tmp_path, reference_df):
    """A plant whose springs carry the weight (docs/assumptions.md §1.4 option (b), `spring_preload = true`) runs
    with the controller's `carry_static_weight = false`: the same motion, commands lower by m g split."""
    system = cosim.load_system(TP / "bump_20kmh_pythonfmu.toml")
    system.spec = system.spec.with_component("plant", fmu=str(tp_fmus["pythonfmu"]),
                                             parameters={"spring_preload": True})
    controller = system.spec.components["controller"]
    system.spec = system.spec.with_component("controller", parameters={**controller.parameters,
                                                                       "carry_static_weight": False})
    df = system.run(stop_time=STOP, out=tmp_path / "b").df
    static = dict(zip(CORNERS, tp_reference.Params().static_loads(), strict=True))
    shifted = df.reset_index().copy()
    for c in CORNERS:
        shifted[f"controller.force_cmd_{c}"] += static[c]
        shifted[f"plant.actuator_force_{c}"] += static[c]
    _print_deviations("preloaded springs vs solve_ivp", shifted.set_index("time"), reference_df)
    assert_results_match(shifted, reference_df.reset_index(), signals=COMPARED + ["plant.actuator_force_*"], **TUBE)
    # both conventions at once (preloaded springs and a controller that also carries m g) is the
    # mistake docs/assumptions.md §1.4 warns about: the cab is pushed up by m g on springs (~53 mm) before the bump
    system.spec = system.spec.with_component("controller", parameters={**controller.parameters,
                                                                       "carry_static_weight": True})
    wrong = system.run(stop_time=1.0, out=tmp_path / "both").df
    lift = wrong["plant.cabin_heave"].iloc[-1]
    print(f"both conventions at once: cab heave after 1 s {lift * 1e3:.1f} mm")
    assert lift > 0.01


@pytest.mark.parametrize("name", ["pythonfmu", "casadi"])
def test_isolated_plant_gives_the_same_result(name, tp_fmus, tmp_path, request):
    """`isolate = true` (the FMU in a child process, cosim.isolation) works with a mapping and with
    Model Exchange: bit for bit the in-process result (first 150 ms of the bump)."""
    in_process = request.getfixturevalue(f"run_{name}")
    system = cosim.load_system(TP / f"bump_20kmh_{name}.toml")
    system.spec = system.spec.with_component("plant", fmu=str(tp_fmus[name]), isolate=True)
    result = system.run(stop_time=5.15, out=tmp_path)
    assert result.complete
    df = result.df
    for column in COMPARED:
        assert np.array_equal(df[column].to_numpy(), in_process[column].loc[:5.15].to_numpy()), column
