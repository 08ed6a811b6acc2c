"""Proved thickness ranges over cells (onset.model.enclosure) against dense samples of the same
interpolants, and the static bound's fallback from a field whose conic solve fails."""

import numpy as np
import pytest
from conftest import make_problem

from onset.model.enclosure import (
    dome_range,
    dome_remainder_range,
    grid_range,
    grid_remainder_range,
    linear_interpolant,
    points_range,
    points_remainder_range,
)
from onset.model.survey import GridData, PointData, bilinear, scattered_linear


def random_triangles(rng, m, lo, hi, size):
    """m random triangles with a corner in [lo, hi]^2 and sides up to ``size`` (m, 3, 2)."""
    a = rng.uniform(lo, hi, (m, 1, 2))
    return a + rng.uniform(-size, size, (m, 3, 2))


def lattice(verts, n=40):
    """Points (m, q, 2) of a barycentric lattice of step 1/n on every triangle (vertices included)."""
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1))
    keep = i + j <= n
    bary = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], axis=1) / n
    return np.einsum("qv,mvd->mqd", bary, verts)


def assert_encloses(lo, hi, samples, tol=1e-12):
    assert np.all(lo <= samples.min(axis=1) + tol)
    assert np.all(hi >= samples.max(axis=1) - tol)


def dome_values(q, centre, radius, height):
    return height * np.maximum(0.0, 1.0 - ((q - centre) ** 2).sum(axis=-1) / radius**2)


def test_dome_range_is_the_exact_range():
    rng = np.random.default_rng(0)
    centre, radius, height = np.array([0.3, -0.2]), 1.0, 2.0
    verts = random_triangles(rng, 400, -1.3, 1.3, 0.4)
    lo, hi = dome_range(verts, centre, radius, height)
    samples = dome_values(lattice(verts, 200), centre, radius, height)
    assert_encloses(lo, hi, samples)
    # exact: the minimum is at a vertex; the maximum is within the lattice's resolution of a sample
    np.testing.assert_allclose(lo, dome_values(verts, centre, radius, height).min(axis=1), atol=1e-14)
    assert np.max(hi - samples.max(axis=1)) < 2 * height * (0.8 / 200) * 2.6 / radius**2
    # a cell that holds the centre reaches the full height; one beyond the rim is dry
    inside = np.array([[[0.2, -0.3], [0.5, -0.3], [0.3, 0.0]]])
    outside = inside + 3.0
    assert dome_range(inside, centre, radius, height)[1][0] == height
    assert dome_range(outside, centre, radius, height) == (0.0, 0.0)


def test_dome_range_of_intervals():
    verts = np.array([[[-0.5], [0.25]], [[0.5], [0.9]], [[1.2], [1.5]]])
    lo, hi = dome_range(verts, (0.0,), 1.0, 1.0)
    np.testing.assert_allclose(lo, [0.75, 0.19, 0.0])
    np.testing.assert_allclose(hi, [1.0, 0.75, 0.0])


def raster(rng, nx=23, ny=17, nodata=0.05):
    x, y = 10.0 + 2.0 * np.arange(nx), -5.0 + 2.0 * np.arange(ny)
    values = rng.uniform(0.0, 3.0, (ny, nx))
    values[rng.random((ny, nx)) < nodata] = np.nan
    return GridData("test.asc", x, y, values, (2.0, 2.0))


def test_grid_range_encloses_the_bilinear_raster():
    rng = np.random.default_rng(1)
    grid = raster(rng)
    x0, x1, y0, y1 = grid.footprint
    verts = np.concatenate(
        [
            random_triangles(rng, 300, x0 + 1, x1 - 1, 1.5),  # a few centre intervals
            random_triangles(rng, 100, x0 - 2, x1 + 2, 6.0),  # large, some off the raster
        ]
    )
    verts[:300, :, 1] = verts[:300, :, 1] - x0 + y0  # the first cells in the raster's rows
    lo, hi = grid_range(grid, verts[..., 0], verts[..., 1])
    q = lattice(verts, 60)
    samples, _ = bilinear(grid, q[..., 0], q[..., 1])
    assert_encloses(lo, hi, samples)


