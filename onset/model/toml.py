"""Problem files (TOML): ``load_problem`` reads and validates one, angles in degrees.

Every key is checked: an unknown key, a missing section, a value out of range or a NaN raises
``ProblemError`` naming the key.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from . import bed_toml, site_toml
from .errors import ProblemError
from .geometry import domain_polygon, domain_scale
from .inputs import read_text
from .problem import FILE_KINDS, SURVEY_KINDS, Base, Domain, Material, Problem, Slope, Thickness, ViscosityLaw, Wall
from .settings import DynamicsSettings, Inflow, VelocitySettings
from .toml_values import as_float as _as_float
from .toml_values import no_unknown as _no_unknown
from .toml_values import num as _num
from .toml_values import point as _point
from .toml_values import points as _points
from .toml_values import string as _str
from .toml_values import whole as _int
from .validate import check_range

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_SECTIONS = {"slope", "material", "base", "domain", "thickness", "walls", "dynamics", "inflow", "site", "bed"}
_REQUIRED = ("slope", "material", "base", "domain", "thickness")


# A problem file is a few kilobytes; a larger "problem file" is the wrong file.
MAX_PROBLEM_FILE_BYTES = 10_000_000


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file (TOML, UTF-8). Raises ProblemError naming the bad key
    (or the file, when it is unreadable, not UTF-8 text, larger than 10 MB or not TOML)."""
    path = Path(path)
    text = read_text(path, "problem file", MAX_PROBLEM_FILE_BYTES)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ProblemError(f"{path}: not valid TOML (nested too deeply)") from None
    return parse_problem(data, source=str(path.parent.resolve()))


def parse_problem(data: Mapping[str, Any], source: str | None = None) -> Problem:
    """Build a Problem from a TOML-like mapping (angles in degrees)."""
    _no_unknown("", data, _SECTIONS)
    for sec in _REQUIRED:
        if sec not in data and not (sec == "slope" and "bed" in data):  # a bed: [slope] optional (angle 0)
            raise ProblemError(f"[{sec}]: missing section")
        if sec in data and not isinstance(data[sec], Mapping):
            raise ProblemError(f"[{sec}]: must be a table")

    s = bed_toml.slope_table(data)
    bed = bed_toml.parse_bed(data["bed"]) if "bed" in data else None
    if bed is not None:
        bed_toml.check_bed_site(bed, data.get("site"))
    _no_unknown("slope", s, {"angle", "gravity", "dem", "dem_tolerance"})
    if ("angle" in s) == ("dem" in s):
        raise ProblemError("slope.angle: give the angle (degrees) or slope.dem (a DEM of the bed), one of them")
    if "dem" in s and "site" not in data:
        raise ProblemError("slope.dem: needs a [site] table (a DEM is in map coordinates)")
    if "dem_tolerance" in s and "dem" not in s:
        raise ProblemError("slope.dem_tolerance: only meaningful with slope.dem")

    material = _parse_material(data["material"])

    b = data["base"]
    _no_unknown("base", b, {"friction", "strength_cap"})
    cap = b.get("strength_cap", False)
    if not isinstance(cap, bool):
        raise ProblemError(f"base.strength_cap: must be true or false, got {cap!r}")
    base = Base(friction=_num("base.friction", b, default=0.0), strength_cap=cap)

    resolve = _resolver(source)
    sources = []  # the vector files read (their CRS is checked once the site is known)
    domain = _parse_domain(data["domain"], resolve, sources)
    thickness = _parse_thickness(data["thickness"])
    site = None
    if "site" in data:  # map coordinates: the frame, then the geometry in the slope frame
        local = site_toml.local_site(data["site"], s)
        raw_site = data["site"]
        if not local:
            domain = site_toml.domain_on_map(data["site"], data["domain"], domain)
            if bed is not None:  # a DEM bed without site.azimuth: its mean fall line
                raw_site = bed_toml.site_with_azimuth(bed, raw_site, domain, resolve)
        site = site_toml.read_site(raw_site, s, domain, _resolver(source))
        if local:  # the file's points are slope points already; its survey files too
            if thickness.kind in FILE_KINDS and thickness.transform is None:
                thickness = replace(thickness, coordinates="slope")
        else:
            domain = site_toml.domain_to_slope(domain, site)
            thickness = site_toml.thickness_to_slope(thickness, data["thickness"], site)
        if bed is not None:  # the DEM's CRS before the survey's and the vector files'
            site = bed_toml.bed_site_crs(bed, site, resolve)
        if not local:
            site = site_toml.adopt_survey_crs(site, thickness, _resolver(source))
        angle = site.angle_degrees
    else:
        angle = _num("slope.angle", s, required=True)
        check_range("slope.angle", angle, 0.0, 90.0, hi_open=True)
    slope = Slope(angle_degrees=angle, gravity=_num("slope.gravity", s, default=9.81))

    local = site is not None and data["site"].get("coordinates") == "slope"
    walls, inflow, site = _parse_edges(data, domain, thickness, site, resolve, sources, local)
    dynamics = _parse_dynamics(data["dynamics"]) if "dynamics" in data else None

    problem = Problem(
        slope=slope,
        material=material,
        base=base,
        domain=domain,
        thickness=thickness,
        walls=walls,
        dynamics=dynamics,
        inflow=inflow,
        source=source,
        site=site,
        bed=bed,
    )
    _check_walls_inside(problem)
    _check_survey_covers(problem)
    _check_bed_covers(problem)
    return problem


