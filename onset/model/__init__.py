"""The problem and the material, with no mesh: data model, problem files, constitutive laws,
thickness fields. The lowest layer of the package: it imports nothing else of the project."""

from .constitutive import ShallowLaw, drucker_prager_coefficient, shallow_strain_norm
from .errors import ProblemError
from .problem import Base, Domain, Material, Problem, Slope, Thickness, ViscosityLaw, Wall
from .settings import DynamicsSettings, Inflow, VelocitySettings
from .thickness import MeshThickness, ThicknessFunction, problem_thickness, thickness_from_spec
from .toml import load_problem, parse_problem

__all__ = [
    "ShallowLaw",
    "drucker_prager_coefficient",
    "shallow_strain_norm",
    "ProblemError",
    "Base",
    "Domain",
    "Material",
    "Problem",
    "Slope",
    "Thickness",
    "ViscosityLaw",
    "Wall",
    "VelocitySettings",
    "DynamicsSettings",
    "Inflow",
    "MeshThickness",
    "ThicknessFunction",
    "problem_thickness",
    "thickness_from_spec",
    "load_problem",
    "parse_problem",
]
