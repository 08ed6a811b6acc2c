"""Shared helpers for the tests: small problems built in code."""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

from onset import Base, Domain, Material, Problem, Slope, Thickness  # noqa: E402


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
