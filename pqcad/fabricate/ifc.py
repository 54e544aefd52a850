"""Panels for BIM: IFC4 through IfcOpenShell (issue 29).

Revit, ArchiCAD, Tekla and BlenderBIM exchange IFC, not STEP. :func:`write_ifc` writes one
``IfcPlate`` per panel, all in one ``IfcElementAssembly`` (``CURTAIN_WALL``) contained in
a storey under ``IfcProject / IfcSite / IfcBuilding / IfcBuildingStorey``, with the model's
length unit (SI with its prefix, or the foot, inch, yard, mile as conversion-based units):

* each plate placed at its bottom cap's centre in its own plane frame (x along the first
  edge, z the outward normal; its geometry in small local coordinates, so a georeferenced
  model 1e6 m from the origin keeps its precision); square edges: an
  ``IfcExtrudedAreaSolid`` of the panel's exact planar outline (an
  ``IfcArbitraryClosedProfileDef``), extruded by the thickness along the normal; mitred edges: an ``IfcFacetedBrep`` of the two caps and
  the side faces; zero thickness: an ``IfcShellBasedSurfaceModel`` of the outline;
* per panel the property set ``Pset_pqcadPanel`` (panel id as in the schedule, type,
  relative planarity, mesh face, flagged) and the base quantities ``Qto_PlateBaseQuantities``
  (width and length of the smallest bounding rectangle, perimeter, gross and net area and
  volume);
* optionally ``IfcMember`` s along the mesh edges (``members=(width, depth)``): a
  rectangular section whose depth lies along the mean normal of the panels beside the edge.

GlobalIds are derived from the panel ids (UUID 5), the header time stamp is fixed: the
same panels give the same file. :func:`verify_ifc` reads the file back with IfcOpenShell:
schema validation, element counts and ids, and each plate's volume from IfcOpenShell's own
geometry engine against the panel's exact volume.
"""
from __future__ import annotations

import math
import uuid

import numpy as np

from pqcad.cad.step_text import step_real, step_refs, step_string
from pqcad.errors import InputError, InternalError
from pqcad.io_util import write_text
from pqcad.mesh import edges as mesh_edges
from pqcad.units import METRES_PER_UNIT, canonical_unit

__all__ = ["IFC_UNITS", "verify_ifc", "write_ifc"]

#: pqcad unit -> (SI prefix or None, or the IfcOpenShell name of a conversion-based unit)
IFC_UNITS = {"m": ("si", None), "mm": ("si", "MILLI"), "cm": ("si", "CENTI"), "dm": ("si", "DECI"),
             "km": ("si", "KILO"), "um": ("si", "MICRO"), "in": ("conv", "inch"), "ft": ("conv", "foot"),
             "yd": ("conv", "yard"), "mi": ("conv", "mile"), "mil": ("conv", "thou")}
_NS = uuid.uuid5(uuid.NAMESPACE_URL, "https://pqcad/ifc")
_STAMP = "2000-01-01T00:00:00"


def _guid(*parts) -> str:
    import ifcopenshell.guid

    return ifcopenshell.guid.compress(uuid.uuid5(_NS, "/".join(str(p) for p in parts)).hex)


def _units(f, unit: str):
    """Assign the model's length, area and volume units (and radians) to the project."""
    import ifcopenshell.api.unit as U

    kind, arg = IFC_UNITS[unit]
    if kind == "si":
        units = [U.add_si_unit(f, unit_type=t, prefix=arg) for t in ("LENGTHUNIT", "AREAUNIT", "VOLUMEUNIT")]
    else:
        units = [U.add_conversion_based_unit(f, name=n) for n in (arg, f"square {arg}", f"cubic {arg}")]
    units.append(U.add_si_unit(f, unit_type="PLANEANGLEUNIT"))
    f.by_type("IfcProject")[0].UnitsInContext = f.createIfcUnitAssignment(units)  # in this order: byte-stable


def _frame(f, origin, z, x):
    P = f.createIfcCartesianPoint
    D = f.createIfcDirection
    return f.createIfcAxis2Placement3D(P(tuple(map(float, origin))), D(tuple(map(float, z))), D(tuple(map(float, x))))


