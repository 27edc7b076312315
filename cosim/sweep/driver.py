"""The sweep on the client side: check the study against the system, ship it, collect one table.

``Session`` keeps a system (or a scenario generator) and an open :class:`Engine` and evaluates
batches of points (``Session.evaluate(points) -> DataFrame``: what a tuning loop calls);
``run_study`` adds the study's design, resuming (a journal of finished runs by run key), the
result table (Parquet and CSV) and the plot.
"""

from __future__ import annotations

import contextlib
import difflib
import json
import math
import shutil
import sys
import time
from dataclasses import replace
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Iterable, Mapping

import pandas as pd

from .. import __version__
from ..errors import CosimError, ValidationError
from ..fmu import owned_temp_dir
from .engine import Engine, sigterm_interrupts
from .plugins import load_generator, load_metric
from .study import EXPERIMENT_KEYS, EXPERIMENT_PREFIX, SCENARIO_PREFIX, Study
from .worker import Bundle, BundlePlugin, _abs, content_hash, fmu_ref, run_points, split_values, warm_up

#: columns of the result table besides the varied values and the metrics
FIRST = ["run"]
STATUS = ["status", "error"]
LAST = ["wall_time_s", "stepping_time_s", "metrics_time_s", "key"]


class SweepInterrupted(CosimError):
    """Ctrl-C or SIGTERM: the runs done so far are in the table; the same command continues."""

    exit_code = 130


# ---------------------------------------------------------------------------------------------
# the system a study runs, as a bundle
# ---------------------------------------------------------------------------------------------


def _generator_spec(study_generator: str, inputs: Mapping[str, Any], directory: Path) -> Any:
    from ..system import load_system_spec
    try:
        path = load_generator(study_generator).generate(dict(inputs), directory)
    except CosimError:
        raise
    except Exception as exc:  # the generator's own message for inputs it cannot take
        raise CosimError(f"scenario generator {study_generator!r} with inputs {dict(inputs)}: {exc}") from None
    return load_system_spec(path)


def _files_of(spec: Any, generated: bool) -> tuple[dict, dict, dict, dict]:
    """(blobs by hash, suffixes, original path -> hash, builtin ref -> hash) of every file the spec names."""
    blobs: dict[str, bytes] = {}
    suffixes: dict[str, str] = {}
    paths: dict[str, str] = {}
    refs: dict[str, str] = {}

    def add(path: Path) -> str:
        data = path.read_bytes()
        digest = content_hash(data)
        blobs[digest], suffixes[digest] = data, path.suffix
        return digest

    for name, c in spec.components.items():
        if c.instance is not None:
            raise CosimError(f"component {name!r} is a ready Python object; a sweep ships files to its workers, "
                             "so give it as an FMU file")
        try:
            path = c.resolve_path()
        except CosimError as exc:
            raise CosimError(f"component {name!r}: {exc}") from None
        if not path.is_file():
            continue   # validation reports it
        digest = add(path)
        if (ref := fmu_ref(c)) is not None:
            refs[ref] = digest
        else:
            paths[str(_abs(c.base_dir, str(c.fmu)))] = digest
        if isinstance(c.mapping, str) and _abs(c.base_dir, c.mapping).is_file():
            paths[str(_abs(c.base_dir, c.mapping))] = add(_abs(c.base_dir, c.mapping))
    for t in spec.inputs:
        if t.file is not None and Path(t.file).is_file() and not generated:
            paths[str(Path(t.file).resolve())] = add(Path(t.file))
    return blobs, suffixes, paths, refs


def _generator_version(name: str) -> str:
    for ep in entry_points(group="cosim.scenarios"):
        if ep.name == name:
            return f"{ep.value}@{getattr(ep.dist, 'version', '?')}"
    return name


def _bundle_key(spec: Any, blobs: Mapping[str, bytes], paths: Mapping, refs: Mapping, study: Study,
                generator: str | None) -> str:
    """The system part of every run key: the system file, every file by content, fixed settings, cosim."""
    text = spec.source_text if spec is not None and not generator else ""
    # a generated system is named by the generator and its inputs (its file lies in a fresh temporary folder)
    system = content_hash((text or repr(spec)).encode()) if spec is not None and not generator else ""
    description = {"cosim": __version__, "system": system,
                   "files": sorted(blobs) if not generator else sorted(refs.values()),
                   "generator": [generator, _generator_version(generator), dict(study.generator_inputs)]
                   if generator else None,
                   "fixed": dict(study.fixed), "metrics": list(study.metrics),
                   "metric_options": dict(study.metric_options)}
    return content_hash(json.dumps(description, sort_keys=True, default=repr).encode())


def run_key(bundle_key: str, values: Mapping[str, Any]) -> str:
    """A run's identity: its system (files by content, fixed settings, cosim version) and its values."""
    return content_hash(json.dumps({"bundle": bundle_key, "values": dict(values)}, sort_keys=True,
                                   default=repr).encode())


