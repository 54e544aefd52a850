"""ShapeUp-style local/global planarisation: the common baseline for :mod:`pqcad.planarize.dr`.

Bouaziz, Deuss, Schwartzburg, Weise, Pauly, "Shape-Up: Shaping Discrete Geometry with
Projections" (SGP 2012), with only the planarity constraint and unit weights:

local step
    every quad's four vertices are projected orthogonally onto the quad's best-fit
    (least-squares) plane, found by an SVD of the centred corner positions; this gives
    four "face copies" of each corner.
global step
    every free vertex moves to the average of its face copies (the least-squares
    solution of the unweighted global step); vertices in no quad keep their position and
    fixed vertices are held exactly.

Repeated until the largest relative planarity (``kind="relative"``) or absolute planarity
(``kind="absolute"``) of the quads is ``<= tolerance``, the largest vertex move of an
iteration is below ``residual`` or ``max_iter`` iterations ran. Non-quad faces are ignored
(reported). The result is a :class:`pqcad.planarize.dr.DRResult` with the same fields and
log columns (``residual`` = sum of vertex moves of the iteration, like eq. 4.33).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from pqcad.errors import InputError
from pqcad.planarize.dr import (DROptions, DRResult, PlanarityMonitor, QuadEval, checked_int, checked_number,
                                prepare_mesh, returned_iterate, scatter_add, target_value, with_diagonal, write_log_csv)

__all__ = ["ShapeUpOptions", "project_quads", "shapeup"]


def project_quads(V, Fq):
    """Local step: each quad's corners projected onto its best-fit plane.

    Parameters
    ----------
    V : (n, 3) float array
    Fq : (q, 4) int array

    Returns
    -------
    Q : (q, 4, 3) float64
        Projected corner positions (the face copies).
    """
    P = np.asarray(V, dtype=np.float64)[Fq]
    c = P.mean(axis=1, keepdims=True)
    X = P - c
    _, _, vt = np.linalg.svd(X, full_matrices=False)
    nrm = vt[:, -1, :]
    h = np.einsum("qki,qi->qk", X, nrm)
    return P - h[..., None] * nrm[:, None, :]


@dataclass
class ShapeUpOptions:
    """Settings of :func:`shapeup`.

    Attributes
    ----------
    max_iter : int >= 0
    residual : float >= 0
        Stop when the sum of vertex moves of an iteration drops below this (0 = off).
    continuity : bool
        Compute the continuity log columns.
    watch : :class:`pqcad.planarize.deviation.DeviationWatch`, optional
        The deviation limit as a stopping rule, as in :class:`pqcad.planarize.dr.DROptions`.
    """

    max_iter: int = 10000
    residual: float = 0.0
    continuity: bool = True
    watch: object = None

    merged = classmethod(DROptions.merged.__func__)

    def checked(self) -> "ShapeUpOptions":
        return replace(self, max_iter=checked_int(self.max_iter, "max_iter"), residual=checked_number(self.residual, "residual", lo=0.0))


@np.errstate(over="ignore", invalid="ignore")
def shapeup(V, F, tolerance, kind="relative", fixed=None, options: ShapeUpOptions | None = None,
            log=None, progress=None, **settings):
    """Planarise the quads with local (plane projection) / global (averaging) steps.

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, k) int array
    tolerance : float > 0
        Target max rp (``kind="relative"``), max ap (``kind="absolute"``, model units) or
        max diagonal planarity (``kind="diagonal"``).
    kind : {"relative", "absolute", "diagonal"}
    fixed : (n,) bool mask or int indices, optional
        Vertices held exactly.
    options : ShapeUpOptions, optional
    log : path, optional
        Write the per-iteration CSV log (same columns as :func:`pqcad.planarize.dr.relax`).
    progress : callable(row), optional
        Called after every iteration; returning ``False`` aborts.
    **settings
        :class:`ShapeUpOptions` fields by keyword (``max_iter``, ``residual``, ``continuity``).

    Returns
    -------
    DRResult
        ``reason`` is ``"tolerance"``, ``"residual"``, ``"cycles"`` (iteration limit),
        ``"aborted"`` or ``"diverged"``.

    Raises
    ------
    InputError
        Same checks as :func:`pqcad.planarize.dr.relax`.
    """
    t0 = time.perf_counter()
    o = ShapeUpOptions.merged(options, settings)
    V, F, quads, ignored, fx, tol = prepare_mesh(V, F, tolerance, kind, fixed)
    o = o.checked()
    Fq = F[quads][:, :4]
    n = len(V)
    ev = QuadEval(Fq, n)
    mon = PlanarityMonitor(V.copy(), F, quads, continuity=o.continuity)
    rp, ap, _ = ev(V, forces=False)
    rows = [with_diagonal(mon.row(V, 0, math.nan, math.nan, rp, ap), kind, V, Fq)]
    in_quad = np.zeros(n, dtype=bool)
    in_quad[Fq.ravel()] = True
    if np.all(fx[in_quad]) and target_value(kind, rows[0]) > tol:
        raise InputError("every vertex of the quads is fixed: the planarity target cannot be "
                         "reached (infeasible)")
    count = np.bincount(Fq.ravel(), minlength=n).astype(np.float64)
    upd = in_quad & ~fx
    idx = Fq.ravel()
    reason = "tolerance" if target_value(kind, rows[0]) <= tol else "cycles"
    it = 0
    while reason != "tolerance" and it < o.max_iter:
        it += 1
        Q = project_quads(V, Fq).reshape(-1, 3)
        Vn = V.copy()
        Vn[upd] = scatter_add(idx, Q, n)[upd] / count[upd, None]
        R = float(np.sqrt(((Vn - V) ** 2).sum(axis=1)).sum())
        V = Vn
        if not np.all(np.isfinite(V)):
            reason = "diverged"
            break
        rp, ap, _ = ev(V, forces=False)
        row = with_diagonal(mon.row(V, it, R, math.nan, rp, ap), kind, V, Fq)
        rows.append(row)
        if progress is not None and progress(row) is False:
            reason = "aborted"
            break
        if o.watch is not None and not o.watch(V, target_value(kind, row), it):
            reason = "deviation"
            break
        if target_value(kind, row) <= tol:
            reason = "tolerance"
            break
        if o.residual > 0 and R < o.residual:
            reason = "residual"
            break
    V, max_rp, max_ap = returned_iterate(V, {"max_rp": float(rp.max()), "max_ap": float(ap.max())}, o.watch,
                                         reason, it, Fq)
    res = DRResult(V=V, iterations=it, converged=reason == "tolerance", reason=reason,
                   log_rows=rows, F=F, fixed=fx, ignored_faces=ignored,
                   max_rp=max_rp, max_ap=max_ap, time_step=math.nan)
    if log is not None:
        write_log_csv(log, rows)
    res.seconds = time.perf_counter() - t0
    return res
