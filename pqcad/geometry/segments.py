"""Segments in numpy: closest points on many 3-D segments at once (a KD-tree: the polyline
controls of the subdivision, a compound surface's search for the face beside a join, the
shell layout's side matching), and proper crossings of 2-D segments and of polygons' own
edges (the panels' self-intersection check, the lattice ring's cells)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from pqcad.errors import InputError

__all__ = ["closest_on_segments", "segments_cross", "polygons_cross_themselves"]


def closest_on_segments(P, A, B, k=8):
    """Exact closest points of ``P`` on a set of 3-D segments (vectorised).

    Long segments are cut into pieces of at most ``h`` (the median segment length) for a
    KD-tree over piece midpoints; each point is projected exactly onto the segments of
    its ``k`` nearest pieces. The answer is certified when the best distance found is at
    most ``d_k - h / 2`` (``d_k`` the distance to the k-th nearest midpoint; no other
    piece can then be closer); uncertified points are retried with twice as many
    pieces, until all pieces are searched.

    Parameters
    ----------
    P : (n, 3) float array
    A, B : (s, 3) float arrays
        Segment ends.
    k : int
        Initial number of nearest pieces.

    Returns
    -------
    Q : (n, 3) float64
    dist : (n,) float64
    seg : (n,) int64
        Segment of each closest point.
    t : (n,) float64
        Parameter along that segment (0 at ``A``, 1 at ``B``).
    """
    P = np.asarray(P, dtype=np.float64)
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    n, s = len(P), len(A)
    if s == 0:
        raise InputError("no segments to project onto")
    L = np.linalg.norm(B - A, axis=1)
    pos = L[L > 0]
    h = float(np.median(pos)) if pos.size else 1.0
    # limit the number of pieces to ~ 64 per segment on average
    h = max(h, float(L.sum()) / (64.0 * s)) if pos.size else h
    npc = np.maximum(np.ceil(L / h).astype(np.int64), 1)
    seg_of = np.repeat(np.arange(s), npc)
    start = np.cumsum(npc) - npc
    local = np.arange(len(seg_of)) - start[seg_of]
    tm = (local + 0.5) / npc[seg_of]
    mids = A[seg_of] + tm[:, None] * (B - A)[seg_of]
    half = float(np.max(L / npc)) / 2.0
    tree = cKDTree(mids)
    npieces = len(mids)

    D = B - A
    L2 = np.einsum("ij,ij->i", D, D)
    iL2 = np.divide(1.0, L2, out=np.zeros_like(L2), where=L2 > 0)
    Q = np.empty((n, 3))
    dist = np.full(n, np.inf)
    seg = np.zeros(n, dtype=np.int64)
    tt = np.zeros(n)
    todo = np.arange(n)
    kk = max(1, int(k))
    while todo.size:
        kq = min(kk, npieces)
        Pt = P[todo]
        dk, ik = tree.query(Pt, k=kq)
        dk = np.asarray(dk).reshape(len(todo), kq)
        cand = seg_of[np.asarray(ik).reshape(len(todo), kq)]      # (t, kq) segments
        Ac, Dc = A[cand], D[cand]                                   # (t, kq, 3)
        W = Pt[:, None, :] - Ac
        t = np.clip(np.einsum("tki,tki->tk", W, Dc) * iL2[cand], 0.0, 1.0)
        R = W - t[..., None] * Dc                                   # P - closest point
        d2 = np.einsum("tki,tki->tk", R, R)
        best = np.argmin(d2, axis=1)
        r = np.arange(len(todo))
        bd = np.sqrt(d2[r, best])
        Q[todo] = Pt - R[r, best]
        dist[todo] = bd
        seg[todo] = cand[r, best]
        tt[todo] = t[r, best]
        if kq >= npieces:
            break
        ok = bd <= dk[:, -1] - half
        todo = todo[~ok]
        kk *= 2
    return Q, dist, seg, tt


def segments_cross(a, b, c, d):
    """Whether 2-D segments ``ab`` and ``cd`` cross properly (strict: touching is not crossing).

    Parameters
    ----------
    a, b, c, d : (..., 2) float arrays, broadcast together

    Returns
    -------
    (...,) bool
    """
    def orient(p, q, r):
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    return (orient(a, b, c) * orient(a, b, d) < 0) & (orient(c, d, a) * orient(c, d, b) < 0)


def polygons_cross_themselves(Y):
    """Whether each closed polygon crosses itself: two of its edges that are not neighbours
    cross (:func:`segments_cross`), every pair at once.

    Parameters
    ----------
    Y : (f, s, 2) float array, ``f`` polygons of ``s`` corners in their plane

    Returns
    -------
    (f,) bool
    """
    Y = np.asarray(Y, float)
    s = Y.shape[1]
    i, j = np.triu_indices(s, 2)
    keep = ~((i == 0) & (j == s - 1))
    i, j = i[keep], j[keep]
    if len(i) == 0:
        return np.zeros(len(Y), bool)
    return segments_cross(Y[:, i], Y[:, (i + 1) % s], Y[:, j], Y[:, (j + 1) % s]).any(axis=1)
