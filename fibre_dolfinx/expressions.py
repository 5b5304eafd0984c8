"""Formulas from scene files, parsed once with a whitelist and never handed to eval().

One small interpreter serves both kinds: coordinate predicates of supports and probes (numpy,
boolean) and hardening laws written in the plastic strain (UFL or numpy, arithmetic only).
"""

from __future__ import annotations

import ast
import operator
from collections.abc import Callable

import numpy as np

from .errors import SceneError

ARITHMETIC = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
              ast.Div: operator.truediv, ast.Pow: operator.pow}
COMPARISONS = {ast.Lt: np.less, ast.LtE: np.less_equal, ast.Gt: np.greater,
               ast.GtE: np.greater_equal, ast.Eq: np.equal, ast.NotEq: np.not_equal}
LOGIC = (ast.BoolOp, ast.And, ast.Or, ast.Not, ast.Compare, *COMPARISONS)


class SafeExpression:
    """An expression over the given names and functions (name → callable). Numbers,
    + - * / **, unary signs and calls are always allowed; with `logic`, comparisons and
    and/or/not too (evaluated element-wise with numpy)."""

    def __init__(self, text: str, path: str, names: tuple[str, ...],
                 functions: dict[str, Callable], logic: bool = False, what: str = "expression"):
        self.text, self.path, self.names, self.functions = text, path, names, functions
        try:
            self.tree = ast.parse(text, mode="eval").body
        except SyntaxError as exc:
            raise SceneError(path, text, f"not a valid {what} ({exc.msg})") from None
        allowed = (ast.BinOp, ast.UnaryOp, ast.USub, ast.UAdd, ast.Call, ast.Name, ast.Constant,
                   ast.Load, *ARITHMETIC, *(LOGIC if logic else ()))
        for node in ast.walk(self.tree):
            if not isinstance(node, allowed):
                raise SceneError(path, text, f"'{type(node).__name__}' is not allowed in a {what}")
            if isinstance(node, ast.Name) and node.id not in names and node.id not in functions:
                raise SceneError(path, text, f"unknown name '{node.id}' (names: "
                                 f"{', '.join(names)}; functions: {', '.join(functions)})")
            if isinstance(node, ast.Call) and (not isinstance(node.func, ast.Name)
                                               or node.func.id not in functions or node.keywords):
                raise SceneError(path, text, "only plain calls of the listed functions")
            if isinstance(node, ast.Constant) and (isinstance(node.value, bool)
                                                   or not isinstance(node.value, (int, float))):
                raise SceneError(path, text, "only numeric constants are allowed")

    def evaluate(self, values: dict):
        return self._eval(self.tree, values)

    def _eval(self, node: ast.AST, values: dict):
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            return values[node.id]
        if isinstance(node, ast.UnaryOp):
            operand = self._eval(node.operand, values)
            if isinstance(node.op, ast.Not):
                return np.logical_not(operand)
            return -operand if isinstance(node.op, ast.USub) else operand
        if isinstance(node, ast.BinOp):
            return ARITHMETIC[type(node.op)](self._eval(node.left, values),
                                             self._eval(node.right, values))
        if isinstance(node, ast.BoolOp):
            combine = np.logical_and if isinstance(node.op, ast.And) else np.logical_or
            out = self._eval(node.values[0], values)
            for other in node.values[1:]:
                out = combine(out, self._eval(other, values))
            return out
        if isinstance(node, ast.Compare):
            left, out = self._eval(node.left, values), True
            for op, comparator in zip(node.ops, node.comparators, strict=True):
                right = self._eval(comparator, values)
                out = np.logical_and(out, COMPARISONS[type(op)](left, right))
                left = right
            return out
        args = [self._eval(a, values) for a in node.args]              # ast.Call
        try:
            return self.functions[node.func.id](*args)
        except TypeError:
            raise SceneError(self.path, self.text, f"wrong arguments to {node.func.id}") from None


def _isclose(a, b, tol: float = 1e-8):
    return np.isclose(a, b, rtol=0.0, atol=tol)


class CoordinatePredicate(SafeExpression):
    """A vectorised boolean expression in x, y, z (supports and probes).

    Allowed: numbers, x, y, z, pi, + - * / **, comparisons, and/or/not, abs, sqrt, sin, cos,
    isclose(a, b[, tol]) (absolute tolerance, default 1e-8 [mm])."""

    FUNCTIONS = {"abs": np.abs, "sqrt": np.sqrt, "sin": np.sin, "cos": np.cos,
                 "isclose": _isclose}

    def __init__(self, text: str, path: str):
        super().__init__(text, path, ("x", "y", "z", "pi"), self.FUNCTIONS, logic=True,
                         what="predicate")

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """x has shape (3, n) as in dolfinx markers; returns a boolean array of length n."""
        result = self.evaluate({"x": x[0], "y": x[1], "z": x[2], "pi": np.pi})
        return np.broadcast_to(np.asarray(result, dtype=bool), x[0].shape).copy()
