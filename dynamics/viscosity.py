"""Pointwise (per triangle) steps of ALG2 for the strain variable q: the plastic shrink,
with the viscosity either in the linear v-step (constant eta) or here (power law).

Strain rates are written in "norm coordinates" e = E d (E = onset.model.constitutive.shallow_norm_map(),
|e| = ||D||_s, 1 component in 1D, 3 in 2D), so that per unit area of a cell of thickness h

    plastic dissipation      2 kbar(h) |e|                       (W/m2)
    viscous potential        h psi(|e|)                          (W/m2)
        constant eta:        psi(s) = 2 eta s^2                  (=> etabar (|d|^2 + (tr d)^2))
        power law (Norton):  psi(s) = 4 K m/(m+1) s^(1 + 1/m)    (eta = K s^(1/m - 1), s = ||D||_s)

(psi'(s) = 4 eta(s) s, so that the stress is N' = 2 etabar(|D|) A(d) + plastic part).
The q-step of ALG2 minimises, cell by cell, with y = e(v) + sigma/r and weight h r:

    2 kbar |q| + h psi(|q|) [power law only] + (h r / 2) |q - y|^2

whose solution is q = s y/|y| with s = 0 if r |y| <= 2 kbar / h (exact rest: no
regularisation), else the root of a scalar equation (linear for the Bingham shrink,
r (|y| - s) = 2 kbar / h + 4 K s^(1/m) for the power law).
"""

from __future__ import annotations

import numpy as np

from onset.conic import SolverError


def plastic_shrink(y: np.ndarray, threshold: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q = y max(0, 1 - threshold/|y|) column-wise; y has shape (ncomp, n), threshold (n,).

    Returns (q, |y|). Exactly zero where |y| <= threshold.
    """
    ny = np.sqrt(np.einsum("ij,ij->j", y, y))
    # 1 - threshold / |y| <= 0 where |y| <= threshold (|y| = 0 divides by the tiny floor instead)
    fac = np.maximum(1.0 - threshold / np.maximum(ny, 1e-300), 0.0)
    return y * fac, ny


def power_law_magnitude(
    c: np.ndarray, r: float, consistency: float, exponent: float, rtol: float = 1e-13, max_iterations: int = 100
) -> np.ndarray:
    """The root s in [0, c] of  r (c - s) = 4 K s^(1/m)  (vectorised, safeguarded Newton).

    c = |y| - 2 kbar/(h r) > 0 (1/s), r the penalty (Pa s), K the consistency (Pa s^(1/m)),
    m the exponent. The left side decreases and the right side increases in s, so the
    root is unique; Newton steps that leave the bracket [lo, hi] are replaced by bisection.
    """
    c = np.asarray(c, dtype=float)
    a = 4.0 * consistency
    p = 1.0 / exponent
    lo = np.zeros_like(c)
    hi = c.copy()
    # start from the root of the dominant term
    s = np.minimum(c, np.where(a > 0, (r * c / a) ** exponent, c))
    s = np.clip(s, 0.0, c)
    scale = np.maximum(r * c, 1e-300)
    for _ in range(max_iterations):
        sp = np.maximum(s, 1e-300)
        f = a * sp**p + r * (s - c)
        done = np.abs(f) <= rtol * scale
        if np.all(done):
            break
        lo = np.where(f < 0, s, lo)
        hi = np.where(f > 0, s, hi)
        df = a * p * sp ** (p - 1.0) + r
        sn = s - f / df
        bad = ~((sn > lo) & (sn < hi))
        s = np.where(done, s, np.where(bad, 0.5 * (lo + hi), sn))
    else:
        raise SolverError(f"power-law pointwise step: Newton did not converge in {max_iterations} iterations")
    return s


def power_law_shrink(
    y: np.ndarray, threshold: np.ndarray, r: float, consistency: float, exponent: float
) -> tuple[np.ndarray, np.ndarray]:
    """q-step with the power-law viscosity: q = s(|y|) y/|y|, s = 0 where |y| <= threshold.

    threshold = 2 kbar/(h r) (1/s) per cell; see ``power_law_magnitude``.
    """
    ny = np.sqrt(np.einsum("ij,ij->j", y, y))
    moving = ny > threshold
    s = np.zeros_like(ny)
    if np.any(moving):
        s[moving] = power_law_magnitude(ny[moving] - threshold[moving], r, consistency, exponent)
    with np.errstate(divide="ignore", invalid="ignore"):
        fac = np.where(moving, s / np.where(ny > 0, ny, 1.0), 0.0)
    return y * fac, ny
