"""How the faces of a file meet (pqcad.cad.shell): joins, creases, free edges, after sewing.

Checked against geometry made here with a known crease angle (written to STEP and read back)
and on the real multi-face files: the fuselage (8 faces, no shell: sewing closes it) and the
OptiWISE hull (12 faces in one shell).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakePolygon
from OCP.gp import gp_Pnt

from pqcad import cli
from pqcad.cad import make_compound, read_cad, write_step
from pqcad.cad.shell import shell_topology
from conftest import FIX, REAL  # noqa: E402  (shared test paths)

FUSELAGE = FIX / "fuselage_ft.step"  # 8 faces in feet, no shell, poles at both tips


def _quad(P):
    """A planar face bounded by the polygon ``P`` (any number of corners)."""
    poly = BRepBuilderAPI_MakePolygon()
    for p in P:
        poly.Add(gp_Pnt(*map(float, p)))
    poly.Close()
    return BRepBuilderAPI_MakeFace(poly.Wire(), True).Face()


def _folded_pair(path, angle_deg):
    """Two 2 x 3 m rectangles sharing the 3 m edge x = 2, the second turned up by ``angle_deg``."""
    a = math.radians(angle_deg)
    A = [(0, 0, 0), (2, 0, 0), (2, 3, 0), (0, 3, 0)]
    B = [(2, 0, 0), (2 + 2 * math.cos(a), 0, 2 * math.sin(a)), (2 + 2 * math.cos(a), 3, 2 * math.sin(a)), (2, 3, 0)]
    write_step(path, make_compound([_quad(A), _quad(B)]), unit="m")
    return read_cad(path)


@pytest.mark.parametrize("angle", [30.0, 3.0])
def test_two_faces_at_a_known_angle(tmp_path, angle):
    cad = _folded_pair(tmp_path / "fold.step", angle)
    st = shell_topology(cad)
    assert [j.faces for j in st.joins] == [(0, 1)]
    j = st.joins[0]
    assert j.length == pytest.approx(3.0, rel=1e-9) and j.gap < 1e-9
    assert j.angle_deg == pytest.approx(angle, abs=1e-6)
    assert j.crease == (angle > 5.0) and len(st.creases) == (1 if angle > 5.0 else 0)
    assert st.free_edges == 6 and st.free_length == pytest.approx(2 * 2 + 2 * 2 + 3 + 3, rel=1e-9)
    assert st.components() == [[0, 1]]
    assert not shell_topology(cad, crease_deg=45.0).creases


def test_faces_apart_are_not_joined(tmp_path):
    A = [(0, 0, 0), (2, 0, 0), (2, 3, 0), (0, 3, 0)]
    B = [(2.5, 0, 0), (4, 0, 0), (4, 3, 0), (2.5, 3, 0)]  # 0.5 m away
    write_step(tmp_path / "apart.step", make_compound([_quad(A), _quad(B)]), unit="m")
    st = shell_topology(read_cad(tmp_path / "apart.step"))
    assert st.joins == [] and st.components() == [[0], [1]] and st.free_edges == 8


def test_fuselage_faces_sew_into_one_closed_shell():
    """The generated fuselage: 8 faces, none sharing a shell in the file (sewing makes it); the
    closed spheroid has 4 joins along meridians in each half and 4 along the equator."""
    cad = read_cad(FUSELAGE)
    assert len(set(cad.shell_of_face)) == 8 or set(cad.shell_of_face) == {-1}  # no shell joins faces
    st = shell_topology(cad)
    assert len(cad.faces) == 8 and st.components() == [list(range(8))]
    assert st.free_edges == 0  # closed
    assert len(st.joins) == 12
    size = 120.0  # ft, the spheroid's length
    assert max(j.gap for j in st.joins) < 1e-6 * size
    # every face meets its neighbours smoothly along its long sides
    smooth = [j for j in st.joins if j.length > 10.0]
    assert smooth and max(j.angle_deg for j in smooth) < 0.5


def test_optiwise_hull_lists_its_creases_and_the_cli_prints_them(capsys):
    path = REAL / "neumannkelvin_optiwise_hull.step"
    st = shell_topology(read_cad(path))
    assert st.components() == [list(range(12))]
    assert st.creases and all(j.angle_deg > 5.0 for j in st.creases)
    assert any(not j.crease for j in st.joins)  # the freeform hull faces meet tangentially
    assert cli.main(["info", str(path), "--shell", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)["shell"]
    assert d["creases"] == len(st.creases) and len(d["joins"]) == len(st.joins)
    assert np.isclose(d["free_length"], st.free_length)


# ----------------------------------------------------------------------------------------
# one panel mesh across the faces (pqcad panelize --face all)
# ----------------------------------------------------------------------------------------
from conftest import FIX  # noqa: E402
from pqcad.mesh import boundary_edges, edges, face_sizes, validate  # noqa: E402
from pqcad.mesh.io import read_obj  # noqa: E402
from pqcad.subdivision.controls import closest_on_segments  # noqa: E402


def _panelize(tmp_path, path, *extra):
    out = tmp_path / "out"
    code = cli.main(["panelize", str(path), "--face", "all", "-q", "-o", str(out), *extra])
    rep = json.loads((out / "report.json").read_text())
    name = "planar.obj" if (out / "planar.obj").exists() else "planar.NOT-REACHED.obj"
    V, F = read_obj(out / name)[:2]
    return code, rep, V, F


def test_crease_pair_one_mesh_folding_on_the_crease(tmp_path):
    """Two anticlastic faces meeting at 30 deg along a curved edge: one mesh, every point of
    the crease on mesh edges, the panels of both faces planar."""
    code, rep, V, F = _panelize(tmp_path, FIX / "crease_pair.step", "--panel-size", "1m")
    assert code == 0 and rep["status"] == "ok"
    sh = rep["shell"]
    assert sh["faces_used"] == [0, 1] and len(sh["creases"]) == 1
    assert sh["creases"][0]["angle_deg"] == pytest.approx(30.0, abs=1e-6)
    y = np.linspace(0.0, 10.0, 20001)
    crease = np.column_stack([np.zeros_like(y), y, 0.12 * y - 0.012 * y ** 2])  # the analytic shared edge
    d = closest_on_segments(V, crease[:-1], crease[1:])[1]
    on = d <= 1e-6 * 15.0  # mesh vertices on the crease
    E = edges(F)
    ce = E[on[E[:, 0]] & on[E[:, 1]]]
    # those vertices' edges run along the whole crease, end to end, and nothing else of the mesh
    # is nearer to it than their chords' sag: h^2 k / 8 (k = 0.024 / m, the parabola's bend)
    assert np.abs(V[ce[:, 1], 1] - V[ce[:, 0], 1]).sum() == pytest.approx(10.0, abs=1e-9)
    h = np.linalg.norm(V[ce[:, 1]] - V[ce[:, 0]], axis=1).max()
    gap = closest_on_segments(crease[::100], V[ce[:, 0]], V[ce[:, 1]])[1]
    assert gap.max() <= 1.01 * h * h * 0.024 / 8
    assert all(f["max_rp"] <= 0.01 for f in sh["per_face"]) and len(sh["per_face"]) == 2
    validate(V, F)


def test_dome_patches_one_mesh_without_cracks(tmp_path):
    """A dome split into 2 x 2 patches: one connected mesh whose only boundary is the dome's
    outline (no crack along the joins), panel area within 2 % of the faces'."""
    code, rep, V, F = _panelize(tmp_path, FIX / "dome_patches.step", "--panel-size", "1.5m")
    assert code == 0
    sh = rep["shell"]
    assert sh["faces_used"] == [0, 1, 2, 3] and len(sh["joins"]) == 4 and not sh["creases"]
    B = boundary_edges(F)
    mid = 0.5 * (V[B[:, 0]] + V[B[:, 1]])
    # the outline of the dome is x = -15, 15 or y = -12, 12: every boundary edge lies on it
    off = np.minimum(np.abs(np.abs(mid[:, 0]) - 15.0), np.abs(np.abs(mid[:, 1]) - 12.0))
    assert off.max() <= 1e-3
    area = sum(f["panel_area"] for f in sh["per_face"])
    assert area == pytest.approx(sum(f["face_area"] for f in sh["per_face"]), rel=0.02)
    assert rep["planar"]["surface_distance"]["max"] <= 0.05 * 1.5
    assert rep["rejects"]["count"] == 0


