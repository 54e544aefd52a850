"""No fold, no collapse, and the max distance to the surface as part of the target (issue 11, item 2).

Folds are measured here independently of :mod:`pqcad.planarize.nofold`: the meshes are height fields
over the xy plane, so a quad is convex and unfolded iff the four corner cross products of
its projection to xy are positive. Every test also shows that the unguarded solver does
fold or collapse on the same input (the guard is what makes the difference).
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pqcad import mesh
from pqcad.mesh import metrics
from pqcad.geometry.analytic import _wave_f
from pqcad.planarize.nofold import FoldGuard
from pqcad.planarize.dr import relax
from pqcad.planarize.fast import FastOptions, planarize
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

ROOT = Path(__file__).resolve().parents[1]
WAVE = ROOT / "fixtures" / "wave_roof.step"


def grid_faces(nx, ny):
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    a = (j * (nx + 1) + i).ravel()
    return np.stack([a, a + 1, a + nx + 2, a + nx + 1], axis=1).astype(np.int64)


def xy_sines(V, F):
    """Signed corner sines (m, 4) of the quads projected to the xy plane."""
    P = V[F][:, :, :2]
    u = np.roll(P, -1, axis=1) - P
    w = np.roll(P, 1, axis=1) - P
    c = u[..., 0] * w[..., 1] - u[..., 1] * w[..., 0]
    return c / (np.linalg.norm(u, axis=2) * np.linalg.norm(w, axis=2))


def edge_ratio(V0, V, F):
    E = mesh.edges(F)
    return float((np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
                  / np.linalg.norm(V0[E[:, 0]] - V0[E[:, 1]], axis=1)).min())


def near_fold(n=10, seed=0):
    """A noisy wavy 10 x 10 grid with a column of thin quads (0.08 wide) and one nearly
    degenerate quad (a corner pushed to 1/5 of the way from its diagonal: sine 0.2)."""
    xs = np.arange(n + 1, dtype=float)
    xs[5:] -= 0.92
    X, Y = np.meshgrid(xs, np.arange(n + 1, dtype=float), indexing="xy")
    Z = 0.25 * np.sin(0.9 * X) * np.cos(0.7 * Y) + 0.02 * X * Y
    V = np.c_[X.ravel(), Y.ravel(), Z.ravel()]
    V[:, 2] += 0.05 * np.random.default_rng(seed).standard_normal(len(V))
    V[7 * (n + 1) + 7, :2] += (0.45, 0.45)
    F = grid_faces(n, n)
    fixed = np.zeros(len(V), bool)
    fixed[mesh.corner_vertices(V, F)] = True
    return V, F, fixed


def wavy_grid(nx=50, ny=20, angle=15.0):
    """1,000 quads on the wave roof's formula (120 m x 24 m), the grid turned by ``angle``
    against the principal directions (not conjugate: planar only by large changes)."""
    s, t = np.linspace(0, 120, nx + 1), np.linspace(-12, 12, ny + 1)
    S, T = np.meshgrid(s, t, indexing="xy")
    c, sn = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    x, y = 60 + c * (S - 60) - sn * T, sn * (S - 60) + c * T
    return np.c_[x.ravel(), y.ravel(), _wave_f(x, y).ravel()], grid_faces(nx, ny)


# ----------------------------------------------------------------------------- no fold
def test_near_fold_start_fast_solver_never_inverts_a_quad():
    V, F, fixed = near_fold()
    s0 = xy_sines(V, F)
    assert 0 < s0.min() < 0.25  # convex, one nearly degenerate corner
    off = planarize(V, F, 1e-3, kind="diagonal", fixed=fixed, max_iter=100,
                    options=FastOptions(guard=FoldGuard(enabled=False)))
    assert off.converged and xy_sines(off.V, F).min() < -0.3  # the unguarded solver folds
    assert min(e.min_corner_sine for e in off.history) < 0

    seen = []
    on = planarize(V, F, 1e-3, kind="diagonal", fixed=fixed, max_iter=100, progress=seen.append)
    assert len(seen) == on.iterations >= 5
    # every iterate: no corner sine below zero, no edge below 0.3 of its start length
    assert min(e.min_corner_sine for e in on.history) > 0
    assert min(e.min_edge_ratio for e in on.history) >= 0.3
    assert sum(e.halvings for e in on.history) > 0  # the line search back from a fold was used
    assert xy_sines(on.V, F).min() > 0 and edge_ratio(V, on.V, F) >= 0.3  # independent
    assert on.min_edge_ratio >= 0.3 and on.min_corner_sine > 0 and on.min_signed_area_ratio > 0
    # it cannot reach the target without folding, and says so
    assert not on.converged and not on.planarity_reached
    assert "planarity not reached" in on.reason
    assert metrics.diagonal_planarity(on.V, F)[0].max() < metrics.diagonal_planarity(V, F)[0].max()
    assert np.array_equal(on.V[fixed], V[fixed])


def test_near_fold_start_dr_never_inverts_a_quad():
    V, F, fixed = near_fold()
    off = relax(V, F, 1e-3, fixed=fixed, max_cycles=3000, guard=FoldGuard(enabled=False), continuity=False)
    assert off.converged and xy_sines(off.V, F).min() < -0.3  # the thesis's DR folds
    rows = []
    on = relax(V, F, 1e-3, fixed=fixed, max_cycles=3000, progress=rows.append, continuity=False)
    assert len(rows) == on.iterations == 3000
    assert min(r["min_corner_sine"] for r in rows) > 0  # every cycle
    assert min(r["min_edge_ratio"] for r in rows) >= 0.3
    assert sum(r["held"] for r in rows) > 0  # quads were held
    assert xy_sines(on.V, F).min() > 0 and edge_ratio(V, on.V, F) >= 0.3
    assert on.min_corner_sine > 0 and on.min_edge_ratio >= 0.3
    assert not on.converged and on.max_rp < 0.1  # held, not diverged


def test_wavy_grid_1000_quads_keeps_its_edges():
    V, F = wavy_grid()
    assert len(F) == 1000
    off = planarize(V, F, 1e-4, kind="diagonal", max_iter=100, options=FastOptions(guard=FoldGuard(enabled=False)))
    assert off.converged and edge_ratio(V, off.V, F) < 0.05  # the reported bug: an edge shrinks to ~0.01
    on = planarize(V, F, 1e-4, kind="diagonal", max_iter=100)
    assert edge_ratio(V, on.V, F) >= 0.3 and xy_sines(on.V, F).min() > 0
    assert on.min_edge_ratio == pytest.approx(edge_ratio(V, on.V, F), rel=1e-9)
    assert not on.converged and on.reason.endswith(
        f"planarity not reached ({on.max_planarity:.3g} > 0.0001)")
    # asked for: a lower floor lets edges shrink further, never below it
    low = planarize(V, F, 1e-4, kind="diagonal", max_iter=100,
                    options=FastOptions(guard=FoldGuard(min_edge_ratio=0.1)))
    assert edge_ratio(V, low.V, F) >= 0.1
    assert 0.1 <= min(e.min_edge_ratio for e in low.history) < 0.3


def test_guard_settings_are_checked():
    V, F = wavy_grid(6, 4)
    from pqcad.errors import InputError

    for bad in (FoldGuard(min_edge_ratio=1.5), FoldGuard(min_angle=0), FoldGuard(weight=-1)):
        with pytest.raises(InputError):
            planarize(V, F, 1e-3, options=FastOptions(guard=bad))


# ----------------------------------------------------------------------------- deviation
class Paraboloid:
    """z = a x^2 + b y^2 with the SurfaceControl protocol (closest by Newton in x, y)."""

    a, b = 0.5, 0.125

    def closest(self, P, state=None):
        a, b = self.a, self.b
        uv = P[:, :2].copy() if state is None else np.array(state)
        for _ in range(30):
            u, v = uv[:, 0], uv[:, 1]
            R = np.c_[u, v, a * u * u + b * v * v] - P
            Su, Sv = np.c_[np.ones_like(u), 0 * u, 2 * a * u], np.c_[0 * u, np.ones_like(u), 2 * b * v]
            gu, gv = (R * Su).sum(1), (R * Sv).sum(1)
            huu, hvv = (Su * Su).sum(1) + 2 * a * R[:, 2], (Sv * Sv).sum(1) + 2 * b * R[:, 2]
            huv = (Su * Sv).sum(1)
            det = huu * hvv - huv ** 2
            uv -= np.c_[(hvv * gu - huv * gv) / det, (huu * gv - huv * gu) / det]
        Q = np.c_[uv, a * uv[:, 0] ** 2 + b * uv[:, 1] ** 2]
        return Q, np.linalg.norm(P - Q, axis=1), uv

    def normals(self, uv):
        N = np.c_[-2 * self.a * uv[:, 0], -2 * self.b * uv[:, 1], np.ones(len(uv))]
        return N / np.linalg.norm(N, axis=1, keepdims=True)


def rotated_paraboloid_grid(n=12, angle=40.0):
    s = np.linspace(-2, 2, n + 1)
    S, T = np.meshgrid(s, s, indexing="xy")
    c, sn = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    x, y = c * S - sn * T, sn * S + c * T
    return np.c_[x.ravel(), y.ravel(), (Paraboloid.a * x * x + Paraboloid.b * y * y).ravel()], grid_faces(n, n)


def test_tight_planarity_only_off_the_surface_is_not_converged():
    # a grid turned 40 degrees on an elliptic paraboloid: planar quads to 1e-4 need the mesh
    # off the surface; with a deviation target a fifth of what that takes, the solver must say so
    V, F = rotated_paraboloid_grid()
    S = Paraboloid()
    h = float(np.mean(np.linalg.norm(V[mesh.edges(F)[:, 0]] - V[mesh.edges(F)[:, 1]], axis=1)))
    free = planarize(V, F, 1e-4, kind="diagonal", surface=S, max_iter=100, options=FastOptions(max_deviation=math.inf))
    assert free.converged
    d_free = S.closest(free.V)[1].max()
    assert d_free > 1e-4 * h  # planarity alone takes the mesh away from the surface
    tight = d_free / 5
    res = planarize(V, F, 1e-4, kind="diagonal", surface=S, max_iter=100, options=FastOptions(max_deviation=tight))
    d = S.closest(res.V)[1].max()  # independent distance
    pl = metrics.diagonal_planarity(res.V, F)[0].max()
    assert not res.converged and res.max_deviation == tight
    assert res.planarity_reached == (pl <= 1e-4) and res.deviation_reached == (d <= tight * (1 + 1e-6))
    assert not (res.planarity_reached and res.deviation_reached)
    if not res.planarity_reached:
        assert "planarity not reached" in res.reason
    if not res.deviation_reached:
        assert f"max distance to the surface {d:.3g} > {tight:.3g}" in res.reason
    # the default target (2.5 % of the mean edge) is met together with the planarity
    ok = planarize(V, F, 1e-4, kind="diagonal", surface=S, max_iter=100)
    assert ok.max_deviation == pytest.approx(0.025 * h)
    assert ok.converged and S.closest(ok.V)[1].max() <= ok.max_deviation


def test_planarize_wrapper_reports_deviation_for_dr():
    import pqcad.cad  # noqa: F401  (the kernel: an import error fails the test)
    from pqcad import api
    from pqcad.cad import load_surface
    from pqcad.planarize import planarize as planarize_any

    s = load_surface(WAVE)
    m = api.subdivide(api.topology(s, 6.0, 1), s, levels=1)
    res = planarize_any(m.V, m.F, 0.002, method="dr", surface=s, max_deviation=1e-6, max_iter=3000)
    # the limit stops DR at its first cycle beyond it: the start (on the surface) is returned
    assert res.max_deviation == 1e-6 and not res.converged and not res.planarity_reached
    assert res.deviation_reached and s.closest_point(res.V).distance.max() <= 1e-6
    assert "a vertex left the deviation" in res.reason and res.iterations < 3000
    assert res.min_edge_ratio >= 0.3 and res.min_corner_sine > 0


def _obj(path, V, F):
    from pqcad.mesh.io import write_obj

    write_obj(path, V, F, header=["test mesh, unit m"])


@pytest.mark.skipif(not WAVE.exists(), reason=f"{WAVE} absent")
def test_cli_planarize_exits_3_when_the_deviation_is_missed(tmp_path):
    from pqcad import cad
    S = cad.load_surface(WAVE)
    u0, u1, v0, v1 = S.bounds
    U, W = np.meshgrid(np.linspace(u0, u1, 25), np.linspace(v0, v1, 9), indexing="xy")
    V = S.points(np.c_[U.ravel(), W.ravel()])
    F = grid_faces(24, 8)
    _obj(tmp_path / "m.obj", V, F)

    def run(*extra):
        return pqcad_run("planarize", str(tmp_path / "m.obj"),
                               "--surface", str(WAVE), "--tolerance", "0.05%", "-o", str(tmp_path / "p.obj"),
                               "-q", *extra)

    p = run("--max-deviation", "0.1mm")  # 0.002 % of the 5 m panels: planarity needs more
    assert p.returncode == 3, p.stdout + p.stderr
    assert "NOT reached" in p.stdout
    from pqcad.mesh.io import read_obj

    Vn, Fn = read_obj(tmp_path / "p.NOT-REACHED.obj")
    d, rp = S.closest_point(Vn).distance.max(), metrics.relative_planarity(Vn, Fn).max()
    assert d > 1e-4 or rp > 5e-4  # a target was missed, and the line says which
    assert ("planarity not reached" in p.stdout) == (rp > 5e-4)
    assert ("max distance to the surface" in p.stdout) == (d > 1e-4 * (1 + 1e-6))
    p = run("--max-deviation", "5%")
    assert p.returncode == 0, p.stdout + p.stderr
    Vp, Fp = read_obj(tmp_path / "p.obj")
    E = mesh.edges(F)
    h = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    assert S.closest_point(Vp).distance.max() <= 0.05 * h
    assert metrics.relative_planarity(Vp, Fp).max() <= 5e-4 * (1 + 1e-9)
    p = run("--max-deviation=-2cm")
    assert p.returncode == 2 and "--max-deviation must be positive" in p.stderr


@pytest.mark.skipif(not WAVE.exists(), reason=f"{WAVE} absent")
@pytest.mark.slow
def test_panelize_max_deviation_counts_as_not_reached(tmp_path):
    def run(out, *extra):
        p = pqcad_run("panelize", "-o", str(out), "--panel-size", "6m",
                            "--levels", "1", "--tolerance", "0.2%", "-q", *extra)
        return p, json.loads((out / "report.json").read_text())

    p, rep = run(tmp_path / "default")  # default: 2.5 % of the mean edge (about the panel size)
    assert p.returncode == 0, p.stderr
    pl = rep["planarize"]
    assert pl["converged"] and pl["deviation_reached"] and 0.02 * 6 < pl["max_deviation"] < 0.03 * 6
    assert rep["planar"]["surface_distance"]["max"] <= pl["max_deviation"]
    # quads only: splitting the warped ones reaches 0.2 % within 0.05 mm (8 of 80 split)
    p, rep = run(tmp_path / "tight", "--max-deviation", "0.05mm", "--split-quads", "0")
    assert p.returncode == 3, p.stderr
    assert rep["status"] == "tolerance not reached" and rep["planarize"]["max_deviation"] == pytest.approx(5e-5)
    assert rep["planar"]["surface_distance"]["max"] <= 5e-5 or "max distance" in rep["planarize"]["reason"]
    assert (tmp_path / "tight" / "NOT-REACHED.txt").exists()


def test_a_straight_corner_may_bend_a_little_inwards():
    """A quad with a vertex on a straight side (a boundary cell's): the guard lets that corner
    turn a few degrees reflex (a slight dart, still a simple polygon), not 15 degrees; a
    corner that starts convex may not turn reflex at all."""
    from pqcad.planarize.nofold import STRAIGHT_SLACK_DEG, FoldGuard, Guard

    X0 = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 1.5, 0], [3, 0, 0], [3, 1.5, 0]])
    Fq = np.array([[0, 1, 2, 3], [2, 4, 5, 3]])  # vertex 1 straight (180 deg) in quad 0
    E = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [2, 4], [4, 5], [5, 3]])
    g = Guard(X0, Fq, E, FoldGuard())

    def bent(deg, vertex=1, toward=(0.0, 1.0)):
        X = X0.copy()
        X[vertex, :2] += np.tan(np.radians(deg)) * 1.0 * np.array(toward)  # both sides 1 long
        return X

    assert not g.violations(bent(0.25 * STRAIGHT_SLACK_DEG))[0].any()  # inwards: reflex by half the slack
    assert g.violations(bent(15.0))[0][0]
    assert not g.violations(bent(-20.0))[0].any()  # outwards: convex, fine
    # the convex corner at vertex 2 of quad 1 (90 deg) may not go reflex
    X = X0.copy()
    X[2, 0] = 3.6
    assert g.violations(X)[0][1]
