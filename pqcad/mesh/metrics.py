"""Mesh quality measures of the PQ-mesh thesis, vectorised over faces and vertices.

Definitions (thesis sections 2.2.4 and 5.2; ``p0..p3`` the corners of a quad in order):

absolute planarity (ap), :func:`absolute_planarity`
    Thesis eq. 2.4 measures the distance ``|v . n|`` of one corner to the plane through
    the other three. Because the thesis lets the reference plane be *any* three corners,
    we evaluate all four choices and report the largest distance (model units). The four
    values differ: each is ``3 * volume / area`` of the tetrahedron ``p0..p3`` with the
    area of the triangle opposite that corner.
relative planarity (rp), :func:`relative_planarity`
    Thesis eqs. 5.1-5.4: ``rp_i = ap_i / d``, ``d = |p0 - p2|`` for corners 0 and 2 and
    ``d = |p1 - p3|`` for corners 1 and 3; the face value is the largest. The thesis
    prints the ratio upside down (``d / ap``); the dimensionless ``ap / d`` is meant (it
    is 0 for a planar face and the thesis's "rp = 0.0001 planar" only makes sense this
    way). A value of 0.01 is "1 %". Note ``rp <= 1`` always (a corner is never further
    from the plane than from the opposite corner, which lies on it), so the thesis's
    quoted start values rp = 1.09 and 2.19 (figures 5.7, 5.12) are not on this scale.
diagonal planarity, :func:`diagonal_planarity`
    Distance between the diagonal lines ``p0 p2`` and ``p1 p3`` (libigl
    ``igl::quad_planarity`` / Evolute convention); relative value = distance / mean
    diagonal length.
face continuity (fc), :func:`face_continuity`
    Thesis 5.2.2: at each vertex, the largest angle between the normals of two faces
    sharing an edge incident to the vertex. Face normals are
    :func:`pqcad.mesh.face_normals` (mean of the corner-triangle normals).
edge continuity (ec), :func:`edge_continuity`
    Thesis 5.2.3: at each vertex, the largest deviation of the angle between two
    consecutive outgoing edges from the ideal angle ``2 pi / v`` (interior vertex,
    valence ``v``), ``pi / (v - 1)`` (edge vertex) or ``(pi / 2) / (v - 1)`` (corner
    vertex, see :func:`pqcad.mesh.corner_vertices`). At a boundary vertex only the
    ``v - 1`` angles inside the mesh count.

Triangles are planar (all planarity measures 0). For faces with more than four vertices
the absolute planarity is the largest distance of a vertex to the face's least-squares
plane, the relative planarity divides each vertex's distance by the longest chord from
that vertex, and the diagonal planarity is NaN (undefined).

Angles are radians in the arrays; :func:`mesh_report` reports them in degrees with
``_deg`` in the key.
"""
from __future__ import annotations

import numpy as np

from pqcad.errors import InputError, MeshError
from pqcad.mesh.adjacency import boundary_loops, edge_faces, edges, valence
from pqcad.mesh.arrays import as_faces as _faces
from pqcad.mesh.arrays import as_vertices as _vertices
from pqcad.mesh.arrays import corner_table as _corner_table
from pqcad.mesh.arrays import face_sizes, validate
from pqcad.mesh.ops import face_normals

__all__ = [
    "absolute_planarity",
    "relative_planarity",
    "diagonal_planarity",
    "face_continuity",
    "edge_continuity",
    "displacement",
    "edge_lengths",
    "corner_angles",
    "face_areas",
    "summary",
    "summary_table",
    "mesh_report",
    "planarity_colors",
]

_COLLINEAR = 1e-12  # |a x b| <= _COLLINEAR * |a| |b| counts as collinear / parallel
#: three corners of a quad whose sides meet within this sine of a straight line (about
#: 2.9 deg; a ring cell with a vertex on a straight stretch of the boundary) define no
#: plane to measure the fourth against: a 0.3 deg kink read as rp 59 % on a hull
_NEAR_STRAIGHT = 0.05


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


