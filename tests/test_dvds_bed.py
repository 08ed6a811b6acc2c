"""DVDS on a bed (dvds.bed_quadrature): a plane given as a bed gives the plane's factor of the same
split; a split along mesh edges is a p1-discontinuous field, and its terms are that field's; the 1D
block along a bed of piecewise-constant slope is the exact factor; on a curved bed the bound lies
above the certified lower bound and near p1 / p1-discontinuous of the same mesh."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
import shapely
import shapely.affinity
from conftest import affine, make_problem, tilted_plane_as_bed
from test_bed_sheet import CASES, bed_case_problem

from dvds.evaluator import SplitEvaluator
from dvds.geometry import PlanDomain, parse_family
from dvds.rigid import dissipation
from onset import Thickness, Wall, safety_factor
from onset.bounds.kinematic import dissipation_parts, p1_discontinuous_operators
from onset.bounds.sheet_bed import bed_interval_factor
from onset.fem import discretise
from onset.fem.bed_operators import facet_jumps
from onset.mesh.walls import wall_facets
from onset.model.bed import Bed

T35, T15 = math.tan(math.radians(35.0)), math.tan(math.radians(15.0))
CHANNEL = f"{-T35!r} * x + {(T35 - T15) / 24!r} * x**2 + 0.04 * (y - 4)**2"  # 35 to 15 deg, a channel
LINEAR = Thickness("expression", expression="0.8 + 0.04 * x + 0.02 * y")  # the quadratures are exact for it


def _mapped(geom, A):
    return shapely.affinity.affine_transform(geom, [A[0, 0], A[0, 1], A[1, 0], A[1, 1], 0.0, 0.0])


@pytest.mark.parametrize(
    "family,params",
    [
        ("line", [0.3, 0.55]),
        ("voronoi-3", [0.2, 0.3, 0.7, 0.4, 0.5, 0.8]),
        ("star-2", [0.5, 0.5, 0.6, 0.1, 0.2, 0.3, 0.4]),
    ],
)
def test_a_tilted_plane_given_as_a_bed_gives_the_planes_factor_of_each_split(family, params):
    """A 25-degree plane with its fall line at 30 degrees to the mesh, given as a bed over the
    horizontal (the plane's mesh, thickness and wall mapped there), split by the mapped pieces: each
    piece's motion in space reduces to the plane's rigid motions, every facet term to the plane's,
    so lambda(split) is the plane's to the solvers' tolerance (observed 2e-11 .. 2e-7)."""
    p = make_problem(
        "rectangle", angle=25.0, basal=0.35, yield_stress=500.0, mu=0.2, law="drucker-prager", length=12.0,
        width=8.0, mesh_size=0.8, thickness=LINEAR, walls=(Wall((9.0, 1.5), (9.0, 6.5)),),
    )  # fmt: skip
    plane, bed = tilted_plane_as_bed(p, 25.0, 30.0)
    A = affine(25.0, 30.0)
    fam = parse_family(family)
    e0 = SplitEvaluator(plane, fam, friction_cells=None)
    e1 = SplitEvaluator(bed, fam)
    e1.quad.domain = PlanDomain.from_polygon(_mapped(e0.domain.polygon, A))
    pieces = e0.pieces(np.array(params))
    f0 = e0.evaluate(np.array(params)).factor
    system, _ = e1.quad.system([_mapped(q, A) for q in pieces])
    res = e1.solver.solve(system)
    assert res.status.converged and system.dofs == 6
    assert res.factor == pytest.approx(f0, rel=1e-6)
    assert np.all(np.abs(system.motion_basis[:, :, 3:]) == 0)  # the plane keeps three motions per piece


def _channel(mesh_size, thickness=LINEAR, walls=(), **kw):
    p = make_problem(
        "rectangle", angle=0.0, basal=0.6, yield_stress=1500.0, length=12.0, width=8.0, mesh_size=mesh_size,
        thickness=thickness, walls=walls, **kw,
    )  # fmt: skip
    return dc.replace(p, bed=Bed(expression=CHANNEL))


def _local_field(quad, system, z, owner):
    """The DVDS field as p1-discontinuous local dofs (component-major, T * nv + i)."""
    mesh = quad.mesh
    nv, m = mesh.t.shape
    v = np.einsum("kna z,z->kna".replace(" ", ""), system.node_maps, z)  # (K, n, 2)
    vl = np.einsum("rab,rb->ra", quad.A, v[np.repeat(owner, nv), mesh.t.T.ravel()])
    return np.concatenate([vl[:, 0], vl[:, 1]])


def test_a_split_along_mesh_edges_is_a_p1_discontinuous_field_counted_term_by_term():
    """Two pieces meeting along the mesh line x = 6 of a channel bed, a wall inside one: the DVDS
    field is then a p1-discontinuous field, and p1-discontinuous's operators (a separate code path:
    facet jumps in the unfolded frame on every edge) give the same load power, strain and friction
    dissipation, the jumps inside the pieces below their bound, and the cuts' vertex rule at least
    the exact integral of the jump dissipation along the cut (fine Gauss) and within 1 % of it."""
    disc = discretise(_channel(1.0, walls=(Wall((9.0, 2.0), (9.0, 6.0)),), mu=0.2))
    mesh, layer = disc.mesh, disc.layer
    cen = mesh.p[:, mesh.t].mean(axis=1)
    owner = (cen[0] > 6.0).astype(int)
    cells = shapely.polygons(np.moveaxis(mesh.p[:, mesh.t], 0, -1).transpose(1, 0, 2))
    pieces = [shapely.union_all(cells[owner == k]) for k in (0, 1)]
    ev = SplitEvaluator(disc, parse_family("line"))
    quad = ev.quad
    system, _ = quad.system(pieces)
    res = ev.solver.solve(system)
    z = res.z
    x = _local_field(quad, system, z, owner)
    ops = p1_discontinuous_operators(mesh, layer, disc.walls)
    jd, parts = dissipation_parts(ops, x)
    # (a wall's faces press with their own facet's g_n in both)
    assert float(system.load @ z) == pytest.approx(1.0, rel=1e-12)
    assert float(ops.load @ x) == pytest.approx(1.0, rel=1e-10)
    n_cut = system.jump.shape[1] - int(np.count_nonzero(np.abs(system.jump[2]).max(axis=1) > 0))
    strain = np.linalg.norm(np.einsum("crz,z->cr", system.jump[:, n_cut:], z), axis=0).sum()
    assert strain == pytest.approx(parts["cell"].sum(), rel=1e-10) and strain > 0  # the bed strains the pieces
    weight = quad.jump_weight.copy()
    quad.jump_weight[:] = 0.0
    bare, _ = quad.system(pieces)
    quad.jump_weight[:] = weight
    assert dissipation(dc.replace(bare, jump=bare.jump[:, :0]), z)[0] == pytest.approx(
        parts["friction"].sum(), rel=1e-10
    )
    # the jumps inside the pieces: p1-discontinuous's vertex rule below their bound in DVDS
    fac = layer.facets
    on_wall = wall_facets(mesh, disc.walls)
    inner = np.flatnonzero(fac.interior & ~on_wall)
    c0, c1 = fac.cells[inner, 0], fac.cells[inner, 1]
    same = owner[c0] == owner[c1]
    wn, wt = (M @ x for M in facet_jumps(mesh, layer.bed, fac, inner[same], c0[same], c1[same]))
    intra = np.sum(layer.Ke[inner[same]] * np.hypot(2 * wn, wt).reshape(-1, 2))
    V = np.linalg.norm(np.einsum("nab,knbz,z->kna", quad.speed, system.node_maps, z), axis=2)
    bound = np.sum(quad.jump_weight * V[owner[fac.cells[quad.jump_edge, 0]], quad.jump_node])
    assert 0 < intra <= bound * (1 + 1e-12)
    # the cut and the wall's two faces: the exact integral of kbar |(2 w_n, w_t)| (w affine on each edge)
    wall = np.flatnonzero(on_wall)
    edges = np.concatenate([inner[~same], wall, wall])
    minus = np.concatenate([c0[~same], fac.cells[wall, 0], -np.ones(len(wall), dtype=int)])
    plus = np.concatenate([c1[~same], -np.ones(len(wall), dtype=int), fac.cells[wall, 1]])
    exact = _exact_jump_dissipation(disc, quad, x, edges, minus, plus)
    cut_rows = np.linalg.norm(np.einsum("crz,z->cr", system.jump[:, :n_cut], z), axis=0).sum()
    assert exact * (1 - 1e-12) <= cut_rows <= 1.01 * exact


def _exact_jump_dissipation(disc, quad, x, edges, minus, plus, points=40):
    """sum over edges of int kbar(h; g_n) |(2 w_n, w_t)| ds on the bed, w affine along the edge
    (``facet_jumps`` at its ends), by Gauss with ``points`` points."""
    mesh, layer = disc.mesh, disc.layer
    fac = layer.facets
    wn, wt = (M @ x for M in facet_jumps(mesh, layer.bed, fac, edges, minus, plus))
    W = np.stack([wn, wt], axis=-1).reshape(-1, 2, 2)  # (edge, end, component)
    tq, wq = np.polynomial.legendre.leggauss(points)
    tq, wq = 0.5 * (tq + 1), 0.5 * wq
    w = W[:, None, 0] * (1 - tq)[None, :, None] + W[:, None, 1] * tq[None, :, None]
    P0, P1 = mesh.p[:, fac.nodes[edges, 0]].T, mesh.p[:, fac.nodes[edges, 1]].T
    q = P0[:, None] + tq[None, :, None] * (P1 - P0)[:, None]
    h = disc.thickness(q.reshape(-1, 2)).reshape(q.shape[:2])
    gn = quad.edge_gn[edges][:, None]
    length = (np.linalg.norm(P1 - P0, axis=1) * quad.edge_stretch[edges])[:, None]
    return float(np.sum(length * wq * disc.law.shallow_yield_limit(h, gn) * np.hypot(2 * w[..., 0], w[..., 1])))


def test_the_block_between_walls_on_the_kinks_of_a_1d_bed_is_the_exact_factor():
    """A Drucker-Prager layer on a 15 / 40 / 10 deg bed with walls at both ends and on both kinks:
    the critical block is the steep facet's, between two walls, and a piece of DVDS on a bed slides
    along the bed at one speed, so two cuts give the exact factor of ``onset.bounds.sheet_bed``
    (observed 1.5e-10). Each wall face takes its own facet's g_n: with the kink's mean the bound fell
    0.39 % below the exact factor."""
    from test_bed_sheet import WEDGE, law, profile_text, slope_profile

    prof, walls = slope_profile([15.0, 40.0, 10.0], [0, 4, 7, 10]), (0.0, 4.0, 7.0, 10.0)
    exact = bed_interval_factor(law(k0=100.0, mu=0.3, muf=0.5), WEDGE, prof, walls=walls).factor
    p = make_problem(
        yield_stress=100.0, mu=0.3, basal=0.5, angle=0.0, length=10.0, mesh_size=0.25,
        thickness=Thickness("expression", expression="0.6 + 0.05 * x"), walls=[Wall((w, 0.0), (w, 0.0)) for w in walls],
    )  # fmt: skip
    p = dc.replace(p, bed=Bed(expression=profile_text(prof)))
    res = safety_factor(p, "dvds", progress=False, workers=1, n_starts=8)
    assert res.upper == pytest.approx(exact, rel=1e-7)
    assert res.details["p1_factor"] >= res.upper * (1 - 1e-9)


@pytest.mark.slow
@pytest.mark.parametrize(
    "name", ["dp-flattening", "bingham-steepening", "bingham-flattening-wall", "dp-steepening-wall"]
)
def test_the_blocks_of_other_1d_beds_are_the_exact_factors(name):
    """The same for a block ending at a kink (a free end downslope), inside a facet, against a wall
    at the toe, below a wall upslope (observed 1.2e-9, 7e-11, 7e-9, 5e-10)."""
    lw, prof, h, walls = CASES[name]
    exact = bed_interval_factor(lw, h, prof, walls=walls).factor
    res = safety_factor(bed_case_problem(name, 40), "dvds", progress=False, workers=1, compare_p1=False)
    assert res.upper == pytest.approx(exact, rel=1e-7)


@pytest.mark.parametrize(
    "family,params", [("star-2", [0.45, 0.5, 0.55, 0.1, 0.2, 0.3, 0.1]), ("voronoi-3", [0.2, 0.3, 0.7, 0.4, 0.5, 0.8])]
)
def test_pieces_moving_alike_have_the_whole_layers_load_and_strain(family, params):
    """Cuts crossing cells of a curved bed (a channel that flattens, a wall): when every piece moves
    with the same motion in space the field is the whole layer's, so the load power (weight along
    the facets, pressure on the facets, on the parts of the edges inside each piece and on the cuts,
    where the jump is zero) and the strain dissipation (the parts of the cells) are the unsplit
    layer's to round-off, and the friction's vertex rule is at least the unsplit one's."""
    disc = discretise(_channel(0.8, thickness=LINEAR, walls=(Wall((8.0, 2.0), (8.0, 6.0)),)))
    ev = SplitEvaluator(disc, parse_family(family))
    pieces = ev.pieces(np.array(params))
    assert len(pieces) >= 2
    split, cs = ev.quad.system(pieces)
    whole, c1 = ev.quad.system([ev.domain.polygon])
    A, W = np.array([0.6, -0.2, 0.1]), np.array([0.05, -0.3, 0.4])  # about the whole layer's centroid
    X0, Xs = ev.quad.reference_points(c1)[0], ev.quad.reference_points(cs)
    about = [np.r_[A + np.cross(W, X - X0) / ev.quad.ell, W] for X in Xs]  # the same motion about X_k
    assert np.linalg.matrix_rank(whole.motion_basis[0]) == 6
    z1 = whole.motion_basis[0].T @ np.r_[A, W]
    zs = np.concatenate([B.T @ m for B, m in zip(split.motion_basis, about)])
    assert np.allclose(np.einsum("kab,kb->ka", split.motion_basis, zs.reshape(len(pieces), 6)), about)
    assert float(split.load @ zs) == pytest.approx(float(whole.load @ z1), rel=1e-9)
    cut_split = np.linalg.norm(np.einsum("crz,z->cr", split.jump, zs), axis=0)
    cut_whole = np.linalg.norm(np.einsum("crz,z->cr", whole.jump, z1), axis=0)
    strain = [np.sum(c[np.abs(S[2]).max(axis=1) > 0]) for c, S in ((cut_split, split.jump), (cut_whole, whole.jump))]
    assert strain[0] == pytest.approx(strain[1], rel=1e-9) and strain[1] > 0
    fr = [dissipation(dc.replace(S, jump=S.jump[:, :0]), z)[0] for S, z in ((split, zs), (whole, z1))]
    assert fr[0] >= fr[1] * (1 - 1e-12)


