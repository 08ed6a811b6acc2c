"""Checks behind notes/issue-22-static.md (the certified static bound on a bed):

    python benchmarks/checks/bed_static_checks.py plane   # a tilted plane given as a bed against the plane
    python benchmarks/checks/bed_static_checks.py iters   # interior-point iterations and seconds, bed and plane
    python benchmarks/checks/bed_static_checks.py jump    # S = pbar(h) Q on a thickness with a jump (where)

(OMP_NUM_THREADS=1; the cases are those of tests/test_bed_static.py and benchmarks/bed_static.py.)"""

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "benchmarks")]

import bed_static as bench  # noqa: E402
import test_bed_static as T  # noqa: E402
from conftest import make_problem  # noqa: E402

from onset import Thickness  # noqa: E402
from onset.bounds.kinematic import OPERATORS, solve_kinematic  # noqa: E402
from onset.bounds.static import solve_static  # noqa: E402
from onset.fem import discretise  # noqa: E402

PLANE_CASES = [
    (degree, weight, law, mu)
    for law, mu in (("bingham", 0.0), ("drucker-prager", 0.2))
    for degree, weight in ((1, "none"), (2, "none"), (2, "pressure"))
]


def plane() -> None:
    print("| law | field | plane | bed | rel. diff. | Clarabel (plane / bed) |")
    for degree, weight, law, mu in PLANE_CASES:
        p = make_problem(
            "rectangle", angle=T.THETA, basal=0.35, yield_stress=500.0, mu=mu, law=law, length=12.0, width=8.0,
            mesh_size=1.2, thickness=T.DOME, walls=T.WALL,
        )  # fmt: skip
        flat, bed = T._tilted_plane_as_bed(p)
        f0, f1 = T._static(flat, degree, weight), T._static(bed, degree, weight)
        print(
            f"| {law} | {degree}, {weight} | {f0.factor:.8f} | {f1.factor:.8f} | {f1.factor / f0.factor - 1:.1e} | "
            f"{f0.status.outcome.value} / {f1.status.outcome.value} |"
        )


def iters() -> None:
    for hs in (0.6, 0.3):
        bed = discretise(bench.problem(hs, True))
        flat = discretise(bench.problem(hs, False), bed.mesh)
        for name, d in (("plane", flat), ("bed", bed)):
            t0 = time.perf_counter()
            st = solve_static(d.mesh, d.thickness, d.law, degree=2, weight="pressure", bed=d.layer.bed)
            s = st.status
            print(
                f"{bed.mesh.t.shape[1]} cells {name}: {s.outcome.value}, {s.attempts} attempt(s), {s.iterations} "
                f"iterations, solve {s.solve_seconds:.2f} s, total {time.perf_counter() - t0:.2f} s",
                flush=True,
            )


def jump() -> None:
    ellipse = Thickness("expression", expression="where(((x - 35)/20)**2 + ((y - 20)/16)**2 < 1, 1.5, 0)")
    p = make_problem(
        "rectangle", angle=30.0, yield_stress=300.0, basal=0.404, density=1800.0, length=100.0, width=40.0,
        mesh_size=4.0, thickness=ellipse,
    )  # fmt: skip
    d = discretise(p)
    print(f"{d.mesh.t.shape[1]} cells, p1 {solve_kinematic(OPERATORS['p1'](d.mesh, d.layer, ())).factor:.6f}")
    for degree, weight in ((1, "none"), (1, "pressure"), (2, "pressure")):
        st = solve_static(d.mesh, d.thickness, d.law, degree=degree, weight=weight)
        print(f"static degree {degree}, {weight}: {st.factor:.6f}")


if __name__ == "__main__":
    {"plane": plane, "iters": iters, "jump": jump}[sys.argv[1] if len(sys.argv) > 1 else "plane"]()