def _parse_edges(data, domain: Domain, thickness: Thickness, site, resolve, sources, local: bool = False):
    """(walls, inflow edges, site) of the file, in the slope frame; every vector file's CRS
    checked against the site's (which takes the first file's when it has none; ``local``: the
    file's points are slope points, and a georeferenced vector file is refused)."""
    from .vector_toml import check_sources, release_source

    walls_raw = data.get("walls", [])
    if not isinstance(walls_raw, list):
        raise ProblemError("walls: must be an array of tables ([[walls]])")
    walls = tuple(w for i, raw in enumerate(walls_raw) for w in _parse_walls(raw, i, domain, resolve, sources))
    inflow_raw = data.get("inflow", [])
    if not isinstance(inflow_raw, list):
        raise ProblemError("inflow: must be an array of tables ([[inflow]])")
    inflow = tuple(f for i, raw in enumerate(inflow_raw) for f in _parse_inflow(raw, i, resolve, sources))
    release = release_source(data["thickness"], resolve)
    site = check_sources(sources + ([release] if release else []), site, local)
    if thickness.kind == "release" and domain.dim != 2:
        raise ProblemError("thickness.kind: 'release' needs a 2D domain")
    if site is not None and not local:
        walls = tuple(site_toml.wall_to_slope(w, site) for w in walls)
        inflow = tuple(site_toml.inflow_to_slope(f, site) for f in inflow)
    return walls, inflow, site


def _resolver(source: str | None):
    def resolve(name: str) -> Path:
        p = Path(name)
        return Path(source) / p if source and not p.is_absolute() else p

    return resolve


def _check_survey_covers(problem: Problem) -> None:
    """Read a survey thickness now (bad files fail before anything runs) and, with
    thickness.outside = 'error', evaluate it on points of the domain spaced by mesh_size."""
    if problem.thickness.kind not in FILE_KINDS:
        return
    from .survey import domain_samples
    from .thickness import thickness_from_spec

    h = thickness_from_spec(problem.thickness, problem.domain.dim, resolve=problem.resolve)
    if problem.thickness.outside == "error" and problem.domain.shape != "mesh":
        h(domain_samples(problem.domain))


