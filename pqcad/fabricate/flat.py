"""Flat patterns: every panel laid flat, true shape and true scale, nested on sheets, in DXF.

Each panel's outline (:attr:`pqcad.fabricate.panels.Panels.outline`, the section in its reference
plane) is taken in the panel's own plane frame (seen from outside), turned to its
smallest bounding rectangle (lying landscape), and placed on sheets by simple shelf
packing (next fit, decreasing height) with a margin around and between panels. The DXF
(ezdxf, R2010) holds, in the model unit (header ``$INSUNITS`` set):

* layer ``PANELS``: one closed ``LWPOLYLINE`` per panel;
* layer ``LABELS``: one ``TEXT`` per panel, its id, at the outline's centroid;
* layer ``SHEETS``: the sheet rectangles (closed ``LWPOLYLINE``) and their titles;
* layers ``CAP_OUT`` / ``CAP_IN`` (mitred panels with thickness only): the outer and inner
  faces of the panel, same placement, so the mitre can be ground.

Written atomically (:func:`pqcad.io_util.atomic_file`), never over a protected input.
Byte-stable: the same panels give the same file (header dates fixed at 2000-01-01, fixed
GUIDs and CLASS order, handles in creation order).
"""
from __future__ import annotations

import contextlib
import math

import numpy as np

from pqcad.errors import InputError
from pqcad.fabricate.panels import Panels, check_outputs
from pqcad.units import METRES_PER_UNIT, canonical_unit, parse_length

__all__ = ["DXF_INSUNITS", "nest", "write_dxf"]

#: pqcad unit -> DXF $INSUNITS code
DXF_INSUNITS = {"in": 1, "ft": 2, "mi": 3, "mm": 4, "cm": 5, "m": 6, "km": 7, "uin": 8,
                "mil": 9, "yd": 10, "um": 13, "dm": 14}
_IMPERIAL = {"in", "ft", "mi", "uin", "mil", "yd"}

LAYERS = {"PANELS": 7, "LABELS": 3, "SHEETS": 8, "CAP_OUT": 1, "CAP_IN": 5}


def _metres(x, what):
    """A length given in metres (number) or with a unit ("3210mm") -> metres."""
    v = parse_length(x, "m", what)
    if not math.isfinite(v):
        raise InputError(f"{what} must be finite, got {x!r}")
    return v


def _rotate(P, ang):
    c, s = math.cos(ang), math.sin(ang)
    return P @ np.array([[c, s], [-s, c]])


def _orient(polys):
    """Best rotation (smallest bounding box, landscape) of a panel's 2-D polygons."""
    ref = polys[0]
    allp = np.concatenate(polys)
    E = np.roll(ref, -1, axis=0) - ref
    best = None
    for ang in -np.arctan2(E[:, 1], E[:, 0]):
        R = _rotate(allp, float(ang))
        w, h = np.ptp(R, axis=0)
        key = (round(w * h, 12), 0 if w >= h else 1)
        if best is None or key < best[0]:
            best = (key, float(ang), w, h)
    _, ang, w, h = best
    if h > w:
        ang += math.pi / 2
        w, h = h, w
    return ang, w, h


