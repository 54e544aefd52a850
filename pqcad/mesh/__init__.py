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
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from pqcad.errors import MeshError

__all__ = [
    "face_sizes",
    "is_quad_mesh",
    "pad_faces",
    "face_lists",
    "validate",
    "require_quads",
    "edges",
    "half_edges",
    "edge_faces",
    "face_adjacency",
    "vertex_faces",
    "vertex_neighbours",
    "valence",
    "boundary_edges",
    "boundary_loops",
    "boundary_vertices",
    "corner_vertices",
    "triangulate",
    "split_quads",
    "face_centroids",
    "face_normals",
    "merge_close_vertices",
]


# ----------------------------------------------------------------------------------------
# face array helpers
# ----------------------------------------------------------------------------------------
def as_faces(F):
    """Return ``F`` as a 2-D int64 array (no validation beyond shape/dtype)."""
    F = np.asarray(F)
    if F.ndim == 1 and F.size == 0:
        F = F.reshape(0, 3)
    if F.ndim != 2:
        raise MeshError(f"face array must be 2-D (m, k), got shape {F.shape}")
    if F.dtype.kind not in "iu":
        if F.dtype.kind == "f" and F.size and np.all(np.isfinite(F)) and np.all(F == np.round(F)):
            pass
        elif F.size:
            raise MeshError(f"face indices must be integers, got dtype {F.dtype}")
    return F.astype(np.int64, copy=False)


_faces = as_faces  # the name inside the package


def as_vertices(V):
    """Return ``V`` as a float64 array (no validation)."""
    return np.asarray(V, dtype=np.float64)


_vertices = as_vertices  # the name inside the package


def face_sizes(F):
    """Number of vertices of each face.

    Parameters
    ----------
    F : (m, k) int array
        Faces padded with -1 at the end.

    Returns
    -------
    s : (m,) int64
        Number of non-negative entries of each row.
    """
    F = _faces(F)
    return (F >= 0).sum(axis=1).astype(np.int64)


def is_quad_mesh(F):
    """True when every face has exactly four vertices.

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    bool
        ``True`` for a non-empty ``(m, 4)`` array with no ``-1`` padding.
    """
    F = _faces(F)
    return bool(F.shape[0] > 0 and F.shape[1] == 4 and np.all(F >= 0))


def pad_faces(faces):
    """Build a padded face array from a list of vertex-index lists.

    Parameters
    ----------
    faces : sequence of sequences of int
        One list per face, any sizes.

    Returns
    -------
    F : (m, k) int64
        ``k`` the largest face size, shorter rows padded with -1 at the end. An empty
        input gives a ``(0, 3)`` array.
    """
    faces = [list(f) for f in faces]
    m = len(faces)
    if m == 0:
        return np.zeros((0, 3), dtype=np.int64)
    sizes = np.fromiter((len(f) for f in faces), dtype=np.int64, count=m)
    k = int(sizes.max())
    F = np.full((m, k), -1, dtype=np.int64)
    if k == 0:
        return F
    flat = np.fromiter((i for f in faces for i in f), dtype=np.int64, count=int(sizes.sum()))
    mask = np.arange(k)[None, :] < sizes[:, None]
    F[mask] = flat
    return F


def face_lists(F):
    """Convert a padded face array to a list of lists (padding removed).

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    list of list of int
    """
    F = _faces(F)
    return [[int(i) for i in row if i >= 0] for row in F.tolist()]


def corner_table(F):
    """Per-corner index arrays of a padded face array.

    Returns
    -------
    face, pos, cur, nxt, prv : (c,) int64
        For each valid corner (row-major order): its face, its position in the row, its
        vertex, the next vertex and the previous vertex of the face (cyclically).
    """
    F = _faces(F)
    m, k = F.shape
    s = (F >= 0).sum(axis=1)
    mask = F >= 0
    pos = np.broadcast_to(np.arange(k, dtype=np.int64), (m, k))
    ss = np.maximum(s, 1)[:, None]
    rows = np.broadcast_to(np.arange(m, dtype=np.int64)[:, None], (m, k))
    nxt = F[rows, (pos + 1) % ss]
    prv = F[rows, (pos - 1) % ss]
    return rows[mask], pos[mask], F[mask], nxt[mask], prv[mask]


