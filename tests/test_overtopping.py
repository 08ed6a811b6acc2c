"""Walls with a height (dynamics.overtopping): a wall far above the flow is a full wall and a wall of
height 0 is no wall (the same runs to round-off); the volume reported over the crest of a lower wall
is what the downstream side gained (mass balance of the two sides) and converges with the mesh;
bad heights and a wall with a height on the boundary are refused in one line."""

from __future__ import annotations

import dataclasses as dc
from pathlib import Path

import numpy as np
import pytest
from conftest import make_problem

from dynamics.driver import plan_run, run_flow
from dynamics.simulate import setup_flow, simulate
from onset import Thickness, Wall
from onset.model import DynamicsSettings, ProblemError, VelocitySettings, load_problem

SHEET = Thickness("expression", expression="heaviside(x - 1) * heaviside(5 - x)")  # 1 m on 1 < x1 < 5
X_WALL = 6.0


def _strip(height, mesh_size=0.2, t_end=1.0, dim=1, barrier=True, order=1):
    """A 1 m sheet released on 1 < x1 < 5 m of a 12 m slope (20 degrees, Bingham 200 Pa), closed
    upslope (a full wall at x1 = 0), a wall of ``height`` at x1 = 6 m (None: a full wall; absent
    without ``barrier``), open downslope; dim = 2: a 2 m wide strip with full side walls."""
    if dim == 1:
        walls = [Wall((0.0, 0.0), (0.0, 0.0))]
        if barrier:
            walls.append(Wall((X_WALL, 0.0), (X_WALL, 0.0), height=height))
        pb = make_problem(length=12.0, mesh_size=mesh_size, basal=0.1, yield_stress=200.0, thickness=SHEET, walls=walls)
    else:
        walls = [Wall((0.0, 0.0), (0.0, 2.0)), Wall((0.0, 0.0), (12.0, 0.0)), Wall((0.0, 2.0), (12.0, 2.0))]
        if barrier:
            walls.append(Wall((X_WALL, 0.0), (X_WALL, 2.0), height=height))
        pb = make_problem(
            "rectangle", length=12.0, width=2.0, mesh_size=mesh_size, basal=0.1, yield_stress=200.0, thickness=SHEET
        )
        pb = dc.replace(pb, walls=tuple(walls))
    settings = DynamicsSettings(
        t_end=t_end, order=order, velocity=VelocitySettings(tolerance=1e-6, max_iterations=20000)
    )
    return dc.replace(pb, dynamics=settings)


def _downstream_volume(setup, h):
    xc = setup.mesh.p[0][setup.mesh.t].mean(axis=0)
    down = xc > X_WALL
    return float(np.sum(h[down] * setup.ops.area[down])), float(np.sum(h[~down] * setup.ops.area[~down]))


def _run(pb, mesh=None):
    fr = run_flow(plan_run(pb, mesh=mesh), final_factor=False)
    return fr, fr.summary["walls"]["per_wall"][-1].get("overtopping")


def test_a_wall_far_above_the_flow_is_a_full_wall():
    """H = 5 m over a 1 m sheet: the run is the full wall's to round-off, and the wall says it was
    not overtopped (volume exactly 0)."""
    high, o = _run(_strip(5.0))
    full, _ = _run(_strip(None))
    np.testing.assert_allclose(high.result.state.h, full.result.state.h, rtol=0, atol=1e-12)
    np.testing.assert_allclose(high.result.state.u, full.result.state.u, rtol=0, atol=1e-12)
    assert o["overtopped"] is False and o["volume_m3"] == 0.0 and o["overtopping"] == "not overtopped"
    assert _downstream_volume(high.setup, high.result.state.h)[0] == 0.0
    from onset.cli.simulate import describe_overtopping

    assert describe_overtopping(o) == "height 5 m: not overtopped"


@pytest.mark.parametrize("dim", [1, 2])
def test_a_wall_of_height_zero_is_no_wall(dim):
    """H = 0 on the same mesh as the run without the wall: the same thickness and velocity to
    round-off; the volume over the crest is everything that got past x1 = 6 m."""
    pb = _strip(0.0, mesh_size=0.2 if dim == 1 else 0.5, t_end=1.0 if dim == 1 else 0.6, dim=dim)
    mesh = setup_flow(pb).mesh
    zero, o = _run(pb, mesh)
    none = simulate(dc.replace(pb, walls=pb.walls[:-1]), mesh=mesh, final_factor=False)
    np.testing.assert_allclose(zero.result.state.h, none.state.h, rtol=0, atol=1e-12)
    np.testing.assert_allclose(zero.result.state.u, none.state.u, rtol=0, atol=1e-10)
    down = _downstream_volume(zero.setup, zero.result.state.h)[0] + zero.summary["mass_outflow"] / 1000.0
    assert o["overtopped"] and o["volume_m3"] == pytest.approx(down, rel=1e-10)


