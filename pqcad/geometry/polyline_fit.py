"""Polylines of traced lines as few points or a cubic B-spline within a tolerance (numpy only).

:func:`fit_polyline` (a cubic interpolating a subset of the nodes, every node within the
tolerance) and :func:`polyline_nodes` (the nodes a chord polyline keeps) are what the
curve writers take (:mod:`pqcad.cad.curves`) from the traced lines of :mod:`pqcad.sketch.lpc`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from pqcad.errors import InputError
from pqcad.geometry.bspline import collocation_matrix

__all__ = ["CurveFit", "fit_polyline", "polyline_nodes"]

@dataclass
class CurveFit:
    """A cubic B-spline written for one traced line (:func:`fit_polyline`).

    Attributes
    ----------
    degree : int
    knots : (m + degree + 1,) array, the full (clamped) knot vector
    poles : (m, 3) array
    nodes : (q,) int array, the traced nodes the spline interpolates
    deviation : float, the largest distance of a traced node from the spline (upper bound)
    """

    degree: int
    knots: np.ndarray
    poles: np.ndarray
    nodes: np.ndarray
    deviation: float


class _Spline(NamedTuple):
    """An interpolating B-spline curve: degree ``k``, full knot vector ``t``, poles ``c (m, 3)``."""

    k: int
    t: np.ndarray
    c: np.ndarray

    def __call__(self, x):
        return collocation_matrix(self.t, self.k, x) @ self.c


def _interp_knots(x, k):
    """The knots of the interpolating spline of degree ``k`` through parameters ``x`` (as
    scipy's ``make_interp_spline`` without boundary conditions: not-a-knot for odd ``k``,
    the midpoints without the second and second-to-last for ``k = 2``)."""
    if k == 2:
        inner = (0.5 * (x[1:] + x[:-1]))[1:-1]
    else:
        m = (k - 1) // 2
        inner = x[m + 1:len(x) - m - 1]
    return np.concatenate([np.full(k + 1, x[0]), inner, np.full(k + 1, x[-1])])


def _interp(P, keep, s):
    """Cubic (or lower) interpolating B-spline through ``P[keep]`` at the arc lengths ``s[keep]``
    and its distance to every node, each placed at its arc length between its kept neighbours.
    (A small dense collocation solve: a few dozen poles, no scipy.interpolate to import.)"""
    k = min(3, len(keep) - 1)
    x = s[keep]
    t = _interp_knots(x, k)
    spl = _Spline(k, t, np.linalg.solve(collocation_matrix(t, k, x), P[keep]))
    dev = np.linalg.norm(spl(s) - P, axis=1)
    return spl, dev


def fit_polyline(points, tol: float, max_points: int = 256) -> CurveFit:
    """A cubic B-spline within ``tol`` of every node of a traced line, through a few of them.

    The spline interpolates a subset of the nodes at their arc lengths along the polyline
    (chord-length parameter). The subset starts as the nodes spaced by
    ``0.7 (384 tol / kappa^3)^(1/4)`` for the local turning rate ``kappa`` (cubic
    interpolation of a circle errs by ``h^4 kappa^3 / 384``) and every interval in which a
    node lies farther than ``tol`` from the spline gets its middle node, until no node
    does (the distance is measured to the spline point at the node's own arc length: an
    upper bound on its distance to the curve). At most ``max_points`` nodes are used;
    beyond that the returned ``deviation`` may exceed ``tol``.

    Parameters
    ----------
    points : (n, 3) array, the traced nodes of one line (n >= 2 distinct)
    tol : float, model units
    max_points : int

    Returns
    -------
    CurveFit
    """
    P = np.asarray(points, float).reshape(-1, 3)
    step = np.linalg.norm(np.diff(P, axis=0), axis=1)
    P = P[np.concatenate([[True], step > 1e-12 * max(tol, 1e-300)])]
    if len(P) < 2:
        raise InputError("a curve needs at least two distinct points")
    seg = np.linalg.norm(np.diff(P, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if len(P) > 2:
        tdir = np.diff(P, axis=0) / seg[:, None]
        ang = np.arccos(np.clip(np.einsum("ij,ij->i", tdir[:-1], tdir[1:]), -1.0, 1.0))
        k_in = ang / (0.5 * (seg[:-1] + seg[1:]))
        kappa = np.concatenate([k_in[:1], k_in, k_in[-1:]])
    else:
        kappa = np.zeros(2)
    # cubic interpolation of a curve of radius 1/kappa at spacing h errs by ~h^4 kappa^3 / 384
    with np.errstate(divide="ignore", over="ignore"):
        h = 0.7 * (384.0 * tol / np.maximum(kappa, 1e-100) ** 3) ** 0.25
    h = np.minimum(h, s[-1])
    dens = np.concatenate([[0.0], np.cumsum(0.5 * (1 / h[:-1] + 1 / h[1:]) * seg)])
    m = max(int(np.ceil(dens[-1])) + 1, min(4, len(P)))
    keep = np.unique(np.concatenate([[0, len(P) - 1], np.searchsorted(dens, np.linspace(0, dens[-1], m))]))
    keep = keep[keep < len(P)]
    spl, dev = _interp(P, keep, s)
    for _ in range(64):
        if dev.max() <= tol or len(keep) >= max_points:
            break
        iv = np.clip(np.searchsorted(keep, np.flatnonzero(dev > tol), side="right") - 1, 0, len(keep) - 2)
        iv = np.unique(iv)
        iv = iv[keep[iv + 1] - keep[iv] > 1]
        if iv.size == 0:
            break
        new = np.unique(np.concatenate([keep, (keep[iv] + keep[iv + 1]) // 2]))
        if len(new) > max_points:
            break
        keep = new
        spl, dev = _interp(P, keep, s)
    return CurveFit(int(spl.k), np.asarray(spl.t, float), np.asarray(spl.c, float).reshape(-1, 3), keep,
                    float(dev.max()))


def _chord_deviation(P, keep):
    """Distance of every node of ``P (n, 3)`` to the chord of the kept nodes around it and
    the index of that chord (``keep`` sorted, from 0 to n - 1)."""
    j = np.arange(len(P))
    seg = np.clip(np.searchsorted(keep, j, side="right") - 1, 0, len(keep) - 2)
    A, B = P[keep[seg]], P[keep[seg + 1]]
    d = B - A
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    t = np.clip(np.einsum("ij,ij->i", P - A, d) / dd, 0.0, 1.0)
    return np.linalg.norm(A + t[:, None] * d - P, axis=1), seg


def polyline_nodes(points, tol: float, max_points: int = 256) -> np.ndarray:
    """Indices of the nodes of a traced line kept for a polyline within ``tol`` of all nodes.

    Starting from the end points, every chord that misses a node by more than ``tol`` is
    split at its farthest node (Douglas-Peucker, all chords at once), until none does or
    ``max_points`` nodes are kept.

    Returns
    -------
    (m,) sorted int array, first 0 and last ``len(points) - 1``
    """
    P = np.asarray(points, float).reshape(-1, 3)
    keep = np.array([0, len(P) - 1]) if len(P) > 1 else np.array([0])
    while len(P) > 2 and len(keep) < max_points:
        dev, seg = _chord_deviation(P, keep)
        if dev.max() <= tol:
            break
        far = np.full(len(keep) - 1, -1)
        best = np.full(len(keep) - 1, tol)
        order = np.argsort(dev)
        far[seg[order]] = np.where(dev[order] > best[seg[order]], order, -1)  # last write = largest
        new = far[far >= 0]
        keep = np.unique(np.concatenate([keep, new[: max_points - len(keep)]]))
    return keep
