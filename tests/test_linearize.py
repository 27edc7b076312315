"""``cosim linearize`` on FMUs whose A, B, C, D are known, and on our plant against its linear model.

The linear test FMUs (tests/fmus/linear_ss_cs, linear_ss_me) are built by our toolchain with every
matrix entry a parameter, so each test picks the matrices it expects. Our plant is co-simulation
only (``cosim info builtin:cabin_plant``: "interfaces co-simulation"), so it is linearised by
FMU-state perturbation of the one-step map; the pulse-response identification is checked too.
"""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np
import pytest

from cosim.fmubuild import ensure_fmu
from cosim.linearize import IdentificationOptions, Linearization, linearize

FMUS = Path(__file__).resolve().parent / "fmus"
A = np.array([[0.0, 1.0, 0.0], [-100.0, -3.0, 0.5], [0.0, 2.0, -8.0]])
B = np.array([[0.0, 0.0], [1.0, -0.5], [0.0, 2.0]])
C = np.array([[1.0, 0.0, 0.0], [0.0, 0.5, 1.0]])
D = np.array([[0.0, 0.0], [0.0, 0.3]])


def _params() -> dict[str, float]:
    return {f"{m}{i + 1}{j + 1}": float(M[i, j]) for m, M in zip("abcd", (A, B, C, D), strict=True)
            for i in range(M.shape[0]) for j in range(M.shape[1])}


def _fresp(sys_):
    f = np.logspace(-1, 1.5, 25)
    return np.asarray(control.frequency_response(sys_, 2 * np.pi * f).complex).reshape(2, 2, -1)


@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_known_matrices_exactly(kind, fmi):
    fmu = ensure_fmu(FMUS / f"linear_ss_{kind}", fmi)
    lin = linearize(fmu, parameters=_params(), input_values={"u1": 0.7, "u2": -0.2}, settle=0.3,
                    outputs=["y1", "y2"])
    assert lin.method == ("states" if kind == "cs" else "derivatives")
    assert lin.operating_point["time"] == pytest.approx(0.3)
    # the FMU's own states: the matrices themselves, not only a similar system
    np.testing.assert_allclose(lin.A, A, atol=1e-7 * np.abs(A).max())
    np.testing.assert_allclose(lin.B, B, atol=1e-7)
    np.testing.assert_allclose(lin.C, C, atol=1e-7)
    np.testing.assert_allclose(lin.D, D, atol=1e-7)
    assert lin.accuracy["pole_change_at_10x_perturbation"] < 1e-6


@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
def test_identification_of_a_co_simulation_fmu(fmi):
    """Pulse responses + ERA: a realisation of the right order with the same poles and frequency response."""
    fmu = ensure_fmu(FMUS / "linear_ss_cs", fmi)
    lin = linearize(fmu, parameters=_params(), method="identification", outputs=["y1", "y2"],
                    identification=IdentificationOptions(id_step=2e-3, window=1.0))
    assert lin.method == "identification"
    assert lin.accuracy["order"] == 3
    assert lin.accuracy["pulse_response_fit_error"] < 1e-5
    np.testing.assert_allclose(np.sort_complex(lin.poles()), np.sort_complex(np.linalg.eigvals(A)), rtol=1e-5)
    H_true, H = _fresp(control.ss(A, B, C, D)), _fresp(lin.ss())
    assert np.max(np.abs(H - H_true)) < 1e-5 * np.max(np.abs(H_true))


def test_plant_eigenfrequencies_match_its_linear_model():
    """Our plant (co-simulation only): every mode of fmus/cabin_plant/linear_model.py within 1 % (measured ~1e-9)."""
    from fmus.cabin_plant import linear_model
    from fmus.registry import cabin_plant

    p = dict(linear_model.default_parameters(), configuration=3)
    F = linear_model.static_corner_loads(p)
    lin = linearize(cabin_plant("2.0"), parameters={"configuration": 3},
                    input_values={f"force_cmd_{c}": F[i] for i, c in enumerate(("fl", "fr", "rl", "rr"))},
                    inputs=["force_cmd_*"], outputs=["stroke_*"])
    ref = np.linalg.eigvals(linear_model.state_matrix(p))
    assert lin.method == "states" and lin.A.shape == (ref.size, ref.size)
    got = lin.poles()
    osc = [np.sort(np.abs(s[s.imag > 1e-6])) / (2 * np.pi) for s in (ref, got)]
    assert len(osc[0]) == len(osc[1]) == 13
    np.testing.assert_allclose(osc[1], osc[0], rtol=0.01)
    worst = float(np.max(np.abs(osc[1] / osc[0] - 1)))
    print(f"\nplant vs linear_model: worst eigenfrequency deviation {worst:.2e} (13 modes)")
    assert worst < 1e-6
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(ref.astype(complex)), rtol=1e-5, atol=1e-4)


def test_mapping_gives_interface_units(tmp_path):
    """With a mapping, inputs and outputs are the interface's names and units (B, C, D scaled)."""
    from cosim.mapping import parse_mapping

    fmu = ensure_fmu(FMUS / "linear_ss_me", "2.0")
    m = parse_mapping({"variables": {"force": {"name": "u1", "scale": 1000.0},
                                     "pos": {"name": "y1", "scale": 0.001}}})
    lin = linearize(fmu, parameters=_params(), mapping=m, inputs=["force"], outputs=["pos"],
                    input_values={"force": 500.0})
    assert lin.inputs == ["force"] and lin.outputs == ["pos"]
    np.testing.assert_allclose(lin.B[:, 0], B[:, 0] / 1000.0, atol=1e-9)
    np.testing.assert_allclose(lin.C[0], C[0] * 0.001, atol=1e-12)
    assert lin.operating_point["inputs"]["force"] == pytest.approx(500.0)


def test_cli_writes_the_model_and_prints_poles(cli, tmp_path):
    fmu = ensure_fmu(FMUS / "linear_ss_cs", "2.0")
    args = [a for k, v in _params().items() for a in ("--set", f"{k}={v}")]
    out = cli("linearize", str(fmu), *args, "--outputs", "y1,y2", "-o", str(tmp_path / "m.npz"),
              "--bode", str(tmp_path / "bode.png"))
    assert out.returncode == 0, out.stderr
    assert "method       states" in out.stdout
    pair = [s for s in np.linalg.eigvals(A) if s.imag > 0][0]
    assert f"{abs(pair) / (2 * np.pi):10.4f}  {-pair.real / abs(pair):7.4f}" in out.stdout   # f_n and zeta
    lin = Linearization.load(tmp_path / "m.npz")
    np.testing.assert_allclose(lin.A, A, atol=1e-6)
    assert (tmp_path / "bode.png").stat().st_size > 10_000
    js = cli("linearize", str(fmu), "--outputs", "y1", "-o", str(tmp_path / "m.json"))
    assert js.returncode == 0 and Linearization.load(tmp_path / "m.json").C.shape == (1, 3)


def test_cli_bad_input_is_one_line(cli, tmp_path):
    fmu = ensure_fmu(FMUS / "linear_ss_me", "2.0")
    for args, needle in ((["--outputs", "nope*"], "matches no real output"),
                         (["--input", "a11=3"], "not an input"),
                         (["--method", "states"], "needs a co-simulation FMU built by cosim.fmubuild")):
        r = cli("linearize", str(fmu), *args)
        assert r.returncode == 2, r.stderr
        assert r.stderr.startswith("error: ") and needle in r.stderr and "Traceback" not in r.stderr
