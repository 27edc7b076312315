"""The error contract on broken inputs: mutants of every valid example and scenario file (tests/mutants.py).

Every system file in scenarios/systems and examples/, every scenario CSV table, the example mapping
file, the published interface file (through that mapping) and two SSP archives written by ``cosim export`` are mutated (deleted keys and tables, wrong
types, misspelt keys and names, swapped names, duplicates, rows of the wrong width, other separators
and decimal marks, bad cells, truncated, corrupted, empty and binary files) and each mutant is given
to ``cosim validate`` (in-process through ``cosim.cli.main``; a sample also through real ``cosim``
processes, and a sample of the accepted ones through ``cosim run``). The contract (README, "CLI
reference"):

* exit 0 with a correct result: an accepted CSV table holds exactly the numbers its text means
  (checked against an independent reading with ``csv`` and ``float``), a run is marked complete;
* or exit 2 with one ``error:`` line per problem (as many as the "N problem(s) found" summary says,
  none twice; exactly one for a mutant that makes one problem: a wrong type, a misspelt or deleted key,
  a table replaced by a value, a key twice) and nothing else on stderr: no traceback, no warning noise;
* never exit 1 or a traceback; a run that fails after it started keeps its results, marked incomplete.

``COSIM_MUTANTS=N`` sets how many mutants each seed file contributes (default 8; ``all`` for all of
them, some 4400: about seven minutes). Known failures in code other helpers own are ``xfail(strict=True)``
with the reason, in :data:`KNOWN` (contract broken: a traceback) and :data:`KNOWN_NOISE` (several error
lines for one problem), so they are fixed where they belong and then removed here.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import random
import re
import shutil
import traceback
import zipfile
from dataclasses import dataclass
from pathlib import Path

import pytest

import mutants as gen
from conftest import EXAMPLE, cosim_cli

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios" / "systems"
THIRDPARTY = ROOT / "examples" / "thirdparty"
SCENARIO_FILES = sorted(SCENARIOS.glob("*.toml"))
CSV_FILES = sorted(SCENARIOS.glob("*.csv"))
#: the published interface (a user writes one of their own like it): mutants reach it through the mapping
INTERFACE = ROOT / "fmus" / "cabin_plant" / "interface.toml"

_budget = os.environ.get("COSIM_MUTANTS", "8")
PER_SEED = None if _budget == "all" else int(_budget)
#: mutants also run through a real `cosim` process (every n-th) and through `cosim run` (every n-th accepted)
SUBPROCESS_EVERY = 97
RUN_EVERY = 13

#: mutators that make exactly one problem, so one error line, not follow-on noise (issue 12: `experiment = 5`).
#: In the mapping file a changed name may be used in several places: there only the changes that make
#: the file itself unreadable (a key twice, a table or an entry of the wrong type) count.
ONE_PROBLEM = {"wrong_type", "misspell_key", "delete_key", "table_as_value", "duplicate_key"}
ONE_PROBLEM_MAPPING = r"/(?:duplicate_key:|table_as_value:|wrong_type:\w+=[^\"])"

#: mutant name -> why it fails today (code owned elsewhere; xfail strict: remove the entry once fixed)
KNOWN: dict[str, str] = {}
#: (regex on the mutant name, why): known follow-on noise (several lines for the one problem of
#: :data:`ONE_PROBLEM` mutants), found with COSIM_MUTANTS=all; they honour the rest of the contract
KNOWN_NOISE: list[tuple[str, str]] = []


def _choose(mutants: list[gen.Mutant], seed: str) -> list[gen.Mutant]:
    unique = list({m.name: m for m in mutants}.values())
    if PER_SEED is None or len(unique) <= PER_SEED:
        return unique
    return random.Random(f"{gen.SEED}:choose:{seed}").sample(unique, PER_SEED)


def _system_seeds() -> list[tuple[str, Path]]:
    seeds = [("scenario", p) for p in SCENARIO_FILES]
    seeds += [("oscillator", EXAMPLE / "system.toml")]
    seeds += [("thirdparty", p) for p in sorted(THIRDPARTY.glob("*.toml")) if "mapping" not in p.name]
    return seeds


def _collect() -> list[tuple[str, str, gen.Mutant]]:
    """(kind, seed file name, mutant) for every system file, mapping file and CSV table."""
    out = []
    for kind, path in _system_seeds():
        for m in _choose(list(gen.toml_mutants(path.name, path.read_text())), path.name):
            out.append((kind, path.name, m))
    mapping = THIRDPARTY / "pythonfmu_plant_mapping.toml"
    for m in _choose(list(gen.toml_mutants(mapping.name, mapping.read_text())), mapping.name):
        out.append(("mapping", mapping.name, m))
    for path in CSV_FILES:
        for m in _choose(list(gen.csv_mutants(path.name, path.read_text())), path.name):
            out.append(("csv", path.name, m))
    for m in _choose(list(gen.toml_mutants(INTERFACE.name, INTERFACE.read_text())), INTERFACE.name):
        out.append(("interface", INTERFACE.name, m))
    return out


MUTANTS = _collect()


# ---- running the CLI and checking the contract ----------------------------------------------------

@dataclass
class Outcome:
    code: int | None
    stdout: str
    stderr: str
    crash: str | None = None   # a traceback: an exception escaped main()


def cli(*argv: str) -> Outcome:
    """``cosim.cli.main`` in this process, stdout and stderr captured."""
    from cosim.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(argv))
        except (Exception, SystemExit):
            return Outcome(None, out.getvalue(), err.getvalue(), traceback.format_exc())
    return Outcome(code, out.getvalue(), err.getvalue())


_SUMMARY = re.compile(r"(\d+) problem\(s\) found")


def error_lines(outcome: Outcome) -> list[str]:
    return [line for line in outcome.stderr.splitlines() if line.startswith("error: ")]


def assert_contract(outcome: Outcome, what: str) -> None:
    assert outcome.crash is None, f"{what}: exception escaped main():\n{outcome.crash}"
    assert outcome.code in (0, 2), f"{what}: exit {outcome.code}\n{outcome.stderr}"
    lines = [line for line in outcome.stderr.splitlines() if line.strip()]
    errors = error_lines(outcome)
    summary = [line for line in lines if _SUMMARY.fullmatch(line)]
    noise = [line for line in lines if line not in errors and line not in summary]
    assert not noise, f"{what}: stderr beyond the error lines: {noise}"
    if outcome.code == 0:
        assert not errors, f"{what}: exit 0 with errors: {errors}"
        return
    assert errors, f"{what}: exit 2 without an error line"
    if summary:
        assert int(_SUMMARY.fullmatch(summary[0]).group(1)) == len(errors), f"{what}: {lines}"
    assert len(set(errors)) == len(errors), f"{what}: a problem reported twice: {errors}"
    for line in errors:
        assert "Traceback" not in line and "np.float64" not in line and len(line) < 2000, f"{what}: {line}"


# ---- the seeds' surroundings: FMUs, tables, mappings ----------------------------------------------

@pytest.fixture(scope="module")
def tp_fmus(tmp_path_factory) -> dict[str, Path]:
    import importlib.util
    spec = importlib.util.spec_from_file_location("thirdparty_build_mutants", THIRDPARTY / "build.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.build_all(tmp_path_factory.mktemp("tp_build"))


@pytest.fixture(scope="module")
def homes(tmp_path_factory, third_party_fmus, tp_fmus) -> dict[str, Path]:
    """One directory per kind of seed with everything its files refer to; mutants are written into it."""
    homes = {}
    scen = homes["scenario"] = homes["csv"] = tmp_path_factory.mktemp("scenario_home")
    for path in CSV_FILES:
        (scen / path.name).symlink_to(path)
    osc = homes["oscillator"] = tmp_path_factory.mktemp("oscillator_home")
    for name in ("position", "velocity"):
        (osc / f"{name}.fmu").symlink_to(third_party_fmus[name])
    root = tmp_path_factory.mktemp("thirdparty_root")   # the system files read ../../scenarios/systems/*.csv
    (root / "scenarios").symlink_to(ROOT / "scenarios")
    tp = homes["thirdparty"] = homes["mapping"] = homes["interface"] = root / "examples" / "thirdparty"
    (tp / "build").mkdir(parents=True)
    for fmu in tp_fmus.values():
        (tp / "build" / fmu.name).symlink_to(fmu)
    for path in THIRDPARTY.glob("*.toml"):
        if "mapping" in path.name:
            shutil.copy(path, tp / path.name)
    return homes


def _write(home: Path, name: str, data: bytes) -> Path:
    """The mutant as a file named after a digest of its name, with the seed file's suffix."""
    digest = hashlib.sha1(name.encode()).hexdigest()[:12]
    path = home / f"m{digest}{Path(name.split('/')[0]).suffix}"
    path.write_bytes(data)
    return path


