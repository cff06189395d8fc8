"""CSV tables of a user's numbers whose header names each column's unit: ``name [unit]``.

The one reader of the places where numbers enter from a file: fit data (``smcosim fit
--data``), table stimuli (``file:``) and path tables (the ``table`` path's ``file``). A column
is converted from the unit in its header to the unit of the port or quantity it feeds
(``motor.flange.w [rpm]`` into a rad/s port is multiplied by 2 pi / 60); a column whose unit
pint cannot read, or of another dimension, is refused naming the column. A column without a
unit (``x`` or ``x []``) is taken in the port's unit, said once per file in a console note.
A header in Hz for a port in rad/s (or the reverse) is refused: pint takes 1 Hz as 1 rad/s,
a user means 2 pi rad/s (:func:`models.units.cycle_mismatch`); so is a number for an angle in
deg (pint would read the number as radians, :func:`models.units.angle_mismatch`).
"""
from __future__ import annotations

import csv
import os
import pathlib
import re
import sys
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from models import units
from models.errors import InputError

_HEADER = re.compile(r"^(?P<name>.*?)\s*\[(?P<unit>[^\[\]]*)\]$")
#: notes already printed in this process (each is said once)
_SAID: set[str] = set()


def split_header(label: str) -> tuple[str, str | None]:
    """``"motor.flange.w [rad/s]"`` -> ("motor.flange.w", "rad/s"); no brackets (or empty
    ones) -> unit None."""
    match = _HEADER.match(label.strip())
    if match is None:
        return label.strip(), None
    return match["name"].strip(), match["unit"].strip() or None


def say_once(text: str) -> None:
    """Print the console note ``text`` unless this process printed it before."""
    if text not in _SAID:
        _SAID.add(text)
        print(f"note: {text}", file=sys.stderr)


@dataclass(frozen=True)
class CsvTable:
    """The numbers of a CSV file with one header row: one column per header cell."""

    #: how messages name the file, e.g. "--data run1.csv"
    source: str
    names: tuple[str, ...]
    #: each column's unit as its header gives it (None: no unit given)
    units: tuple[str | None, ...]
    #: (rows, columns)
    values: np.ndarray
    #: the file's line of every row
    lines: tuple[int, ...]

    def header(self, name: str) -> str:
        """The header cell of column ``name`` as the file writes it."""
        unit = self.units[self.names.index(name)]
        return name if unit is None else f"{name} [{unit}]"

    def require(self, names: list[str], what: str) -> None:
        """InputError unless every column of ``names`` is in the file."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise InputError(f"{self.source}: {what} {missing} not among the columns "
                             f"{list(self.names)} (a header cell is 'name' or 'name [unit]')")

    def in_units(self, wanted: Mapping[str, str | None]) -> dict[str, np.ndarray]:
        """Columns by name, each converted to its unit in ``wanted`` (name -> the port's
        unit; None: the port has no unit, the values are taken as written). InputError
        naming the column when its unit cannot be read or does not convert; one note for
        all the columns without a unit."""
        self.require(list(wanted), "columns")
        out, unitless = {}, []
        for name, port_unit in wanted.items():
            column = self.values[:, self.names.index(name)]
            given = self.units[self.names.index(name)]
            if given is None or port_unit is None:
                if given is None and port_unit is not None:
                    unitless.append(f"'{name}' in {port_unit}")
                out[name] = column
                continue
            factor, offset = self._conversion(name, given, port_unit)
            out[name] = factor * column + offset
        if unitless:
            say_once(f"{self.source}: the header gives no unit for {', '.join(unitless)}; "
                     f"taken in the unit of the port (write 'name [unit]' to convert)")
        return out

    def _conversion(self, name: str, given: str, port_unit: str) -> tuple[float, float]:
        where = f"{self.source}: column '{self.header(name)}'"
        try:
            units.parse(given)
        except units.UnitError as exc:
            raise InputError(f"{where}: {exc}; expected a unit such as m, mm, rad/s, rpm, "
                             f"V, mV") from None
        if not units.compatible(given, port_unit):
            raise InputError(f"{where}: unit '{given}' is not compatible with '{port_unit}', "
                             f"the unit of the port it feeds; expected a unit convertible to "
                             f"{port_unit}")
        unlike = units.cycle_mismatch(given, port_unit) or units.angle_mismatch(given, port_unit)
        if unlike is not None:
            raise InputError(f"{where}: {unlike}; convert the column to {port_unit}")
        return units.conversion(given, port_unit)


def read_table(path: str | os.PathLike, source: str, min_rows: int = 1) -> CsvTable:
    """The CSV file ``path`` (a header row, then rows of numbers; blank rows skipped);
    ``source`` names it in messages. InputError when it cannot be read, a cell is not a
    finite number, or it has fewer than ``min_rows`` rows."""
    path = pathlib.Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            rows, lines = [], []
            for row in reader:
                if row:
                    rows.append(row)
                    lines.append(reader.line_num)
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{source}: cannot read the file "
                         f"({getattr(exc, 'strerror', None) or exc})") from None
    except csv.Error as exc:
        raise InputError(f"{source}: not a CSV file ({exc})") from None
    if len(rows) < 1 + min_rows:
        raise InputError(f"{source}: expected a header row and at least {min_rows} row(s) "
                         f"of numbers")
    header = [split_header(h) for h in rows[0]]
    numbers = []
    for line, row in zip(lines[1:], rows[1:]):
        try:
            cells = [float(v) for v in row]
        except ValueError as exc:
            raise InputError(f"{source}: line {line}: a value is not a number ({exc})") \
                from None
        if len(cells) != len(header) or not all(np.isfinite(cells)):
            raise InputError(f"{source}: line {line}: expected {len(header)} finite numbers "
                             f"(one per header cell), got {len(cells)}: {row}")
        numbers.append(cells)
    return CsvTable(source, tuple(n for n, _ in header), tuple(u for _, u in header),
                    np.array(numbers, dtype=float), tuple(lines[1:]))
