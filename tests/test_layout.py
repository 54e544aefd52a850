"""The curvature-aligned layout (``--layout auto``) and the lattice grid: valid by construction.

Every crude cell is checked independently of the code that made it: a simple polygon in
(u, v), smallest 3D angle >= 20 deg, shortest edge >= 0.3 crude edges; the court roof
(a symmetric face with a hole and four star umbilics) end to end.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pqcad
from pqcad import api
from pqcad.cad.xcaf import read_named_step
from pqcad.mesh.io import read_obj
from pqcad.mesh.metrics import relative_planarity
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "fixtures"
REAL = ROOT / "fixtures" / "real"


def _segments_cross(a, b, c, d):
    def o(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    return o(a, b, c) * o(a, b, d) < 0 and o(c, d, a) * o(c, d, b) < 0


def cell_report(V, F, uv, L):
    """Smallest 3D corner angle, shortest edge / L and simplicity in uv of every cell."""
    out = []
    for f in F:
        f = f[f >= 0]
        P, Q = V[f], uv[f]
        e = np.roll(P, -1, axis=0) - P
        ln = np.linalg.norm(e, axis=1)
        a, b = -np.roll(e, 1, axis=0), e
        ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b) / (np.roll(ln, 1) * ln), -1, 1)))
        k = len(f)
        simple = not any(_segments_cross(Q[i], Q[(i + 1) % k], Q[j], Q[(j + 1) % k])
                         for i in range(k) for j in range(i + 2, k) if not (i == 0 and j == k - 1))
        area = 0.5 * np.sum(Q[:, 0] * np.roll(Q[:, 1], -1) - np.roll(Q[:, 0], -1) * Q[:, 1])
        out.append((ang.min(), ln.min() / L, simple and abs(area) > 0))
    return np.array(out, dtype=object)


def assert_valid_layout(mesh, panel):
    L = mesh.info["crude_edge"]
    rep = cell_report(mesh.V, mesh.F, mesh.uv, L)
    assert all(rep[:, 2]), "a crude cell is not a simple polygon in (u, v)"
    assert min(rep[:, 0]) >= 20.0 - 1e-9, f"smallest angle {min(rep[:, 0]):.3g} deg"
    assert min(rep[:, 1]) >= 0.3 - 1e-9, f"shortest edge {min(rep[:, 1]):.3g} L"


# the monkey saddle (one interior star) runs the star sectors: tests/test_star.py
@pytest.mark.parametrize("name,panel", [("court_roof", 2.0), ("wave_roof", 1.5), ("half_ellipsoid", 2.0),
                                        ("trimmed_freeform", 1.0)])
def test_auto_layout_valid_cells(name, panel):
    s = pqcad.load(FIX / f"{name}.step")
    m = api.topology(s, panel, 2, layout="auto")
    assert m.info["ran"] == "curvature-aligned", m.info["why"]
    assert_valid_layout(m, panel)
    # the lattice lines follow the principal directions better than the parameter lines
    assert m.info["alignment_deg"] < m.info["grid_alignment_deg"]


@pytest.mark.parametrize("name,panel", [("court_roof", 2.0), ("half_ellipsoid", 2.0), ("trimmed_freeform", 1.0)])
def test_grid_layout_valid_on_trims(name, panel):
    s = pqcad.load(FIX / f"{name}.step")
    m = api.topology(s, panel, 2, layout="grid")
    assert m.info["ran"] == "grid", m.info["why"]
    assert_valid_layout(m, panel)


def test_grid_layout_untrimmed_is_the_regular_grid():
    s = pqcad.load(FIX / "wave_roof.step")
    m = api.topology(s, 1.5, 2, layout="grid")
    assert (m.F >= 0).sum(axis=1).min() == 4
    # every interior vertex of a regular grid has four faces
    counts = np.bincount(m.F[m.F >= 0], minlength=len(m.V))
    assert set(np.unique(counts)) <= {1, 2, 4}


def _mirror_distance(V, axis):
    """Largest distance from a vertex's mirror image to the nearest vertex."""
    from scipy.spatial import cKDTree

    W = V.copy()
    W[:, axis] *= -1
    return float(cKDTree(V).query(W)[0].max())


@pytest.mark.parametrize("layout", ["auto", "grid"])
def test_court_roof_layout_symmetric(layout):
    s = pqcad.load(FIX / "court_roof.step")
    m = api.topology(s, 2.0, 2, layout=layout)
    for axis in (0, 1):  # the face is symmetric about x = 0 and y = 0
        assert _mirror_distance(m.V, axis) <= 0.1 * 2.0


@pytest.mark.slow
def test_court_roof_panelize_default_layout(tmp_path):
    """The court roof end to end at the default layout, 2 m, 1 %: exit 0, at least 1,000
    panels, rp <= 1 %, within 0.05 m of the surface, every panel in panels.step, the crude
    layout symmetric (which layout auto keeps is its business: the outcome is asserted)."""
    out = tmp_path / "court"
    r = pqcad_run("panelize", str(FIX / "court_roof.step"), "-o", str(out),
                        "--panel-size", "2m", "--tolerance", "1%", "-q")
    assert r.returncode == 0, r.stderr + r.stdout
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "ok" and rep.get("rejects", {}).get("count", 0) == 0
    V, F = read_obj(out / "planar.obj")
    assert len(F) >= 1000
    assert relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
    s = pqcad.load(FIX / "court_roof.step")
    assert s.closest_point(V).distance.max() <= 0.05
    items, unit = read_named_step(out / "panels.step")
    assert unit == "m" and len(items) == len(F)
    V0, _ = read_obj(out / "crude.obj")
    for axis in (0, 1):
        assert _mirror_distance(V0, axis) <= 0.1 * 2.0


