"""The frame a plan-view figure is drawn in: the slope frame (x1 downslope, x2 across) or, on a
site, the map (easting E, northing N, north up), with the decoration each needs.

Every figure computes in the slope frame and hands its coordinates to matplotlib through a
``PlotFrame``: ``xy`` takes slope points (..., 2) to the plotted points, ``vectors`` slope-plane
vectors to their plotted components. On a site these are ``SiteFrame.to_map`` and the horizontal
part of ``SiteFrame.map_vector``:

    (E, N) = (E0, N0) + x1 cos(theta) d + x2 c,   d = (sin a, cos a),  c = (-cos a, sin a),

a the downslope azimuth (clockwise from north), so a map figure is the true plan of the site in
metres of the map (a slope length along the fall line shows cos(theta) shorter). A map figure
carries E and N axes in m, a scale bar, a north arrow and the downslope direction; a slope-frame
figure carries x1 and x2 axes in m and the downslope arrow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from onset.model.site import SiteFrame

MAP_LABELS = ("easting E (m)", "northing N (m)")
SLOPE_LABELS = ("x1, downslope (m)  →", "x2, across (m)")


@dataclass(frozen=True)
class PlotFrame:
    """Slope frame (``site`` None) or map frame (a ``SiteFrame`` with its slope angle set);
    ``bed``: the DEM of the bed (``GridData``, map coordinates) drawn beneath a map figure."""

    site: SiteFrame | None = None
    bed: object | None = None

    @property
    def on_map(self) -> bool:
        return self.site is not None

    @property
    def labels(self) -> tuple[str, str]:
        return MAP_LABELS if self.on_map else SLOPE_LABELS

    def xy(self, points) -> np.ndarray:
        """Slope points (..., 2) (m) -> plotted points (..., 2) (m): (E, N) on a site."""
        p = np.asarray(points, dtype=float)
        return self.site.to_map(p) if self.on_map else p

    def vectors(self, v) -> np.ndarray:
        """Slope-plane vectors (..., 2) -> plotted components: (vE, vN), the horizontal
        projection, on a site (v1 cos(theta) d + v2 c)."""
        v = np.asarray(v, dtype=float)
        return self.site.map_vector(v)[..., :2] if self.on_map else v

    def nodes(self, mesh) -> tuple[np.ndarray, np.ndarray]:
        """(x, y) of the mesh's nodes in the plotted frame."""
        q = self.xy(mesh.p.T)
        return q[:, 0], q[:, 1]

    def segments(self, segs) -> np.ndarray:
        """Segments (k, 2, 2) in the slope frame -> plotted."""
        s = np.asarray(segs, dtype=float)
        return self.xy(s.reshape(-1, 2)).reshape(s.shape) if s.size else s.reshape(0, 2, 2)

    def extent(self, mesh, margin: float | None = None) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) of the mesh in the plotted frame, grown by ``margin`` of its size
        (default 2 % on a map, where the domain's outline is drawn over the bed; none in the
        slope frame, where the domain fills the axes)."""
        margin = (0.02 if self.on_map else 0.0) if margin is None else margin
        x, y = self.nodes(mesh)
        dx, dy = np.ptp(x), np.ptp(y)
        m = margin * max(dx, dy)
        return float(x.min() - m), float(x.max() + m), float(y.min() - m), float(y.max() + m)

    def background(self, ax, window) -> None:
        """The bed's hillshade and contours beneath a map figure (nothing without a DEM)."""
        if self.on_map and self.bed is not None:
            draw_bed(ax, self.bed, window)

    def window(self, slope_window) -> tuple[float, float, float, float]:
        """A slope-frame box (x0, x1, y0, y1) -> the plotted box that holds it."""
        x0, x1, y0, y1 = slope_window
        q = self.xy(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]]))
        return float(q[:, 0].min()), float(q[:, 0].max()), float(q[:, 1].min()), float(q[:, 1].max())

    def downslope(self) -> np.ndarray:
        """The plotted unit vector downslope: (1, 0) in the slope frame, d on the map."""
        return self.site.downslope if self.on_map else np.array([1.0, 0.0])


def plot_frame(problem) -> PlotFrame:
    """The frame of a problem's figures: the map when it has a ``[site]`` and a 2D domain."""
    site = getattr(problem, "site", None)
    if site is None or site.angle_degrees is None:
        return PlotFrame()
    return PlotFrame(site, bed_grid(problem))


def nice_length(span: float) -> float:
    """A round length (1, 2 or 5 times a power of ten, m) near a fifth of ``span`` (m)."""
    target = max(float(span), 1e-300) / 5.0
    k = math.floor(math.log10(target))
    for f in (5.0, 2.0, 1.0):
        if f * 10**k <= target:
            return f * 10**k
    return 10.0**k


def scale_bar(ax, length: float | None = None) -> float:
    """A scale bar of a round length in the lower left corner; returns its length (m)."""
    from matplotlib.font_manager import FontProperties
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    x0, x1 = ax.get_xlim()
    length = length or nice_length(abs(x1 - x0))
    label = f"{length:g} m" if length < 1000 else f"{length / 1000:g} km"
    bar = AnchoredSizeBar(
        ax.transData,
        length,
        label,
        "lower left",
        pad=0.4,
        borderpad=0.5,
        sep=3,
        frameon=True,
        size_vertical=abs(ax.get_ylim()[1] - ax.get_ylim()[0]) / 150,
        fontproperties=FontProperties(size=7),
    )
    bar.patch.set_alpha(0.75)
    ax.add_artist(bar)
    return length


