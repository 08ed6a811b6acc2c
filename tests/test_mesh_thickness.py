"""A thickness given on a mesh (values per cell or per node, a flow's output) as a function of position
with proved ranges per cell of another mesh, checked against dense samples; a bracket that refines on
it; a flow's deposit re-assessed by `onset report --state`."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import make_problem

from onset.bounds.static.wet import lattice
from onset.cli import main
from onset.fem.thickness import as_function, cell_thickness_range, local_vertex_thickness, thickness_at_nodes
from onset.mesh import build_mesh, cell_vertices
from onset.methods import safety_factor
from onset.model import MeshThickness, ProblemError, Thickness, load_problem
from onset.model.enclosure import linear_interpolant
from onset.model.flow_state import read_flow_thickness
from onset.model.mesh_function import mesh_function
from onset.model.thickness import dome

EXAMPLES = Path(__file__).parents[1] / "examples"


def rough_values(mesh, location, seed=0):
    """Rough data: noise, a kink, a dry patch (h = 0 on a fifth of the entries)."""
    rng = np.random.default_rng(seed)
    x = mesh.p.T if location == "node" else mesh.p[:, mesh.t].mean(axis=1).T
    h = np.abs(x[:, 0] - 0.4 * x[:, 0].max()) * 0.2 + rng.uniform(0.0, 0.5, len(x))
    return np.where(rng.uniform(size=len(x)) < 0.2, 0.0, h)


def interior_samples(mesh, n):
    """Points strictly inside every cell (m, ns, dim): a cell's boundary may sit on a jump of P0 data."""
    bary = lattice(mesh.t.shape[0], n)
    bary = bary[bary.min(axis=1) > 0]
    return np.einsum("qv,dvm->mqd", bary, mesh.p[:, mesh.t])


@pytest.mark.parametrize("location", ["cell", "node"])
@pytest.mark.parametrize("shape", ["rectangle", "interval"])
def test_proved_ranges_hold_the_dense_samples(location, shape):
    data_mesh = build_mesh(make_problem(shape, mesh_size=0.8, length=12.0, width=6.0).domain, ())
    h = as_function(data_mesh, MeshThickness(rough_values(data_mesh, location), location))
    other = build_mesh(make_problem(shape, mesh_size=0.5, length=12.0, width=6.0).domain, ())
    refined = data_mesh.refined(1)
    for mesh, nested in ((other, False), (refined, True)):
        lo, hi = cell_thickness_range(mesh, h)
        pts = interior_samples(mesh, 12 if shape == "rectangle" else 100)
        hs = h(pts)
        assert np.all(lo <= hs.min(axis=1) + 1e-12) and np.all(hs.max(axis=1) <= hi + 1e-12)
        # the ranges are tight: the dense samples reach them (exactly on a refinement of the data mesh)
        assert np.mean(hi - hs.max(axis=1)) < (1e-12 if nested and location == "cell" else 0.05)
        verts = cell_vertices(mesh)
        hv = local_vertex_thickness(mesh, h) + np.random.default_rng(1).normal(0.0, 0.01, verts.shape[:2])
        e_lo, e_hi = h.remainder_range(verts, hv)
        if shape == "rectangle":
            e = hs - linear_interpolant(verts, hv, pts[..., 0], pts[..., 1])
        else:
            e = hs - linear_interpolant(np.concatenate([verts, 0 * verts], 2), hv, pts[..., 0], 0 * pts[..., 0])
        assert np.all(e_lo <= e.min(axis=1) + 1e-12) and np.all(e.max(axis=1) <= e_hi + 1e-12)


def test_cells_inside_one_data_cell_see_its_value_at_their_vertices():
    data_mesh = build_mesh(make_problem("rectangle", mesh_size=1.0).domain, ())
    vals = rough_values(data_mesh, "cell", seed=4)
    h = as_function(data_mesh, MeshThickness(vals, "cell"))
    fine = data_mesh.refined(1)
    lo, hi = cell_thickness_range(fine, h)
    assert np.array_equal(lo, hi)  # exact: every cell lies in one data cell
    assert np.array_equal(lo, h(fine.p[:, fine.t].mean(axis=1).T))  # ... the one holding its centre
    hv = local_vertex_thickness(fine, h)
    assert np.all(hv == lo[:, None])  # seen from inside the cell, not the neighbour's value on a shared edge