def _csv_system(home: Path, seed: str, csv_path: Path) -> Path:
    """A scenario system reading ``csv_path`` instead of the seed table."""
    system = next(p for p in SCENARIO_FILES if f'file = "{seed}"' in p.read_text())
    path = csv_path.with_suffix(".toml")
    path.write_text(system.read_text().replace(f'file = "{seed}"', f'file = "{csv_path.name}"'))
    return path


def _interface_system(home: Path, interface_path: Path) -> Path:
    """The mapped third-party system, its mapping naming ``interface_path`` as its interface."""
    mapping = (THIRDPARTY / "pythonfmu_plant_mapping.toml").read_text()
    assert 'interface = "cabin_plant"' in mapping
    path = interface_path.with_suffix(".mapping.toml")
    path.write_text(mapping.replace('interface = "cabin_plant"', f'interface = "{interface_path.name}"'))
    return _mapping_system(home, path)


def _mapping_system(home: Path, mapping_path: Path) -> Path:
    system = (THIRDPARTY / "bump_20kmh_pythonfmu.toml").read_text()
    path = mapping_path.with_suffix(".system.toml")
    path.write_text(system.replace('mapping = "pythonfmu_plant_mapping.toml"', f'mapping = "{mapping_path.name}"'))
    return path


def _argv_for(kind: str, seed: str, mutant: gen.Mutant, home: Path) -> tuple[list[str], Path]:
    """The ``cosim validate`` command line for a mutant (its file written into ``home``)."""
    path = _write(home, mutant.name, mutant.data)
    if kind == "csv":
        return ["validate", str(_csv_system(home, seed, path))], path
    if kind == "mapping":
        return ["validate", str(_mapping_system(home, path))], path
    if kind == "interface":
        return ["validate", str(_interface_system(home, path))], path
    return ["validate", str(path)], path


