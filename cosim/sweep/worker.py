"""What runs on a Dask worker: one run of a study point, with the worker's FMU cache.

A worker process keeps, for the whole sweep and across sweeps:

* the files of a :class:`Bundle` (FMUs, input CSVs, mapping files) written once to its cache
  directory under their content hash (the bytes reach a worker once, with the bundle);
* per FMU (by content hash): the extracted archive and its shared library, kept loaded (a ctypes
  handle stays open, so the adapters' own load is a reference count and their free does not unload);
* the parsed model description (``cosim.fmu.load_fmu_info``'s cache, by file).

Per run it creates a fresh adapter and instance (``fmi2Instantiate`` / ``fmi3InstantiateCoSimulation``),
so nothing of one run's FMU state reaches the next one, except what an FMU keeps in global variables
of its library (FMI forbids relying on it; ``reuse_fmus = false`` in the study extracts afresh per run).
An FMU that declares ``canBeInstantiatedOnlyOncePerProcess`` (model data in globals), one whose arrays are
sized by structural parameters (a run may set them), and an FMU file used by
more than one component of the system (its instances would share the library's globals; ``cosim run`` loads
a copy per component), are never reused.
Isolated components (``isolate = true``) run in their own child process and are never reused.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import tempfile
import threading
import time
import types
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping

from .. import __version__
from ..errors import CosimError, SimulationError
from ..fmu import owned_temp_dir, process_alive
from .plugins import RunInfo, load_generator, load_metric, takes_arrays
from .study import EXPERIMENT_KEYS, EXPERIMENT_PREFIX, SCENARIO_PREFIX


@dataclass(frozen=True)
class Bundle:
    """Everything a worker needs for the runs of one study, shipped once per worker.

    ``spec`` is the system (None when a generator makes one per run) with every file path it
    names replaced by the content hash in ``files`` (``paths``: original path -> hash); ``refs``
    maps the FMU references of generated systems (``builtin:NAME@VERSION``) to hashes.
    """

    key: str
    spec: Any
    blobs: Mapping[str, bytes]
    suffixes: Mapping[str, str]
    paths: Mapping[str, str] = field(default_factory=dict)
    refs: Mapping[str, str] = field(default_factory=dict)
    system_name: str = ""
    generator: str | None = None
    generator_inputs: Mapping[str, Any] = field(default_factory=dict)
    fixed: Mapping[str, Any] = field(default_factory=dict)
    metrics: tuple[str, ...] = ("final",)
    metric_options: Mapping[str, Any] = field(default_factory=dict)
    reuse_fmus: bool = True


class BundlePlugin:
    """Installs a bundle on every worker of the cluster, now and any that joins or restarts later.

    A Dask worker plugin (``Client.register_plugin``, the mechanism of ``upload_file``): its bytes
    travel to each worker once; the runs then name the bundle by its key, so they carry no data
    and do not depend on a worker that holds it (one that dies takes only its own run with it).
    """

    def __init__(self, bundle: Bundle) -> None:
        self.bundle = bundle
        self.name = f"cosim-bundle-{bundle.key[:16]}"

    def setup(self, worker: Any = None) -> None:
        install(self.bundle)

    def teardown(self, worker: Any = None) -> None:
        _BUNDLES.pop(self.bundle.key, None)
        for key in [k for k in _RUN_CACHES if k[0] == self.bundle.key]:
            _RUN_CACHES.pop(key, None)


def install(bundle: Bundle) -> None:
    """Keep the bundle in this process and its files in the machine's cache."""
    _BUNDLES[bundle.key] = bundle
    for digest in bundle.blobs:
        local_file(bundle, digest)


def content_hash(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:32]


# ---------------------------------------------------------------------------------------------
# the worker's caches (module state: one per worker process)
# ---------------------------------------------------------------------------------------------