def test_outside_the_data_mesh_the_thickness_is_zero():
    h = mesh_function(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), np.array([[0, 1, 2]]), np.array([2.0]), "cell")
    assert h(np.array([[0.2, 0.2], [2.0, 2.0]])).tolist() == [2.0, 0.0]
    lo, hi = h.cell_range(np.array([[[0.2, 0.2], [3.0, 0.0], [0.0, 3.0]], [[0.5, 0.5], [3.0, 0.0], [0.0, 3.0]]]))
    assert lo.tolist() == [0.0, 0.0] and hi.tolist() == [2.0, 0.0]  # the second cell only touches the data


def test_a_bracket_refines_on_node_values():
    """A dome given by its node values on a mesh is a piecewise linear function of position: the
    refinement follows it (every level is a proof for that same function), so the refined bracket
    lies inside the one of the data mesh and reaches a target the data mesh does not."""
    problem = make_problem(
        "rectangle",
        length=8.0,
        width=4.0,
        mesh_size=0.5,
        yield_stress=1500.0,
        basal=0.6,
        thickness=Thickness("dome", center=(4.0, 2.0), radius=1.8, height=1.0),
    )
    mesh = build_mesh(problem.domain, ())
    values = dome((4.0, 2.0), 1.8, 1.0)(mesh.p.T)
    refined = safety_factor(
        problem,
        "bracket",
        mesh=mesh,
        thickness=MeshThickness(values, "node"),
        refine="adaptive",
        target_gap=0.03,
        max_cells=4000,
    )
    first = refined.details["history"][0]  # the bracket of the data mesh itself
    assert first["n_cells"] == mesh.t.shape[1] and first["gap"] > 0.03
    assert len(refined.details["history"]) >= 2 and refined.n_cells > mesh.t.shape[1]
    assert refined.lower >= first["lower"] - 1e-9 and refined.upper <= first["upper"] + 1e-9
    assert refined.relative_gap <= 0.03


