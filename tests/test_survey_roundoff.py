"""Scattered survey points: the Delaunay interpolant of non-negative data is never negative, even
where the barycentric weights' round-off makes the raw combination -1e-17 (a thinning rim of zeros)."""

from __future__ import annotations

import numpy as np
from conftest import write_lobe

from onset.model import Thickness
from onset.model.survey import read_points, scattered_linear
from onset.model.thickness import thickness_from_spec


def _lobe_points_csv(tmp_path):
    """The rough lobe of ``conftest.write_lobe`` as points: every grid cell with data, south row first."""
    lines = write_lobe(tmp_path / "lobe.asc").read_text().splitlines()
    head = {ln.split()[0]: float(ln.split()[1]) for ln in lines[:6]}
    vals = np.array([[float(v) for v in ln.split()] for ln in lines[6:]])[::-1]
    ny, nx = vals.shape
    X, Y = np.meshgrid(head["xllcorner"] + np.arange(nx) + 0.5, head["yllcorner"] + np.arange(ny) + 0.5)
    keep = vals != head["NODATA_value"]
    path = tmp_path / "lobe.csv"
    np.savetxt(path, np.c_[X[keep], Y[keep], vals[keep]], delimiter=",", header="x,y,h", comments="")
    return path


def _points_on_zero_edges(xy, h, tri, per_edge=50, seed=0):
    """Points on the Delaunay edges that join two zero samples beside a positive one (where the
    positive vertex's barycentric weight is a round-off of 0)."""
    rng = np.random.default_rng(seed)
    out = []
    for s in tri.simplices:
        for k in range(3):
            a, b, c = s[k], s[(k + 1) % 3], s[(k + 2) % 3]
            if h[a] == 0 and h[b] == 0 and h[c] > 0:
                t = rng.uniform(0.0, 1.0, per_edge)[:, None]
                out.append(xy[a] + t * (xy[b] - xy[a]))
    return np.concatenate(out)


def test_interpolant_is_zero_where_the_barycentric_round_off_is_negative(tmp_path):
    from scipy.interpolate import LinearNDInterpolator

    pts = read_points(_lobe_points_csv(tmp_path))
    raw = LinearNDInterpolator(pts.xy, pts.h, fill_value=np.nan)
    q = _points_on_zero_edges(pts.xy, pts.h, raw.tri)
    r = raw(q)
    assert np.nanmin(r) < 0.0, "the data must contain the round-off case the test is about"
    val, missing = scattered_linear(pts, q[:, 0], q[:, 1])
    assert not missing.any() and np.all(val >= 0.0)
    assert np.array_equal(val, np.maximum(r, 0.0))
    th = thickness_from_spec(Thickness("points", file=str(tmp_path / "lobe.csv"), outside="zero"))
    assert th(q).min() == 0.0  # accepted as a thickness (it was "negative on the domain")