@pytest.mark.parametrize("path,face,panel", [(REAL / "bladex_blade_upper.iges", None, 4.0),
                                             (ROOT / "fixtures" / "hyperbolic_paraboloid.step", None, 1.5)],
                         ids=["bladex", "hypar"])
def test_auto_layout_real_faces_valid(path, face, panel):
    s = pqcad.load(path, face)
    m = api.topology(s, panel, 2, layout="auto")
    assert m.info["ran"] == "curvature-aligned", m.info["why"]
    assert_valid_layout(m, panel)


# ----------------------------------------------------------------------------- issue 11: never fold
def _faces_simple_in_plane(V, F):
    """Every face is a simple polygon, counter-clockwise in its own best-fit plane."""
    for f in F:
        f = f[f >= 0]
        P = V[f] - V[f].mean(axis=0)
        n = np.zeros(3)
        for i in range(len(f)):  # Newell normal
            a, b = P[i], P[(i + 1) % len(f)]
            n += np.cross(a, b)
        if np.linalg.norm(n) <= 0:
            return False
        n /= np.linalg.norm(n)
        e1 = P[0] - n * np.dot(P[0], n)
        e1 /= np.linalg.norm(e1)
        Q = np.column_stack([P @ e1, P @ np.cross(n, e1)])
        k = len(f)
        if any(_segments_cross(Q[i], Q[(i + 1) % k], Q[j], Q[(j + 1) % k])
               for i in range(k) for j in range(i + 2, k) if not (i == 0 and j == k - 1)):
            return False
    return True


def _sphere_octant(tmp_path):
    from pqcad.cad import make
    from pqcad.cad.io import write_step

    path = tmp_path / "octant.step"
    write_step(path, make.patch_face(make.sphere(20.0), 0.0, np.pi / 2, 0.0, np.pi / 2), "m")
    return path


def _cone_patch(tmp_path):
    """A bicubic B-spline whose first row of poles is one point (an apex: a collapsed edge)."""
    from pqcad.geometry.bspline import BSplineSurfaceData, clamped_uniform_knots
    from pqcad.cad import make
    from pqcad.cad.io import write_step

    t = np.linspace(0, 0.8 * np.pi, 6)
    C = np.column_stack([15 * np.cos(t), 15 * np.sin(t), 2 * np.sin(2 * t)])
    A = np.array([0.0, 0.0, 10.0])
    P = np.stack([A + (C - A) * f for f in np.linspace(0, 1, 4)], axis=1)
    data = BSplineSurfaceData(3, 3, clamped_uniform_knots(6, 3), clamped_uniform_knots(4, 3), P)
    path = tmp_path / "cone.step"
    write_step(path, make.bspline_face(data), "m")
    return path


def _sliver_trim(tmp_path):
    """The wave roof trimmed by an ellipse reaching 5 % into the last column of a 6 m grid."""
    from pqcad.geometry import analytic
    from pqcad.cad import make
    from pqcad.cad.io import write_step

    geom = make.geom_bspline(analytic.WAVE_ROOF.bspline())
    t = np.linspace(0, 2 * np.pi, 96, endpoint=False)
    right = 0.8 + 0.05 * 0.05  # the iso-grid's columns are 0.05 wide in u at 6 m crude edges
    loop = np.column_stack([0.5 * (0.02 + right) + 0.5 * (right - 0.02) * np.cos(t), 0.5 + 0.46 * np.sin(t)])
    path = tmp_path / "sliver.step"
    write_step(path, make.trimmed_face(geom, [loop]), "m")
    return path


@pytest.mark.slow
@pytest.mark.parametrize("maker,panel", [(_sphere_octant, "1m"), (_cone_patch, "1m"), (_sliver_trim, "1.5m")])
def test_poles_and_trim_slivers_no_bow_tie(tmp_path, maker, panel):
    """A sphere octant (a pole at a corner), a cone patch (a collapsed edge) and a trim
    leaving a sliver of a grid column: neither layout falls back to the iso-grid, every crude
    cell valid; end to end at 1 % each reaches the target (exit 0), no panel rejected, every
    planar face simple in its plane, every panel in panels.step."""
    path = maker(tmp_path)
    s = pqcad.load(path)
    for layout in ("auto", "grid"):
        m = api.topology(s, float(panel[:-1]), 2, layout=layout)
        assert m.info["ran"] != "iso-grid", m.info["why"]
        assert_valid_layout(m, float(panel[:-1]))
    out = tmp_path / "out"
    r = pqcad_run("panelize", str(path), "-o", str(out), "--panel-size",
                        panel, "--tolerance", "1%", "-q")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "ok" and rep.get("rejects", {}).get("count", 0) == 0, rep.get("rejects")
    V, F = read_obj(out / "planar.obj")
    assert _faces_simple_in_plane(V, F) and relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
    items, _ = read_named_step(out / "panels.step")
    assert len(items) == len(F)
    from OCP.BRepCheck import BRepCheck_Analyzer

    assert all(BRepCheck_Analyzer(it.shape).IsValid() for it in items)  # every solid valid in OpenCascade