def _check_bed_covers(problem: Problem) -> None:
    """Read a DEM bed now and evaluate it on points of the domain spaced by mesh_size (bad files
    and a DEM that does not cover the domain fail before anything runs)."""
    if problem.bed is None or problem.bed.file is None or problem.domain.shape == "mesh":
        return
    from .bed_dem import check_dem_covers

    check_dem_covers(problem.bed.file, problem.domain, problem.resolve, problem.site)


def _parse_material(m) -> Material:
    keys = {
        "law",
        "density",
        "yield_stress",
        "friction_coefficient",
        "friction_angle",
        "convention",
        "viscosity",
        "viscosity_law",
    }
    _no_unknown("material", m, keys)
    law = _str("material.law", m, required=True)
    if "friction_coefficient" in m and "friction_angle" in m:
        raise ProblemError("material.friction_angle: give friction_coefficient or friction_angle, not both")
    if "convention" in m and "friction_angle" not in m:
        raise ProblemError("material.convention: only meaningful with material.friction_angle")
    if "friction_angle" in m:
        phi_deg = _num("material.friction_angle", m)
        check_range("material.friction_angle", phi_deg, 0.0, 90.0, hi_open=True)
        conv = _str("material.convention", m, default="tan")
        from .constitutive import drucker_prager_coefficient

        try:
            mu = drucker_prager_coefficient(math.radians(phi_deg), conv)
        except ValueError as exc:
            raise ProblemError(f"material.convention: {exc}") from None
    else:
        mu = _num("material.friction_coefficient", m, default=0.0)
    vl = m.get("viscosity_law")
    if vl is None:
        vlaw = ViscosityLaw()
    else:
        if not isinstance(vl, Mapping):
            raise ProblemError("material.viscosity_law: must be a table")
        _no_unknown("material.viscosity_law", vl, {"kind", "consistency", "exponent"})
        vlaw = ViscosityLaw(
            kind=_str("material.viscosity_law.kind", vl, required=True),
            consistency=_num("material.viscosity_law.consistency", vl, default=0.0),
            exponent=_num("material.viscosity_law.exponent", vl, default=1.0),
        )
    return Material(
        law=law,
        density=_num("material.density", m, required=True),
        yield_stress=_num("material.yield_stress", m, required=True),
        friction_coefficient=mu,
        viscosity=_num("material.viscosity", m, default=0.0),
        viscosity_law=vlaw,
    )


def _parse_domain(d, resolve=None, sources=None) -> Domain:
    _no_unknown(
        "domain",
        d,
        {
            "shape",
            "length",
            "width",
            "radius",
            "center",
            "origin",
            "mesh_size",
            "vertices",
            "holes",
            "file",
            "layer",
            "max_cells",
        },
    )
    shape = _str("domain.shape", d, required=True)
    mesh_size = _num("domain.mesh_size", d, required=shape != "mesh", default=0.0)
    vertices = _points("domain.vertices", d.get("vertices", []))
    holes_raw = d.get("holes", [])
    if not isinstance(holes_raw, list):
        raise ProblemError("domain.holes: must be a list of polygons")
    holes = tuple(_points(f"domain.holes[{i}]", h) for i, h in enumerate(holes_raw))
    file = _str("domain.file", d)
    if "layer" in d and not (shape == "polygon" and file):
        raise ProblemError("domain.layer: only with shape = 'polygon' and domain.file (a vector file)")
    if shape == "polygon" and file:  # the outline from a vector file
        if "vertices" in d or "holes" in d:
            raise ProblemError("domain.file: give the polygon as domain.vertices (+ holes) or in a file, not both")
        from .vector_toml import domain_rings

        vertices, holes, src = domain_rings(d, resolve or _resolver(None))
        if sources is not None:
            sources.append(src)
        file = None
    return Domain(
        shape=shape,
        mesh_size=mesh_size,
        length=_num("domain.length", d),
        width=_num("domain.width", d),
        radius=_num("domain.radius", d),
        center=_point("domain.center", d.get("center", (0.0, 0.0))),
        origin=_point("domain.origin", d.get("origin", (0.0, 0.0))),
        vertices=vertices,
        holes=holes,
        file=file,
        max_cells=_int("domain.max_cells", d),
    )


