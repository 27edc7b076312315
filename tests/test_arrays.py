"""FMI 3 arrays: sizes from the model description and structural parameters, every get/set sized to the
values it moves, ``name[i]`` / ``name[i,j]`` columns, whole-array and per-element connections, array
start values, and memory safety against a binary whose arrays are larger than its description says.

The FMU is tests/fmus/arrays3.c (see its header): u[3] -> y[3], m[2,3], k[2] -> ki[2], z[n] sized by
the structural parameter n, flags[2]; ``overrun`` makes the binary write past nValues.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

import cosim
from conftest import assert_same_as_fmpy
from cosim import SimulationError
from cosim.errors import ValidationError


def system(tmp_path, fmu, *, a_params="", a_start="", connections="", stop=0.3, extra=""):
    path = tmp_path / "system.toml"
    path.write_text(f"[experiment]\nstop = {stop}\nstep = 0.1\n[components.a]\nfmu = '{fmu}'\n"
                    f"parameters = {{ {a_params} }}\nstart = {{ {a_start} }}\n[components.b]\nfmu = '{fmu}'\n"
                    f"{connections}{extra}")
    return path


WHOLE = "[[connections]]\nfrom = 'a.y'\nto = 'b.u'\n"


def expected_a(t: float, u, n: int, offset2, k, steps: int) -> dict[str, float]:
    """arrays3.c's outputs (its header), with the same floating-point operations."""
    out: dict[str, float] = {}
    for i in range(3):
        out[f"y[{i + 1}]"] = (i + 1) * u[i] + t
    for i in range(2):
        for j in range(3):
            out[f"m[{i + 1},{j + 1}]"] = offset2[i][j] + 10.0 * (i + 1) + (j + 1) + t
    for j in range(2):
        out[f"ki[{j + 1}]"] = k[j] + steps
    s = 0.0
    for i in range(3):
        s += u[i]
    for i in range(n):
        out[f"z[{i + 1}]"] = float(i) + float(n) * t
        s += out[f"z[{i + 1}]"]
    out["s"] = s
    return out


def test_arrays_of_every_shape_are_recorded_element_by_element(tmp_path, typed_fmus):
    offset2 = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
    path = system(tmp_path, typed_fmus["arrays3"], a_params="n = 3, offset2 = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]",
                  a_start="u = [1.0, 2.0, 4.0], k = [10, 20]", connections=WHOLE)
    res = cosim.load_system(path).run(out=tmp_path / "out")
    df = res.df
    a_cols = [c[2:] for c in df.columns if c.startswith("a.")]
    assert a_cols == ["y[1]", "y[2]", "y[3]", "m[1,1]", "m[1,2]", "m[1,3]", "m[2,1]", "m[2,2]", "m[2,3]",
                      "ki[1]", "ki[2]", "z[1]", "z[2]", "z[3]", "s", "flags[1]", "flags[2]",
                      "echo[1]", "echo[2]"]   # n = 3: z[1..3]
    assert [c for c in df.columns if c.startswith("b.z")] == ["b.z[1]", "b.z[2]", "b.z[3]", "b.z[4]"]   # default 4
    for row, t in enumerate(df.index):
        want = expected_a(t, [1.0, 2.0, 4.0], 3, offset2, [10, 20], row)
        for name, value in want.items():
            assert df[f"a.{name}"].iloc[row] == value, (name, t)
        # b.u = a.y (whole-array connection, Gauss-Seidel: the same step)
        b = expected_a(t, [want["y[1]"], want["y[2]"], want["y[3]"]], 4, [[0.0] * 3] * 2, [0, 0], row)
        assert [df[f"b.y[{i}]"].iloc[row] for i in (1, 2, 3)] == [b["y[1]"], b["y[2]"], b["y[3]"]]
    assert df["a.flags[1]"].tolist() == [0, 1, 0, 1] and df["a.ki[2]"].dtype.kind == "i"
    header = (tmp_path / "out" / "result.csv").read_text().splitlines()[0]
    assert ',"a.m[1,2]",' in header   # a comma in a name is quoted
    assert cosim.Result(tmp_path / "out" / "result.csv").df.equals(df)


