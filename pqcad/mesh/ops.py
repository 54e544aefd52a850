"""Mesh operations over arrays: triangulation, quad splits, centroids, normals, vertex merging.
"""
from __future__ import annotations


import numpy as np

from pqcad.errors import MeshError
from pqcad.mesh.arrays import as_faces as _faces
from pqcad.mesh.arrays import as_vertices as _vertices
from pqcad.mesh.arrays import corner_table as _corner_table
from pqcad.mesh.arrays import face_sizes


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


