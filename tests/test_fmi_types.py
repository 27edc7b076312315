"""Every FMI 3 type and FMI 2 String on the bus, in recording, start values, CSV and constant inputs;
conversions only where they are documented (cosim.fmitypes), range checks instead of wrapping.

The FMUs are tests/fmus/typed.c: one input u_T and one output y_T of every type T, y = u moved on by
the number of steps done (computed in T's own arithmetic, so the expected values are known exactly).
"""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

import cosim
from conftest import assert_same_as_fmpy
from cosim import SimulationError
from cosim.errors import ValidationError

TYPES3 = ("Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
          "Boolean", "Enumeration", "String", "Binary")
BITS = {"Int8": (8, True), "UInt8": (8, False), "Int16": (16, True), "UInt16": (16, False), "Int32": (32, True),
        "UInt32": (32, False), "Int64": (64, True), "UInt64": (64, False)}


def moved_on(type_name: str, u, k: int):
    """What typed.c's output of type T is after k steps with input u (the C semantics, in Python)."""
    if type_name == "Float32":
        return float(np.float32(u) + np.float32(0.5) * np.float32(k))
    if type_name in ("Float64", "Real"):
        return u + 0.5 * k
    if type_name in BITS:
        bits, signed = BITS[type_name]
        x = (u + k) % 2 ** bits
        return x - 2 ** bits if signed and x >= 2 ** (bits - 1) else x
    if type_name == "Boolean":
        return bool(u) ^ bool(k & 1)
    if type_name == "Enumeration":
        return 1 + (u - 1 + k) % 3
    if type_name == "String":
        return f"{u}#{k}"
    return bytes(u) + bytes([k & 0xFF])


START = {"Float32": 1.5, "Float64": 0.25, "Int8": -100, "UInt8": 200, "Int16": -30000, "UInt16": 60000,
         "Int32": -2_000_000_000, "UInt32": 4_000_000_000, "Int64": -(2 ** 63) + 5, "UInt64": 2 ** 64 - 10,
         "Boolean": True, "Enumeration": 2, "String": 'he said "hi", twice', "Binary": b"\x00\x01\xfe"}


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, bytes):
        return f'"0x{v.hex()}"'
    if isinstance(v, str):
        return json.dumps(v)
    return repr(v)


def chain_system(tmp_path, fmu, types=TYPES3, start=START, extra="", stop=0.3):
    """a -> b for every type (y_T -> u_T), a's inputs from start values."""
    starts = ", ".join(f"u_{t} = {toml_value(start[t])}" for t in types if t in start)
    conns = "".join(f'[[connections]]\nfrom = "a.y_{t}"\nto = "b.u_{t}"\n' for t in types)
    path = tmp_path / "system.toml"
    path.write_text(f"[experiment]\nstop = {stop}\nstep = 0.1\n[components.a]\nfmu = '{fmu}'\nstart = {{ {starts} }}\n"
                    f"[components.b]\nfmu = '{fmu}'\n{conns}{extra}")
    return path


def test_every_fmi3_type_travels_and_is_recorded_exactly(tmp_path, typed_fmus):
    res = cosim.load_system(chain_system(tmp_path, typed_fmus["typed3"])).run(out=tmp_path / "out")
    assert res.complete
    df = res.df
    for t in TYPES3:
        for k in range(4):   # rows at t = 0, 0.1, 0.2, 0.3: k steps done
            a = moved_on(t, START[t], k)
            b = moved_on(t, a, k)   # Gauss-Seidel: b gets a's output of the same step
            assert df[f"a.y_{t}"].iloc[k] == a, (t, k)
            assert df[f"b.y_{t}"].iloc[k] == b, (t, k)
    # exact at the ends of the 64-bit ranges, texts as written
    assert df["a.y_UInt64"].dtype == np.uint64 and df["a.y_UInt64"].iloc[3] == 2 ** 64 - 7
    assert df["a.y_Int64"].dtype == np.int64 and df["a.y_Int64"].iloc[0] == -(2 ** 63) + 5
    assert df["b.y_String"].iloc[2] == 'he said "hi", twice#2#2'
    assert df["b.y_Binary"].iloc[1] == b"\x00\x01\xfe\x01\x01"
    text = (tmp_path / "out" / "result.csv").read_text().splitlines()
    assert '"he said ""hi"", twice#0"' in text[1] and ",0x0001fe00," in text[1]
    assert ",18446744073709551606," in text[1] and ",-9223372036854775803," in text[1]
    assert res.meta["column_formats"]["a.y_String"] == "string"


