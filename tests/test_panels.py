"""Fabrication panels: planar polygons, thickness, mitres, STEP written and read back with
real OpenCascade, schedules, DXF flat patterns read back with ezdxf, bad input, units."""
from __future__ import annotations

import csv
import json
from pathlib import Path

import ezdxf
import numpy as np
import pytest
from OCP.BRep import BRep_Tool
from OCP.BRepAlgoAPI import BRepAlgoAPI_Common
from OCP.BRepExtrema import BRepExtrema_DistShapeShape
from OCP.BRepGProp import BRepGProp
from OCP.GProp import GProp_GProps
from OCP.TopAbs import TopAbs_FACE, TopAbs_REVERSED
from OCP.TopExp import TopExp_Explorer
from OCP.TopoDS import TopoDS

from pqcad.geometry import analytic
from pqcad.mesh import io as meshio
from pqcad.cad.io import bounding_box
from pqcad.cad.make import bspline_face
from pqcad.cad.panels import panel_shape, verify_step, write_panels_step
from pqcad.cad.xcaf import read_named_step
from pqcad.errors import InputError
from pqcad.fabricate.flat import write_dxf
from pqcad.fabricate.panels import PanelOptions, build_panels, write_schedule

T = 0.012  # 12 mm glass, metres


def grid_mesh(nx, ny, h, f=None):
    """(nx x ny) quads of side h centred at the origin, z = f(x, y); rows/cols per face."""
    xs = (np.arange(nx + 1) - nx / 2) * h
    ys = (np.arange(ny + 1) - ny / 2) * h
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    Z = np.zeros_like(X) if f is None else f(X, Y)
    V = np.stack([X, Y, Z], -1).reshape(-1, 3)
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    rc = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij"), -1).reshape(-1, 2)
    return V, F, rc


def parab(x, y):
    return x ** 2 / 40 + y ** 2 / 30


def curved_mesh(n=6, h=1.5, noise=0.0005, seed=3):
    """Translational paraboloid (an exact PQ mesh) with every vertex moved <= noise."""
    V, F, rc = grid_mesh(n, n, h, parab)
    rng = np.random.default_rng(seed)
    d = rng.standard_normal(V.shape)
    d *= noise * rng.uniform(0.5, 1.0, (len(V), 1)) / np.linalg.norm(d, axis=1, keepdims=True)
    return V + d, F, rc


def volume(shape):
    g = GProp_GProps()
    BRepGProp.VolumeProperties_s(shape, g)
    return g.Mass()


def side_face(solid, normal):
    """The face of a solid whose outward normal is closest to ``normal``."""
    best = None
    exp = TopExp_Explorer(solid, TopAbs_FACE)
    while exp.More():
        face = TopoDS.Face_s(exp.Current())
        d = BRep_Tool.Surface_s(face).Pln().Axis().Direction()
        n = np.array([d.X(), d.Y(), d.Z()]) * (-1 if face.Orientation() == TopAbs_REVERSED else 1)
        if best is None or n @ normal > best[1] @ normal:
            best = (face, n)
        exp.Next()
    return best


def listing(folder):
    return sorted(p.name for p in Path(folder).iterdir())


# ----------------------------------------------------------------------------------------
# STEP round trips
# ----------------------------------------------------------------------------------------
def test_planar_grid_square_step_roundtrip(tmp_path):
    V, F, _ = grid_mesh(10, 10, 1.5)
    p = build_panels(V, F, T)
    assert p.count == 100 and p.solid
    np.testing.assert_allclose(p.area, 2.25, rtol=1e-14)
    np.testing.assert_allclose(p.volume, 2.25 * T, rtol=1e-14)
    np.testing.assert_allclose(p.normal, [[0, 0, 1]] * 100, atol=1e-15)
    assert np.nanmax(p.node_torsion) < 1e-12
    path = tmp_path / "grid.step"
    info = write_panels_step(path, p, "m")
    rep = verify_step(path, info)
    assert rep["ok"] and rep["count"] == 100 and rep["invalid"] == 0
    assert rep["max_volume_rel_error"] < 1e-6 and rep["max_face_plane_deviation"] < 1e-9 * p.size
    rep = verify_step(path, p, unit="m")  # + every corner where it belongs
    assert rep["max_corner_deviation"] < 1e-9 * p.size
    items, unit = read_named_step(path)
    assert unit == "m"
    assert [it.name for it in items] == [f"P-{i:04d}" for i in range(1, 101)]
    for it in items:  # planar: all green
        assert it.color is not None and it.color[1] > 0.99 and it.color[0] < 0.01
        assert volume(it.shape) == pytest.approx(2.25 * T, rel=1e-6)
    box = bounding_box(items[0].shape)
    assert box[2] == pytest.approx(0.0, abs=1e-9) and box[5] == pytest.approx(T, abs=1e-9)
    assert listing(tmp_path) == ["grid.step"]


