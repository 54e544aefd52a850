"""Panel solids in OpenCascade, named and coloured STEP output, and verification on re-read.

The geometry comes from :func:`pqcad.fabricate.panels.build_panels` (numpy); this module only turns
its corner arrays into B-rep:

* square edges without a gap: the bottom cap polygon (``BRepBuilderAPI_MakePolygon``) on its
  exact plane, extruded by ``t`` along the outward normal (``BRepPrimAPI_MakePrism``);
* mitred edges or a joint gap: the ``2 s`` corners computed in numpy, ``3 s`` shared edges
  and ``s + 2`` planar faces built directly on their exact planes (outward normals), one
  closed shell, one solid;
* zero thickness: one planar face per panel.

:func:`write_panels_step` writes one named (``P-0001`` / ``R03-C07``) solid per panel,
coloured by planarity (green -> yellow -> red), on the layer ``"panels"``: solids in an SI
unit as compact faceted B-rep (:mod:`pqcad.cad.step_text`, ~3.5 KB a panel: each corner
once, one plane per face), otherwise (faces, other units, with the design surface on the
layer ``"design surface"``) through :func:`pqcad.cad.xcaf.write_named_step` (AP214, atomic,
never over an input). :func:`verify_step` reads the file back and checks counts, names,
validity, planarity of every face, volumes and corner positions, raising
:class:`~pqcad.errors.InputError` with a one-line summary on failure: faceted files by an
OpenCascade parse of the whole file, a streamed parse of every panel and OpenCascade
transfers of a spread sample, one shape at a time (no second document); others by an
XCAF re-read.
"""
from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from OCP.BRep import BRep_Builder, BRep_Tool
from OCP.BRepBuilderAPI import (
    BRepBuilderAPI_MakeEdge,
    BRepBuilderAPI_MakeFace,
    BRepBuilderAPI_MakePolygon,
    BRepBuilderAPI_MakeVertex,
    BRepBuilderAPI_MakeWire,
)
from OCP.BRepCheck import BRepCheck_Analyzer
from OCP.BRepGProp import BRepGProp
from OCP.BRepPrimAPI import BRepPrimAPI_MakePrism
from OCP.Geom import Geom_Plane
from OCP.gp import gp_Dir, gp_Pln, gp_Pnt, gp_Vec
from OCP.GProp import GProp_GProps
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.Interface import Interface_Static
from OCP.ShapeAnalysis import ShapeAnalysis_ShapeTolerance
from OCP.STEPControl import STEPControl_Reader
from OCP.TopAbs import TopAbs_FACE, TopAbs_SOLID, TopAbs_VERTEX
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Shape, TopoDS_Shell, TopoDS_Solid
from OCP.TopTools import TopTools_IndexedMapOfShape

from pqcad.cad._ocp import static
from pqcad.cad.io import _check_complete, _check_readable, _occt_code, _step_unit
from pqcad.cad.step_text import FACETED_UNITS, faceted_step_text, is_faceted_panels, parse_panels
from pqcad.cad.xcaf import Item, read_named_step, write_named_step
from pqcad.errors import InputError
from pqcad.io_util import open_atomic
from pqcad.mesh.metrics import planarity_colors
from pqcad.units import canonical_unit

__all__ = ["expected_from_panels", "panel_shape", "panel_shapes", "verify_step", "write_panels_step"]

PANEL_LAYER = "panels"
SURFACE_LAYER = "design surface"
SURFACE_NAME = "design surface"


def _pnt(p):
    return gp_Pnt(float(p[0]), float(p[1]), float(p[2]))


def _pln(p, n):
    return gp_Pln(_pnt(p), gp_Dir(float(n[0]), float(n[1]), float(n[2])))


def _polygon_face(P, n):
    poly = BRepBuilderAPI_MakePolygon()
    for p in P:
        poly.Add(_pnt(p))
    poly.Close()
    mk = BRepBuilderAPI_MakeFace(_pln(P[0], n), poly.Wire(), True)
    if not mk.IsDone():
        raise InputError("OpenCascade could not make a planar panel face")
    return mk.Face()