def test_a_degenerate_face_is_listed_and_the_others_panelled(tmp_path):
    code, rep, V, F = _panelize(tmp_path, FIX / "crease_pair_degenerate.step", "--panel-size", "1m")
    assert code == 0
    left = rep["shell"]["left_out"]
    assert [x["face"] for x in left] == [2] and "degenerate" in left[0]["reason"]
    assert rep["shell"]["faces_used"] == [0, 1]
    assert any("face 2" in w for w in rep["warnings"])


@pytest.mark.slow
def test_fuselage_one_closed_panel_mesh(tmp_path):
    """The fuselage's 8 faces (no shell in the file; poles at nose and tail): one closed mesh, every
    join covered from both sides, every panel valid, within 5 % of the panel of the surface. The
    subdivided mesh's triangles are the poles' fans; the quads no flat quad fits near the sharp
    tips are split into triangle pairs."""
    panel = 5.0  # ft
    code, rep, V, F = _panelize(tmp_path, FUSELAGE, "--panel-size", "5ft")
    assert code == 0, rep.get("status")
    sh = rep["shell"]
    assert sh["faces_used"] == list(range(8)) and not sh["left_out"] and len(sh["joins"]) == 12
    validate(V, F)
    assert len(boundary_edges(F)) == 0  # closed: no crack anywhere
    assert np.all(face_sizes(F) >= 3) and np.all(face_sizes(F) <= 4)
    Fs = read_obj(tmp_path / "out" / "subdivided.obj")[1]
    tri = Fs[face_sizes(Fs) == 3][:, :3]
    assert len(tri)
    Vs = read_obj(tmp_path / "out" / "subdivided.obj")[0]
    tips = np.array([[-60.0, 0, 0], [60.0, 0, 0]])  # the spheroid's poles (ft)
    at_tip = np.linalg.norm(Vs[:, None, :] - tips[None], axis=2).min(axis=1) < 1e-6 * 120.0
    assert at_tip[tri].any(axis=1).all()  # the subdivided mesh's triangles are the poles' fans, the rest quads
    n_split = rep["planarize"].get("split", {}).get("quads", 0)
    assert (face_sizes(F) == 3).sum() == len(tri) + 2 * n_split
    assert n_split <= 0.10 * (face_sizes(Fs) == 4).sum()
    area = sum(f["panel_area"] for f in sh["per_face"])
    assert area == pytest.approx(sum(f["face_area"] for f in sh["per_face"]), rel=0.02)
    assert rep["rejects"]["count"] == 0
    assert rep["planar"]["surface_distance"]["max"] <= 0.05 * panel
    _check_ifc_in_feet(tmp_path / "out")