def _parse_thickness(t) -> Thickness:
    survey_keys = {"outside", "measured", "band"}
    local_keys = {"coordinates", "transform"}
    release_keys = {"layer", "field", "raster"}
    base_keys = {"kind", "value", "center", "radius", "height", "expression", "file"}
    _no_unknown("thickness", t, base_keys | survey_keys | local_keys | release_keys)
    kind = _str("thickness.kind", t, required=True)
    for key in survey_keys & set(t):
        if kind not in SURVEY_KINDS and not (kind == "release" and "raster" in t):
            raise ProblemError(f"thickness.{key}: only for kind = 'raster' or 'points' (or 'release' with a raster)")
    for key in local_keys & set(t):
        if kind not in SURVEY_KINDS:
            raise ProblemError(f"thickness.{key}: only for kind = 'raster' or 'points'")
    for key in release_keys & set(t):
        if kind != "release":
            raise ProblemError(f"thickness.{key}: only for kind = 'release'")
    if kind == "release" and "raster" in t and "field" in t:
        raise ProblemError("thickness.field: give a thickness field or a raster, not both")
    transform = None
    if "transform" in t:
        v = t["transform"]
        if not isinstance(v, list) or len(v) != 6:
            raise ProblemError("thickness.transform: needs six numbers [a, b, c, d, e, f]")
        transform = tuple(_as_float("thickness.transform", x) for x in v)
    band = t.get("band", 1)
    if isinstance(band, bool) or not isinstance(band, int):
        raise ProblemError(f"thickness.band: must be an integer, got {band!r}")
    return Thickness(
        outside=_str("thickness.outside", t, default="error"),
        measured=_str("thickness.measured", t, default="normal"),
        band=band,
        kind=_str("thickness.kind", t, required=True),
        value=_num("thickness.value", t),
        center=_point("thickness.center", t.get("center", (0.0, 0.0))),
        radius=_num("thickness.radius", t),
        height=_num("thickness.height", t),
        expression=_str("thickness.expression", t),
        file=_str("thickness.file", t),
        layer=_str("thickness.layer", t),
        field=_str("thickness.field", t, default="thickness"),
        raster=_str("thickness.raster", t),
        coordinates=_str("thickness.coordinates", t, default="map"),
        transform=transform,
    )


def _parse_walls(w, i, domain: Domain, resolve, sources) -> list[Wall]:
    """The walls of one [[walls]] table: a segment, a position (interval), or every straight piece
    of the lines of a vector file (``onset.model.vector_toml``)."""
    key = f"walls[{i}]"
    if not isinstance(w, Mapping):
        raise ProblemError(f"{key}: must be a table")
    _no_unknown(key, w, {"segment", "position", "height", "file", "layer", "height_field"})
    given = [k for k in ("segment", "position", "file") if k in w]
    if len(given) != 1:
        raise ProblemError(
            f"{key}.segment: give segment = [[x, y], [x, y]], file = 'walls.gpkg' (or position = x on an interval)"
        )
    height = _num(f"{key}.height", w)
    if height is not None:
        check_range(f"{key}.height", height, 0.0, 1e7)
    if "height_field" in w and "file" not in w:
        raise ProblemError(f"{key}.height_field: only with {key}.file")
    if "layer" in w and "file" not in w:
        raise ProblemError(f"{key}.layer: only with {key}.file")
    if "file" in w:
        if domain.dim != 2:
            raise ProblemError(f"{key}.file: only for a 2D domain")
        from .vector_toml import walls_from_file

        walls, src = walls_from_file(w, key, resolve, height)
        sources.append(src)
        return walls
    if "position" in w:
        if domain.dim != 1:
            raise ProblemError(f"{key}.position: only for shape = 'interval' (use segment)")
        x = _num(f"{key}.position", w)
        return [Wall(start=(x, 0.0), end=(x, 0.0), height=height, label=key)]
    seg = _points(f"{key}.segment", w["segment"])
    if len(seg) != 2:
        raise ProblemError(f"{key}.segment: needs exactly two points")
    if domain.dim == 2 and seg[0] == seg[1]:
        raise ProblemError(f"{key}.segment: the two end points coincide")
    return [Wall(start=seg[0], end=seg[1], height=height, label=key)]


