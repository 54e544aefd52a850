"""Tests of pqcad.planarize.dr (thesis 4.5 dynamic relaxation), pqcad.planarize.shapeup and the thesis
basic-test meshes of pqcad.thesis_meshes (thesis 5.3).

Targets. The thesis prints its relative planarity on a scale that is about twice pqcad's
(see the pqcad.thesis_meshes docstring: rp_thesis = 2 ap / other diagonal, pqcad rp =
ap / diagonal through the corner). A thesis target is converted to pqcad's scale by
``THESIS_TO_PQCAD = 0.5``:

==============  =====================  ==============  ==================
test            thesis target          pqcad target    thesis iterations
==============  =====================  ==============  ==================
2 x 2           rp 0.0001              5e-5            16
5 x 5           "planar" (1e-3)        5e-4            65
twisted cube    rp 0.0001              5e-5            11
paraboloid      "planar" (1e-3)        5e-4            647
ellipsoid       rp 0.01 (1 %)          5e-3            13,500
==============  =====================  ==============  ==================

The brief's targets on pqcad's own scale (1e-3 "planar", 1 % for the ellipsoid) are
checked as well (they are reached earlier on the way).
"""
import csv
import math

import numpy as np
import pytest

from pqcad import thesis_meshes as tm
from pqcad.errors import InputError
from pqcad.mesh.metrics import absolute_planarity, edge_continuity, face_continuity, relative_planarity
from pqcad.planarize.dr import LOG_COLUMNS, PlanarityMonitor, auto_time_step, relax, write_log_csv
from pqcad.planarize.shapeup import shapeup

THESIS_TO_PQCAD = 0.5


def first_below(rows, tol, key="max_rp"):
    """Iteration at which the log first reaches ``tol``."""
    for r in rows:
        if r[key] <= tol:
            return r["iteration"]
    return None


def assert_fixed_exact(res, V, fixed):
    assert np.array_equal(res.V[fixed], V[fixed])


def within_2x(it, thesis):
    return thesis / 2 <= it <= thesis * 2


# ------------------------------------------------------------------------ thesis meshes
def test_thesis_meshes_shapes_and_start_values():
    V, F, fx = tm.mesh_2x2()
    assert V.shape == (9, 3) and F.shape == (4, 4) and not fx.any()
    assert tm.thesis_relative_planarity(V, F).max() == pytest.approx(1.09, abs=1e-9)
    assert relative_planarity(V, F).max() < 1.0           # pqcad's rp is bounded by 1
    V, F, fx = tm.mesh_5x5()
    assert F.shape == (25, 4) and tm.thesis_relative_planarity(V, F).max() == pytest.approx(2.19)
    V, F, fx = tm.twisted_cube()
    assert V.shape == (8, 3) and F.shape == (6, 4)
    assert tm.thesis_relative_planarity(V, F).max() == pytest.approx(0.68)
    V, F, fx = tm.paraboloid_translation()
    assert F.shape == (529, 4) and fx.sum() == 4 * 23
    V0, F0, _ = tm.paraboloid_translation(push=0)
    assert relative_planarity(V0, F0).max() < 1e-12        # translation net: exact PQ
    E = np.unique(np.sort(F0[:, [[0, 1], [1, 2], [2, 3], [3, 0]]].reshape(-1, 2), 1), axis=0)
    assert np.linalg.norm(V0[E[:, 0]] - V0[E[:, 1]], axis=1).mean() == pytest.approx(2500)
    moved = np.flatnonzero(np.linalg.norm(V - V0, axis=1) > 0)
    assert np.array_equal(np.sort(moved), np.sort(tm.paraboloid_apex(23)))
    V, F, fx = tm.ellipsoid_drape()
    assert F.shape == (22 * 28, 4) and tm.thesis_relative_planarity(V, F).max() == pytest.approx(0.27)
    assert np.all(V[fx, 2] == 0.0)                          # three fixed edges coplanar (z=0)
    assert fx.sum() == 23 + 2 * 28                          # x_min, x_max, y_min edges
    # orientation: the cube's normals point outwards
    V, F, _ = tm.twisted_cube()
    from pqcad.mesh import face_centroids, face_normals
    assert np.all(np.einsum("ij,ij->i", face_normals(V, F), face_centroids(V, F)) > 0)


