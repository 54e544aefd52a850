"""Catmull-Clark subdivision of polygon meshes with boundary rules and control objects.

Step 3 of the thesis (section 4.4): a coarse topology mesh is refined by Catmull-Clark
subdivision [CaCa78] and constrained to the design after every iteration by control
objects (points, curves, surfaces; :mod:`pqcad.subdivision.controls`).

Rules (thesis eqs. 4.11-4.14 and their generalisation to arbitrary topology)
--------------------------------------------------------------------------------
face point
    the mean of the face's vertices (any face size).
edge point (interior edge)
    the mean of the two endpoints and the two adjacent face points.
vertex point (interior vertex)
    ``(Q + 2 R + (n - 3) S) / n``: ``Q`` the mean of the adjacent face points, ``R`` the
    mean of the midpoints of the incident edges, ``S`` the old position, ``n`` the
    valence. The thesis prints ``Q/n + 2R/n + S(n-3)/n``, which is the same.
new faces
    every ``k``-gon becomes ``k`` quads ``(v_i', e_i, f, e_{i-1})``: the vertex point of
    its corner ``i``, the edge point of its edge ``i -> i+1``, its face point and the edge
    point of its edge ``i-1 -> i``. The orientation of the face is kept. After one step
    the mesh has ``sum(face sizes)`` quads, then 4x as many per step.

Naked (boundary) edges, option ``naked`` (thesis appendix "Catmull Clark Subdivision")
-----------------------------------------------------------------------------------------
``"loose"``
    boundary vertices unrestrained: a boundary edge point is the mean of its two
    endpoints and its single face point, a boundary vertex gets the general vertex
    formula over what exists (``Q`` over its faces, ``R`` over its edges, ``n`` its
    number of incident edges). The mesh shrinks along its boundary.
``"fixed"`` (default)
    old boundary vertices stay where they are and boundary edge points are the edge
    midpoints, so every new boundary vertex lies on the polygonal perimeter of the base
    mesh (the thesis: "all newly generated vertices are located on the polygonal
    perimeter of the base mesh").
``"tight"``
    the average of the loose and the fixed positions, for boundary vertices and boundary
    edge points alike (the thesis: "the average position between the 'Fixed' and the
    'Loose' condition").
``"crease"`` (not in the thesis; the standard sharp-boundary rule)
    boundary edge point = midpoint, boundary vertex ``(p_prev + 6 p + p_next) / 8``
    (``p_prev``, ``p_next`` its neighbours along the boundary), corners fixed: each
    boundary converges to the uniform cubic B-spline of its boundary polygon,
    interpolating the corners. A boundary vertex with more than two boundary edges (two
    boundary loops touching) is kept fixed.

Fixed vertices, option ``corners``
    Vertices listed in ``corners`` (indices or a boolean mask) keep their position in
    every mode (their vertex point is the old position), wherever they are. By default
    no vertex is fixed for ``"loose"``, and the corner vertices
    (:func:`pqcad.mesh.corner_vertices`: boundary vertices with a single face, valence 2
    in a manifold mesh) are fixed for ``"fixed"``, ``"tight"`` and ``"crease"``. For
    ``"fixed"`` this changes nothing on the boundary (all boundary vertices stay); for
    ``"tight"`` it keeps the corners of a patch exactly in place instead of moving them
    half-way towards the loose position.

Vertices that belong to no face are copied unchanged (keeping their index).

Vertex numbering of a step's output: first the ``n`` vertex points (new vertex ``i``
comes from old vertex ``i``), then one edge point per edge of :func:`pqcad.mesh.edges`
(in that order), then one face point per face.
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from pqcad.errors import InputError
from pqcad.mesh import as_faces, as_vertices, corner_table, edge_map, validate
from pqcad.subdivision.controls import apply_controls

__all__ = [
    "NAKED_MODES",
    "SubdivisionResult",
    "catmull_clark",
    "linear_subdivision",
    "smooth",
    "subdivide",
    "vertex_kind",
]

#: allowed values of the ``naked`` option
NAKED_MODES = ("loose", "fixed", "tight", "crease")

#: vertex classes in :attr:`SubdivisionResult.kind`
INTERIOR, BOUNDARY, CORNER = 0, 1, 2
#: parent classes in :attr:`SubdivisionResult.parent_kind`
FROM_VERTEX, FROM_EDGE, FROM_FACE = 0, 1, 2


@dataclass
class SubdivisionResult:
    """Output of a subdivision or smoothing run.

    Attributes
    ----------
    V : (n_new, 3) float64
        New vertex positions.
    F : (m_new, k) int64
        New faces (``(m_new, 4)`` quads after at least one subdivision step; the input
        faces when only smoothing was done).
    attrs : (n_new, d) float64 or None
        Per-vertex data carried by plain averaging (``P @ attrs``), ``None`` if none was
        given. A 1-D input gives a 1-D output.
    kind : (n_new,) int8
        0 interior, 1 boundary, 2 corner: a corner vertex of the mesh
        (:func:`pqcad.mesh.corner_vertices`) or a fixed vertex (listed in ``corners``,
        kept fixed in every step, wherever it is).
    fixed : (n_new,) bool
        Vertices kept in place by the boundary rule's corner set: the vertex points of
        fixed vertices. Pass it as ``corners`` to the next step to keep the same vertices
        fixed (this is what :func:`subdivide` does).
    parent_kind : (n_new,) int8
        Of the last step: 0 the vertex point of old vertex ``parent``, 1 the edge point of
        old edge ``parent`` (row of ``pqcad.mesh.edges(F_old)``), 2 the face point of old
        face ``parent``.
    parent : (n_new,) int64
        Index of the old vertex, edge or face (see ``parent_kind``), of the last step.
    face_parent : (m_new,) int64
        Face of the *input* mesh each new face lies in (composed over all steps).
    P : scipy.sparse.csr_matrix, shape (n_new, n_in)
        Plain-averaging prolongation from the vertices of the *input* mesh (composed over
        all steps): a face point averages the face's vertices, an edge point its two
        endpoints, a vertex point copies its vertex. ``attrs = P @ attrs_in``; exact for
        data that is linear over the linearly subdivided base mesh.
    steps : int
        Number of subdivision steps done.
    smooth_steps : int
        Number of smoothing-only steps done.
    """

    V: np.ndarray
    F: np.ndarray
    attrs: np.ndarray | None
    kind: np.ndarray
    fixed: np.ndarray
    parent_kind: np.ndarray
    parent: np.ndarray
    face_parent: np.ndarray
    P: sp.csr_matrix = field(repr=False)
    steps: int = 0
    smooth_steps: int = 0


# ----------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------
def _check_naked(naked):
    if not isinstance(naked, str) or naked.lower() not in NAKED_MODES:
        raise InputError(f"naked edge mode must be one of {', '.join(NAKED_MODES)}, "
                         f"got {naked!r}")
    return naked.lower()


def _sum_rows(idx, X, n):
    """``out[i] = sum of X[j] with idx[j] == i`` for (c, d) ``X`` (bincount per column)."""
    X = np.asarray(X, dtype=np.float64)
    if X.ndim == 1:
        return np.bincount(idx, weights=X, minlength=n)
    return np.stack([np.bincount(idx, weights=X[:, j], minlength=n)
                     for j in range(X.shape[1])], axis=1).reshape(n, X.shape[1])


class _Topo:
    """Adjacency of one mesh needed by a Catmull-Clark step (computed once per step)."""

    def __init__(self, F, n):
        face, pos, cur, nxt, _ = corner_table(F)
        E, inv, _, _, _ = edge_map(F)
        m = F.shape[0]
        self.n, self.m = n, m
        self.face, self.pos, self.cur, self.nxt = face, pos, cur, nxt
        self.E, self.inv = E, inv
        self.sizes = np.bincount(face, minlength=m)
        ecount = np.bincount(inv, minlength=len(E))
        self.bedge = ecount == 1
        self.nf = np.bincount(cur, minlength=n)             # faces per vertex
        self.val = np.bincount(E.ravel(), minlength=n)      # edges per vertex
        Eb = E[self.bedge]
        self.Eb = Eb
        self.nb = np.bincount(Eb.ravel(), minlength=n)      # boundary edges per vertex
        self.bnd = self.nb > 0
        self.topo_corner = self.bnd & (self.nf == 1)


def _corner_mask(corners, n, naked, topo):
    """Resolve the ``corners`` option to a boolean mask of fixed vertices."""
    if corners is None:
        if naked == "loose":
            return np.zeros(n, dtype=bool)
        return topo.topo_corner.copy()
    c = np.asarray(corners)
    if c.dtype == bool:
        if c.shape != (n,):
            raise InputError(f"corners mask must have one entry per vertex ({n}), "
                             f"got shape {c.shape}")
        return c.copy()
    if c.size == 0:
        return np.zeros(n, dtype=bool)
    if c.dtype.kind not in "iu" or c.ndim != 1:
        raise InputError("corners must be a boolean mask or a 1-D array of vertex indices")
    if c.min() < 0 or c.max() >= n:
        raise InputError(f"corners: vertex index {int(c.min() if c.min() < 0 else c.max())} "
                         f"out of range (mesh has {n} vertices)")
    mask = np.zeros(n, dtype=bool)
    mask[c] = True
    return mask


def _check_attrs(attrs, n):
    if attrs is None:
        return None
    try:
        A = np.asarray(attrs, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("attrs must be a numeric (n, d) array") from None
    if A.ndim not in (1, 2) or A.shape[0] != n:
        raise InputError(f"attrs must have one row per vertex ({n}), got shape {A.shape}")
    return A


def _vertex_points(V, topo, FP, naked, fixed):
    """Catmull-Clark vertex point of every vertex under the naked rule.

    Returns the (n, 3) positions. ``FP`` are the face points (face centroids).
    """
    n = topo.n
    E = topo.E
    Qs = _sum_rows(topo.cur, FP[topo.face], n)
    M = 0.5 * (V[E[:, 0]] + V[E[:, 1]])
    Rs = _sum_rows(E[:, 0], M, n) + _sum_rows(E[:, 1], M, n)
    nf = np.maximum(topo.nf, 1)[:, None]
    val = topo.val.astype(np.float64)[:, None]
    vs = np.maximum(val, 1.0)
    general = (Qs / nf + 2.0 * Rs / vs + (val - 3.0) * V) / vs
    out = general
    bnd = topo.bnd
    if naked == "fixed":
        out[bnd] = V[bnd]
    elif naked == "tight":
        out[bnd] = 0.5 * (general[bnd] + V[bnd])
    elif naked == "crease":
        Eb = topo.Eb
        nbsum = _sum_rows(Eb[:, 0], V[Eb[:, 1]], n) + _sum_rows(Eb[:, 1], V[Eb[:, 0]], n)
        reg = topo.nb == 2
        out[reg] = (nbsum[reg] + 6.0 * V[reg]) / 8.0
        odd = bnd & ~reg
        out[odd] = V[odd]
    keep = fixed | (topo.val == 0)
    out[keep] = V[keep]
    return out


def _edge_points(V, topo, FP, naked):
    """Catmull-Clark edge point of every edge under the naked rule."""
    E = topo.E
    ne = len(E)
    Fs = _sum_rows(topo.inv, FP[topo.face], ne)   # sum of the one or two face points
    ends = V[E[:, 0]] + V[E[:, 1]]
    out = (ends + Fs) / 4.0
    b = topo.bedge
    loose = (ends[b] + Fs[b]) / 3.0
    mid = 0.5 * ends[b]
    if naked == "loose":
        out[b] = loose
    elif naked == "tight":
        out[b] = 0.5 * (loose + mid)
    else:  # fixed, crease
        out[b] = mid
    return out


def _face_centroids(V, topo):
    return _sum_rows(topo.face, V[topo.cur], topo.m) / np.maximum(topo.sizes, 1)[:, None]


def _new_faces(topo):
    """Quads ``(v_i', e_i, f, e_{i-1})`` of all corners, face by face."""
    n, ne = topo.n, len(topo.E)
    start = np.cumsum(topo.sizes) - topo.sizes
    s = topo.sizes[topo.face]
    prev_corner = start[topo.face] + (topo.pos - 1) % s
    Fn = np.stack([topo.cur,
                   n + topo.inv,
                   n + ne + topo.face,
                   n + topo.inv[prev_corner]], axis=1).astype(np.int64)
    return Fn


def _prolongation(topo):
    """Sparse plain-averaging matrix (n + e + m, n)."""
    n, ne, m = topo.n, len(topo.E), topo.m
    rows = np.concatenate([np.arange(n), n + np.repeat(np.arange(ne), 2),
                           n + ne + topo.face])
    cols = np.concatenate([np.arange(n), topo.E.ravel(), topo.cur])
    vals = np.concatenate([np.ones(n), np.full(2 * ne, 0.5),
                           1.0 / topo.sizes[topo.face]])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n + ne + m, n))


