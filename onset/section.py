"""Safety factor of the full in-plane (vertical section) model of a sheet (MODEL.md section 4).

The sheet {x0 < x1 < x0 + l, 0 < x3 < h(x1)} of an interval-domain problem is a
plane-strain incompressible Bingham body (yield stress kappa0) under gravity
rho g (sin theta, -cos theta), free on its top and ends, with walls x1 = x_w
(v = 0 in the normal direction, slip paid kappa0) and a base x3 = 0 with v3 = 0 and

    base = "friction"      Coulomb: |tau| <= tf(h(x1)) = mu_f rho g cos(theta) h(x1)
                           (the shallow model's threshold: lithostatic normal stress)
    base = "no-slip"       adhering: the material shears along the base (|tau| <= kappa0)
    base = "frictionless"  tau = 0

    section_factor(problem, method="upper")    kinematic upper bound (section_upper)
    section_factor(problem, method="static")   equilibrium lower bound (section_static)
    section_factor(problem, method="bracket")  both: lower <= lambda_c <= upper

return an ``onset.safety.SafetyFactor`` (method "section-upper", "section-static",
"section-bracket"), so that the report has the same keys as for the shallow
model. Its ``mechanism`` is a ``SectionSolution`` (mesh, geometry, both
bounds' fields); ``details`` holds the section settings, the certification
residuals and the shallow 1D factor (onset.sheet) of the same sheet.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .kinematic import SolverError, SolverStatus
from .problem import Problem, ProblemError
from .safety import SafetyFactor
from .section_mesh import (PATTERNS, SectionBoundary, SectionGeometry, section_boundary,
                           section_mesh)
from .section_static import SectionLower, solve_static
from .section_upper import BASES, SectionData, SectionUpper, solve_upper
from .thickness import sheet_thickness

SECTION_METHODS = ("upper", "static", "bracket")
MAX_CELLS = 60000


@dataclass(frozen=True)
class SectionSolution:
    """Everything the section solvers computed: mesh (skfem MeshTri, m), bounds' fields."""

    mesh: object
    geometry: SectionGeometry
    boundary: SectionBoundary
    data: SectionData
    upper: SectionUpper | None
    lower: SectionLower | None


def section_geometry(problem: Problem, thickness=None) -> SectionGeometry:
    """The section of an interval-domain problem: h(x1) from its [thickness] table."""
    dom = problem.domain
    if dom.shape != "interval":
        raise ProblemError("model 'section': needs domain.shape = 'interval' (a sheet)")
    return SectionGeometry(thickness=sheet_thickness(problem, thickness),
                           length=dom.length, origin=dom.origin[0],
                           walls=tuple(float(w.start[0]) for w in problem.walls))


def section_data(problem: Problem, base: str = "friction") -> SectionData:
    m = problem.material
    if base not in BASES:
        raise ProblemError(f"section base: unknown {base!r} (expected one of {BASES})")
    if m.law != "bingham" or m.friction_coefficient != 0.0:
        raise ProblemError("material.law: the section model supports the Bingham (Von Mises) law only; "
                           "Drucker-Prager (friction_coefficient > 0) is not supported")
    if not m.yield_stress > 0:
        raise ProblemError("material.yield_stress: the section model needs kappa0 > 0")
    return SectionData(yield_stress=m.yield_stress, density=m.density, gravity=problem.slope.gravity,
                       angle=problem.slope.angle, basal_friction=problem.base.friction, base=base)


