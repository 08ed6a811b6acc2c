"""Figures that can be wrong: a site's figure is a map whose axes are E and N in metres and whose
data sit where the site transform puts them; the colour scale is linear or logarithmic by the
data's range and says so; a dashed outline is drawn as joined dashed lines; the scale bar has a
round length; sweep axes carry units."""

from __future__ import annotations

import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402

import onset  # noqa: E402
from onset.reports.colour_scale import choose_scale  # noqa: E402
from onset.reports.key_labels import key_label, key_unit  # noqa: E402
from onset.reports.map_frame import nice_length  # noqa: E402
from onset.reports.mechanism import plot_mechanism  # noqa: E402
from onset.reports.plan_view import draw_dashed, polylines  # noqa: E402

AZIMUTH, THETA, E0, N0 = 150.0, 30.0, 612400.0, 5112300.0
LENGTH, WIDTH = 12.0, 6.0

PROBLEM = f"""
[site]
azimuth = {AZIMUTH}
origin = [{E0}, {N0}]
crs = "EPSG:32632"
[slope]
angle = {THETA}
[material]
law = "bingham"
density = 1000.0
yield_stress = 1500.0
[base]
friction = 0.3
[domain]
shape = "rectangle"
length = {LENGTH}
width = {WIDTH}
mesh_size = 1.5
[thickness]
kind = "uniform"
value = 1.0
[[walls]]
segment = [[{E0 + 5.0}, {N0 - 8.0}], [{E0 + 9.0}, {N0 - 6.0}]]
"""


def map_point(x1: float, x2: float) -> tuple[float, float]:
    """The site transform written out: x1 along the azimuth (clockwise from north), shortened by
    cos(theta) on the map; x2 a quarter turn counter-clockwise from it."""
    a, c = math.radians(AZIMUTH), math.cos(math.radians(THETA))
    return (E0 + x1 * c * math.sin(a) - x2 * math.cos(a), N0 + x1 * c * math.cos(a) + x2 * math.sin(a))


def mechanism_figure(tmp_path, text: str):
    """The figure plot_mechanism saves for the problem ``text`` (a p1 solve), captured at its
    savefig (the function closes it afterwards)."""
    figs = []
    original = Figure.savefig

    def keep(self, *args, **kw):
        figs.append(self)
        return original(self, *args, **kw)

    (tmp_path / "p.toml").write_text(text, encoding="utf-8")
    problem = onset.load_problem(tmp_path / "p.toml")
    result = onset.safety_factor(problem, "p1")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Figure, "savefig", keep)
        plot_mechanism(result, problem, tmp_path / "mechanism.png")
    assert (tmp_path / "mechanism.png").stat().st_size > 0
    return figs[-1]


@pytest.fixture(scope="module")
def site_map(tmp_path_factory):
    return mechanism_figure(tmp_path_factory.mktemp("site"), PROBLEM).axes[0]


def test_site_figure_is_a_map_in_easting_and_northing(site_map):
    ax = site_map
    assert ax.get_xlabel() == "easting E (m)" and ax.get_ylabel() == "northing N (m)"
    corners = np.array([map_point(x1, x2) for x1, x2 in ((0, 0), (LENGTH, 0), (LENGTH, WIDTH), (0, WIDTH))])
    (w, s), (e, n) = corners.min(axis=0), corners.max(axis=0)
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    span = max(e - w, n - s)
    # the view holds the domain's map corners, with at most a small margin
    assert x0 <= w < x0 + 0.05 * span and x1 - 0.05 * span < e <= x1
    assert y0 <= s < y0 + 0.05 * span and y1 - 0.05 * span < n <= y1
    # the thickness is drawn on the mesh's nodes in map coordinates: the domain's corners are nodes
    from matplotlib.collections import PolyCollection

    cells = next(c for c in ax.collections if isinstance(c, PolyCollection))  # the tripcolor
    nodes = np.concatenate([p.vertices for p in cells.get_paths()])
    for corner in corners:
        assert np.min(np.linalg.norm(nodes - corner, axis=1)) < 1e-6
    # the wall is drawn where the file put it (map coordinates)
    wall = [ln for ln in ax.lines if len(ln.get_xdata()) == 2 and ln.get_linewidth() >= 2.0]
    assert any(np.allclose(ln.get_xydata(), [[E0 + 5.0, N0 - 8.0], [E0 + 9.0, N0 - 6.0]], atol=1e-6) for ln in wall)


def test_site_figure_has_scale_bar_and_north_arrow(site_map):
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    ax = site_map
    bars = [a for a in ax.artists if isinstance(a, AnchoredSizeBar)]
    assert len(bars) == 1
    label = bars[0].txt_label.get_text()
    length = float(label.split()[0])
    assert label.endswith(" m") and length == nice_length(ax.get_xlim()[1] - ax.get_xlim()[0])
    assert any(t.get_text() == "N" for t in ax.texts)  # the north arrow
    assert any(t.get_text() == "downslope" for t in ax.texts)