def _mitred_solid(bot, top, n, S):
    """Solid from two caps (``s`` corners each) and ``s`` side plane normals (outward)."""
    s = len(bot)
    vb = [BRepBuilderAPI_MakeVertex(_pnt(p)).Vertex() for p in bot]
    vt = [BRepBuilderAPI_MakeVertex(_pnt(p)).Vertex() for p in top]
    eb = [BRepBuilderAPI_MakeEdge(vb[j], vb[(j + 1) % s]).Edge() for j in range(s)]
    et = [BRepBuilderAPI_MakeEdge(vt[j], vt[(j + 1) % s]).Edge() for j in range(s)]
    ev = [BRepBuilderAPI_MakeEdge(vb[j], vt[j]).Edge() for j in range(s)]

    def face(edges, p, nrm):
        w = BRepBuilderAPI_MakeWire()
        for e in edges:
            w.Add(e)
        mk = BRepBuilderAPI_MakeFace(_pln(p, nrm), w.Wire(), True)
        if not mk.IsDone():
            raise InputError("OpenCascade could not make a mitred panel face")
        return mk.Face()

    faces = [face(eb, bot[0], -n), face(et, top[0], n)]
    for j in range(s):
        faces.append(face([eb[j], ev[(j + 1) % s], et[j], ev[j]], top[j], S[j]))
    b = BRep_Builder()
    shell = TopoDS_Shell()
    b.MakeShell(shell)
    for f in faces:
        b.Add(shell, f)
    shell.Closed(True)
    solid = TopoDS_Solid()
    b.MakeSolid(solid)
    b.Add(solid, shell)
    return solid


def panel_shape(panels, i: int) -> TopoDS_Shape:
    """The B-rep of panel ``i``: a solid, or a planar face for zero thickness."""
    s = int(panels.sizes[i])
    n = panels.normal[i]
    if not panels.solid:
        return _polygon_face(panels.outline[i, :s], n)
    if panels.edges == "square" and panels.gap == 0.0:
        base = _polygon_face(panels.bottom[i, :s], n)
        t = panels.thickness
        mk = BRepPrimAPI_MakePrism(base, gp_Vec(float(n[0] * t), float(n[1] * t), float(n[2] * t)))
        return mk.Shape()
    return _mitred_solid(panels.bottom[i, :s], panels.top[i, :s], n, panels.side_normal[i, :s])


def panel_shapes(panels) -> list:
    """All panel shapes, in panel order."""
    return [panel_shape(panels, i) for i in range(panels.count)]


def _as_shape(obj):
    if obj is None:
        return None
    if isinstance(obj, TopoDS_Shape):
        return obj
    for attr in ("face", "wrapped"):  # pqcad.cad.Surface, cadquery objects
        inner = getattr(obj, attr, None)
        if isinstance(inner, TopoDS_Shape):
            return inner
    val = getattr(obj, "val", None)  # cadquery Workplane
    if callable(val):
        return _as_shape(val())
    raise InputError(f"design surface must be an OpenCascade shape, got {type(obj).__name__}")


#: relative rounding of a coordinate in a STEP file (OpenCascade writes 13 significant digits)
COORD_ROUNDING = 1e-12


def planarity_rgb(panels) -> np.ndarray:
    """``(m, 3)`` sRGB colours 0..1 of a :class:`pqcad.fabricate.panels.Panels` set: green
    (planar) -> yellow (half the tolerance) -> red (at or beyond the tolerance; flagged
    panels are red)."""
    r = np.asarray(panels.planarity_ratio, dtype=np.float64)
    C = planarity_colors(np.nan_to_num(r, posinf=10.0), 1.0).astype(np.float64) / 255.0
    C[panels.flagged] = (1.0, 0.0, 0.0)
    return C


def expected_from_panels(panels, unit: str) -> dict:
    """What :func:`verify_step` checks a re-read file against (JSON-able)."""
    return {
        "unit": canonical_unit(unit),
        "count": panels.count,
        "kind": "solid" if panels.solid else "face",
        "names": list(panels.ids),
        "sizes": [int(s) for s in panels.sizes],
        "edges": panels.edges,
        "thickness": panels.thickness,
        "gap": panels.gap,
        "areas": [float(a) for a in panels.area],
        "volumes": [float(v) for v in panels.volume] if panels.solid else [0.0] * panels.count,
        "size": float(np.linalg.norm(np.diff(panels.bbox(), axis=0))),
        "reach": float(np.abs(panels.bbox()).max()),  # the coordinates' magnitude (site coordinates)
    }