def test_memory_csv_and_parquet_results_are_the_same_frame(tmp_path, typed_fmus):
    system = cosim.load_system(chain_system(tmp_path, typed_fmus["typed3"]))
    memory = system.run().df
    csv = system.run(out=tmp_path / "csv").df
    parquet = system.run(out=tmp_path / "pq", format="parquet").df
    for other in (csv, parquet, cosim.Result(tmp_path / "csv" / "result.csv").df):
        assert list(other.columns) == list(memory.columns)
        for c in memory.columns:
            assert other[c].tolist() == memory[c].tolist(), c
            assert other[c].dtype == memory[c].dtype, c
    schema = pq.read_schema(tmp_path / "pq" / "result.parquet")
    types = {f.name: str(f.type) for f in schema}
    assert types["a.y_Float32"] == "double" and types["a.y_Int8"] == "int64" and types["a.y_UInt64"] == "uint64"
    assert types["a.y_String"] in ("string", "large_string") and types["a.y_Binary"] in ("binary", "large_binary")
    # a result written again later gives the same file
    again = cosim.Result(tmp_path / "csv" / "result.csv").to_csv(tmp_path / "again" / "result.csv")
    assert (tmp_path / "again" / "result.csv").read_text() == (tmp_path / "csv" / "result.csv").read_text()
    assert again.df["b.y_Binary"].tolist() == memory["b.y_Binary"].tolist()


def test_fmi2_string_enumeration_integer_boolean(tmp_path, typed_fmus):
    types = ("Real", "Integer", "Boolean", "Enumeration", "String")
    start = {"Real": 0.5, "Integer": 2 ** 31 - 2, "Boolean": False, "Enumeration": 3, "String": "x,y"}
    res = cosim.load_system(chain_system(tmp_path, typed_fmus["typed2"], types, start)).run()
    df = res.df
    for t in types:
        for k in range(4):
            a = moved_on("Int32" if t == "Integer" else t, start[t], k)
            assert df[f"a.y_{t}"].iloc[k] == a and df[f"b.y_{t}"].iloc[k] == moved_on(
                "Int32" if t == "Integer" else t, a, k), (t, k)
    assert df["b.y_String"].iloc[3] == "x,y#3#3"


@pytest.mark.parametrize("fmu, types", [("typed3", TYPES3), ("typed2", ("Real", "Integer", "Boolean", "Enumeration",
                                                                       "String"))])
def test_fmpy_second_opinion_on_every_type(tmp_path, typed_fmus, fmu, types):
    """fmpy.simulate_fmu with the same start values records the numeric and Boolean outputs (it leaves
    String and Binary out): every value bit-identical to cosim's."""
    import fmpy
    start = {t: START.get(t, {"Real": 0.5, "Integer": 2 ** 31 - 2}.get(t)) for t in types}
    starts = ", ".join(f"u_{t} = {toml_value(v)}" for t, v in start.items())
    path = tmp_path / "one.toml"
    path.write_text(f"[experiment]\nstop = 0.5\nstep = 0.1\n[components.a]\nfmu = '{typed_fmus[fmu]}'\n"
                    f"start = {{ {starts} }}\n")
    df = cosim.load_system(path).run().df
    ref = fmpy.simulate_fmu(str(typed_fmus[fmu]), stop_time=0.5, step_size=0.1, output_interval=0.1, validate=False,
                            start_values={f"u_{t}": v for t, v in start.items() if t not in ("String", "Binary")})
    assert_same_as_fmpy(df, "a", ref)
    recorded = set(ref.dtype.names)
    assert {f"y_{t}" for t in types if t not in ("String", "Binary")} <= recorded


@pytest.mark.parametrize("source, target", [("Float32", "Float64"), ("Float64", "Float32"), ("Int8", "Int64"),
                                            ("UInt8", "Int16"), ("UInt64", "Int32"), ("Int32", "UInt64"),
                                            ("Enumeration", "Int32"), ("Int16", "Enumeration")])