# ----------------------------------------------------------------------------------------
# validation
# ----------------------------------------------------------------------------------------


_corner_table = corner_table  # the name inside the package


def validate(V, F, path=None):
    """Check that ``(V, F)`` is a usable oriented, edge-manifold polygon mesh.

    Parameters
    ----------
    V : (n, 3) array_like of float
    F : (m, k) array_like of int
        Faces padded with -1 at the end.
    path : str or path-like, optional
        File the mesh came from; named in the error message.

    Returns
    -------
    None

    Raises
    ------
    MeshError
        On the first problem found, in this order: ``V`` not ``(n, 3)`` numbers, no
        vertices, no faces, non-integer faces, non-finite coordinates (how many vertices
        and the first one), index out of range (first bad face), ``-1`` padding before a
        vertex index, a face with fewer than 3 vertices, a vertex repeated in a face, an
        edge used by more than two faces (non-manifold), two faces traversing an edge in
        the same direction (inconsistent orientation).
    """
    try:
        V = np.asarray(V, dtype=np.float64)
    except (TypeError, ValueError):
        raise MeshError("vertex coordinates are not numbers", path) from None
    if V.ndim != 2 or V.shape[1] != 3:
        if V.size == 0:
            raise MeshError("mesh has no vertices", path)
        raise MeshError(f"vertex array must have shape (n, 3), got {V.shape}", path)
    n = V.shape[0]
    if n == 0:
        raise MeshError("mesh has no vertices", path)
    F = np.asarray(F)
    if F.size == 0:
        raise MeshError("mesh has no faces", path)
    try:
        F = _faces(F)
    except MeshError as exc:
        raise MeshError(str(exc), path) from None
    m, k = F.shape

    bad_v = ~np.all(np.isfinite(V), axis=1)
    if bad_v.any():
        first = int(np.flatnonzero(bad_v)[0])
        raise MeshError(
            f"{int(bad_v.sum())} vertices have non-finite (NaN or inf) coordinates, "
            f"first is vertex {first}", path)

    bad = (F >= n) | (F < -1)
    if bad.any():
        f, j = (int(a[0]) for a in np.nonzero(bad))
        raise MeshError(
            f"face {f} has vertex index {int(F[f, j])} out of range "
            f"(mesh has {n} vertices, indices 0..{n - 1})", path)
    pad = F < 0
    if k > 1:
        gap = pad[:, :-1] & ~pad[:, 1:]
        if gap.any():
            f = int(np.flatnonzero(gap.any(axis=1))[0])
            raise MeshError(f"face {f} has -1 padding before a vertex index "
                            f"(padding must be at the end of the row)", path)
    s = k - pad.sum(axis=1)
    small = s < 3
    if small.any():
        f = int(np.flatnonzero(small)[0])
        raise MeshError(f"face {f} has {int(s[f])} vertices (a face needs at least 3)", path)
    if k > 1:
        Fs = np.sort(F, axis=1)
        rep = (Fs[:, 1:] == Fs[:, :-1]) & (Fs[:, 1:] >= 0)
        if rep.any():
            f, j = (int(a[0]) for a in np.nonzero(rep))
            raise MeshError(f"face {f} repeats vertex {int(Fs[f, j + 1])}", path)

    face, _pos, a, b, _prv = _corner_table(F)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    ukey, inv, cnt = np.unique(lo * n + hi, return_inverse=True, return_counts=True)
    if np.any(cnt > 2):
        e = int(np.flatnonzero(cnt > 2)[0])
        u, w = divmod(int(ukey[e]), n)
        faces = np.sort(face[inv == e])
        raise MeshError(
            f"non-manifold edge ({u}, {w}): shared by {int(cnt[e])} faces "
            f"({', '.join(map(str, faces.tolist()))}), at most 2 allowed", path)
    dkey = a * n + b
    order = np.argsort(dkey, kind="stable")
    ds = dkey[order]
    dup = np.flatnonzero(ds[1:] == ds[:-1])
    if dup.size:
        i = int(dup[0])
        u, w = divmod(int(ds[i]), n)
        f1, f2 = sorted((int(face[order[i]]), int(face[order[i + 1]])))
        raise MeshError(
            f"faces {f1} and {f2} both traverse edge ({u}, {w}) in the same direction: "
            f"inconsistent face orientation", path)


