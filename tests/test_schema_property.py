"""Property: whatever a system file holds, loading and validating it raise nothing but CosimError.

Three generators: arbitrary TOML-like data (nested tables, arrays and scalars under random and real
key names), valid systems with random mutations (keys deleted, renamed, added, values replaced by
values of any type) validated against real FMUs, and arbitrary or corrupted TOML text.
"""

from __future__ import annotations

import datetime
import shutil
import tomllib
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from cosim.errors import CosimError  # noqa: E402
from cosim.schema import SYSTEM_FILE  # noqa: E402
from cosim.system import ResolvedSystem, SystemSpec, load_system_spec, parse_system, validate  # noqa: E402

from conftest import EXAMPLE  # noqa: E402

KNOWN = sorted({s.name for s in SYSTEM_FILE.sections} | {k.name for s in SYSTEM_FILE.sections for k in s.keys}
               | {"position", "velocity", "x0", "omega", "v0", "position.x", "velocity.v", "map", "*"})
KEYS = st.one_of(st.sampled_from(KNOWN), st.text(max_size=8))
SCALARS = st.one_of(
    st.booleans(), st.integers(min_value=-2**70, max_value=2**70), st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12), st.sampled_from(KNOWN), st.sampled_from(["gauss-seidel", "jacobi", "rk4", "cvode", "me",
                                                                   "cs", "all", "2.0", "3.0", "position.fmu"]),
    st.datetimes(), st.dates(), st.times())
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(KEYS, inner, max_size=4)), max_leaves=20)
PROPERTY = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _check(run) -> None:
    """``run()`` either succeeds or raises a CosimError; anything else fails the property."""
    try:
        run()
    except CosimError:
        pass


@PROPERTY
@given(st.dictionaries(KEYS, VALUES, max_size=6))
def test_parse_system_raises_only_cosim_errors_on_arbitrary_data(data):
    _check(lambda: parse_system(data, base_dir=Path("/nonexistent")))


@PROPERTY
@given(VALUES)
def test_parse_system_raises_only_cosim_errors_on_any_top_level_value(data):
    _check(lambda: parse_system(data, base_dir=Path("/nonexistent")))


# ---- mutations of a valid system, validated against the real FMUs ---------------------------------

@pytest.fixture(scope="module")
def valid(tmp_path_factory, third_party_fmus) -> tuple[Path, dict]:
    directory = tmp_path_factory.mktemp("property")
    for name in ("position", "velocity", "faulty"):
        shutil.copy(third_party_fmus[name], directory / f"{name}.fmu")
    (directory / "in.csv").write_text("time,u\n0,0\n1,1\n")
    data = tomllib.loads((EXAMPLE / "system.toml").read_text())
    data["components"]["f"] = {"fmu": "faulty.fmu", "parameters": {"mode": 1}, "start": {"fail_time": 100.0}}   # (f.u is driven)
    data["experiment"]["order"].append("f")
    data["inputs"] = [{"file": "in.csv", "map": {"u": "f.u"}, "interpolation": "hold"}]
    data["outputs"]["variables"].append("f.*")
    return directory, data


def _paths(node, prefix=()):
    """Every (path, value) in a nested dict/list structure."""
    yield prefix, node
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        yield from _paths(v, prefix + (k,))


def _mutate(data, draw):
    """One random edit at a random place: delete, replace, add or rename a key."""
    paths = [p for p, _ in _paths(data) if p]
    path = draw(st.sampled_from(paths))
    parent = data
    for part in path[:-1]:
        parent = parent[part]
    last = path[-1]
    action = draw(st.sampled_from(["delete", "replace", "add", "rename"]))
    if action == "delete":
        del parent[last]
    elif action == "replace":
        parent[last] = draw(VALUES)
    elif action == "add" and isinstance(parent, dict):
        parent[draw(KEYS)] = draw(VALUES)
    elif action == "rename" and isinstance(parent, dict):
        parent[draw(KEYS)] = parent.pop(last)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(st.data())
def test_mutated_valid_systems_raise_only_cosim_errors(valid, data):
    import copy
    directory, original = valid
    system = copy.deepcopy(original)
    for _ in range(data.draw(st.integers(min_value=1, max_value=3))):
        _mutate(system, data.draw)

    def run():
        spec = parse_system(system, base_dir=directory)
        assert isinstance(spec, SystemSpec)
        assert isinstance(validate(spec), ResolvedSystem)
    _check(run)


def test_the_unmutated_system_is_valid(valid):
    directory, data = valid
    assert validate(parse_system(data, base_dir=directory)).order == ("position", "velocity", "f")


# ---- text ---------------------------------------------------------------------------------------------

TEXT = (EXAMPLE / "system.toml").read_text()


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.text(max_size=200),
                 st.tuples(st.integers(0, len(TEXT)), st.integers(0, 40), st.text(max_size=10))
                 .map(lambda t: TEXT[:t[0]] + t[2] + TEXT[t[0] + t[1]:])))
def test_arbitrary_or_corrupted_text_raises_only_cosim_errors(tmp_path_factory, text):
    path = tmp_path_factory.getbasetemp() / "property_text.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    _check(lambda: load_system_spec(path))


def test_dates_are_a_type_error_not_a_crash():
    data = {"experiment": {"stop": datetime.date(2020, 1, 1), "step": 0.1}, "components": {"a": {"fmu": "a.fmu"}}}
    with pytest.raises(CosimError, match=r"experiment.stop must be a number, got .* \(a date/time\)"):
        parse_system(data, base_dir=Path("/nonexistent"))


MAPPINGS = st.one_of(VALUES, st.sampled_from(["", ".", "position.fmu", "missing.toml"]), st.fixed_dictionaries(
    {"variables": st.dictionaries(st.sampled_from(["x", "v", "y"]), st.one_of(
        st.sampled_from(["x", "v", "x0", "nope"]),
        st.fixed_dictionaries({"name": st.sampled_from(["x", "v", "zz"])},
                              optional={"scale": SCALARS, "offset": SCALARS, "unit": SCALARS})), max_size=3)},
    optional={"interface": st.one_of(SCALARS, st.just("."))}))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(MAPPINGS, st.sampled_from(["position", "velocity"]))
def test_any_inline_mapping_or_mapping_path_raises_only_cosim_errors(valid, mapping, component):
    """A mapping path that is a directory or a binary file used to escape as IsADirectoryError/UnicodeDecodeError."""
    import copy
    directory, original = valid
    system = copy.deepcopy(original)
    system["components"][component]["mapping"] = mapping
    if isinstance(mapping, dict) and isinstance(mapping.get("variables"), dict):
        system["outputs"]["variables"] += [f"{component}.{alias}" for alias in mapping["variables"]]
    _check(lambda: validate(parse_system(system, base_dir=directory)))
