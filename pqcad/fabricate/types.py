"""Repetition: panels grouped into congruent types, nodes into types by their edge stars,
and the spread of the edge lengths (issue 29; the thesis's "panel rationalisation", future work).

Cost is driven by how many different panels and nodes a facade has (moulds, cutting
programs, node milling), not only by how many. Two panels are of one **type** when a
proper rigid motion of the plane (no mirror: a mirrored panel has its coated face on the
other side) brings every corner of one within ``tolerance`` of the other's, in the same
cyclic order (:func:`polygon_types`). Two nodes are of one type when a proper rotation
brings their edge directions, in their cyclic order round the node, within ``angle``
of each other (:func:`node_types`, the joint similarity of the IASS freeGrid benchmark:
node stars compared after a rigid fit).

Both use leader clustering: panels in their order, each one the representative of a new
type unless it fits the representative of an earlier one (candidates from a KD-tree on
rotation-free features, every candidate checked by the exact fit). Every member of a
type is then within the tolerance of its representative.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from pqcad.errors import InputError
from pqcad.mesh import edges

__all__ = ["Repetition", "edge_length_spread", "node_types", "polygon_fit", "polygon_types", "repetition",
           "type_names", "DEFAULT_TYPE_TOLERANCE_M", "NODE_ANGLE_DEG"]

#: default congruence tolerance of the panel types, in metres (``--type-tolerance``: 2 mm)
DEFAULT_TYPE_TOLERANCE_M = 0.002
#: default angle (degrees) within which the edges of two nodes of one type agree
NODE_ANGLE_DEG = 0.5


def _kabsch2(A, B):
    """``(s,)`` the largest corner distance after the best proper rigid fit of each ``B[s]``
    onto ``A``: ``A (k, 2)``, ``B (s, k, 2)``."""
    a = A - A.mean(axis=0)
    b = B - B.mean(axis=1, keepdims=True)
    # the rotation angle maximising sum(a . R b): atan2(sum(a x b)... ), closed form in 2D
    c = np.einsum("ki,ski->s", a, b)
    s = np.einsum("k,sk->s", a[:, 1], b[..., 0]) - np.einsum("k,sk->s", a[:, 0], b[..., 1])
    th = np.arctan2(s, c)
    ct, st = np.cos(th)[:, None], np.sin(th)[:, None]
    rx = ct * b[..., 0] - st * b[..., 1]
    ry = st * b[..., 0] + ct * b[..., 1]
    return np.sqrt((rx - a[None, :, 0]) ** 2 + (ry - a[None, :, 1]) ** 2).max(axis=1)


def polygon_fit(A, B) -> float:
    """The largest corner distance between planar polygons ``A (k, 2)`` and ``B (k, 2)``
    after the best proper rigid motion and cyclic relabelling of ``B`` (no mirror)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    if A.shape != B.shape:
        return math.inf
    k = len(B)
    shifts = np.stack([np.roll(B, -r, axis=0) for r in range(k)])
    return float(_kabsch2(A, shifts).min())


def _leaders(features, fits, radius):
    """Leader clustering: ``labels (m,)`` and the representative of each label.

    ``features (m, d)``: rotation-free features, two items of one type within ``radius``
    (Chebyshev); ``fits(i, J) -> (len(J),) bool``: item ``i``'s exact test against ``J``."""
    m = len(features)
    labels = np.full(m, -1, np.int64)
    reps = []
    tree = cKDTree(features) if m else None
    for i in range(m):
        if labels[i] >= 0:
            continue
        labels[i] = len(reps)
        reps.append(i)
        J = np.array(sorted(j for j in tree.query_ball_point(features[i], radius, p=np.inf) if labels[j] < 0), int)
        if J.size:
            labels[J[fits(i, J)]] = labels[i]
    return labels, np.array(reps, np.int64)