_LOCK = threading.Lock()
_FILES: dict[str, Path] = {}                 # content hash -> local file
_HASH_OF: dict[str, str] = {}                # local file -> content hash
_UNZIPPED: dict[str, tuple[Path, list, list]] = {}  # FMU hash -> (extracted dir, library handles, platforms)
_SPECS: dict[str, Any] = {}                  # bundle key -> spec with local paths
_BUNDLES: dict[str, Bundle] = {}             # bundle key -> bundle (installed by BundlePlugin)
_REUSABLE: dict[tuple, bool] = {}            # system structure -> adapters may be reused
_ELIGIBLE: dict[tuple, tuple[str, ...]] = {}  # system structure -> components a kept library may serve
_DECIDED: dict[int, tuple[Any, dict]] = {}   # id(spec) -> (spec, components to reuse and their FMUs)
_RUN_CACHES: dict[tuple, Any] = {}           # (bundle key, experiment overrides) -> cosim.api.RunCache
_LIBRARIES: dict[tuple, Any] = {}            # (binary, FMI major, FMU name) -> cosim.fmi.FmiLibrary kept loaded
STATS = {"extractions": 0, "reused_opens": 0}


def cache_root() -> Path:
    """This machine's cache (shared by the worker processes of one host; files are content-addressed)."""
    root = Path(os.environ.get("COSIM_SWEEP_CACHE") or Path(tempfile.gettempdir()) / f"cosim-sweep-{os.getuid()}")
    root.mkdir(parents=True, exist_ok=True)
    return root


def _write_once(digest: str, suffix: str, data: bytes) -> Path:
    path = cache_root() / "files" / f"{digest}{suffix}"
    if not path.exists() or path.stat().st_size != len(data):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    return path


def local_file(bundle: Bundle, digest: str) -> Path:
    with _LOCK:
        if digest not in _FILES:
            path = _write_once(digest, bundle.suffixes.get(digest, ""), bundle.blobs[digest])
            _FILES[digest] = path
            _HASH_OF[str(path)] = digest
        return _FILES[digest]


def _remove_dead_extractions(folder: Path) -> None:
    """Extractions of worker processes that are gone (``<hash>-<pid>``): each worker leaves its own behind."""
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for entry in entries:
        pid = entry.name.rpartition("-")[2]
        if entry.is_dir() and pid.isdigit() and int(pid) != os.getpid() and not process_alive(int(pid)):
            shutil.rmtree(entry.path, ignore_errors=True)


def _unzipped(info: Any) -> tuple[Path, list[str]]:
    """The FMU's archive extracted once per worker (by content hash), its libraries held loaded; its platforms."""
    from ..fmu import extract_fmu, platforms_in

    digest = _HASH_OF.get(str(info.path)) or content_hash(Path(info.path).read_bytes())
    with _LOCK:
        if digest in _UNZIPPED:
            STATS["reused_opens"] += 1
            return _UNZIPPED[digest][0], _UNZIPPED[digest][2]
        if not _UNZIPPED:   # this process's first: clean up after the workers that are gone
            _remove_dead_extractions(cache_root() / "unzipped")
        target = cache_root() / "unzipped" / f"{digest}-{os.getpid()}"
        shutil.rmtree(target, ignore_errors=True)
        target.mkdir(parents=True)
        extract_fmu(Path(info.path), target)
        handles = []
        for lib in target.glob("binaries/*/*"):
            try:
                handles.append(ctypes.CDLL(str(lib)))
            except OSError:   # another platform's binary
                pass
        _UNZIPPED[digest] = (target, handles, platforms_in(Path(info.path)))
        STATS["extractions"] += 1
        return target, _UNZIPPED[digest][2]


def _cached_load(self: Any) -> None:
    """The adapters' ``_load`` without extraction: the worker's extracted copy, used in place.

    Loading the binary from that copy finds the library already loaded (same file), so it is a
    reference count. No per-run folder: a folder of links into the copy gave each run its own
    resource path but the same resources (links), and creating and removing it per run cost more
    than a tenth of a 12 s run's stepping on a loaded machine; :func:`_kept_terminate` keeps the copy.
    """
    from ..fmi import FmiLibrary
    from ..fmu import binary_entry

    cached, platforms = _unzipped(self.info)
    self._unzip_dir = cached
    entry = binary_entry(self.info, self.identifier)
    key = (str(cached / entry), self.fmi_major, self.info.path.name)
    with _LOCK:
        loaded = _LIBRARIES.get(key)
        if loaded is None:   # kept for the worker's life, never closed: each run takes another_user of it
            loaded = _LIBRARIES[key] = FmiLibrary(cached / entry, self.fmi_major, fmu_name=self.info.path.name,
                                                  entry=entry, platforms=platforms)
    self._lib = loaded.another_user(self.name)
    self.lib.require(self.interface)


def _kept_terminate(self: Any) -> None:
    """The adapter's ``terminate`` without removing its folder (the worker's shared copy)."""
    self._unzip_dir = None
    type(self).terminate(self)