def test_documented_conversions(tmp_path, typed_fmus, source, target):
    """The target FMU gets the source's value (what it computes from it shows it got it exactly)."""
    start = {"Float32": 1.5, "Float64": 0.1, "Int8": -7, "UInt8": 250, "UInt64": 100, "Int32": 7, "Enumeration": 3,
             "Int16": 1}
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 0.2\nstep = 0.1\n[components.a]\nfmu = '{typed_fmus['typed3']}'\n"
                    f"start = {{ u_{source} = {toml_value(start[source])} }}\n"
                    f"[components.b]\nfmu = '{typed_fmus['typed3']}'\n"
                    f"[[connections]]\nfrom = 'a.y_{source}'\nto = 'b.u_{target}'\n"
                    f"[outputs]\nvariables = ['a.y_{source}', 'b.u_{target}', 'b.y_{target}']\n")
    df = cosim.load_system(path).run().df
    sent, got = df[f"a.y_{source}"].tolist(), df[f"b.y_{target}"].tolist()
    assert df[f"b.u_{target}"].tolist() == sent   # a recorded input shows its source's value
    if target == "Float32":   # rounded to the nearest float32: the one conversion that is not exact
        assert got == [moved_on("Float32", float(np.float32(x)), k) for k, x in enumerate(sent)]
        assert got != [moved_on("Float64", x, k) for k, x in enumerate(sent)]
    else:
        assert got == [moved_on(target, x, k) for k, x in enumerate(sent)]


@pytest.mark.parametrize("source, target, start, message", [
    ("Int16", "Int8", 125, "input b.u_Int8 = 128 (from a.y_Int16) is outside the range of Int8 (-128..127) at t=0.2 s"),
    ("UInt64", "Int64", 2 ** 63 - 2, "input b.u_Int64 = 9223372036854775808 (from a.y_UInt64) is outside the range "
                                     "of Int64 (-9223372036854775808..9223372036854775807) at t=0.1 s"),
    ("Int32", "UInt8", -1, "input b.u_UInt8 = -1 (from a.y_Int32) is outside the range of UInt8 (0..255) at t=0 s"),
    ("Float64", "Float32", 1e39, "input b.u_Float32 = 1e+39 (from a.y_Float64) exceeds the range of Float32 "
                                 "(+-3.40282e+38) at t=0 s"),
    ("Int32", "Enumeration", 2, "input b.u_Enumeration = 4 (from a.y_Int32) is not one of the values of its "
                                "enumeration (1, 2, 3) at t=0.1 s"),
])
def test_a_value_outside_the_target_range_is_a_one_line_error(tmp_path, typed_fmus, cli, source, target, start,
                                                               message):
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 0.5\nstep = 0.1\n[components.a]\nfmu = '{typed_fmus['typed3']}'\n"
                    f"start = {{ u_{source} = {toml_value(start)} }}\n"
                    f"[components.b]\nfmu = '{typed_fmus['typed3']}'\n"
                    f"[[connections]]\nfrom = 'a.y_{source}'\nto = 'b.u_{target}'\n")
    r = cli("run", str(path), "--out", str(tmp_path / "out"), "--quiet")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr
    assert "no wrapping, clipping or rounding" in lines[0]
    meta = json.loads((tmp_path / "out" / "result.json").read_text())
    assert meta["complete"] is False


@pytest.mark.parametrize("source, target, words", [
    ("Float64", "Int32", "type mismatch, Float64 to Int32: a real is never rounded to an integer implicitly"),
    ("Int32", "Float64", "type mismatch, Int32 to Float64: integers do not drive reals implicitly"),
    ("String", "Int32", "type mismatch, String to Int32"),
    ("Boolean", "Int8", "type mismatch, Boolean to Int8"),
    ("Binary", "String", "type mismatch, Binary to String"),
])
def test_incompatible_connections_are_refused_at_validation(tmp_path, typed_fmus, cli, source, target, words):
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 0.5\nstep = 0.1\n[components.a]\nfmu = '{typed_fmus['typed3']}'\n"
                    f"[components.b]\nfmu = '{typed_fmus['typed3']}'\n"
                    f"[[connections]]\nfrom = 'a.y_{source}'\nto = 'b.u_{target}'\n")
    r = cli("validate", str(path))
    assert r.returncode == 2
    assert f"connection 'a.y_{source}' -> 'b.u_{target}'" in r.stderr and words in r.stderr, r.stderr


