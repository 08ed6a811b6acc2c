"""Rim cells of a survey: wet cells on which the static field is zero, and why the bracket splits them.

A polynomial stress S (docs/static_bound.md, section 3) must vanish wherever h = 0 (there kbar = pbar
= 0 and the yield cone reads |M S| <= 0), so on a cell whose dry part contains an open set it is zero
on the whole cell. A surveyed thickness (a raster's bilinear interpolant, a triangulation of points)
vanishes on whole grid cells or data triangles outside the deposit, so every mesh cell that straddles
the rim is such a cell, although part of it is wet, up to its largest thickness h_max. With S = 0 the
cell's conditions read lambda |M pbar(h) I| <= kbar(h) and lambda f(h) <= tf(h) at every h of the
cell, the largest included (h_max is attained where its range is exact: rasters, points, mesh
values), so the certified bound of that field is at most

    cap_T = min( tf(h_max) / f(h_max),  c kbar(h_max) / pbar(h_max) ),   c = sqrt(3) (2D), 2 (1D)

(``stress_free.stress_free_caps``), whatever the rest of the field: one such cell with a large h_max
limits the whole bound (on a steep survey rim, h_max of a 2 m cell reaches 0.7 m and cap_T = 0.59
for a Bingham layer with kappa0 = 2 kPa). No enclosure of the thickness on that cell can lift it: the
field must vanish on the dry part whatever the enclosure. Splitting the cell does: its children
that are wet everywhere carry a stress, and the children that still meet the dry part are smaller,
with a smaller h_max and a larger cap. So the bracket refines every such cell whose cap is below the
current upper bound (the lower bound cannot pass it on this mesh), besides the cells its indicator
marks. This changes which cells are refined, never a bound: every mesh's bounds are rigorous.
"""

from __future__ import annotations

import numpy as np

from .static import StaticResult
from .static.stress_free import collapse_constant, stress_free_caps

ZERO_FIELD = 1e-12  # a cell's field is zero when its coefficients are below this times the largest


def stress_free_wet_cells(static: StaticResult) -> np.ndarray:
    """(n_cells,) bool: wet cells (h_max > 0) whose static field is zero (S, or Q of S = pbar(h) Q)."""
    st = static.stress
    hhi = np.asarray(static.h_range[1], dtype=float)
    coef = None if st is None else (st.control if st.control is not None else st.multiplier)
    if coef is None:
        return np.zeros(len(hhi), dtype=bool)
    size = np.abs(np.asarray(coef)).reshape(len(hhi), -1).max(axis=1)
    return (size <= ZERO_FIELD * max(float(size.max(initial=0.0)), 1e-300)) & (hhi > 0)


def rim_caps(disc, static: StaticResult) -> np.ndarray:
    """(n_cells,) cap_T of the wet cells whose field is zero (module docstring), inf elsewhere."""
    zero = stress_free_wet_cells(static)
    caps = np.full(len(zero), np.inf)
    if zero.any():
        h = np.asarray(static.h_range[1], dtype=float)[zero]
        caps[zero] = stress_free_caps(disc.law, h, collapse_constant(disc.mesh.p.shape[0]))
    return caps


def limiting_rim_cells(disc, static: StaticResult, upper: float) -> np.ndarray:
    """Indices of the wet cells with a zero field whose cap_T is below ``upper`` (on the plane; on a
    bed none: its facets' loads differ), smallest cap first."""
    if disc.layer.bed is not None or static.stress is None:
        return np.zeros(0, dtype=int)
    caps = rim_caps(disc, static)
    cells = np.flatnonzero(caps < upper)
    return cells[np.argsort(caps[cells], kind="stable")]


def persistent_rim_cap(disc, static: StaticResult) -> float | None:
    """The cap that the zero-field rim cells keep under any refinement (module docstring): their
    children that still straddle the rim have a smaller h_max, and cap_T tends to its value as
    h_max -> 0, where c kbar / pbar grows (with cohesion) but tf / f stays (mu_f / tan(theta) for
    Coulomb friction on the plane). Taken at h = 1e-6 h_max of each such cell. None on a bed, for
    the field S = pbar(h) Q (it vanishes with h by itself), or without such cells."""
    st = static.stress
    if disc.layer.bed is not None or st is None or st.weight == "pressure":
        return None
    zero = stress_free_wet_cells(static)
    if not zero.any():
        return None
    h = 1e-6 * np.asarray(static.h_range[1], dtype=float)[zero]
    return float(stress_free_caps(disc.law, h, collapse_constant(disc.mesh.p.shape[0])).min())


def rim_stall_note(disc, static: StaticResult, upper: float, n_cells: int) -> str | None:
    """A sentence when the certified lower bound has reached the persistent rim cap below the upper
    bound (refining cannot raise it with this field), else None."""
    cap = persistent_rim_cap(disc, static)
    if cap is None or not cap < upper or static.factor < cap * (1.0 - 1e-6):
        return None
    return (
        f"refinement stopped at {n_cells} cells: the certified lower bound {static.factor:.6g} equals "
        f"{cap:.6g}, the limit of the cells straddling the layer's rim (the static field must vanish "
        "where h = 0, so on those cells the basal friction alone holds the material: tf / f, "
        "mu_f / tan(theta) for Coulomb friction); refining cannot raise it with a polynomial field "
        "(docs/static_bound.md, section 3)"
    )
