"""Plan-view decoration shared by every figure: axes in metres (the slope frame, or E and N on a
site: ``onset.reports.map_frame``), the downslope direction, the walls, the deposit outline (dashed,
drawn as joined polylines so that the dashes show), colour bars below the plot, fields drawn only
where there is material, and a diverging colour scale centred on zero for signed quantities.

Every function takes coordinates in the slope frame and a ``PlotFrame`` (default: the slope frame
itself) that places them on the figure."""

from __future__ import annotations

import numpy as np

from .map_frame import PlotFrame, decorate

SLOPE = PlotFrame()


def draw_walls(ax, walls, color="k", lw=2.5, frame: PlotFrame = SLOPE) -> None:
    """Walls (onset.model.Wall) as thick lines."""
    for w in walls:
        (x0, y0), (x1, y1) = frame.xy([w.start, w.end])
        ax.plot([x0, x1], [y0, y1], color=color, lw=lw, solid_capstyle="butt")


def plan_view_axes(ax, walls=(), arrow: bool = True, frame: PlotFrame = SLOPE) -> None:
    """Equal aspect, axes labelled in m (x1 downslope and x2 across, or E and N with a scale bar
    and a north arrow on a site), walls, and the downslope arrow. Call after setting the limits."""
    draw_walls(ax, walls, frame=frame)
    decorate(ax, frame, arrow=arrow)


def polylines(segments: np.ndarray, tol: float = 1e-9) -> list[np.ndarray]:
    """Segments (k, 2, 2) joined end to end into polylines [(n_i, 2), ...] (end points shared
    within ``tol`` times the extent): a dashed style applied to one short segment at a time
    restarts its pattern on every segment and shows solid."""
    segs = np.asarray(segments, dtype=float)
    if len(segs) == 0:
        return []
    scale = tol * max(float(np.ptp(segs.reshape(-1, 2), axis=0).max()), 1e-300)
    _, first, node = np.unique(
        np.round(segs.reshape(-1, 2) / scale).astype(np.int64), axis=0, return_index=True, return_inverse=True
    )
    points, node = segs.reshape(-1, 2)[first], node.reshape(-1, 2)
    at: dict[int, list[int]] = {}
    for k, ends in enumerate(node.tolist()):
        for n in ends:
            at.setdefault(n, []).append(k)
    used = np.zeros(len(segs), dtype=bool)
    open_first = sorted(range(len(segs)), key=lambda k: len(at[node[k, 0]]) != 1)  # chains from their ends
    lines = []
    for k in open_first:
        if not used[k]:
            used[k] = True
            path = _walk([int(node[k, 0]), int(node[k, 1])], at, node, used)
            path = _walk(path[::-1], at, node, used)
            lines.append(points[path])
    return lines


def _walk(path: list[int], at: dict, node: np.ndarray, used: np.ndarray) -> list[int]:
    """Extend a chain of node ids from its last node along unused segments."""
    while True:
        nxt = next((k for k in at[path[-1]] if not used[k]), None)
        if nxt is None:
            return path
        used[nxt] = True
        a, b = node[nxt]
        path.append(int(b if a == path[-1] else a))


def draw_dashed(ax, segments, frame: PlotFrame = SLOPE, **style):
    """Slope-frame segments (k, 2, 2) drawn as joined dashed polylines; returns the collection."""
    from matplotlib.collections import LineCollection

    lines = polylines(segments)
    if not lines:
        return None
    coll = LineCollection([frame.xy(p) for p in lines], linestyles="--", **style)
    ax.add_collection(coll)
    return coll


def outline_segments(mesh, wet: np.ndarray) -> np.ndarray:
    """Edges between a cell with material and one without (or the domain boundary): (k, 2, 2)."""
    f2t = mesh.f2t
    c0, c1 = f2t[0], f2t[1]
    w0 = wet[c0]
    w1 = np.where(c1 >= 0, wet[np.maximum(c1, 0)], False)
    edge = w0 != w1
    f = mesh.facets[:, edge]
    return np.stack([mesh.p[:, f[0]].T, mesh.p[:, f[1]].T], axis=1)


