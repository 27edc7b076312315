"""The Python API: load a system, change a value, run, get a DataFrame — in a few lines.

>>> import cosim
>>> system = cosim.load_system("scenarios/systems/bump_20kmh_active_ds4000.toml")
>>> result = system.set("controller.d_s", 2000.0).run(stop_time=1.0)   # in memory: nothing written
>>> float(result.df.index[-1]), result.complete
(1.0, True)
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterable, Sequence

from .components import Component
from .errors import CosimError, SimulationError
from .master import Execution, PlanStore, ProgressCallback
from .observers import CallbackProgress, Observer
from .results import FORMATS, MemoryWriter, Result, file_writer
from .results.writers import StreamingWriter
from .system import (ComponentSpec, Connection, Experiment, InputTable, Outputs, ResolvedSystem, SystemSpec,
                     can_revalidate, load_system_spec, revalidate, validate)


class System:
    """A system description plus the user's changes; each ``run`` is an independent execution."""

    def __init__(self, spec: SystemSpec) -> None:
        self.spec = spec   # frozen; replace it with a changed copy, e.g. spec.with_outputs(variables=[...])
        self.overrides: dict[str, object] = {}

    @classmethod
    def from_file(cls, path: Path | str) -> "System":
        return cls(load_system_spec(path))

    @classmethod
    def from_components(cls, components: Iterable[Component], connections: Iterable[tuple] = (),
                        *, start: float = 0.0, stop: float = 1.0, step: float = 1e-3,
                        algorithm: str = "gauss-seidel", order: list[str] | None = None,
                        step_multiples: dict[str, int] | None = None,
                        outputs: list[str] | None = None) -> "System":
        """A system of ready component objects (e.g. PythonComponent) without a file."""
        comps = {}
        for c in components:
            comps[c.name] = ComponentSpec(name=c.name, instance=c,
                                          step_multiple=(step_multiples or {}).get(c.name, 1))
        conns = [Connection(*c) if not isinstance(c, Connection) else c for c in connections]
        spec = SystemSpec(experiment=Experiment(start=start, stop=stop, step=step, algorithm=algorithm, order=order),
                          components=comps, connections=conns, outputs=Outputs(variables=outputs or ["*"]))
        return cls(spec)

    def set(self, name: str, value: object) -> "System":
        """Set a parameter or start value, ``"component.variable"``, for the next runs."""
        if "." not in name:
            raise CosimError(f"--set {name}: write it as component.variable=VALUE")
        self.overrides[name] = value
        return self

    def _spec_for_run(self, stop_time: float | None, step: float | None, algorithm: str | None) -> SystemSpec:
        """A new spec with this run's overrides (the loaded spec is frozen and stays as it is)."""
        spec = self.spec
        changes: dict[str, Any] = {k: v for k, v in (("stop", stop_time), ("step", step), ("algorithm", algorithm))
                                   if v is not None}
        if changes:
            changes = {k: v if k == "algorithm" else _number(v) for k, v in changes.items()}
            spec = spec.replace(experiment=replace(spec.experiment, **changes),
                                origins={**spec.origins, **{k: OVERRIDE_FLAGS[k] for k in changes}})
        components = dict(spec.components)
        problems = list(spec.extra_problems)
        for name, value in self.overrides.items():
            comp, var = name.split(".", 1)
            if comp in components:
                c = components[comp]
                components[comp] = replace(c, start={**c.start, var: value},
                                           parameters={k: v for k, v in c.parameters.items() if k != var})
            else:  # validation reports it with suggestions, alongside every other problem
                problems.append(f"--set {name}: unknown component {comp!r}" + _near(comp, list(components)))
        return spec.replace(components=components, extra_problems=problems) if self.overrides else spec

    def validate(self, *, stop_time: float | None = None, step: float | None = None) -> ResolvedSystem:
        return validate(self._spec_for_run(stop_time, step, None))

    def run(self, *, stop_time: float | None = None, step: float | None = None, algorithm: str | None = None,
            out: Path | str | None = None, progress: ProgressCallback | Observer | None = None,
            result_name: str = "result", format: str | None = None,
            observers: Sequence[Observer] = (), cache: RunCache | None = None, keep: bool = False) -> Result:
        """Validate and run.

        ``out``: a directory for ``result.csv`` (or ``.parquet``, by ``format`` or the system's
        ``[outputs] format``) and its ``result.json`` sidecar; None keeps the result in memory and
        writes nothing (``Result.to_csv``/``to_parquet`` write it later). A run that fails raises
        ``SimulationError`` with the rows so far in its ``result``. ``observers``
        (cosim.observers) watch the run besides the result writer, e.g.
        ``cosim.observers.RealTimePacer(1.0)``; ``progress`` is an observer or a plain
        ``callback(steps_done, n_steps, elapsed_s)``. ``cache``: a ``RunCache`` shared by runs of this
        system that differ only in values (a parameter study): they check their values and reuse the
        first run's validation and step plan. ``keep`` (with ``out``): the rows also stay in memory, so
        ``result.df`` is not read back from the file (an equal frame); the file is written as without it.
        """
        spec = self._spec_for_run(stop_time, step, algorithm)
        resolved = cache.resolve(spec) if cache is not None else validate(spec)
        fmt = format or resolved.spec.outputs.format
        if fmt not in FORMATS:
            raise CosimError(f"format {fmt!r}: use one of {', '.join(FORMATS)}")
        writer: MemoryWriter | StreamingWriter
        if out is None:
            writer = MemoryWriter()
        else:
            for suffix in (".csv", ".parquet", ".json"):   # no stale result of any format left behind
                (Path(out) / f"{result_name}{suffix}").unlink(missing_ok=True)
            writer = file_writer(fmt, out, result_name)
        extra: list[Observer] = list(observers)
        memory = MemoryWriter() if keep and out is not None else None
        if memory is not None:
            extra.append(memory)
        if isinstance(progress, Observer):
            extra.append(progress)
        elif progress is not None:
            extra.append(CallbackProgress(progress))
        try:
            Execution(resolved, [writer, *extra], overrides=dict(self.overrides), plans=cache).run()
        except SimulationError as exc:
            exc.result = _result(writer, memory)   # type: ignore[attr-defined]
            raise
        return _result(writer, memory)


