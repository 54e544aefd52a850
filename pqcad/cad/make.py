"""Building faces in OpenCascade from plain arrays (fixtures, tests, examples).

The numeric side describes a surface as :class:`pqcad.geometry.bspline.BSplineSurfaceData`; this
module turns it into an exact ``Geom_BSplineSurface`` face, optionally trimmed by closed
loops given in the parameter domain, and makes analytic faces (sphere, cylinder, torus) and
their exact rational B-spline conversions.
"""
from __future__ import annotations

import numpy as np
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakeWire
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepLib import BRepLib
from OCP.Geom import (Geom_BSplineSurface, Geom_CylindricalSurface, Geom_RectangularTrimmedSurface,
                      Geom_SphericalSurface, Geom_ToroidalSurface)
from OCP.GCE2d import GCE2d_MakeSegment
from OCP.Geom2dAPI import Geom2dAPI_Interpolate
from OCP.GeomConvert import GeomConvert
from OCP.gp import gp_Ax3, gp_Dir, gp_Pnt, gp_Pnt2d
from OCP.ShapeFix import ShapeFix_Face
from OCP.TColgp import TColgp_Array2OfPnt, TColgp_HArray1OfPnt2d
from OCP.TColStd import TColStd_Array1OfInteger, TColStd_Array1OfReal, TColStd_Array2OfReal
from OCP.TopoDS import TopoDS

from pqcad.geometry.bspline import BSplineSurfaceData
from pqcad.cad._ocp import static


def _knots_mults(flat):
    flat = np.asarray(flat, float)
    values, mults = [], []
    for t in flat:
        if values and abs(t - values[-1]) <= 1e-14 * max(1.0, abs(t)):
            mults[-1] += 1
        else:
            values.append(float(t))
            mults.append(1)
    k = TColStd_Array1OfReal(1, len(values))
    m = TColStd_Array1OfInteger(1, len(values))
    for i, (t, c) in enumerate(zip(values, mults)):
        k.SetValue(i + 1, t)
        m.SetValue(i + 1, c)
    return k, m


def geom_bspline(data: BSplineSurfaceData) -> Geom_BSplineSurface:
    """An OCP ``Geom_BSplineSurface`` with exactly the poles, weights and knots of ``data``."""
    nu, nv = data.shape
    poles = TColgp_Array2OfPnt(1, nu, 1, nv)
    for i in range(nu):
        for j in range(nv):
            poles.SetValue(i + 1, j + 1, gp_Pnt(*map(float, data.poles[i, j])))
    uk, um = _knots_mults(data.uknots)
    vk, vm = _knots_mults(data.vknots)
    if data.weights is None:
        return Geom_BSplineSurface(poles, uk, vk, um, vm, data.udeg, data.vdeg)
    w = TColStd_Array2OfReal(1, nu, 1, nv)
    for i in range(nu):
        for j in range(nv):
            w.SetValue(i + 1, j + 1, float(data.weights[i, j]))
    return Geom_BSplineSurface(poles, w, uk, vk, um, vm, data.udeg, data.vdeg)


def face_from_geom(surface, tol: float = 1e-7):
    """A face on the natural bounds of a Geom surface."""
    mk = BRepBuilderAPI_MakeFace(surface, tol)
    if not mk.IsDone():
        raise RuntimeError("BRepBuilderAPI_MakeFace failed")
    return mk.Face()


def bspline_face(data: BSplineSurfaceData):
    """An untrimmed B-spline face from plain arrays."""
    return face_from_geom(geom_bspline(data))


def _fixed_face(mk, what: str):
    """The face of ``mk`` (a ``BRepBuilderAPI_MakeFace``) after ShapeFix, checked valid."""
    fix = ShapeFix_Face(mk.Face())
    fix.Perform()
    face = static(TopoDS, "Face")(fix.Face())
    if not BRepCheck_Analyzer(face).IsValid():
        raise RuntimeError(f"{what} is not valid")
    return face


def trimmed_face(surface, loops_uv, tol: float = 1e-7, natural_outer: bool = False):
    """A face on ``surface`` bounded by closed loops given in its parameter domain.

    Parameters
    ----------
    surface : Geom_Surface (e.g. from :func:`geom_bspline`)
    loops_uv : list of (k, 2) arrays
        Closed loops (first point not repeated), the outer one first, holes after; each is
        interpolated by a periodic 2D B-spline curve and becomes one edge.
    natural_outer : bool
        The outer boundary is the natural bounds of the surface (four edges, sharp corners)
        and every loop in ``loops_uv`` is a hole.

    Returns
    -------
    TopoDS_Face, valid (BRepCheck) and with consistently oriented wires.
    """
    wires = []
    for loop in loops_uv:
        loop = np.asarray(loop, float)
        arr = TColgp_HArray1OfPnt2d(1, len(loop))
        for i, (u, v) in enumerate(loop):
            arr.SetValue(i + 1, gp_Pnt2d(float(u), float(v)))
        interp = Geom2dAPI_Interpolate(arr, True, 1e-9)
        interp.Perform()
        edge = BRepBuilderAPI_MakeEdge(interp.Curve(), surface).Edge()
        static(BRepLib, "BuildCurves3d")(edge, 1e-9)
        wires.append(BRepBuilderAPI_MakeWire(edge).Wire())
    mk = BRepBuilderAPI_MakeFace(surface, tol) if natural_outer else BRepBuilderAPI_MakeFace(surface, wires[0], True)
    for w in (wires if natural_outer else wires[1:]):
        mk.Add(w)
    return _fixed_face(mk, "trimmed face")


