"""onset: safety factor and onset mechanism of a viscoplastic layer on a slope or a bed (terrain).

Layers, lowest first (a layer imports only the ones below it; tests/test_architecture.py checks
the contract declared in pyproject.toml): ``onset.model`` (problem, material, thickness) ->
``onset.outdir`` (output folders: the rules every command that writes follows) ->
``onset.mesh`` (meshes) -> ``onset.fem`` (P1 operators, layer integrals) and ``onset.conic``
(the solver wrapper) -> ``onset.bounds`` (upper and lower bounds, the exact sheet formula) ->
``onset.methods`` (the registry and ``safety_factor``) -> ``onset.section`` (the vertical
section) -> ``dvds`` and ``dynamics`` -> ``onset.sweeps`` (grids and samples of problems on
a Dask cluster; ``onset.sweep``) -> ``onset.reports`` -> ``onset.cli``.
"""

from .bounds.kinematic import OnsetMechanism
from .bounds.sheet import SheetFactor, interval_factor, uniform_sheet_factor
from .conic import SolverError, SolveStatus
from .fem import Discretisation, discretise
from .methods import SafetyFactor, get_method, method_names, safety_factor
from .model import (
    Base,
    Domain,
    DynamicsSettings,
    Inflow,
    Material,
    Problem,
    ProblemError,
    ShallowLaw,
    Slope,
    Thickness,
    VelocitySettings,
    ViscosityLaw,
    Wall,
    load_problem,
    parse_problem,
    shallow_strain_norm,
)
from .model.bed import Bed
from .model.site import SiteFrame
from .model.vary import vary
from .sweeps import sweep  # imports neither Dask nor pandas until a sweep runs

__all__ = [
    "Problem",
    "ProblemError",
    "Slope",
    "Material",
    "Base",
    "Domain",
    "Thickness",
    "Wall",
    "DynamicsSettings",
    "VelocitySettings",
    "Inflow",
    "ViscosityLaw",
    "load_problem",
    "parse_problem",
    "ShallowLaw",
    "shallow_strain_norm",
    "SafetyFactor",
    "safety_factor",
    "method_names",
    "get_method",
    "discretise",
    "Discretisation",
    "SolverError",
    "SolveStatus",
    "OnsetMechanism",
    "interval_factor",
    "uniform_sheet_factor",
    "SheetFactor",
    "SiteFrame",
    "Bed",
    "vary",
    "sweep",
]
__version__ = "0.2.0"
