"""The problem: a viscoplastic layer on a plane slope, as frozen dataclasses (SI units).

Angles are in degrees wherever a person types them (the TOML files, the command line and the
fields of these classes: ``Slope.angle_degrees``); radians appear only inside the computations
(``Slope.angle_radians``, ``ShallowLaw.angle_radians``). Every class checks its fields on
construction and raises ``ProblemError`` naming the key, as the TOML reader (``onset.model.toml``)
does for a file.

Sections of a problem file::

    [slope]      angle (deg, 0 <= angle < 90), gravity (m/s2, optional)
    [material]   law, density, yield_stress, friction_coefficient | friction_angle
                 + convention, viscosity, [material.viscosity_law] (optional)
    [base]       friction (Coulomb coefficient mu_f), strength_cap (optional, false)
    [domain]     shape = interval | rectangle | disc | polygon | mesh, ...
    [thickness]  kind = uniform | dome | expression | file | raster | points, ...
    [[walls]]    segment = [[x, y], [x, y]] (or position = x on an interval)
    [dynamics]   time stepping settings (used by ``dynamics``)
    [[inflow]]   inflow edges (used by ``dynamics``)
    [site]       azimuth (deg, downslope, clockwise from north), origin, crs, elevation:
                 coordinates in map units (easting, northing), see ``onset.model.site``
    [bed]        expression | file (a DEM on the site), max_slope (deg): the bed instead of the
                 plane, see ``onset.model.bed`` and ``onset.model.bed_toml``

``Problem.with_(material__yield_stress=400.0)`` (or ``onset.vary(problem, {"material.yield_stress":
400.0})``) is the problem with one or more fields changed (``onset.model.vary``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

from .bed import Bed, check_bed_frame
from .errors import ProblemError
from .expression import compile_expression
from .geometry import check_polygon
from .jsonable import jsonable
from .settings import DynamicsSettings, Inflow
from .site import SiteFrame
from .survey import OUTSIDE_RULES
from .validate import (
    MAX_CELLS_LIMIT,
    MAX_DENSITY,
    MAX_EXTENT,
    MAX_FRICTION,
    MAX_GRAVITY,
    MAX_STRESS,
    MAX_THICKNESS,
    MAX_VISCOSITY,
    MIN_EXTENT,
    check_at_least,
    check_at_most,
    check_finite,
    check_nonneg,
    check_positive,
    check_range,
)

SURVEY_KINDS = ("raster", "points")  # thickness kinds read from survey files
FILE_KINDS = (*SURVEY_KINDS, "release")  # thickness kinds whose files are in map coordinates on a site


@dataclass(frozen=True)
class Slope:
    """Plane slope of angle ``angle_degrees`` (degrees, 0 <= angle < 90) under gravity
    ``gravity`` (m/s2)."""

    angle_degrees: float
    gravity: float = 9.81

    def __post_init__(self):
        check_range("slope.angle", self.angle_degrees, 0.0, 90.0, hi_open=True)
        check_positive("slope.gravity", self.gravity)
        check_at_most("slope.gravity", self.gravity, MAX_GRAVITY, "m/s2")

    @property
    def angle_radians(self) -> float:
        """The slope angle theta in radians (for the computations)."""
        return math.radians(self.angle_degrees)


@dataclass(frozen=True)
class ViscosityLaw:
    """Viscosity law eta(|D|) (docs/model.md, section 6); the safety factor ignores it.

    kind = "constant" (eta = Material.viscosity), "power-law"
    (eta = consistency |D|^(1/exponent - 1)).
    """

    kind: str = "constant"
    consistency: float = 0.0
    exponent: float = 1.0

    def __post_init__(self):
        if self.kind not in ("constant", "power-law"):
            raise ProblemError(
                f"material.viscosity_law.kind: unknown law {self.kind!r} (expected 'constant' or 'power-law')"
            )
        if self.kind == "power-law":
            check_positive("material.viscosity_law.consistency", self.consistency)
            check_positive("material.viscosity_law.exponent", self.exponent)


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
            raise ProblemError(f"material.law: unknown law {self.law!r} (expected 'bingham' or 'drucker-prager')")
        check_positive("material.density", self.density)
        check_nonneg("material.yield_stress", self.yield_stress)
        check_nonneg("material.friction_coefficient", self.friction_coefficient)
        check_at_most("material.friction_coefficient", self.friction_coefficient, MAX_FRICTION)
        check_nonneg("material.viscosity", self.viscosity)
        check_at_most("material.density", self.density, MAX_DENSITY, "kg/m3")
        check_at_most("material.yield_stress", self.yield_stress, MAX_STRESS, "Pa")
        check_at_most("material.viscosity", self.viscosity, MAX_VISCOSITY, "Pa s")
        if self.law == "bingham" and self.friction_coefficient != 0.0:
            raise ProblemError(
                "material.friction_coefficient: must be 0 for law = 'bingham' (use law = 'drucker-prager')"
            )


@dataclass(frozen=True)
class Base:
    """Basal Coulomb contact with friction coefficient mu_f (-).

    strength_cap: cap the basal resistance by the material's shear strength at the base,
    tf = min(mu_f rho g cos(theta) h, kappa0 + mu rho g cos(theta) h) (a shear band just above the
    bed; docs/sheet_factor.md, section 5). False: the paper's Coulomb threshold."""

    friction: float = 0.0
    strength_cap: bool = False

    def __post_init__(self):
        check_nonneg("base.friction", self.friction)
        check_at_most("base.friction", self.friction, MAX_FRICTION)
        if not isinstance(self.strength_cap, bool):
            raise ProblemError(f"base.strength_cap: must be true or false, got {self.strength_cap!r}")


