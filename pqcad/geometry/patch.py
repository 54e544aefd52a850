"""A trimmed B-spline face in numpy: evaluation, trims and closest points, no kernel.

:class:`BSplinePatch` is the numeric core of the design surface. :class:`pqcad.cad.Surface`
is one, built from an OpenCascade face (it adds the exact edges, the boundary's closest
points on them, corners, the trimmed area); a patch can also be rebuilt from its arrays
(:func:`patch_arrays`, :func:`patch_from_arrays`) without importing the kernel, which is
what the surface cache of :mod:`pqcad.pipeline.surface_cache` does. Every method that
the two share is this class's, so a patch and the Surface it was taken from give the same
numbers to the last bit.

Orientation: normals follow the *face* orientation (``sign = -1`` for a REVERSED face),
curvatures are signed with respect to that normal (:mod:`pqcad.geometry.differential`).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from pqcad.errors import InputError
from pqcad.geometry import bspline
from pqcad.geometry.differential import (
    Curvature, cross, curvature_from_derivatives, frame_to_uv, project_newton, shape_operator)

#: the version of :func:`patch_arrays`' layout: a cache written by another version is not read
ARRAYS_VERSION = 2


@dataclass
class ClosestPoint:
    """Result of a closest-point query for N points."""

    uv: np.ndarray  # (N, 2) parameters of the foot points
    points: np.ndarray  # (N, 3) foot points on the (trimmed) face
    distance: np.ndarray  # (N,) distance from the query point to its foot point
    on_boundary: np.ndarray  # (N,) bool: the foot point lies on the face boundary



@dataclass
class EdgeSamples:
    """One edge of a face boundary wire, sampled, oriented as the wire runs."""

    wire: int  # 0 = outer wire
    t0: float
    t1: float
    reversed: bool
    degenerated: bool
    params: np.ndarray  # (k,) samples in wire order
    points: np.ndarray  # (k, 3)
    uv: np.ndarray  # (k, 2)
    #: the edge's pcurve as a B-spline in the same parameter as ``params`` (None: a degenerated
    #: edge, or a pcurve that is not a line, a Bezier or a B-spline)
    pcurve_data: object = None


def _polygon_area(uv):
    x, y = uv[:, 0], uv[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))



class BSplinePatch:
    """A (trimmed) B-spline face over arrays, in its file's length unit.

    Parameters
    ----------
    data : BSplineSurfaceData
    sign : float: +1, or -1 where the face normal is the opposite of the surface's
    bounds : (u0, u1, v0, v1): the face's parameter box
    bbox : (2, 3) array: the face's bounding box (min, max)
    edges : list of EdgeSamples: the boundary wires, outer first
    unit, name, source_type : str
    """

    def __init__(self, data, sign, bounds, bbox, edges, unit="mm", name="surface", source_type="bspline"):
        self._init_patch(data, sign, bounds, bbox, unit, name, source_type)
        self.boundary_edges = edges

    def _init_patch(self, data, sign, bounds, bbox, unit, name, source_type):
        self.data, self.sign, self.unit, self.name, self.source_type = data, float(sign), unit, name, source_type
        self.bounds = tuple(float(x) for x in bounds)
        self.bbox = np.asarray(bbox, float).reshape(2, 3)
        #: model size: the bounding-box diagonal, the scale for every relative tolerance
        self.size = float(np.linalg.norm(self.bbox[1] - self.bbox[0]))

    # ------------------------------------------------------------------ description
    @cached_property
    def area(self) -> float:
        """Area of the face: Gauss quadrature over the parameter box (an untrimmed face; the
        kernel's :class:`pqcad.cad.Surface` integrates a trimmed one)."""
        if self.trimmed:
            raise ValueError(f"{self.name}: the area of a trimmed face needs the kernel (pqcad.cad.Surface)")
        return bspline.patch_area(self.data, self.bounds)

    @property
    def degree(self) -> tuple[int, int]:
        return self.data.udeg, self.data.vdeg

    @property
    def n_poles(self) -> tuple[int, int]:
        return self.data.shape

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({self.name!r}, {self.source_type}, degree {self.degree}, poles {self.n_poles}, "
                f"{'trimmed' if self.trimmed else 'untrimmed'}, unit {self.unit!r})")

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, uv, nd: int = 0) -> dict:
        """Points and derivatives ``S, Su, Sv, Suu, Suv, Svv`` (up to ``nd``) at ``uv (N, 2)``."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        return bspline.evaluate(self.data, uv[:, 0], uv[:, 1], nd)

    def points(self, uv) -> np.ndarray:
        """Points ``(N, 3)`` at parameters ``uv (N, 2)``."""
        return self.evaluate(uv, 0)["S"]

    def normals(self, uv) -> np.ndarray:
        """Unit face normals ``(N, 3)`` (face orientation respected)."""
        d = self.evaluate(uv, 1)
        n = cross(d["Su"], d["Sv"]) * self.sign
        with np.errstate(divide="ignore", invalid="ignore"):  # NaN at a collapsed edge (pole)
            return n / np.linalg.norm(n, axis=1, keepdims=True)

    def curvature(self, uv) -> Curvature:
        """Principal curvatures and directions, Gaussian and mean curvature at ``uv (N, 2)``.

        Computed in numpy from the first and second fundamental forms of the exact B-spline;
        agrees with OpenCascade's ``GeomLProp_SLProps`` (see :meth:`curvature_ocp`).
        """
        return curvature_from_derivatives(self.evaluate(uv, 2), self.sign)

    def principal_uv(self, uv):
        """Principal directions as parameter-space vectors (for tracing curvature lines).

        Returns
        -------
        c : Curvature
            As :meth:`curvature`.
        e1, e2 : (N, 2) arrays
            uv vectors whose images ``e @ [S_u, S_v]`` are the unit 3D directions ``d1``, ``d2``.
        """
        d = self.evaluate(uv, 2)
        a, b, cc, f1, f2, n, T = shape_operator(d, self.sign)
        H = 0.5 * (a + cc)
        disc = np.hypot(0.5 * (a - cc), b)
        t = 0.5 * np.arctan2(2 * b, a - cc)
        ct, st = np.cos(t), np.sin(t)
        d1 = ct[:, None] * f1 + st[:, None] * f2
        d2 = cross(n, d1)
        c = Curvature(H + disc, H - disc, d1, d2, n, a * cc - b * b, H)
        e1 = frame_to_uv(T, np.column_stack([ct, st]))
        e2 = frame_to_uv(T, np.column_stack([-st, ct]))
        return c, e1, e2

    # ------------------------------------------------------------------ trims
    def _loops(self, key: str) -> list[np.ndarray]:
        """The edges' samples ``key`` (``"uv"`` or ``"points"``) joined into one array per wire,
        outer wire first (each edge's last sample is the next one's first)."""
        loops = {}
        for e in self.boundary_edges:
            loops.setdefault(e.wire, []).append(getattr(e, key)[:-1])
        return [np.concatenate(v) for _, v in sorted(loops.items())]

    @cached_property
    def uv_loops(self) -> list[np.ndarray]:
        """Trim loops in the parameter domain, ``(k, 2)`` each, outer loop first."""
        return self._loops("uv")

    @cached_property
    def boundary_loops(self) -> list[np.ndarray]:
        """Boundary wires as 3D polylines ``(k, 3)`` in wire order, outer wire first."""
        return self._loops("points")

    @cached_property
    def trimmed(self) -> bool:
        """True unless the face covers its whole B-spline parameter domain (natural bounds)."""
        u0, u1, v0, v1 = self.data.domain
        box = (u1 - u0) * (v1 - v0)
        if len(self.uv_loops) > 1:
            return True
        return abs(abs(_polygon_area(self.uv_loops[0])) - box) > 1e-9 * box

    @cached_property
    def _loop_paths(self):
        from matplotlib.path import Path as MplPath

        return [MplPath(loop) for loop in self.uv_loops]

    def _contains_exact(self, uv) -> np.ndarray:
        """Even-odd test of ``uv (N, 2)`` over all trim loops (no box test)."""
        parity = np.zeros(len(uv), bool)
        for path in self._loop_paths:
            parity ^= path.contains_points(uv)
        return parity

    @cached_property
    def _trim_raster(self):
        """A 256 x 256 raster of the parameter box for :meth:`contains`: 1 inside, 0 outside,
        -1 where a trim loop passes through the cell or a neighbour (those get the exact test).

        A cell no loop crosses is wholly inside or outside, so its centre answers for it."""
        n = 256
        u0, u1, v0, v1 = self.bounds
        du, dv = (u1 - u0) / n, (v1 - v0) / n
        cu, cv = u0 + (np.arange(n) + 0.5) * du, v0 + (np.arange(n) + 0.5) * dv
        R = self._scanline_fill(cu, cv).astype(np.int8)
        near = np.zeros((n, n), bool)
        for loop in self.uv_loops:
            a, b = np.asarray(loop, float), np.roll(np.asarray(loop, float), -1, axis=0)
            k = np.maximum(1, np.ceil(np.linalg.norm((b - a) / [du, dv], axis=1) * 4).astype(int))
            s = np.repeat(np.arange(len(a)), k)
            f = (np.arange(k.sum()) - np.repeat(np.cumsum(k) - k, k)) / np.repeat(k, k)
            P = a[s] + f[:, None] * (b[s] - a[s])
            i = np.clip(((P[:, 0] - u0) / du).astype(int), 0, n - 1)
            j = np.clip(((P[:, 1] - v0) / dv).astype(int), 0, n - 1)
            near[i, j] = True
        grown = near.copy()  # one cell around every crossed cell
        grown[1:] |= near[:-1]
        grown[:-1] |= near[1:]
        grown[:, 1:] |= grown[:, :-1].copy()
        grown[:, :-1] |= grown[:, 1:].copy()
        R[grown] = -1
        return R, (u0, v0, du, dv, n)

    def _scanline_fill(self, cu, cv) -> np.ndarray:
        """Even-odd inside test of the grid ``cu x cv`` by scanlines: ``(len(cu), len(cv))`` bool."""
        segs = [(np.asarray(lp, float), np.roll(np.asarray(lp, float), -1, axis=0)) for lp in self.uv_loops]
        A = np.concatenate([a for a, _ in segs])
        B = np.concatenate([b for _, b in segs])
        out = np.zeros((len(cu), len(cv)), bool)
        for j, v in enumerate(cv):
            hit = (A[:, 1] <= v) != (B[:, 1] <= v)
            if not hit.any():
                continue
            a, b = A[hit], B[hit]
            us = np.sort(a[:, 0] + (v - a[:, 1]) / (b[:, 1] - a[:, 1]) * (b[:, 0] - a[:, 0]))
            out[:, j] = np.searchsorted(us, cu) % 2 == 1
        return out

    def contains(self, uv) -> np.ndarray:
        """Whether each parameter pair lies inside the trimmed face (even-odd over all loops).

        Answered from :attr:`_trim_raster` where no loop is near, exactly elsewhere."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        u0, u1, v0, v1 = self.bounds
        inbox = (uv[:, 0] >= u0) & (uv[:, 0] <= u1) & (uv[:, 1] >= v0) & (uv[:, 1] <= v1)
        if not self.trimmed:
            return inbox
        R, (a, b, du, dv, n) = self._trim_raster
        with np.errstate(invalid="ignore"):
            i = np.clip(np.nan_to_num((uv[:, 0] - a) / du, nan=0.0).astype(np.int64), 0, n - 1)
            j = np.clip(np.nan_to_num((uv[:, 1] - b) / dv, nan=0.0).astype(np.int64), 0, n - 1)
        r = R[i, j]
        out = r == 1
        amb = np.flatnonzero((r == -1) & inbox)
        if amb.size:
            out[amb] = self._contains_exact(uv[amb])
        return out & inbox

    # ------------------------------------------------------------------ closest points
    @cached_property
    def _seed_tree(self):
        """KD-tree over a parameter grid of surface points, for cold-start projections."""
        p, q = self.data.udeg, self.data.vdeg
        nu, nv = self.data.shape
        su = int(np.clip(3 * (nu - p) + 1, 41, 1201))
        sv = int(np.clip(3 * (nv - q) + 1, 41, 1201))
        scale = min(1.0, np.sqrt(250_000 / (su * sv)))
        su, sv = max(int(su * scale), 21), max(int(sv * scale), 21)
        u0, u1, v0, v1 = self.bounds
        # cell centres: never exactly on a boundary line, where a degenerated edge (apex)
        # has S_u = 0 and the Newton iteration cannot leave it
        gu = u0 + (np.arange(su) + 0.5) * (u1 - u0) / su
        gv = v0 + (np.arange(sv) + 0.5) * (v1 - v0) / sv
        U, V = np.meshgrid(gu, gv, indexing="ij")
        uv = np.column_stack([U.ravel(), V.ravel()])
        return cKDTree(self.points(uv)), uv

    @cached_property
    def _boundary_tree(self):
        edges = [e for e in self.boundary_edges if not e.degenerated]
        pts = np.concatenate([e.points for e in edges])
        owner = np.concatenate([np.full(len(e.points), i) for i, e in enumerate(edges)])
        par = np.concatenate([e.params for e in edges])
        return cKDTree(pts), edges, owner, par

    def seed_uv(self, P, k: int = 1) -> np.ndarray:
        """Cold-start parameters: the ``k`` nearest samples of a parameter grid, for each point.

        Returns ``(N, 2)`` for ``k = 1``, else ``(N, k, 2)``.
        """
        tree, uv = self._seed_tree
        _, idx = tree.query(np.asarray(P, float).reshape(-1, 3), k=k)
        return uv[idx]

    @cached_property
    def _boundary_uv(self) -> np.ndarray:
        """The parameters ``(b, 2)`` of the :attr:`_boundary_tree` samples, in its order."""
        return np.concatenate([e.uv for e in self._boundary_tree[1]])

    def seed_uv_near_boundary(self, P) -> np.ndarray:
        """Cold-start parameters ``(N, 2)`` for points next to the face's boundary (a join of a
        shell): the nearest of the grid samples and the boundary samples (their pcurve
        parameters), so that Newton starts on the boundary instead of a grid cell away."""
        P = np.asarray(P, float).reshape(-1, 3)
        tree, uv = self._seed_tree
        dg, ig = tree.query(P)
        db, ib = self._boundary_tree[0].query(P)
        return np.where((db < dg)[:, None], self._boundary_uv[ib], uv[ig])

    def closest_point(self, P, uv0=None, tol: float | None = None, max_iter: int = 40) -> ClosestPoint:
        """Closest points on the trimmed face for an array of 3D points.

        Parameters
        ----------
        P : (N, 3) array
        uv0 : (N, 2) array, optional
            Warm-start parameters (e.g. each vertex's uv from the previous iteration). Without
            them the start is the nearest sample of a cached parameter grid (KD-tree).
        tol : float, optional
            Convergence tolerance in model units (default ``1e-10 * size``).

        Returns
        -------
        ClosestPoint
            ``uv``, foot ``points``, ``distance`` and ``on_boundary``. A point whose foot on the
            untrimmed surface falls outside the trim loops goes to the nearest boundary point.
        """
        P = np.asarray(P, float).reshape(-1, 3)
        if not np.all(np.isfinite(P)):
            raise InputError(f"{self.name}: closest point of non-finite coordinates (NaN/inf)")
        cold = uv0 is None
        uv = self.seed_uv(P) if cold else np.array(uv0, float).reshape(-1, 2)
        tol = 1e-10 * self.size if tol is None else tol
        seed = uv.copy()
        uv = project_newton(self.data, P, uv, self.bounds, tol, max_iter)
        if cold:
            uv = self._cold_retry(P, uv, seed, tol, max_iter)
            S = self.points(uv)
        else:  # a warm foot farther than its start: Newton ran off, those points start cold
            S = self.points(uv)
            off = np.linalg.norm(S - P, axis=1) > np.linalg.norm(self.points(seed) - P, axis=1) + tol
            if off.any():
                again = self.closest_point(P[off], tol=tol, max_iter=max_iter)
                uv[off], S[off] = again.uv, again.points
        on_b = self._on_box(uv)
        if self.trimmed:
            out = ~self.contains(uv)
            if out.any():
                bp, buv, _ = self.closest_boundary_point(P[out])
                S[out], uv[out] = bp, buv
                on_b |= out
        return ClosestPoint(uv, S, np.linalg.norm(P - S, axis=1), on_b)

    def _foot_distance(self, uv, P) -> np.ndarray:
        """``(N,)`` the distance of each ``P`` to the surface point at ``uv``; infinite where
        ``uv`` is outside the trims (that foot is replaced by a boundary point later)."""
        d = np.linalg.norm(self.points(uv) - P, axis=1)
        if self.trimmed:
            d[~self.contains(uv)] = np.inf
        return d

    def _cold_retry(self, P, uv, seed, tol, max_iter) -> np.ndarray:
        """The cold-started feet ``uv`` checked: where one is on the domain bound or outside the
        trims (perhaps a local minimum only), or farther than its own seed sample (Newton ran
        off, as it can from a collapsed edge: hullmod's pole sent a foot to the far corner,
        147 m off for a point 0.2 m from the surface), the next nearest samples are tried too,
        as Newton starts (and on an untrimmed face as points too), and the nearest foot on the
        face is kept: on an untrimmed face a foot is never farther than the nearest sample."""
        d = self._foot_distance(uv, P)
        suspect = self._outside(uv) | (d > np.linalg.norm(self.points(seed) - P, axis=1) + tol)
        if not suspect.any():
            return uv
        idx = np.flatnonzero(suspect)
        best, best_d = uv[idx].copy(), d[idx].copy()
        starts = np.moveaxis(self.seed_uv(P[idx], k=4), 1, 0)
        cands = [project_newton(self.data, P[idx], st, self.bounds, tol, max_iter) for st in starts[1:]]
        if not self.trimmed:  # a sample is a point of the face (on a trimmed one, a foot outside
            cands += list(starts)  # the trims goes to the boundary, nearer than any sample)
        for cand in cands:
            dc = self._foot_distance(cand, P[idx])
            better = dc < best_d - tol
            best[better], best_d[better] = cand[better], dc[better]
        uv = uv.copy()
        uv[idx] = best
        return uv

    def _on_box(self, uv) -> np.ndarray:
        u0, u1, v0, v1 = self.bounds
        eps_u, eps_v = 1e-12 * (u1 - u0), 1e-12 * (v1 - v0)
        return ((uv[:, 0] <= u0 + eps_u) | (uv[:, 0] >= u1 - eps_u) |
                (uv[:, 1] <= v0 + eps_v) | (uv[:, 1] >= v1 - eps_v))

    def _outside(self, uv) -> np.ndarray:
        """Feet that are not inside the face: on the box bound, or outside the trims."""
        out = self._on_box(uv)
        if self.trimmed:
            out |= ~self.contains(uv)
        return out

    @cached_property
    def _iso_edges(self):
        """Per non-degenerated boundary edge that runs along a parameter line (every edge of
        an untrimmed face): the parameter box of that line ``(u0, u1, v0, v1)`` (one pair
        equal), a KD-tree of its samples and their ``uv``; None when some edge does not."""
        u0, u1, v0, v1 = self.bounds
        eu, ev = 1e-12 * max(u1 - u0, 1e-300), 1e-12 * max(v1 - v0, 1e-300)
        out = []
        for e in self.boundary_edges:
            if e.degenerated:
                continue
            lo, hi = e.uv.min(axis=0), e.uv.max(axis=0)
            if hi[0] - lo[0] <= eu:
                box = (float(e.uv[0, 0]),) * 2 + (float(lo[1]), float(hi[1]))
            elif hi[1] - lo[1] <= ev:
                box = (float(lo[0]), float(hi[0])) + (float(e.uv[0, 1]),) * 2
            else:
                return None
            out.append((box, cKDTree(e.points), e.uv))
        return out or None

    def closest_boundary_point(self, P):
        """Closest points on the face's boundary edges.

        Where every edge runs along a parameter line (an untrimmed face), exact: Newton on
        each edge's line of the B-spline (:func:`project_newton` in the line's box) from its
        nearest sample, the nearest foot kept. Otherwise the nearest point of the edges'
        sampled polylines (chords no longer than size / 2000), its ``uv`` interpolated;
        :class:`pqcad.cad.Surface` projects those faces' points on the exact edges.

        Returns
        -------
        points (N, 3), uv (N, 2), distance (N,)
        """
        P = np.asarray(P, float).reshape(-1, 3)
        iso = self._iso_edges
        if iso is None:
            if self.exact_edges:
                return self._closest_pcurve_point(P)
            return self._closest_sampled_boundary(P)
        best = np.full(len(P), np.inf)
        pts, uv = np.empty_like(P), np.empty((len(P), 2))
        tol = 1e-12 * self.size
        for box, tree, euv in iso:
            _, k = tree.query(P)
            x = project_newton(self.data, P, euv[k], box, tol, 40)
            S = self.points(x)
            d = np.linalg.norm(S - P, axis=1)
            better = d < best
            best[better], pts[better], uv[better] = d[better], S[better], x[better]
        return pts, uv, best

    @property
    def exact_edges(self) -> bool:
        """Every non-degenerated edge runs along a parameter line or has its pcurve's
        B-spline: the boundary's closest points are exact without the kernel."""
        return self._iso_edges is not None or all(e.pcurve_data is not None for e in self.boundary_edges
                                                  if not e.degenerated)

    def _closest_pcurve_point(self, P, candidates: int = 4, iters: int = 30):
        """:meth:`closest_boundary_point` on the edges' pcurves: Newton on ``|S(c(t)) - P|^2``
        in the edge parameter ``t`` from each of the ``candidates`` nearest boundary samples
        (so a foot beyond an edge's end is found on the next edge), the nearest foot kept."""
        tree, edges, owner, par = self._pcurve_tree
        _, idx = tree.query(P, k=min(candidates, len(tree.data)))
        idx = np.asarray(idx).reshape(len(P), -1)
        best = np.full(len(P), np.inf)
        pts, uv = np.empty_like(P), np.empty((len(P), 2))
        own = owner[idx]  # the edge of each candidate sample
        for j in range(idx.shape[1]):
            # a candidate on an edge an earlier one tried leads to the same foot: skipped
            new = np.all(own[:, :j] != own[:, j:j + 1], axis=1) if j else np.ones(len(P), bool)
            for ei in np.unique(own[new, j]):
                rows = np.flatnonzero(new & (own[:, j] == ei))
                e = edges[ei]
                x, S = self._pcurve_newton(e, P[rows], par[idx[rows, j]], iters)
                d = np.linalg.norm(S - P[rows], axis=1)
                better = d < best[rows]
                r = rows[better]
                best[r], pts[r], uv[r] = d[better], S[better], x[better]
        return pts, uv, best

    @cached_property
    def _pcurve_tree(self):
        """As :attr:`_boundary_tree`, over the samples' surface points ``S(uv)`` (where a file's
        pcurve and 3D edge disagree, its pcurve's points are the ones on the surface)."""
        _, edges, owner, par = self._boundary_tree
        return cKDTree(self.points(self._boundary_uv)), edges, owner, par

    def _pcurve_newton(self, e, P, t, iters):
        """Feet ``(uv (N, 2), points (N, 3))`` of ``P`` on edge ``e`` (its pcurve), from ``t (N,)``."""
        lo, hi = min(e.t0, e.t1), max(e.t0, e.t1)
        t = np.clip(np.asarray(t, float), lo, hi)
        tol = 1e-13 * self.size
        reach = 4.0 * (hi - lo) / max(len(e.params) - 1, 1)
        c0 = bspline.curve_evaluate(e.pcurve_data, t)[0]
        S0 = self.points(c0)
        act = np.arange(len(t))  # the points still moving
        for _ in range(iters):
            if act.size == 0:
                break
            c, c1, c2 = bspline.curve_evaluate(e.pcurve_data, t[act], 2)
            d = self.evaluate(c, 2)
            St = d["Su"] * c1[:, :1] + d["Sv"] * c1[:, 1:]
            Stt = (d["Suu"] * c1[:, :1] ** 2 + 2 * d["Suv"] * (c1[:, :1] * c1[:, 1:]) + d["Svv"] * c1[:, 1:] ** 2
                   + d["Su"] * c2[:, :1] + d["Sv"] * c2[:, 1:])
            r = d["S"] - P[act]
            g = np.einsum("ij,ij->i", r, St)
            gg = np.einsum("ij,ij->i", St, St)
            h = gg + np.einsum("ij,ij->i", r, Stt)
            h = np.where(h > 1e-3 * gg, h, gg)  # Gauss-Newton where the Hessian is not positive
            step = np.divide(g, h, out=np.zeros_like(g), where=h > 0)
            step = np.clip(step, -reach, reach)  # a trust region: a few sample spacings
            t_new = np.clip(t[act] - step, lo, hi)
            moving = np.abs(t_new - t[act]) * np.sqrt(gg) > tol
            t[act] = t_new
            act = act[moving]
        c = bspline.curve_evaluate(e.pcurve_data, t)[0]
        S = self.points(c)
        off = np.linalg.norm(S - P, axis=1) > np.linalg.norm(S0 - P, axis=1)  # ran the wrong way: the start
        c[off], S[off] = c0[off], S0[off]
        return c, S

    def _closest_sampled_boundary(self, P):
        """:meth:`closest_boundary_point` on the sampled polylines of the edges."""
        edges = [e for e in self.boundary_edges if not e.degenerated]
        A = np.concatenate([e.points[:-1] for e in edges])
        B = np.concatenate([e.points[1:] for e in edges])
        UA = np.concatenate([e.uv[:-1] for e in edges])
        UB = np.concatenate([e.uv[1:] for e in edges])
        first = np.cumsum([0] + [len(e.points) - 1 for e in edges[:-1]])
        # the segment starting at each sample of _boundary_tree (an edge's last sample: its last segment)
        seg_of = np.concatenate([o + np.minimum(np.arange(len(e.points)), len(e.points) - 2)
                                 for e, o in zip(edges, first)])
        tree = self._boundary_tree[0]
        _, idx = tree.query(P, k=min(8, len(tree.data)))
        idx = np.asarray(idx).reshape(len(P), -1)
        best = np.full(len(P), np.inf)
        pts, uv = np.empty_like(P), np.empty((len(P), 2))
        for j in range(idx.shape[1]):
            for shift in (0, -1):
                s = np.clip(seg_of[idx[:, j]] + shift, 0, len(A) - 1)
                d = B[s] - A[s]
                t = np.clip(np.einsum("ij,ij->i", P - A[s], d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
                q = A[s] + t[:, None] * d
                dist = np.linalg.norm(P - q, axis=1)
                better = dist < best
                best[better], pts[better] = dist[better], q[better]
                uv[better] = UA[s][better] + t[better, None] * (UB[s] - UA[s])[better]
        return pts, uv, best


def patch_arrays(patch: BSplinePatch) -> dict:
    """The arrays that rebuild ``patch`` (:func:`patch_from_arrays`): for ``numpy.savez``."""
    d = patch.data
    out = {"version": np.array(ARRAYS_VERSION), "udeg": np.array(d.udeg), "vdeg": np.array(d.vdeg),
           "uknots": d.uknots, "vknots": d.vknots, "poles": d.poles, "sign": np.array(patch.sign),
           "bounds": np.array(patch.bounds), "bbox": patch.bbox, "unit": np.array(patch.unit),
           "name": np.array(patch.name), "source_type": np.array(patch.source_type)}
    if d.weights is not None:
        out["weights"] = d.weights
    edges = patch.boundary_edges
    out["edge_head"] = np.array([[e.wire, e.t0, e.t1, e.reversed, e.degenerated, len(e.params)] for e in edges], float)
    for key in ("params", "points", "uv"):
        out["edge_" + key] = np.concatenate([getattr(e, key).reshape(len(e.params), -1) for e in edges])
    pcs = [e.pcurve_data for e in edges]
    out["pcurve_head"] = np.array([[-1, 0, 0, 0] if c is None else [c.degree, len(c.knots), len(c.poles),
                                                                      c.weights is not None] for c in pcs], np.int64)
    out["pcurve_knots"] = np.concatenate([c.knots for c in pcs if c is not None] or [np.zeros(0)])
    out["pcurve_poles"] = np.concatenate([c.poles for c in pcs if c is not None] or [np.zeros((0, 2))])
    out["pcurve_weights"] = np.concatenate([c.weights if c.weights is not None else np.ones(len(c.poles))
                                            for c in pcs if c is not None] or [np.zeros(0)])
    return out


def _pcurves(a) -> list:
    """The pcurves of :func:`patch_arrays`' arrays, one per edge (None where there is none)."""
    out, k, m = [], 0, 0
    for deg, nk, npl, rational in np.asarray(a["pcurve_head"]):
        if deg < 0:
            out.append(None)
            continue
        knots = np.array(a["pcurve_knots"][k:k + nk], float)
        poles = np.array(a["pcurve_poles"][m:m + npl], float)
        w = np.array(a["pcurve_weights"][m:m + npl], float) if rational else None
        out.append(bspline.BSplineCurveData(int(deg), knots, poles, w))
        k, m = k + nk, m + npl
    return out


def patch_from_arrays(a) -> BSplinePatch:
    """The :class:`BSplinePatch` of :func:`patch_arrays`' arrays ``a`` (a dict or an ``NpzFile``).

    Raises
    ------
    ValueError: arrays of another layout version
    """
    if int(a["version"]) != ARRAYS_VERSION:
        raise ValueError(f"surface arrays of version {int(a['version'])}, this pqcad reads {ARRAYS_VERSION}")
    w = a["weights"] if "weights" in a else None
    data = bspline.BSplineSurfaceData(int(a["udeg"]), int(a["vdeg"]), np.asarray(a["uknots"], float),
                                      np.asarray(a["vknots"], float), np.asarray(a["poles"], float),
                                      None if w is None else np.asarray(w, float))
    edges, k = [], 0
    for (wire, t0, t1, rev, degen, n), pc in zip(np.asarray(a["edge_head"], float), _pcurves(a)):
        n = int(n)
        sl = slice(k, k + n)
        edges.append(EdgeSamples(int(wire), float(t0), float(t1), bool(rev), bool(degen),
                                 np.array(a["edge_params"][sl]).ravel(), np.array(a["edge_points"][sl]),
                                 np.array(a["edge_uv"][sl]), pc))
        k += n
    return BSplinePatch(data, float(a["sign"]), a["bounds"], a["bbox"], edges, str(a["unit"]), str(a["name"]),
                        str(a["source_type"]))