def solve_section(problem: Problem, method: str = "upper", base: str = "friction",
                  pattern: str = "unstructured", mesh_size: float | None = None,
                  n_layers: int | None = None, thickness=None, mesh=None,
                  solver_options: dict | None = None, columns=None) -> SectionSolution:
    """Mesh the section and compute the requested bound(s)."""
    if method not in SECTION_METHODS:
        raise ProblemError(f"section method: unknown {method!r} (expected one of {SECTION_METHODS})")
    if pattern not in PATTERNS:
        raise ProblemError(f"section pattern: unknown {pattern!r} (expected one of {PATTERNS})")
    geom = section_geometry(problem, thickness)
    data = section_data(problem, base)
    size = float(mesh_size if mesh_size is not None else problem.domain.mesh_size)
    if mesh is None:
        hmax = geom.max_thickness()
        est = 2.3 * geom.length * hmax / size ** 2 * (2 if pattern == "crossed" else 1)
        if columns is not None:
            est = 4.0 * (len(columns) - 1) * (n_layers or math.ceil(hmax / size))
        if est > MAX_CELLS:
            raise ProblemError(f"section mesh size {size:g} m: about {est:.0f} triangles for a "
                               f"{geom.length:g} m x {hmax:g} m section (limit {MAX_CELLS}); "
                               "give a larger mesh size (--mesh-size)")
        mesh = section_mesh(geom, size, pattern, n_layers, columns)
    bnd = section_boundary(mesh, geom)
    up = solve_upper(mesh, geom, bnd, data, solver_options) if method in ("upper", "bracket") else None
    lo = solve_static(mesh, geom, bnd, data, solver_options) if method in ("static", "bracket") else None
    return SectionSolution(mesh=mesh, geometry=geom, boundary=bnd, data=data, upper=up, lower=lo)


def section_factor(problem: Problem, method: str = "upper", base: str = "friction",
                   pattern: str = "unstructured", mesh_size: float | None = None,
                   n_layers: int | None = None, thickness=None, mesh=None,
                   solver_options: dict | None = None, shallow: bool = True,
                   columns=None) -> SafetyFactor:
    """Plane-strain safety factor of the section as a SafetyFactor (bounds filled in)."""
    t0 = time.perf_counter()
    sol = solve_section(problem, method, base, pattern, mesh_size, n_layers, thickness, mesh,
                        solver_options, columns)
    up, lo = sol.upper, sol.lower
    upper = None if up is None or up.no_load else up.factor
    lower = None if lo is None or lo.no_load else lo.factor
    no_load = bool((up is not None and up.no_load) or (lo is not None and lo.no_load))
    if up is not None and lo is not None and up.no_load != lo.no_load:
        raise SolverError(f"section: the bounds disagree on the load: upper "
                          f"{'no load' if up.no_load else up.factor}, lower {'no load' if lo.no_load else lo.factor}")
    if upper is not None and lower is not None and lower > upper * (1 + 1e-6):
        raise SolverError(f"section: lower bound {lower:.6g} above upper bound {upper:.6g}")
    factor = math.inf if no_load else (upper if upper is not None else lower)
    status = _combined_status(up, lo)
    details = {"model": "section", "base": base, "pattern": pattern,
               "mesh_size": float(mesh_size if mesh_size is not None else problem.domain.mesh_size),
               "n_vertices": int(sol.mesh.p.shape[1])}
    if up is not None and up.mechanism is not None:
        mech = up.mechanism
        details["upper"] = {"factor": up.factor, "n_dofs": up.n_dofs, "dissipation_parts": up.parts,
                            "max_divergence_1_per_s": float(np.max(np.abs(mech.divergence))),
                            "max_divergence_from_solver": mech.divergence_solver,
                            "max_normal_jump_m_per_s": mech.max_normal_jump,
                            "status": up.status.to_dict()}
    if lo is not None and lo.stress is not None:
        details["static"] = {"factor": lo.factor, "n_dofs": lo.n_dofs,
                             "max_equilibrium_residual_N_per_m3": lo.stress.max_equilibrium_residual,
                             "max_traction_jump_Pa": lo.stress.max_traction_jump,
                             "status": lo.status.to_dict()}
    if shallow:
        details["shallow_sheet_factor"] = shallow_sheet_factor(problem, thickness)
    n_dofs = (up.n_dofs if up is not None else 0) + (lo.n_dofs if lo is not None else 0)
    return SafetyFactor(safety_factor=factor, method=f"section-{method}", status=status,
                        n_cells=int(sol.mesh.t.shape[1]), n_dofs=int(n_dofs),
                        solve_seconds=time.perf_counter() - t0, upper=upper, lower=lower,
                        no_load=no_load, mechanism=sol, discretisation=None, details=details)