@pytest.mark.parametrize("stepping", ["compiled", "python"])
def test_real_arrays_run_in_both_loops_bit_identically(tmp_path, typed_fmus, monkeypatch, stepping):
    monkeypatch.setenv("COSIM_KERNEL", "1" if stepping == "compiled" else "0")
    path = system(tmp_path, typed_fmus["arrays3r"], a_params="n = 5", a_start="u = [0.5, -1.0, 2.0]",
                  connections=WHOLE, stop=1.0)
    res = cosim.load_system(path).run(out=tmp_path / stepping)
    assert res.meta["stepping"] == stepping
    other = "python" if stepping == "compiled" else "compiled"
    monkeypatch.setenv("COSIM_KERNEL", "1" if other == "compiled" else "0")
    ref = cosim.load_system(path).run(out=tmp_path / other)
    assert ref.meta["stepping"] == other
    assert (tmp_path / stepping / "result.csv").read_bytes() == (tmp_path / other / "result.csv").read_bytes()
    assert [c for c in res.df.columns if c.startswith("a.z")] == [f"a.z[{i}]" for i in range(1, 6)]


def test_per_element_connections_and_partly_driven_arrays(tmp_path, typed_fmus):
    conns = ("[[connections]]\nfrom = 'a.ki[2]'\nto = 'b.k[1]'\n"
             "[[connections]]\nfrom = 'a.y[3]'\nto = 'b.u[2]'\n")
    path = system(tmp_path, typed_fmus["arrays3"], a_start="k = [10, 20]", connections=conns,
                  extra="[components.b.start]\nu = [7.0, 8.0, 9.0]\nk = [0, 5]\n"
                        "[outputs]\nvariables = ['a.ki[2]', 'a.y[3]', 'b.k', 'b.u', 'b.ki[2]']\n")
    df = cosim.load_system(path).run().df
    assert df["b.k[1]"].tolist() == df["a.ki[2]"].tolist() == [20, 21, 22, 23]
    assert df["b.k[2]"].tolist() == [5] * 4            # undriven element: its start value
    assert df["b.u[1]"].tolist() == [7.0] * 4 and df["b.u[3]"].tolist() == [9.0] * 4
    assert df["b.u[2]"].tolist() == df["a.y[3]"].tolist()
    assert df["b.ki[2]"].tolist() == [5 + k for k in range(4)]


@pytest.mark.parametrize("connections, start, message", [
    ("[[connections]]\nfrom = 'a.y'\nto = 'b.k'\n", "", "type mismatch, Float64 to Int32"),
    ("[[connections]]\nfrom = 'a.y'\nto = 'b.z'\n", "", "'b.z' is an output"),
    ("[[connections]]\nfrom = 'a.m'\nto = 'b.u'\n", "",
     "a.m is an array of shape [2, 3] and b.u is an array of shape [3]: connect whole arrays of the same shape, "
     "or element by element"),
    ("[[connections]]\nfrom = 'a.s'\nto = 'b.u'\n", "", "a.s is a scalar and b.u is an array of shape [3]"),
    ("[[connections]]\nfrom = 'a.y[4]'\nto = 'b.u[1]'\n", "",
     "'a.y[4]' (line 11): y has shape [3]; its elements are y[1] .. y[3] (1-based, one index per dimension)"),
    ("[[connections]]\nfrom = 'a.m[1]'\nto = 'b.u[1]'\n", "", "m has shape [2, 3]; its elements are m[1,1] .. m[2,3]"),
    (WHOLE + "[[connections]]\nfrom = 'a.s'\nto = 'b.u[2]'\n", "", "input 'b.u[2]' (line 15) is driven twice: by "
                                                                     "connection 'a.y' and by connection 'a.s'"),
    ("", "u = [1.0, 2.0]", "components.a.start.u = [1.0, 2.0]: u has shape 3 (3 values), the value given has 2"),
    ("", "u = 1.0", "u is an array of shape [3]: give an array of values"),
    ("", "k = [1.5, 2]", "components.a.start.k = [1.5, 2]: 1.5 needs an integer"),
])
def test_array_mistakes_are_validation_errors(tmp_path, typed_fmus, connections, start, message):
    path = system(tmp_path, typed_fmus["arrays3"], a_start=start, connections=connections)
    with pytest.raises(ValidationError) as err:
        cosim.load_system(path).validate()
    assert message in str(err.value), str(err.value)


