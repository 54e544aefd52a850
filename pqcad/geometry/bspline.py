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
from functools import lru_cache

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
    return np.minimum(np.maximum(span, degree), n - 1)  # np.clip costs ~20 us a call in overhead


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


def span_polynomials(knots, degree) -> tuple:
    """Every non-zero basis function of every knot span as a polynomial, for fast evaluation.

    On span ``i`` (``knots[i] <= t < knots[i+1]``, length ``h``) basis function ``i - p + j``
    is ``sum_m C[i, j, m] x^m`` with ``x = (t - c) / h`` in [-1/2, 1/2], ``c`` the span's
    middle: the exact Taylor expansion there (the derivatives of :func:`basis_derivatives`),
    scaled by ``h^m`` (about the middle, not an end: smaller round-off).

    Returns
    -------
    C : (len(knots) - 1, degree + 1, degree + 1) array (zero on empty spans)
    centre : (len(knots) - 1,) array, the spans' middles
    inv_h : (len(knots) - 1,) array, 1 / span length (0 on empty spans)
    """
    knots = np.asarray(knots, float)
    p = int(degree)
    h = np.diff(knots)
    spans = np.flatnonzero(h > 0)
    spans = spans[(spans >= p) & (spans <= len(knots) - p - 2)]
    C = np.zeros((len(h), p + 1, p + 1))
    if spans.size:
        mid = 0.5 * (knots[spans] + knots[spans + 1])
        D = basis_derivatives(knots, p, spans, mid, p)  # (s, p+1 derivatives, p+1 functions)
        fact = np.cumprod(np.r_[1.0, np.arange(1, p + 1)])
        scale = h[spans][:, None] ** np.arange(p + 1)[None, :] / fact[None, :]  # (s, m)
        C[spans] = np.transpose(D, (0, 2, 1)) * scale[:, None, :]
    inv_h = np.divide(1.0, h, out=np.zeros_like(h), where=h > 0)
    return C, 0.5 * (knots[:-1] + knots[1:]), inv_h


def _span_polynomials(data: BSplineSurfaceData, axis: int) -> tuple:
    """:func:`span_polynomials` of the u (0) or v (1) knots of ``data``, cached on it."""
    key = "_poly_u" if axis == 0 else "_poly_v"
    cached = data.__dict__.get(key)
    if cached is None:
        cached = span_polynomials(data.uknots if axis == 0 else data.vknots, data.udeg if axis == 0 else data.vdeg)
        object.__setattr__(data, key, cached)
    return cached


def basis_from_polynomials(poly, degree, span, t, nd):
    """The same as :func:`basis_derivatives`, from the span polynomials ``poly``
    (:func:`span_polynomials`): a few array operations instead of de Boor's loops.

    Returns
    -------
    ders : (N, nd + 1, degree + 1) array
    """
    C, centre, inv_h = poly
    p = int(degree)
    ih = inv_h[span]
    x = (np.asarray(t, float) - centre[span]) * ih
    K = min(nd, p) + 1
    # X[:, k, m] = d^k/dx^k x^m = m!/(m-k)! x^(m-k): the powers once, times the falling factorials
    xp = np.ones((len(x), p + 1))
    for m in range(1, p + 1):
        xp[:, m] = xp[:, m - 1] * x
    X = np.zeros((len(x), K, p + 1))
    for k in range(K):
        X[:, k, k:] = xp[:, :p + 1 - k] * _falling(p, k)[k:]
    ders = np.zeros((len(x), nd + 1, p + 1))
    ders[:, :K, :] = np.einsum("nkm,njm->nkj", X, C[span]) * (ih[:, None] ** np.arange(K))[:, :, None]
    return ders


@lru_cache(maxsize=None)
def _falling(p, k):
    """``m! / (m - k)!`` for ``m = 0..p`` (0 where ``m < k``), cached (read-only: exact small
    integers, computed once per degree and order instead of at every evaluation)."""
    m = np.arange(p + 1)
    out = np.ones(p + 1)
    for i in range(k):
        out = out * np.maximum(m - i, 0)
    out.flags.writeable = False
    return out


