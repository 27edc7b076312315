"""One run's result: the arrays (in memory) or the file on disk (CSV or Parquet), and its sidecar.

``Result.df`` is a pandas DataFrame indexed by ``time`` with ``component.variable`` columns; an
in-memory result and the same run read back from its CSV or Parquet file give equal frames
(integer and boolean columns as int64). pandas, pyarrow and matplotlib are imported only when a
method needs them.
"""

from __future__ import annotations

import fnmatch
import functools
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from .csvformat import INT_LIMIT

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure


class Result:
    """A run's result; ``path`` is its file (None for an in-memory result), ``meta`` its sidecar."""

    def __init__(self, path: Path | str | None = None, meta: dict | None = None, *,
                 columns: list[str] | None = None, data: np.ndarray | None = None,
                 integer_columns: Iterable[int] = (), formats: Sequence[str] = (), texts: Any = None) -> None:
        self.path = Path(path) if path is not None else None
        self.sidecar_path = self.path.with_suffix(".json") if self.path is not None else None
        if meta is None and self.sidecar_path is not None and self.sidecar_path.exists():
            meta = json.loads(self.sidecar_path.read_text())
        self.meta: dict[str, Any] = meta or {}
        self._columns = list(columns) if columns is not None else None
        self._data = data
        self._integer_columns = frozenset(integer_columns)
        self._formats = tuple(formats)
        self._texts = texts
        self._df: pd.DataFrame | None = None

    # -- what it is -----------------------------------------------------------------------------
    @property
    def csv_path(self) -> Path | None:
        """The result file (kept under this name for callers of earlier versions; may be Parquet)."""
        return self.path

    @property
    def in_memory(self) -> bool:
        return self.path is None

    @property
    def complete(self) -> bool:
        return bool(self.meta.get("complete", False))

    @property
    def columns(self) -> list[str]:
        """``time`` first, then ``component.variable``."""
        if self._columns is None:
            self._columns = ["time", *self.df.columns]
        return self._columns

    # -- the data -------------------------------------------------------------------------------
    @property
    def df(self) -> "pd.DataFrame":
        """DataFrame indexed by ``time``; columns ``component.variable``."""
        if self._df is None:
            if self._data is not None:
                self._df = frame(self._columns or [], self._data, self._integer_columns, self._formats, self._texts)
                if column_major(self._data) and not typed(self._formats):   # frame() used the rows in place
                    self._data = None   # the frame holds the rows now: a change to it must not desync a copy
            elif self.path is not None and self.path.suffix == ".parquet":
                self._df = read_result_parquet(self.path, self.meta.get("column_formats"))
            elif self.path is not None:
                self._df = read_result_csv(self.path, self.meta.get("column_formats"))
            else:
                raise ValueError("this result holds no data")
        return self._df

    def to_pandas(self) -> "pd.DataFrame":
        return self.df

    def arrays(self) -> "ResultArrays | None":
        """The time and the columns as float arrays, views of the in-memory rows (no DataFrame made): what a
        metric function that asks for arrays gets in a sweep. None when the rows are not there as floats
        (a result on disk, one whose DataFrame was made from them, Int64/UInt64 or String/Binary columns)."""
        data, columns = self._data, self._columns
        if data is None or columns is None or typed(self._formats) or data.ndim != 2 or data.shape[1] != len(columns):
            return None
        return ResultArrays(data[:, 0], columns[1:], data[:, 1:])

    def __getitem__(self, name: str) -> "pd.Series":
        return self.df[name]

    def _arrays(self) -> tuple[list[str], np.ndarray, frozenset[int], tuple[str, ...], Any]:
        """Columns, rows (as writers take them), integer columns, column formats, text table."""
        if self._data is not None and self._columns is not None:
            stored = self._formats or tuple("int" if i in self._integer_columns else "real"
                                            for i in range(len(self._columns)))
            return self._columns, self._data, self._integer_columns, stored, self._texts
        from ..fmitypes import TextTable
        df = self.df
        given = self.meta.get("column_formats") or {}
        texts = TextTable()
        cols, arrays = ["time"], [df.index.to_numpy(np.float64)]
        formats: list[str] = ["real"]
        for c in df.columns:
            fmt = given.get(c) or ("int" if df[c].dtype.kind in "iub" else "real")
            cols.append(c)
            formats.append(fmt)
            arrays.append(_stored(df[c], fmt, texts))
        data = np.column_stack(arrays) if arrays else np.zeros((0, 1))
        ints = frozenset(i for i, f in enumerate(formats) if f in ("int", "int64", "uint64"))
        return cols, data, ints, tuple(formats), texts

    # -- writing it -----------------------------------------------------------------------------
    def to_csv(self, path: Path | str) -> "Result":
        """Write the CSV (same text as a run writing it) and its sidecar; the Result of that file."""
        return self._write(path, "csv")

    def to_parquet(self, path: Path | str) -> "Result":
        """Write the Parquet file and its sidecar; the Result of that file."""
        return self._write(path, "parquet")

    def _write(self, path: Path | str, fmt: str) -> "Result":
        from ..observers import RunInfo, RunOutcome
        from .writers import WRITERS

        columns, data, ints, formats, texts = self._arrays()
        meta = {k: v for k, v in self.meta.items()
                if k not in ("tool", "version", "python", "platform", "created", "result", "format", "columns",
                             "complete", "rows", "error", "write_error", "terminated", "steps_done", "last_time",
                             "wall_time_s", "column_formats")}
        writer = WRITERS[fmt](path)
        info = RunInfo(columns=tuple(columns), integer_columns=ints, start_time=float(data[0, 0]) if len(data) else 0.0,
                       step=float(self.meta.get("step", 0.0)), n_steps=int(self.meta.get("n_steps", 0)),
                       record_every=int(self.meta.get("record_every", 1)), metadata=meta, column_formats=formats,
                       texts=texts)
        outcome = RunOutcome(complete=self.complete, steps_done=int(self.meta.get("steps_done", 0)),
                             last_time=float(self.meta.get("last_time", data[-1, 0] if len(data) else 0.0)),
                             wall_time_s=float(self.meta.get("wall_time_s", 0.0)), error=self.meta.get("error"),
                             terminated=self.meta.get("terminated"))
        writer.start(info)
        try:
            writer.rows(data)
        finally:
            writer.finish(outcome)
        if writer.meta.get("write_error"):
            raise OSError(f"writing {writer.path} failed: {writer.meta['write_error']}")
        return writer.result()

    # -- looking at it --------------------------------------------------------------------------
    def plot(self, signals: str | Iterable[str] = "*", *, path: Path | str | None = None,
             title: str | None = None) -> "Figure":
        """One panel per signal (names or globs) over time; saved to ``path`` if given."""
        from matplotlib.figure import Figure

        df = self.df
        patterns = [signals] if isinstance(signals, str) else list(signals)
        names: list[str] = []
        for p in patterns:
            matched = [c for c in df.columns if fnmatch.fnmatchcase(c, p)] if any(ch in p for ch in "*?[") else [p]
            if not matched or any(m not in df.columns for m in matched):
                raise KeyError(f"no recorded signal {p!r}; recorded: {', '.join(df.columns[:8])}"
                               + (", ..." if len(df.columns) > 8 else ""))
            names += [m for m in matched if m not in names]
        fig = Figure(figsize=(8, 1.8 + 1.6 * len(names)), layout="constrained")
        axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
        for ax, name in zip(axes, names, strict=True):
            ax.plot(df.index, df[name], lw=0.8)
            ax.set_ylabel(name, fontsize=8)
            ax.grid(True, alpha=0.3)
        axes[-1].set_xlabel("time [s]")
        if title or self.path is not None:
            fig.suptitle(title or str(self.path), fontsize=9)
        if path is not None:
            fig.savefig(path, dpi=110)
        return fig

    def __repr__(self) -> str:
        state = "complete" if self.complete else "INCOMPLETE"
        where = "in memory" if self.path is None else str(self.path)
        return f"<Result {where} {state}, {self.meta.get('rows', '?')} rows>"


