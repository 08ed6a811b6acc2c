"""What a sweep found, as plain data (for the report, the JSON and the Python API).

``summarise(sweep, table)``: the points and rows, the verdicts, solver issues, the range of the
factor, the time, the design, the inputs that matter most (rank correlations) and, for a sample,
the probability of flow with its interval (``onset.sweeps.stats``).
"""

from __future__ import annotations

import math

import numpy as np

from .stats import flow_probability, sensitivities


def design_dict(sweep) -> dict:
    if sweep.grid:
        return {"kind": "grid", "axes": {k: list(v) for k, v in sweep.grid}}
    s = sweep.sample
    return {
        "kind": "sample",
        "design": s.design,
        "n": s.n,
        "seed": s.seed,
        "distributions": {k: {"name": d.name, **d.params} for k, d in s.distributions},
    }


def _finite_range(values) -> list | None:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return [float(v.min()), float(v.max())] if v.size else None


def _refinement_counts(df) -> dict:
    """Rows per value of the ``refinement`` column (a bracket's), empty values left out."""
    if "refinement" not in df:
        return {}
    counts = df["refinement"].fillna("").value_counts().to_dict()
    return {str(k): int(v) for k, v in counts.items() if k}


def summarise(sweep, table) -> dict:
    """The summary of ``table`` (the sweep's rows, e.g. from ``onset.sweep``) as a dict."""
    df = table
    ok = df["error"].fillna("") == ""
    verdicts = df["verdict"].value_counts().to_dict()
    out = {
        "name": sweep.name,
        "method": sweep.method,
        "options": sweep.options,
        "keys": list(sweep.keys),
        "design": design_dict(sweep),
        "points": len(sweep.points),
        "rows": int(len(df)),
        "complete": int(len(df)) == len(sweep.points),
        "verdicts": {v: int(verdicts.get(v, 0)) for v in ("flows", "at rest", "not decided")},
        "failed": int((~ok).sum()),
        "unconverged": int((ok & ~df["converged"].astype(bool)).sum()),
        "compiled": int(df["compiled"].astype(bool).sum()),
        "factor_range": _finite_range(df["factor"]),
        "lower_range": _finite_range(df["lower"]),
        "upper_range": _finite_range(df["upper"]),
        "no_load": int(df["no_load"].astype(bool).sum()),
        "refinement": _refinement_counts(df),
        "point_seconds": {"total": float(df["seconds"].sum()), "mean": float(df["seconds"].mean()) if len(df) else 0.0},
        "sensitivity": [
            {"key": s.key, "rank_correlation": None if math.isnan(s.rank_correlation) else s.rank_correlation, "n": s.n}
            for s in sensitivities(df, sweep.keys)
        ],
        "sensitivity_measure": "Spearman rank correlation of the factor with each key",
    }
    if sweep.sample is not None:
        out["flow_probability"] = flow_probability(df["verdict"]).to_dict()
    return out
