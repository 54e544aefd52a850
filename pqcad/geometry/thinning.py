"""Thinning of points (numpy and a KD-tree): the seeds of the curvature-line network and the
umbilic candidates merged greedily; rows spread evenly (:func:`spread`)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["greedy_apart"]


def greedy_apart(P, order, distance, strict: bool = False) -> list:
    """Greedy thinning: the indices of ``order`` (into ``P (n, d)``), in that order, kept when
    at least ``distance`` (``strict``: more than ``distance``) from every one kept before.
    Neighbours come from a KD-tree, not from all pairs (a curve of umbilic candidates has
    thousands)."""
    P = np.asarray(P, float)
    order = [int(i) for i in order]
    if not order:
        return []
    near = cKDTree(P).query_ball_point(P[order], distance)
    taken = np.zeros(len(P), bool)
    chosen = []
    for i, nb in zip(order, near):
        if not any(taken[j] and (strict or np.linalg.norm(P[j] - P[i]) < distance) for j in nb if j != i):
            taken[i] = True
            chosen.append(i)
    return chosen


def spread(P, k: int):
    """At most ``k`` rows of ``P (n, ...)`` spread evenly from its first to its last (both kept)."""
    n = len(P)
    return P[np.unique(np.linspace(0, n - 1, min(n, k)).round().astype(int))]
