"""onset: safety factor and onset mechanism of a viscoplastic layer on a plane slope."""
from .problem import (Problem, ProblemError, Slope, Material, Base, Domain, Thickness, Wall,
                      DynamicsSettings, Alg2Settings, Inflow, ViscosityLaw, load_problem, parse_problem)
from .constitutive import ShallowLaw, shallow_strain_norm
from .safety import SafetyFactor, safety_factor, discretise, Discretisation, METHODS
from .kinematic import SolverError, SolverStatus, OnsetMechanism
from .sheet import interval_factor, uniform_sheet_factor, SheetFactor

__all__ = [
    "Problem", "ProblemError", "Slope", "Material", "Base", "Domain", "Thickness", "Wall",
    "DynamicsSettings", "Alg2Settings", "Inflow", "ViscosityLaw", "load_problem", "parse_problem",
    "ShallowLaw", "shallow_strain_norm", "SafetyFactor", "safety_factor", "discretise",
    "Discretisation", "METHODS", "SolverError", "SolverStatus", "OnsetMechanism",
    "interval_factor", "uniform_sheet_factor", "SheetFactor",
]
__version__ = "0.1.0"
