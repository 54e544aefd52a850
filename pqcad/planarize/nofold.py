"""Guards against folded and degenerate quads, shared by the planarisation solvers.

A planarity residual is zero for a collapsed or inverted quad as much as for a good one, so
a solver left alone reaches a tight tolerance by shrinking an edge to nothing or by folding
a thin quad into a bow-tie. The guard keeps, for every quad,

- its four *corner sines* positive: corner ``i`` with the edges ``u = p_{i+1} - p_i`` and
  ``w = p_{i-1} - p_i`` has ``s_i = n . (u x w) / (|u| |w|)`` in the tangent plane of the
  mesh at the quad at the *start* (``n`` the mean of the vertex normals of its corners,
  :func:`tangent_normals`; fixed for the solve: a normal that followed the quad could turn
  over with it, and a thin noisy quad's own normal says little). All four
  are positive iff the quad, seen along ``n``, is convex; a bow-tie or a dart has one or
  two negative;
- every edge at least ``min_edge_ratio`` of its starting length.

Two mechanisms, in the style of guided projection (Tang et al. 2014): *penalty rows* (each
term a small function returning residuals and their Jacobian rows, one hinge residual
``weight * (activation - value)`` per corner / edge that comes near its floor), which a
Gauss-Newton solver adds to its least squares system, and a *hard check* of a trial
position (:meth:`Guard.violations`): a step that takes a quad below its floor is shortened
or rejected by the solver (the dynamic relaxation holds the vertices of that quad). The
floors of a quad that starts thin are relative to its start (half its starting sine), so a
nearly degenerate input quad is held where it is, not forced open; a corner that starts
straight (within ``STRAIGHT_DEG`` of 180 deg, a vertex on a straight side) may turn up to
``STRAIGHT_SLACK_DEG`` reflex, a slight dart, not a fold.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np

from pqcad.errors import InputError
from pqcad.geometry.differential import cross

__all__ = ["FoldGuard", "Guard", "Rows", "corner_sines", "quad_normals", "tangent_normals", "edge_ratio_floor"]


@dataclass(kw_only=True)
class FoldSummary:
    """The no-fold summary every solver's result carries (:meth:`Guard.summary`)."""

    #: smallest final / start edge length
    min_edge_ratio: float = math.nan
    #: smallest signed corner sine of the quads (< 0: a folded or non-convex quad)
    min_corner_sine: float = math.nan
    #: smallest final / start signed corner-triangle area
    min_signed_area_ratio: float = math.nan


@dataclass(kw_only=True)
class TargetOutcome(FoldSummary):
    """Which targets a planarisation met, with its no-fold summary."""

    #: largest distance to the surface allowed (model units; inf: no deviation target)
    max_deviation: float = math.inf
    planarity_reached: bool = False
    deviation_reached: bool = True
    #: the iteration whose iterate is returned (-1: the last one); a run that misses its
    #: target returns its flattest iterate within the deviation (best effort)
    returned_iteration: int = -1


def carried(result, kind=TargetOutcome) -> dict:
    """The fields of ``kind`` (:class:`FoldSummary` or :class:`TargetOutcome`) read from ``result``."""
    return {f.name: getattr(result, f.name) for f in fields(kind)}


@dataclass
class FoldGuard:
    """Settings of the no-fold guard.

    Attributes
    ----------
    enabled : bool
        False: no penalty, no check (the solvers as they were; for comparisons).
    min_edge_ratio : float in [0, 1)
        No edge shrinks below this fraction of its starting length (0: no floor).
    min_angle : float, degrees in (0, 90)
        Corner sines are held above ``sin(min_angle)`` or half their starting value,
        whichever is smaller (hard floor: half of that); the penalty starts at the floor.
    weight : float > 0
        Weight of the penalty rows relative to the planarity rows.
    """

    enabled: bool = True
    min_edge_ratio: float = 0.3
    min_angle: float = 10.0
    weight: float = 1.0

    def checked(self) -> "FoldGuard":
        r = self.min_edge_ratio
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0.0 <= r < 1.0:
            raise InputError(f"min_edge_ratio must be a number in [0, 1), got {r!r}")
        if not isinstance(self.min_angle, (int, float)) or not 0.0 < self.min_angle < 90.0:
            raise InputError(f"min_angle must be in (0, 90) degrees, got {self.min_angle!r}")
        if not isinstance(self.weight, (int, float)) or not (self.weight > 0 and math.isfinite(self.weight)):
            raise InputError(f"guard weight must be a finite number > 0, got {self.weight!r}")
        return self


class Rows(NamedTuple):
    """Penalty rows: ``r`` (k,) residuals, ``vid`` (k, m) vertices, ``grad`` (k, m, 3) the
    derivatives of each residual with respect to the positions of its vertices."""

    r: np.ndarray
    vid: np.ndarray
    grad: np.ndarray


