"""The default report with walls against the plain report of the same site, in one run.

    OMP_NUM_THREADS=1 python benchmarks/walls.py [--mesh-size 2.0] [--cases plain,toe,dry,crossing,...]

The site is a rough synthetic survey written to a temporary folder: a mud lobe on 28 degrees on a
1 m ESRI grid (60 m x 36 m; a thinning rim, a kinked front and a toe bulge, 8 % noise, nodata in two
corners), a 10-vertex polygon domain, Bingham kappa0 = 2 kPa, rho = 1900 kg/m3, mu_f = 0.42. Cases:

  plain     no wall
  toe       a wall across the toe (20 m, the material touches part of it)
  dry       a wall on bare ground below the deposit (left out of the discrete problems)
  crossing  two walls crossing inside the deposit
  boundary  a wall from the domain's boundary into the deposit
  NAME+norim the case NAME without splitting the rim cells whose zero static field caps the
            lower bound (onset.bounds.rim_cells; the bracket before that rule)
  NAME+full the case NAME with the report's solve without the walls as a whole bracket on the final
            mesh (as before it was the upper bound alone where that proves flow): the ratio of the two
            rows is what that change saves

Each case runs ``onset report`` in-process (default bracket: adaptive, 1 % target gap), including
the report's solve without the walls. Prints per case: seconds and the ratio to ``plain``, levels,
cells, bounds, gap, and where the time went (meshing, assembly of the static and P1 problems, cvxpy
compilation, the solver, certification), per level with --levels.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [q for q in sys.path if os.path.abspath(q or ".") != HERE]

import numpy as np  # noqa: E402

DOMAIN = "[[0.0, 2.0], [14.0, -1.0], [40.0, 0.0], [55.0, 3.0], [60.0, 12.0], [59.0, 26.0], [50.0, 36.0], [30.0, 37.0], [12.0, 35.0], [1.0, 28.0]]"
WALLS = {
    "plain": [],
    "toe": [((42.0, 4.0), (42.0, 24.0))],
    "dry": [((54.0, 6.0), (54.0, 30.0))],
    "crossing": [((30.0, 6.0), (50.0, 30.0)), ((30.0, 30.0), (50.0, 6.0))],
    "boundary": [((40.0, 0.0), (40.0, 24.0))],
}


def write_survey(path: Path, seed: int = 7) -> None:
    rng = np.random.default_rng(seed)
    nx, ny, x0, y0 = 64, 40, -2.0, -2.0
    X, Y = np.meshgrid(x0 + np.arange(nx) + 0.5, y0 + np.arange(ny) + 0.5)
    r2 = ((X - 26) / 20) ** 2 + ((Y - 18 - 3 * np.sin(X / 6)) / 11) ** 2
    h = 1.5 * np.clip(1 - r2, 0, None) ** 0.8 + 0.35 * np.exp(-((X - 40) ** 2 + (Y - 14) ** 2) / 20)
    h = np.where(r2 < 1, np.maximum(h * (1 + 0.08 * rng.standard_normal(h.shape)), 0), 0.0)
    nodata = (X + Y < 8) | ((X > 58) & (Y > 30))
    rows = [" ".join("-9999" if n else f"{v:.3f}" for v, n in zip(r, m)) for r, m in zip(h[::-1], nodata[::-1])]
    header = f"ncols {nx}\nnrows {ny}\nxllcorner {x0}\nyllcorner {y0}\ncellsize 1.0\nNODATA_value -9999\n"
    path.write_text(header + "\n".join(rows) + "\n")


def write_problem(folder: Path, name: str, mesh_size: float) -> Path:
    text = f"""[slope]