def _check_ifc_in_feet(out):
    """panels.ifc of the shell (issue 29): valid, in feet, one plate per panel with the
    schedule's ids, each of the STEP panel's volume (OpenCascade's, read back)."""
    import ifcopenshell
    import ifcopenshell.geom
    import ifcopenshell.util.shape as ushape
    import ifcopenshell.util.unit as uunit
    import ifcopenshell.validate as ival
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    from pqcad.cad.xcaf import read_named_step

    f = ifcopenshell.open(str(out / "panels.ifc"))
    log = ival.json_logger()
    ival.validate(f, log)
    assert not [x for x in log.statements if x.get("level", "error") == "error"]
    assert uunit.calculate_unit_scale(f) == pytest.approx(0.3048, rel=1e-12)
    sched = [r["id"] for r in json.loads((out / "schedule.json").read_text())["panels"]]
    plates = f.by_type("IfcPlate")
    assert sorted(p.Tag for p in plates) == sorted(sched)
    occ = {}
    for it in read_named_step(out / "panels.step")[0]:
        g = GProp_GProps()
        BRepGProp.VolumeProperties_s(it.shape, g)
        occ[it.name] = g.Mass()
    s = ifcopenshell.geom.settings()
    for p in plates[::7]:
        vol_ft3 = ushape.get_volume(ifcopenshell.geom.create_shape(s, p).geometry) / 0.3048 ** 3
        assert vol_ft3 == pytest.approx(occ[p.Tag], rel=1e-6)


@pytest.mark.parametrize("text,want", [("all", "all"), ("0,2,5", (0, 2, 5)), (" 3 ", 3), ("4,", 4), (None, None)])
def test_face_option_forms(text, want):
    from pqcad.pipeline.params import faces

    assert faces(text) == want


@pytest.mark.parametrize("text", ["0,0", "x", "-1", "1,a"])
def test_face_option_refused(tmp_path, text, capsys):
    out = tmp_path / "o"
    assert cli.main(["panelize", str(FIX / "dome_patches.step"), "--face", text, "-o", str(out)]) == 2
    assert "--face" in capsys.readouterr().err and not out.exists()


