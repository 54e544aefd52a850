"""Flat patterns: every panel laid flat, true shape and true scale, nested on sheets, in DXF.

Each panel's outline (:attr:`pqcad.fabricate.panels.Panels.outline`, the section in its reference
plane) is taken in the panel's own plane frame (seen from outside), turned to its
smallest bounding rectangle (lying landscape), and the rectangles placed on sheets with a
margin around and between panels (:func:`nest`): by default MaxRects (rectpack's
``MaxRectsBssf``, offline, largest area first, each part in the sheet where it fits best,
turned by 90 deg where that fits better), on exact integers (every length times one power
of two, no rounding: parts keep the margin between them exactly); ``method="shelf"`` is the
simple shelf packing (next fit, decreasing height) it replaced, kept for comparison
(``scripts/bench_nesting.py``). Both keep parts inside the sheet less the margin within
``1e-12`` of the sheet (a part the size of the usable sheet fits). Parts are nested by
group, one thickness and one material: a job has one thickness
(:attr:`~pqcad.fabricate.panels.Panels.thickness`) and at most one material (the
``material`` argument), so today the one group is all the panels. Sheet ``k`` lies at
``x = (k - 1) * pitch`` (pitch: the sheet width and a spacing). The DXF (ezdxf, R2010)
holds, in the model unit (header ``$INSUNITS`` set):

* layers ``SHEET_1``, ``SHEET_2``, ...: one closed ``LWPOLYLINE`` per part, on the layer of
  its sheet (a cutting program per sheet is a layer);
* layer ``LABELS``: one ``TEXT`` per part at the outline's centroid: its panel id, or
  ``"<id> / <type>"`` when panel types are given (congruent panels share a type name);
* layer ``SHEETS``: the sheet rectangles (closed ``LWPOLYLINE``) and their titles above
  them, ``"sheet 1 of 3, 24 mm, glass (3.21 x 6 m)"`` (the group: thickness, material);
* layer ``QUANTITIES``: the quantity table, ``TEXT`` lines right-aligned left of the first
  sheet (outside every sheet): a title, a header, and one line per type
  ``"A | 12 | 2.25 | 27"`` (type, quantity, area of one part, total area, in the model
  unit squared; the area of one part is its type's first panel's); without types one line
  ``"all | <count> | - | <total area>"``;
* layers ``CAP_OUT`` / ``CAP_IN`` (mitred panels with thickness only): the outer and inner
  faces of the panel, same placement, so the mitre can be ground.

Bad input (sheet side zero, negative or not finite, negative margin, a part larger than
the sheet, types not one name per panel) is an :class:`~pqcad.errors.InputError` raised
before anything is written. Written atomically (:func:`pqcad.io_util.atomic_file`), never
over a protected input. Byte-stable: the same panels give the same file (header dates
fixed at 2000-01-01, fixed GUIDs and CLASS order, handles in creation order).
"""
from __future__ import annotations

import contextlib
import math

import numpy as np

from pqcad.errors import InputError
from pqcad.fabricate.panels import Panels, check_outputs
from pqcad.io_util import atomic_file
from pqcad.units import METRES_PER_UNIT, canonical_unit, parse_length

__all__ = ["DXF_INSUNITS", "LAYERS", "METHODS", "nest", "quantities", "sheet_layer", "write_dxf"]

#: pqcad unit -> DXF $INSUNITS code
DXF_INSUNITS = {"in": 1, "ft": 2, "mi": 3, "mm": 4, "cm": 5, "m": 6, "km": 7, "uin": 8,
                "mil": 9, "yd": 10, "um": 13, "dm": 14}
_IMPERIAL = {"in", "ft", "mi", "uin", "mil", "yd"}

#: the fixed layers and their colours; the parts go on one layer per sheet (:func:`sheet_layer`)
LAYERS = {"LABELS": 3, "SHEETS": 8, "CAP_OUT": 1, "CAP_IN": 5, "QUANTITIES": 2}
PART_COLOR = 7


def sheet_layer(sheet: int) -> str:
    """The layer of the parts on sheet ``sheet`` (0-based, as in a placement): ``SHEET_1``, ..."""
    return f"SHEET_{sheet + 1}"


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