angle = 28.0
[material]
law = "bingham"
density = 1900.0
yield_stress = 2000.0
viscosity = 50.0
[base]
friction = 0.42
[domain]
shape = "polygon"
mesh_size = {mesh_size}
vertices = {DOMAIN}
[thickness]
kind = "raster"
file = "lobe.asc"
outside = "zero"
"""
    for a, b in WALLS[name]:
        text += f"\n[[walls]]\nsegment = [[{a[0]}, {a[1]}], [{b[0]}, {b[1]}]]\n"
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


class Timer:
    """Seconds per (level, phase): wraps the functions where each phase happens."""

    def __init__(self):
        self.level, self.side = -1, "static"
        self.t = defaultdict(float)

    def add(self, phase, dt):
        self.t[(self.level, phase)] += dt

    def wrap(self, module, name, phase=None, on_call=None):
        real = getattr(module, name)

        def wrapped(*a, **kw):
            if on_call:
                on_call()
            t0 = time.perf_counter()
            try:
                return real(*a, **kw)
            finally:
                if phase:
                    self.add(phase if "{side}" not in phase else phase.format(side=self.side), time.perf_counter() - t0)

        setattr(module, name, wrapped)

    def install(self):
        import importlib

        br, prog, ss, conic, disc = (
            importlib.import_module(f"onset.{m}")
            for m in ("bounds.bracket", "bounds.static.program", "bounds.static.solve", "conic", "fem.discretise")
        )

        def next_level():
            self.level += 1

        def side(s):
            def f():
                self.side = s

            return f

        self.wrap(br, "solve_pair", on_call=next_level)
        self.wrap(br, "solve_static_with_fallback", on_call=side("static"))
        self.wrap(br, "solve_kinematic", on_call=side("p1"))
        self.wrap(disc, "build_mesh", "meshing")
        self.wrap(br, "refine_cells", "meshing")
        self.wrap(disc, "layer_integrals", "assembly layer")
        self.wrap(ss, "polynomial_system", "assembly static")
        self.wrap(ss, "weighted_system", "assembly static")
        for k in list(br.OPERATORS):
            real = br.OPERATORS[k]

            def op(*a, _real=real, **kw):
                t0 = time.perf_counter()
                try:
                    return _real(*a, **kw)
                finally:
                    self.add("assembly p1", time.perf_counter() - t0)

            br.OPERATORS[k] = op
        self.wrap(prog, "certify_with_reason", "certification")
        content = importlib.import_module("onset.reports.content")
        self.wrap(content, "compare_without_walls", "without walls")
        self.wrap(ss, "lattice_violation", "certification")
        real_once = conic.solve_once

        def once(problem, settings=None):
            st = real_once(problem, settings)
            self.add(f"compile {self.side}", st.compile_seconds)
            self.add(f"solver {self.side}", st.solve_seconds)
            return st

        conic.solve_once = once


PHASES = (
    "meshing",
    "assembly layer",
    "assembly static",
    "assembly p1",
    "compile static",
    "solver static",
    "compile p1",
    "solver p1",
    "certification",
    "without walls",
)


def run_case(folder: Path, name: str, mesh_size: float, levels: bool, target: str | None = None) -> dict:
    import onset.reports.content as content
    from onset.cli import main

    timer = Timer()
    timer.install()
    import onset.bounds.bracket as bracket

    full, norim = name.endswith("+full"), name.endswith("+norim")
    base = name.removesuffix("+full").removesuffix("+norim")
    upper_first, limiting = content._upper_first, bracket.limiting_rim_cells
    if full:  # the solve without walls as a whole bracket (the report before the upper-bound-only solve)
        content._upper_first = lambda bracket, disc, opts: bracket
    if norim:  # the bracket as before the rim cells were split
        bracket.limiting_rim_cells = lambda *a: np.zeros(0, dtype=int)
    out = folder / f"out-{name.replace('+', '-')}"
    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        extra = ["--target-gap", target] if target else []
        try:
            code = main(["report", str(write_problem(folder, base, mesh_size)), "--out", str(out), *extra])
        finally:
            content._upper_first, bracket.limiting_rim_cells = upper_first, limiting
    secs = time.perf_counter() - t0
    import json

    rep = json.loads((out / "report.json").read_text()) if code == 0 else {}
    det = rep.get("details", {})
    lo, up = (rep.get("bounds") or {}).get("lower"), (rep.get("bounds") or {}).get("upper")
    per = defaultdict(float)
    for (lev, ph), dt in timer.t.items():
        per[ph] += dt
    row = dict(
        name=name,
        code=code,
        secs=secs,
        lower=lo,
        upper=up,
        gap=det.get("relative_gap"),
        levels=len(det.get("history", [])),
        cells=rep.get("n_cells"),
        phases=per,
        history=det.get("history", []),
        failure=det.get("failure"),
        without=(rep.get("walls") or {}).get("factor_without"),
        verdict_without=(rep.get("walls") or {}).get("verdict_without"),
        method_without=(rep.get("walls") or {}).get("method_without"),
        timer=timer.t,
    )
    if levels:
        for lev in sorted({k[0] for k in timer.t}):
            parts = ", ".join(f"{ph} {timer.t[(lev, ph)]:.2f}" for ph in PHASES if timer.t.get((lev, ph)))
            print(f"    {name} level {lev}: {parts}", flush=True)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mesh-size", type=float, default=2.0)
    ap.add_argument("--cases", default="plain,toe,dry,crossing,boundary")
    ap.add_argument("--levels", action="store_true", help="the time of every level")
    ap.add_argument("--target-gap", default=None, help="the report's --target-gap (default: the report's own)")
    args = ap.parse_args(argv)
    names = args.cases.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_survey(folder / "lobe.asc")
        rows = []
        for name in names:
            # each case in a fresh interpreter state would be fairer; the wrappers are re-installed
            # on top of each other, so every case is timed by its own (outermost) Timer only
            rows.append(run_case(folder, name, args.mesh_size, args.levels, args.target_gap))
    base = next((r for r in rows if r["name"] == "plain"), rows[0])
    print(f"mesh {args.mesh_size} m; ratios against '{base['name']}' measured in the same run")
    print(f"{'case':10s} {'s':>7s} {'ratio':>6s} {'levels':>6s} {'cells':>6s} {'lower':>9s} {'upper':>9s} {'gap':>7s}")
    for r in rows:
        gap = f"{100 * r['gap']:.2f}%" if r["gap"] is not None else "-"
        lo = f"{r['lower']:.5f}" if r["lower"] is not None else "-"
        up = f"{r['upper']:.5f}" if r["upper"] is not None else "-"
        print(
            f"{r['name']:10s} {r['secs']:7.1f} {r['secs'] / base['secs']:6.2f} {r['levels']:6d} "
            f"{r['cells'] or 0:6d} {lo:>9s} {up:>9s} {gap:>7s}"
        )
    print("time per phase (s, all levels, the report's solve without walls included):")
    print(f"{'case':10s} " + " ".join(f"{p[:14]:>14s}" for p in PHASES))
    for r in rows:
        print(f"{r['name']:10s} " + " ".join(f"{r['phases'].get(p, 0.0):14.2f}" for p in PHASES))
    for r in rows:
        if r["without"] is not None:
            print(f"{r['name']}: without the walls {r['without']:.9g} ({r['method_without']}), {r['verdict_without']}")
    for r in rows:
        if r["failure"]:
            print(f"{r['name']}: {r['failure']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
