"""Shared helpers for the tests: small problems built in code."""

from __future__ import annotations

import dataclasses as dc
import math
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402
import skfem  # noqa: E402

from onset import Base, Domain, Material, Problem, Slope, Thickness, Wall  # noqa: E402
from onset.fem import discretise  # noqa: E402
from onset.model.bed import Bed  # noqa: E402
from onset.model.thickness import ThicknessFunction  # noqa: E402


def make_problem(
    shape="interval",
    angle=20.0,
    yield_stress=2000.0,
    mu=0.0,
    law=None,
    basal=0.5,
    length=10.0,
    width=5.0,
    mesh_size=0.25,
    thickness=None,
    walls=(),
    density=1000.0,
    gravity=9.81,
    viscosity=10.0,
    **domain,
):
    """A layer on a slope in SI units (angle in degrees); uniform 1 m unless ``thickness`` is given."""
    law = law or ("drucker-prager" if mu > 0 else "bingham")
    return Problem(
        slope=Slope(angle, gravity),
        material=Material(law, density, yield_stress, mu, viscosity),
        base=Base(basal),
        domain=Domain(shape, mesh_size, length=length, width=width, **domain),
        thickness=thickness or Thickness("uniform", value=1.0),
        walls=tuple(walls),
    )


def shipped_example(tmp_path, name, edits=None):
    """A copy of examples/<name>.toml in tmp_path, with the text replacements ``edits`` {old: new}."""
    from pathlib import Path

    text = (Path(__file__).parents[1] / "examples" / f"{name}.toml").read_text()
    for old, new in (edits or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def tree(root) -> dict:
    """Every file under ``root``: relative name -> bytes (what a test compares byte for byte)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


# the velocity solvers the dynamics tests run with: ALG2 (the reference) and the interior point;
# the interior point's slower cases are marked slow (``pytest -m slow`` runs them)
def velocity_solvers(slow_interior_point: bool = False) -> list:
    import pytest

    marks = [pytest.mark.slow] if slow_interior_point else []
    return ["alg2", pytest.param("interior-point", marks=marks)]


# the interior point certifies its error by the duality gap, an energy bound whose square root
# reaches about 1e-5 g dt in double precision on steps of a few hundred nodes (dynamics/interior_point.py)
INTERIOR_POINT_TOLERANCE = 1e-5


def with_solver(problem, solver: str, floor: bool = True):
    """The problem with its [dynamics.velocity] solver set (options dropped); for the interior
    point the tolerance is at least INTERIOR_POINT_TOLERANCE unless ``floor`` is False."""
    import dataclasses as dc

    v = dc.replace(problem.dynamics.velocity, solver=solver, options=())
    if solver == "interior-point" and floor:
        v = dc.replace(v, tolerance=max(v.tolerance, INTERIOR_POINT_TOLERANCE))
    return dc.replace(problem, dynamics=dc.replace(problem.dynamics, velocity=v))


LOBE_DOMAIN = ((0.0, 1.0), (12.0, -1.0), (26.0, 0.0), (31.0, 8.0), (27.0, 17.0), (12.0, 19.0), (1.0, 15.0))


def write_lobe(path, seed=3):
    """A rough mud lobe surveyed on a 1 m ESRI grid: a thinning rim, a toe bulge, 8 % noise, a
    kinked front, and nodata in a corner (h = 0 there with outside = 'zero')."""
    rng = np.random.default_rng(seed)
    nx, ny, x0, y0 = 34, 22, -1.0, -2.0
    X, Y = np.meshgrid(x0 + np.arange(nx) + 0.5, y0 + np.arange(ny) + 0.5)
    r2 = ((X - 13) / 10) ** 2 + ((Y - 9 - 1.5 * np.sin(X / 3)) / 6) ** 2
    h = 1.2 * np.clip(1 - r2, 0, None) ** 1.2 + 0.25 * np.exp(-((X - 20) ** 2 + (Y - 8) ** 2) / 6)
    h = np.where(r2 < 1, h * (1 + 0.08 * rng.standard_normal(h.shape)), 0.0)
    nodata = (X > 28) & (Y > 15)
    rows = [" ".join("-9999" if n else f"{v:.4f}" for v, n in zip(r, m)) for r, m in zip(h[::-1], nodata[::-1])]
    header = f"ncols {nx}\nnrows {ny}\nxllcorner {x0}\nyllcorner {y0}\ncellsize 1.0\nNODATA_value -9999\n"
    path.write_text(header + "\n".join(rows) + "\n")
    return path


# a plane given as a bed (shared by the bed tests) ----------------------------------------------


def affine(theta: float, phi: float) -> np.ndarray:
    """Plane coordinates -> horizontal: x1 -> cos(theta) x1 along the fall line, rotated by phi."""
    c, s = math.cos(math.radians(phi)), math.sin(math.radians(phi))
    return np.array([[c, -s], [s, c]]) @ np.diag([math.cos(math.radians(theta)), 1.0])


def mapped_thickness(h: ThicknessFunction, A: np.ndarray) -> ThicknessFunction:
    """h o A^-1 with its proved cell ranges (an affine map keeps cells convex and their vertices)."""
    Ai = np.linalg.inv(A)

    def func(x, y):
        q = np.einsum("ij,j...->i...", Ai, np.stack(np.broadcast_arrays(x, y)))
        return h.func(q[0], q[1])

    def wrap(g):
        return None if g is None else (lambda verts, *rest: g(verts @ Ai.T, *rest))

    return ThicknessFunction(
        func,
        h.description,
        wrap(h.cell_range),
        wrap(h.remainder_range),
        wrap(h.quadratic_remainder_range),
        wrap(h.positive_part_of),
    )


def tilted_plane_as_bed(problem, theta: float = 25.0, phi: float = 30.0):
    """(plane discretisation, the same layer on the plane given as a bed over the horizontal: the
    plane of angle theta with its fall line at phi (deg) to the mesh, the mesh and thickness mapped by
    ``affine``)."""
    disc = discretise(problem)
    A = affine(theta, phi)
    t = math.tan(math.radians(theta))
    b = f"{-t * math.cos(math.radians(phi))!r} * x + {-t * math.sin(math.radians(phi))!r} * y"
    walls = tuple(Wall(tuple(A @ np.array(w.start)), tuple(A @ np.array(w.end))) for w in problem.walls)
    bed_problem = dc.replace(problem, slope=Slope(0.0, problem.slope.gravity), bed=Bed(expression=b), walls=walls)
    mesh = skfem.MeshTri(A @ disc.mesh.p, disc.mesh.t)
    return disc, discretise(bed_problem, mesh, mapped_thickness(disc.thickness, A))