def test_steps_one_by_one_across_faces(tmp_path):
    """topology, subdivide and planarize take --face all too: the crude shell grid, Catmull-Clark
    onto the four faces (vertices within 1e-6 of the size), planar panels."""
    f, c, s, p = FIX / "dome_patches.step", tmp_path / "c.obj", tmp_path / "s.obj", tmp_path / "p.obj"
    assert cli.main(["topology", str(f), "--face", "all", "--panel-size", "1.5m", "-o", str(c)]) == 0
    assert cli.main(["subdivide", str(c), "--surface", str(f), "--face", "all", "--levels", "2", "-o", str(s)]) == 0
    assert cli.main(["planarize", str(s), "--surface", str(f), "--face", "all", "--tolerance", "1%", "-o", str(p)]) == 0
    from pqcad.cad.faces import load_compound
    from pqcad.mesh.metrics import relative_planarity

    V, F = read_obj(p)[:2]
    cs = load_compound(f)
    assert cs.closest_point(V).distance.max() <= 1e-6 * cs.size * 10
    assert relative_planarity(V, F).max() <= 0.01
    assert len(F) == 16 * len(read_obj(c)[1])


def test_curvature_lines_continue_across_smooth_joins_and_stop_at_creases():
    """The dome's lines of curvature cross its patch joins: each continuation starts where a
    line of the neighbour face ended, in its direction (the field is continuous across a
    tangent-continuous join); at the 30 deg crease no line continues."""
    from pqcad.cad.faces import load_compound
    from pqcad.sketch.shell import shell_sketch
    from pqcad.topology.shell import shell_layout

    for name, want in (("dome_patches", True), ("crease_pair", False)):
        cs = load_compound(FIX / f"{name}.step")
        for f, o in shell_layout(cs, 1.5, 2).orient.items():
            cs.orient[f] = o
        sk = shell_sketch(cs, 3.0)
        cont = [ln for ln in sk.lines if ln.stops[0] == "join"]
        assert (len(cont) > 0) == want and sk.params["continued"] == len(cont)
        ends = [(ln.face, ln.points[i], ln.points[i] - ln.points[j]) for ln in sk.lines
                for i, j in ((0, 1), (-1, -2))]
        for ln in cont:
            d0 = ln.points[1] - ln.points[0]
            best = min(ends, key=lambda e: np.linalg.norm(e[1] - ln.points[0]) if e[0] != ln.face else np.inf)
            assert np.linalg.norm(best[1] - ln.points[0]) <= 1e-12 * cs.size
            d0 = ln.points[2] - ln.points[1]
            cosang = np.dot(d0, best[2]) / np.linalg.norm(d0) / np.linalg.norm(best[2])
            assert cosang > np.cos(np.radians(3.0))


def test_t_junction_of_the_face_layout_is_propagated(tmp_path):
    """A dome in three patches whose big patch's side meets two faces (a T-junction at (5, 3)):
    the big face is cut through the T-junction, every face is used, and the mesh's only
    boundary is the dome's outline (no crack along the joins)."""
    code, rep, V, F = _panelize(tmp_path, FIX / "dome_t_patches.step", "--panel-size", "1.5m")
    assert code == 0
    sh = rep["shell"]
    assert sh["faces_used"] == [0, 1, 2] and not sh["left_out"]
    assert rep["crude"]["layout"]["patches"] == 4
    assert len(sh["per_face"][0]["crude_cells"]) == 2  # the big face in two patches
    validate(V, F)
    B = boundary_edges(F)
    mid = 0.5 * (V[B[:, 0]] + V[B[:, 1]])
    off = np.minimum(np.abs(np.abs(mid[:, 0]) - 15.0), np.abs(np.abs(mid[:, 1]) - 12.0))
    assert off.max() <= 1e-3
    # a vertex of the mesh at the T-junction point itself
    assert np.min(np.linalg.norm(V[:, :2] - [5.0, 3.0], axis=1)) <= 1e-6 * 39.0  # the cut found on a 257-point side


