"""Runs of one system that differ only in values share validation and plan (cosim.api.RunCache).

A sweep worker runs thousands of value sets of one system; validating and planning each anew cost a
tenth of a run's stepping. These tests hold the shortcut to what it promises: the same results as fresh
runs, the same errors for bad values, and a full validation whenever anything but a value differs.
Real FMUs throughout (the toolchain's oscillator example).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from cosim.api import RunCache, System
from cosim.errors import ValidationError
from cosim.fmubuild import ensure_fmu
from cosim.system import differs_only_in_values, load_system_spec
from tests.conftest import ROOT

OSCILLATOR = ROOT / "fmus" / "examples" / "oscillator"

TWO_OSCILLATORS = """
[experiment]
stop = 0.5
step = 1e-3

[components.a]
fmu = "osc.fmu"
parameters = { stiffness = 400.0 }

[components.b]
fmu = "osc.fmu"

[[inputs]]
file = "force.csv"
map = { f = "b.force" }
"""


@pytest.fixture()
def system_file(tmp_path: Path) -> Path:
    shutil.copy(ensure_fmu(OSCILLATOR, "2.0"), tmp_path / "osc.fmu")
    (tmp_path / "force.csv").write_text("time,f\n0,0\n0.1,5\n0.5,-2\n")
    path = tmp_path / "system.toml"
    path.write_text(TWO_OSCILLATORS)
    return path


def _run(path: Path, values: dict, cache: RunCache | None = None, **kwargs):
    system = System(load_system_spec(path))
    for name, value in values.items():
        system.set(name, value)
    return system.run(cache=cache, **kwargs)


VALUE_SETS = [{"a.stiffness": 400.0, "b.mass": 1.0}, {"a.stiffness": 900.0, "b.mass": 2.5},
              {"a.stiffness": 100.0, "b.mass": 0.5}]


def test_cached_runs_equal_fresh_runs_and_skip_validation(system_file):
    cache = RunCache()
    cached = [_run(system_file, v, cache).df for v in VALUE_SETS]
    fresh = [_run(system_file, v).df for v in VALUE_SETS]
    assert cache.revalidated == len(VALUE_SETS) - 1
    for c, f in zip(cached, fresh, strict=True):
        assert list(c.columns) == list(f.columns)
        assert np.array_equal(c.to_numpy(), f.to_numpy())   # bit for bit
    # the values do act: different stiffness, different motion
    assert not np.array_equal(cached[0]["b.x"].to_numpy(), cached[1]["b.x"].to_numpy())


def test_a_bad_value_gets_the_message_full_validation_gives(system_file):
    cache = RunCache()
    _run(system_file, VALUE_SETS[0], cache)
    for bad in ({"a.stiffness": 400.0, "b.mass": "heavy"}, {"a.stiffness": 400.0, "b.mass": 1.0, "a.enable_force": 3}):
        with pytest.raises(ValidationError) as via_cache:
            _run(system_file, bad, cache)
        with pytest.raises(ValidationError) as fresh:
            _run(system_file, bad)
        assert via_cache.value.problems == fresh.value.problems, (via_cache.value.problems, fresh.value.problems)


def test_a_start_value_of_a_driven_input_is_refused_with_a_cache(system_file):
    """Value names are part of what a cached run must share, so a driven input's start value meets the
    full validation (and its refusal) on the first run that names it."""
    cache = RunCache()
    _run(system_file, {"a.stiffness": 400.0, "b.mass": 1.0}, cache)
    with pytest.raises(ValidationError) as via_cache:
        _run(system_file, {"a.stiffness": 400.0, "b.mass": 1.0, "b.force": 5.0}, cache)
    with pytest.raises(ValidationError) as fresh:
        _run(system_file, {"a.stiffness": 400.0, "b.mass": 1.0, "b.force": 5.0})
    assert "b.force" in str(via_cache.value) and "driven by inputs #1" in str(via_cache.value)
    assert via_cache.value.problems == fresh.value.problems and cache.revalidated == 0


def test_anything_but_a_value_validates_and_plans_afresh(system_file, tmp_path):
    cache = RunCache()
    first = _run(system_file, VALUE_SETS[0], cache)
    shorter = _run(system_file, VALUE_SETS[1], cache, stop_time=0.25)          # another experiment
    assert cache.revalidated == 0 and float(shorter.df.index[-1]) == 0.25 and float(first.df.index[-1]) == 0.5
    renamed = {"a.stiffness": 400.0, "b.damping": 3.0}                         # another value name
    _run(system_file, renamed, cache)
    assert cache.revalidated == 0
    _run(system_file, {"a.stiffness": 500.0, "b.damping": 1.0}, cache)           # same names: values only
    assert cache.revalidated == 1
    # the FMU file changed on disk: validated afresh
    fmu = tmp_path / "osc.fmu"
    os.utime(fmu, ns=(fmu.stat().st_atime_ns, fmu.stat().st_mtime_ns + 10**9))
    _run(system_file, {"a.stiffness": 600.0, "b.damping": 1.0}, cache)
    assert cache.revalidated == 1


def test_differs_only_in_values(system_file):
    spec = load_system_spec(system_file)
    other_value = spec.with_component("a", parameters={"stiffness": 1.0})
    assert differs_only_in_values(spec, other_value)
    assert not differs_only_in_values(spec, spec.with_component("a", parameters={"mass": 1.0}))
    assert not differs_only_in_values(spec, spec.replace(inputs=()))
    assert not differs_only_in_values(spec, spec.with_component("b", step_multiple=2))
    assert not differs_only_in_values(spec, spec.with_experiment(stop=0.25))


def test_runs_of_two_systems_sharing_a_cache_keep_their_own_plans(system_file):
    """The plan is kept with the system it was built for: a run of another system (here: other recorded
    columns), even one resolved in between as threads would interleave, builds its own."""
    from cosim.master import Execution
    from cosim.results import MemoryWriter

    cache = RunCache()
    full = load_system_spec(system_file)
    narrow = full.with_outputs(variables=["b.x"])
    resolved_full, resolved_narrow = cache.resolve(full), cache.resolve(narrow)
    writers = [MemoryWriter(), MemoryWriter()]
    Execution(resolved_full, [writers[0]], plans=cache).run()
    Execution(resolved_narrow, [writers[1]], plans=cache).run()
    assert writers[1].result().columns == ["time", "b.x"]
    assert len(writers[0].result().columns) > 2


def test_result_frames_share_column_labels_but_not_their_name(system_file):
    first, second = _run(system_file, VALUE_SETS[0]).df, _run(system_file, VALUE_SETS[1]).df
    first.columns.name = "run 1"
    assert second.columns.name is None and list(second.columns) == list(first.columns)


def test_an_interface_file_a_mapping_names_is_watched_too(system_file, tmp_path):
    """A mapping's interface sets the aliases' units and ranges: changed on disk, the system is validated afresh."""
    (tmp_path / "mini.toml").write_text('name = "mini"\n[[variables]]\nname = "position"\ncausality = "output"\n'
                                        'unit = "m"\n')
    (tmp_path / "map.toml").write_text('interface = "mini.toml"\n[variables]\nposition = "x"\n')
    text = system_file.read_text().replace('[components.b]\nfmu = "osc.fmu"\n',
                                           '[components.b]\nfmu = "osc.fmu"\nmapping = "map.toml"\n')
    system_file.write_text(text)
    cache = RunCache()
    _run(system_file, VALUE_SETS[0], cache)
    _run(system_file, VALUE_SETS[1], cache)
    assert cache.revalidated == 1
    iface = tmp_path / "mini.toml"
    os.utime(iface, ns=(iface.stat().st_atime_ns, iface.stat().st_mtime_ns + 10**9))
    _run(system_file, VALUE_SETS[2], cache)
    assert cache.revalidated == 1
    _run(system_file, VALUE_SETS[0], cache)
    assert cache.revalidated == 2


def test_an_input_table_edited_between_cached_runs_is_read_again(system_file):
    """The runs of a study share the checked input table only while its file is unchanged."""
    cache = RunCache()
    first = _run(system_file, VALUE_SETS[0], cache).df
    csv = system_file.parent / "force.csv"
    stamp = csv.stat()
    csv.write_text("time,f\n0,0\n0.1,7\n0.5,-2\n")   # same size, other values
    os.utime(csv, ns=(stamp.st_atime_ns, stamp.st_mtime_ns + 1_000_000))   # a later mtime even on coarse clocks
    second = _run(system_file, VALUE_SETS[0], cache).df
    assert np.array_equal(second.to_numpy(), _run(system_file, VALUE_SETS[0]).df.to_numpy())
    assert not np.array_equal(first["b.x"].to_numpy(), second["b.x"].to_numpy())
    csv.write_text("time,f\n0,0\n0.1,x\n0.5,-2\n")   # broken: the cached run reports it as a fresh one does
    os.utime(csv, ns=(stamp.st_atime_ns, stamp.st_mtime_ns + 2_000_000))
    with pytest.raises(Exception, match="force.csv") as via_cache:
        _run(system_file, VALUE_SETS[0], cache)
    with pytest.raises(Exception, match="force.csv") as fresh:
        _run(system_file, VALUE_SETS[0])
    assert str(via_cache.value) == str(fresh.value)