def _reused_adapter(name: str, component: Any, info: Any) -> Any:
    from ..me import AdapterOptions, fmu_adapter

    adapter = fmu_adapter(name, info, AdapterOptions.of(component))
    adapter._load = types.MethodType(_cached_load, adapter)  # type: ignore[method-assign]
    adapter.terminate = types.MethodType(_kept_terminate, adapter)  # type: ignore[method-assign]
    return adapter


def _kept_loaded_ok(component: Any) -> bool:
    """Whether a reusing adapter runs this FMU exactly as a fresh one.

    Not when it declares canBeInstantiatedOnlyOncePerProcess (model data in its library's globals: a
    library kept loaded would carry one run's state into the next), nor when structural parameters size
    its arrays (the adapter is made before a run's values are set, so it would keep the default sizes)."""
    from ..fmu import load_fmu_info, size_holders

    info = load_fmu_info(component.resolve_path())
    md = info.model_description
    return not size_holders(info) and not any(getattr(kind, "canBeInstantiatedOnlyOncePerProcess", False)
                                              for kind in (md.coSimulation, md.modelExchange) if kind is not None)


def _reusable_components(spec: Any) -> tuple[str, ...]:
    """The components a kept library may serve: in-process FMUs without a mapping that run from a kept
    library exactly as from a fresh one, each the only user of its FMU file (instances of one file would
    share its globals, which separate extractions, as `cosim run` makes them, keep apart)."""
    eligible = [n for n, c in spec.components.items() if c.instance is None and not c.isolate and c.mapping is None
                and _kept_loaded_ok(c)]
    paths = [str(spec.components[n].resolve_path()) for n in eligible]
    return tuple(n for n, path in zip(eligible, paths, strict=True) if paths.count(path) == 1)


def _with_reused_fmus(spec: Any) -> Any:
    """The spec with a reusing adapter for each in-process FMU, if that resolves exactly as the plain spec.

    Ready adapters skip the FMU file in validation, so the first time a system's structure is seen
    both are validated and their connections (units, scales) and start values compared; any
    difference (a mapping, a unit only the FMU defines) keeps the plain spec for that system.
    What that decides is kept per spec object too (a study's spec is one object for all its runs).
    """
    known = _DECIDED.get(id(spec))
    if known is None or known[0] is not spec:
        known = _DECIDED[id(spec)] = (spec, _reuse_decision(spec))
    infos = known[1]
    if not infos:
        return spec
    components = dict(spec.components)
    for name, info in infos.items():
        components[name] = replace(spec.components[name], instance=_reused_adapter(name, spec.components[name], info))
    return spec.replace(components=components)


def _reuse_decision(spec: Any) -> dict[str, Any]:
    """The components to give a reusing adapter (with their parsed FMUs); empty: run the plain spec."""
    from ..fmu import load_fmu_info
    from ..system import validate

    if len(_DECIDED) > 64:   # generated systems: a new spec per run
        _DECIDED.clear()
    structure = (tuple((n, str(c.fmu), c.isolate, c.mapping is None, c.instance is None)
                       for n, c in spec.components.items()), tuple(spec.connections))
    if structure not in _ELIGIBLE:
        _ELIGIBLE[structure] = _reusable_components(spec)
    eligible = _ELIGIBLE[structure]
    if not eligible:
        return {}
    infos = {name: load_fmu_info(spec.components[name].resolve_path()) for name in eligible}
    if structure not in _REUSABLE:
        reused = spec.replace(components={**spec.components, **{
            n: replace(spec.components[n], instance=_reused_adapter(n, spec.components[n], infos[n])) for n in eligible}})
        try:
            plain, fast = validate(spec), validate(reused)
            _REUSABLE[structure] = (plain.connections == fast.connections
                                    and dict(plain.start_values) == dict(fast.start_values))
        except CosimError:
            _REUSABLE[structure] = False
    return infos if _REUSABLE[structure] else {}


# ---------------------------------------------------------------------------------------------
# the system of a run
# ---------------------------------------------------------------------------------------------


