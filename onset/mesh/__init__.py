"""Meshes of the plan-view domain and their geometry (no materials): generation, cell measures,
facets, walls."""

from .generate import (
    DEFAULT_MAX_CELLS,
    build_mesh,
    check_cell_budget,
    estimate_cells,
    read_mesh,
    structured_interval,
    structured_rectangle,
    triangulate,
)
from .geometry import Facets, Mesh, cell_measures, cell_vertices, max_edge_length, mesh_facets, signed_measures
from .walls import wall_facet_lists, wall_facets, wall_node_lists, wall_nodes, wall_resolved

__all__ = [
    "DEFAULT_MAX_CELLS",
    "build_mesh",
    "check_cell_budget",
    "estimate_cells",
    "read_mesh",
    "structured_interval",
    "structured_rectangle",
    "triangulate",
    "Facets",
    "Mesh",
    "cell_measures",
    "cell_vertices",
    "max_edge_length",
    "mesh_facets",
    "signed_measures",
    "wall_facet_lists",
    "wall_facets",
    "wall_node_lists",
    "wall_nodes",
    "wall_resolved",
]