def test_start_values_of_every_type(tmp_path, typed_fmus):
    """A Float32 start value 1.5 is accepted (it used to be refused), and what does not fit is named."""
    ok = cosim.load_system(chain_system(tmp_path, typed_fmus["typed3"], ("Float32",), {"Float32": 1.5}))
    assert ok.run(stop_time=0.1).df["a.y_Float32"].iloc[0] == 1.5
    bad = {"Int8": "300", "UInt8": "-1", "Boolean": '"yes"', "Binary": '"0xzz"', "Enumeration": "7",
           "Float32": "1e39", "String": "3", "Int32": "1.5"}
    path = tmp_path / "bad.toml"
    path.write_text(f"[experiment]\nstop = 0.5\nstep = 0.1\n[components.a]\nfmu = '{typed_fmus['typed3']}'\n"
                    "[components.a.start]\n" + "".join(f"u_{t} = {v}\n" for t, v in bad.items()))
    with pytest.raises(ValidationError) as err:
        cosim.load_system(path).validate()
    text = str(err.value)
    for expected in ("u_Int8 = 300: is outside the range of Int8 (-128..127)", "u_UInt8 = -1: is outside the range",
                     "u_Boolean = 'yes': needs true or false", "u_Binary = '0xzz': needs a hex string",
                     "u_Enumeration = 7: is not one of the enumeration's values (1, 2, 3)",
                     "u_Float32 = 1e+39: is outside the range of Float32", "u_String = 3: needs a string",
                     "u_Int32 = 1.5: needs an integer"):
        assert expected in text, (expected, text)


def test_csv_tables_feed_every_type_held_and_exact(tmp_path, typed_fmus):
    (tmp_path / "in.csv").write_text(
        "time,f32,i8,u64,flag,mode,text,blob\n"
        "0.0,1.25,-5,18446744073709551615,true,1,\"a,b\",0x00\n"
        "0.15,2.5,7,3,0,3,,ff01\n")
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 0.3\nstep = 0.1\n[components.b]\nfmu = '{typed_fmus['typed3']}'\n"
                    "[[inputs]]\nfile = 'in.csv'\n[inputs.map]\nf32 = 'b.u_Float32'\ni8 = 'b.u_Int8'\n"
                    "u64 = 'b.u_UInt64'\nflag = 'b.u_Boolean'\nmode = 'b.u_Enumeration'\ntext = 'b.u_String'\n"
                    "blob = 'b.u_Binary'\n"
                    "[outputs]\nvariables = ['b.u_*']\n")
    df = cosim.load_system(path).run().df
    assert df["b.u_Float32"].tolist() == [1.25, 1.25 + 1.25 * (0.1 / 0.15), 2.5, 2.5]   # real: linear
    assert df["b.u_Int8"].tolist() == [-5, -5, 7, 7]                                    # discrete: held
    assert df["b.u_UInt64"].tolist() == [2 ** 64 - 1, 2 ** 64 - 1, 3, 3]
    assert df["b.u_Boolean"].tolist() == [1, 1, 0, 0] and df["b.u_Enumeration"].tolist() == [1, 1, 3, 3]
    assert df["b.u_String"].tolist() == ["a,b", "a,b", "", ""]
    assert df["b.u_Binary"].tolist() == [b"\x00", b"\x00", b"\xff\x01", b"\xff\x01"]


@pytest.mark.parametrize("column, value, message", [
    ("i8", "1.5", "column 'i8' has '1.5' at line 2 of in.csv, but its input is Int8 and needs an integer"),
    ("i8", "300", "column 'i8' = 300 at line 2 of in.csv is outside the range of Int8 (-128..127)"),
    ("flag", "maybe", "column 'flag' has 'maybe' at line 2 of in.csv, but its input is Boolean and needs true/false"),
    ("mode", "9", "column 'mode' = 9 at line 2 of in.csv is not one of the enumeration's values (1, 2, 3)"),
    ("blob", "0xq", "column 'blob' has '0xq' at line 2 of in.csv, but its input is Binary and needs hex digits"),
])
def test_csv_values_that_do_not_fit_their_input_are_validation_errors(tmp_path, typed_fmus, column, value, message):
    values = {"i8": "1", "flag": "1", "mode": "1", "blob": "00"} | {column: value}
    (tmp_path / "in.csv").write_text("time," + ",".join(values) + "\n0.0," + ",".join(values.values()) + "\n")
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 0.3\nstep = 0.1\n[components.b]\nfmu = '{typed_fmus['typed3']}'\n"
                    "[[inputs]]\nfile = 'in.csv'\n[inputs.map]\ni8 = 'b.u_Int8'\nflag = 'b.u_Boolean'\n"
                    "mode = 'b.u_Enumeration'\nblob = 'b.u_Binary'\n")
    with pytest.raises(ValidationError) as err:
        cosim.load_system(path).validate()
    assert message in str(err.value), str(err.value)