def test_auto_layout_is_unit_free(tmp_path):
    """The same roof in millimetres gets the same layout, scaled (no length hides in a constant)."""
    from dataclasses import replace

    from pqcad.cad import make
    from pqcad.cad.io import write_step
    from pqcad.cad.surface import _bspline_data

    s_m = pqcad.load(FIX / "wave_roof.step")
    data = _bspline_data(s_m.geom)
    write_step(tmp_path / "roof_mm.step", make.bspline_face(replace(data, poles=data.poles * 1000.0)), "mm")
    s_mm = pqcad.load(tmp_path / "roof_mm.step")
    a = api.topology(s_m, 1.5, 2, layout="auto")
    b = api.topology(s_mm, 1500.0, 2, layout="auto")
    assert a.info["ran"] == b.info["ran"] == "curvature-aligned"
    assert len(a.F) == len(b.F) and len(a.V) == len(b.V)
    from scipy.spatial import cKDTree

    assert cKDTree(a.V * 1000.0).query(b.V)[0].max() <= 1e-6 * 1000.0 * s_m.size


# ----------------------------------------------------------------------------- issue 10: narrow faces
def test_structured_curvature_grid_on_a_narrow_hull():
    """The Wigley hull at 1/30 of its size is ~1 crude cell deep at 2 levels: the conforming
    curvature grid at 0 levels is a valid quad grid on the four sides, sized by the panel,
    and follows the principal directions better than the parameter lines."""
    from pqcad.topology.structured import structured_layout

    s = pqcad.load(REAL / "dealii_wigley.iges")
    panel = s.size / 30.0
    V, F, uv, info = structured_layout(s, panel, 0)
    ns, nt = info["cells"]
    assert len(F) == ns * nt and (F >= 0).all() and F.shape[1] == 4
    rep = cell_report(V, F, uv, panel)
    assert all(rep[:, 2]) and min(rep[:, 0]) >= 20.0 and min(rep[:, 1]) >= 0.3
    e = np.linalg.norm(V[F] - V[np.roll(F, -1, axis=1)], axis=2)
    assert 0.7 * panel <= np.median(e) <= 1.3 * panel
    # every boundary node on a side of the parameter rectangle, the four corners exactly
    u0, u1, v0, v1 = s.bounds
    on_side = np.isclose(uv[:, 0], u0) | np.isclose(uv[:, 0], u1) | np.isclose(uv[:, 1], v0) | np.isclose(uv[:, 1], v1)
    assert on_side.sum() == 2 * (ns + nt)
    for c in ((u0, v0), (u1, v0), (u0, v1), (u1, v1)):
        assert np.min(np.linalg.norm(uv - c, axis=1)) <= 1e-12
    assert info["alignment_deg"] < info["grid_alignment_deg"]


def test_auto_on_a_narrow_face_keeps_the_flatter_at_the_same_panels():
    """auto on a narrow untrimmed face (the Wigley hull at 1/30 of its size, about three
    crude edges deep at 2 levels): the curvature-aligned lattice at the panels themselves
    and the grid at the same level (the same panel size), the kept one the flatter."""
    from pqcad.topology.auto import auto_topology

    s = pqcad.load(REAL / "dealii_wigley.iges")
    crude, mesh = auto_topology(s, s.size / 30.0, 2)
    cmp = crude.info["compared"]
    assert [c["ran"] for c in cmp][:2] == ["curvature-aligned", "grid"], cmp
    assert cmp[0]["levels"] == cmp[1]["levels"] == 0  # and the grid at the levels asked for, if any
    assert abs(cmp[0]["crude_faces"] - cmp[1]["crude_faces"]) <= 0.25 * cmp[1]["crude_faces"]
    rp = relative_planarity(mesh.V, mesh.F)
    assert np.isclose(np.percentile(rp, 95), min(c["p95_rp_subdivided"] for c in cmp))
    assert crude.info["ran"] == "curvature-aligned" and "cell_warning" not in crude.info
    assert set((crude.F >= 0).sum(axis=1)) <= {3, 4}  # the ring's cells cut into panels
    # valid by construction, triangles (the pentagons' halves) measured as triangles
    from pqcad.topology.auto import cell_quality_mixed

    angle, edge = cell_quality_mixed(crude.V, crude.F, s.size / 30.0)
    assert angle >= 20.0 - 1e-9 and edge >= 0.3 - 1e-9, (angle, edge)


