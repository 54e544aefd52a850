"""The design surface: one (possibly trimmed) B-spline/NURBS face, evaluated over arrays.

:class:`Surface` keeps the exact OpenCascade face (for trims, boundaries, area and checks)
and is a :class:`pqcad.geometry.patch.BSplinePatch`, the numpy copy of its B-spline
(:mod:`pqcad.geometry.bspline`) with the vectorised evaluation, trims and closest points. Every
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
from OCP.GeomAbs import GeomAbs_BezierCurve, GeomAbs_BSplineCurve, GeomAbs_Line
from OCP.TopAbs import TopAbs_REVERSED, TopAbs_WIRE
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS

from pqcad.geometry import bspline
from pqcad.geometry.differential import Curvature, curvature_from_derivatives  # noqa: F401  (re-exported)
from pqcad.geometry.patch import BSplinePatch, ClosestPoint, EdgeSamples  # noqa: F401  (re-exported)
from pqcad.errors import InputError
from pqcad.cad._ocp import static
from pqcad.cad.io import bounding_box, face_area, surface_type


@dataclass
class BoundaryEdge(EdgeSamples):
    """One edge of a face boundary wire, oriented as the wire runs, with its exact curves."""

    curve: object = None  # BRepAdaptor_Curve (None on a degenerated edge)
    pcurve: object = None  # BRepAdaptor_Curve2d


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


class Surface(BSplinePatch):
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
        source_type = surface_type(face)
        if source_type == "plane" and not allow_plane:
            raise InputError(f"{name or 'face'} is planar: nothing to panelise (need a curved face)")
        name = name or "surface"
        self.geom, self.face = _bspline_of_face(face)
        ad = BRepAdaptor_Surface(self.face, True)
        self._samples_per_edge = samples_per_edge
        bb = bounding_box(self.face)
        if bb is None:
            raise InputError(f"{name} is degenerate: its bounding box is void (no extent)")
        self._init_patch(_bspline_data(self.geom), -1.0 if self.face.Orientation() == TopAbs_REVERSED else 1.0,
                         (ad.FirstUParameter(), ad.LastUParameter(), ad.FirstVParameter(), ad.LastVParameter()),
                         bb, unit, name, source_type)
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
                pdata = None if degen else _pcurve_data(pc, t0, t1, ts, uv)
                out.append(BoundaryEdge(wi, t0, t1, rev, degen, ts, pts, uv, pdata, curve=c3, pcurve=pc))
                wexp.Next()
            _chain_uv([e for e in out if e.wire == wi])
        if not out:
            raise InputError(f"{self.name}: face has no boundary wire")
        return out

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

    def closest_boundary_point(self, P):
        """Closest points on the face's boundary edges: OpenCascade's local search on the exact
        edge from the nearest sample, or, where every edge runs along a parameter line (an
        untrimmed face), the patch's Newton on the B-spline (:class:`BSplinePatch`).

        Returns
        -------
        points (N, 3), uv (N, 2), distance (N,)
        """
        if self._iso_edges is not None:  # every edge along a parameter line: Newton on the B-spline
            return super().closest_boundary_point(P)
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


def _pcurve_data(pc, t0, t1, ts, uv):
    """An edge's pcurve (``BRepAdaptor_Curve2d``) as :class:`~pqcad.geometry.bspline.BSplineCurveData`
    in the edge's own parameter, checked on the samples ``ts``, ``uv``; None for a conic or
    another curve whose B-spline would take another parameter."""
    kind = pc.GetType()
    if kind == GeomAbs_Line:
        a, b = pc.Value(float(t0)), pc.Value(float(t1))
        data = bspline.BSplineCurveData(1, np.array([t0, t0, t1, t1], float),
                                        np.array([[a.X(), a.Y()], [b.X(), b.Y()]]))
    elif kind in (GeomAbs_BSplineCurve, GeomAbs_BezierCurve):
        c = pc.BSpline() if kind == GeomAbs_BSplineCurve else None
        if c is None:
            bz = pc.Bezier()
            n = bz.NbPoles()
            poles = np.array([(bz.Pole(i).X(), bz.Pole(i).Y()) for i in range(1, n + 1)])
            w = np.array([bz.Weight(i) for i in range(1, n + 1)]) if bz.IsRational() else None
            data = bspline.BSplineCurveData(n - 1, np.r_[np.zeros(n), np.ones(n)], poles, w)
        else:
            c = c.Copy()
            if c.IsPeriodic():
                c.SetNotPeriodic()
            n, p = c.NbPoles(), c.Degree()
            ks = TColStd_Array1OfReal(1, n + p + 1)
            c.KnotSequence(ks)
            poles = np.array([(c.Pole(i).X(), c.Pole(i).Y()) for i in range(1, n + 1)])
            w = np.array([c.Weight(i) for i in range(1, n + 1)]) if c.IsRational() else None
            data = bspline.BSplineCurveData(p, np.array([ks.Value(i) for i in range(1, n + p + 2)]), poles, w)
    else:
        return None
    lo, hi = data.domain
    if lo > min(t0, t1) + 1e-12 * abs(t1 - t0) or hi < max(t0, t1) - 1e-12 * abs(t1 - t0):
        return None
    scale = max(float(np.ptp(uv, axis=0).max()), 1e-300)
    if np.max(np.abs(bspline.curve_evaluate(data, ts)[0] - uv)) > 1e-9 * max(scale, 1.0):
        return None  # another parameter than the edge's
    return data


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
