"""Primal-dual gap and time of the kinematic SOCPs on thin-edged domes (notes/issue-2.md).
Run from the repository root: python benchmarks/checks/kinematic_gap.py"""

from onset import Base, Domain, Material, Problem, Slope, Thickness, safety_factor

for hs, H, k0 in [(0.2, 0.05, 10.0), (0.1, 0.5, 100.0), (0.1, 0.02, 1.0), (0.05, 0.5, 100.0)]:
    p = Problem(
        Slope(15.0),
        Material("bingham", 1000.0, k0, 0.0, 10.0),
        Base(0.2),
        Domain("rectangle", hs, length=10.0, width=5.0),
        Thickness("dome", center=(5.0, 2.5), radius=2.5, height=H),
    )
    for m in ("p1", "p1-discontinuous"):
        r = safety_factor(p, m)
        print(
            f"{m:17s} mesh {hs:5g} m  height {H:5g} m  {r.n_cells:6d} cells  factor {r.safety_factor:.10f}  "
            f"gap {r.status.relative_gap:.1e}  {r.status.total_seconds:.2f} s"
        )
