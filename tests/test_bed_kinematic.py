"""The kinematic upper bounds on a bed: a plane given as a bed (tilted in any direction, on the
plane's mesh mapped to the horizontal) gives the plane model's factors; b = 0 is the plane path;
on a curved bed the bounds converge and stay above the better bound."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
import skfem
from conftest import make_problem, tilted_plane_as_bed

from onset import Slope, Thickness, Wall, safety_factor
from onset.bounds.kinematic import OPERATORS, bed_jump_weights, solve_kinematic
from onset.fem import discretise
from onset.fem.bed_operators import bed_continuous_blocks, local_block_map
from onset.mesh import structured_interval
from onset.model.bed import Bed

THETA, PHI = 25.0, 30.0  # the plane's angle, and its fall line's direction in the horizontal (deg)


DOME = Thickness("dome", center=(6.0, 4.0), radius=4.0, height=1.2)
WALL = (Wall((9.0, 1.5), (9.0, 6.5)),)


@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
@pytest.mark.parametrize("law,mu", [("bingham", 0.0), ("drucker-prager", 0.2)])
def test_a_tilted_plane_given_as_a_bed_gives_the_plane_factors(method, law, mu):
    p = make_problem(
        "rectangle", angle=THETA, basal=0.35, yield_stress=500.0, mu=mu, law=law, length=12.0, width=8.0,
        mesh_size=0.6, thickness=DOME, walls=WALL,
    )  # fmt: skip
    plane, bed = tilted_plane_as_bed(p, THETA, PHI)
    assert bed.layer.bed is not None and not np.all(bed.layer.bed.grad_b == 0)
    f0 = solve_kinematic(OPERATORS[method](plane.mesh, plane.layer, plane.walls)).factor
    f1 = solve_kinematic(OPERATORS[method](bed.mesh, bed.layer, bed.walls)).factor
    assert f1 == pytest.approx(f0, rel=1e-6)


@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
def test_a_tilted_line_given_as_a_bed_gives_the_plane_factor_in_1d(method):
    th = math.radians(20.0)
    p = make_problem(
        basal=0.3, yield_stress=500.0, mu=0.3, thickness=Thickness("dome", center=(5.0, 0.0), radius=5.0, height=1.0)
    )
    h = f"maximum(0, 1 - (x / {math.cos(th)!r} - 5)**2 / 25)"
    pb = dc.replace(
        p,
        slope=Slope(0.0, 9.81),
        bed=Bed(expression=f"{-math.tan(th)!r} * x"),
        thickness=Thickness("expression", expression=h),
    )
    mesh = structured_interval(10.0, 80)
    f0 = safety_factor(p, method, mesh=mesh).safety_factor
    f1 = safety_factor(pb, method, mesh=skfem.MeshLine(np.sort(mesh.p[0]) * math.cos(th))).safety_factor
    assert f1 == pytest.approx(f0, rel=1e-6)


@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
@pytest.mark.parametrize("shape", ["interval", "rectangle"])
def test_a_flat_bed_is_the_plane_path(method, shape):
    """b = 0 over [slope] angle theta: the facets are the plane's (J = 1, Q = I, no kink), the
    same cones as the plane's program; the factor to the round-off of the layer's integrals."""
    p = make_problem(
        shape,
        angle=20.0,
        basal=0.4,
        yield_stress=800.0,
        mu=0.2,
        mesh_size=0.8,
        thickness=DOME if shape == "rectangle" else None,
    )
    pb = dc.replace(p, bed=Bed(expression="0 * x"))
    plane, bed = discretise(p), discretise(pb)
    o0 = OPERATORS[method](plane.mesh, plane.layer, plane.walls)
    o1 = OPERATORS[method](bed.mesh, bed.layer, bed.walls)
    assert [M.shape for M in o1.friction + o1.jump] == [M.shape for M in o0.friction + o0.jump]
    assert solve_kinematic(o1).factor == pytest.approx(solve_kinematic(o0).factor, rel=1e-10)


T35, T15 = math.tan(math.radians(35.0)), math.tan(math.radians(15.0))
FLATTENING = f"{-T35!r} * x + {(T35 - T15) / 20!r} * x**2"  # 35 deg at x = 0 to 15 deg at x = 10 (1D)


def _flattening_1d(**kw):
    p = make_problem(**kw)
    return dc.replace(p, slope=Slope(0.0, 9.81), bed=Bed(expression=FLATTENING))


@pytest.mark.parametrize("method", ["p1", "p1-discontinuous"])
def test_a_dome_sliding_down_a_flattening_bed_has_the_exact_sliding_factor(method):
    """A rigid slide along the bed (|V| uniform, no strain: a field continuous along the bed) costs
    int mu_f rho g_n h J dx = mu_f rho g int h dx against int rho h g . tau J dx = rho g int h (-b') dx:
    for the dome h = 1 - (x - 5)^2 / 25 on b' = -t35 + (t35 - t15) x / 10, lambda = 2 mu_f / (t35 + t15).
    A continuous projected field would pay the kinks between facets (about 1.7 % more here)."""
    dome = Thickness("dome", center=(5.0, 0.0), radius=5.0, height=1.0)
    p = _flattening_1d(basal=0.45, yield_stress=500.0, mu=0.3, thickness=dome)
    exact = 2 * 0.45 / (T35 + T15)
    for n in (20, 80):
        f = safety_factor(p, method, mesh=structured_interval(10.0, n))
        assert f.safety_factor == pytest.approx(exact, rel=1e-7)
        assert np.allclose(f.mechanism.strain_rate, 0.0, atol=1e-6 * np.abs(f.mechanism.velocity).max())


def test_edge_collapse_on_a_flattening_bed_converges_at_first_order_to_the_last_facets_factor():
    """A uniform Bingham sheet too rough to slide collapses at its lower edge, where the bed is
    15 deg: lambda = 2 kbar / pbar with the normal gravity there, 4 kappa0 / (rho g cos 15 h). P1
    spreads the jump over one cell: first order; the Richardson extrapolation meets the formula."""
    p = _flattening_1d(basal=0.9, yield_stress=2000.0)
    exact = 4 * 2000.0 / (1000.0 * 9.81 * math.cos(math.radians(15.0)))
    f = [safety_factor(p, "p1", mesh=structured_interval(10.0, n)).safety_factor for n in (80, 160, 320)]
    assert all(a > exact for a in f)
    rates = np.log2(np.diff(f)[:-1] / np.diff(f)[1:])
    assert abs(rates[0] - 1.0) < 0.1, rates
    assert 2 * f[2] - f[1] == pytest.approx(exact, rel=1e-3)


CHANNEL = f"{-T35!r} * x + {(T35 - T15) / 24!r} * x**2 + 0.04 * (y - 4)**2"  # 35 to 15 deg, a channel


def _channel_dome():
    p = make_problem(
        "rectangle", angle=0.0, basal=0.6, yield_stress=1500.0, length=12.0, width=8.0,
        thickness=Thickness("dome", center=(6.0, 4.0), radius=4.0, height=1.2),
    )  # fmt: skip
    return dc.replace(p, bed=Bed(expression=CHANNEL))


def _refined(p, sizes, discontinuous=True):
    """(p1 factors, p1-discontinuous factors on the same meshes) for mesh sizes."""
    f, fd = [], []
    for h in sizes:
        sf = safety_factor(dc.replace(p, domain=dc.replace(p.domain, mesh_size=h)), "p1")
        f.append(sf.safety_factor)
        if discontinuous:
            disc = sf.discretisation
            fd.append(safety_factor(disc.problem, "p1-discontinuous", mesh=disc.mesh).safety_factor)
    return f, fd


def _jump_shares(p, h):
    """sum B_i / sum F_i: the jumps' bound against the friction, for P1 along the bed and for a
    continuous projected field (its kinks; the same bound with A = I)."""
    disc = discretise(dc.replace(p, domain=dc.replace(p.domain, mesh_size=h)))
    mesh, layer = disc.mesh, disc.layer
    F = layer.F.sum()
    along = local_block_map(mesh, bed_continuous_blocks(mesh, layer.bed))
    projected = local_block_map(mesh, np.broadcast_to(np.eye(2), (mesh.t.size, 2, 2)))
    return [bed_jump_weights(mesh, layer, C)[0].sum() / F for C in (along, projected)]


def test_p1_jumps_on_a_curved_bed_vanish_at_first_order():
    """A dome in a channel that flattens from 35 to 15 deg: P1 continuous along the bed pays jumps
    between facets of O(angle^2) per edge, so their bound's share halves with h, where the kinks of
    a continuous projected field keep theirs (O(angle) per edge, O(1) in total); p1-discontinuous
    is below P1 on each mesh."""
    p = _channel_dome()
    (a0, k0), (a1, k1), (a2, k2) = (_jump_shares(p, h) for h in (0.8, 0.4, 0.2))
    assert 0 < a2 < a1 < a0 < 2e-3
    assert math.log2(a0 / a1) == pytest.approx(1.0, abs=0.15) and math.log2(a1 / a2) == pytest.approx(1.0, abs=0.15)
    assert k2 == pytest.approx(k0, rel=0.05) and k2 > 10 * a0
    f, fd = _refined(p, (0.8,))
    assert fd[0] <= f[0] * (1 + 1e-7)


@pytest.mark.slow
def test_p1_on_a_curved_bed_converges_with_p1_discontinuous():
    """The same at h = 0.8, 0.4, 0.2: P1 converges at first order and its Richardson extrapolation
    agrees with p1-discontinuous's (0.8 < rate < 1.4; 1.1 observed)."""
    f, fd = _refined(_channel_dome(), (0.8, 0.4, 0.2))
    rate = math.log2((f[0] - f[1]) / (f[1] - f[2]))
    assert 0.8 < rate < 1.4, rate
    assert all(a <= b * (1 + 1e-7) for a, b in zip(fd, f))
    richardson, richardson_d = 2 * f[2] - f[1], 2 * fd[2] - fd[1]
    assert richardson == pytest.approx(richardson_d, rel=3e-4)
    assert f[2] - richardson > 5 * abs(richardson - richardson_d)  # the agreement is not the meshes'


def test_walls_standing_on_kinks_hold_p1_discontinuous_above_the_exact_factor():
    """1D, walls at both ends and on both kinks of a 15 / 40 / 10 deg bed (the exact factor: the
    steep facet's block between its walls, onset.bounds.sheet_bed): a wall's face bounds its own
    facet's stress, so its yield and pressure take that facet's g_n, not the edge's mean (with the
    mean, p1-discontinuous fell 0.18 % and 0.28 % below the exact factor on 160 and 320 cells)."""
    from test_bed_sheet import WEDGE, law, profile_text, slope_profile

    from onset.bounds.sheet_bed import bed_interval_factor

    prof, walls = slope_profile([15.0, 40.0, 10.0], [0, 4, 7, 10]), (0.0, 4.0, 7.0, 10.0)
    exact = bed_interval_factor(law(k0=100.0, mu=0.3, muf=0.5), WEDGE, prof, walls=walls).factor
    p = make_problem(
        yield_stress=100.0, mu=0.3, basal=0.5, angle=0.0, length=10.0, mesh_size=10.0 / 320,
        thickness=Thickness("expression", expression="0.6 + 0.05 * x"), walls=[Wall((w, 0.0), (w, 0.0)) for w in walls],
    )  # fmt: skip
    p = dc.replace(p, bed=Bed(expression=profile_text(prof)))
    assert exact <= safety_factor(p, "p1-discontinuous").upper <= exact * 1.005


def test_p1_along_the_bed_is_a_discontinuous_field_whose_jumps_it_overestimates():
    """P1's field C v is a p1-discontinuous field: the same load power, and p1's dissipation (the
    jumps bounded at the nodes) at least the discontinuous one's (the jumps counted exactly) but
    not more than their bound: j_d <= j <= j_d + sum_i B_i |V_i|, on a bowl with two walls."""
    from onset.bounds.kinematic import dissipation_parts, p1_discontinuous_operators, p1_operators
    from onset.fem.bed_operators import node_gradients

    p = make_problem(
        "polygon", angle=10.0, basal=0.4, yield_stress=700.0, mu=0.25, mesh_size=0.7,
        vertices=[[0, 0], [14, 0], [16, 6], [9, 11], [1, 9]],
        thickness=Thickness("dome", center=(7.0, 5.0), radius=4.5, height=1.3),
        walls=(Wall((11, 2), (12, 6)), Wall((4, 7), (7, 9))),
    )  # fmt: skip
    disc = discretise(dc.replace(p, bed=Bed(expression="0.02 * ((x - 8)**2 + (y - 5)**2)")))
    mesh, layer = disc.mesh, disc.layer
    ops = p1_operators(mesh, layer, disc.walls)
    dops = p1_discontinuous_operators(mesh, layer, disc.walls)
    x = ops.expand.T @ solve_kinematic(ops).mechanism.velocity.T.ravel()
    C = local_block_map(mesh, bed_continuous_blocks(mesh, layer.bed))
    xd = C @ (ops.expand @ x)
    assert dops.load @ xd == pytest.approx(ops.load @ x, rel=1e-12)
    B, _ = bed_jump_weights(mesh, layer, C)
    v = (ops.expand @ x).reshape(2, -1)
    c = node_gradients(mesh, layer.bed).T
    speed = np.sqrt(np.sum(v * v, axis=0) + np.sum(c * v, axis=0) ** 2)  # |V_i| = |(v_i, c_i . v_i)|
    j, jd = dissipation_parts(ops, x)[0], dissipation_parts(dops, xd)[0]
    assert 0 < j - jd <= float(np.sum(B * speed)) * (1 + 1e-9)