# ---------------------------------------------------------------------------------------------
# names: does every varied quantity exist?
# ---------------------------------------------------------------------------------------------


def _near(name: str, options: Iterable[str]) -> str:
    near = difflib.get_close_matches(name, list(options), n=1)
    return f"; did you mean {near[0]!r}?" if near else ""


def check_names(study: Study, spec: Any | None, generator_inputs: Mapping[str, str] | None) -> None:
    """Every varied and fixed name names something: an experiment setting, a generator input, a variable."""
    from ..fmu import load_fmu_info

    problems: list[str] = []
    for name in list(study.names) + list(study.fixed):
        where = study.where(name)
        if name.startswith(EXPERIMENT_PREFIX):
            key = name[len(EXPERIMENT_PREFIX):]
            if key not in EXPERIMENT_KEYS:
                problems.append(f"{where}{name}: unknown experiment setting {key!r}{_near(key, EXPERIMENT_KEYS)} "
                                f"(a study sets {', '.join(EXPERIMENT_PREFIX + k for k in EXPERIMENT_KEYS)})")
            continue
        if name.startswith(SCENARIO_PREFIX):
            key = name[len(SCENARIO_PREFIX):]
            if generator_inputs is None:
                problems.append(f"{where}{name}: a scenario input needs a [scenario] generator = \"...\" table")
            elif key not in generator_inputs:
                problems.append(f"{where}{name}: the generator has no input {key!r}{_near(key, generator_inputs)} "
                                f"(inputs: {', '.join(generator_inputs)})")
            continue
        comp, _, var = name.partition(".")
        if spec is None:
            continue
        if not var:
            problems.append(f"{where}{name}: write it as component.variable, experiment.stop or scenario.NAME")
        elif comp not in spec.components:
            problems.append(f"{where}{name}: the system has no component {comp!r}{_near(comp, spec.components)} "
                            f"(components: {', '.join(spec.components)})")
        elif spec.components[comp].mapping is None:
            try:
                variables = load_fmu_info(spec.components[comp].resolve_path()).variables
            except CosimError:
                continue   # validation reports the FMU
            if var not in variables:
                problems.append(f"{where}{name}: component {comp!r} has no variable {var!r}{_near(var, variables)}")
    if problems:
        raise ValidationError(problems)


# ---------------------------------------------------------------------------------------------
# a session: a system and an engine, batches of points
# ---------------------------------------------------------------------------------------------


