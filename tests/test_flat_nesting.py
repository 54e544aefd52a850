"""Flat patterns nested on sheets (pqcad.fabricate.flat), read back with ezdxf: one layer
per sheet, labels with panel types, the quantity table, sheet titles by group (thickness,
material), parts inside their sheets and never overlapping (exact polygon test), and bad
input refused before anything is written; the MaxRects nesting (the default) against the
shelf packer (``method="shelf"``) on panels of varied sizes."""
from __future__ import annotations

import collections
import os
import re
import subprocess
import sys
from pathlib import Path

import ezdxf
import numpy as np
import pytest
from ezdxf import bbox
from matplotlib.path import Path as MplPath

from pqcad.errors import InputError
from pqcad.fabricate.flat import METHODS, nest, sheet_layer, write_dxf
from pqcad.fabricate.panels import PanelOptions, build_panels

T = 0.024  # 24 mm glass, metres
MARGIN = 0.01
ROOT = Path(__file__).resolve().parents[1]


def grid_mesh(xs, ys, z=None):
    """Quads on the grid ``xs`` x ``ys``, ``z = z(x)`` (a cylinder: planar quads); ids by (row, col)."""
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    Z = np.zeros_like(X) if z is None else z(X)
    V = np.stack([X, Y, Z], -1).reshape(-1, 3)
    idx = np.arange(len(xs) * len(ys)).reshape(len(xs), len(ys))
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    rc = np.stack(np.meshgrid(np.arange(len(xs) - 1), np.arange(len(ys) - 1), indexing="ij"), -1)
    return V, F, rc.reshape(-1, 2)


@pytest.fixture(scope="module")
def flat_typed():
    """A flat 3 x 4 grid, columns 1.0, 1.0 and 0.6 m wide, rows 0.8 m: two congruent types
    (column widths), named by hand as the types module would (A: 1.0 x 0.8, B: 0.6 x 0.8)."""
    V, F, rc = grid_mesh(np.array([0.0, 1.0, 2.0, 2.6]), np.arange(5) * 0.8)
    p = build_panels(V, F, T, ids=rc)
    types = ["B" if c == 2 else "A" for c in rc[:, 0]]
    return p, types


@pytest.fixture(scope="module")
def cylinder():
    """A mitred 24 mm cylinder roof (radius 4 m, 6 x 4 quads, uneven columns): caps differ."""
    ang = np.array([-0.5, -0.3, -0.15, 0.0, 0.2, 0.35, 0.6])
    V, F, rc = grid_mesh(4.0 * np.sin(ang), np.arange(5) * 0.9, lambda X: np.sqrt(16.0 - X ** 2))
    return build_panels(V, F, T, PanelOptions(edges="mitre", tolerance=1e-6), ids=rc)


def read_back(path):
    """The DXF read back: doc, parts (layer -> polygons with their caps), labels, sheets, quantity texts."""
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    pts = lambda e: np.array([q[:2] for q in e.get_points()])  # noqa: E731
    parts = collections.defaultdict(list)
    for e in msp.query("LWPOLYLINE"):
        if e.dxf.layer.startswith("SHEET_"):
            assert e.closed
            parts[e.dxf.layer].append(pts(e))
    caps = [pts(e) for e in msp.query('LWPOLYLINE[layer=="CAP_OUT" | layer=="CAP_IN"]')]
    labels = [(t.dxf.text, np.array(t.dxf.align_point)[:2]) for t in msp.query('TEXT[layer=="LABELS"]')]
    sheets = sorted((pts(e) for e in msp.query('LWPOLYLINE[layer=="SHEETS"]')), key=lambda S: S[:, 0].min())
    titles = [t.dxf.text for t in msp.query('TEXT[layer=="SHEETS"]')]
    table = list(msp.query('TEXT[layer=="QUANTITIES"]'))
    return doc, dict(parts), caps, labels, sheets, titles, table


def separation(A, B):
    """The largest gap between the projections of point sets A and B on any axis tried: the edge
    normals of both (enough for convex polygons: > 0 exactly when they do not overlap) and x, y.
    Any axis with a positive gap proves the two disjoint, bounding boxes or not."""
    axes = [np.array([1.0, 0.0]), np.array([0.0, 1.0])]
    for P in (A, B):
        E = np.roll(P, -1, axis=0) - P
        axes += [np.array([-e[1], e[0]]) / np.hypot(*e) for e in E]
    return max(max((B @ n).min() - (A @ n).max(), (A @ n).min() - (B @ n).max()) for n in axes)