@pytest.fixture(scope="module")
def curved():
    return curved_mesh()


def test_curved_mesh_flattened_square(tmp_path, curved):
    V, F, rc = curved
    with pytest.raises(InputError, match="beyond the planarity tolerance"):
        build_panels(V, F, T)  # the default tolerance is "exactly planar"
    zdist = V[:, 2] - parab(V[:, 0], V[:, 1])
    p = build_panels(V, F, T, PanelOptions(tolerance=0.002), ids=rc, surface_distance=zdist)
    assert 1e-4 < p.move.max() < 0.002 and not p.flagged.any()
    assert p.ids[0] == "R00-C00" and p.ids[-1] == "R05-C05"
    np.testing.assert_allclose(p.volume, p.area * T, rtol=1e-12)
    # the flattening moved each vertex at most the tolerance, along the panel normal
    for i in range(p.count):
        d = p.flat[i] - V[F[i]]
        assert np.linalg.norm(d, axis=1).max() <= 0.002
    assert p.surface_distance.max() <= 0.0005 + 1e-12
    face = bspline_face(analytic.polynomial_patch(parab, (-5, 5), (-5, 5), 2))
    path = tmp_path / "curved.step"
    info = write_panels_step(path, p, "m", surface_face=face)
    rep = verify_step(path, p, unit="m")
    assert rep["ok"] and rep["design_surface"] and rep["count"] == 36
    items, _ = read_named_step(path)
    assert items[-1].name == "design surface" and all(it.layer == "panels" for it in items[:-1])
    # the reader returns a lone face as a shell and keeps its layer on the face's sub-label,
    # which read_named_step does not look at: check the layer in the file itself
    assert "PRESENTATION_LAYER_ASSIGNMENT('design surface'" in path.read_text()
    assert info["design_surface"] and info["bytes"] == path.stat().st_size
    assert info["format"] == "faceted" and rep["occt_checked"] == 36  # the surface appended to the compact file


def test_mitred_neighbours_meet_without_overlap(tmp_path, curved):
    V, F, _ = curved
    gap = 0.004
    sq = build_panels(V, F, T, PanelOptions(tolerance=0.002))
    mi = build_panels(V, F, T, PanelOptions(tolerance=0.002, edges="mitre"))
    mg = build_panels(V, F, T, PanelOptions(tolerance=0.002, edges="mitre", gap=gap))
    shapes = {}
    for name, p in (("sq", sq), ("mi", mi), ("mg", mg)):
        path = tmp_path / f"{name}.step"
        write_panels_step(path, p, "m")
        rep = verify_step(path, p, unit="m")  # valid, planar, volumes, corners, names
        assert rep["ok"] and rep["invalid"] == 0
        shapes[name] = [it.shape for it in read_named_step(path)[0]]
    size = sq.size
    # neighbour pairs across interior edges (each once)
    pairs = sorted({(min(f, g), max(f, g)) for f in range(mi.count) for g in mi.neighbour[f] if g >= 0})
    assert len(pairs) == 60
    sq_overlap = max(volume(BRepAlgoAPI_Common(shapes["sq"][f], shapes["sq"][g]).Shape())
                     for f, g in pairs[:10])
    assert sq_overlap > 1e-5 * sq.volume.min()  # square edges do overlap on a curved mesh ...
    for key, p, g_ in (("mi", mi, 0.0), ("mg", mg, gap)):
        for f, g in pairs:
            a, b = shapes[key][f], shapes[key][g]
            common = volume(BRepAlgoAPI_Common(a, b).Shape())
            assert abs(common) < 1e-6 * p.volume[f], (key, f, g, common)  # ... mitres do not
            d = BRepExtrema_DistShapeShape(a, b).Value()
            assert d <= g_ + 1e-9 * size and d >= g_ - 1e-9 * size, (key, f, g, d)
            # the two side faces of the joint, found by their outward normals on re-read
            j = list(p.neighbour[f]).index(g)
            fa, na = side_face(a, p.side_normal[f, j])
            fb, nb = side_face(b, -p.side_normal[f, j])
            assert np.dot(na, nb) < -1 + 1e-12  # parallel, facing each other
            d = BRepExtrema_DistShapeShape(fa, fb).Value()
            assert d <= g_ + 1e-9 * size and d >= g_ - 1e-9 * size, (key, f, g, d)
    # the mitre planes are shared exactly by both panels of a joint
    f, g = pairs[0]
    j = list(mi.neighbour[f]).index(g)
    jg = list(mi.neighbour[g]).index(f)
    np.testing.assert_array_equal(mi.side_normal[f, j], -mi.side_normal[g, jg])
    assert np.nanmax(mi.node_torsion_deg) > 1e-3  # a translational net is not torsion-free


