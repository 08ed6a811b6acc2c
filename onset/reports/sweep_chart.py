"""The chart of a sweep: lambda over one or two swept keys, the line lambda = 1, and the bracket.

One key: the factor against the key, the band lower <= lambda <= upper where the method gives
both, and the line lambda = 1. Two keys: a grid is drawn as a map of the factor (colours centred
on 1) with the contour lambda = 1 of the method's number and, for a bracket, the contours
upper = 1 and lower = 1 with the band between them (not decided) shaded grey; a sample is drawn as
its points coloured by the factor, with the contour lambda = 1 interpolated between them.
Markers: the verdict of each point, never cut by the axes' edge. Axes name the key with its unit
(``onset.reports.key_labels``); the legend sits below the chart, off the cells.
"""

from __future__ import annotations

import numpy as np

from .key_labels import key_label

VERDICT_MARKERS = {"flows": ("v", "tab:red"), "at rest": ("^", "tab:blue"), "not decided": ("x", "black")}


def chart_keys(sweep, summary: dict) -> tuple[str, ...]:
    """The chart's keys: the sweep's ``chart``, else the first two grid keys, else the two
    sampled keys of largest rank correlation."""
    if sweep.chart:
        return tuple(sweep.chart)
    if sweep.grid or len(sweep.keys) <= 2:
        return tuple(sweep.keys[:2])
    ranked = [s["key"] for s in summary["sensitivity"]]
    return tuple(ranked[:2])


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _markers(ax, x, y, verdicts) -> None:
    for verdict, (marker, color) in VERDICT_MARKERS.items():
        sel = verdicts == verdict
        if sel.any():
            ax.scatter(x[sel], y[sel], marker=marker, color=color, s=28, zorder=3, label=verdict, clip_on=False)


def _finite(a) -> np.ndarray:
    a = np.asarray(a, dtype=float).copy()
    a[~np.isfinite(a)] = np.nan
    return a


def plot_line(df, key: str, ax) -> None:
    d = df.sort_values(key)
    x = d[key].to_numpy(float)
    lo, up, f = _finite(d["lower"]), _finite(d["upper"]), _finite(d["factor"])
    both = np.isfinite(lo) & np.isfinite(up)
    if both.any():
        ax.fill_between(x, lo, up, where=both, color="tab:orange", alpha=0.3, label="bracket lower..upper")
    ax.plot(x, f, "-", color="0.3", lw=1)
    _markers(ax, x, f, d["verdict"].to_numpy())
    ax.axhline(1.0, color="black", ls="--", lw=1.2, label="lambda = 1")
    ax.set_xlabel(key_label(key))
    ax.set_ylabel("safety factor lambda (-)")
    ax.margins(x=0.04, y=0.08)


def _norm(values):
    from matplotlib.colors import TwoSlopeNorm

    v = values[np.isfinite(values)]
    lo, hi = (float(v.min()), float(v.max())) if v.size else (0.5, 2.0)
    return TwoSlopeNorm(vcenter=1.0, vmin=min(lo, 0.999), vmax=max(hi, 1.001))


def _grid_arrays(df, kx: str, ky: str):
    xs, ys = np.unique(df[kx].to_numpy(float)), np.unique(df[ky].to_numpy(float))
    ix = np.searchsorted(xs, df[kx].to_numpy(float))
    iy = np.searchsorted(ys, df[ky].to_numpy(float))

    def field(col):
        z = np.full((len(ys), len(xs)), np.nan)
        z[iy, ix] = _finite(df[col])
        return z

    return xs, ys, field


def _undecided_band(xs, ys, lo, up, n: int = 200):
    """Where the bilinear interpolants of the bounds have lower < 1 <= upper (1, else 0), on an
    n x n grid: the band between the contours lower = 1 and upper = 1."""
    from scipy.interpolate import RegularGridInterpolator

    fx, fy = np.linspace(xs[0], xs[-1], n), np.linspace(ys[0], ys[-1], n)
    pts = np.stack(np.meshgrid(fy, fx, indexing="ij"), axis=-1)
    lo_f = RegularGridInterpolator((ys, xs), lo)(pts)
    up_f = RegularGridInterpolator((ys, xs), up)(pts)
    return fx, fy, ((lo_f < 1.0) & (up_f >= 1.0)).astype(float)