def test_separation_is_exact_not_bounding_boxes():
    diamond = np.array([[1.0, 0], [2, 1], [1, 2], [0, 1]])
    beside = diamond + [1.6, 1.6]  # bounding boxes overlap, polygons do not
    assert separation(diamond, beside) > 0
    assert separation(diamond, diamond + [1.2, 0.5]) < 0  # overlapping
    assert separation(diamond, diamond + [2.0, 0]) == pytest.approx(0.0, abs=1e-12)  # touching at a corner


def check_layout(path, info, p, W, H, gm=MARGIN):
    """Audit clean; every part on its sheet's layer, inside the sheet within the margin, at
    least the margin from every other part of the sheet (caps included); labels inside their part."""
    doc, parts, caps, labels, sheets, titles, table = read_back(path)
    auditor = doc.audit()
    assert not auditor.has_errors, [str(e) for e in auditor.errors]
    n = info["sheets"]
    assert sorted(parts) == sorted(sheet_layer(k) for k in range(n)) and len(sheets) == n
    assert all(sheet_layer(k) in doc.layers for k in range(n))
    assert not doc.modelspace().query('*[layer=="PANELS"]')
    assert sum(len(v) for v in parts.values()) == p.count
    for k in range(n):
        S = sheets[k]
        assert np.ptp(S[:, 0]) == pytest.approx(W) and np.ptp(S[:, 1]) == pytest.approx(H)
        x0, eps = S[:, 0].min(), 1e-9 * max(W, H)
        # a part with its caps: the outline and the caps whose centroids lie nearest it
        mine = [[P] + [C for C in caps if np.linalg.norm(C.mean(0) - P.mean(0)) < 0.05 * min(np.ptp(P, 0))]
                for P in parts[sheet_layer(k)]]
        assert all(len(polys) == (3 if caps else 1) for polys in mine)  # each part its two caps
        for polys in mine:
            Q = np.concatenate(polys)
            assert Q[:, 0].min() >= x0 + gm - eps and Q[:, 0].max() <= x0 + W - gm + eps
            assert Q[:, 1].min() >= gm - eps and Q[:, 1].max() <= H - gm + eps
        for a in range(len(mine)):
            for b in range(a + 1, len(mine)):
                assert separation(np.concatenate(mine[a]), np.concatenate(mine[b])) >= gm * (1 - 1e-9)
    outlines = [P for v in parts.values() for P in v]
    for _, at in labels:
        assert sum(MplPath(P).contains_point(at) for P in outlines) == 1
    return doc, parts, labels, sheets, titles, table


def table_rows(table):
    """The quantity table's rows: ``{type: (quantity, area of one part or None, total area)}``."""
    rows = {}
    for t in table:
        cells = [c.strip() for c in t.dxf.text.split("|")]
        if len(cells) == 4 and cells[1].isdigit():
            rows[cells[0]] = (int(cells[1]), None if cells[2] == "-" else float(cells[2]), float(cells[3]))
    return rows


