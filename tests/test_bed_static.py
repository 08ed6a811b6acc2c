"""The certified static lower bound on a bed, its bracket with the kinematic bound and its refinement:
a plane given as a bed (tilted in any direction, on the plane's mesh mapped to the horizontal) gives
the plane model's bound; a 1D bed with a kink against the exact block formula with the facets' own
loads; the unfolded edge frames against the lifted 3D edges; on curved and rough beds the lower
bound stays below the p1 upper bound of the same mesh, above the stress-free field, and the bracket
closes under refinement."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
import skfem
from conftest import make_problem, tilted_plane_as_bed

from onset import Thickness, Wall, safety_factor
from onset.bounds.bracket import bed_gap_indicator
from onset.bounds.kinematic import OPERATORS, solve_kinematic
from onset.bounds.static import solve_static
from onset.bounds.static.stress_free import stress_free_bound
from onset.bounds.static.traction import edge_frames
from onset.conic import Outcome
from onset.fem import discretise
from onset.fem.bed import facet_geometry
from onset.mesh import mesh_facets
from onset.model.bed import Bed

THETA, PHI = 25.0, 30.0  # the plane's angle, and its fall line's direction in the horizontal (deg)
FIELDS = [(1, "none"), (2, "none"), (2, "pressure")]


def _static(disc, degree, weight, walls=None):
    walls = disc.walls if walls is None else walls
    return solve_static(disc.mesh, disc.thickness, disc.law, walls, degree=degree, weight=weight, bed=disc.layer.bed)


DOME = Thickness("dome", center=(6.0, 4.0), radius=3.8, height=1.2)  # inside the rectangle: no rim on its sides
WALL = (Wall((9.0, 1.5), (9.0, 6.5)),)


@pytest.mark.parametrize(
    "degree,weight,law,mu",
    [(1, "none", "bingham", 0.0), (2, "pressure", "bingham", 0.0), (2, "none", "drucker-prager", 0.2),
     (2, "pressure", "drucker-prager", 0.2)],
)  # fmt: skip
def test_a_tilted_plane_given_as_a_bed_gives_the_plane_static_bound(degree, weight, law, mu):
    """Every cell's stress in its facet frame, the traction in the unfolded edge frames, the facet's
    loads: on a plane seen from the horizontal (fall line at 30 deg to the mesh axes, with a wall) the
    certified bound is the plane model's to solver tolerance, for every field (rel 2e-6 where Clarabel
    said optimal on both, 2e-5 where it said "almost solved" on one: observed 1e-11 to 1.7e-6). The
    dome stays inside the rectangle: a rim tangent to a free side makes that side "wet" by round-off on
    one mesh and dry on the other, and its traction rows (S = pbar(h) Q) then differ (1.7e-4)."""
    p = make_problem(
        "rectangle", angle=THETA, basal=0.35, yield_stress=500.0, mu=mu, law=law, length=12.0, width=8.0,
        mesh_size=1.2, thickness=DOME, walls=WALL,
    )  # fmt: skip
    plane, bed = tilted_plane_as_bed(p, THETA, PHI)
    assert bed.layer.bed is not None and not np.all(bed.layer.bed.grad_b == 0)
    f0, f1 = _static(plane, degree, weight), _static(bed, degree, weight)
    optimal = all(f.status.outcome is Outcome.OPTIMAL for f in (f0, f1))
    assert f1.factor == pytest.approx(f0.factor, rel=2e-6 if optimal else 2e-5)
    assert f1.equality_residual < 1e-9
    assert stress_free_bound(bed.mesh, bed.thickness, bed.law, bed.layer.bed) == pytest.approx(
        stress_free_bound(plane.mesh, plane.thickness, plane.law), rel=1e-12
    )


def test_the_gap_split_on_a_plane_given_as_a_bed_adds_up():
    """On a bed without kinks the facets' gap shares add up to upper - lower (the static field's
    traction continuity in the unfolded frames cancels its work on the cells' boundaries)."""
    p = make_problem(
        "rectangle", angle=THETA, basal=0.35, yield_stress=500.0, length=12.0, width=8.0, mesh_size=1.2,
        thickness=DOME, walls=WALL,
    )  # fmt: skip
    _, bed = tilted_plane_as_bed(p, THETA, PHI)
    kin = solve_kinematic(OPERATORS["p1"](bed.mesh, bed.layer, bed.walls))
    st = _static(bed, 2, "pressure")
    assert kin.factor - st.factor > 1e-3
    assert bed_gap_indicator(bed, st, kin).sum() == pytest.approx(kin.factor - st.factor, rel=1e-5, abs=1e-7)