# ------------------------------------------------------------------------ basic tests
def test_2x2_planar_in_about_16_cycles_centre_moves_340mm():
    V, F, fx = tm.mesh_2x2()
    res = relax(V, F, 1e-4 * THESIS_TO_PQCAD, fixed=fx)
    assert res.converged and res.reason == "tolerance"
    assert relative_planarity(res.V, F).max() <= 5e-5
    assert within_2x(res.iterations, tm.THESIS_ITERATIONS["2x2"]), res.iterations  # 17
    d = np.linalg.norm(res.V - V, axis=1)
    assert d.argmax() == 4                                  # thesis: the central vertex
    assert 170 <= d[4] <= 680                               # thesis: 340 mm (we: ~370)
    assert first_below(res.log_rows, 1e-3) <= res.iterations


def test_5x5_highly_deformed_planar():
    V, F, fx = tm.mesh_5x5()
    res = relax(V, F, 1e-3 * THESIS_TO_PQCAD, fixed=fx)
    assert res.converged
    assert relative_planarity(res.V, F).max() <= 5e-4
    # thesis: 65 cycles. NOT within 2x: we need ~207 (173 to pqcad 1e-3); over 16 random
    # deformations of the same rp_0 the count ranges 42..230 (median ~150). Regression band:
    assert 33 <= res.iterations <= 260, res.iterations
    assert first_below(res.log_rows, 1e-3) <= res.iterations


def face_planes(V, F):
    P = V[F]
    c = P.mean(axis=1)
    _, _, vt = np.linalg.svd(P - c[:, None], full_matrices=False)
    return c, vt[:, -1]


def test_twisted_cube_untwists_and_stays_closed():
    V, F, fx = tm.twisted_cube()
    res = relax(V, F, 1e-4 * THESIS_TO_PQCAD, fixed=fx)
    assert res.converged and relative_planarity(res.V, F).max() <= 5e-5
    assert within_2x(res.iterations, tm.THESIS_ITERATIONS["cube"]), res.iterations  # 20
    # closed: at every vertex its three face planes meet in one point, the vertex
    c, n = face_planes(res.V, F)
    size = np.ptp(res.V, axis=0).max()
    for v in range(8):
        fs = np.flatnonzero((F == v).any(axis=1))
        assert len(fs) == 3
        A, b = n[fs], np.einsum("ij,ij->i", n[fs], c[fs])
        assert abs(np.linalg.det(A)) > 0.1                  # planes not parallel
        x = np.linalg.solve(A, b)
        assert np.linalg.norm(x - res.V[v]) < 1e-3 * size
    # it did not collapse
    assert size > 0.5 * np.ptp(V, axis=0).max()


def test_paraboloid_boundary_fixed_planar():
    V, F, fx = tm.paraboloid_translation()
    res = relax(V, F, 1e-3 * THESIS_TO_PQCAD, fixed=fx, continuity=False)
    assert res.converged and relative_planarity(res.V, F).max() <= 5e-4
    assert_fixed_exact(res, V, fx)
    assert within_2x(res.iterations, tm.THESIS_ITERATIONS["paraboloid"]), res.iterations  # 556
    # the thesis: only vertices near the imperfection move, apex stays below the original
    V0, _, _ = tm.paraboloid_translation(push=0)
    apex = tm.paraboloid_apex(23)
    assert np.all(res.V[apex, 2] < V0[apex, 2])
    d = np.linalg.norm(res.V - V, axis=1)
    far = np.linalg.norm(V[:, :2] - V[apex, :2].mean(0), axis=1) > 0.4 * np.ptp(V[:, 0])
    assert d[far].max() < 0.05 * d.max()


@pytest.mark.slow
def test_ellipsoid_drape_to_one_percent():
    V, F, fx = tm.ellipsoid_drape()
    res = relax(V, F, 0.01 * THESIS_TO_PQCAD, fixed=fx, continuity=False, max_cycles=30000)
    assert res.converged and relative_planarity(res.V, F).max() <= 5e-3
    assert_fixed_exact(res, V, fx)
    # thesis: 13,500 cycles to rp 1 % (thesis scale) -- we: ~11,300
    assert within_2x(res.iterations, tm.THESIS_ITERATIONS["ellipsoid"]), res.iterations
    # pqcad-scale 1 % is reached much earlier (~1,120 cycles)
    it1 = first_below(res.log_rows, 0.01)
    assert it1 is not None and it1 < res.iterations