def test_mitre_volume_and_sides(tmp_path, curved):
    V, F, _ = curved
    for side, lv in (("out", (0, T)), ("in", (-T, 0)), ("mid", (-T / 2, T / 2))):
        p = build_panels(V, F, T, PanelOptions(tolerance=0.002, edges="mitre", side=side))
        assert p.levels == lv
        i = 14
        sh = panel_shape(p, i)
        assert volume(sh) == pytest.approx(p.volume[i], rel=1e-9)
        off = (p.top[i] - p.flat[i]) @ p.normal[i]
        np.testing.assert_allclose(off, lv[1], atol=1e-12)


def test_zero_thickness_faces(tmp_path, curved):
    V, F, _ = curved
    p = build_panels(V, F, 0.0, PanelOptions(tolerance=0.002))
    assert not p.solid and np.all(p.volume == 0)
    path = tmp_path / "faces.step"
    info = write_panels_step(path, p, "m")
    rep = verify_step(path, info)
    assert rep["ok"] and rep["kind"] == "face" and rep["count"] == 36


def test_normals_decide_outside():
    V, F, _ = grid_mesh(3, 3, 1.0, parab)
    Fr = F[:, ::-1].copy()  # mesh oriented downwards
    p = build_panels(V, Fr, T)
    assert np.all(p.normal[:, 2] < 0)

    def up(P):
        return np.column_stack([-P[:, 0] / 20, -P[:, 1] / 15, np.ones(len(P))])

    q = build_panels(V, Fr, T, normals=up)
    assert np.all(q.normal[:, 2] > 0)
    assert np.all((q.top - q.bottom)[..., 2] > 0)


def test_a_face_folded_over_is_warned_a_face_across_a_crease_is_not():
    """The design-normal check: a face turned against the surface is named (it disagrees at
    its centre and every corner); a thin face on a 4 cm strip between two 90 deg creases
    (a keel's edge strip) whose centre's foot fell on the next face across a crease, where
    the normal is square to its own, is not (its corners' feet agree)."""
    V, F, _ = grid_mesh(3, 3, 1.0, parab)

    def up(P):
        return np.column_stack([-P[:, 0] / 20, -P[:, 1] / 15, np.ones(len(P))])

    V, F = V[F].reshape(-1, 3), np.arange(F.size).reshape(F.shape)  # faces apart: one can turn alone
    Ff = F.copy()
    Ff[4] = Ff[4, ::-1]  # the middle face turned over
    p = build_panels(V, Ff, T, normals=up)
    warned = [w for w in p.warnings if "disagree with the design-surface normal" in w]
    assert len(warned) == 1 and warned[0].startswith("1 face(s)") and "4" in warned[0].split("faces ")[-1]
    assert not any("disagree" in w for w in build_panels(V, F, T, normals=up).warnings)

    # a keel: the strip 0 <= y <= 0.04 at z = 0 (normal -z), its sides y = 0 and y = 0.04
    # (normals -y and +y) rising from it; two panels on the strip and a third 1.5 m x 8 cm
    # one from y = 0.002 to 0.08, tilted by 0.1 rad about its long axis: its centre's foot
    # (y = 0.041) on the +y side, whose normal its own meets at 96 deg
    def keel(P):
        N = np.tile([0.0, 0.0, -1.0], (len(P), 1))
        N[P[:, 1] > 0.0405] = [0.0, 1.0, 0.0]
        N[P[:, 1] < -0.0005] = [0.0, -1.0, 0.0]
        return N

    def strip_panel(x0, y0, y1, slope=0.0):
        z = lambda y: -slope * (y - y0)
        return [[x0, y0, z(y0)], [x0 + 1.5, y0, z(y0)], [x0 + 1.5, y1, z(y1)], [x0, y1, z(y1)]]

    Vk = np.array(strip_panel(0.0, 0.005, 0.035) + strip_panel(1.5, 0.005, 0.035) + strip_panel(3.0, 0.002, 0.08, 0.1))
    Fk = np.arange(12).reshape(3, 4)
    q = build_panels(Vk, Fk, T, PanelOptions(tolerance=0.01), normals=keel)
    assert np.all(q.normal[:, 2] < 0)  # outside: the strip's side
    d = np.einsum("ij,ij->i", keel(Vk[Fk].mean(axis=1)), q.normal)
    assert d[2] < 0  # the centre's test alone would call it folded over
    assert not any("disagree" in w for w in q.warnings), q.warnings


