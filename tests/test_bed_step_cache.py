"""The bed's per-step geometry kept between the steps of a flow (onset.fem.layer's edge weights,
BedField.local_transpose, dynamics.transport._apply) gives the numbers computed afresh: two beds
on one mesh, asked in turn, each get their own edge integrals; C^T kept is C's transpose; the
einsum of stacked blocks is the matrix product."""

from __future__ import annotations

import numpy as np
from conftest import make_problem

from dynamics.transport import _apply
from onset.fem.bed import facet_geometry
from onset.fem.bed_field import bed_field
from onset.fem.layer import _EdgeWeights, edge_layer_integrals
from onset.mesh import build_mesh
from onset.mesh.geometry import mesh_facets
from onset.model import ShallowLaw


def test_edge_integrals_of_two_beds_asked_in_turn_are_each_their_own():
    p = make_problem("rectangle", angle=0.0, length=6.0, width=3.0, mesh_size=0.6)
    mesh = build_mesh(p.domain, ())
    fac = mesh_facets(mesh)
    law = ShallowLaw.from_problem(p)
    x, y = mesh.p
    beds = [facet_geometry(mesh, b, 0.0, 9.81) for b in (-0.5 * x, -0.3 * x + 0.2 * np.sin(y))]
    h = np.random.default_rng(0).uniform(0.0, 1.0, mesh.t.shape[1])
    fresh = [_EdgeWeights._of_bed(mesh, fac, b) for b in beds]
    for _ in range(2):
        for b, w in zip(beds, fresh):
            got = _EdgeWeights.of(mesh, fac, b)
            np.testing.assert_array_equal(got.stretch, w.stretch)
            np.testing.assert_array_equal(got.g_n, w.g_n)
    Ke0, _ = edge_layer_integrals(mesh, fac, h, law, beds[0])
    Ke1, _ = edge_layer_integrals(mesh, fac, h, law, beds[1])
    assert np.abs(Ke0 - Ke1).max() > 1e-3 * np.abs(Ke0).max()  # two beds, two answers
    field = bed_field(mesh, beds[1])
    assert (field.local_transpose != field.local.T).nnz == 0


def test_apply_is_the_stacked_matrix_product():
    rng = np.random.default_rng(1)
    A, u = rng.normal(size=(50, 2, 2)), rng.normal(size=(50, 2))
    np.testing.assert_allclose(_apply(A, u), (A @ u[:, :, None])[:, :, 0], rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(_apply(A, u, transpose=True), np.einsum("kji,kj->ki", A, u), rtol=1e-14)
    np.testing.assert_allclose(_apply(A, u, transpose=True)[3], A[3].T @ u[3], rtol=1e-14)
