"""Algorithm tests with plain Python components (no FMU): stepping, delays, ordering, decimation, init."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim import PythonComponent, SimulationError, System
from cosim.system import Connection


def clock(name="clock"):
    """Outputs the time at the end of its last step: y(t_n+1) = t_n+1."""
    return PythonComponent(name, outputs={"y": 0.0}, step=lambda t, h, i, s: {"y": t + h})


def sampler(name="sampler", k=1):
    """Outputs, after a step from t_n, the input it saw at t_n: a pure one-sample hold."""
    return PythonComponent(name, inputs={"u": 0.0}, outputs={"z": -1.0}, step=lambda t, h, i, s: {"z": i["u"]})


def run(components, connections, tmp_path, **kw):
    system = System.from_components(components, connections, **kw)
    return system.run(out=tmp_path)


def test_time_is_counted_in_integer_steps_and_ends_exactly_at_stop(tmp_path):
    c = clock()
    res = run([c], [], tmp_path, start=0.0, stop=1.0, step=0.1)
    step_times = [t for m, t in c.calls if m == "do_step"]
    assert step_times == [0.0 + n * 0.1 for n in range(10)]    # t0 + n*h, not accumulated
    df = res.df
    assert df.index[-1] == 1.0 + 0.0 * 0.1 or df.index[-1] == 0.0 + 10 * 0.1
    assert len(df) == 11 and res.complete


def test_gauss_seidel_later_component_sees_value_in_same_step(tmp_path):
    df = run([clock(), sampler()], [("clock.y", "sampler.u")], tmp_path, stop=1.0, step=0.1,
             order=["clock", "sampler"]).df
    # sampler steps after clock: at step n it reads y(t_n+1) → z(t_n+1) = t_n+1
    assert np.allclose(df["sampler.z"].to_numpy()[1:], df.index.to_numpy()[1:])


def test_gauss_seidel_earlier_component_sees_value_one_step_later(tmp_path):
    df = run([clock(), sampler()], [("clock.y", "sampler.u")], tmp_path, stop=1.0, step=0.1,
             order=["sampler", "clock"]).df
    t = df.index.to_numpy()
    assert np.allclose(df["sampler.z"].to_numpy()[1:], t[:-1])


@pytest.mark.parametrize("order", [["clock", "sampler"], ["sampler", "clock"]])
def test_jacobi_sees_every_value_one_step_later_whatever_the_order(tmp_path, order):
    df = run([clock(), sampler()], [("clock.y", "sampler.u")], tmp_path, stop=1.0, step=0.1,
             algorithm="jacobi", order=order).df
    t = df.index.to_numpy()
    assert np.allclose(df["sampler.z"].to_numpy()[1:], t[:-1])


def test_derived_order_is_topological(tmp_path):
    # declared sampler first, but clock feeds it: derived GS order puts clock first
    system = System.from_components([sampler(), clock()], [Connection("clock.y", "sampler.u")], stop=0.5, step=0.1)
    assert system.validate().order == ("clock", "sampler")
    df = system.run(out=tmp_path).df
    assert np.allclose(df["sampler.z"].to_numpy()[1:], df.index.to_numpy()[1:])


def test_feedback_loop_is_broken_at_first_declared_component(tmp_path):
    a = PythonComponent("a", inputs={"u": 0.0}, outputs={"y": 0.0}, step=lambda t, h, i, s: {"y": i["u"] + 1})
    b = PythonComponent("b", inputs={"u": 0.0}, outputs={"y": 0.0}, step=lambda t, h, i, s: {"y": i["u"]})
    system = System.from_components([a, b], [Connection("a.y", "b.u"), Connection("b.y", "a.u")], stop=0.3, step=0.1)
    assert system.validate().order == ("a", "b")
    df = system.run(out=tmp_path).df
    # a sees b one step late, b sees a in the same step: a.y = 1, 2, 3 ; b.y = a.y
    assert df["a.y"].tolist() == [0.0, 1.0, 2.0, 3.0]
    assert df["b.y"].tolist() == [0.0, 1.0, 2.0, 3.0]


def test_multirate_component_steps_every_k_base_steps_and_holds(tmp_path):
    slow = sampler("slow")
    res = run([clock(), slow], [("clock.y", "slow.u")], tmp_path, stop=1.2, step=0.1,
              step_multiples={"slow": 4}, order=["clock", "slow"])
    steps = [(round(t, 12)) for m, t in slow.calls if m == "do_step"]
    assert steps == [0.0, 0.4, 0.8]
    z = res.df["slow.z"].to_numpy()
    # slow steps at t=0 (sees clock at 0.1 in GS), holds for 4 rows
    assert np.allclose(z[1:5], 0.1) and np.allclose(z[5:9], 0.5) and np.allclose(z[9:13], 0.9)


def test_recording_interval_decimates(tmp_path):
    c = clock()
    system = System.from_components([c], [], stop=1.0, step=0.01)
    system.spec = system.spec.with_outputs(interval=0.1)
    df = system.run(out=tmp_path).df
    assert np.allclose(df.index.to_numpy(), np.arange(11) * 0.1)
    assert np.allclose(df["clock.y"].to_numpy(), df.index.to_numpy())


def test_initial_values_propagate_through_a_chain_declared_backwards(tmp_path):
    src = PythonComponent("src", outputs={"y": 0.0}, parameters={"p": 3.0},
                          initial=lambda i, s: {"y": i["p"]}, step=lambda t, h, i, s: {"y": i["p"]})
    dbl = PythonComponent("dbl", inputs={"u": 0.0}, outputs={"y": 0.0},
                          initial=lambda i, s: {"y": 2 * i["u"]}, step=lambda t, h, i, s: {"y": 2 * i["u"]})
    inc = PythonComponent("inc", inputs={"u": 0.0}, outputs={"y": 0.0},
                          initial=lambda i, s: {"y": i["u"] + 1}, step=lambda t, h, i, s: {"y": i["u"] + 1})
    df = run([inc, dbl, src], [("src.y", "dbl.u"), ("dbl.y", "inc.u")], tmp_path, stop=0.2, step=0.1,
             order=["inc", "dbl", "src"]).df
    assert df["inc.y"].iloc[0] == 7.0     # 2*3+1 already at t0, before any step


def test_connection_scale_and_offset(tmp_path):
    df = run([clock(), sampler()], [Connection("clock.y", "sampler.u", scale=-1000.0, offset=2.0)], tmp_path,
             stop=0.3, step=0.1, order=["clock", "sampler"]).df
    assert np.allclose(df["sampler.z"].to_numpy()[1:], -1000.0 * df.index.to_numpy()[1:] + 2.0)


def test_inputs_are_recorded_as_set(tmp_path):
    system = System.from_components([clock(), sampler()], [Connection("clock.y", "sampler.u")], stop=0.3, step=0.1,
                                    outputs=["sampler.u", "sampler.z"])
    df = system.run(out=tmp_path).df
    assert list(df.columns) == ["sampler.u", "sampler.z"]


def test_nan_output_stops_run_keeps_csv_and_marks_incomplete(tmp_path):
    bad = PythonComponent("bad", outputs={"y": 0.0},
                          step=lambda t, h, i, s: {"y": math.nan if t + h > 0.25 else t + h})
    system = System.from_components([bad], [], stop=1.0, step=0.1)
    with pytest.raises(SimulationError) as err:
        system.run(out=tmp_path)
    msg = str(err.value)
    assert "bad.y" in msg and "nan" in msg and "t=0.3" in msg and "step 3" in msg
    meta = json.loads((tmp_path / "result.json").read_text())
    assert meta["complete"] is False and "bad.y" in meta["error"]
    lines = (tmp_path / "result.csv").read_text().splitlines()
    assert lines[0] == "time,bad.y" and len(lines) == 1 + 4  # t=0, 0.1, 0.2 and the failing row 0.3


def test_csv_is_round_trip_exact(tmp_path):
    vals = [0.1, 1 / 3, math.pi * 1e-300, -2.5e17, 123456789.123456789]
    comp = PythonComponent("v", outputs={f"y{i}": 0.0 for i in range(len(vals))},
                           step=lambda t, h, i, s: {f"y{k}": v for k, v in enumerate(vals)})
    df = run([comp], [], tmp_path, stop=0.1, step=0.1).df
    assert df.iloc[-1].tolist() == vals


def test_progress_bar_appears_only_on_long_runs():
    import io
    from cosim.cli import Progress

    class Tty(io.StringIO):
        def isatty(self):
            return True

    quick = Tty()
    bar = Progress(stream=quick, delay=2.0)
    for done in range(0, 1001, 100):
        bar(done, 1000, elapsed=done / 1000)       # a one-second run: never shown
    assert quick.getvalue() == ""
    slow = Tty()
    bar = Progress(stream=slow, delay=2.0)
    bar.last = -1.0
    bar(500, 1000, elapsed=3.0)
    bar.last = -1.0
    bar(1000, 1000, elapsed=6.0)
    out = slow.getvalue()
    assert "50.0%" in out and "100.0%" in out and out.endswith("\n")
    plain = io.StringIO()                            # not a terminal: a few plain lines
    bar = Progress(stream=plain, delay=0.0)
    for done in range(0, 1001, 50):
        bar(done, 1000, elapsed=1.0)
    assert plain.getvalue().count("\n") == 11


# ---------------------------------------------------------------------------------------------
# The same rules on real FMUs, under both stepping loops (tests/fmus/cs_probe.c, FMI 2 and FMI 3):
# Python components only run in the Python loop, these run in both, and must give the same bytes.
# ---------------------------------------------------------------------------------------------

def probe_system(tmp_path, fmu, components, connections=(), *, stop=1.0, step=0.1, outputs=None, **experiment):
    """A system file of cs_probe instances: components = {name: {parameter: value, "step_multiple": k}}."""
    lines = ["[experiment]", f"stop = {stop!r}", f"step = {step!r}"]
    lines += [f"{k} = {json.dumps(v)}" for k, v in experiment.items()]
    for name, params in components.items():
        params = dict(params)
        k = params.pop("step_multiple", 1)
        lines += [f"[components.{name}]", f'fmu = "{fmu}"', f"step_multiple = {k}"]
        if params:
            lines.append("parameters = { " + ", ".join(f"{p} = {v!r}" for p, v in params.items()) + " }")
    for conn in connections:
        src, dst, *affine = conn
        lines += ["[[connections]]", f'from = "{src}"', f'to = "{dst}"']
        if affine:
            lines += [f"scale = {affine[0]!r}", f"offset = {affine[1]!r}"]
    if outputs is not None:
        lines += ["[outputs]", f"variables = {json.dumps(outputs[0])}"]
        if len(outputs) > 1:
            lines.append(f"interval = {outputs[1]!r}")
    path = tmp_path / "probe.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def run_probe(loop, tmp_path, *args, **kw):
    from cosim import load_system
    res = load_system(probe_system(tmp_path, *args, **kw)).run(out=tmp_path / "out")
    assert res.meta["stepping"] == loop
    return res


@pytest.fixture(params=[2, 3], ids=["fmi2", "fmi3"])
def probe(request, probe_fmus):
    return probe_fmus[request.param]


def test_fmus_time_is_counted_in_integer_steps(loop, probe, tmp_path):
    df = run_probe(loop, tmp_path, probe, {"a": {}}, stop=1.0, step=0.1).df
    # the FMU ends its step at t + h: the master passed t_n = t0 + n*h (not accumulated)
    assert df["a.clock"].tolist() == [0.0] + [(n - 1) * 0.1 + 0.1 for n in range(1, 11)]
    assert df["a.count"].tolist() == list(range(11)) and df.index.tolist() == [n * 0.1 for n in range(11)]


@pytest.mark.parametrize("order, algorithm, same_step", [(["a", "b"], "gauss-seidel", True),
                                                         (["b", "a"], "gauss-seidel", False),
                                                         (["a", "b"], "jacobi", False), (["b", "a"], "jacobi", False)])
def test_fmus_see_each_other_as_the_scheme_says(loop, probe, tmp_path, order, algorithm, same_step):
    df = run_probe(loop, tmp_path, probe, {"a": {}, "b": {}}, [("a.clock", "b.u")], order=order,
                   algorithm=algorithm).df
    t = df.index.to_numpy()
    clock = np.array([0.0] + [(n - 1) * 0.1 + 0.1 for n in range(1, len(t))])   # a.clock, t_n-1 + h
    assert np.array_equal(df["b.y"].to_numpy()[1:], clock[1:] if same_step else clock[:-1])


def test_fmus_multirate_component_steps_every_k_and_holds(loop, probe, tmp_path):
    df = run_probe(loop, tmp_path, probe, {"a": {}, "b": {"step_multiple": 4}}, [("a.clock", "b.u")],
                   stop=1.2, order=["a", "b"]).df
    assert df["b.count"].tolist() == [0] + [1] * 4 + [2] * 4 + [3] * 4
    z = df["b.y"].to_numpy()
    assert np.allclose(z[1:5], 0.1) and np.allclose(z[5:9], 0.5) and np.allclose(z[9:13], 0.9)


def test_fmus_recording_interval_decimates(loop, probe, tmp_path):
    df = run_probe(loop, tmp_path, probe, {"a": {}}, stop=1.0, step=0.01, outputs=(["a.clock"], 0.1)).df
    assert np.allclose(df.index.to_numpy(), np.arange(11) * 0.1)
    assert np.allclose(df["a.clock"], df.index.to_numpy(), rtol=0, atol=1e-12)


def test_fmus_initial_values_propagate_through_a_chain_declared_backwards(loop, probe, tmp_path):
    res = run_probe(loop, tmp_path, probe, {"inc": {"bias": 1.0}, "dbl": {"gain": 2.0}, "src": {"gain": 0.0, "bias": 3.0}},
                    [("src.y", "dbl.u"), ("dbl.y", "inc.u")], stop=0.2, order=["inc", "dbl", "src"])
    assert res.df["inc.y"].iloc[0] == 7.0 and res.meta["init_passes"] >= 3    # 2*3+1 before any step


def test_fmus_connection_scale_offset_and_recorded_inputs(loop, probe, tmp_path):
    df = run_probe(loop, tmp_path, probe, {"a": {}, "b": {}}, [("a.clock", "b.u", -1000.0, 2.0)], stop=0.3,
                   order=["a", "b"], outputs=(["b.u", "b.y"],)).df
    clock = np.array([0.0] + [(n - 1) * 0.1 + 0.1 for n in range(1, len(df))])   # a.clock, t_n-1 + h
    assert list(df.columns) == ["b.u", "b.y"]
    assert np.array_equal(df["b.y"].to_numpy()[1:], -1000.0 * clock[1:] + 2.0)
    assert np.array_equal(df["b.u"].to_numpy(), -1000.0 * clock + 2.0)    # an input shows its source's value now


def test_fmus_nan_output_stops_the_run_with_the_failing_row(loop, probe, tmp_path):
    with pytest.raises(SimulationError) as err:
        run_probe(loop, tmp_path, probe, {"a": {"nan_at": 0.3}}, outputs=(["a.y", "a.clock"],))
    assert "output a.y became nan at t=0.3 s (step 3)" in str(err.value)
    meta = json.loads((tmp_path / "out" / "result.json").read_text())
    assert meta["complete"] is False and meta["stepping"] == loop and meta["steps_done"] == 3
    lines = (tmp_path / "out" / "result.csv").read_text().splitlines()
    assert len(lines) == 1 + 4 and lines[-1].startswith("0.30000000000000004,nan")


def test_fmus_error_status_names_component_function_time_and_step(loop, probe, tmp_path):
    with pytest.raises(SimulationError) as err:
        run_probe(loop, tmp_path, probe, {"a": {"error_at": 0.5}})
    msg = str(err.value)
    fn = "fmi2DoStep" if probe.name.startswith("cs_probe2") else "fmi3DoStep"
    assert f"component 'a': {fn}(t=0.4, h=0.1) returned Error at t=0.4 s: error_at reached" in msg
    assert "(step 5 of 10)" in msg and "results so far kept in" in msg
    assert json.loads((tmp_path / "out" / "result.json").read_text())["steps_done"] == 4


def test_fmus_both_loops_write_the_same_bytes(probe, tmp_path, monkeypatch):
    from cosim import load_system
    path = probe_system(tmp_path, probe, {"a": {"rate": 0.4}, "b": {"gain": -0.7, "bias": 0.1, "step_multiple": 3},
                                          "c": {"gain": 1e-3}},
                        [("a.clock", "b.u", 3.0, -1.0), ("b.y", "c.u"), ("c.y", "a.u")], stop=2.4, step=0.01,
                        order=["b", "a", "c"])
    out = {}
    for flag in ("1", "0"):
        monkeypatch.setenv("COSIM_KERNEL", flag)
        for alg in ("gauss-seidel", "jacobi"):
            res = load_system(path).run(algorithm=alg, out=tmp_path / f"{flag}{alg}")
            out[flag, alg] = res.csv_path.read_bytes()
    assert out["1", "jacobi"] == out["0", "jacobi"] and out["1", "gauss-seidel"] == out["0", "gauss-seidel"]
    assert out["1", "jacobi"] != out["1", "gauss-seidel"]
