"""Polygon mesh model: padded face arrays, validation and adjacency.

Convention
----------
A mesh is a pair of numpy arrays ``(V, F)``:

``V``
    ``(n, 3)`` float64 vertex positions.
``F``
    ``(m, k)`` int64 face array, ``k`` the size of the largest face. Each row lists the
    vertex indices of one face; rows of faces smaller than ``k`` are padded **at the end**
    with ``-1``. A pure quad mesh is ``(m, 4)`` without padding, a triangle in a quad mesh
    is ``[a, b, c, -1]``, a single pentagon makes ``k = 5``.

Face vertices run counter-clockwise seen from the outside, i.e. seen from the tip of the
surface normal (right-hand rule). Half-edge ``j`` of face ``f`` runs from ``F[f, j]`` to
``F[f, (j + 1) % s]``, ``s`` the face size. With this orientation every interior edge is
traversed once in each direction; the outer boundary of a disc runs counter-clockwise,
the boundaries of holes clockwise.

Vertex classes
--------------
*boundary vertex*
    a vertex on a boundary edge (an edge used by one face).
*corner vertex*
    a boundary vertex with exactly one incident face (so, in an edge-manifold mesh,
    valence 2): the corners of a rectangular grid. See :func:`corner_vertices`.
*edge vertex*
    a boundary vertex that is not a corner vertex.

All functions are vectorised over faces; only boundary-loop walking loops in Python.
Validation failures raise :class:`pqcad.errors.MeshError` with one-line messages.

The package's modules: :mod:`~pqcad.mesh.arrays` (the arrays, sizes, validation),
:mod:`~pqcad.mesh.adjacency` (edges, neighbours, boundaries), :mod:`~pqcad.mesh.ops`
(triangulation, splits, normals, merging), :mod:`~pqcad.mesh.model` (:class:`Mesh`),
:mod:`~pqcad.mesh.metrics`, :mod:`~pqcad.mesh.io`; this file only re-exports.
"""

from pqcad.mesh.adjacency import (boundary_edges, boundary_loops, boundary_vertices, corner_vertices, edge_faces,
                                  edge_map, edges, face_adjacency, half_edges, valence, vertex_faces,
                                  vertex_neighbours)
from pqcad.mesh.arrays import (as_faces, as_vertices, corner_table, face_lists, face_sizes, is_quad_mesh, pad_faces,
                               require_quads, validate)
from pqcad.mesh.model import Mesh
from pqcad.mesh.ops import face_centroids, face_normals, merge_close_vertices, split_quads, triangulate

__all__ = [
    "as_faces", "as_vertices", "corner_table", "face_sizes", "is_quad_mesh", "pad_faces", "face_lists", "validate",
    "require_quads", "edges", "edge_map", "half_edges", "edge_faces", "face_adjacency", "vertex_faces",
    "vertex_neighbours", "valence", "boundary_edges", "boundary_loops", "boundary_vertices", "corner_vertices",
    "triangulate", "split_quads", "face_centroids", "face_normals", "merge_close_vertices", "Mesh",
]
