"""The certified static bound with walls on the rough lobe of tests/conftest.py, surveyed as a
raster and as points, at 2 m and 1 m: factor, raw factor, traction residual of the certified field.

    python benchmarks/checks/wall_certification.py

(the search for the reported divergence of the certification with a wall across a deposit)."""

import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from conftest import LOBE_DOMAIN, make_problem, write_lobe  # noqa: E402

from onset import Thickness, Wall  # noqa: E402
from onset.bounds.static import solve_static  # noqa: E402
from onset.fem import discretise  # noqa: E402

WALLS = {
    "none": (),
    "across the toe": (((21.0, 2.0), (21.0, 12.0)),),
    "across, crossing the boundary": (((18.0, 0.0), (18.0, 20.0)),),
    "across the middle": (((15.0, 4.0), (15.0, 14.0)),),
}


def lobe_csv(folder: Path) -> tuple[Path, Path]:
    """The lobe's ESRI grid and the same cells as a points CSV."""
    asc = write_lobe(folder / "lobe.asc")
    lines = asc.read_text().splitlines()
    head = {ln.split()[0]: float(ln.split()[1]) for ln in lines[:6]}
    vals = np.array([[float(v) for v in ln.split()] for ln in lines[6:]])[::-1]
    X, Y = np.meshgrid(
        head["xllcorner"] + np.arange(vals.shape[1]) + 0.5, head["yllcorner"] + np.arange(vals.shape[0]) + 0.5
    )
    keep = vals != head["NODATA_value"]
    csv = folder / "lobe.csv"
    np.savetxt(csv, np.c_[X[keep], Y[keep], vals[keep]], delimiter=",", header="x,y,h", comments="")
    return asc, csv


def main() -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        asc, csv = lobe_csv(Path(d))
        for kind, file in (("raster", asc), ("points", csv)):
            for size in (2.0, 1.0):
                for name, walls in WALLS.items():
                    p = make_problem(
                        shape="polygon",
                        vertices=LOBE_DOMAIN,
                        angle=28.0,
                        density=1900.0,
                        yield_stress=2000.0,
                        basal=0.42,
                        mesh_size=size,
                        thickness=Thickness(kind, file=str(file), outside="zero"),
                    )
                    p = dataclasses.replace(p, walls=tuple(Wall(*w) for w in walls))
                    disc = discretise(p)
                    st = solve_static(disc.mesh, disc.thickness, disc.law, p.walls, degree=2, weight="none")
                    print(
                        f"{kind:6s} {size:3.1f} m {name:30s} {disc.mesh.t.shape[1]:5d} cells: factor {st.factor:.6f} "
                        f"(raw {st.raw_factor:.6f}), residual {st.equality_residual:.1e}",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