def vertex_kind(V, F, corners=None):
    """Classify vertices: 0 interior, 1 boundary, 2 corner.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array
    corners : bool mask or indices, optional
        Extra vertices to classify as corners (fixed vertices).

    Returns
    -------
    kind : (n,) int8
        2 for corner vertices (:func:`pqcad.mesh.corner_vertices`) and ``corners``, 1 for
        other boundary vertices, 0 otherwise (interior and unused vertices).
    """
    V, F = as_vertices(V), as_faces(F)
    n = len(V)
    topo = _Topo(F, n)
    extra = _corner_mask(corners, n, "loose", topo)
    return _kind(topo, extra)


def _kind(topo, fixed):
    k = np.zeros(topo.n, dtype=np.int8)
    k[topo.bnd] = BOUNDARY
    k[topo.topo_corner | fixed] = CORNER
    return k


def _step(V, F, naked, attrs, corners, linear=False):
    """One subdivision step without input validation (``F`` already valid)."""
    n = len(V)
    topo = _Topo(F, n)
    fixed = _corner_mask(corners, n, naked, topo)
    FP = _face_centroids(V, topo)
    if linear:
        EP = 0.5 * (V[topo.E[:, 0]] + V[topo.E[:, 1]])
        VP = V.copy()
    else:
        EP = _edge_points(V, topo, FP, naked)
        VP = _vertex_points(V, topo, FP, naked, fixed)
    ne, m = len(topo.E), topo.m
    V2 = np.concatenate([VP, EP, FP])
    F2 = _new_faces(topo)
    P = _prolongation(topo)
    A2 = None if attrs is None else P @ attrs
    kind = np.concatenate([_kind(topo, fixed),
                           np.where(topo.bedge, BOUNDARY, INTERIOR).astype(np.int8),
                           np.zeros(m, dtype=np.int8)])
    fixed2 = np.concatenate([fixed, np.zeros(ne + m, dtype=bool)])
    parent_kind = np.concatenate([np.full(n, FROM_VERTEX, np.int8),
                                  np.full(ne, FROM_EDGE, np.int8),
                                  np.full(m, FROM_FACE, np.int8)])
    parent = np.concatenate([np.arange(n), np.arange(ne), np.arange(m)]).astype(np.int64)
    return SubdivisionResult(V=V2, F=F2, attrs=A2, kind=kind, fixed=fixed2,
                             parent_kind=parent_kind, parent=parent,
                             face_parent=topo.face.astype(np.int64), P=P, steps=1)