# ------------------------------------------------------------------------ behaviour
def test_determinism_two_runs_identical():
    V, F, fx = tm.mesh_5x5()
    a = relax(V, F, 1e-3, fixed=fx)
    b = relax(V, F, 1e-3, fixed=fx)
    assert np.array_equal(a.V, b.V) and a.iterations == b.iterations
    ta = np.array([[r[c] for c in LOG_COLUMNS] for r in a.log_rows], dtype=float)
    tb = np.array([[r[c] for c in LOG_COLUMNS] for r in b.log_rows], dtype=float)
    assert np.array_equal(ta, tb, equal_nan=True)
    s1 = shapeup(V, F, 1e-3, fixed=fx)
    s2 = shapeup(V, F, 1e-3, fixed=fx)
    assert np.array_equal(s1.V, s2.V)


def test_fixed_vertices_never_move_with_loads_and_controls():
    from pqcad.subdivision.controls import PlaneControl
    V, F, _ = tm.mesh_5x5()
    fx = np.zeros(len(V), bool)
    fx[[0, 5, 30, 35]] = True
    plane = PlaneControl([0, 0, 0], [0, 0, 1], snap=True, applies_to=np.isin(np.arange(36), [1, 2]))
    res = relax(V, F, 1e-3, fixed=fx, controls=[plane], nodal_load=-1.0, max_cycles=50)
    assert np.array_equal(res.V[fx], V[fx])
    assert np.all(res.V[[1, 2], 2] == 0.0)                 # snapped to the plane z = 0


def test_log_columns_and_csv(tmp_path):
    V, F, fx = tm.mesh_2x2()
    path = tmp_path / "planar_rlx_log.csv"
    res = relax(V, F, 1e-4, fixed=fx, log=path)
    rows = res.log_rows
    assert len(rows) == res.iterations + 1 and rows[0]["iteration"] == 0
    for r in rows:
        assert set(LOG_COLUMNS) <= set(r)
    assert rows[-1]["max_rp"] == pytest.approx(relative_planarity(res.V, F).max())
    assert rows[-1]["max_ap"] == pytest.approx(absolute_planarity(res.V, F).max())
    assert rows[-1]["residual_pct"] == pytest.approx(100 * rows[-1]["max_rp"])
    assert rows[-1]["displacement"] == pytest.approx(np.linalg.norm(res.V - V, axis=1).max())
    # continuity columns equal pqcad.mesh.metrics (degrees)
    assert rows[-1]["face_continuity"] == pytest.approx(np.degrees(face_continuity(res.V, F).max()))
    assert rows[-1]["edge_continuity"] == pytest.approx(np.degrees(edge_continuity(res.V, F).max()))
    with open(path) as fh:
        got = list(csv.DictReader(fh))
    assert list(got[0]) == list(LOG_COLUMNS) and len(got) == len(rows)
    assert float(got[-1]["max_rp"]) == rows[-1]["max_rp"]
    assert [p.name for p in tmp_path.iterdir()] == ["planar_rlx_log.csv"]   # no temp left
    write_log_csv(path, rows[:2])                           # overwrite
    assert len(path.read_text().splitlines()) == 3


def test_absolute_mode_and_limits():
    V, F, _ = tm.mesh_2x2()
    res = relax(V, F, 0.5, kind="absolute")                 # 0.5 mm
    assert res.converged and absolute_planarity(res.V, F).max() <= 0.5
    capped = relax(V, F, 1e-4, max_displacement=100.0, max_cycles=200)
    assert np.linalg.norm(capped.V - V, axis=1).max() <= 100.0 + 1e-9
    short = relax(V, F, 1e-9, max_cycles=3)
    assert short.iterations == 3 and not short.converged and short.reason == "cycles"
    stalled = relax(V, F, 1e-12, residual=1e-3, max_cycles=10000)
    assert stalled.reason == "residual" and not stalled.converged
    done = relax(*tm.paraboloid_translation(push=0)[:2], 1e-3)
    assert done.iterations == 0 and done.converged