def _order(value) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value not in (1, 2):
        raise ProblemError(f"dynamics.order: must be 1 or 2 (got {value!r})")
    return value


def _parse_dynamics(d) -> DynamicsSettings:
    if not isinstance(d, Mapping):
        raise ProblemError("[dynamics]: must be a table")
    _no_unknown(
        "dynamics",
        d,
        {
            "t_end",
            "cfl",
            "output_interval",
            "dry_threshold",
            "initial_velocity",
            "dt_max",
            "transport",
            "order",
            "stop_at_arrest",
            "velocity",
            "alg2",
        },
    )
    velocity = _parse_velocity(d)
    sa = d.get("stop_at_arrest", True)
    if not isinstance(sa, bool):
        raise ProblemError("dynamics.stop_at_arrest: must be true or false")
    return DynamicsSettings(
        t_end=_num("dynamics.t_end", d, default=10.0),
        cfl=_num("dynamics.cfl", d, default=0.5),
        output_interval=_num("dynamics.output_interval", d),
        dry_threshold=_num("dynamics.dry_threshold", d, default=1e-4),
        initial_velocity=_point("dynamics.initial_velocity", d.get("initial_velocity", (0.0, 0.0))),
        dt_max=_num("dynamics.dt_max", d),
        transport=_str("dynamics.transport", d, default="upwind"),
        order=_order(d.get("order", 1)),
        stop_at_arrest=sa,
        velocity=velocity,
    )


VELOCITY_KEYS = {"solver", "tolerance", "max_iterations"}


def _parse_velocity(d) -> VelocitySettings:
    """[dynamics.velocity] (solver, tolerance, max_iterations and a table of the solver's own
    options named after it), or its older spelling [dynamics.alg2] (penalty, tolerance,
    max_iterations: the ALG2 solver with its penalty option); not both."""
    if "velocity" in d and "alg2" in d:
        raise ProblemError(
            "dynamics.alg2: give the velocity solver in [dynamics.velocity] only ([dynamics.alg2] is its older name)"
        )
    if "alg2" in d:
        a = d["alg2"]
        if not isinstance(a, Mapping):
            raise ProblemError("dynamics.alg2: must be a table")
        _no_unknown("dynamics.alg2", a, {"penalty", "tolerance", "max_iterations"})
        options = () if "penalty" not in a else (("penalty", _num("dynamics.alg2.penalty", a)),)
        return _velocity_settings("dynamics.alg2", a, "alg2", options)
    v = d.get("velocity", {})
    if not isinstance(v, Mapping):
        raise ProblemError("dynamics.velocity: must be a table")
    solver = _str("dynamics.velocity.solver", v, default="alg2")
    for k in v:
        if k not in VELOCITY_KEYS and k != solver:
            raise ProblemError(
                f"dynamics.velocity.{k}: unknown key (allowed: {', '.join(sorted(VELOCITY_KEYS))} "
                f"and the table [dynamics.velocity.{solver}] of the solver's options)"
            )
    table = v.get(solver, {})
    if not isinstance(table, Mapping):
        raise ProblemError(f"dynamics.velocity.{solver}: must be a table (the options of the solver {solver!r})")
    for k, x in table.items():
        if isinstance(x, Mapping) or isinstance(x, list):
            raise ProblemError(f"dynamics.velocity.{solver}.{k}: must be a number, a string or true/false")
    return _velocity_settings("dynamics.velocity", v, solver, tuple(sorted(table.items())))


