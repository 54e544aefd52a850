"""Named, coloured, layered STEP (AP214) through an XCAF document, and reading it back.

Used for every STEP pqcad hands to people: LPC curves (red max, blue min, one layer per
family), umbilic points, and panel solids. Names (``TDataStd_Name``), colours and layers
survive the round trip; the length unit is the model unit.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.Interface import Interface_Static
from OCP.Quantity import Quantity_Color, Quantity_TOC_sRGB
from OCP.STEPCAFControl import STEPCAFControl_Reader, STEPCAFControl_Writer
from OCP.STEPControl import STEPControl_AsIs
from OCP.TCollection import TCollection_ExtendedString
from OCP.TDataStd import TDataStd_Name
from OCP.TCollection import TCollection_AsciiString
from OCP.TDF import TDF_LabelSequence, TDF_Tool
from OCP.TDocStd import TDocStd_Document
from OCP.XCAFApp import XCAFApp_Application
from OCP.XCAFDoc import XCAFDoc_ColorType, XCAFDoc_DocumentTool

from pqcad.errors import InputError
from pqcad.io_util import atomic_file
from pqcad.units import METRES_PER_UNIT, canonical_unit
from pqcad.cad._ocp import static
from pqcad.cad.io import FIXED_TIMESTAMP, _check_readable, _occt_code, _step_unit, fixed_timestamp  # noqa: F401

_COLOR_TYPES = (XCAFDoc_ColorType.XCAFDoc_ColorGen, XCAFDoc_ColorType.XCAFDoc_ColorSurf,
                XCAFDoc_ColorType.XCAFDoc_ColorCurv)


@dataclass
class Item:
    """One shape of a named STEP file."""

    shape: object
    name: str
    color: tuple | None = None  # sRGB, 0..1
    layer: str | None = None


def _entry(label) -> str:
    text = TCollection_AsciiString()
    static(TDF_Tool, "Entry")(label, text)
    return text.ToCString()


def _new_doc():
    doc = TDocStd_Document(TCollection_ExtendedString("XmlXCAF"))
    static(XCAFApp_Application, "GetApplication")().InitDocument(doc)
    main = doc.Main()
    return (doc, static(XCAFDoc_DocumentTool, "ShapeTool")(main),
            static(XCAFDoc_DocumentTool, "ColorTool")(main), static(XCAFDoc_DocumentTool, "LayerTool")(main))


def write_named_step(path, items, unit: str, protect=()) -> None:
    """Write shapes with names, sRGB colours and layers to STEP AP214, atomically.

    Parameters
    ----------
    path : output file
    items : iterable of :class:`Item` (or tuples ``(shape, name, color, layer)``)
    unit : model unit, declared in the file (coordinates are written as they are)
    """
    path = Path(path)
    code = _occt_code(unit, path)
    doc, st, ct, lt = _new_doc()
    for it in items:
        it = it if isinstance(it, Item) else Item(*it)
        lab = st.AddShape(it.shape, False)
        static(TDataStd_Name, "Set")(lab, TCollection_ExtendedString(it.name))
        if it.color is not None:
            col = Quantity_Color(*map(float, it.color), Quantity_TOC_sRGB)
            for ctype in _COLOR_TYPES:
                ct.SetColor(lab, col, ctype)
        if it.layer:
            lt.SetLayer(lab, TCollection_ExtendedString(it.layer))
    static(XCAFDoc_DocumentTool, "SetLengthUnit")(doc, METRES_PER_UNIT[canonical_unit(unit)])
    with atomic_file(path, protect, suffix=path.suffix or ".tmp") as tmp:
        try:
            writer = STEPCAFControl_Writer()  # construct first: it resets the unit statics
            Interface_Static.SetCVal_s("xstep.cascade.unit", code)
            Interface_Static.SetCVal_s("write.step.unit", code)
            Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
            Interface_Static.SetIVal_s("write.surfacecurve.mode", 0)  # no pcurves: half the size
            writer.SetNameMode(True)
            writer.SetColorMode(True)
            writer.SetLayerMode(True)
            if not writer.Transfer(doc, STEPControl_AsIs):
                raise InputError("the STEP writer could not transfer the shapes", path)
            if writer.Write(str(tmp)) != IFSelect_ReturnStatus.IFSelect_RetDone:
                raise InputError("the STEP writer failed", path)
        finally:
            Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")
            Interface_Static.SetCVal_s("write.step.unit", "MM")
            Interface_Static.SetIVal_s("write.surfacecurve.mode", 1)
        text = tmp.read_bytes().decode("latin-1")
        tmp.write_bytes(fixed_timestamp(canonical_style_order(text)).encode("latin-1"))


_REF = re.compile(r"#(\d+)")
_ENTITY_START = re.compile(r"(?m)^(?=#\d+ = )")
_STYLE_ROOT = "MECHANICAL_DESIGN_GEOMETRIC_PRESENTATION_REPRESENTATION("


def canonical_style_order(text: str) -> str:
    """The STEP text with its presentation (colour) section in a fixed order.

    OpenCascade writes the colour styles (one ``MECHANICAL_DESIGN_GEOMETRIC_PRESENTATION_
    REPRESENTATION`` block per coloured shape, at the end of the DATA section) in the order
    of a map keyed by memory addresses, so two runs number them differently. Here the
    blocks are sorted by their content (the shapes they colour keep their numbers) and the
    section is renumbered over the same entity numbers, depth first; shared entities (a
    colour used by several blocks) stay shared. A file without that section, or where
    anything outside it refers into it, is returned unchanged.
    """
    head, sep, rest = text.partition("DATA;\n")
    body, endsec, tail = rest.rpartition("ENDSEC;")
    if not sep or not endsec:
        return text
    chunks = [c for c in _ENTITY_START.split(body) if c.strip()]
    ents = []  # (id, content without "#id = " and without the final ";")
    for c in chunks:
        name, _, content = c.partition(" = ")
        if not name.startswith("#") or not content.rstrip().endswith(";"):
            return text
        ents.append((int(name[1:]), content.rstrip()[:-1]))
    start = next((k for k, (_, c) in enumerate(ents) if c.startswith(_STYLE_ROOT)), None)
    if start is None:
        return text
    section = {i: re.sub(r"\n\s*", "", c) for i, c in ents[start:]}
    if any(int(r) in section for _, c in ents[:start] for r in _REF.findall(c)):
        return text
    memo = {}

    def key(i, depth=0):  # the content with references into the section expanded
        if i not in memo:
            memo[i] = _REF.sub(lambda m: "{" + key(int(m.group(1)), depth + 1) + "}" if int(m.group(1)) in section
                               else m.group(0), section[i]) if depth < 50 else section[i]
        return memo[i]

    roots = sorted(section, key=lambda i: (not section[i].startswith(_STYLE_ROOT), key(i)))
    new_ids, order = iter(sorted(section)), []
    renum = {}

    def visit(i):
        if i in renum:
            return
        renum[i] = next(new_ids)
        order.append(i)
        for r in _REF.findall(section[i]):
            if int(r) in section:
                visit(int(r))

    for i in roots:
        visit(i)
    lines = [f"#{renum[i]} = " + _REF.sub(lambda m: f"#{renum.get(int(m.group(1)), int(m.group(1)))}",
                                         section[i]) + ";\n" for i in order]
    return head + sep + "".join(chunks[:start]) + "".join(lines) + endsec + tail


def read_named_step(path) -> tuple[list, str]:
    """Read a named STEP file back: its top-level shapes with names, colours, layers.

    Returns
    -------
    items : list of :class:`Item`
    unit : the file's length unit (shapes are in it)
    """
    path = Path(path)
    _check_readable(path)
    reader = STEPCAFControl_Reader()
    reader.SetNameMode(True)
    reader.SetColorMode(True)
    reader.SetLayerMode(True)
    if reader.ReadFile(str(path)) != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise InputError("not a readable STEP file", path)
    unit = _step_unit(reader.Reader(), path)
    doc, st, ct, lt = _new_doc()
    Interface_Static.SetCVal_s("xstep.cascade.unit", _occt_code(unit, path))
    try:
        if not reader.Transfer(doc):
            raise InputError("no shape could be transferred from this STEP file", path)
    finally:
        Interface_Static.SetCVal_s("xstep.cascade.unit", "MM")
    main = doc.Main()
    st = static(XCAFDoc_DocumentTool, "ShapeTool")(main)
    ct = static(XCAFDoc_DocumentTool, "ColorTool")(main)
    lt = static(XCAFDoc_DocumentTool, "LayerTool")(main)
    layer_of = {}
    layer_labels = TDF_LabelSequence()
    lt.GetLayerLabels(layer_labels)
    for i in range(layer_labels.Length()):
        lay = layer_labels.Value(i + 1)
        text = TCollection_ExtendedString()
        lt.GetLayer(lay, text)
        members = TDF_LabelSequence()
        static(type(lt), "GetShapesOfLayer")(lay, members)
        for j in range(members.Length()):
            layer_of.setdefault(_entry(members.Value(j + 1)), text.ToExtString())
    labels = TDF_LabelSequence()
    st.GetFreeShapes(labels)
    out = []
    for i in range(labels.Length()):
        lab = labels.Value(i + 1)
        name_attr = TDataStd_Name()
        name = name_attr.Get().ToExtString() if lab.FindAttribute(TDataStd_Name.GetID_s(), name_attr) else ""
        color = None
        col = Quantity_Color()
        for ctype in _COLOR_TYPES:
            if static(type(ct), "GetColor")(lab, ctype, col):  # the label overload is the static one
                r, g, b = col.Values(Quantity_TOC_sRGB)
                color = (r, g, b)
                break
        entry = _entry(lab)
        layer = layer_of.get(entry)
        if layer is None:  # a lone face comes back as a shell: its layer sits on a sub-label
            layer = next((v for k, v in layer_of.items() if k.startswith(entry + ":")), None)
        if color is None:
            subs = TDF_LabelSequence()
            static(type(st), "GetSubShapes")(lab, subs)
            for j in range(subs.Length()):
                for ctype in _COLOR_TYPES:
                    if static(type(ct), "GetColor")(subs.Value(j + 1), ctype, col):
                        color = col.Values(Quantity_TOC_sRGB)
                        break
                if color is not None:
                    break
        out.append(Item(static(type(st), "GetShape")(lab), name, color, layer))
    return out, unit
