"""Scattered survey points: the Delaunay interpolant of non-negative data is never negative, even
where the barycentric weights' round-off makes the raw combination -1e-17 (a thinning rim of zeros)."""

from __future__ import annotations

import dataclasses

import numpy as np
from conftest import make_problem

from onset import Wall
from onset.fem import discretise
from onset.model import Thickness

LOBE = ((0.0, 1.0), (12.0, -1.0), (26.0, 0.0), (31.0, 8.0), (27.0, 17.0), (12.0, 19.0), (1.0, 15.0))


def _grid_lobe_csv(path, seed=3):
    """A rough lobe surveyed on a 1 m grid (cell centres) and written as points: 8 % noise, a toe
    bulge, zeros all round its rim, a corner without data."""
    rng = np.random.default_rng(seed)
    X, Y = np.meshgrid(np.arange(34) - 0.5, np.arange(22) - 1.5)
    r2 = ((X - 13) / 10) ** 2 + ((Y - 9 - 1.5 * np.sin(X / 3)) / 6) ** 2
    h = 1.2 * np.clip(1 - r2, 0, None) ** 1.2 + 0.25 * np.exp(-((X - 20) ** 2 + (Y - 8) ** 2) / 6)
    h = np.where(r2 < 1, h * (1 + 0.08 * rng.standard_normal(h.shape)), 0.0)
    keep = ~((X > 28) & (Y > 15))
    rows = np.c_[X[keep], Y[keep], np.round(h[keep], 4)]
    np.savetxt(path, rows, delimiter=",", header="x,y,h", comments="", fmt="%.4f")
    return path


def test_a_mesh_whose_quadrature_meets_the_round_off_is_accepted(tmp_path):
    """The mesh of this wall puts rim quadrature points where scipy's barycentric combination of a
    zero rim gives -5e-17 m; that was refused as a negative thickness."""
    f = _grid_lobe_csv(tmp_path / "lobe.csv")
    p = make_problem(
        shape="polygon",
        vertices=LOBE,
        angle=28.0,
        density=1900.0,
        yield_stress=2000.0,
        basal=0.42,
        mesh_size=2.0,
        thickness=Thickness("points", file=str(f), outside="zero"),
    )
    p = dataclasses.replace(p, walls=(Wall((18.0, 0.0), (18.0, 20.0)),))
    d = discretise(p)
    assert d.layer is not None and d.mesh.t.shape[1] > 100