def test_typed_patterns_labels_table_and_titles(tmp_path, flat_typed):
    p, types = flat_typed
    path = tmp_path / "flat.dxf"
    info = write_dxf(path, p, "m", sheet=(2.2, 1.8), margin=MARGIN, types=types, material="glass")
    assert info["sheets"] >= 3
    doc, parts, labels, sheets, titles, table = check_layout(path, info, p, 2.2, 1.8)
    assert doc.header["$INSUNITS"] == 6
    # every panel id exactly once, with its type
    seen = collections.Counter(text.split(" / ")[0] for text, _ in labels)
    assert seen == collections.Counter(p.ids) and max(seen.values()) == 1
    assert sorted(text for text, _ in labels) == sorted(f"{i} / {t}" for i, t in zip(p.ids, types))
    # the quantity table: one row per type, summing to the panel count, area of one part
    rows = table_rows(table)
    assert sorted(rows) == ["A", "B"] and sum(q for q, _, _ in rows.values()) == p.count
    assert rows["A"][0] == 8 and rows["A"][1] == pytest.approx(0.8) and rows["A"][2] == pytest.approx(6.4)
    assert rows["B"][0] == 4 and rows["B"][1] == pytest.approx(0.48)
    assert info["quantities"][0] == {"type": "A", "quantity": 8, "area": pytest.approx(0.8),
                                     "total_area": pytest.approx(6.4)}
    # the table lies outside every sheet (its text boxes measured by ezdxf)
    for t in table:
        box = bbox.extents([t])
        for S in sheets:
            assert box.extmax.x < S[:, 0].min() or box.extmin.x > S[:, 0].max() or box.extmax.y < 0
    # titles name the sheet, the count and the group
    n = info["sheets"]
    assert titles == [f"sheet {k} of {n}, 24 mm, glass (2.2 x 1.8 m)" for k in range(1, n + 1)]
    assert info["group"] == "24 mm, glass"
    assert {pl["label"] for pl in info["placements"]} == {text for text, _ in labels}
    assert all(pl["layer"] == sheet_layer(pl["sheet"]) for pl in info["placements"])


def test_untyped_patterns_one_row_all(tmp_path, flat_typed):
    p, _ = flat_typed
    path = tmp_path / "plain.dxf"
    info = write_dxf(path, p, "m", sheet=(3.21, 6.0))
    _, _, labels, _, titles, table = check_layout(path, info, p, 3.21, 6.0)
    assert sorted(text for text, _ in labels) == sorted(p.ids)
    rows = table_rows(table)
    assert rows == {"all": (p.count, None, pytest.approx(p.area.sum()))}
    assert titles[0].startswith(f"sheet 1 of {info['sheets']}, 24 mm (")


def test_mitred_cylinder_caps_inside_and_apart(tmp_path, cylinder):
    p = cylinder
    path = tmp_path / "cyl.dxf"
    types = [f"C{c}" for c in range(p.count)]
    info = write_dxf(path, p, "m", sheet=(1.5, 2.0), types=types)
    assert info["sheets"] >= 2
    doc, parts, labels, _, _, table = check_layout(path, info, p, 1.5, 2.0)
    assert len(doc.modelspace().query('LWPOLYLINE[layer=="CAP_OUT"]')) == p.count
    rows = table_rows(table)
    assert sum(q for q, _, _ in rows.values()) == p.count and len(rows) == p.count
    assert [r["type"] for r in info["quantities"]][:3] == ["C0", "C1", "C2"]  # shorter names first
    # true shape: each outline has its panel's edge lengths
    for text, at in labels:
        i = p.ids.index(text.split(" / ")[0])
        (P,) = [P for v in parts.values() for P in v if MplPath(P).contains_point(at)]
        L = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
        assert sorted(L) == pytest.approx(sorted(p.edge_lengths[i, : p.sizes[i]]), rel=1e-9)


def test_millimetres_and_material_in_titles(tmp_path):
    V, F, rc = grid_mesh(np.array([0.0, 1000.0, 2000.0]), np.array([0.0, 800.0, 1600.0]))
    p = build_panels(V, F, 24.0, ids=rc)
    info = write_dxf(tmp_path / "mm.dxf", p, "mm", sheet=("2200mm", "1800mm"), margin="10mm",
                     material="float glass")
    _, _, _, _, titles, _ = check_layout(tmp_path / "mm.dxf", info, p, 2200.0, 1800.0, gm=10.0)
    assert titles[0] == f"sheet 1 of {info['sheets']}, 24 mm, float glass (2200 x 1800 mm)"


def test_same_panels_same_bytes_across_hash_seeds(tmp_path):
    script = (
        "import sys, numpy as np\n"
        "from pqcad.fabricate.flat import write_dxf\n"
        "from pqcad.fabricate.panels import build_panels\n"
        "V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]], float)\n"
        "p = build_panels(V, np.array([[0, 1, 2, 3], [1, 4, 5, 2]]), 0.02)\n"
        "write_dxf(sys.argv[1], p, 'm', sheet=(1.2, 1.2), types=['A', 'A'], material='glass')\n")
    for seed in (1, 4):
        env = dict(os.environ, PYTHONHASHSEED=str(seed))
        subprocess.run([sys.executable, "-c", script, str(tmp_path / f"{seed}.dxf")], check=True, env=env,
                       cwd=ROOT, timeout=120)
    a, b = (tmp_path / "1.dxf").read_bytes(), (tmp_path / "4.dxf").read_bytes()
    assert a == b
    doc = ezdxf.readfile(tmp_path / "1.dxf")
    assert [len(doc.modelspace().query(f'LWPOLYLINE[layer=="SHEET_{k}"]')) for k in (1, 2)] == [1, 1]