def test_a_flow_state_is_read_per_cell_with_its_dry_cells_at_zero(tmp_path):
    from dynamics.fingerprint import run_fingerprint
    from dynamics.output import save_state, write_vtu
    from dynamics.simulate import initial_state, setup_flow

    problem = load_problem(EXAMPLES / "dome_spreading.toml")
    problem = dataclasses.replace(problem, domain=dataclasses.replace(problem.domain, mesh_size=1.0))
    setup = setup_flow(problem)
    st = initial_state(setup)
    h = st.h.copy()
    h[: len(h) // 3] = 0.5 * problem.dynamics.dry_threshold  # a dry film
    save_state(
        tmp_path / "state_0000.npz", dataclasses.replace(st, h=h), {"fingerprint": run_fingerprint(problem, setup.mesh)}
    )
    read = read_flow_thickness(tmp_path / "state_0000.npz")
    assert np.array_equal(read, np.where(h > problem.dynamics.dry_threshold, h, 0.0))
    write_vtu(tmp_path / "snapshot_0000.vtu", setup, dataclasses.replace(st, h=h))  # its wet cells marked
    assert np.allclose(read_flow_thickness(tmp_path / "snapshot_0000.vtu"), read, rtol=1e-12, atol=0.0)
    # the problem reads it at the nodes of its mesh (the flow's continuous surface)
    with_state = dataclasses.replace(problem, thickness=Thickness("file", file=str(tmp_path / "state_0000.npz")))
    from onset.fem import discretise

    disc = discretise(with_state)
    assert np.allclose(disc.layer.h_nodes, thickness_at_nodes(setup.mesh, MeshThickness(read, "cell")))
    # and a factor of it says so: its bounds are those of the nodal reading, not of the cell values
    from onset import safety_factor

    res = safety_factor(with_state, "p1", discretisation=disc)
    assert any("state_0000.npz" in w and "at each node" in w for w in res.warnings)
    assert not any("flow's output" in w for w in safety_factor(problem, "p1").warnings)
    # another mesh is refused, naming the key
    coarse = dataclasses.replace(with_state, domain=dataclasses.replace(problem.domain, mesh_size=2.0))
    with pytest.raises(ProblemError, match="thickness.file"):
        discretise(coarse)


@pytest.mark.slow
def test_the_arrested_dome_deposit_is_bracketed_to_two_percent(tmp_path, capsys):
    """examples/dome_spreading.toml followed to arrest (P1 factor of its cells 1.091), re-assessed by
    `onset report --state`: the deposit as the flow's continuous surface, bracketed to 2 %."""
    run = tmp_path / "run"
    problem = str(EXAMPLES / "dome_spreading.toml")
    assert main(["simulate", problem, "--out", str(run), "--no-progress"]) == 0
    final = json.loads((run / "summary.json").read_text())["final_safety_factor"]
    assert final == pytest.approx(1.091, abs=5e-3)
    out = tmp_path / "rep"
    assert main(["report", problem, "--state", str(run), "--out", str(out), "--no-progress"]) == 0
    rep = json.loads((out / "report.json").read_text())
    lo, up = rep["bounds"]["lower"], rep["bounds"]["upper"]
    assert (up - lo) / up <= 0.02 and lo >= 1.0  # proved at rest, as the flow's arrest says
    assert up <= final * 1.01


@pytest.mark.parametrize("location", ["cell", "node"])
def test_proved_ranges_on_facets_hold_the_samples_on_both_sides(location):
    """A facet (a segment of the plane) sees every data cell it meets: on a data edge, both sides."""
    from onset.mesh import mesh_facets

    data_mesh = build_mesh(make_problem("rectangle", mesh_size=0.8, length=12.0, width=6.0).domain, ())
    h = as_function(data_mesh, MeshThickness(rough_values(data_mesh, location, seed=2), location))
    for mesh in (build_mesh(make_problem("rectangle", mesh_size=0.6, length=12.0, width=6.0).domain, ()), data_mesh):
        fac = mesh_facets(mesh)
        ends = np.stack([mesh.p[:, fac.nodes[:, k]].T for k in range(2)], axis=1)  # (nf, 2, 2)
        lo, hi = h.cell_range(ends)
        t = np.linspace(0.0, 1.0, 11)[None, :, None]
        along = ends[:, :1] * (1 - t) + ends[:, 1:] * t
        normal = np.stack([ends[:, 0, 1] - ends[:, 1, 1], ends[:, 1, 0] - ends[:, 0, 0]], axis=1)[:, None, :]
        for side in (-1e-11, 1e-11):  # just off the facet, on either side
            hs = h(along + side * normal)
            inside = np.all(np.abs((along + side * normal)[..., 1] - 3.0) <= 3.0, axis=1)
            inside &= np.all(np.abs((along + side * normal)[..., 0] - 6.0) <= 6.0, axis=1)
            assert np.all(hs.max(axis=1)[inside] <= hi[inside] + 1e-9)
            assert np.all(hs.min(axis=1)[inside] >= lo[inside] - 1e-9)


@pytest.mark.parametrize("location", ["cell", "node"])
def test_on_its_own_mesh_the_function_integrates_as_the_values(location):
    """The layer integrals of the function on its data mesh are those of the mesh values (exact
    quadrature on every cell), dry entries included: zero exactly where the values are."""
    from onset.fem import discretise

    problem = make_problem("rectangle", mesh_size=1.5, length=12.0, width=6.0)
    mesh = build_mesh(problem.domain, ())
    values = MeshThickness(rough_values(mesh, location, seed=5), location)
    a, b = discretise(problem, mesh, values).layer, discretise(problem, mesh, as_function(mesh, values)).layer
    # (P0 on an interior facet: the values take the mean of the two cells, the function one side's)
    for key in ("K", "P", "G", "F") + (("Ke", "Pe") if location == "node" else ()):
        x, y = getattr(a, key), getattr(b, key)
        assert np.allclose(x, y, rtol=1e-12, atol=1e-12 * np.abs(x).max()), key
        assert np.array_equal(x == 0, y == 0), key


def test_report_state_of_another_mesh_is_one_line_exit_2(tmp_path, capsys):
    from dynamics.fingerprint import run_fingerprint
    from dynamics.output import save_state
    from dynamics.simulate import initial_state, setup_flow

    text = (EXAMPLES / "dome_spreading.toml").read_text()
    run_file, other = tmp_path / "run.toml", tmp_path / "other.toml"
    run_file.write_text(text.replace("mesh_size = 0.25", "mesh_size = 1.0"))
    other.write_text(text.replace("mesh_size = 0.25", "mesh_size = 1.5"))
    problem = load_problem(run_file)
    setup = setup_flow(problem)
    (tmp_path / "run").mkdir()
    meta = {"fingerprint": run_fingerprint(problem, setup.mesh)}
    save_state(tmp_path / "run" / "state_0000.npz", initial_state(setup), meta)
    for args, key in (([str(tmp_path / "run")], "another mesh"), ([str(tmp_path / "none")], "not a run folder")):
        assert main(["report", str(other), "--state", *args, "--out", str(tmp_path / "rep")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "--state" in err and key in err
    assert not (tmp_path / "rep").exists()
