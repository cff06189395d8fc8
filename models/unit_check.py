"""Unit checks of CasADi expressions: the declared units of a block's symbols (time, states,
inputs, parameters, derived parameters) carried through the expression graph with the rules
of YAML equations (:mod:`models.unit_rules`), so that a Python block (``BlockBuilder``) gets
the checks a YAML block gets: derivatives, outputs, updates and derived parameters in their
declared units, sums and comparisons of one unit, function arguments dimensionless.

Numbers are literals as in YAML (a factor in products, the unit their context needs in sums);
a number that is pi, 2 pi, pi/2, ... (or their inverses) counts as the factor pi that turns
cycles into radians. An operation without a rule here (a call of a CasADi Function, an
operation of matrices, ...) makes its sub-expression unknown: it is skipped, never an error.
"""
from __future__ import annotations

import functools
import math
from typing import Callable, Mapping

import casadi as ca
import pint

from models import unit_rules as rules
from models import units
from models.unit_rules import DIMENSIONLESS, ExpressionError, Value

#: longest text of a sub-expression a message shows
_TEXT_LENGTH = 100
#: multiples of pi a number is read as: 2 pi is one cycle in radians
_PI_MULTIPLES = (0.25, 0.5, 1.0, 2.0, 4.0)

_FUNCTIONS: dict[int, tuple[str, rules.Rule]] = {
    op: (name, rules.dimensionless) for op, name in (
        (ca.OP_SIN, "sin"), (ca.OP_COS, "cos"), (ca.OP_TAN, "tan"), (ca.OP_ASIN, "asin"),
        (ca.OP_ACOS, "acos"), (ca.OP_ATAN, "atan"), (ca.OP_SINH, "sinh"),
        (ca.OP_COSH, "cosh"), (ca.OP_TANH, "tanh"), (ca.OP_ASINH, "asinh"),
        (ca.OP_ACOSH, "acosh"), (ca.OP_ATANH, "atanh"), (ca.OP_EXP, "exp"),
        (ca.OP_LOG, "log"), (ca.OP_EXPM1, "expm1"), (ca.OP_LOG1P, "log1p"),
        (ca.OP_ERF, "erf"), (ca.OP_ERFINV, "erfinv"))} | {
    ca.OP_ADD: ("+", rules.common), ca.OP_SUB: ("-", rules.common),
    ca.OP_FMIN: ("fmin()", rules.common), ca.OP_FMAX: ("fmax()", rules.common),
    ca.OP_FMOD: ("fmod()", rules.common), ca.OP_HYPOT: ("hypot()", rules.common),
    ca.OP_FABS: ("fabs()", rules.common), ca.OP_NEG: ("-", rules.common),
    ca.OP_TWICE: ("2*", rules.common), ca.OP_FLOOR: ("floor()", rules.common),
    ca.OP_CEIL: ("ceil()", rules.common), ca.OP_SQRT: ("sqrt()", rules.square_root),
    ca.OP_SIGN: ("sign()", rules.sign), ca.OP_ATAN2: ("atan2()", rules.ratio),
    ca.OP_LT: ("a comparison", rules.ratio), ca.OP_LE: ("a comparison", rules.ratio),
    ca.OP_EQ: ("a comparison", rules.ratio), ca.OP_NE: ("a comparison", rules.ratio),
    ca.OP_NOT: ("not", rules.sign), ca.OP_AND: ("and", rules.sign),
    ca.OP_OR: ("or", rules.sign)}


def _pi_power(number: float) -> float:
    """1 for pi, 2 pi, pi/2, ...; -1 for their inverses; else 0."""
    magnitude = abs(number)
    for k in _PI_MULTIPLES:
        if math.isclose(magnitude, k * math.pi, rel_tol=1e-12):
            return 1.0
        if math.isclose(magnitude, 1.0 / (k * math.pi), rel_tol=1e-12):
            return -1.0
    return 0.0


def _text(expr: ca.SX) -> Callable[[], str]:
    def make() -> str:
        text = str(expr)
        return text if len(text) <= _TEXT_LENGTH else text[:_TEXT_LENGTH - 3] + "..."
    return make