def test_node_torsion_free_on_rotational_mesh():
    # meridians x parallels of a surface of revolution: a conical mesh, torsion-free nodes
    th = np.linspace(0, np.pi / 2, 7)
    zs = np.linspace(0, 3, 6)
    r = 5 + 0.3 * zs ** 2
    V = np.array([[rr * np.cos(t), rr * np.sin(t), z] for z, rr in zip(zs, r) for t in th])
    nt = len(th)
    F = np.array([[i * nt + j, i * nt + j + 1, (i + 1) * nt + j + 1, (i + 1) * nt + j]
                  for i in range(len(zs) - 1) for j in range(nt - 1)])
    p = build_panels(V, F, T)
    assert np.isfinite(p.node_torsion).sum() == (len(zs) - 2) * (nt - 2)
    assert np.nanmax(p.node_torsion) < 1e-9
    q = build_panels(*curved_mesh(4, 1.5, 0.0)[:2], T)
    assert np.nanmax(q.node_torsion) > 1e-4


# ----------------------------------------------------------------------------------------
# schedule
# ----------------------------------------------------------------------------------------
def test_schedule_csv_json(tmp_path, curved):
    V, F, rc = curved
    p = build_panels(V, F, T, PanelOptions(tolerance=0.002), ids=rc, surface_distance=np.zeros(len(V)))
    c, j = tmp_path / "s.csv", tmp_path / "s.json"
    data = write_schedule(c, j, p, "m")
    rows = list(csv.DictReader(c.read_text().splitlines()))
    assert len(rows) == 37 and rows[-1]["id"] == "TOTAL"
    r0 = rows[0]
    assert r0["id"] == "R00-C00"
    assert float(r0["area_m2"]) == p.area[0]
    assert float(r0["mass_kg"]) == pytest.approx(p.area[0] * T * 2500.0, rel=1e-12)
    angles = [float(r0[f"angle{k}_deg"]) for k in range(1, 5)]
    assert sum(angles) == pytest.approx(360.0, abs=1e-9)
    X = np.array([[float(r0[f"{a}{k}_m"]) for a in "xyz"] for k in range(1, 5)])
    assert float(r0["diag1_3_m"]) == pytest.approx(np.linalg.norm(X[2] - X[0]), rel=1e-12)
    assert float(r0["edge2_m"]) == pytest.approx(np.linalg.norm(X[2] - X[1]), rel=1e-12)
    assert float(rows[-1]["area_m2"]) == pytest.approx(p.area.sum(), rel=1e-12)
    assert float(rows[-1]["mass_kg"]) == pytest.approx(p.volume.sum() * 2500, rel=1e-12)
    assert float(r0["flatten_move_m"]) == p.move[0] and float(r0["planarity_rel"]) == p.planarity_rel[0]
    js = json.loads(j.read_text())
    assert js == json.loads(json.dumps(data))
    assert js["panels"][0]["id"] == "R00-C00" and js["totals"]["panels"] == 36
    assert js["node_torsion"]["summary"]["interior_nodes"] == 25
    # millimetres: the same panels, mass unchanged (density is per m^3)
    pm = build_panels(V * 1000, F, T * 1000, PanelOptions(tolerance=2.0))
    dm = write_schedule(tmp_path / "mm.csv", None, pm, "mm")
    assert dm["totals"]["mass_kg"] == pytest.approx(data["totals"]["mass_kg"], rel=1e-9)
    head = (tmp_path / "mm.csv").read_text().splitlines()[0]
    assert "area_mm2" in head and "volume_mm3" in head
    assert float(r0["surface_distance_m"]) == 0.0
    assert sorted(listing(tmp_path)) == ["mm.csv", "s.csv", "s.json"]


# ----------------------------------------------------------------------------------------
# DXF
# ----------------------------------------------------------------------------------------
def read_dxf_panels(path):
    doc = ezdxf.readfile(path)
    msp = doc.modelspace()
    polys = [np.array([q[:2] for q in e.get_points()]) for e in msp.query('LWPOLYLINE[layer ? "SHEET_[0-9]+"]')]
    closed = [e.closed for e in msp.query('LWPOLYLINE[layer ? "SHEET_[0-9]+"]')]
    labels = {}
    for t in msp.query('TEXT[layer=="LABELS"]'):
        labels[t.dxf.text] = np.array([t.dxf.align_point.x, t.dxf.align_point.y])
    sheets = [np.array([q[:2] for q in e.get_points()]) for e in msp.query('LWPOLYLINE[layer=="SHEETS"]')]
    return doc, polys, closed, labels, sheets