@pytest.mark.slow
def test_face_all_on_a_one_face_file_is_the_one_face_job(tmp_path):
    """``--face all`` on a file of one face runs the one-face job: no shell in the report, the
    same layout, as many panels. (The wave roof at 6 m panels, 80 of them: which path the
    option takes does not depend on the panel size; 3 m before.)"""
    out_a, out_b = tmp_path / "a", tmp_path / "b"
    for out, extra in ((out_a, ["--face", "all"]), (out_b, [])):
        assert cli.main(["panelize", str(FIX / "wave_roof.step"), "--panel-size", "6m", "-q", "-o", str(out), *extra]) == 0
    a, b = (json.loads((o / "report.json").read_text()) for o in (out_a, out_b))
    assert "shell" not in a and a["crude"]["layout"]["ran"] == b["crude"]["layout"]["ran"]
    assert a["panels"]["count"] == b["panels"]["count"]


def test_python_api_on_a_shell():
    from pqcad import api
    from pqcad.mesh.metrics import relative_planarity

    shell = api.load_shell(FIX / "dome_patches.step")
    lay = api.shell_layout(shell, panel_size=1.5, levels=2)
    res = api.planarize(lay.mesh, "1%", shell)
    assert res.converged and relative_planarity(res.V, res.F).max() <= 0.01
    assert shell.closest_point(res.V).distance.max() <= 0.05 * 1.5
    assert len(lay.joins) == 4 and len(lay.panel_face) == len(lay.mesh.F)


def test_a_three_sided_face_becomes_three_quad_regions(tmp_path):
    """A triangle beside a square (a shell of a three- and a four-sided face): the triangle is
    three four-sided regions meeting at one centre vertex of valence 3 (no pole, no
    triangle), the mesh covers both faces' area exactly (planar faces) and the shared edge
    has one row of vertices (no crack)."""
    from pqcad.cad.faces import load_compound
    from pqcad.topology.shell import face_regions, shell_layout
    from pqcad.mesh.metrics import face_areas

    square = [(0, 0, 0), (4, 0, 0), (4, 4, 0), (0, 4, 0)]
    tri = [(4, 0, 0), (10, 2, 0), (4, 4, 0)]
    path = tmp_path / "tri.step"
    write_step(path, make_compound([_quad(square), _quad(tri)]), unit="m")
    cs = load_compound(path)
    regions = face_regions(cs.faces[1], 1)
    assert len(regions) == 3 and all(len(r) == 4 for r in regions)
    for r in regions:  # each region's outline is closed, side after side
        for k in range(4):
            assert np.allclose(r[k].P[-1], r[(k + 1) % 4].P[0], atol=1e-9)
    lay = shell_layout(cs, panel_size=0.5, levels=1)
    V, F = lay.mesh.V, lay.mesh.F
    assert np.all(face_sizes(F) == 4) and not lay.left_out
    assert face_areas(V, F).sum() == pytest.approx(16.0 + 12.0, rel=1e-9)
    val = np.bincount(F[F >= 0].ravel(), minlength=len(V))
    inner = np.ones(len(V), bool)
    inner[np.unique(boundary_edges(F))] = False
    centre = np.flatnonzero(inner & (val == 3))
    assert len(centre) == 1 and np.allclose(V[centre[0]], np.mean(np.array(tri), axis=0), atol=1e-9)
    on_join = np.flatnonzero(np.isclose(V[:, 0], 4.0))
    assert len(on_join) == len(np.unique(np.round(V[on_join, 1], 9)))  # one vertex per node: no crack
    validate(V, F)


def test_goteborg_bow_face_is_laid_in_quads():
    """The Goteborg hull's three-sided bow face: quads only, one valence-3 centre on the face."""
    from pqcad.cad.faces import load_compound
    from pqcad.topology.shell import shell_layout

    cs = load_compound(REAL / "dealii_goteborg.step")
    lay = shell_layout(cs, panel_size=0.1, levels=2)
    assert not lay.left_out and np.all(face_sizes(lay.mesh.F) == 4)
    validate(lay.mesh.V, lay.mesh.F)


