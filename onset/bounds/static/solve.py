"""``solve_static``: the certified static lower bound on one mesh (docs/static_bound.md).

thickness enclosure -> cone points -> yield, friction and traction rows -> elimination of the
pinned values -> the SOCP (onset.conic.solve_conic, with retries) -> certification in double
precision -> the returned field
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from onset.conic import SolverError
from onset.fem.bed import FacetGeometry
from onset.fem.p1 import barycentric_gradients
from onset.fem.thickness import cell_thickness_range, local_vertex_thickness
from onset.mesh import Mesh
from onset.model import MeshThickness, ShallowLaw, Wall

from .facets import FacetLoads
from .field import StaticResult
from .polynomial import polynomial_field, polynomial_system
from .program import BED_RETRY_SETTINGS, BED_SETTINGS, reduce, solve_program
from .verify import lattice_violation
from .weighted import weighted_field, weighted_system

WEIGHTS = ("none", "pressure", "auto")


def default_weight(law: ShallowLaw) -> str:
    """The stress field that suits the law: S = pbar(h) Q for a cohesionless layer (kappa0 = 0: its
    admissible stress vanishes like h^2 at a dry rim, which no polynomial S can follow), a
    polynomial S otherwise (kbar / pbar -> infinity at a rim: a polynomial field need not vanish)."""
    return "pressure" if law.yield_stress == 0.0 else "none"


def _checked_on_lattice(mesh, thickness, law, grads, coef, degree, weight, cert, status, loads=None):
    """The certificate, scaled down further if the a-posteriori check at the true thickness
    (``verify``; thickness functions only: mesh values are enclosed exactly) finds a violation."""
    if isinstance(thickness, MeshThickness):
        return cert, status
    t = lattice_violation(mesh, thickness, law, grads, coef, degree, weight, cert.factor, loads)
    if t <= 1.0 + 1e-12:
        return cert, status
    util = {k: u / t for k, u in cert.utilisation.items()}
    cert = dataclasses.replace(cert, factor=cert.factor / t, z=cert.z / t, shrink=cert.shrink / t, utilisation=util)
    note = f"{status.note}; a check at the true thickness on a finer lattice scaled the field by 1 / {t:.9f}"
    return cert, dataclasses.replace(status, note=note)


def _check(degree: int, weight: str) -> None:
    if degree not in (1, 2):
        raise ValueError(f"degree must be 1 or 2, got {degree}")
    if weight not in WEIGHTS:
        raise ValueError(f"weight must be one of {WEIGHTS}, got {weight!r}")


def solve_static(
    mesh: Mesh,
    thickness,
    law: ShallowLaw,
    walls: tuple[Wall, ...] = (),
    solver_options: dict | None = None,
    h_range=None,
    row_floor: float = 1.0,
    degree: int = 1,
    weight: str = "none",
    bed: FacetGeometry | None = None,
) -> StaticResult:
    """Largest lambda with a statically admissible field, certified (docs/static_bound.md):

        lambda_c >= sup { lambda : div S + tau_b + lambda f = 0, S n = 0 on free edges,
                          |M (S + lambda pbar I)| <= kbar(h), |tau_b| <= tf(h) }

    weight "none": S a polynomial of ``degree`` (1 linear, 2 quadratic) per cell, the thickness
    enclosed per cell by ``h_range`` (default: sampled, ``cell_thickness_range``) or correlated
    with position (degree 2); weight "pressure": S = pbar(h) Q with Q a polynomial of ``degree``
    (the field of a cohesionless layer with a dry rim); "auto": ``default_weight(law)``.
    ``solver_options``: conic solver settings (``onset.conic``), tried first, then with the
    retries of ``program.RETRY_SETTINGS``. ``bed``: the facets of a bed (``onset.fem.bed``; None:
    the plane of the law): every cell's stress in its facet's frame with the facet's loads, the
    traction matched in the unfolded edge frames (``facets``, ``traction``; docs/bed.md)."""
    _check(degree, weight)
    weight = default_weight(law) if weight == "auto" else weight
    m = mesh.t.shape[1]
    loads = None if bed is None else FacetLoads.of(mesh, bed)
    grads = barycentric_gradients(mesh) if loads is None else loads.grads
    hlo, hhi = (np.asarray(a, dtype=float) for a in (h_range or cell_thickness_range(mesh, thickness)))
    if weight == "none":
        hv = local_vertex_thickness(mesh, thickness)
        system = polynomial_system(mesh, thickness, law, walls, degree, (hlo, hhi), hv, grads, row_floor, loads)
    else:
        system = weighted_system(mesh, thickness, law, walls, degree, grads, row_floor, loads)
    prog = reduce(system.constraints, system.layout.n_z)
    if bed is None:
        sol = solve_program(prog, m, solver_options)
    else:
        sol = solve_program(prog, m, {**BED_SETTINGS, **(solver_options or {})}, BED_RETRY_SETTINGS)
    cert = sol.certificate
    if cert is None:
        return StaticResult(math.inf, True, None, sol.status, prog.n_unknowns, math.inf, 0.0, (hlo, hhi))
    unit = system.sigma0 if weight == "none" else 1.0  # S = sigma0 z, or Q = z

    def coefficients(c):
        return unit * system.layout.coefficients(prog.Z @ c.z)

    cert, status = _checked_on_lattice(
        mesh, thickness, law, grads, coefficients(cert), degree, weight, cert, sol.status, loads
    )
    coef, util, lam = coefficients(cert), cert.utilisation, cert.factor
    if weight == "none":
        mid = 0.5 * (hlo + hhi)
        stress = polynomial_field(mesh, law, grads, coef, degree, system.hv, mid, lam, util, sol.share, loads)
    else:
        stress = weighted_field(mesh, thickness, law, grads, coef, degree, system.model, lam, util, sol.share, loads)
    return StaticResult(
        factor=cert.factor,
        no_load=False,
        stress=stress,
        status=status,
        n_dofs=prog.n_unknowns,
        raw_factor=cert.raw_factor,
        equality_residual=cert.equality_residual,
        h_range=(hlo, hhi),
    )


def fallback_fields(degree: int, weight: str) -> list[tuple[int, str]]:
    """The stress fields to try, in order, from the asked one (a resolved weight): the asked degree,
    then the linear element of the same field, then the linear element of the other field."""
    other = "none" if weight == "pressure" else "pressure"
    return list(dict.fromkeys([(degree, weight), (1, weight), (1, other)]))


def solve_static_with_fallback(mesh: Mesh, thickness, law: ShallowLaw, walls=(), solver_options=None, **kw):
    """``solve_static`` with the asked field, or, if its conic solve gives no usable answer, with
    the next of ``fallback_fields`` that does: every one is a rigorous lower bound of the same
    lambda_c, so a failure of one field need not lose the bound. With walls, the fields without
    the walls come last: a field admissible without them is admissible with them (a wall only
    removes traction conditions), so it is a lower bound too. The status note says which field
    was used and why. The SolverError of the asked field is raised if every field fails."""
    degree, weight = kw.pop("degree", 1), kw.pop("weight", "none")
    _check(degree, weight)
    weight = default_weight(law) if weight == "auto" else weight
    first, failed = None, []
    tries = [(d, w, tuple(walls)) for d, w in fallback_fields(degree, weight)]
    tries += [(d, w, ()) for d, w in fallback_fields(degree, weight)] if walls else []
    for d, w, wl in tries:
        try:
            res = solve_static(mesh, thickness, law, wl, solver_options, degree=d, weight=w, **kw)
        except SolverError as exc:
            first = first or exc
            failed.append(f"degree {d}, weight {w}" + ("" if wl or not walls else " without the walls"))
            continue
        if failed and res.status is not None:
            this = f"degree {d}, weight {w}" + (
                "" if wl or not walls else ", solved without the walls (admissible with them)"
            )
            note = f"{res.status.note}; the field of {', '.join(failed)} failed in the solver ({first}), this is {this}"
            res = dataclasses.replace(res, status=dataclasses.replace(res.status, note=note))
        return res
    raise first
