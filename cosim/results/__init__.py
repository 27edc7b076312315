"""Run results: writers (observers) for CSV, Parquet and memory, and ``Result``.

``FORMATS`` is the one list of file formats (``[outputs] format``, ``cosim run --format``).
Everything else is imported on first use, so ``import cosim.results`` stays cheap.
"""

from __future__ import annotations

from typing import Any

FORMATS = ("csv", "parquet")

_LAZY = {
    "Result": "result", "ResultArrays": "result", "read_result_csv": "result", "read_result_parquet": "result", "frame": "result",
    "CsvWriter": "writers", "ParquetWriter": "writers", "MemoryWriter": "writers", "StreamingWriter": "writers",
    "file_writer": "writers", "write_json_atomic": "writers", "RowFormatter": "csvformat",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["FORMATS", *_LAZY]