def polygon_face(surface, polygon_uv, tol: float = 1e-7):
    """A face on ``surface`` bounded by one polygon in its parameter domain: one edge per side
    (a straight segment in ``(u, v)``), so its corners stay sharp (a plan with reflex corners).

    ``polygon_uv (k, 2)``: the corners, counter-clockwise, the first not repeated.
    """
    P = np.asarray(polygon_uv, float)
    mkw = BRepBuilderAPI_MakeWire()
    for a, b in zip(P, np.roll(P, -1, axis=0)):
        seg = GCE2d_MakeSegment(gp_Pnt2d(*map(float, a)), gp_Pnt2d(*map(float, b))).Value()
        edge = BRepBuilderAPI_MakeEdge(seg, surface).Edge()
        static(BRepLib, "BuildCurves3d")(edge, 1e-9)
        mkw.Add(edge)
    mk = BRepBuilderAPI_MakeFace(surface, mkw.Wire(), True)
    return _fixed_face(mk, "polygon face")


def to_rational_bspline(surface, u0, u1, v0, v1) -> Geom_BSplineSurface:
    """Exact (rational) B-spline of an analytic surface patch (sphere, torus, ...)."""
    trimmed = Geom_RectangularTrimmedSurface(surface, u0, u1, v0, v1)
    return static(GeomConvert, "SurfaceToBSplineSurface")(trimmed)


def sphere(radius: float, center=(0, 0, 0), axis=(0, 0, 1), xdir=(1, 0, 0)):
    """An analytic ``Geom_SphericalSurface``."""
    return Geom_SphericalSurface(gp_Ax3(gp_Pnt(*center), gp_Dir(*axis), gp_Dir(*xdir)), radius)


def cylinder(radius: float, center=(0, 0, 0), axis=(0, 0, 1), xdir=(1, 0, 0)):
    """An analytic ``Geom_CylindricalSurface``."""
    return Geom_CylindricalSurface(gp_Ax3(gp_Pnt(*center), gp_Dir(*axis), gp_Dir(*xdir)), radius)


def torus(major: float, minor: float, center=(0, 0, 0), axis=(0, 0, 1), xdir=(1, 0, 0)):
    """An analytic ``Geom_ToroidalSurface``."""
    return Geom_ToroidalSurface(gp_Ax3(gp_Pnt(*center), gp_Dir(*axis), gp_Dir(*xdir)), major, minor)


def patch_face(surface, u0, u1, v0, v1, tol: float = 1e-7):
    """A face on the rectangle ``[u0, u1] x [v0, v1]`` of any Geom surface."""
    mk = BRepBuilderAPI_MakeFace(surface, u0, u1, v0, v1, tol)
    if not mk.IsDone():
        raise RuntimeError("BRepBuilderAPI_MakeFace failed")
    return mk.Face()


def stretched_sphere_face(axes, v0: float, v1: float):
    """A closed ellipsoid zone: the unit sphere's zone ``v0 <= latitude <= v1`` (full turn in u,
    seam on the half-plane ``y = 0, x > 0``; a pole if ``v1 = pi/2`` or ``v0 = -pi/2``) as a
    periodic rational B-spline face, scaled by ``axes = (a, b, c)`` along x, y, z
    (``BRepBuilderAPI_NurbsConvert`` then ``BRepBuilderAPI_GTransform``: exact for NURBS).
    """
    from OCP.BRepBuilderAPI import BRepBuilderAPI_GTransform, BRepBuilderAPI_NurbsConvert
    from OCP.gp import gp_GTrsf, gp_Mat, gp_XYZ
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer

    face = patch_face(sphere(1.0), 0.0, 2 * np.pi, float(v0), float(v1))
    nurbs = BRepBuilderAPI_NurbsConvert(face, True).Shape()
    a, b, c = (float(x) for x in axes)
    gt = gp_GTrsf(gp_Mat(a, 0, 0, 0, b, 0, 0, 0, c), gp_XYZ(0, 0, 0))
    shape = BRepBuilderAPI_GTransform(nurbs, gt, True).Shape()
    exp = TopExp_Explorer(shape, TopAbs_FACE)
    return static(TopoDS, "Face")(exp.Current())