def shallow_sheet_factor(problem: Problem, thickness=None) -> float:
    """The exact shallow 1D factor (onset.sheet.interval_factor) of the same sheet."""
    from .constitutive import ShallowLaw
    from .sheet import interval_factor
    geom = section_geometry(problem, thickness)
    res = interval_factor(ShallowLaw.from_problem(problem), geom.h, geom.length, geom.origin,
                          walls=geom.walls)
    return float(res.factor)


def _combined_status(up, lo) -> SolverStatus | None:
    sts = [r.status for r in (up, lo) if r is not None and r.status is not None]
    if not sts:
        return None
    if len(sts) == 1:
        return sts[0]
    a, b = sts
    return SolverStatus(solver=a.solver, status=f"upper {a.status}; static {b.status}",
                        converged=a.converged and b.converged,
                        iterations=(a.iterations or 0) + (b.iterations or 0),
                        primal_objective=a.primal_objective, dual_objective=b.primal_objective,
                        compile_seconds=a.compile_seconds + b.compile_seconds,
                        solve_seconds=a.solve_seconds + b.solve_seconds,
                        total_seconds=a.total_seconds + b.total_seconds)


# ---------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------
def plot_section(result: SafetyFactor, problem: Problem, path) -> None:
    """The section (mesh, base, walls), the mechanism (or the yield ratio) and the bounds."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.tri import Triangulation

    sol: SectionSolution = result.mechanism
    mesh, bnd, geom = sol.mesh, sol.boundary, sol.geometry
    p, t = mesh.p, mesh.t
    tri = Triangulation(p[0], p[1], t.T)
    aspect = geom.length / max(geom.max_thickness(), 1e-300)
    fig_w = 12.0
    panel_h = float(np.clip(fig_w / aspect, 1.2, 4.0))
    fig, axs = plt.subplots(3, 1, figsize=(fig_w, 2 * panel_h + 2.8),
                            gridspec_kw={"height_ratios": [panel_h, panel_h, 2.0]})
    fac = bnd.facets

    def edges(ax, mask, **kw):
        seg = np.stack([p[:, fac.nodes[mask, 0]].T, p[:, fac.nodes[mask, 1]].T], axis=1)
        ax.add_collection(LineCollection(seg, **kw))

    axs[0].triplot(tri, color="0.6", lw=0.3)
    edges(axs[0], bnd.base, colors="saddlebrown", linewidths=2.5, label=f"base ({sol.data.base})")
    if np.any(bnd.wall):
        edges(axs[0], bnd.wall, colors="black", linewidths=3, label="wall")
    edges(axs[0], bnd.free, colors="tab:blue", linewidths=1.2, label="free surface")
    axs[0].set_title(f"section: {t.shape[1]} triangles ({result.details.get('pattern')})")
    axs[0].legend(loc="upper right", fontsize=8)
    up = sol.upper
    if up is not None and up.mechanism is not None:
        v = up.mechanism.velocity                      # (m, 3, 2)
        vc = v.mean(axis=1)
        speed = np.linalg.norm(vc, axis=1)
        c = axs[1].tripcolor(tri, facecolors=speed, cmap="viridis")
        fig.colorbar(c, ax=axs[1], label="|v| (L(v) = 1 W/m)")
        cen = p[:, t].mean(axis=1)
        step = max(1, t.shape[1] // 400)
        axs[1].quiver(cen[0, ::step], cen[1, ::step], vc[::step, 0], vc[::step, 1], color="white",
                      width=0.002)
        axs[1].set_title(f"upper-bound mechanism: factor {up.factor:.5g}")
    elif sol.lower is not None and sol.lower.stress is not None:
        yr = sol.lower.stress.yield_ratio.max(axis=1)
        c = axs[1].tripcolor(tri, facecolors=yr, cmap="magma", vmin=0, vmax=1)
        fig.colorbar(c, ax=axs[1], label="||sigma'|| / kappa0")
        axs[1].set_title(f"lower-bound stress field: factor {sol.lower.factor:.5g}")
    for ax in axs[:2]:
        ax.set_xlim(geom.origin, geom.x_end)
        ax.set_ylim(0, 1.05 * geom.max_thickness())
        if aspect < 8:
            ax.set_aspect("equal")
        ax.set_xlabel("x1, downslope (m)")
        ax.set_ylabel("x3 (m)")
    ax = axs[2]
    rows = []
    if result.lower is not None:
        rows.append(("section lower (static)", result.lower, "tab:green"))
    if result.upper is not None:
        rows.append(("section upper (kinematic)", result.upper, "tab:red"))
    sh = result.details.get("shallow_sheet_factor")
    if sh is not None and math.isfinite(sh):
        rows.append(("shallow 1D (exact)", sh, "tab:blue"))
    for k, (name, val, col) in enumerate(rows):
        ax.plot([val], [k], "o", color=col, ms=8)
        ax.annotate(f"{val:.5g}", (val, k), textcoords="offset points", xytext=(8, -4))
    if result.lower is not None and result.upper is not None:
        ax.axvspan(result.lower, result.upper, color="0.85", label="bracket")
        ax.legend(loc="lower right", fontsize=8)
    ax.set_yticks(range(len(rows)), [r[0] for r in rows])
    vals = [r[1] for r in rows] or [1.0]
    lo_, hi_ = min(vals), max(vals)
    pad = 0.08 * max(hi_ - lo_, 0.02 * hi_)
    ax.set_xlim(lo_ - pad, hi_ + 3 * pad)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_xlabel("safety factor")
    ax.set_title("bounds")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------
# command line (``onset report PROBLEM.toml --model section``)
# ---------------------------------------------------------------------------
def add_section_arguments(parser) -> None:
    """The options of ``onset report`` that choose and set up the section model."""
    parser.add_argument("--model", default="shallow", choices=("shallow", "section"),
                        help="shallow (depth-integrated, default) or section (full in-plane model "
                             "of an interval-domain sheet)")
    parser.add_argument("--base", default="friction", choices=BASES,
                        help="section model: basal condition (default friction, threshold tf(h))")
    parser.add_argument("--pattern", default="unstructured", choices=PATTERNS,
                        help="section model: mesh (default unstructured; crossed / one-way: mapped)")
    parser.add_argument("--mesh-size", type=float, default=None,
                        help="section model: target edge length in m (default domain.mesh_size)")


def section_report(problem: Problem, out, args) -> int:
    """Compute the section factor and write report.md / report.json / mechanism.png / section.png."""
    from .report import summary_lines, write_report
    method = args.method or "upper"
    if method not in SECTION_METHODS:
        raise ProblemError(f"--method {method!r}: with --model section use one of {SECTION_METHODS}")
    if args.mesh_size is not None and not args.mesh_size > 0:
        raise ProblemError("--mesh-size: must be > 0")
    result = section_factor(problem, method=method, base=args.base, pattern=args.pattern,
                            mesh_size=args.mesh_size)
    write_report(result, problem, out, figures={"section.png": lambda path: plot_section(result, problem, path)})
    for line in summary_lines(result):
        print(line)
    sh = result.details.get("shallow_sheet_factor")
    if sh is not None:
        print(f"shallow 1D    : {sh:.6g} (exact interval formula, for comparison)")
    print(f"report        : {out}/report.md")
    return 0
