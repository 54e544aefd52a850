"""Curves out of polylines: fitted B-spline edges (or polylines), points, and the LPC sketch as STEP."""
from __future__ import annotations

import numpy as np
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeEdge, BRepBuilderAPI_MakeVertex
from OCP.GeomAbs import GeomAbs_Shape
from OCP.GeomAPI import GeomAPI_PointsToBSpline, GeomAPI_ProjectPointOnCurve
from OCP.gp import gp_Pnt
from OCP.TColgp import TColgp_Array1OfPnt

from pqcad.cad.xcaf import Item, write_named_step
from pqcad.errors import InputError
from pqcad.geometry.polyline_fit import fit_polyline, polyline_nodes

LPC_COLOURS = {"max": (0.85, 0.1, 0.1), "min": (0.1, 0.3, 0.9)}  # the thesis bakes red max, blue min
UMBILIC_COLOURS = {"lemon": (0.1, 0.65, 0.1), "star": (1.0, 0.55, 0.0), "monstar": (0.6, 0.2, 0.8),
                   "unknown": (0.2, 0.2, 0.2)}


def fit_bspline_curve(points, tol: float):
    """A C2 B-spline curve through a polyline's nodes within ``tol`` (``GeomAPI_PointsToBSpline``).

    Returns
    -------
    Geom_BSplineCurve
    """
    P = np.asarray(points, float).reshape(-1, 3)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-12 * max(tol, 1e-300)])
    P = P[keep]
    if len(P) < 2:
        raise InputError("a curve needs at least two distinct points")
    arr = TColgp_Array1OfPnt(1, len(P))
    for i, p in enumerate(P):
        arr.SetValue(i + 1, gp_Pnt(*map(float, p)))
    cont = GeomAbs_Shape.GeomAbs_C2 if len(P) > 3 else GeomAbs_Shape.GeomAbs_C1
    fit = GeomAPI_PointsToBSpline(arr, 1 if len(P) == 2 else 3, 8, cont, float(tol))
    if not fit.IsDone():
        raise InputError("B-spline fitting of a polyline failed")
    return fit.Curve()


def curve_deviation(curve, points) -> float:
    """Largest distance of the points to the curve."""
    worst = 0.0
    for p in np.asarray(points, float).reshape(-1, 3):
        proj = GeomAPI_ProjectPointOnCurve(gp_Pnt(*map(float, p)), curve)
        if proj.NbPoints():
            worst = max(worst, proj.LowerDistance())
    return worst


#: the lines of a sketch are written within this fraction of the line spacing (or of ten
#: tracing steps, for a seed-grid sketch) of their traced nodes
SKETCH_TOL = 1e-3
#: at most this many nodes of a traced line go into the fitted curve (or the polyline)
SKETCH_MAX_POINTS = 256


def sketch_tolerance(sketch) -> float:
    """Default deviation allowed between a written curve and its traced nodes:
    ``SKETCH_TOL`` times the line spacing (``10 x step`` if the sketch has no spacing)."""
    p = getattr(sketch, "params", {}) or {}
    scale = p.get("spacing") or 10.0 * float(p.get("step") or 0.0)
    if not scale:
        segs = [np.median(np.linalg.norm(np.diff(ln.points, axis=0), axis=1)) for ln in sketch.lines
                if len(ln.points) > 1]
        scale = 10.0 * float(np.median(segs)) if segs else 1.0
    return SKETCH_TOL * float(scale)


def bspline_curve(degree: int, knots, poles):
    """A ``Geom_BSplineCurve`` from a full (clamped) knot vector and poles ``(m, 3)``."""
    from OCP.Geom import Geom_BSplineCurve
    from OCP.TColStd import TColStd_Array1OfInteger, TColStd_Array1OfReal

    t = np.asarray(knots, float)
    u, mult = np.unique(t, return_counts=True)
    P = np.asarray(poles, float).reshape(-1, 3)
    kn, mu = TColStd_Array1OfReal(1, len(u)), TColStd_Array1OfInteger(1, len(u))
    for i, (x, m) in enumerate(zip(u, mult)):
        kn.SetValue(i + 1, float(x))
        mu.SetValue(i + 1, int(m))
    arr = TColgp_Array1OfPnt(1, len(P))
    for i, p in enumerate(P):
        arr.SetValue(i + 1, gp_Pnt(*map(float, p)))
    return Geom_BSplineCurve(arr, kn, mu, int(degree))


