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
coloured by planarity (green -> yellow -> red), through
:func:`pqcad.cad.xcaf.write_named_step` (AP214, atomic, never over an input), optionally
with the design surface on the layer ``"design surface"``. :func:`verify_step` reads the
file back and checks counts, names, validity, planarity of every face, volumes and corner
positions, raising :class:`~pqcad.errors.InputError` with a one-line summary on failure.
"""
from __future__ import annotations

import time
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
from OCP.TopAbs import TopAbs_FACE, TopAbs_SOLID, TopAbs_VERTEX
from OCP.TopExp import TopExp, TopExp_Explorer
from OCP.TopoDS import TopoDS, TopoDS_Shape, TopoDS_Shell, TopoDS_Solid
from OCP.TopTools import TopTools_IndexedMapOfShape

from pqcad.errors import InputError
from pqcad.fabricate.panels import Panels, planarity_rgb
from pqcad.units import canonical_unit
from pqcad.cad._ocp import static
from pqcad.cad.xcaf import Item, read_named_step, write_named_step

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


def panel_shape(panels: Panels, i: int) -> TopoDS_Shape:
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


def panel_shapes(panels: Panels) -> list:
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


def expected_from_panels(panels: Panels, unit: str) -> dict:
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
    }


def write_panels_step(path, panels: Panels, unit: str, surface_face=None, protect=()) -> dict:
    """Write one named, planarity-coloured solid (or face, for ``t = 0``) per panel to STEP.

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
        ``design_surface``: pass it to :func:`verify_step`.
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
    items = [Item(panel_shape(panels, i), panels.ids[i], tuple(colors[i]), PANEL_LAYER)
             for i in range(panels.count)]
    if surface is not None:
        items.append(Item(surface, SURFACE_NAME, (0.6, 0.6, 0.65), SURFACE_LAYER))
    t1 = time.perf_counter()
    write_named_step(path, items, u, protect=protect)
    t2 = time.perf_counter()
    out = expected_from_panels(panels, u)
    out.update({"path": str(path), "bytes": path.stat().st_size, "build_s": t1 - t0,
                "write_s": t2 - t1, "design_surface": surface is not None})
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


