"""The exact 1D factor on a bed of piecewise-constant slope against an independent P1 LP, and the
limit of a continuous projected velocity against it.

    OMP_NUM_THREADS=1 python benchmarks/bed_sheet_formula.py

Prints three markdown tables: (1) the formula against the P1 LP of tests/test_bed_sheet.py
(velocity continuous along the bed, nodes at the kinks) at 40..640 cells, relative errors and
observed rates; (2) the same cases with a continuous projected velocity (the kink jumps counted):
the 'projected' formula and the LP; (3) a smooth bed (inclination 40 -> 20 deg linearly over 10 m)
interpolated on m facets: the exact factor and the projected-velocity limit as m grows.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path[0] = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests")

import numpy as np  # noqa: E402
from test_bed_sheet import CASES, fe_factor, law, observed_rates, slope_profile  # noqa: E402

from onset.bounds.sheet_bed import BedProfile, bed_interval_factor  # noqa: E402

CELLS = (40, 80, 160, 320, 640)


def convergence(continuity: str) -> None:
    print(
        f"\n| case ({continuity}) | formula | mechanism | block | "
        + " | ".join(f"{n} cells" for n in CELLS)
        + " | rates |"
    )
    print("|---" * (5 + len(CELLS)) + "|")
    for name, (lw, prof, h, walls) in sorted(CASES.items()):
        r = bed_interval_factor(lw, h, prof, walls=walls, continuity=continuity)
        fe = [fe_factor(lw, h, prof, n, walls, continuity=continuity) for n in CELLS]
        err = np.array(fe) / r.factor - 1.0
        rates = " ".join(f"{q:.2f}" for q in observed_rates(err))
        errs = " | ".join(f"{e:+.2e}" for e in err)
        print(f"| {name} | {r.factor:.7f} | {r.mechanism} | [{r.a:.4g}, {r.b:.4g}] | {errs} | {rates} |")


def smooth_bed() -> None:
    lw = law(k0=0.0, mu=1.0, muf=0.4)
    h = lambda x: np.full_like(x, 1.0)  # noqa: E731
    fine = np.linspace(0.0, 10.0, 200001)
    mid = 0.5 * (fine[1:] + fine[:-1])
    b_fine = -np.concatenate([[0.0], np.cumsum(np.tan(np.radians(40.0 - 2.0 * mid)) * np.diff(fine))])
    print("\n| facets m | exact factor | mechanism | projected-velocity limit | relative excess |")
    print("|---|---|---|---|---|")
    for m in (5, 10, 20, 40, 80, 160):
        br = np.linspace(0.0, 10.0, m + 1)
        b = np.interp(br, fine, b_fine)
        prof = BedProfile(tuple(br), tuple(np.diff(b) / np.diff(br)), tuple(b))
        a = bed_interval_factor(lw, h, prof, n_samples=2001)
        p = bed_interval_factor(lw, h, prof, n_samples=2001, continuity="projected")
        print(f"| {m} | {a.factor:.7f} | {a.mechanism} | {p.factor:.7f} | {p.factor / a.factor - 1:+.3e} |")


def kinked_sliding() -> None:
    lw = law(k0=0.0, mu=1.0, muf=0.4)
    h = lambda x: np.full_like(x, 1.0)  # noqa: E731
    print("\n| kink (deg) | exact | projected | LP along the bed (80 cells) | LP projected (80 cells) |")
    print("|---|---|---|---|---|")
    for angles in ((40.0, 20.0), (20.0, 40.0), (35.0, 10.0)):
        prof = slope_profile(angles, [0, 5, 10])
        a = bed_interval_factor(lw, h, prof)
        p = bed_interval_factor(lw, h, prof, continuity="projected")
        fa, fp = fe_factor(lw, h, prof, 80), fe_factor(lw, h, prof, 80, continuity="projected")
        print(
            f"| {angles[0]:g} -> {angles[1]:g} | {a.factor:.7f} ({a.mechanism}) | {p.factor:.7f} ({p.mechanism}) "
            f"| {fa:.7f} | {fp:.7f} |"
        )


if __name__ == "__main__":
    convergence("bed")
    convergence("projected")
    kinked_sliding()
    smooth_bed()