def test_grid_range_is_exact_on_the_cell_and_shrinks_with_it():
    """Exact on the triangle (a fine lattice of it comes within its resolution of both ends, where
    the cell's bounding box would not), and of width O(size)."""
    rng = np.random.default_rng(2)
    grid = raster(rng, nodata=0.0)
    x0, x1, y0, y1 = grid.footprint
    verts = random_triangles(rng, 200, x0 + 4, y1 - 4, 3.0)
    lo, hi = grid_range(grid, verts[..., 0], verts[..., 1])
    q = lattice(verts, 200)
    fine, _ = bilinear(grid, q[..., 0], q[..., 1])
    assert_encloses(lo, hi, fine)
    step = 2 * np.max(np.abs(np.diff(grid.values, axis=0))) / 2.0 * (6.0 / 200)  # |grad h| x lattice step
    assert np.max(np.maximum(fine.min(axis=1) - lo, hi - fine.max(axis=1))) <= step
    centre = np.array([x0 + 11.3, y0 + 9.7])
    widths = []
    for size in (1.0, 0.1, 0.01):
        tri = centre + size * np.array([[[0.0, 0.0], [1.0, 0.2], [0.3, 1.0]]])
        lo, hi = grid_range(grid, tri[..., 0], tri[..., 1])
        widths.append(hi[0] - lo[0])
    assert widths[1] <= 0.11 * widths[0] + 1e-12 and widths[2] <= 0.11 * widths[1] + 1e-12


def remainder_samples(values, verts, q, hv):
    """h - h_I at lattice points q (m, k, 2) of the cells."""
    return values - linear_interpolant(verts, hv, q[..., 0], q[..., 1])


def test_remainder_ranges_are_exact_on_the_cells():
    """e = h - h_I (h_I the affine interpolant of the vertex values): the proved ranges of the
    raster and of the scattered points enclose dense samples and are reached within the lattice's
    resolution; cells partly off the data (e = -h_I there) included."""
    rng = np.random.default_rng(4)
    grid = raster(rng)
    x0, x1, y0, y1 = grid.footprint
    verts = np.concatenate(
        [random_triangles(rng, 200, x0 + 2, y1 - 2, 2.5), random_triangles(rng, 40, x0 - 2, x1 + 2, 6.0)]
    )
    hv = bilinear(grid, verts[..., 0], verts[..., 1])[0]
    lo, hi = grid_remainder_range(grid, verts, hv)
    q = lattice(verts, 160)
    e = remainder_samples(bilinear(grid, q[..., 0], q[..., 1])[0], verts, q, hv)
    assert_encloses(lo, hi, e, tol=1e-10)
    inner = np.all(
        (verts[..., 0] >= x0) & (verts[..., 0] <= x1) & (verts[..., 1] >= y0) & (verts[..., 1] <= y1), axis=1
    )
    assert inner.sum() > 100
    assert np.max(np.maximum(e[inner].min(axis=1) - lo[inner], hi[inner] - e[inner].max(axis=1))) < 0.05
    xy = rng.uniform(0.0, 50.0, (300, 2))
    pts = PointData("test.csv", xy, rng.uniform(0.0, 4.0, 300))
    verts = np.concatenate([random_triangles(rng, 200, 3.0, 47.0, 3.0), random_triangles(rng, 40, -5.0, 55.0, 12.0)])
    hv = scattered_linear(pts, verts[..., 0], verts[..., 1])[0]
    lo, hi = points_remainder_range(pts, verts, hv)
    q = lattice(verts, 160)
    e = remainder_samples(scattered_linear(pts, q[..., 0], q[..., 1])[0], verts, q, hv)
    assert_encloses(lo, hi, e, tol=1e-10)
    inner = ~np.any(scattered_linear(pts, verts[..., 0], verts[..., 1])[1], axis=1)
    assert np.max(np.maximum(e[inner].min(axis=1) - lo[inner], hi[inner] - e[inner].max(axis=1))) < 0.05