@dataclass(frozen=True)
class Domain:
    """Plan-view domain omega (m).

    shape: "interval" (0 < x < length), "rectangle" ([0, length] x [0, width]),
    "disc" (centre, radius), "polygon" (vertices, holes), "mesh" (file).
    mesh_size is the target edge length. ``structured`` chooses a tensor mesh
    for intervals and rectangles (diagonals all one way). ``max_cells`` raises or lowers the
    cell limit of the mesh (default ``onset.mesh.DEFAULT_MAX_CELLS``); sizes and coordinates
    are at most ``MAX_EXTENT`` = 1e7 m.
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
    max_cells: int | None = None

    @property
    def dim(self) -> int:
        return 1 if self.shape == "interval" else 2

    def __post_init__(self):
        shapes = ("interval", "rectangle", "disc", "polygon", "mesh")
        if self.shape not in shapes:
            raise ProblemError(f"domain.shape: unknown shape {self.shape!r} (expected one of {shapes})")
        if self.shape != "mesh":
            check_positive("domain.mesh_size", self.mesh_size)
            check_at_least("domain.mesh_size", self.mesh_size, MIN_EXTENT, "m")
        if self.shape in ("interval", "rectangle"):
            if self.length is None:
                raise ProblemError(f"domain.length: required for shape = {self.shape!r}")
            check_positive("domain.length", self.length)
            check_at_least("domain.length", self.length, MIN_EXTENT, "m")
        if self.shape == "rectangle":
            if self.width is None:
                raise ProblemError("domain.width: required for shape = 'rectangle'")
            check_positive("domain.width", self.width)
            check_at_least("domain.width", self.width, MIN_EXTENT, "m")
        if self.shape == "disc":
            if self.radius is None:
                raise ProblemError("domain.radius: required for shape = 'disc'")
            check_positive("domain.radius", self.radius)
            check_at_least("domain.radius", self.radius, MIN_EXTENT, "m")
        for key, ring in (
            ("domain.vertices", self.vertices),
            *((f"domain.holes[{i}]", h) for i, h in enumerate(self.holes)),
        ):
            for c in (c for p in ring for c in p):
                check_at_most(key, c, MAX_EXTENT, "m")
        if self.shape == "polygon":
            if len(self.vertices) < 3:
                raise ProblemError("domain.vertices: a polygon needs at least 3 vertices")
            check_polygon(self.vertices, self.holes)
        if self.shape == "mesh" and not self.file:
            raise ProblemError("domain.file: required for shape = 'mesh'")
        for name in ("center", "origin"):
            for c in getattr(self, name):
                check_at_most(f"domain.{name}", c, MAX_EXTENT, "m")
        for name in ("length", "width", "radius", "mesh_size"):
            if getattr(self, name) is not None:
                check_at_most(f"domain.{name}", getattr(self, name), MAX_EXTENT, "m")
        m = self.max_cells
        if m is not None and (isinstance(m, bool) or not isinstance(m, int) or not 1 <= m <= MAX_CELLS_LIMIT):
            raise ProblemError(f"domain.max_cells: must be a whole number from 1 to {MAX_CELLS_LIMIT}, got {m!r}")


@dataclass(frozen=True)
class Thickness:
    """Initial thickness h(x) >= 0 (m).

    kind: "uniform" (value), "dome" (paraboloid cap: height * max(0, 1 - r^2/radius^2)
    around center), "expression" (a formula in x, y), "file" (one value per mesh
    cell, or per mesh node, in a text/npy file), "raster" (a survey grid: ESRI ASCII or
    GeoTIFF ``file``, ``band``; bilinear) or "points" (a CSV ``file`` of x, y, h; linear on the
    Delaunay triangulation), see ``onset.model.survey``.

    Survey kinds: ``outside`` = "error" (default) or "zero" says what h is outside the data and
    on nodata; ``measured`` = "normal" (default: h normal to the slope) or "vertical" (depths
    measured vertically, h = depth * cos(theta); needs a site). ``frame`` is the site frame of
    the file's coordinates, set by the ``Problem`` from its ``site`` (None: slope coordinates).
    ``coordinates`` = "map" (default: on a site the file is in map coordinates) or "slope" (a
    local survey whose x, y are the slope coordinates x1, x2 of the site); ``transform`` =
    (a, b, c, d, e, f): a local survey whose (x, y) are placed on the map by E = a x + b y + c,
    N = d x + e y + f (m).

    kind = "release": release areas, the polygons of the vector ``file`` (``layer``), each with
    the uniform thickness of its attribute ``field`` (m, default "thickness"), or, with ``raster``,
    the survey raster (``band``, ``outside``, ``measured``) inside the polygons and 0 outside.
    """

    kind: str
    value: float | None = None
    center: tuple[float, float] = (0.0, 0.0)
    radius: float | None = None
    height: float | None = None
    expression: str | None = None
    file: str | None = None
    outside: str = "error"
    measured: str = "normal"
    band: int = 1
    frame: SiteFrame | None = None
    layer: str | None = None
    field: str = "thickness"
    raster: str | None = None
    coordinates: str = "map"
    transform: tuple[float, ...] | None = None

    def __post_init__(self):
        kinds = ("uniform", "dome", "expression", "file", *FILE_KINDS)
        if self.kind not in kinds:
            raise ProblemError(f"thickness.kind: unknown kind {self.kind!r} (expected one of {kinds})")
        if self.kind == "uniform":
            if self.value is None:
                raise ProblemError("thickness.value: required for kind = 'uniform'")
            check_nonneg("thickness.value", self.value)
            check_at_most("thickness.value", self.value, MAX_THICKNESS, "m")
        if self.kind == "dome":
            for key in ("radius", "height"):
                if getattr(self, key) is None:
                    raise ProblemError(f"thickness.{key}: required for kind = 'dome'")
            check_positive("thickness.radius", self.radius)
            check_nonneg("thickness.height", self.height)
            check_at_most("thickness.height", self.height, MAX_THICKNESS, "m")
            check_at_most("thickness.radius", self.radius, MAX_EXTENT, "m")
            for c in self.center:
                check_finite("thickness.center", c)
        if self.kind == "expression":
            if not self.expression:
                raise ProblemError("thickness.expression: required for kind = 'expression'")
            compile_expression(self.expression)  # raises ProblemError on bad syntax/names
        if self.kind in ("file", *FILE_KINDS) and not self.file:
            raise ProblemError(f"thickness.file: required for kind = {self.kind!r}")
        if self.outside not in OUTSIDE_RULES:
            raise ProblemError(f"thickness.outside: {self.outside!r} (expected one of {OUTSIDE_RULES})")
        if self.measured not in ("normal", "vertical"):
            raise ProblemError(f"thickness.measured: {self.measured!r} (expected 'normal' or 'vertical')")
        if isinstance(self.band, bool) or not isinstance(self.band, int) or self.band < 1:
            raise ProblemError(f"thickness.band: must be an integer >= 1, got {self.band!r}")
        if self.coordinates not in ("map", "slope"):
            raise ProblemError(f"thickness.coordinates: {self.coordinates!r} (expected 'map' or 'slope')")
        if self.transform is not None:
            if len(self.transform) != 6:
                raise ProblemError("thickness.transform: needs six numbers [a, b, c, d, e, f]")
            a, b, _, d, e, _ = self.transform
            if not abs(a * e - b * d) > 0:
                raise ProblemError("thickness.transform: singular (a e - b d = 0)")
            if self.coordinates == "slope":
                raise ProblemError("thickness.transform: give coordinates = 'slope' or a transform, not both")


@dataclass(frozen=True)
class Wall:
    """A wall (barrier): the segment from ``start`` to ``end`` (m) where the velocity is zero.

    On an interval domain a wall is a point: start == end == (x, 0). ``height`` (m, normal to
    the bed, >= 0; None: higher than any flow) is the wall's crest above the bed: a flow run lets
    the part of the layer above the crest pass (``dynamics.overtopping``; 0: no barrier at all);
    ``label`` says where
    the wall came from ("walls[0]", "walls[1] walls.gpkg feature 2 segment 1").
    """

    start: tuple[float, float]
    end: tuple[float, float]
    height: float | None = None
    label: str | None = None

    def __post_init__(self):
        for c in (*self.start, *self.end):
            check_finite("walls.segment", c)
        if self.height is not None:
            check_nonneg(f"{self.label or 'walls'}.height", self.height)
            check_at_most(f"{self.label or 'walls'}.height", self.height, MAX_EXTENT, "m")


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
    site: SiteFrame | None = None  # map frame of the site (the geometry here is in the slope frame)
    bed: Bed | None = None  # the bed's height over the mesh plane (onset.model.bed); None: the plane

    def __post_init__(self):
        # the site frame takes its angle from the slope, and a survey thickness its frame from the
        # site, so that every copy (dataclasses.replace, with_) stays consistent
        site = self.site
        if site is not None:
            if self.domain.dim != 2:
                raise ProblemError("site: needs a 2D domain (not shape = 'interval')")
            if site.angle_degrees != self.slope.angle_degrees:
                site = replace(site, angle_degrees=self.slope.angle_degrees)
                object.__setattr__(self, "site", site)
        th = self.thickness
        if th.kind in FILE_KINDS and th.frame != site:
            object.__setattr__(self, "thickness", replace(th, frame=site))
        if (th.coordinates != "map" or th.transform is not None) and site is None:
            raise ProblemError("thickness.coordinates: a local survey is placed on the map by a [site]")
        if th.measured == "vertical" and site is None:
            raise ProblemError("thickness.measured: 'vertical' needs a [site] (depths measured vertically on a map)")
        check_bed_frame(self.bed, self.slope.angle_degrees, site)

    def with_(self, **changes) -> Problem:
        """This problem with some fields changed: ``problem.with_(material__yield_stress=400.0,
        slope__angle_degrees=30.0)``; ``__`` separates the levels (``onset.model.vary.vary`` takes
        the dotted form ``{"material.yield_stress": 400.0}``). A wrong key is a ProblemError
        naming it; the new values are checked as on construction."""
        from .vary import vary

        return vary(self, {k.replace("__", "."): v for k, v in changes.items()})

    def to_dict(self) -> dict:
        """The parsed input in SI units (angles in degrees, as in the files)."""
        d = asdict(self)
        d["slope"]["angle_radians"] = self.slope.angle_radians
        return jsonable(d)

    def resolve(self, name: str) -> Path:
        p = Path(name)
        if not p.is_absolute() and self.source:
            p = Path(self.source) / p
        return p