# ---------------------------------------------------------------------------
# 1D: a bed with a kink, against the exact block formula with the facets' own loads
# ---------------------------------------------------------------------------
def _blocks_1d(law, h, slopes, lengths):
    """lambda_c of a uniform sheet (thickness h normal to the bed) on a bed of straight pieces
    (angles ``slopes`` in deg, lengths ``lengths`` along the bed), free ends: the minimum over blocks
    [a, b] (arclength) sliding along the bed of J / |P| with

        J = 2 kbar_a [a > 0] + 2 kbar_b [b < l] + int_a^b tf,    P = int_a^b rho h g_t + pbar_a [a > 0] - pbar_b [b < l]

    (kbar, pbar, tf, g_t with the piece's own g_n = g cos, g_t = g sin; an end at a kink takes either
    piece's values). J / P is linear-fractional on every pair of pieces, so the minimum is at the ends
    of the pieces, or at the limit of a vanishing block (a = b: a free end's collapse 2 kbar / pbar,
    the pressure jump at a kink): a grid of each piece with the kinks taken from both sides contains
    them."""
    g = 9.81
    s, piece, start = [], [], 0.0
    for k, length in enumerate(lengths):
        s.append(start + np.linspace(0.0, length, 41))
        piece.append(np.full(41, k))
        start += length
    s, piece = np.concatenate(s), np.concatenate(piece)
    gn = g * np.cos(np.radians(np.array(slopes)))[piece]
    gt = g * np.sin(np.radians(np.array(slopes)))[piece]
    tf, f = law.basal_friction_threshold(h, gn), law.density * h * gt
    # cumulative integrals along the bed (each piece's own density)
    ds = np.diff(s)
    same = np.diff(piece) == 0
    F = np.concatenate([[0.0], np.cumsum(np.where(same, tf[1:] * ds, 0.0))])
    G = np.concatenate([[0.0], np.cumsum(np.where(same, f[1:] * ds, 0.0))])
    kb, pb = law.shallow_yield_limit(h, gn), law.depth_integrated_pressure(h, gn)
    total = s[-1]
    a, b = np.meshgrid(np.arange(len(s)), np.arange(len(s)), indexing="ij")
    ok = a <= b  # a == b: the limit of a vanishing block there (2 kbar / pbar at a free end, across a kink)
    inner_a, inner_b = s[a] > 0, s[b] < total
    J = 2 * kb[a] * inner_a + 2 * kb[b] * inner_b + F[b] - F[a]
    P = G[b] - G[a] + pb[a] * inner_a - pb[b] * inner_b
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(ok & (np.abs(P) > 0), J / np.abs(P), np.inf)
    return float(ratio.min())


def _kinked_problem(slopes, lengths, yield_stress, basal, n):
    """A uniform 1 m sheet on straight pieces over a horizontal reference line, a node at each kink."""
    xs = np.cumsum([0.0] + [length * math.cos(math.radians(a)) for a, length in zip(slopes, lengths)])
    zs = np.cumsum([0.0] + [-length * math.sin(math.radians(a)) for a, length in zip(slopes, lengths)])
    expr = f"{-math.tan(math.radians(slopes[0]))!r} * x"  # the first piece
    for k in range(1, len(slopes)):  # max of the lines: a bed that flattens is convex
        line = f"{float(zs[k])!r} - {math.tan(math.radians(slopes[k]))!r} * (x - {float(xs[k])!r})"
        expr = f"max({expr}, {line})"
    p = dc.replace(
        make_problem(angle=0.0, yield_stress=yield_stress, basal=basal, length=float(xs[-1])), bed=Bed(expression=expr)
    )
    x = np.unique(np.concatenate([np.linspace(0.0, xs[-1], n + 1), xs]))
    return p, discretise(p, skfem.MeshLine(x))


