"""The thin front of a Coulomb dam break (Mangeney et al. 2000: a 30-degree plane, mu_f = 0.55 just
below tan(theta), h0 = 1 m, t = 1 s) in 1D and on the centre line of a 2D block wide in y with
free lateral edges (``dynamics.exact.block_dam_break_problem``): the 1 cm level of the project's
front (the P1 interpolant of the cell thickness, ``dynamics.front``) against the exact fan.

The lag of that level is made in the first steps after the dam opens, while the fan is narrower
than a few cells (docs/dynamics_scheme.md, "The thin front of a dam break"); it decreases as the
mesh is refined, slowly while the mesh size is above about a hundredth of the distance the front
travels (6 m here), at rates 1.4 to 1.7 below, and settles at about two cells. The 2D front on
the centre line is the 1D one."""

from __future__ import annotations

import math

import pytest

from dynamics.exact import block_dam_break_problem, centre_line_fronts, dam_break_problem, dam_position
from dynamics.simulate import simulate

ANGLE, FRICTION, T_END, LEVEL = 30.0, 0.55, 1.0, 1e-2
KEY = f"front_{LEVEL:g}"


def _checked(res):
    s = res.summary
    assert abs(s["mass_balance_error"]) <= 1e-12 * s["mass_initial"] and s["min_thickness"] >= 0.0
    return res


def _front_1d(dx: float) -> dict:
    res = _checked(simulate(dam_break_problem(dx, ANGLE, FRICTION, T_END, 2), final_factor=False))
    return centre_line_fronts(res, dam_position(T_END), (LEVEL,))


def _front_2d(dx: float, **kw) -> dict:
    problem, dam = block_dam_break_problem(dx, ANGLE, FRICTION, T_END, 2, **kw)
    return centre_line_fronts(_checked(simulate(problem, final_factor=False)), dam, (LEVEL,))


def _rates(fronts):
    return [math.log(abs(a[KEY] / b[KEY])) / math.log(a["cell"] / b["cell"]) for a, b in zip(fronts[:-1], fronts[1:])]


def test_block_centre_line_front_is_the_1d_front():
    """On the 0.6 m mesh the 1 cm front on y = 0 of the 2D block (half-width 1.2 m) and of a
    block twice as wide is the 1D run's to a quarter of a cell (measured: -1.184 and -1.070 m
    against -1.183 m; the lag itself is about two cells): neither the 2D transport nor the
    lateral edges make the lag, which is a resolution effect (the slow 1D test below)."""
    one = _front_1d(0.6)
    assert one[KEY] < -1.0 * one["cell"]  # the coarse mesh's lag the issue saw
    for half_width in (None, 2.4):
        two = _front_2d(0.6, half_width=half_width)
        assert two[KEY] == pytest.approx(one[KEY], abs=0.25 * two["cell"])


@pytest.mark.slow
def test_thin_front_converges_1d():
    """0.15 / 0.075 / 0.0375 m: the 1 cm lag -0.586 / -0.229 / -0.072 m (rates 1.36, 1.67; 3.9,
    3.1 and 1.9 cells). On 0.01875 m it is 2.3 cells: the lag settles at about two cells, so
    the front converges at first order from there on."""
    fronts = [_front_1d(dx) for dx in (0.15, 0.075, 0.0375)]
    assert all(f[KEY] < 0.0 for f in fronts)
    assert min(_rates(fronts)) > 1.2
    assert abs(fronts[-1][KEY]) < 2.5 * fronts[-1]["cell"]


@pytest.mark.slow
def test_thin_front_converges_2d():
    """The block on 0.6 / 0.3 / 0.15 m: the 1 cm lag on y = 0 -1.184 / -0.942 / -0.522 m (rates
    0.33 and 0.85: the slow pre-asymptotic regime, the 1D run's -1.183 / -0.951 / -0.586 m),
    each within half a cell of the 1D run on the same mesh size."""
    sizes = (0.6, 0.3, 0.15)
    fronts = [_front_2d(dx) for dx in sizes]
    rates = _rates(fronts)
    assert rates[0] > 0.2 and rates[1] > 0.6
    for f, dx in zip(fronts, sizes):
        assert f[KEY] == pytest.approx(_front_1d(dx)[KEY], abs=0.5 * dx)