def _localize(spec: Any, bundle: Bundle, by_path: Mapping[str, str], by_ref: Mapping[str, str]) -> Any:
    """The spec with every shipped file at its place in this worker's cache."""
    from dataclasses import replace

    components = {}
    for name, c in spec.components.items():
        ref = fmu_ref(c)
        digest = by_ref.get(ref) if ref else by_path.get(str(_abs(c.base_dir, c.fmu))) if c.fmu else None
        changes: dict[str, Any] = {}
        if digest:
            changes.update(fmu=str(local_file(bundle, digest)), fmi_version=None)
        if isinstance(c.mapping, str) and (m := by_path.get(str(_abs(c.base_dir, c.mapping)))):
            changes["mapping"] = str(local_file(bundle, m))
        components[name] = replace(c, **changes) if changes else c
    inputs = [replace(t, file=local_file(bundle, by_path[str(t.file)]))
              if t.file is not None and str(t.file) in by_path else t for t in spec.inputs]
    return spec.replace(components=components, inputs=inputs)


def _abs(base: Path, name: str) -> Path:
    p = Path(name).expanduser()
    return (p if p.is_absolute() else Path(base) / p).resolve()


def fmu_ref(component: Any) -> str | None:
    """``builtin:NAME@VERSION`` for a builtin FMU (how generated systems name them), else None."""
    from ..system import BUILTIN_PREFIX
    fmu = component.fmu or ""
    return f"{fmu}@{component.fmi_version or '2.0'}" if fmu.startswith(BUILTIN_PREFIX) else None


def _bundle_spec(bundle: Bundle) -> Any:
    with _LOCK:
        spec = _SPECS.get(bundle.key)
    if spec is None:
        spec = _localize(bundle.spec, bundle, bundle.paths, bundle.refs)
        with _LOCK:
            _SPECS[bundle.key] = spec
    return spec


def split_values(values: Mapping[str, Any]) -> tuple[dict, dict, dict]:
    """(experiment keywords of System.run, generator inputs, component.variable values)."""
    run: dict[str, Any] = {}
    gen: dict[str, Any] = {}
    sets: dict[str, Any] = {}
    for name, value in values.items():
        if name.startswith(EXPERIMENT_PREFIX) and name[len(EXPERIMENT_PREFIX):] in EXPERIMENT_KEYS:
            run[EXPERIMENT_KEYS[name[len(EXPERIMENT_PREFIX):]]] = value
        elif name.startswith(SCENARIO_PREFIX):
            gen[name[len(SCENARIO_PREFIX):]] = value
        else:
            sets[name] = value
    return run, gen, sets


# ---------------------------------------------------------------------------------------------
# one run
# ---------------------------------------------------------------------------------------------

class SteppingPhase:
    """A progress callback that notes the start (0 steps done) and the end of the stepping phase."""

    def __init__(self) -> None:
        self.t0: float | None = None
        self.t1: float | None = None

    def __call__(self, done: int, total: int, elapsed: float) -> None:
        now = time.perf_counter()
        if done == 0 and self.t0 is None:
            self.t0 = now
        if done >= total:
            self.t1 = now

    @property
    def seconds(self) -> float:
        return self.t1 - self.t0 if self.t0 is not None and self.t1 is not None else math.nan


def _execute(system: Any, run_kwargs: dict, out: Path | None, phase: SteppingPhase,
             cache: Any = None) -> tuple[Any, Any]:
    """Run; (Result, sidecar data). The result stays in memory unless ``out`` is given."""
    result = system.run(out=out, progress=phase, cache=cache, **run_kwargs)
    return result, dict(result.meta)


class _Tables:
    """The run's result as each metric function takes it: ``ResultArrays`` for one that asks for arrays
    (``takes_arrays``), when the rows are in memory as floats, else the DataFrame (made once, if asked)."""

    def __init__(self, result: Any) -> None:
        self.result = result
        self.arrays = result.arrays()   # before the DataFrame: it takes over the rows

    def for_metric(self, function: Any) -> Any:
        if self.arrays is not None and takes_arrays(function):
            return self.arrays
        return self.result.df


def _run_cache(bundle: Bundle, run_kwargs: Mapping[str, Any]) -> Any:
    """The worker's ``RunCache`` of a study's system (None for generated systems: a new one per run).

    Its runs differ in values only, so each is validated by its values and steps with the plan of the
    first (``cosim.api.RunCache`` validates afresh whenever anything else differs)."""
    from ..api import RunCache

    if bundle.generator:
        return None
    key = (bundle.key, tuple(sorted(run_kwargs.items())))
    with _LOCK:
        cache = _RUN_CACHES.get(key)
        if cache is None:
            cache = _RUN_CACHES[key] = RunCache()
    return cache


