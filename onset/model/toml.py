"""Problem files (TOML): ``load_problem`` reads and validates one, angles in degrees.

Every key is checked: an unknown key, a missing section, a value out of range or a NaN raises
``ProblemError`` naming the key.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .errors import ProblemError
from .geometry import domain_polygon, domain_scale
from .problem import SURVEY_KINDS, Base, Domain, Material, Problem, Slope, Thickness, ViscosityLaw, Wall
from .settings import Alg2Settings, DynamicsSettings, Inflow
from .validate import check_finite, check_range

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

_SECTIONS = {"slope", "material", "base", "domain", "thickness", "walls", "dynamics", "inflow", "site"}
_REQUIRED = ("slope", "material", "base", "domain", "thickness")


# A problem file is a few kilobytes; a larger "problem file" is the wrong file.
MAX_PROBLEM_FILE_BYTES = 10_000_000


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file (TOML, UTF-8). Raises ProblemError naming the bad key
    (or the file, when it is unreadable, not UTF-8 text, larger than 10 MB or not TOML)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_PROBLEM_FILE_BYTES + 1)
    except OSError as exc:
        raise ProblemError(f"{path}: cannot read problem file ({exc.strerror})") from None
    if len(raw) > MAX_PROBLEM_FILE_BYTES:
        raise ProblemError(f"{path}: larger than {MAX_PROBLEM_FILE_BYTES} bytes, not a problem file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProblemError(
            f"{path}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start}); save it as UTF-8"
        ) from None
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
        if sec not in data:
            raise ProblemError(f"[{sec}]: missing section")
        if not isinstance(data[sec], Mapping):
            raise ProblemError(f"[{sec}]: must be a table")

    s = data["slope"]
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

    domain = _parse_domain(data["domain"])
    thickness = _parse_thickness(data["thickness"])
    site = None
    if "site" in data:  # map coordinates: the frame, then the geometry in the slope frame
        from . import site_toml

        domain = site_toml.domain_on_map(data["site"], data["domain"], domain)
        site = site_toml.read_site(data["site"], s, domain, _resolver(source))
        domain = site_toml.domain_to_slope(domain, site)
        site = site_toml.adopt_survey_crs(site, thickness, _resolver(source))
        angle = site.angle_degrees
    else:
        angle = _num("slope.angle", s, required=True)
        check_range("slope.angle", angle, 0.0, 90.0, hi_open=True)
    slope = Slope(angle_degrees=angle, gravity=_num("slope.gravity", s, default=9.81))

    walls_raw = data.get("walls", [])
    if not isinstance(walls_raw, list):
        raise ProblemError("walls: must be an array of tables ([[walls]])")
    walls = tuple(_parse_wall(w, i, domain) for i, w in enumerate(walls_raw))

    dynamics = _parse_dynamics(data["dynamics"]) if "dynamics" in data else None
    inflow_raw = data.get("inflow", [])
    if not isinstance(inflow_raw, list):
        raise ProblemError("inflow: must be an array of tables ([[inflow]])")
    inflow = tuple(_parse_inflow(w, i) for i, w in enumerate(inflow_raw))
    if site is not None:
        walls = tuple(site_toml.wall_to_slope(w, site) for w in walls)
        inflow = tuple(site_toml.inflow_to_slope(f, site) for f in inflow)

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
    )
    _check_walls_inside(problem)
    _check_survey_covers(problem)
    return problem


def _resolver(source: str | None):
    def resolve(name: str) -> Path:
        p = Path(name)
        return Path(source) / p if source and not p.is_absolute() else p

    return resolve


def _check_survey_covers(problem: Problem) -> None:
    """Read a survey thickness now (bad files fail before anything runs) and, with
    thickness.outside = 'error', evaluate it on points of the domain spaced by mesh_size."""
    if problem.thickness.kind not in SURVEY_KINDS:
        return
    from .survey import domain_samples
    from .thickness import thickness_from_spec

    h = thickness_from_spec(problem.thickness, problem.domain.dim, resolve=problem.resolve)
    if problem.thickness.outside == "error" and problem.domain.shape != "mesh":
        h(domain_samples(problem.domain))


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


def _parse_domain(d) -> Domain:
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
        file=_str("domain.file", d),
        max_cells=_int("domain.max_cells", d),
    )


def _parse_thickness(t) -> Thickness:
    survey_keys = {"outside", "measured", "band"}
    _no_unknown("thickness", t, {"kind", "value", "center", "radius", "height", "expression", "file"} | survey_keys)
    kind = _str("thickness.kind", t, required=True)
    for key in survey_keys & set(t):
        if kind not in SURVEY_KINDS:
            raise ProblemError(f"thickness.{key}: only for kind = 'raster' or 'points'")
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
    )


def _parse_wall(w, i, domain: Domain) -> Wall:
    key = f"walls[{i}]"
    if not isinstance(w, Mapping):
        raise ProblemError(f"{key}: must be a table")
    _no_unknown(key, w, {"segment", "position"})
    if ("segment" in w) == ("position" in w):
        raise ProblemError(f"{key}.segment: give segment = [[x, y], [x, y]] (or position = x on an interval)")
    if "position" in w:
        if domain.dim != 1:
            raise ProblemError(f"{key}.position: only for shape = 'interval' (use segment)")
        x = _num(f"{key}.position", w)
        return Wall(start=(x, 0.0), end=(x, 0.0))
    seg = _points(f"{key}.segment", w["segment"])
    if len(seg) != 2:
        raise ProblemError(f"{key}.segment: needs exactly two points")
    if domain.dim == 2 and seg[0] == seg[1]:
        raise ProblemError(f"{key}.segment: the two end points coincide")
    return Wall(start=seg[0], end=seg[1])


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
            "alg2",
        },
    )
    a = d.get("alg2", {})
    if not isinstance(a, Mapping):
        raise ProblemError("dynamics.alg2: must be a table")
    _no_unknown("dynamics.alg2", a, {"penalty", "tolerance", "max_iterations"})
    mi = a.get("max_iterations", 5000)
    if not isinstance(mi, int) or isinstance(mi, bool):
        raise ProblemError("dynamics.alg2.max_iterations: must be an integer")
    alg2 = Alg2Settings(
        penalty=_num("dynamics.alg2.penalty", a),
        tolerance=_num("dynamics.alg2.tolerance", a, default=1e-6),
        max_iterations=mi,
    )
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
        alg2=alg2,
    )


def _parse_inflow(w, i) -> Inflow:
    key = f"inflow[{i}]"
    if not isinstance(w, Mapping):
        raise ProblemError(f"{key}: must be a table")
    _no_unknown(key, w, {"segment", "thickness", "velocity", "discharge", "times"})
    if "segment" not in w:
        raise ProblemError(f"{key}.segment: required")
    seg = _points(f"{key}.segment", w["segment"])
    if len(seg) != 2:
        raise ProblemError(f"{key}.segment: needs exactly two points")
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
    return Inflow(
        segment=(seg[0], seg[1]),
        thickness=scalars("thickness"),
        velocity=vel,
        discharge=scalars("discharge"),
        times=scalars("times"),
    )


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
            raise ProblemError(f"walls[{i}].segment: {list(w.start)} -> {list(w.end)} does not cross the domain")
    for i, f in enumerate(problem.inflow):
        if not poly.boundary.buffer(tol).covers(LineString(f.segment)):
            raise ProblemError(f"inflow[{i}].segment: not on the domain boundary")


# --------------------------------------------------------------------------
# small validators
# --------------------------------------------------------------------------
def _no_unknown(prefix, table, allowed):
    for k in table:
        if k not in allowed:
            where = f"{prefix}.{k}" if prefix else k
            raise ProblemError(f"{where}: unknown key (allowed: {', '.join(sorted(allowed))})")


def _as_float(key, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ProblemError(f"{key}: must be a number, got {v!r}")
    v = float(v)
    check_finite(key, v)
    return v


def _num(key, table, required=False, default=None):
    name = key.rsplit(".", 1)[-1]
    if name not in table:
        if required:
            raise ProblemError(f"{key}: missing (required)")
        return default
    return _as_float(key, table[name])


def _int(key, table, default=None):
    name = key.rsplit(".", 1)[-1]
    if name not in table:
        return default
    v = table[name]
    if isinstance(v, bool) or not isinstance(v, int):
        raise ProblemError(f"{key}: must be a whole number, got {v!r}")
    return v


def _str(key, table, required=False, default=None):
    name = key.rsplit(".", 1)[-1]
    if name not in table:
        if required:
            raise ProblemError(f"{key}: missing (required)")
        return default
    v = table[name]
    if not isinstance(v, str):
        raise ProblemError(f"{key}: must be a string, got {v!r}")
    return v


def _point(key, v) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise ProblemError(f"{key}: must be a pair [x, y], got {v!r}")
    return (_as_float(key, v[0]), _as_float(key, v[1]))


def _points(key, v) -> tuple[tuple[float, float], ...]:
    if not isinstance(v, (list, tuple)):
        raise ProblemError(f"{key}: must be a list of [x, y] pairs")
    return tuple(_point(key, p) for p in v)