@pytest.mark.parametrize(
    "slopes,lengths,yield_stress,basal",
    [
        ((30.0, 10.0), (10.0, 10.0), 3000.0, 0.45),  # the steep piece slides onto the flat one
        ((35.0, 20.0, 5.0), (6.0, 8.0, 10.0), 3000.0, 0.45),  # three pieces: a block slides over a kink
    ],
)
def test_a_kinked_1d_bed_gives_the_exact_block_factor(slopes, lengths, yield_stress, basal):
    """Bingham sheet, uniform 1 m, on a bed of straight pieces meeting at kinks (nodes of the mesh):
    the certified lower bound is the exact lambda_c of the block formula with each piece's loads (the
    static field is exact on this piecewise-flat bed), and the p1 bound with its kink terms is above."""
    for n in (12, 30):
        p, disc = _kinked_problem(slopes, lengths, yield_stress, basal, n)
        exact = _blocks_1d(disc.law, 1.0, slopes, lengths)
        for degree, weight in FIELDS:
            st = _static(disc, degree, weight)
            assert st.factor == pytest.approx(exact, rel=1e-7)
        up = safety_factor(p, "p1", discretisation=disc).safety_factor
        assert up >= exact * (1 - 1e-8)
    assert safety_factor(p, "static", discretisation=disc).lower == pytest.approx(exact, rel=1e-7)


# ---------------------------------------------------------------------------
# the unfolded edge frames against the lifted edges in space
# ---------------------------------------------------------------------------
def test_edge_frames_are_the_unfolded_frames_of_the_lifted_edges():
    """For every interior edge of a random bed: the facet basis U = M Q^-1 is orthonormal, the
    conormal nu_c lifts to the unit vector of facet c normal to the common edge, pointing from cell
    0 to cell 1, and the rows E_c S nu_c are the components of the lifted traction U S nu_c along the
    lifted edge and that conormal, written in facet 0's basis (the unfolding of facet 1 onto 0)."""
    rng = np.random.default_rng(4)
    mesh = skfem.MeshTri.init_symmetric().refined(2)
    mesh = skfem.MeshTri(mesh.p + 0.01 * rng.normal(size=mesh.p.shape) * (mesh.p > 0) * (mesh.p < 1), mesh.t)
    bed = facet_geometry(mesh, 0.4 * rng.normal(size=mesh.p.shape[1]), 0.2, 9.81)
    fac = mesh_facets(mesh)
    E0, nu0, E1, nu1 = edge_frames(mesh, fac, bed)
    inner = np.flatnonzero(fac.cells[:, 1] >= 0)
    centre = mesh.p[:, mesh.t].mean(axis=1)
    for e in inner:
        n0, n1 = fac.nodes[e]
        lift = [np.r_[mesh.p[:, k], bed.heights[k]] for k in (n0, n1)]
        t3 = (lift[1] - lift[0]) / np.linalg.norm(lift[1] - lift[0])
        mid = 0.5 * (lift[0] + lift[1])
        basis0 = None
        for side, (E, nu) in enumerate(((E0, nu0), (E1, nu1))):
            T = fac.cells[e, side]
            M = np.vstack([np.eye(2), bed.grad_b[T]])
            U = M @ bed.frame_inverse[T]
            assert np.allclose(U.T @ U, np.eye(2), atol=1e-13)
            normal = np.cross(M[:, 0], M[:, 1])
            n3 = np.cross(normal, t3)
            n3 /= np.linalg.norm(n3)
            c3 = np.r_[centre[:, T], bed.grad_b[T] @ (centre[:, T] - mesh.p[:, n0]) + bed.heights[n0]]
            if (n3 @ (c3 - mid) > 0) == (side == 0):  # cell 0 lies behind the conormal, cell 1 ahead
                n3 = -n3
            assert np.allclose(U @ nu[e], n3, atol=1e-12)
            if side == 0:
                basis0 = (U.T @ t3, U.T @ n3)  # the unfolded edge frame in facet 0's components
            S = rng.normal(size=3)
            St = np.array([[S[0], S[2]], [S[2], S[1]]])
            traction = U @ St @ nu[e]
            rows = E[e] @ (St @ nu[e])
            assert np.allclose(rows, basis0[0] * (t3 @ traction) + basis0[1] * (n3 @ traction), atol=1e-12)


# ---------------------------------------------------------------------------
# curved and rough beds: lower <= upper on the same mesh, certification, refinement
# ---------------------------------------------------------------------------
TAN30 = math.tan(math.radians(30.0))
CURVED = f"-{TAN30!r} * x + {TAN30 / 24!r} * x * x + 0.03 * (y - 4) ** 2"  # flattens, a shallow channel
ROUGH = f"-{TAN30!r} * x + 0.12 * sin(2.3 * x + 0.4) * cos(1.7 * y) + 0.05 * sin(5.1 * y)"