#: the nesting methods of :func:`nest`: MaxRects (rectpack), next-fit shelves, and ``auto``
#: (the default): MaxRects unless more than :data:`MAXRECTS_PARTS` parts fit a sheet by area
METHODS = ("auto", "maxrects", "shelf")
#: MaxRects keeps a list of free rectangles that grows with the parts on a sheet and is
#: pruned pairwise: 1,280 small parts on one sheet took 150 s. Beyond this many parts per
#: sheet (by area) the shelves are used: with so many small parts they fill a sheet as well.
MAXRECTS_PARTS = 60


def nest(panels: Panels, unit: str, sheet=(3.21, 6.0), margin=0.01, method="auto"):
    """Place the panels on sheets. Returns ``(placements, W, H, gapm, nsheets)``.

    Parameters
    ----------
    panels : :class:`pqcad.fabricate.panels.Panels`
    unit : the model unit (``W``, ``H``, the margin and the placements are in it)
    sheet : (width, height) in metres (numbers) or with a unit; default 3.21 x 6 m
    margin : border and gap between parts, metres or with a unit; default 10 mm
    method : ``"auto"`` (default: ``maxrects`` unless more than :data:`MAXRECTS_PARTS`
        parts fit a sheet by area, then ``shelf``), ``"maxrects"`` (rectpack's MaxRects, best short side fit, offline,
        largest area first, parts turned by 90 deg where that packs better) or ``"shelf"``
        (next-fit shelves of decreasing height, all parts landscape or all portrait,
        the better of the two; the packer before MaxRects, kept for comparison)

    Returns
    -------
    placements : list of dict, in panel order: ``id``, ``index``, ``sheet`` (0-based),
        ``x``, ``y`` (lower-left of the bounding box on the sheet), ``rotation_deg``,
        ``width``, ``height``, ``polys`` (the placed 2-D polygons, sheet coordinates,
        outline first)
    W, H, gapm : the sheet and the margin in the model unit
    nsheets : int

    Raises
    ------
    InputError : (one line) an unknown method, a sheet that is not two lengths, a side
        that is zero, negative or not finite, a negative margin or one that leaves no
        room, and parts larger than the sheet (the largest named, with its size).
    """
    if method not in METHODS:
        raise InputError(f"nesting method must be one of {', '.join(METHODS)}, got {method!r}")
    u = canonical_unit(unit)
    W, H, gm = _sheet_size(sheet, margin, METRES_PER_UNIT[u])
    caps = panels.solid and panels.edges == "mitre"
    O2 = panels.coords2d("outline")
    T2 = panels.coords2d("top") if caps else None
    B2 = panels.coords2d("bottom") if caps else None
    oriented = []
    for i in range(panels.count):
        s = int(panels.sizes[i])
        polys = [O2[i, :s]] + ([T2[i, :s], B2[i, :s]] if caps else [])
        ang, w, h = _orient(polys)  # landscape: w >= h
        oriented.append((i, ang, w, h, polys))
    grid = _Grid(W, H, gm, [(w, h) for _, _, w, h, _ in oriented])
    fits = [grid.fits(k) for k in range(len(oriented))]
    too_big = [(i, w, h) for (i, _, w, h, _), f in zip(oriented, fits) if not any(f)]
    if too_big:
        raise InputError(_too_big(too_big, panels.ids, W, H, gm, u))
    if method == "auto":
        per_sheet = (W * H) / max(float(np.mean([(w + gm) * (h + gm) for _, _, w, h, _ in oriented])), 1e-300)
        method = "shelf" if per_sheet > MAXRECTS_PARTS else "maxrects"
    if method == "shelf":
        placements = _nest_shelf(oriented, fits, panels.ids, W, H, gm)
    else:
        placements = _maxrects(oriented, grid, panels.ids)
    placements.sort(key=lambda p: p["index"])
    nsheets = (max(p["sheet"] for p in placements) + 1) if placements else 0
    return placements, W, H, gm, nsheets


