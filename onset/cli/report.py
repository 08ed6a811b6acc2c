"""``onset report PROBLEM.toml [--out DIR] [--method ...]``: the safety factor with a report; with
``--model section`` the vertical-section model of a sheet."""

from __future__ import annotations

from pathlib import Path

from onset.methods.defaults import REFINE_CELLS, TARGET_GAP

from .options import (
    add_max_cells_option,
    add_out_option,
    add_pixel_size_option,
    check_pixel_size,
    nonnegative_float,
    output_path,
    positive_float,
    with_max_cells,
)
from .progress import ReportProgress

SECTION_BOUNDS = ("upper", "static", "bracket")


def add_parser(subparsers) -> None:
    from onset.methods import method_names
    from onset.section.mesh import PATTERNS
    from onset.section.upper import BASES

    rp = subparsers.add_parser("report", help="safety factor of a layer at rest, with a report")
    rp.add_argument("problem", help="problem file (TOML)")
    add_out_option(rp, "out/<problem name>")
    shallow = tuple(m for m in method_names() if m != "section")
    rp.add_argument(
        "--method",
        default=None,
        choices=shallow + tuple(b for b in SECTION_BOUNDS if b not in shallow),
        help="method (default bracket: a certified lower and an upper bound, refined adaptively to --target-gap "
        "when the thickness is a function of position; with --model section: upper (default), static, bracket)",
    )
    rp.add_argument(
        "--model",
        default="shallow",
        choices=("shallow", "section"),
        help="shallow (depth-integrated, default) or section (full in-plane model of an interval-domain sheet)",
    )
    rp.add_argument(
        "--base",
        default="friction",
        choices=BASES,
        help="section model: basal condition (default friction, threshold tf(h))",
    )
    rp.add_argument(
        "--pattern",
        default="unstructured",
        choices=PATTERNS,
        help="section model: mesh (default unstructured; crossed / one-way: mapped)",
    )
    rp.add_argument(
        "--mesh-size",
        type=positive_float,
        default=None,
        help="section model: target edge length in m (default domain.mesh_size)",
    )
    rp.add_argument(
        "--refine",
        default=None,
        choices=("adaptive", "uniform", "none"),
        help="refine until the bracket's relative gap <= --target-gap (static + upper bound); default adaptive "
        "for --method bracket, none for the other methods",
    )
    rp.add_argument(
        "--target-gap", type=nonnegative_float, default=TARGET_GAP, help=f"relative gap to reach (default {TARGET_GAP})"
    )
    add_max_cells_option(rp, f"; with --refine also its cell budget (default {REFINE_CELLS})")
    add_pixel_size_option(rp)
    rp.add_argument(
        "--static-degree",
        type=int,
        default=None,
        choices=(1, 2),
        help="stress per cell of the static bound: 1 linear (fast), 2 quadratic (second order); "
        "default 2 with --refine, else 1",
    )
    rp.add_argument(
        "--upper-method",
        default="p1",
        choices=("p1", "p1-discontinuous"),
        help="upper bound of --method bracket (default p1)",
    )
    rp.add_argument(
        "--state",
        default=None,
        metavar="RUN",
        help="the thickness of a flow's output instead of [thickness]: an `onset simulate` folder (its last "
        "state), a state_NNNN.npz or a snapshot_NNNN.vtu; the problem must have the run's domain and mesh",
    )
    rp.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    rp.set_defaults(func=run)


def _figures(result, problem, method: str, refine, pixel_size=None, content=None) -> dict:
    from onset.reports.map_outputs import mechanism_rasters, mechanism_vectors

    figures = mechanism_rasters(result, problem, pixel_size)  # GeoTIFFs in map coordinates on a site
    figures.update(mechanism_vectors(result, problem, content))  # mechanism.gpkg
    if method == "dvds":  # the best split over the thickness map
        from onset.reports.dvds_figures import report_figures

        figures.update(report_figures(result, problem))
    elif method in ("static", "bracket") or refine:  # static field, refinement history
        from onset.reports.bracket_figures import report_figures

        figures.update(report_figures(result, problem))
    return figures


def check_wall_heights(problem) -> None:
    """``onset.fem.wall_heights.check_wall_heights`` (kept here: the report's check)."""
    from onset.fem.wall_heights import check_wall_heights as check

    check(problem)


