"""Recording: chosen signals at a chosen rate, kept in memory and written incrementally.

With an output directory the recorder writes, row by row while the run goes on:

* ``results.csv``: a header ``time [s],motor.flange.w [rad/s],...`` then one row per instant;
* ``results.bin``: the same rows as raw little-endian float64 (time first), described by
  ``results.bin.json`` (columns, units, dtype, row count) - read it with :func:`read_binary`;
* ``results.strings.csv`` (only when String variables of FMUs are recorded): ``time [s]`` and
  one column per String, RFC 4180 quoted, at the same instants as ``results.csv``;
* ``metadata.json``: system, effective timing, versions, wall time, ``complete: true/false``.

A file that looks complete is complete: data are written to unique ``*.part`` names
(:func:`orchestrator.output.outputs.temporary_name`) and renamed when the run ends - to
``results.csv``/``results.bin`` after a complete run, to ``results.incomplete.csv``/
``results.incomplete.bin`` (``results.strings.incomplete.csv``) after a failed one (which keeps every row computed before the
failure; they are cut to the rows in memory first, so that both hold the same rows even when
Ctrl-C came between the writes of a row). JSON files are written to a temporary name and
renamed, as strict JSON (:mod:`models.strict_json`: NaN/Infinity as null).
The recorder holds the lock of its folder (:class:`orchestrator.output.outputs.OutputLock`) from its
start to :meth:`Recorder.close`, and removes the result files of an earlier smcosim run there
first, so the folder never mixes two runs; a file of those names that smcosim did not write
(:mod:`models.owned_files`) stops it at once with an InputError and stays. An OSError while
writing (a full disk) removes the ``*.part`` files and names the file.
"""
from __future__ import annotations

import contextlib
import csv
import io
import os
import platform
import sys
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Sequence

import numpy as np

from models.owned_files import claim, naming, place
from models.strict_json import read_json, write_json
from orchestrator.output.outputs import OutputLock, temporary_name
from orchestrator.output.result import Result

_FLUSH_ROWS = 1000
#: files of one recorded run (removed when a new run starts in the folder)
RESULT_FILES = ("results.csv", "results.bin", "results.bin.json", "results.incomplete.csv",
                 "results.incomplete.bin", "results.incomplete.bin.json", "metadata.json",
                 "results.strings.csv", "results.strings.incomplete.csv")


def versions() -> dict[str, str]:
    """Versions of the software that shapes results."""
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for dist in ("smcosim", "casadi", "fmpy", "numpy", "scipy"):
        try:
            out[dist] = importlib_metadata.version(dist)
        except importlib_metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def read_binary(path: str | os.PathLike) -> Result:
    """Read ``results.bin`` (or ``results.incomplete.bin``) with its JSON header."""
    path = Path(path)
    header = read_json(path.with_name(path.name + ".json"))
    data = np.fromfile(path, dtype="<f8").reshape(-1, len(header["columns"]))
    names = header["columns"][1:]
    return Result(data[:, 0], {n: data[:, j + 1] for j, n in enumerate(names)},
                  dict(zip(names, header["units"][1:])), complete=header["complete"])


def _csv_line(row: Sequence[float]) -> str:
    return ",".join(repr(v) for v in row) + "\n"


def _text_line(cells: Sequence[str]) -> str:
    """One quoted CSV line (RFC 4180: commas, quotes and line breaks inside a cell kept)."""
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerow(cells)
    return out.getvalue()


