"""``onset sweep SWEEP.toml --out DIR [--scheduler ADDRESS] [--workers N]``: many factors of one
problem over a grid or a sample, on a Dask cluster, with a results table and a report."""

from __future__ import annotations

import sys
from pathlib import Path


def add_parser(subparsers) -> None:
    sp = subparsers.add_parser(
        "sweep",
        help="safety factors over a grid or a sample of a problem's keys (Dask), with a chart and statistics",
    )
    sp.add_argument("sweep", help="sweep file (TOML): base problem, method, [grid] or [sample]")
    sp.add_argument("--out", help="output folder (default out/<sweep name>); a rerun computes only missing points")
    sp.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="address of a running Dask scheduler (e.g. tcp://10.0.0.5:8786); default: a local cluster on 127.0.0.1",
    )
    sp.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes of the local cluster (default one per core; 0: no Dask, in this process)",
    )
    sp.add_argument("--no-progress", action="store_true", help="no progress bar")
    sp.set_defaults(func=run)


def _where(args) -> str:
    if args.scheduler:
        return f"the scheduler {args.scheduler}"
    if args.workers == 0:
        return "this process"
    from onset.sweeps.cluster import default_workers

    return f"a local cluster of {args.workers or default_workers()} workers"


def run(args) -> int:
    from onset.model import ProblemError
    from onset.reports.sweep_report import write_sweep_report
    from onset.sweeps import load_sweep
    from onset.sweeps.runner import run_sweep

    if args.workers is not None and args.workers < 0:
        raise ProblemError(f"--workers: must be >= 0, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise ProblemError("--workers: sets the local cluster; with --scheduler the cluster's own workers run")
    sweep = load_sweep(args.sweep)
    out = Path(args.out) if args.out else Path("out") / Path(args.sweep).stem
    try:
        df = run_sweep(sweep, out, scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(
            f"onset: interrupted; the points computed so far are in {out}. "
            "Run the same command again to compute the rest.",
            file=sys.stderr,
        )
        return 130
    run_info = {**df.attrs, "where": _where(args)}
    for line in write_sweep_report(sweep, df, out, run_info):
        print(line)
    print(f"report        : {out}/sweep_report.md")
    return 0