def _prepare(V, F, naked, attrs):
    validate(V, F)
    V, F = as_vertices(V), as_faces(F)
    naked = _check_naked(naked)
    A = _check_attrs(attrs, len(V))
    return V, F, naked, A


# ----------------------------------------------------------------------------------------
# public API
# ----------------------------------------------------------------------------------------
def catmull_clark(V, F, naked="fixed", attrs=None, corners=None):
    """One Catmull-Clark subdivision step of a general polygon mesh.

    Parameters
    ----------
    V : (n, 3) array_like of float
    F : (m, k) array_like of int
        Faces of any sizes >= 3, padded with -1 at the end, counter-clockwise.
    naked : {"fixed", "loose", "tight", "crease"}
        Rule for boundary (naked) edges and vertices, see the module docstring.
    attrs : (n, d) or (n,) array_like, optional
        Per-vertex data (surface parameters, ...) carried to the new vertices by plain
        averaging: face point = mean over the face, edge point = mean of the endpoints,
        vertex point = the old value.
    corners : bool mask (n,) or int indices, optional
        Vertices kept fixed. Default: none for ``"loose"``, the corner vertices of the
        mesh (boundary vertices with one face) otherwise.

    Returns
    -------
    SubdivisionResult
        ``V`` has ``n + e + m`` rows (vertex points, edge points, face points); ``F`` is a
        ``(sum(face sizes), 4)`` quad array.

    Raises
    ------
    MeshError
        If ``(V, F)`` fails :func:`pqcad.mesh.validate`.
    InputError
        For a bad ``naked``, ``attrs`` or ``corners``.
    """
    V, F, naked, A = _prepare(V, F, naked, attrs)
    return _step(V, F, naked, A, corners)