class _Grid:
    """The nesting's lengths as exact integers: every float is a dyadic rational
    (``m * 2**e``), so all of them times one power of two ``K`` are integers, with no
    rounding. The bin is the sheet less the margin, ``(W - gm) * K`` (plus the slack
    ``tol``, the power of two at most ``1e-12`` of the sheet's shorter side, so a part the
    size of the usable sheet fits although its measured size is an ulp over); each part
    grows by the margin, ``(w + gm) * K``: parts placed apart in the bin keep the margin
    between them exactly, and lie inside the sheet less the margin within ``tol``.
    """

    def __init__(self, W, H, gm, sizes):
        self.tol = math.ldexp(1.0, math.floor(math.log2(1e-12 * min(W, H))))
        vals = [W, H, gm, self.tol] + [v for wh in sizes for v in wh]
        self.K = max(float(v).as_integer_ratio()[1] for v in vals)  # a power of two
        self.gm = gm
        self.bin = (self.exact(W) - self.exact(gm) + self.exact(self.tol),
                    self.exact(H) - self.exact(gm) + self.exact(self.tol))
        self.sizes = [(self.exact(w) + self.exact(gm), self.exact(h) + self.exact(gm)) for w, h in sizes]

    def exact(self, v):
        """``v * K`` as an exact integer."""
        n, d = float(v).as_integer_ratio()
        return n * (self.K // d)

    def fits(self, k):
        """Part ``k`` fits on an empty sheet (as it lies, turned by 90 deg)."""
        (wi, hi), (bw, bh) = self.sizes[k], self.bin
        return [wi <= bw and hi <= bh, hi <= bw and wi <= bh]

    def at(self, X):
        """The sheet coordinate of the integer bin coordinate ``X`` (nearest float)."""
        return self.gm + X / self.K


def _place(i, ang, x, y, w, h, polys, ids, sheet_i):
    """The placement of panel ``i``: its polygons turned by ``ang``, bounding box at ``(x, y)``."""
    R = [_rotate(p, ang) for p in polys]
    lo = np.concatenate(R).min(axis=0)
    placed = [r - lo + np.array([x, y]) for r in R]
    return {"id": ids[i], "index": i, "sheet": sheet_i, "x": float(x), "y": float(y),
            "rotation_deg": math.degrees(ang) % 360.0, "width": float(w),
            "height": float(h), "polys": placed}


def _maxrects(oriented, grid, ids):
    """MaxRects nesting of the ``(i, angle, w, h, polys)`` parts on :class:`_Grid` integers.

    rectpack's offline bin-best-fit packing with ``MaxRectsBssf`` sheets, as its
    ``newPacker(bin_algo=PackingBin.BBF, pack_algo=MaxRectsBssf, sort_algo=SORT_AREA)``:
    the parts by decreasing area (ties in panel order), each into the open sheet where it
    fits best (the first of equals), turned by 90 deg where that fits better, else onto a
    new sheet. The same placements, but a sheet that can hold none of the parts left is
    closed, where rectpack keeps trying every sheet for every part (quadratic: 2.7 s for
    5,120 panels of the wave roof, 0.3 s so). Deterministic: the sheets are numbered in
    the order they were opened.
    """
    from rectpack import MaxRectsBssf

    order = sorted(range(len(oriented)), key=lambda k: -grid.sizes[k][0] * grid.sizes[k][1])
    # the shortest short side and long side of the parts left after the j-th: a sheet that
    # cannot hold that rectangle (either way round) can hold none of them
    left = [(math.inf, math.inf)] * (len(order) + 1)
    for j in range(len(order) - 1, -1, -1):
        wi, hi = grid.sizes[order[j]]
        left[j] = (min(left[j + 1][0], wi, hi), min(left[j + 1][1], max(wi, hi)))
    sheets, open_ = [], []  # open_: (sheet number, bin), in the order opened
    placements = []
    for j, k in enumerate(order):
        wi, hi = grid.sizes[k]
        fit = [(f, n) for n, (_, b) in enumerate(open_) if (f := b.fitness(wi, hi)) is not None]
        if fit:
            at = min(fit, key=lambda t: t[0])[1]  # the first of equals
        else:
            sheets.append(MaxRectsBssf(*grid.bin, rot=True))
            open_.append((len(sheets) - 1, sheets[-1]))
            at = len(open_) - 1
        sheet_i, b = open_[at]
        r = b.add_rect(wi, hi, rid=k)
        if j + 1 < len(order) and b.fitness(*left[j + 1]) is None:
            del open_[at]
        i, ang, w, h, polys = oriented[k]
        if r.width != wi:  # turned by 90 deg (a square grown part never is)
            ang, w, h = ang + math.pi / 2, h, w
        placements.append(_place(i, ang, grid.at(r.x), grid.at(r.y), w, h, polys, ids, sheet_i))
    return placements


def _nest_shelf(oriented, fits, ids, W, H, gm):
    """Shelf nesting: all parts landscape, or all portrait (where they fit so), the better."""
    best = None
    for portrait in (False, True):  # lay all panels landscape, or all portrait; keep the better
        items = []
        for (i, ang, w, h, polys), fit in zip(oriented, fits):
            turn = (portrait and fit[1]) or not fit[0]
            items.append((i, ang + math.pi / 2, h, w, polys) if turn else (i, ang, w, h, polys))
        placements = _shelves(items, ids, W, H, gm)
        nsh = max(p["sheet"] for p in placements) + 1 if placements else 0
        last = sum(p["width"] * p["height"] for p in placements if p["sheet"] == nsh - 1)
        key = (nsh, last)
        if best is None or key < best[0]:
            best = (key, placements)
    return best[1]


def _sheet_size(sheet, margin, k):
    """Checked sheet ``(W, H)`` and margin in the model unit (``k`` metres per model unit).

    Refused, one line each: a sheet that is not two lengths, a side that is zero, negative or
    not finite, a negative margin, a margin that leaves no room on the sheet.
    """
    try:
        sw, sh = sheet
    except (TypeError, ValueError):
        raise InputError(f"sheet must be (width, height), got {sheet!r}") from None
    W = _metres(sw, "sheet width") / k
    H = _metres(sh, "sheet height") / k
    for what, v, given in (("width", W, sw), ("height", H, sh)):
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"sheet {what} must be a positive finite length, got {given!r}")
    gm = _metres(margin, "margin") / k
    if not gm >= 0:
        raise InputError(f"margin (border and gap between parts) must be >= 0, got {margin!r}")
    if 2 * gm >= min(W, H):
        raise InputError(f"margin {margin!r} leaves no room on a {W:.4g} x {H:.4g} sheet")
    return W, H, gm


