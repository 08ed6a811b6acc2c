"""Vector outputs and wall design values: regions of a P1 field as exact polygons, the run-out
point's travel from the release, the force per metre along a wall against its total, an untouched
wall "not reached", GeoPackages read back in the site's CRS."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
from conftest import make_problem

from dynamics.flow_vectors import release_geometry, runout_point
from dynamics.recorder import FlowRecorder
from dynamics.simulate import initial_state, setup_flow, simulate
from onset import Thickness, Wall
from onset.fem.vector_out import superlevel_region
from onset.mesh import build_mesh, cell_measures, cell_vertices
from onset.model import DynamicsSettings, VelocitySettings
from onset.reports.mechanism_summary import superlevel_fraction


def test_superlevel_region_is_exact_and_has_no_slivers():
    """The union's area equals the exact share of every triangle above the level (an independent
    closed form: onset.reports.mechanism_summary.superlevel_fraction) on an unstructured mesh with
    a wavy field; the union of a continuous field's pieces is one clean polygon per blob."""
    pb = make_problem("polygon", mesh_size=0.3, vertices=((0, 0), (5, 0), (6, 3), (2, 5), (-1, 3)))
    mesh = build_mesh(pb.domain)
    x = cell_vertices(mesh)
    P = mesh.p.T
    v_node = np.sin(1.3 * P[:, 0]) * np.cos(0.9 * P[:, 1]) + 0.1 * P[:, 0]
    v = v_node[mesh.t.T]
    for level in (-0.3, 0.2, 0.6):
        region = superlevel_region(x, v, level, mesh.t.T)
        exact = float(superlevel_fraction(v, level) @ cell_measures(mesh))
        assert region.area == pytest.approx(exact, rel=1e-9)
        assert region.is_valid
        # no sliver holes: every interior ring is a real hole of the level set, larger than a cell
        holes = [h for g in getattr(region, "geoms", [region]) for h in g.interiors]
        assert all(abs(__import__("shapely").Polygon(h).area) > 1e-3 for h in holes)


def _dyn(pb, **kw):
    return dc.replace(
        pb, dynamics=DynamicsSettings(velocity=VelocitySettings(tolerance=1e-4, max_iterations=50000), **kw)
    )


def test_release_of_a_dome_and_the_runout_travel_distance():
    """A dome h = H (1 - r^2 / R^2): its release region {h > h_f} is the disc of radius
    r = R sqrt(1 - h_f / H). A run-out point at (c1 + 6, c2 + 8) is 10 m from the centre, so its
    travel from the release is 10 - r and its advance downslope 6 - r (to the mesh's accuracy)."""
    R, H = 2.0, 0.5
    c = (4.0, 5.0)
    pb = _dyn(
        make_problem(
            "rectangle",
            length=20.0,
            width=14.0,
            mesh_size=0.2,
            thickness=Thickness("dome", center=c, radius=R, height=H),
        )
    )
    setup = setup_flow(pb)
    rec = FlowRecorder(setup, initial_state(setup))
    r = R * math.sqrt(1 - rec.level / H)  # 2.0 m less 2 mm
    release = release_geometry(rec, initial_state(setup).h)
    # the front's interpolant (nodal means of the cells) reaches up to two cells (0.2 m) beyond the
    # last point thicker than h_f
    r_eq = math.sqrt(release.area / math.pi)
    assert r - 0.02 <= r_eq <= r + 2 * 0.2
    front = {"furthest_m": c[0] + 6.0, "furthest_x2_m": c[1] + 8.0, "furthest_time_s": 1.0, "reaches_boundary": False}
    rn = runout_point(front, release, None)
    assert 10.0 - r - 2 * 0.2 <= rn["travel_m"] <= 10.0 - r + 0.02
    assert 6.0 - r - 2 * 0.2 <= rn["downslope_travel_m"] <= 6.0 - r + 0.02
    assert rn["travel_m"] >= rn["downslope_travel_m"]  # a straight distance is at least the x1 advance
    assert "east_m" not in rn  # no site: slope coordinates only