_FEW = 64  # up to this many points, :func:`evaluate` contracts all derivative orders in one go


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
    u = np.minimum(np.maximum(u, u0), u1)  # as np.clip, without its per-call overhead
    v = np.minimum(np.maximum(v, v0), v1)
    p, q = data.udeg, data.vdeg
    su = find_span(data.uknots, p, u)
    sv = find_span(data.vknots, q, v)
    Nu = basis_from_polynomials(_span_polynomials(data, 0), p, su, u, nd)  # (N, nd+1, p+1)
    Nv = basis_from_polynomials(_span_polynomials(data, 1), q, sv, v, nd)
    iu = su[:, None] - p + np.arange(p + 1)[None, :]  # (N, p+1)
    iv = sv[:, None] - q + np.arange(q + 1)[None, :]
    Pw = data.homogeneous
    nv = Pw.shape[1]
    C = Pw.reshape(-1, Pw.shape[2])[iu[:, :, None] * nv + iv[:, None, :]]  # (N, p+1, q+1, d)
    # local coordinates: the first pole of each point's patch as origin (the basis derivatives
    # sum to zero, so derivatives are unchanged and lose no digits to the model's offset)
    rational = data.weights is not None
    if rational:
        ref = C[:, 0, 0, :3] / C[:, 0, 0, 3:4]
        C = np.concatenate([C[..., :3] - ref[:, None, None, :] * C[..., 3:4], C[..., 3:4]], axis=-1)
    else:
        ref = C[:, 0, 0, :].copy()
        C = C - ref[:, None, None, :]

    orders = [(0, 0)]
    if nd >= 1:
        orders += [(1, 0), (0, 1)]
    if nd >= 2:
        orders += [(2, 0), (1, 1), (0, 2)]
    if len(u) <= _FEW:  # a few points (a tracer's step): two contractions for every order at once
        R = np.einsum("nlj,nijd->nlid", Nv, C)
        Ak = np.einsum("nki,nlid->nkld", Nu, R)
        A = {(k, l): Ak[:, k, l] for k, l in orders}
    else:
        rows = {}  # contraction over v first, shared by every u-derivative order
        A = {}
        for k, l in orders:
            if l not in rows:
                rows[l] = np.einsum("nj,nijd->nid", Nv[:, l, :], C)
            A[(k, l)] = np.einsum("ni,nid->nd", Nu[:, k, :], rows[l])
    names = {(0, 0): "S", (1, 0): "Su", (0, 1): "Sv", (2, 0): "Suu", (1, 1): "Suv", (0, 2): "Svv"}
    if not rational:
        out = {names[kl]: val for kl, val in A.items()}
        out["S"] = out["S"] + ref
        return out
    # rational: quotient rule on homogeneous derivatives (Piegl-Tiller A4.4)
    w = {kl: val[:, 3:4] for kl, val in A.items()}
    a = {kl: val[:, :3] for kl, val in A.items()}
    out = {}
    w0 = w[(0, 0)]
    S = a[(0, 0)] / w0  # local: S - ref
    out["S"] = S + ref
    if nd >= 1:
        Su = (a[(1, 0)] - w[(1, 0)] * S) / w0
        Sv = (a[(0, 1)] - w[(0, 1)] * S) / w0
        out["Su"], out["Sv"] = Su, Sv
    if nd >= 2:
        out["Suu"] = (a[(2, 0)] - 2 * w[(1, 0)] * Su - w[(2, 0)] * S) / w0
        out["Suv"] = (a[(1, 1)] - w[(1, 0)] * Sv - w[(0, 1)] * Su - w[(1, 1)] * S) / w0
        out["Svv"] = (a[(0, 2)] - 2 * w[(0, 1)] * Sv - w[(0, 2)] * S) / w0
    return out


@dataclass(frozen=True)
class BSplineCurveData:
    """Plain-array description of a (rational) B-spline curve, e.g. an edge's pcurve in a
    face's parameter plane (``poles (k, 2)``)."""

    degree: int
    knots: np.ndarray
    poles: np.ndarray  # (k, dim)
    weights: np.ndarray | None = None

    @property
    def domain(self) -> tuple[float, float]:
        return float(self.knots[self.degree]), float(self.knots[-self.degree - 1])


