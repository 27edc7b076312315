"""Parameter studies: many runs of one system on Dask distributed, one table of metrics.

    df = cosim.sweep("system.toml", "study.toml", workers=2, out="out/study")

``sweep(system, study, ...)`` runs a study file's design (grid, list, Latin hypercube, Sobol) and
returns one row per run: the varied values, the metrics, status, error, wall time and run key.
``Session`` keeps a system and a cluster open and evaluates batches of points (a tuning loop's
call). Modules: ``study`` (the file format), ``engine`` (Dask), ``worker`` (one run, FMU cache),
``driver`` (checks, resuming, the table), ``plugins`` (metric and scenario entry points), ``plot``.
"""

from __future__ import annotations

import sys
import types
from pathlib import Path
from typing import Any, Mapping

__all__ = ["sweep", "Session", "Study", "load_study", "study_from_data", "RunInfo", "Engine"]


def _study(study: Any) -> Any:
    from .study import Study, load_study, study_from_data
    if isinstance(study, Study):
        return study
    if isinstance(study, Mapping):
        return study_from_data(study)
    return load_study(study)


def sweep(system: Path | str | None, study: Any, *, workers: int | None = None, scheduler: str | None = None,
          out: Path | str | None = None, keep_results: Path | str | None = None, quiet: bool = True,
          plot: bool = False, retry_failed: bool = False, engine: Any = None) -> Any:
    """Run a study (a file, a parsed dict or a ``Study``) on ``system``; a DataFrame, one row per run.

    ``out``: a directory for ``results.parquet``, ``results.csv`` and the journal that makes a
    re-run skip finished runs (None: nothing is written). ``workers``: local worker processes
    (default one per core); ``scheduler``: join an existing Dask cluster instead; ``engine``: an
    open :class:`Engine` to reuse. Failed runs are rows with status "failed" and their error.
    """
    from .driver import run_study
    return run_study(_study(study), system, workers=workers, scheduler=scheduler, out=out,
                     keep_results=keep_results, quiet=quiet, plot=plot, retry_failed=retry_failed, engine=engine)


class _CallableModule(types.ModuleType):
    """``cosim.sweep`` is this package and, called, the ``sweep`` function: ``cosim.sweep(system, study)``."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return sweep(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule


def __getattr__(name: str) -> Any:   # the heavier parts load on first use
    if name == "Session":
        from .driver import Session
        return Session
    if name == "Engine":
        from .engine import Engine
        return Engine
    if name == "RunInfo":
        from .plugins import RunInfo
        return RunInfo
    if name in ("Study", "load_study", "study_from_data"):
        from . import study as _s
        return getattr(_s, name)
    raise AttributeError(name)