def nest(panels: Panels, unit: str, sheet=(3.21, 6.0), margin=0.01):
    """Place the panels on sheets (shelf packing). Returns ``(placements, W, H, gapm, nsheets)``.

    ``sheet`` (width, height) and ``margin`` are in metres (numbers) or carry a unit.
    Each placement: ``id``, ``index``, ``sheet`` (0-based), ``x``, ``y`` (lower-left of the
    bounding box on the sheet), ``rotation_deg``, ``width``, ``height``, ``polys`` (the
    placed 2-D polygons, sheet coordinates, outline first).
    """
    u = canonical_unit(unit)
    try:
        sw, sh = sheet
    except (TypeError, ValueError):
        raise InputError(f"sheet must be (width, height), got {sheet!r}") from None
    k = METRES_PER_UNIT[u]
    W = _metres(sw, "sheet width") / k
    H = _metres(sh, "sheet height") / k
    gm = _metres(margin, "margin") / k
    if not (W > 0 and H > 0):
        raise InputError(f"sheet size must be positive, got {sheet!r}")
    if gm < 0 or 2 * gm >= min(W, H):
        raise InputError(f"margin must be >= 0 and leave room on the sheet, got {margin!r}")
    caps = panels.solid and panels.edges == "mitre"
    O2 = panels.coords2d("outline")
    T2 = panels.coords2d("top") if caps else None
    B2 = panels.coords2d("bottom") if caps else None
    uw, uh = W - 2 * gm, H - 2 * gm
    oriented, too_big = [], []
    for i in range(panels.count):
        s = int(panels.sizes[i])
        polys = [O2[i, :s]] + ([T2[i, :s], B2[i, :s]] if caps else [])
        ang, w, h = _orient(polys)  # landscape: w >= h
        fits = [(w <= uw and h <= uh), (h <= uw and w <= uh)]
        if not any(fits):
            too_big.append(f"{panels.ids[i]} ({w:.4g} x {h:.4g})")
        oriented.append((i, ang, w, h, polys, fits))
    if too_big:
        more = f" +{len(too_big) - 5} more" if len(too_big) > 5 else ""
        raise InputError(f"{len(too_big)} panel(s) do not fit on a {W:.4g} x {H:.4g} {u} sheet with "
                         f"margin {gm:.4g}: {', '.join(too_big[:5])}{more}")
    best = None
    for portrait in (False, True):  # lay all panels landscape, or all portrait; keep the better
        items = []
        for i, ang, w, h, polys, fits in oriented:
            turn = (portrait and fits[1]) or not fits[0]
            items.append((i, ang + math.pi / 2, h, w, polys) if turn else (i, ang, w, h, polys))
        placements = _shelves(items, panels.ids, W, H, gm)
        nsh = max(p["sheet"] for p in placements) + 1 if placements else 0
        last = sum(p["width"] * p["height"] for p in placements if p["sheet"] == nsh - 1)
        key = (nsh, last)
        if best is None or key < best[0]:
            best = (key, placements)
    placements = best[1]
    placements.sort(key=lambda p: p["index"])
    nsheets = (max(p["sheet"] for p in placements) + 1) if placements else 0
    return placements, W, H, gm, nsheets


def _shelves(items, ids, W, H, gm):
    """Next-fit decreasing-height shelf packing of ``(i, angle, w, h, polys)`` items."""
    items = sorted(items, key=lambda it: (-round(it[3], 9), it[0]))
    placements = []
    sheet_i, x, y, shelf_h = 0, gm, gm, 0.0
    for i, ang, w, h, polys in items:
        if x + w > W - gm + 1e-12 * W:
            y += shelf_h + gm
            x, shelf_h = gm, 0.0
        if y + h > H - gm + 1e-12 * H:
            sheet_i += 1
            x, y, shelf_h = gm, gm, 0.0
        R = [_rotate(p, ang) for p in polys]
        lo = np.concatenate(R).min(axis=0)
        placed = [r - lo + np.array([x, y]) for r in R]
        placements.append({"id": ids[i], "index": i, "sheet": sheet_i, "x": float(x), "y": float(y),
                           "rotation_deg": math.degrees(ang) % 360.0, "width": float(w),
                           "height": float(h), "polys": placed})
        x += w + gm
        shelf_h = max(shelf_h, h)
    return placements