class ResultArrays:
    """A result as numpy arrays: ``time``, the column ``names`` (``component.variable``) and ``values``
    (rows x columns, float64; integer and boolean columns hold their values as floats).

    What ``Result.df`` would hold, without pandas: a parameter study's metric function reads some
    thirty columns of each run, and making the run's DataFrame cost more than reading them.
    """

    __slots__ = ("time", "names", "values", "_index")

    def __init__(self, time: np.ndarray, names: Sequence[str], values: np.ndarray) -> None:
        self.time = time
        self.names = list(names)
        self.values = values
        self._index: dict[str, int] | None = None

    def __contains__(self, name: object) -> bool:
        return name in self.index

    def __len__(self) -> int:
        return len(self.time)

    @property
    def index(self) -> dict[str, int]:
        """Column name -> position in ``values``."""
        if self._index is None:
            self._index = {n: i for i, n in enumerate(self.names)}
        return self._index

    def column(self, name: str) -> np.ndarray:
        """One column (a view); KeyError naming the column if there is none of that name."""
        return self.values[:, self.index[name]]

    def columns(self) -> dict[str, np.ndarray]:
        """Every column by name (views)."""
        return dict(zip(self.names, self.values.T, strict=True))


def column_major(data: np.ndarray) -> bool:
    """Rows stored column by column (the MemoryWriter's): ``frame`` makes its DataFrame of them without a copy."""
    return data.ndim == 2 and data.strides[0] == data.itemsize


def typed(formats: Sequence[str]) -> bool:
    """Columns other than real and int (Int64/UInt64 bits, String/Binary ids): ``frame`` goes column by column."""
    return bool(formats) and any(f not in ("real", "int") for f in formats[1:])


