"""Standard result formats: CSV with units, Parquet, MATLAB .mat, pandas and FMPy arrays.

A :class:`~orchestrator.output.result.Result` (time in s + named signals with units) is written as

* **CSV** with the units in the header, ``time [s],motor.flange.w [rad/s],...`` - the same
  header convention as the recorder's ``results.csv`` (:mod:`orchestrator.output.recording`), so
  :func:`read_csv` reads both;
* **Parquet** (pyarrow): one float64 column per signal named as in smcosim, the unit in each
  field's metadata (``unit``) and the run metadata as JSON in the schema metadata (``smcosim``);
  ``pandas.read_parquet`` opens it (xarray via pandas);
* **MATLAB .mat** (``scipy.io.savemat``, v5): column vectors ``time`` and one per signal with
  its name sanitised into a valid MATLAB identifier (:func:`matlab_names`), plus two structs
  keyed by the sanitised names: ``units`` (unit strings) and ``names`` (original names);
* an FMPy-style NumPy **structured array** with a ``time`` field (:func:`to_structured`,
  what ``fmpy.simulate_fmu`` returns and ``fmpy.util.plot_result``/``write_csv`` take), and back
  (:func:`from_structured`);
* a **pandas DataFrame** indexed by time with ``df.attrs["units"]`` (:func:`to_dataframe`).

Every file is written to a temporary name and renamed, so a file that exists is complete.
"""
from __future__ import annotations

import csv
import keyword
import os
import pathlib
import re
from typing import Any, Callable, Mapping

import numpy as np

from models import strict_json
from models.columns import split_header
from models.errors import InputError
from orchestrator.output.csv_rows import csv_rows
from orchestrator.output.result import Result

#: MATLAB's namelengthmax
MATLAB_NAME_LENGTH = 63
#: MATLAB keywords (``iskeyword``) that cannot be variable or field names
MATLAB_KEYWORDS = frozenset(
    "break case catch classdef continue else elseif end for function global if otherwise "
    "parfor persistent return spmd switch try while".split())
#: variables of a .mat file that hold something other than a signal
MAT_RESERVED = ("time", "units", "names")

def _atomic(path: str | os.PathLike, write: Callable[[pathlib.Path], None]) -> pathlib.Path:
    """Call ``write(tmp)`` then rename ``tmp`` to ``path``; the suffix is kept for writers
    that look at it."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.part{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def column_label(name: str, unit: str | None) -> str:
    """Header of one CSV column: ``name [unit]`` (``[]`` when the unit is unknown)."""
    return f"{name} [{unit if unit is not None else ''}]"


# ----------------------------------------------------------------------------- CSV
def write_csv(result: Result, path: str | os.PathLike) -> pathlib.Path:
    """CSV with a ``name [unit]`` header row, time first; every value as ``repr(float)``
    (:func:`orchestrator.output.csv_rows.csv_rows`)."""
    names = result.names
    header = [column_label("time", "s")] + [column_label(n, result.units.get(n)) for n in names]
    data = np.column_stack([result.time] + [result.signals[n] for n in names])

    def write(tmp: pathlib.Path) -> None:
        with open(tmp, "wb") as fh:
            fh.write((",".join(_csv_field(h) for h in header) + "\n").encode("utf-8"))
            fh.write(csv_rows(data))
    return _atomic(path, write)


def _csv_field(text: str) -> str:
    return f'"{text}"' if "," in text or '"' in text else text


def read_csv(path: str | os.PathLike) -> Result:
    """Read a CSV written by :func:`write_csv` or by the recorder (``results.csv``)."""
    path = pathlib.Path(path)
    try:
        with open(path, encoding="utf-8") as fh:
            header = next(csv.reader([fh.readline()]))
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError, StopIteration) as exc:
        raise InputError(f"{path}: not a result CSV with a 'name [unit]' header row and "
                         f"numeric rows ({exc})") from None
    labels = [split_header(h) for h in header]
    if not labels or labels[0][0] != "time" or data.shape[1] != len(labels):
        raise InputError(f"{path}: expected a first column 'time [s]' and {len(labels)} "
                         f"numeric columns per row")
    names = [n for n, _ in labels[1:]]
    return Result(data[:, 0], {n: data[:, j + 1] for j, n in enumerate(names)},
                  {n: u for n, u in labels[1:]})


# ----------------------------------------------------------------------------- Parquet
def write_parquet(result: Result, path: str | os.PathLike) -> pathlib.Path:
    """Parquet file (pyarrow) with units in field metadata and run metadata in the schema."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    fields = [pa.field("time", pa.float64(), metadata={"unit": "s"})]
    columns = [pa.array(np.asarray(result.time, dtype=float))]
    for name in result.names:
        unit = result.units.get(name)
        fields.append(pa.field(name, pa.float64(), metadata={"unit": unit or ""}))
        columns.append(pa.array(np.asarray(result.signals[name], dtype=float)))
    meta = {"smcosim": strict_json.dumps({"complete": result.complete,
                                          "metadata": result.metadata}, indent=None)}
    table = pa.Table.from_arrays(columns, schema=pa.schema(fields, metadata=meta))
    return _atomic(path, lambda tmp: pq.write_table(table, tmp))