class Session:
    """A system (file, or a scenario generator) ready to run many points on an engine.

    ``evaluate(points)`` runs a batch (each a dict ``{name: value}``, names as in a study) and
    returns one row per point, in order. The cluster and the FMUs on the workers stay warm
    between batches, so an optimiser can call it in a loop.
    """

    def __init__(self, system: Path | str | None, study: Study, *, engine: Engine | None = None,
                 workers: int | None = None, scheduler: str | None = None, quiet: bool = False,
                 keep_results: Path | str | None = None) -> None:
        self.study = study
        self.quiet = quiet
        self.keep_results = str(Path(keep_results).resolve()) if keep_results else None
        self._own_engine = engine is None
        self.engine = engine or Engine(workers=workers, scheduler=scheduler, quiet=quiet)
        self._tmp = owned_temp_dir("sweep-base")   # marked: a killed sweep's folder is cleaned later
        try:
            self.bundle = self._prepare(system)
        except BaseException:
            shutil.rmtree(self._tmp, ignore_errors=True)
            raise
        self._installed = False

    def _prepare(self, system: Path | str | None) -> Bundle:
        study = self.study
        for name in study.metrics:
            load_metric(name)   # unknown or broken metric functions: before anything runs
        generator_inputs = None
        if study.generator:
            if system is not None:
                raise CosimError(f"{study.path or 'the study'}: its [scenario] generator makes the system of each "
                                 "run; give only the study file (no SYSTEM.toml)")
            generator_inputs = dict(load_generator(study.generator).inputs)
            first = study.points[0] if study.points else {}
            base_inputs = {**study.generator_inputs, **split_values({**study.fixed, **first})[1]}
            for key in study.generator_inputs:
                if key not in generator_inputs:
                    raise CosimError(f"{study.path}: [scenario] inputs.{key}: the generator {study.generator!r} has "
                                     f"no input {key!r}{_near(key, generator_inputs)} "
                                     f"(inputs: {', '.join(generator_inputs)})")
            check_names(study, None, generator_inputs)
            spec = _generator_spec(study.generator, base_inputs, self._tmp)
        elif system is None:
            raise CosimError("a sweep needs a system file, or a study with a [scenario] generator")
        else:
            from ..system import load_system_spec
            spec = load_system_spec(system)
        check_names(study, spec, generator_inputs)
        self._check_first_point(spec)
        blobs, suffixes, paths, refs = _files_of(spec, generated=bool(study.generator))
        key = _bundle_key(spec, blobs, paths, refs, study, study.generator)
        return Bundle(key=key, spec=None if study.generator else spec, blobs=blobs, suffixes=suffixes,
                      paths=paths, refs=refs, system_name=Path(spec.path).stem if spec.path else "",
                      generator=study.generator, generator_inputs=dict(study.generator_inputs),
                      fixed=dict(study.fixed), metrics=tuple(study.metrics),
                      metric_options=dict(study.metric_options), reuse_fmus=study.reuse_fmus)

    def _check_first_point(self, spec: Any) -> None:
        """Validate the system with the first point's values here, so a wrong study stops before any run."""
        from ..api import System

        values = {**self.study.fixed, **(self.study.points[0] if self.study.points else {})}
        run_kwargs, _, sets = split_values(values)
        system = System(spec)
        for name, value in sets.items():
            system.set(name, value)
        system.validate(stop_time=run_kwargs.get("stop_time"), step=run_kwargs.get("step"))

    def keys(self, points: Iterable[Mapping[str, Any]]) -> list[str]:
        return [run_key(self.bundle.key, p) for p in points]

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        if self._installed and self.engine.client is not None:
            self.engine.uninstall(BundlePlugin(self.bundle).name)
        if self._own_engine:
            self.engine.close()
        shutil.rmtree(self._tmp, ignore_errors=True)

    def _started(self) -> Engine:
        if self.engine.client is None:
            self.engine.start()
        if not self._installed:
            self.engine.install(BundlePlugin(self.bundle))
            self._installed = True
            with contextlib.suppress(Exception):   # a worker that cannot import them reports it per run
                self.engine.client.run(warm_up, list(self.study.metrics))
        return self.engine

    def run(self, jobs: list[tuple[int, Mapping[str, Any]]], *, progress: Any = None) -> Iterable[dict]:
        """Rows of ``(index, point)`` jobs as they finish (a run whose worker died gives a failed row).

        Runs travel in batches (``batch_size``): one Dask task costs a few milliseconds of
        scheduling, a few percent of a typical run, so a batch of runs pays it once. A batch that
        is lost (its worker died: an FMU crashed the process) is run again one run per task, so
        only the run that crashes is a failed row.
        """
        engine = self._started()
        keys = self.keys(p for _, p in jobs)
        items = [(i, k, dict(p)) for (i, p), k in zip(jobs, keys, strict=True)]
        size = batch_size(len(items), engine.n_workers())
        t0, done = time.perf_counter(), 0
        for row in self._batches(engine, [items[j:j + size] for j in range(0, len(items), size)]):
            done += 1
            if progress is not None:
                progress(done, len(items), time.perf_counter() - t0)
            yield row

    def _batches(self, engine: Engine, batches: list[list[tuple]]) -> Iterable[dict]:
        calls = [(self.bundle.key, batch, self.keep_results) for batch in batches]
        names = [f"cosim-runs-{b[0][1][:16]}-{b[0][0]}-{len(b)}" for b in batches]
        lost: list[tuple] = []
        for j, value in engine.map(run_points, calls, names=names):
            if not isinstance(value, BaseException):
                yield from value
            elif len(batches[j]) > 1:
                lost += batches[j]
            else:
                i, key, point = batches[j][0]
                yield {"run": i, **point, "status": "failed", "error": _lost(value), "wall_time_s": math.nan,
                       "key": key}
        if lost:
            yield from self._batches(engine, [[item] for item in lost])

    def evaluate(self, points: Iterable[Mapping[str, Any]], *, progress: Any = None) -> pd.DataFrame:
        """One row per point, in order: the tuning loop's call (issue 16)."""
        jobs = list(enumerate(points))
        rows = sorted(self.run(jobs, progress=progress), key=lambda r: r["run"])
        return table(rows, self.study.names)


#: runs per Dask task at most, and tasks per worker at least (for an even load and a fine progress bar)
MAX_BATCH, TASKS_PER_WORKER = 32, 4