def centroid(P):
    x, y = P[:, 0], P[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    c = x * yn - xn * y
    a = c.sum() / 2
    return np.array([((x + xn) * c).sum(), ((y + yn) * c).sum()]) / (6 * a)


@pytest.mark.parametrize("unit,scale,code", [("m", 1.0, 6), ("mm", 1000.0, 4)])
def test_dxf_flat_patterns(tmp_path, curved, unit, scale, code):
    V, F, rc = curved
    p = build_panels(V * scale, F, T * scale, PanelOptions(tolerance=0.002 * scale, edges="mitre"), ids=rc)
    path = tmp_path / "flat.dxf"
    info = write_dxf(path, p, unit, sheet=(3.21, 6.0), margin=0.01)
    doc, polys, closed, labels, sheets = read_dxf_panels(path)
    assert doc.header["$INSUNITS"] == code
    assert len(polys) == p.count and all(closed) and len(labels) == p.count
    assert set(labels) == set(p.ids)
    assert len(sheets) == info["sheets"] >= 2
    W, H = 3.21 * scale, 6.0 * scale
    for S in sheets:
        assert np.ptp(S[:, 0]) == pytest.approx(W) and np.ptp(S[:, 1]) == pytest.approx(H)
    cents = np.array([centroid(P) for P in polys])
    for name, at in labels.items():
        i = p.ids.index(name)
        k = int(np.argmin(np.linalg.norm(cents - at, axis=1)))
        P = polys[k]
        L = np.linalg.norm(np.roll(P, -1, axis=0) - P, axis=1)
        np.testing.assert_allclose(L, p.edge_lengths[i], rtol=1e-9)  # true shape, true scale
        D = np.linalg.norm(P[2] - P[0])
        assert D == pytest.approx(p.diagonals[i, 0], rel=1e-9)
        # inside a sheet, margin kept
        inside = [S for S in sheets if (P.min(0) >= S.min(0) + 0.01 * scale - 1e-9 * scale).all()
                  and (P.max(0) <= S.max(0) - 0.01 * scale + 1e-9 * scale).all()]
        assert len(inside) == 1
    assert len(doc.modelspace().query('LWPOLYLINE[layer=="CAP_OUT"]')) == p.count
    assert listing(tmp_path) == ["flat.dxf"]


# ----------------------------------------------------------------------------------------
# bad input
# ----------------------------------------------------------------------------------------
def test_nonplanar_face_refused_or_flagged(tmp_path):
    V, F, _ = grid_mesh(4, 4, 1.5)
    V = V.copy()
    v = 12  # an interior vertex (2, 2)
    V[v, 2] += 0.01
    bad = sorted(np.flatnonzero((F == v).any(axis=1)).tolist())
    with pytest.raises(InputError) as exc:
        build_panels(V, F, T, PanelOptions(tolerance=0.002))
    msg = str(exc.value)
    assert "4 face(s) beyond the planarity tolerance" in msg and "\n" not in msg
    assert f"faces {', '.join(map(str, bad))}" in msg
    p = build_panels(V, F, T, PanelOptions(tolerance=0.002, allow_nonplanar=True))
    assert sorted(np.flatnonzero(p.flagged).tolist()) == bad and p.warnings
    path = tmp_path / "flagged.step"
    write_panels_step(path, p, "m")
    verify_step(path, p, unit="m")
    items, _ = read_named_step(path)
    for i, it in enumerate(items):
        assert (it.color[0] > 0.99 and it.color[1] < 0.01) == (i in bad)
    write_schedule(tmp_path / "s.csv", None, p, "m")
    rows = list(csv.DictReader((tmp_path / "s.csv").read_text().splitlines()))
    assert [int(r["flagged"]) for r in rows[:-1]] == [int(i in bad) for i in range(16)]


def test_bad_thickness_and_parameters():
    V, F, _ = grid_mesh(2, 2, 1.0)
    for t in (-0.01, float("nan"), "x"):
        with pytest.raises(InputError, match="thickness"):
            build_panels(V, F, t)
    with pytest.raises(InputError, match="thickness must be > 0 for solid"):
        build_panels(V, F, 0.0, PanelOptions(solid=True))
    with pytest.raises(InputError, match="side"):
        build_panels(V, F, T, PanelOptions(side="left"))
    with pytest.raises(InputError, match="edges"):
        build_panels(V, F, T, PanelOptions(edges="round"))
    with pytest.raises(InputError, match="gap"):
        build_panels(V, F, T, PanelOptions(gap=-1))
    with pytest.raises(InputError, match="gap is too large"):
        build_panels(V, F, T, PanelOptions(gap=2.5))
    with pytest.raises(InputError, match="unique"):
        build_panels(V, F, T, ids=["A", "A", "B", "C"])


def test_degenerate_faces():
    V, F, _ = grid_mesh(2, 2, 1.0)
    V2 = V.copy()
    V2[4] = V2[1]  # two vertices of faces 0 and 1 coincide: zero-length edge
    with pytest.raises(InputError, match=r"degenerate face\(s\).*faces 0, 1"):
        build_panels(V2, F, T)
    V3 = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0.0]])  # collinear: zero area
    with pytest.raises(InputError, match=r"1 degenerate face\(s\).*faces 0"):
        build_panels(V3, np.array([[0, 1, 2, 3]]), T)
    bow = np.array([[0, 0, 0], [3, 1, 0], [3, 0, 0], [0, 2, 0.0]])  # bow tie
    with pytest.raises(InputError, match="self-intersecting"):
        build_panels(bow, np.array([[0, 1, 2, 3]]), T)