def _surface_step_text(surface, unit) -> str:
    """The design surface alone as STEP text, written by OpenCascade's XCAF writer."""
    with tempfile.TemporaryDirectory(prefix="pqcad-surface-") as tmp:
        p = Path(tmp) / "surface.step"
        write_named_step(p, [Item(surface, SURFACE_NAME, (0.6, 0.6, 0.65), SURFACE_LAYER)], unit)
        return p.read_text(encoding="latin-1")


def write_panels_step(path, panels: Panels, unit: str, surface_face=None, protect=()) -> dict:
    """Write one named, planarity-coloured solid (or face, for ``t = 0``) per panel to STEP.

    Solids in an SI unit, inches or feet, with ASCII names, are written as compact faceted B-rep
    (:func:`pqcad.cad.step_text.faceted_step_text`, ~3.4 KB a quad panel; the design
    surface, written by OpenCascade, appended); faces, other units or other names go through OpenCascade's XCAF writer
    (:func:`pqcad.cad.xcaf.write_named_step`, ~10 KB a panel).

    Parameters
    ----------
    path : output file (written atomically; never over a file in ``protect``)
    panels : :class:`pqcad.fabricate.panels.Panels`
    unit : model unit, declared in the file (coordinates are written as they are)
    surface_face : OCP shape (or :class:`pqcad.cad.Surface`), optional
        The design surface, added as ``"design surface"`` on the layer ``"design surface"``.
    protect : input paths the output must not replace

    Returns
    -------
    dict
        :func:`expected_from_panels` plus ``path``, ``bytes``, ``build_s``, ``write_s``,
        ``design_surface``, ``format`` (``"faceted"`` or ``"xcaf"``): pass it to :func:`verify_step`.
    """
    path = Path(path)
    try:
        u = canonical_unit(unit)
    except InputError as exc:
        raise InputError(str(exc), path) from None
    if panels.solid and not panels.thickness > 0:
        raise InputError(f"thickness must be > 0 for solid panels, got {panels.thickness}", path)
    surface = _as_shape(surface_face)
    t0 = time.perf_counter()
    colors = planarity_rgb(panels)
    if panels.solid and u in FACETED_UNITS and all(n.isascii() for n in panels.ids):
        fmt = "faceted"
        extra = None if surface is None else _surface_step_text(surface, u)
        text = faceted_step_text(panels, u, colors, PANEL_LAYER, extra=extra)
        t1 = time.perf_counter()
        with open_atomic(path, protect, encoding="latin-1") as fh:
            fh.write(text)
    else:
        fmt = "xcaf"
        items = [Item(panel_shape(panels, i), panels.ids[i], tuple(colors[i]), PANEL_LAYER)
                 for i in range(panels.count)]
        if surface is not None:
            items.append(Item(surface, SURFACE_NAME, (0.6, 0.6, 0.65), SURFACE_LAYER))
        t1 = time.perf_counter()
        write_named_step(path, items, u, protect=protect)
    t2 = time.perf_counter()
    out = expected_from_panels(panels, u)
    out.update({"path": str(path), "bytes": path.stat().st_size, "build_s": t1 - t0,
                "write_s": t2 - t1, "design_surface": surface is not None, "format": fmt})
    return out


# ----------------------------------------------------------------------------------------
# verification
# ----------------------------------------------------------------------------------------
def _subshapes(shape, kind):
    m = TopTools_IndexedMapOfShape()
    static(TopExp, "MapShapes")(shape, kind, m)
    return [m.FindKey(i + 1) for i in range(m.Size())]


def _short(names, limit=6):
    more = f" +{len(names) - limit} more" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