@pytest.fixture(scope="module")
def wall_run():
    """A strip of mud (1 < x1 < 2.5) on a 6 x 2 m slope with a wall across it at x1 = 3 and one
    upslope at x1 = 0.3 that the flow never reaches."""
    walls = (Wall((3.0, 0.0), (3.0, 2.0)), Wall((0.3, 0.5), (0.3, 1.5)))
    th = Thickness("expression", expression="0.5 * (x > 1) * (x < 2.5)")
    pb = make_problem(
        "rectangle",
        length=6.0,
        width=2.0,
        mesh_size=0.4,
        yield_stress=300.0,
        angle=30.0,
        basal=0.2,
        thickness=th,
        walls=walls,
    )
    pb = _dyn(pb, t_end=0.8, output_interval=0.8)
    setup = setup_flow(pb)
    st0 = initial_state(setup)
    rec = FlowRecorder(setup, st0)
    res = simulate(pb, setup=setup, state=st0, on_step=rec.on_step, final_factor=False)
    rows = rec.take_pending()
    return setup, rec, rec.report(rows, st0, res.summary["mass_initial"]), res


def test_force_per_metre_integrates_to_the_total_and_an_untouched_wall_is_not_reached(wall_run):
    setup, rec, report, _ = wall_run
    w1, w2 = report["walls"]["per_wall"]
    assert w1["reached"] and w1["peak_normal_N"] > 0
    d = w1["design"]
    prof = d["profile_at_peak"]
    # the wall is resolved by mesh edges: the tributary lengths add up to its 2 m
    assert d["resolved_length_m"] == pytest.approx(2.0, rel=1e-12)
    assert np.sum(prof["tributary_m"]) == pytest.approx(2.0, rel=1e-12)
    # the lumped integral of the profile at the peak is the peak of the total normal force series
    integral = float(np.dot(prof["force_per_metre_N_m"], prof["tributary_m"]))
    assert integral == pytest.approx(w1["peak_normal_N"], rel=1e-9)
    assert d["peak_time_s"] == pytest.approx(w1["peak_normal_time_s"])
    # the maximum along the wall and over time is at least the mean at the peak
    assert d["max_force_per_metre_N_m"] >= d["mean_force_per_metre_at_peak_N_m"] * (1 - 1e-12)
    assert 0.0 <= d["max_force_per_metre_at_s_m"] <= 2.0
    # the upslope wall: no design value
    assert not w2["reached"] and w2["design"]["design"] == "not reached" and "peak_normal_N" not in w2
    from onset.cli.simulate import describe_wall

    assert describe_wall(w2) == "not reached by the flow"
    assert describe_wall(w1).startswith("peak normal force")


def test_an_outflow_below_the_threshold_is_a_number_not_a_warning():
    from dynamics.outflow import OUTFLOW_WARNING_FRACTION
    from onset.cli.simulate import outflow_line

    seg = {"mass_kg": 1.0, "first_time_s": 0.1, "outward_normal": [1.0, 0.0], "x1_m": [5.0, 5.0], "x2_m": [0.0, 1.0]}
    base = {"mass_left_domain": True, "first_time_s": 0.1, "segments": [seg], "warning_threshold_fraction": 1e-6}
    tiny = outflow_line({**base, "mass_kg": 5.7e-10, "fraction": 5.7e-16, "warning": False})
    assert "WARNING" not in tiny and "5.7e-10 kg" in tiny and "0.0001 %" in tiny
    big = outflow_line({**base, "mass_kg": 10.0, "fraction": 1e-3, "warning": True})
    assert big.startswith("outflow       : WARNING 10 kg (0.1 %)")
    assert OUTFLOW_WARNING_FRACTION == 1e-6


def test_the_envelopes_say_where_they_peak(wall_run):
    from onset.fem.georef import sample_at

    setup, rec, report, _ = wall_run
    env, where = report["envelopes"], report["envelopes"]["where"]
    p = np.array([[where["max_thickness"]["x1_m"], where["max_thickness"]["x2_m"]]])
    assert sample_at(setup.mesh, rec.envelopes.max_thickness, p)[0] == pytest.approx(env["max_thickness_m"])
    q = np.array([[where["max_speed"]["x1_m"], where["max_speed"]["x2_m"]]])
    assert sample_at(setup.mesh, rec.envelopes.max_speed, q)[0] == pytest.approx(env["max_speed_m_s"])
