"""A rough surveyed deposit of our own making, to measure reports on real-looking data.

    python benchmarks/rough_site.py [--out /tmp/rough_site] [--mesh 1.0] [--seed 19]

writes into OUT: ``deposit.asc`` (an ESRI ASCII grid, 1 m cells, map coordinates), ``points.csv``
(the same survey at scattered points) and the problem files ``plain.toml`` and ``capped.toml``
(the same site with ``[base] strength_cap = false / true``), mesh ``--mesh`` m.

The deposit, in the slope frame (x1 downslope, x2 across, m): a mud lobe on a 28-degree slope, up
to about 1.6 m thick, with a kinked crest (|.| ridges), a thinning rim (h ~ (1 - r^2)^1.3: a
steep, thin edge), multiplicative and additive noise (5 cm), a lateral tongue, and two patches of
nodata (never surveyed). Domain: a 10-vertex polygon around it. Material: Bingham, kappa0 = 2 kPa,
rho = 1900 kg/m3, mu_f = 0.42 (mu_f rho g cos(theta) h exceeds kappa0 + mu rho g cos h for
h > 0.29 m, so the strength cap matters over most of the lobe).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

ORIGIN = (431_200.0, 5_201_800.0)  # E, N (m) of the slope point (0, 0)
AZIMUTH = 135.0  # downslope, degrees clockwise from north
ANGLE = 28.0
OUTLINE = (
    (0.0, 0.0),
    (30.0, -6.0),
    (62.0, -4.0),
    (80.0, 6.0),
    (84.0, 20.0),
    (76.0, 34.0),
    (56.0, 42.0),
    (30.0, 44.0),
    (10.0, 38.0),
    (-2.0, 20.0),
)


def deposit(x1, x2, seed: int = 19):
    """Thickness (m) at slope points (x1, x2)."""
    rng = np.random.default_rng(seed)
    r2 = ((x1 - 42.0) / 30.0) ** 2 + ((x2 - 19.0) / 15.0) ** 2
    lobe = 1.35 * np.clip(1.0 - r2, 0.0, None) ** 1.3
    crest = 0.25 * np.clip(1.0 - np.abs(x2 - 19.0 - 0.15 * (x1 - 42.0)) / 6.0, 0.0, None)  # a kinked ridge
    ridge = 0.15 * np.clip(1.0 - np.abs(x1 - 55.0) / 3.0, 0.0, None)
    tongue = 0.5 * np.clip(1.0 - ((x1 - 66.0) / 10.0) ** 2 - ((x2 - 30.0) / 4.0) ** 2, 0.0, None)
    h = lobe + (crest + ridge) * (lobe > 0) + tongue
    noise = rng.normal(0.0, 0.05, np.shape(h))
    h = np.where(h > 0, h * (1.0 + 0.04 * rng.normal(0.0, 1.0, np.shape(h))) + noise * (h > 0.1), 0.0)
    return np.clip(h, 0.0, None)


def frame():
    from onset.model.site import SiteFrame

    return SiteFrame(AZIMUTH, ORIGIN, 0.0, None, ANGLE)


def write_grid(path: Path, cell: float = 1.0, seed: int = 19) -> None:
    fr = frame()
    corners = fr.to_map(np.array([[-4.0, -8.0], [88.0, -8.0], [88.0, 46.0], [-4.0, 46.0]]))
    west, south = np.floor(corners.min(axis=0) / cell) * cell
    east, north = np.ceil(corners.max(axis=0) / cell) * cell
    nx, ny = int(round((east - west) / cell)), int(round((north - south) / cell))
    E, N = np.meshgrid(west + cell * (np.arange(nx) + 0.5), north - cell * (np.arange(ny) + 0.5))
    s = fr.to_slope(np.stack([E, N], axis=-1))
    h = deposit(s[..., 0], s[..., 1], seed)
    nodata = (np.hypot(s[..., 0] - 20.0, s[..., 1] - 8.0) < 2.5) | (np.hypot(s[..., 0] - 70.0, s[..., 1] - 12.0) < 2.0)
    rows = [" ".join("-9999" if nd else f"{v:.3f}" for v, nd in zip(r, m)) for r, m in zip(h, nodata)]
    header = (
        f"ncols {nx}\nnrows {ny}\nxllcorner {west:.1f}\nyllcorner {south:.1f}\ncellsize {cell}\nNODATA_value -9999\n"
    )
    path.write_text(header + "\n".join(rows) + "\n")


def write_points(path: Path, n: int = 1500, seed: int = 19) -> None:
    fr = frame()
    rng = np.random.default_rng(seed + 1)
    s = np.concatenate(
        [np.array([[-4.0, -8.0], [88.0, -8.0], [88.0, 46.0], [-4.0, 46.0]]), rng.uniform((-4, -8), (88, 46), (n, 2))]
    )
    e_n, h = fr.to_map(s), deposit(s[:, 0], s[:, 1], seed)
    path.write_text(
        "\n".join(["easting,northing,h"] + [f"{e:.2f},{nn:.2f},{v:.3f}" for (e, nn), v in zip(e_n, h)]) + "\n"
    )


TOML = """# A rough surveyed deposit (benchmarks/rough_site.py): Bingham mud lobe on 28 degrees.
[site]
azimuth = {azimuth}
origin = [{o[0]:.2f}, {o[1]:.2f}]

[slope]
angle = {angle}

[material]
law = "bingham"
density = 1900.0
yield_stress = 2000.0
viscosity = 50.0

[base]
friction = 0.42
strength_cap = {cap}

[domain]
shape = "polygon"
mesh_size = {mesh}
vertices = [{vertices}]

[thickness]
kind = "{kind}"
file = "{file}"
outside = "zero"
"""


def write_tomls(out: Path, mesh: float) -> dict:
    fr = frame()
    verts = ", ".join(f"[{e:.2f}, {n:.2f}]" for e, n in fr.to_map(np.array(OUTLINE)))
    files = {}
    for name, cap, kind, file in (
        ("plain", "false", "raster", "deposit.asc"),
        ("capped", "true", "raster", "deposit.asc"),
        ("plain_points", "false", "points", "points.csv"),
        ("capped_points", "true", "points", "points.csv"),
    ):
        p = out / f"{name}.toml"
        p.write_text(
            TOML.format(
                azimuth=AZIMUTH, o=ORIGIN, angle=ANGLE, cap=cap, mesh=mesh, vertices=verts, kind=kind, file=file
            )
        )
        files[name] = p
    return files


def make_site(out: Path, mesh: float = 1.0, seed: int = 19) -> dict:
    """Write the survey and the problem files into ``out``; {name: path of the TOML}."""
    out.mkdir(parents=True, exist_ok=True)
    write_grid(out / "deposit.asc", seed=seed)
    write_points(out / "points.csv", seed=seed)
    return write_tomls(out, mesh)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/rough_site")
    ap.add_argument("--mesh", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=19)
    a = ap.parse_args(argv)
    files = make_site(Path(a.out), a.mesh, a.seed)
    g = 9.81 * math.cos(math.radians(ANGLE)) * 1900.0
    print(f"h* = kappa0 / ((mu_f - mu) rho g cos) = {2000.0 / (0.42 * g):.3f} m (Bingham mu = 0)")
    for k, v in files.items():
        print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