@pytest.mark.parametrize("dim", [1, 2])
def test_the_volume_over_a_lower_wall_is_what_the_downstream_side_gained(dim):
    """H = 0.3 m against a 1 m sheet: the reported volume over the crest (summed from the fluxes
    across the wall's facets) equals the volume found downstream of the wall at the end plus what
    left the domain there (computed from the final cells), and the upstream side lost exactly it;
    the wall held part of the sheet (it is not the run without the wall), h >= 0."""
    pb = _strip(0.3, mesh_size=0.2 if dim == 1 else 0.5, t_end=2.0 if dim == 1 else 1.0, dim=dim)
    fr, o = _run(pb)
    st, setup = fr.result.state, fr.setup
    width = 1.0 if dim == 1 else 2.0
    down, up = _downstream_volume(setup, st.h)
    out = fr.summary["mass_outflow"] / 1000.0
    released = 4.0 * width
    assert o["overtopped"] and o["against_normal_m3"] == 0.0
    assert o["volume_m3"] == pytest.approx(down + out, rel=1e-10)
    assert up == pytest.approx(released - o["volume_m3"], rel=1e-10)
    assert 0.1 * released < o["volume_m3"] < 0.9 * released  # held in part, passed in part
    assert o["mass_kg"] == pytest.approx(1000.0 * o["volume_m3"], rel=1e-12)
    assert 0.0 < o["first_time_s"] < 0.5 and st.h.min() >= 0.0
    if dim == 2:  # the run-out beyond the wall: over its crest, so the path is not longer than straight
        rn = fr.summary["runout"]
        assert rn["travel_path_m"] == pytest.approx(rn["travel_m"], rel=1e-9)
        return
    none = simulate(dc.replace(pb, walls=pb.walls[:-1]), final_factor=False)
    assert _downstream_volume(none.setup, none.state.h)[0] + none.summary["mass_outflow"] / 1000.0 > o["volume_m3"]


@pytest.mark.slow
def test_the_volume_over_the_crest_converges_with_the_mesh():
    """1D, H = 0.3 m, mesh 0.2, 0.1, 0.05 m: the overtopped volume's successive differences shrink
    (measured 2.5233, 2.5414, 2.5520 m2: differences 0.018, 0.011), each run's mass balance exact."""
    vols = []
    for size in (0.2, 0.1, 0.05):
        fr, o = _run(_strip(0.3, mesh_size=size, t_end=2.0))
        down = _downstream_volume(fr.setup, fr.result.state.h)[0] + fr.summary["mass_outflow"] / 1000.0
        assert o["volume_m3"] == pytest.approx(down, rel=1e-10)
        vols.append(o["volume_m3"])
    d1, d2 = abs(vols[1] - vols[0]), abs(vols[2] - vols[1])
    assert d2 < 0.8 * d1 and d2 < 0.01 * vols[2]


def test_a_wall_with_a_height_on_the_boundary_is_refused():
    pb = _strip(0.5)
    pb = dc.replace(pb, walls=(Wall((0.0, 0.0), (0.0, 0.0), height=0.5),))
    with pytest.raises(ProblemError, match=r"^walls\[0\]\.height: a wall with a height must lie inside the domain"):
        setup_flow(pb)


STRIP_TOML = """
[slope]
angle = 20.0
[material]
law = "bingham"
density = 1000.0
yield_stress = 200.0
viscosity = 10.0
[base]
friction = 0.1
[domain]
shape = "interval"
length = 12.0
mesh_size = 0.5
[thickness]
kind = "uniform"
value = 1.0
[[walls]]
position = 6.0
height = HEIGHT
[dynamics]
t_end = 0.5
"""