def curve_evaluate(c: BSplineCurveData, t, nd: int = 0) -> list:
    """Points and derivatives of a B-spline curve at parameters ``t (N,)`` (clamped to its
    domain): ``[C, C', C'']`` up to ``nd`` (each ``(N, dim)``); rational curves by the
    quotient rule."""
    t = np.atleast_1d(np.asarray(t, float)).ravel()
    t0, t1 = c.domain
    t = np.minimum(np.maximum(t, t0), t1)
    p = c.degree
    span = find_span(c.knots, p, t)
    N = basis_derivatives(c.knots, p, span, t, nd)  # (N, nd + 1, p + 1)
    idx = span[:, None] - p + np.arange(p + 1)[None, :]
    P = c.poles if c.weights is None else np.concatenate([c.poles * c.weights[:, None], c.weights[:, None]], 1)
    A = [np.einsum("ni,nid->nd", N[:, k, :], P[idx]) for k in range(nd + 1)]
    if c.weights is None:
        return A
    w, a = [x[:, -1:] for x in A], [x[:, :-1] for x in A]
    out = [a[0] / w[0]]
    if nd >= 1:
        out.append((a[1] - w[1] * out[0]) / w[0])
    if nd >= 2:
        out.append((a[2] - 2 * w[1] * out[1] - w[2] * out[0]) / w[0])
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


_MIN_NODES = 64  # quadrature nodes along each direction of a patch at least (a single-span patch)


def _gauss_nodes(knots, t0: float, t1: float, n: int) -> tuple:
    """Gauss-Legendre nodes and weights, ``n`` per knot span inside ``[t0, t1]``: ``(x (M,), w (M,))``."""
    k = np.unique(np.asarray(knots, float))
    b = np.concatenate([[t0], k[(k > t0) & (k < t1)], [t1]])
    b = b[np.concatenate([[True], np.diff(b) > 0])]
    g, gw = np.polynomial.legendre.leggauss(n)
    a, h = b[:-1], np.diff(b)
    x = (a[:, None] + 0.5 * h[:, None] * (g[None, :] + 1.0)).ravel()
    w = (0.5 * h[:, None] * gw[None, :]).ravel()
    return x, w


def patch_area(data: BSplineSurfaceData, bounds, n: int | None = None, chunk: int = 65536) -> float:
    """Area of the parameter rectangle ``bounds = (u0, u1, v0, v1)`` of a B-spline surface.

    Gauss-Legendre quadrature of ``|S_u x S_v|`` on every knot span (``n`` nodes per span
    and direction; default degree + 3, 2 degree + 8 on a rational surface, and at least 64
    along each direction in all): the integrand is smooth on a span, so the rule
    converges fast (see the kernel tests: against OpenCascade and closed forms; an
    untrimmed propeller blade of 526 x 13 poles in under a second).

    Parameters
    ----------
    data : BSplineSurfaceData
    bounds : (4,) floats: ``u0, u1, v0, v1``
    n : int, optional: nodes per span and direction
    chunk : int: points evaluated at once

    Returns
    -------
    float
    """
    u0, u1, v0, v1 = (float(x) for x in bounds)
    def nodes(knots, deg, t0, t1):
        if n:
            return n
        k = np.unique(knots)
        spans = 1 + int(np.count_nonzero((k > t0) & (k < t1)))
        return max(2 * deg + 8 if data.rational else deg + 3, -(-_MIN_NODES // spans))

    xu, wu = _gauss_nodes(data.uknots, u0, u1, nodes(data.uknots, data.udeg, u0, u1))
    xv, wv = _gauss_nodes(data.vknots, v0, v1, nodes(data.vknots, data.vdeg, v0, v1))
    U = np.repeat(xu, len(xv))
    V = np.tile(xv, len(xu))
    W = np.repeat(wu, len(xv)) * np.tile(wv, len(xu))
    total = 0.0
    for s in range(0, len(U), chunk):
        d = evaluate(data, U[s:s + chunk], V[s:s + chunk], 1)
        a, b = d["Su"], d["Sv"]
        c = np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                      a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)
        total += float(np.sqrt(np.einsum("ij,ij->i", c, c)) @ W[s:s + chunk])
    return total