def _result(writer: MemoryWriter | StreamingWriter, memory: MemoryWriter | None) -> Result:
    """The writer's Result; with the rows ``memory`` kept of the same run, if any (``System.run(keep=True)``)."""
    result = writer.result()
    return result if memory is None else memory.result(path=result.path, meta=result.meta)


class RunCache(PlanStore):
    """What runs of one system that differ only in parameter and start values share: validation and plan.

    The first run validates and plans; a later one whose spec ``differs_only_in_values`` (and whose
    FMU, table, mapping and interface files are unchanged on disk) checks only its values
    (``cosim.system.revalidate``, the same checks and messages) and steps with the same plan. Any
    other difference validates and plans afresh. A sweep worker keeps one per system.
    """

    def __init__(self) -> None:
        super().__init__()
        self.resolved: ResolvedSystem | None = None
        self._files: tuple[Path, ...] = ()
        self._stamps: tuple = ()
        self.revalidated = 0

    def resolve(self, spec: SystemSpec) -> ResolvedSystem:
        known = self.resolved
        if known is not None and can_revalidate(known, spec) and _stamps(self._files) == self._stamps:
            self.revalidated += 1
            return revalidate(known, spec)
        resolved = validate(spec)
        files = _files_read(resolved)
        self.resolved, self._files, self._stamps = resolved, files, _stamps(files)   # (a plan keeps its own system)
        return resolved


def _files_read(resolved: ResolvedSystem) -> tuple[Path, ...]:
    """Every file the validation read: FMUs, input tables, mapping files and the interfaces they name."""
    from .mapping import _interface_path, load_mapping

    spec = resolved.spec
    paths = [Path(info.path) for info in resolved.infos.values()]
    paths += [Path(t.file) for t in spec.inputs if t.file is not None]
    for c in spec.components.values():
        if c.mapping is None:
            continue
        try:
            mapping = load_mapping(c.mapping, c.base_dir)   # type: ignore[arg-type]
            if mapping.path is not None:
                paths.append(Path(mapping.path))
            if mapping.interface:
                paths.append(_interface_path(mapping.interface, mapping.path.parent if mapping.path else c.base_dir))
        except (CosimError, OSError):
            pass   # validated a moment ago; if it fails now, its stamp below differs anyway
    return tuple(paths)


def _stamps(paths: tuple[Path, ...]) -> tuple:
    """(size, mtime) of each file, (-1, -1) for one that is gone."""
    stamps = []
    for path in paths:
        try:
            st = path.stat()
            stamps.append((st.st_size, st.st_mtime_ns))
        except OSError:
            stamps.append((-1, -1))
    return tuple(stamps)


#: how messages name an experiment value that came from an override (the CLI options of the same name)
OVERRIDE_FLAGS = {"stop": "--stop-time", "step": "--step", "algorithm": "--algorithm"}


def _number(value: object) -> float:
    """An override as a float; what is not a number stays NaN for validation to report."""
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        return math.nan


def _near(name: str, options: list[str]) -> str:
    import difflib
    near = difflib.get_close_matches(name, options, n=1)
    return f"; did you mean {near[0]!r}?" if near else ""


def load_system(path: Path | str) -> System:
    """Read a TOML system file (see README, "System file")."""
    return System.from_file(path)


def run(path: Path | str, **kwargs) -> Result:
    """Load and run a system file in one call; keyword arguments as for ``System.run``."""
    return load_system(path).run(**kwargs)


__all__ = ["System", "load_system", "run", "Result", "InputTable"]