def _spatial(f, name: str):
    """Project, units, contexts, site, building, storey: ``(body context, storey, origin placement)``."""
    proj = f.createIfcProject(_guid("project", name), None, name)
    model = f.createIfcGeometricRepresentationContext(None, "Model", 3, 1e-9, _frame(f, (0, 0, 0), (0, 0, 1),
                                                                                       (1, 0, 0)), None)
    body = f.createIfcGeometricRepresentationSubContext("Body", "Model", None, None, None, None, model,
                                                        None, "MODEL_VIEW", None)
    proj.RepresentationContexts = [model]
    place = f.createIfcLocalPlacement(None, _frame(f, (0, 0, 0), (0, 0, 1), (1, 0, 0)))
    site = f.createIfcSite(_guid("site", name), None, "Site", None, None, place, None, None, "ELEMENT")
    bldg = f.createIfcBuilding(_guid("building", name), None, "Building", None, None, place, None, None, "ELEMENT")
    storey = f.createIfcBuildingStorey(_guid("storey", name), None, "Facade", None, None, place, None, None,
                                       "ELEMENT", 0.0)
    for parent, child in ((proj, site), (site, bldg), (bldg, storey)):
        f.createIfcRelAggregates(_guid("agg", parent.Name, child.Name), None, None, None, parent, [child])
    return body, storey, place


def _min_rectangles(Q, sizes):
    """``(m, 2)`` length and width (length >= width) of the smallest bounding rectangle of each
    polygon ``Q (m, k, 2)`` (``sizes`` corners valid), over the directions of its edges."""
    out = np.zeros((len(Q), 2))
    for k in np.unique(sizes):
        i = np.flatnonzero(sizes == k)
        P = Q[i, :k]
        E = np.roll(P, -1, axis=1) - P
        ang = np.arctan2(E[..., 1], E[..., 0])  # (n, k) candidate directions
        c, s = np.cos(ang)[:, :, None], np.sin(ang)[:, :, None]
        X = P[:, None, :, 0] * c + P[:, None, :, 1] * s
        Y = -P[:, None, :, 0] * s + P[:, None, :, 1] * c
        w, h = np.ptp(X, axis=2), np.ptp(Y, axis=2)
        j = np.argmin(w * h, axis=1)
        w, h = w[np.arange(len(i)), j], h[np.arange(len(i)), j]
        out[i] = np.c_[np.maximum(w, h), np.minimum(w, h)]
    return out


def _frames(panels):
    """Per panel, for the writer: ``flip (m,)`` (the caps run clockwise round the outward
    normal), ``e2 (m, 3)`` = normal x e1, ``centre (m, 3)`` of the bottom cap, ``rect (m, 2)``."""
    B, n, sz = panels.bottom, panels.normal, panels.sizes
    valid = np.arange(B.shape[1])[None, :] < sz[:, None]
    Bz = np.where(valid[..., None], B, 0.0)
    centre = Bz.sum(axis=1) / sz[:, None]
    nxt = np.where(valid[..., None], np.take_along_axis(
        Bz, ((np.arange(B.shape[1])[None, :] + 1) % sz[:, None])[..., None].repeat(3, 2), axis=1), 0.0)
    turn = np.einsum("mki,mi->m", np.cross(Bz - centre[:, None], nxt - centre[:, None]) * valid[..., None], n)
    return {"flip": turn < 0, "e2": np.cross(n, panels.axes[:, 0]), "centre": centre,
            "rect": _min_rectangles(panels.coords2d("outline"), sz)}


class _Text:
    """IFC entity lines numbered after the ``base`` entities IfcOpenShell wrote."""

    def __init__(self, first: int):
        self.lines, self.next = [], first

    def add(self, text: str) -> int:
        self.lines.append(f"#{self.next}={text};\n")
        self.next += 1
        return self.next - 1


def _r(x) -> str:
    return step_real(float(x), 17)


def _pt(T, X) -> int:
    return T.add("IFCCARTESIANPOINT((" + ",".join(_r(v) for v in X) + "))")


def _dir(T, X) -> int:
    return T.add("IFCDIRECTION((" + ",".join(_r(v) for v in X) + "))")


def _s(text) -> str:
    return "'" + step_string(str(text)) + "'"


def _face(T, ids) -> int:
    loop = T.add("IFCPOLYLOOP(" + step_refs(ids) + ")")
    return T.add(f"IFCFACE((#{T.add(f'IFCFACEOUTERBOUND(#{loop},.T.)')}))")


def _brep(T, B, Tp) -> int:
    """An ``IFCFACETEDBREP`` of the caps ``B``, ``Tp (k, 3)`` (``Tp`` above ``B`` along the
    normal, both counter-clockwise seen from above) and the side quads, corners shared."""
    k = len(B)
    b = [_pt(T, x) for x in B]
    t = [_pt(T, x) for x in Tp]
    faces = [_face(T, b[::-1]), _face(T, t)]
    faces += [_face(T, [b[j], b[(j + 1) % k], t[(j + 1) % k], t[j]]) for j in range(k)]
    return T.add("IFCFACETEDBREP(#" + str(T.add("IFCCLOSEDSHELL(" + step_refs(faces) + ")")) + ")")


