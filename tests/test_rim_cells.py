"""Rim cells of a survey: the zero field of a wet cell caps the static bound, and splitting it lifts it.

Synthetic rasters of our own making (0.5 m grid, Bingham kappa0 = 2 kPa, rho = 1900, mu_f = 0.42 on
28 degrees): a lobe whose rim is a cliff (noise on it), a tapered rim, a wall across the toe, a wall
along an edge, a dome with a cliff. The cap of a wet cell whose polynomial field is zero is
min(tf / f, sqrt(3) kbar / pbar) at its largest thickness (onset.bounds.rim_cells); for this law
sqrt(3) kbar / pbar = 2 sqrt(3) kappa0 / (rho g cos(theta) h).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import make_problem

from onset import Thickness, Wall
from onset.bounds import bracket as bracket_module
from onset.bounds.bracket import bracket_factor
from onset.bounds.kinematic import p1_discontinuous_operators, p1_operators, solve_kinematic
from onset.bounds.rim_cells import limiting_rim_cells, rim_caps, stress_free_wet_cells
from onset.bounds.static import solve_static
from onset.bounds.static.stress_free import collapse_constant, stress_free_caps
from onset.fem import discretise
from onset.model.constitutive import membrane_yield_map

KAPPA0, RHO, MU_F, ANGLE = 2000.0, 1900.0, 0.42, 28.0
W_N = RHO * 9.81 * math.cos(math.radians(ANGLE))
LENGTH, WIDTH = 24.0, 14.0


def write_raster(path, kind: str, seed: int = 5):
    """An ESRI grid (0.5 m cells) of the survey ``kind``: "cliff", "tapered", "dome"."""
    rng = np.random.default_rng(seed)
    c = 0.5
    nx, ny = int(LENGTH / c) + 2, int(WIDTH / c) + 2
    X, Y = np.meshgrid(-c + c * (np.arange(nx) + 0.5), -c + c * (np.arange(ny) + 0.5))
    if kind == "dome":
        r2 = ((X - 12.0) ** 2 + (Y - 7.0) ** 2) / 5.5**2
        h = 1.3 * np.clip(1 - r2, 0, None) ** 0.25
    else:
        r2 = ((X - 11.0) / 9.0) ** 2 + ((Y - 7.0 - 0.8 * np.sin(X / 2.5)) / 5.0) ** 2
        p = 0.25 if kind == "cliff" else 1.6
        h = 1.4 * np.clip(1 - r2, 0, None) ** p + 0.3 * np.exp(-((X - 17) ** 2 + (Y - 6) ** 2) / 4) * (r2 < 1)
    h = np.where(r2 < 1, np.maximum(h * (1 + 0.06 * rng.standard_normal(h.shape)), 0.0), 0.0)
    rows = [" ".join(f"{v:.4f}" for v in r) for r in h[::-1]]
    header = f"ncols {nx}\nnrows {ny}\nxllcorner {-c}\nyllcorner {-c}\ncellsize {c}\nNODATA_value -9999\n"
    path.write_text(header + "\n".join(rows) + "\n")
    return path


CASES = {  # name: (raster, walls)
    "cliff rim with noise": ("cliff", ()),
    "tapered rim": ("tapered", ()),
    "wall across the toe": ("cliff", (((17.0, 1.0), (17.0, 11.0)),)),
    "wall along an edge": ("cliff", (((4.0, 2.5), (18.0, 2.5)),)),
    "dome with a cliff": ("dome", ()),
}


def survey_problem(tmp_path, case: str, mesh_size: float = 2.0):
    kind, walls = CASES[case]
    file = write_raster(tmp_path / f"{kind}.asc", kind)
    p = make_problem(
        shape="rectangle",
        length=LENGTH,
        width=WIDTH,
        angle=ANGLE,
        density=RHO,
        yield_stress=KAPPA0,
        basal=MU_F,
        mesh_size=mesh_size,
        thickness=Thickness("raster", file=str(file), outside="zero"),
    )
    return dataclasses.replace(p, walls=tuple(Wall(*w) for w in walls))


def test_cap_of_a_zero_field_is_the_yield_norm_of_the_pressure():
    """c kbar / pbar with c = 1 / |M I| (sqrt 3): S = 0 gives N' = lambda pbar I, whose yield norm is
    lambda pbar |M I|; checked against the yield map itself and the closed form for Bingham."""
    from onset.model import ShallowLaw

    law = ShallowLaw.from_problem(survey_problem_law())
    h = np.array([0.1, 0.4, 0.7, 1.3])
    caps = stress_free_caps(law, h, collapse_constant(2))
    norm_I = np.linalg.norm(membrane_yield_map(2) @ np.array([1.0, 1.0, 0.0]))
    yield_cap = law.shallow_yield_limit(h) / (law.depth_integrated_pressure(h) * norm_I)
    basal = MU_F / math.tan(math.radians(ANGLE))
    np.testing.assert_allclose(caps, np.minimum(yield_cap, basal), rtol=1e-12)
    np.testing.assert_allclose(caps, np.minimum(2 * math.sqrt(3) * KAPPA0 / (W_N * h), basal), rtol=1e-9)


def survey_problem_law():
    return make_problem(shape="rectangle", angle=ANGLE, density=RHO, yield_stress=KAPPA0, basal=MU_F)


@pytest.mark.parametrize("case", list(CASES))
def test_zero_field_rim_cells_cap_the_static_bound(tmp_path, case):
    """On the first mesh the certified bound is at most the smallest cap of its wet cells with a zero
    field (the cap is a consequence of the cones at those cells, not a fitted number), and below the
    P1 upper bound on a uniformly refined mesh."""
    p = survey_problem(tmp_path, case)
    disc = discretise(p)
    st = solve_static(disc.mesh, disc.thickness, disc.law, p.walls, degree=2, weight="none")
    zero = stress_free_wet_cells(st)
    assert zero.any()
    assert np.all(st.h_range[0][zero] == 0.0)  # only cells that touch dry ground get a zero field
    assert st.factor <= rim_caps(disc, st).min() * (1 + 1e-7)
    fine = discretise(p, disc.mesh.refined(1))
    assert st.factor <= solve_kinematic(p1_operators(fine.mesh, fine.layer, p.walls)).factor


def _brackets(p, steps: int, monkeypatch, split_rims: bool):
    disc = discretise(p, skip_dry_walls=True)
    with monkeypatch.context() as mp:
        if not split_rims:
            mp.setattr(bracket_module, "limiting_rim_cells", lambda *a: np.zeros(0, dtype=int))
        return bracket_factor(
            p, disc, refine="adaptive", target_gap=1e-3, max_steps=steps, static_degree=2, static_weight="none"
        )


def _reference_upper(p, mesh):
    fine = discretise(p, mesh.refined(1))
    up = solve_kinematic(p1_operators(fine.mesh, fine.layer, p.walls)).factor
    dg = solve_kinematic(p1_discontinuous_operators(fine.mesh, fine.layer, p.walls)).factor
    return min(up, dg)


def _check_split_rims_lift_the_bound(tmp_path, case, monkeypatch, steps=3, compare=True):
    """(cap of the first mesh, lower bound with the rim cells split, without (None unless
    ``compare``), the smaller of the p1 and p1-discontinuous upper bounds on the final mesh refined)."""
    p = survey_problem(tmp_path, case)
    disc = discretise(p, skip_dry_walls=True)
    st0 = solve_static(disc.mesh, disc.thickness, disc.law, disc.walls, degree=2, weight="none")
    cap0 = float(rim_caps(disc, st0).min())
    with_split = _brackets(p, steps, monkeypatch, True)
    lo_with = with_split.best_bounds[0]
    lo_without = _brackets(p, steps, monkeypatch, False).best_bounds[0] if compare else None
    upper = _reference_upper(p, with_split.discretisation.mesh)
    print(case, f"cap0 {cap0:.5f} with {lo_with:.5f} without {lo_without} refined upper {upper:.5f}")
    assert lo_with <= upper and (lo_without is None or lo_without <= upper)
    return cap0, lo_with, lo_without, upper


def test_splitting_the_rim_cells_lifts_the_bound_past_their_cap(tmp_path, monkeypatch):
    """The cliff rim: two levels with the limiting rim cells split pass the first mesh's cap (the
    largest bound any field of that mesh can have) by 15 % of it, and stay below refined upper bounds."""
    cap0, lo_with, _, upper = _check_split_rims_lift_the_bound(
        tmp_path, "cliff rim with noise", monkeypatch, steps=2, compare=False
    )
    assert cap0 < 0.9 * upper  # the case is one where the rim limits the bound
    assert lo_with > 1.15 * cap0, (lo_with, cap0)


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_splitting_the_rim_cells_against_the_indicator_alone(tmp_path, monkeypatch, case):
    """Three levels with and without the rim cells split, on every survey. Where the first mesh's
    bound is within 10 % of its smallest rim cap (the rim limits it: the cliffs, the walls, the dome)
    the split lifts the bound past that cap by 5 % and above the indicator alone; where it is not (the
    tapered rim: its bound is limited elsewhere) the split costs nothing of the bound."""
    cap0, lo_with, lo_without, upper = _check_split_rims_lift_the_bound(tmp_path, case, monkeypatch)
    p = survey_problem(tmp_path, case)
    disc = discretise(p, skip_dry_walls=True)
    first = solve_static(disc.mesh, disc.thickness, disc.law, disc.walls, degree=2, weight="none").factor
    if first >= 0.9 * cap0:
        assert lo_with > 1.05 * cap0, (lo_with, cap0)
        assert lo_with > lo_without, (lo_with, lo_without)
    else:
        assert case == "tapered rim"
        assert lo_with >= lo_without * (1 - 1e-6), (lo_with, lo_without)


def test_no_rim_cell_is_forced_on_a_bed_or_without_a_field(tmp_path):
    p = survey_problem(tmp_path, "cliff rim with noise")
    disc = discretise(p)
    st = solve_static(disc.mesh, disc.thickness, disc.law, (), degree=1, weight="none")
    assert len(limiting_rim_cells(disc, dataclasses.replace(st, stress=None), 10.0)) == 0
    cells = limiting_rim_cells(disc, st, 10.0)
    assert np.all(np.diff(rim_caps(disc, st)[cells]) >= 0)  # smallest cap first


def _cut_at_the_wall(tmp_path):
    """The cliff survey with everything beyond x1 = 16.9 m removed: the whole lobe stands behind the
    wall across its toe (at x1 = 17 m), which holds it against sliding, so its factor is above
    mu_f / tan(theta) (with kappa0 = 4 kPa; P1 0.850 on 3394 cells)."""
    f = write_raster(tmp_path / "cliff.asc", "cliff")
    lines = f.read_text().splitlines()
    rows = np.array([[float(v) for v in r.split()] for r in lines[6:]])
    x = -0.5 + 0.5 * (np.arange(rows.shape[1]) + 0.5)
    rows[:, x > 16.9] = 0.0
    g = tmp_path / "cut.asc"
    g.write_text("\n".join(lines[:6]) + "\n" + "\n".join(" ".join(f"{v:.4f}" for v in r) for r in rows) + "\n")
    p = survey_problem(tmp_path, "wall across the toe")
    material = dataclasses.replace(p.material, yield_stress=4000.0)
    return dataclasses.replace(p, thickness=Thickness("raster", file=str(g), outside="zero"), material=material)


def test_refinement_stops_with_a_reason_when_the_rim_cap_holds_the_lower_bound(tmp_path):
    """Held by a wall on a slope steeper than its basal friction angle, the layer's certified bound
    with a polynomial field stops at mu_f / tan(theta): the cells straddling the rim carry S = 0 at
    every level, and basal friction alone holds their material. The bracket says so and stops
    instead of refining to its budget (before: 0.789905 at every level)."""
    p = _cut_at_the_wall(tmp_path)
    run = bracket_factor(
        p,
        discretise(p, skip_dry_walls=True),
        refine="adaptive",
        target_gap=1e-3,
        max_steps=8,
        static_degree=2,
        static_weight="none",
    )
    cap = MU_F / math.tan(math.radians(ANGLE))
    lower, upper = run.best_bounds
    assert len(run.history) < 8
    assert lower == pytest.approx(cap, rel=1e-6) and upper > 1.05 * cap
    assert "the limit of the cells straddling the layer's rim" in run.failure and f"{cap:.6g}" in run.failure
