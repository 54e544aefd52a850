"""Boundary stretches along asymptotic directions: where no planar quad strip can follow the edge.

A planar quad, small against the curvature, has conjugate edge directions: ``II(a, b) = 0``
(the second fundamental form). An edge of the face's boundary is a mesh polyline of the
panels, so the panels along it have one edge direction ``t`` (the boundary's tangent) and
need the other near the direction conjugate to ``t``. The asymptotic directions
(``II(t, t) = 0``: a saddle's, a barrel's rulings) are their own conjugates: where the
boundary runs near one, the conjugate direction lies along the boundary itself and the
panels along it are either slivers or warped. Such a boundary is the rule, not the
exception, on roofs of waves across the plan (an egg crate, a monkey saddle, the L and C
roofs' legs): whatever the layout inside, the row of panels along it must leave the
surface (a zig-zag off it) or be split into triangles.

This module measures it on every boundary segment of a face:

* :func:`conjugate_angle`: the angle between a tangent direction and its conjugate (90 deg
  along a principal direction, 0 along an asymptotic one);
* :func:`strip_planarity`: the flattest a rhombic panel of side ``a`` with one edge along
  ``t`` can be when its corners are at least ``min_angle`` (the other edge ``c`` at an
  angle ``beta`` from ``t``, ``min_angle <= beta <= pi - min_angle``). In the edge frame
  ``p = x t + y c`` the surface is ``z = (II_tt x^2 + 2 II_tc x y + II_cc y^2) / 2``: the square
  terms keep the four corners on a plane, the mixed one lifts each corner ``II_tc a^2`` off
  the plane of the other three, over its diagonal (the shorter is ``2 a min(sin, cos)(beta /
  2)``), the thesis's rp; ``II_tc = cos(beta) II_tt + sin(beta) II_tn`` is zero for ``c``
  conjugate to ``t``, else smallest at the admissible angle nearest the conjugate;
* :func:`asymptotic_boundary`: the stretches where the conjugate lies within
  :data:`MIN_CORNER_DEG` of the tangent and that flattest panel still misses the
  tolerance: their length, share and ends.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: the smallest panel corner admitted (a boundary direction whose conjugate lies closer to it
#: than this has no admissible planar panel row)
MIN_CORNER_DEG = 30.0


def _frame(c, t):
    """``(x, y)`` the unit tangent ``t (n, 3)`` in the principal frame ``(d1, d2)`` of ``c``."""
    x, y = np.einsum("ij,ij->i", t, c.d1), np.einsum("ij,ij->i", t, c.d2)
    r = np.maximum(np.hypot(x, y), 1e-300)
    return x / r, y / r


def conjugate_angle(c, t) -> np.ndarray:
    """``(n,)`` the angle (radians, in ``[0, pi/2]``) between each tangent ``t (n, 3)`` and
    its conjugate direction, at curvatures ``c`` (:class:`pqcad.geometry.differential.Curvature`:
    ``k1, k2 (n,)``, ``d1, d2 (n, 3)``). The conjugate of ``(x, y)`` in the principal frame is
    ``(-k2 y, k1 x)`` (``II((x, y), (p, q)) = k1 x p + k2 y q = 0``); where both curvatures vanish
    every direction is conjugate to every other (pi/2)."""
    x, y = _frame(c, t)
    p, q = -c.k2 * y, c.k1 * x
    n = np.hypot(p, q)
    cos = np.abs(x * p + y * q) / np.maximum(n, 1e-300)
    return np.where(n > 0, np.arccos(np.clip(cos, 0.0, 1.0)), 0.5 * np.pi)


def strip_planarity(c, t, a: float, min_angle: float = np.radians(MIN_CORNER_DEG), samples: int = 61) -> np.ndarray:
    """``(n,)`` the smallest relative planarity (to second order in ``a``) of a rhombic panel
    of side ``a`` with one edge along ``t (n, 3)`` and corners of at least ``min_angle``
    (radians): 0 where the conjugate of ``t`` is admissible, else the least over ``samples``
    angles ``beta`` in ``[min_angle, pi - min_angle]`` of
    ``|cos(beta) II_tt + sin(beta) II_tn| a / (2 min(sin, cos)(beta / 2))`` (``n``: ``t``
    turned a quarter in the tangent plane; in the principal frame ``t = (x, y)``,
    ``II_tt = k1 x^2 + k2 y^2``, ``II_tn = (k2 - k1) x y``)."""
    x, y = _frame(c, t)
    tt, tn = c.k1 * x * x + c.k2 * y * y, (c.k2 - c.k1) * x * y
    beta = np.linspace(min_angle, np.pi - min_angle, samples)
    short = 2.0 * np.minimum(np.sin(0.5 * beta), np.cos(0.5 * beta))  # the shorter diagonal over a
    rp = np.abs(np.cos(beta)[None] * tt[:, None] + np.sin(beta)[None] * tn[:, None]) / short[None]
    return np.where(conjugate_angle(c, t) >= min_angle, 0.0, rp.min(axis=1) * a)


@dataclass
class AsymptoticBoundary:
    """The boundary stretches of a face along asymptotic directions (:func:`asymptotic_boundary`).

    Attributes
    ----------
    length, total : the flagged boundary length and the whole boundary's (the file's unit)
    stretches : list of dicts ``{"start", "end": (3,) points, "length"}``, longest first
    segments : ``(k, 2, 3)`` every flagged boundary segment (for pictures and distances)
    segments_uv : ``(k, 2, 2)`` the same in the parameter domain
    """

    length: float
    total: float
    stretches: list = field(default_factory=list)
    segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    segments_uv: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 2)))

    @property
    def share(self) -> float:
        return self.length / self.total if self.total > 0 else 0.0

    def to_dict(self, top: int = 10) -> dict:
        return {"length": self.length, "total": self.total, "share": self.share,
                "stretches": [{k: (np.asarray(v).tolist() if k != "length" else v) for k, v in s.items()}
                              for s in self.stretches[:top]], "count": len(self.stretches)}


def relative_target(kind: str, tolerance: float, panel: float) -> float:
    """A job's planarity tolerance (``kind`` "relative", "diagonal" or "absolute", a length) as
    the relative planarity of a square panel of side ``panel`` (an absolute one over its
    diagonal)."""
    return tolerance / (panel * np.sqrt(2.0)) if kind == "absolute" else tolerance


def _runs(flag, closed: bool = True) -> list:
    """``[(i, j), ...]`` the runs ``flag[i:j]`` of True; in a ``closed`` loop a run across the
    loop's start counts once (``j`` then beyond ``len(flag)``)."""
    n = len(flag)
    if not flag.any():
        return []
    if flag.all():
        return [(0, n)]
    s = int(np.flatnonzero(~flag)[0]) if closed else 0  # closed: start after a False, so no run wraps
    rolled = np.roll(flag, -s)
    d = np.diff(np.concatenate([[0], rolled.astype(np.int8), [0]]))
    return [(int(a) + s, int(b) + s) for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


def _flag_polyline(face, P, uv, closed: bool, panel: float, tolerance: float, min_corner: float):
    """The segments of one boundary polyline ``P (k, 3)`` (parameters ``uv (k, 2)`` on
    ``face``; ``closed``: the last point joins the first) where :func:`strip_planarity`
    misses ``tolerance``: ``(segments (s, 2, 3), segments_uv (s, 2, 2), stretches, length)``."""
    nxt = (lambda X: np.roll(X, -1, axis=0)) if closed else (lambda X: X[1:])
    A, uvA = (P, uv) if closed else (P[:-1], uv[:-1])
    B, uvB = nxt(P), nxt(uv)
    L = np.linalg.norm(B - A, axis=1)
    ok = L > 1e-12 * max(float(face.size), 1e-300)
    t = (B - A) / np.maximum(L, 1e-300)[:, None]
    wrap = np.abs(uvB - uvA).max(axis=1) > 0.25 * max(float(np.ptp(uv, axis=0).max()), 1e-300)
    mid = np.where(wrap[:, None], uvA, 0.5 * (uvA + uvB))  # a seam: the segment's start
    c = face.curvature(mid)
    with np.errstate(invalid="ignore"):
        bad = ok & np.isfinite(c.k1) & (strip_planarity(c, t, panel, min_corner) > tolerance)
    ends = np.where(wrap[:, None], uvA, uvB)  # a seam segment drawn as a point
    n = len(A)
    stretches = []
    for i, j in _runs(bad, closed):
        k = np.arange(i, j) % n
        stretches.append({"start": A[k[0]], "end": B[k[-1]], "length": float(L[k].sum())})
    return np.stack([A[bad], B[bad]], axis=1), np.stack([uvA[bad], ends[bad]], axis=1), stretches, float(L.sum())


def _collect(parts) -> AsymptoticBoundary:
    """One :class:`AsymptoticBoundary` from :func:`_flag_polyline`'s results."""
    parts = list(parts)
    stretches = sorted((x for p in parts for x in p[2]), key=lambda x: -x["length"])
    S = np.concatenate([p[0] for p in parts]) if parts else np.zeros((0, 2, 3))
    S_uv = np.concatenate([p[1] for p in parts]) if parts else np.zeros((0, 2, 2))
    return AsymptoticBoundary(float(sum(x["length"] for x in stretches)), float(sum(p[3] for p in parts)),
                              stretches, S, S_uv)


def asymptotic_boundary(surface, panel: float, tolerance: float, min_corner_deg: float = MIN_CORNER_DEG):
    """The boundary of ``surface`` where a panel row cannot be planar near it.

    A boundary segment is flagged where no ``panel``-sized panel with an edge along it and
    corners of at least ``min_corner_deg`` meets the relative planarity ``tolerance``
    (:func:`strip_planarity`): its conjugate direction lies closer to it than that corner (on
    a saddle, near an asymptotic direction), and the surface is not flat enough at that panel
    size for it not to matter.

    Returns
    -------
    :class:`AsymptoticBoundary`
    """
    m = np.radians(min_corner_deg)
    return _collect(_flag_polyline(surface, np.asarray(P, float), np.asarray(uv, float), True, panel, tolerance, m)
                    for P, uv in zip(surface.boundary_loops, surface.uv_loops))


def asymptotic_free_edges(compound, panel: float, tolerance: float, min_corner_deg: float = MIN_CORNER_DEG):
    """:func:`asymptotic_boundary` of a shell (:class:`pqcad.cad.compound.CompoundSurface`): its
    free edges, the boundary no other face touches, each on its own face (the joins are
    inside the panel mesh, not its boundary); the segments' parameters are their faces'.

    Returns
    -------
    :class:`AsymptoticBoundary`
    """
    m = np.radians(min_corner_deg)
    return _collect(_flag_polyline(compound.faces[e.face], np.asarray(e.points, float), np.asarray(e.uv, float),
                                   False, panel, tolerance, m) for e in compound.free_edges)