class Recorder:
    """Collects rows ``(t, values)``; see the module docstring for the files."""

    def __init__(self, names: Sequence[str], units: Sequence[str | None],
                 directory: str | os.PathLike | None = None, metadata: dict | None = None,
                 strings: Sequence[str] = ()):
        self.names, self.units = list(names), list(units)
        self.strings = list(strings)  # recorded String variables (results.strings.csv)
        self._texts: list[list[str]] = []  # [t, texts...] per row of write_strings
        self._rows: list[list[float]] = []  # [t, values...] per row since the last block
        self._blocks: list[np.ndarray] = []  # earlier rows, as 2-D arrays (see write_rows)
        self._count = 0
        self.metadata = dict(metadata or {})
        self.directory = Path(directory) if directory is not None else None
        self._csv = self._bin = self._text = None
        self._lock: OutputLock | None = None
        self._parts: dict[str, Path] = {}
        if self.directory is not None:
            self._lock = OutputLock(self.directory, "results folder").__enter__()
            try:
                self._parts = {k: temporary_name(self.directory / f"results.{k}")
                               for k in ("csv", "bin") + (("strings.csv",) if strings else ())}
                self._open_files()
            except BaseException:  # e.g. Ctrl-C right now: leave nothing open or behind
                self.discard()
                raise

    def _open_files(self) -> None:
        """Remove an earlier run's files, open the .part files, write the CSV header."""
        self._lock.manifest.remove_own(self.directory, RESULT_FILES)
        claim([self.directory / name for name in RESULT_FILES])
        self._csv_sizes: list[int] = []
        self._csv = open(self._parts["csv"], "w", encoding="utf-8")
        self._bin = open(self._parts["bin"], "wb")
        header = ["time [s]"] + [f"{n} [{u if u is not None else ''}]"
                                 for n, u in zip(self.names, self.units)]
        self._header = ",".join(header) + "\n"
        self._csv.write(self._header)
        if self.strings:
            self._text = open(self._parts["strings.csv"], "w", encoding="utf-8", newline="")
            self._text_sizes: list[int] = []
            self._text_header = _text_line(["time [s]"] + self.strings)
            self._text.write(self._text_header)

    def write_strings(self, t: float, texts: Sequence[str]) -> None:
        """Append the recorded Strings at time ``t`` s (after :meth:`write` of that row)."""
        row = [repr(float(t))] + [str(s) for s in texts]
        if self._text is not None:
            line = _text_line(row)
            self._text_sizes.append(len(line.encode("utf-8")))
            self._text.write(line)
            if len(self._texts) % _FLUSH_ROWS == 0:
                self._text.flush()
        self._texts.append(row)

    def _named(self, exc: OSError) -> OSError:
        """An OSError of the streamed files (a full disk), naming them."""
        return naming(exc, self.directory / "results.csv (.bin)")

    def write(self, t: float, values: Sequence[float]) -> None:
        """Append the row at time ``t`` s."""
        row = [float(t)] + [float(v) for v in values]
        if self._csv is not None:
            line = _csv_line(row)
            self._csv_sizes.append(len(line))  # ASCII: characters are bytes
            try:
                self._csv.write(line)
                self._bin.write(np.asarray(row, dtype="<f8").tobytes())
                if (self._count + 1) % _FLUSH_ROWS == 0:
                    self._csv.flush()
                    self._bin.flush()
            except OSError as exc:
                raise self._named(exc) from None
        self._rows.append(row)  # one append: a row is in memory entirely or not at all
        self._count += 1

    def write_rows(self, rows: np.ndarray) -> None:
        """Append the rows ``(t, values...)`` of a 2-D array (the native loop's chunks) in one
        go: kept as an array, not as Python rows."""
        block = np.array(rows, dtype=float, ndmin=2)
        if self._csv is not None:
            lines = [_csv_line(r) for r in block.tolist()]
            self._csv_sizes.extend([len(line) for line in lines])  # one call: all or none
            try:
                self._csv.writelines(lines)
                self._bin.write(block.astype("<f8").tobytes())
                self._csv.flush()
                self._bin.flush()
            except OSError as exc:
                raise self._named(exc) from None
        if self._rows:
            self._blocks.append(np.array(self._rows, dtype=float))
        self._blocks, self._rows = self._blocks + [block], []  # one assignment: all or nothing
        self._count += len(block)

    def _table(self) -> np.ndarray:
        """Every row so far as one (rows, 1 + signals) array."""
        width = 1 + len(self.names)
        parts = self._blocks + [np.array(self._rows, dtype=float).reshape(-1, width)]
        return np.concatenate([p.reshape(-1, width) for p in parts])

    @property
    def last_time(self) -> float:
        """Time of the last row written in s (0.0 before the first)."""
        if self._rows:
            return self._rows[-1][0]
        filled = [block for block in self._blocks if len(block)]
        return float(filled[-1][-1, 0]) if filled else 0.0

    @property
    def times(self) -> list[float]:
        """Times of the rows written so far in s."""
        return self._table()[:, 0].tolist()

    @property
    def rows(self) -> list[list[float]]:
        """Values of the rows written so far (without the time)."""
        return self._table()[:, 1:].tolist()

    def _cut(self, n: int) -> None:
        """Cut the .part files to the ``n`` rows in memory: after a failure or an interrupt
        that may have come between the files' writes of a row, both hold exactly those rows
        (the CSV sizes of rows are noted before the rows are written)."""
        self._csv.truncate(len(self._header.encode()) + sum(self._csv_sizes[:n]))
        self._bin.truncate(n * (1 + len(self.names)) * 8)
        if self._text is not None:
            self._text.truncate(len(self._text_header.encode("utf-8"))
                                + sum(self._text_sizes[:min(n, len(self._texts))]))

    def discard(self) -> None:
        """Remove the files of a run that was refused (bad input) and release the folder."""
        if self._lock is not None:
            try:
                for handle in (self._csv, self._bin, self._text):
                    if handle is not None:
                        with contextlib.suppress(OSError):  # a full disk: unflushed rows
                            handle.close()
            finally:
                for part in self._parts.values():
                    part.unlink(missing_ok=True)
                self._csv = self._bin = self._text = None
                self._lock.__exit__(None, None, None)
                self._lock = None

    def close(self, complete: bool, extra: dict | None = None) -> Result:
        """Finish the files (renamed complete or incomplete) and return the result."""
        table = self._table()
        times, data = table[:, 0], table[:, 1:]
        meta = self.metadata | dict(extra or {}) | {"complete": complete,
                                                    "rows": len(table),
                                                    "versions": versions()}
        texts = self._texts[:len(table)]
        result = Result(times, {n: data[:, j] for j, n in enumerate(self.names)},
                        dict(zip(self.names, self.units)), complete, meta,
                        {n: [row[j + 1] for row in texts] for j, n in enumerate(self.strings)})
        if self._csv is not None:
            try:
                self._finish(complete, meta, len(table))
            except BaseException:  # e.g. a full disk: no .part file stays
                self.discard()
                raise
            self._csv = self._bin = None
            self._lock.__exit__(None, None, None)
            self._lock = None
        return result

    def _finish(self, complete: bool, meta: dict, rows: int) -> None:
        """Close the .part files and put them and the JSON files in place."""
        if not complete:
            self._cut(rows)
        stem = "results" if complete else "results.incomplete"
        names = {"csv": f"{stem}.csv", "bin": f"{stem}.bin",
                 "strings.csv": "results.strings.csv" if complete else
                 "results.strings.incomplete.csv"}
        for key, handle in (("csv", self._csv), ("bin", self._bin), ("strings.csv", self._text)):
            if handle is None:
                continue
            try:
                handle.close()
            except OSError as exc:
                raise naming(exc, self.directory / names[key]) from None
            place(self._parts[key], self.directory / names[key])
        self._text = None
        write_json(self.directory / f"{stem}.bin.json",
                   {"columns": ["time"] + self.names, "units": ["s"] + self.units,
                    "dtype": "<f8", "rows": rows, "complete": complete})
        write_json(self.directory / "metadata.json", meta)