def _bed_problem(expr, mesh_size, mu=0.0, walls=()):
    p = make_problem(
        "rectangle", angle=0.0, basal=0.45, yield_stress=1000.0, mu=mu, length=12.0, width=8.0,
        mesh_size=mesh_size, thickness=Thickness("dome", center=(5.0, 4.0), radius=3.5, height=1.0), walls=walls,
    )  # fmt: skip
    return dc.replace(p, bed=Bed(expression=expr))


@pytest.mark.parametrize(
    "expr,mu,walls",
    [(CURVED, 0.0, ()), (ROUGH, 0.0, ()), (ROUGH, 0.2, (Wall((7.5, 2.0), (7.5, 6.0)),))],
)
def test_on_curved_and_rough_beds_the_lower_bound_is_below_the_upper(expr, mu, walls):
    """Both fields: certified (traction residual at round-off, every cone within its radius), at least
    the stress-free field's bound, at most the p1 bound of the same mesh and bed (which counts the kink
    jumps); with a wall the bound is at least the one without it. The cells' gap shares (the facets'
    own, without the jumps between them) add up to most of the gap (observed 99.1 % on the curved bed,
    95.5 % on the rough one) and none is negative beyond round-off of the solvers."""
    disc = discretise(_bed_problem(expr, 1.2, mu, walls))
    assert np.ptp(disc.layer.bed.slope_degrees()) > 5.0  # the facets do differ
    kin = solve_kinematic(OPERATORS["p1"](disc.mesh, disc.layer, disc.walls))
    up = kin.factor
    floor = stress_free_bound(disc.mesh, disc.thickness, disc.law, disc.layer.bed)
    for degree, weight in ((1, "none"), (2, "pressure")):
        st = _static(disc, degree, weight)
        assert st.status.certified and st.equality_residual < 1e-10
        assert max(st.stress.yield_utilisation.max(), st.stress.friction_utilisation.max()) <= 1 + 1e-9
        assert floor * (1 - 1e-7) <= st.factor <= up
        if walls:
            assert st.factor >= _static(disc, degree, weight, walls=()).factor * (1 - 1e-6)
    eta = bed_gap_indicator(disc, st, kin)
    assert eta.min() > -1e-3 * (up - st.factor) and 0.9 < eta.sum() / (up - st.factor) <= 1 + 1e-6


def _gaps(sizes):
    out = []
    for hs in sizes:
        disc = discretise(_bed_problem(CURVED, hs))
        up = solve_kinematic(OPERATORS["p1"](disc.mesh, disc.layer, disc.walls)).factor
        lo = _static(disc, 2, "pressure").factor
        assert lo <= up
        out.append((up - lo) / up)
    return np.array(out)


def test_the_bracket_closes_under_refinement_on_a_smooth_bed():
    """Each mesh's bracket of its own piecewise-flat bed: the gap shrinks at better than order 0.7 per
    halving of the mesh size (observed 8.8 % -> 3.1 %, order 1.5; 5.8 % -> 1.9 % -> 0.7 % from 1.2 m)."""
    g = _gaps((1.6, 0.8))
    assert g[0] < 0.12 and np.log2(g[0] / g[1]) > 0.7


@pytest.mark.slow
def test_the_bracket_closes_under_refinement_on_a_smooth_bed_three_levels():
    g = _gaps((1.2, 0.6, 0.3))
    rates = np.log2(g[:-1] / g[1:])
    assert np.all(rates > 0.7) and g[-1] < 0.02  # observed 5.8 %, 1.9 %, 0.7 %


def test_the_adaptive_bracket_on_a_bed_is_of_its_last_mesh():
    """With refinement every level interpolates the bed anew: the reported bounds are the last
    level's pair (not the best over levels of different beds), the details and warnings say so."""
    p = _bed_problem(CURVED, 1.6)
    res = safety_factor(p, "bracket", refine="adaptive", target_gap=0.04, max_cells=800)
    hist = res.details["history"]
    assert len(hist) >= 2
    last = hist[-1]
    assert res.upper == last["upper"] and res.lower == max(last["lower"], 0.0)
    assert res.lower <= res.upper and res.n_cells == last["n_cells"]
    assert "piecewise-flat bed" in res.details["bracket_of"]
    assert any("not combined" in w for w in res.warnings)