def test_output_over_input_refused(tmp_path):
    V, F, _ = grid_mesh(3, 3, 1.0)
    mesh = tmp_path / "mesh.obj"
    meshio.write_obj(mesh, V, F)
    before = mesh.read_bytes()
    p = build_panels(V, F, T)
    with pytest.raises(InputError, match="refusing to overwrite the input file"):
        write_panels_step(mesh, p, "m", protect=[mesh])
    with pytest.raises(InputError, match="refusing to overwrite the input file"):
        write_schedule(tmp_path / "ok.csv", mesh, p, "m", protect=[mesh])
    with pytest.raises(InputError, match="refusing to overwrite the input file"):
        write_dxf(mesh, p, "m", protect=[mesh])
    with pytest.raises(InputError, match="output folder does not exist"):
        write_dxf(tmp_path / "nope" / "x.dxf", p, "m")
    with pytest.raises(InputError, match="do not fit"):
        write_dxf(tmp_path / "small.dxf", p, "m", sheet=(0.5, 0.5))
    assert mesh.read_bytes() == before
    assert listing(tmp_path) == ["mesh.obj"]  # nothing partial, not even the good CSV


def test_verification_fails_loudly(tmp_path):
    V, F, _ = grid_mesh(3, 3, 1.0)
    p = build_panels(V, F, T)
    path = tmp_path / "p.step"
    info = write_panels_step(path, p, "m")
    thick = build_panels(V, F, 2 * T)
    with pytest.raises(InputError, match=r"STEP verification failed: .*9 panel volumes off"):
        verify_step(path, thick, unit="m")
    wrong = dict(info, count=10, names=info["names"] + ["P-0010"])
    with pytest.raises(InputError, match="9 panels in the file, 10 expected") as exc:
        verify_step(path, wrong)
    assert "\n" not in str(exc.value)
    with pytest.raises(InputError, match="unit m in the file, mm expected"):
        verify_step(path, dict(info, unit="mm"))
    rep = verify_step(path, thick, unit="m", raise_on_fail=False)
    assert not rep["ok"] and rep["failures"]


# ----------------------------------------------------------------------------------------
# units
# ----------------------------------------------------------------------------------------
def test_units_mm_and_m_roundtrip(tmp_path, curved):
    V, F, _ = curved
    boxes = {}
    for unit, k in (("mm", 1000.0), ("m", 1.0), ("mm", 1000.0)):  # two reads of each in one process
        p = build_panels(V * k, F, T * k, PanelOptions(tolerance=0.002 * k, edges="mitre", gap=0.002 * k))
        path = tmp_path / f"p_{unit}.step"
        write_panels_step(path, p, unit)
        rep = verify_step(path, p, unit=unit)  # corners unchanged, in the same unit
        assert rep["unit"] == unit and rep["max_corner_deviation"] <= 1e-9 * p.size
        items, u = read_named_step(path)
        assert u == unit
        box = np.array(bounding_box(items[0].shape)).reshape(2, 3)
        corners = np.r_[p.bottom[0], p.top[0]]
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        np.testing.assert_allclose(box[0], lo, atol=1e-6 * k)
        np.testing.assert_allclose(box[1], hi, atol=1e-6 * k)
        assert volume(items[0].shape) == pytest.approx(p.volume[0], rel=1e-9)
        boxes.setdefault(unit, []).append(box)
    np.testing.assert_allclose(boxes["mm"][0], boxes["m"][0] * 1000, rtol=1e-9, atol=1e-6)
    np.testing.assert_array_equal(boxes["mm"][0], boxes["mm"][1])