def linear_subdivision(V, F, attrs=None, corners=None):
    """One Catmull-Clark *topology* step without smoothing (the thesis's Adv subdivision).

    Same connectivity and vertex numbering as :func:`catmull_clark`, but face points are
    the face centroids, edge points the edge midpoints and old vertices stay in place:
    every new vertex lies on the old polygon mesh (on a face of a planar polygon).

    Parameters
    ----------
    V : (n, 3) array_like of float
    F : (m, k) array_like of int
    attrs : (n, d) array_like, optional
        Carried by plain averaging (exactly as the positions are).
    corners : bool mask or int indices, optional
        Vertices marked as fixed (``kind`` 2, ``fixed``) for later smoothing steps.

    Returns
    -------
    SubdivisionResult
    """
    V, F, _, A = _prepare(V, F, "fixed", attrs)
    return _step(V, F, "fixed", A, corners, linear=True)


def smooth(V, F, naked="fixed", corners=None):
    """One Catmull-Clark smoothing step without refinement.

    Every vertex moves to its Catmull-Clark vertex point computed on the current mesh
    (``(Q + 2R + (n-3) S) / n`` inside, the ``naked`` rule on the boundary, fixed
    vertices kept). This is the thesis's "Smoothing" count of the Adv mode.

    Parameters
    ----------
    V : (n, 3) array_like of float
    F : (m, k) array_like of int
    naked : {"fixed", "loose", "tight", "crease"}
    corners : bool mask (n,) or int indices, optional
        As in :func:`catmull_clark`.

    Returns
    -------
    V2 : (n, 3) float64
        New positions; the faces are unchanged.
    """
    V, F, naked, _ = _prepare(V, F, naked, None)
    return _smooth(V, F, naked, corners)


