"""The report's 'the walls change the factor by ...' line: a difference at the solvers' accuracy is
no change (it printed '-6.93e-08 %' for a wall the mechanism does not reach), a real one is printed."""

from onset.reports.wall_effects import SAME_FACTOR, WallComparison


def _line(with_walls: float, without: float) -> str:
    c = WallComparison(
        contacts=(), factor_with=with_walls, factor_without=without, verdict_without="flows", solved=True
    )
    return c.lines()[-1]


def test_round_off_is_no_change():
    line = _line(0.952209, 0.952209 * (1 + 7e-10))
    assert "do not change the factor" in line and "%" not in line
    assert "0.952209" in line


def test_a_real_change_is_printed():
    assert "by +10 %" in _line(1.1, 1.0)
    assert "by -1 %" in _line(0.99, 1.0)
    assert "%" in _line(1.0 + 3 * SAME_FACTOR, 1.0)  # just above the accuracy: a number
