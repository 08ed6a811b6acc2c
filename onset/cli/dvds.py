"""``onset dvds PROBLEM.toml``: the DVDS safety factor with control over the search.

    onset dvds PROBLEM.toml [--out DIR] [--families line,lines-2,star-2,voronoi-3]
                            [--starts 48] [--polish 2] [--iterations 120] [--seed 0]
                            [--workers N] [--translation-only] [--friction-cells 12] [--no-p1] [--quiet]

Writes the same report as ``onset report PROBLEM.toml --method dvds`` (report.md,
report.json, mechanism.png, dvds_split.png). Families: line, lines-N, spline-K,
star-M, voronoi-N (2D), points-N (1D).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from .options import add_max_cells_option, add_out_option, int_between, output_path, with_max_cells

# Bounds of the search options: far above what a search needs, low enough that a typo
# (--starts 10000000) is refused instead of running for days or starting 10^4 processes.
MAX_STARTS = 100_000
MAX_ITERATIONS = 1_000_000
MAX_FRICTION_CELLS = 1000
MAX_WORKERS = 4 * (os.cpu_count() or 1)
MAX_FAMILY_SIZE = 64  # cuts, control points, modes or seeds of one split family


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("dvds", help="DVDS safety factor (rigid pieces on a searched split)")
    p.add_argument("problem", help="problem file (TOML)")
    add_out_option(p, "out/<problem name>-dvds")
    p.add_argument(
        "--families",
        help="comma-separated split families (default: line,lines-2,star-2,voronoi-3 in 2D, points-2 in 1D)",
    )
    p.add_argument("--starts", type=int_between(1, MAX_STARTS), default=48, help="multi-start points per family")
    p.add_argument("--polish", type=int_between(1, MAX_STARTS), default=2, help="local searches per family")
    p.add_argument(
        "--iterations", type=int_between(1, MAX_ITERATIONS), default=120, help="evaluations per local search"
    )
    p.add_argument("--seed", type=int_between(0, 2**32 - 1), default=0)
    p.add_argument(
        "--workers",
        type=int_between(1, MAX_WORKERS),
        default=None,
        help=f"processes (default: available cores; at most {MAX_WORKERS})",
    )
    p.add_argument("--translation-only", action="store_true", help="pieces translate, no rotation")
    p.add_argument(
        "--friction-cells",
        type=int_between(0, MAX_FRICTION_CELLS),
        default=12,
        help="coarse friction grid during the search (0: one row per mesh vertex)",
    )
    p.add_argument("--no-p1", action="store_true", help="skip the P1 finite-element comparison")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_max_cells_option(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from dvds.geometry import parse_family
    from dvds.method import DvdsOptions
    from onset.fem.wall_heights import check_wall_heights
    from onset.methods import safety_factor
    from onset.model import ProblemError, load_problem
    from onset.reports.dvds_figures import report_figures
    from onset.reports.map_outputs import mechanism_rasters
    from onset.reports.report import report_content, summary_lines, write_report

    problem = with_max_cells(load_problem(args.problem), args.max_cells)
    check_wall_heights(problem)  # a wall lower than the layer is not a full wall
    fams = None
    if args.families:
        try:
            fams = [parse_family(f.strip()) for f in args.families.split(",") if f.strip()]
        except ValueError as exc:
            raise ProblemError(f"--families: {exc}") from None
        for fam in fams:
            if fam.size > MAX_FAMILY_SIZE:
                raise ProblemError(f"--families: {fam.label()}: size {fam.size} is above {MAX_FAMILY_SIZE}")
        if not fams:
            raise ProblemError("--families: no family given")
    out = output_path(args, Path("out") / f"{Path(args.problem).stem}-dvds")
    options = DvdsOptions(
        families=fams,
        n_starts=args.starts,
        n_polish=args.polish,
        polish_iterations=args.iterations,
        seed=args.seed,
        workers=args.workers,
        progress=not args.quiet,
        translation_only=args.translation_only,
        compare_p1=not args.no_p1,
        friction_cells=args.friction_cells or None,
    )
    opts = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}
    result = safety_factor(problem, "dvds", **opts)
    content = report_content(result, problem, options=opts)  # with walls: the search again without them
    figures = {**mechanism_rasters(result, problem), **report_figures(result, problem)}
    write_report(result, problem, out, figures=figures, content=content)
    for line in summary_lines(result, content):
        print(line)
    d = result.details
    print(f"split         : {d['family']}, {len(d.get('pieces', []))} pieces")
    print(
        f"search        : {d['evaluations']} evaluations in {d['search_seconds']:.3g} s "
        f"({d['evaluations_per_second']:.3g}/s, {d['workers']} worker(s))"
    )
    if d.get("p1_factor") is not None:
        print(f"P1 FE factor  : {d['p1_factor']:.6g} (DVDS / P1 = {d['dvds_over_p1']:.4g})")
    print(f"report        : {out}/report.md")
    return 0