def _too_big(too_big, ids, W, H, gm, u):
    """One line naming the largest parts that fit on no sheet, their sizes against the sheet."""
    too_big = sorted(too_big, key=lambda t: (-float(f"{t[1]:.9g}"), -float(f"{t[2]:.9g}"), t[0]))  # ties: panel order
    i, w, h = too_big[0]
    rest = [f"{ids[j]} ({a:.4g} x {b:.4g})" for j, a, b in too_big[1:5]]
    more = f" +{len(too_big) - 5} more" if len(too_big) > 5 else ""
    also = f"; also {', '.join(rest)}{more}" if rest else ""
    return (f"{len(too_big)} panel(s) do not fit on a {W:.4g} x {H:.4g} {u} sheet "
            f"({W - 2 * gm:.4g} x {H - 2 * gm:.4g} inside the margin {gm:.4g}): the largest, "
            f"{ids[i]}, is {w:.4g} x {h:.4g} {u}{also}")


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
        placements.append(_place(i, ang, x, y, w, h, polys, ids, sheet_i))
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


def _check_name(x, what):
    """A name written into a TEXT line: a non-empty one-line string."""
    if not isinstance(x, str) or not x.strip() or any(ord(c) < 32 for c in x):
        raise InputError(f"{what} must be a non-empty one-line string, got {x!r}")
    return x


def _check_types(types, count):
    """``types`` as a list of ``count`` names (one per panel), or None."""
    if types is None:
        return None
    if isinstance(types, (str, bytes)):
        raise InputError(f"types must be a list of one type name per panel, got the string {types!r}")
    try:
        types = list(types)
    except TypeError:
        raise InputError(f"types must be a list of one type name per panel, got {types!r}") from None
    if len(types) != count:
        raise InputError(f"types must name every panel: {len(types)} type names for {count} panels")
    for i, t in enumerate(types):
        _check_name(t, f"types[{i}]")
    return [str(t) for t in types]