@pytest.mark.slow
@pytest.mark.xdist_group("wigley-1-30")  # one worker runs both users of the job, one after the other
def test_wigley_hull_default_layout_end_to_end(shared_panelize):
    """``pqcad panelize`` with the default layout on the Wigley hull at 1/30 of its size, 1 %.

    Near the keel-stem corners the keel and the stem lie in the centre plane and the hull is
    a hyperbolic paraboloid whose rulings they are (``y ~ 2B (1 - xi)(1 - zeta)``): a grid
    quad there has three vertices in that plane and the fourth off it, so its rp falls only
    linearly with the panel (5.9 % here, 3.5 % at 1/60). The lines of curvature cross the
    keel and the stem at 45 deg; the curvature-aligned lattice at the panels follows them
    and its boundary ring closes the corners with triangles: exit 0 at 1 %, every panel
    valid and within 5 % of the panel of the surface (the outcome is asserted, not the layout
    auto keeps). The job runs once a session (``shared_panelize``): tests/test_degrade.py's
    real-hull test is the same command.
    """
    path = REAL / "dealii_wigley.iges"
    s = pqcad.load(path)
    panel = s.size / 30.0
    r = shared_panelize(path, "--panel-size", repr(panel), "--tolerance", "1%", "-q", timeout=600)
    assert r.returncode == 0, r.stderr + r.stdout
    rep = json.loads((r.out / "report.json").read_text())
    _assert_panels_ok(r.out, rep, s, panel)


@pytest.mark.slow
@pytest.mark.xdist_group("hullmod-1-30")  # one worker runs both users of the job, one after the other
def test_hard_hull_default_layout_end_to_end(shared_panelize):
    """hullmod at 1/30 of its size with every other default (1 %): exit 0, rp <= 1 %, every
    panel simple in its plane, within 5 % of the panel of the surface (the iso-grid: 13 %).
    Which route step 4 takes there (the default deviation, or the widened one) differs between
    machines in the last bits: the outcome is asserted, not the route. The job runs once a
    session (``shared_panelize``): tests/test_degrade.py's hullmod case is the same command."""
    path = REAL / "hullmod_rhino_hull.igs"
    s = pqcad.load(path)
    panel = s.size / 30.0
    r = shared_panelize(path, "--panel-size", repr(panel), "-q", timeout=600)
    assert r.returncode == 0, r.stderr + r.stdout
    _assert_panels_ok(r.out, json.loads((r.out / "report.json").read_text()), s, panel)


@pytest.mark.slow
@pytest.mark.parametrize("panel", ["1m", None])
def test_trimmed_freeform_default_layout_end_to_end(tmp_path, panel):
    """The trimmed freeform at 1 m panels and at the default 1.5 m, default layout: exit 0 at
    1 % (the grid alone stops at about 3 %, the iso-grid at 4.5 % at 1.5 m,
    scripts/bench_layouts.py), no panel rejected, every panel simple in its plane, within 5 %
    of the panel of the surface. At 1.5 m the face's strip beside its opening is under two
    crude edges wide at 1 and 2 levels. The outcome is asserted, not the layout auto keeps."""
    path = FIX / "trimmed_freeform.step"
    out = tmp_path / "tf"
    r, rep = _panelize(path, out, "--tolerance", "1%", *(["--panel-size", panel] if panel else []))
    assert r.returncode == 0, r.stderr + r.stdout
    assert rep.get("rejects", {}).get("count", 0) == 0
    size = 1.0 if panel else 1.5
    V, F = read_obj(out / "planar.obj")
    assert len(F) >= (500 if panel else 250) and relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
    assert _faces_simple_in_plane(V, F)
    assert pqcad.load(path).closest_point(V).distance.max() <= 0.05 * size


def _split_ok(rep, V, F, share=0.10):
    """The run split some quads into triangle pairs, within ``share`` of them; every face
    of the planar mesh is a quad or a triangle; the split count agrees with the mesh."""
    from pqcad.mesh import face_sizes

    sp = rep["planarize"]["split"]
    k = face_sizes(F)
    assert set(np.unique(k)) <= {3, 4}
    assert 0 < sp["quads"] <= share * sp["of"]
    assert (k == 4).sum() == sp["of"] - sp["quads"]
    assert "quads split into triangle pairs" in " ".join(rep["warnings"])


@pytest.mark.slow
def test_optiwise_face3_default_layout_end_to_end(tmp_path):
    """OptiWISE face 3 (a trimmed hull face with a slit) at 1/30 of its size, 1 %: no lattice
    fits (the face is about two crude edges wide at 1-2 levels), the iso-grid fallback is
    laid at 0 levels (subdivided cut cells fold). A panel spans ~5 radians of the tightest
    bend at the narrow end, where no flat quad lies near the surface (17 % after the solve):
    those quads are split into triangle pairs, the rest reach 1 %: exit 0, every panel
    valid, simple in its plane, within 5 % of the panel of the surface. With
    ``--split-quads 0`` the quads stay and the run ends at exit 3 with every panel written."""
    path = REAL / "neumannkelvin_optiwise_hull.step"
    s = pqcad.load(path, 3)
    panel = s.size / 30.0
    out = tmp_path / "ow"
    r, rep = _panelize(path, out, "--face", "3", "--panel-size", repr(panel), "--tolerance", "1%")
    assert r.returncode == 0, r.stderr + r.stdout
    _assert_panels_ok(out, rep, s, panel)
    _split_ok(rep, *read_obj(out / "planar.obj"))
    out0 = tmp_path / "ow0"
    r0, rep0 = _panelize(path, out0, "--face", "3", "--panel-size", repr(panel), "--tolerance", "1%",
                         "--split-quads", "0")
    assert r0.returncode == 3, r0.stderr + r0.stdout
    assert "split" not in rep0["planarize"] and rep0.get("rejects", {}).get("count", 0) == 0
    V, F = read_obj(out0 / "planar.NOT-REACHED.obj")
    assert (F[:, 3] >= 0).all() and _faces_simple_in_plane(V, F)
    assert s.closest_point(V).distance.max() <= 0.05 * panel


