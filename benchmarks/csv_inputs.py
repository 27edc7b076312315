"""Cost of reading CSV input tables strictly (cosim.inputs) against a plain ``pandas.read_csv``.

    python benchmarks/csv_inputs.py [--rows 1000000] [--repeat 3]

The strict reader checks every row's field count and every mapped cell (see cosim/inputs.py); an
all-numeric table takes pandas' C parser after the checks. Timed: the asphalt scenario's table
(17 501 rows, 5 columns) and a synthetic table of ``--rows`` rows, each checked and read as a run
does (``check_csv_table`` at validation, then ``CsvSource``, which finds the table in the reader's
one-entry cache). Not a test: the numbers depend on the machine
and its load; the best of ``--repeat`` runs is printed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import cosim.inputs  # noqa: E402
from cosim.inputs import CsvSource, check_csv_table  # noqa: E402
from cosim.system import InputTable  # noqa: E402


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def measure(path: Path, repeat: int) -> tuple[float, float]:
    names = path.read_text().split("\n", 1)[0].split(",")
    table = InputTable(file=path, mapping={n: f"c.{n}" for n in names[1:]}, label=path.name)

    def strict() -> None:   # validation reads the file, the run finds it in the reader's cache
        cosim.inputs._cache.clear()
        assert check_csv_table(table) == []
        CsvSource(table, names[1:])
    return best(strict, repeat), best(lambda: pd.read_csv(path), repeat)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        synthetic = Path(tmp) / "synthetic.csv"
        t = np.arange(args.rows) * 1e-3
        pd.DataFrame({"time": t, "a": np.sin(t), "b": np.cos(t), "c": t * t}).to_csv(synthetic, index=False)
        for label, path in (("asphalt_85kmh_inputs.csv", ROOT / "scenarios/systems/asphalt_85kmh_inputs.csv"),
                            (f"synthetic, {args.rows} rows x 4", synthetic)):
            strict, plain = measure(path, args.repeat)
            print(f"{label:32s} strict check + read {strict * 1e3:8.1f} ms   pandas.read_csv {plain * 1e3:8.1f} ms"
                  f"   ratio {strict / plain:4.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
