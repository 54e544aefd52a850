"""How the faces of a file meet: joins along shared edges, creases, free edges (issue: whole shells).

:func:`shell_topology` sews the chosen faces with OpenCascade's sewing (within the file's
tolerance or a given one; faces already in one shell come out as they are), then lists every
edge the sewn faces share: the two faces, its length, the largest gap between them along it
and the largest angle between their normals there. A join whose angle is above
``crease_deg`` (5 degrees by default) is a *crease*: the panel mesh must have edges on it and
fold along it. Edges of a single face are *free* (the outline of the design surface).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from OCP.BRep import BRep_Tool
from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Curve2d, BRepAdaptor_Surface
from OCP.BRepBuilderAPI import BRepBuilderAPI_Sewing
from OCP.GCPnts import GCPnts_AbscissaPoint
from OCP.gp import gp_Pnt, gp_Vec
from OCP.TopAbs import TopAbs_EDGE, TopAbs_FACE, TopAbs_REVERSED
from OCP.TopExp import TopExp
from OCP.TopoDS import TopoDS
from OCP.TopTools import TopTools_IndexedDataMapOfShapeListOfShape

from pqcad.cad._ocp import static

CREASE_DEG = 5.0


@dataclass
class Join:
    """An edge shared by two faces (indices in the file's face order)."""

    faces: tuple  # (i, j), i < j
    length: float  # model unit
    gap: float  # largest distance between the two faces' edge curves along it
    angle_deg: float  # largest angle between the two faces' normals along it
    crease: bool  # angle_deg > the crease threshold

    def to_dict(self) -> dict:
        return {"faces": list(self.faces), "length": self.length, "gap": self.gap,
                "angle_deg": self.angle_deg, "crease": self.crease}


@dataclass
class ShellTopology:
    """The joins and free edges of a set of faces, after sewing."""

    faces: list  # file face indices used
    joins: list = field(default_factory=list)  # Join
    free_edges: int = 0
    free_length: float = 0.0
    tolerance: float = 0.0
    crease_deg: float = CREASE_DEG

    @property
    def creases(self) -> list:
        return [j for j in self.joins if j.crease]

    def components(self) -> list:
        """Groups of faces connected through joins (lists of file face indices)."""
        parent = {f: f for f in self.faces}

        def root(f):
            while parent[f] != f:
                parent[f] = parent[parent[f]]
                f = parent[f]
            return f

        for j in self.joins:
            a, b = root(j.faces[0]), root(j.faces[1])
            parent[max(a, b)] = min(a, b)
        groups = {}
        for f in self.faces:
            groups.setdefault(root(f), []).append(f)
        return sorted(groups.values())

    def to_dict(self) -> dict:
        return {"faces": list(self.faces), "tolerance": self.tolerance, "crease_deg": self.crease_deg,
                "joins": [j.to_dict() for j in self.joins], "creases": len(self.creases),
                "free_edges": self.free_edges, "free_length": self.free_length,
                "components": self.components()}


def default_tolerance(cad, faces) -> float:
    """Sewing tolerance: 1e-4 of the faces' overall size, at least the largest edge tolerance."""
    from pqcad.cad.io import bounding_box

    boxes = [bounding_box(cad.faces[i]) for i in faces]
    boxes = [b for b in boxes if b is not None]
    lo = np.min([b[:3] for b in boxes], axis=0)
    hi = np.max([b[3:] for b in boxes], axis=0)
    edge_tol = max((BRep_Tool.Tolerance_s(TopoDS.Edge_s(e)) for i in faces for e in _edges(cad.faces[i])), default=0)
    return float(max(1e-4 * np.linalg.norm(hi - lo), 2.0 * edge_tol))


def shell_topology(cad, faces=None, crease_deg: float = CREASE_DEG, tolerance: float | None = None,
                   samples: int = 9) -> ShellTopology:
    """Sew ``faces`` (file indices, default all) of a :class:`pqcad.cad.CadFile` and list how they meet.

    Parameters
    ----------
    crease_deg : a join whose normals differ by more than this is a crease
    tolerance : sewing tolerance in the model unit (default :func:`default_tolerance`)
    samples : points per edge where gap and angle are measured
    """
    faces = list(range(len(cad.faces))) if faces is None else [int(i) for i in faces]
    tol = default_tolerance(cad, faces) if tolerance is None else float(tolerance)
    sew = BRepBuilderAPI_Sewing(tol)
    for i in faces:
        sew.Add(cad.faces[i])
    sew.Perform()
    shape = sew.SewedShape()
    sewn = {}  # hash of the sewn face -> file index
    for i in faces:
        f = sew.Modified(cad.faces[i]) if sew.IsModified(cad.faces[i]) else cad.faces[i]
        sewn[_key(f)] = i
    emap = TopTools_IndexedDataMapOfShapeListOfShape()
    static(TopExp, "MapShapesAndAncestors")(shape, TopAbs_EDGE, TopAbs_FACE, emap)
    out = ShellTopology(faces, tolerance=tol, crease_deg=float(crease_deg))
    for k in range(1, emap.Extent() + 1):
        edge = TopoDS.Edge_s(emap.FindKey(k))
        if BRep_Tool.Degenerated_s(edge):
            continue
        owners = [TopoDS.Face_s(s) for s in emap.FindFromIndex(k)]
        idx = sorted({sewn.get(_key(f), -1) for f in owners} - {-1})
        length = _length(edge)
        if len(idx) < 2:
            out.free_edges += 1
            out.free_length += length
            continue
        fa, fb = _owner(owners, sewn, idx[0]), _owner(owners, sewn, idx[1])
        gap, ang = _edge_measures(edge, fa, fb, samples)
        out.joins.append(Join((idx[0], idx[1]), length, gap, ang, ang > crease_deg))
    out.joins.sort(key=lambda j: (j.faces, -j.length))
    return out


def _key(shape):
    return shape.__hash__()


def _edges(face):
    from OCP.TopExp import TopExp_Explorer

    ex = TopExp_Explorer(face, TopAbs_EDGE)
    while ex.More():
        yield ex.Current()
        ex.Next()


def _owner(owners, sewn, index):
    return next(f for f in owners if sewn.get(_key(f)) == index)


def _length(edge) -> float:
    c = BRepAdaptor_Curve(edge)
    return float(static(GCPnts_AbscissaPoint, "Length")(c))


def _edge_measures(edge, fa, fb, samples):
    """Largest gap between the two faces' curves of ``edge`` and largest normal angle (degrees)."""
    c = BRepAdaptor_Curve(edge)
    t = np.linspace(c.FirstParameter(), c.LastParameter(), samples)
    gap, ang = 0.0, 0.0
    ca, cb = BRepAdaptor_Curve2d(edge, fa), BRepAdaptor_Curve2d(edge, fb)
    sa, sb = BRepAdaptor_Surface(fa), BRepAdaptor_Surface(fb)
    for x in t:
        pa, na = _point_normal(sa, ca, x, fa)
        pb, nb = _point_normal(sb, cb, x, fb)
        gap = max(gap, pa.Distance(pb))
        if na is not None and nb is not None:
            cosv = max(-1.0, min(1.0, float(np.dot(na, nb))))
            ang = max(ang, math.degrees(math.acos(cosv)))
    return float(gap), float(ang)


def _point_normal(surf, c2d, t, face):
    """Point and unit normal (face orientation) of ``surf`` at the pcurve ``c2d`` parameter ``t``."""
    uv = c2d.Value(t)
    p, du, dv = gp_Pnt(), gp_Vec(), gp_Vec()
    surf.D1(uv.X(), uv.Y(), p, du, dv)
    n = du.Crossed(dv)
    if n.Magnitude() < 1e-12:
        return p, None
    n.Normalize()
    s = -1.0 if face.Orientation() == TopAbs_REVERSED else 1.0
    return p, s * np.array([n.X(), n.Y(), n.Z()])