BAD = [
    (dict(sheet=(0.9, 0.9)), r"2 panel\(s\) do not fit on a 0\.9 x 0\.9 m sheet \(0\.88 x 0\.88 inside the margin 0\.01\): "
     r"the largest, R00-C00, is 1 x 1 m; also R01-C00 \(1 x 1\)"),
    (dict(sheet=(0.5, 3.0)), r"do not fit on a 0\.5 x 3 m sheet"),
    (dict(margin=-0.01), r"margin .* must be >= 0, got -0\.01"),
    (dict(margin="-5mm"), r"margin .* must be >= 0"),
    (dict(margin=0.6), r"margin 0\.6 leaves no room on a 1\.2 x 3 sheet"),
    (dict(sheet=(0.0, 3.0)), r"sheet width must be a positive finite length, got 0\.0"),
    (dict(sheet=(1.2, -3.0)), r"sheet height must be a positive finite length"),
    (dict(sheet=(float("inf"), 3.0)), r"sheet width must be finite, got inf"),
    (dict(sheet=(1.2, float("nan"))), r"sheet height must be finite, got nan"),
    (dict(sheet=(1.2, "1e400")), r"sheet height must be finite"),
    (dict(sheet=(1.2,)), r"sheet must be \(width, height\)"),
    (dict(sheet=(1.2, "tall")), r"sheet height: cannot read 'tall' as a length"),
    (dict(types=["A"]), r"types must name every panel: 1 type names for 2 panels"),
    (dict(types="AB"), r"types must be a list of one type name per panel, got the string 'AB'"),
    (dict(types=["A", ""]), r"types\[1\] must be a non-empty one-line string"),
    (dict(types=["A", 2]), r"types\[1\] must be a non-empty one-line string, got 2"),
    (dict(types=["A", "B\nC"]), r"types\[1\] must be a non-empty one-line string"),
    (dict(material=""), r"material must be a non-empty one-line string"),
    (dict(label_height=-1.0), r"label height must be a positive number"),
]


@pytest.mark.parametrize("kw,message", BAD, ids=[f"{i}-{next(iter(kw))}" for i, (kw, _) in enumerate(BAD)])
def test_bad_input_refused_before_writing(tmp_path, kw, message):
    V, F, rc = grid_mesh(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0]))
    p = build_panels(V, F, T, ids=rc)
    kw = {"sheet": (1.2, 3.0), **kw}
    path = tmp_path / "out.dxf"
    with pytest.raises(InputError, match=message) as exc:
        write_dxf(path, p, "m", **kw)
    text = str(exc.value)
    assert "\n" not in text and text.startswith(f"{path}: ")
    assert not path.exists() and os.listdir(tmp_path) == []  # no file, no temporary
    good = write_dxf(path, p, "m", sheet=(1.2, 3.0))  # an existing file stays as it was
    before = path.read_bytes()
    with pytest.raises(InputError):
        write_dxf(path, p, "m", **kw)
    assert path.read_bytes() == before and os.listdir(tmp_path) == ["out.dxf"] and good["sheets"] == 1


@pytest.mark.parametrize("method", METHODS)
def test_nest_refuses_the_same_sheets(flat_typed, method):
    p, _ = flat_typed
    with pytest.raises(InputError, match=r"8 panel\(s\) do not fit .*: the largest, R00-C00, is 1 x 0\.8 m; also R00-C01 .* \+3 more$"):
        nest(p, "m", sheet=(0.85, 0.85), method=method)
    with pytest.raises(InputError, match="must be >= 0"):
        nest(p, "m", margin=-1e-3, method=method)
    assert re.fullmatch(r"R0\d-C0\d", p.ids[0])