class Units:
    """The units of the sub-expressions of expressions over symbols of known units."""

    def __init__(self, symbols: Mapping[int, pint.Unit]):
        #: element hash of a symbol -> its unit
        self.symbols = dict(symbols)
        self._seen: dict[int, Value | None] = {}

    @classmethod
    def of(cls, pairs: list[tuple[ca.SX, str]]) -> "Units":
        """For the symbols of ``pairs`` (symbol, unit string)."""
        return cls({sym.element_hash(): units.parse(unit) for sym, unit in pairs})

    def require(self, expr: ca.SX, unit: str | pint.Unit, what: str) -> None:
        """ExpressionError unless the scalar ``expr`` is in ``unit`` (as YAML's
        ``require_unit``); a sub-expression of unknown unit passes."""
        value = self.value(expr)
        if value is not None:
            rules.require(value, units.parse(unit) if isinstance(unit, str) else unit, what)

    def value(self, expr: ca.SX) -> Value | None:
        """The unit of the scalar ``expr`` (None: unknown), checking its operations (an
        iterative post-order walk: graphs of 10^4 nodes are usual)."""
        seen, children = self._seen, {}
        stack = [(expr, expr.element_hash())]
        while stack:
            node, key = stack[-1]
            if key in seen:
                stack.pop()
                continue
            if key not in children:
                deps = [] if node.is_symbolic() or node.is_constant() else \
                    [node.dep(i) for i in range(node.n_dep())]
                children[key] = [(d, d.element_hash()) for d in deps]
            pending = [d for d in children[key] if d[1] not in seen]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            seen[key] = self._node(node, [seen[k] for _, k in children[key]])
        return seen[expr.element_hash()]

    def _node(self, node: ca.SX, args: list[Value | None]) -> Value | None:
        if node.is_symbolic():
            unit = self.symbols.get(node.element_hash())
            return None if unit is None else Value(node, unit, node.name())
        if node.is_constant():
            return Value(node, None, _text(node), _pi_power(float(node)))
        if any(a is None for a in args):
            return None  # an operand of unknown unit: skipped
        op = node.op()
        if op in (ca.OP_MUL, ca.OP_DIV):
            return _product(node, args[0], args[1], op == ca.OP_MUL)
        if op == ca.OP_INV:
            return _product(node, Value(ca.SX(1.0), None, "1"), args[0], False)
        if op == ca.OP_SQ:
            return _product(node, args[0], args[0], True)
        if op in (ca.OP_POW, ca.OP_CONSTPOW):
            return _power(node, args[0], args[1])
        if op == ca.OP_IF_ELSE_ZERO:
            return Value(node, args[1].unit, _text(node), args[1].pi_power)
        if op == ca.OP_COPYSIGN:
            return Value(node, args[0].unit, _text(node), args[0].pi_power)
        if op not in _FUNCTIONS:
            return None
        name, rule = _FUNCTIONS[op]
        try:
            unit = rule(name, args)
        except ExpressionError:  # again, named by its text (made only for the message)
            rule(f"'{_text(node)()}'" if rule is rules.common else name, args)
            raise
        return Value(node, unit, _text(node), rules.result_pi_power(rule, args))


@functools.lru_cache(maxsize=4096)
def _combined(left: pint.Unit | None, right: pint.Unit | None, times: bool) -> pint.Unit | None:
    """The unit of left * right (or left / right); None for two bare numbers."""
    if left is None and right is None:
        return None
    lu = DIMENSIONLESS if left is None else left
    ru = DIMENSIONLESS if right is None else right
    return lu * ru if times else lu / ru


def _product(node: ca.SX, left: Value, right: Value, times: bool) -> Value:
    unit = _combined(left.unit, right.unit, times)
    pi_power = left.pi_power + (right.pi_power if times else -right.pi_power)
    return Value(node, unit, _text(node), pi_power)


def _power(node: ca.SX, base: Value, exponent: Value) -> Value | None:
    rules.require(exponent, DIMENSIONLESS, f"the exponent of '{_text(node)()}'")
    if not exponent.expr.is_constant():
        if base.unit is None or base.unit.dimensionless:
            return Value(node, base.unit, _text(node))
        raise ExpressionError(f"'{_text(node)()}': a quantity in {rules.label(base.unit)} "
                              f"can only be raised to a number")
    power = float(ca.DM(exponent.expr))
    unit = None if base.unit is None else base.unit ** power
    return Value(node, unit, _text(node), base.pi_power * power)


__all__ = ["Units", "ExpressionError", "once", "wanted"]
