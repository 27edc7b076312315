"""Observers watch a run without changing it: recorder, progress, real-time pacing, guards.

The master calls every observer in the order given: ``start`` once after initialization (before
the first row), ``rows`` with every block of recorded rows (the row at the start time included),
``progress`` now and then, and ``finish`` exactly once at the end, whether the run completed,
failed, was interrupted or was ended by a component's terminate request. An observer may stop the
run by raising :class:`~cosim.errors.SimulationError` from ``rows`` or ``progress`` (a guard does);
the master then finishes every observer with ``complete = False`` and that error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class RunInfo:
    """What an observer knows before the first row."""

    columns: tuple[str, ...]            # recorded columns, "time" first, then "component.variable"
    integer_columns: frozenset[int]     # indices into ``columns`` of integer/boolean columns
    start_time: float
    step: float                         # base communication step [s]
    n_steps: int
    record_every: int                   # a row every this many base steps
    metadata: dict[str, Any]            # provenance for the sidecar (system, components, step, order, ...)


@dataclass(frozen=True)
class RunOutcome:
    """How a run ended; ``finish`` gets it once."""

    complete: bool
    steps_done: int
    last_time: float
    wall_time_s: float
    error: str | None = None                        # the message of the failure or interruption
    terminated: dict[str, Any] | None = None        # {component, time, reason} of a terminate request
    extra: dict[str, Any] = field(default_factory=dict)   # more sidecar fields (stepping, init_passes, ...)


@runtime_checkable
class Observer(Protocol):
    def start(self, info: RunInfo) -> None:
        """Called once, before the first row."""

    def rows(self, block: np.ndarray) -> None:
        """Recorded rows (shape (n, len(columns)), time first); the array is reused after the call."""

    def progress(self, steps_done: int, n_steps: int, elapsed_s: float) -> None:
        """Called at least every few thousand steps and once at the end."""

    def finish(self, outcome: RunOutcome) -> None:
        """Called exactly once; must not raise."""


class ObserverBase:
    """Convenience base: every hook does nothing."""

    def start(self, info: RunInfo) -> None:
        pass

    def rows(self, block: np.ndarray) -> None:
        pass

    def progress(self, steps_done: int, n_steps: int, elapsed_s: float) -> None:
        pass

    def finish(self, outcome: RunOutcome) -> None:
        pass
