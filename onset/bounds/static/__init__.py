"""Static (equilibrium-element) lower bound of the safety factor (docs/model.md, section 3;
the derivation is docs/static_bound.md).

    lambda_c = sup { lambda : div N' + tau_b + lambda (f - grad pbar) = 0,  (N' - lambda pbar I) n = 0 on
                     free edges,  ||A^{-1} N'||_s <= kbar(h),  |tau_b| <= tf(h) }

The unknown is the total membrane stress S = N' - lambda pbar(h) I (N/m) and lambda; with S every
condition is linear in (S, lambda) except the cones. For any admissible field,
lambda L(v) = int N' : d(v) + int (-tau_b) . v <= j(v) for every v vanishing on the walls, so
lambda <= lambda_c: a rigorous lower bound for the true thickness h(x).

Modules, in the order of the computation:

    enclosure, wet   where on each cell the cones are imposed (the thickness per cell)
    bernstein        Bernstein polynomials: the control points that certify a whole cell
    operators        local linear maps of a cell's coefficients (divergence, products), sparse rows
    polynomial       S a polynomial of degree 1 or 2 per cell: yield, friction cones
    weighted         S = pbar(h) Q, Q a polynomial: the field of a cohesionless layer with dry rims
    traction         S n continuous across facets, zero on free edges, free on walls
    rows             cone rows, equalities, pinned values
    program          elimination of the pinned values, the SOCP, its solve with retries
    certify          the double-precision certificate of the solver's answer
    field            the returned StressField and its integrals
    solve            solve_static
"""

from .field import StaticResult, StressField
from .solve import WEIGHTS, default_weight, fallback_fields, solve_static, solve_static_with_fallback

__all__ = [
    "solve_static",
    "solve_static_with_fallback",
    "fallback_fields",
    "StaticResult",
    "StressField",
    "WEIGHTS",
    "default_weight",
]