def _velocity_settings(prefix: str, table, solver: str, options: tuple) -> VelocitySettings:
    mi = table.get("max_iterations", 5000)
    if not isinstance(mi, int) or isinstance(mi, bool):
        raise ProblemError(f"{prefix}.max_iterations: must be an integer")
    tol = _num(f"{prefix}.tolerance", table, default=1e-6)
    try:
        return VelocitySettings(solver=solver, tolerance=tol, max_iterations=mi, options=options)
    except ProblemError as exc:  # name the key as the file spells it
        raise ProblemError(str(exc).replace("dynamics.velocity.", f"{prefix}.", 1)) from None


def _parse_inflow(w, i, resolve=None, sources=None) -> list[Inflow]:
    """The inflow edges of one [[inflow]] table: its segment, or every straight piece of the lines
    of a vector file (all with the table's series)."""
    key = f"inflow[{i}]"
    if not isinstance(w, Mapping):
        raise ProblemError(f"{key}: must be a table")
    _no_unknown(key, w, {"segment", "thickness", "velocity", "discharge", "times", "file", "layer"})
    if ("segment" in w) == ("file" in w):
        raise ProblemError(f"{key}.segment: give segment = [[x, y], [x, y]] or file = 'inflow.gpkg', one of them")
    if "layer" in w and "file" not in w:
        raise ProblemError(f"{key}.layer: only with {key}.file")
    if "file" in w:
        from .vector_toml import inflow_segments

        segs, src = inflow_segments(w, key, resolve or _resolver(None))
        if sources is not None:
            sources.append(src)
    else:
        seg = _points(f"{key}.segment", w["segment"])
        if len(seg) != 2:
            raise ProblemError(f"{key}.segment: needs exactly two points")
        segs = [(seg[0], seg[1])]
    series = "times" in w

    def scalars(name):
        if name not in w:
            return None
        v = w[name]
        vals = v if isinstance(v, list) else [v]
        return tuple(_as_float(f"{key}.{name}", x) for x in vals)

    vel = None
    if "velocity" in w:
        v = w["velocity"]
        if series:
            vel = tuple(_point(f"{key}.velocity", p) for p in v)
        else:
            vel = (_point(f"{key}.velocity", v),)
    return [
        Inflow(
            segment=(a, b),
            thickness=scalars("thickness"),
            velocity=vel,
            discharge=scalars("discharge"),
            times=scalars("times"),
        )
        for a, b in segs
    ]


def _check_walls_inside(problem: Problem) -> None:
    dom = problem.domain
    if dom.shape == "mesh":
        return  # checked against the mesh when it is built
    tol = 1e-9 * domain_scale(dom)
    if dom.dim == 1:
        for i, w in enumerate(problem.walls):
            x = w.start[0]
            if not (dom.origin[0] - tol <= x <= dom.origin[0] + dom.length + tol):
                raise ProblemError(
                    f"walls[{i}]: position {x} is outside the domain [{dom.origin[0]}, {dom.origin[0] + dom.length}]"
                )
        return
    from shapely.geometry import LineString

    poly = domain_polygon(dom).buffer(tol)
    for i, w in enumerate(problem.walls):  # a wall may cross the boundary: the mesh takes its part inside
        if not poly.intersection(LineString([w.start, w.end])).length > tol:
            raise ProblemError(
                f"{w.label or f'walls[{i}]'}.segment: {list(w.start)} -> {list(w.end)} does not cross the domain"
            )
    edge = domain_polygon(dom).boundary.buffer(tol)  # the outline's own boundary, not the buffered one's
    for i, f in enumerate(problem.inflow):
        if not edge.covers(LineString(f.segment)):
            raise ProblemError(f"inflow[{i}].segment: not on the domain boundary")


# --------------------------------------------------------------------------
# small validators
# --------------------------------------------------------------------------