def test_string_arrays_whole_per_element_and_isolated(tmp_path, typed_fmus):
    """String[2] arrays: start values from the model description (one <Start> per element) or the system
    file, connected whole and per element, in-process and isolated (texts cross as values)."""
    conns = ("[[connections]]\nfrom = 'a.echo'\nto = 'b.words'\n"
             "[[connections]]\nfrom = 'b.echo[2]'\nto = 'c.words[1]'\n")
    path = system(tmp_path, typed_fmus["arrays3"], a_start='words = ["x,y", "he said \\"hi\\""]', connections=conns,
                  extra=f"[components.c]\nfmu = '{typed_fmus['arrays3']}'\n"
                        "[outputs]\nvariables = ['*.echo', 'c.words']\n")
    df = cosim.load_system(path).run().df
    for k in range(4):
        assert df["a.echo[1]"].iloc[k] == f"x,y#{k}" and df["a.echo[2]"].iloc[k] == f'he said "hi"#{k}'
        assert df["b.echo[2]"].iloc[k] == f'he said "hi"#{k}#{k}'
        assert df["c.words[1]"].iloc[k] == df["b.echo[2]"].iloc[k]
        assert df["c.words[2]"].iloc[k] == "b" and df["c.echo[2]"].iloc[k] == f"b#{k}"   # the description's start
    assert cosim.load_system(path).run(out=tmp_path / "csv").df.equals(df)
    text = path.read_text()
    for name in ("a", "b", "c"):
        text = text.replace(f"[components.{name}]\n", f"[components.{name}]\nisolate = true\n")
    path.write_text(text)
    assert cosim.load_system(path).run().df.equals(df)


def test_2d_start_values_nested_or_flat(tmp_path, typed_fmus):
    for value in ("[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]", "[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]"):
        path = system(tmp_path, typed_fmus["arrays3"], a_params=f"offset2 = {value}",
                      extra="[outputs]\nvariables = ['a.m', 'a.offset2[2,1]']\n")
        df = cosim.load_system(path).run(stop_time=0.1).df
        assert df["a.m[2,1]"].iloc[0] == 4.0 + 21.0 and df["a.m[1,3]"].iloc[0] == 3.0 + 13.0
        assert df["a.offset2[2,1]"].tolist() == [4.0, 4.0]   # a parameter's element, read once


def test_get_values_returns_whole_arrays(tmp_path, typed_fmus):
    from cosim.fmu import load_fmu_info
    from cosim.fmubuild.runner import FmuRunner   # the adapters, by hand
    with FmuRunner(typed_fmus["arrays3"]) as r:
        r.initialize()
        y, m, n = r.get("y", "m", "n")
    assert y == (1.0, 4.0, 9.0) and len(m) == 6 and n == 4
    assert load_fmu_info(typed_fmus["arrays3"]).variables["m"].shape == (2, 3)


def test_structural_parameters_the_binary_does_not_take_are_refused_before_t0(tmp_path, typed_fmus, cli):
    for n, words in ((9, "cosim sized z for n = 9, but the binary reports n = 8: the sizes its model description "
                         "declares do not fit this binary"),
                     (100, "fmi3SetUInt64 (n) returned Error during instantiated: n = 100: this binary holds at "
                           "most 8 elements")):
        path = system(tmp_path, typed_fmus["arrays3"], a_params=f"n = {n}")
        r = cli("run", str(path), "--out", str(tmp_path / "out"), "--quiet")
        assert r.returncode == 2 and words in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert json.loads((tmp_path / "out" / "result.json").read_text()).get("rows", 0) == 0   # nothing stepped


@pytest.mark.parametrize("declared, words", [(4, "nValues = 15, the variables hold 14"),
                                             (2, "nValues = 13 is too small for the variables asked for")])