def _dome_channel(mesh_size):
    return _channel(mesh_size, thickness=Thickness("dome", center=(6.0, 4.0), radius=4.0, height=1.2))


def test_on_a_curved_bed_dvds_is_above_the_certified_lower_bound_and_near_p1():
    """A dome in a channel that flattens from 35 to 15 degrees (h = 0.8 m): a short search of one
    straight cut gives an upper bound above the certified lower bound of the same mesh and within
    0.5 % of p1 and p1-discontinuous there (observed 1.1665 against 1.1667 and 1.1659), with
    every piece moving in space (six motions each)."""
    p = _dome_channel(0.8)
    res = safety_factor(
        p, "dvds", progress=False, workers=1, families=["line"], n_starts=2, n_polish=1, polish_iterations=12
    )
    disc = res.discretisation
    low = safety_factor(disc.problem, "static", mesh=disc.mesh)
    pd = safety_factor(disc.problem, "p1-discontinuous", mesh=disc.mesh).safety_factor
    assert low.status.certified and low.lower <= res.upper
    assert res.upper == pytest.approx(res.details["p1_factor"], rel=5e-3) and res.upper == pytest.approx(pd, rel=5e-3)
    assert res.status.converged and all(len(pc["motion_in_space"]) == 6 for pc in res.details["pieces"])