def draw_deposit_outline(
    ax, mesh, h_cells: np.ndarray, color="0.15", lw=1.0, label="deposit outline", frame: PlotFrame = SLOPE
) -> None:
    """The outline of the material (cells with h > 0), dashed."""
    draw_dashed(ax, outline_segments(mesh, np.asarray(h_cells) > 0), frame, colors=color, linewidths=lw, label=label)


def draw_domain_outline(ax, mesh, frame: PlotFrame = SLOPE, color="0.3", lw=0.8) -> None:
    """The boundary of the domain (thin, solid): on a map, where the computation ends."""
    from matplotlib.collections import LineCollection

    seg = outline_segments(mesh, np.ones(mesh.t.shape[1], dtype=bool))
    if len(seg):
        ax.add_collection(LineCollection(frame.segments(seg), colors=color, linewidths=lw))


def triangulation(mesh, frame: PlotFrame = SLOPE):
    """A matplotlib Triangulation of the mesh's nodes in the plotted frame."""
    from matplotlib.tri import Triangulation

    return Triangulation(*frame.nodes(mesh), mesh.t.T)


def material_triangulation(mesh, h_cells: np.ndarray, frame: PlotFrame = SLOPE):
    """A matplotlib Triangulation of the mesh with the dry cells (h = 0) masked out."""
    tri = triangulation(mesh, frame)
    tri.set_mask(~(np.asarray(h_cells) > 0))
    return tri


def set_extent(ax, mesh, frame: PlotFrame = SLOPE, window=None) -> None:
    """Limits: the mesh's extent in the plotted frame, or ``window`` (x0, x1, y0, y1)."""
    x0, x1, y0, y1 = window if window is not None else frame.extent(mesh, margin=0.0)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)


def colorbar_below(fig, mappable, ax, label: str):
    """A slim horizontal colour bar under the plot (it does not crowd the picture)."""
    return fig.colorbar(mappable, ax=ax, location="bottom", shrink=0.8, aspect=35, pad=0.02, label=label)


def signed_norm(values):
    """A colour normalisation symmetric about zero (use with a diverging map such as "RdBu_r")."""
    from matplotlib.colors import Normalize

    a = float(np.nanmax(np.abs(values))) if np.size(values) else 1.0
    return Normalize(vmin=-(a or 1.0), vmax=a or 1.0)


def arrow_grid(tri, n_long: int = 26, window=None):
    """Points of a regular grid over the material (the unmasked cells of ``tri``), within
    ``window`` = (x0, x1, y0, y1) if given, and its spacing (m)."""
    if window is None:
        mask = tri.mask if tri.mask is not None else np.zeros(len(tri.triangles), dtype=bool)
        used = np.unique(tri.triangles[~mask])
        x, y = tri.x[used], tri.y[used]
        window = (x.min(), x.max(), y.min(), y.max())
    x0, x1, y0, y1 = window
    d = max(x1 - x0, y1 - y0, 1e-300) / n_long
    gx, gy = np.meshgrid(np.arange(x0 + d / 2, x1, d), np.arange(y0 + d / 2, y1, d))
    gx, gy = gx.ravel(), gy.ravel()
    inside = tri.get_trifinder()(gx, gy) >= 0
    return gx[inside], gy[inside], d


def crosses_walls(P: np.ndarray, Q: np.ndarray, walls) -> np.ndarray:
    """Which segments P[i] -> Q[i] (n, 2) cross a wall segment (proper or touching intersection);
    a wall is an onset.model.Wall or a pair of end points."""

    def orient(a, b, c):
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])

    hit = np.zeros(len(P), dtype=bool)
    for w in walls:
        a, b = (np.asarray(w.start, dtype=float), np.asarray(w.end, dtype=float)) if hasattr(w, "start") else w
        d1, d2 = orient(a, b, P), orient(a, b, Q)
        d3, d4 = orient(P, Q, a[None, :]), orient(P, Q, b[None, :])
        hit |= (d1 * d2 <= 0) & (d3 * d4 <= 0)
    return hit


