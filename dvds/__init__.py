"""DVDS: discontinuous velocity domain splitting (MODEL.md section 7).

geometry (split families) -> quadrature (piece and cut integrals on the mesh) -> rigid (one
parametrised SOCP per split) -> evaluator -> search (multi-start + Nelder-Mead) -> report
(``safety_factor(problem, "dvds")``, ``dvds_split.png``) and cli (``onset dvds``).
Nothing is imported here, so that ``onset`` can import ``dvds.report`` lazily.
"""