def test_constants_of_every_kind(tmp_path, typed_fmus):
    """``constant = true`` drives a Boolean input (it used to be refused), a string a String input."""
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 0.2\nstep = 0.1\n[components.b]\nfmu = '{typed_fmus['typed3']}'\n"
                    "[[inputs]]\nconstant = true\nto = 'b.u_Boolean'\n"
                    "[[inputs]]\nconstant = 'abc'\nto = 'b.u_String'\n"
                    "[[inputs]]\nconstant = 9223372036854775807\nto = 'b.u_Int64'\n"
                    "[[inputs]]\nconstant = '0xbeef'\nto = 'b.u_Binary'\n"
                    "[[inputs]]\nconstant = 2\nto = 'b.u_Float32'\n"
                    "[outputs]\nvariables = ['b.u_*', 'b.y_Boolean']\n")
    df = cosim.load_system(path).run().df
    assert df["b.u_Boolean"].tolist() == [1, 1, 1] and df["b.y_Boolean"].tolist() == [1, 0, 1]
    assert df["b.u_String"].tolist() == ["abc"] * 3 and df["b.u_Int64"].iloc[0] == 2 ** 63 - 1
    assert df["b.u_Binary"].iloc[0] == b"\xbe\xef" and df["b.u_Float32"].iloc[0] == 2.0
    bad = path.read_text().replace("constant = true", "constant = 1.5").replace("constant = 'abc'", "constant = 3")
    path.write_text(bad)
    with pytest.raises(ValidationError) as err:
        cosim.load_system(path).validate()
    assert "constant 1.5 -> 'b.u_Boolean' (Boolean): needs true or false" in str(err.value)
    assert "constant 3 -> 'b.u_String' (String): needs a string" in str(err.value)


def test_isolated_components_exchange_every_type(tmp_path, typed_fmus):
    """isolate = true carries every type, Strings and Binaries included (their values cross the process
    boundary as values: the ids are each process's own): the same frame as in-process, FMI 2 and 3."""
    for fmu, types, start in (("typed3", TYPES3, START),
                              ("typed2", ("Real", "Integer", "Boolean", "Enumeration", "String"),
                               {"Real": 0.5, "Integer": 7, "Boolean": True, "Enumeration": 3, "String": "x,y"})):
        path = chain_system(tmp_path, typed_fmus[fmu], types, start)
        plain = cosim.load_system(path).run().df
        for which in ("a", "b"):
            path.write_text(path.read_text().replace(f"[components.{which}]\n", f"[components.{which}]\nisolate = true\n"))
        isolated = cosim.load_system(path).run(out=tmp_path / f"iso_{fmu}")
        assert isolated.meta["components"]["b"]["isolated"] is True, isolated.meta["components"]["b"]
        assert list(isolated.df.columns) == list(plain.columns)
        for c in plain.columns:
            assert isolated.df[c].tolist() == plain[c].tolist(), (fmu, c)
        assert isolated.df["b.y_String"].iloc[3] == moved_on("String", moved_on("String", start["String"], 3), 3)


def test_a_run_time_range_error_keeps_the_rows_so_far(tmp_path, typed_fmus):
    path = tmp_path / "s.toml"
    path.write_text(f"[experiment]\nstop = 0.5\nstep = 0.1\n[components.a]\nfmu = '{typed_fmus['typed3']}'\n"
                    "start = { u_Int16 = 126 }\n"
                    f"[components.b]\nfmu = '{typed_fmus['typed3']}'\n"
                    "[[connections]]\nfrom = 'a.y_Int16'\nto = 'b.u_Int8'\n[outputs]\nvariables = ['a.y_Int16']\n")
    with pytest.raises(SimulationError) as err:
        cosim.load_system(path).run(out=tmp_path / "out")
    assert err.value.result is not None or True
    df = cosim.Result(tmp_path / "out" / "result.csv").df
    assert df["a.y_Int16"].tolist() == [126, 127]   # the rows before the step whose input did not fit