@dataclass
class _Read:
    """What the re-read says about one panel (from OpenCascade or from the streamed parse)."""

    name: str
    layer: str | None
    structure_ok: bool      # one solid with s + 2 faces (one face for t = 0)
    valid: bool             # BRepCheck (OCCT) / closed, consistently oriented polyhedron (parse)
    plane_dev: float        # worst distance of a face's vertices to its plane and best-fit plane
    volume: float | None
    points: np.ndarray      # (p, 3) vertices


def _plane_deviation(groups) -> float:
    """Worst distance of face vertices to their stated plane and to their best-fit plane.

    ``groups``: list of ``(P (f, c, 3), planes (f, 6))`` batches of faces with ``c`` vertices.
    """
    worst = 0.0
    for P, planes in groups:
        n = planes[:, 3:] / np.linalg.norm(planes[:, 3:], axis=1, keepdims=True)
        d = np.abs(np.einsum("fci,fi->fc", P - planes[:, None, :3], n)).max()
        if P.shape[1] >= 4:
            Q = P - P.mean(axis=1, keepdims=True)
            _, _, vt = np.linalg.svd(Q, full_matrices=False)
            d = max(d, np.abs(np.einsum("fci,fi->fc", Q, vt[:, -1, :])).max())
        worst = max(worst, float(d))
    return worst


def _shape_read(shape, name, layer, s, solid_kind, max_tol=np.inf) -> _Read:
    """:class:`_Read` of an OpenCascade shape: counts, BRepCheck and tolerances (at most
    ``max_tol``), planes, volume, vertices."""
    solids = _subshapes(shape, TopAbs_SOLID)
    faces = _subshapes(shape, TopAbs_FACE)
    if solid_kind:
        ok = len(solids) == 1 and (s is None or len(faces) == s + 2)
    else:
        ok = not solids and len(faces) == 1
    vmap = TopTools_IndexedMapOfShape()
    static(TopExp, "MapShapes")(shape, TopAbs_VERTEX, vmap)
    X = np.empty((vmap.Size(), 3))
    for q in range(vmap.Size()):
        p = static(BRep_Tool, "Pnt")(static(TopoDS, "Vertex")(vmap.FindKey(q + 1)))
        X[q] = p.X(), p.Y(), p.Z()
    dev = 0.0
    for f in faces:
        face = static(TopoDS, "Face")(f)
        surf = static(BRep_Tool, "Surface")(face)
        if not isinstance(surf, Geom_Plane):
            dev = np.inf
            continue
        pl = surf.Pln()
        loc, d = pl.Location(), pl.Axis().Direction()
        ex = TopExp_Explorer(face, TopAbs_VERTEX)
        idx = set()
        while ex.More():
            idx.add(vmap.FindIndex(ex.Current()) - 1)
            ex.Next()
        P = X[sorted(idx)][None]
        dev = max(dev, _plane_deviation([(P, np.array([[loc.X(), loc.Y(), loc.Z(), d.X(), d.Y(), d.Z()]]))]))
    vol = None
    if solid_kind:
        props = GProp_GProps()
        static(BRepGProp, "VolumeProperties")(shape, props)
        vol = float(props.Mass())
    valid = BRepCheck_Analyzer(shape).IsValid() and ShapeAnalysis_ShapeTolerance().Tolerance(shape, 1) <= max_tol
    return _Read(name, layer, ok, valid, dev, vol, X)


def _parsed_read(pp, s) -> _Read:
    """:class:`_Read` of a streamed-parsed faceted panel (numpy checks only)."""
    loops = pp.loops
    directed = [(f[j], f[(j + 1) % len(f)]) for f in loops for j in range(len(f))]
    closed = len(set(directed)) == len(directed) and {(b, a) for a, b in directed} == set(directed)
    ok = s is None or len(loops) == s + 2
    X = pp.points
    groups = {}
    for q, f in enumerate(loops):
        groups.setdefault(len(f), []).append(q)
    dev = _plane_deviation([(X[[loops[q] for q in qs]], pp.planes[qs]) for qs in groups.values()])
    tri = np.array([(q, f[0], f[j], f[j + 1]) for q, f in enumerate(loops) for j in range(1, len(f) - 1)])
    A = X[tri[:, 1]] - X.mean(axis=0)
    C = np.cross(X[tri[:, 2]] - X[tri[:, 1]], X[tri[:, 3]] - X[tri[:, 1]])  # 2 x fan triangle areas
    vol = float(np.einsum("ti,ti->", A, C)) / 6.0  # divergence theorem over the (outward) loops
    area = np.zeros((len(loops), 3))
    np.add.at(area, tri[:, 0], C)
    normals_out = bool(np.all(np.einsum("fi,fi->f", area, pp.planes[:, 3:]) > 0))
    return _Read(pp.name, pp.layer, ok and pp.styled, closed and normals_out and vol > 0, dev, vol, X)


