"""One compiled kinematic program per mesh structure, reused over the points of a sweep.

For a fixed mesh, walls and thickness shape the layer integrals (onset.fem.layer) are linear
in five scalars of the shallow law (docs/model.md, section 2; N = rho g cos(theta)):

    K  = kappa0 I1 + mu N I2        Ke = kappa0 I1e + mu N I2e      (N m, N)
    F  = mu_f N I1phi               G  = rho g sin(theta) I1phi     (N)
    P  = N I2                       Pe = N I2e

with I1 = int_T h, I2 = int_T h^2 / 2, I1phi = int_T h phi_i and I1e, I2e their facet
counterparts: the layer integrals of the unit law (rho = g = kappa0 = mu_f = 1, mu = 0,
theta = 0). The kinematic operators are linear in the layer integrals, so their weights lie
in the span of two fixed vectors per group (strain: 2 I1, 2 I2; friction: I1phi; jumps: I1e,
I2e) and their load in the span of two (the gravity part from I1phi, the pressure part from
I2, I2e); scaling the thickness (thickness.value, thickness.height) only scales I1 and I2.
``BasisKinematicProgram`` compiles the program once with those few coefficients as
parameters; every point of the same structure then costs a solve.

On a bed (``disc.layer.bed``: facet T with area factor J_T, normal gravity g_n,T = g gamma_T and
load coefficients a_T = g alpha_T, gamma and alpha fixed by the bed's geometry) the same holds
with the facets' weights inside the unit integrals: the unit law on the facets of unit gravity
(g_n = gamma, a = alpha) gives I1 -> J I1, I2 -> gamma J I2, G -> alpha J I1phi, I1e -> I1e |e|_bed,
I2e -> gamma_e I2e |e|_bed. The weights of p1 on a bed are those of the plane, but its nodal friction
cones also carry the bound of the jumps between facets, B(Ke) (``bed_jump_weights``, linear in Ke):

    friction weight = mu_f rho g (gamma J I1phi)_i + kappa0 B(I1e)_i + mu rho g B(gamma_e I2e)_i

three vectors, so the bed's basis has three members (cohesion, pressure, doubled cohesion), whose
friction weights F + B(I1e), F + B(gamma_e I2e), F + 2 B(I1e) span them, and whose loads (gravity
alone, pressure alone, both) span rho g (gravity + pressure). The reference plane's angle enters
gamma and alpha: a sweep that changes it on a bed leaves the basis (the point is compiled anew).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import replace

import numpy as np

from onset.bounds.kinematic import (
    OPERATORS,
    BasisKinematicProgram,
    KinematicOperators,
    KinematicProgram,
    KinematicResult,
    OperatorBasis,
)
from onset.fem.layer import layer_integrals
from onset.model import ShallowLaw

UNIT_LAW = ShallowLaw(
    density=1.0, gravity=1.0, angle_radians=0.0, yield_stress=1.0, friction_coefficient=0.0, basal_friction=1.0
)
PROGRAMS_PER_MESH = 4  # row structures kept per mesh (e.g. with and without basal friction)


def operator_basis(disc, method: str, walls, ops: KinematicOperators) -> OperatorBasis | None:
    """The basis (module docstring) of the operators ``ops`` of ``disc``, or None when the
    unit-law operators do not have the rows of ``ops`` (then the point is solved on its own)."""
    bed = disc.layer.bed
    build = OPERATORS[method]
    members = [build(disc.mesh, m, walls) for m in (_members(disc) if bed is None else _bed_members(disc, bed))]
    weights = []
    for g, (mats, w) in enumerate(_groups(ops)):
        if w.size == 0:  # e.g. no basal friction at this point: the group has no rows
            weights.append(np.zeros((0, 0)))
        elif all(_same_rows(_groups(m)[g][0], mats) for m in members):
            weights.append(np.column_stack([_groups(m)[g][1] for m in members]))
        else:
            return None
    loads = np.column_stack([m.load for m in members])
    return OperatorBasis(ops=ops, weights=tuple(weights), loads=loads)


def _members(disc) -> tuple:
    """The plane's two unit layers: gravity (K = I1, F, G = I1phi) and pressure (K = I2, P, Pe)."""
    unit = layer_integrals(disc.mesh, disc.thickness, UNIT_LAW)
    zero = np.zeros_like
    gravity = replace(unit, G=unit.F, P=zero(unit.P), Pe=zero(unit.Pe))
    pressure = replace(unit, K=unit.P, Ke=unit.Pe, G=zero(unit.G))
    return gravity, pressure