def polygon_types(Q, sizes, tolerance: float):
    """Congruence types of planar polygons.

    Parameters
    ----------
    Q : (m, k, 2) float, corners in each polygon's own plane frame seen from outside
        (:meth:`pqcad.fabricate.panels.Panels.coords2d`), padded beyond ``sizes``
    sizes : (m,) int, corners of each polygon
    tolerance : float > 0, model unit: the largest corner distance after the fit

    Returns
    -------
    labels : (m,) int, type of each polygon (0, 1, ... in order of first appearance)
    reps : (t,) int, the representative polygon of each type
    """
    tol = float(tolerance)
    if not (math.isfinite(tol) and tol > 0):
        raise InputError(f"the type tolerance must be a length > 0, got {tolerance!r}")
    Q, sizes = np.asarray(Q, float), np.asarray(sizes, np.int64)
    m = len(Q)
    labels = np.full(m, -1, np.int64)
    reps = []
    for k in np.unique(sizes):
        idx = np.flatnonzero(sizes == k)
        P = Q[idx, :k]
        E = np.linalg.norm(np.roll(P, -1, axis=1) - P, axis=2)
        feat = np.sort(E, axis=1)

        def fits(i, J, P=P, k=k):
            shifts = np.stack([np.roll(P[J], -r, axis=1) for r in range(k)], axis=1)  # (j, k shifts, k, 2)
            d = _kabsch2(P[i], shifts.reshape(-1, k, 2)).reshape(len(J), k).min(axis=1)
            return d <= tol

        lab, rep = _leaders(feat, fits, 2.0 * tol)
        labels[idx] = lab + len(reps)
        reps.extend(idx[rep].tolist())
    order = {t: n for n, t in enumerate(dict.fromkeys(labels.tolist()))}  # number types by first panel
    new = np.array([order[t] for t in labels.tolist()], np.int64)
    out_reps = np.empty(len(order), np.int64)
    out_reps[[order[t] for t in range(len(reps))]] = reps
    return new, out_reps


def _stars(V, F):
    """The edge stars of the nodes: ``D (n, kmax, 3)`` unit edge directions in their cyclic
    order round each vertex's normal (NaN padded) and ``deg (n,)``."""
    E = edges(F)
    n = len(V)
    deg = np.bincount(E.ravel(), minlength=n)
    kmax = int(deg.max()) if n else 0
    nrm = np.zeros((n, 3))
    for f in F:
        q = f[f >= 0]
        c = np.cross(V[q] - V[q].mean(axis=0), np.roll(V[q], -1, axis=0) - V[q].mean(axis=0)).sum(axis=0)
        nrm[q] += c
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    D = np.full((n, kmax, 3), np.nan)
    nbr = [[] for _ in range(n)]
    for a, b in E:
        nbr[a].append(b)
        nbr[b].append(a)
    for v in range(n):
        if not nbr[v]:  # a vertex of no panel (of rejected faces only)
            continue
        d = V[nbr[v]] - V[v]
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
        t = d - np.outer(d @ nrm[v], nrm[v])
        e1 = t[0] / max(np.linalg.norm(t[0]), 1e-300)
        e2 = np.cross(nrm[v], e1)
        D[v, :len(d)] = d[np.argsort(np.arctan2(t @ e2, t @ e1))]
    return D, deg


def _rot_fit(A, B):
    """``(s,)`` the largest distance of unit arms after the best proper rotation of each
    ``B[s] (k, 3)`` onto ``A (k, 3)`` (Kabsch, no reflection)."""
    H = np.einsum("ski,kj->sij", B, A)
    U, _, Wt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("sij,sjk->sik", U, Wt)))
    S = np.ones((len(B), 3))
    S[:, 2] = d
    R = np.einsum("sji,sj,skj->sik", Wt, S, U)  # R = W diag(1, 1, d) U^T
    RB = np.einsum("sij,skj->ski", R, B)
    return np.linalg.norm(RB - A[None], axis=2).max(axis=1)