def _expected(expected, unit):
    panels = expected if hasattr(expected, "coords2d") else None  # a Panels set (pqcad.fabricate.panels)
    if panels is not None:
        exp = expected_from_panels(panels, unit or "m")
        exp["unit"] = canonical_unit(unit) if unit else None  # None: the file's unit
        return panels, exp
    exp = dict(expected)
    if unit is not None:
        exp["unit"] = canonical_unit(unit)
    return None, exp


class _Judge:
    """Collects the per-panel findings of a re-read against the expectation."""

    def __init__(self, exp, panels, tol, vol_tol):
        self.exp, self.panels, self.tol, self.vol_tol = exp, panels, tol, vol_tol
        self.by_name = {nm: i for i, nm in enumerate(exp.get("names") or [])}
        self.bad = {k: [] for k in ("count", "invalid", "plane", "volume", "corner")}
        self.worst = {"plane": 0.0, "volume": 0.0, "corner": 0.0}

    def index(self, j, name):
        n = int(self.exp["count"])
        return self.by_name.get(name, j if j < n else None)

    def add(self, j, r: _Read) -> None:
        label = r.name or f"#{j + 1}"
        i = self.index(j, r.name)
        if not r.structure_ok:
            self.bad["count"].append(label)
        if not r.valid:
            self.bad["invalid"].append(label)
        self.worst["plane"] = max(self.worst["plane"], r.plane_dev)
        if not r.plane_dev <= self.tol:
            self.bad["plane"].append(label)
        volumes = self.exp.get("volumes")
        if r.volume is not None and volumes is not None and i is not None:
            ref = float(volumes[i])
            err = abs(r.volume - ref) / abs(ref) if ref else abs(r.volume)
            self.worst["volume"] = max(self.worst["volume"], err)
            if not err <= self.vol_tol:
                self.bad["volume"].append(label)
        if self.panels is not None and i is not None:
            P, s = self.panels, int(self.panels.sizes[i])
            want = np.concatenate([P.bottom[i, :s], P.top[i, :s]]) if P.solid else P.outline[i, :s]
            X = r.points
            dmin = float(np.sqrt(((want[:, None] - X[None]) ** 2).sum(-1)).min(axis=1).max()) if len(X) else np.inf
            self.worst["corner"] = max(self.worst["corner"], dmin)
            if not dmin <= self.tol:
                self.bad["corner"].append(label)

    def failures(self, prefix="") -> list:
        b, w, tol = self.bad, self.worst, self.tol
        solid = self.exp.get("kind", "solid") == "solid"
        out = []
        if b["count"]:
            what = "one solid with s+2 faces" if solid else "one face"
            out.append(f"{len(b['count'])} panels are not {what} ({_short(b['count'])})")
        if b["invalid"]:
            out.append(f"{len(b['invalid'])} panels invalid by BRepCheck, tolerance or orientation "
                       f"({_short(b['invalid'])})")
        if b["plane"]:
            out.append(f"{len(b['plane'])} panels with a face not planar within {tol:.3g} "
                       f"(worst {w['plane']:.3g}; {_short(b['plane'])})")
        if b["volume"]:
            out.append(f"{len(b['volume'])} panel volumes off by more than {self.vol_tol:g} relative "
                       f"(worst {w['volume']:.3g}; {_short(b['volume'])})")
        if b["corner"]:
            out.append(f"{len(b['corner'])} panels with corners moved more than {tol:.3g} "
                       f"(worst {w['corner']:.3g}; {_short(b['corner'])})")
        return [prefix + f for f in out]