def test_slope_frame_without_a_site(tmp_path):
    text = PROBLEM.split("[slope]", 1)[1].split("[[walls]]")[0]
    ax = mechanism_figure(tmp_path, "[slope]" + text).axes[0]
    assert ax.get_xlabel().startswith("x1, downslope (m)") and ax.get_ylabel() == "x2, across (m)"
    assert ax.get_xlim() == pytest.approx((0.0, LENGTH)) and ax.get_ylim() == pytest.approx((0.0, WIDTH))


def test_scale_choice_by_range():
    rng = np.random.default_rng(1)
    # a pile-up at a wall over a layer 1.5 m thick: linear, from 0 to the top
    pile = np.concatenate([rng.uniform(1.4, 1.6, 900), np.linspace(1.6, 3.95, 100)])
    lin = choose_scale(pile, floor=1e-3)
    assert lin.kind == "linear" and lin.vmin == 0.0 and lin.vmax == pytest.approx(3.95)
    assert "linear scale" in lin.label("thickness h (m)")
    # the same pile-up at the end of a run-out covered by a thin film: log, clipped
    film = np.concatenate([rng.uniform(0.002, 0.02, 700), pile[:300]])
    log = choose_scale(film, floor=1e-3)
    assert log.kind == "log" and log.vmax == pytest.approx(1.6, rel=0.05)
    assert 1e-3 <= log.vmin <= 0.005 and log.vmin >= log.vmax * 1e-3
    assert "log scale, clipped below" in log.label("thickness h (m)")
    assert log.norm()(log.vmin / 10) == pytest.approx(0.0)  # clipped, not out of range
    # dry cells (at or below the floor) do not count
    assert choose_scale(np.r_[np.zeros(5000), pile], floor=1e-3).kind == "linear"
    assert choose_scale(np.zeros(10), floor=1e-3).kind == "linear"


def test_dashed_outline_is_joined():
    """A ring cut into 40 segments (given in random order and orientation) and an open chain of 5
    are two polylines; drawn dashed they are two dashed paths, not 45 solid-looking pieces."""
    import matplotlib.pyplot as plt

    t = np.linspace(0, 2 * np.pi, 41)
    ring = np.stack([np.cos(t), np.sin(t)], axis=1)
    segs = [np.array([ring[k], ring[k + 1]]) for k in range(40)]
    chain = [np.array([[3.0 + k, 0.0], [4.0 + k, 0.0]]) for k in range(5)]
    rng = np.random.default_rng(2)
    shuffled = [s[::-1] if rng.random() < 0.5 else s for s in segs + chain]
    shuffled = np.array([shuffled[k] for k in rng.permutation(len(shuffled))])
    lines = sorted(polylines(shuffled), key=len)
    assert [len(p) for p in lines] == [6, 41]
    assert np.allclose(lines[1][0], lines[1][-1])  # the ring closes
    assert np.allclose(sorted(lines[0][:, 0]), np.arange(3.0, 9.0))
    fig, ax = plt.subplots()
    coll = draw_dashed(ax, shuffled, colors="k")
    assert len(coll.get_paths()) == 2
    offset, pattern = coll.get_linestyle()[0]
    assert pattern is not None and len(pattern) >= 2  # dashes, not a solid line
    plt.close(fig)


def test_isolines_give_a_pile_up_its_metres():
    """On a log scale the thick part gets labelled lines at round levels: 1, 2, 3 m on a 3.95 m
    pile-up, at most four, all below the top."""
    from onset.reports.plan_view import isoline_levels

    assert np.allclose(isoline_levels(3.95), [1.0, 2.0, 3.0])
    assert np.allclose(isoline_levels(1.94), [0.5, 1.0, 1.5])
    for top in (0.0123, 0.3, 7.7, 180.0):
        lv = isoline_levels(top)
        assert 1 <= len(lv) <= 4 and lv.max() < top and np.allclose(np.diff(lv), lv[0])


def test_nice_lengths_and_key_units():
    assert nice_length(5.2) == 1.0 and nice_length(87.0) == 10.0 and nice_length(600.0) == 100.0
    assert nice_length(0.3) == pytest.approx(0.05)
    assert key_unit("slope.angle") == "degrees" and key_unit("material.yield_stress") == "Pa"
    assert key_unit("domain.width") == "m" and key_unit("base.friction") == "-"
    assert key_label("material.density") == "material.density: rho (kg/m3)"


def test_hillshade_is_lit_from_the_north_west():
    """The bed's hillshade: a slope facing north-west (towards the light) is brighter than one
    facing south-east, with the grid's rows stored from south to north."""
    import matplotlib.pyplot as plt

    from onset.model.survey import GridData
    from onset.reports.map_frame import draw_bed

    x, y = np.arange(0.5, 20.0), np.arange(0.5, 20.0)
    X, Y = np.meshgrid(x, y)
    brightness = []
    for z in (0.3 * (X - Y), 0.3 * (Y - X)):  # rising to the south-east (faces NW), to the north-west
        fig, ax = plt.subplots()
        draw_bed(ax, GridData("bed", x, y, z, (1.0, 1.0)), (0.0, 20.0, 0.0, 20.0))
        brightness.append(float(np.mean(ax.images[0].get_array())))
        assert ax.collections, "elevation contours drawn"
        plt.close(fig)
    assert brightness[0] > brightness[1] + 0.2
