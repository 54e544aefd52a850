"""Projection sweeps: a cheap first-order pre-phase of the fast planariser.

One sweep closes every quad's diagonal gap at once and averages the moves at the shared
vertices (a Jacobi step of the local/global scheme of ShapeUp and guided projection, with
the identity as the global system): for a quad ``p0 p1 p2 p3`` with diagonals
``d1 = p2 - p0`` and ``d2 = p3 - p1``, ``n = d1 x d2 / |d1 x d2|`` and the signed gap
``s = n . (p1 - p0)``, the corners move by ``+s/2 n`` (``p0``, ``p2``) and ``-s/2 n``
(``p1``, ``p3``), which makes the diagonals meet: the quad planar. A vertex moves by
``omega`` times the mean of its quads' moves.

Sweeps remove the high-frequency non-planarity (noise, the bulk of a scanned or perturbed
mesh's) at a few array operations per sweep; the slowly varying rest is what the
Gauss-Newton steps of :mod:`pqcad.planarize.fast` are for. They move vertices along the
quad normals only, which on a design surface trades distance to the surface for
planarity; the fast planariser therefore runs them only when there is no design surface
(see :func:`presweep`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


_SIGN = np.array([1.0, -1.0, 1.0, -1.0])


@dataclass(frozen=True)
class SweepOptions:
    """Settings of :func:`presweep`.

    Attributes
    ----------
    max_sweeps : int: at most this many sweeps (0: none)
    omega : float in (0, 2): over-relaxation of the averaged moves
    stall : float in (0, 1): stop when ``stall_every`` sweeps lower the max gap by less than this
        share (5 %: on 100,000 noisy quads the sweeps then take the gap to about 3e-3 and one
        Gauss-Newton step reaches 1e-3, where at 15 % two were needed: 1.62 s against 1.90 s)
    stall_every : int
    finish : int: past a stall, sweeps go on when their rate says the target is at most this
        many sweeps away
    """

    max_sweeps: int = 60
    omega: float = 1.6
    stall: float = 0.05
    stall_every: int = 4
    finish: int = 12


def diagonal_gaps(X, Fq):
    """Signed diagonal gaps of quads.

    Parameters
    ----------
    X : (n, 3) float
    Fq : (m, 4) int

    Returns
    -------
    s : (m,) float: signed distance between the diagonal lines along ``N``
    N : (m, 3) float: unit normal of the diagonals (zero for a quad with parallel diagonals)
    planarity : (m,) float: ``|s|`` over the mean diagonal length (the diagonal planarity)
    """
    X = np.asarray(X, float)
    # one (m,) array per corner and coordinate: no strided (m, 4, 3) temporaries
    C = [[X[:, c][Fq[:, k]] for c in range(3)] for k in range(4)]
    d1 = [C[2][c] - C[0][c] for c in range(3)]
    d2 = [C[3][c] - C[1][c] for c in range(3)]
    cr = [d1[1] * d2[2] - d1[2] * d2[1], d1[2] * d2[0] - d1[0] * d2[2], d1[0] * d2[1] - d1[1] * d2[0]]
    nc = np.sqrt(cr[0] ** 2 + cr[1] ** 2 + cr[2] ** 2)
    inv = np.divide(1.0, nc, out=np.zeros_like(nc), where=nc > 0)
    N = np.column_stack([c * inv for c in cr])
    s = sum(N[:, c] * (C[1][c] - C[0][c]) for c in range(3))
    mean_diag = 0.5 * (np.sqrt(sum(x * x for x in d1)) + np.sqrt(sum(x * x for x in d2)))
    return s, N, np.abs(s) / np.where(mean_diag > 0, mean_diag, 1.0)


def sweep_operator(Fq, free, n):
    """The sparse operator of one sweep's averaging.

    Parameters
    ----------
    Fq : (m, 4) int
    free : (n,) float: 1 where a vertex may move, 0 where it is held
    n : int: number of vertices

    Returns
    -------
    B : (n, m) scipy.sparse.csr_matrix: ``B @ (s/2 N)`` (``(m, 3)``) is the mean of each
        vertex's quad moves (zero where held); entry ``(Fq[f, k], f)`` is ``+-1 / valence``
    """
    import scipy.sparse as sp

    m = len(Fq)
    idx = Fq.ravel()
    val = np.bincount(idx, minlength=n).astype(float)
    scale = free / np.maximum(val, 1.0)
    data = np.tile(_SIGN, m) * scale[idx]
    return sp.csr_matrix((data, (idx, np.repeat(np.arange(m), 4))), shape=(n, m))


def presweep(X, Fq, free, target, options: SweepOptions | None = None, ratio=None):
    """Sweep ``X`` until its max diagonal planarity (times ``ratio``) is at most ``target`` or stalls.

    Parameters
    ----------
    X : (n, 3) float: start positions (not modified)
    Fq : (m, 4) int: the quads
    free : (n,) float: 1 where a vertex may move, 0 where it is held
    target : float: stop once the max diagonal planarity is at most this
    options : SweepOptions, optional
    ratio : (m,) float, optional: per quad, the run's measure over the diagonal planarity (the
        relative planarity's, at the start): the sweeps then stop on that measure's estimate

    Returns
    -------
    Y : (n, 3) float: the swept positions
    sweeps : int: sweeps done
    history : list of float: the max diagonal planarity (times ``ratio``) before each sweep and at the end
    """
    o = options if options is not None else SweepOptions()
    Y = np.array(X, dtype=float, copy=True)
    B = sweep_operator(Fq, np.asarray(free, float), len(Y)) * o.omega
    w = 1.0 if ratio is None else np.asarray(ratio, float)
    s, N, pl = diagonal_gaps(Y, Fq)
    hist = [float((pl * w).max(initial=0.0))]
    k = 0
    while k < o.max_sweeps and hist[-1] > target:
        Y += B @ ((0.5 * s)[:, None] * N)
        s, N, pl = diagonal_gaps(Y, Fq)
        hist.append(float((pl * w).max(initial=0.0)))
        k += 1
        if k >= o.stall_every and hist[-1] > (1.0 - o.stall) * hist[-1 - o.stall_every] \
                and not _finishing(hist, target, o):
            break
    return Y, k, hist


def _finishing(hist, target, o):
    """Slow sweeps go on when their last rate says they reach ``target`` within
    ``o.finish`` more: a few array operations each, against a Gauss-Newton step."""
    q = (hist[-1] / hist[-1 - o.stall_every]) ** (1.0 / o.stall_every) if hist[-1 - o.stall_every] > 0 else 1.0
    if not (0.0 < q < 1.0) or not (target > 0.0):
        return False
    return math.log(target / hist[-1]) / math.log(q) <= o.finish
