"""Physical units of ports and parameters: parsing, compatibility and linear conversion.

Units are written as plain strings in the style of Modelica/FMI ("rad/s", "N.m", "V", "kg.m2",
"N.m.s/rad", "1" for dimensionless). Parsing and dimensional analysis are delegated to pint; this
module only normalises the spelling and exposes the two questions the rest of the code asks:
"are these two units compatible?" and "by which factor/offset does a value convert?".
Radians are treated as dimensionless (as pint and SI do), so "rad/s" and "1/s" are compatible.

pint is imported only when a question is new: the answers of :func:`validate`,
:func:`compatible`, :func:`conversion`, :func:`base_exponents`, :func:`cycle_mismatch` and
:func:`angle_mismatch` (for strings) are remembered on disk
(:mod:`models.disk_cache`; a change of this file or of pint starts afresh), and pint's registry
is built from pint's own cache of its parsed definitions in the same folder.
"""
from __future__ import annotations

import functools
import math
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


@functools.lru_cache(maxsize=4096)
def cycles(unit: str | pint.Unit) -> float:
    """The power of Hz (cycles per second: hertz, kHz, ...) in a unit as written: 1 for "Hz",
    -1 for "1/Hz", 0 for "rad/s". pint reads 1 Hz as 1/s, the same as 1 rad/s; a user means
    one cycle, 2 pi rad, per second. Counting the Hz of each side tells the two apart."""
    u = parse(unit) if isinstance(unit, str) else unit
    return float(sum(power for name, power in u._units.items() if name.endswith("hertz")))


@_ANSWERS.remember("cycle_mismatch", UnitError)  # strings: remembered; pint units: asked
def cycle_mismatch(a: str | pint.Unit, b: str | pint.Unit) -> str | None:
    """Why a quantity in ``a`` is not one in ``b`` although pint converts them with a factor
    of 1 or (2 pi)^k off: their powers of Hz differ (Hz vs rad/s or 1/s: a frequency vs an
    angular frequency, 2 pi apart). None when they agree or are not compatible at all."""
    ua = parse(a) if isinstance(a, str) else a
    ub = parse(b) if isinstance(b, str) else b
    if ua.dimensionality != ub.dimensionality or cycles(ua) == cycles(ub):
        return None
    return (f"'{_shown(ua)}' and '{_shown(ub)}' differ in cycles: pint takes 1 Hz as 1 rad/s "
            f"(and 1/s), "
            f"but one cycle per second is 2 pi rad/s - a frequency in Hz is "
            f"(angular frequency)/(2*pi)")


def angles(unit: str | pint.Unit) -> float:
    """The power of an angle (rad, deg, rev, the rev of rpm, ...) in a unit."""
    u = parse(unit) if isinstance(unit, str) else unit
    root = (1.0 * u).to_root_units()  # the registry that made ``u``
    return float(dict(root.unit_items()).get("radian", 0.0))


@_ANSWERS.remember("angle_mismatch", UnitError)  # strings: remembered; pint units: asked
def angle_mismatch(a: str | pint.Unit, b: str | pint.Unit) -> str | None:
    """Why converting ``a`` to ``b`` scales a plain number as if it were in radians: an angle
    that is not in rad (deg, rev) meets a number (pint: 1 -> 57.3 deg). rad and 1 are one
    (SI), so None for them, and when the units are not compatible at all."""
    ua = parse(a) if isinstance(a, str) else a
    ub = parse(b) if isinstance(b, str) else b
    if ua.dimensionality != ub.dimensionality or angles(ua) == angles(ub):
        return None
    factor = float((1.0 * ua).to(ub).magnitude)
    if math.isclose(factor, 1.0, rel_tol=1e-12):
        return None
    return (f"'{_shown(ua)}' and '{_shown(ub)}' differ in angles: pint reads the number as "
            f"radians and "
            f"converts it by a factor of {factor:g}")


def _shown(unit: pint.Unit) -> str:
    """A unit as messages show it ("1" when dimensionless)."""
    return f"{unit:~}" or "1"