def require_quads(F, path=None):
    """Raise :class:`MeshError` unless every face is a quad.

    Parameters
    ----------
    F : (m, k) int array
    path : str, optional
        File named in the message.
    """
    F = _faces(F)
    s = face_sizes(F)
    bad = s != 4
    if F.shape[0] == 0:
        raise MeshError("mesh has no faces", path)
    if bad.any():
        f = int(np.flatnonzero(bad)[0])
        raise MeshError(
            f"mesh must contain only quads: {int(bad.sum())} of {len(s)} faces are not quads "
            f"(first: face {f} with {int(s[f])} vertices)", path)


# ----------------------------------------------------------------------------------------
# adjacency
# ----------------------------------------------------------------------------------------
def half_edges(F):
    """Directed half-edges of all faces.

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    H : (h, 2) int64
        ``H[i] = [tail, head]``; half-edge ``j`` of face ``f`` runs from ``F[f, j]`` to
        ``F[f, (j + 1) % s]``. Ordered face by face, then by position.
    face : (h,) int64
        Face of each half-edge.
    pos : (h,) int64
        Position ``j`` of the tail in its face row.
    """
    face, pos, cur, nxt, _ = _corner_table(F)
    return np.stack([cur, nxt], axis=1), face, pos


#: the last few edge maps by face array content (:func:`_edge_map`): a step's checks, its
#: boundary and its solver ask for the same faces' edges, a hash costs a tenth of a map
_EDGE_MAPS: dict = {}
_EDGE_MAPS_KEPT = 4


def edge_map(F):
    """Unique undirected edges and, for each half-edge, the index of its edge.

    Returns ``(E, inv, H, face, pos)``, read-only arrays (kept for the same faces' next call)."""
    F = _faces(F)
    key = (F.shape, hashlib.blake2b(np.ascontiguousarray(F).view(np.uint8), digest_size=16).digest())
    hit = _EDGE_MAPS.get(key)
    if hit is None:
        hit = tuple(_readonly(a) for a in _build_edge_map(F))
        if len(_EDGE_MAPS) >= _EDGE_MAPS_KEPT:
            _EDGE_MAPS.pop(next(iter(_EDGE_MAPS)))
        _EDGE_MAPS[key] = hit
    return hit


_edge_map = edge_map  # the name inside the package


def _readonly(a):
    a.setflags(write=False)
    return a