# ---- the independent reading of a CSV table (the oracle for accepted tables) ---------------------------

def _oracle_table(data: bytes) -> dict[str, list[float]] | None:
    """The table's columns as the text means them, or None if it is not a clean comma-separated table."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return None
    rows = [row for row in csv.reader(text.splitlines()) if any(cell.strip() for cell in row)]
    if len(rows) < 2 or "\0" in text:
        return None
    names = [name.strip() for name in rows[0]]
    if any(len(row) != len(names) for row in rows):
        return None
    try:
        columns = {name: [float(row[i].strip()) for row in rows[1:]] for i, name in enumerate(names)}
    except ValueError:
        return None
    if any(not math.isfinite(v) for values in columns.values() for v in values):
        return None
    return columns


def _check_accepted_table(seed: str, system_path: Path, csv_path: Path, data: bytes) -> None:
    """An accepted CSV mutant: cosim's values are exactly those of the independent reading."""
    from cosim.api import load_system
    from cosim.inputs import CsvSource
    spec = load_system(system_path).spec
    [table] = [t for t in spec.inputs if t.file is not None]
    oracle = _oracle_table(data)
    assert oracle is not None, f"{csv_path.name}: accepted, but not a clean table:\n{data[:300]!r}"
    source = CsvSource(table, list(table.mapping))
    time = next(v for k, v in oracle.items() if k.lower() == table.time_column.lower())
    assert all(b >= a for a, b in zip(time, time[1:], strict=False)), "accepted with time decreasing"
    assert source.time.tolist() == time
    for j, column in enumerate(table.mapping):
        assert source.values[:, j].tolist() == oracle[column], column


# ---- the tests ----------------------------------------------------------------------------------------