def test_points_range_encloses_the_delaunay_interpolant():
    rng = np.random.default_rng(3)
    xy = rng.uniform(0.0, 50.0, (300, 2))
    pts = PointData("test.csv", xy, rng.uniform(0.0, 4.0, 300))
    verts = np.concatenate([random_triangles(rng, 300, 3.0, 47.0, 3.0), random_triangles(rng, 60, -5.0, 55.0, 12.0)])
    lo, hi = points_range(pts, verts[..., 0], verts[..., 1])
    q = lattice(verts, 60)
    samples, _ = scattered_linear(pts, q[..., 0], q[..., 1])
    assert_encloses(lo, hi, samples)
    # exact: a finer lattice of the small cells comes within its resolution of both ends
    q = lattice(verts[:300], 120)
    fine, _ = scattered_linear(pts, q[..., 0], q[..., 1])
    gap = np.maximum(fine.min(axis=1) - lo[:300], hi[:300] - fine.max(axis=1))
    assert np.max(gap) < 0.04 < 0.1 * np.median(hi[:300] - lo[:300])
    # a cell outside the hull is dry
    far = np.array([[[100.0, 100.0], [101.0, 100.0], [100.0, 101.0]]])
    assert points_range(pts, far[..., 0], far[..., 1]) == (0.0, 0.0)


def test_static_bound_falls_back_to_a_field_that_solves(monkeypatch):
    """If the asked stress field fails in the solver, the next field's bound is given, with a note."""
    from onset.bounds.static import solve as solve_module
    from onset.conic import SolverError
    from onset.fem import discretise

    disc = discretise(make_problem(mesh_size=0.5))
    real = solve_module.solve_static
    asked = real(disc.mesh, disc.thickness, disc.law, degree=1, weight="none")

    def failing_degree_2(*args, degree=1, **kw):
        if degree == 2:
            raise SolverError("CLARABEL did not solve the static problem (test)")
        return real(*args, degree=degree, **kw)

    monkeypatch.setattr(solve_module, "solve_static", failing_degree_2)
    res = solve_module.solve_static_with_fallback(disc.mesh, disc.thickness, disc.law, degree=2, weight="none")
    assert res.stress.degree == 1
    assert res.factor == pytest.approx(asked.factor, rel=1e-9)
    assert "degree 2, weight none failed" in res.status.note
    monkeypatch.setattr(solve_module, "solve_static", lambda *a, **k: (_ for _ in ()).throw(SolverError("x")))
    with pytest.raises(SolverError):
        solve_module.solve_static_with_fallback(disc.mesh, disc.thickness, disc.law, degree=2, weight="none")


def test_dome_remainder_range_is_exact():
    """e = h - h_I on cells inside, across and beyond a dome's rim: the closed-form range encloses
    dense samples, and reaches them within the lattice's resolution where the cell is wet."""
    rng = np.random.default_rng(5)
    centre, radius, height = np.array([0.3, -0.2]), 1.0, 2.0
    verts = random_triangles(rng, 400, -1.3, 1.3, 0.4)
    hv = dome_values(verts, centre, radius, height)
    lo, hi = dome_remainder_range(verts, centre, radius, height, hv)
    q = lattice(verts, 120)
    e = remainder_samples(dome_values(q, centre, radius, height), verts, q, hv)
    assert_encloses(lo, hi, e, tol=1e-12)
    wet = dome_range(verts, centre, radius, height)[0] > 0
    assert wet.sum() > 50
    gap = np.maximum(e.min(axis=1) - lo, hi - e.max(axis=1))[wet]
    assert np.max(gap) < 1e-3
    one_d = np.array([[[-0.5], [0.25]], [[0.5], [0.9]], [[0.8], [1.5]]])
    hv1 = dome_values(one_d, centre[:1], radius, height)
    lo1, hi1 = dome_remainder_range(one_d, centre[:1], radius, height, hv1)
    x = np.linspace(0, 1, 2001)[None, :, None] * (one_d[:, 1:] - one_d[:, :1]) + one_d[:, :1]
    e1 = dome_values(x, centre[:1], radius, height) - linear_interpolant(
        np.concatenate([one_d, np.zeros_like(one_d)], axis=2), hv1, x[..., 0], 0 * x[..., 0]
    )
    assert_encloses(lo1, hi1, e1, tol=1e-12)
    np.testing.assert_allclose(hi1[:2], e1.max(axis=1)[:2], atol=1e-6)


