"""Axis labels for the numeric keys of a problem file: the key, its symbol and its SI unit (angles
in degrees, as typed), e.g. "slope.angle: theta (degrees)", "material.yield_stress: kappa0 (Pa)".
A key not listed gets its unit from the last part of its name, or "(-)" when it is a number
without one (a friction coefficient)."""

from __future__ import annotations

KNOWN = {
    "slope.angle": ("theta", "degrees"),
    "slope.angle_degrees": ("theta", "degrees"),
    "slope.gravity": ("g", "m/s2"),
    "material.density": ("rho", "kg/m3"),
    "material.yield_stress": ("kappa0", "Pa"),
    "material.friction_coefficient": ("mu", "-"),
    "material.friction_angle": ("phi", "degrees"),
    "material.viscosity": ("eta", "Pa s"),
    "base.friction": ("mu_f", "-"),
    "thickness.value": ("h", "m"),
    "thickness.height": ("h_max", "m"),
    "thickness.radius": ("R", "m"),
    "domain.mesh_size": ("", "m"),
}
BY_NAME = {
    "angle": "degrees",
    "azimuth": "degrees",
    "stress": "Pa",
    "pressure": "Pa",
    "density": "kg/m3",
    "viscosity": "Pa s",
    "consistency": "Pa s^n",
    "length": "m",
    "width": "m",
    "radius": "m",
    "height": "m",
    "thickness": "m",
    "value": "m",
    "size": "m",
    "time": "s",
    "t_end": "s",
}


def key_unit(key: str) -> str:
    """The SI unit of a problem key ("-" for a pure number)."""
    if key in KNOWN:
        return KNOWN[key][1]
    last = key.rsplit(".", 1)[-1]
    return next((u for name, u in BY_NAME.items() if name in last), "-")


def key_label(key: str) -> str:
    """ "key: symbol (unit)" for an axis."""
    symbol = KNOWN.get(key, ("", ""))[0]
    return f"{key}: {symbol} ({key_unit(key)})" if symbol else f"{key} ({key_unit(key)})"