@pytest.fixture(scope="module")
def varied():
    """35 flat quads of varied sizes (0.35 to 1.85 m wide, 0.4 to 1.6 m high) and shapes: a
    grid of uneven columns and rows whose inner vertices are moved up to 8 cm in the plane."""
    xs = np.cumsum([0, 0.45, 1.3, 0.7, 1.85, 0.35, 1.1, 0.6])
    ys = np.cumsum([0, 0.55, 1.2, 0.4, 0.9, 1.6])
    V, F, rc = grid_mesh(xs, ys)
    inner = (V[:, 0] > 0) & (V[:, 0] < xs[-1]) & (V[:, 1] > 0) & (V[:, 1] < ys[-1])
    V[inner, :2] += np.random.default_rng(29).uniform(-0.08, 0.08, (int(inner.sum()), 2))
    return build_panels(V, F, T, ids=rc)


def check_nest(placements, p, W, H, gm=MARGIN):
    """``nest()``'s placements: every panel once in panel order, its bounding box as given and
    inside the sheet within the margin, the boxes grown by the margin never overlapping on a
    sheet, the parts at least the margin apart (exact polygon test), true shape kept."""
    assert [q["index"] for q in placements] == list(range(p.count))
    assert [q["id"] for q in placements] == list(p.ids)
    eps = 1e-12 * max(W, H)
    O2 = p.coords2d("outline")
    for q in placements:
        P = q["polys"][0]
        np.testing.assert_allclose(P.min(axis=0), [q["x"], q["y"]], rtol=0, atol=eps)
        np.testing.assert_allclose(np.ptp(P, axis=0), [q["width"], q["height"]], rtol=1e-12)
        assert q["x"] >= gm - eps and q["x"] + q["width"] <= W - gm + eps
        assert q["y"] >= gm - eps and q["y"] + q["height"] <= H - gm + eps
        Q = O2[q["index"], : p.sizes[q["index"]]]
        L = lambda A: np.linalg.norm(np.roll(A, -1, axis=0) - A, axis=1)  # noqa: E731
        np.testing.assert_allclose(L(P), L(Q), rtol=1e-12)
    for a in range(len(placements)):
        for b in range(a + 1, len(placements)):
            A, B = placements[a], placements[b]
            if A["sheet"] != B["sheet"]:
                continue
            apart = (A["x"] + A["width"] + gm <= B["x"] + eps or B["x"] + B["width"] + gm <= A["x"] + eps
                     or A["y"] + A["height"] + gm <= B["y"] + eps or B["y"] + B["height"] + gm <= A["y"] + eps)
            assert apart, (A["id"], B["id"])
            assert separation(A["polys"][0], B["polys"][0]) >= gm * (1 - 1e-9)


@pytest.mark.parametrize("sheet", [(3.21, 6.0), (2.5, 2.5), (2.0, 2.5), (2.2, 1.8)])
def test_maxrects_apart_inside_each_once_and_fewer_sheets_than_shelves(varied, sheet):
    p = varied
    placements, W, H, gm, n = nest(p, "m", sheet=sheet)
    check_nest(placements, p, W, H, gm)
    assert n == max(q["sheet"] for q in placements) + 1 and {q["sheet"] for q in placements} == set(range(n))
    assert any(q["height"] > q["width"] for q in placements)  # turned by 90 deg (all lie landscape first)
    shelf, _, _, _, n_shelf = nest(p, "m", sheet=sheet, method="shelf")
    check_nest(shelf, p, W, H, gm)
    assert n <= n_shelf
    if sheet == (3.21, 6.0):
        assert (n, n_shelf) == (2, 3)  # 29.5 m2 of glass: two 19.3 m2 sheets, where shelves need three


def test_maxrects_is_deterministic_and_written_apart(tmp_path, varied):
    p = varied
    a, b = nest(p, "m", sheet=(2.2, 1.8)), nest(p, "m", sheet=(2.2, 1.8))
    key = lambda pl: [(q["sheet"], q["x"], q["y"], q["rotation_deg"]) for q in pl]  # noqa: E731
    assert key(a[0]) == key(b[0])
    info = write_dxf(tmp_path / "a.dxf", p, "m", sheet=(2.2, 1.8))
    write_dxf(tmp_path / "b.dxf", p, "m", sheet=(2.2, 1.8))
    assert (tmp_path / "a.dxf").read_bytes() == (tmp_path / "b.dxf").read_bytes()
    assert info["sheets"] == a[4]
    check_layout(tmp_path / "a.dxf", info, p, 2.2, 1.8)  # read back: inside, apart, labels in parts