def method_and_options(args) -> tuple[str, dict]:
    """The method and its options from the command line: a bracket is refined as
    ``onset.methods.defaults`` says (``--refine none``: not at all); ``--refine`` with an upper-bound
    method is the bracket with that method as its upper bound."""
    from onset.methods import method_names
    from onset.methods.defaults import REFINE_OFF, bracket_options
    from onset.model import ProblemError

    method = args.method or "bracket"
    if method not in method_names() or method == "section":
        raise ProblemError(
            f"--method {method!r}: not a shallow-model method "
            f"{tuple(m for m in method_names() if m != 'section')} "
            "(upper is a method of --model section)"
        )
    refine = None if args.refine == REFINE_OFF else args.refine
    common = dict(
        target_gap=args.target_gap, max_cells=args.max_cells or REFINE_CELLS, static_degree=args.static_degree
    )
    if method == "bracket":
        given = {} if args.refine is None else {"refine": args.refine}
        return method, bracket_options({**given, **common, "upper_method": args.upper_method})
    if method == "static":
        return method, dict(refine=refine, upper_method=args.upper_method, **common)
    if refine is None:
        return method, {}
    if method not in ("p1", "p1-discontinuous"):
        raise ProblemError(
            f"--refine: needs --method bracket (or p1 / p1-discontinuous as its upper bound), not {method!r}"
        )
    return "bracket", dict(refine=refine, upper_method=method, **common)


def run(args) -> int:
    from onset.methods import safety_factor
    from onset.model import load_problem
    from onset.reports.report import report_content, summary_lines, write_report

    problem = with_max_cells(load_problem(args.problem), args.max_cells)
    if args.state is not None:
        problem = with_flow_state(problem, args.state)
    out = output_path(args, Path("out") / Path(args.problem).stem)
    check_wall_heights(problem)
    if args.model == "section":
        return section_report(problem, out, args)
    method, options = method_and_options(args)
    refine = options.get("refine")
    target = options.get("target_gap") if refine is not None else None
    with ReportProgress(enabled=not args.no_progress, target_gap=target) as progress:
        progress.status(f"{method}: solving")
        on_step = {"on_step": progress} if method in ("static", "bracket") else {}
        result = safety_factor(problem, method=method, **options, **on_step)
        if result.discretisation is not None:
            check_pixel_size(problem, result.discretisation.mesh, args.pixel_size)
        progress.status("the report (limits, walls, figures)")
        content = report_content(result, problem, options=options)  # may solve again without the walls
        figures = _figures(result, problem, method, refine, args.pixel_size, content)
        write_report(result, problem, out, figures=figures, content=content)
    for line in summary_lines(result, content):
        print(line)
    print(f"report        : {out}/report.md")
    return 0


def with_flow_state(problem, where: str):
    """The problem with the thickness of a flow's output (``--state``): a run folder's last state
    (``onset.model.flow_state``), a state file or a snapshot; the run's mesh must be the problem's."""
    import dataclasses

    from dynamics.output import state_files
    from onset.model import ProblemError, Thickness
    from onset.model.flow_state import is_flow_output

    path = Path(where)
    if path.is_dir():
        files = state_files(path)
        if not files:
            raise ProblemError(f"--state: no state_NNNN.npz of `onset simulate` in {path}")
        path = files[-1]
    elif not (path.is_file() and is_flow_output(path)):
        raise ProblemError(f"--state: {path} is not a run folder, a state_NNNN.npz or a snapshot_NNNN.vtu")
    if path.suffix == ".npz":
        _check_run_mesh(problem, path)
    return dataclasses.replace(problem, thickness=Thickness(kind="file", file=str(path.resolve())))


def _check_run_mesh(problem, path: Path) -> None:
    """ProblemError unless the run of the state file ``path`` had the problem's mesh."""
    from dynamics.fingerprint import run_fingerprint
    from dynamics.output import read_state
    from onset.mesh import build_mesh
    from onset.model import ProblemError

    saved = (read_state(path)[1].get("fingerprint") or {}).get("mesh")
    mesh = build_mesh(problem.domain, problem.walls, resolve=problem.resolve)
    if saved is not None and saved != run_fingerprint(problem, mesh)["mesh"]:
        raise ProblemError(
            f"--state: {path} was computed on another mesh than the problem's ({mesh.t.shape[1]} cells); "
            "give the problem file of the run (same domain, mesh size and walls)"
        )


def section_report(problem, out, args) -> int:
    """Compute the section factor and write report.md / report.json / mechanism.png / section.png."""
    from onset.methods import safety_factor
    from onset.model import ProblemError
    from onset.reports.report import report_content, summary_lines, write_report
    from onset.reports.section_figures import plot_section

    bound = args.method or "upper"
    if bound not in SECTION_BOUNDS:
        raise ProblemError(f"--method {bound!r}: with --model section use one of {SECTION_BOUNDS}")
    result = safety_factor(
        problem, "section", bound=bound, base=args.base, pattern=args.pattern, mesh_size=args.mesh_size
    )
    content = report_content(result, problem)
    write_report(
        result, problem, out, figures={"section.png": lambda path: plot_section(result, problem, path)}, content=content
    )
    for line in summary_lines(result, content):
        print(line)
    sh = result.details.get("shallow_sheet_factor")
    if sh is not None:
        print(f"shallow 1D    : {sh:.6g} (exact interval formula, for comparison)")
    capped = result.details.get("shallow_sheet_factor_capped")
    if capped is not None and sh is not None and capped != sh:
        print(f"shallow capped: {capped:.6g} (basal friction capped by the shear strength, as in the section)")
    print(f"report        : {out}/report.md")
    return 0