def test_points_beside_a_join_project_onto_the_nearer_face():
    """Points just off the dome's joins, warm-started on the wrong face (at a corner of its
    domain): the compound's closest points (the neighbours tried from their nearest grid or
    boundary sample, :meth:`Surface.seed_uv_near_boundary`) match the best cold projection onto
    each face on its own, and the boundary seed starts within a boundary-sample spacing of the
    foot."""
    from pqcad import api

    cs = api.load_shell(FIX / "dome_patches.step")
    rng = np.random.default_rng(5)
    P, wrong = [], []
    for k, rows in enumerate(cs._edge_contacts):
        for e, contacts in rows:
            for j in contacts:
                pts = e.points[rng.choice(len(e.points), 6, replace=False)]
                n = cs.faces[k].normals(cs.faces[k].closest_point(pts).uv)
                P.append(pts + 1e-3 * cs.size * (0.2 * rng.standard_normal((6, 3)) + 0.1 * n))
                wrong.append(np.full(6, j))
    P, wrong = np.concatenate(P), np.concatenate(wrong)
    corner = np.array([cs.faces[w].bounds[::2] for w in wrong])  # (u0, v0) of the wrong face
    warm = cs.closest_point(P, uv0=np.column_stack([wrong, corner]))
    cold = np.min([f.closest_point(P).distance for f in cs.faces], axis=0)
    assert len(P) >= 24
    assert np.abs(warm.distance - cold).max() <= 1e-9 * cs.size
    checked = 0
    for f in cs.faces:
        on = f.closest_point(P)
        near = on.on_boundary & (on.distance <= 2e-3 * cs.size)
        if near.any():
            seed = f.points(f.seed_uv_near_boundary(P[near]))
            gap = np.linalg.norm(seed - on.points[near], axis=1)
            spacing = np.max(np.linalg.norm(np.diff(f._boundary_tree[0].data, axis=0), axis=1))
            assert gap.max() <= spacing
            checked += int(near.sum())
    assert checked >= 24


# ----------------------------------------------------------------------------- cut layouts
def _segments_cross_2d(a, b, c, d) -> bool:
    def orient(p, q, r):
        return np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))
    return orient(a, b, c) * orient(a, b, d) < 0 and orient(c, d, a) * orient(c, d, b) < 0


def _slit_plate(tmp_path):
    """A 10 x 6 m plate with a slit 4 cm wide from its top edge down to y = 2.5 at x = 5 (a
    keel running into a hull face), and a 10 x 3 m plate below it sharing its bottom edge."""
    plate = [(0, 0, 0), (10, 0, 0), (10, 6, 0), (5.02, 6, 0), (5.02, 2.5, 0), (4.98, 2.5, 0), (4.98, 6, 0), (0, 6, 0)]
    below = [(0, -3, 0), (10, -3, 0), (10, 0, 0), (0, 0, 0)]
    path = tmp_path / "slit.step"
    write_step(path, make_compound([_quad(plate), _quad(below)]), unit="m")
    return path


def test_a_slit_face_is_cut_into_four_sided_regions(tmp_path):
    """The slit plate (8 corners; the slit's end, its 4 cm cap one tip, turns by -180 deg):
    the slit continued straight down to the bottom edge (it lands there square, and sooner
    than a cut across), two four-sided regions (no fan, no valence-3 vertex), no panel
    across the slit; one mesh with the plate below, no crack on their join, the panels
    covering the plates but the slit (to the half-cap the tip leaves: 0.07 m^2), corners no
    sharper than the 20 deg sliver rule."""
    from pqcad.cad.faces import load_compound
    from pqcad.mesh.metrics import face_areas
    from pqcad.topology.shell import face_regions, shell_layout

    cs = load_compound(_slit_plate(tmp_path))
    regions = face_regions(cs.faces[0], 0, scale=1.0)
    assert not isinstance(regions, str), regions
    assert len(regions) == 2 and all(len(r) == 4 for r in regions)
    for r in regions:  # each has the cut x = 5, 0 <= y <= 2.5 on its outline
        seg = np.concatenate([np.stack([sd.P[:-1], sd.P[1:]], 1) for sd in r])
        q = np.array([[5.0, y, 0.0] for y in (0.3, 1.25, 2.2)])
        assert closest_on_segments(q, seg[:, 0], seg[:, 1])[1].max() < 1e-3
    for r in regions:  # closed outlines, each side from corner to corner
        for k in range(4):
            assert np.allclose(r[k].P[-1], r[(k + 1) % 4].P[0], atol=1e-9)
    lay = shell_layout(cs, panel_size=0.5, levels=1)
    V, F = lay.mesh.V, lay.mesh.F
    assert not lay.left_out and np.all(face_sizes(F) == 4)
    validate(V, F)
    assert face_areas(V, F).sum() == pytest.approx(60.0 - 0.04 * 3.5 + 30.0 + 0.07, abs=0.1)
    # no panel edge crosses the slit, no panel centre inside it
    E = edges(F)
    mid = V[:, :2]
    assert not any(_segments_cross_2d(mid[a], mid[b], (5.0, 6.0), (5.0, 2.55)) for a, b in E)
    C = np.array([V[f].mean(axis=0) for f in F])
    assert not np.any((np.abs(C[:, 0] - 5.0) < 0.02) & (C[:, 1] > 2.5))
    # the join y = 0: one row of shared vertices (boundary edges only on the outline and the slit)
    B = boundary_edges(F)
    bm = 0.5 * (V[B[:, 0]] + V[B[:, 1]])
    assert not np.any(np.abs(bm[:, 1]) < 1e-6), "a crack along the join"
    on_outline = (np.isclose(bm[:, 0], 0) | np.isclose(bm[:, 0], 10) | np.isclose(bm[:, 1], -3)
                  | np.isclose(bm[:, 1], 6) | ((np.abs(bm[:, 0] - 5.0) < 0.03) & (bm[:, 1] >= 2.5 - 1e-9)))
    assert on_outline.all()
    for f in F:  # no sliver: every corner at least 20 deg (planar plates: angles in the plane)
        P = V[f]
        for i in range(4):
            a, b = P[i - 1] - P[i], P[(i + 1) % 4] - P[i]
            ang = math.degrees(math.acos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))
            assert ang >= 20.0