def plot_grid_map(df, kx: str, ky: str, ax, fig) -> None:
    xs, ys, field = _grid_arrays(df, kx, ky)
    f = field("factor")
    mesh = ax.pcolormesh(xs, ys, f, shading="nearest", cmap="RdBu", norm=_norm(f))
    fig.colorbar(mesh, ax=ax, label="safety factor lambda (< 1: red)")
    if len(xs) > 1 and len(ys) > 1:
        lo, up = field("lower"), field("upper")
        if np.isfinite(lo).any() and np.isfinite(up).any():
            fx, fy, band = _undecided_band(xs, ys, lo, up)
            ax.contourf(fx, fy, band, levels=[0.5, 1.5], colors=["0.25"], alpha=0.35)
            ax.contour(xs, ys, up, levels=[1.0], colors="tab:red", linewidths=1.5)
            ax.contour(xs, ys, lo, levels=[1.0], colors="tab:blue", linewidths=1.5, linestyles="--")
            ax.plot([], [], color="tab:red", label="upper = 1")
            ax.plot([], [], color="tab:blue", ls="--", label="lower = 1 (grey band: not decided)")
        else:
            ax.contour(xs, ys, f, levels=[1.0], colors="black", linewidths=1.8)
            ax.plot([], [], color="black", label="lambda = 1")
    _markers(ax, df[kx].to_numpy(float), df[ky].to_numpy(float), df["verdict"].to_numpy())


def _triangulation(x, y):
    """A Delaunay triangulation of the points in coordinates scaled to [0, 1] (the keys have
    unrelated units), drawn in the keys' own coordinates."""
    from matplotlib.tri import Triangulation

    scaled = Triangulation((x - x.min()) / np.ptp(x), (y - y.min()) / np.ptp(y))
    return Triangulation(x, y, scaled.triangles)


def plot_sample_map(df, kx: str, ky: str, ax, fig) -> None:
    x, y, f = df[kx].to_numpy(float), df[ky].to_numpy(float), _finite(df["factor"])
    norm = _norm(f)
    verdicts = df["verdict"].to_numpy()
    sc = None
    for verdict, (marker, _) in VERDICT_MARKERS.items():
        sel = verdicts == verdict
        if sel.any():
            sc = ax.scatter(
                x[sel], y[sel], c=f[sel], cmap="RdBu", norm=norm, marker=marker, s=30, label=verdict, clip_on=False
            )
            sc.set_edgecolor("0.2")
    if sc is not None:
        fig.colorbar(sc, ax=ax, label="safety factor lambda (< 1: red)")
    ok = np.isfinite(f)
    if ok.sum() >= 8 and np.ptp(x[ok]) > 0 and np.ptp(y[ok]) > 0:
        try:
            ax.tricontour(_triangulation(x[ok], y[ok]), f[ok], levels=[1.0], colors="black", linewidths=1.5)
            ax.plot([], [], color="black", label="lambda = 1 (interpolated)")
        except (ValueError, RuntimeError):  # degenerate triangulation: the points alone
            pass


def _pad_limits(ax, x, y, pad: float = 0.04) -> None:
    """Limits 4 % beyond the points, so that no marker sits on the axes' edge (a contour set
    before would have made them tight)."""
    for values, setter in ((x, ax.set_xlim), (y, ax.set_ylim)):
        v = values[np.isfinite(values)]
        if v.size:
            d = pad * (float(np.ptp(v)) or abs(float(v[0])) or 1.0)
            setter(float(v.min()) - d, float(v.max()) + d)


def _slice(df, sweep, keys):
    """The rows where the grid keys not on the chart take their first value (and a caption)."""
    fixed = [(k, v[0]) for k, v in sweep.grid if k not in keys]
    for k, v in fixed:
        df = df[df[k] == v]
    return df, ", ".join(f"{k} = {v:g}" for k, v in fixed)


def plot_sweep_chart(sweep, df, summary: dict, path) -> None:
    """Write the chart (module docstring) to ``path``."""
    plt = _pyplot()
    keys = chart_keys(sweep, summary)
    caption = ""
    if sweep.grid:
        df, caption = _slice(df, sweep, keys)
    fig, ax = plt.subplots(figsize=(7.5, 6.2), layout="constrained")
    if len(keys) == 1:
        plot_line(df, keys[0], ax)
    elif sweep.grid:
        plot_grid_map(df, keys[0], keys[1], ax, fig)
    else:
        plot_sample_map(df, keys[0], keys[1], ax, fig)
    if len(keys) == 2:
        ax.set_xlabel(key_label(keys[0]))
        ax.set_ylabel(key_label(keys[1]))
        if not sweep.grid:
            _pad_limits(ax, df[keys[0]].to_numpy(float), df[keys[1]].to_numpy(float))
    handles, labels = ax.get_legend_handles_labels()
    if handles:  # below the axes, off the cells
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=min(len(handles), 3), fontsize=8)
    title = f"{sweep.name}: method {sweep.method}, {len(df)} points"
    ax.set_title(title + (f"\n({caption})" if caption else ""), fontsize=10)
    ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)
