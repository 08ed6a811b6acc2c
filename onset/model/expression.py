"""A sandboxed arithmetic expression in x and y (the ``[thickness] expression``), vectorised."""

from __future__ import annotations

import ast
import math
from collections.abc import Callable

import numpy as np

from .errors import ProblemError

# name -> (numpy function, smallest and largest number of arguments)
_FUNCS = {
    "sqrt": (np.sqrt, 1, 1),
    "exp": (np.exp, 1, 1),
    "log": (np.log, 1, 1),
    "sin": (np.sin, 1, 1),
    "cos": (np.cos, 1, 1),
    "tan": (np.tan, 1, 1),
    "arctan": (np.arctan, 1, 1),
    "arctan2": (np.arctan2, 2, 2),
    "tanh": (np.tanh, 1, 1),
    "abs": (np.abs, 1, 1),
    "minimum": (np.minimum, 2, 2),
    "maximum": (np.maximum, 2, 2),
    "min": (np.minimum, 2, 2),
    "max": (np.maximum, 2, 2),
    "where": (np.where, 3, 3),
    "clip": (np.clip, 3, 3),
    "cosh": (np.cosh, 1, 1),
    "sinh": (np.sinh, 1, 1),
    "hypot": (np.hypot, 2, 2),
    "heaviside": (lambda a, h0=0.5: np.heaviside(a, h0), 1, 2),
}
_CONSTS = {"pi": math.pi, "e": math.e}
_NAMES = {"x", "y"}
_OPS = (
    ast.Add,
    ast.Sub,
    ast.Mult,
    ast.Div,
    ast.Pow,
    ast.Mod,
    ast.USub,
    ast.UAdd,
    ast.Lt,
    ast.LtE,
    ast.Gt,
    ast.GtE,
    ast.Eq,
    ast.NotEq,
)


# Bounds on the evaluator's work: the text, the syntax tree, and no Python integers (2**2**40
# would build a number of 10^11 digits): every number is a float, whose powers overflow to a
# ProblemError at once instead of filling the memory.
MAX_LENGTH = 2000  # characters
MAX_NODES = 500  # syntax-tree nodes


def _arity(lo: int, hi: int) -> str:
    return f"{lo}" if lo == hi else f"{lo} or {hi}"


class _Floats(ast.NodeTransformer):
    """Every integer literal becomes a float (bounded arithmetic)."""

    def visit_Constant(self, node):
        if isinstance(node.value, int) and not isinstance(node.value, bool):
            try:
                return ast.copy_location(ast.Constant(float(node.value)), node)
            except OverflowError:
                digits = int(node.value.bit_length() * 0.30103) + 1  # (formatting the number would overflow too)
                raise ProblemError(
                    f"thickness.expression: a whole number of about {digits} digits is too large"
                ) from None
        return node


def _parse(expr: str) -> ast.Expression:
    if not isinstance(expr, str) or len(expr) > MAX_LENGTH:
        raise ProblemError(f"thickness.expression: longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(expr, mode="eval")
    except SyntaxError as exc:
        raise ProblemError(f"thickness.expression: syntax error in {expr!r} ({exc.msg})") from None
    except (ValueError, RecursionError, MemoryError) as exc:  # a 5000-digit integer, deep nesting
        raise ProblemError(f"thickness.expression: cannot parse {expr!r} ({type(exc).__name__})") from None
    if sum(1 for _ in ast.walk(tree)) > MAX_NODES:
        raise ProblemError(f"thickness.expression: more than {MAX_NODES} terms; give the thickness as a file")
    return tree


def _check_node(node, expr: str, called: set) -> None:
    """Refuse anything but numbers, x, y, pi, e, arithmetic, single comparisons and calls."""
    if isinstance(node, (ast.Expression, ast.Load, ast.BinOp, ast.UnaryOp, *_OPS)):
        return
    if isinstance(node, ast.Compare):
        if len(node.ops) > 1:
            raise ProblemError(
                f"thickness.expression: chained comparison in {expr!r}; write where(a < x, where(x < b, 1, 0), 0)"
            )
        return
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return
    if isinstance(node, ast.Name) and (node.id in _NAMES or node.id in _CONSTS):
        return
    if isinstance(node, ast.Name) and node.id in _FUNCS:
        if id(node) not in called:
            raise ProblemError(f"thickness.expression: {node.id} is a function: call it, {node.id}(...), in {expr!r}")
        return
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCS and not node.keywords:
        _, lo, hi = _FUNCS[node.func.id]
        if not lo <= len(node.args) <= hi or any(isinstance(a, ast.Starred) for a in node.args):
            raise ProblemError(
                f"thickness.expression: {node.func.id}() takes {_arity(lo, hi)} "
                f"argument(s), got {len(node.args)} in {expr!r}"
            )
        return
    what = f"name {node.id!r}" if isinstance(node, ast.Name) else type(node).__name__
    if isinstance(node, ast.Call):
        what = "a keyword argument" if getattr(node, "keywords", None) else "calling anything but a function name"
    raise ProblemError(
        f"thickness.expression: {what} is not allowed in {expr!r} (arithmetic, numpy math, x and y only)"
    )


def compile_expression(expr: str) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Compile an arithmetic formula in x, y (numpy math allowed) into a vectorised function.

    Only numbers, x, y, pi, e, arithmetic, single comparisons and the functions in ``_FUNCS``
    (with their numbers of arguments) are accepted, and the work is bounded (``MAX_LENGTH``,
    ``MAX_NODES``, float arithmetic only); anything else raises ProblemError, and so does an
    evaluation that fails. The formula is tried once at (x, y) = (0, 0) here.
    """
    tree = _parse(expr)
    called = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
    for node in ast.walk(tree):
        _check_node(node, expr, called)
    tree = ast.fix_missing_locations(_Floats().visit(tree))
    code = compile(tree, "<thickness.expression>", "eval")
    env = {"__builtins__": {}, **{k: f for k, (f, _, _) in _FUNCS.items()}, **_CONSTS}

    def h(x, y):
        try:
            with np.errstate(all="ignore"):  # inf / nan are refused by the thickness checks
                val = eval(code, env, {"x": x, "y": y})  # noqa: S307 - names checked above
            return np.broadcast_to(np.asarray(val, dtype=float), np.broadcast(x, y).shape)
        except OverflowError:
            raise ProblemError(f"thickness.expression: {expr!r} overflows the floating-point range") from None
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise ProblemError(f"thickness.expression: cannot evaluate {expr!r} ({exc})") from None

    h(np.zeros(2), np.zeros(2))
    return h
