"""Differential geometry of a parametric surface over arrays (numpy only, no kernel).

- :func:`curvature_from_derivatives`: principal curvatures and directions from the first and
  second derivatives, exact at umbilics (no ``sqrt(H^2 - K)`` cancellation);
- :func:`shape_operator`: the shape operator in the orthonormal frame ``e1 = S_u/|S_u|``;
- :func:`frame_to_uv`: tangent vectors from frame to parameter coordinates;
- :func:`project_newton`: bound-constrained Newton closest point on a B-spline surface.

Used by :class:`pqcad.cad.Surface` and by the umbilic search (:mod:`pqcad.sketch.umbilics`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pqcad.geometry import bspline


def cross(a, b) -> np.ndarray:
    """Row-wise cross product of ``(N, 3)`` arrays (``np.cross`` without its axis handling,
    which costs more than the product on the small batches of a curvature-line tracer)."""
    return np.column_stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]])


@dataclass
class Curvature:
    """Curvature at N parameters. Angles/directions are unit 3D vectors."""

    k1: np.ndarray  # (N,) max principal curvature (signed, k1 >= k2)
    k2: np.ndarray  # (N,) min principal curvature
    d1: np.ndarray  # (N, 3) unit direction of k1
    d2: np.ndarray  # (N, 3) unit direction of k2, d2 = n x d1
    normal: np.ndarray  # (N, 3) unit face normal
    K: np.ndarray  # (N,) Gaussian curvature
    H: np.ndarray  # (N,) mean curvature



def curvature_from_derivatives(d: dict, sign: float = 1.0) -> Curvature:
    """Principal curvatures/directions from ``S_u, S_v, S_uu, S_uv, S_vv`` (numpy, vectorised).

    The shape operator is written in the orthonormal tangent frame ``e1 = S_u/|S_u|``,
    ``e2 = n x e1`` as the symmetric matrix ``[[a, b], [b, c]]``; then
    ``k1,2 = (a + c)/2 +- hypot((a - c)/2, b)`` has no cancellation near umbilics (unlike
    ``sqrt(H^2 - K)``), and ``d1 = cos(t) e1 + sin(t) e2`` with ``t = atan2(2b, a - c)/2``.

    Parameters
    ----------
    d : dict with keys ``Su, Sv, Suu, Suv, Svv`` of shape (N, 3)
    sign : +1 or -1, orientation of the normal relative to ``Su x Sv``
    """
    a, b, c, e1, e2, n, _ = shape_operator(d, sign)
    H = 0.5 * (a + c)
    disc = np.hypot(0.5 * (a - c), b)
    k1, k2 = H + disc, H - disc
    t = 0.5 * np.arctan2(2 * b, a - c)
    d1 = np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2
    d2 = cross(n, d1)
    return Curvature(k1, k2, d1, d2, n, a * c - b * b, H)


def shape_operator(d: dict, sign: float = 1.0):
    """The shape operator in an orthonormal tangent frame.

    Returns
    -------
    a, b, c : (N,) arrays
        The symmetric matrix ``[[a, b], [b, c]]`` of the second fundamental form in the frame.
    e1, e2, n : (N, 3) arrays
        The frame ``e1 = S_u/|S_u|``, ``e2 = n x e1`` and the unit normal.
    T : (N, 2, 2) array
        Columns: ``S_u`` and ``S_v`` in frame coordinates (maps uv vectors to the frame).
    """
    with np.errstate(divide="ignore", invalid="ignore"):  # NaN where the surface degenerates (poles)
        return _shape_operator(d, sign)


def _shape_operator(d: dict, sign: float = 1.0):
    Su, Sv = d["Su"], d["Sv"]
    n = cross(Su, Sv) * sign
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    lu = np.linalg.norm(Su, axis=1)
    e1 = Su / lu[:, None]
    e2 = cross(n, e1)
    T = np.zeros((len(Su), 2, 2))
    T[:, 0, 0] = lu
    T[:, 0, 1] = np.einsum("ij,ij->i", Sv, e1)
    T[:, 1, 1] = np.einsum("ij,ij->i", Sv, e2)
    L = np.einsum("ij,ij->i", d["Suu"], n)
    M = np.einsum("ij,ij->i", d["Suv"], n)
    N = np.einsum("ij,ij->i", d["Svv"], n)
    # S = T^-T II T^-1 with T upper triangular [[p, q], [0, r]]
    p, q, r = T[:, 0, 0], T[:, 0, 1], T[:, 1, 1]
    # T^-1 = [[1/p, -q/(p r)], [0, 1/r]]
    i00, i01, i11 = 1 / p, -q / (p * r), 1 / r
    a = i00 * i00 * L
    b = i00 * (i01 * L + i11 * M)
    c = i01 * i01 * L + 2 * i01 * i11 * M + i11 * i11 * N
    return a, b, c, e1, e2, n, T


def frame_to_uv(T, w) -> np.ndarray:
    """uv vectors ``(N, 2)`` of tangent vectors ``w (N, 2)`` given in frame coordinates."""
    p, q, r = T[:, 0, 0], T[:, 0, 1], T[:, 1, 1]
    dv = w[:, 1] / r
    du = (w[:, 0] - q * dv) / p
    return np.column_stack([du, dv])


def project_newton(data, P, uv, bounds, tol, max_iter=40) -> np.ndarray:
    """Bound-constrained Newton iteration for the foot points of ``P`` on a B-spline surface.

    Minimises ``|S(u, v) - P|^2`` from the start ``uv`` for all points at once. Uses the
    full Hessian where it is positive definite and Gauss-Newton otherwise, keeps ``uv`` in
    ``bounds`` (a coordinate at a bound whose gradient pushes outwards is held there), and
    halves steps that do not decrease the distance.

    Returns
    -------
    uv : (N, 2) array
    """
    uv = np.array(uv, float)
    lo = np.array([bounds[0], bounds[2]])
    hi = np.array([bounds[1], bounds[3]])
    uv = np.clip(uv, lo, hi)
    act = np.arange(len(P))
    for _ in range(max_iter):
        if act.size == 0:
            break
        x = uv[act]
        p = P[act]
        d = bspline.evaluate(data, x[:, 0], x[:, 1], 2)
        r = d["S"] - p
        Su, Sv = d["Su"], d["Sv"]
        g = np.column_stack([np.einsum("ij,ij->i", Su, r), np.einsum("ij,ij->i", Sv, r)])
        a = np.einsum("ij,ij->i", Su, Su)
        b = np.einsum("ij,ij->i", Su, Sv)
        c = np.einsum("ij,ij->i", Sv, Sv)
        ah = a + np.einsum("ij,ij->i", d["Suu"], r)
        bh = b + np.einsum("ij,ij->i", d["Suv"], r)
        ch = c + np.einsum("ij,ij->i", d["Svv"], r)
        pd = (ah > 0) & (ah * ch - bh * bh > 1e-12 * a * c)
        A = np.where(pd, ah, a)
        B = np.where(pd, bh, b)
        C = np.where(pd, ch, c)
        # active bounds: hold a coordinate whose descent direction leaves the domain
        fix_u = ((x[:, 0] <= lo[0]) & (g[:, 0] > 0)) | ((x[:, 0] >= hi[0]) & (g[:, 0] < 0))
        fix_v = ((x[:, 1] <= lo[1]) & (g[:, 1] > 0)) | ((x[:, 1] >= hi[1]) & (g[:, 1] < 0))
        det = A * C - B * B
        du = np.where(det != 0, (C * g[:, 0] - B * g[:, 1]) / np.where(det != 0, det, 1), 0.0)
        dv = np.where(det != 0, (A * g[:, 1] - B * g[:, 0]) / np.where(det != 0, det, 1), 0.0)
        only_v = fix_u & ~fix_v
        only_u = fix_v & ~fix_u
        Asafe = np.where(A > 0, A, np.inf)
        Csafe = np.where(C > 0, C, np.inf)
        du = np.where(only_v, 0.0, np.where(only_u, g[:, 0] / Asafe, du))
        dv = np.where(only_u, 0.0, np.where(only_v, g[:, 1] / Csafe, dv))
        both = fix_u & fix_v
        du[both] = 0.0
        dv[both] = 0.0
        step = np.column_stack([du, dv])
        new = np.clip(x - step, lo, hi)
        moved = new - x
        step3d = np.sqrt(np.maximum(a * moved[:, 0] ** 2 + 2 * b * moved[:, 0] * moved[:, 1]
                                    + c * moved[:, 1] ** 2, 0.0))
        done = step3d <= tol  # converged: take the last tiny step, no line search
        ls = np.flatnonzero(~done)
        if ls.size:
            f0 = np.einsum("ij,ij->i", r[ls], r[ls])
            slack = np.maximum(tol * tol, 1e-12 * f0)  # round-off in |S - P|^2
            lam = np.ones(ls.size)
            chk = np.arange(ls.size)  # the trial points still to be checked
            for _ls in range(8):  # backtracking, re-evaluating only the points that got worse
                t = new[ls[chk]]
                rn = bspline.evaluate(data, t[:, 0], t[:, 1], 0)["S"] - p[ls[chk]]
                worse = np.einsum("ij,ij->i", rn, rn) > f0[chk] + slack[chk]
                chk = chk[worse]
                if chk.size == 0:
                    break
                lam[chk] *= 0.5
                k = ls[chk]
                new[k] = np.clip(x[k] - lam[chk, None] * step[k], lo, hi)
        uv[act] = new
        act = act[~done]
    return uv