@pytest.mark.slow
def test_on_a_rough_bed_with_a_wall_dvds_is_above_the_certified_lower_bound():
    """A Drucker-Prager dome on a rough bed (sinusoids on 30 degrees) held by a wall, h = 1.2 m:
    Voronoi pieces give an upper bound above the certified lower bound of the same mesh, within
    2 % of p1-discontinuous (observed 0.8543 against p1-discontinuous 0.8425, p1 0.9027, static
    0.5859)."""
    t30 = math.tan(math.radians(30.0))
    rough = f"-{t30!r} * x + 0.12 * sin(2.3 * x + 0.4) * cos(1.7 * y) + 0.05 * sin(5.1 * y)"
    p = make_problem(
        "rectangle", angle=0.0, basal=0.45, yield_stress=1000.0, mu=0.2, length=12.0, width=8.0, mesh_size=1.2,
        thickness=Thickness("dome", center=(5.0, 4.0), radius=3.5, height=1.0), walls=(Wall((7.5, 2.0), (7.5, 6.0)),),
    )  # fmt: skip
    p = dc.replace(p, bed=Bed(expression=rough))
    res = safety_factor(p, "dvds", progress=False, workers=1, families=["line", "voronoi-3"], n_starts=16)
    disc = res.discretisation
    low = safety_factor(disc.problem, "static", mesh=disc.mesh)
    pd = safety_factor(disc.problem, "p1-discontinuous", mesh=disc.mesh).safety_factor
    assert low.status.certified and low.lower <= res.upper
    assert res.upper == pytest.approx(pd, rel=2e-2)