def quantities(panels: Panels, types=None) -> list:
    """The quantity table: one row per panel type (``type``, ``quantity``, ``area``, ``total_area``).

    Parameters
    ----------
    panels : :class:`pqcad.fabricate.panels.Panels`
    types : list of str, optional: one type name per panel (congruent panels share one)

    Returns
    -------
    list of dict : types in spreadsheet order (``A`` .. ``Z``, ``AA``, ...); ``area`` is the
        area of one part (the type's first panel's, model unit squared), ``total_area`` the
        sum over the type. Without types one row ``all`` (``area`` None: the parts differ).
    """
    area = np.asarray(panels.area, dtype=float)
    if types is None:
        return [{"type": "all", "quantity": int(panels.count), "area": None,
                 "total_area": float(area.sum())}]
    first, members = {}, {}
    for i, t in enumerate(types):
        first.setdefault(t, i)
        members.setdefault(t, []).append(i)
    return [{"type": t, "quantity": len(members[t]), "area": float(area[first[t]]),
             "total_area": float(area[members[t]].sum())}
            for t in sorted(members, key=lambda t: (len(t), t))]


def _group_title(panels: Panels, u: str, material) -> str:
    """The nesting group, as in the sheet titles: ``"24 mm, glass"`` (thickness in mm or in)."""
    t = float(panels.thickness) * METRES_PER_UNIT[u]
    if not (panels.solid and t > 0):
        thick = "zero thickness"
    elif u in _IMPERIAL:
        thick = f"{t / METRES_PER_UNIT['in']:.4g} in"
    else:
        thick = f"{t * 1000:.4g} mm"
    return thick if material is None else f"{thick}, {material}"


def _new_doc(u, nsheets):
    """An empty R2010 document in unit ``u`` with the fixed layers and ``SHEET_1`` .. ``SHEET_n``."""
    import ezdxf

    with _fixed_dxf_metadata():  # ezdxf stamps the creation time into the file otherwise
        doc = ezdxf.new("R2010")
    doc.header["$INSUNITS"] = DXF_INSUNITS[u]
    doc.header["$MEASUREMENT"] = 0 if u in _IMPERIAL else 1
    doc.header["$LUNITS"] = 2
    layers = list(LAYERS.items()) + [(sheet_layer(k), PART_COLOR) for k in range(nsheets)]
    for name, color in layers:
        if name not in doc.layers:
            doc.layers.add(name, color=color)
    return doc


def _draw_sheets(msp, nsheets, W, H, pitch, u, group):
    """The sheet rectangles and their titles (layer ``SHEETS``)."""
    from ezdxf.enums import TextEntityAlignment

    th = 0.02 * min(W, H)
    for si in range(nsheets):
        x0 = si * pitch
        msp.add_lwpolyline([(x0, 0.0), (x0 + W, 0.0), (x0 + W, H), (x0, H)], format="xy", close=True,
                           dxfattribs={"layer": "SHEETS"})
        msp.add_text(f"sheet {si + 1} of {nsheets}, {group} ({W:.6g} x {H:.6g} {u})",
                     dxfattribs={"layer": "SHEETS", "height": th}).set_placement(
            (x0, H + 0.5 * th), align=TextEntityAlignment.BOTTOM_LEFT)


def _label(p, types):
    """A part's label: its panel id, ``"<id> / <type>"`` with types."""
    return p["id"] if types is None else f"{p['id']} / {types[p['index']]}"


def _draw_parts(msp, placements, pitch, caps, types, label_height):
    """Each part's outline on its sheet's layer, its caps (mitred), its label (``LABELS``)."""
    from ezdxf.enums import TextEntityAlignment

    for p in placements:
        off = np.array([p["sheet"] * pitch, 0.0])
        polys = [q + off for q in p["polys"]]
        msp.add_lwpolyline([tuple(map(float, q)) for q in polys[0]], format="xy", close=True,
                           dxfattribs={"layer": sheet_layer(p["sheet"])})
        if caps:
            msp.add_lwpolyline([tuple(map(float, q)) for q in polys[1]], format="xy", close=True,
                               dxfattribs={"layer": "CAP_OUT"})
            msp.add_lwpolyline([tuple(map(float, q)) for q in polys[2]], format="xy", close=True,
                               dxfattribs={"layer": "CAP_IN"})
        w, h = p["width"], p["height"]
        name = _label(p, types)
        hgt = label_height if label_height else min(0.15 * min(w, h), 0.8 * w / (0.7 * max(len(name), 1)))
        c = _centroid(polys[0])
        msp.add_text(name, dxfattribs={"layer": "LABELS", "height": float(hgt)}).set_placement(
            (float(c[0]), float(c[1])), align=TextEntityAlignment.MIDDLE_CENTER)