def batch_size(runs: int, workers: int) -> int:
    """Runs per task: as many as keep TASKS_PER_WORKER tasks per worker, 1 to MAX_BATCH."""
    return max(1, min(MAX_BATCH, runs // max(1, workers * TASKS_PER_WORKER)))


def _lost(exc: BaseException) -> str:
    name = type(exc).__name__
    if name == "KilledWorker":
        return ("the worker process died during this run (an FMU that crashes its process? set isolate = true "
                "for that component so the crash is reported as a run error)")
    return f"{name}: {str(exc).splitlines()[0] if str(exc) else ''}".rstrip(": ")


# ---------------------------------------------------------------------------------------------
# the result table
# ---------------------------------------------------------------------------------------------


def table(rows: list[dict], names: list[str]) -> pd.DataFrame:
    """Rows in a fixed column order: run, varied values, status, error, metrics, wall time, key."""
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=FIRST + names + STATUS + LAST)
    for col in FIRST + names + STATUS + LAST:
        if col not in df.columns:
            df[col] = math.nan if col not in ("status", "error", "key") else ""
    metrics = [c for c in df.columns if c not in set(FIRST + names + STATUS + LAST)]
    df = df[FIRST + names + STATUS + metrics + LAST].sort_values("run", kind="stable").reset_index(drop=True)
    df["error"] = df["error"].fillna("").astype(str)
    return df


def write_table(df: pd.DataFrame, out: Path) -> list[Path]:
    """``results.parquet`` (pyarrow) and ``results.csv``, written atomically."""
    out.mkdir(parents=True, exist_ok=True)
    parquet, csv = out / "results.parquet", out / "results.csv"
    frame = df.copy()
    for col in frame.columns:   # a column of mixed values (numbers and strings) is stored as text
        if frame[col].dtype == object and frame[col].map(type).nunique() > 1:
            frame[col] = frame[col].astype(str)
    frame.to_parquet(parquet.with_suffix(".parquet.tmp"), index=False, engine="pyarrow")
    parquet.with_suffix(".parquet.tmp").replace(parquet)
    frame.to_csv(csv.with_suffix(".csv.tmp"), index=False)
    csv.with_suffix(".csv.tmp").replace(csv)
    return [parquet, csv]


def read_journal(path: Path) -> dict[str, dict]:
    """Finished runs by run key (a line cut by a hard kill is skipped)."""
    rows: dict[str, dict] = {}
    if path.exists():
        for line in path.read_text(encoding="utf-8").splitlines():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            rows[row["key"]] = row
    return rows


def run_study(study: Study, system: Path | str | None = None, *, workers: int | None = None,
              scheduler: str | None = None, out: Path | str | None = None, keep_results: Path | str | None = None,
              quiet: bool = False, plot: bool = False, retry_failed: bool = False,
              engine: Engine | None = None) -> pd.DataFrame:
    """Every run of the study (those already in ``out``'s journal are skipped); the table, sorted by run."""
    from ..cli import Progress

    out_dir = Path(out) if out is not None else None
    with Session(system, study, engine=engine, workers=workers, scheduler=scheduler, quiet=quiet,
                 keep_results=keep_results) as session:
        keys = session.keys(study.points)
        journal = out_dir / "journal.jsonl" if out_dir else None
        done = read_journal(journal) if journal else {}
        done = {k: r for k, r in done.items() if r.get("status") in ("ok", "terminated") or (
            not retry_failed and r.get("status") == "failed")}
        rows = {i: {**done[k], "run": i} for i, k in enumerate(keys) if k in done}
        todo = [(i, p) for i, p in enumerate(study.points) if i not in rows]
        say = (lambda msg: None) if quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
        say(f"study {study.name!r}: {len(study.points)} runs ({study.design})"
            + (f", {len(rows)} already done in {out_dir}" if rows else "") + f"; metrics {', '.join(study.metrics)}")
        interrupted = False
        if todo:
            if journal:
                journal.parent.mkdir(parents=True, exist_ok=True)
            try:
                with sigterm_interrupts(), (open(journal, "a", encoding="utf-8") if journal else _null()) as fh:
                    for row in session.run(todo, progress=None if quiet else Progress(delay=0.0)):
                        rows[row["run"]] = row
                        if fh is not None:
                            fh.write(json.dumps(row, default=repr) + "\n")
                            fh.flush()
            except KeyboardInterrupt:
                interrupted = True
        df = table([rows[i] for i in sorted(rows)], study.names)
    if out_dir is not None:
        files = write_table(df, out_dir)
        if plot and not df.empty:
            from .plot import plot_table
            files.append(plot_table(df, study.names, out_dir / "plot.png"))
        say(f"table: {', '.join(map(str, files))}")
    failed = int((df["status"] == "failed").sum()) if not df.empty else 0
    ended = int((df["status"] == "terminated").sum()) if not df.empty else 0
    say(f"{len(df)} of {len(study.points)} runs done, {failed} failed"
        + (f", {ended} ended early by a component's terminate request (status 'terminated': their metrics "
           "cover less than the experiment)" if ended else ""))
    if interrupted:
        raise SweepInterrupted(f"interrupted: {len(df)} of {len(study.points)} runs done"
                               + (f" and kept in {out_dir}; run the same command again to do the rest"
                                  if out_dir else ""))
    return df


class _null:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: Any) -> None:
        return None


__all__ = ["Session", "run_study", "table", "write_table", "read_journal", "run_key", "SweepInterrupted", "replace"]
