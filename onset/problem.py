"""Problem description: a viscoplastic layer on a plane slope (MODEL.md section 1).

Frozen dataclasses hold the data in SI units with angles in radians; the TOML
loader (``load_problem``) takes angles in degrees and validates every key: an
unknown key, a missing section, a value out of range or a NaN raises
``ProblemError`` naming the key.

Sections of a problem file::

    [slope]      angle (deg, 0 <= angle < 90), gravity (m/s2, optional)
    [material]   law, density, yield_stress, friction_coefficient | friction_angle
                 + convention, viscosity, [material.viscosity_law] (optional)
    [base]       friction (Coulomb coefficient mu_f)
    [domain]     shape = interval | rectangle | disc | polygon | mesh, ...
    [thickness]  kind = uniform | dome | expression | file, ...
    [[walls]]    segment = [[x, y], [x, y]] (or position = x on an interval)
    [dynamics]   time stepping settings (used by ``dynamics``)
    [[inflow]]   inflow edges (used by ``dynamics``)
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field, asdict
from pathlib import Path
from typing import Any, Mapping

from .jsonable import jsonable

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class ProblemError(ValueError):
    """Invalid problem data; the message names the offending key."""


# --------------------------------------------------------------------------
# data
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Slope:
    """Plane slope of angle ``angle`` (rad) under gravity ``gravity`` (m/s2)."""

    angle: float
    gravity: float = 9.81

    def __post_init__(self):
        _check_range("slope.angle", self.angle, 0.0, math.pi / 2, hi_open=True)
        _check_positive("slope.gravity", self.gravity)


@dataclass(frozen=True)
class ViscosityLaw:
    """Viscosity law eta(|D|) (MODEL.md section 6); the safety factor ignores it.

    kind = "constant" (eta = Material.viscosity), "power-law"
    (eta = consistency |D|^(1/exponent - 1)).
    """

    kind: str = "constant"
    consistency: float = 0.0
    exponent: float = 1.0

    def __post_init__(self):
        if self.kind not in ("constant", "power-law"):
            raise ProblemError(f"material.viscosity_law.kind: unknown law {self.kind!r} "
                               "(expected 'constant' or 'power-law')")
        if self.kind == "power-law":
            _check_positive("material.viscosity_law.consistency", self.consistency)
            _check_positive("material.viscosity_law.exponent", self.exponent)


@dataclass(frozen=True)
class Material:
    """Viscoplastic material: yield limit kappa(p) = yield_stress + friction_coefficient * p.

    density rho (kg/m3), yield_stress kappa0 (Pa), friction_coefficient mu (-),
    viscosity eta (Pa s). law is "bingham" (mu = 0) or "drucker-prager".
    """

    law: str
    density: float
    yield_stress: float
    friction_coefficient: float = 0.0
    viscosity: float = 0.0
    viscosity_law: ViscosityLaw = field(default_factory=ViscosityLaw)

    def __post_init__(self):
        if self.law not in ("bingham", "drucker-prager"):
            raise ProblemError(f"material.law: unknown law {self.law!r} "
                               "(expected 'bingham' or 'drucker-prager')")
        _check_positive("material.density", self.density)
        _check_nonneg("material.yield_stress", self.yield_stress)
        _check_nonneg("material.friction_coefficient", self.friction_coefficient)
        _check_nonneg("material.viscosity", self.viscosity)
        if self.law == "bingham" and self.friction_coefficient != 0.0:
            raise ProblemError("material.friction_coefficient: must be 0 for law = 'bingham' "
                               "(use law = 'drucker-prager')")


@dataclass(frozen=True)
class Base:
    """Basal Coulomb contact with friction coefficient mu_f (-)."""

    friction: float = 0.0

    def __post_init__(self):
        _check_nonneg("base.friction", self.friction)


@dataclass(frozen=True)
class Domain:
    """Plan-view domain omega (m).

    shape: "interval" (0 < x < length), "rectangle" ([0, length] x [0, width]),
    "disc" (centre, radius), "polygon" (vertices, holes), "mesh" (file).
    mesh_size is the target edge length. ``structured`` chooses a tensor mesh
    for intervals and rectangles (diagonals all one way).
    """

    shape: str
    mesh_size: float
    length: float | None = None
    width: float | None = None
    radius: float | None = None
    center: tuple[float, float] = (0.0, 0.0)
    origin: tuple[float, float] = (0.0, 0.0)
    vertices: tuple[tuple[float, float], ...] = ()
    holes: tuple[tuple[tuple[float, float], ...], ...] = ()
    file: str | None = None

    @property
    def dim(self) -> int:
        return 1 if self.shape == "interval" else 2

    def __post_init__(self):
        shapes = ("interval", "rectangle", "disc", "polygon", "mesh")
        if self.shape not in shapes:
            raise ProblemError(f"domain.shape: unknown shape {self.shape!r} (expected one of {shapes})")
        if self.shape != "mesh":
            _check_positive("domain.mesh_size", self.mesh_size)
        if self.shape in ("interval", "rectangle"):
            if self.length is None:
                raise ProblemError(f"domain.length: required for shape = {self.shape!r}")
            _check_positive("domain.length", self.length)
        if self.shape == "rectangle":
            if self.width is None:
                raise ProblemError("domain.width: required for shape = 'rectangle'")
            _check_positive("domain.width", self.width)
        if self.shape == "disc":
            if self.radius is None:
                raise ProblemError("domain.radius: required for shape = 'disc'")
            _check_positive("domain.radius", self.radius)
        if self.shape == "polygon":
            if len(self.vertices) < 3:
                raise ProblemError("domain.vertices: a polygon needs at least 3 vertices")
            _check_polygon(self.vertices, self.holes)
        if self.shape == "mesh" and not self.file:
            raise ProblemError("domain.file: required for shape = 'mesh'")
        for name in ("center", "origin"):
            for c in getattr(self, name):
                _check_finite(f"domain.{name}", c)


@dataclass(frozen=True)
class Thickness:
    """Initial thickness h(x) >= 0 (m).

    kind: "uniform" (value), "dome" (paraboloid cap: height * max(0, 1 - r^2/radius^2)
    around center), "expression" (a formula in x, y), "file" (one value per mesh
    cell, or per mesh node, in a text/npy file).
    """

    kind: str
    value: float | None = None
    center: tuple[float, float] = (0.0, 0.0)
    radius: float | None = None
    height: float | None = None
    expression: str | None = None
    file: str | None = None

    def __post_init__(self):
        kinds = ("uniform", "dome", "expression", "file")
        if self.kind not in kinds:
            raise ProblemError(f"thickness.kind: unknown kind {self.kind!r} (expected one of {kinds})")
        if self.kind == "uniform":
            if self.value is None:
                raise ProblemError("thickness.value: required for kind = 'uniform'")
            _check_nonneg("thickness.value", self.value)
        if self.kind == "dome":
            for key in ("radius", "height"):
                if getattr(self, key) is None:
                    raise ProblemError(f"thickness.{key}: required for kind = 'dome'")
            _check_positive("thickness.radius", self.radius)
            _check_nonneg("thickness.height", self.height)
            for c in self.center:
                _check_finite("thickness.center", c)
        if self.kind == "expression":
            if not self.expression:
                raise ProblemError("thickness.expression: required for kind = 'expression'")
            from .thickness import compile_expression
            compile_expression(self.expression)  # raises ProblemError on bad syntax/names
        if self.kind == "file" and not self.file:
            raise ProblemError("thickness.file: required for kind = 'file'")


@dataclass(frozen=True)
class Wall:
    """A wall (barrier): the segment from ``start`` to ``end`` (m) where the velocity is zero.

    On an interval domain a wall is a point: start == end == (x, 0).
    """

    start: tuple[float, float]
    end: tuple[float, float]

    def __post_init__(self):
        for c in (*self.start, *self.end):
            _check_finite("walls.segment", c)


@dataclass(frozen=True)
class Alg2Settings:
    """Augmented Lagrangian (ALG2) settings: penalty r (Pa s), tolerance (relative), max_iterations."""

    penalty: float | None = None
    tolerance: float = 1e-6
    max_iterations: int = 5000

    def __post_init__(self):
        if self.penalty is not None:
            _check_positive("dynamics.alg2.penalty", self.penalty)
        _check_positive("dynamics.alg2.tolerance", self.tolerance)
        if int(self.max_iterations) != self.max_iterations or self.max_iterations < 1:
            raise ProblemError("dynamics.alg2.max_iterations: must be a positive integer")


@dataclass(frozen=True)
class DynamicsSettings:
    """Time stepping: t_end (s), cfl (-), output_interval (s), dry_threshold (m),
    initial_velocity (m/s, uniform over the wet layer), dt_max (s, optional)."""

    t_end: float = 10.0
    cfl: float = 0.5
    output_interval: float | None = None
    dry_threshold: float = 1e-4
    initial_velocity: tuple[float, float] = (0.0, 0.0)
    dt_max: float | None = None
    transport: str = "upwind"
    stop_at_arrest: bool = True
    alg2: Alg2Settings = field(default_factory=Alg2Settings)

    def __post_init__(self):
        _check_positive("dynamics.t_end", self.t_end)
        _check_range("dynamics.cfl", self.cfl, 0.0, 1.0, lo_open=True)
        if self.output_interval is not None:
            _check_positive("dynamics.output_interval", self.output_interval)
        _check_nonneg("dynamics.dry_threshold", self.dry_threshold)
        if self.dt_max is not None:
            _check_positive("dynamics.dt_max", self.dt_max)
        for c in self.initial_velocity:
            _check_finite("dynamics.initial_velocity", c)
        if self.transport not in ("upwind", "none"):
            raise ProblemError(f"dynamics.transport: unknown scheme {self.transport!r} "
                               "(expected 'upwind' or 'none')")


@dataclass(frozen=True)
class Inflow:
    """An inflow edge: boundary segment where fluid enters.

    Either thickness (m) and velocity (m/s) or discharge (m2/s, per unit edge
    length, normal to the edge). ``times`` (s) makes thickness/velocity/discharge
    time series (piecewise linear); without it they are constants.
    """

    segment: tuple[tuple[float, float], tuple[float, float]]
    thickness: tuple[float, ...] | None = None
    velocity: tuple[tuple[float, float], ...] | None = None
    discharge: tuple[float, ...] | None = None
    times: tuple[float, ...] | None = None

    def __post_init__(self):
        has_hv = self.thickness is not None or self.velocity is not None
        if has_hv == (self.discharge is not None):
            raise ProblemError("inflow: give either thickness and velocity, or discharge")
        if has_hv and (self.thickness is None or self.velocity is None):
            raise ProblemError("inflow: thickness and velocity go together")
        n = None if self.times is None else len(self.times)
        for key in ("thickness", "velocity", "discharge"):
            vals = getattr(self, key)
            if vals is None:
                continue
            if n is not None and len(vals) != n:
                raise ProblemError(f"inflow.{key}: needs {n} values, one per entry of inflow.times")
            if n is None and len(vals) != 1:
                raise ProblemError(f"inflow.{key}: a time series needs inflow.times")
        for t in self.thickness or ():
            _check_nonneg("inflow.thickness", t)
        for q in self.discharge or ():
            _check_nonneg("inflow.discharge", q)
        if self.times is not None:
            if any(b <= a for a, b in zip(self.times, self.times[1:])):
                raise ProblemError("inflow.times: must increase")


@dataclass(frozen=True)
class Problem:
    """A layer on a slope: geometry, material, basal contact, thickness, walls (+ dynamics)."""

    slope: Slope
    material: Material
    base: Base
    domain: Domain
    thickness: Thickness
    walls: tuple[Wall, ...] = ()
    dynamics: DynamicsSettings | None = None
    inflow: tuple[Inflow, ...] = ()
    source: str | None = None  # directory that relative file names refer to

    def to_dict(self) -> dict:
        """The parsed input in SI units (angles in degrees, as in the files)."""
        d = asdict(self)
        d["slope"]["angle_degrees"] = math.degrees(self.slope.angle)
        d["slope"]["angle_radians"] = d["slope"].pop("angle")
        return jsonable(d)

    def resolve(self, name: str) -> Path:
        p = Path(name)
        if not p.is_absolute() and self.source:
            p = Path(self.source) / p
        return p


# --------------------------------------------------------------------------
# TOML
# --------------------------------------------------------------------------
_SECTIONS = {"slope", "material", "base", "domain", "thickness", "walls", "dynamics", "inflow"}
_REQUIRED = ("slope", "material", "base", "domain", "thickness")


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file (TOML). Raises ProblemError naming the bad key."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ProblemError(f"{path}: cannot read problem file ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"{path}: not valid TOML ({exc})") from None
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
    _no_unknown("slope", s, {"angle", "gravity"})
    angle = _num("slope.angle", s, required=True)
    _check_range("slope.angle", angle, 0.0, 90.0, hi_open=True)
    slope = Slope(angle=math.radians(angle), gravity=_num("slope.gravity", s, default=9.81))

    material = _parse_material(data["material"])

    b = data["base"]
    _no_unknown("base", b, {"friction"})
    base = Base(friction=_num("base.friction", b, default=0.0))

    domain = _parse_domain(data["domain"])
    thickness = _parse_thickness(data["thickness"])

    walls_raw = data.get("walls", [])
    if not isinstance(walls_raw, list):
        raise ProblemError("walls: must be an array of tables ([[walls]])")
    walls = tuple(_parse_wall(w, i, domain) for i, w in enumerate(walls_raw))

    dynamics = _parse_dynamics(data["dynamics"]) if "dynamics" in data else None
    inflow_raw = data.get("inflow", [])
    if not isinstance(inflow_raw, list):
        raise ProblemError("inflow: must be an array of tables ([[inflow]])")
    inflow = tuple(_parse_inflow(w, i) for i, w in enumerate(inflow_raw))

    problem = Problem(slope=slope, material=material, base=base, domain=domain,
                      thickness=thickness, walls=walls, dynamics=dynamics, inflow=inflow,
                      source=source)
    _check_walls_inside(problem)
    return problem


def _parse_material(m) -> Material:
    keys = {"law", "density", "yield_stress", "friction_coefficient", "friction_angle",
            "convention", "viscosity", "viscosity_law"}
    _no_unknown("material", m, keys)
    law = _str("material.law", m, required=True)
    if "friction_coefficient" in m and "friction_angle" in m:
        raise ProblemError("material.friction_angle: give friction_coefficient or friction_angle, not both")
    if "convention" in m and "friction_angle" not in m:
        raise ProblemError("material.convention: only meaningful with material.friction_angle")
    if "friction_angle" in m:
        phi_deg = _num("material.friction_angle", m)
        _check_range("material.friction_angle", phi_deg, 0.0, 90.0, hi_open=True)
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
        vlaw = ViscosityLaw(kind=_str("material.viscosity_law.kind", vl, required=True),
                            consistency=_num("material.viscosity_law.consistency", vl, default=0.0),
                            exponent=_num("material.viscosity_law.exponent", vl, default=1.0))
    return Material(law=law,
                    density=_num("material.density", m, required=True),
                    yield_stress=_num("material.yield_stress", m, required=True),
                    friction_coefficient=mu,
                    viscosity=_num("material.viscosity", m, default=0.0),
                    viscosity_law=vlaw)


def _parse_domain(d) -> Domain:
    _no_unknown("domain", d, {"shape", "length", "width", "radius", "center", "origin",
                              "mesh_size", "vertices", "holes", "file"})
    shape = _str("domain.shape", d, required=True)
    mesh_size = _num("domain.mesh_size", d, required=shape != "mesh", default=0.0)
    vertices = _points("domain.vertices", d.get("vertices", []))
    holes_raw = d.get("holes", [])
    if not isinstance(holes_raw, list):
        raise ProblemError("domain.holes: must be a list of polygons")
    holes = tuple(_points(f"domain.holes[{i}]", h) for i, h in enumerate(holes_raw))
    return Domain(shape=shape, mesh_size=mesh_size,
                  length=_num("domain.length", d), width=_num("domain.width", d),
                  radius=_num("domain.radius", d),
                  center=_point("domain.center", d.get("center", (0.0, 0.0))),
                  origin=_point("domain.origin", d.get("origin", (0.0, 0.0))),
                  vertices=vertices, holes=holes,
                  file=_str("domain.file", d))


def _parse_thickness(t) -> Thickness:
    _no_unknown("thickness", t, {"kind", "value", "center", "radius", "height", "expression", "file"})
    return Thickness(kind=_str("thickness.kind", t, required=True),
                     value=_num("thickness.value", t),
                     center=_point("thickness.center", t.get("center", (0.0, 0.0))),
                     radius=_num("thickness.radius", t),
                     height=_num("thickness.height", t),
                     expression=_str("thickness.expression", t),
                     file=_str("thickness.file", t))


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


def _parse_dynamics(d) -> DynamicsSettings:
    if not isinstance(d, Mapping):
        raise ProblemError("[dynamics]: must be a table")
    _no_unknown("dynamics", d, {"t_end", "cfl", "output_interval", "dry_threshold",
                                "initial_velocity", "dt_max", "transport", "stop_at_arrest", "alg2"})
    a = d.get("alg2", {})
    if not isinstance(a, Mapping):
        raise ProblemError("dynamics.alg2: must be a table")
    _no_unknown("dynamics.alg2", a, {"penalty", "tolerance", "max_iterations"})
    mi = a.get("max_iterations", 5000)
    if not isinstance(mi, int) or isinstance(mi, bool):
        raise ProblemError("dynamics.alg2.max_iterations: must be an integer")
    alg2 = Alg2Settings(penalty=_num("dynamics.alg2.penalty", a),
                        tolerance=_num("dynamics.alg2.tolerance", a, default=1e-6),
                        max_iterations=mi)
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
        stop_at_arrest=sa,
        alg2=alg2)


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
    return Inflow(segment=(seg[0], seg[1]), thickness=scalars("thickness"), velocity=vel,
                  discharge=scalars("discharge"), times=scalars("times"))


def _check_walls_inside(problem: Problem) -> None:
    dom = problem.domain
    if dom.shape == "mesh":
        return  # checked against the mesh when it is built
    tol = 1e-9 * _domain_scale(dom)
    if dom.dim == 1:
        for i, w in enumerate(problem.walls):
            x = w.start[0]
            if not (dom.origin[0] - tol <= x <= dom.origin[0] + dom.length + tol):
                raise ProblemError(f"walls[{i}]: position {x} is outside the domain "
                                   f"[{dom.origin[0]}, {dom.origin[0] + dom.length}]")
        return
    from shapely.geometry import LineString
    poly = domain_polygon(dom).buffer(tol)
    for i, w in enumerate(problem.walls):
        if not poly.covers(LineString([w.start, w.end])):
            raise ProblemError(f"walls[{i}].segment: {list(w.start)} -> {list(w.end)} "
                               "is not inside the domain")
    for i, f in enumerate(problem.inflow):
        if not poly.boundary.buffer(tol).covers(LineString(f.segment)):
            raise ProblemError(f"inflow[{i}].segment: not on the domain boundary")


def domain_polygon(dom: Domain):
    """The shapely polygon of a 2D generated domain (a disc as a polygon of edge ~ mesh_size)."""
    from shapely.geometry import Polygon
    if dom.shape == "rectangle":
        x0, y0 = dom.origin
        return Polygon([(x0, y0), (x0 + dom.length, y0), (x0 + dom.length, y0 + dom.width),
                        (x0, y0 + dom.width)])
    if dom.shape == "disc":
        n = max(12, int(math.ceil(2 * math.pi * dom.radius / dom.mesh_size)))
        cx, cy = dom.center
        a = [2 * math.pi * k / n for k in range(n)]
        return Polygon([(cx + dom.radius * math.cos(t), cy + dom.radius * math.sin(t)) for t in a])
    if dom.shape == "polygon":
        return Polygon(dom.vertices, holes=list(dom.holes))
    raise ProblemError(f"domain.shape: {dom.shape!r} has no polygon")


def _domain_scale(dom: Domain) -> float:
    vals = [v for v in (dom.length, dom.width, dom.radius) if v]
    for p in dom.vertices:
        vals.extend(abs(c) for c in p)
    return max(vals + [1.0])


def _check_polygon(vertices, holes) -> None:
    from shapely.geometry import Polygon
    from shapely.validation import explain_validity
    outer = Polygon(vertices)
    if not outer.is_valid or outer.area <= 0:
        raise ProblemError(f"domain.vertices: not a simple polygon ({explain_validity(outer)})")
    for i, h in enumerate(holes):
        hp = Polygon(h)
        if len(h) < 3 or not hp.is_valid or hp.area <= 0:
            raise ProblemError(f"domain.holes[{i}]: not a simple polygon")
        if not outer.contains(hp):
            raise ProblemError(f"domain.holes[{i}]: not strictly inside domain.vertices")
        for j, h2 in enumerate(holes[:i]):
            if hp.intersects(Polygon(h2)):
                raise ProblemError(f"domain.holes[{i}]: overlaps domain.holes[{j}]")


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
    _check_finite(key, v)
    return v


def _num(key, table, required=False, default=None):
    name = key.rsplit(".", 1)[-1]
    if name not in table:
        if required:
            raise ProblemError(f"{key}: missing (required)")
        return default
    return _as_float(key, table[name])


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


def _check_finite(key, v):
    if not math.isfinite(v):
        raise ProblemError(f"{key}: must be finite, got {v}")


def _check_positive(key, v):
    _check_finite(key, v)
    if not v > 0:
        raise ProblemError(f"{key}: must be > 0, got {v}")


def _check_nonneg(key, v):
    _check_finite(key, v)
    if v < 0:
        raise ProblemError(f"{key}: must be >= 0, got {v}")


def _check_range(key, v, lo, hi, lo_open=False, hi_open=False):
    _check_finite(key, v)
    bad_lo = v <= lo if lo_open else v < lo
    bad_hi = v >= hi if hi_open else v > hi
    if bad_lo or bad_hi:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ProblemError(f"{key}: must be in {lb}{lo}, {hi}{rb}, got {v}")