def quiver_clear_of_walls(ax, x, y, u, w, walls, length_scale: float, **kw) -> None:
    """quiver() with arrows of length |(u, w)| * length_scale, leaving out those that would cross
    a wall (an arrow drawn through a barrier reads as material passing it)."""
    P = np.stack([x, y], axis=1)
    Q = P + length_scale * np.stack([u, w], axis=1)
    keep = ~crosses_walls(P, Q, walls) if walls else np.ones(len(P), dtype=bool)
    ax.quiver(x[keep], y[keep], u[keep], w[keep], angles="xy", scale_units="xy", scale=1.0 / length_scale, **kw)


def material_arrows(
    ax, tri, v_nodes: np.ndarray, color="white", n_long: int = 26, window=None, walls=(), frame: PlotFrame = SLOPE
) -> None:
    """Arrows of a nodal vector field (slope-frame components) at grid points over the material
    only, the longest 0.9 of the grid spacing (dry ground, where the velocity is arbitrary, gets
    none); ``tri``, ``window`` and the arrows are in the plotted frame."""
    from matplotlib.tri import LinearTriInterpolator

    v_nodes = frame.vectors(v_nodes)
    walls = [frame.xy([w.start, w.end]) for w in walls]

    gx, gy, d = arrow_grid(tri, n_long, window)
    if len(gx) == 0:
        return
    u = np.ma.filled(LinearTriInterpolator(tri, v_nodes[:, 0])(gx, gy), 0.0)
    w = np.ma.filled(LinearTriInterpolator(tri, v_nodes[:, 1])(gx, gy), 0.0)
    top = float(np.max(np.hypot(u, w)))
    if not top > 0:
        return
    keep = np.hypot(u, w) > 1e-3 * top
    quiver_clear_of_walls(
        ax,
        gx[keep],
        gy[keep],
        u[keep],
        w[keep],
        walls,
        0.9 * d / top,
        color=color,
        edgecolor="k",
        linewidth=0.3,
        width=0.005,
    )


def nodal_mean(mesh, cell_values: np.ndarray) -> np.ndarray:
    """The mean of the cell values around each node (for contour lines of a P0 field)."""
    t = mesh.t
    total = np.bincount(t.ravel(), weights=np.repeat(np.asarray(cell_values, float)[None, :], t.shape[0], 0).ravel())
    count = np.bincount(t.ravel(), minlength=mesh.p.shape[1])
    return total / np.maximum(count, 1)


def isoline_levels(top: float, n: int = 4) -> np.ndarray:
    """At most ``n`` round levels below ``top``: multiples of the smallest step of 1, 2 or 5
    times a power of ten that leaves no more than n of them (1.94 -> 0.5, 1, 1.5)."""
    if not top > 0:
        return np.zeros(0)
    k = int(np.floor(np.log10(top / n)))
    step = next(f * 10.0**e for e in (k, k + 1) for f in (1.0, 2.0, 5.0) if top / (f * 10.0**e) <= n + 1)
    levels = np.arange(1, n + 1) * step
    return levels[levels < top]


def draw_isolines(ax, mesh, h_cells: np.ndarray, frame: PlotFrame = SLOPE, unit: str = "m", top=None) -> None:
    """Labelled contour lines of a cell field at round levels below ``top`` (default its maximum;
    give the colour scale's top so that panels sharing a scale share the levels), white and thin:
    on a log colour scale they give the thick part its values back (a pile-up of 1.5 -> 3.95 m
    reads as 1, 2, 3 m)."""
    h = np.asarray(h_cells, dtype=float)
    if not np.any(h > 0):
        return
    levels = isoline_levels(float(h.max() if top is None else top))
    if levels.size == 0:
        return
    tri = triangulation(mesh, frame)
    cs = ax.tricontour(tri, nodal_mean(mesh, h), levels=levels, colors="white", linewidths=0.6)
    ax.clabel(cs, fontsize=6, fmt=lambda v: f"{v:g} {unit}")