def test_a_description_whose_sizes_the_binary_does_not_have_stops_before_t0(tmp_path, cli, declared, words):
    """y declared with 4 (or 2) elements, the binary has 3: every call is sized from the description,
    the careful binary refuses it, and the run stops in initialization with one line and no row."""
    from conftest import load_test_module
    fmu = load_test_module("typed_fmu").build_arrays(tmp_path, declared_y=declared)
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 0.2\nstep = 0.1\n[components.a]\nfmu = '{fmu}'\n")
    r = cli("run", str(path), "--out", str(tmp_path / "out"), "--quiet")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "fmi3GetFloat64 (y, m, z, s) returned Error during initialization" in r.stderr and words in r.stderr
    assert json.loads((tmp_path / "out" / "result.json").read_text())["rows"] == 0


@pytest.mark.parametrize("stepping", ["compiled", "python"])
def test_a_binary_that_writes_past_its_arrays_cannot_corrupt_memory(tmp_path, typed_fmus, monkeypatch, stepping):
    """The FMU writes 2 values past nValues (from its 2nd step on): one-line error, the bus untouched."""
    monkeypatch.setenv("COSIM_KERNEL", "1" if stepping == "compiled" else "0")
    path = system(tmp_path, typed_fmus["arrays3r"], a_params="overrun = 2, overrun_after = 2", connections=WHOLE,
                  stop=1.0)
    with pytest.raises(SimulationError) as err:
        cosim.load_system(path).run(out=tmp_path / "out")
    text = str(err.value)
    assert "component 'a': fmi3GetFloat64 (y, m, z, s) wrote past the 14 values its model description declares" in text
    assert "nothing else was overwritten" in text and "(step 2 of 10)" in text
    df = cosim.Result(tmp_path / "out" / "result.csv").df
    assert df.index.tolist() == [0.0, 0.1]   # the step whose values overran is not recorded
    assert (df["b.z[1]"] == 4.0 * df.index).all()   # b's outputs, next to a's on the bus, are intact
    meta = json.loads((tmp_path / "out" / "result.json").read_text())
    assert meta["stepping"] == stepping and meta["complete"] is False


def test_an_overrun_in_initialization_and_one_beyond_the_slack(tmp_path, typed_fmus, cli):
    path = system(tmp_path, typed_fmus["arrays3"], a_params="overrun = 1")
    r = cli("run", str(path), "--out", str(tmp_path / "out"), "--quiet")
    assert r.returncode == 2 and "wrote past the 14 values" in r.stderr
    # far beyond the slack the guard page stops the process; isolated, that is a one-line error too
    path = system(tmp_path, typed_fmus["arrays3"], a_params="overrun = 100000",
                  extra="").with_name("system.toml")
    path.write_text(path.read_text().replace("[components.a]\n", "[components.a]\nisolate = true\n"))
    r = cli("run", str(path), "--out", str(tmp_path / "iso"), "--quiet")
    assert r.returncode == 2 and "crashed with SIGSEGV" in r.stderr, r.stderr


def test_isolated_components_exchange_arrays(tmp_path, typed_fmus):
    path = system(tmp_path, typed_fmus["arrays3"], a_params="n = 3", a_start="u = [1.0, 2.0, 4.0]",
                  connections=WHOLE)
    plain = cosim.load_system(path).run().df
    path.write_text(path.read_text().replace("[components.b]\n", "[components.b]\nisolate = true\n")
                    .replace("[components.a]\n", "[components.a]\nisolate = true\n"))
    isolated = cosim.load_system(path).run().df
    assert isolated.equals(plain)


def test_cosim_info_shows_shapes(typed_fmus, cli):
    r = cli("info", str(typed_fmus["arrays3"]))
    assert r.returncode == 0
    line = next(x for x in r.stdout.splitlines() if x.startswith("z "))
    assert "Float64[n]" in line
    assert "Float64[2,3]" in next(x for x in r.stdout.splitlines() if x.startswith("m "))


