"""The colour scale of a positive field (a thickness, a speed, a pressure): linear or logarithmic,
chosen by the data's range, clipped, and stated on the colour bar.

Rule (``choose_scale``), on the values above ``floor`` (the wet cells):

- linear from 0 to the maximum when at most a quarter of the values lie in the lowest 5 % of
  that range (below 0.05 max): a linear scale then shows every part of the field and keeps a
  pile-up (1.5 -> 3.95 m at a wall) distinct;
- logarithmic otherwise (a thin film over much of the area would be one colour on a linear
  scale), from vmin = max(floor, the 2nd percentile, max / 10^decades) to the maximum, values
  below vmin drawn in the lowest colour (clipped): at most ``decades`` decades, so that a factor
  of 2.6 near the top still spans a visible part of the map.

``ColourScale.label(quantity)`` writes the choice on the bar: "thickness h (m); linear scale" or
"thickness h (m); log scale, clipped below 1 cm".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LOW_SHARE = 0.05  # a value below LOW_SHARE * max is in the lowest 5 % of a linear scale
MAX_LOW_FRACTION = 0.25  # linear if at most this fraction of the values is there
DECADES = 3.0


@dataclass(frozen=True)
class ColourScale:
    """``kind`` "linear" or "log", the colour range [vmin, vmax] (units of the field)."""

    kind: str
    vmin: float
    vmax: float

    def norm(self):
        """The matplotlib normalisation (clipping below vmin and above vmax)."""
        from matplotlib.colors import LogNorm, Normalize

        if self.kind == "log":
            return LogNorm(vmin=self.vmin, vmax=self.vmax, clip=True)
        return Normalize(vmin=self.vmin, vmax=self.vmax, clip=True)

    def label(self, quantity: str, unit: str = "m") -> str:
        """The colour bar's label: the quantity with its unit, the scale and where it is clipped."""
        if self.kind == "log":
            return f"{quantity}; log scale, clipped below {format_value(self.vmin, unit)}"
        return f"{quantity}; linear scale"


def format_value(x: float, unit: str = "m") -> str:
    """A short value with its unit (lengths below 1 m in cm or mm)."""
    if unit == "m" and x < 1.0:
        return f"{x * 1e3:.3g} mm" if x < 0.01 else f"{x * 100:.3g} cm"
    return f"{x:.3g} {unit}"


def choose_scale(values, floor: float = 0.0, decades: float = DECADES) -> ColourScale:
    """Linear or log colour scale for the finite values above ``floor`` (see the module
    docstring); linear on [0, 1] when there are none."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v) & (v > floor)]
    if v.size == 0:
        return ColourScale("linear", 0.0, 1.0)
    top = float(v.max())
    if np.mean(v < LOW_SHARE * top) <= MAX_LOW_FRACTION:
        return ColourScale("linear", 0.0, top)
    lo = max(float(floor), float(np.percentile(v, 2)), top * 10.0**-decades)
    return ColourScale("log", min(lo, 0.5 * top), top)
