"""Calls shared between a real local Dask cluster and the calling process (``Engine.map(local=True)``)."""

from __future__ import annotations

import os
import time

import pytest

from cosim.sweep.engine import Engine


def _where(i: int, pause: float = 0.2) -> tuple[int, int]:
    """(i, the pid that ran it), after ``pause`` seconds; call 3 fails."""
    time.sleep(pause)
    if i == 3:
        raise ValueError(f"call {i} fails")
    return i, os.getpid()


def test_calls_run_here_and_on_the_workers_each_once():
    with Engine(workers=1, quiet=True) as engine:
        got = dict(engine.map(_where, [(i,) for i in range(8)], local=True))
    assert sorted(got) == list(range(8))
    assert isinstance(got[3], ValueError) and "call 3 fails" in str(got[3])
    pids = [got[i][1] for i in got if i != 3]
    assert all(got[i][0] == i for i in got if i != 3)   # each value is its own call's
    here = sum(p == os.getpid() for p in pids)
    assert here >= 1 and len(pids) - here >= 1, pids   # the worker had call 0 before this process took call 1


def test_this_process_starts_while_the_cluster_starts_and_does_all_if_it_never_does(monkeypatch):
    """A background start that fails: every call runs here, and why the start failed is kept."""
    def broken_start(self):
        time.sleep(0.3)
        raise OSError("no cluster today")

    monkeypatch.setattr(Engine, "start", broken_start)
    engine = Engine(workers=1, quiet=True)
    engine.start_in_background()
    got = dict(engine.map(_where, [(i, 0.05) for i in range(6)], local=True))
    engine.close()
    assert sorted(got) == list(range(6)) and all(got[i][1] == os.getpid() for i in got if i != 3)
    assert isinstance(engine.start_error, OSError)
    with pytest.raises(OSError, match="no cluster today"):
        engine.wait_started()


def test_an_engine_still_starting_gets_its_share_once_up():
    engine = Engine(workers=1, quiet=True)
    engine.start_in_background()
    try:
        got = dict(engine.map(_where, [(i, 0.25) for i in range(40) if i != 3], local=True))
    finally:
        engine.close()
    assert len(got) == 39
    remote = [v for v in got.values() if v[1] != os.getpid()]
    assert remote, "the worker joined in once the cluster was up (10 s of calls)"


def test_a_call_that_raises_comes_back_as_its_exception_without_a_worker_traceback():
    """The caller reports a failed call in one line of its own (a report's case, a figure); the worker does
    not print Dask's "Compute Failed" with a traceback for it."""
    import subprocess
    import sys

    code = ("from cosim.sweep.engine import Engine\n"
            "with Engine(workers=1, quiet=True) as e:\n"
            "    got = dict(e.map(int, [('12',), ('x',)]))\n"
            "print(got[0], type(got[1]).__name__, got[1])\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "12 ValueError invalid literal for int() with base 10: 'x'", proc.stdout
    assert "Traceback" not in proc.stderr and "Compute Failed" not in proc.stderr, proc.stderr