def quad_normals(X, Fq):
    """Unit normals ``(mq, 3)`` of the quads: the cross product of their diagonals (zero
    when the diagonals are parallel)."""
    P = X[Fq]
    N = cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])
    L = np.linalg.norm(N, axis=1, keepdims=True)
    return np.divide(N, L, out=np.zeros_like(N), where=L > 0)


def tangent_normals(X, Fq):
    """Unit normals ``(mq, 3)`` of the mesh's tangent planes at the quads: the mean of the
    area-weighted vertex normals of the quad's corners (the quad's own diagonal normal
    where that is zero). Smoother than a thin or twisted quad's own normal."""
    P = X[Fq]
    A = cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])  # twice the vector area
    n = int(Fq.max()) + 1 if Fq.size else 0
    m = max(n, len(X))
    VN = np.stack([np.bincount(Fq.ravel(), weights=np.repeat(A[:, k], 4), minlength=m) for k in range(3)], axis=1)
    L = np.linalg.norm(VN, axis=1, keepdims=True)
    VN = np.divide(VN, L, out=np.zeros_like(VN), where=L > 0)
    N = VN[Fq].sum(axis=1)
    L = np.linalg.norm(N, axis=1, keepdims=True)
    N = np.divide(N, L, out=np.zeros_like(N), where=L > 0)
    bad = L[:, 0] == 0
    N[bad] = quad_normals(X, Fq[bad])
    return N


#: a corner within this of 180 deg at the start counts as straight (see :class:`Guard`)
STRAIGHT_DEG = 5.0
#: how far a straight corner may turn reflex
STRAIGHT_SLACK_DEG = 10.0


def _corner_parts(X, Fq, N):
    """Per corner ``(mq, 4)``: the edge vectors ``u`` to the next and ``w`` to the previous
    corner (each a tuple of three ``(mq, 4)`` coordinate arrays), ``|u| |w|`` and
    ``a = n . (u x w)`` (twice the signed area of the corner triangle in the plane of
    ``n``). ``w_i = -u_{i-1}``, so one set of edges does; coordinates kept apart (no
    strided ``(mq, 4, 3)`` temporaries)."""
    nxt, prv = [1, 2, 3, 0], [3, 0, 1, 2]
    P = [X[:, k][Fq] for k in range(3)]
    u = tuple(c[:, nxt] - c for c in P)
    up = tuple(c[:, prv] for c in u)  # u_{i-1} = -w_i
    lu = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    L = lu * lu[:, prv]
    n0, n1, n2 = N[:, 0:1], N[:, 1:2], N[:, 2:3]
    # n . (u x w) = n . (u_prev x u)
    a = (n0 * (up[1] * u[2] - up[2] * u[1]) + n1 * (up[2] * u[0] - up[0] * u[2])
         + n2 * (up[0] * u[1] - up[1] * u[0]))
    w = tuple(-c for c in up)
    return u, w, L, a


def corner_sines(X, Fq, N=None):
    """Signed corner sines ``(mq, 4)`` in the plane of the normals ``N`` (default: the
    diagonal normals at ``X``); a zero-length edge gives 0."""
    N = quad_normals(X, Fq) if N is None else N
    _, _, L, a = _corner_parts(X, Fq, N)
    return np.divide(a, L, out=np.zeros_like(a), where=L > 0)


def _barrier(x, act, hard, weight):
    """``r = weight (act - x) / (x - hard)`` for ``x < act`` and ``dr/dx``; the denominator
    is floored at 5 % of ``act - hard`` (``r`` linear in ``x`` below that)."""
    span = np.maximum(act - hard, 1e-9)
    gap = x - hard
    lo = gap < 0.05 * span
    g = np.where(lo, 0.05 * span, gap)
    r = weight * (act - x) / g
    dr = np.where(lo, -weight / g, -weight * span / g ** 2)
    return r, dr


def edge_ratio_floor(guard: FoldGuard) -> float:
    """The length ratio below which an edge's penalty row is active (above the hard floor)."""
    r = guard.min_edge_ratio
    return r + 0.1 * (1.0 - r) if r > 0 else 0.0


