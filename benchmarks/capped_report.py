"""The default bracket with the paper's basal threshold and with the strength cap, level by level.

    OMP_NUM_THREADS=1 python benchmarks/capped_report.py [--mesh 2] [--target 0.01] [--kind raster|points]
        [--cases plain,capped] [--out /tmp/rough_site]

On the rough surveyed lobe of ``benchmarks/rough_site.py`` (written into --out at --mesh m), runs
``safety_factor(problem, "bracket", refine="adaptive", target_gap=--target)`` for each case and
prints every level: cells, the static and the P1 solve's CPU seconds, the static solve's attempts
(a retry after a failed or unaccepted first attempt), the bounds and the gap; then each case's total
CPU seconds and the ratio capped / plain (CPU seconds: the machine may be shared). A case NAME-rows
is NAME with the friction rows of the static program divided by the largest tf alone (as before
they were divided by the driving force's scale too), the baseline of that change, in the same run.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [q for q in sys.path if os.path.abspath(q or ".") != HERE]
sys.path.insert(0, HERE)

import rough_site  # noqa: E402

import onset.bounds.bracket as bracket  # noqa: E402
import onset.bounds.static.polynomial as polynomial  # noqa: E402
from onset import load_problem, safety_factor  # noqa: E402

LOG: list[dict] = []


def _timed(name, fn):
    def wrapped(*a, **k):
        t0 = time.process_time()
        try:
            r = fn(*a, **k)
        except Exception:
            LOG.append(dict(side=name, cpu=time.process_time() - t0, attempts=None))
            raise
        st = r.status
        LOG.append(dict(side=name, cpu=time.process_time() - t0, attempts=None if st is None else st.attempts))
        return r

    return wrapped


def run_case(path: Path, target: float, driving_scale: bool = True):
    """(result, per-level rows, CPU seconds) of the adaptive bracket of one problem file."""
    LOG.clear()
    real = polynomial.degenerate_to_equalities
    if not driving_scale:

        def real_friction_floor(rows, scale, row_floor, *a, **k):  # the friction rows divided by tf_max alone
            return real(rows, scale, 1.0 if rows.kind == "friction" else row_floor, *a, **k)

        polynomial.degenerate_to_equalities = real_friction_floor
    t0 = time.process_time()
    try:
        r = safety_factor(load_problem(path), "bracket", refine="adaptive", target_gap=target)
    finally:
        polynomial.degenerate_to_equalities = real
    total = time.process_time() - t0
    static = [x for x in LOG if x["side"] == "static"]
    kin = [x for x in LOG if x["side"] == "p1"]
    rows = [(h, s, k) for h, s, k in zip(r.details["history"], static, kin)]
    return r, rows, total


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", type=float, default=2.0)
    ap.add_argument("--target", type=float, default=0.01)
    ap.add_argument("--kind", default="raster", choices=("raster", "points"))
    ap.add_argument("--cases", default="plain,capped")
    ap.add_argument("--out", default="/tmp/rough_site")
    a = ap.parse_args(argv)
    files = rough_site.make_site(Path(a.out), a.mesh)
    bracket.solve_static_with_fallback = _timed("static", bracket.solve_static_with_fallback)
    bracket.solve_kinematic = _timed("p1", bracket.solve_kinematic)
    totals = {}
    for case in a.cases.split(","):
        name = case.removesuffix("-rows")
        r, rows, total = run_case(
            files[name if a.kind == "raster" else f"{name}_points"], a.target, not case.endswith("-rows")
        )
        totals[case] = total
        print(f"{case}: mesh {a.mesh} m, {r.lower:.6f} <= lambda <= {r.upper:.6f}, {total:.1f} s CPU")
        print(f"  {'cells':>7} {'static s':>9} {'tries':>5} {'p1 s':>6} {'lower':>9} {'upper':>9} {'gap %':>6}")
        for h, s, k in rows:
            print(
                f"  {h['n_cells']:7d} {s['cpu']:9.1f} {s['attempts'] or 0:5d} {k['cpu']:6.1f} "
                f"{h['lower']:9.5f} {h['upper']:9.5f} {100 * h['gap']:6.2f}",
                flush=True,
            )
    for suffix in ("", "-rows"):
        if f"plain{suffix}" in totals and f"capped{suffix}" in totals:
            print(f"capped{suffix} / plain{suffix} CPU: {totals[f'capped{suffix}'] / totals[f'plain{suffix}']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
