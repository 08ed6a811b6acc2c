"""Thickness fields h(x) >= 0 (m): from a problem's [thickness] table, vectorised.

A thickness is either a function of position (uniform, dome, expression) or
values attached to a mesh (file: one value per cell, or per node). Both are
turned into numbers at quadrature points by ``onset.discretization``.
"""
from __future__ import annotations

import ast
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .problem import ProblemError, Thickness

_FUNCS = {
    "sqrt": np.sqrt, "exp": np.exp, "log": np.log, "sin": np.sin, "cos": np.cos, "tan": np.tan,
    "arctan": np.arctan, "arctan2": np.arctan2, "tanh": np.tanh, "abs": np.abs,
    "minimum": np.minimum, "maximum": np.maximum, "min": np.minimum, "max": np.maximum,
    "where": np.where, "clip": np.clip, "cosh": np.cosh, "sinh": np.sinh, "hypot": np.hypot,
    "heaviside": lambda a: np.heaviside(a, 0.5),
}
_CONSTS = {"pi": math.pi, "e": math.e}
_NAMES = {"x", "y"}
_OPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Mod, ast.USub, ast.UAdd,
        ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Eq, ast.NotEq)


def compile_expression(expr: str) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """Compile an arithmetic formula in x, y (numpy math allowed) into a vectorised function.

    Only numbers, x, y, pi, e, arithmetic, comparisons and the functions in
    ``_FUNCS`` are accepted; anything else raises ProblemError.
    """
    try:
        tree = ast.parse(expr, mode="eval")
    except SyntaxError as exc:
        raise ProblemError(f"thickness.expression: syntax error in {expr!r} ({exc.msg})") from None
    for node in ast.walk(tree):
        if isinstance(node, (ast.Expression, ast.Load, ast.BinOp, ast.UnaryOp, ast.Compare)):
            continue
        if isinstance(node, _OPS):
            continue
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) \
                and not isinstance(node.value, bool):
            continue
        if isinstance(node, ast.Name) and (node.id in _NAMES or node.id in _CONSTS or node.id in _FUNCS):
            continue
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCS \
                and not node.keywords:
            continue
        what = type(node).__name__
        if isinstance(node, ast.Name):
            what = f"name {node.id!r}"
        raise ProblemError(f"thickness.expression: {what} is not allowed in {expr!r} "
                           "(arithmetic, numpy math, x and y only)")
    code = compile(tree, "<thickness.expression>", "eval")
    env = {"__builtins__": {}, **_FUNCS, **_CONSTS}

    def h(x, y):
        val = eval(code, env, {"x": x, "y": y})  # noqa: S307 - names checked above
        return np.broadcast_to(np.asarray(val, dtype=float), np.broadcast(x, y).shape)

    return h


@dataclass(frozen=True)
class ThicknessFunction:
    """h(x) as a vectorised function of points of shape (..., dim)."""

    func: Callable[[np.ndarray, np.ndarray], np.ndarray]
    description: str = ""

    def __call__(self, points: np.ndarray) -> np.ndarray:
        points = np.asarray(points, dtype=float)
        x = points[..., 0]
        y = points[..., 1] if points.shape[-1] > 1 else np.zeros_like(x)
        h = np.asarray(self.func(x, y), dtype=float)
        if not np.all(np.isfinite(h)):
            raise ProblemError(f"thickness: {self.description} is not finite on the domain")
        if np.any(h < 0):
            raise ProblemError(f"thickness: {self.description} is negative on the domain "
                               f"(min {h.min():.3g} m)")
        return h


@dataclass(frozen=True)
class MeshThickness:
    """h given on a mesh: ``cell`` values (P0, one per cell) or ``node`` values (P1)."""

    values: np.ndarray
    location: str = "auto"  # "cell", "node", or "auto" (decided by the mesh's sizes)

    def __post_init__(self):
        v = np.asarray(self.values, dtype=float)
        if self.location not in ("cell", "node", "auto"):
            raise ValueError("location must be 'cell', 'node' or 'auto'")
        if not np.all(np.isfinite(v)):
            raise ProblemError("thickness: values are not finite")
        if np.any(v < 0):
            raise ProblemError(f"thickness: negative value {v.min():.3g} m")


def uniform(value: float) -> ThicknessFunction:
    return ThicknessFunction(lambda x, y: np.full(np.broadcast(x, y).shape, float(value)),
                             f"uniform {value} m")


def dome(center, radius: float, height: float, dim: int = 2) -> ThicknessFunction:
    """Paraboloid cap h = height * max(0, 1 - |x - c|^2 / radius^2) (a parabola on an interval)."""
    cx, cy = center

    def f(x, y):
        r2 = (x - cx) ** 2 + ((y - cy) ** 2 if dim == 2 else 0.0)
        return height * np.maximum(0.0, 1.0 - r2 / radius ** 2)

    return ThicknessFunction(f, f"dome (height {height} m, radius {radius} m)")


def thickness_from_spec(spec: Thickness, dim: int = 2, resolve=None):
    """A ThicknessFunction (uniform, dome, expression) or MeshThickness (file)."""
    if spec.kind == "uniform":
        return uniform(spec.value)
    if spec.kind == "dome":
        return dome(spec.center, spec.radius, spec.height, dim)
    if spec.kind == "expression":
        return ThicknessFunction(compile_expression(spec.expression), f"expression {spec.expression!r}")
    if spec.kind == "file":
        path = resolve(spec.file) if resolve else spec.file
        try:
            vals = np.load(path) if str(path).endswith(".npy") else np.loadtxt(path, ndmin=1)
        except (OSError, ValueError) as exc:
            raise ProblemError(f"thickness.file: cannot read {path} ({exc})") from None
        return MeshThickness(np.ravel(vals), "auto")
    raise ProblemError(f"thickness.kind: {spec.kind!r}")


def sheet_thickness(problem, thickness=None) -> Callable[[np.ndarray], np.ndarray]:
    """h(x1) (m) of an interval-domain problem as a vectorised function of x1.

    Values attached to the mesh (a thickness file) are interpolated linearly between the nodes, or
    between the cell centres, of the problem's interval mesh, whichever count they match.
    """
    dom = problem.domain
    if dom.shape != "interval":
        raise ProblemError("thickness: a sheet needs domain.shape = 'interval'")
    th = thickness or thickness_from_spec(problem.thickness, 1, resolve=problem.resolve)
    if isinstance(th, ThicknessFunction):
        return lambda x: th(np.asarray(x, dtype=float)[..., None])
    from .mesh import build_mesh
    mesh = build_mesh(dom, problem.walls, resolve=problem.resolve)
    vals = np.asarray(th.values, dtype=float)
    nodes = np.sort(mesh.p[0])
    centres = np.sort(mesh.p[0, mesh.t].mean(axis=0))
    if len(vals) == len(nodes) and th.location in ("node", "auto"):
        xs = nodes
    elif len(vals) == len(centres) and th.location in ("cell", "auto"):
        xs = centres
    else:
        raise ProblemError(f"thickness.file: {len(vals)} values, but the interval mesh has "
                           f"{len(centres)} cells and {len(nodes)} nodes")
    return lambda x: np.interp(np.asarray(x, dtype=float), xs, vals)
