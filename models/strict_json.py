"""Strict JSON (RFC 8259) for every JSON file and printout of smcosim.

NaN and +-Infinity are not JSON (``jq``, JavaScript and ``json.loads(..., parse_constant=...)``
reject them), yet metrics (a settling band never entered), costs of failed evaluations and
design quantities can be non-finite. :func:`dumps` writes such a number as ``null`` and names
it, with what it was, under the top-level key ``non_finite``: ``{JSON pointer (RFC 6901) of
the value: "NaN" | "Infinity" | "-Infinity"}``, e.g. ``{"/cases/0/metrics/settling_time":
"NaN"}``. A ``null`` not listed there was ``None``. :func:`loads` puts the numbers back and
drops the key, so data read back equal the data written. NumPy scalars and arrays are written
as numbers and lists, anything else unknown as its ``str``.
"""
from __future__ import annotations

import json
import math
import os
import pathlib
from typing import Any

import numpy as np

from models.owned_files import written

#: top-level key listing the values written as null because they were NaN or +-Infinity
NON_FINITE = "non_finite"
_NUMBERS = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def _escape(key: Any) -> str:
    return str(key).replace("~", "~0").replace("/", "~1")


def _unescape(token: str) -> str:
    return token.replace("~1", "/").replace("~0", "~")


def _clean(value: Any, pointer: str, found: dict[str, str]) -> Any:
    """``value`` with every non-finite float replaced by None (recorded in ``found``)."""
    if isinstance(value, dict):
        return {k: _clean(v, f"{pointer}/{_escape(k)}", found) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [_clean(v, f"{pointer}/{i}", found) for i, v in enumerate(value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        found[pointer] = "NaN" if math.isnan(value) else "Infinity" if value > 0 else \
            "-Infinity"
        return None
    return value


def dumps(data: Any, indent: int | None = 2) -> str:
    """``data`` as strict JSON text (see the module docstring). A non-finite number inside a
    top-level list has no place for its note and is a plain ``null``."""
    found: dict[str, str] = {}
    clean = _clean(data, "", found)
    if found and isinstance(clean, dict):
        if NON_FINITE in clean:
            raise ValueError(f"data to write as JSON hold the reserved key {NON_FINITE!r}")
        clean[NON_FINITE] = found
    return json.dumps(clean, indent=indent, default=str, allow_nan=False)


def loads(text: str | bytes) -> Any:
    """Data of :func:`dumps` text, the non-finite numbers put back (files of older versions,
    with bare NaN/Infinity, read too); ValueError for text that is no JSON or a
    ``non_finite`` entry that names no value."""
    data = json.loads(text)
    notes = data.pop(NON_FINITE, None) if isinstance(data, dict) else None
    for pointer, name in (notes or {}).items():
        try:
            *parents, last = [_unescape(t) for t in pointer.split("/")[1:]]
            node = data
            for token in parents:
                node = node[int(token)] if isinstance(node, list) else node[token]
            key = int(last) if isinstance(node, list) else last
            if node[key] is not None:
                raise ValueError(pointer)
            node[key] = _NUMBERS[name]
        except (KeyError, IndexError, TypeError, ValueError, AttributeError):
            raise ValueError(f"'{NON_FINITE}': {pointer!r}: {name!r} names no null of the "
                             f"file or no non-finite number") from None
    return data


def write_json(path: str | os.PathLike, data: Any) -> pathlib.Path:
    """Write ``data`` as strict JSON atomically (:func:`models.owned_files.written`: a
    temporary name in the folder, then renamed: a file that exists is complete); returns the
    path."""
    text = dumps(data) + "\n"
    with written(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return pathlib.Path(path)


def read_json(path: str | os.PathLike) -> Any:
    """The data of a JSON file written by :func:`write_json`."""
    return loads(pathlib.Path(path).read_text(encoding="utf-8"))


__all__ = ["NON_FINITE", "dumps", "loads", "write_json", "read_json"]