def test_dome_quadratic_remainder_is_zero_where_wet_and_encloses_the_rim():
    """r = h - h_Q (h_Q the quadratic interpolant at vertices and edge midpoints): 0 on wet cells
    (the paraboloid is its own interpolant), an enclosure of dense samples on rim cells."""
    from onset.model.enclosure import dome_quadratic_remainder_range

    rng = np.random.default_rng(6)
    centre, radius, height = np.array([0.3, -0.2]), 1.0, 2.0
    verts = random_triangles(rng, 400, -1.3, 1.3, 0.4)
    hv = dome_values(verts, centre, radius, height)
    pairs = [(0, 1), (1, 2), (0, 2)]
    h_mid = np.stack([dome_values(0.5 * (verts[:, i] + verts[:, j]), centre, radius, height) for i, j in pairs], axis=1)
    lo, hi = dome_quadratic_remainder_range(verts, centre, radius, height, hv, h_mid)
    n = 60
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1))
    keep = i + j <= n
    lam = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], axis=1) / n  # (q, 3)
    quad = np.stack(
        [
            lam[:, 0] ** 2,
            lam[:, 1] ** 2,
            lam[:, 2] ** 2,
            2 * lam[:, 0] * lam[:, 1],
            2 * lam[:, 1] * lam[:, 2],
            2 * lam[:, 0] * lam[:, 2],
        ],
        axis=1,
    )
    mean = np.stack([0.5 * (hv[:, a] + hv[:, b]) for a, b in pairs], axis=1)
    eta = np.concatenate([hv, 2 * h_mid - mean], axis=1)
    q = np.einsum("qv,mvd->mqd", lam, verts)
    r = dome_values(q, centre, radius, height) - eta @ quad.T
    assert_encloses(lo, hi, r, tol=1e-12)
    wet = dome_range(verts, centre, radius, height)[0] > 0
    assert wet.sum() > 50 and np.max(np.abs(lo[wet])) < 1e-12 and np.max(np.abs(hi[wet])) < 1e-12
    assert np.any(hi[~wet] - lo[~wet] > 1e-3)  # the rim cells carry a real remainder


def test_dome_wet_model_is_exact():
    """The pressure-weighted element's model of a dome: q reproduces h on the wet part of every cell
    (r = e = 0 are then true), h_up bounds h above on dense lattices, h_max is h's maximum."""
    from onset.bounds.static import bernstein
    from onset.bounds.static.wet import wet_model
    from onset.fem.p1 import barycentric_gradients
    from onset.mesh import structured_rectangle
    from onset.model.thickness import dome

    mesh = structured_rectangle(10.0, 5.0, 0.6)
    th = dome((5.0, 2.5), 2.0, 1.0)
    model = wet_model(mesh, th, barycentric_gradients(mesh))
    n = 30
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1))
    keep = i + j <= n
    lam = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], axis=1) / n
    verts = np.moveaxis(mesh.p[:, mesh.t], 0, -1).transpose(1, 0, 2)
    x = np.einsum("qv,mvd->mqd", lam, verts)
    h = th(x)
    q = model.q_net @ bernstein.basis(3, 2, lam).T
    wet = h > 0
    assert np.max(np.abs(np.where(wet, h - q, 0.0))) < 1e-12
    assert np.all(h <= model.h_up @ lam.T + 1e-12)
    assert np.all(h.max(axis=1) <= model.h_max + 1e-12) and np.all(model.h_max - h.max(axis=1) < 0.05)
    assert np.array_equal(model.wet, model.h_max > 0) and np.all(model.wet[wet.any(axis=1)])
