"""The bed's facets against an independent 3D computation: lift the facet to space, take an
orthonormal basis by QR, and compare the strain rate, speed, area factor and gravity split."""

import math

import numpy as np
import skfem

from onset.fem import p1
from onset.fem.bed import facet_geometry
from onset.fem.bed_operators import facet_strain_components, facet_vertex_velocity


def _mesh():
    p = np.array([[0, 1, 0, 1, 2.2], [0, 0, 1, 1.1, 0.5]])
    t = np.array([[0, 1, 2], [1, 3, 2], [1, 4, 3]]).T
    return skfem.MeshTri(p, t)


def test_facet_strain_speed_and_loads_equal_the_lifted_3d_facet():
    rng = np.random.default_rng(0)
    mesh = _mesh()
    theta, g = 0.3, 9.81
    bed = facet_geometry(mesh, rng.normal(size=5), theta, g)
    v = rng.normal(size=(2, 5))
    grads = p1.gradient_matrices(mesh)
    D = [M @ v.ravel() for M in facet_strain_components(bed, grads)]
    gravity = g * np.array([math.sin(theta), 0.0, -math.cos(theta)])
    for T in range(mesh.t.shape[1]):
        M = np.vstack([np.eye(2), bed.grad_b[T]])
        E, _ = np.linalg.qr(M)
        grad_v = np.array([[(grads[b] @ v[a])[T] for b in range(2)] for a in range(2)])
        Dw = E.T @ M @ grad_v @ np.linalg.inv(E.T @ M)
        Dw = 0.5 * (Dw + Dw.T)
        ours = np.array([[D[0][T], D[2][T]], [D[2][T], D[1][T]]])
        assert np.allclose(np.linalg.eigvalsh(Dw), np.linalg.eigvalsh(ours), rtol=1e-12, atol=1e-12)
        normal = np.cross(M[:, 0], M[:, 1])
        normal /= np.linalg.norm(normal)
        assert math.isclose(bed.area_factor[T], abs(np.linalg.det(E.T @ M)), rel_tol=1e-12)
        assert math.isclose(bed.normal_gravity[T], -gravity @ normal, rel_tol=1e-12)
        u = rng.normal(size=2)
        assert math.isclose(bed.load_gravity[T] @ u, gravity @ (M @ u), rel_tol=1e-12, abs_tol=1e-12)
    cells, verts = np.array([0, 1, 2]), np.array([0, 2, 1])
    w = facet_vertex_velocity(mesh, bed, cells, verts)
    speed = np.hypot(w[0] @ v.ravel(), w[1] @ v.ravel())
    for k, (T, i) in enumerate(zip(cells, verts)):
        vi = v[:, mesh.t[i, T]]
        assert math.isclose(speed[k], np.linalg.norm(np.r_[vi, bed.grad_b[T] @ vi]), rel_tol=1e-12)


def test_the_flat_bed_is_the_plane():
    mesh = _mesh()
    bed = facet_geometry(mesh, np.zeros(5), 0.4, 9.81)
    assert np.array_equal(bed.frame, np.broadcast_to(np.eye(2), bed.frame.shape))
    assert np.allclose(bed.normal_gravity, 9.81 * math.cos(0.4), rtol=1e-15)
    assert np.allclose(bed.load_gravity, [9.81 * math.sin(0.4), 0.0], rtol=1e-15)