def _draw_quantities(msp, rows, H, space, th, u, group):
    """The quantity table (layer ``QUANTITIES``): lines right-aligned ``space`` left of sheet 1."""
    from ezdxf.enums import TextEntityAlignment

    count = sum(r["quantity"] for r in rows)
    lines = [f"quantities: {count} parts, {group}",
             f"type | quantity | area of one part ({u}2) | total area ({u}2)"]
    lines += [f"{r['type']} | {r['quantity']} | {'-' if r['area'] is None else format(r['area'], '.6g')}"
              f" | {r['total_area']:.6g}" for r in rows]
    for k, text in enumerate(lines):
        msp.add_text(text, dxfattribs={"layer": "QUANTITIES", "height": th}).set_placement(
            (-space, H - 1.6 * th * k), align=TextEntityAlignment.TOP_RIGHT)


def write_dxf(path, panels: Panels, unit: str, sheet=(3.21, 6.0), margin=0.01, protect=(),
              label_height=None, types=None, material=None) -> dict:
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
    types : list of str, optional: one type name per panel (congruent panels share one);
        labels read ``"<id> / <type>"`` and the quantity table has a row per type
    material : str, optional: the material, in the sheet titles and the quantity table

    Returns
    -------
    dict : ``path``, ``unit``, ``sheets``, ``sheet_size`` and ``margin`` (model units),
        ``utilisation`` (panel area / sheet area), ``group`` (thickness, material),
        ``quantities`` (:func:`quantities`), ``placements`` (id, sheet, layer, label, x, y,
        rotation_deg, width, height).

    Raises
    ------
    InputError : before anything is written, for a bad path or unit, a sheet side that
        is zero, negative or not finite, a negative margin, a part larger than the sheet,
        types that are not one name per panel, a bad material or label height.
    """
    (target,) = check_outputs([path], protect)
    try:
        u = canonical_unit(unit)
        if u not in DXF_INSUNITS:
            raise InputError(f"length unit {u} has no DXF $INSUNITS code")
        types = _check_types(types, panels.count)
        material = None if material is None else _check_name(material, "material")
        if label_height is not None and not (isinstance(label_height, (int, float))
                                             and math.isfinite(label_height) and label_height > 0):
            raise InputError(f"label height must be a positive number, got {label_height!r}")
        placements, W, H, gm, nsheets = nest(panels, u, sheet, margin)
    except InputError as exc:
        raise InputError(str(exc), path) from None
    group = _group_title(panels, u, material)
    rows = quantities(panels, types)
    doc = _new_doc(u, nsheets)
    msp = doc.modelspace()
    pitch = W + max(0.05 * W, 4 * gm)
    _draw_sheets(msp, nsheets, W, H, pitch, u, group)
    _draw_parts(msp, placements, pitch, panels.solid and panels.edges == "mitre", types, label_height)
    _draw_quantities(msp, rows, H, pitch - W, 0.02 * min(W, H), u, group)
    # ezdxf adds a CLASS per entity type in use in the order of a set (it changes with
    # PYTHONHASHSEED): register them in sorted order first
    for dxftype in sorted(doc.entitydb.dxf_types_in_use()):
        doc.classes.add_class(dxftype)
    with atomic_file(target, protect, suffix=".dxf") as tmp, _fixed_dxf_metadata():
        doc.saveas(tmp)
    area = float(panels.area.sum())
    out = []
    for p in placements:
        q = {k: v for k, v in p.items() if k != "polys"}
        q["layer"] = sheet_layer(p["sheet"])
        q["label"] = _label(p, types)
        out.append(q)
    return {
        "path": str(target), "unit": u, "sheets": nsheets, "sheet_size": [W, H], "margin": gm,
        "utilisation": area / (nsheets * W * H) if nsheets else 0.0, "group": group,
        "quantities": rows, "placements": out,
    }