def test_an_l_shaped_face_is_two_regions(tmp_path):
    """An L (one reflex corner): the trace continues one of its sides to the far side, two
    rectangles, of 4 x 2 and 2 x 2 m."""
    from pqcad.cad.faces import load_compound
    from pqcad.topology.shell import face_regions

    L = [(0, 0, 0), (4, 0, 0), (4, 2, 0), (2, 2, 0), (2, 4, 0), (0, 4, 0)]
    path = tmp_path / "l.step"
    write_step(path, make_compound([_quad(L)]), unit="m")
    s = load_compound(path).faces[0]
    regions = face_regions(s, 0, scale=0.5)
    assert not isinstance(regions, str), regions
    assert len(regions) == 2
    areas = []
    for r in regions:
        Q = np.concatenate([sd.P[:-1, :2] for sd in r])
        x, y = Q[:, 0], Q[:, 1]
        areas.append(0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))
    assert sorted(areas) == pytest.approx([4.0, 8.0], abs=1e-3)


@pytest.mark.parametrize("panel", [1.5, 4.0])
def test_optiwise_hull_faces_with_slits_one_mesh(panel):
    """The OptiWISE hull's four hull faces and the keel's two sides: the bow and stern faces,
    into which the keel runs as a slit (8 and 11 edges), are cut into four-sided regions,
    so all six faces make one connected mesh: nothing left out, quads only, no crack on any
    join (no mesh boundary edge along one), panel area within 2 % of the faces'. At 4 m the
    cut across a slit is shorter than the crude edge: its two ends stay two corners."""
    from pqcad.cad.faces import load_compound
    from pqcad.mesh.metrics import face_areas
    from pqcad.topology.shell import shell_layout

    faces = [0, 1, 2, 3, 10, 11]
    cs = load_compound(REAL / "neumannkelvin_optiwise_hull.step", faces)
    lay = shell_layout(cs, panel_size=panel, levels=2)
    V, F = lay.mesh.V, lay.mesh.F
    assert not lay.left_out, lay.left_out
    assert sorted(lay.crude.info["faces_used"]) == faces
    assert np.all(face_sizes(F) == 4)
    validate(V, F)
    assert face_areas(V, F).sum() == pytest.approx(sum(s.area for s in cs.faces), rel=0.02)
    # one connected mesh
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    E = edges(F)
    n, _ = connected_components(coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(len(V), len(V))))
    assert n == 1
    B = boundary_edges(F)
    size = float(np.ptp(V, axis=0).max())
    assert len(lay.joins) >= 9
    for j in lay.joins:  # no mesh boundary along the middle of a join: no crack
        q = j["polyline"][200:825:25]
        d = closest_on_segments(q, V[B[:, 0]], V[B[:, 1]])[1]
        assert d.min() > 1e-6 * size, f"a crack along the join of faces {j['faces']}"