def line_shape(points, tol: float, polyline: bool = False, max_points: int = SKETCH_MAX_POINTS):
    """One traced line as an edge (cubic B-spline) or a wire (polyline) within ``tol`` of
    every traced node, through a few dozen to a few hundred of them, not thousands
    (:func:`pqcad.geometry.polyline_fit.fit_polyline`, :func:`pqcad.geometry.polyline_fit.polyline_nodes`)."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakePolygon

    if not polyline:
        fit = fit_polyline(points, tol, max_points)
        return BRepBuilderAPI_MakeEdge(bspline_curve(fit.degree, fit.knots, fit.poles)).Edge()
    P = np.asarray(points, float).reshape(-1, 3)
    poly = BRepBuilderAPI_MakePolygon()
    last = None
    for p in P[polyline_nodes(P, tol, 4 * max_points)]:  # chords need more nodes than cubics
        if last is not None and np.linalg.norm(p - last) <= 1e-12 * max(tol, 1e-300):
            continue
        poly.Add(gp_Pnt(*map(float, p)))
        last = p
    if not poly.IsDone():
        raise InputError("a polyline needs at least two distinct points")
    return poly.Wire()


def sketch_items(sketch, tol: float | None = None, polylines: bool = False) -> list:
    """XCAF items for an LPC sketch: one edge per line (``LPC-max-0001``, red, layer ``LPC
    max``; ``LPC-min-...`` blue, layer ``LPC min``): a B-spline fitted within ``tol``
    (default :func:`sketch_tolerance`) of the traced nodes, or a polyline wire if
    ``polylines``; and one vertex per umbilic (``UMB-01-lemon``, layer ``umbilics``)."""
    items = []
    count = {"max": 0, "min": 0}
    t = tol if tol is not None else max(sketch_tolerance(sketch), 1e-9)
    for ln in sketch.lines:
        if len(ln.points) < 2:
            continue
        count[ln.family] += 1
        items.append(Item(line_shape(ln.points, t, polylines), f"LPC-{ln.family}-{count[ln.family]:04d}",
                          LPC_COLOURS[ln.family], f"LPC {ln.family}"))
    for k, u in enumerate(sketch.umbilics, 1):
        kind = getattr(u, "kind", "unknown")
        v = BRepBuilderAPI_MakeVertex(gp_Pnt(*map(float, u.point))).Vertex()
        items.append(Item(v, f"UMB-{k:02d}-{kind}", UMBILIC_COLOURS.get(kind, UMBILIC_COLOURS["unknown"]),
                          "umbilics"))
    return items


def write_sketch_step(path, sketch, tol: float | None = None, protect=(), polylines: bool = False) -> int:
    """Write an LPC sketch to STEP (named, coloured, layered curves and umbilic points).

    Each line is written within ``tol`` (default :func:`sketch_tolerance`, 1e-3 of the line
    spacing) of its traced nodes, as a fitted B-spline or, if ``polylines``, a polyline.

    Returns
    -------
    int, the number of items written
    """
    items = sketch_items(sketch, tol, polylines)
    if not items:
        raise InputError("the sketch has no line and no umbilic to write", path)
    write_named_step(path, items, sketch.unit, protect=protect)
    return len(items)


def edge_polylines(shape, samples_per_edge: int = 200) -> list:
    """Every edge of a shape sampled as a 3D polyline (for curve control objects)."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp
    from OCP.TopTools import TopTools_IndexedMapOfShape
    from OCP.TopoDS import TopoDS

    from pqcad.cad._ocp import static

    emap = TopTools_IndexedMapOfShape()
    static(TopExp, "MapShapes")(shape, TopAbs_EDGE, emap)
    out = []
    for i in range(emap.Size()):
        c = BRepAdaptor_Curve(static(TopoDS, "Edge")(emap.FindKey(i + 1)))
        ts = np.linspace(c.FirstParameter(), c.LastParameter(), samples_per_edge)
        out.append(np.array([(p.X(), p.Y(), p.Z()) for p in (c.Value(float(t)) for t in ts)]))
    return out