def _plate_item(T, panels, i, ctx, fr):
    """The placement of panel ``i`` (its bottom cap's centre, its own plane frame: the
    coordinates stay small in a georeferenced model), its body item in that frame and the
    representation type (``fr``: :func:`_frames`)."""
    s = int(panels.sizes[i])
    n, e1, e2, c = panels.normal[i], panels.axes[i, 0], fr["e2"][i], fr["centre"][i]
    frame = T.add(f"IFCAXIS2PLACEMENT3D(#{_pt(T, c)},#{_dir(T, n)},#{_dir(T, e1)})")
    place = T.add(f"IFCLOCALPLACEMENT(#{ctx['place']},#{frame})")

    def local(X):
        D = X - c
        return np.c_[D @ e1, D @ e2, D @ n]

    if not panels.solid:
        face = _face(T, [_pt(T, x) for x in local(panels.outline[i, :s])])
        shell = T.add(f"IFCOPENSHELL((#{face}))")
        return place, T.add(f"IFCSHELLBASEDSURFACEMODEL((#{shell}))"), "SurfaceModel"
    B, Tp = local(panels.bottom[i, :s]), local(panels.top[i, :s])
    if fr["flip"][i]:
        B, Tp = B[::-1], Tp[::-1]
    if panels.edges != "square":
        return place, _brep(T, B, Tp), "Brep"
    pts = [T.add(f"IFCCARTESIANPOINT(({_r(x)},{_r(y)}))") for x, y in B[:, :2]]
    poly = T.add("IFCPOLYLINE(" + step_refs(pts + pts[:1]) + ")")
    prof = T.add(f"IFCARBITRARYCLOSEDPROFILEDEF(.AREA.,$,#{poly})")
    depth = float(panels.levels[1] - panels.levels[0])
    solid = T.add(f"IFCEXTRUDEDAREASOLID(#{prof},#{ctx['ident']},#{ctx['zdir']},{_r(depth)})")
    return place, solid, "SweptSolid"


def _properties(T, plate, panels, i, names, key, fr):
    """``Pset_pqcadPanel`` and ``Qto_PlateBaseQuantities`` of panel ``i`` on ``plate``
    (``fr``: :func:`_frames`)."""
    s = int(panels.sizes[i])
    length, width = fr["rect"][i]
    face = int(panels.face_index[i]) if panels.face_index is not None else i
    vals = [("PanelId", f"IFCLABEL({_s(panels.ids[i])})"), ("Type", f"IFCLABEL({_s(names[i] if names else '')})"),
            ("RelativePlanarity", f"IFCREAL({_r(panels.planarity_rel[i])})"), ("MeshFace", f"IFCINTEGER({face})"),
            ("Flagged", f"IFCBOOLEAN({'.T.' if panels.flagged[i] else '.F.'})")]
    props = [T.add(f"IFCPROPERTYSINGLEVALUE('{k}',$,{v},$)") for k, v in vals]
    pset = T.add(f"IFCPROPERTYSET('{_guid(*key, 'pset')}',$,'Pset_pqcadPanel',$,{step_refs(props)})")
    area, vol = float(panels.area[i]), float(panels.volume[i])
    q = [("LENGTH", "Width", width), ("LENGTH", "Length", length),
         ("LENGTH", "Perimeter", float(np.nansum(panels.edge_lengths[i, :s]))),
         ("LENGTH", "Depth", float(panels.thickness)), ("AREA", "GrossArea", area), ("AREA", "NetArea", area),
         ("VOLUME", "GrossVolume", vol), ("VOLUME", "NetVolume", vol)]
    qs = [T.add(f"IFCQUANTITY{kind}('{nm}',$,$,{_r(v)},$)") for kind, nm, v in q]
    qto = T.add(f"IFCELEMENTQUANTITY('{_guid(*key, 'qto')}',$,'Qto_PlateBaseQuantities',$,'pqcad',{step_refs(qs)})")
    for d, nm in ((pset, "Pset_pqcadPanel"), (qto, "Qto_PlateBaseQuantities")):
        T.add(f"IFCRELDEFINESBYPROPERTIES('{_guid(*key, nm)}',$,$,$,(#{plate}),#{d})")


