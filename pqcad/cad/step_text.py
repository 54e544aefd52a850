"""Compact STEP (ISO 10303-21, AP214) text for panel solids, and its streamed parser (no OCP).

OpenCascade's STEP writer gives each panel ~10 KB (every edge its own line origin, vector
and direction, every face its own placement points) and its ``FACETED_BREP`` mode crashes
(OCCT 7.9). Panels are planar polyhedra, so they are written here as what AP214 calls a
``FACETED_BREP``: one ``CLOSED_SHELL`` of ``FACE_SURFACE`` s, each bounded by a
``POLY_LOOP`` over **shared** ``CARTESIAN_POINT`` s (each corner once per panel), on one
``PLANE`` whose placement uses a corner point, the face normal and an in-plane edge
direction (OpenCascade reads the loop against that frame; without the reference
direction it gets side faces wrong). Each panel is a named product (``PRODUCT``), coloured
(``STYLED_ITEM``; one style chain per distinct colour, one presentation for all) and on the layer ``"panels"``;
one representation context for all. About 3.4 KB per quad panel, written in ~0.1 ms.
Other entities (the design surface, written by OpenCascade) can be appended, renumbered.

:func:`parse_panels` reads such a file back line by line (each entity on one line, as
written here) into names, points and faces (and the names of other products) for the checks of
:func:`pqcad.cad.panels.verify_step`.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from pqcad.errors import InputError
from pqcad.units import METRES_PER_UNIT

MARKER = "pqcad faceted panels"
_SI_PREFIX = {"um": ".MICRO.", "mm": ".MILLI.", "cm": ".CENTI.", "dm": ".DECI.", "m": "$", "km": ".KILO."}
SI_UNITS = tuple(_SI_PREFIX)
#: imperial units as AP214 writes them (as OpenCascade does): a CONVERSION_BASED_UNIT of mm, named
_CONVERTED = {"in": "INCH", "ft": "FOOT"}
FACETED_UNITS = SI_UNITS + tuple(_CONVERTED)
_E_ = "''"  # the empty STEP string


def step_real(x: float, digits: int) -> str:
    s = f"{x:.{digits}G}"
    if "." not in s:
        mant, e, exp = s.partition("E")
        s = mant + "." + e + exp
    return "0." if s in ("-0.", "0.") else s


def _triple(P, digits) -> str:
    return "(" + ",".join(step_real(float(v), digits) for v in P) + ")"


def step_string(s: str) -> str:
    if any(ord(c) > 126 for c in s):
        raise InputError(f"panel name {s!r}: only ASCII names can be written to STEP by pqcad")
    return s.replace("\\", "\\\\").replace("'", "''")


def _unit_direction(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


class _Lines:
    """Numbered entity lines (``#id = TEXT;``)."""

    def __init__(self):
        self.lines = []

    def add(self, text: str) -> int:
        self.lines.append(f"#{len(self.lines) + 1} = {text};\n")
        return len(self.lines)


def step_refs(ids) -> str:
    return "(" + ",".join(f"#{i}" for i in ids) + ")"


def _context(L: _Lines, unit: str):
    apc = L.add("APPLICATION_CONTEXT('core data for automotive mechanical design processes')")
    L.add(f"APPLICATION_PROTOCOL_DEFINITION('international standard','automotive_design',2000,#{apc})")
    pc = L.add(f"PRODUCT_CONTEXT('',#{apc},'mechanical')")
    pdc = L.add(f"PRODUCT_DEFINITION_CONTEXT('part definition',#{apc},'design')")
    if unit in _SI_PREFIX:
        lu = L.add(f"( LENGTH_UNIT() NAMED_UNIT(*) SI_UNIT({_SI_PREFIX[unit]},.METRE.) )")
    else:
        base = L.add("( LENGTH_UNIT() NAMED_UNIT(*) SI_UNIT(.MILLI.,.METRE.) )")
        mm = 1000.0 * METRES_PER_UNIT[unit]
        measure = L.add(f"LENGTH_MEASURE_WITH_UNIT(LENGTH_MEASURE({step_real(mm, 15)}),#{base})")
        dims = L.add("DIMENSIONAL_EXPONENTS(1.,0.,0.,0.,0.,0.,0.)")
        lu = L.add(f"( CONVERSION_BASED_UNIT('{_CONVERTED[unit]}',#{measure}) LENGTH_UNIT() NAMED_UNIT(#{dims}) )")
    au = L.add("( NAMED_UNIT(*) PLANE_ANGLE_UNIT() SI_UNIT($,.RADIAN.) )")
    su = L.add("( NAMED_UNIT(*) SI_UNIT($,.STERADIAN.) SOLID_ANGLE_UNIT() )")
    un = L.add(f"UNCERTAINTY_MEASURE_WITH_UNIT(LENGTH_MEASURE(1.E-07),#{lu},'distance_accuracy_value',"
               f"'confusion accuracy')")
    ctx = L.add(f"( GEOMETRIC_REPRESENTATION_CONTEXT(3) GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT((#{un})) "
                f"GLOBAL_UNIT_ASSIGNED_CONTEXT((#{lu},#{au},#{su})) REPRESENTATION_CONTEXT('Context #1',"
                f"'3D Context with UNIT and UNCERTAINTY') )")
    o = L.add("CARTESIAN_POINT('',(0.,0.,0.))")
    ax = L.add(f"AXIS2_PLACEMENT_3D('',#{o},#{L.add('DIRECTION(' + _E_ + ',(0.,0.,1.))')},"
               f"#{L.add('DIRECTION(' + _E_ + ',(1.,0.,0.))')})")
    return pc, pdc, ctx, ax


def _style(L: _Lines, rgb) -> int:
    """One style chain for an sRGB colour; returns its PRESENTATION_STYLE_ASSIGNMENT."""
    col = L.add("COLOUR_RGB(''," + ",".join(step_real(float(c), 10) for c in rgb) + ")")
    font = L.add("DRAUGHTING_PRE_DEFINED_CURVE_FONT('continuous')")
    curve = L.add(f"CURVE_STYLE('',#{font},POSITIVE_LENGTH_MEASURE(0.1),#{col})")
    fill = L.add(f"FILL_AREA_STYLE('',(#{L.add(f'FILL_AREA_STYLE_COLOUR({_E_},#{col})')}))")
    side = L.add(f"SURFACE_SIDE_STYLE('',(#{L.add(f'SURFACE_STYLE_FILL_AREA(#{fill})')}))")
    return L.add(f"PRESENTATION_STYLE_ASSIGNMENT((#{L.add(f'SURFACE_STYLE_USAGE(.BOTH.,#{side})')},#{curve}))")


def _solid(L: _Lines, bot, top, normal, side_normal) -> int:
    """The FACETED_BREP of one panel (caps ``(s, 3)``, outward normals); returns its id."""
    s = len(bot)
    cb = [L.add(f"CARTESIAN_POINT('',{_triple(p, 17)})") for p in bot]
    ct = [L.add(f"CARTESIAN_POINT('',{_triple(p, 17)})") for p in top]
    dn = L.add(f"DIRECTION('',{_triple(normal, 13)})")
    edge = [L.add(f"DIRECTION('',{_triple(_unit_direction(bot[(j + 1) % s] - bot[j]), 13)})")
            for j in range(s)]
    faces = []

    def face(loop, axis, ref, sense):
        bound = L.add(f"FACE_OUTER_BOUND('',#{L.add('POLY_LOOP(' + _E_ + ',' + step_refs(loop) + ')')},.T.)")
        plane = L.add(f"PLANE('',#{L.add(f'AXIS2_PLACEMENT_3D({_E_},#{loop[0]},#{axis},#{ref})')})")
        faces.append(L.add(f"FACE_SURFACE('',(#{bound}),#{plane},{sense})"))

    down = L.add(f"DIRECTION('',{_triple(-np.asarray(normal), 13)})")
    face(cb[::-1], down, edge[0], ".T.")  # bottom: normal -n (OCCT mis-reads a poly loop on a reversed face)
    face(ct, dn, edge[0], ".T.")
    for j in range(s):
        k = (j + 1) % s
        face([cb[j], cb[k], ct[k], ct[j]], L.add(f"DIRECTION('',{_triple(side_normal[j], 13)})"), edge[j], ".T.")
    return L.add(f"FACETED_BREP('',#{L.add('CLOSED_SHELL(' + _E_ + ',' + step_refs(faces) + ')')})")


def _product(L: _Lines, name, rep, pc, pdc) -> None:
    nm = step_string(name)
    prod = L.add(f"PRODUCT('{nm}','{nm}','',(#{pc}))")
    L.add(f"PRODUCT_RELATED_PRODUCT_CATEGORY('part',$,(#{prod}))")
    pdf = L.add(f"PRODUCT_DEFINITION_FORMATION('','',#{prod})")
    pd = L.add(f"PRODUCT_DEFINITION('design','',#{pdf},#{pdc})")
    L.add(f"SHAPE_DEFINITION_REPRESENTATION(#{L.add(f'PRODUCT_DEFINITION_SHAPE({_E_},{_E_},#{pd})')},#{rep})")


_ENTITY_START = re.compile(r"(?m)^(?=#\d+ = )")
_TOKEN = re.compile(r"'(?:[^']|'')*'|#(\d+)")
_WRAP = re.compile(r"\n\s*")


def _append_step(L: _Lines, step_text: str) -> None:
    """Append the DATA entities of another STEP file (e.g. OpenCascade's, for the design
    surface), renumbered after ours and each on one line."""
    body = step_text.partition("DATA;\n")[2].rpartition("ENDSEC;")[0]
    chunks = [c for c in _ENTITY_START.split(body) if c.strip()]
    base = len(L.lines)
    for c in chunks:
        name, _, content = c.partition(" = ")
        content = _WRAP.sub("", content.strip())
        if not content.endswith(";"):
            raise InputError("cannot merge a STEP entity that does not end with ';'")
        text = _TOKEN.sub(lambda m: f"#{int(m.group(1)) + base}" if m.group(1) else m.group(0), content[:-1])
        L.lines.append(f"#{int(name.strip()[1:]) + base} = {text};\n")


def faceted_step_text(panels, unit: str, colors, layer: str = "panels", extra: str | None = None) -> str:
    """The whole STEP file of ``panels`` (solids) as text, in ``unit`` (an SI length unit, inch or foot).

    Parameters
    ----------
    panels : :class:`pqcad.fabricate.panels.Panels` with ``solid`` True
    unit : one of :data:`FACETED_UNITS` (SI units, inch and foot; coordinates are written as they are)
    colors : (m, 3) sRGB 0..1, one per panel
    extra : text of another STEP file (same unit) whose entities are appended after the
        panels (the design surface, written by OpenCascade)
    """
    if unit not in FACETED_UNITS:
        raise InputError(f"the compact STEP writer takes {', '.join(FACETED_UNITS)} only, got {unit!r}")
    L = _Lines()
    pc, pdc, ctx, ax = _context(L, unit)
    styles = {}
    breps, styled = [], []
    for i in range(panels.count):
        s = int(panels.sizes[i])
        brep = _solid(L, panels.bottom[i, :s], panels.top[i, :s], panels.normal[i], panels.side_normal[i, :s])
        rep = L.add(f"FACETED_BREP_SHAPE_REPRESENTATION('',(#{ax},#{brep}),#{ctx})")
        _product(L, panels.ids[i], rep, pc, pdc)
        key = tuple(round(float(c), 10) for c in colors[i])
        if key not in styles:
            styles[key] = _style(L, key)
        styled.append(L.add(f"STYLED_ITEM('color',(#{styles[key]}),#{brep})"))
        breps.append(brep)
    L.add(f"MECHANICAL_DESIGN_GEOMETRIC_PRESENTATION_REPRESENTATION('',{step_refs(styled)},#{ctx})")
    L.add(f"PRESENTATION_LAYER_ASSIGNMENT('{step_string(layer)}','visible',{step_refs(breps)})")
    if extra:
        _append_step(L, extra)
    head = ("ISO-10303-21;\nHEADER;\n"
            f"FILE_DESCRIPTION(('{MARKER}'),'2;1');\n"
            "FILE_NAME('panels','2000-01-01T00:00:00',(''),(''),'pqcad','pqcad','');\n"
            "FILE_SCHEMA(('AUTOMOTIVE_DESIGN { 1 0 10303 214 1 1 1 1 }'));\nENDSEC;\nDATA;\n")
    return head + "".join(L.lines) + "ENDSEC;\nEND-ISO-10303-21;\n"


# ----------------------------------------------------------------------------------------
# streamed parser
# ----------------------------------------------------------------------------------------
_LINE = re.compile(r"^#(\d+) = ([A-Z_0-9]+)\((.*)\);$", re.M)
_NUM = re.compile(r"[-+0-9.E]+")
_REF = re.compile(r"#(\d+)")
_STR = re.compile(r"'((?:[^']|'')*)'")
_WANT = frozenset(("CARTESIAN_POINT", "DIRECTION", "AXIS2_PLACEMENT_3D", "PLANE", "POLY_LOOP",
                   "FACE_OUTER_BOUND", "FACE_SURFACE", "CLOSED_SHELL", "FACETED_BREP",
                   "FACETED_BREP_SHAPE_REPRESENTATION", "SHAPE_DEFINITION_REPRESENTATION",
                   "PRODUCT_DEFINITION_SHAPE", "PRODUCT_DEFINITION", "PRODUCT_DEFINITION_FORMATION",
                   "PRODUCT", "PRESENTATION_LAYER_ASSIGNMENT", "STYLED_ITEM"))


@dataclass
class ParsedPanel:
    """One panel product of a faceted panel file, as the file states it."""

    name: str
    layer: str | None
    styled: bool
    points: np.ndarray   # (p, 3) the solid's distinct corner points
    loops: list          # per face: indices into ``points``, in loop order
    planes: np.ndarray   # (f, 6) plane location and unit normal (with the face sense)


def is_faceted_panels(head: str) -> bool:
    """Whether a STEP file's first bytes mark it as written by :func:`faceted_step_text`."""
    return f"FILE_DESCRIPTION(('{MARKER}')" in head


def _entities(text: str) -> dict:
    ents = {}
    for m in _LINE.finditer(text):
        if m.group(2) in _WANT:
            ents[int(m.group(1))] = (m.group(2), m.group(3))
    return ents


def _get(ents, ref, kind):
    e = ents.get(int(ref))
    if e is None or e[0] != kind:
        raise InputError(f"entity #{ref} is not a {kind}")
    return e[1]


def _panel(ents, sdr_args, layer_of, styled, points_cache):
    pds, rep = _REF.findall(sdr_args)[:2]
    pd = _REF.findall(_get(ents, pds, "PRODUCT_DEFINITION_SHAPE"))[0]
    pdf = _REF.findall(_get(ents, pd, "PRODUCT_DEFINITION"))[0]
    prod = _REF.findall(_get(ents, pdf, "PRODUCT_DEFINITION_FORMATION"))[0]
    name = _STR.findall(_get(ents, prod, "PRODUCT"))[0].replace("''", "'")
    if ents.get(int(rep), ("",))[0] != "FACETED_BREP_SHAPE_REPRESENTATION":
        return name  # another product (the design surface): its name only
    brep = [r for r in _REF.findall(_get(ents, rep, "FACETED_BREP_SHAPE_REPRESENTATION"))
            if ents.get(int(r), ("",))[0] == "FACETED_BREP"]
    if len(brep) != 1:
        raise InputError(f"panel {name!r}: {len(brep)} faceted solids in its representation")
    shell = _REF.findall(_get(ents, brep[0], "FACETED_BREP"))[0]
    index, pts, loops, planes = {}, [], [], []
    for f in _REF.findall(_get(ents, shell, "CLOSED_SHELL")):
        args = _get(ents, f, "FACE_SURFACE")
        bound, plane = _REF.findall(args)[:2]
        sense = 1.0 if args.rstrip().endswith(".T.") else -1.0
        loop = _REF.findall(_get(ents, _REF.findall(_get(ents, bound, "FACE_OUTER_BOUND"))[0], "POLY_LOOP"))
        for r in loop:
            if r not in index:
                index[r] = len(pts)
                pts.append(points_cache(r))
        loc, axis = _REF.findall(_get(ents, _REF.findall(_get(ents, plane, "PLANE"))[0], "AXIS2_PLACEMENT_3D"))[:2]
        d = np.array([float(x) for x in _NUM.findall(_get(ents, axis, "DIRECTION").partition(",")[2])])
        planes.append(np.concatenate([points_cache(loc), sense * d]))
        loops.append([index[r] for r in loop])
    return ParsedPanel(name, layer_of.get(brep[0]), brep[0] in styled, np.array(pts), loops, np.array(planes))


def parse_panels(text: str) -> tuple[list, list]:
    """The panels of a faceted panel file, in file order (:class:`ParsedPanel` each), and
    the names of its other products (not faceted solids, e.g. the design surface).

    Raises :class:`InputError` when the structure is broken (a reference to a missing or
    wrong entity, a representation without one solid, unreadable numbers).
    """
    ents = _entities(text)
    layer_of, styled = {}, set()
    for kind, args in ents.values():
        if kind == "PRESENTATION_LAYER_ASSIGNMENT":
            nm = _STR.findall(args)[0]
            for r in _REF.findall(args):
                layer_of.setdefault(r, nm)
        elif kind == "STYLED_ITEM":
            styled.add(_REF.findall(args)[-1])
    cache = {}

    def point(ref):
        if ref not in cache:
            args = _get(ents, ref, "CARTESIAN_POINT")
            xyz = [float(x) for x in _NUM.findall(args.partition(",")[2])]
            if len(xyz) != 3:
                raise InputError(f"CARTESIAN_POINT #{ref} has {len(xyz)} coordinates")
            cache[ref] = np.array(xyz)
        return cache[ref]

    try:
        found = [_panel(ents, args, layer_of, styled, point)
                 for _, (kind, args) in sorted(ents.items()) if kind == "SHAPE_DEFINITION_REPRESENTATION"]
    except (IndexError, ValueError) as exc:
        raise InputError(f"malformed panel entity ({type(exc).__name__}: {exc})") from None
    return [f for f in found if isinstance(f, ParsedPanel)], [f for f in found if isinstance(f, str)]