def test_fmpy_second_opinion_on_arrays(tmp_path, typed_fmus):
    """fmpy.simulate_fmu on the same FMU with the same array start values: every element bit-identical
    (y, m, z, s, ki, flags; fmpy sizes z from the model description, so n keeps its default)."""
    import fmpy
    fmu = typed_fmus["arrays3"]
    path = tmp_path / "one.toml"
    path.write_text(f"[experiment]\nstop = 0.5\nstep = 0.1\n[components.a]\nfmu = '{fmu}'\n"
                    "start = { u = [1.0, 2.0, 4.0], k = [10, 20] }\n"
                    "parameters = { offset2 = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]] }\n")
    df = cosim.load_system(path).run().df
    ref = fmpy.simulate_fmu(str(fmu), stop_time=0.5, step_size=0.1, output_interval=0.1, validate=False,
                            start_values={"u": [1.0, 2.0, 4.0], "k": [10, 20], "offset2": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]})
    assert_same_as_fmpy(df, "a", ref)
    assert "a.z[4]" in df.columns and df["a.ki[2]"].tolist() == [20, 21, 22, 23, 24, 25]


def test_a_mapping_alias_of_an_array_is_an_array(tmp_path, typed_fmus):
    """An alias keeps the shape (it used to become a scalar: read with nValues = 1); scale per element."""
    fmu = typed_fmus["arrays3r"]
    (tmp_path / "map.toml").write_text('[variables]\nyy = { name = "y", scale = 2.0 }\n')
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 0.2\nstep = 0.1\n[components.a]\nfmu = '{fmu}'\nmapping = 'map.toml'\n"
                    f"[components.b]\nfmu = '{fmu}'\n[[connections]]\nfrom = 'a.yy'\nto = 'b.u'\n")
    df = cosim.load_system(path).run().df
    for i in (1, 2, 3):
        assert (df[f"b.y[{i}]"] == i * 2.0 * df[f"a.y[{i}]"] + df.index).all(), i
    path.write_text(path.read_text().replace("to = 'b.u'", "to = 'c.u_Float64'")
                    + f"[components.c]\nfmu = '{typed_fmus['typed3']}'\n")
    with pytest.raises(ValidationError, match="a.yy is an array of shape \\[3\\]"):
        cosim.load_system(path).validate()


def test_linearize_leaves_arrays_and_float32_out(typed_fmus, cli):
    """cosim linearize moves one float64 per value reference: arrays and Float32 are not offered (they
    used to be read with nValues = 1 as Float64 scalars)."""
    r = cli("linearize", str(typed_fmus["arrays3r"]))
    assert r.returncode == 2 and "no scalar Float64/Real inputs to linearise" in r.stderr, r.stderr
    r = cli("linearize", str(typed_fmus["typed3"]), "--inputs", "u_Float32")
    assert r.returncode == 2 and "matches no real input" in r.stderr and "known: u_Float64" in r.stderr, r.stderr


VALGRIND_SCRIPT = """
import sys
import cosim
try:
    cosim.load_system(sys.argv[1]).run()
except cosim.SimulationError as exc:
    print("stopped:", exc)
"""


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
@pytest.mark.parametrize("stepping", ["compiled", "python"])
def test_no_invalid_access_under_valgrind(tmp_path, typed_fmus, stepping):
    """Under valgrind (memcheck) the overrunning binary makes no invalid read or write: every value it
    writes past its arrays lands in cosim's guarded slack, in both stepping loops."""
    path = system(tmp_path, typed_fmus["arrays3r"], a_params="overrun = 3, overrun_after = 1", connections=WHOLE,
                  stop=0.5)
    script = tmp_path / "run.py"
    script.write_text(VALGRIND_SCRIPT)
    env = {"PYTHONMALLOC": "malloc", "COSIM_KERNEL": "1" if stepping == "compiled" else "0", "PATH": "/usr/bin:/bin",
           "HOME": str(tmp_path)}
    import os
    env.update({k: v for k, v in os.environ.items() if k.startswith(("COSIM_", "XDG_"))} |
               {"COSIM_KERNEL": env["COSIM_KERNEL"]})
    log = tmp_path / "valgrind.log"
    r = subprocess.run(["valgrind", "--tool=memcheck", f"--log-file={log}", sys.executable, str(script), str(path)],
                       capture_output=True, text=True, timeout=1200, env=env)
    assert "stopped: component 'a': fmi3GetFloat64 (y, m, z, s) wrote past" in r.stdout, r.stdout + r.stderr
    text = log.read_text()
    assert "Invalid write" not in text, text[-4000:]
    bad_reads = [block for block in text.split("\n==") if "Invalid read" in block and
                 ("arrays3" in block or "kernel" in block)]
    assert not bad_reads, bad_reads[0]