def node_types(V, F, angle_deg: float = NODE_ANGLE_DEG):
    """Node types by edge star: nodes of one valence whose unit edge directions, in their
    cyclic order, agree within ``angle_deg`` after the best proper rotation.

    Parameters
    ----------
    V : (n, 3) float; F : (m, k) int padded with -1; angle_deg : float > 0

    Returns
    -------
    labels : (n,) int (-1 for a vertex of no edge), reps : (t,) int
    """
    ang = float(angle_deg)
    if not (math.isfinite(ang) and ang > 0):
        raise InputError(f"the node angle tolerance must be > 0 degrees, got {angle_deg!r}")
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    D, deg = _stars(V, F)
    chord = 2.0 * math.sin(math.radians(ang) / 2.0)
    labels = np.full(len(V), -1, np.int64)
    reps = []
    for k in np.unique(deg[deg > 0]):
        idx = np.flatnonzero(deg == k)
        A = D[idx, :k]
        feat = np.sort(np.einsum("nki,nki->nk", A, np.roll(A, -1, axis=1)), axis=1)

        def fits(i, J, A=A, k=k):
            shifts = np.stack([np.roll(A[J], -r, axis=1) for r in range(k)], axis=1)
            return _rot_fit(A[i], shifts.reshape(-1, k, 3)).reshape(len(J), k).min(axis=1) <= chord

        lab, rep = _leaders(feat, fits, 2.0 * chord)
        labels[idx] = lab + len(reps)
        reps.extend(idx[rep].tolist())
    return labels, np.array(reps, np.int64)


def edge_length_spread(V, F, tolerance: float) -> dict:
    """The mesh's edge lengths: min, max, mean, standard deviation, coefficient of variation,
    and how many distinct lengths within ``tolerance`` (sorted, a new length where one
    exceeds the first of its group by more than the tolerance)."""
    E = edges(np.asarray(F, np.int64))
    L = np.sort(np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1))
    distinct, start = 0, -math.inf
    for x in L:
        if x - start > tolerance:
            distinct, start = distinct + 1, x
    mean = float(L.mean()) if L.size else 0.0
    return {"edges": int(L.size), "min": float(L.min()) if L.size else 0.0, "max": float(L.max()) if L.size else 0.0,
            "mean": mean, "std": float(L.std()) if L.size else 0.0,
            "cv": float(L.std() / mean) if mean > 0 else 0.0, "distinct": distinct}


def type_names(labels) -> list:
    """Type names of labels 0, 1, ...: ``A`` .. ``Z``, ``AA`` .. (spreadsheet columns)."""
    out = []
    for t in np.asarray(labels).tolist():
        s, t = "", int(t) + 1
        while t > 0:
            t, r = divmod(t - 1, 26)
            s = chr(65 + r) + s
        out.append(s)
    return out


@dataclass(frozen=True)
class Repetition:
    """Panel and node types of a panel set, with the edge-length spread."""

    panel_type: np.ndarray   # (m,) type label of each panel
    panel_reps: np.ndarray   # (t,) representative panel of each type
    node_type: np.ndarray    # (n,) type label of each mesh vertex (-1: no edge)
    node_reps: np.ndarray
    edges: dict
    tolerance: float         # model unit
    node_angle_deg: float

    @property
    def names(self) -> list:
        """``(m,)`` the type name of each panel (``A``, ``B``, ...)."""
        return type_names(self.panel_type)

    def summary(self, ids, unit: str, top: int = 10) -> dict:
        """report.json's ``repetition``: counts, the largest types and the edge spread."""
        count = np.bincount(self.panel_type, minlength=len(self.panel_reps))
        order = np.argsort(-count, kind="stable")[:top]
        names = type_names(np.arange(len(self.panel_reps)))
        used = self.node_type >= 0
        return {"unit": unit, "tolerance": self.tolerance, "panels": int(len(self.panel_type)),
                "panel_types": int(len(self.panel_reps)),
                "largest_types": [{"type": names[t], "count": int(count[t]), "example": ids[int(self.panel_reps[t])]}
                                  for t in order],
                "type_sizes": sorted((int(c) for c in count), reverse=True),
                "nodes": int(used.sum()), "node_types": int(len(self.node_reps)),
                "node_angle_deg": self.node_angle_deg, "edge_lengths": self.edges}


def repetition(panels, tolerance: float, node_angle_deg: float = NODE_ANGLE_DEG) -> Repetition:
    """The :class:`Repetition` of :class:`pqcad.fabricate.panels.Panels` (outlines as cut,
    the nodes of the planar mesh they came from)."""
    lab, reps = polygon_types(panels.coords2d("outline"), panels.sizes, tolerance)
    F = panels.F  # the panels' own faces (rejected ones are not in it)
    nl, nr = node_types(panels.V, F, node_angle_deg)
    return Repetition(lab, reps, nl, nr, edge_length_spread(panels.V, F, tolerance), float(tolerance),
                      float(node_angle_deg))
