# PQOpenPanels.py -- open pqcad's panels.step in FreeCAD 0.20: one named, coloured
# Part::Feature per panel, without the Import.insert crash.
#
# FreeCAD 0.20's Import.insert with default options segfaults on pqcad's panels.step (many
# root shapes), and the GUI's default import merges every panel into one grey compound with
# the names lost. This file reads the STEP once with Part.read (the shapes, in file order),
# takes the panel names (PRODUCT 'P-0001' ...) and pqcad's planarity colours (STYLED_ITEM ->
# COLOUR_RGB) from the STEP text, and makes one Part::Feature per panel.
#
# Use:
#   GUI:       Macro -> Macros... -> PQOpenPanels.py -> Execute, pick panels.step
#              (the panels go into the active document, or a new one)
#   headless:  PQ_PANELS_STEP=out/panels.step PQ_PANELS_SAVE=panels.FCStd freecadcmd PQOpenPanels.py
#   convert:   PQ_PANELS_STEP=out/panels.step PQ_PANELS_BREP=panels.brep freecadcmd PQOpenPanels.py
#              (writes panels.brep and panels.brep.json: names, colours; PQPanelize.FCMacro runs
#              this in a separate process, so FreeCAD's GUI never waits on the STEP reader)
# Exit code (headless): 0 ok, 2 bad input, 1 failure.
#
# Also a module: PQPanelize.FCMacro imports read_panels / load_converted / make_panel from here.

import json
import os
import re
import sys
import time

import FreeCAD
import Part

_ENTITY = re.compile(r"#(\d+)\s*=\s*([A-Z0-9_]*)\s*\((.*?)\)\s*;", re.S)
_REF = re.compile(r"#(\d+)")
_NAMED = {"red": (1.0, 0.0, 0.0), "green": (0.0, 1.0, 0.0), "blue": (0.0, 0.0, 1.0),
          "yellow": (1.0, 1.0, 0.0), "magenta": (1.0, 0.0, 1.0), "cyan": (0.0, 1.0, 1.0),
          "black": (0.0, 0.0, 0.0), "white": (1.0, 1.0, 1.0)}


def step_names_colours(text):
    """(names, colours) from STEP text: product names in file order, and the colour of each
    styled shape (STYLED_ITEM target) in file order, (r, g, b) 0..1. pqcad writes one
    product and one styled solid per panel, in panel order."""
    ents = {}
    for m in _ENTITY.finditer(text):
        ents[int(m.group(1))] = (m.group(2), m.group(3))
    names = [re.match(r"\s*'((?:[^']|'')*)'", a).group(1).replace("''", "'")
             for _, (t, a) in sorted(ents.items()) if t == "PRODUCT" and re.match(r"\s*'", a)]
    styled = []
    for i, (t, a) in sorted(ents.items()):
        if t != "STYLED_ITEM":
            continue
        refs = [int(r) for r in _REF.findall(a)]
        if refs:
            styled.append((refs[-1], _colour(ents, refs[:-1])))
    styled.sort()
    return names, [c for _, c in styled]


def _colour(ents, start):
    """The first COLOUR_RGB (or pre-defined colour) reached from the style entities."""
    todo, seen = list(start), set()
    while todo:
        i = todo.pop(0)
        if i in seen or i not in ents:
            continue
        seen.add(i)
        t, a = ents[i]
        if t == "COLOUR_RGB":
            nums = re.findall(r"[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?", a.split(",", 1)[1])
            return tuple(float(x) for x in nums[:3])
        if t == "DRAUGHTING_PRE_DEFINED_COLOUR":
            return _NAMED.get(a.strip(" '").lower())
        todo.extend(int(r) for r in _REF.findall(a))
    return None


def panel_shapes(compound):
    """The panels of a read compound: its solids, else (thickness 0) its faces."""
    return list(compound.Solids) or list(compound.Faces)


def read_panels(path):
    """[(name, shape, colour or None)] of a panels STEP, in file order; one Part.read."""
    compound = Part.read(path)
    shapes = panel_shapes(compound)
    with open(path, "r", encoding="latin-1") as fh:
        names, colours = step_names_colours(fh.read())
    if len(names) != len(shapes):
        names = [f"P-{i + 1:04d}" for i in range(len(shapes))]
    if len(colours) != len(shapes):
        colours = [None] * len(shapes)
    return list(zip(names, shapes, colours))