def verify_step(path, expected, unit=None, raise_on_fail=True, rel_tol=1e-9, vol_tol=1e-6) -> dict:
    """Read a panel STEP back and check it against what was written.

    Parameters
    ----------
    path : the STEP file
    expected : dict from :func:`write_panels_step` / :func:`expected_from_panels`, or the
        :class:`pqcad.fabricate.panels.Panels` itself (adds the corner-position check; give ``unit``,
        otherwise the file's unit is taken as the panels' unit)
    raise_on_fail : raise :class:`InputError` (one-line summary) when a check fails

    Checks: declared unit; panel count (items outside the design-surface layer); names
    (same, same order); one solid per item (one face for ``t = 0``) with ``s + 2`` faces;
    ``BRepCheck_Analyzer`` validity; every face a plane, its vertices within
    ``rel_tol x size`` of one plane; volume within ``vol_tol`` relative of the expected one
    (``area x t`` for square edges); with :class:`Panels`, every corner within
    ``rel_tol x size`` of a vertex of the solid.

    Returns
    -------
    dict : ``ok``, counts, worst deviations, ``failures`` (list of str), timings.
    """
    path = Path(path)
    panels = expected if isinstance(expected, Panels) else None
    t0 = time.perf_counter()
    items, file_unit = read_named_step(path)
    t1 = time.perf_counter()
    if panels is not None:
        exp = expected_from_panels(panels, unit or file_unit)
    else:
        exp = dict(expected)
        if unit is not None:
            exp["unit"] = canonical_unit(unit)
    size = float(exp.get("size") or 1.0)
    tol = rel_tol * size
    failures = []
    if exp.get("unit") and canonical_unit(exp["unit"]) != file_unit:
        failures.append(f"unit {file_unit} in the file, {exp['unit']} expected")
    surf = [it for it in items if it.layer == SURFACE_LAYER or it.name == SURFACE_NAME]
    pitems = [it for it in items if not (it.layer == SURFACE_LAYER or it.name == SURFACE_NAME)]
    if exp.get("design_surface") and not surf:
        failures.append("design surface missing")
    n_exp = int(exp["count"])
    if len(pitems) != n_exp:
        failures.append(f"{len(pitems)} panels in the file, {n_exp} expected")
    names = [it.name for it in pitems]
    exp_names = list(exp.get("names") or [])
    if exp_names and names != exp_names:
        missing = [nm for nm in exp_names if nm not in set(names)]
        extra = [nm for nm in names if nm not in set(exp_names)]
        if missing or extra:
            failures.append(f"names differ ({len(missing)} missing: {_short(missing)}; "
                            f"{len(extra)} unexpected: {_short(extra)})")
        else:
            failures.append("names in a different order")
    unnamed = [i for i, nm in enumerate(names) if not nm]
    if unnamed:
        failures.append(f"{len(unnamed)} panels without a name")
    by_name = {nm: i for i, nm in enumerate(exp_names)}
    solid_kind = exp.get("kind", "solid") == "solid"
    sizes = exp.get("sizes")
    volumes = exp.get("volumes")
    bad_count, invalid, badvol, badpos = [], [], [], []
    worst_vol, worst_pos = 0.0, 0.0
    face_owner, face_pts, face_planes, not_plane = [], [], [], set()
    for j, it in enumerate(pitems):
        label = it.name or f"#{j + 1}"
        i = by_name.get(it.name, j if j < n_exp else None)
        shape = it.shape
        solids = _subshapes(shape, TopAbs_SOLID)
        faces = _subshapes(shape, TopAbs_FACE)
        s = int(sizes[i]) if (sizes is not None and i is not None) else None
        if solid_kind:
            if len(solids) != 1 or (s is not None and len(faces) != s + 2):
                bad_count.append(label)
        elif solids or len(faces) != 1:
            bad_count.append(label)
        if not BRepCheck_Analyzer(shape).IsValid():
            invalid.append(label)
        vmap = TopTools_IndexedMapOfShape()
        static(TopExp, "MapShapes")(shape, TopAbs_VERTEX, vmap)
        X = np.empty((vmap.Size(), 3))
        for q in range(vmap.Size()):
            p = static(BRep_Tool, "Pnt")(static(TopoDS, "Vertex")(vmap.FindKey(q + 1)))
            X[q] = p.X(), p.Y(), p.Z()
        for f in faces:
            face = static(TopoDS, "Face")(f)
            surf = static(BRep_Tool, "Surface")(face)
            if not isinstance(surf, Geom_Plane):
                not_plane.add(j)
                continue
            pl = surf.Pln()
            loc, d = pl.Location(), pl.Axis().Direction()
            ex = TopExp_Explorer(face, TopAbs_VERTEX)
            idx = set()
            while ex.More():
                idx.add(vmap.FindIndex(ex.Current()) - 1)
                ex.Next()
            face_owner.append(j)
            face_pts.append(X[sorted(idx)])
            face_planes.append((loc.X(), loc.Y(), loc.Z(), d.X(), d.Y(), d.Z()))
        if solid_kind and volumes is not None and i is not None:
            props = GProp_GProps()
            static(BRepGProp, "VolumeProperties")(shape, props)
            vol = float(props.Mass())
            ref = float(volumes[i])
            err = abs(vol - ref) / abs(ref) if ref else abs(vol)
            worst_vol = max(worst_vol, err)
            if not err <= vol_tol:
                badvol.append(label)
        if panels is not None and i is not None:
            s = int(panels.sizes[i])
            want = (np.concatenate([panels.bottom[i, :s], panels.top[i, :s]]) if panels.solid
                    else panels.outline[i, :s])
            dmin = (np.sqrt(((want[:, None, :] - X[None, :, :]) ** 2).sum(-1)).min(axis=1).max()
                    if len(X) else np.inf)
            worst_pos = max(worst_pos, float(dmin))
            if not dmin <= tol:
                badpos.append(label)
    # planarity of every face: distance of its vertices to its own plane and to their
    # least-squares plane (batched by vertex count)
    dev = np.zeros(len(pitems))
    for j in not_plane:
        dev[j] = np.inf
    if face_pts:
        owner = np.asarray(face_owner)
        planes = np.asarray(face_planes)
        counts = np.array([len(P) for P in face_pts])
        for c in np.unique(counts):
            sel = np.flatnonzero(counts == c)
            P = np.stack([face_pts[q] for q in sel])
            d_own = np.abs(np.einsum("fci,fi->fc", P - planes[sel, None, :3], planes[sel, 3:])).max(axis=1)
            if c >= 4:
                Q = P - P.mean(axis=1, keepdims=True)
                _, _, vt = np.linalg.svd(Q, full_matrices=False)
                d_fit = np.abs(np.einsum("fci,fi->fc", Q, vt[:, -1, :])).max(axis=1)
            else:
                d_fit = np.zeros(len(sel))
            np.maximum.at(dev, owner[sel], np.maximum(d_own, d_fit))
    worst_plane = float(dev.max()) if len(dev) else 0.0
    nonplanar = [pitems[j].name or f"#{j + 1}" for j in np.flatnonzero(~(dev <= tol))]
    if bad_count:
        what = "one solid with s+2 faces" if solid_kind else "one face"
        failures.append(f"{len(bad_count)} panels are not {what} ({_short(bad_count)})")
    if invalid:
        failures.append(f"{len(invalid)} panels invalid by BRepCheck ({_short(invalid)})")
    if nonplanar:
        failures.append(f"{len(nonplanar)} panels with a face not planar within {tol:.3g} "
                        f"(worst {worst_plane:.3g}; {_short(nonplanar)})")
    if badvol:
        failures.append(f"{len(badvol)} panel volumes off by more than {vol_tol:g} relative "
                        f"(worst {worst_vol:.3g}; {_short(badvol)})")
    if badpos:
        failures.append(f"{len(badpos)} panels with corners moved more than {tol:.3g} "
                        f"(worst {worst_pos:.3g}; {_short(badpos)})")
    t2 = time.perf_counter()
    report = {
        "path": str(path), "ok": not failures, "unit": file_unit, "count": len(pitems),
        "expected": n_exp, "kind": "solid" if solid_kind else "face",
        "design_surface": bool(surf), "invalid": len(invalid),
        "max_face_plane_deviation": worst_plane, "max_volume_rel_error": worst_vol,
        "max_corner_deviation": worst_pos if panels is not None else None,
        "tolerance": tol, "failures": failures, "read_s": t1 - t0, "check_s": t2 - t1,
    }
    if failures and raise_on_fail:
        raise InputError("STEP verification failed: " + "; ".join(failures), path)
    return report