def frame(columns: list[str], data: np.ndarray, integer_columns: Iterable[int] = (), formats: Sequence[str] = (),
          texts: Any = None) -> "pd.DataFrame":
    """The DataFrame a CSV of these rows reads back as: integer columns int64 where they print as integers,
    Int64 / UInt64 columns int64 / uint64, String columns str, Binary columns bytes."""
    import pandas as pd

    names = columns[1:]
    index = pd.Index(np.array(data[:, 0], dtype=np.float64), name=columns[0] if columns else "time")
    if typed(formats):
        return _typed_frame(columns, data, set(integer_columns), formats, texts, index)
    # one float block with contiguous columns, then the integer columns in place: a dict of column
    # copies that pandas stacks again cost ~3x more per run of a sweep. Rows kept column-major (the
    # MemoryWriter's) are used as they are, without a copy; row-major rows are copied once.
    values = np.asarray(data[:, 1:], dtype=np.float64)
    if not column_major(values):
        values = np.asfortranarray(values)
    df = pd.DataFrame(values, columns=_column_index(tuple(names)).view(), index=index, copy=False)
    for i in sorted(integer_columns):
        col = data[:, i]
        if 0 < i < data.shape[1] and np.all(np.abs(col) < INT_LIMIT):
            df.isetitem(i - 1, np.trunc(col).astype(np.int64))
    return df


@functools.lru_cache(maxsize=64)
def _column_index(names: tuple[str, ...]) -> "pd.Index":
    """The columns as a pandas Index, made once per set of names: building one (an Arrow string array) cost
    ~0.5 ms of each run's end. Each frame gets a view of it (its own ``name``; the labels are immutable)."""
    import pandas as pd

    return pd.Index(list(names))


def _typed_frame(columns: list[str], data: np.ndarray, ints: set[int], formats: Sequence[str], texts: Any,
                 index: "pd.Index") -> "pd.DataFrame":
    """``frame`` for rows with Int64/UInt64 bits or String/Binary ids: column by column."""
    import pandas as pd

    values: dict[str, Any] = {}
    for i, name in enumerate(columns[1:], start=1):
        col = data[:, i]
        fmt = formats[i]
        if fmt in ("int64", "uint64"):
            values[name] = np.ascontiguousarray(col).view(np.int64 if fmt == "int64" else np.uint64).copy()
        elif fmt == "string":
            values[name] = pd.array([str(texts[int(x)]) for x in col], dtype=str)
        elif fmt == "binary":
            values[name] = np.array([bytes(texts[int(x)]) for x in col] + [None], dtype=object)[:-1]
        elif i in ints and np.all(np.abs(col) < INT_LIMIT):
            values[name] = np.trunc(col).astype(np.int64)
        else:
            values[name] = np.array(col, dtype=np.float64)
    df = pd.DataFrame(values, index=index)
    return df


def _stored(series: "pd.Series", fmt: str, texts: Any) -> np.ndarray:
    """A DataFrame column as the rows store it (the inverse of ``frame``)."""
    from ..fmitypes import cell
    if fmt in ("int64", "uint64", "string", "binary"):
        return np.array([cell(fmt, v, texts) for v in series.tolist()], np.float64)
    return series.to_numpy(np.float64)


def _sidecar_formats(path: Path | str) -> dict[str, str]:
    sidecar = Path(path).with_suffix(".json")
    try:
        return dict(json.loads(sidecar.read_text()).get("column_formats") or {})
    except (OSError, ValueError, AttributeError):
        return {}


def _typed(df: "pd.DataFrame", formats: dict[str, str]) -> "pd.DataFrame":
    """Columns as ``frame`` makes them, whatever the reader inferred (String "12" stays text)."""
    for name, fmt in formats.items():
        if name not in df.columns:
            continue
        if fmt == "int64":
            df[name] = df[name].astype(np.int64)
        elif fmt == "uint64":
            df[name] = np.array([int(v) for v in df[name].tolist()], np.uint64)
        elif fmt == "string":
            df[name] = df[name].astype(str)
        elif fmt == "binary":
            values = [v if isinstance(v, bytes) else bytes.fromhex(str(v)[2:]) for v in df[name].tolist()]
            df[name] = np.array(values + [None], dtype=object)[:-1]
    return df


def read_result_csv(path: Path | str, formats: dict[str, str] | None = None) -> "pd.DataFrame":
    """A result CSV as a DataFrame; the column formats (from the sidecar, if not given) type the columns
    that are not floats."""
    import pandas as pd

    formats = _sidecar_formats(path) if formats is None else formats
    kwargs: dict[str, Any] = {}
    text = [c for c, f in formats.items() if f in ("string", "binary", "uint64")]
    if text:   # texts as written (an empty String is not a missing value); floats still read "nan"
        header = pd.read_csv(path, nrows=0).columns
        kwargs = {"dtype": {c: str for c in text}, "keep_default_na": False,
                  "na_values": {c: ["nan"] for c in header if c not in text}}
    if int(pd.__version__.split(".")[0]) >= 3:   # pandas 3 parses floats round-trip by default
        df = pd.read_csv(path, **kwargs)
    else:
        df = pd.read_csv(path, float_precision="round_trip", **kwargs)
    return _typed(df.set_index("time"), formats)


def read_result_parquet(path: Path | str, formats: dict[str, str] | None = None) -> "pd.DataFrame":
    import pyarrow.parquet as pq

    formats = _sidecar_formats(path) if formats is None else formats
    return _typed(pq.read_table(path).to_pandas().set_index("time"), formats)
