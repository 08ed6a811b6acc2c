"""``onset report PROBLEM.toml [--out DIR] [--method ...]``: the safety factor with a report; with
``--model section`` the vertical-section model of a sheet."""

from __future__ import annotations

from pathlib import Path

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

REFINE_CELLS = 20000  # the cell budget of --refine without --max-cells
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
        choices=("adaptive", "uniform"),
        help="refine until the bracket's relative gap <= --target-gap (static + upper bound)",
    )
    rp.add_argument("--target-gap", type=nonnegative_float, default=0.02, help="relative gap to reach (default 0.02)")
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
    """A wall with a height must stand above the layer along its whole length: the safety factor
    takes a wall as holding the layer to its full depth (overtopping is not modelled), which a wall
    lower than the layer does not. The thickness is sampled along the wall every mesh_size / 4;
    a wall lower than it is refused (one line naming the wall's key)."""
    import numpy as np

    from onset.model import ProblemError
    from onset.model.thickness import ThicknessFunction, thickness_from_spec

    walls = [w for w in problem.walls if w.height is not None]
    if not walls:
        return
    h = thickness_from_spec(problem.thickness, problem.domain.dim, resolve=problem.resolve)
    if not isinstance(h, ThicknessFunction):
        return  # values on a mesh: checked nowhere before the mesh exists
    step = max(problem.domain.mesh_size, 1e-9) / 4
    for k, w in enumerate(walls):
        a, b = np.asarray(w.start), np.asarray(w.end)
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        top = float(h(pts[:, : problem.domain.dim]).max())
        if top > w.height:
            raise ProblemError(
                f"{w.label or f'walls[{k}]'}.height: the layer is {top:.3g} m thick at the wall, above its "
                f"height {w.height:g} m; the safety factor takes a wall as higher than the layer (overtopping "
                "is not modelled): raise or remove the height"
            )


def run(args) -> int:
    from onset.methods import method_names, safety_factor
    from onset.model import ProblemError, load_problem
    from onset.reports.report import report_content, summary_lines, write_report

    problem = with_max_cells(load_problem(args.problem), args.max_cells)
    out = output_path(args, Path("out") / Path(args.problem).stem)
    check_wall_heights(problem)
    if args.model == "section":
        return section_report(problem, out, args)
    method = args.method or "bracket"
    refine = args.refine
    if args.method is None and refine is None and problem.thickness.kind != "file":
        refine = "adaptive"  # the default: a certified bracket, refined where the gap is
    if method not in method_names() or method == "section":
        raise ProblemError(
            f"--method {method!r}: not a shallow-model method "
            f"{tuple(m for m in method_names() if m != 'section')} "
            "(upper is a method of --model section)"
        )
    options = {}
    if method in ("static", "bracket"):
        options = dict(
            refine=refine,
            target_gap=args.target_gap,
            max_cells=args.max_cells or REFINE_CELLS,
            upper_method=args.upper_method,
            static_degree=args.static_degree,
        )
    elif refine is not None:
        if method not in ("p1", "p1-discontinuous"):
            raise ProblemError(
                f"--refine: needs --method bracket (or p1 / p1-discontinuous as its upper bound), not {method!r}"
            )
        options = dict(
            refine=refine,
            target_gap=args.target_gap,
            max_cells=args.max_cells or REFINE_CELLS,
            upper_method=method,
            static_degree=args.static_degree,
        )
        method = "bracket"
    result = safety_factor(problem, method=method, **options)
    if result.discretisation is not None:
        check_pixel_size(problem, result.discretisation.mesh, args.pixel_size)
    content = report_content(result, problem, options=options)  # may solve again without the walls
    write_report(
        result,
        problem,
        out,
        figures=_figures(result, problem, method, refine, args.pixel_size, content),
        content=content,
    )
    for line in summary_lines(result, content):
        print(line)
    print(f"report        : {out}/report.md")
    return 0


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
