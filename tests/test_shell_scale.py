"""Shells of hundreds of faces (issue 26): the wave roof cut into a grid of separate B-spline
patches (``scripts/shell_grid.py``, written into the test's temporary folder).

The end-to-end job on 200 patches: one mesh over the whole grid, no crack along the 370
joins (every boundary edge of the panel mesh on the grid's outline), every panel valid. The
pieces that make it scale are checked against what they replace: the box sweep against
every pair of boxes, the closest point asked of a few faces against asking every face, a
re-matching round from the memo against matching from scratch. Speed is the benchmark's
(``scripts/bench_shell_scale.py``), not asserted here.
"""
from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from pqcad import cli
from pqcad.cad.faces import load_compound
from pqcad.geometry import analytic
from pqcad.geometry.bspline import evaluate
from pqcad.mesh import boundary_edges, edges, face_sizes, validate
from pqcad.mesh.io import read_obj
from pqcad.pipeline.record import Ticker
from pqcad.topology.shell import _add_cuts, _outlines, _patch_sides, _patches, match_sides, meeting_boxes
from conftest import ROOT  # noqa: E402  (shared test paths)

sys.path.insert(0, str(ROOT / "scripts"))
from shell_grid import patch_size, write_grid  # noqa: E402

WAVE = analytic.MONGE_FIXTURES["wave_roof"]  # 120 m x 24 m


def _components(F) -> int:
    """Connected components of the mesh ``F`` (through shared vertices of its faces)."""
    E = edges(F)
    n = int(F.max()) + 1
    A = coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n))
    used = np.unique(F[F >= 0])
    return int(len(np.unique(connected_components(A, directed=False)[1][used])))


@pytest.mark.slow
def test_two_hundred_patches_one_mesh_without_cracks(tmp_path):
    """200 patches (20 x 10, 6 m x 2.4 m each) at 1.5 m panels: exit 0 at 2 %, every face
    used, one connected mesh whose only boundary is the outline of the whole grid (no crack
    along a join), every panel valid and verified on re-read."""
    n, m = 20, 10
    assert patch_size(n, m) == pytest.approx((6.0, 2.4))
    path = write_grid(tmp_path / "grid_200.step", n, m)
    out = tmp_path / "out"
    code = cli.main(["panelize", str(path), "--face", "all", "--panel-size", "1.5m", "--tolerance", "2%",
                     "-q", "-o", str(out)])
    rep = json.loads((out / "report.json").read_text())
    assert code == 0 and rep["status"] == "ok", rep.get("status")
    sh = rep["shell"]
    assert sh["faces_used"] == list(range(n * m)) and not sh["left_out"]
    assert len(sh["joins"]) == (n - 1) * m + n * (m - 1) and not sh["creases"]
    V, F = read_obj(out / "planar.obj")[:2]
    validate(V, F)
    assert _components(F) == 1
    B = boundary_edges(F)
    mid = 0.5 * (V[B[:, 0]] + V[B[:, 1]])
    (x0, x1), (y0, y1) = WAVE.x_range, WAVE.y_range
    off = np.minimum(np.minimum(np.abs(mid[:, 0] - x0), np.abs(mid[:, 0] - x1)),
                     np.minimum(np.abs(mid[:, 1] - y0), np.abs(mid[:, 1] - y1)))
    assert off.max() <= 1e-3  # every boundary edge on the outline: no crack inside
    plan = np.linalg.norm(V[B[:, 0], :2] - V[B[:, 1], :2], axis=1).sum()
    assert plan == pytest.approx(2 * (x1 - x0) + 2 * (y1 - y0), rel=1e-3)  # and the whole outline is there
    assert np.all(face_sizes(F) == 4)
    assert rep["rejects"]["count"] == 0
    ver = rep["panels"]["verified"]
    assert ver["ok"] and ver["invalid"] == 0 and ver["count"] == len(F) == rep["panels"]["count"]
    assert rep["planar"]["relative_planarity"]["max"] <= 0.02
    assert rep["planar"]["surface_distance"]["max"] <= 0.05 * 1.5
    area = sum(f["panel_area"] for f in sh["per_face"])
    assert area == pytest.approx(sum(f["face_area"] for f in sh["per_face"]), rel=0.02)