def read_parquet(path: str | os.PathLike) -> Result:
    """Read a Parquet file written by :func:`write_parquet`."""
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() or None
             for f in table.schema}
    extra = strict_json.loads((table.schema.metadata or {}).get(b"smcosim", b"{}"))
    names = [n for n in table.column_names if n != "time"]
    return Result(table.column("time").to_numpy(),
                  {n: table.column(n).to_numpy() for n in names},
                  {n: units[n] for n in names}, extra.get("complete", True),
                  extra.get("metadata", {}))


# ----------------------------------------------------------------------------- MATLAB
def matlab_names(names: list[str], reserved: tuple[str, ...] = MAT_RESERVED
                 ) -> dict[str, str]:
    """Original name -> a distinct valid MATLAB identifier (letter first, [A-Za-z0-9_],
    at most 63 characters, not a keyword, not one of ``reserved``)."""
    taken = set(reserved)
    out = {}
    for name in names:
        base = re.sub(r"[^A-Za-z0-9_]", "_", name)
        base = re.sub(r"_+", "_", base).strip("_") or "signal"
        if not base[0].isalpha():
            base = "x" + base
        if base in MATLAB_KEYWORDS or keyword.iskeyword(base):
            base += "_"
        base = base[:MATLAB_NAME_LENGTH]
        candidate, k = base, 2
        while candidate in taken:
            suffix = f"_{k}"
            candidate = base[:MATLAB_NAME_LENGTH - len(suffix)] + suffix
            k += 1
        taken.add(candidate)
        out[name] = candidate
    return out


def write_mat(result: Result, path: str | os.PathLike) -> pathlib.Path:
    """MATLAB v5 .mat: ``time``, one column vector per signal, ``units`` and ``names`` structs."""
    from scipy.io import savemat

    mapping = matlab_names(result.names)
    data: dict[str, Any] = {"time": np.asarray(result.time, dtype=float)}
    for name, var in mapping.items():
        data[var] = np.asarray(result.signals[name], dtype=float)
    data["units"] = {"time": "s"} | {var: result.units.get(n) or "" for n, var in mapping.items()}
    data["names"] = {"time": "time"} | {var: n for n, var in mapping.items()}
    return _atomic(path, lambda tmp: savemat(tmp, data, oned_as="column",
                                             long_field_names=True))


def read_mat(path: str | os.PathLike) -> Result:
    """Read a .mat file written by :func:`write_mat` (original names restored)."""
    from scipy.io import loadmat

    raw = loadmat(path, squeeze_me=True, simplify_cells=True)
    names, units = raw.get("names", {}), raw.get("units", {})
    signals = {names.get(v, v): np.atleast_1d(raw[v]).astype(float) for v in names if v != "time"}
    return Result(np.atleast_1d(raw["time"]).astype(float), signals,
                  {names.get(v, v): (units.get(v) or None) for v in names if v != "time"})


# ----------------------------------------------------------------------------- arrays
def to_structured(result: Result) -> np.ndarray:
    """FMPy-style structured array: a ``time`` field, then one float64 field per signal."""
    return result.structured()


def from_structured(array: np.ndarray, units: Mapping[str, str | None] | None = None
                    ) -> Result:
    """A :class:`Result` from a structured array with a ``time`` field (e.g. FMPy's)."""
    fields = array.dtype.names or ()
    if "time" not in fields:
        raise InputError(f"a result array needs a 'time' field; fields are {list(fields)}")
    names = [f for f in fields if f != "time"]
    units = dict(units or {})
    return Result(np.asarray(array["time"], dtype=float),
                  {n: np.asarray(array[n], dtype=float) for n in names},
                  {n: units.get(n) for n in names})


def to_dataframe(result: Result):
    """pandas DataFrame indexed by ``time`` (s), one column per signal, units in ``attrs``."""
    import pandas as pd

    frame = pd.DataFrame({n: result.signals[n] for n in result.names},
                         index=pd.Index(np.asarray(result.time), name="time"))
    frame.attrs["units"] = {"time": "s"} | {n: result.units.get(n) for n in result.names}
    return frame


# ----------------------------------------------------------------------------- dispatch
WRITERS: dict[str, Callable[[Result, str | os.PathLike], pathlib.Path]] = {
    ".csv": write_csv, ".parquet": write_parquet, ".mat": write_mat}
READERS: dict[str, Callable[[str | os.PathLike], Result]] = {
    ".csv": read_csv, ".parquet": read_parquet, ".mat": read_mat}


def _by_suffix(path: str | os.PathLike, table: dict) -> Callable:
    suffix = pathlib.Path(path).suffix.lower()
    try:
        return table[suffix]
    except KeyError:
        raise InputError(f"{path}: unknown result format '{suffix}'; expected one of "
                         f"{sorted(table)}") from None


def write_result(result: Result, path: str | os.PathLike) -> pathlib.Path:
    """Write ``result`` in the format named by the file's suffix (.csv, .parquet, .mat)."""
    return _by_suffix(path, WRITERS)(result, path)


def read_result(path: str | os.PathLike) -> Result:
    """Read a result file written by :func:`write_result` (or a recorder CSV)."""
    return _by_suffix(path, READERS)(path)


__all__ = ["write_csv", "read_csv", "write_parquet", "read_parquet", "write_mat", "read_mat",
           "matlab_names", "to_structured", "from_structured", "to_dataframe", "write_result",
           "read_result", "column_label"]
