"""The lenient CSV reader: every format we meet from other tools, and every clear error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.compare import compare_results
from cosim.csvread import normalize_name, read_csv
from cosim.errors import CosimError

DATA = Path(__file__).parent / "data" / "compare"
LAG_Y = [0.0, 0.0951625819640404, 0.181269246922018, 0.259181779318282]


def test_our_own_format():
    frame = read_csv(DATA / "ours.csv")
    assert list(frame.columns) == ["time", "lag.u", "lag.y"]
    assert frame["lag.y"].tolist() == LAG_Y  # round-trip exact


def test_libcosim_format():
    frame = read_csv(DATA / "libcosim.csv")
    # Time -> time, StepCount dropped, "[Real]" suffixes stripped, ", " separators, trailing ", "
    assert list(frame.columns) == ["time", "lag.u", "lag.y", "lag.n", "lag.on"]
    assert frame["lag.y"].tolist() == LAG_Y
    assert frame["lag.on"].tolist() == [0.0, 1.0, 1.0, 1.0]
    assert frame.attrs["suffixes"]["lag.y"] == "[Real]"


def test_fmpy_format_from_a_file():
    frame = read_csv(DATA / "fmpy.csv")
    assert list(frame.columns) == ["time", "lag.u", "lag.y", "lag.on"]
    assert frame["lag.on"].tolist() == [0.0, 1.0, 1.0, 1.0]


def test_fmpy_write_csv_round_trip(tmp_path):
    from fmpy.util import write_csv
    result = np.zeros(5, dtype=[("time", float), ("lag.y", float), ("lag.n", np.int32),
                                ("lag.on", np.bool_)])
    result["time"] = np.linspace(0, 0.4, 5)
    result["lag.y"] = np.exp(-result["time"]) / 3
    result["lag.n"] = np.arange(5)
    result["lag.on"] = [False, True, True, False, True]
    write_csv(tmp_path / "fmpy.csv", result)
    frame = read_csv(tmp_path / "fmpy.csv")
    assert list(frame.columns) == ["time", "lag.y", "lag.n", "lag.on"]
    assert np.array_equal(frame["lag.y"].to_numpy(), result["lag.y"])
    assert frame["lag.on"].tolist() == [0, 1, 1, 0, 1]


def test_semicolons_comments_units_and_array_index():
    frame = read_csv(DATA / "semicolon_units.csv")
    assert list(frame.columns) == ["time", "lag.u", "lag.y", "body.r[1]"]


def test_time_not_first_is_moved_first(tmp_path):
    path = tmp_path / "late_time.csv"
    path.write_text("a.x,Time\n1,0\n2,0.5\n")
    frame = read_csv(path)
    assert list(frame.columns) == ["time", "a.x"] and frame["time"].tolist() == [0.0, 0.5]


def test_name_map(tmp_path):
    frame = read_csv(DATA / "libcosim.csv", name_map={"lag.y": "filter.y", "absent": "x"})
    assert "filter.y" in frame.columns and "lag.y" not in frame.columns
    with pytest.raises(CosimError, match="already exists"):
        read_csv(DATA / "libcosim.csv", name_map={"lag.y": "lag.u"})


def test_all_formats_compare_equal():
    ours = DATA / "ours.csv"
    for other in ("libcosim.csv", "fmpy.csv", "semicolon_units.csv"):
        report = compare_results(DATA / other, ours, value_margin=0.0, abs_margin=0.0,
                                 rel_time_margin=0.0)
        assert report.passed, report.failure_message()


@pytest.mark.parametrize("raw, name", [
    ('"time"', "time"), ("  Time ", "Time"), ("x [REAL]", "x"), ('"x [Integer]"', "x"),
    ("z [m]", "z"), ("v (m/s)", "v"), ("r[1]", "r[1]"), ("a.b.c", "a.b.c"), ("'q'", "q"),
])
def test_normalize_name(raw, name):
    assert normalize_name(raw) == name


@pytest.mark.parametrize("file, pattern", [
    ("empty.csv", r"file is empty"),
    ("header_only.csv", r"header but no data rows"),
    ("headerless.csv", r":1: the first row is numbers, not column names; add a header row"),
    ("no_time.csv", r"no time column \(found: u, y\); name the time column 'time'"),
    ("non_numeric.csv", r":3: column 'lag.y' has 'oops', which is not a number"),
    ("backwards.csv", r":4: time goes backwards \(0.2 -> 0.1\)"),
])
def test_clear_errors(file, pattern):
    with pytest.raises(CosimError, match=pattern) as info:
        read_csv(DATA / file)
    assert "\n" not in str(info.value)  # one line
    assert str(DATA / file) in str(info.value)  # names the file


def test_missing_file(tmp_path):
    with pytest.raises(CosimError, match="file not found"):
        read_csv(tmp_path / "nope.csv")


def test_whitespace_only_file_is_empty(tmp_path):
    path = tmp_path / "blank.csv"
    path.write_text("\n  \n\n")
    with pytest.raises(CosimError, match="empty"):
        read_csv(path)


def test_row_length_mismatch(tmp_path):
    path = tmp_path / "ragged.csv"
    path.write_text("time,a,b\n0,1,2\n0.1,1\n")
    with pytest.raises(CosimError):
        read_csv(path)


def test_duplicate_names_after_normalising(tmp_path):
    path = tmp_path / "dup.csv"
    path.write_text('time,x [REAL],"x"\n0,1,2\n')
    with pytest.raises(CosimError, match="more than once"):
        read_csv(path)


def test_array_cells_are_explained(tmp_path):
    path = tmp_path / "array.csv"
    path.write_text('"time","v"\n0.0,1 2 3\n')
    with pytest.raises(CosimError, match="array-valued"):
        read_csv(path)


def test_nan_cells_are_kept_as_nan(tmp_path):
    path = tmp_path / "nan.csv"
    path.write_text("time,x\n0,1\n0.1,nan\n0.2,\n")
    frame = read_csv(path)
    assert np.isnan(frame["x"].iloc[1]) and np.isnan(frame["x"].iloc[2])


def test_decimal_comma_with_semicolons(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_text("Time;lag.y\n0,0;0,5\n0,1;1,25\n0,2;True\n")
    frame = read_csv(path)
    assert frame["time"].tolist() == [0.0, 0.1, 0.2] and frame["lag.y"].tolist() == [0.5, 1.25, 1.0]
    path.write_text("Time;lag.y\n0,0;0,5\n0,1;1,25\n")
    assert read_csv(path)["lag.y"].tolist() == [0.5, 1.25]


def test_whitespace_separated(tmp_path):
    path = tmp_path / "spaces.txt"
    path.write_text("time  a.x   b.y\n0.0  1.0  2.0\n0.5  1.5  2.5\n")
    frame = read_csv(path)
    assert list(frame.columns) == ["time", "a.x", "b.y"] and frame["b.y"].tolist() == [2.0, 2.5]