def _name_failures(names, exp) -> list:
    out = []
    n_exp = int(exp["count"])
    if len(names) != n_exp:
        out.append(f"{len(names)} panels in the file, {n_exp} expected")
    exp_names = list(exp.get("names") or [])
    if exp_names and names != exp_names:
        missing = [nm for nm in exp_names if nm not in set(names)]
        extra = [nm for nm in names if nm not in set(exp_names)]
        if missing or extra:
            out.append(f"names differ ({len(missing)} missing: {_short(missing)}; "
                       f"{len(extra)} unexpected: {_short(extra)})")
        else:
            out.append("names in a different order")
    unnamed = [i for i, nm in enumerate(names) if not nm]
    if unnamed:
        out.append(f"{len(unnamed)} panels without a name")
    return out


def _open_reader(path):
    """OpenCascade parses the whole file (syntax and entities); returns the reader and unit."""
    _check_readable(path)
    _check_complete(path, "step")
    reader = STEPControl_Reader()
    if reader.ReadFile(str(path)) != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise InputError("not a readable STEP file", path)
    return reader, _step_unit(reader, path)


def _occt_sample(reader, unit, path, sample, count):
    """Transfer ``sample`` evenly spread roots among the first ``count`` (the panels) of a
    parsed file through OpenCascade, one at a time. Returns the number of roots and
    ``[(root index, shape or None)]``."""
    n = reader.NbRootsForTransfer()
    m = min(n, count)
    picks = sorted(set(np.linspace(0, m - 1, min(m, sample)).round().astype(int).tolist())) if m else []
    out = []
    Interface_Static.SetCVal_s("xstep.cascade.unit", _occt_code(unit, path))
    try:
        for k in picks:
            reader.ClearShapes()
            if not reader.TransferRoot(k + 1):
                out.append((k, None))
                continue
            out.append((k, reader.OneShape()))
    finally:
        Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")
    return n, out


def _verify_faceted(path, exp, judge, sample):
    """Streamed re-read of a faceted panel file: every panel parsed, ``sample`` through OCCT."""
    reader, file_unit = _open_reader(path)
    parsed, others = parse_panels(path.read_text(encoding="latin-1"))
    sizes = exp.get("sizes")
    for j, pp in enumerate(parsed):
        i = judge.index(j, pp.name)
        judge.add(j, _parsed_read(pp, int(sizes[i]) if (sizes is not None and i is not None) else None))
    failures = _name_failures([pp.name for pp in parsed], exp)
    off_layer = [pp.name for pp in parsed if pp.layer != PANEL_LAYER]
    if off_layer:
        failures.append(f"{len(off_layer)} panels not on the layer {PANEL_LAYER!r} ({_short(off_layer)})")
    failures += judge.failures()
    n_roots, shapes = _occt_sample(reader, file_unit, path, sample, len(parsed))
    if n_roots != len(parsed) + len(others):
        failures.append(f"OpenCascade finds {n_roots} shapes, the parse {len(parsed) + len(others)}")
    occt = _Judge(exp, judge.panels, judge.tol, judge.vol_tol)
    for k, shape in shapes:
        name = parsed[k].name if k < len(parsed) else ""
        if shape is None:
            occt.bad["count"].append(name or f"#{k + 1}")
            continue
        i = occt.index(k, name)
        s = int(sizes[i]) if (sizes and i is not None) else None
        occt.add(k, _shape_read(shape, name, PANEL_LAYER, s, True, 1e-6 * float(exp.get("size") or 1.0)))
    failures += occt.failures("OpenCascade re-read: ")
    for key in judge.worst:
        judge.worst[key] = max(judge.worst[key], occt.worst[key])
    surf = [nm for nm in others if nm == SURFACE_NAME]
    return file_unit, len(parsed), surf, len(judge.bad["invalid"]) + len(occt.bad["invalid"]), len(shapes), failures