@pytest.mark.slow
def test_bladex_default_layout_end_to_end(tmp_path):
    """The BladeX blade at 1/30 of its size (5.2 mm panels), 1 %: its tip bends with a radius
    of about half a millimetre (a panel spans up to 11 radians there), the rest is gently
    curved. The curvature-aligned lattice at the panels with the panel's trust in the
    directions (the face's quantile is the tip's, which left the middle to smoothness:
    31 deg off, rp 2.6 %) follows the curvature lines in the middle; the quads at the tip
    and in the boundary ring that no flat quad fits are split into triangle pairs: exit 0,
    every panel valid, within 5 % of the panel of the surface."""
    path = REAL / "bladex_blade_upper.iges"
    s = pqcad.load(path)
    panel = s.size / 30.0
    out = tmp_path / "bx"
    r, rep = _panelize(path, out, "--panel-size", repr(panel), "--tolerance", "1%")
    assert r.returncode == 0, r.stderr + r.stdout
    _assert_panels_ok(out, rep, s, panel)
    _split_ok(rep, *read_obj(out / "planar.obj"))


def test_weld_poles_turns_collapsed_cells_into_triangles():
    """A 3 x 2 grid whose first row is collapsed to one point (a pole): one vertex there, the
    three cells next to it triangles, no zero-length edge left."""
    from pqcad.mesh import face_sizes
    from pqcad.topology import weld_poles

    x = np.array([0.0, 1.0, 2.0, 3.0])
    V = np.array([[0.0, 0.0, 0.0]] * 4 + [[xi, 1.0, 0.0] for xi in x] + [[xi, 2.0, 0.1] for xi in x])
    uv = np.array([[xi, yi] for yi in (0.0, 1.0, 2.0) for xi in x])
    idx = np.arange(12).reshape(3, 4)
    F = np.array([[idx[j, i], idx[j, i + 1], idx[j + 1, i + 1], idx[j + 1, i]] for j in range(2) for i in range(3)])
    W, G, wuv = weld_poles(V, F, uv, 1e-9)
    assert len(W) == 9 and len(wuv) == 9
    assert sorted(face_sizes(G).tolist()) == [3, 3, 3, 4, 4, 4]
    E = np.concatenate([np.stack([f[f >= 0], np.roll(f[f >= 0], -1)], 1) for f in G])
    assert np.linalg.norm(W[E[:, 0]] - W[E[:, 1]], axis=1).min() > 0.5
    assert np.isclose(np.abs(np.sum([np.cross(W[f[1]] - W[f[0]], W[f[2]] - W[f[0]])[2] for f in G[:3]])), 3.0)


def test_pole_face_iso_grid_has_no_zero_length_edge(tmp_path):
    """The generated fuselage, whose nose and tail are poles (the iso-grid last resort), at the
    default 1 %: exit 0, crude and subdivided meshes without coincident vertices, and every
    panel made (none degenerate)."""
    from scipy.spatial import cKDTree

    path = ROOT / "fixtures" / "fuselage_ft.step"
    out = tmp_path / "out"
    r = pqcad_run("panelize", str(path), "-o", str(out), "--panel-size",
                        "5.08ft", "-q")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "ok" and rep["rejects"]["count"] == 0, rep["rejects"]
    for name in ("crude.obj", "subdivided.obj"):
        V, F = read_obj(out / name)[:2]
        size = float(np.linalg.norm(np.ptp(V, axis=0)))
        assert not cKDTree(V).query_pairs(1e-9 * size), name


# ----------------------------------------------------------------------------- small and narrow faces

def _assert_panels_ok(out, rep, s, panel, fewest=100):
    """A reached run: no rejected panel, at least ``fewest``, rp <= 1 %, every panel simple in
    its plane, within 5 % of the panel of the surface ``s``, panels.step read back whole, every
    solid valid."""
    assert rep.get("rejects", {}).get("count", 0) == 0
    V, F = read_obj(out / "planar.obj")
    assert len(F) >= fewest and relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
    assert _faces_simple_in_plane(V, F)
    assert s.closest_point(V).distance.max() <= 0.05 * panel
    items, _ = read_named_step(out / "panels.step")
    assert len(items) == len(F)
    from OCP.BRepCheck import BRepCheck_Analyzer

    assert all(BRepCheck_Analyzer(it.shape).IsValid() for it in items)  # every solid valid in OpenCascade

def _panelize(path, out, *args):
    r = pqcad_run("panelize", str(path), "-o", str(out), "-q", *args)
    return r, (json.loads((out / "report.json").read_text()) if (out / "report.json").is_file() else None)


