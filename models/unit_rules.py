"""The unit rules of equations, shared by YAML blocks (:mod:`models.expressions`, on the text)
and Python blocks (:mod:`models.unit_check`, on the CasADi expression graph).

A sub-expression is a :class:`Value`: its CasADi expression, its unit (None for a bare number,
which takes the unit its context needs in sums and comparisons and is a dimensionless factor
in products) and its text. ``+``, ``-``, comparisons, ``min``/``max``/``clip`` and the branches
of ``if_else`` need equal units (:func:`common`), ``sin``/``exp``/... a dimensionless argument,
a declared quantity its declared unit (:func:`require`): the same dimension and a factor of 1.

Cycles: pint takes 1 Hz as 1/s and as 1 rad/s; a user means one cycle, 2 pi rad, per second.
Where two units meet and one of them counts Hz (:func:`models.units.cycles`), their cycles
must agree, counting each factor pi of the expression as turning cycles into radians
(``2*pi*f`` with f in Hz is in rad/s, ``sqrt(k/m)/(2*pi)`` in Hz): ``f_n [Hz] = sqrt(k/m)``
or ``sin(f*t)`` are unit mismatches, 2 pi apart.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Callable

import casadi as ca
import pint

from models import units


class ExpressionError(ValueError):
    """An expression that cannot be parsed, names an unknown symbol or mixes units."""


@dataclass(frozen=True)
class Value:
    """A translated sub-expression: CasADi expression and unit (None: a bare literal).

    ``pi_power`` is the power of the factors pi in it (``2*pi*f``: 1, ``x/(2*pi)``: -1); each
    turns a cycle into 2 pi rad (see the module's "Cycles")."""

    expr: ca.SX
    unit: pint.Unit | None
    #: the text of the sub-expression, or a function making it (when a message needs it)
    source: str | Callable[[], str]
    pi_power: float = 0.0

    @property
    def text(self) -> str:
        """The sub-expression as messages show it."""
        return self.source if isinstance(self.source, str) else self.source()

    @property
    def cycles(self) -> float:
        """Cycles of the value: the Hz of its unit less the factors pi that turned them
        into radians."""
        return (0.0 if self.unit is None else units.cycles(self.unit)) - self.pi_power


DIMENSIONLESS = units.parse("1")


def label(unit: pint.Unit | None) -> str:
    """A unit as messages show it."""
    if unit is None:
        return "a number"
    text = f"{unit:~}"
    return text if text else "1 (dimensionless)"


@functools.lru_cache(maxsize=4096)
def _factor(a: pint.Unit, b: pint.Unit) -> float | None:
    """value_in_b = factor * value_in_a, or None when the dimensions differ."""
    try:
        return float((1.0 * a).to(b).magnitude)
    except pint.DimensionalityError:
        return None


def _cycles_apart(a: Value, cycles: float, unit: pint.Unit) -> bool:
    """True when ``a`` and a quantity of ``cycles`` in ``unit`` meet with different cycles
    and Hz is in one of their units."""
    counts_hz = units.cycles(unit) != 0 or (a.unit is not None and units.cycles(a.unit) != 0)
    return counts_hz and not math.isclose(a.cycles, cycles, abs_tol=1e-9)


def _cycles_note(first: str, second: str) -> str:
    return (f" ({first} and {second} differ in cycles: pint takes 1 Hz as 1/s and as 1 "
            f"rad/s, but one cycle is 2 pi rad; write 2*pi*f for an angular frequency, "
            f"omega/(2*pi) for a frequency in Hz)")


def require(value: Value, unit: pint.Unit, what: str, cycles: float | None = None) -> None:
    """ExpressionError unless ``value`` is in ``unit`` (same dimension, factor 1, and the
    same cycles: ``cycles``, default those of ``unit``)."""
    if value.unit is None:
        return
    factor = _factor(value.unit, unit)
    if factor is None or abs(factor - 1.0) > 1e-12:
        scale = "" if factor is None else f" (a factor of {factor:g} apart; convert explicitly)"
        raise ExpressionError(f"unit mismatch: {what} must be in {label(unit)}, but "
                              f"'{value.text}' is in {label(value.unit)}{scale}")
    wanted = units.cycles(unit) if cycles is None else cycles
    if _cycles_apart(value, wanted, unit):
        raise ExpressionError(f"unit mismatch: {what} must be in {label(unit)}, but "
                              f"'{value.text}' is in {label(value.unit)}"
                              + _cycles_note(f"'{value.text}'", label(unit)))


def common(what: str, args: list[Value]) -> pint.Unit | None:
    """The unit all ``args`` share (literals adopt it); ExpressionError when they differ."""
    known = [a for a in args if a.unit is not None]
    if not known:
        return None
    first = known[0]
    for other in known[1:]:
        factor = _factor(other.unit, first.unit)
        if factor is None or abs(factor - 1.0) > 1e-12:
            scale = "" if factor is None else f" (a factor of {factor:g} apart)"
            raise ExpressionError(
                f"unit mismatch in {what}: '{first.text}' is in {label(first.unit)} but "
                f"'{other.text}' is in {label(other.unit)}{scale}")
        if _cycles_apart(other, first.cycles, first.unit):
            raise ExpressionError(
                f"unit mismatch in {what}: '{first.text}' is in {label(first.unit)} but "
                f"'{other.text}' is in {label(other.unit)}"
                + _cycles_note(f"'{first.text}'", f"'{other.text}'"))
    return first.unit


def common_pi_power(args: list[Value]) -> float:
    """The factors pi of a result in the common unit of ``args`` (those of the first with a
    unit)."""
    return next((a.pi_power for a in args if a.unit is not None), 0.0)


# ----------------------------------------------------------------------------- functions
#: a function's unit rule: (function name, arguments) -> the result's unit
Rule = Callable[[str, list[Value]], "pint.Unit | None"]


def dimensionless(name: str, args: list[Value]) -> pint.Unit:
    """sin, exp, ...: every argument dimensionless (no cycles left), a dimensionless
    result."""
    for a in args:
        require(a, DIMENSIONLESS, f"the argument of {name}", cycles=0.0)
    return DIMENSIONLESS


def ratio(name: str, args: list[Value]) -> pint.Unit:
    """atan2, sat(s, phi): arguments in one unit, a dimensionless result."""
    common(name, args)
    return DIMENSIONLESS


def sign(name: str, args: list[Value]) -> pint.Unit:
    """sign: any argument, a dimensionless result."""
    return DIMENSIONLESS


def square_root(name: str, args: list[Value]) -> pint.Unit | None:
    """sqrt: the square root of the argument's unit."""
    unit = args[0].unit
    return None if unit is None else unit ** 0.5


def branches(name: str, args: list[Value]) -> pint.Unit | None:
    """if_else(condition, a, b): a and b in one unit."""
    return common(name, args[1:])


def saturation(name: str, args: list[Value]) -> pint.Unit:
    """sat(x) of a dimensionless x, or sat(s, phi) of s and phi in one unit."""
    if len(args) == 1:
        return dimensionless(name, args)
    return ratio(name, args)


def result_pi_power(rule: Rule, args: list[Value]) -> float:
    """The factors pi of a function's result under ``rule``."""
    if rule is common:
        return common_pi_power(args)
    if rule is branches:
        return common_pi_power(args[1:])
    if rule is square_root:
        return args[0].pi_power / 2
    return 0.0