def test_mixed_polygons_square_gap_and_mitre(tmp_path):
    """Triangles, quads and a pentagon in one (exactly planar) curved mesh."""
    V, F, _ = grid_mesh(4, 4, 1.5, parab)
    faces = [list(f) for f in F]
    a, b, c, d = faces[0]  # face 0 has the boundary edge (a, b) on y = ymin
    n = np.cross(V[b] - V[a], V[d] - V[a])
    out = np.cross(V[b] - V[a], n)
    out /= np.linalg.norm(out)
    V = np.vstack([V, 0.5 * (V[a] + V[b]) + 0.4 * out])  # in the plane of face 0
    faces[0] = [a, len(V) - 1, b, c, d]
    q = faces.pop(5)  # an interior quad -> two triangles
    faces += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    from pqcad.mesh import pad_faces
    Fm = pad_faces(faces)
    assert Fm.shape[1] == 5
    for style, gap in (("square", 0.003), ("mitre", 0.003), ("mitre", 0.0)):
        p = build_panels(V, Fm, T, PanelOptions(edges=style, gap=gap))
        assert sorted(set(p.sizes.tolist())) == [3, 4, 5]
        path = tmp_path / f"{style}{gap}.step"
        write_panels_step(path, p, "m")
        rep = verify_step(path, p, unit="m")
        assert rep["ok"] and rep["count"] == 17
        if style == "square":  # inset by gap/2 at interior edges only: area shrinks, volume = area x t
            np.testing.assert_allclose(p.volume, p.area * T, rtol=1e-12)
            assert np.all(p.area < build_panels(V, Fm, T).area)
    data = write_schedule(tmp_path / "m.csv", tmp_path / "m.json", p, "m")
    assert len(data["panels"][0]["corners"]) == 5 and len(data["panels"][-1]["diagonals"]) == 0
    assert len(data["panels"][0]["diagonals"]) == 5
    info = write_dxf(tmp_path / "m.dxf", p, "m")
    _, polys, closed, labels, _ = read_dxf_panels(tmp_path / "m.dxf")
    assert all(closed)
    assert sorted(len(P) for P in polys) == sorted(p.sizes.tolist()) and len(labels) == 17
    assert info["sheets"] >= 1


# ----------------------------------------------------------------------------------------
# compact faceted STEP: size, sharing, determinism, and a verification that still fails
# ----------------------------------------------------------------------------------------
def test_faceted_step_compact_shared_and_stable(tmp_path, curved):
    from OCP.ShapeAnalysis import ShapeAnalysis_ShapeTolerance


    V, F, rc = curved
    p = build_panels(V, F, T, PanelOptions(tolerance=0.002), ids=rc)
    a, b = tmp_path / "a.step", tmp_path / "b.step"
    info = write_panels_step(a, p, "m")
    write_panels_step(b, p, "m")
    assert info["format"] == "faceted" and a.read_bytes() == b.read_bytes()  # byte-identical runs
    text = a.read_text()
    assert info["bytes"] / p.count < 4000  # issue 15: at most 4 KB a square-edged panel
    # each corner once per panel (8 for a quad) + the origin; one plane per face; no edge curves
    assert text.count("CARTESIAN_POINT(") == 8 * p.count + 1
    assert text.count("= PLANE(") == 6 * p.count and "EDGE_CURVE" not in text and "PCURVE" not in text
    assert text.count("GEOMETRIC_REPRESENTATION_CONTEXT") == 1
    items, unit = read_named_step(a)  # OpenCascade's XCAF reader: names, colours, layers
    assert unit == "m" and [it.name for it in items] == p.ids
    assert all(it.layer == "panels" and it.color is not None for it in items)
    for it, v in zip(items, p.volume):
        assert volume(it.shape) == pytest.approx(v, rel=1e-9)
        assert ShapeAnalysis_ShapeTolerance().Tolerance(it.shape, 1) <= 1e-6  # read as written
    rep = verify_step(a, p, unit="m", sample=5)
    assert rep["ok"] and rep["occt_checked"] == 5 and rep["count"] == p.count


@pytest.mark.parametrize("unit,name,mm", [("ft", "FOOT", 304.8), ("in", "INCH", 25.4)])
def test_faceted_step_in_feet_and_inches(tmp_path, curved, unit, name, mm):
    """Imperial panels take the compact faceted file too (a CONVERSION_BASED_UNIT of mm, as
    OpenCascade writes one): OpenCascade reads the unit back, the names, and the coordinates as
    written (volumes to 1e-9), and the verification passes."""

    V, F, rc = curved
    p = build_panels(V, F, T, PanelOptions(tolerance=0.002), ids=rc)
    path = tmp_path / f"panels_{unit}.step"
    info = write_panels_step(path, p, unit)
    assert info["format"] == "faceted" and info["bytes"] / p.count < 4000
    text = path.read_text()
    assert f"CONVERSION_BASED_UNIT('{name}'" in text and f"LENGTH_MEASURE({mm})" in text
    items, file_unit = read_named_step(path)
    assert file_unit == unit and [it.name for it in items] == p.ids
    for it, v in zip(items, p.volume):
        assert volume(it.shape) == pytest.approx(v, rel=1e-9)  # in the file's unit: not rescaled
    rep = verify_step(path, p, unit=unit, sample=5)
    assert rep["ok"] and rep["unit"] == unit and rep["count"] == p.count