def _angle_to_hypar_lines(V, F, c=12.0):
    """Angles (deg) between the edges of ``F``'s quads that do not touch the boundary and the
    nearest line of curvature of ``z = x y / c``, from its closed form: with ``L = N = 0``
    the lines of curvature solve ``E dx^2 = G dy^2``, ``E = 1 + (y/c)^2``, ``G = 1 + (x/c)^2``."""
    from pqcad.mesh import edge_map as _edge_map

    E, inv, H, _, _ = _edge_map(F)
    bnd = np.zeros(len(V), bool)
    bnd[H[np.bincount(inv, minlength=len(E))[inv] == 1].ravel()] = True
    edges = set()
    for f in F[(F >= 0).sum(axis=1) == 4]:
        if not bnd[f].any():
            edges.update(tuple(sorted((f[i], f[(i + 1) % 4]))) for i in range(4))
    e = np.array(sorted(edges))
    M, D = 0.5 * (V[e[:, 0]] + V[e[:, 1]]), V[e[:, 1]] - V[e[:, 0]]
    slope = np.sqrt((1 + (M[:, 1] / c) ** 2) / (1 + (M[:, 0] / c) ** 2))
    angles = []
    for sign in (1.0, -1.0):
        d = np.column_stack([np.ones(len(M)), sign * slope])
        cos = np.abs(np.einsum("ij,ij->i", D[:, :2], d)) / (np.linalg.norm(D[:, :2], axis=1) * np.linalg.norm(d, axis=1))
        angles.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.minimum(*angles)


@pytest.mark.slow
def test_hypar_default_run_follows_its_curvature_lines(tmp_path):
    """``pqcad panelize`` on the hypar with every default (1.5 m panels, 1 %). Its parameter
    lines are its rulings, 45 deg to its lines of curvature, and the face is about four
    crude edges across at 2 levels: the curvature-aligned lattice runs at fewer levels and,
    at the panels themselves, follows the lines of curvature of the closed form to a few
    degrees; exit 0, every panel valid and on the surface (the grid stops at 7.8 %). Asserted:
    the outcome (the angles to the closed form's lines included), not the layout's name."""
    path = FIX / "hyperbolic_paraboloid.step"
    r, rep = _panelize(path, tmp_path / "hp")
    assert r.returncode == 0, r.stderr + r.stdout
    V, F = read_obj(tmp_path / "hp" / "planar.obj")
    assert len(F) >= 120 and relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
    assert _faces_simple_in_plane(V, F)
    assert np.abs(V[:, 2] - V[:, 0] * V[:, 1] / 12.0).max() <= 0.05 * 1.5  # z = x y / 12
    ang = _angle_to_hypar_lines(V, F)
    assert len(ang) >= 100 and np.median(ang) <= 1.0 and ang.max() <= 4.0, (np.median(ang), ang.max())
    # the hypar's symmetries (a half turn; x -> -x with z -> -z; x <-> y) hold for the layout
    from scipy.spatial import cKDTree

    C, _ = read_obj(tmp_path / "hp" / "crude.obj")
    for T in (np.diag([-1.0, -1, 1]), np.diag([-1.0, 1, -1]), np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, 1]])):
        assert cKDTree(C).query(C @ T.T)[0].max() <= 0.1 * 1.5
    items, _ = read_named_step(tmp_path / "hp" / "panels.step")
    assert len(items) == len(F)


def test_combed_field_does_not_wrap_round_the_hypar():
    """The vector field started at each cell's branch nearest to the u direction: on the
    hypar, whose principal directions run at 45 deg to u, the choice is a toss-up from cell
    to cell and the field winds round the face; its coordinates keep their orientation on
    every cell (the local check passes) yet cover the face twice, which
    :func:`covers_once` sees. Combed from the most anisotropic cell, the field stays within
    a degree of the principal directions and the map covers the face once."""
    from pqcad.topology import field as fd
    from pqcad.topology.quadmesh import StMap

    s = pqcad.load(FIX / "hyperbolic_paraboloid.step")
    for edge in (3.0, 6.0):
        g = fd.sample_grid(s, edge / 3.0)
        theta, weight, _ = fd.principal_directions(s, g)
        got = {}
        for start in ("parameter", "combed"):
            phi, mag = fd.aligned_vector_field(g, theta, weight, 0.15 * edge, start=start)
            trust = weight * np.clip(mag, 0.0, 1.0)
            S, T = fd.fit_coordinate(g, phi, trust, 1.0), fd.fit_coordinate(g, phi + np.pi / 2, trust, 1.0)
            st = StMap(g.us, g.vs, S, T, g.active)
            dev = np.abs(np.degrees(np.angle(np.exp(4j * (phi - theta)))) / 4)
            got[start] = (fd.jacobian_ok(g, S, T)[0], fd.covers_once(g, S, T, [st.to_st(lp) for lp in s.uv_loops]),
                          float(dev.max()))
        assert got["parameter"][:2] == (True, False) and got["parameter"][2] > 10.0, got
        assert got["combed"][:2] == (True, True) and got["combed"][2] <= 1.0, got


def _polygon_area(P):
    """Area of a planar polygon ``P (k, 3)`` (Newell normal)."""
    n = np.sum(np.cross(P, np.roll(P, -1, axis=0)), axis=0)
    return 0.5 * np.linalg.norm(n)