def _members(T, panels, ctx, section, name, zdir):
    """``IfcMember`` s along the unique edges of the panels' mesh, ``section = (width, depth)``,
    the depth along the mean normal of the panels beside the edge, below the edge."""
    F = panels.F  # the panels' own faces (rejected ones are not in it)
    V = panels.V
    nrm = np.zeros((len(V), 3))
    for fi, face in enumerate(F):
        nrm[face[face >= 0]] += panels.normal[fi]
    w, d = map(float, section)
    c2 = T.add(f"IFCCARTESIANPOINT((0.,{_r(-0.5 * d)}))")
    p2 = T.add(f"IFCAXIS2PLACEMENT2D(#{c2},$)")
    prof = T.add(f"IFCRECTANGLEPROFILEDEF(.AREA.,$,#{p2},{_r(w)},{_r(d)})")
    out = []
    for a, b in mesh_edges(F):
        t = V[b] - V[a]
        L = float(np.linalg.norm(t))
        up = nrm[a] + nrm[b]
        up = up - (up @ t) * t / max(L * L, 1e-300)
        if L <= 0 or np.linalg.norm(up) < 1e-12:
            continue
        t, up = t / L, up / np.linalg.norm(up)
        frame = T.add(f"IFCAXIS2PLACEMENT3D(#{_pt(T, V[a])},#{_dir(T, t)},#{_dir(T, np.cross(up, t))})")
        place = T.add(f"IFCLOCALPLACEMENT(#{ctx['place']},#{frame})")
        solid = T.add(f"IFCEXTRUDEDAREASOLID(#{prof},#{ctx['ident']},#{zdir},{_r(L)})")
        rep = T.add(f"IFCSHAPEREPRESENTATION(#{ctx['body']},'Body','SweptSolid',(#{solid}))")
        pds = T.add(f"IFCPRODUCTDEFINITIONSHAPE($,$,(#{rep}))")
        out.append(T.add(f"IFCMEMBER('{_guid(name, 'member', int(a), int(b))}',$,'edge {a}-{b}',$,$,"
                         f"#{place},#{pds},$,.MULLION.)"))
    return out


def _head(name: str, unit: str):
    """IfcOpenShell's file of the project, units, contexts and spatial structure, and the
    entity ids the panels refer to."""
    import ifcopenshell

    f = ifcopenshell.file(schema="IFC4")
    f.header.file_name.name = name
    f.header.file_name.time_stamp = _STAMP
    f.header.file_name.preprocessor_version = "pqcad"
    f.header.file_name.originating_system = "pqcad"
    body, storey, place = _spatial(f, name)
    _units(f, unit)
    asm = f.createIfcElementAssembly(_guid(name, "assembly"), None, "Panels", None, "facade panels", place, None,
                                     None, "FACTORY", "USERDEFINED")
    f.createIfcRelContainedInSpatialStructure(_guid(name, "contains"), None, None, None, [asm], storey)
    zdir = f.createIfcDirection((0.0, 0.0, 1.0))
    ident = f.createIfcAxis2Placement3D(f.createIfcCartesianPoint((0.0, 0.0, 0.0)), None, None)
    ids = {"body": body.id(), "place": place.id(), "asm": asm.id(), "zdir": zdir.id(), "ident": ident.id()}
    return f.to_string(), ids, max(e.id() for e in f)


def ifc_text(panels, unit: str, types=None, members=None, name: str = "pqcad panels") -> str:
    """The IFC4 text of ``panels`` (see the module notes). ``types``: one type name per panel
    or None; ``members``: ``(width, depth)`` in the model unit, or None."""
    u = canonical_unit(unit)
    if u not in IFC_UNITS:
        raise InputError(f"IFC output: no IFC unit for {u!r}")
    head, ctx, last = _head(name, u)
    T = _Text(last + 1)
    plates = []
    fr = _frames(panels)
    for i in range(panels.count):
        key = (name, "panel", panels.ids[i])
        lp, item, kind = _plate_item(T, panels, i, ctx, fr)
        rep = T.add(f"IFCSHAPEREPRESENTATION(#{ctx['body']},'Body','{kind}',(#{item}))")
        pds = T.add(f"IFCPRODUCTDEFINITIONSHAPE($,$,(#{rep}))")
        tag = _s(panels.ids[i])
        plate = T.add(f"IFCPLATE('{_guid(*key)}',$,{tag},$,{_s(types[i]) if types else '$'},#{lp},"
                      f"#{pds},{tag},.CURTAIN_PANEL.)")
        _properties(T, plate, panels, i, types, key, fr)
        plates.append(plate)
    parts = plates + (_members(T, panels, ctx, members, name, ctx["zdir"]) if members else [])
    T.add(f"IFCRELAGGREGATES('{_guid(name, 'parts')}',$,$,$,#{ctx['asm']},{step_refs(parts)})")
    cut = head.rindex("ENDSEC;", 0, head.index("END-ISO-10303-21"))
    return head[:cut] + "".join(T.lines) + head[cut:]


