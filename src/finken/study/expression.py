"""Safe objective and constraint formulas over a trial's metrics, parsed with :mod:`ast`.

An objective is a metric's name or a small arithmetic expression of metric names
(``iae_position + 2 * overshoot_height``; a companion run's metrics are dotted,
``swarm.landings``); a constraint is such an expression, one
comparison (``== != < <= > >=``) and another (``finken_finken_collisions == 0``).
Numbers, metric names, ``+ - * / **``, unary ``-`` and the functions ``abs min max
sqrt log exp`` are allowed; anything else — attributes, subscripts, calls of other
names, strings — is refused with a message naming the formula. As in
:mod:`finken.landscape.expression`, nothing is executed: the checked tree is turned
into small closures over a mapping of numbers.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from ..errors import FinkenError

__all__ = ["Constraint", "Formula", "parse_constraint", "parse_formula"]

_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}
_COMPARE = {ast.Eq: "==", ast.NotEq: "!=", ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}
_FUNCTIONS: dict[str, tuple[int, int | None, Callable[..., float]]] = {
    "abs": (1, 1, abs),
    "sqrt": (1, 1, lambda x: math.sqrt(x) if x >= 0 else math.nan),
    "log": (1, 1, lambda x: math.log(x) if x > 0 else math.nan),
    "exp": (1, 1, lambda x: math.exp(min(x, 700.0))),
    "min": (2, None, min),
    "max": (2, None, max),
}
Values = Mapping[str, float]


def _divide(a: float, b: float) -> float:
    return a / b if b != 0 else (math.nan if a == 0 else math.copysign(math.inf, a) * math.copysign(1.0, b))


def _power(a: float, b: float) -> float:
    try:
        value = a**b
    except (OverflowError, ZeroDivisionError):
        return math.inf
    return value if isinstance(value, float | int) else math.nan  # a negative base to a fraction is complex


@dataclass(frozen=True)
class Formula:
    """A checked formula: its text, the metric names it reads, and its evaluator."""

    source: str
    names: frozenset[str]
    _evaluate: Callable[[Values], float]

    def __call__(self, values: Values) -> float:
        try:
            return float(self._evaluate(values))
        except (OverflowError, ValueError, TypeError):
            return math.nan


@dataclass(frozen=True)
class Constraint:
    """``left OP right``; :meth:`violation` is ≤ 0 exactly when it holds (Optuna's convention)."""

    source: str
    left: Formula
    op: str
    right: Formula

    @property
    def names(self) -> frozenset[str]:
        return self.left.names | self.right.names

    def violation(self, values: Values) -> float:
        a, b = self.left(values), self.right(values)
        if math.isnan(a) or math.isnan(b):
            return math.inf
        gap = {"==": abs(a - b), "!=": 1.0 if a == b else 0.0, "<": a - b, "<=": a - b, ">": b - a, ">=": b - a}
        value = gap[self.op]
        if self.op in ("<", ">") and value == 0:
            return 1e-12  # strict: equality does not hold
        return value

    def holds(self, values: Values) -> bool:
        return self.violation(values) <= 0


def parse_formula(source: str, known: Iterable[str], what: str) -> Formula:
    """``source`` checked against the whitelist and the ``known`` metric names; ``what`` names it in errors."""
    tree = _parse(source, what)
    return _build_formula(source, tree.body, frozenset(known), what)


def parse_constraint(source: str, known: Iterable[str], what: str) -> Constraint:
    """A constraint ``expression OP expression`` (one comparison)."""
    tree = _parse(source, what)
    node = tree.body
    if not isinstance(node, ast.Compare) or len(node.ops) != 1:
        raise FinkenError(f"{what} = {source!r} must be one comparison, e.g. 'finken_finken_collisions == 0'")
    op = _COMPARE.get(type(node.ops[0]))
    if op is None:
        raise FinkenError(f"{what} = {source!r}: only == != < <= > >= compare")
    known = frozenset(known)
    left = _build_formula(ast.get_source_segment(source, node.left) or source, node.left, known, what)
    right = _build_formula(
        ast.get_source_segment(source, node.comparators[0]) or source, node.comparators[0], known, what
    )
    return Constraint(source, left, op, right)


def _parse(source: str, what: str) -> ast.Expression:
    if not isinstance(source, str) or not source.strip():
        raise FinkenError(f"{what} must be a metric name or a formula (text), not {source!r}")
    if len(source) > 1000:
        raise FinkenError(f"{what} is {len(source)} characters long; the limit is 1000")
    try:
        return ast.parse(source.strip(), mode="eval")
    except SyntaxError as error:
        raise FinkenError(f"{what} = {source!r} is not a valid formula: {error.msg}") from None


def _dotted(node: ast.AST) -> str | None:
    """``a.b.c`` for a chain of names, else None."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    return ".".join([node.id, *reversed(parts)]) if isinstance(node, ast.Name) else None


def _build_formula(source: str, root: ast.AST, known: frozenset[str], what: str) -> Formula:
    names: set[str] = set()

    def refuse(reason: str) -> FinkenError:
        return FinkenError(f"{what} = {source!r}: {reason}")

    def build(node: ast.AST) -> Callable[[Values], float]:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, bool) or not isinstance(node.value, int | float):
                raise refuse(f"{node.value!r} is not a number")
            value = float(node.value)
            return lambda values: value
        if isinstance(node, ast.Name):
            if node.id in ("pi", "e"):
                value = math.pi if node.id == "pi" else math.e
                return lambda values: value
            if node.id not in known:
                raise refuse(f"unknown metric {node.id!r}; the metrics are {', '.join(sorted(known))}")
            names.add(node.id)
            name = node.id
            return lambda values: float(values[name])
        if isinstance(node, ast.Attribute) and _dotted(node) is not None:  # a companion run's metric: swarm.landings
            name = _dotted(node)
            if name not in known:
                raise refuse(f"unknown metric {name!r}; the metrics are {', '.join(sorted(known))}")
            names.add(name)
            return lambda values: float(values[name])
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            inner = build(node.operand)
            return (lambda values: -inner(values)) if isinstance(node.op, ast.USub) else inner
        if isinstance(node, ast.BinOp) and (type(node.op) in _BINARY or isinstance(node.op, ast.Pow)):
            left, right = build(node.left), build(node.right)
            if isinstance(node.op, ast.Pow):
                return lambda values: _power(left(values), right(values))
            if isinstance(node.op, ast.Div):
                return lambda values: _divide(left(values), right(values))
            op = _BINARY[type(node.op)]
            return lambda values: op(left(values), right(values))
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCTIONS:
            low, high, function = _FUNCTIONS[node.func.id]
            if node.keywords or not low <= len(node.args) <= (high or len(node.args)):
                raise refuse(f"{node.func.id}() takes {low}{'' if high == low else ' or more'} argument(s)")
            args = [build(a) for a in node.args]
            return lambda values: function(*(a(values) for a in args))
        if isinstance(node, ast.Compare):
            raise refuse("a comparison belongs in constraints, not here")
        allowed = "numbers, metric names, + - * / **, and the functions " + ", ".join(_FUNCTIONS)
        raise refuse(f"{type(node).__name__} is not allowed; a formula may use {allowed}")

    evaluate = build(root)
    return Formula(source.strip(), frozenset(names), evaluate)
