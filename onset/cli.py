"""Command line: ``onset report PROBLEM.toml [--out DIR] [--method ...]`` (and the commands of
the other packages, registered in ``SUBCOMMANDS``).

Exit codes: 0 success, 2 bad input (one line naming the problem), 3 solver failure.
Nothing is written when the command fails.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from .kinematic import SolverError
from .problem import ProblemError

# Modules that add sub-commands: each has add_parser(subparsers) setting func=run(args) -> int.
SUBCOMMANDS: tuple[str, ...] = ("dynamics.cli", "dvds.cli")


def _report(args) -> int:
    from .problem import load_problem
    from .report import summary_lines, write_report
    from .safety import safety_factor

    problem = load_problem(args.problem)
    out = Path(args.out) if args.out else Path("out") / Path(args.problem).stem
    if getattr(args, "model", "shallow") == "section":
        from .section import section_report
        return section_report(problem, out, args)
    from .safety import METHODS
    method = args.method or "p1"
    if method not in METHODS:
        raise ProblemError(f"--method {method!r}: not a shallow-model method {METHODS} "
                           "(upper is a method of --model section)")
    refine = getattr(args, "refine", None)
    bound_kw = {} if method in ("sheet", "dvds") else dict(
        refine=refine, target_gap=args.target_gap, max_cells=args.max_cells, upper_method=args.upper_method,
        static_degree=args.static_degree)
    result = safety_factor(problem, method=method, **bound_kw)
    figures = None
    if method == "dvds":  # the best split over the thickness map
        from dvds.report import report_figures
        figures = report_figures(result, problem)
    if method in ("static", "bracket") or (refine and bound_kw):  # static field, refinement history
        from .adaptive import report_figures as bound_figures
        figures = bound_figures(result, problem)
    write_report(result, problem, out, figures=figures)
    for line in summary_lines(result):
        print(line)
    print(f"report        : {out}/report.md")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .safety import METHODS

    parser = argparse.ArgumentParser(prog="onset", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rp = sub.add_parser("report", help="safety factor of a layer at rest, with a report")
    rp.add_argument("problem", help="problem file (TOML)")
    rp.add_argument("--out", help="output folder (default out/<problem name>)")
    from .section import SECTION_METHODS, add_section_arguments
    rp.add_argument("--method", default=None, choices=tuple(METHODS) + SECTION_METHODS,
                    help="discretisation (default p1; with --model section: upper (default), static, bracket)")
    add_section_arguments(rp)
    rp.add_argument("--refine", default=None, choices=("adaptive", "uniform"),
                    help="refine until the bracket's relative gap <= --target-gap (static + upper bound)")
    rp.add_argument("--target-gap", type=float, default=0.02, help="relative gap to reach (default 0.02)")
    rp.add_argument("--max-cells", type=int, default=20000, help="cell budget of --refine (default 20000)")
    rp.add_argument("--static-degree", type=int, default=None, choices=(1, 2),
                    help="stress per cell of the static bound: 1 linear (fast), 2 quadratic (second order); "
                         "default 2 with --refine, else 1")
    rp.add_argument("--upper-method", default="p1", choices=("p1", "p1-discontinuous"),
                    help="upper bound of --method bracket (default p1)")
    rp.set_defaults(func=_report)
    for name in SUBCOMMANDS:
        importlib.import_module(name).add_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ProblemError as exc:
        print(f"onset: error: {exc}", file=sys.stderr)
        return 2
    except SolverError as exc:
        print(f"onset: solver failed: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
