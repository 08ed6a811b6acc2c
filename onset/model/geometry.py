"""Plan-view geometry of a domain (shapely polygons) and its checks; no mesh here."""

from __future__ import annotations

import math

from .errors import ProblemError


def domain_polygon(dom):
    """The shapely polygon of a 2D generated domain (an ``onset.model.problem.Domain``; a disc as a
    polygon of edge ~ mesh_size)."""
    from shapely.geometry import Polygon

    if dom.shape == "rectangle":
        x0, y0 = dom.origin
        return Polygon([(x0, y0), (x0 + dom.length, y0), (x0 + dom.length, y0 + dom.width), (x0, y0 + dom.width)])
    if dom.shape == "disc":
        n = max(12, int(math.ceil(2 * math.pi * dom.radius / dom.mesh_size)))
        cx, cy = dom.center
        a = [2 * math.pi * k / n for k in range(n)]
        return Polygon([(cx + dom.radius * math.cos(t), cy + dom.radius * math.sin(t)) for t in a])
    if dom.shape == "polygon":
        return Polygon(dom.vertices, holes=list(dom.holes))
    raise ProblemError(f"domain.shape: {dom.shape!r} has no polygon")


def domain_scale(dom) -> float:
    vals = [v for v in (dom.length, dom.width, dom.radius) if v]
    for p in dom.vertices:
        vals.extend(abs(c) for c in p)
    return max(vals + [1.0])


def check_polygon(vertices, holes) -> None:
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