def _build_edge_map(F):
    H, face, pos = half_edges(F)
    if H.shape[0] == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64), H, face, pos
    n = int(H.max()) + 1
    lo, hi = H.min(axis=1), H.max(axis=1)
    ukey, inv = np.unique(lo * n + hi, return_inverse=True)
    E = np.stack([ukey // n, ukey % n], axis=1).astype(np.int64)
    return E, inv.reshape(-1).astype(np.int64), H, face, pos


def edges(F):
    """Unique undirected edges.

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    E : (e, 2) int64
        Each row ``[a, b]`` with ``a < b``; rows sorted lexicographically.
    """
    return _edge_map(F)[0]


def edge_faces(F):
    """The one or two faces of each unique edge.

    Parameters
    ----------
    F : (m, k) int array
        An edge-manifold mesh.

    Returns
    -------
    EF : (e, 2) int64
        Row ``i`` belongs to ``edges(F)[i]``. Column 0 is always a face; column 1 is the
        second face or -1 for a boundary edge.

    Raises
    ------
    MeshError
        If an edge is used by more than two faces.
    """
    E, inv, H, face, _ = _edge_map(F)
    cnt = np.bincount(inv, minlength=len(E))
    if np.any(cnt > 2):
        e = int(np.flatnonzero(cnt > 2)[0])
        raise MeshError(f"non-manifold edge ({E[e, 0]}, {E[e, 1]}): shared by {int(cnt[e])} "
                        f"faces, at most 2 allowed")
    EF = np.full((len(E), 2), -1, dtype=np.int64)
    order = np.argsort(inv, kind="stable")
    si = inv[order]
    first = np.ones(len(si), dtype=bool)
    first[1:] = si[1:] != si[:-1]
    EF[si[first], 0] = face[order[first]]
    EF[si[~first], 1] = face[order[~first]]
    return EF


def face_adjacency(F):
    """Face across each half-edge (libigl ``triangle_triangle_adjacency`` for polygons).

    Parameters
    ----------
    F : (m, k) int array
        An edge-manifold mesh.

    Returns
    -------
    FF : (m, k) int64
        ``FF[f, j]`` is the face on the other side of half-edge ``j`` of face ``f``
        (from ``F[f, j]`` to the next vertex), -1 on the boundary and in padding.
    """
    F = _faces(F)
    EF = edge_faces(F)
    _, inv, _, face, pos = _edge_map(F)
    other = np.where(EF[inv, 0] == face, EF[inv, 1], EF[inv, 0])
    FF = np.full(F.shape, -1, dtype=np.int64)
    FF[face, pos] = other
    return FF


def vertex_faces(F, n=None):
    """Faces incident to each vertex, in compressed (CSR) form.

    Parameters
    ----------
    F : (m, k) int array
    n : int, optional
        Number of vertices (default ``F.max() + 1``).

    Returns
    -------
    VF : (c,) int64
        Face indices grouped by vertex, ascending within a vertex.
    NI : (n + 1,) int64
        The faces of vertex ``i`` are ``VF[NI[i]:NI[i + 1]]`` (libigl convention).
    """
    F = _faces(F)
    if n is None:
        n = int(F.max()) + 1 if F.size else 0
    face, _, cur, _, _ = _corner_table(F)
    order = np.lexsort((face, cur))
    VF = face[order]
    NI = np.zeros(n + 1, dtype=np.int64)
    NI[1:] = np.cumsum(np.bincount(cur, minlength=n))
    return VF, NI


def _pointer_jump(nxt, value, op, steps):
    """Doubling over a successor array where ends point to themselves."""
    for _ in range(steps):
        value = op(value, value[nxt])
        nxt = nxt[nxt]
    return nxt, value


def vertex_neighbours(F, n=None):
    """One-ring of each vertex in rotational order.

    Parameters
    ----------
    F : (m, k) int array
        A consistently oriented, edge-manifold mesh.
    n : int, optional
        Number of vertices (default ``F.max() + 1``).

    Returns
    -------
    N : list of (v_i,) int64 arrays
        ``N[i]`` lists the neighbours of vertex ``i`` counter-clockwise around it seen from
        the outside (consecutive neighbours span one face). For an interior vertex the
        ring is closed and starts at the neighbour of lowest-index incident corner; for a
        boundary vertex it starts at the neighbour ``w`` across the boundary edge
        ``i -> w`` (the boundary half-edge leaving ``i``) and ends at the other boundary
        neighbour, so ``len(N[i]) == valence`` in both cases. A non-manifold vertex
        (several fans) lists its fans one after the other.

    Notes
    -----
    Vectorised: the corner after corner ``c`` (face ``f`` at vertex ``v``) is the corner
    of the face that owns half-edge ``v -> prev_f(v)``; fans are ordered by pointer
    jumping (list ranking) instead of walking.
    """
    F = _faces(F)
    if n is None:
        n = int(F.max()) + 1 if F.size else 0
    _, _, cur, nxt, prv = _corner_table(F)
    c = len(cur)
    if c == 0:
        return [np.zeros(0, np.int64) for _ in range(n)]
    N = max(n, int(F.max()) + 1)
    key = cur * N + nxt
    order = np.argsort(key, kind="stable")
    skey = key[order]
    want = cur * N + prv
    loc = np.minimum(np.searchsorted(skey, want), c - 1)
    succ = np.where(skey[loc] == want, order[loc], -1)

    ar = np.arange(c, dtype=np.int64)
    steps = int(np.ceil(np.log2(c + 1))) + 1
    end_of, lab = _pointer_jump(np.where(succ >= 0, succ, ar), ar.copy(), np.minimum, steps)
    open_fan = succ[end_of] == -1  # chain reaches a boundary end
    # break every closed fan just before its lowest corner
    cut = (~open_fan) & (succ == lab)
    succ = np.where(cut, -1, succ)
    is_end = succ == -1
    # distance to end of chain
    _, dist = _pointer_jump(np.where(succ >= 0, succ, ar), (~is_end).astype(np.int64),
                            np.add, steps)
    pred = np.full(c, -1, dtype=np.int64)
    pred[succ[succ >= 0]] = ar[succ >= 0]
    head, _ = _pointer_jump(np.where(pred >= 0, pred, ar), ar.copy(), np.minimum, steps)
    # entries: the next vertex of each corner, plus the previous vertex of open fan ends
    extra = is_end & open_fan
    vv = np.concatenate([cur, cur[extra]])
    hh = np.concatenate([head, head[extra]])
    dd = np.concatenate([-dist, np.ones(int(extra.sum()), np.int64)])
    ww = np.concatenate([nxt, prv[extra]])
    o = np.lexsort((dd, hh, vv))
    counts = np.bincount(vv, minlength=n)
    return np.split(ww[o], np.cumsum(counts)[:-1])


def valence(F, n=None):
    """Number of edges incident to each vertex.

    Parameters
    ----------
    F : (m, k) int array
    n : int, optional
        Number of vertices (default ``F.max() + 1``).

    Returns
    -------
    val : (n,) int64
    """
    F = _faces(F)
    if n is None:
        n = int(F.max()) + 1 if F.size else 0
    E = edges(F)
    return np.bincount(E.ravel(), minlength=n).astype(np.int64)


def boundary_edges(F):
    """Edges used by exactly one face, directed as in that face.

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    B : (b, 2) int64
        Directed ``[tail, head]`` half-edges following the face orientation (outer
        boundary counter-clockwise, holes clockwise, seen from outside).
    """
    E, inv, H, _, _ = _edge_map(F)
    cnt = np.bincount(inv, minlength=len(E))
    return H[cnt[inv] == 1]


def boundary_loops(F):
    """Boundary loops as ordered vertex lists.

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    loops : list of (l,) int64 arrays
        Each loop follows the face orientation (``loop[i] -> loop[i+1]`` is a boundary
        half-edge) and starts at its lowest vertex index. Loops are sorted by decreasing
        length (the outer boundary of a disc with holes comes first), ties by first
        vertex. A closed mesh gives ``[]``. A vertex where two loops touch is walked as a
        single loop passing through it twice.
    """
    B = boundary_edges(F)
    if len(B) == 0:
        return []
    order = np.lexsort((B[:, 1], B[:, 0]))
    B = B[order]
    tails, heads = B[:, 0].tolist(), B[:, 1].tolist()
    out_of = {}
    for i, t in enumerate(tails):
        out_of.setdefault(t, []).append(i)
    used = [False] * len(tails)
    loops = []
    for i in range(len(tails)):
        if used[i]:
            continue
        start = tails[i]
        loop = [start]
        used[i] = True
        cur = heads[i]
        while cur != start:
            loop.append(cur)
            nxt = next((j for j in out_of.get(cur, ()) if not used[j]), None)
            if nxt is None:  # open chain: not a valid boundary
                break
            used[nxt] = True
            cur = heads[nxt]
        loops.append(np.asarray(loop, dtype=np.int64))
    loops.sort(key=lambda lp: (-len(lp), int(lp[0])))
    return loops


def boundary_vertices(F):
    """Sorted indices of vertices lying on a boundary edge.

    Parameters
    ----------
    F : (m, k) int array

    Returns
    -------
    b : (nb,) int64
    """
    return np.unique(boundary_edges(F)).astype(np.int64)


def corner_vertices(V, F):
    """Boundary vertices with exactly one incident face.

    In an edge-manifold mesh such a vertex has valence 2: the four corners of a
    rectangular grid patch, the tip of a single triangle sticking out of the boundary.
    These are the "corner vertices" of the edge-continuity measure (ideal angle 90 deg);
    other boundary vertices are "edge vertices".

    Parameters
    ----------
    V : (n, 3) array
        Vertex positions (only their number is used).
    F : (m, k) int array

    Returns
    -------
    c : (nc,) int64
        Sorted vertex indices.
    """
    n = len(_vertices(V))
    F = _faces(F)
    nf = np.bincount(F[F >= 0], minlength=n)
    b = boundary_vertices(F)
    return b[nf[b] == 1]


# ----------------------------------------------------------------------------------------
# geometry helpers
# ----------------------------------------------------------------------------------------
def triangulate(F, return_index=False):
    """Fan triangulation ``(f0, f_j, f_{j+1})`` of every face, for plotting and distances.

    Parameters
    ----------
    F : (m, k) int array
    return_index : bool
        Also return the face each triangle came from.

    Returns
    -------
    T : (t, 3) int64
        ``t = sum(s - 2)``, triangles grouped face by face, orientation kept.
    face : (t,) int64
        Only with ``return_index``.
    """
    F = _faces(F)
    m, k = F.shape
    s = face_sizes(F)
    tris, idx, jj = [], [], []
    for j in range(1, k - 1):  # loop over columns, not faces
        sel = np.flatnonzero(s >= j + 2)
        tris.append(np.stack([F[sel, 0], F[sel, j], F[sel, j + 1]], axis=1))
        idx.append(sel)
        jj.append(np.full(len(sel), j))
    if not tris:
        T = np.zeros((0, 3), np.int64)
        face = np.zeros(0, np.int64)
    else:
        T, face, jj = np.concatenate(tris), np.concatenate(idx), np.concatenate(jj)
        o = np.lexsort((jj, face))
        T, face = T[o], face[o]
    return (T, face) if return_index else T


def split_quads(V, F, which):
    """Each quad ``F[which]`` as two triangles, cut along the diagonal whose two triangles
    have the larger smallest corner angle (the rounder pair; the shorter diagonal of a
    near-square quad). Orientation kept; no vertex added, so the mesh stays conforming.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array padded with -1, ``k >= 3``
    which : (w,) indices of quads in ``F`` (faces of another size are an error)

    Returns
    -------
    F2 : (m + w, k) int64, the other faces first in their order, then the triangle pairs
        (padded with -1)
    origin : (m + w,) int64, the index in ``F`` each face of ``F2`` came from
    """
    V, F = _vertices(V), _faces(F)
    which = np.unique(np.asarray(which, np.int64))
    if len(which) and (face_sizes(F)[which] != 4).any():
        raise ValueError("split_quads: only quads can be split")
    Q = F[which, :4]
    P = V[Q]  # (w, 4, 3)

    def min_angle(a, b, c):
        out = np.full(len(a), np.pi)
        for x, y, z in ((a, b, c), (b, c, a), (c, a, b)):
            u, v = _unit(y - x), _unit(z - x)
            out = np.minimum(out, np.arccos(np.clip(np.sum(u * v, axis=1), -1.0, 1.0)))
        return out

    a02 = np.minimum(min_angle(P[:, 0], P[:, 1], P[:, 2]), min_angle(P[:, 0], P[:, 2], P[:, 3]))
    a13 = np.minimum(min_angle(P[:, 0], P[:, 1], P[:, 3]), min_angle(P[:, 1], P[:, 2], P[:, 3]))
    cut02 = (a02 >= a13)[:, None]
    t1 = np.where(cut02, Q[:, [0, 1, 2]], Q[:, [0, 1, 3]])
    t2 = np.where(cut02, Q[:, [0, 2, 3]], Q[:, [1, 2, 3]])
    tris = np.stack([t1, t2], axis=1).reshape(-1, 3)
    pad = np.full((len(tris), F.shape[1]), -1, np.int64)
    pad[:, :3] = tris
    keep = np.setdiff1d(np.arange(len(F)), which)
    F2 = np.concatenate([F[keep].astype(np.int64), pad])
    return F2, np.concatenate([keep, np.repeat(which, 2)])


def face_centroids(V, F):
    """Vertex average of each face (not the area centroid).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array

    Returns
    -------
    C : (m, 3) float64
    """
    V, F = _vertices(V), _faces(F)
    mask = F >= 0
    P = V[np.where(mask, F, 0)] * mask[..., None]
    return P.sum(axis=1) / np.maximum(mask.sum(axis=1), 1)[:, None]


def _unit(X, axis=-1):
    """Normalise along ``axis``; zero vectors stay zero."""
    L = np.linalg.norm(X, axis=axis, keepdims=True)
    return np.divide(X, L, out=np.zeros_like(X), where=L > 0)


def face_normals(V, F):
    """Unit normal of each polygon: mean of its corner-triangle normals, renormalised.

    For every corner ``i`` the triangle ``(p_{i-1}, p_i, p_{i+1})`` has unit normal
    ``(p_i - p_{i-1}) x (p_{i+1} - p_i)`` normalised; the face normal is their mean,
    normalised again. For a triangle this is the triangle normal. For a quad the four
    corner triangles are the triangles of both diagonal splits, so this is the symmetric
    version of the thesis's "average of the two triangle normals" (section 5.2.2), which
    would depend on the choice of diagonal. Degenerate corners (zero area) are skipped; a
    face whose corners are all degenerate gets the zero vector.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array

    Returns
    -------
    N : (m, 3) float64
    """
    V, F = _vertices(V), _faces(F)
    face, _, cur, nxt, prv = _corner_table(F)
    p = V[cur]
    cn = _unit(np.cross(p - V[prv], V[nxt] - p))
    acc = np.zeros((F.shape[0], 3))
    np.add.at(acc, face, cn)
    return _unit(acc)


def merge_close_vertices(V, F, tol):
    """Merge vertices closer than ``tol`` and reindex the faces.

    Vertices are grouped by the connected components of the "distance <= tol" graph
    (so chains of close vertices merge even if their ends are further apart). Each group
    keeps the exact position of its lowest-index vertex; new indices follow the order of
    those representatives. In the faces, consecutive repeated vertices (collapsed edges)
    are removed and faces left with fewer than 3 vertices are dropped.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array
    tol : float
        Merge distance (>= 0) in model units.

    Returns
    -------
    V2 : (n2, 3) float64
    F2 : (m2, k2) int64
        Padded faces of the merged mesh (``k2 <= k``).
    I : (n,) int64
        ``I[i]`` is the new index of old vertex ``i``.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    V, F = _vertices(V), _faces(F)
    if not np.isfinite(tol) or tol < 0:
        raise MeshError(f"merge tolerance must be a finite number >= 0, got {tol}")
    n = len(V)
    if n == 0:
        return V.copy(), F.copy(), np.zeros(0, np.int64)
    pairs = cKDTree(V).query_pairs(float(tol), output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    ncomp, labels = connected_components(g, directed=False)
    rep = np.full(ncomp, n, dtype=np.int64)
    np.minimum.at(rep, labels, np.arange(n, dtype=np.int64))
    order = np.argsort(rep)
    new_of_comp = np.empty(ncomp, dtype=np.int64)
    new_of_comp[order] = np.arange(ncomp)
    I = new_of_comp[labels]
    V2 = V[rep[order]].copy()

    mask = F >= 0
    G = np.where(mask, I[np.where(mask, F, 0)], -1)
    m, k = G.shape
    if m == 0:
        return V2, G, I
    s = mask.sum(axis=1)
    pos = np.arange(k)[None, :]
    nxt = G[np.arange(m)[:, None], (pos + 1) % np.maximum(s, 1)[:, None]]
    keep = mask & (G != nxt)
    o = np.argsort(~keep, axis=1, kind="stable")
    G = np.where(np.take_along_axis(keep, o, axis=1), np.take_along_axis(G, o, axis=1), -1)
    s2 = keep.sum(axis=1)
    G = G[s2 >= 3]
    k2 = int(s2[s2 >= 3].max()) if G.shape[0] else 3
    return V2, G[:, :k2].copy(), I


@dataclass
class Mesh:
    """A mesh on a design surface: ``V (n, 3)``, ``F (m, k)`` padded with -1, ``uv (n, 2)`` or None.

    ``info`` says how it was made (the layout, levels, ...): JSON-ready values.
    """

    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray | None = None
    info: dict | None = None