def test_faceted_verification_fails_on_a_damaged_file(tmp_path):
    import re

    V, F, _ = grid_mesh(3, 3, 1.0)
    p = build_panels(V, F, T)
    path = tmp_path / "p.step"
    write_panels_step(path, p, "m")
    good = path.read_text()

    def damaged(text, match):
        path.write_text(text)
        with pytest.raises(InputError, match=match):
            verify_step(path, p, unit="m")

    # one corner point moved 1 mm: not planar, corners moved, volume off
    m = re.search(r"#(\d+) = CARTESIAN_POINT\('',\(([^,]+),", good.split("CARTESIAN_POINT('',(0.,0.,0.))")[1])
    moved = good.replace(m.group(0), m.group(0).replace(m.group(2), repr(float(m.group(2)) + 1e-3)), 1)
    damaged(moved, r"not planar within .*corners moved")
    damaged(good.replace("PRODUCT('P-0005','P-0005'", "PRODUCT('X','X'"), "names differ")
    damaged(good[: len(good) // 2], "STEP")  # cut off
    # a face turned inside out (sense flipped): an inconsistently oriented solid
    damaged(re.sub(r"(FACE_SURFACE\('',\(#\d+\),#\d+,)\.T\.", r"\1.F.", good, count=1), "invalid")
    path.write_text(good)
    assert verify_step(path, p, unit="m")["ok"]


def test_build_panels_takes_its_options_as_one_object():
    """The panel options are a :class:`PanelOptions` (the old keyword form is gone: a field as a
    keyword is refused by Python's own binding)."""
    V, F, rc = curved_mesh()
    a = build_panels(V, F, T, PanelOptions(edges="mitre", gap=0.004, tolerance=0.002, side="mid"))
    assert a.edges == "mitre" and a.side == "mid" and a.levels == (-T / 2, T / 2)
    with pytest.raises(TypeError, match="unexpected keyword"):
        build_panels(V, F, T, edges="mitre")


def test_default_sheet_holds_a_long_panel_lying_diagonally():
    """The default DXF sheet grows to the largest panel: a long parallelogram whose first
    edge runs at 45 deg to its length lies diagonally in its flat pattern's axes, and the
    nesting turns it lengthwise (about 20.7 m), longer than its extent along either axis
    (about 14.9 m); the sheet sized by that extent refused it (a hull's long boundary
    panel, exit 2 from a default ``pqcad panelize``)."""
    from pqcad.fabricate.writers_builtin import default_sheet as _default_sheet
    from pqcad.fabricate.flat import nest

    V = np.array([[0.0, 0, 0], [1, 1, 0], [21, 1, 0], [20, 0, 0], [0, 5, 0], [3, 5, 0], [3, 8, 0], [0, 8, 0]])
    F = np.array([[0, 1, 2, 3], [4, 5, 6, 7]])
    p = build_panels(V, F, 0.024, PanelOptions(tolerance=1e-6))
    O2 = p.coords2d("outline")[0, :4]
    assert np.ptp(O2, axis=0).max() < 16.0  # diagonal in its own pattern axes
    sheet = _default_sheet(p, "m")
    placements, W, H, _, _ = nest(p, "m", sheet=sheet)
    assert len(placements) == 2 and max(pl["width"] for pl in placements) > 20.5
    assert all(pl["width"] <= W and pl["height"] <= H for pl in placements)


def test_a_typed_tolerance_is_read_once_where_the_unit_is_known(tmp_path):
    """``write_panels(..., tolerance="2mm")`` reads the text once in the model unit (mm here:
    2, not 0.002); the panels themselves take (kind, value) or a number, not text."""
    from pqcad.errors import InputError
    from pqcad.fabricate import write_panels

    V, F, rc = curved_mesh()
    P, _, check = write_panels((V * 1000.0, F), tmp_path / "p.step", "24mm", unit="mm", tolerance="2mm")
    assert check["ok"] and P.count == len(F)
    with pytest.raises(InputError, match="parse_tolerance"):
        build_panels(V, F, T, PanelOptions(tolerance="1%"))
