"""A safe parser of equation expressions into CasADi, with unit inference (pint).

User text such as ``(F - c*v - k*x)/m`` or ``if_else(x > 0, x, 0)`` is parsed with Python's
:mod:`ast` and translated node by node; only the node types, names and functions listed here
are accepted, nothing is ever evaluated by Python (no ``eval``, no attribute access, no
imports). Dotted names (``flange.f``) name ports. Each expression is also given a unit from the
declared units of its symbols: ``+``, ``-``, comparisons, ``min``/``max``/``clip`` and the
branches of ``if_else`` need equal units, ``sin``/``exp``/... a dimensionless argument, ``x**n``
a numeric exponent when ``x`` has a unit. Numeric literals take the unit their context needs in
sums and comparisons (``k*x + 1`` is ``1 N`` when ``k*x`` is in N) and are dimensionless factors
in products. The rules (and Hz told apart from rad/s) are :mod:`models.unit_rules`, shared with
the check of Python blocks (:mod:`models.unit_check`).

Errors are :class:`ExpressionError` with the offending text; the YAML loader adds the file,
line and key.
"""
from __future__ import annotations

import ast
import keyword
import math
import re
from typing import Callable, Mapping

import casadi as ca
import pint

from models import unit_rules as rules
from models import units
from models.block import clip, saturation
from models.unit_rules import DIMENSIONLESS, ExpressionError, Value

#: longest expression text accepted (characters)
MAX_LENGTH = 10_000


def _sat(value: ca.SX, phi: ca.SX | None = None) -> ca.SX:
    return clip(value, -1.0, 1.0) if phi is None else saturation(value, phi)


#: function name -> (CasADi implementation, allowed argument counts, unit rule)
FUNCTIONS: dict[str, tuple[Callable[..., ca.SX], tuple[int, ...], rules.Rule | None]] = {
    "sin": (ca.sin, (1,), rules.dimensionless), "cos": (ca.cos, (1,), rules.dimensionless),
    "tan": (ca.tan, (1,), rules.dimensionless), "asin": (ca.asin, (1,), rules.dimensionless),
    "acos": (ca.acos, (1,), rules.dimensionless), "atan": (ca.atan, (1,), rules.dimensionless),
    "sinh": (ca.sinh, (1,), rules.dimensionless), "cosh": (ca.cosh, (1,), rules.dimensionless),
    "tanh": (ca.tanh, (1,), rules.dimensionless), "exp": (ca.exp, (1,), rules.dimensionless),
    "log": (ca.log, (1,), rules.dimensionless), "log10": (ca.log10, (1,), rules.dimensionless),
    "sqrt": (ca.sqrt, (1,), rules.square_root), "abs": (ca.fabs, (1,), rules.common),
    "sign": (ca.sign, (1,), rules.sign), "min": (ca.fmin, (2,), rules.common),
    "max": (ca.fmax, (2,), rules.common), "clip": (clip, (3,), rules.common),
    "sat": (_sat, (1, 2), rules.saturation), "if_else": (ca.if_else, (3,), rules.branches),
    "atan2": (ca.atan2, (2,), rules.ratio), "hypot": (lambda a, b: ca.sqrt(a * a + b * b),
                                                      (2,), rules.common),
    "pow": (lambda a, b: a ** b, (2,), None),  # handled like '**'
}

#: names that are constants, not symbols
CONSTANTS = {"pi": math.pi}

_COMPARE = {ast.Lt: ca.lt, ast.LtE: ca.le, ast.Gt: ca.gt, ast.GtE: ca.ge, ast.Eq: ca.eq,
            ast.NotEq: ca.ne}
_BINARY = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


#: Python keywords that are fine as names here (``lambda`` is a usual sliding-surface slope)
_KEYWORD_NAMES = [k for k in keyword.kwlist if k not in ("and", "or", "not", "if", "else")]
_KEYWORD = re.compile(r"\b(" + "|".join(_KEYWORD_NAMES) + r")\b")
_MANGLE = "_kw_"


