"""Umbilical points of a freeform surface: location, index and type (thesis 2.5.3-2.5.6, 4.2.5).

At an umbilic the two principal curvatures are equal (``k1 = k2``), the principal directions
are undefined and the lines of curvature -- the edges of a circular PQ mesh -- meet in a
singular pattern. The thesis (section 4.2.5) locates them before tracing curvature lines with
an adaptive quadtree on the parameter domain of ``W = H^2 - K`` and classifies them as lemon,
star or monstar (sections 2.5.4-2.5.6). This module does both, numerically, for any
surface-like object with the numpy methods of :class:`pqcad.cad.Surface` (``bounds``,
``size``, ``evaluate(uv, 2)``, ``curvature(uv)``, ``contains(uv)``, ``points(uv)`` and the
face orientation ``sign``); it does not import OpenCascade.

The umbilic function
--------------------
In the orthonormal tangent frame ``e1 = S_u/|S_u|``, ``e2 = n x e1`` the shape operator is a
symmetric matrix ``[[a, b], [b, c]]``. Its trace-free part is carried by the complex number

    F = (a - c)/2 + i b,      |F| = (k1 - k2)/2,   arg F = 2 theta_1,

(``theta_1`` the angle of the principal direction ``d1`` from ``e1``). ``F`` vanishes exactly
at umbilics and, unlike ``W = H^2 - K = |F|^2``, *linearly*: Newton's method on the two real
equations ``a - c = 0``, ``b = 0`` converges quadratically to the umbilic, to round-off.
To compare curved and flat umbilics on one scale we use the dimensionless

    f = F / sqrt(H^2 + L^-2),      w = |f|^2 = ((k1 - k2)/2)^2 / (H^2 + L^-2),

with ``L = surface.size`` (the bounding-box diagonal): at a curved umbilic (ellipsoid) ``w``
is ``W`` relative to the curvature there, at a flat one (monkey saddle, ``k1 = k2 = 0``) it is
``W`` relative to the curvature ``1/L`` of a sphere the size of the model. ``|f|`` is the
*relative residual* reported for every umbilic.

Public API
----------
:func:`find_all`        isolated umbilics and umbilic regions (:class:`UmbilicSearch`), across
                        the seam of closed surfaces and at poles.
:func:`find`            the isolated umbilics only (``find_all(...).points``).
:func:`classify`        index, number of lines and type of one umbilic (loop and cubic form).
:func:`refine`          vectorised Newton iteration on ``F = 0`` from many starts.
:func:`local_monge`     the local Monge form ``z(x, y)`` fitted from exact surface samples.
:func:`classify_cubic`  the Darboux / Berry-Hannay rule on the cubic terms of a Monge form.
:func:`umbilic_function` ``F``, ``H`` and the scale ``sqrt(H^2 + L^-2)`` at many parameters.
:class:`Umbilic`        one result (``to_dict()`` is JSON ready).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pqcad.errors import InputError, UmbilicEverywhere
from pqcad.geometry.differential import shape_operator
from pqcad.geometry.thinning import greedy_apart

__all__ = ["Umbilic", "UmbilicRegion", "UmbilicSearch", "classify", "classify_cubic", "collapsed_edges",
           "curvature_scale", "find", "find_all", "local_monge", "periodic_directions", "pole_umbilics", "refine",
           "umbilic_function"]

#: a sample with relative residual |f| below this counts as umbilic for the
#: "umbilic everywhere" test (round-off on a sphere patch is ~1e-15)
UMBILIC_EVERYWHERE_TOL = 1e-6
#: fraction of the face's samples that must be umbilic for "umbilic everywhere"
UMBILIC_EVERYWHERE_FRACTION = 0.5
#: safety factor on the Lipschitz bound of the quadtree test
_LIPSCHITZ_SAFETY = 2.0
#: classification radius: rho0 = _RHO0 min(L, 1/|k|), at most _RGEO |c3| / |c4|
_RHO0 = 0.02
_RGEO = 0.05
#: the classification loop needs (k1 - k2)/2 >= this * sqrt(H^2 + L^-2) on it
_NUMERIC_GAP = 1e-7
#: at most this many cells are refined per quadtree level (the most promising ones)
_MAX_CELLS = 4096
_FINE_LEVEL = 3  # from this quadtree level on, fewer samples a cell (f is nearly linear there)
_FINE_SAMPLES = 3
#: a sample is *flat* (umbilic region) if max(|k1|, |k2|) < FLAT_TOL * kappa, kappa the
#: typical curvature of the face (:func:`curvature_scale`): on the hullmod hull's bottom
#: max|k| / kappa is ~5e-4 (median), the bilge next to it ~1e-1
FLAT_TOL = 1e-2
#: a sample is *spherical* (umbilic region) if the relative residual |f| < SPHERE_TOL; near a
#: non-generic isolated umbilic (f quadratic) the disc where this holds is smaller than a
#: starting cell, so it does not make a region
SPHERE_TOL = 1e-4
#: at least this many refined umbilics within neighbouring starting cells make a curve of
#: umbilics (an umbilic region of shape "curve"), not isolated points
_CURVE_POINTS = 6
#: quadtree level from which cells touching a collapsed edge (pole) are dropped: an umbilic
#: closer to a pole than 1/16 of a starting cell is not searched for (e.g. a star at 0.5 %
#: of the span from the nose of the OCCT fuselage is still found)
_POLE_LEVEL = 4


# ----------------------------------------------------------------------------- results
@dataclass(eq=False)
class Umbilic:
    """One isolated umbilical point (compared by identity: the fields hold arrays).

    Attributes
    ----------
    uv : (2,) array
        Parameters on the surface.
    point : (3,) array
        The 3D point ``S(uv)``.
    k : float
        The common principal curvature ``k1 = k2`` (signed like :meth:`Surface.curvature`:
        w.r.t. the face normal); 0 at a flat umbilic.
    residual : float
        Relative residual ``|f| = ((k1 - k2)/2) / sqrt(H^2 + L^-2)`` at ``uv``.
    kind : str
        "lemon", "monstar", "star" or "unknown", from the principal direction field on a
        small loop (``index``, ``n_lines``).
    index : float
        Index of the principal direction line field: +0.5 or -0.5 for a generic umbilic
        (1.0 e.g. at the pole of a surface of revolution; NaN if undetermined).
    n_lines : int
        Number of lines of curvature of one family ending at the point (1 or 3).
    cubic_kind : str
        The same classification from the cubic terms of the local Monge form
        (:func:`classify_cubic`).
    """

    uv: np.ndarray
    point: np.ndarray
    k: float
    residual: float
    kind: str
    index: float
    n_lines: int
    cubic_kind: str

    def to_dict(self) -> dict:
        """Plain floats, ints and strings (JSON ready)."""
        return {
            "uv": [float(x) for x in self.uv],
            "point": [float(x) for x in self.point],
            "k": float(self.k),
            "residual": float(self.residual),
            "kind": str(self.kind),
            "index": None if not np.isfinite(self.index) else float(self.index),
            "n_lines": int(self.n_lines),
            "cubic_kind": str(self.cubic_kind),
        }


@dataclass(eq=False)
class UmbilicRegion:
    """An area of the face on which the surface is umbilic (flat or spherical).

    Attributes
    ----------
    kind : str
        "flat" (both principal curvatures negligible against the face's typical curvature)
        or "spherical" (``k1 = k2 != 0``).
    area : float
        Area inside the face (model units squared): the region's starting cells plus the
        umbilic samples of the cells around them (trapezoid rule on the 5 x 5 samples).
    centre : (3,) array
        The region's sample nearest to its area centroid (a point on the surface).
    centre_uv : (2,) array
        Its parameters.
    bbox : (2, 3) array
        3D bounding box (min, max) of the region's samples.
    uv_bbox : (2, 2) array
        Parameter bounding box (min, max).
    k : float
        Area-weighted mean curvature ``H`` over the region (signed w.r.t. the face normal).
    gap : float
        Largest ``(k1 - k2)/2`` on the region's samples, relative to the curvature scale.
    n_cells : int
        Number of starting cells of the search grid in (or crossed by) the region.
    shape : str
        "area" (an area of umbilic cells) or "curve" (a curve of umbilic points, e.g. a line
        of planar points: non-generic; ``area`` is 0 then).
    n_points : int
        For a curve: the number of refined umbilic points on it (0 for an area).
    """

    kind: str
    area: float
    centre: np.ndarray
    centre_uv: np.ndarray
    bbox: np.ndarray
    uv_bbox: np.ndarray
    k: float
    gap: float
    n_cells: int
    shape: str = "area"
    n_points: int = 0

    def to_dict(self) -> dict:
        """Plain floats, ints and strings (JSON ready)."""
        return {"kind": str(self.kind), "area": float(self.area),
                "centre": [float(x) for x in self.centre], "centre_uv": [float(x) for x in self.centre_uv],
                "bbox": [[float(x) for x in row] for row in self.bbox],
                "uv_bbox": [[float(x) for x in row] for row in self.uv_bbox],
                "k": float(self.k), "gap": float(self.gap), "n_cells": int(self.n_cells),
                "shape": str(self.shape), "n_points": int(self.n_points)}


@dataclass(eq=False)
class UmbilicSearch:
    """Result of :func:`find_all`: isolated umbilics and umbilic regions.

    Attributes
    ----------
    points : list of Umbilic
    regions : list of UmbilicRegion (largest first)
    kappa : float, the curvature scale of the region test (:func:`curvature_scale`)
    seconds : float, time of the search
    """

    points: list = field(default_factory=list)
    regions: list = field(default_factory=list)
    kappa: float = 0.0
    seconds: float = 0.0

    def to_dict(self) -> dict:
        """``{"umbilics": [...], "regions": [...], "curvature_scale": kappa}`` (JSON ready)."""
        return {"umbilics": [u.to_dict() for u in self.points], "regions": [r.to_dict() for r in self.regions],
                "curvature_scale": float(self.kappa)}


# ----------------------------------------------------------------------------- field
def _frame(surface, uv) -> dict:
    """Point, orthonormal frame and shape operator ``[[a, b], [b, c]]`` at ``uv (N, 2)``.

    :func:`pqcad.geometry.differential.shape_operator` on ``surface.evaluate``; ``p, q, r``
    are the entries of the upper-triangular matrix whose columns are ``S_u``, ``S_v`` in the
    frame. Degenerate points (``S_u = 0``) give NaN.
    """
    uv = np.asarray(uv, float).reshape(-1, 2)
    d = surface.evaluate(uv, 2)
    a, b, c, e1, e2, n, T = shape_operator(d, float(getattr(surface, "sign", 1.0)))
    return {"S": d["S"], "a": a, "b": b, "c": c, "e1": e1, "e2": e2, "n": n,
            "p": T[:, 0, 0], "q": T[:, 0, 1], "r": T[:, 1, 1]}


def _frame_to_uv(fr: dict, w) -> np.ndarray:
    """uv vectors of tangent vectors ``w (M, 2)`` given in the frame of the single point ``fr``."""
    w = np.asarray(w, float).reshape(-1, 2)
    dv = w[:, 1] / fr["r"][0]
    du = (w[:, 0] - fr["q"][0] * dv) / fr["p"][0]
    return np.column_stack([du, dv])


def umbilic_function(surface, uv):
    """The umbilic function at many parameters.

    Parameters
    ----------
    surface : Surface-like
    uv : (N, 2) array

    Returns
    -------
    F : (N,) complex array
        ``(a - c)/2 + i b`` from the shape operator in the frame ``e1 = S_u/|S_u|``;
        ``|F| = (k1 - k2)/2``, zero exactly at umbilics (linearly).
    H : (N,) array
        Mean curvature ``(a + c)/2`` (w.r.t. the face normal).
    scale : (N,) array
        ``sqrt(H^2 + L^-2)`` with ``L = surface.size``; ``F / scale`` is the dimensionless
        (scale-aware) umbilic function ``f`` and ``|f|^2 = w``.
    """
    fr = _frame(surface, uv)
    F = 0.5 * (fr["a"] - fr["c"]) + 1j * fr["b"]
    H = 0.5 * (fr["a"] + fr["c"])
    return F, H, np.sqrt(H * H + 1.0 / float(surface.size) ** 2)


def _f(surface, uv):
    F, _, s = umbilic_function(surface, uv)
    with np.errstate(invalid="ignore"):
        return F / s


# ----------------------------------------------------------------------------- Newton
def refine(surface, uv, max_iter: int = 40):
    """Newton's method on the umbilic equations ``a - c = 0``, ``b = 0`` from many starts.

    All starts are iterated together (one vectorised evaluation of 5 N parameters per step:
    the point and a central-difference stencil for the Jacobian, which needs third
    derivatives of the surface). Steps are limited to a tenth of the domain, clipped to the
    parameter bounds and halved until ``|F|`` decreases; a start stops when its step falls
    below ``1e-15`` of the domain or ``|F|`` cannot decrease any more (round-off). A singular
    Jacobian (non-generic umbilic) falls back to the pseudo-inverse.

    Parameters
    ----------
    surface : Surface-like
    uv : (N, 2) array of starts
    max_iter : int

    Returns
    -------
    uv : (N, 2) array
        The best parameters found for each start.
    residual : (N,) array
        Relative residual ``|F| / sqrt(H^2 + L^-2)`` there.
    """
    uv = np.array(uv, float).reshape(-1, 2)
    u0, u1, v0, v1 = surface.bounds
    lo, hi = np.array([u0, v0]), np.array([u1, v1])
    span = hi - lo
    h = 1e-6 * span
    uv = np.clip(uv, lo, hi)
    res = np.abs(_f(surface, uv))
    res = np.where(np.isfinite(res), res, np.inf)
    act = np.flatnonzero(np.isfinite(res))
    for _ in range(max_iter):
        if act.size == 0:
            break
        x = uv[act]
        m = len(x)
        xs = [x]
        for k in range(2):
            e = np.zeros(2)
            e[k] = h[k]
            xs += [np.clip(x + e, lo, hi), np.clip(x - e, lo, hi)]
        F = umbilic_function(surface, np.concatenate(xs))[0]
        F = np.column_stack([F.real, F.imag]).reshape(5, m, 2)
        F0 = F[0]
        J = np.empty((m, 2, 2))
        for k in range(2):
            dx = xs[1 + 2 * k][:, k] - xs[2 + 2 * k][:, k]
            J[:, :, k] = (F[1 + 2 * k] - F[2 + 2 * k]) / dx[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
            well = np.abs(det) > 1e-12 * np.einsum("nij,nij->n", J, J)
            step = np.zeros((m, 2))
            if well.any():
                step[well] = -np.linalg.solve(J[well], F0[well][:, :, None])[:, :, 0]
            if (~well).any():
                Jp = np.linalg.pinv(np.nan_to_num(J[~well]), rcond=1e-12)
                step[~well] = -np.einsum("nij,nj->ni", Jp, F0[~well])
        step = np.nan_to_num(step)
        big = np.max(np.abs(step) / (0.1 * span), axis=1)
        step = step / np.maximum(big, 1.0)[:, None]
        # backtracking on |f|
        lam = np.ones(m)
        new = np.clip(x + step, lo, hi)
        r_new = np.full(m, np.inf)
        todo = np.arange(m)
        for _ls in range(12):
            t = _f(surface, new[todo])
            rt = np.where(np.isfinite(t), np.abs(t), np.inf)
            r_new[todo] = rt
            todo = todo[rt >= res[act[todo]]]
            if todo.size == 0:
                break
            lam[todo] *= 0.5
            new[todo] = np.clip(x[todo] + lam[todo, None] * step[todo], lo, hi)
        better = r_new < res[act]
        idx = act[better]
        moved = np.max(np.abs(new[better] - x[better]) / span, axis=1)
        uv[idx] = new[better]
        res[idx] = r_new[better]
        keep = np.zeros(m, bool)
        keep[np.flatnonzero(better)[moved > 1e-15]] = True
        act = act[keep]
    return uv, res


# ----------------------------------------------------------------------------- quadtree
def _ring(s):
    """Indices of the boundary samples of an s x s cell grid, counter-clockwise in (u, v)."""
    i = list(range(s)) + [s - 1] * (s - 2) + list(range(s - 1, -1, -1)) + [0] * (s - 2)
    j = [0] * s + list(range(1, s - 1)) + [s - 1] * s + list(range(s - 2, 0, -1))
    return np.array(i), np.array(j)


def _cells(surface, lo, hi, s):
    """Sample ``s x s`` points in each cell ``[lo, hi]``: uv (M, s, s, 2), f (M, s, s) and
    ``max(|k1|, |k2|) = |H| + |F|`` (M, s, s)."""
    t = np.linspace(0.0, 1.0, s)
    U = lo[:, 0, None, None] + (hi - lo)[:, 0, None, None] * t[None, :, None]
    V = lo[:, 1, None, None] + (hi - lo)[:, 1, None, None] * t[None, None, :]
    uv = np.stack(np.broadcast_arrays(U, V), axis=-1)
    F, H, sc = umbilic_function(surface, uv.reshape(-1, 2))
    with np.errstate(invalid="ignore"):
        f = (F / sc).reshape(len(lo), s, s)
    return uv, f, (np.abs(H) + np.abs(F)).reshape(len(lo), s, s)


def _children(surface, lo, hi, uv, f, s):
    """The four sub-cells of each cell ``[lo, hi]`` (in :func:`_split`'s order) sampled ``s x s``,
    reusing the cell's own samples ``uv (M, p, p, 2)``, ``f (M, p, p)`` where they fall on the
    sub-cells' grids (the sub-cells share the ``(2 s - 1)^2`` grid over the cell, on which
    every second sample of a ``p = s`` cell lies, and every sample of a ``p = 2 s - 1`` one):
    only the new samples are evaluated. Returns ``lo, hi, uv (4M, s, s, 2), f (4M, s, s)``."""
    m, p, n = len(lo), f.shape[1], 2 * s - 1
    t = np.linspace(0.0, 1.0, n)
    U = lo[:, 0, None, None] + (hi - lo)[:, 0, None, None] * t[None, :, None]
    V = lo[:, 1, None, None] + (hi - lo)[:, 1, None, None] * t[None, None, :]
    G = np.stack(np.broadcast_arrays(U, V), axis=-1)  # (M, n, n, 2)
    fg = np.empty((m, n, n), complex)
    new = np.ones((n, n), bool)
    if p > 1 and (n - 1) % (p - 1) == 0:
        r = (n - 1) // (p - 1)
        G[:, ::r, ::r], fg[:, ::r, ::r] = uv, f
        new[::r, ::r] = False
    F, _, sc = umbilic_function(surface, G[:, new].reshape(-1, 2))
    with np.errstate(invalid="ignore"):
        fg[:, new] = (F / sc).reshape(m, -1)
    a, b = slice(0, s), slice(s - 1, n)
    blocks = [(a, a), (b, a), (a, b), (b, b)]  # (u, v) halves, as _split orders the sub-cells
    clo, chi = _split(lo, hi)
    return (clo, chi, np.concatenate([G[:, i, j] for i, j in blocks]),
            np.concatenate([fg[:, i, j] for i, j in blocks]))


def _cell_tests(f, s):
    """Per cell: min |f|, the Lipschitz threshold, the winding number of f on the boundary."""
    af = np.abs(f)
    af = np.where(np.isfinite(af), af, np.inf)
    fmin = af.reshape(len(f), -1).min(axis=1)
    with np.errstate(invalid="ignore"):
        du = np.abs(np.diff(f, axis=1)).reshape(len(f), -1)
        dv = np.abs(np.diff(f, axis=2)).reshape(len(f), -1)
        lu = np.nanmax(np.where(np.isfinite(du), du, np.nan), axis=1, initial=0.0)
        lv = np.nanmax(np.where(np.isfinite(dv), dv, np.nan), axis=1, initial=0.0)
    thr = _LIPSCHITZ_SAFETY * 0.5 * (lu + lv)
    i, j = _ring(s)
    ang = np.angle(f[:, i, j])
    dang = np.diff(np.concatenate([ang, ang[:, :1]], axis=1), axis=1)
    dang = (dang + np.pi) % (2 * np.pi) - np.pi
    wind = np.nan_to_num(np.round(dang.sum(axis=1) / (2 * np.pi))).astype(int)
    return fmin, thr, wind, af


def find(surface, grid: int = 32, depth: int = 8, tol: float | None = None) -> list[Umbilic]:
    """All isolated umbilics of a (trimmed) face, refined to round-off and classified.

    The isolated points of :func:`find_all` (which see); umbilic *regions* (flat or spherical
    areas) are left out of the search and not returned here.

    Returns
    -------
    list of Umbilic, sorted by ``(u, v)``.

    Raises
    ------
    InputError
        If the surface is umbilic everywhere (spherical or planar).
    """
    return find_all(surface, grid=grid, depth=depth, tol=tol).points


def find_all(surface, grid: int = 32, depth: int = 8, tol: float | None = None,
             flat_tol: float = FLAT_TOL, sphere_tol: float = SPHERE_TOL) -> UmbilicSearch:
    """Isolated umbilics and umbilic regions of a (trimmed) face.

    The search is the adaptive quadtree of thesis section 4.2.5 on the scale-aware umbilic
    function ``f = F / sqrt(H^2 + L^-2)`` (module docstring; ``w = |f|^2`` is ``H^2 - K``
    made dimensionless), followed by Newton refinement:

    1. The uv box is divided into ``grid x grid`` cells (the thesis's ``ku x kv``), each
       sampled on a 5 x 5 grid (sub-grid ``gs`` constant, so the sampling density doubles with
       each level, as in the thesis).
    2. **Umbilic regions.** With ``kappa`` the typical curvature of the face (95th percentile
       of ``max(|k1|, |k2|)`` over its samples, at least ``1/L``), a sample is *flat* if
       ``max(|k1|, |k2|) < flat_tol * kappa`` and *spherical* if ``|f| < sphere_tol``. A
       starting cell all of whose samples inside the face are flat or spherical is an
       umbilic cell; connected groups of at least two such cells (8-neighbours, across the
       seam of a closed surface) are the umbilic regions, reported with area, centre,
       bounding box and kind ("flat" if most of the samples are flat, else "spherical").
       A flat region is umbilic in the sense that matters for curvature lines: ``k1 - k2``
       is negligible against the curvature elsewhere, so the directions are noise. The
       quadtree enters neither region cells nor their neighbours (the border of a flat
       region is a curve on which ``f`` nearly vanishes: followed level after level it cost
       15-30 s and gave thousands of "umbilics" on real hulls), nor cells away from the
       face, and points found inside or next to a region are dropped. Six or more
       refined points in neighbouring cells are a *curve* of umbilics (e.g. a line of
       planar points), reported as a region of shape "curve", not as points.
    3. A cell *may hold an umbilic* if either test passes:

       * **minimum test** -- ``min |f| <= 2 * (D_u + D_v) / 2`` over its samples, where
         ``D_u``, ``D_v`` are the largest changes of ``f`` between neighbouring samples: a
         Lipschitz bound, so a zero of ``f`` anywhere in the cell forces a sample within
         that distance of zero (factor 2 for safety). This is the thesis's tolerance test
         ``W < delta_umb`` with a tolerance derived from the data instead of user chosen:
         loose on the coarse grid and tightening by 4x in ``w`` (2x in ``|f|``) per level.
       * **index test** -- the winding number of ``f`` (= twice the index of the principal
         direction field, measured in the smooth frame ``e1 = S_u/|S_u|``) around the cell
         boundary is non-zero. A generic umbilic has index +-1/2, so this test never misses
         one whose cell boundary is sampled finely enough, and it needs no threshold.

       The minimum test alone also flags near-umbilic regions that hold no umbilic; they are
       discarded as the threshold tightens or later by Newton. The index test alone would
       miss non-generic umbilics of index 0; using both is robust and cheap.
    4. Flagged cells are split in four, ``depth`` times (at most 4096 cells per level, those
       with the smallest ``min |f|``).
    5. From the best sample of each surviving cell :func:`refine` runs Newton's method on
       ``a - c = 0``, ``b = 0`` to round-off; converged points (relative residual ``<=
       tol``) are merged within ``1e-6 * size``, points outside the trimmed face
       (``surface.contains``) are dropped (thesis: trims are applied after the search), and
       each is classified (:func:`classify`).
    6. **Closed surfaces.** If the surface closes on itself across a parameter edge (the
       two edges coincide, with the same normals: a periodic direction) the search is run
       again on the domain shifted by half a period, so that an umbilic on the seam lies
       inside a search domain; each point is taken from the search in which it lies in the
       middle half of the periodic direction(s). **Poles** (an edge collapsed to a point,
       where the parametrisation is singular) are never reported from the quadtree; a pole
       is reported (kind "unknown", its ``index`` from the direction field around it) only
       if ``f`` tends to 0 there, checked on small rings around it.

    A face on which the surface is umbilic everywhere (sphere or plane patch) has no
    curvature network: if most samples of the face are umbilic (``|f| < 1e-6``) an
    :class:`~pqcad.errors.InputError` is raised.

    Parameters
    ----------
    surface : Surface-like (:class:`pqcad.cad.Surface`)
    grid : int
        Number of starting cells per parameter direction.
    depth : int
        Number of quadtree subdivisions.
    tol : float, optional
        Acceptance threshold on the relative residual ``|f|`` after Newton refinement
        (default ``1e-9``; Newton typically reaches ``1e-16``).
    flat_tol, sphere_tol : float
        Thresholds of the region test (above).

    Returns
    -------
    UmbilicSearch
        ``points`` (isolated umbilics, sorted by ``(u, v)``), ``regions``, the curvature
        scale ``kappa`` and the search time.

    Raises
    ------
    InputError
        If the surface is umbilic everywhere (spherical or planar).
    """
    t0 = time.perf_counter()
    tol = 1e-9 if tol is None else float(tol)
    opts = (grid, depth, tol, flat_tol, sphere_tol)
    per = periodic_directions(surface)
    poles = collapsed_edges(surface)
    base = _search(surface, *opts, periodic=per, poles=poles)
    points = base["points"]
    if any(per):
        points = _keep_middle(surface, points, (0.0, 0.0), per)
        u0, u1, v0, v1 = surface.bounds
        half = (0.5 * (u1 - u0), 0.5 * (v1 - v0))
        shifts = [(su, sv) for su in ((0.0, half[0]) if per[0] else (0.0,))
                  for sv in ((0.0, half[1]) if per[1] else (0.0,))][1:]
        for sh in shifts:
            w = _Shifted(surface, sh)
            wp = [(k, v + 2 * sh[k]) for k, v in poles]  # u0 + P sits mid-domain when shifted
            found = _search(w, *opts, periodic=per, kappa=base["kappa"], poles=wp)["points"]
            for m in _keep_middle(w, found, sh, per):
                m.uv = w.wrap(m.uv[None, :])[0]
                points.append(m)
        points = _merge_points(surface, points)
    points = _drop_in_regions(points, base["mask"], base["grid_lo"], base["grid_step"], grid, per)
    points += pole_umbilics(surface, poles, points)
    points.sort(key=lambda m: (float(m.uv[0]), float(m.uv[1])))
    return UmbilicSearch(points, base["regions"], float(base["kappa"]), time.perf_counter() - t0)


def _search(surface, grid, depth, tol, flat_tol, sphere_tol, periodic=(False, False), kappa=None,
            poles=()) -> dict:
    """One quadtree search over ``surface.bounds``: isolated points, regions and the region mask.

    ``poles``: collapsed edges ``(k, value)`` (:func:`collapsed_edges`); from level
    ``_POLE_LEVEL`` on (cells 1/16 of a starting cell), cells touching one are dropped (the
    frame ``S_u/|S_u|`` winds around a pole, so every cell along it would pass the index
    test; an umbilic at the pole is :func:`pole_umbilics`'s job).
    """
    s = 5
    u0, u1, v0, v1 = surface.bounds
    gu = np.linspace(u0, u1, grid + 1)
    gv = np.linspace(v0, v1, grid + 1)
    I, J = np.meshgrid(np.arange(grid), np.arange(grid), indexing="ij")
    lo = np.column_stack([gu[I.ravel()], gv[J.ravel()]])
    hi = np.column_stack([gu[I.ravel() + 1], gv[J.ravel() + 1]])
    uv, f, samp = _start_cells(surface, lo, hi, s)
    fmin, thr, wind, af = _cell_tests(f, s)

    # --- umbilic everywhere (sphere, plane)
    inside = samp["inside"]
    umb = af.reshape(-1) < UMBILIC_EVERYWHERE_TOL
    n_in = max(int(inside.sum()), 1)
    frac = float((umb & inside).sum()) / n_in
    if frac > UMBILIC_EVERYWHERE_FRACTION:
        name = getattr(surface, "name", "surface")
        raise UmbilicEverywhere(
            f"{name}: the surface is umbilic everywhere (spherical or planar): k1 = k2 at "
            f"{100 * frac:.0f}% of the samples, so no curvature network exists")
    # --- umbilic regions (flat or spherical areas)
    if kappa is None:
        kappa = curvature_scale(samp["kmax"][inside], float(surface.size))
    like = _umbilic_like(samp["kmax"], af.reshape(-1), kappa, flat_tol, sphere_tol)
    mask, labels = _region_cells(like, inside, grid, s, periodic)
    regions = _regions(surface, uv, samp, labels, like, kappa, flat_tol, periodic)
    near = _dilate(mask, periodic).reshape(-1)
    on_face = _dilate(inside.reshape(grid, grid, -1).any(axis=2), periodic).reshape(-1)
    # regions and the cells next to them are left out of the quadtree (points found there
    # would be dropped: the border of a flat region is a curve on which f nearly vanishes,
    # which the quadtree would follow level after level), as are cells away from the face
    region = near | ~on_face
    step_uv = np.array([(u1 - u0) / grid, (v1 - v0) / grid])
    grid_lo = np.array([u0, v0])

    for _level in range(depth + 1):
        keep = ((fmin <= thr) | (wind != 0)) & ~region & np.isfinite(fmin)
        idx = np.flatnonzero(keep)
        if idx.size > _MAX_CELLS:
            idx = idx[np.argsort(fmin[idx])[:_MAX_CELLS]]
        if _level == depth or idx.size == 0:
            break
        sk = s if _level < _FINE_LEVEL else _FINE_SAMPLES  # deep cells are small: f is nearly linear on them
        lo, hi, uv, f = _children(surface, lo[idx], hi[idx], uv[idx], f[idx], sk)
        fmin, thr, wind, af = _cell_tests(f, sk)
        # sub-cells away from the face, or (from level _POLE_LEVEL on) along a collapsed edge
        ci = _cell_index(0.5 * (lo + hi), grid_lo, step_uv, grid)
        region = ~on_face[ci]
        for k, val in poles if _level + 1 >= _POLE_LEVEL else ():
            region |= (lo[:, k] <= val) & (hi[:, k] >= val)
    out = {"points": [], "regions": regions, "mask": mask, "kappa": kappa, "grid_lo": grid_lo,
           "grid_step": step_uv}
    if idx.size == 0:
        return out
    best = np.argmin(af[idx].reshape(len(idx), -1), axis=1)
    seeds = uv[idx].reshape(len(idx), -1, 2)[np.arange(len(idx)), best]
    # one seed per distinct start (many leaf cells share a best corner)
    seeds = np.unique(np.round(seeds, 14), axis=0)
    ruv, res = refine(surface, seeds)
    ok = res <= tol
    ruv, res = ruv[ok], res[ok]
    if len(ruv):
        ins = np.asarray(surface.contains(ruv), bool)
        ins &= ~near[_cell_index(ruv, grid_lo, step_uv, grid)]
        ruv, res = ruv[ins], res[ins]
    out["points"], curves = _classified(surface, ruv, res, step_uv, kappa, flat_tol)
    out["regions"] = regions + curves
    return out


def _classified(surface, ruv, res, step, kappa, flat_tol):
    """Merge refined candidates within ``1e-6 size``, group the rest and classify them.

    Candidates closer than 1.5 starting cells (in each parameter) are grouped; a group of
    at least ``_CURVE_POINTS`` points is a curve of umbilics (non-generic: e.g. a line of
    planar points), reported as one :class:`UmbilicRegion` of shape "curve" instead of as
    points. Returns ``(points, curve_regions)``.
    """
    if len(ruv) == 0:
        return [], []
    pts = surface.points(ruv)
    merge = 1e-6 * float(surface.size)
    chosen = np.array(greedy_apart(pts, np.argsort(res), merge, strict=True), dtype=np.int64)
    groups = _groups(ruv[chosen], step)
    out, curves = [], []
    for g in groups:
        if len(g) >= _CURVE_POINTS:
            curves.append(_curve_region(surface, ruv[chosen[g]], step, kappa, flat_tol))
            continue
        for i in chosen[g]:
            m = _classified_point(surface, ruv[i], pts[i], res[i])
            if m is not None:
                out.append(m)
    return out, curves


def _classified_point(surface, uv, point, res):
    """The classified :class:`Umbilic` at a refined candidate, or None (degenerate, region)."""
    # a candidate on a degenerate point of the parametrisation (S_u x S_v = 0, e.g. the
    # pointed end of a trimmed hull, a pole) has no tangent plane: it is no umbilic
    d1 = surface.evaluate(uv[None, :], 1)
    nrm = np.linalg.norm(np.cross(d1["Su"], d1["Sv"]))
    scale2 = float(np.linalg.norm(d1["Su"]) * np.linalg.norm(d1["Sv"]))
    if not np.isfinite(nrm) or nrm <= 1e-10 * max(scale2, 1e-300):
        return None
    try:
        c = _classify(surface, uv, None)
    except np.linalg.LinAlgError:  # the local fit broke down (NaN samples): not classifiable
        return None
    if c["umbilic_region"]:
        return None
    return Umbilic(uv=uv.copy(), point=point.copy(), k=c["k"], residual=float(res), kind=c["kind"],
                   index=c["index"], n_lines=c["n_lines"], cubic_kind=c["cubic_kind"])


def _groups(uv, step) -> list:
    """Index groups of parameters linked within 1.5 cells (Chebyshev, cell units)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    x = np.asarray(uv, float).reshape(-1, 2) / step
    pairs = cKDTree(x).query_pairs(1.5, p=np.inf, output_type="ndarray")
    n = len(x)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n)) if len(pairs) \
        else coo_matrix((n, n))
    k, lab = connected_components(g, directed=False)
    return [np.flatnonzero(lab == i) for i in range(k)]


def _curve_region(surface, uv, step, kappa, flat_tol):
    """An :class:`UmbilicRegion` of shape "curve" from a group of umbilic points."""
    P = surface.points(uv)
    F, H, _ = umbilic_function(surface, uv)
    j = int(np.argmin(np.linalg.norm(P - P.mean(axis=0), axis=1)))
    cells = np.unique(np.floor(uv / step).astype(int), axis=0)
    flat = float(np.nanmedian(np.abs(H) + np.abs(F))) < flat_tol * kappa
    return UmbilicRegion(kind="flat" if flat else "spherical", area=0.0, centre=P[j].copy(),
                         centre_uv=uv[j].copy(), bbox=np.array([P.min(axis=0), P.max(axis=0)]),
                         uv_bbox=np.array([uv.min(axis=0), uv.max(axis=0)]), k=float(np.nanmean(H)),
                         gap=float(np.nanmax(np.abs(F)) / kappa), n_cells=len(cells), shape="curve",
                         n_points=len(uv))


def _split(lo, hi):
    """Each cell ``[lo, hi]`` split in four (the quadtree step)."""
    mid = 0.5 * (lo + hi)
    clo = np.concatenate([lo, np.column_stack([mid[:, 0], lo[:, 1]]),
                          np.column_stack([lo[:, 0], mid[:, 1]]), mid])
    chi = np.concatenate([mid, np.column_stack([hi[:, 0], mid[:, 1]]),
                          np.column_stack([mid[:, 0], hi[:, 1]]), hi])
    return clo, chi


# ----------------------------------------------------------------------------- regions
def _start_cells(surface, lo, hi, s):
    """Samples of the starting cells: uv (M, s, s, 2), f (M, s, s) and per-sample data.

    The per-sample dict holds ``inside`` (in the trimmed face), ``kmax`` ``max(|k1|, |k2|)``,
    ``H`` and the area element ``dA`` (trapezoid weights times ``|S_u x S_v|``), all (M s s,).
    """
    t = np.linspace(0.0, 1.0, s)
    U = lo[:, 0, None, None] + (hi - lo)[:, 0, None, None] * t[None, :, None]
    V = lo[:, 1, None, None] + (hi - lo)[:, 1, None, None] * t[None, None, :]
    uv = np.stack(np.broadcast_arrays(U, V), axis=-1)
    flat_uv = uv.reshape(-1, 2)
    # neighbouring cells share their edge samples: evaluate each grid point once
    _, first, inv = np.unique(_grid_index(lo, hi, s), return_index=True, return_inverse=True)
    fr = {k: v[inv] for k, v in _frame(surface, flat_uv[first]).items()}
    inside = np.asarray(surface.contains(flat_uv[first]), bool)[inv]
    F = 0.5 * (fr["a"] - fr["c"]) + 1j * fr["b"]
    H = 0.5 * (fr["a"] + fr["c"])
    with np.errstate(invalid="ignore"):
        f = (F / np.sqrt(H * H + 1.0 / float(surface.size) ** 2)).reshape(len(lo), s, s)
    w = np.full(s, 1.0)
    w[[0, -1]] = 0.5
    wt = (w[:, None] * w[None, :]).ravel() / (s - 1) ** 2
    cell = np.prod(hi - lo, axis=1)
    with np.errstate(invalid="ignore"):
        dA = np.abs(fr["p"] * fr["r"]) * (cell[:, None] * wt[None, :]).ravel()
    samp = {"inside": inside, "kmax": np.abs(H) + np.abs(F),
            "H": H, "dA": np.nan_to_num(dA), "S": fr["S"]}
    return uv, f, samp


def _grid_index(lo, hi, s):
    """``(M s s,)`` index of each sample of the cells ``[lo, hi]`` (a regular grid of equal
    cells) on the grid of all cells' samples: neighbours' edge samples get one index."""
    step = hi[0] - lo[0]
    ij = np.rint((lo - lo.min(axis=0)) / step).astype(np.int64) * (s - 1)  # (M, 2) first sample
    n = int(ij[:, 1].max()) + s
    a = np.arange(s)
    gi = ij[:, 0, None, None] + a[None, :, None]
    gj = ij[:, 1, None, None] + a[None, None, :]
    return (gi * n + gj).reshape(-1)


def curvature_scale(kmax, size: float) -> float:
    """Typical curvature of a face: 95th percentile of ``max(|k1|, |k2|)``, at least ``1/size``."""
    k = np.asarray(kmax, float)
    k = k[np.isfinite(k)]
    k95 = float(np.percentile(k, 95)) if k.size else 0.0
    return max(k95, 1.0 / size)


def _umbilic_like(kmax, af, kappa, flat_tol, sphere_tol):
    """Per sample: 1 flat (both curvatures negligible), 2 spherical (``|f|`` negligible), else 0."""
    out = np.zeros(len(kmax), np.int8)
    with np.errstate(invalid="ignore"):
        out[np.asarray(af) < sphere_tol] = 2
        out[np.asarray(kmax) < flat_tol * kappa] = 1
    return out


def _region_cells(like, inside, grid, s, periodic):
    """Starting cells that are umbilic throughout, grouped: mask (grid, grid), labels (grid, grid).

    A cell counts if it has a sample inside the face and every inside sample with a finite
    value is flat or spherical; groups (8-neighbours, wrapped across a periodic seam) of
    fewer than two cells are dropped. Labels are 1..n (0 = no region).
    """
    from scipy import ndimage

    lk = like.reshape(grid * grid, s * s)
    ins = inside.reshape(grid * grid, s * s)
    cell = (ins.any(axis=1) & np.all((lk > 0) | ~ins, axis=1)).reshape(grid, grid)
    lab, n = ndimage.label(cell, structure=np.ones((3, 3), int))
    parent = list(range(n + 1))

    def root(a):
        while parent[a] != a:
            a = parent[a]
        return a

    for k in (0, 1):
        if not periodic[k]:
            continue
        a, b = (lab[0, :], lab[-1, :]) if k == 0 else (lab[:, 0], lab[:, -1])
        for sh in (-1, 0, 1):
            bb = np.roll(b, sh)
            for x, y in zip(a, bb):
                if x and y:
                    parent[root(x)] = root(y)
    lab = np.vectorize(root, otypes=[int])(lab) if n else lab
    ids, counts = np.unique(lab[lab > 0], return_counts=True)
    big = ids[counts >= 2]
    lab = np.where(np.isin(lab, big), lab, 0)
    _, lab = np.unique(lab, return_inverse=True)  # relabel 0..n
    lab = lab.reshape(grid, grid)
    return lab > 0, lab


def _dilate(mask, periodic):
    """The mask grown by one cell (8-neighbours), wrapping in the periodic directions."""
    out = mask.copy()
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            m = np.roll(mask, (di, dj), axis=(0, 1))
            if not periodic[0]:
                if di == 1:
                    m[0, :] = False
                elif di == -1:
                    m[-1, :] = False
            if not periodic[1]:
                if dj == 1:
                    m[:, 0] = False
                elif dj == -1:
                    m[:, -1] = False
            out |= m
    return out


def _cell_index(uv, grid_lo, step, grid):
    """Flat index ``i * grid + j`` of the starting cell holding each ``uv (N, 2)``."""
    ij = np.clip(np.floor((np.asarray(uv).reshape(-1, 2) - grid_lo) / step).astype(int), 0, grid - 1)
    return ij[:, 0] * grid + ij[:, 1]


def _regions(surface, uv, samp, labels, like, kappa, flat_tol, periodic=(False, False)) -> list:
    """One :class:`UmbilicRegion` per label of the starting grid."""
    n = int(labels.max())
    if n == 0:
        return []
    flat_uv = uv.reshape(-1, 2)
    per_sample = np.repeat(labels.reshape(-1), uv.shape[1] * uv.shape[2])
    out = []
    ns = uv.shape[1] * uv.shape[2]
    for k in range(1, n + 1):
        # the region's cells and the umbilic samples of the cells around them (the border
        # runs through those): the area is not rounded down to whole cells
        own = per_sample == k
        ring = np.repeat(_dilate(labels == k, periodic).reshape(-1), ns) & ~own & (like > 0)
        m = (own | ring) & samp["inside"] & np.isfinite(samp["kmax"])
        if not m.any():
            continue
        w = samp["dA"][m]
        P = samp["S"][m]
        area = float(w.sum())
        c3 = (w[:, None] * P).sum(axis=0) / max(area, 1e-300)
        j = int(np.argmin(np.linalg.norm(P - c3, axis=1)))
        cuv = flat_uv[m][j]
        flat = float(np.mean(like[m] == 1)) >= 0.5
        H = samp["H"][m]
        out.append(UmbilicRegion(
            kind="flat" if flat else "spherical", area=area, centre=P[j].copy(), centre_uv=cuv.copy(),
            bbox=np.array([P.min(axis=0), P.max(axis=0)]),
            uv_bbox=np.array([flat_uv[m].min(axis=0), flat_uv[m].max(axis=0)]),
            k=float((w * H).sum() / max(area, 1e-300)),
            gap=float(np.max(samp["kmax"][m] - np.abs(H)) / kappa),
            n_cells=int((labels == k).sum())))
    out.sort(key=lambda r: -r.area)
    return out


def _drop_in_regions(points, mask, grid_lo, step, grid, periodic) -> list:
    """Isolated points not inside (or one cell next to) a region of the unshifted grid."""
    if not mask.any() or not points:
        return points
    near = _dilate(mask, periodic).reshape(-1)
    uv = np.array([m.uv for m in points])
    keep = ~near[_cell_index(uv, grid_lo, step, grid)]
    return [m for m, k in zip(points, keep) if k]


# ----------------------------------------------------------------------------- seams, poles
def periodic_directions(surface, n: int = 17) -> tuple:
    """Whether the surface closes smoothly across its u and its v parameter edges.

    Closed in u if ``S(u0, v) = S(u1, v)`` (within ``1e-9 size``) with the same unit normal
    (within 1e-6) at ``n`` values of ``v`` (points where the normal is undefined, e.g. poles,
    where ``|S_u x S_v|`` is below 1e-8 of its largest value, are not compared), and likewise in v.
    """
    u0, u1, v0, v1 = surface.bounds
    tol = 1e-9 * float(surface.size)
    out = []
    for k in (0, 1):
        t = np.linspace(v0, v1, n) if k == 0 else np.linspace(u0, u1, n)
        a = np.column_stack([np.full(n, u0), t]) if k == 0 else np.column_stack([t, np.full(n, v0)])
        b = np.column_stack([np.full(n, u1), t]) if k == 0 else np.column_stack([t, np.full(n, v1)])
        da, db = surface.evaluate(a, 1), surface.evaluate(b, 1)
        same = np.linalg.norm(da["S"] - db["S"], axis=1).max() <= tol
        na, nb = np.cross(da["Su"], da["Sv"]), np.cross(db["Su"], db["Sv"])
        la, lb = np.linalg.norm(na, axis=1), np.linalg.norm(nb, axis=1)
        big = max(float(la.max()), float(lb.max()))
        ok = (la > 1e-8 * big) & (lb > 1e-8 * big)  # a pole's normal is round-off: not compared
        dn = np.linalg.norm(na[ok] / la[ok, None] - nb[ok] / lb[ok, None], axis=1)
        out.append(bool(same and dn.size and dn.max() <= 1e-6))
    return tuple(out)


def collapsed_edges(surface, n: int = 17) -> list:
    """Parameter edges collapsed to one point (poles): list of ``(k, value)``, ``k`` the
    parameter held fixed there (0: ``u = value``, 1: ``v = value``)."""
    u0, u1, v0, v1 = surface.bounds
    tol = 1e-9 * float(surface.size)
    out = []
    for k, val in ((0, u0), (0, u1), (1, v0), (1, v1)):
        t = np.linspace(v0, v1, n) if k == 0 else np.linspace(u0, u1, n)
        uv = np.column_stack([np.full(n, val), t]) if k == 0 else np.column_stack([t, np.full(n, val)])
        P = surface.points(uv)
        if np.linalg.norm(P - P[0], axis=1).max() <= tol:
            out.append((k, float(val)))
    return out


def pole_umbilics(surface, edges, found=(), n: int = 64) -> list:
    """Umbilics at poles: a pole is one if ``f`` tends to 0 on rings closing in on it.

    The rings are the parameter lines at ``1e-2`` and ``1e-3`` of the span from the collapsed
    edge (closer in, round-off of the singular parametrisation takes over); ``f`` must be
    below ``1e-3`` on the inner ring and at most half its value on the outer one.
    The index is the turn of the principal direction ``d1`` around the innermost ring in a
    fixed frame of the tangent plane at the pole, divided by ``2 pi``; the kind is
    "unknown" (a pole umbilic is not generic, e.g. index 1 on a surface of revolution).
    """
    out = []
    u0, u1, v0, v1 = surface.bounds
    lo, span = np.array([u0, v0]), np.array([u1 - u0, v1 - v0])
    merge = 1e-6 * float(surface.size)
    for k, val in edges:
        o = 1 - k
        t = lo[o] + span[o] * (np.arange(n) + 0.5) / n
        inward = 1.0 if np.isclose(val, lo[k]) else -1.0
        rings, fmax = [], []
        for h in (1e-2, 1e-3):
            uv = np.empty((n, 2))
            uv[:, o], uv[:, k] = t, val + inward * h * span[k]
            f = np.abs(_f(surface, uv))
            rings.append(uv)
            fmax.append(float(np.max(f)) if np.all(np.isfinite(f)) else np.inf)
        if not (fmax[-1] < 1e-3 and fmax[-1] <= 0.5 * fmax[0]):
            continue
        uvp = np.empty(2)
        uvp[o], uvp[k] = lo[o] + 0.5 * span[o], val
        P = surface.points(uvp[None, :])[0]
        if any(np.linalg.norm(P - m.point) <= merge for m in found):
            continue
        ring = rings[-1]
        nrm = surface.normals(ring).mean(axis=0)
        nrm /= np.linalg.norm(nrm)
        e1 = np.cross(nrm, [1.0, 0, 0] if abs(nrm[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(nrm, e1)
        cv = surface.curvature(np.vstack([ring, ring[:1]]))
        theta = np.unwrap(2 * np.arctan2(cv.d1 @ e2, cv.d1 @ e1)) / 2
        D = surface.points(ring) - P
        psi = np.unwrap(np.arctan2(D @ e2, D @ e1))
        sense = np.sign(psi[-1] - psi[0]) or 1.0
        index = float(np.round(sense * (theta[-1] - theta[0]) / np.pi) / 2)
        _, H, _ = umbilic_function(surface, ring)
        out.append(Umbilic(uv=uvp, point=P, k=float(np.mean(H)), residual=fmax[-1], kind="unknown",
                           index=index, n_lines=0, cubic_kind="unknown"))
    return out


class _Shifted:
    """A closed surface seen through its parameter domain shifted by ``shift = (su, sv)``
    (half a period in a periodic direction): the seam lies inside the shifted domain."""

    def __init__(self, surface, shift):
        self._s = surface
        u0, u1, v0, v1 = surface.bounds
        self._lo = np.array([u0, v0])
        self._per = np.array([u1 - u0, v1 - v0])
        self.shift = np.asarray(shift, float)
        self.bounds = (u0 + shift[0], u1 + shift[0], v0 + shift[1], v1 + shift[1])
        self.size = surface.size
        self.sign = getattr(surface, "sign", 1.0)
        self.name = getattr(surface, "name", "surface")

    def wrap(self, uv) -> np.ndarray:
        """Parameters of the shifted domain back on the surface's own domain."""
        uv = np.array(uv, float).reshape(-1, 2)
        for k in (0, 1):
            if self.shift[k]:
                uv[:, k] = self._lo[k] + np.mod(uv[:, k] - self._lo[k], self._per[k])
        return uv

    def evaluate(self, uv, nd: int = 0) -> dict:
        return self._s.evaluate(self.wrap(uv), nd)

    def points(self, uv):
        return self._s.points(self.wrap(uv))

    def normals(self, uv):
        return self._s.normals(self.wrap(uv))

    def curvature(self, uv):
        return self._s.curvature(self.wrap(uv))

    def contains(self, uv):
        return self._s.contains(self.wrap(uv))


def _keep_middle(surface, points, shift, periodic) -> list:
    """Points in the middle half ``[start + P/4, start + 3P/4)`` of every periodic direction
    of ``surface``'s domain (the shifted and unshifted searches partition the seam)."""
    u0, u1, v0, v1 = surface.bounds
    lo, per = np.array([u0, v0]), np.array([u1 - u0, v1 - v0])
    out = []
    for m in points:
        ok = True
        for k in (0, 1):
            if periodic[k]:
                x = (m.uv[k] - lo[k]) / per[k]
                ok &= 0.25 <= x < 0.75
        if ok:
            out.append(m)
    return out


def _merge_points(surface, points) -> list:
    """Points closer than ``1e-6 size`` merged (the smaller residual kept)."""
    merge = 1e-6 * float(surface.size)
    out = []
    for m in sorted(points, key=lambda m: m.residual):
        if all(np.linalg.norm(m.point - o.point) > merge for o in out):
            out.append(m)
    return out


# ----------------------------------------------------------------------------- Monge form
_MONOMIALS = [(i, d - i) for d in range(2, 7) for i in range(d, -1, -1)]  # x^i y^j, 2 <= i+j <= 6


def _monge_fit(surface, uv, fr, rho):
    """Least-squares Monge form ``z = sum c_ij x^i y^j`` (2 <= i+j <= 6) at one point."""
    if not (np.isfinite(rho) and rho > 0):
        raise np.linalg.LinAlgError("no usable radius for the local Monge fit")
    radii = rho * np.array([0.25, 0.5, 0.75, 1.0])
    t = np.linspace(0.0, 2 * np.pi, 40, endpoint=False)
    R, T = np.meshgrid(radii, t, indexing="ij")
    w = np.column_stack([(R * np.cos(T)).ravel(), (R * np.sin(T)).ravel()])
    P = surface.points(uv[None, :] + _frame_to_uv(fr, w))
    D = P - fr["S"][0]
    x = D @ fr["e1"][0] / rho
    y = D @ fr["e2"][0] / rho
    z = D @ fr["n"][0]
    A = np.column_stack([x ** i * y ** j for i, j in _MONOMIALS])
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(z))):
        raise np.linalg.LinAlgError("non-finite samples for the local Monge fit")
    coef, *_ = np.linalg.lstsq(A, z, rcond=None)
    deg = np.array([i + j for i, j in _MONOMIALS])
    coef = coef / rho ** deg
    return {m: float(c) for m, c in zip(_MONOMIALS, coef)}


def _coef_norm(cf, d):
    return float(np.sqrt(sum(cf[(i, d - i)] ** 2 for i in range(d + 1))))


def local_monge(surface, uv, radius: float | None = None) -> dict:
    """The local Monge form at a point, fitted from exact surface samples.

    In the frame ``(e1, e2, n)`` at ``S(uv)`` (``e1 = S_u/|S_u|``, ``n`` the face normal) the
    surface is the graph ``z = sum c_ij x^i y^j`` (``2 <= i + j <= 6``); the coefficients
    are the least-squares fit to 160 surface points on four rings of radius up to
    ``radius`` (tangent-plane radius), in coordinates scaled by the radius.

    The default radius is the classification radius of :func:`classify`:
    ``rho0 = 0.02 min(L, 1/|k|)`` (``L = surface.size``) shrunk to ``0.05 |c3| / |c4|`` (the
    length over which the quartic terms stay small against the cubic ones, ``|c3|``,
    ``|c4|`` the norms of the cubic and quartic coefficients) and refitted, at most three
    times, not below the numerical floor ``1e-7 sqrt(H^2 + L^-2) / (6 |c3|)``, and kept
    inside the parameter bounds.

    Returns
    -------
    dict
        ``k`` (``c20 + c02``: the common curvature at an umbilic), ``quadratic``
        ``(c20, c11, c02)``, ``cubic`` ``(c30, c21, c12, c03)``, ``quartic``
        ``(c40, ..., c04)``, ``radius``, ``coefficients`` {(i, j): c}, and the cubic
        invariants ``alpha``, ``beta``, ``beta_hat`` (complex, see :func:`classify_cubic`).
    """
    uv = np.asarray(uv, float).reshape(2)
    fr = _frame(surface, uv[None, :])
    L = float(surface.size)
    k0 = 0.5 * float(fr["a"][0] + fr["c"][0])
    scale = np.sqrt(k0 * k0 + 1.0 / L ** 2)
    rho0 = _RHO0 * (min(L, 1.0 / abs(k0)) if k0 != 0 else L)
    rho0 = min(rho0, _max_radius(surface, uv, fr))
    resolved = True
    if radius is None:
        rho = rho0
        cf = _monge_fit(surface, uv, fr, rho)
        for _ in range(3):
            c3, c4 = _coef_norm(cf, 3), _coef_norm(cf, 4)
            r_geo = _RGEO * c3 / c4 if c4 > 0 else rho
            if r_geo >= 0.5 * rho:
                break
            # numerical floor: (k1 - k2)/2 ~ 6 |c3| r must stand well above round-off
            r_num = _NUMERIC_GAP * scale / (6 * c3) if c3 > 0 else np.inf
            if r_num > r_geo:  # the cubic is lost in round-off: non-generic umbilic
                resolved = r_num <= rho
                rho = min(rho, max(r_num, r_geo))
                cf = _monge_fit(surface, uv, fr, rho)
                break
            rho = r_geo
            cf = _monge_fit(surface, uv, fr, rho)
        c3 = _coef_norm(cf, 3)
        resolved = resolved and 6 * c3 * rho >= _NUMERIC_GAP * scale
    else:
        rho = float(radius)
        cf = _monge_fit(surface, uv, fr, rho)
    cubic = tuple(cf[(i, 3 - i)] for i in range(3, -1, -1))
    inv = classify_cubic(cubic)
    return {
        "k": cf[(2, 0)] + cf[(0, 2)],
        "quadratic": (cf[(2, 0)], cf[(1, 1)], cf[(0, 2)]),
        "cubic": cubic,
        "quartic": tuple(cf[(i, 4 - i)] for i in range(4, -1, -1)),
        "radius": rho,
        "radius0": rho0,
        "resolved": bool(resolved),
        "coefficients": cf,
        "alpha": inv["alpha"],
        "beta": inv["beta"],
        "beta_hat": inv["beta_hat"],
        "frame": fr,
    }


def _max_radius(surface, uv, fr):
    """Largest tangent-plane radius whose first-order uv circle stays inside the bounds."""
    u0, u1, v0, v1 = surface.bounds
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ext = np.abs(_frame_to_uv(fr, np.column_stack([np.cos(t), np.sin(t)]))).max(axis=0)
    room = np.array([min(uv[0] - u0, u1 - uv[0]), min(uv[1] - v0, v1 - uv[1])])
    with np.errstate(divide="ignore"):
        return float(0.9 * np.min(np.where(ext > 0, room / ext, np.inf)))


def classify_cubic(cubic) -> dict:
    """Darboux / Berry-Hannay classification of an umbilic from its cubic form.

    At an umbilic the Monge form is ``z = k/2 (x^2 + y^2) + C(x, y) + O(4)`` with
    ``C = c30 x^3 + c21 x^2 y + c12 x y^2 + c03 y^3``. With ``zeta = x + i y`` write

        C = Re(alpha zeta^3 + beta zeta^2 conj(zeta)),
        alpha = ((c30 - c12) + i (c03 - c21)) / 4,
        beta  = ((3 c30 + c12) - i (3 c03 + c21)) / 4

    (``alpha`` is the harmonic part, ``beta`` the part divisible by ``x^2 + y^2``). To first
    order the trace-free shape operator is the trace-free Hessian of ``C``:
    ``(a - c)/2 + i b = 2 (3 conj(alpha) conj(zeta) + conj(beta) zeta)``, and its argument is
    twice the angle of ``d1``. Hence (the rule):

    * **index** = +1/2 if ``|beta| > 3 |alpha|``, -1/2 if ``|beta| < 3 |alpha|`` (degree of
      the linear map ``zeta -> 3 conj(alpha) conj(zeta) + conj(beta) zeta``, halved);
    * **lines**: ``d1`` is radial in the direction ``e^{i phi}`` iff
      ``3 conj(alpha) e^{-3 i phi} + conj(beta) e^{-i phi}`` is real and positive; with
      ``s = e^{-2 i phi}`` the radial directions of both families are the roots on the unit
      circle of the self-inversive cubic ``3 conj(alpha) s^3 + conj(beta) s^2 - beta s - 3 alpha``,
      each root giving one line of each family: 1 or 3 lines;
    * star = (-1/2, 3), monstar = (+1/2, 3), lemon = (+1/2, 1).

    In the normalised invariant ``beta_hat = beta e^{-i arg(alpha)/3} / (3 |alpha|)`` (the
    frame rotated so that ``alpha > 0``; reported reduced by the symmetries of the diagram,
    rotation by ``2 pi / 3`` and reflection, to ``2 pi / 3 <= arg(beta_hat) <= pi``, so it
    does not depend on the frame or the orientation) this is the Berry-Hannay picture: star inside the
    unit circle ``|beta_hat| = 1``, monstar between the circle and the deltoid
    ``beta_hat = -(2 e^{i t} + e^{-2 i t})`` (cusps at ``-3`` and ``3 e^{+-i pi/3}``; it
    touches the circle at ``1`` and ``e^{+-2 i pi/3}``), lemon outside the deltoid. E.g. real
    ``beta_hat`` = -0.5 star, -2 monstar, -4 or +2 lemon.

    Source: M. V. Berry and J. H. Hannay, "Umbilic points on Gaussian random surfaces",
    J. Phys. A 10 (1977) 1809-1821 (names lemon/star/monstar, the circle/deltoid diagram),
    after G. Darboux (1896); as summarised in the Wikipedia article "Umbilical point"
    (section "Classification of umbilics": Monge form ``z = k/2 (x^2+y^2) + 1/3 (a x^3 + 3 b
    x^2 y + 3 c x y^2 + d y^3)``, "outer circle ... separates star and monstar", "outer
    deltoid ``beta = -2 e^{i theta} - e^{-2 i theta}`` separates monstar and lemon"). The
    explicit ``alpha``, ``beta`` and the root criterion above are derived here from the
    first-order shape operator and agree with that diagram (the factorisations
    ``s^3 - 2 s^2 + 2 s - 1 = (s - 1)(s^2 - s + 1)`` and ``s^3 - 4 s^2 + 4 s - 1 =
    (s - 1)(s^2 - 3 s + 1)`` give 3 and 1 unit roots for ``beta_hat = -2`` and ``-4``).

    Parameters
    ----------
    cubic : (c30, c21, c12, c03)

    Returns
    -------
    dict with ``kind``, ``index``, ``n_lines``, ``alpha``, ``beta``, ``beta_hat``. ``kind``
    is "unknown" when the cubic vanishes or sits on a boundary of the diagram (within a
    relative 1e-6: a non-generic umbilic).
    """
    c30, c21, c12, c03 = (float(c) for c in cubic)
    alpha = complex(c30 - c12, c03 - c21) / 4
    beta = complex(3 * c30 + c12, -(3 * c03 + c21)) / 4
    size = abs(alpha) + abs(beta)
    out = {"alpha": alpha, "beta": beta, "beta_hat": complex(np.nan, np.nan),
           "kind": "unknown", "index": float("nan"), "n_lines": 0}
    if not np.isfinite(size) or size == 0:
        return out
    if abs(alpha) > 0:
        bh = beta * np.exp(-1j * np.angle(alpha) / 3) / (3 * abs(alpha))
        # reduce by the symmetries of the diagram (rotation by 2 pi / 3, reflection)
        bh = max((bh * np.exp(2j * np.pi * m / 3) for m in range(3)), key=lambda z: abs(np.angle(z)))
        out["beta_hat"] = complex(bh.real, abs(bh.imag))
    gap = abs(beta) - 3 * abs(alpha)
    if abs(gap) <= 1e-6 * (abs(beta) + 3 * abs(alpha)):
        return out
    index = 0.5 if gap > 0 else -0.5
    roots = np.roots([3 * np.conj(alpha), np.conj(beta), -beta, -3 * alpha]) if abs(alpha) > 0 \
        else np.roots([np.conj(beta), -beta])
    mod = np.abs(roots)
    on = np.abs(mod - 1) < 1e-6
    n_lines = int(on.sum())
    if abs(alpha) == 0:
        n_lines = 1  # pure beta: the lemon x (x^2 + y^2)
    out["index"], out["n_lines"] = index, n_lines
    out["kind"] = _kind(index, n_lines)
    return out


def _kind(index, n_lines):
    if index == 0.5 and n_lines == 1:
        return "lemon"
    if index == 0.5 and n_lines == 3:
        return "monstar"
    if index == -0.5 and n_lines == 3:
        return "star"
    return "unknown"


# ----------------------------------------------------------------------------- classify
def classify(surface, uv, radius: float | None = None) -> dict:
    """Type of the umbilic at ``uv``: from the principal direction field and from the cubic form.

    **Loop.** ``n = 720`` points on the circle of radius ``radius`` in the tangent plane at
    the umbilic (mapped to uv to first order, ``duv = T^-1 w``) are evaluated at once. At each
    the principal direction ``d1`` is projected onto the umbilic's frame ``(e1, e2)`` and
    its angle ``theta`` unwrapped mod pi (the field is a line field); ``index = (total
    turn of theta) / 2 pi`` (+1/2 lemon/monstar, -1/2 star). ``d1`` is radial where
    ``theta - psi`` is a multiple of pi, ``psi`` the direction of the sample from the umbilic
    in the same frame; the number of such crossings around the circle is ``n_lines``, the
    number of curvature lines of one family ending at the point (1 lemon, 3 star/monstar).

    **Cubic.** :func:`local_monge` fits the Monge form from exact surface samples and
    :func:`classify_cubic` applies the Berry-Hannay rule to its cubic terms.

    **Radius.** Both pictures are first-order: the trace-free shape operator is linear in the
    distance ``r`` (slope ~ the cubic coefficients ``|c3|``) while the quartic terms add
    ``O(|c4| r^2)``; so ``r`` must be well below ``|c3| / |c4|``, below the curvature radius
    ``1/|k|`` (the tangent-plane circle must be a small circle on the surface) and small
    against the model (``L = surface.size``), but large enough that ``(k1 - k2)/2 ~ |c3| r``
    stands well above the round-off of the curvature (``~1e-13 sqrt(H^2 + L^-2)``). The
    default is ``r = 0.02 min(L, 1/|k|)`` reduced to ``0.05 |c3| / |c4|`` if that is smaller,
    but not below ``1e-7 sqrt(H^2 + L^-2) / (6 |c3|)`` (see :func:`local_monge`), and kept
    inside the parameter bounds. If no radius satisfies both (the cubic vanishes: a
    non-generic umbilic, e.g. the pole of a surface of revolution, index 1) ``cubic_kind``
    is "unknown", and so is ``kind`` unless the loop finds index +-1/2 with 1 or 3 lines.
    On the fixtures: ``r = 0.44`` m (half-ellipsoid, ``1/k = 22`` m), 0.53 m (elliptic
    paraboloid), 0.6 m (monkey saddle, flat: ``0.02 L``), 0.9 m (trimmed freeform, flat);
    the loop picture there stays right from 1e-2 r to about 3 r.

    Parameters
    ----------
    surface : Surface-like
    uv : (2,) parameters of the umbilic (refined: see :func:`refine`)
    radius : float, optional
        Tangent-plane radius (model units) for the loop and the fit.

    Returns
    -------
    dict with ``kind`` ("lemon", "monstar", "star", "unknown"), ``index`` (+-0.5, NaN if
    undetermined),
    ``n_lines`` (int) and ``cubic_kind``.
    """
    c = _classify(surface, uv, radius)
    return {key: c[key] for key in ("kind", "index", "n_lines", "cubic_kind")}


def _classify(surface, uv, radius):
    uv = np.asarray(uv, float).reshape(2)
    jet = local_monge(surface, uv, radius)
    fr = jet["frame"]
    r = jet["radius"]
    cub = classify_cubic(jet["cubic"])
    H0 = 0.5 * float(fr["a"][0] + fr["c"][0])
    scale = np.sqrt(H0 * H0 + 1.0 / float(surface.size) ** 2)
    n = 720
    # closed loop (the last sample repeats the first), started at a generic angle so that a
    # radial direction on a symmetry axis (phi = 0) does not sit exactly on the seam
    phi = 0.1234567 + np.linspace(0.0, 2 * np.pi, n + 1)
    w = r * np.column_stack([np.cos(phi), np.sin(phi)])
    luv = uv[None, :] + _frame_to_uv(fr, w)
    cv = surface.curvature(luv)
    e1, e2 = fr["e1"][0], fr["e2"][0]
    theta = np.arctan2(cv.d1 @ e2, cv.d1 @ e1)
    D = surface.points(luv) - fr["S"][0]
    psi = np.unwrap(np.arctan2(D @ e2, D @ e1))
    theta = np.unwrap(2 * theta) / 2
    gap = 0.5 * (cv.k1 - cv.k2)
    # umbilic region (sphere / plane patch): umbilic on a loop of the generous radius rho0
    r0 = jet["radius0"]
    t0 = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    F0, _, s0 = umbilic_function(surface, uv[None, :] + _frame_to_uv(fr, r0 * np.column_stack(
        [np.cos(t0), np.sin(t0)])))
    region = bool(np.all(np.abs(F0) < UMBILIC_EVERYWHERE_TOL * s0))
    out = {"k": float(H0), "umbilic_region": region, "radius": r,
           "cubic_kind": cub["kind"] if jet["resolved"] else "unknown",
           "kind": "unknown", "index": float("nan"), "n_lines": 0}
    if region or not np.all(np.isfinite(theta)) or np.min(gap) < 1e-10 * scale:
        return out
    turn = (theta[-1] - theta[0]) / np.pi  # in units of pi: +1 or -1
    k = np.round(turn)
    if abs(turn - k) > 0.1 or k == 0:
        return out
    index = 0.5 * k
    delta = (theta - psi) / np.pi
    n_lines = int(np.abs(np.diff(np.floor(delta))).sum())
    out["index"], out["n_lines"] = float(index), n_lines
    out["kind"] = _kind(index, n_lines)
    return out