@pytest.mark.slow
def test_random_splits_of_an_odd_domain_on_a_bumpy_bed_are_bounds():
    """A pentagon with two oblique walls on a bumpy bowl-like bed (874 cells), Drucker-Prager: random
    splits of five families all evaluate (no lost cut), converge, and lie above the certified lower
    bound of the mesh; the best is within 1 % of p1-discontinuous (observed 0.62546, p1-disc
    0.62315, p1 0.62807, static 0.48099)."""
    from onset import Base, Domain, Material, Problem, Slope

    p = Problem(
        slope=Slope(0.0, 9.81),
        material=Material("drucker-prager", 1800.0, 400.0, 0.25, 10.0),
        base=Base(0.4),
        domain=Domain("polygon", 0.7, vertices=[[0, 0], [14, 1], [13, 9], [6, 10], [-1, 6]]),
        thickness=Thickness("dome", center=(6.0, 5.0), radius=4.5, height=1.3),
        walls=(Wall((10.0, 2.5), (10.5, 7.0)), Wall((3.0, 8.0), (5.0, 9.0))),
        bed=Bed(expression="-0.6 * x + 0.02 * (x - 7)**2 + 0.03 * (y - 5)**2 + 0.05 * sin(0.9 * x) * cos(1.1 * y)"),
    )
    disc = discretise(p)
    low = safety_factor(p, "static", mesh=disc.mesh).lower
    pd = safety_factor(p, "p1-discontinuous", mesh=disc.mesh).safety_factor
    rng = np.random.default_rng(1)
    best = math.inf
    for family in ("line", "lines-2", "star-2", "voronoi-3", "spline-3"):
        ev = SplitEvaluator(disc, parse_family(family))
        for _ in range(6):
            e = ev.evaluate(rng.random(ev.family.n_params))
            assert e.result.status.converged and low <= e.factor
            best = min(best, e.factor)
        assert ev.failures == 0
    assert best == pytest.approx(pd, rel=1e-2)