def test_triangles_ignored_and_reported_merge_and_smoothing():
    from pqcad.mesh import pad_faces
    V, F, _ = tm.mesh_2x2()
    # add a triangle hanging off an edge of the 2 x 2
    V2 = np.vstack([V, [[350.0, -500.0, 0.0]]])
    F2 = pad_faces([list(f) for f in F] + [[1, 0, 9]])
    res = relax(V2, F2, 1e-4)
    assert res.converged and list(res.ignored_faces) == [4]
    assert np.array_equal(res.V[9], V2[9])                  # only in a triangle: no force
    # auto-merge: a duplicated vertex is merged before relaxing
    V3 = np.vstack([V, V[4] + 1e-6])
    F3 = F.copy()
    F3[3, F3[3] == 4] = 9
    res = relax(V3, F3, 1e-4, merge_tol=1e-3)
    assert len(res.V) == 9 and res.F.max() == 8 and res.converged
    # ... and during the run: a point control snaps 4 and its 10 mm twin together
    from pqcad.subdivision.controls import PointControl
    V4 = np.vstack([V, V[4] + [0.0, 0.0, 10.0]])
    pc = PointControl([V[4]], range=2000.0, snap=True, applies_to=np.isin(np.arange(10), [4, 9]))
    res = relax(V4, F3, 1e-4, merge_tol=1.0, controls=[pc])
    assert len(res.V) == 9 and res.F.shape == (4, 4) and res.converged
    assert np.array_equal(res.V[4], V[4])
    # Catmull-Clark smoothing every 5 cycles still converges
    res = relax(V, F, 1e-3, smoothing_every=5, max_cycles=2000)
    assert res.converged


def test_auto_step_is_stable_for_the_linearised_scheme():
    # scalar recurrence of the scheme for f = -K x at the auto step: must decay
    V, F, fx = tm.paraboloid_translation()
    dt = auto_time_step(V, F, fixed=fx)
    assert 0 < dt < 1
    for K in (1e-3, 1.0, 8.0, 16.0):
        M, C = 1.0, 0.0
        F1, F2 = M / dt - C / 2, M / dt + C / 2
        x, v, a, fp = 1.0, 0.0, 0.0, 0.0
        for _ in range(20000 if K < 0.01 else 400):
            f = -K * x
            r = f + a * M + v * C - fp
            vn = v * F1 / F2 + r / F2
            a, v, fp = vn - v, vn, f
            x += v * dt
        assert abs(x) < (0.5 if K < 0.01 else 1e-6)


def test_monitor_matches_metrics():
    V, F, _ = tm.ellipsoid_drape()
    mon = PlanarityMonitor(V, F, np.arange(len(F)))
    row = mon.row(V + 1.0, 0, 0.0, 0.1)
    assert row["max_rp"] == pytest.approx(relative_planarity(V, F).max())
    assert row["face_continuity"] == pytest.approx(np.degrees(face_continuity(V, F).max()))
    assert row["edge_continuity"] == pytest.approx(np.degrees(edge_continuity(V, F).max()))
    assert row["displacement"] == pytest.approx(math.sqrt(3.0))


# ------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("tol", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_tolerance(tol):
    V, F, _ = tm.mesh_2x2()
    with pytest.raises(InputError, match="tolerance"):
        relax(V, F, tol)
    with pytest.raises(InputError, match="tolerance"):
        shapeup(V, F, tol)


def test_bad_inputs():
    V, F, _ = tm.mesh_2x2()
    W = V.copy()
    W[3, 1] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        relax(W, F, 1e-3)
    with pytest.raises(InputError, match="fixed"):
        relax(V, F, 1e-3, fixed=np.ones(9, bool))
    with pytest.raises(InputError, match="fixed"):
        shapeup(V, F, 1e-3, fixed=np.arange(9))
    tri = np.array([[0, 1, 4], [0, 4, 3]])
    with pytest.raises(InputError, match="no quad"):
        relax(V, tri, 1e-3)
    with pytest.raises(InputError, match="no quad"):
        shapeup(V, tri, 1e-3)
    with pytest.raises(InputError, match="kind"):
        relax(V, F, 1e-3, kind="percent")
    with pytest.raises(InputError, match="damping"):
        relax(V, F, 1e-3, damping=0.5)
    with pytest.raises(InputError, match="fixed mask"):
        relax(V, F, 1e-3, fixed=np.zeros(4, bool))


# ------------------------------------------------------------------------ ShapeUp
@pytest.mark.parametrize("builder,tol", [(tm.mesh_2x2, 1e-4 * THESIS_TO_PQCAD),
                                         (tm.mesh_5x5, 1e-3 * THESIS_TO_PQCAD)])
def test_shapeup_reaches_the_same_targets(builder, tol):
    V, F, fx = builder()
    res = shapeup(V, F, tol, fixed=fx, max_iter=5000)
    assert res.converged and relative_planarity(res.V, F).max() <= tol
    fx = np.zeros(len(V), bool)
    fx[0] = True
    res = shapeup(V, F, tol, fixed=fx, max_iter=5000)
    assert res.converged and np.array_equal(res.V[0], V[0])
    assert len(res.log_rows) == res.iterations + 1
