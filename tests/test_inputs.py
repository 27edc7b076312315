"""CSV input tables (cosim.inputs): read exactly as written, or refused with the file, the line and the cause.

A table read wrong is a wrong answer without an error (issue 12: ``time,u`` / ``0,0,5`` gave u = 5 with
exit 0), so every shape or value problem must be a one-line message; every table that is accepted
must give exactly the numbers its text means (checked against Python's own float()).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import CosimError
from cosim.inputs import CsvSource, check_csv_table
from cosim.system import InputTable

ROOT = Path(__file__).resolve().parents[1]


def _table(tmp_path: Path, text: str | bytes, mapping=("u",), **kwargs) -> InputTable:
    path = tmp_path / "in.csv"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return InputTable(file=path, mapping={c: f"f.{c}" for c in mapping}, label="inputs #1 (in.csv)", **kwargs)


def _problems(tmp_path: Path, text: str | bytes, **kwargs) -> list[str]:
    return check_csv_table(_table(tmp_path, text, **kwargs))


BAD = [
    # the case: a decimal comma read as an extra field (pandas took the first as an index)
    ("time,u\n0,0,5\n1,1,5\n", ["line 2 of in.csv has 3 fields but the header has 2", "decimal commas?",
                                "use '.' as decimal separator"]),
    ("time,u\n0,1\n1\n", ["line 3 of in.csv has 1 field but the header has 2", "fill in the missing"]),
    ("time,u\n0,1\n1,2,\n", ["line 3", "3 fields", "a trailing ','?"]),
    ("time,u,\n0,1,\n1,2,\n", ["column 3 of in.csv has no name", "trailing ','"]),
    ("time;u\n0;0,5\n1;1,5\n", ["separated by ';'", "write ',' between fields"]),
    ("time\tu\n0\t1\n1\t2\n", ["separated by a tab"]),
    ("time,u,u\n0,1,2\n1,2,3\n", ["column 'u' appears twice", "columns 2 and 3"]),
    ('time,u\n0,"0,5"\n1,2\n', ["line 2 of in.csv, column 'u': '0,5' is not a number", "decimal comma?"]),
    ("time,u\n0,abc\n1,2\n", ["line 2 of in.csv, column 'u': 'abc' is not a number"]),
    ("time,u\n0,1\n0.5,\n1,3\n", ["line 3 of in.csv, column 'u': the cell is empty"]),
    ("time,u\n0,nan\n1,2\n", ["line 2", "'nan' is not a finite number"]),
    ("time,u\n0,1\n1,-inf\n", ["line 3", "'-inf' is not a finite number"]),
    ("time,u\n0,1e400\n1,2\n", ["'1e400' is too large for a double"]),
    ("time,u\n0,1_000\n1,2\n", ["'1_000' is not a number"]),
    ("time,u\n0,0x10\n1,2\n", ["'0x10' is not a number"]),
    ("time,u\nzero,1\n1,2\n", ["column 'time': 'zero' is not a number"]),
    ("time,u\n0,1\n0.5,2\n0.4,3\n", ["time decreases at line 4 of in.csv (0.5 -> 0.4)", "sort the table"]),
    ("time,u\n0,1\n1,2\n1,3\n1,4\n", ["time 1.0 appears on more than 2 rows", "lines 3-5"]),
    ('time,u\n0,"1\n1,2\n', ["line 2 of in.csv has malformed quoting"]),
    ("time,u\n", ["has a header but no data rows"]),
    ("", ["is empty"]),
    ("\n  \n\n", ["is empty"]),
    (b"time,u\n0,1\x00\x02\x03\n", ["not a text file", "binary data at byte 10"]),
    ("t,u\n0,1\n1,2\n", ["no time column 'time'"]),
    ("time,v\n0,1\n1,2\n", ["column 'u' not in in.csv"]),
]


@pytest.mark.parametrize("text, needles", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_bad_tables_are_one_clear_error(tmp_path, text, needles):
    problems = _problems(tmp_path, text)
    assert len(problems) == 1, problems
    message = problems[0]
    assert "\n" not in message and "np.float64" not in message, message
    assert message.startswith("inputs #1 (in.csv): "), message
    for needle in needles:
        assert needle in message, (needle, message)
    with pytest.raises(CosimError):
        CsvSource(_table(tmp_path, text), ["u"])


def test_several_columns_with_problems_are_all_reported(tmp_path):
    problems = _problems(tmp_path, "time,u,w\n0,a,1\n1,2,b\n", mapping=("u", "w"))
    assert len(problems) == 2 and "column 'u'" in problems[0] and "column 'w'" in problems[1], problems


def test_a_count_of_further_bad_rows(tmp_path):
    [message] = _problems(tmp_path, "time,u\n0,x\n1,y\n2,z\n")
    assert "line 2" in message and "(and 2 more rows)" in message


GOOD = [
    "time,u\n0,1\n1,2\n",
    '"time","u"\n0,"1"\n1,2\n',                  # quoted names and cells
    "time,u\r\n0, 1\r\n1 , 2 \r\n",              # CRLF, blanks around cells
    "\ntime,u\n\n0,1\n  \n1,2\n\n",              # blank lines anywhere
    "time,u,note\n0,1,a\n0.5,2,\"b,c\"\n1,2,\n",  # a text column that is not mapped
    "Time,u\n0,1\n1,2\n",                        # the time column's name in any case
    "time,u\n0,1\n0.5,1\n0.5,3\n1,3\n",          # an event: one time on two rows
    "time,u\n-1e-3,+.5\n1.,5E2\n2,-0.0\n",       # every number syntax
    "\ufefftime,u\n0,1\n1,2\n",                  # a byte-order mark
]


@pytest.mark.parametrize("text", GOOD, ids=[f"good{i}" for i in range(len(GOOD))])
def test_good_tables_read_exactly_as_written(tmp_path, text):
    table = _table(tmp_path, text)
    assert check_csv_table(table) == []
    source = CsvSource(table, ["u"])
    rows = [line for line in text.lstrip("\ufeff").replace("\r", "").split("\n") if line.strip()][1:]
    cells = [[c.strip().strip('"') for c in row.split(",")[:2]] for row in rows]
    assert source.time.tolist() == [float(t) for t, _ in cells]
    assert source.values[:, 0].tolist() == [float(u) for _, u in cells]


def test_every_paper_table_reads_like_pythons_float():
    """The scenario tables (all numeric: the fast path) give exactly float() of each cell."""
    for path in sorted((ROOT / "scenarios" / "systems").glob("*.csv")):
        lines = path.read_text().splitlines()
        names = lines[0].split(",")
        table = InputTable(file=path, mapping={n: f"p.{n}" for n in names[1:]}, label=path.name)
        assert check_csv_table(table) == [], path
        source = CsvSource(table, names[1:])
        expected = np.array([[float(c) for c in line.split(",")] for line in lines[1:]])
        assert np.array_equal(source.time, expected[:, 0]) and np.array_equal(source.values, expected[:, 1:]), path


def test_a_large_table_with_a_mixed_text_column(tmp_path, recwarn):
    """300 000 rows whose unmapped 'note' column turns to text near the end: pandas warned (DtypeWarning)."""
    n = 300_000
    rows = [f"{i * 1e-3!r},{math.sin(i * 1e-3)!r},{i if i < n - 10 else 'x'}" for i in range(n)]
    table = _table(tmp_path, "time,u,note\n" + "\n".join(rows) + "\n")
    assert check_csv_table(table) == []
    source = CsvSource(table, ["u"])
    assert source.values[-1, 0] == math.sin((n - 1) * 1e-3)
    assert not [w for w in recwarn if "DtypeWarning" in type(w.message).__name__], list(recwarn)
