"""The static problem's geometry and loads per cell: the plane of the law, or the facets of a bed.

On a bed (``onset.fem.bed.FacetGeometry``) every cell T is a flat facet, and the stress of the
static field lives in the facet's orthonormal frame: the facet is the image of the projected cell
under eta = Q_T x (an isometry onto the facet), so a polynomial S of the barycentric coordinates is
a polynomial of eta too, and (docs/bed.md, "Onset on a bed: the certified lower bound")

    grad_eta l_k = Q_T^-1 grad_x l_k                  (barycentric gradients in the facet, 1/m)
    f_T = rho h g_t,   g_t = Q_T^-1 a_T               (the driving force, facet components, N/m2;
                                                       a_T . v = g . V and w = Q_T v)
    pbar, kbar, tf with the facet's g_n,T             (N/m, N/m, Pa)

On the plane (no bed) g_t = (g sin(theta), 0), g_n = g cos(theta), Q = I: the plane model's
numbers, computed by the plane's own calls (``gn`` is None, ``driving`` the law's driving force).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onset.fem.bed import FacetGeometry
from onset.fem.p1 import barycentric_gradients
from onset.mesh import Mesh
from onset.model import ShallowLaw


@dataclass(frozen=True)
class FacetLoads:
    """Per cell (m cells): the barycentric gradients in the facet's frame and the facet's loads."""

    grads: np.ndarray  # (m, nv, dim) grad_eta of the barycentric coordinates (1/m)
    bed: FacetGeometry | None = None  # None: the plane of the law
    tangential: np.ndarray | None = None  # (m, dim) g_t in facet components (m/s2); None: the plane

    @classmethod
    def of(cls, mesh: Mesh, bed: FacetGeometry | None = None) -> FacetLoads:
        grads = barycentric_gradients(mesh)
        if bed is None:
            return cls(grads)
        Qi = bed.frame_inverse
        return cls(np.einsum("mij,mkj->mki", Qi, grads), bed, np.einsum("mij,mj->mi", Qi, bed.load_gravity))

    @property
    def on_bed(self) -> bool:
        return self.bed is not None

    def gn(self, cells) -> np.ndarray | None:
        """g_n at the given cells (an index array, or slice(None)), None on the plane (the law's)."""
        return None if self.bed is None else self.bed.normal_gravity[cells]

    def gn_cols(self, cells=slice(None)) -> np.ndarray | None:
        """g_n as a column (n, 1) to broadcast against per-cell arrays of points (None on the plane)."""
        return None if self.bed is None else self.bed.normal_gravity[cells][:, None]

    def driving(self, law: ShallowLaw, h: np.ndarray, cells) -> tuple[np.ndarray, ...]:
        """The driving force rho h g_t (N/m2) at points of thickness h in the given cells, one array per
        facet component (plane: (rho g sin(theta) h, 0))."""
        dim = self.grads.shape[2]
        if self.bed is None:
            return (law.driving_force(h),) + tuple(np.zeros(np.shape(h)) for _ in range(dim - 1))
        g = self.tangential[cells]
        h = np.asarray(h, dtype=float)
        return tuple(law.density * h * g[..., o] for o in range(dim))

    def driving_at(self, law: ShallowLaw, h: np.ndarray) -> np.ndarray:
        """rho h g_t at points h (m, nq) of every cell: (m, nq, dim)."""
        if self.bed is None:
            out = np.zeros(np.shape(h) + (self.grads.shape[2],))
            out[..., 0] = law.driving_force(h)
            return out
        return law.density * np.asarray(h, dtype=float)[..., None] * self.tangential[:, None, :]

    def slope_weight(self, law: ShallowLaw, cells) -> np.ndarray:
        """|rho g_t| (N/m3) at the given cells: the driving force per unit thickness."""
        if self.bed is None:
            return np.full(np.shape(np.arange(len(self.grads))[cells]), law.downslope_weight)
        return law.density * np.linalg.norm(self.tangential[cells], axis=-1)

    def area_factor(self) -> np.ndarray | None:
        """J per cell (None on the plane)."""
        return None if self.bed is None else self.bed.area_factor

    def to_facet(self, vectors: np.ndarray) -> np.ndarray:
        """A gradient (m, ..., dim) in the projected coordinates as one in the facet's: Q^-1 g."""
        if self.bed is None:
            return vectors
        Qi = self.bed.frame_inverse
        return np.einsum("mij,m...j->m...i", Qi, vectors)