def _error_text(exc: BaseException) -> str:
    text = str(exc).strip()
    first = text.splitlines()[0] if text else ""
    if isinstance(exc, CosimError):
        return "; ".join(text.splitlines()) if text else type(exc).__name__
    return f"{type(exc).__name__}: {first}" if first else type(exc).__name__


def _terminated_text(term: Mapping[str, Any], stop: float | None) -> str:
    """Why a run ended before the experiment's stop time (a terminate request), for the table's error column."""
    return (f"component {term['component']!r} ended the simulation at t={term['time']:.6g} s"
            + (f" of {stop:g} s" if stop is not None else "") + (f" ({term['reason']})" if term.get("reason") else "")
            + "; the metrics cover only the time until then")


def run_point(bundle_key: str, index: int, key: str, values: Mapping[str, Any],
              keep_dir: str | None = None) -> dict[str, Any]:
    """One run of the study: a row of the result table (never raises for a failing run)."""
    from ..api import System

    t0 = time.perf_counter()
    bundle = _BUNDLES.get(bundle_key)
    if bundle is None:
        raise CosimError(f"the study's bundle {bundle_key[:16]} is not installed on this worker")
    row: dict[str, Any] = {"run": index, **values, "status": "ok", "error": ""}
    scratch: Path | None = None
    try:
        all_values = {**bundle.fixed, **values}
        run_kwargs, gen_values, sets = split_values(all_values)
        gen_inputs = {**bundle.generator_inputs, **gen_values}
        if bundle.generator:
            scratch = owned_temp_dir("sweep-gen")
            from ..system import load_system_spec
            spec = _localize(load_system_spec(load_generator(bundle.generator).generate(gen_inputs, scratch)),
                             bundle, {}, bundle.refs)
        else:
            spec = _bundle_spec(bundle)
        if bundle.reuse_fmus:
            spec = _with_reused_fmus(spec)
        system = System(spec)
        for name, value in sets.items():
            system.set(name, value)
        out = Path(keep_dir) / f"run{index:05d}-{key[:12]}" if keep_dir else None
        phase = SteppingPhase()
        result, meta = _execute(system, run_kwargs, out, phase, _run_cache(bundle, run_kwargs))
        tables = _Tables(result)
        row["stepping_time_s"] = phase.seconds
        if meta.get("terminated"):   # complete, but shorter than the study asked: its metrics cover less
            row.update(status="terminated", error=_terminated_text(meta["terminated"], meta.get("stop_time")))
        info = RunInfo(values=dict(values), system_name=bundle.system_name, generator=bundle.generator,
                       generator_inputs=gen_inputs, options=dict(bundle.metric_options), meta=meta)
        t_metrics = time.perf_counter()
        for name in bundle.metrics:
            try:
                function = load_metric(name)
                row.update({k: float(v) for k, v in function(tables.for_metric(function), info).items()})
            except Exception as exc:  # noqa: BLE001 - a metric that fails is this run's error
                raise CosimError(f"metric {name!r}: {_error_text(exc)}") from exc
        row["metrics_time_s"] = time.perf_counter() - t_metrics
    except (CosimError, SimulationError, Exception) as exc:  # noqa: BLE001 - every failure is a row
        row.update(status="failed", error=_error_text(exc))
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
    row.update(wall_time_s=time.perf_counter() - t0, key=key)
    return row


def run_points(bundle_key: str, jobs: list[tuple[int, str, Mapping[str, Any]]],
               keep_dir: str | None = None) -> list[dict[str, Any]]:
    """The rows of a batch of runs ``(index, key, values)``, one after the other (one Dask task)."""
    return [run_point(bundle_key, index, key, values, keep_dir) for index, key, values in jobs]


def warm_up(metrics: list[str]) -> None:
    """Import what every run needs (cosim, fmpy, the metric functions) once, before the first run."""
    import fmpy.fmi2  # noqa: F401
    import fmpy.fmi3  # noqa: F401

    from .. import api  # noqa: F401
    for name in metrics:
        try:
            load_metric(name)
        except CosimError:
            pass   # the run reports it


def worker_stats() -> dict[str, Any]:
    """The cache counters of this worker process (tests, benchmarks)."""
    return {"pid": os.getpid(), "version": __version__, **STATS, "files": len(_FILES), "fmus": len(_UNZIPPED)}