def test_a_negative_height_is_one_line_naming_the_key_exit_2(tmp_path, capsys, monkeypatch):
    from onset.cli import main

    path = tmp_path / "neg.toml"
    path.write_text(STRIP_TOML.replace("HEIGHT", "-0.5"))
    with pytest.raises(ProblemError, match=r"^walls\[0\]\.height: must be in \[0.0, 10000000.0\], got -0.5$"):
        load_problem(path)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "flow"
    assert main(["simulate", str(path), "--out", str(out), "--no-progress"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "walls[0].height" in lines[0] and "-0.5" in lines[0]
    assert not out.exists()


def test_the_report_refuses_a_flow_state_above_a_wall_s_crest(tmp_path, capsys, monkeypatch):
    """A 1 m layer overtops a 0.3 m wall; `onset report --state` of the run (values on the mesh,
    which no sampling along the wall sees) is refused in one line (exit 2): the factor would take
    the wall as holding the whole layer. The run's summary and terminal say it was overtopped."""
    from onset.cli import main

    path = tmp_path / "low.toml"
    path.write_text(STRIP_TOML.replace("HEIGHT", "0.3"))
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", str(path), "--out", "flow", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "height 0.3 m: overtopped from t = " in printed and "m3 per m of width (" in printed
    assert main(["report", str(path), "--state", "flow", "--out", "rep", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and err[0].startswith("onset: error: walls[0].height: the layer is ")
        and "above its height 0.3 m" in err[0]
    )
    assert not (tmp_path / "rep").exists()


@pytest.mark.slow
def test_on_a_bed_the_crest_is_normal_to_the_bed():
    """The 30 deg plane given as a bed over the horizontal (fall line at 35 deg to the mesh, J =
    1 / cos 30 deg), a 1 m dam break against a 0.2 m wall: the volume over the crest and the final
    thickness are the plane run's to the solver's tolerance (the transport carries J h on a bed: its
    crest is J H, not H)."""
    from test_bed_dynamics import PHI, _as_bed, _dam_break

    from dynamics.simulate import initial_state

    problem = _dam_break(1, t_end=0.8)
    mesh, bed_problem, bed_mesh, A = _as_bed(problem, PHI)
    wall = Wall((6.0, 0.0), (6.0, 1.0), height=0.2)
    ends = (A @ np.array([wall.start, wall.end]).T).T
    problem = dc.replace(problem, walls=(wall,))
    bed_problem = dc.replace(bed_problem, walls=(Wall(tuple(ends[0]), tuple(ends[1]), height=0.2),))
    plane = run_flow(plan_run(problem, mesh=mesh), final_factor=False)
    setup = setup_flow(bed_problem, bed_mesh)
    h0 = plane.setup.discretisation.layer.h_mean
    bed = run_flow(plan_run(bed_problem, mesh=bed_mesh, h0=initial_state(setup, h0).h), final_factor=False)
    o_plane = plane.summary["walls"]["per_wall"][0]["overtopping"]
    o_bed = bed.summary["walls"]["per_wall"][0]["overtopping"]
    assert 1e-3 < o_plane["volume_m3"] < 0.5  # overtopped, in part
    assert o_bed["volume_m3"] == pytest.approx(o_plane["volume_m3"], rel=1e-6)
    assert np.max(np.abs(bed.result.state.h - plane.result.state.h)) < 1e-7


LOW_WALL_2D = """
[slope]
angle = 20.0
[material]
law = "bingham"
density = 1000.0
yield_stress = 200.0
[base]
friction = 0.1
[domain]
shape = "rectangle"
length = 8.0
width = 2.0
mesh_size = 0.5
[thickness]
kind = "dome"
center = [4.0, 1.0]
radius = 3.0
height = 1.0
[[walls]]
segment = [[6.0, 0.0], [6.0, 2.0]]
height = 0.5
"""


@pytest.mark.parametrize("command", ["report", "dvds"])
def test_the_onset_commands_refuse_a_wall_lower_than_the_layer(tmp_path, capsys, monkeypatch, command):
    """A 1 m dome whose flank is 1 - 4/9 = 0.56 m thick at x1 = 6 m (0.5 m wall): refused by both
    onset commands in one line naming the wall, exit 2, nothing written; at 0.8 m accepted by the
    check (the cells meeting the wall reach x1 = 5.5 m, where the dome is 1 - 1.5^2/9 = 0.75 m)."""
    from onset.cli import main
    from onset.fem.wall_heights import check_wall_heights

    path = tmp_path / "low.toml"
    path.write_text(LOW_WALL_2D)
    monkeypatch.chdir(tmp_path)
    assert main([command, str(path), "--out", "rep"] + (["--no-progress"] if command == "report" else [])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "walls[0].height: the layer is " in err[0] and "above its height 0.5 m" in err[0]
    assert not (tmp_path / "rep").exists()
    high = load_problem(path)
    check_wall_heights(dc.replace(high, walls=(dc.replace(high.walls[0], height=0.8),)))


@pytest.mark.slow
def test_the_shipped_example_overtops_its_wall_and_arrests():
    """examples/overtopped_wall.toml (the dome above a 0.15 m wall across its path, order 2; about
    50 s): the wall is overtopped, downslope only; the volume over the crest is at most the volume
    beyond x1 = 7 m at the end (what crossed the crest and what came round the wall's ends); the mass
    is conserved and the deposit stands (its P1 factor >= 1)."""
    root = Path(__file__).resolve().parents[1]
    fr = run_flow(plan_run(load_problem(root / "examples" / "overtopped_wall.toml")))
    s = fr.summary
    o = s["walls"]["per_wall"][0]["overtopping"]
    setup, h = fr.setup, fr.result.state.h
    xc = setup.mesh.p[:, setup.mesh.t].mean(axis=1)
    beyond = xc[0] > X_WALL
    rho = setup.law.density
    assert o["overtopped"] and o["against_normal_m3"] < 1e-3 * o["volume_m3"]
    assert o["volume_m3"] <= float(np.sum(h[beyond] * setup.ops.area[beyond])) * (1 + 1e-12)
    assert abs(s["mass_balance_error"]) <= 1e-10 * s["mass_initial"] and s["mass_outflow"] == 0.0
    assert s["stop_reason"] == "arrested" and s["final_safety_factor"] >= 1.0
    assert o["mass_kg"] == pytest.approx(rho * o["volume_m3"], rel=1e-12)


def test_a_sweep_point_above_a_crest_is_not_decided():
    """A sweep of a uniform layer 0.3 m and 1 m thick against a 0.5 m wall (1D, P1): the thin
    point has its factor, the thick one none (verdict "not decided", the wall named in ``error``):
    its factor would take the wall as holding the whole metre."""
    from onset.sweeps import Sweep
    from onset.sweeps.runner import run_sweep

    pb = make_problem(length=10.0, mesh_size=0.5, walls=(Wall((5.0, 0.0), (5.0, 0.0), height=0.5),))
    df = run_sweep(Sweep(problem=pb, method="p1", grid=(("thickness.value", (0.3, 1.0)),)), workers=0)
    thin, thick = df.sort_values("thickness.value").to_dict("records")
    assert np.isfinite(thin["factor"]) and thin["error"] == ""
    assert not np.isfinite(thick["factor"]) and thick["verdict"] == "not decided"
    assert "walls[0].height: the layer is 1 m thick at the wall, above its height 0.5 m" in thick["error"]


def _resting_layer(height, t_end=0.3):
    """A 1 m layer on 0 < x1 < 6 m (20 degrees, Bingham 4.5 kPa) between a full wall at x1 = 0 and a
    wall of ``height`` at x1 = 6 m (None: full): P1 factor 1.20 with both walls, 0.59 without the
    second, so the layer rests exactly behind a full wall and flows where the wall lets it go."""
    th = Thickness("expression", expression="heaviside(6 - x)")
    walls = [Wall((0.0, 0.0), (0.0, 0.0)), Wall((X_WALL, 0.0), (X_WALL, 0.0), height=height)]
    pb = make_problem(length=12.0, mesh_size=0.2, basal=0.1, yield_stress=4500.0, thickness=th, walls=walls)
    settings = DynamicsSettings(t_end=t_end, velocity=VelocitySettings(tolerance=1e-6, max_iterations=20000))
    return dc.replace(pb, dynamics=settings)


def test_an_excess_over_the_crest_thinner_than_the_dry_threshold_is_held():
    """A layer resting at h = H + d / 2 at the wall (d the dry threshold) is held as by a full wall:
    the same run to round-off, at rest, nothing over the crest. (Released, the wall nodes saw no wall
    and their velocity grew without bound while the transport passed only the d / 2 excess.) An
    excess of 2 d is material: the wall nodes are freed and the layer goes over."""
    d = DynamicsSettings().dry_threshold
    full, _ = _run(_resting_layer(None))
    held, o = _run(_resting_layer(1.0 - 0.5 * d))
    np.testing.assert_allclose(held.result.state.h, full.result.state.h, rtol=0, atol=1e-12)
    assert np.abs(held.result.state.u).max() == 0.0 and o["volume_m3"] == 0.0
    over, o2 = _run(_resting_layer(1.0 - 2.0 * d))
    assert o2["overtopped"] and np.abs(over.result.state.u).max() > 0.1