@pytest.mark.parametrize("k,want", [(5, (1, 1)), (6, (2, 0)), (7, (2, 1)), (8, (3, 0))])
def test_split_ring_polygons_into_quads_and_triangles(k, want):
    """A pentagon -> a quad and a triangle, a hexagon -> two quads, larger -> quads and at
    most one triangle; the pieces tile the polygon (same area, every side used once, every
    diagonal twice), a lattice quad is kept as it is."""
    from pqcad.topology.auto import split_ring_polygons

    t = np.linspace(0, 2 * np.pi, k, endpoint=False) + 0.3
    V = np.column_stack([3 * np.cos(t), 2 * np.sin(t), np.zeros(k)])
    V = np.vstack([V, [[10, 0, 0], [11, 0, 0], [11, 1, 0], [10, 1, 0]]])
    F = np.full((2, k), -1)
    F[0] = np.arange(k)
    F[1, :4] = np.arange(k, k + 4)
    G = split_ring_polygons(V, F)
    sizes = (G >= 0).sum(axis=1)
    assert G.shape[1] == 4 and list(G[-1]) == list(range(k, k + 4))
    pieces = G[:-1]
    assert ((sizes[:-1] == 4).sum(), (sizes[:-1] == 3).sum()) == want
    assert np.isclose(sum(_polygon_area(V[f[f >= 0]]) for f in pieces), _polygon_area(V[:k]), rtol=1e-12)
    from collections import Counter

    use = Counter(tuple(sorted((int(f[f >= 0][i]), int(f[f >= 0][(i + 1) % len(f[f >= 0])]))))
                  for f in pieces for i in range(len(f[f >= 0])))
    sides = {tuple(sorted((i, (i + 1) % k))) for i in range(k)}
    assert all(use[e] == 1 for e in sides) and all(c == 2 for e, c in use.items() if e not in sides)


def test_split_ring_polygons_cuts_inside_a_concave_cell():
    """A concave pentagon (a notch at (2, 1)) and a quad with a straight corner: the cuts run
    inside, every piece turns the polygon's way, the areas add up, no bow-tie; the quad (a
    triangle's outline) is kept, planar (rp 0: the plane of its three collinear corners is
    no reference)."""
    from pqcad.topology.auto import split_ring_polygons

    V = np.array([[0.0, 0, 0], [4, 0, 0], [4, 4, 0], [2, 1, 0], [0, 4, 0],
                  [10, 0, 0], [12, 0, 0], [14, 0, 0], [12, 3, 0]])
    F = np.array([[0, 1, 2, 3, 4], [5, 6, 7, 8, -1]])
    G = split_ring_polygons(V, F)

    def signed(P):
        return 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])

    pieces = [f[f >= 0] for f in G]
    assert all(signed(V[p]) > 0 for p in pieces)
    assert np.isclose(sum(signed(V[p]) for p in pieces if p.max() <= 4), signed(V[:5]), rtol=1e-12)
    assert np.isclose(sum(signed(V[p]) for p in pieces if p.min() >= 5), signed(V[5:]), rtol=1e-12)
    for p in pieces:
        Q, k = V[p][:, :2], len(p)
        assert not any(_segments_cross(Q[i], Q[(i + 1) % k], Q[j], Q[(j + 1) % k])
                       for i in range(k) for j in range(i + 2, k) if not (i == 0 and j == k - 1))
    assert [list(p) for p in pieces if p.min() >= 5] == [[5, 6, 7, 8]]
    W = V.copy()
    W[6] += [0.0, 1e-3, 1e-3]  # a 0.04 deg kink out of plane: rp stays of the kink's size
    assert relative_planarity(V, G[-1:])[0] == 0.0 and relative_planarity(W, G[-1:])[0] < 1e-3


# ----------------------------------------------------------------------------- conjugate nets
@pytest.mark.parametrize("name", ["elliptic_paraboloid", "hyperbolic_paraboloid", "bladex"])
def test_conjugate_directions_annul_the_second_form(name):
    """For fields at arbitrary angles, ``b`` from :func:`conjugate_directions` is conjugate to
    ``a``: ``II(a, b) = -dN(b) . a`` = 0, with ``dN`` by central differences of the exact
    normals (independent of the curvature code), wherever the angle between the two is not
    clamped; and at the principal directions ``b`` is the other principal direction."""
    from pqcad.topology import field as fd

    if name == "bladex":
        s = pqcad.load(REAL / "bladex_blade_upper.iges")
    else:
        s = pqcad.load(FIX / f"{name}.step")
    g = fd.sample_grid(s, s.size / 12.0)
    rng = np.random.default_rng(7)
    phi = rng.uniform(-np.pi, np.pi, len(g.uvc))
    beta = fd.conjugate_directions(s, g, phi)
    a = np.cos(phi)[:, None] * g.f1 + np.sin(phi)[:, None] * g.f2
    b = np.cos(beta)[:, None] * g.f1 + np.sin(beta)[:, None] * g.f2
    buv = fd._frame_to_uv(g, beta)
    eps = 1e-5 * s.size
    dN = (s.normals(g.uvc + eps * buv) - s.normals(g.uvc - eps * buv)) / (2 * eps)
    c = s.curvature(g.uvc)
    km = np.maximum(np.abs(c.k1), np.abs(c.k2))
    gam = np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", a, b)), 0, 1)))
    free = g.active.ravel() & (gam > 60.0 + 1e-6)
    assert free.sum() > 0.3 * g.active.sum()
    assert np.max(np.abs(np.einsum("ij,ij->i", dN, a))[free] / km[free]) < 1e-4
    assert np.all(gam[g.active.ravel()] >= 60.0 - 1e-9)  # never nearer than the clamp
    theta = np.arctan2(np.einsum("ij,ij->i", c.d1, g.f2), np.einsum("ij,ij->i", c.d1, g.f1))
    b0 = fd.conjugate_directions(s, g, theta)
    d2 = np.cos(b0)[:, None] * g.f1 + np.sin(b0)[:, None] * g.f2
    assert np.min(np.abs(np.einsum("ij,ij->i", d2, c.d2))[g.active.ravel()]) > 1 - 1e-9