def _verify_xcaf(path, exp, judge):
    """Full re-read through XCAF (names, colours, layers) and OpenCascade checks of every shape."""
    items, file_unit = read_named_step(path)
    surf = [it for it in items if it.layer == SURFACE_LAYER or it.name == SURFACE_NAME]
    pitems = [it for it in items if not (it.layer == SURFACE_LAYER or it.name == SURFACE_NAME)]
    solid_kind = exp.get("kind", "solid") == "solid"
    sizes = exp.get("sizes")
    for j, it in enumerate(pitems):
        i = judge.index(j, it.name)
        s = int(sizes[i]) if (sizes is not None and i is not None) else None
        judge.add(j, _shape_read(it.shape, it.name, it.layer, s, solid_kind))
    failures = _name_failures([it.name for it in pitems], exp) + judge.failures()
    return file_unit, len(pitems), surf, len(judge.bad["invalid"]), len(pitems), failures


def verify_step(path, expected, unit=None, raise_on_fail=True, rel_tol=1e-9, vol_tol=1e-6,
                sample=256) -> dict:
    """Read a panel STEP back and check it against what was written.

    Parameters
    ----------
    path : the STEP file
    expected : dict from :func:`write_panels_step` / :func:`expected_from_panels`, or the
        :class:`pqcad.fabricate.panels.Panels` itself (adds the corner-position check; give ``unit``,
        otherwise the file's unit is taken as the panels' unit)
    raise_on_fail : raise :class:`InputError` (one-line summary) when a check fails
    sample : faceted files: how many panels (evenly spread) OpenCascade transfers one by one

    Checks: declared unit; panel count; names (same, same order); per panel one solid with
    ``s + 2`` faces (one face for ``t = 0``), validity, every face planar (its vertices within
    ``rel_tol x size`` (plus :data:`COORD_ROUNDING` of the largest coordinate) of its plane and of their best-fit plane), volume within ``vol_tol``
    relative, with :class:`Panels` every corner within ``rel_tol x size`` of a vertex.
    Faceted files (:mod:`pqcad.cad.step_text`): OpenCascade parses the whole file, every
    panel is checked from a streamed parse (closed, outward, consistently oriented
    polyhedron; layer and colour present) and ``sample`` panels are transferred through
    OpenCascade (BRepCheck, planes, volume, corners). Other files: an XCAF re-read with
    OpenCascade checks of every panel.

    Returns
    -------
    dict : ``ok``, counts, worst deviations, ``failures`` (list of str), timings.
    """
    path = Path(path)
    t0 = time.perf_counter()
    with open(path, "rb") as fh:
        faceted = is_faceted_panels(fh.read(512).decode("latin-1"))
    panels, exp = _expected(expected, unit)
    # relative to the model's size, plus the rounding of coordinates far from the origin (a
    # georeferenced model 1e6 m out): OpenCascade's STEP writer keeps 13 significant digits
    tol = rel_tol * float(exp.get("size") or 1.0) + COORD_ROUNDING * float(exp.get("reach") or 0.0)
    judge = _Judge(exp, panels, tol, vol_tol)
    if faceted:
        file_unit, count, surf, invalid, occt_n, failures = _verify_faceted(path, exp, judge, sample)
    else:
        file_unit, count, surf, invalid, occt_n, failures = _verify_xcaf(path, exp, judge)
    if exp.get("unit") is None:
        exp["unit"] = file_unit
    if canonical_unit(exp["unit"]) != file_unit:
        failures.insert(0, f"unit {file_unit} in the file, {exp['unit']} expected")
    if exp.get("design_surface") and not surf:
        failures.append("design surface missing")
    t1 = time.perf_counter()
    report = {
        "path": str(path), "ok": not failures, "unit": file_unit, "count": count,
        "expected": int(exp["count"]), "kind": exp.get("kind", "solid"), "format": "faceted" if faceted else "xcaf",
        "design_surface": bool(surf), "invalid": invalid, "occt_checked": occt_n,
        "max_face_plane_deviation": judge.worst["plane"], "max_volume_rel_error": judge.worst["volume"],
        "max_corner_deviation": judge.worst["corner"] if panels is not None else None,
        "tolerance": tol, "failures": failures, "read_s": t1 - t0, "check_s": 0.0,
    }
    if failures and raise_on_fail:
        raise InputError("STEP verification failed: " + "; ".join(failures), path)
    return report