@pytest.mark.parametrize("method", METHODS)
def test_part_the_size_of_the_usable_sheet_fits(method):
    """A 1.18 x 2.98 m panel on a 1.2 x 3 m sheet with a 10 mm margin fits, lying either way
    (its measured side, 1.1800000000000002, is an ulp over the usable 1.18); one 1 mm more is
    refused."""
    for xs, ys in (([0.0, 1.18], [0.0, 2.98]), ([0.3, 3.28], [0.7, 1.88])):
        V, F, rc = grid_mesh(np.array(xs), np.array(ys))
        p = build_panels(V, F, T, ids=rc)
        placements, W, H, gm, n = nest(p, "m", sheet=(1.2, 3.0), method=method)
        assert n == 1 and (placements[0]["x"], placements[0]["y"]) == pytest.approx((gm, gm), abs=1e-15)
        assert (placements[0]["width"], placements[0]["height"]) == pytest.approx((1.18, 2.98))
        check_nest(placements, p, W, H, gm)
    V, F, rc = grid_mesh(np.array([0.0, 1.18, 2.36]), np.array([0.0, 2.98]))  # two: one a sheet
    placements, _, _, _, n = nest(build_panels(V, F, T, ids=rc), "m", sheet=(1.2, 3.0), method=method)
    assert n == 2 and sorted(q["sheet"] for q in placements) == [0, 1]
    V, F, rc = grid_mesh(np.array([0.0, 1.181]), np.array([0.0, 2.98]))
    with pytest.raises(InputError, match=r"1 panel\(s\) do not fit on a 1\.2 x 3 m sheet .* is 2\.98 x 1\.181 m$"):
        nest(build_panels(V, F, T, ids=rc), "m", sheet=(1.2, 3.0), method=method)


def test_unknown_method_refused(flat_typed):
    with pytest.raises(InputError, match=r"nesting method must be one of auto, maxrects, shelf, got 'guess'"):
        nest(flat_typed[0], "m", method="guess")


def test_maxrects_places_as_rectpacks_own_packer(varied):
    """nest() drives rectpack's MaxRectsBssf sheets itself (closing a sheet that can hold
    none of the parts left): the placements of rectpack's own offline bin-best-fit packer."""
    import rectpack

    from pqcad.fabricate.flat import _Grid, _orient

    p = varied
    placements, W, H, gm, n = nest(p, "m", sheet=(2.2, 1.8))
    O2 = p.coords2d("outline")
    grid = _Grid(W, H, gm, [_orient([O2[i, : p.sizes[i]]])[1:] for i in range(p.count)])
    packer = rectpack.newPacker(mode=rectpack.PackingMode.Offline, bin_algo=rectpack.PackingBin.BBF,
                                pack_algo=rectpack.MaxRectsBssf, sort_algo=rectpack.SORT_AREA, rotation=True)
    for k, (wi, hi) in enumerate(grid.sizes):
        packer.add_rect(wi, hi, rid=k)
    packer.add_bin(*grid.bin, count=float("inf"))
    packer.pack()
    theirs = sorted((k, b, grid.at(x), grid.at(y), (w, h) != grid.sizes[k]) for b, x, y, w, h, k in packer.rect_list())
    ours = [(q["index"], q["sheet"], q["x"], q["y"], q["height"] > q["width"]) for q in placements]
    assert ours == theirs and len(packer) == n


def test_many_small_parts_on_one_sheet_are_nested_apart_inside_and_once():
    """225 parts of 0.1 m on a 2 x 2 m sheet (about 330 by area): ``auto`` takes the shelves
    there (MaxRects' free list grows with the parts on a sheet), every part apart, inside,
    once, on one sheet."""
    V, F, rc = grid_mesh(np.arange(16) * 0.1, np.arange(16) * 0.1)
    p = build_panels(V, F, 0.0, ids=rc)
    placements, W, H, gm, n = nest(p, "m", sheet=(2.0, 2.0))
    check_nest(placements, p, W, H, gm)
    assert n == 1