def north_arrow(ax) -> None:
    """An arrow 'N' pointing up (the map is north up) in the upper right corner."""
    ax.annotate(
        "N",
        xy=(0.95, 0.97),
        xytext=(0.95, 0.82),
        xycoords="axes fraction",
        ha="center",
        va="top",
        fontsize=9,
        fontweight="bold",
        arrowprops=dict(arrowstyle="-|>", color="k", lw=1.5),
        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.7),
    )


def direction_arrow(ax, direction, label: str = "downslope", at=(0.05, 0.88), points: float = 36.0) -> None:
    """An arrow of ``points`` (typographic points) along the plotted ``direction`` from ``at``
    (axes fraction), labelled: the same on screen whatever the axes' scale (equal aspect)."""
    d = np.asarray(direction, dtype=float)
    d = d / (np.linalg.norm(d) or 1.0)
    tail = (at[0] + 0.04 * max(-d[0], 0.0), at[1] - 0.06 * max(d[1], 0.0))
    ax.annotate(
        "",
        xy=tail,
        xycoords="axes fraction",
        xytext=(points * d[0], points * d[1]),
        textcoords="offset points",
        arrowprops=dict(arrowstyle="<|-", color="tab:blue", lw=2, shrinkA=0, shrinkB=0),
    )
    ax.annotate(
        label,
        xy=tail,
        xycoords="axes fraction",
        xytext=(0, 4 if d[1] <= 0 else -10),
        textcoords="offset points",
        color="tab:blue",
        fontsize=8,
    )


def plain_ticks(ax) -> None:
    """Whole map coordinates on the ticks (no offset, no scientific notation)."""
    from matplotlib.ticker import ScalarFormatter

    for axis in (ax.xaxis, ax.yaxis):
        f = ScalarFormatter(useOffset=False)
        f.set_scientific(False)
        axis.set_major_formatter(f)
    ax.tick_params(axis="both", labelsize=7)
    for label in ax.get_xticklabels():
        label.set_rotation(20)


def decorate(ax, frame: PlotFrame, arrow: bool = True) -> None:
    """Equal aspect and labelled axes in m; on the map, a scale bar and a north arrow; the
    downslope direction (``arrow``). Call after the limits are set."""
    ax.set_aspect("equal")
    ax.set_xlabel(frame.labels[0])
    ax.set_ylabel(frame.labels[1])
    if frame.on_map:
        plain_ticks(ax)
        scale_bar(ax)
        north_arrow(ax)
    if arrow:
        direction_arrow(ax, frame.downslope())


def bed_grid(problem):
    """The DEM of the bed (``bed.file``, or the DEM ``slope.dem`` fitted a plane to: an
    ``onset.model.survey.GridData`` in map coordinates) of a problem on a site, or None."""
    from onset.model.errors import ProblemError
    from onset.model.survey import read_grid

    site = getattr(problem, "site", None)
    bed = getattr(problem, "bed", None)
    fit = site.plane_fit if site is not None else None
    if site is not None and bed is not None and bed.file:
        name, key = bed.file, "bed.file"
    elif fit is not None and fit.file:
        name, key = fit.file, "slope.dem"
    else:
        return None
    try:
        return read_grid(problem.resolve(name), key, ascii_float64=key == "bed.file")
    except (ProblemError, OSError):  # the DEM moved or was removed since: a map without the bed
        return None


def draw_bed(ax, grid, window) -> None:
    """The bed beneath a map figure: a grey hillshade (light from the north-west) and labelled
    elevation contours (m) of the DEM ``grid``, clipped to ``window`` (x0, x1, y0, y1)."""
    from matplotlib.colors import LightSource

    if grid is None:
        return
    x0, x1, y0, y1 = window
    ix = np.flatnonzero((grid.x >= x0 - grid.cell[0]) & (grid.x <= x1 + grid.cell[0]))
    iy = np.flatnonzero((grid.y >= y0 - grid.cell[1]) & (grid.y <= y1 + grid.cell[1]))
    if ix.size < 2 or iy.size < 2:
        return
    z = grid.values[np.ix_(iy, ix)]
    x, y = grid.x[ix], grid.y[iy]
    if not np.isfinite(z).any():
        return
    # hillshade takes the first row as the north edge; the grid's rows run from south to north
    shade = LightSource(azdeg=315, altdeg=45).hillshade(
        np.where(np.isfinite(z), z, np.nanmean(z))[::-1], dx=grid.cell[0], dy=grid.cell[1]
    )[::-1]
    dx, dy = grid.cell
    ax.imshow(
        shade,
        cmap="gray",
        vmin=0,
        vmax=1,
        alpha=0.45,
        origin="lower",
        extent=(x[0] - dx / 2, x[-1] + dx / 2, y[0] - dy / 2, y[-1] + dy / 2),
        interpolation="bilinear",
        zorder=0,
    )
    step = nice_length(float(np.nanmax(z) - np.nanmin(z)) * 5 / 8)
    levels = np.arange(math.floor(np.nanmin(z) / step) * step, np.nanmax(z) + step, step)
    cs = ax.contour(x, y, z, levels=levels, colors="0.35", linewidths=0.5, zorder=0.5)
    ax.clabel(cs, fontsize=6, fmt=lambda v: f"{v:g} m")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