def _smooth(V, F, naked, corners):
    topo = _Topo(F, len(V))
    fixed = _corner_mask(corners, len(V), naked, topo)
    return _vertex_points(V, topo, _face_centroids(V, topo), naked, fixed)


def _check_count(x, what):
    if isinstance(x, bool) or not isinstance(x, numbers.Integral) or x < 0:
        raise InputError(f"{what} must be an integer >= 0, got {x!r}")
    return int(x)


def _carry_states(states, P, n_old):
    """Map per-vertex controller states through the prolongation ``P`` (else reset)."""
    out = []
    for s in states:
        if (isinstance(s, np.ndarray) and s.dtype.kind == "f" and s.ndim in (1, 2)
                and s.shape[0] == n_old):
            out.append(P @ s)
        else:
            out.append(None)
    return out


def subdivide(V, F, levels, smooth_steps=None, naked="fixed", controls=(), attrs=None,
              corners=None, callback=None):
    """Constrained Catmull-Clark subdivision (thesis section 4.4 and appendix box).

    Two modes, as the thesis's "Catmull-Clark Subdivision" box:

    * ``smooth_steps=None`` (default, "Adv" off): ``levels`` Catmull-Clark steps, each one
      subdivision and smoothing at once (:func:`catmull_clark`).
    * ``smooth_steps`` an integer ("Adv" on): ``levels`` subdivisions *without* smoothing
      (:func:`linear_subdivision`, new vertices on the old polygons), then
      ``smooth_steps`` smoothing steps (:func:`smooth`). ``levels=2, smooth_steps=0``
      only refines, ``levels=0, smooth_steps=2`` only smooths.

    After every iteration (each subdivision and each smoothing step) the control objects
    are applied with :func:`pqcad.subdivision.controls.apply_controls` ("the constraint mechanism
    will be performed after each subdivision iteration", 4.4.2). Per-vertex states that
    controls return as float arrays with one row per vertex (surface parameters) are
    carried to the new vertices like ``attrs``; other states restart as ``None``.

    Parameters
    ----------
    V : (n, 3) array_like of float
    F : (m, k) array_like of int
    levels : int >= 0
        Number of subdivision steps. Faces: ``sum(face sizes)`` after the first, then x4.
    smooth_steps : int >= 0 or None
        Smoothing steps after the subdivisions (Adv mode), see above.
    naked : {"fixed", "loose", "tight", "crease"}
        Boundary rule (module docstring).
    controls : sequence of controls
        Objects following the protocol of :mod:`pqcad.subdivision.controls`.
    attrs : (n, d) array_like, optional
        Per-vertex data carried by plain averaging (not moved by smoothing or controls).
    corners : bool mask or int indices, optional
        Fixed vertices of the input mesh (default as in :func:`catmull_clark`); their
        vertex points stay fixed in all later steps.
    callback : callable, optional
        ``callback(step, result)`` after each iteration (controls applied), ``step`` =
        1, 2, ... (subdivisions first, then smoothing steps in Adv mode).

    Returns
    -------
    SubdivisionResult
        The final mesh; ``P`` and ``face_parent`` refer to the input mesh,
        ``parent``/``parent_kind`` to the last subdivision step.

    Raises
    ------
    MeshError
        If the input mesh is invalid.
    InputError
        For bad ``levels``, ``smooth_steps``, ``naked``, ``attrs``, ``corners`` or
        controls.
    """
    V, F, naked, A = _prepare(V, F, naked, attrs)
    levels = _check_count(levels, "levels")
    adv = smooth_steps is not None
    nsmooth = _check_count(smooth_steps, "smooth_steps") if adv else 0
    controls = list(controls)
    if callback is not None and not callable(callback):
        raise InputError("callback must be callable")

    n = len(V)
    topo = _Topo(F, n)
    fixed = _corner_mask(corners, n, naked, topo)
    res = SubdivisionResult(
        V=V.copy(), F=F.copy(), attrs=None if A is None else A.copy(),
        kind=_kind(topo, fixed), fixed=fixed, parent_kind=np.zeros(n, np.int8),
        parent=np.arange(n, dtype=np.int64), face_parent=np.arange(len(F), dtype=np.int64),
        P=sp.identity(n, format="csr"), steps=0, smooth_steps=0)
    states = [None] * len(controls)
    step = 0
    for _ in range(levels):
        new = _step(res.V, res.F, naked, res.attrs, res.fixed, linear=adv)
        states = _carry_states(states, new.P, len(res.V))
        new.face_parent = res.face_parent[new.face_parent]
        new.P = (new.P @ res.P).tocsr()
        new.steps = res.steps + 1
        res = new
        if controls:
            res.V, states, _ = apply_controls(res.V, controls, kind=res.kind, states=states)
        step += 1
        if callback is not None:
            callback(step, res)
    for _ in range(nsmooth):
        res.V = _smooth(res.V, res.F, naked, res.fixed)
        res.smooth_steps += 1
        if controls:
            res.V, states, _ = apply_controls(res.V, controls, kind=res.kind, states=states)
        step += 1
        if callback is not None:
            callback(step, res)
    return res
