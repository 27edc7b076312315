"""Candidates for writing result CSVs, side by side on the same rows: speed, same text as repr, bit-exact.

    python benchmarks/csv_formatters.py      # polars is measured if installed (not a dependency)

Rows: the class-A asphalt run (35 001 rows x 72 columns, kept in memory). Each candidate turns
the whole block into CSV text in memory (no disk); reported: ns per value (best of 3, process CPU
time and wall time), whether the text equals Python's ``repr`` output byte for byte (today's
format, the byte-comparisons of results rely on it) and whether every value reads back
bit-exactly.
"""

from __future__ import annotations

import io
import resource
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SYSTEM = ROOT / "scenarios" / "systems" / "asphalt_85kmh_active_ds4000.toml"


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def candidates(columns: list[str]):
    from cosim.results.csvformat import RowFormatter, python_rows

    fmt = RowFormatter(len(columns))
    yield "Python repr (cosim before)", lambda a: python_rows(a)
    yield "cosim compiled (csvfmt.c)", lambda a: bytes(fmt(a))
    import pyarrow as pa
    import pyarrow.csv as pcsv

    def arrow(a: np.ndarray) -> bytes:
        table = pa.Table.from_arrays([pa.array(np.ascontiguousarray(a[:, j])) for j in range(a.shape[1])],
                                     names=columns)
        buf = io.BytesIO()
        pcsv.write_csv(table, buf, pcsv.WriteOptions(include_header=False, quoting_style="none"))
        return buf.getvalue()
    yield f"pyarrow {pa.__version__} write_csv", arrow
    try:
        import polars as pl
    except ImportError:
        return

    def polars(a: np.ndarray) -> bytes:
        return pl.DataFrame(a, schema=columns, orient="row").write_csv(include_header=False).encode()
    yield f"polars {pl.__version__} write_csv", polars


def _round_trips(a: np.ndarray, text: bytes) -> bool:
    back = np.array([[float(x) for x in line.split(b",")] for line in text.splitlines()])
    return back.shape == a.shape and bool(np.all((back.view(np.uint64) == a.view(np.uint64)) |
                                                  (np.isnan(a) & np.isnan(back))))


def main() -> None:
    import cosim

    result = cosim.load_system(SYSTEM).run()
    a = np.ascontiguousarray(np.column_stack([result.df.index.to_numpy(), result.df.to_numpy(np.float64)]))
    columns = ["time", *result.df.columns]
    reference = None
    print(f"{a.shape[0]} rows x {a.shape[1]} columns ({a.size} values)")
    print(f"  {'candidate':30s} {'ns/value CPU':>13s} {'ns/value wall':>14s} {'= repr':>7s} {'bit-exact':>10s}")
    for name, fn in candidates(columns):
        best_cpu = best_wall = float("inf")
        for _ in range(3):
            c0, t0 = _cpu(), time.perf_counter()
            text = fn(a)
            best_wall = min(best_wall, time.perf_counter() - t0)
            best_cpu = min(best_cpu, _cpu() - c0)
        reference = text if reference is None else reference
        print(f"  {name:30s} {1e9 * best_cpu / a.size:13.0f} {1e9 * best_wall / a.size:14.0f} "
              f"{'yes' if text == reference else 'no':>7s} {'yes' if _round_trips(a, text) else 'NO':>10s}")


if __name__ == "__main__":
    main()