def _known(name: str, noise: bool) -> str | None:
    """Why a mutant is a known failure (KNOWN; with ``noise`` also KNOWN_NOISE), or None."""
    if name in KNOWN:
        return KNOWN[name]
    return next((why for pattern, why in KNOWN_NOISE if re.search(pattern, name)), None) if noise else None


def _param(kind: str, seed: str, mutant: gen.Mutant, noise: bool = False):
    why = _known(mutant.name, noise)
    marks = [pytest.mark.xfail(strict=True, reason=why)] if why else []
    return pytest.param(kind, seed, mutant, id=mutant.name, marks=marks)


def _mutator(name: str) -> str:
    return re.split(r"[:@#]", name.split("/")[1])[0]


def _one_problem(kind: str, name: str) -> bool:
    """Whether the mutant makes exactly one problem (so exactly one error line is expected)."""
    if kind == "mapping":
        return re.search(ONE_PROBLEM_MAPPING, name) is not None
    return kind not in ("csv", "interface") and _mutator(name) in ONE_PROBLEM   # a changed interface: many uses


@pytest.mark.parametrize("kind, seed, mutant", [_param(*m, noise=True) for m in MUTANTS])
def test_mutant_honours_the_error_contract(homes, kind, seed, mutant):
    home = homes[kind]
    argv, path = _argv_for(kind, seed, mutant, home)
    outcome = cli(*argv)
    assert_contract(outcome, mutant.name)
    if _one_problem(kind, mutant.name):
        assert len(error_lines(outcome)) <= 1, f"{mutant.name}: one change, several lines: {error_lines(outcome)}"
    if kind == "csv":
        if outcome.code == 0:
            _check_accepted_table(seed, Path(argv[1]), path, mutant.data)
        else:   # refused: the message names the table's file
            assert any(path.name in line for line in error_lines(outcome)), outcome.stderr


@pytest.mark.parametrize("kind, path", _system_seeds() + [("mapping", THIRDPARTY / "pythonfmu_plant_mapping.toml")]
                         + [("csv", p) for p in CSV_FILES] + [("interface", INTERFACE)], ids=lambda v: v.name if isinstance(v, Path) else v)
def test_every_seed_is_valid_where_its_mutants_are_tried(homes, kind, path):
    """The unmutated file passes in the same place and the same way: the mutants' errors are theirs."""
    argv, _ = _argv_for(kind, path.name, gen.Mutant(f"{path.name}/seed", path.read_bytes()), homes[kind])
    outcome = cli(*argv)
    assert outcome.code == 0 and outcome.crash is None, (outcome.stderr, outcome.crash)
    assert "OK" in outcome.stdout


@pytest.mark.parametrize("kind, seed, mutant", [_param(*m) for m in MUTANTS[::SUBPROCESS_EVERY]])
def test_mutant_through_a_real_process(homes, kind, seed, mutant):
    """The same verdict and the same lines from the installed `cosim` as from main() in-process."""
    argv, _ = _argv_for(kind, seed, mutant, homes[kind])
    inproc = cli(*argv)
    proc = cosim_cli(*argv)
    outcome = Outcome(proc.returncode, proc.stdout, proc.stderr)
    assert_contract(outcome, mutant.name)
    assert (outcome.code, error_lines(outcome)) == (inproc.code, error_lines(inproc))


def _accepted_sample() -> list:
    systems = [m for m in MUTANTS if m[0] in ("scenario", "oscillator")]
    return [_param(*m) for m in systems[::RUN_EVERY]]


@pytest.mark.parametrize("kind, seed, mutant", _accepted_sample())
def test_mutant_run_keeps_results_honest(homes, tmp_path, kind, seed, mutant):
    """``cosim run`` (20 ms of simulated time): complete when it exits 0, marked incomplete when it fails."""
    argv, _ = _argv_for(kind, seed, mutant, homes[kind])
    out = tmp_path / "out"
    outcome = cli("run", argv[1], "--stop-time", "0.02", "--out", str(out), "--quiet")
    assert_contract(outcome, mutant.name)
    sidecar = out / "result.json"
    if outcome.code == 0:
        assert json.loads(sidecar.read_text())["complete"] is True
    elif sidecar.exists():
        meta = json.loads(sidecar.read_text())
        assert meta["complete"] is False and meta.get("error"), meta
        assert (out / "result.csv").exists()