@pytest.mark.slow
def test_optiwise_hull_all_faces_panelled_end_to_end(tmp_path):
    """``pqcad panelize`` on the OptiWISE hull with ``--face all`` at the default 1.5 m: all
    12 faces panelled (the keel's 0.02 m^2 end caps, under a quarter of a panel, as sliver
    panels); one connected mesh; no mesh boundary along the middle of any join (no crack);
    panel area within 2 % of the faces'; every panel written (none rejected, none turned
    against the surface, each a simple polygon in its plane); the planarised mesh within 5 %
    of the panel of the surface. The planarity target is not asked for: the bow and stern
    faces' grids follow their parameter lines (rp ~17 %); ``--split-quads 0`` keeps the
    quads (splitting the warped ones takes rounds of solves on the whole hull). So the run
    ends at exit 3, every panel written under the NOT-REACHED names (no plain planar.obj or
    panels.step), the faces beyond the 1 % default counted in the report's warnings."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from pqcad.cad.faces import load_compound
    from pqcad.topology.shell import shell_layout
    from test_layout import _faces_simple_in_plane

    panel = 1.5
    path = REAL / "neumannkelvin_optiwise_hull.step"
    code, rep, V, F = _panelize(tmp_path, path, "--split-quads", "0")
    assert code == 3, rep.get("warnings")
    out = tmp_path / "out"
    assert rep["status"] == "tolerance not reached" and (out / "NOT-REACHED.txt").exists()
    assert not (out / "planar.obj").exists() and not (out / "panels.step").exists()
    assert (out / "planar.NOT-REACHED.obj").exists() and (out / "panels.NOT-REACHED.step").exists()
    assert len(F) == rep["panels"]["count"] == rep["panels"]["faces"]
    from pqcad.mesh.metrics import relative_planarity

    beyond = int((relative_planarity(V, F) > 0.01 * (1 + 1e-9)).sum())
    assert beyond > 0 and any(w.startswith(f"{beyond} face(s) beyond the planarity tolerance")
                              for w in rep["warnings"]), rep["warnings"]
    assert "split" not in rep["planarize"]
    sh = rep["shell"]
    assert sh["faces_used"] == list(range(12)) and not sh["left_out"], sh["left_out"]
    validate(V, F)
    E = edges(F)
    n, _ = connected_components(coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(len(V), len(V))))
    assert n == 1
    area = sum(f["panel_area"] for f in sh["per_face"])
    assert area == pytest.approx(sum(f["face_area"] for f in sh["per_face"]), rel=0.02)
    assert rep["rejects"]["count"] == 0
    assert not any("disagree with the design-surface normal" in w for w in rep["warnings"]), rep["warnings"]
    assert _faces_simple_in_plane(V, F)
    assert rep["planar"]["surface_distance"]["max"] <= 0.05 * panel
    # no crack: the joins of the faces used (their polylines from the layout) carry no mesh
    # boundary edge along their middles
    lay = shell_layout(load_compound(path, sh["faces_used"]), panel_size=panel, levels=2)
    B = boundary_edges(F)
    size = float(np.ptp(V, axis=0).max())
    assert len(lay.joins) >= 9
    for j in lay.joins:
        q = j["polyline"][200:825:25]
        d = closest_on_segments(q, V[B[:, 0]], V[B[:, 1]])[1]
        assert d.min() > 1e-6 * size, f"a crack along the join of faces {j['faces']}"


@pytest.mark.slow
def test_small_faces_left_out_only_where_they_break_a_big_one():
    """The OptiWISE hull at 4 m: laid with its five faces under a quarter of a panel (the
    shaft's three stubs, the keel's end caps), the stern face's strips beside the shaft fold
    and the stern is lost; so the small faces are left out and listed instead, and the
    stern is laid (at 1.5 m all twelve are: the end-to-end test above)."""
    from pqcad.cad.faces import load_compound
    from pqcad.topology import shell as sh

    panel = 4.0
    cs = load_compound(REAL / "neumannkelvin_optiwise_hull.step", "all")
    first = sh._shell_once(cs, panel, 2, 5.0, cs.tol, True)
    assert 3 in [x["face"] for x in first.left_out]  # with them, the stern is lost
    lay = sh.shell_layout(cs, panel_size=panel, levels=2)
    small = sorted(cs.indices[i] for i, s in enumerate(cs.faces) if s.area < sh.MIN_FACE_PANELS * panel ** 2)
    assert small == [4, 5, 6, 7, 8]
    assert sorted(x["face"] for x in lay.left_out) == small
    assert all("below a quarter of a panel" in x["reason"] for x in lay.left_out)
    assert lay.crude.info["faces_used"] == [0, 1, 2, 3, 9, 10, 11]
