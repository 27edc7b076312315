"""Controller FMU on its own: validation, sample-by-sample match with the Python reference, step checks."""

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from controller import design
from cosim.errors import SimulationError
from cosim.fmubuild.runner import FmuRunner
from controller.reference import INPUTS, OUTPUTS, ReferenceController
from controller.registry import MODEL_DIR, cabin_controller

H = 1e-3


@pytest.fixture(scope="module", params=["2.0", "3.0"])
def fmu(request):
    return request.param, cabin_controller(request.param)


class Slave:
    """Name-based access to one FMU instance (a thin layer over the toolchain's FmuRunner, which drives
    it through cosim's own adapters and their one process-wide FMI 2 logger)."""

    def __init__(self, path, version, params=None, start=0.0):
        self.version = version
        self.r = FmuRunner(path, instance_name="ctl", logging_on=True, start_time=start)
        self.r.enter_init(**(params or {}))

    def set(self, values):
        self.r.set(**values)

    def get(self, names):
        return self.r.get(*names)

    def exit_init(self):
        self.r.exit_init()

    def step(self, h):
        self.r.step(h)

    def close(self):
        self.r.close()


def test_validate_fmu(fmu):
    version, path = fmu
    assert validate_fmu(str(path)) == []
    md = read_model_description(path)
    names = {v.name for v in md.modelVariables}
    assert set(INPUTS) <= names and set(OUTPUTS) <= names
    causality = {v.name: v.causality for v in md.modelVariables}
    assert all(causality[n] == "input" for n in INPUTS)
    assert all(causality[n] == "output" for n in OUTPUTS)


def test_table_defaults_equal_design_defaults():
    from cosim.fmubuild import load_model
    spec = load_model(MODEL_DIR)
    start = {v.name: v.start for v in spec.variables if v.causality == "parameter"}
    p = design.CabinParameters()
    for f in ("l_f", "l_r", "b_l", "b_r", "h", "m", "g", "c_s", "d_s", "I_z", "I_phi", "I_theta", "c_z",
              "c_phi", "c_theta", "d_z", "d_phi", "d_theta", "force_limit"):
        assert start[f] == getattr(p, f), f
    assert start["lowpass_cutoff"] == p.lowpass_cutoff_hz


