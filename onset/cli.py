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
SUBCOMMANDS: tuple[str, ...] = ()


def _report(args) -> int:
    from .problem import load_problem
    from .report import summary_lines, write_report
    from .safety import safety_factor

    problem = load_problem(args.problem)
    out = Path(args.out) if args.out else Path("out") / Path(args.problem).stem
    result = safety_factor(problem, method=args.method)
    write_report(result, problem, out)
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
    rp.add_argument("--method", default="p1", choices=METHODS, help="discretisation (default p1)")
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