def _bed_members(disc, bed) -> tuple:
    """The bed's three unit layers (module docstring), on the facets of unit gravity."""
    g = disc.law.gravity
    unit_bed = replace(bed, normal_gravity=bed.normal_gravity / g, load_gravity=bed.load_gravity / g)
    unit = layer_integrals(disc.mesh, disc.thickness, UNIT_LAW, bed=unit_bed)
    zero = np.zeros_like
    cohesion = replace(unit, P=zero(unit.P), Pe=zero(unit.Pe))
    pressure = replace(unit, K=unit.P, Ke=unit.Pe, G=zero(unit.G), G2=None if unit.G2 is None else zero(unit.G2))
    doubled = replace(unit, K=2.0 * unit.K, Ke=2.0 * unit.Ke)
    return cohesion, pressure, doubled


def _groups(ops: KinematicOperators):
    """(matrices, weights) of the three groups of cones: strain, friction, jumps."""
    return [(ops.strain, ops.strain_weight), (ops.friction, ops.friction_weight), (ops.jump, ops.jump_weight)]


def _same_rows(a, b) -> bool:
    """Whether two lists of sparse matrices are equal (the same rows of the same maps)."""
    return len(a) == len(b) and all(A.shape == B.shape and (A != B).nnz == 0 for A, B in zip(a, b))


class ProgramCache:
    """Compiled programs of one process (a Dask worker or the serial run), by mesh key.

    ``solve(key, disc, method, walls, ops)``: the first program of that key that ``fits`` the
    operators is given their data and solved; otherwise a new one is compiled (and counted in
    ``builds``). ``parametric=False`` compiles a plain program for every point (the baseline)."""

    def __init__(self, parametric: bool = True):
        self.parametric = parametric
        self.programs: OrderedDict = OrderedDict()  # key -> list of programs
        self.builds = 0

    def solve(self, key, disc, method: str, walls, ops: KinematicOperators, settings=None) -> tuple:
        """(KinematicResult, whether a program was compiled for this point)."""
        if not self.parametric:
            self.builds += 1
            return KinematicProgram(ops).solve(settings), True
        programs = self.programs.setdefault(key, [])
        self.programs.move_to_end(key)
        for prog in programs:
            if prog.fits(ops):
                prog.set_data(ops)
                return prog.solve(settings), False
        prog = self._build(disc, method, walls, ops)
        programs.insert(0, prog)
        del programs[PROGRAMS_PER_MESH:]
        while len(self.programs) > PROGRAMS_PER_MESH:
            self.programs.popitem(last=False)
        self.builds += 1
        return prog.solve(settings), True

    @staticmethod
    def _build(disc, method, walls, ops) -> KinematicProgram:
        basis = operator_basis(disc, method, walls, ops)
        if basis is not None:
            prog = BasisKinematicProgram(basis, ops)
            if prog.fits(ops):
                return prog
        return KinematicProgram(ops)  # not a member of its own basis: a plain program (never refits)


def solve_with_cache(cache: ProgramCache, key, disc, method, walls, settings=None) -> tuple[KinematicResult, bool]:
    """The kinematic bound of ``disc`` by ``method`` through the cache: (result, compiled).

    The conic solver starts afresh at every point (``warm_start=False``: cvxpy would otherwise
    update the previous point's Clarabel solver, keeping its equilibration), so a point's
    numbers do not depend on which points its process solved before (measured: no slower)."""
    ops = OPERATORS[method](disc.mesh, disc.layer, walls)
    return cache.solve(key, disc, method, walls, ops, {"warm_start": False, **(settings or {})})