def _random_inputs(rng, n):
    scale = np.r_[[0.02] * 4, [0.2] * 4, [0.2, 0.1, 0.1], [3.0, 3.0], [2000.0, 1000.0, 1000.0]]
    x = rng.normal(size=(n, len(INPUTS))) * scale
    x[n // 2:, 13] += 9000.0      # drive the actuators into the force limit (anti-windup path)
    return x


@pytest.mark.parametrize("options", [dict(), dict(skyhook_on=False, feedforward_on=False,
                                                   carry_static_weight=False, compensate_damping=True,
                                                   force_limit=0.0, lowpass_cutoff=25.0, sample_time=5e-4)])
def test_fmu_matches_reference(fmu, options):
    version, path = fmu
    rng = np.random.default_rng(5)
    h = options.get("sample_time", H)
    x = _random_inputs(rng, 1500)
    fmu_params = dict(options)
    p = design.CabinParameters(force_limit=options.get("force_limit", 10000.0),
                               lowpass_cutoff_hz=options.get("lowpass_cutoff", 10.0))
    ref = ReferenceController(p, sample_time=h, **{k: v for k, v in options.items() if k in (
        "skyhook_on", "feedforward_on", "carry_static_weight", "compensate_damping")})
    sl = Slave(path, version, fmu_params)
    try:
        sl.set(dict(zip(INPUTS, x[0], strict=True)))
        sl.exit_init()
        preview = np.array(sl.get(OUTPUTS))
        worst = 0.0
        saturated = 0
        for k in range(len(x)):
            u = dict(zip(INPUTS, x[k], strict=True))
            sl.set(u)
            if k == 0:   # the preview before the first step equals sample 0
                pv = ref.preview(u)
                np.testing.assert_allclose(preview, [pv[n] for n in OUTPUTS], rtol=1e-12)
            sl.step(h)
            got = np.array(sl.get(OUTPUTS))
            o = ref.step(u)
            exp = np.array([o[n] for n in OUTPUTS])
            worst = max(worst, float(np.max(np.abs(got - exp) / (1.0 + np.abs(exp)))))
            saturated += int(np.any(np.abs(exp[:4]) >= p.force_limit - 1e-9)) if p.force_limit > 0 else 0
        print(f"FMI {version} {options or 'defaults'}: max rel. deviation C vs Python = {worst:.2e}, "
              f"saturated samples = {saturated}")
        assert worst < 1e-9
        if p.force_limit > 0:
            assert saturated > 100
    finally:
        sl.close()


def test_outputs_hold_between_steps(fmu):
    """Setting new inputs after a step does not change the outputs until the next step."""
    version, path = fmu
    sl = Slave(path, version)
    try:
        sl.exit_init()
        sl.step(H)
        before = sl.get(OUTPUTS)
        sl.set({"stroke_fl": 0.01, "test_force_heave": 500.0})
        assert sl.get(OUTPUTS) == before
        sl.step(H)
        assert sl.get(OUTPUTS) != before
    finally:
        sl.close()


def test_declares_its_only_step(fmu):
    """The model description says what the FMU refuses: a fixed step (FMI 2 and 3), which one (FMI 3)."""
    version, path = fmu
    md = read_model_description(path)
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False
    assert float(md.defaultExperiment.stepSize) == H
    if version == "3.0":
        assert float(md.coSimulation.fixedInternalStepSize) == H


@pytest.mark.parametrize("bad_step", [2e-3, 5e-4, 1.5e-3])
def test_refused_step_leaves_the_controller_usable(fmu, bad_step):
    """A step other than sample_time is refused with Discard before anything is computed (FMI 3: "the
    FMU is in the same state as before the call"; FMI 2: lastSuccessfulTime stays at the communication
    point): the next right step works and gives exactly what an instance that never saw the wrong step gives."""
    version, path = fmu
    rng = np.random.default_rng(3)
    x = _random_inputs(rng, 20)
    with FmuRunner(path) as r, FmuRunner(path) as ref:
        for m in (r, ref):
            m.initialize()
        for k in range(20):
            for m in (r, ref):
                m.set(**dict(zip(INPUTS, x[k], strict=True)))
            if k in (5, 6, 13):
                with pytest.raises(SimulationError, match=r"returned Discard.*'sample_time' = 0.001"):
                    r.step(bad_step)
                if version == "2.0":
                    assert r.fmu.getRealStatus(2) == pytest.approx(k * H)   # fmi2LastSuccessfulTime
                    assert r.fmu.getBooleanStatus(3) is False              # fmi2Terminated: not a request to end
            r.step(H)
            ref.step(H)
            assert r.get(*OUTPUTS) == ref.get(*OUTPUTS)
        assert r.get1("time") == ref.get1("time") == pytest.approx(20 * H)


def test_fmu_state_roundtrip(fmu):
    """Get/set FMU state (declared in the model description) restores filter and integrator states."""
    version, path = fmu
    rng = np.random.default_rng(2)
    x = _random_inputs(rng, 200)
    with FmuRunner(path) as r:
        r.initialize()
        for k in range(100):
            r.set(**dict(zip(INPUTS, x[k], strict=True)))
            r.step(H)
        blob = r.snapshot()
        first = []
        for k in range(100, 200):
            r.set(**dict(zip(INPUTS, x[k], strict=True)))
            r.step(H)
            first.append(r.get(*OUTPUTS))
        r.restore(blob)
        for k in range(100, 200):
            r.set(**dict(zip(INPUTS, x[k], strict=True)))
            r.step(H)
            assert r.get(*OUTPUTS) == first[k - 100]


def test_rejects_lowpass_above_nyquist(fmu):
    version, path = fmu
    with pytest.raises(SimulationError, match="lowpass|Nyquist|cut"):
        sl = Slave(path, version, dict(lowpass_cutoff=600.0))
        try:
            sl.exit_init()
        finally:
            sl.close()


def test_static_forces_from_fmu(fmu):
    version, path = fmu
    sl = Slave(path, version)
    try:
        sl.exit_init()
        np.testing.assert_allclose(sl.get(OUTPUTS[:4]), design.static_actuator_forces(design.CabinParameters()),
                                   rtol=1e-12)
        sl.step(H)
        np.testing.assert_allclose(sl.get(OUTPUTS[:4]), [3494.8125, 3494.8125, 2881.6875, 2881.6875], atol=1e-9)
    finally:
        sl.close()


def test_feedforward_sign_in_fmu(fmu):
    """Braking (a_x < 0): the nose-down inertial moment -h m a_x is cancelled by a nose-up u^A_pitch."""
    version, path = fmu
    sl = Slave(path, version)
    p = design.CabinParameters()
    try:
        sl.exit_init()
        sl.set({"chassis_accel_x": -5.0, "chassis_accel_y": 2.0})
        for _ in range(300):     # 0.3 s >> 16 ms filter time constant
            sl.step(H)
        uA_roll, uA_pitch = sl.get(["uA_roll", "uA_pitch"])
        assert uA_pitch == pytest.approx(p.h * p.m * (-5.0), rel=1e-6)   # = -(-h m a_x)... nose up
        assert uA_roll == pytest.approx(-p.h * p.m * 2.0, rel=1e-6)
        F = sl.get(OUTPUTS[:4])
        assert F[0] > 3494.8125 and F[2] < 2881.6875       # front pushes up, rear less: nose up
    finally:
        sl.close()


def test_fmpy_simulate_fmu(fmu):
    """fmpy's own master (default experiment step = sample_time) runs the FMU with a braking input."""
    from fmpy import simulate_fmu
    version, path = fmu
    u = np.array([(0.0, -5.0), (1.0, -5.0)], dtype=[("time", float), ("chassis_accel_x", float)])
    res = simulate_fmu(str(path), stop_time=0.5, input=u, output=["force_cmd_fl", "force_cmd_rl", "uA_pitch"])
    p = design.CabinParameters()
    A = design.allocation_matrix(p)
    expected_fl = design.static_actuator_forces(p)[0] + A[0, 2] * p.h * p.m * (-5.0)
    assert len(res) == 501
    np.testing.assert_allclose(res["force_cmd_fl"], expected_fl, rtol=1e-12)
    np.testing.assert_allclose(res["uA_pitch"], -p.h * p.m * 5.0, rtol=1e-12)