def test_conjugate_net_is_nearer_conjugate_than_the_grid_and_the_orthogonal_net():
    """On the court roof (parameter lines not curvature lines, four stars bending the field)
    the conjugate net's two families are nearer a conjugate net than the parameter lines
    (the report's measure: under half) and than the orthogonal net; checked against the
    definition on the subdivided meshes too: |II(a, b)| / (max |k| |a| |b|) of each quad's
    two mid-edge directions, the curvature at the quad's centre."""
    from pqcad import topology as topo
    from pqcad.mesh import Mesh
    from pqcad.subdivision import onto_surface

    s = pqcad.load(FIX / "court_roof.step")
    nets = {net: topo.aligned_layout(s, 2.0, 2, net=net) for net in ("conjugate", "orthogonal")}
    con, orth = nets["conjugate"][3], nets["orthogonal"][3]
    assert con["net"] == "conjugate" and orth["net"] == "orthogonal"
    assert con["conjugacy"] < 0.5 * con["grid_conjugacy"], con
    assert con["conjugacy"] < orth["conjugacy"], (con, orth)

    def quads_conjugacy(V, F, uv):
        m = onto_surface(Mesh(V, F, uv, {"levels": 2}), s, levels=2)
        P = m.V[m.F]
        a = (P[:, 1] + P[:, 2] - P[:, 0] - P[:, 3]) / 2
        b = (P[:, 2] + P[:, 3] - P[:, 0] - P[:, 1]) / 2
        c = s.curvature(s.closest_point(P.mean(axis=1)).uv)
        II = c.k1 * (a * c.d1).sum(1) * (b * c.d1).sum(1) + c.k2 * (a * c.d2).sum(1) * (b * c.d2).sum(1)
        km = np.maximum(np.abs(c.k1), np.abs(c.k2))
        return np.median(np.abs(II) / (km * np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)))

    grid = quads_conjugacy(*topo.iso_grid_layout(s, 2.0, 2))
    assert quads_conjugacy(*nets["conjugate"][:3]) < 0.75 * grid  # ring cells included
    assert quads_conjugacy(*nets["conjugate"][:3]) < quads_conjugacy(*nets["orthogonal"][:3])


def test_auto_compares_the_conjugate_twin():
    """``auto`` judges the conjugate net beside the orthogonal one after subdivision, and
    keeps the flatter (the wave roof: the conjugate net; its report names the net)."""
    from pqcad.topology.auto import auto_topology

    s = pqcad.load(FIX / "wave_roof.step")
    crude, mesh = auto_topology(s, 1.5, 2)
    cmp = [c for c in crude.info["compared"] if c["ran"] == "curvature-aligned" and c["trust"] == "face"]
    assert sorted(c["net"] for c in cmp) == ["conjugate", "orthogonal"]
    every = [c for c in crude.info["compared"] if c["ran"] == "curvature-aligned"]
    best = min(every, key=lambda c: c["p95_rp_subdivided"])
    assert (crude.info["net"], crude.info["trust"]) == (best["net"], best["trust"])
    rp = relative_planarity(mesh.V, mesh.F)
    assert np.isclose(np.percentile(rp, 95), best["p95_rp_subdivided"])


def test_auto_keeps_a_candidate_that_meets_the_target_as_it_is():
    """With the job's tolerance, a candidate whose subdivided mesh already meets it ranks
    first, though another has the flatter 95th percentile: no solver move, so the panels are
    the surface's own points (the wave roof at 1.5 m: the grid, max rp under 1 %, against a
    conjugate net over it)."""
    from pqcad.topology.auto import auto_topology

    s = pqcad.load(FIX / "wave_roof.step")
    crude, mesh = auto_topology(s, 1.5, 2, tolerance=0.01)
    rp = relative_planarity(mesh.V, mesh.F)
    assert rp.max() <= 0.01 and "meets the 1 % target as it is" in crude.info["why"]
    cmp = crude.info["compared"]
    assert any(c["p95_rp_subdivided"] < np.percentile(rp, 95) - 1e-6 and c["max_rp_subdivided"] > 0.01 for c in cmp)
    assert s.closest_point(mesh.V).distance.max() <= 1e-9 * s.size
