"""The report's closed-form limits on a bed (onset.reports.limits), each against an independent
computation: hand formulas with the facets' own angles, adaptive quadrature, the exact sheet factor
they must bracket, and the plane model for a plane given as a bed."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import make_problem
from scipy.integrate import quad

from onset import ShallowLaw, Thickness
from onset.bounds.sheet_bed import bed_interval_factor, problem_bed_profile
from onset.fem import discretise
from onset.model.bed import Bed
from onset.reports.limits import closed_form_limits, limit_lines

RHO, G = 1000.0, 9.81
ANGLES = (30.0, 38.0, 12.0)  # deg: a slope that steepens, then flattens into a run-out
BREAKS = (0.0, 4.0, 7.0, 10.0)


def profile_expression(angles=ANGLES, breaks=BREAKS):
    """b(x) descending along x at these angles between the breaks (reference plane horizontal)."""
    terms = [f"-tan({angles[0]} * pi / 180) * x"]
    for k in range(1, len(angles)):
        d = f"(tan({angles[k]} * pi / 180) - tan({angles[k - 1]} * pi / 180))"
        terms.append(f"- {d} * maximum(x - {breaks[k]}, 0)")
    return " ".join(terms)


def bed_problem(shape="interval", k0=200.0, mu=0.3, muf=0.45, thickness=None, **kw):
    p = make_problem(shape=shape, angle=0.0, yield_stress=k0, mu=mu, basal=muf, length=10.0, mesh_size=0.25, **kw)
    p = dataclasses.replace(p, bed=Bed(expression=profile_expression()))
    return dataclasses.replace(p, thickness=thickness) if thickness is not None else p


def uniform(h):
    return Thickness("uniform", value=h)


def hand_limits(k0, mu, muf, h, angles=ANGLES, breaks=BREAKS):
    """Uniform thickness h on the facets: sliding, edge collapse at both ends, stress-free bound."""
    th = np.radians(angles)
    ds = np.diff(breaks) / np.cos(th)
    sliding = muf * np.sum(np.cos(th) * ds) / np.sum(np.sin(th) * ds)
    edge = [
        4 * (k0 * h + mu * RHO * G * math.cos(t) * h * h / 2) / (RHO * G * math.cos(t) * h * h) for t in th[[0, -1]]
    ]
    stress_free = min(min(muf / math.tan(t), math.sqrt(3) * (2 * k0 / (RHO * G * math.cos(t) * h) + mu)) for t in th)
    return sliding, min(edge), stress_free


@pytest.mark.parametrize("k0, mu, muf, h", [(200.0, 0.3, 0.45, 0.8), (0.0, 0.5, 0.35, 0.5)])
def test_1d_limits_on_a_bed_are_the_facets_closed_forms(k0, mu, muf, h):
    p = bed_problem(k0=k0, mu=mu, muf=muf, thickness=uniform(h))
    L = closed_form_limits(p)
    sliding, edge, stress_free = hand_limits(k0, mu, muf, h)
    assert L.bed and L.sliding_kind == "along-bed" and L.sliding_is_upper
    assert L.sliding == pytest.approx(sliding, rel=1e-10)
    assert L.edge_collapse == pytest.approx(edge, rel=1e-12)
    assert L.stress_free_lower == pytest.approx(stress_free, rel=1e-12)
    assert L.steepest_angle == pytest.approx(38.0, abs=1e-9)
    assert L.steepest_factor == pytest.approx(muf / math.tan(math.radians(38.0)), rel=1e-10)
    # they bracket the exact factor on this bed
    law = ShallowLaw.from_problem(p)
    exact = bed_interval_factor(law, lambda x: np.full_like(x, h), problem_bed_profile(p)).factor
    assert L.stress_free_lower <= exact * (1 + 1e-12) and exact <= min(L.sliding, L.edge_collapse) * (1 + 1e-12)


def test_1d_limits_on_a_mesh_equal_those_of_the_profile():
    """The same limits from the P1 layer integrals on a mesh whose nodes hold the kinks (a
    different path: FacetGeometry, layer.F, layer.Ke) and from the sampled profile."""
    th = Thickness("expression", expression="0.3 + 0.06 * x")
    p = bed_problem(thickness=th)
    a, b = closed_form_limits(p), closed_form_limits(p, discretise(p))
    for key in ("sliding", "edge_collapse", "stress_free_lower", "yield_lower", "basal_lower", "steepest_factor"):
        assert getattr(b, key) == pytest.approx(getattr(a, key), rel=1e-9), key
    # sliding by quadrature, facet by facet (h linear: J int tf = mu_f rho g cos(theta) int h ds)
    num = den = 0.0
    for t, x0, x1 in zip(np.radians(ANGLES), BREAKS[:-1], BREAKS[1:]):
        H = quad(lambda x: 0.3 + 0.06 * x, x0, x1)[0] / math.cos(t)
        num += 0.45 * RHO * G * math.cos(t) * H
        den += RHO * G * math.sin(t) * H
    assert a.sliding == pytest.approx(num / den, rel=1e-12)


def test_2d_bed_along_the_fall_line_slides_like_its_profile():
    p2 = bed_problem(shape="rectangle", width=4.0, thickness=uniform(0.8))
    L2 = closed_form_limits(p2, discretise(p2))
    L1 = closed_form_limits(bed_problem(thickness=uniform(0.8)))
    assert L2.sliding_kind == "along-bed" and L2.sliding_is_upper
    assert L2.sliding == pytest.approx(L1.sliding, rel=1e-10)
    assert L2.stress_free_lower == pytest.approx(L1.stress_free_lower, rel=1e-10)
    assert L2.edge_collapse == pytest.approx(L1.edge_collapse, rel=1e-10)  # the free ends; the sides are alike


def test_a_tilted_plane_given_as_a_bed_gives_the_plane_limits():
    """Reference plane horizontal, the bed a plane of 25 deg whose fall line is 30 deg off x1."""
    theta, phi = math.radians(25.0), math.radians(30.0)
    expr = f"-tan({theta}) * (x * cos({phi}) + y * sin({phi}))"
    p = make_problem(shape="rectangle", angle=0.0, yield_stress=200.0, mu=0.3, basal=0.45, length=10.0, width=6.0)
    p = dataclasses.replace(p, bed=Bed(expression=expr), thickness=uniform(0.8))
    L = closed_form_limits(p, discretise(p))
    plane = closed_form_limits(make_problem(angle=25.0, yield_stress=200.0, mu=0.3, basal=0.45, thickness=uniform(0.8)))
    assert L.sliding_kind == "along-bed"
    assert L.sliding == pytest.approx(0.45 / math.tan(theta), rel=1e-10) and plane.sliding == pytest.approx(L.sliding)
    assert L.stress_free_lower == pytest.approx(plane.stress_free_lower, rel=1e-10)
    assert L.steepest_angle == pytest.approx(25.0, abs=1e-8)


def test_a_curved_bed_gives_an_indicator_not_a_bound():
    """A bed curved across the fall line: no rigid motion along it, the sliding ratio is labelled an
    indicator; it, the stress-free bound and the steepest facet equal a computation from the
    triangles lifted to 3D (normals and areas by cross products)."""
    k0, mu, muf, h = 200.0, 0.3, 0.45, 0.8
    p = make_problem(shape="rectangle", angle=0.0, yield_stress=k0, mu=mu, basal=muf, length=10.0, width=6.0)
    p = dataclasses.replace(p, bed=Bed(expression="-0.5 * x + 0.02 * (y - 3)**2"), thickness=uniform(h))
    disc = discretise(p)
    L = closed_form_limits(p, disc)
    assert L.sliding_kind == "indicator" and not L.sliding_is_upper
    assert L.upper == L.edge_collapse
    lines = limit_lines(L, _Result())
    assert "an indicator" in lines[0] and "not a bound" in lines[0]
    assert any(line.startswith("steepest wet facet") for line in lines)
    x, y = disc.mesh.p
    X = np.stack([x, y, -0.5 * x + 0.02 * (y - 3) ** 2])[:, disc.mesh.t]  # (3, 3 vertices, cells)
    n = np.cross((X[:, 1] - X[:, 0]).T, (X[:, 2] - X[:, 0]).T)
    area = 0.5 * np.linalg.norm(n, axis=1)
    cos = np.abs(n[:, 2]) / (2 * area)  # the facet's inclination to the horizontal
    sin = np.sqrt(1 - cos**2)
    assert L.sliding == pytest.approx(muf * np.sum(cos * area) / np.sum(sin * area), rel=1e-10)
    sf = np.minimum(muf * cos / sin, math.sqrt(3) * (2 * k0 / (RHO * G * cos * h) + mu))
    assert L.stress_free_lower == pytest.approx(sf.min(), rel=1e-10)
    assert L.steepest_angle == pytest.approx(np.degrees(np.arccos(cos.min())), rel=1e-10)


@dataclasses.dataclass
class _Result:
    method: str = "p1"
    upper: float | None = None
    flows: bool = False
    at_rest: bool = False


def test_the_basal_cap_warning_reads_each_facets_normal_gravity():
    """Reference plane at 30 deg, the bed turning part of the layer onto a 10 deg facet: there g_n
    = g cos(10 deg) and h* = kappa0 / ((mu_f - mu) rho g_n) = 0.1035 m < h = 0.11 m < the plane's
    0.1177 m: the warning is given (the plane's h* would miss it) and names the facet's h*; the sheet
    factors beside it are the bed's."""
    from onset import safety_factor

    k0, mu, muf = 500.0, 0.2, 0.7
    p = make_problem(angle=30.0, yield_stress=k0, mu=mu, basal=muf, length=10.0, thickness=uniform(0.11))
    p = dataclasses.replace(p, bed=Bed(expression="tan(20 * pi / 180) * maximum(x - 6, 0)"))
    hstar = [k0 / ((muf - mu) * RHO * G * math.cos(math.radians(a))) for a in (30.0, 10.0)]
    assert hstar[1] < 0.11 < hstar[0]
    res = safety_factor(p, method="sheet")
    info = res.details["basal_cap"]
    assert info["cap_thickness_m"] == pytest.approx(hstar[1], rel=1e-9)
    assert "each facet's normal gravity" in res.warnings[-1]
    law = ShallowLaw.from_problem(p)
    prof = problem_bed_profile(p)
    h = lambda x: np.full_like(x, 0.11)  # noqa: E731
    capped = bed_interval_factor(law.with_strength_cap(True), h, prof).factor
    assert info["capped_sheet_factor"] == pytest.approx(capped, rel=1e-12)
    assert info["paper_sheet_factor"] == pytest.approx(res.safety_factor, rel=1e-12)


def test_a_curved_1d_bed_is_read_on_its_mesh():
    """No profile for a curved bed: the limits come from the problem's mesh (its facets), and the
    sliding along the bed still has its closed form: for a uniform cohesionless layer
    mu_f (x1 - x0) / (b(x0) - b(x1)) over the interpolated bed (sum cos ds, sum sin ds)."""
    p = make_problem(angle=0.0, yield_stress=0.0, mu=0.5, basal=0.4, length=10.0, thickness=uniform(0.5))
    p = dataclasses.replace(p, bed=Bed(expression="-0.7 * x + 0.03 * x**2"))
    L = closed_form_limits(p)
    assert L.sliding_kind == "along-bed"
    assert L.sliding == pytest.approx(0.4 * 10.0 / (0.7 * 10.0 - 0.03 * 100.0), rel=1e-10)
