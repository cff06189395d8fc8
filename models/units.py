"""Physical units of ports and parameters: parsing, compatibility and linear conversion.

Units are written as plain strings in the style of Modelica/FMI ("rad/s", "N.m", "V", "kg.m2",
"N.m.s/rad", "1" for dimensionless). Parsing and dimensional analysis are delegated to pint; this
module only normalises the spelling and exposes the two questions the rest of the code asks:
"are these two units compatible?" and "by which factor/offset does a value convert?".
Radians are treated as dimensionless (as pint and SI do), so "rad/s" and "1/s" are compatible.

pint is imported only when a question is new: the answers of :func:`validate`,
:func:`compatible`, :func:`conversion` and :func:`base_exponents` are remembered on disk
(:mod:`models.disk_cache`; a change of this file or of pint starts afresh), and pint's registry
is built from pint's own cache of its parsed definitions in the same folder.
"""
from __future__ import annotations

import functools
import re
import shutil
from typing import TYPE_CHECKING

from models.disk_cache import AnswerCache, cache_folder

if TYPE_CHECKING:
    import pint

_ANSWERS = AnswerCache("units", sources=[__file__], libraries=["pint"])

_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class UnitError(ValueError):
    """A unit string cannot be parsed or two units are not compatible."""


@functools.lru_cache(maxsize=None)
def pint_registry() -> pint.UnitRegistry:
    """pint's registry, built on first use; from pint's disk cache of its parsed definitions
    when there is one (a corrupt or unwritable one is removed and the definitions parsed)."""
    import pint

    folder = cache_folder()
    try:
        if folder is None:
            raise OSError("no cache folder")
        reg = pint.UnitRegistry(autoconvert_offset_to_baseunit=True,
                                cache_folder=folder / "pint")
    except Exception:  # pint and flexcache raise several unrelated types
        if folder is not None:
            shutil.rmtree(folder / "pint", ignore_errors=True)
        reg = pint.UnitRegistry(autoconvert_offset_to_baseunit=True)
    reg.define("Ohm = ohm")  # Modelica/FMI spelling
    return reg


def _pint_spelling(unit: str) -> str:
    """Turn Modelica spelling ("N.m", "kg.m2", "m/s2") into pint's ("N*m", "kg*m**2")."""
    text = unit.strip()
    if text in ("", "1", "-"):
        return "dimensionless"
    text = text.replace(".", "*")
    # exponents written as trailing digits: m2 -> m**2, s-1 -> s**-1
    text = re.sub(r"([A-Za-z])(-?\d+)", r"\1**\2", text)
    return text


@functools.lru_cache(maxsize=None)
def parse(unit: str) -> pint.Unit:
    """Parse a unit string; raises UnitError with the offending text."""
    try:
        return pint_registry().Unit(_pint_spelling(unit))
    except Exception as exc:  # pint raises several unrelated types
        raise UnitError(f"cannot parse unit '{unit}': {exc}") from None


@functools.lru_cache(maxsize=None)
@_ANSWERS.remember("validate", UnitError)
def validate(unit: str) -> None:
    """Raise UnitError when ``unit`` cannot be parsed (as :func:`parse`)."""
    parse(unit)


@functools.lru_cache(maxsize=None)
@_ANSWERS.remember("compatible", UnitError)
def compatible(a: str, b: str) -> bool:
    """True when quantities in unit ``a`` can be converted to unit ``b``."""
    return parse(a).dimensionality == parse(b).dimensionality


@functools.lru_cache(maxsize=None)
@_ANSWERS.remember("conversion", UnitError)
def conversion(a: str, b: str) -> tuple[float, float]:
    """Return (factor, offset) such that value_in_b = factor * value_in_a + offset."""
    if not compatible(a, b):
        raise UnitError(f"unit '{a}' is not compatible with '{b}'")
    q0 = pint_registry().Quantity(0.0, parse(a)).to(parse(b)).magnitude
    q1 = pint_registry().Quantity(1.0, parse(a)).to(parse(b)).magnitude
    return float(q1 - q0), float(q0)


@functools.lru_cache(maxsize=None)
@_ANSWERS.remember("base_exponents", UnitError)
def base_exponents(unit: str) -> tuple[dict[str, int], float]:
    """Exponents of SI base units and the factor to them, as FMI <BaseUnit> wants.

    Radians do not survive pint's dimensional analysis, so their exponent is read from the
    unit expression itself (e.g. "rad/s" -> rad=1, s=-1).
    """
    u = parse(unit)
    q = pint_registry().Quantity(1.0, u).to_base_units()
    names = {"kilogram": "kg", "meter": "m", "second": "s", "ampere": "A", "kelvin": "K",
             "mole": "mol", "candela": "cd", "radian": "rad"}
    exps: dict[str, int] = {}
    for name, power in q.unit_items():
        key = names.get(name)
        if key is None:
            continue
        exps[key] = exps.get(key, 0) + int(round(power))
    rad_power = sum(int(round(p)) for n, p in u._units.items() if n == "radian")
    if rad_power:
        exps["rad"] = rad_power
    return {k: v for k, v in exps.items() if v}, float(q.magnitude)