def write_ifc(path, panels, unit: str, types=None, members=None, protect=(), name: str = "pqcad panels") -> dict:
    """Write :func:`ifc_text` atomically to ``path`` (never over a protected input).

    Returns
    -------
    dict: ``path``, ``bytes``, ``plates``, ``members``
    """
    text = ifc_text(panels, unit, types=types, members=members, name=name)
    write_text(path, text, protect=protect)
    return {"path": str(path), "bytes": len(text.encode()), "plates": int(panels.count),
            "members": int(text.count("IFCMEMBER("))}


def _volumes(f, unit: str, plates) -> dict:
    """``{GlobalId: volume}`` of ``plates`` from IfcOpenShell's geometry engine (its
    iterator, on the cores there are), model unit^3."""
    import os

    import ifcopenshell.geom
    import ifcopenshell.util.shape as shp

    k = METRES_PER_UNIT[unit] ** 3
    it = ifcopenshell.geom.iterator(ifcopenshell.geom.settings(), f, max(1, min(4, os.cpu_count() or 1)),
                                    include=plates)
    out = {}
    if plates and it.initialize():
        while True:
            sh = it.get()
            out[sh.guid] = float(shp.get_volume(sh.geometry)) / k
            if not it.next():
                break
    return out


def verify_ifc(path, panels, unit: str, rtol: float = 1e-6, volumes: bool = True, schema: bool = True,
               express_rules: bool = False, sample: int | None = None) -> dict:
    """Read ``path`` back with IfcOpenShell and check it against ``panels``.

    Schema validation (``schema``: ``ifcopenshell.validate``, about 1.2 s per thousand panels;
    with ``express_rules`` its WHERE rules too, slower) with no error, one ``IfcPlate`` per panel
    with the panel's id as its ``Tag``, the project's length unit, and (``volumes``) every
    plate's volume from IfcOpenShell's geometry within ``rtol`` (relative to the largest
    panel volume) of the panel's exact volume: of every plate, or of ``sample`` plates spread
    over the file (the job's check, as the STEP's OpenCascade checks: the engine takes about
    a millisecond a plate).

    Raises
    ------
    InternalError where the file pqcad wrote does not read back right
    """
    import ifcopenshell
    import ifcopenshell.util.unit as uu
    import ifcopenshell.validate as val

    f = ifcopenshell.open(str(path))
    log = val.json_logger()
    if schema:
        val.validate(f, log, express_rules=express_rules)
    errors = [s for s in log.statements if s.get("level", "error") == "error"]
    if errors:
        raise InternalError(f"{path}: IFC validation: {errors[0].get('message', errors[0])} ({len(errors)} error(s))")
    plates = f.by_type("IfcPlate")
    tags = [p.Tag for p in plates]
    if sorted(tags) != sorted(map(str, panels.ids)):
        raise InternalError(f"{path}: {len(plates)} IfcPlate(s) for {panels.count} panels, or other ids")
    scale = uu.calculate_unit_scale(f)
    if not math.isclose(scale, METRES_PER_UNIT[canonical_unit(unit)], rel_tol=1e-9):
        raise InternalError(f"{path}: length unit {scale} m, not the model's {unit}")
    worst, checked = 0.0, 0
    if volumes and panels.solid and panels.count:
        pick = plates if sample is None or sample >= len(plates) else [
            plates[j] for j in np.unique(np.linspace(0, len(plates) - 1, sample).round().astype(int))]
        got = _volumes(f, canonical_unit(unit), pick)
        if len(got) != len(pick):
            raise InternalError(f"{path}: IfcOpenShell made the geometry of {len(got)} of {len(pick)} plates")
        exact = {str(t): float(v) for t, v in zip(panels.ids, panels.volume)}
        ref = float(np.max(np.abs(panels.volume)))
        dv = {p.Tag: abs(got[p.GlobalId] - exact[p.Tag]) for p in pick}
        tag = max(dv, key=dv.get)
        worst = dv[tag] / ref
        if worst > rtol:
            raise InternalError(f"{path}: panel {tag}'s IFC volume is {got[next(p.GlobalId for p in pick if p.Tag == tag)]:.9g}, "
                                f"not {exact[tag]:.9g}")
        checked = len(pick)
    return {"plates": len(plates), "members": len(f.by_type("IfcMember")), "schema_checked": bool(schema),
            "max_volume_error": worst, "volumes_checked": checked}
