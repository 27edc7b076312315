"""Earlier names of the result classes, kept for callers of earlier versions.

The writers live in :mod:`cosim.results` (CSV, Parquet, memory; observers of the run). Here:
``CsvResultObserver`` (a ``CsvWriter`` that removes an old result when it is created, so a run
that fails before its first row leaves none, and offers ``result`` after ``finish``),
``Result``, ``read_result_csv`` and ``write_json_atomic``.
"""

from __future__ import annotations

from pathlib import Path

from .observers import RunOutcome
from .results.result import Result, read_result_csv
from .results.writers import CsvWriter, write_json_atomic

__all__ = ["CsvResultObserver", "Result", "read_result_csv", "write_json_atomic"]


class CsvResultObserver(CsvWriter):
    """``result.csv`` + sidecar at ``csv_path``; ``result`` is the run's Result after ``finish``."""

    def __init__(self, csv_path: Path | str) -> None:
        super().__init__(csv_path)
        self.csv_path = self.path
        # an attribute over the base's method, as in earlier versions (this module is that compatibility)
        self.result: Result | None = None  # type: ignore[assignment]
        for old in (self.path.with_suffix(".json"), self.path):
            old.unlink(missing_ok=True)

    def finish(self, outcome: RunOutcome) -> None:
        super().finish(outcome)
        self.result = CsvWriter.result(self)   # an attribute here, as in earlier versions