def _parse(text: str) -> ast.expr:
    """The AST of ``text`` (Python keywords such as ``lambda`` allowed as names)."""
    try:
        return ast.parse(_KEYWORD.sub(lambda m: _MANGLE + m.group(1), text), mode="eval").body
    except SyntaxError as exc:
        col = f" near column {exc.offset}" if exc.offset else ""
        raise ExpressionError(f"syntax error in '{text}'{col}: {exc.msg}; expected an "
                              f"expression such as '(F - c*v - k*x)/m'") from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise ExpressionError(f"cannot parse '{text}': {exc}") from None


def _dotted(node: ast.AST) -> str | None:
    """``a.b.c`` of a Name/Attribute chain (keywords unmangled), None for anything else."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return ".".join(p.removeprefix(_MANGLE) for p in [node.id] + parts[::-1])


class Translator:
    """Translates expressions over a fixed set of named symbols (name -> (SX, unit string))."""

    def __init__(self, symbols: Mapping[str, tuple[ca.SX, str]]):
        self.symbols = {name: (sym, units.parse(unit)) for name, (sym, unit) in symbols.items()}

    def translate(self, text: str) -> Value:
        """CasADi expression and unit of ``text``; ExpressionError when it is not valid."""
        if not isinstance(text, (str, int, float)) or isinstance(text, bool):
            raise ExpressionError(f"expected an expression (text or number), got "
                                  f"{type(text).__name__} {text!r}")
        text = str(text).strip()
        if not text:
            raise ExpressionError("the expression is empty")
        if len(text) > MAX_LENGTH:
            raise ExpressionError(f"the expression is longer than {MAX_LENGTH} characters")
        tree = _parse(text)
        self._source = _KEYWORD.sub(lambda m: _MANGLE + m.group(1), text)
        try:
            return self._node(tree, text)
        except RecursionError:
            raise ExpressionError(f"'{text}' is nested too deeply") from None

    # ------------------------------------------------------------------ nodes
    def _segment(self, node: ast.AST, text: str) -> str:
        seg = ast.get_source_segment(self._source, node) or ast.unparse(node)
        return seg.replace(_MANGLE, "")

    def _node(self, node: ast.AST, text: str) -> Value:
        seg = self._segment(node, text)
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
                raise ExpressionError(f"'{seg}' in '{text}' is not a number; expected numbers, "
                                      f"declared names and functions")
            try:
                number = float(node.value)
            except OverflowError:  # an integer of more than 308 digits
                number = math.inf
            if not math.isfinite(number):  # 1e500 reads as inf
                raise ExpressionError(f"'{seg}' in '{text}' is not a finite number; expected "
                                      f"a number of magnitude below 1.8e308")
            return Value(ca.SX(number), None, seg)
        if isinstance(node, (ast.Name, ast.Attribute)):
            return self._name(node, seg, text)
        if isinstance(node, ast.UnaryOp):
            operand = self._node(node.operand, text)
            if isinstance(node.op, ast.USub):
                return Value(-operand.expr, operand.unit, seg, operand.pi_power)
            if isinstance(node.op, ast.UAdd):
                return Value(operand.expr, operand.unit, seg, operand.pi_power)
            if isinstance(node.op, ast.Not):
                return Value(ca.logic_not(operand.expr), DIMENSIONLESS, seg)
        if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
            return self._binary(node, seg, text)
        if isinstance(node, ast.BoolOp):
            values = [self._node(v, text) for v in node.values]
            op = ca.logic_and if isinstance(node.op, ast.And) else ca.logic_or
            expr = values[0].expr
            for v in values[1:]:
                expr = op(expr, v.expr)
            return Value(expr, DIMENSIONLESS, seg)
        if isinstance(node, ast.Compare):
            left = self._node(node.left, text)
            expr = None
            for op, right_node in zip(node.ops, node.comparators):
                if type(op) not in _COMPARE:
                    break
                right = self._node(right_node, text)
                rules.common(f"the comparison '{seg}'", [left, right])
                part = _COMPARE[type(op)](left.expr, right.expr)
                expr = part if expr is None else ca.logic_and(expr, part)
                left = right
            else:
                return Value(expr, DIMENSIONLESS, seg)
        if isinstance(node, ast.IfExp):
            return self._call_function("if_else", [node.test, node.body, node.orelse], seg, text)
        if isinstance(node, ast.Call):
            return self._call(node, seg, text)
        raise ExpressionError(
            f"'{seg}' in '{text}' is not allowed; expected numbers, declared names, + - * / **, "
            f"comparisons, and/or/not and the functions {', '.join(sorted(FUNCTIONS))}")

    def _name(self, node: ast.AST, seg: str, text: str) -> Value:
        name = _dotted(node)
        if name is None:
            raise ExpressionError(f"'{seg}' in '{text}' is not a name")
        if name in self.symbols:
            sym, unit = self.symbols[name]
            return Value(sym, unit, seg)
        if name in CONSTANTS:
            return Value(ca.SX(CONSTANTS[name]), DIMENSIONLESS, seg,
                         1.0 if name == "pi" else 0.0)
        raise ExpressionError(f"unknown symbol '{name}' in '{text}'; expected one of the "
                              f"declared names {sorted(self.symbols)} or the constant 'pi'")

    def _binary(self, node: ast.BinOp, seg: str, text: str) -> Value:
        left, right = self._node(node.left, text), self._node(node.right, text)
        op = _BINARY[type(node.op)]
        if op in "+-":
            unit = rules.common(f"'{seg}'", [left, right])
            expr = left.expr + right.expr if op == "+" else left.expr - right.expr
            return Value(expr, unit, seg, rules.common_pi_power([left, right]))
        if op == "**":
            return self._power(left, right, seg, text)
        lu = left.unit if left.unit is not None else DIMENSIONLESS
        ru = right.unit if right.unit is not None else DIMENSIONLESS
        unit = None if left.unit is None and right.unit is None else (
            lu * ru if op == "*" else lu / ru)
        expr = left.expr * right.expr if op == "*" else left.expr / right.expr
        pi_power = left.pi_power + (right.pi_power if op == "*" else -right.pi_power)
        return Value(expr, unit, seg, pi_power)

    def _power(self, base: Value, exponent: Value, seg: str, text: str) -> Value:
        rules.require(exponent, DIMENSIONLESS, f"the exponent in '{seg}'")
        expr = base.expr ** exponent.expr
        power = float(ca.DM(exponent.expr)) if exponent.expr.is_constant() else None
        if base.unit is None or base.unit.dimensionless:
            return Value(expr, base.unit, seg, 0.0 if power is None else base.pi_power * power)
        if power is None:
            raise ExpressionError(f"'{seg}' in '{text}': a quantity in "
                                  f"{rules.label(base.unit)} can only be raised to a number, "
                                  f"not to '{exponent.text}'")
        return Value(expr, base.unit ** power, seg, base.pi_power * power)

    def _call(self, node: ast.Call, seg: str, text: str) -> Value:
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            name = self._segment(node.func, text)
            raise ExpressionError(f"unknown function '{name}' in '{text}'; expected one of "
                                  f"{', '.join(sorted(FUNCTIONS))}")
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise ExpressionError(f"'{seg}' in '{text}': functions take plain positional "
                                  f"arguments")
        return self._call_function(node.func.id, node.args, seg, text)

    def _call_function(self, name: str, arg_nodes: list[ast.AST], seg: str, text: str
                       ) -> Value:
        impl, arities, rule = FUNCTIONS[name]
        if len(arg_nodes) not in arities:
            expected = " or ".join(str(a) for a in arities)
            raise ExpressionError(f"'{seg}' in '{text}': {name}() takes {expected} "
                                  f"argument(s), got {len(arg_nodes)}")
        args = [self._node(a, text) for a in arg_nodes]
        if rule is None:  # pow(a, b)
            return self._power(args[0], args[1], seg, text)
        try:
            unit = rule(f"{name}()", args)
        except ExpressionError as exc:
            raise ExpressionError(f"{exc} (in '{text}')") from None
        return Value(impl(*[a.expr for a in args]), unit, seg,
                     rules.result_pi_power(rule, args))


def require_unit(value: Value, unit: str | pint.Unit, what: str) -> None:
    """ExpressionError unless ``value`` is in ``unit`` (same dimension, factor 1)."""
    rules.require(value, units.parse(unit) if isinstance(unit, str) else unit, what)


def names_in(text: str) -> set[str]:
    """The (dotted) names an expression refers to, functions and constants excluded."""
    tree = _parse(str(text).strip())
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        name = _dotted(node)
        if name is not None:
            if name not in CONSTANTS:
                found.add(name)
            return
        if isinstance(node, ast.Call):
            for child in node.args:
                visit(child)
            return
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    return found