# ---- SSP archives written by `cosim export` -----------------------------------------------------------

@pytest.fixture(scope="module")
def exported(tmp_path_factory, homes) -> dict[str, bytes]:
    """The oscillator example and the bump scenario as SSP archives (`cosim export`)."""
    out = tmp_path_factory.mktemp("ssp")
    archives = {}
    for name, system in (("oscillator", homes["oscillator"] / "seed.toml"),
                         ("bump", homes["scenario"] / "bump_20kmh_active_ds4000.toml")):
        if name == "oscillator":   # with a linear transformation on one connection (factor, offset)
            text = (EXAMPLE / "system.toml").read_text()
            wired = 'from = "position.x"\nto = "velocity.x"\n'
            assert wired in text
            system.write_text(text.replace(wired, wired + "scale = 2.0\noffset = 0.5\n"))
        else:
            system.write_text((SCENARIOS / system.name).read_text())
        assert_contract(cli("export", str(system), str(out / f"{name}.ssp")), f"export {name}")
        archives[name] = (out / f"{name}.ssp").read_bytes()
    return archives


SSP_PER_SEED = 24 if PER_SEED is not None else 10_000


@pytest.fixture(scope="module")
def ssp_mutants(exported) -> dict[str, list[gen.Mutant]]:
    chosen = {}
    for archive, data in exported.items():
        mutants = list(gen.ssp_mutants(data))
        rng = random.Random(f"{gen.SEED}:choose:{archive}")
        chosen[archive] = mutants if len(mutants) <= SSP_PER_SEED else rng.sample(mutants, SSP_PER_SEED)
    return chosen


@pytest.mark.parametrize("index", range(SSP_PER_SEED if PER_SEED is not None else 200))
@pytest.mark.parametrize("archive", ["oscillator", "bump"])
def test_ssp_mutant_honours_the_error_contract(ssp_mutants, tmp_path, archive, index):
    """Mutants of the exported archives through `cosim validate`. Their names depend on the archive's
    content, so known failures are looked up here (strictly: a known failure that passes fails)."""
    if index >= len(ssp_mutants[archive]):
        pytest.skip("fewer mutants")
    mutant = ssp_mutants[archive][index]
    name = f"{archive}:{mutant.name}"
    path = tmp_path / "m.ssp"
    path.write_bytes(mutant.data)
    try:
        assert_contract(cli("validate", str(path)), name)
    except AssertionError:
        if name in KNOWN:
            pytest.xfail(KNOWN[name])
        raise
    assert name not in KNOWN, f"{name} passes now: remove it from KNOWN"


def test_the_generator_is_deterministic_and_covers_every_seed():
    again = _collect()
    assert [(k, s, m.name, m.data) for k, s, m in again] == [(k, s, m.name, m.data) for k, s, m in MUTANTS]
    seeds = {seed for _, seed, _ in MUTANTS}
    assert {p.name for p in SCENARIO_FILES} | {p.name for p in CSV_FILES} <= seeds
    assert {"system.toml", "pythonfmu_plant_mapping.toml", "bump_20kmh_pythonfmu.toml"} <= seeds
    kinds = {re.split(r"[:@#]", m.name.split("/")[1])[0] for _, _, m in MUTANTS}
    assert {"delete_key", "wrong_type", "misspell_key", "misspell_name", "truncate", "garbage",
            "bad_cell", "decimal_commas"} <= kinds, kinds


def test_ssp_generator_changes_what_it_says(exported):
    mutants = {m.name: m.data for m in gen.ssp_mutants(exported["oscillator"])}
    with zipfile.ZipFile(io.BytesIO(mutants["ssp/drop:SystemStructure.ssd"])) as z:
        assert "SystemStructure.ssd" not in z.namelist()
    assert mutants["ssp/empty"] == b"" and not zipfile.is_zipfile(io.BytesIO(mutants["ssp/truncate@0.6"]))
    assert any(name.startswith("ssp/ssd/attribute_value:") for name in mutants)
