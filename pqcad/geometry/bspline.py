"""Vectorised B-spline / NURBS surface evaluation in numpy.

OpenCascade evaluates one point per Python call (~1 us plus ~3 us to copy the result into
numpy); pqcad's inner loops (LPC integration, closest points, relaxation) evaluate
thousands of points at once, so the same B-spline is evaluated here with de Boor's basis
functions over whole arrays of parameters. The kernel layer (:mod:`pqcad.cad`) extracts the
poles, knots and weights once per surface; the tests check this module against OCP to 1e-12.

Conventions: ``poles`` is ``(nu, nv, 3)``, ``weights`` ``(nu, nv)`` or ``None`` (non-rational),
``uknots``/``vknots`` are flat (multiplicities expanded) clamped knot vectors of length
``nu + udeg + 1`` / ``nv + vdeg + 1``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BSplineSurfaceData:
    """Plain-array description of a (rational) B-spline surface."""

    udeg: int
    vdeg: int
    uknots: np.ndarray
    vknots: np.ndarray
    poles: np.ndarray
    weights: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        """Number of poles in u and v."""
        return self.poles.shape[0], self.poles.shape[1]

    @property
    def domain(self) -> tuple[float, float, float, float]:
        """Parameter domain ``(u0, u1, v0, v1)``."""
        p, q = self.udeg, self.vdeg
        return (float(self.uknots[p]), float(self.uknots[-p - 1]),
                float(self.vknots[q]), float(self.vknots[-q - 1]))

    @property
    def rational(self) -> bool:
        return self.weights is not None

    @property
    def homogeneous(self) -> np.ndarray:
        """Poles in homogeneous form ``(nu, nv, 4)`` (``(nu, nv, 3)`` if non-rational), cached."""
        cached = self.__dict__.get("_homogeneous")
        if cached is None:
            if self.weights is None:
                cached = np.ascontiguousarray(self.poles, float)
            else:
                w = self.weights[..., None]
                cached = np.concatenate([self.poles * w, w], axis=-1)
            object.__setattr__(self, "_homogeneous", cached)
        return cached


def find_span(knots, degree, t):
    """Knot span index ``i`` with ``knots[i] <= t < knots[i+1]`` for every ``t`` (vectorised).

    The last parameter value belongs to the last non-empty span (clamped knots).
    """
    knots = np.asarray(knots, float)
    n = len(knots) - degree - 1  # number of basis functions
    span = np.searchsorted(knots, t, side="right") - 1
    return np.clip(span, degree, n - 1)


def basis_derivatives(knots, degree, span, t, nd):
    """Non-zero B-spline basis functions and their derivatives (Piegl-Tiller A2.3).

    Parameters
    ----------
    knots : (k,) array
    degree : int
    span : (N,) int array from :func:`find_span`
    t : (N,) array of parameters
    nd : int, highest derivative wanted

    Returns
    -------
    ders : (N, nd + 1, degree + 1) array
        ``ders[:, k, j]`` is the k-th derivative of basis function ``span - degree + j``.
    """
    t = np.asarray(t, float)
    N = t.shape[0]
    p = degree
    ndu = np.zeros((N, p + 1, p + 1))
    left = np.zeros((N, p + 1))
    right = np.zeros((N, p + 1))
    ndu[:, 0, 0] = 1.0
    for j in range(1, p + 1):
        left[:, j] = t - knots[span + 1 - j]
        right[:, j] = knots[span + j] - t
        saved = np.zeros(N)
        for r in range(j):
            ndu[:, j, r] = right[:, r + 1] + left[:, j - r]
            denom = ndu[:, j, r]
            temp = np.divide(ndu[:, r, j - 1], denom, out=np.zeros(N), where=denom != 0)
            ndu[:, r, j] = saved + right[:, r + 1] * temp
            saved = left[:, j - r] * temp
        ndu[:, j, j] = saved
    ders = np.zeros((N, nd + 1, p + 1))
    ders[:, 0, :] = ndu[:, :, p]
    nd_eff = min(nd, p)
    for r in range(p + 1):
        a = np.zeros((2, N, p + 1))
        a[0, :, 0] = 1.0
        s1, s2 = 0, 1
        for k in range(1, nd_eff + 1):
            d = np.zeros(N)
            rk, pk = r - k, p - k
            if r >= k:
                den = ndu[:, pk + 1, rk]
                a[s2, :, 0] = np.divide(a[s1, :, 0], den, out=np.zeros(N), where=den != 0)
                d = a[s2, :, 0] * ndu[:, rk, pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = k - 1 if r - 1 <= pk else p - r
            for j in range(j1, j2 + 1):
                den = ndu[:, pk + 1, rk + j]
                a[s2, :, j] = np.divide(a[s1, :, j] - a[s1, :, j - 1], den, out=np.zeros(N),
                                        where=den != 0)
                d = d + a[s2, :, j] * ndu[:, rk + j, pk]
            if r <= pk:
                den = ndu[:, pk + 1, r]
                a[s2, :, k] = np.divide(-a[s1, :, k - 1], den, out=np.zeros(N), where=den != 0)
                d = d + a[s2, :, k] * ndu[:, r, pk]
            ders[:, k, r] = d
            s1, s2 = s2, s1
    fac = p
    for k in range(1, nd_eff + 1):
        ders[:, k, :] *= fac
        fac *= p - k
    return ders


def evaluate(data: BSplineSurfaceData, u, v, nd: int = 0):
    """Points and partial derivatives of a B-spline surface at arrays of parameters.

    Parameters
    ----------
    data : BSplineSurfaceData
    u, v : (N,) arrays of parameters (clamped to the domain)
    nd : int, 0, 1 or 2: highest total derivative order

    Returns
    -------
    dict
        ``"S"`` (N,3); with nd >= 1 also ``"Su"``, ``"Sv"``; with nd >= 2 ``"Suu"``,
        ``"Suv"``, ``"Svv"``.
    """
    u = np.atleast_1d(np.asarray(u, float)).ravel()
    v = np.atleast_1d(np.asarray(v, float)).ravel()
    u0, u1, v0, v1 = data.domain
    u = np.clip(u, u0, u1)
    v = np.clip(v, v0, v1)
    p, q = data.udeg, data.vdeg
    su = find_span(data.uknots, p, u)
    sv = find_span(data.vknots, q, v)
    Nu = basis_derivatives(data.uknots, p, su, u, nd)  # (N, nd+1, p+1)
    Nv = basis_derivatives(data.vknots, q, sv, v, nd)
    iu = su[:, None] - p + np.arange(p + 1)[None, :]  # (N, p+1)
    iv = sv[:, None] - q + np.arange(q + 1)[None, :]
    Pw = data.homogeneous
    nv = Pw.shape[1]
    C = Pw.reshape(-1, Pw.shape[2])[iu[:, :, None] * nv + iv[:, None, :]]  # (N, p+1, q+1, d)

    orders = [(0, 0)]
    if nd >= 1:
        orders += [(1, 0), (0, 1)]
    if nd >= 2:
        orders += [(2, 0), (1, 1), (0, 2)]
    rows = {}  # contraction over v first, shared by every u-derivative order
    A = {}
    for k, l in orders:
        if l not in rows:
            rows[l] = np.einsum("nj,nijd->nid", Nv[:, l, :], C)
        A[(k, l)] = np.einsum("ni,nid->nd", Nu[:, k, :], rows[l])
    names = {(0, 0): "S", (1, 0): "Su", (0, 1): "Sv", (2, 0): "Suu", (1, 1): "Suv", (0, 2): "Svv"}
    if data.weights is None:
        return {names[kl]: val for kl, val in A.items()}
    # rational: quotient rule on homogeneous derivatives (Piegl-Tiller A4.4)
    w = {kl: val[:, 3:4] for kl, val in A.items()}
    a = {kl: val[:, :3] for kl, val in A.items()}
    out = {}
    w0 = w[(0, 0)]
    S = a[(0, 0)] / w0
    out["S"] = S
    if nd >= 1:
        Su = (a[(1, 0)] - w[(1, 0)] * S) / w0
        Sv = (a[(0, 1)] - w[(0, 1)] * S) / w0
        out["Su"], out["Sv"] = Su, Sv
    if nd >= 2:
        out["Suu"] = (a[(2, 0)] - 2 * w[(1, 0)] * Su - w[(2, 0)] * S) / w0
        out["Suv"] = (a[(1, 1)] - w[(1, 0)] * Sv - w[(0, 1)] * Su - w[(1, 1)] * S) / w0
        out["Svv"] = (a[(0, 2)] - 2 * w[(0, 1)] * Sv - w[(0, 2)] * S) / w0
    return out


def collocation_matrix(knots, degree, t):
    """Dense matrix ``B[i, j] = N_j(t_i)`` of B-spline basis values (for fitting)."""
    t = np.asarray(t, float)
    n = len(knots) - degree - 1
    span = find_span(knots, degree, t)
    vals = basis_derivatives(np.asarray(knots, float), degree, span, t, 0)[:, 0, :]
    B = np.zeros((len(t), n))
    cols = span[:, None] - degree + np.arange(degree + 1)[None, :]
    np.put_along_axis(B, cols, vals, axis=1)
    return B


def greville(knots, degree):
    """Greville abscissae: where poles of a linear function sit (exact linear precision)."""
    knots = np.asarray(knots, float)
    n = len(knots) - degree - 1
    return np.array([knots[i + 1:i + degree + 1].mean() for i in range(n)])


def clamped_uniform_knots(n_poles, degree, t0=0.0, t1=1.0):
    """Flat clamped knot vector with uniform interior knots over ``[t0, t1]``."""
    n_int = n_poles - degree - 1
    if n_int < 0:
        raise ValueError("need at least degree + 1 poles")
    inner = np.linspace(t0, t1, n_int + 2)
    return np.concatenate([np.full(degree, t0), inner, np.full(degree, t1)])
