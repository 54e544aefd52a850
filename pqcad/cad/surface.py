"""The design surface: one (possibly trimmed) B-spline/NURBS face, evaluated over arrays.

:class:`Surface` keeps the exact OpenCascade face (for trims, boundaries, area and checks)
and a numpy copy of its B-spline (:mod:`pqcad.geometry.bspline`) for vectorised inner loops. Every
method takes arrays of parameters ``uv (N, 2)`` or points ``P (N, 3)`` and returns arrays.

Orientation: normals follow the *face* orientation (a REVERSED face flips the normal of its
underlying surface), and curvatures are signed with respect to that normal, with
OpenCascade's convention ``L = S_uu . n``: a sphere whose face normal points outwards has
``k1 = k2 = -1/R``, with inward normals ``+1/R``. ``k1 >= k2`` always (signed), ``d1``, ``d2`` are the unit principal
directions of ``k1`` and ``k2`` with ``d2 = n x d1``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Curve2d, BRepAdaptor_Surface
from OCP.BRepBuilderAPI import BRepBuilderAPI_NurbsConvert
from OCP.BRepTools import BRepTools, BRepTools_WireExplorer
from OCP.Extrema import Extrema_LocateExtPC
from OCP.Geom import Geom_BSplineSurface, Geom_RectangularTrimmedSurface
from OCP.GeomLProp import GeomLProp_SLProps
from OCP.gp import gp_Dir, gp_Pnt, gp_Vec
from OCP.TColStd import TColStd_Array1OfReal
from OCP.TopAbs import TopAbs_REVERSED, TopAbs_WIRE
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS
from scipy.spatial import cKDTree

from pqcad.geometry import bspline
from pqcad.geometry.differential import (  # noqa: F401  (re-exported: the numeric core of Surface)
    Curvature, cross, curvature_from_derivatives, frame_to_uv, project_newton, shape_operator)
from pqcad.errors import InputError
from pqcad.cad._ocp import static
from pqcad.cad.io import bounding_box, face_area, surface_type


@dataclass
class ClosestPoint:
    """Result of a closest-point query for N points."""

    uv: np.ndarray  # (N, 2) parameters of the foot points
    points: np.ndarray  # (N, 3) foot points on the (trimmed) face
    distance: np.ndarray  # (N,) distance from the query point to its foot point
    on_boundary: np.ndarray  # (N,) bool: the foot point lies on the face boundary


@dataclass
class BoundaryEdge:
    """One edge of a face boundary wire, oriented as the wire runs."""

    wire: int  # 0 = outer wire
    curve: object  # BRepAdaptor_Curve
    pcurve: object  # BRepAdaptor_Curve2d
    t0: float
    t1: float
    reversed: bool
    degenerated: bool
    params: np.ndarray  # (k,) samples in wire order
    points: np.ndarray  # (k, 3)
    uv: np.ndarray  # (k, 2)


def _bspline_of_face(face):
    """Geom_BSplineSurface (non-periodic copy, location applied) and the face it lives on."""
    surf = static(BRep_Tool, "Surface")(face)
    if isinstance(surf, Geom_RectangularTrimmedSurface):
        surf = surf.BasisSurface()
    if not isinstance(surf, Geom_BSplineSurface):
        conv = BRepBuilderAPI_NurbsConvert(face, True)
        face = static(TopoDS, "Face")(conv.Shape())
        surf = static(BRep_Tool, "Surface")(face)
        if isinstance(surf, Geom_RectangularTrimmedSurface):
            surf = surf.BasisSurface()
    if not isinstance(surf, Geom_BSplineSurface):
        raise InputError("face could not be converted to a B-spline surface")
    return surf, face


def _bspline_data(surf: Geom_BSplineSurface) -> bspline.BSplineSurfaceData:
    s = surf.Copy()
    if s.IsUPeriodic():
        s.SetUNotPeriodic()
    if s.IsVPeriodic():
        s.SetVNotPeriodic()
    nu, nv = s.NbUPoles(), s.NbVPoles()
    p, q = s.UDegree(), s.VDegree()
    uk = TColStd_Array1OfReal(1, nu + p + 1)
    vk = TColStd_Array1OfReal(1, nv + q + 1)
    s.UKnotSequence(uk)
    s.VKnotSequence(vk)
    uknots = np.array([uk.Value(i + 1) for i in range(uk.Length())])
    vknots = np.array([vk.Value(i + 1) for i in range(vk.Length())])
    poles = np.empty((nu, nv, 3))
    weights = np.empty((nu, nv)) if s.IsURational() or s.IsVRational() else None
    for i in range(nu):
        for j in range(nv):
            pt = s.Pole(i + 1, j + 1)
            poles[i, j] = (pt.X(), pt.Y(), pt.Z())
            if weights is not None:
                weights[i, j] = s.Weight(i + 1, j + 1)
    return bspline.BSplineSurfaceData(p, q, uknots, vknots, poles, weights)


def _polygon_area(uv):
    x, y = uv[:, 0], uv[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


class Surface:
    """One design face, exact (OCP) and vectorised (numpy), in its file's length unit.

    Parameters
    ----------
    face : TopoDS_Face, cadquery.Face or cadquery.Workplane
        Any curved face; non-B-spline surfaces (sphere, torus, ...) are converted exactly
        to NURBS.
    unit : str
        Length unit of the coordinates (pqcad short name: "m", "mm", "ft", ...).
    name : str, optional
        For messages, e.g. ``"roof.step face 2"``.
    allow_plane : bool
        Take a planar face too (converted to a degree-1 B-spline; a face of a shell).
    """

    def __init__(self, face, unit: str = "mm", name: str | None = None, samples_per_edge: int = 200,
                 allow_plane: bool = False):
        face = _as_topods_face(face)
        self.source_type = surface_type(face)
        if self.source_type == "plane" and not allow_plane:
            raise InputError(f"{name or 'face'} is planar: nothing to panelise (need a curved face)")
        self.unit = unit
        self.name = name or "surface"
        self.geom, self.face = _bspline_of_face(face)
        self.sign = -1.0 if self.face.Orientation() == TopAbs_REVERSED else 1.0
        self.data = _bspline_data(self.geom)
        ad = BRepAdaptor_Surface(self.face, True)
        self.bounds = (ad.FirstUParameter(), ad.LastUParameter(), ad.FirstVParameter(), ad.LastVParameter())
        self._samples_per_edge = samples_per_edge
        bb = bounding_box(self.face)
        if bb is None:
            raise InputError(f"{self.name} is degenerate: its bounding box is void (no extent)")
        self.bbox = np.array(bb).reshape(2, 3)
        #: model size: the bounding-box diagonal, the scale for every relative tolerance
        self.size = float(np.linalg.norm(self.bbox[1] - self.bbox[0]))
        ext = np.sort(self.bbox[1] - self.bbox[0])
        if not self.size > 0 or self.area <= 1e-10 * self.size ** 2:
            raise InputError(f"{self.name} is degenerate: zero area ({self.area:.3g} {unit}^2 for a "
                             f"{self.size:.4g} {unit} bounding box; {ext[-1]:.3g} x {ext[-2]:.3g} {unit})")

    # ------------------------------------------------------------------ description
    @cached_property
    def area(self) -> float:
        """Area of the trimmed face: Gauss quadrature in numpy on an untrimmed one (fast and
        converged), OpenCascade's integration of the trimmed face otherwise."""
        if not self.trimmed:
            return bspline.patch_area(self.data, self.bounds)
        return face_area(self.face)

    @property
    def degree(self) -> tuple[int, int]:
        return self.data.udeg, self.data.vdeg

    @property
    def n_poles(self) -> tuple[int, int]:
        return self.data.shape

    def __repr__(self) -> str:
        return (f"Surface({self.name!r}, {self.source_type}, degree {self.degree}, poles {self.n_poles}, "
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

    def curvature_ocp(self, uv) -> Curvature:
        """The same as :meth:`curvature`, one ``GeomLProp_SLProps`` call per point (reference)."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        props = GeomLProp_SLProps(self.geom, 2, 1e-12)
        n = len(uv)
        k1, k2 = np.empty(n), np.empty(n)
        d1, d2, nn = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
        K, H = np.empty(n), np.empty(n)
        dmax, dmin = gp_Dir(), gp_Dir()
        for i, (u, v) in enumerate(uv):
            props.SetParameters(float(u), float(v))
            nrm = props.Normal()
            nn[i] = (nrm.X(), nrm.Y(), nrm.Z())
            kmax, kmin = props.MaxCurvature(), props.MinCurvature()
            props.CurvatureDirections(dmax, dmin)
            K[i], H[i] = props.GaussianCurvature(), props.MeanCurvature()
            a, b = (dmax.X(), dmax.Y(), dmax.Z()), (dmin.X(), dmin.Y(), dmin.Z())
            if self.sign > 0:
                k1[i], k2[i], d1[i], d2[i] = kmax, kmin, a, b
            else:  # the face normal is the opposite one: curvatures change sign and swap
                k1[i], k2[i], d1[i], d2[i] = -kmin, -kmax, b, a
        if self.sign < 0:
            nn, H = -nn, -H
        d2 = np.cross(nn, d1) * np.sign(np.einsum("ij,ij->i", np.cross(nn, d1), d2))[:, None]
        return Curvature(k1, k2, d1, d2, nn, K, H)

    # ------------------------------------------------------------------ trims
    @cached_property
    def boundary_edges(self) -> list[BoundaryEdge]:
        """Edges of every wire (outer wire first), sampled in wire order."""
        outer = static(BRepTools, "OuterWire")(self.face)
        wires = [outer]
        exp = TopExp_Explorer(self.face, TopAbs_WIRE)
        while exp.More():
            w = static(TopoDS, "Wire")(exp.Current())
            if not w.IsSame(outer):
                wires.append(w)
            exp.Next()
        out = []
        for wi, wire in enumerate(wires):
            wexp = BRepTools_WireExplorer(wire, self.face)
            while wexp.More():
                edge = wexp.Current()
                rev = wexp.Orientation() == TopAbs_REVERSED
                pc = BRepAdaptor_Curve2d(edge, self.face)
                t0, t1 = pc.FirstParameter(), pc.LastParameter()
                degen = static(BRep_Tool, "Degenerated")(edge)
                c3 = None if degen else BRepAdaptor_Curve(edge)
                # at least samples_per_edge points, and no chord longer than size / 2000
                # (the trim test in uv and the boundary seeds use these polygons)
                n_s = self._samples_per_edge
                if c3 is not None:
                    coarse = np.array([(p.X(), p.Y(), p.Z()) for p in
                                       (c3.Value(float(t)) for t in np.linspace(t0, t1, 65))])
                    length = float(np.linalg.norm(np.diff(coarse, axis=0), axis=1).sum())
                    n_s = int(np.clip(length / (self.size / 2000.0), n_s, 4000))
                ts = np.linspace(t0, t1, n_s)
                if rev:
                    ts = ts[::-1]
                uv = np.array([(p.X(), p.Y()) for p in (pc.Value(float(t)) for t in ts)])
                if degen:
                    pts = self.points(uv)
                else:
                    pts = np.array([(p.X(), p.Y(), p.Z()) for p in (c3.Value(float(t)) for t in ts)])
                out.append(BoundaryEdge(wi, c3, pc, t0, t1, rev, degen, ts, pts, uv))
                wexp.Next()
            _chain_uv([e for e in out if e.wire == wi])
        if not out:
            raise InputError(f"{self.name}: face has no boundary wire")
        return out

    @cached_property
    def uv_loops(self) -> list[np.ndarray]:
        """Trim loops in the parameter domain, ``(k, 2)`` each, outer loop first."""
        loops = {}
        for e in self.boundary_edges:
            loops.setdefault(e.wire, []).append(e.uv[:-1])
        return [np.concatenate(v) for _, v in sorted(loops.items())]

    @cached_property
    def boundary_loops(self) -> list[np.ndarray]:
        """Boundary wires as 3D polylines ``(k, 3)`` in wire order, outer wire first."""
        loops = {}
        for e in self.boundary_edges:
            loops.setdefault(e.wire, []).append(e.points[:-1])
        return [np.concatenate(v) for _, v in sorted(loops.items())]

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

    # ------------------------------------------------------------------ corners
    def corners(self, min_angle_deg: float = 20.0) -> dict:
        """Corners of the face boundary: wire vertices where the tangent turns sharply.

        Returns
        -------
        dict with ``points (c, 3)``, ``uv (c, 2)``, ``angle_deg (c,)`` (turning angle) and
        ``wire (c,)``.
        """
        pts, uvs, angs, wires = [], [], [], []
        edges = [e for e in self.boundary_edges if not e.degenerated]
        by_wire = {}
        for e in edges:
            by_wire.setdefault(e.wire, []).append(e)
        for wi, es in by_wire.items():
            for k, e in enumerate(es):
                nxt = es[(k + 1) % len(es)]
                t_end = _tangent(e, end=True)
                t_start = _tangent(nxt, end=False)
                ang = np.degrees(np.arccos(np.clip(np.dot(t_end, t_start), -1, 1)))
                if ang >= min_angle_deg:
                    pts.append(nxt.points[0])
                    uvs.append(nxt.uv[0])
                    angs.append(ang)
                    wires.append(wi)
        return {"points": np.array(pts).reshape(-1, 3), "uv": np.array(uvs).reshape(-1, 2),
                "angle_deg": np.array(angs), "wire": np.array(wires, int)}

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

    def closest_boundary_point(self, P):
        """Closest points on the face's boundary edges.

        Returns
        -------
        points (N, 3), uv (N, 2), distance (N,)
        """
        P = np.asarray(P, float).reshape(-1, 3)
        tree, edges, owner, par = self._boundary_tree
        _, idx = tree.query(P)
        pts = np.empty_like(P)
        uv = np.empty((len(P), 2))
        tol = 1e-12 * self.size
        for i, (p, k) in enumerate(zip(P, idx)):
            e = edges[owner[k]]
            ext = Extrema_LocateExtPC(gp_Pnt(*p), e.curve, float(par[k]), e.t0, e.t1, tol)
            t = ext.Point().Parameter() if ext.IsDone() else float(par[k])
            c = e.curve.Value(t)
            q = np.array((c.X(), c.Y(), c.Z()))
            if np.linalg.norm(q - p) > np.linalg.norm(tree.data[k] - p):
                # the local search went the wrong way (a maximum, or off the edge): keep the sample
                t = float(par[k])
                q = tree.data[k].copy()
            pts[i] = q
            w = e.pcurve.Value(t)
            uv[i] = (w.X(), w.Y())
        return pts, uv, np.linalg.norm(P - pts, axis=1)


def _chain_uv(edges) -> None:
    """Make consecutive edges of a wire meet in uv (degenerated edges can come reversed)."""
    for k, e in enumerate(edges):
        prev_end = edges[k - 1].uv[-1] if k > 0 else None
        nxt = edges[(k + 1) % len(edges)]
        ref = prev_end if prev_end is not None else None
        if ref is None:  # first edge: compare with the next edge's ends
            d_keep = min(np.linalg.norm(e.uv[-1] - nxt.uv[0]), np.linalg.norm(e.uv[-1] - nxt.uv[-1]))
            d_flip = min(np.linalg.norm(e.uv[0] - nxt.uv[0]), np.linalg.norm(e.uv[0] - nxt.uv[-1]))
        else:
            d_keep = np.linalg.norm(e.uv[0] - ref)
            d_flip = np.linalg.norm(e.uv[-1] - ref)
        if d_flip < d_keep:
            e.params, e.points, e.uv = e.params[::-1], e.points[::-1], e.uv[::-1]
            e.reversed = not e.reversed


def _tangent(e: BoundaryEdge, end: bool) -> np.ndarray:
    t = (e.t0 if e.reversed else e.t1) if end else (e.t1 if e.reversed else e.t0)
    p, v = gp_Pnt(), gp_Vec()
    e.curve.D1(float(t), p, v)
    d = np.array((v.X(), v.Y(), v.Z())) * (-1.0 if e.reversed else 1.0)
    n = np.linalg.norm(d)
    if n == 0:
        d = e.points[-1] - e.points[-2] if end else e.points[1] - e.points[0]
        n = np.linalg.norm(d)
    return d / n


def _as_topods_face(face):
    """Accept a TopoDS_Face, a cadquery Face/Shape or a Workplane holding one face."""
    wrapped = getattr(face, "wrapped", None)
    if wrapped is None and hasattr(face, "val"):  # cadquery.Workplane
        faces = face.faces().vals() if hasattr(face, "faces") else [face.val()]
        if len(faces) != 1:
            raise InputError(f"expected one face, the Workplane holds {len(faces)}")
        wrapped = faces[0].wrapped
    obj = wrapped if wrapped is not None else face
    try:
        return static(TopoDS, "Face")(obj)
    except Exception:
        raise InputError(f"not a face: {type(face).__name__}") from None
