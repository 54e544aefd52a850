"""One meaning of exit 0 for every step-4 method, and best effort when a target is missed
(issue 32, items 4 and 5): within the tolerance *and* within the deviation limit, for DR and
ShapeUp as for the fast solver; a run that misses returns its flattest iterate within the
deviation, never one less flat than its start nor one farther off than the limit."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pqcad import api
from pqcad.cad import load_surface
from pqcad.mesh.io import read_obj, write_obj
from pqcad.mesh.metrics import relative_planarity
from pqcad.planarize import DEFAULT_DEVIATION, mean_edge, planarize
from pqcad.planarize.deviation import DeviationWatch

from conftest import FIX
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

WAVE = FIX / "wave_roof.step"


@pytest.fixture(scope="module")
def roof():
    """The wave roof and a 320-quad grid on it (3 m panels, max rp 1.9 %): DR and ShapeUp
    need more than 2.5 % of the edge off the surface to reach 1 %."""
    s = load_surface(WAVE)
    m = api.subdivide(api.topology(s, 3.0, 2, layout="grid"), s, levels=2)
    return s, m


def _cli(*args):
    return pqcad_run(*map(str, args))


@pytest.mark.parametrize("method", ["dr", "shapeup"])
def test_relaxation_over_the_deviation_limit_is_exit_3(tmp_path, roof, method):
    s, m = roof
    src = tmp_path / "sub.obj"
    write_obj(src, m.V, m.F, unit="m")
    out = tmp_path / "planar.obj"
    p = _cli("planarize", src, "--surface", WAVE, "--tolerance", "1%", "--method", method, "-o", out)
    assert p.returncode == 3, p.stdout + p.stderr
    assert "a vertex left the deviation" in p.stdout + p.stderr
    assert not out.exists()
    V, F = read_obj(tmp_path / "planar.NOT-REACHED.obj")[:2]
    limit = DEFAULT_DEVIATION * mean_edge(m.V, m.F)
    # best effort: flatter than the start, within the limit
    assert s.closest_point(V).distance.max() <= limit * (1 + 1e-6)
    assert relative_planarity(V, F).max() < relative_planarity(m.V, m.F).max()
    # the limit is what stops it: without one (1 m) DR reaches 1 %, far off the surface
    if method == "dr":
        p = _cli("planarize", src, "--surface", WAVE, "--tolerance", "1%", "--method", "dr", "--max-deviation", "1m",
                 "-o", out)
        assert p.returncode == 0, p.stdout + p.stderr
        V = read_obj(out)[0]
        assert relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
        assert s.closest_point(V).distance.max() > limit


@pytest.mark.parametrize("method,tol,limit", [("fast", 0.002, 0.002), ("dr", 0.01, None), ("shapeup", 0.01, None),
                                              ("dr", 0.01, 0.01)])
def test_a_missed_target_returns_the_flattest_iterate_within_the_deviation(roof, method, tol, limit):
    s, m = roof
    res = planarize(m.V, m.F, tol, method=method, surface=s, max_deviation=limit)
    lim = limit if limit is not None else DEFAULT_DEVIATION * mean_edge(m.V, m.F)
    assert not res.converged and res.deviation_reached and res.max_deviation == pytest.approx(lim)
    start = relative_planarity(m.V, m.F).max()
    got = relative_planarity(res.V, res.F).max()
    assert got <= start and s.closest_point(res.V).distance.max() <= lim * (1 + 1e-6)
    assert 0 <= res.returned_iteration <= res.iterations
    assert res.max_planarity == pytest.approx(got, rel=1e-9)


def test_deviation_watch_bounds_and_best(roof):
    """The watch projects only the vertices whose bound passes the limit, stops at the first
    iterate beyond it and keeps the flattest within it."""
    s, m = roof
    h = mean_edge(m.V, m.F)
    w = DeviationWatch(s, 0.01 * h, m.V, 1.0)
    uv = s.closest_point(m.V).uv
    nrm = s.normals(uv)
    assert w(m.V + 0.009 * h * nrm, 0.5, 1) and w.queries == 0  # the bound is within: no projection
    # slid along the surface by more than the limit: the bound passes it, the exact check not
    inner = np.flatnonzero(~s.closest_point(m.V).on_boundary)
    slid = m.V.copy()
    slid[inner] = s.points(uv[inner] + np.array([0.02, 0.0]) * np.ptp(uv, axis=0))
    assert np.linalg.norm(slid - m.V, axis=1)[inner].min() > 0.02 * h
    assert w(slid, 0.4, 2) and w.queries >= len(inner)
    assert w.best_iteration == 2 and w.best_value == 0.4
    assert not w(slid + 0.02 * h * nrm, 0.1, 3)  # beyond: stop, the best stays
    assert w.stopped == 3 and w.best_iteration == 2 and np.array_equal(w.best_V, slid)
    assert "stopped at iteration 3" in w.describe("max rp")


def test_panelize_dr_within_the_limit_or_exit_3(tmp_path):
    """``pqcad panelize --method dr``: exit 0 only within the tolerance and the deviation;
    report.json names the iterate the panels are made of."""
    out = tmp_path / "out"
    p = _cli("panelize", WAVE, "-o", out, "--panel-size", "6m", "--layout", "grid", "--method", "dr",
             "--split-quads", "0", "-q")
    rep = json.loads((out / "report.json").read_text())
    pl = rep["planarize"]
    dist = rep["planar"]["surface_distance"]["max"]
    assert p.returncode in (0, 3), p.stderr
    assert (p.returncode == 0) == (pl["planarity_reached"] and dist <= pl["max_deviation"] * (1 + 1e-6))
    assert dist <= pl["max_deviation"] * (1 + 1e-6) and math.isfinite(pl["max_deviation"])
    assert 0 <= pl["returned_iteration"] <= pl["iterations"]