def vector_angle(a, b):
    """Angle between vectors (robust atan2 form), 0 if either is zero."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), _dot(a, b))


_angle = vector_angle  # the name inside the package


def _quad_points(V, F, s):
    q = np.flatnonzero(s == 4)
    return q, V[F[q, :4]]


def quad_corner_distances(P):
    """(mq, 4) distance of each corner of quads ``P`` (mq, 4, 3) to the other three's plane.

    Computed per coordinate on ``(mq, 4)`` arrays (no ``(mq, 4, 3)`` temporaries, no
    ``np.cross``): 3.7x faster at 100,000 quads, the same bits."""
    X = [np.ascontiguousarray(P[:, :, c]) for c in range(3)]
    A = [np.roll(x, -1, axis=1) for x in X]  # p_{i+1}
    u = [np.roll(x, -2, axis=1) - a for x, a in zip(X, A)]  # p_{i+2} - p_{i+1}
    w = [np.roll(x, -3, axis=1) - a for x, a in zip(X, A)]  # p_{i+3} - p_{i+1}
    n0 = u[1] * w[2] - u[2] * w[1]
    n1 = u[2] * w[0] - u[0] * w[2]
    n2 = u[0] * w[1] - u[1] * w[0]
    den = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    num = np.abs((X[0] - A[0]) * n0 + (X[1] - A[1]) * n1 + (X[2] - A[2]) * n2)
    lu = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    lw = np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    ok = den > _NEAR_STRAIGHT * lu * lw
    # three (nearly) collinear corners: their plane is no reference (it turns freely about
    # their line); the other corners' distances measure the quad, this one counts 0
    return np.divide(num, den, out=np.zeros_like(num), where=ok & (den > 0))


_quad_corner_distances = quad_corner_distances  # the name inside the package


def _polygon_plane_distances(V, F, s, sel):
    """For faces ``sel`` (all of one size > 4 per group) distances to the LSQ plane.

    Yields ``(face_indices, P, dist)`` per face size.
    """
    for k in np.unique(s[sel]):
        idx = np.flatnonzero(s == k)
        P = V[F[idx, :k]]
        Q = P - P.mean(axis=1, keepdims=True)
        _, _, vt = np.linalg.svd(Q, full_matrices=False)
        nrm = vt[:, -1, :]
        yield idx, P, np.abs(np.einsum("fki,fi->fk", Q, nrm))


def absolute_planarity(V, F):
    """Absolute planarity ``ap`` of each face (model units).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array

    Returns
    -------
    ap : (m,) float64
        Quads: largest distance of a corner to the plane through the other three corners
        (thesis eq. 2.4, all four choices of reference plane). Triangles: 0. Faces with
        more than 4 vertices: largest distance of a vertex to the least-squares plane.
    """
    return planarities(V, F)[0]


def relative_planarity(V, F):
    """Relative planarity ``rp`` of each face (dimensionless, 0.01 = 1 %).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array

    Returns
    -------
    rp : (m,) float64
        Quads: ``max_i ap_i / d_i`` with ``ap_i`` the distance of corner ``i`` to the
        plane of the other three and ``d_i`` the diagonal through corner ``i``
        (``|p0-p2|`` for corners 0 and 2, ``|p1-p3|`` for corners 1 and 3); thesis eqs.
        5.1-5.4 with the printed ratio ``d/ap`` read as the intended ``ap/d``.
        Triangles: 0. Larger faces: distance of each vertex to the least-squares plane
        over the longest chord from that vertex, maximised. A zero diagonal (whose
        corner distance is then 0) gives 0. A corner whose other three are (nearly)
        collinear (within ``_NEAR_STRAIGHT``, about 2.9 deg: their plane is no reference)
        counts 0; the other corners measure the quad.
    """
    return planarities(V, F)[1]


def planarities(V, F):
    """:func:`absolute_planarity` and :func:`relative_planarity` of each face from one pass
    over the corners (what a report that prints both needs).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array

    Returns
    -------
    ap, rp : (m,) float64 each
    """
    V, F = _vertices(V), _faces(F)
    s = face_sizes(F)
    ap, rp = np.zeros(F.shape[0]), np.zeros(F.shape[0])
    q, P = _quad_points(V, F, s)
    if len(q):
        d = _quad_corner_distances(P)
        ap[q] = d.max(axis=1)
        d02 = np.linalg.norm(P[:, 2] - P[:, 0], axis=1)
        d13 = np.linalg.norm(P[:, 3] - P[:, 1], axis=1)
        diag = np.stack([d02, d13, d02, d13], axis=1)
        rp[q] = np.divide(d, diag, out=np.zeros_like(d), where=diag > 0).max(axis=1)
    for idx, Pk, d in _polygon_plane_distances(V, F, s, s > 4):
        ap[idx] = d.max(axis=1)
        chord = np.linalg.norm(Pk[:, :, None, :] - Pk[:, None, :, :], axis=-1).max(axis=2)
        rp[idx] = np.divide(d, chord, out=np.zeros_like(d), where=chord > 0).max(axis=1)
    return ap, rp


def diagonal_planarity(V, F):
    """Distance between the two diagonals of each quad.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array

    Returns
    -------
    relative : (m,) float64
        ``absolute / ((|p0-p2| + |p1-p3|) / 2)`` (libigl ``igl::quad_planarity``
        convention, unsigned); 0 when both diagonals have zero length.
    absolute : (m,) float64
        Closest distance between the infinite lines ``p0 p2`` and ``p1 p3`` (model
        units). When the diagonals are parallel the distance between the parallel lines
        is used (a zero-length diagonal counts as a point). Triangles: 0; faces with more
        than four vertices: NaN.
    """
    V, F = _vertices(V), _faces(F)
    s = face_sizes(F)
    absd = np.where(s > 4, np.nan, 0.0)
    rel = absd.copy()
    q, P = _quad_points(V, F, s)
    if len(q):
        d1, d2 = P[:, 2] - P[:, 0], P[:, 3] - P[:, 1]
        w = P[:, 1] - P[:, 0]
        L1, L2 = np.linalg.norm(d1, axis=1), np.linalg.norm(d2, axis=1)
        c = np.cross(d1, d2)
        Lc = np.linalg.norm(c, axis=1)
        skew = (Lc > _COLLINEAR * L1 * L2) & (Lc > 0)
        dist_skew = np.divide(np.abs(_dot(w, c)), Lc, out=np.zeros(len(q)), where=skew)
        # parallel (or degenerate) diagonals: distance of a point of one line to the other
        # line, using the longer diagonal as the line direction
        use1 = L1 >= L2
        dirn = np.where(use1[:, None], d1, d2)
        Ld = np.where(use1, L1, L2)
        pt_to_line = np.divide(np.linalg.norm(np.cross(w, dirn), axis=1), Ld,
                               out=np.linalg.norm(w, axis=1), where=Ld > 0)
        dist = np.where(skew, dist_skew, pt_to_line)
        mean = 0.5 * (L1 + L2)
        absd[q] = dist
        rel[q] = np.divide(dist, mean, out=np.zeros(len(q)), where=mean > 0)
    return rel, absd


def face_continuity(V, F):
    """Face continuity ``fc`` at each vertex (radians; thesis 5.2.2).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array
        Edge-manifold mesh.

    Returns
    -------
    fc : (n,) float64
        Largest angle between the normals (:func:`pqcad.mesh.face_normals`) of two faces
        sharing an edge incident to the vertex; 0 for vertices with fewer than two faces
        (no interior incident edge).
    """
    V, F = _vertices(V), _faces(F)
    n = len(V)
    E = edges(F)
    EF = edge_faces(F)
    inner = EF[:, 1] >= 0
    N = face_normals(V, F)
    ang = _angle(N[EF[inner, 0]], N[EF[inner, 1]])
    fc = np.zeros(n)
    Ei = E[inner]
    np.maximum.at(fc, Ei[:, 0], ang)
    np.maximum.at(fc, Ei[:, 1], ang)
    return fc


def vertex_classes(V, F):
    """valence, is-boundary and number of incident faces per vertex."""
    n = len(V)
    E = edges(F)
    EF = edge_faces(F)
    val = valence(F, n)
    bnd = np.zeros(n, dtype=bool)
    bnd[E[EF[:, 1] < 0].ravel()] = True
    nf = np.bincount(F[F >= 0], minlength=n)
    return val, bnd, nf


_vertex_classes = vertex_classes  # the name inside the package


def edge_continuity(V, F):
    """Edge continuity ``ec`` at each vertex (radians; thesis 5.2.3).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array
        Consistently oriented, edge-manifold mesh.

    Returns
    -------
    ec : (n,) float64
        ``max |angle(e_i, e_{i+1}) - ideal|`` over consecutive outgoing edges ``e_i`` around
        the vertex, with ideal ``2 pi / v`` for interior vertices (``v`` = valence),
        ``pi / (v - 1)`` for edge vertices and ``(pi / 2) / (v - 1)`` for corner vertices
        (boundary vertices with one face). At boundary vertices only the ``v - 1`` angles
        between consecutive edges inside the mesh count (not the one across the
        outside). Vertices without faces: 0.

    Notes
    -----
    Two consecutive edges around a vertex of a manifold mesh bound exactly one face, so
    the angles between consecutive edges are the corner angles of the incident faces at
    the vertex (``v`` of them inside, ``v - 1`` on the boundary): the ordered one-ring of
    :func:`pqcad.mesh.vertex_neighbours` gives the same angles; evaluating them as corner
    angles needs no ordering.
    """
    V, F = _vertices(V), _faces(F)
    n = len(V)
    val, bnd, nf = _vertex_classes(V, F)
    v = val.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ideal = np.where(~bnd, 2 * np.pi / v,
                         np.where(nf == 1, 0.5 * np.pi / (v - 1), np.pi / (v - 1)))
    _, _, cur, nxt, prv = _corner_table(F)
    ang = _angle(V[nxt] - V[cur], V[prv] - V[cur])
    dev = np.abs(ang - ideal[cur])
    ec = np.zeros(n)
    np.maximum.at(ec, cur, dev)
    return ec


def displacement(V, V_ref):
    """Distance each vertex moved from its reference position.

    Parameters
    ----------
    V, V_ref : (n, 3) float arrays

    Returns
    -------
    d : (n,) float64
    """
    V, R = _vertices(V), _vertices(V_ref)
    if V.shape != R.shape:
        raise MeshError(f"reference vertices have shape {R.shape}, mesh has {V.shape}")
    return np.linalg.norm(V - R, axis=1)


def edge_lengths(V, F):
    """Length of each unique edge, in the order of :func:`pqcad.mesh.edges`.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array

    Returns
    -------
    L : (e,) float64
    """
    V = _vertices(V)
    E = edges(F)
    return np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)


def corner_angles(V, F):
    """Interior angle at each face corner (radians).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array

    Returns
    -------
    A : (m, k) float64
        ``A[f, j]`` = angle at ``F[f, j]`` between the edges to the previous and next
        vertex of the face, in ``[0, pi]``; NaN in padding.
    """
    V, F = _vertices(V), _faces(F)
    face, pos, cur, nxt, prv = _corner_table(F)
    A = np.full(F.shape, np.nan)
    A[face, pos] = _angle(V[nxt] - V[cur], V[prv] - V[cur])
    return A


def face_areas(V, F):
    """Area of each face as the magnitude of its vector area.

    ``|sum_i p_i x p_{i+1}| / 2``: the exact area for planar polygons, the area of the
    projection onto the best "vector area" plane for non-planar ones.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array

    Returns
    -------
    a : (m,) float64
    """
    V, F = _vertices(V), _faces(F)
    face, _, cur, nxt, _ = _corner_table(F)
    o = V[F[face, 0]]  # origin at the face's first vertex for accuracy
    acc = np.zeros((F.shape[0], 3))
    np.add.at(acc, face, np.cross(V[cur] - o, V[nxt] - o))
    return 0.5 * np.linalg.norm(acc, axis=1)


# ----------------------------------------------------------------------------------------
# statistics and reports
# ----------------------------------------------------------------------------------------
_SUMMARY_KEYS = ("count", "min", "max", "mean", "rms", "p50", "p90", "p95", "p99")


def summary(values, name=None):
    """Summary statistics of a set of values.

    Parameters
    ----------
    values : array_like
        Any shape; NaN and inf entries are ignored.
    name : str, optional
        Stored under ``"name"``.

    Returns
    -------
    dict
        ``count`` (number of finite values), ``min``, ``max``, ``mean``, ``rms``, ``p50``,
        ``p90``, ``p95``, ``p99`` (linear-interpolation percentiles), as plain Python
        numbers; the statistics are ``None`` when there are no finite values.
    """
    x = np.asarray(values, dtype=np.float64).ravel()
    x = x[np.isfinite(x)]
    out = {}
    if name is not None:
        out["name"] = str(name)
    out["count"] = int(x.size)
    if x.size == 0:
        out.update({k: None for k in _SUMMARY_KEYS[1:]})
        return out
    p = np.percentile(x, [50, 90, 95, 99])
    out.update({
        "min": float(x.min()),
        "max": float(x.max()),
        "mean": float(x.mean()),
        "rms": float(np.sqrt(np.mean(x * x))),
        "p50": float(p[0]),
        "p90": float(p[1]),
        "p95": float(p[2]),
        "p99": float(p[3]),
    })
    return out


def summary_table(summaries):
    """Fixed-width text table of several summaries.

    Parameters
    ----------
    summaries : dict of str -> dict
        Name -> :func:`summary` result (e.g. ``mesh_report(V, F)["metrics"]``).

    Returns
    -------
    str
        One header line and one line per summary (columns metric, count, min, mean, rms,
        p50, p90, p95, p99, max; numbers in ``%.4g``), newline-terminated.
    """
    cols = ("count", "min", "mean", "rms", "p50", "p90", "p95", "p99", "max")
    w0 = max([len("metric")] + [len(str(k)) for k in summaries])
    w = 11

    def fmt(v):
        if v is None:
            return "-".rjust(w)
        if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
            return str(int(v)).rjust(w)
        return ("%.4g" % v).rjust(w)

    lines = ["metric".ljust(w0) + "".join(c.rjust(w) for c in cols)]
    for key, sm in summaries.items():
        lines.append(str(key).ljust(w0) + "".join(fmt(sm.get(c)) for c in cols))
    return "\n".join(lines) + "\n"


def mesh_report(V, F, V_ref=None, surface_distance=None):
    """All quality measures of a mesh, summarised, JSON-serialisable.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array
        Validated with :func:`pqcad.mesh.validate`.
    V_ref : (n, 3) float array, optional
        Reference vertex positions (e.g. before planarisation): adds ``displacement``.
    surface_distance : array_like, optional
        Distances to the design surface computed elsewhere (e.g. per vertex): adds
        ``surface_distance``.

    Returns
    -------
    dict
        ``n_vertices``, ``n_faces``, ``n_edges``, ``n_boundary_loops``, ``face_sizes``
        (``{"4": count, ...}``) and ``metrics``: name -> :func:`summary`, with
        ``absolute_planarity``, ``relative_planarity`` (faces with >= 4 vertices;
        triangles are planar by definition and would only dilute the statistics),
        ``diagonal_planarity_absolute``, ``diagonal_planarity_relative`` (quads),
        ``face_continuity_deg`` (vertices with an interior incident edge),
        ``edge_continuity_deg`` (vertices with a face), ``edge_length``, ``face_area``,
        ``corner_angle_deg`` and, when given, ``displacement`` and ``surface_distance``.
        Everything is plain ``int``/``float``/``str``/``None``.
    """
    V, F = _vertices(V), _faces(F)
    validate(V, F)
    n, m = len(V), F.shape[0]
    s = face_sizes(F)
    E = edges(F)
    EF = edge_faces(F)
    poly = s >= 4
    quad = s == 4
    rel_d, abs_d = diagonal_planarity(V, F)
    has_inner = np.zeros(n, dtype=bool)
    has_inner[E[EF[:, 1] >= 0].ravel()] = True
    has_face = np.bincount(F[F >= 0], minlength=n) > 0
    metrics = {
        "absolute_planarity": summary(absolute_planarity(V, F)[poly]),
        "relative_planarity": summary(relative_planarity(V, F)[poly]),
        "diagonal_planarity_absolute": summary(abs_d[quad]),
        "diagonal_planarity_relative": summary(rel_d[quad]),
        "face_continuity_deg": summary(np.degrees(face_continuity(V, F))[has_inner]),
        "edge_continuity_deg": summary(np.degrees(edge_continuity(V, F))[has_face]),
        "edge_length": summary(edge_lengths(V, F)),
        "face_area": summary(face_areas(V, F)),
        "corner_angle_deg": summary(np.degrees(corner_angles(V, F))),
    }
    if V_ref is not None:
        metrics["displacement"] = summary(displacement(V, V_ref))
    if surface_distance is not None:
        metrics["surface_distance"] = summary(surface_distance)
    sizes, counts = np.unique(s, return_counts=True)
    return {
        "n_vertices": int(n),
        "n_faces": int(m),
        "n_edges": int(len(E)),
        "n_boundary_loops": int(len(boundary_loops(F))),
        "face_sizes": {str(int(a)): int(b) for a, b in zip(sizes, counts)},
        "metrics": metrics,
    }


def planarity_report(V, F, V_ref=None, surface_distance=None):
    """The planarity part of :func:`mesh_report` (what ``pqcad planarize`` prints): the same
    ``metrics`` entries for ``absolute_planarity``, ``relative_planarity``,
    ``diagonal_planarity_absolute``, ``diagonal_planarity_relative`` and, when given,
    ``displacement`` and ``surface_distance``, without the continuity, length, area and
    angle measures (a tenth of the time on 100,000 quads).

    Returns
    -------
    dict: ``n_vertices``, ``n_faces`` and ``metrics``: name -> :func:`summary`
    """
    V, F = _vertices(V), _faces(F)
    s = face_sizes(F)
    poly, quad = s >= 4, s == 4
    rel_d, abs_d = diagonal_planarity(V, F)
    ap, rp = planarities(V, F)
    metrics = {"absolute_planarity": summary(ap[poly]),
               "relative_planarity": summary(rp[poly]),
               "diagonal_planarity_absolute": summary(abs_d[quad]),
               "diagonal_planarity_relative": summary(rel_d[quad])}
    if V_ref is not None:
        metrics["displacement"] = summary(displacement(V, V_ref))
    if surface_distance is not None:
        metrics["surface_distance"] = summary(surface_distance)
    return {"n_vertices": int(len(V)), "n_faces": int(len(F)), "metrics": metrics}


def planarity_colors(values, tol):
    """Per-face colour ramp for planarity values (PLY output).

    Parameters
    ----------
    values : (m,) array_like
        E.g. :func:`relative_planarity` values.
    tol : float
        Tolerance (> 0): 0 is green (0, 255, 0), ``tol / 2`` yellow (255, 255, 0),
        ``>= tol`` red (255, 0, 0), linear in between. NaN is grey (128, 128, 128).

    Returns
    -------
    C : (m, 3) uint8
    """
    tol = float(tol)
    if not np.isfinite(tol) or tol <= 0:
        raise InputError(f"planarity colour tolerance must be > 0, got {tol}")
    x = np.asarray(values, dtype=np.float64).ravel()
    t = np.clip(np.nan_to_num(x / tol, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    t = np.where(x >= tol, 1.0, t)
    r = np.clip(np.rint(510.0 * t), 0, 255)
    g = np.clip(np.rint(510.0 * (1.0 - t)), 0, 255)
    C = np.stack([r, g, np.zeros_like(r)], axis=1).astype(np.uint8)
    C[np.isnan(x)] = 128
    return C
