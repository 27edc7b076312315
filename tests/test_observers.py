"""Observers: what the master calls when, stopping a run from an observer, rows in time, real-time pacing."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

import cosim
from cosim import PythonComponent, SimulationError, System
from cosim.observers import ObserverBase, RealTimePacer, RunInfo, RunOutcome
from cosim.recorder import read_result_csv
from test_master_algorithm import probe_system


class Log(ObserverBase):
    """Keeps everything it is told (a copy of every block, with the wall time it arrived)."""

    def __init__(self):
        self.calls: list[str] = []
        self.blocks: list[np.ndarray] = []
        self.arrivals: list[float] = []
        self.progress_calls: list[int] = []
        self.info: RunInfo | None = None
        self.outcome: RunOutcome | None = None

    def start(self, info):
        self.calls.append("start")
        self.info = info

    def rows(self, block):
        self.calls.append("rows")
        self.blocks.append(block.copy())
        self.arrivals.append(time.perf_counter())

    def progress(self, steps_done, n_steps, elapsed_s):
        self.progress_calls.append(steps_done)

    def finish(self, outcome):
        self.calls.append("finish")
        self.outcome = outcome


def test_an_observer_sees_every_row_the_recorder_writes(loop, probe_fmus, tmp_path):
    path = probe_system(tmp_path, probe_fmus[3], {"a": {"rate": 0.1}, "b": {}}, [("a.clock", "b.u", 2.0, 1.0)],
                        stop=3.0, step=0.001, outputs=(["a.ramp", "b.y", "b.u"],))
    log = Log()
    res = cosim.load_system(path).run(out=tmp_path / "out", observers=[log])
    assert res.meta["stepping"] == loop
    assert log.calls[0] == "start" and log.calls[-1] == "finish" and log.calls.count("finish") == 1
    assert log.info.columns == ("time", "a.ramp", "b.y", "b.u") and log.info.n_steps == 3000
    assert log.info.metadata["components"]["a"]["fmi_version"] == "3.0"
    rows = np.vstack(log.blocks)
    assert max(len(b) for b in log.blocks) <= 1024
    csv = read_result_csv(res.csv_path).reset_index().to_numpy()
    assert rows.shape == (3001, 4) and np.array_equal(rows, csv)            # bit for bit what the CSV holds
    assert log.progress_calls[0] == 0 and log.progress_calls[-1] == 3000     # before the first step, at the end
    o = log.outcome
    assert o.complete and o.steps_done == 3000 and o.last_time == 3.0 and o.error is None and o.terminated is None
    assert o.extra["stepping"] == loop


class Veto(ObserverBase):
    """A guard-like observer: stops the run when a value goes above a limit."""

    def __init__(self, column: int, limit: float):
        self.column, self.limit = column, limit
        self.outcome = None

    def rows(self, block):
        bad = np.flatnonzero(block[:, self.column] > self.limit)
        if bad.size:
            raise SimulationError(f"veto: {block[bad[0], self.column]} > {self.limit} at t={block[bad[0], 0]:g} s")

    def finish(self, outcome):
        self.outcome = outcome


def test_an_observer_stops_the_run_and_every_observer_is_finished_incomplete(loop, probe_fmus, tmp_path):
    path = probe_system(tmp_path, probe_fmus[2], {"a": {}}, stop=5000.0, step=0.001, outputs=(["a.clock"],))
    veto, log = Veto(1, 2.0), Log()
    with pytest.raises(SimulationError) as err:
        cosim.load_system(path).run(out=tmp_path / "out", observers=[veto, log])
    msg = str(err.value)
    assert msg.startswith("veto: ") and "> 2.0 at t=2.001 s" in msg and "results so far kept in" in msg
    for obs in (veto, log):
        assert obs.outcome.complete is False and obs.outcome.error.startswith("veto: ")
    assert log.outcome.steps_done < 5_000_000   # it stopped long before the end
    meta = json.loads((tmp_path / "out" / "result.json").read_text())
    assert meta["complete"] is False and meta["error"].startswith("veto: ") and meta["stepping"] == loop


def test_rows_reach_observers_while_stepping_is_slow_python_loop(tmp_path):
    slow = PythonComponent("slow", outputs={"y": 0.0}, step=lambda t, h, i, s: time.sleep(0.01) or {"y": t + h})
    log = Log()
    res = System.from_components([slow], [], stop=1.5, step=0.01).run(out=tmp_path, observers=[log])
    # 151 rows fit in one block: without the timed flush they would all arrive at the end
    assert res.complete and len(log.blocks) >= 2 and sum(len(b) for b in log.blocks) == 151
    assert log.arrivals[0] < log.arrivals[-1] - 0.3


def test_rows_reach_observers_while_stepping_is_slow_compiled_loop(probe_fmus, tmp_path, monkeypatch):
    monkeypatch.setenv("COSIM_KERNEL", "1")
    path = probe_system(tmp_path, probe_fmus[2], {"a": {"sleep_s": 0.01}}, stop=1.5, step=0.01)
    log = Log()
    res = cosim.load_system(path).run(out=tmp_path / "out", observers=[log])
    assert res.meta["stepping"] == "compiled"
    assert res.complete and len(log.blocks) >= 2 and sum(len(b) for b in log.blocks) == 151
    assert log.arrivals[0] < log.arrivals[-1] - 0.3


class FakeClock:
    def __init__(self):
        self.now = 100.0
        self.slept: list[float] = []

    def __call__(self):
        return self.now

    def sleep(self, dt):
        self.slept.append(dt)
        self.now += dt


def test_the_pacer_keeps_an_absolute_schedule_and_counts_overruns():
    clock = FakeClock()
    pacer = RealTimePacer(2.0, clock=clock, sleep=clock.sleep)
    pacer.start(RunInfo(("time",), frozenset(), 0.0, 0.001, 100, 5, {}))
    assert pacer.progress_every == 5                  # a row (5 steps) is sooner than 10 ms of wall time (20 steps)
    pacer.progress(0, 100, 0.0)                       # the schedule starts now
    clock.now += 0.001                                # 5 steps computed in 1 ms; due at 2.5 ms (x2)
    pacer.progress(5, 100, 0.0)
    assert clock.slept == [pytest.approx(0.0015)] and clock.now == pytest.approx(100.0025)
    clock.now += 0.004                                # 5 steps took 4 ms: 1.5 ms late, no sleep
    pacer.progress(10, 100, 0.0)
    assert len(clock.slept) == 1
    clock.now += 0.002                                # 2 ms for 2.5 ms of schedule: still 1 ms behind (absolute)
    pacer.progress(15, 100, 0.0)
    assert len(clock.slept) == 1
    clock.now += 0.0005                               # ahead again: sleeps 1 ms, until 100.010
    pacer.progress(20, 100, 0.0)
    assert clock.slept[1:] == [pytest.approx(0.001)] and clock.now == pytest.approx(100.010)
    rt = pacer.summary()["realtime"]
    assert rt["factor"] == 2.0 and rt["points"] == 4 and rt["overruns"] == 2 and rt["interval_s"] == pytest.approx(0.0025)
    assert rt["lateness_s"]["max"] == pytest.approx(0.0015) and rt["lateness_s"]["p50"] == pytest.approx(0.0005)


@pytest.mark.parametrize("factor", [1.0, 4.0])
def test_realtime_run_takes_simulated_time_over_factor(loop, probe_fmus, tmp_path, factor):
    path = probe_system(tmp_path, probe_fmus[2], {"a": {}, "b": {}}, [("a.clock", "b.u")], stop=1.0, step=0.001,
                        outputs=(["b.y"], 0.01))
    started = time.perf_counter()
    res = cosim.load_system(path).run(out=tmp_path / "out", observers=[RealTimePacer(factor)])
    wall = time.perf_counter() - started
    assert res.complete and res.meta["stepping"] == loop
    assert wall >= 0.98 * 1.0 / factor and wall < 1.0 / factor + 10.0   # the upper bound only catches a hang
    rt = res.meta["realtime"]
    assert rt["factor"] == factor and rt["points"] == 100 and rt["interval_s"] == pytest.approx(0.01 / factor)
    assert set(rt["lateness_s"]) == {"p50", "p99", "max"} and 0 <= rt["overruns"] <= rt["points"]


def test_cli_realtime(probe_fmus, tmp_path, cli):
    path = probe_system(tmp_path, probe_fmus[3], {"a": {}}, stop=0.5, step=0.001)
    proc = cli("run", str(path), "--out", str(tmp_path / "out"), "--realtime", "2")
    assert proc.returncode == 0, proc.stderr
    assert "real time x2: lateness p99" in proc.stdout
    meta = json.loads((tmp_path / "out" / "result.json").read_text())
    assert meta["realtime"]["factor"] == 2.0 and meta["wall_time_s"] >= 0.98 * 0.25
    proc = cli("run", str(path), "--out", str(tmp_path / "o2"), "--realtime", "0")
    assert proc.returncode == 2 and proc.stderr.startswith("error: --realtime 0: the factor must be > 0")