def test_grid_patches_share_their_sides_exactly():
    """Neighbouring patches of the generator meet along one curve (the 1D interpolant of the
    height field on the grid line), and staggered columns add half cells at the ends."""
    ps = analytic.grid_patches(WAVE, 4, 3)
    assert len(ps) == 12 and len(analytic.grid_patches(WAVE, 4, 3, stagger=True)) == 14
    t = np.linspace(0.0, 1.0, 33)
    left, right = ps[0].bspline(), ps[3].bspline()  # columns 0 and 1, row 0: x = 30 shared
    a = evaluate(left, np.ones_like(t), t, 0)["S"]
    b = evaluate(right, np.zeros_like(t), t, 0)["S"]
    assert np.max(np.abs(a - b)) <= 1e-9
    below, above = ps[0].bspline(), ps[1].bspline()  # rows 0 and 1 of column 0: y = -4 shared
    a = evaluate(below, t, np.ones_like(t), 0)["S"]
    b = evaluate(above, t, np.zeros_like(t), 0)["S"]
    assert np.max(np.abs(a - b)) <= 1e-9


def test_meeting_boxes_is_every_pair_of_boxes_that_meet():
    """The sweep finds the pairs the all-pairs test finds, in its order (by i, then j)."""
    rng = np.random.default_rng(3)
    lo = rng.uniform(0.0, 10.0, (300, 3))
    hi = lo + rng.uniform(0.0, 3.0, (300, 3)) * np.array([1.0, 0.5, 2.0])
    lo[:20], hi[:20] = lo[20:40], hi[20:40]  # the same boxes twice: ties along every axis
    want = [(i, j) for i in range(300) for j in range(i + 1, 300)
            if np.all(lo[j] <= hi[i]) and np.all(hi[j] >= lo[i])]
    got = [tuple(int(x) for x in p) for p in meeting_boxes(lo, hi)]
    assert len(want) > 300
    assert got == want
    assert len(meeting_boxes(lo[:1], hi[:1])) == 0


@pytest.fixture(scope="module")
def staggered(tmp_path_factory):
    """A 6 x 4 brickwork grid (27 faces: every side between columns meets two faces)."""
    path = write_grid(tmp_path_factory.mktemp("stagger") / "s.step", 6, 4, stagger=True)
    return load_compound(path)


def test_closest_point_asks_few_faces_and_finds_what_asking_all_finds(staggered):
    """The cold closest point over the faces (its nearest sample's face, then the faces whose
    boxes come within 4 tol of the nearest foot) is the search over every face, in order,
    bit for bit: points on faces, on joins and corners, above and beside the shell."""
    cs = staggered
    rng = np.random.default_rng(5)
    lo, hi = cs.bbox
    P = [rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), (300, 3))]
    for f in cs.faces:
        for e in f.boundary_edges:
            P.append(e.points[::20] + 1e-3 * rng.standard_normal(e.points[::20].shape))
            P.append(e.points[::40])
    P = np.concatenate(P)
    got = cs.closest_point(P)
    n = len(P)
    best = (np.zeros((n, 3)), np.zeros((n, 3)), np.full(n, np.inf), np.ones(n, bool))
    for k, face in enumerate(cs.faces):  # every face asked of every point, in order
        cs._keep(np.arange(n), k, face.closest_point(P), best)
    assert np.array_equal(got.uv, best[0]) and np.array_equal(got.distance, best[2])
    assert np.array_equal(got.points, best[1])


def test_matching_from_the_memo_is_matching_from_scratch(staggered):
    """A second round of cuts matched with the memo of the first gives the joins, the partly
    met patches and the T-points that matching every side again gives."""
    cs = staggered
    outlines = _outlines(cs, 2.0, [])
    cuts = {r: ({0.0, 1.0}, {0.0, 1.0}) for r in outlines}
    memo, cache = {}, {}
    for _ in range(3):
        patches = _patches(outlines, cuts)
        sides = [_patch_sides(cs, pid, p, cache=cache) for pid, p in patches.items()]
        fresh = match_sides([_patch_sides(cs, pid, p) for pid, p in patches.items()], cs.tol)
        kept = match_sides(sides, cs.tol, memo)
        assert [(a.key, b.key, r) for a, b, r in kept[0]] == [(a.key, b.key, r) for a, b, r in fresh[0]]
        assert kept[1] == fresh[1]
        assert [(s.key, c) for s, c in kept[2]] == [(s.key, c) for s, c in fresh[2]]
        if not _add_cuts(cuts, kept[2], patches):
            break
    assert len(patches) > len(outlines) and len(memo) > 0


def test_ticker_speaks_only_every_so_often():
    said = []
    tick = Ticker(said.append, every=3600.0)
    tick("not yet")
    assert said == []
    tick = Ticker(said.append, every=0.0, indent="  ")
    tick("now")
    assert said == ["  now"]
    Ticker(None, every=0.0)("nobody listens")  # -q: no logger, nothing happens