def _centroid(P):
    x, y = P[:, 0], P[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    c = x * yn - xn * y
    a = c.sum() / 2
    if abs(a) < 1e-300:
        return P.mean(axis=0)
    return np.array([((x + xn) * c).sum() / (6 * a), ((y + yn) * c).sum() / (6 * a)])


@contextlib.contextmanager
def _fixed_dxf_metadata():
    """ezdxf's fixed header dates (``$TDCREATE``, ``$TDUPDATE``: 2000-01-01), GUIDs and marker."""
    import ezdxf

    before = ezdxf.options.write_fixed_meta_data_for_testing
    ezdxf.options.write_fixed_meta_data_for_testing = True
    try:
        yield
    finally:
        ezdxf.options.write_fixed_meta_data_for_testing = before


def write_dxf(path, panels: Panels, unit: str, sheet=(3.21, 6.0), margin=0.01, protect=(),
              label_height=None) -> dict:
    """Write the flat patterns of all panels, nested on sheets, to a DXF file.

    Parameters
    ----------
    path : output ``.dxf`` (atomic; never over a file in ``protect``)
    panels : :class:`pqcad.fabricate.panels.Panels`
    unit : model unit (coordinates are written in it; ``$INSUNITS`` declares it)
    sheet : (width, height) of a sheet, in metres (numbers) or with units (``"3210mm"``);
        default 3.21 x 6.0 m
    margin : border and spacing between panels, metres or with a unit; default 10 mm
    label_height : text height in the model unit (default: scaled to each panel)

    Returns
    -------
    dict : ``path``, ``unit``, ``sheets``, ``sheet_size`` and ``margin`` (model units),
        ``utilisation`` (panel area / sheet area), ``placements`` (id, sheet, x, y,
        rotation_deg, width, height).
    """
    import ezdxf
    from ezdxf.enums import TextEntityAlignment

    (target,) = check_outputs([path], protect)
    try:
        u = canonical_unit(unit)
    except InputError as exc:
        raise InputError(str(exc), path) from None
    if u not in DXF_INSUNITS:
        raise InputError(f"length unit {u} has no DXF $INSUNITS code", path)
    placements, W, H, gm, nsheets = nest(panels, u, sheet, margin)

    with _fixed_dxf_metadata():  # ezdxf stamps the creation time into the file otherwise
        doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = DXF_INSUNITS[u]
    doc.header["$MEASUREMENT"] = 0 if u in _IMPERIAL else 1
    doc.header["$LUNITS"] = 2
    for name, color in LAYERS.items():
        if name not in doc.layers:
            doc.layers.add(name, color=color)
    msp = doc.modelspace()
    pitch = W + max(0.05 * W, 4 * gm)
    for si in range(nsheets):
        x0 = si * pitch
        msp.add_lwpolyline([(x0, 0.0), (x0 + W, 0.0), (x0 + W, H), (x0, H)], format="xy", close=True,
                           dxfattribs={"layer": "SHEETS"})
        th = 0.02 * min(W, H)
        msp.add_text(f"SHEET {si + 1} ({W:.6g} x {H:.6g} {u})",
                     dxfattribs={"layer": "SHEETS", "height": th}).set_placement(
            (x0, H + 0.5 * th), align=TextEntityAlignment.BOTTOM_LEFT)
    caps = panels.solid and panels.edges == "mitre"
    for p in placements:
        off = np.array([p["sheet"] * pitch, 0.0])
        polys = [q + off for q in p["polys"]]
        msp.add_lwpolyline([tuple(map(float, q)) for q in polys[0]], format="xy", close=True,
                           dxfattribs={"layer": "PANELS"})
        if caps:
            msp.add_lwpolyline([tuple(map(float, q)) for q in polys[1]], format="xy", close=True,
                               dxfattribs={"layer": "CAP_OUT"})
            msp.add_lwpolyline([tuple(map(float, q)) for q in polys[2]], format="xy", close=True,
                               dxfattribs={"layer": "CAP_IN"})
        w, h = p["width"], p["height"]
        name = p["id"]
        hgt = label_height if label_height else min(0.15 * min(w, h), 0.8 * w / (0.7 * max(len(name), 1)))
        c = _centroid(polys[0])
        msp.add_text(name, dxfattribs={"layer": "LABELS", "height": float(hgt)}).set_placement(
            (float(c[0]), float(c[1])), align=TextEntityAlignment.MIDDLE_CENTER)

    from pqcad.io_util import atomic_file

    # ezdxf adds a CLASS per entity type in use in the order of a set (it changes with
    # PYTHONHASHSEED): register them in sorted order first
    for dxftype in sorted(doc.entitydb.dxf_types_in_use()):
        doc.classes.add_class(dxftype)
    with atomic_file(target, protect, suffix=".dxf") as tmp, _fixed_dxf_metadata():
        doc.saveas(tmp)
    area = float(panels.area.sum())
    return {
        "path": str(target), "unit": u, "sheets": nsheets, "sheet_size": [W, H], "margin": gm,
        "utilisation": area / (nsheets * W * H) if nsheets else 0.0,
        "placements": [{k: v for k, v in p.items() if k != "polys"} for p in placements],
    }
