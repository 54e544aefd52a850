"""Adjacency of a padded face array: half-edges, edges, neighbours, valence, boundary loops,
corners.
"""
from __future__ import annotations

import hashlib

import numpy as np

from pqcad.errors import MeshError
from pqcad.mesh.arrays import as_faces as _faces
from pqcad.mesh.arrays import as_vertices as _vertices
from pqcad.mesh.arrays import corner_table as _corner_table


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