class Guard:
    """The guard of one solve: floors from the start positions ``X0`` (any scale).

    Parameters
    ----------
    X0 : (n, 3) float array, the start positions
    Fq : (mq, 4) int array, the quads
    E : (e, 2) int array, the edges to keep from collapsing
    settings : FoldGuard
    """

    def __init__(self, X0, Fq, E, settings: FoldGuard):
        self.settings = settings.checked()
        self.Fq, self.E = np.asarray(Fq), np.asarray(E)
        self.l0 = np.linalg.norm(X0[self.E[:, 1]] - X0[self.E[:, 0]], axis=1)
        self.N0 = tangent_normals(X0, self.Fq)
        u, w, L, a = _corner_parts(X0, self.Fq, self.N0)
        s0 = np.divide(a, L, out=np.zeros_like(a), where=L > 0)  # corner_sines at the start
        self.s0 = s0
        self.corner_area0 = a
        smin = math.sin(math.radians(settings.min_angle))
        # penalty from min(sin(min_angle), s0 / 2), hard floor at half of it; a corner that
        # starts folded (s0 <= 0) may not get worse
        self.s_act = np.where(s0 > 0, np.minimum(smin, 0.5 * s0), s0)
        self.s_hard = np.where(s0 > 0, 0.5 * self.s_act, s0 - 1e-9)
        # a corner that starts straight (a vertex on a straight side: a boundary cell's) is no
        # fold when it bends a little inwards: it may go STRAIGHT_SLACK_DEG reflex (the quad
        # a slight dart, still simple), else it could not move at all
        cos0 = np.divide(u[0] * w[0] + u[1] * w[1] + u[2] * w[2], L, out=np.zeros_like(L), where=L > 0)
        straight = (np.abs(s0) < math.sin(math.radians(STRAIGHT_DEG))) & (cos0 < 0)
        self.s_act = np.where(straight, -math.sin(math.radians(0.5 * STRAIGHT_SLACK_DEG)), self.s_act)
        self.s_hard = np.where(straight, -math.sin(math.radians(STRAIGHT_SLACK_DEG)), self.s_hard)
        ok = self.l0 > 0
        self.l_hard = np.where(ok, settings.min_edge_ratio * self.l0, -1.0)
        self.l_act = np.where(ok, edge_ratio_floor(settings) * self.l0, -1.0)
        self.weight = float(settings.weight)

    @property
    def enabled(self) -> bool:
        return bool(self.settings.enabled)

    # ------------------------------------------------------------------ hard check
    def violations(self, X, N=None, s_ref=None):
        """``(bad_quads, bad_edges)`` boolean masks of the floors broken at ``X``.

        ``N``: normals to measure the sines in (default: the start normals);
        ``s_ref``: sines of the current accepted iterate: a corner already below its floor
        (by a change of normal) has to keep half of its sine.
        """
        bad_q, bad_e, _, _ = self.check(X, N, s_ref)
        return bad_q, bad_e

    def check(self, X, N=None, s_ref=None, parts=None):
        """As :meth:`violations`, plus the corner sines ``(mq, 4)`` and the edge length
        ratios ``(e,)`` at ``X`` (``parts``: :func:`_corner_parts` at ``X``, if known)."""
        _, _, L, a = _corner_parts(X, self.Fq, self.N0 if N is None else N) if parts is None else parts
        s = np.divide(a, L, out=np.zeros_like(a), where=L > 0)
        floor = self.s_hard
        if s_ref is not None:
            # a corner already below its floor in these planes (the tangent planes turned)
            # may lose half of what it has, never its sign; one that starts folded, a hair
            below = s_ref < self.s_hard
            floor = np.where(below, np.where(s_ref > 0, 0.5 * s_ref, s_ref - 1e-6), self.s_hard)
        bad_q = np.any(s < floor, axis=1)
        le = np.linalg.norm(X[self.E[:, 1]] - X[self.E[:, 0]], axis=1)
        bad_e = le < self.l_hard
        ratio = np.divide(le, self.l0, out=np.ones_like(le), where=self.l0 > 0)
        return bad_q, bad_e, s, ratio

    def assess(self, X, s_ref=None):
        """:meth:`check` and :meth:`rows` at ``X`` in the start normals, from one
        evaluation of the corners: ``((bad_q, bad_e, s, ratio), rows)``."""
        parts = _corner_parts(X, self.Fq, self.N0)
        return self.check(X, self.N0, s_ref, parts), self.rows(X, self.N0, parts)

    def hold(self, X_old, X_new, halvings=10, max_rounds=12):
        """A move ``X_old -> X_new`` that keeps every quad unfolded: the whole move is halved
        (up to ``halvings`` times) while it would fold or collapse a quad; if that is not
        enough, the vertices of the offending quads / edges are held at ``X_old`` (repeated:
        holding a vertex can break a neighbour). ``X_old`` must satisfy the floors.

        Returns ``(X, alpha, held mask, min corner sine, min edge ratio)``: ``alpha`` the
        fraction of the move kept (1: untouched).
        """
        N = self.N0
        s_ref = corner_sines(X_old, self.Fq, N)
        D = X_new - X_old
        alpha = 1.0
        held = np.zeros(len(X_old), bool)
        for _ in range(halvings + 1):
            X = X_old + alpha * D
            bq, be, s, ratio = self.check(X, N, s_ref)
            if not (bq.any() or be.any()):
                return X, alpha, held, float(s.min()) if s.size else 1.0, float(ratio.min()) if ratio.size else 1.0
            alpha *= 0.5
        alpha *= 2.0
        for _ in range(max_rounds):
            idx = np.unique(np.concatenate([self.Fq[bq].ravel(), self.E[be].ravel()]))
            X[idx] = X_old[idx]
            held[idx] = True
            bq, be, s, ratio = self.check(X, N, s_ref)
            if not (bq.any() or be.any()):
                break
        else:  # still broken: nothing moves
            X, held = X_old.copy(), np.ones(len(X_old), bool)
            _, _, s, ratio = self.check(X, N, s_ref)
        return X, alpha, held, float(s.min()) if s.size else 1.0, float(ratio.min()) if ratio.size else 1.0

    # ------------------------------------------------------------------ penalty rows
    def corner_rows(self, X, N, parts=None):
        """Barrier rows ``weight * (s_act - s) / (s - s_hard)`` of the corners below
        ``s_act`` (normals ``N`` frozen; the denominator is floored at 5 % of
        ``s_act - s_hard``, linear beyond), with their exact derivatives."""
        u, w, L, a = _corner_parts(X, self.Fq, N) if parts is None else parts
        Ls = np.where(L > 0, L, 1.0)
        s = a / Ls
        act = (s < self.s_act) & (L > 0)
        f, k = np.nonzero(act)
        if len(f) == 0:
            return Rows(np.zeros(0), np.zeros((0, 3), np.int64), np.zeros((0, 3, 3)))
        n, sk = N[f], s[f, k]
        uu = np.stack([c[f, k] for c in u], axis=-1)
        ww = np.stack([c[f, k] for c in w], axis=-1)
        Lk = Ls[f, k][:, None]
        # exact derivatives of s = n . (u x w) / (|u| |w|)
        gb = cross(ww, n) / Lk - sk[:, None] * uu / np.einsum("ij,ij->i", uu, uu)[:, None]  # d s / d p_{i+1}
        gc = cross(n, uu) / Lk - sk[:, None] * ww / np.einsum("ij,ij->i", ww, ww)[:, None]  # d s / d p_{i-1}
        ga = -(gb + gc)
        vid = np.stack([self.Fq[f, k], self.Fq[f, (k + 1) % 4], self.Fq[f, (k - 1) % 4]], axis=1)
        r, dr = _barrier(sk, self.s_act[f, k], self.s_hard[f, k], self.weight)
        return Rows(r, vid, dr[:, None, None] * np.stack([ga, gb, gc], axis=1))

    def edge_rows(self, X):
        """Barrier rows ``weight * (l_act - l) / (l - l_hard)`` of the edges shorter than
        ``l_act`` (as :meth:`corner_rows`)."""
        d = X[self.E[:, 1]] - X[self.E[:, 0]]
        le = np.linalg.norm(d, axis=1)
        act = np.flatnonzero((le < self.l_act) & (self.l0 > 0))
        if len(act) == 0:
            return Rows(np.zeros(0), np.zeros((0, 2), np.int64), np.zeros((0, 2, 3)))
        t = np.divide(d[act], le[act, None], out=np.zeros_like(d[act]), where=le[act, None] > 0)
        l0 = self.l0[act]
        r, dr = _barrier(le[act] / l0, self.l_act[act] / l0, self.l_hard[act] / l0, self.weight)
        g = (dr / l0)[:, None] * t
        return Rows(r, self.E[act], np.stack([-g, g], axis=1))

    def rows(self, X, N=None, parts=None):
        """All active penalty rows at ``X`` (a list of :class:`Rows`; sines in the planes of
        ``N``, default the start normals; ``parts`` as in :meth:`check`)."""
        if not self.enabled:
            return []
        N = self.N0 if N is None else N
        out = [self.corner_rows(X, N, parts)]
        if self.settings.min_edge_ratio > 0:
            out.append(self.edge_rows(X))
        return [r for r in out if len(r.r)]

    # ------------------------------------------------------------------ report
    def summary(self, X):
        """``(min_edge_ratio, min_corner_sine, min_signed_area_ratio)`` at ``X``: the smallest
        final / start edge length, the smallest corner sine (< 0: a fold) and the smallest
        final / start signed corner-triangle area (each in the tangent plane of the quad's
        start normal)."""
        le = np.linalg.norm(X[self.E[:, 1]] - X[self.E[:, 0]], axis=1)
        ok = self.l0 > 0
        er = float(np.min(le[ok] / self.l0[ok])) if ok.any() else 1.0
        _, _, L, a = _corner_parts(X, self.Fq, self.N0)
        s = np.divide(a, L, out=np.zeros_like(a), where=L > 0)
        pos = self.corner_area0 > 0
        ar = float(np.min(a[pos] / self.corner_area0[pos])) if pos.any() else math.nan
        return er, float(s.min()) if s.size else 1.0, ar