def convert(step, brep):
    """Read STEP once, write the panels as one BREP compound (fast to read in FreeCAD) and
    ``brep + '.json'`` with names and colours. Returns the JSON dict."""
    t = time.monotonic()
    items = read_panels(step)
    Part.makeCompound([s for _, s, _ in items]).exportBrep(brep)
    info = {"step": step, "count": len(items), "names": [n for n, _, _ in items],
            "colours": [c for _, _, c in items], "seconds": time.monotonic() - t}
    with open(brep + ".json", "w", encoding="utf-8") as fh:
        json.dump(info, fh)
    return info


def load_converted(brep):
    """[(name, shape, colour)] from convert()'s files (a BREP read: well under a second)."""
    with open(brep + ".json", encoding="utf-8") as fh:
        info = json.load(fh)
    compound = Part.Shape()
    compound.importBrep(brep)
    shapes = panel_shapes(compound)
    if len(shapes) != info["count"]:
        raise RuntimeError(f"{brep}: {len(shapes)} shapes, {info['count']} expected")
    return [(n, s, tuple(c) if c else None) for n, s, c in zip(info["names"], shapes, info["colours"])]


def make_panel(doc, name, shape, colour, label=None):
    """One Part::Feature, labelled by the panel name (property PanelName), coloured in the GUI."""
    obj = doc.addObject("Part::Feature", re.sub(r"\W", "_", name) or "Panel")
    obj.Shape = shape
    obj.Label = label or name
    obj.addProperty("App::PropertyString", "PanelName", "PQ panels", "panel name in the STEP file")
    obj.PanelName = name
    if colour is not None and getattr(obj, "ViewObject", None) is not None:
        obj.ViewObject.ShapeColor = tuple(float(x) for x in colour[:3])
    return obj


def open_panels(path, doc=None):
    """Open panels.step into doc (a new document if None): a group 'Panels' of named,
    coloured Part::Features. Returns the group."""
    if doc is None:
        stem = re.sub(r"\W", "_", os.path.splitext(os.path.basename(path))[0]) or "Panels"
        doc = FreeCAD.newDocument(stem)
    items = read_panels(path)
    doc.openTransaction("Open panels")
    group = doc.addObject("App::DocumentObjectGroup", "Panels")
    group.Label = os.path.basename(path)
    group.addObjects([make_panel(doc, n, s, c) for n, s, c in items])
    doc.commitTransaction()
    doc.recompute()
    return group


def _main():
    step = os.environ.get("PQ_PANELS_STEP", "").strip()
    gui = bool(getattr(FreeCAD, "GuiUp", False))
    if not step and gui:
        from PySide import QtGui
        import FreeCADGui
        step, _ = QtGui.QFileDialog.getOpenFileName(FreeCADGui.getMainWindow(), "pqcad panels STEP", "",
                                                    "STEP (*.step *.stp)")
        if not step:
            return 0
    if not step or not os.path.isfile(step):
        print(f"PQOpenPanels: set PQ_PANELS_STEP to a panels STEP file (got {step!r})", file=sys.stderr)
        return 2
    brep = os.environ.get("PQ_PANELS_BREP", "").strip()
    try:
        if brep:
            info = convert(step, brep)
            print(f"PQOpenPanels: {info['count']} panels -> {brep} ({info['seconds']:.1f} s)", flush=True)
            return 0
        doc = FreeCAD.ActiveDocument if gui else None
        group = open_panels(step, doc)
        save = os.environ.get("PQ_PANELS_SAVE", "").strip()
        if save:
            group.Document.saveAs(os.path.abspath(save))
        print(f"PQOpenPanels: {len(group.Group)} panels from {step}", flush=True)
        if gui:
            import FreeCADGui
            FreeCADGui.SendMsgToActiveView("ViewFit")
        return 0
    except Exception as exc:
        print(f"PQOpenPanels: {step}: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        return 1


# freecadcmd imports a .py script as a module named after the file; the GUI runs it as __main__.
if __name__ in ("__main__", "PQOpenPanels"):
    _code = _main()
    if not getattr(FreeCAD, "GuiUp", False):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_code)
