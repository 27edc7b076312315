"""Terminate requests end a run cleanly: the step is completed by everyone, the last row recorded, complete."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from cosim import PythonComponent, SimulationError, System
from cosim.errors import TerminationRequested
from cosim.system import Connection
from test_master_algorithm import probe_system



class Stopper(PythonComponent):
    """y = t + h after each step; asks to end the simulation after the step that reaches ``at`` (as an
    adapter does: the step is complete and its outputs valid when the request is raised)."""

    def __init__(self, name="stop", at=0.5):
        super().__init__(name, outputs={"y": 0.0}, step=lambda t, h, i, s: {"y": t + h})
        self.at = at

    def do_step(self, t, h):
        super().do_step(t, h)
        if t + h >= self.at - 1e-9:
            raise TerminationRequested(self.name, t + h, "enough")


def counter(name="count"):
    def step(t, h, i, s):
        s["n"] = s.get("n", 0) + 1
        return {"n": float(s["n"]), "seen": i["u"]}
    return PythonComponent(name, inputs={"u": 0.0}, outputs={"n": 0.0, "seen": 0.0}, step=step)


@pytest.mark.parametrize("algorithm, order", [("gauss-seidel", ["stop", "count"]), ("gauss-seidel", ["count", "stop"]),
                                              ("jacobi", ["stop", "count"])])
def test_every_component_completes_the_step_and_the_last_row_is_recorded(tmp_path, algorithm, order):
    stop, count = Stopper(), counter()
    system = System.from_components([stop, count], [Connection("stop.y", "count.u")], stop=1.0, step=0.1,
                                    algorithm=algorithm, order=order)
    res = system.run(out=tmp_path)
    assert res.complete and res.meta["terminated"] == {"component": "stop", "time": 0.5, "reason": "enough"}
    assert res.meta["steps_done"] == 5 and res.meta["last_time"] == 0.5
    df = res.df
    assert df.index[-1] == 0.5 and len(df) == 6
    assert [t for m, t in count.calls if m == "do_step"][-1] == pytest.approx(0.4)   # count stepped to 0.5 too
    assert df["count.n"].iloc[-1] == 5.0
    # count sees stop's output of the request step only when it comes after stop in a Gauss-Seidel order
    same_step = (algorithm, order[0]) == ("gauss-seidel", "stop")
    assert df["count.seen"].iloc[-1] == (4 * 0.1 + 0.1 if same_step else 3 * 0.1 + 0.1)
    assert df["stop.y"].iloc[-1] == 4 * 0.1 + 0.1


def test_the_last_row_is_recorded_whatever_the_interval(tmp_path):
    system = System.from_components([Stopper(at=0.5)], [], stop=1.0, step=0.1)
    system.spec = replace(system.spec, outputs=replace(system.spec.outputs, interval=0.3))   # specs are frozen
    df = system.run(out=tmp_path).df
    assert df.index.tolist() == [0.0, 0.30000000000000004, 0.5]


def test_a_failure_in_the_same_step_still_fails_the_run(tmp_path):
    bad = PythonComponent("bad", outputs={"y": 0.0}, step=lambda t, h, i, s: {"y": float("nan") if t > 0.35 else 0.0})
    system = System.from_components([Stopper(), bad], [], stop=1.0, step=0.1, order=["stop", "bad"])
    with pytest.raises(SimulationError, match="bad.y became nan at t=0.5 s"):
        system.run(out=tmp_path)
    meta = json.loads((tmp_path / "result.json").read_text())
    assert meta["complete"] is False and "terminated" not in meta


CASES = [(loop, fmi) for loop in ("compiled", "python") for fmi in (2, 3)]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("which, fmi", CASES)
def test_fmu_terminate_request_ends_the_run_cleanly(which, fmi, algorithm, probe_fmus, tmp_path, monkeypatch):
    import cosim
    monkeypatch.setenv("COSIM_KERNEL", "1" if which == "compiled" else "0")
    path = probe_system(tmp_path, probe_fmus[fmi], {"a": {"terminate_at": 0.5}, "b": {}}, [("a.clock", "b.u")],
                        order=["a", "b"], algorithm=algorithm, outputs=(["a.count", "b.count", "b.y"], 0.3))
    res = cosim.load_system(path).run(out=tmp_path / "out")
    assert res.complete and res.meta["stepping"] == which
    assert res.meta["terminated"] == {"component": "a", "time": 0.5, "reason": "terminate_at reached"}
    rows = (tmp_path / "out" / "result.csv").read_text().splitlines()
    b_y = "0.5" if algorithm == "gauss-seidel" else "0.4"   # b after a in Gauss-Seidel sees a.clock(0.5)
    assert rows[-1] == f"0.5,5.0,5.0,{b_y}"   # b completed the step too; the row off the interval is recorded


@pytest.mark.parametrize("fmi", [2, 3])
def test_cli_exits_0_with_a_note(fmi, probe_fmus, tmp_path, cli):
    path = probe_system(tmp_path, probe_fmus[fmi], {"a": {"terminate_at": 0.5}})
    proc = cli("run", str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    assert "note: component 'a' ended the simulation at t=0.5 s: terminate_at reached" in proc.stderr
    meta = json.loads((tmp_path / "out" / "result.json").read_text())
    assert meta["complete"] is True and meta["terminated"]["time"] == 0.5


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_plain_discard_is_a_failure(fmi, probe_fmus, tmp_path, loop):
    import cosim
    path = probe_system(tmp_path, probe_fmus[fmi], {"a": {"discard_at": 0.5}})
    with pytest.raises(SimulationError, match="returned Discard at t=0.4 s: discard_at reached"):
        cosim.load_system(path).run(out=tmp_path / "out")
    assert json.loads((tmp_path / "out" / "result.json").read_text())["stepping"] == loop
