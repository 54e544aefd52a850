"""Tests of pqcad.planarize.fast (guided-projection planarisation on the design surface).

Every planarity claim is checked with pqcad.mesh.metrics (not with the solver's own numbers),
every surface distance with an independent closest-point query.

Benchmark (not part of the suite): ``python tests/test_planarize_fast.py --bench`` times
10,000- and 100,000-face noisy paraboloid grids to diagonal planarity 1e-3.
"""
import math
from pathlib import Path
import time

import numpy as np
import pytest

from pqcad import mesh
from pqcad.mesh import metrics
from pqcad.errors import InputError, MeshError
from pqcad.planarize.fast import FastResult, HistoryEntry, planarize

from pqcad import thesis_meshes as tm

WAVE = str(Path(__file__).resolve().parents[1] / "fixtures" / "wave_roof.step")


# ----------------------------------------------------------------------------- helpers
def grid_faces(nx, ny):
    """Faces of an nx x ny grid, vertex (i, j) at j*(nx+1)+i, CCW seen from +z."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    a = (j * (nx + 1) + i).ravel()
    return np.stack([a, a + 1, a + nx + 2, a + nx + 1], axis=1).astype(np.int64)


class ParaboloidProjector:
    """Analytic surface z = a x^2 + b y^2 with the protocol of SurfaceControl (+ normals):
    closest points by Newton's method in (x, y), state = the (x, y) of the foot points."""

    def __init__(self, a=0.5, b=0.25):
        self.a, self.b = a, b

    def _S(self, u, v):
        return np.stack([u, v, self.a * u * u + self.b * v * v], axis=-1)

    def closest(self, P, state=None):
        P = np.asarray(P, float)
        uv = P[:, :2].copy() if state is None or len(state) != len(P) else np.array(state, float)
        a, b = self.a, self.b
        for _ in range(20):
            u, v = uv[:, 0], uv[:, 1]
            R = self._S(u, v) - P
            Su = np.stack([np.ones_like(u), np.zeros_like(u), 2 * a * u], -1)
            Sv = np.stack([np.zeros_like(u), np.ones_like(u), 2 * b * v], -1)
            gu, gv = (R * Su).sum(1), (R * Sv).sum(1)
            huu = (Su * Su).sum(1) + 2 * a * R[:, 2]
            hvv = (Sv * Sv).sum(1) + 2 * b * R[:, 2]
            huv = (Su * Sv).sum(1)
            det = huu * hvv - huv * huv
            du, dv = (hvv * gu - huv * gv) / det, (huu * gv - huv * gu) / det
            uv -= np.stack([du, dv], 1)
            if max(np.abs(du).max(), np.abs(dv).max()) < 1e-14:
                break
        Q = self._S(uv[:, 0], uv[:, 1])
        return Q, np.linalg.norm(P - Q, axis=1), uv

    def normals(self, uv):
        uv = np.asarray(uv, float)
        N = np.stack([-2 * self.a * uv[:, 0], -2 * self.b * uv[:, 1], np.ones(len(uv))], -1)
        return N / np.linalg.norm(N, axis=1, keepdims=True)


class SphereProjector:
    """Sphere of radius R about c; state unused (None)."""

    def __init__(self, R=10.0, c=(0.0, 0.0, 0.0)):
        self.R, self.c = float(R), np.asarray(c, float)

    def closest(self, P, state=None):
        D = np.asarray(P, float) - self.c
        L = np.linalg.norm(D, axis=1)
        Q = self.c + D * (self.R / L)[:, None]
        return Q, np.abs(L - self.R), (Q - self.c) / self.R

    def normals(self, state):
        return np.asarray(state, float)


def noisy_paraboloid(nx, ny, noise=0.05, angle=0.0, a=0.5, b=0.25, seed=0):
    """nx x ny quads over [-1, 1] x [-ny/nx, ny/nx], rotated by ``angle`` degrees, lifted onto
    z = a x^2 + b y^2 (an exact PQ mesh for angle 0: a translation net), then moved along z
    by ``noise`` x spacing x standard normal (fixed seed)."""
    s = np.linspace(-1, 1, nx + 1)
    t = np.linspace(-1, 1, ny + 1) * (ny / nx)
    S, T = np.meshgrid(s, t, indexing="xy")
    c, sn = math.cos(math.radians(angle)), math.sin(math.radians(angle))
    x, y = c * S - sn * T, sn * S + c * T
    V = np.stack([x.ravel(), y.ravel(), (a * x * x + b * y * y).ravel()], axis=1)
    V[:, 2] += noise * (2.0 / nx) * np.random.default_rng(seed).standard_normal(len(V))
    return V, grid_faces(nx, ny)


def mesh_mean_edge(V, F):
    E = mesh.edges(F)
    return float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())


def rp_max(V, F):
    return float(metrics.relative_planarity(V, F).max())


def thesis_cases():
    return {"2x2": tm.mesh_2x2, "5x5": tm.mesh_5x5, "cube": tm.twisted_cube,
            "paraboloid": tm.paraboloid_translation, "ellipsoid": tm.ellipsoid_drape}


def tangent_sines(V, F):
    """Signed corner sines (m, 4) of quads in the plane of the mean of their corners'
    vertex normals (area-weighted), written independently of pqcad.planarize.nofold."""
    P = V[F]
    A = np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])
    VN = np.zeros_like(V)
    for k in range(4):
        np.add.at(VN, F[:, k], A)
    VN /= np.linalg.norm(VN, axis=1, keepdims=True)
    N = VN[F].sum(axis=1)
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    out = np.empty((len(F), 4))
    for k in range(4):
        u, w = P[:, (k + 1) % 4] - P[:, k], P[:, (k - 1) % 4] - P[:, k]
        out[:, k] = np.einsum("ij,ij->i", np.cross(u, w), N) / (
            np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
    return out


def edge_ratio(V0, V, F):
    E = mesh.edges(F)
    return float((np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
                  / np.linalg.norm(V0[E[:, 0]] - V0[E[:, 1]], axis=1)).min())


# ----------------------------------------------------------------------------- thesis meshes
@pytest.mark.parametrize("name", [k for k in thesis_cases() if k not in ("5x5", "ellipsoid")])
def test_thesis_meshes_reach_planar_with_fixed_vertices_unmoved(name):
    V, F, fixed = thesis_cases()[name]()
    assert rp_max(V, F) > 1e-2  # really non-planar at the start
    res = planarize(V, F, 1e-3, fixed=fixed, max_iter=100)
    assert isinstance(res, FastResult)
    assert res.converged and res.reason == "target reached", res
    assert rp_max(res.V, F) <= 1e-3
    assert res.max_planarity == pytest.approx(rp_max(res.V, F))
    assert np.array_equal(res.V[fixed], V[fixed])  # hard: bit for bit
    assert np.all(np.isfinite(res.V))
    # the solver really moved the free vertices, and not absurdly far
    disp = np.linalg.norm(res.V - V, axis=1)
    E = mesh.edges(F)
    h = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean()
    assert 0 < disp.max() < 2.0 * h
    assert tangent_sines(res.V, F).min() > 0 and edge_ratio(V, res.V, F) >= 0.3


@pytest.mark.parametrize("name", ["5x5", "ellipsoid"])
def test_thesis_meshes_that_only_fold_to_the_target_are_held(name):
    # on the Gauss-Newton path alone (no projection sweeps) the 5x5 grid (free vertices) and
    # the ellipsoid drape reach rp 0.1 % only by folding quads: without the guard the solver
    # does just that; with it they stay convex and the result says the planarity was not reached
    from pqcad.planarize.fast import FastOptions, FoldGuard

    V, F, fixed = thesis_cases()[name]()
    off = planarize(V, F, 1e-3, fixed=fixed, max_iter=100, options=FastOptions(guard=FoldGuard(enabled=False), sweeps=0))
    assert off.converged and rp_max(off.V, F) <= 1e-3
    assert tangent_sines(off.V, F).min() < 0  # folded
    on = planarize(V, F, 1e-3, fixed=fixed, max_iter=100, sweeps=0)
    assert not on.converged and not on.planarity_reached and rp_max(on.V, F) > 1e-3
    assert "planarity not reached" in on.reason and on.stop in ("stagnation", "max_iter")
    assert tangent_sines(on.V, F).min() > 0 and edge_ratio(V, on.V, F) >= 0.3
    assert rp_max(on.V, F) <= rp_max(V, F)  # never worse than the input (the best iterate)
    assert min(e.min_corner_sine for e in on.history) > 0
    assert np.array_equal(on.V[fixed], V[fixed])


def test_projection_sweeps_flatten_the_5x5_grid_without_folding():
    # the sweeps (closing each quad's diagonal gap, averaged) start the Gauss-Newton steps
    # near a convex planar mesh the steps alone do not find (they fold, or stall at rp 81 %)
    V, F, fixed = thesis_cases()["5x5"]()
    res = planarize(V, F, 1e-3, fixed=fixed, max_iter=100)
    assert res.converged and rp_max(res.V, F) <= 1e-3
    assert tangent_sines(res.V, F).min() > 0 and edge_ratio(V, res.V, F) >= 0.3
    assert np.array_equal(res.V[fixed], V[fixed])
    assert any("projection sweep" in n for n in res.notes)
    alone = planarize(V, F, 1e-3, fixed=fixed, max_iter=100, sweeps=0)
    assert not alone.converged


def _volume(V, F):
    """Signed volume of a closed, outward-oriented quad mesh (fan triangles)."""
    T = mesh.triangulate(F)
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_twisted_cube_stays_closed():
    V, F, fixed = thesis_cases()["cube"]()
    assert len(mesh.boundary_edges(F)) == 0
    res = planarize(V, F, 1e-4, fixed=fixed)
    assert res.converged and rp_max(res.V, F) <= 1e-4
    W = res.V
    # still a closed hexahedron: 8 distinct corners, no collapsed edge or face, outward
    # orientation kept (positive volume close to the start), every face convex-ish planar
    E = mesh.edges(F)
    L0 = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    L = np.linalg.norm(W[E[:, 0]] - W[E[:, 1]], axis=1)
    assert L.min() > 0.5 * L0.min()
    assert metrics.face_areas(W, F).min() > 0.5 * metrics.face_areas(V, F).min()
    vol0, vol = _volume(V, F), _volume(W, F)
    assert vol0 > 0 and 0.7 * vol0 < vol < 1.3 * vol0
    N = mesh.face_normals(W, F)
    C = mesh.face_centroids(W, F) - W.mean(axis=0)
    assert np.all(np.einsum("ij,ij->i", N, C) > 0)  # every face still faces outwards
    assert len(mesh.boundary_edges(F)) == 0


# ----------------------------------------------------------------------------- wave roof
@pytest.fixture(scope="module")
def wave():
    from pqcad import cad
    from pqcad.subdivision.surface_controls import BoundaryControl, SurfaceControl

    S = cad.load_surface(WAVE)
    if not callable(getattr(SurfaceControl, "normals", None)):  # pragma: no cover
        class SurfaceControl(SurfaceControl):  # noqa: F811
            def normals(self, uv):
                return self.surface.normals(uv)
    u0, u1, v0, v1 = S.bounds
    nu, nv = 70, 33
    U, W = np.meshgrid(np.linspace(u0, u1, nu + 1), np.linspace(v0, v1, nv + 1), indexing="xy")
    V = S.points(np.c_[U.ravel(), W.ravel()])
    F = grid_faces(nu, nv)
    runs = {}

    def run(tol, with_surface=True, **kw):
        key = (tol, with_surface, tuple(sorted(kw.items())))
        if key not in runs:
            extra = dict(surface=SurfaceControl(S), boundary=BoundaryControl(S)) if with_surface else {}
            runs[key] = planarize(V, F, tol, kind="relative", max_iter=60, **extra, **kw)
        return runs[key]

    return S, V, F, run


def test_wave_roof_mesh_is_the_subdivided_looking_grid(wave):
    S, V, F, _ = wave
    assert F.shape == (2310, 4) and V.shape == (71 * 34, 3)
    assert S.closest_point(V).distance.max() < 1e-9  # sampled on the surface, unperturbed
    assert 1e-3 < rp_max(V, F) < 1e-2  # between the two targets


def test_wave_roof_one_percent_is_met_on_the_surface(wave):
    S, V, F, run = wave
    res = run(1e-2)
    assert res.converged and rp_max(res.V, F) <= 1e-2
    assert S.closest_point(res.V).distance.max() < 3e-3  # metres: below a few mm
    assert res.history[0].planarity == pytest.approx(rp_max(V, F))


def test_wave_roof_tenth_of_a_percent_stays_within_millimetres(wave):
    S, V, F, run = wave
    res = run(1e-3)
    assert res.converged, res
    assert rp_max(res.V, F) <= 1e-3
    d = S.closest_point(res.V).distance  # independent of the solver's own foot points
    # metres: measured 13.7 mm with the no-fold guard (6.4 mm without it, by shrinking one
    # edge to 0.2 of its length); the deviation target is 2.5 % of the mean edge (31 mm)
    assert d.max() < 2e-2 and d.max() <= res.max_deviation
    assert res.max_deviation == pytest.approx(0.025 * mesh_mean_edge(V, F))
    assert res.deviation_reached and res.planarity_reached
    assert edge_ratio(V, res.V, F) >= 0.3 and tangent_sines(res.V, F).min() > 0
    assert np.median(d) < 3e-3  # measured 2.0 mm with the guard
    assert res.max_surface_distance == pytest.approx(d.max(), rel=1e-3, abs=1e-6)
    # boundary vertices stay on the boundary curves (they may slide along them)
    b = mesh.boundary_vertices(F)
    _, _, db = S.closest_boundary_point(res.V[b])
    assert db.max() < 1e-2
    # history: input first, then one entry per iteration with growing wall time
    assert len(res.history) == res.iterations + 1
    assert all(isinstance(e, HistoryEntry) for e in res.history)
    assert np.all(np.diff([e.seconds for e in res.history]) >= 0)
    assert res.history[-1].planarity == pytest.approx(res.max_planarity)


def test_wave_roof_without_the_surface_term_drifts_more(wave):
    S, V, F, run = wave
    on = run(1e-3)
    off = run(1e-3, with_surface=False)  # reference: the input mesh's tangent planes
    free = run(1e-3, with_surface=False, closeness=0.0)  # no closeness at all
    for res in (off, free):
        assert res.converged and rp_max(res.V, F) <= 1e-3
        assert math.isnan(res.max_surface_distance) and res.surface_distance is None
    d_on = S.closest_point(on.V).distance.max()
    d_off = S.closest_point(off.V).distance.max()
    d_free = S.closest_point(free.V).distance.max()
    assert d_off > 5 * d_on and d_free > 5 * d_on  # measured ~5 mm vs ~200 mm


# ----------------------------------------------------------------------------- synthetic
def test_noisy_paraboloid_10000_faces_within_15_iterations():
    V, F = noisy_paraboloid(100, 100)
    assert len(F) == 10000 and metrics.diagonal_planarity(V, F)[0].max() > 0.05
    res = planarize(V, F, 1e-3, kind="diagonal", max_iter=15)
    assert res.converged and metrics.diagonal_planarity(res.V, F)[0].max() <= 1e-3


def test_noisy_paraboloid_with_its_surface_returns_to_it():
    # an axis-aligned grid on z = x^2/2 + y^2/4 is a translation net (exactly planar): the
    # surface term removes the noise, and the mesh ends on the surface
    V, F = noisy_paraboloid(40, 30, noise=0.05)
    surf = ParaboloidProjector()
    res = planarize(V, F, 1e-3, kind="diagonal", surface=surf)
    assert res.converged
    assert metrics.diagonal_planarity(res.V, F)[0].max() <= 1e-3
    _, d, _ = surf.closest(res.V)
    assert d.max() < 1e-4 * 2 / 40 * 100  # far below the noise (5 % of the spacing)
    assert res.max_surface_distance == pytest.approx(d.max(), rel=1e-6, abs=1e-12)


def test_rotated_grid_on_paraboloid_slides_and_stays_close():
    # rotated by 30 degrees the grid is not conjugate: planarity needs real work
    V, F = noisy_paraboloid(40, 40, noise=0.0, angle=30.0)
    assert metrics.diagonal_planarity(V, F)[0].max() > 3e-3
    surf = ParaboloidProjector()
    res = planarize(V, F, 1e-3, kind="diagonal", surface=surf, max_iter=60)
    assert res.converged and metrics.diagonal_planarity(res.V, F)[0].max() <= 1e-3
    _, d, _ = surf.closest(res.V)
    assert d.max() < 0.1 * (2.0 / 40)  # within a tenth of the spacing


def test_sphere_stand_in_and_absolute_kind():
    # a lat-long-like grid on a sphere: quads of a "longitude x latitude" net are planar
    # only as trapezoids; a rotated grid is not. absolute target in model units
    R = 10.0
    s = np.linspace(-0.5, 0.5, 13)
    S, T = np.meshgrid(s, s, indexing="xy")
    x, y = 0.8 * S - 0.6 * T, 0.6 * S + 0.8 * T
    P = np.stack([R * x, R * y, np.full(x.shape, R)], -1).reshape(-1, 3)
    sph = SphereProjector(R)
    V, _, _ = sph.closest(P)
    F = grid_faces(12, 12)
    ap0 = metrics.absolute_planarity(V, F).max()
    res = planarize(V, F, 1e-4, kind="absolute", surface=sph)
    assert ap0 > 1e-3 and res.converged
    assert metrics.absolute_planarity(res.V, F).max() <= 1e-4
    assert sph.closest(res.V)[1].max() < 0.02  # model units (edge ~0.8)


def test_surface_without_normals_falls_back():
    class NoNormals:
        def __init__(self):
            self.p = ParaboloidProjector()

        def closest(self, P, state=None):
            return self.p.closest(P, state)

    V, F = noisy_paraboloid(20, 20, noise=0.05)
    res = planarize(V, F, 1e-3, kind="diagonal", surface=NoNormals())
    assert res.converged and metrics.diagonal_planarity(res.V, F)[0].max() <= 1e-3


# ----------------------------------------------------------------------------- options
def test_non_quads_are_skipped_and_reported():
    V, F4 = noisy_paraboloid(6, 6, noise=0.2)
    faces = [list(f) for f in F4]
    a, b, c, d = faces.pop(14)
    faces += [[a, b, c], [a, c, d]]
    F = mesh.pad_faces(faces)
    res = planarize(V, F, 1e-3)
    assert res.converged
    assert list(res.skipped_faces) == [len(F) - 2, len(F) - 1]
    assert res.notes and "non-quad" in res.notes[0]
    q = mesh.face_sizes(F) == 4
    assert rp_max(res.V, F[q, :4]) <= 1e-3
    assert np.all(np.isnan(res.planarity[~q])) and np.all(res.planarity[q] <= 1e-3)


def test_point_control_pulls_a_vertex():
    from pqcad.subdivision.controls import PointControl

    V, F = noisy_paraboloid(8, 8, noise=0.1)
    target = V[40] + np.array([0.0, 0.0, 0.05])
    ctrl = PointControl([target], range=0.1, weight=1.0)  # only vertex 40 is in range
    res = planarize(V, F, 1e-3, controls=[ctrl], control_weight=100.0)
    assert res.converged and rp_max(res.V, F) <= 1e-3
    free = planarize(V, F, 1e-3)
    assert np.linalg.norm(res.V[40] - target) < 0.5 * np.linalg.norm(free.V[40] - target)


def test_progress_callback_and_max_iter():
    V, F = noisy_paraboloid(10, 10, noise=0.3)
    seen = []
    res = planarize(V, F, 1e-6, progress=lambda e: seen.append(e) or len(seen) < 2)
    assert res.stop == "stopped by progress" and res.iterations == 2 and len(seen) == 2
    assert res.reason.startswith("stopped by progress: planarity not reached")
    assert not res.converged
    res = planarize(V, F, 1e-12, max_iter=1)
    assert res.stop == "max_iter" and res.iterations == 1 and not res.converged
    assert res.reason.startswith("max_iter: planarity not reached")


def test_deterministic():
    V, F = noisy_paraboloid(30, 20, noise=0.1, angle=20.0)
    surf = ParaboloidProjector()
    a = planarize(V, F, 1e-3, kind="diagonal", surface=surf)
    b = planarize(V, F, 1e-3, kind="diagonal", surface=surf)
    assert np.array_equal(a.V, b.V)
    assert [e[:3] for e in a.history] == [e[:3] for e in b.history]
    assert a.iterations == b.iterations and a.reason == b.reason


def test_already_planar_input_is_returned_unchanged():
    V, F = noisy_paraboloid(5, 5, noise=0.0)
    res = planarize(V, F, 1e-6)
    assert res.converged and res.iterations == 0
    assert np.array_equal(res.V, V)


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("tol", [0, -1e-3, float("nan"), float("inf"), "1%", None])
def test_bad_tolerance(tol):
    V, F = noisy_paraboloid(3, 3)
    with pytest.raises(InputError, match="tolerance"):
        planarize(V, F, tol)


def test_bad_inputs_have_clear_messages():
    V, F = noisy_paraboloid(3, 3)
    with pytest.raises(InputError, match="unknown planarity kind 'planar'"):
        planarize(V, F, 1e-3, kind="planar")
    W = V.copy()
    W[5, 1] = np.nan
    with pytest.raises(MeshError, match="non-finite"):
        planarize(W, F, 1e-3)
    with pytest.raises(InputError, match="all 16 vertices are fixed"):
        planarize(V, F, 1e-3, fixed=np.ones(len(V), bool))
    with pytest.raises(InputError, match="all 16 vertices are fixed"):
        planarize(V, F, 1e-3, fixed=np.arange(16))
    with pytest.raises(InputError, match="out of range"):
        planarize(V, F, 1e-3, fixed=[0, 99])
    with pytest.raises(InputError, match="one entry per vertex"):
        planarize(V, F, 1e-3, fixed=np.zeros(3, bool))
    T = np.array([[0, 1, 5], [0, 5, 4]])
    with pytest.raises(InputError, match="no quad face"):
        planarize(V, T, 1e-3)
    with pytest.raises(InputError, match="fairness"):
        planarize(V, F, 1e-3, fairness=-1)
    with pytest.raises(InputError, match="closeness"):
        planarize(V, F, 1e-3, closeness=float("nan"))
    with pytest.raises(InputError, match="max_iter"):
        planarize(V, F, 1e-3, max_iter=0)
    with pytest.raises(InputError, match="closest"):
        planarize(V, F, 1e-3, surface=object())
    with pytest.raises(MeshError, match="out of range"):
        planarize(V, np.array([[0, 1, 99, 4]]), 1e-3)


# ----------------------------------------------------------------------------- benchmark
def bench(sizes=(100, 316), noise=0.05):  # pragma: no cover - run by hand, not by pytest
    """Time noisy paraboloid grids (``n x n`` quads) to diagonal planarity 1e-3."""
    for n in sizes:
        V, F = noisy_paraboloid(n, n, noise=noise)
        for label, surf, angle in (("no surface", None, 0.0), ("paraboloid surface", ParaboloidProjector(), 0.0),
                                   ("surface, grid rotated 30 deg", ParaboloidProjector(), 30.0)):
            if angle:
                V, F = noisy_paraboloid(n, n, noise=noise, angle=angle)
            t = time.perf_counter()
            res = planarize(V, F, 1e-3, kind="diagonal", surface=surf, max_iter=60)
            sec = time.perf_counter() - t
            dp = metrics.diagonal_planarity(res.V, F)[0].max()
            print(f"{len(F):7d} faces, {label:30s}: {res.reason:15s} {res.iterations:3d} iterations "
                  f"{sec:7.2f} s  max diag planarity {dp:.2e}  max surface distance "
                  f"{res.max_surface_distance:.2e}", flush=True)


if __name__ == "__main__":  # pragma: no cover
    import sys

    if "--bench" in sys.argv:
        bench()
    else:
        sys.exit(pytest.main([__file__, "-q"]))


@pytest.mark.slow
def test_a_start_beyond_the_deviation_is_not_left_farther_off():
    """OptiWISE's largest face at 1.5 m, the iso-grid at the panels: its cut cells, snapped to
    the trims, start beyond the solver's deviation (2.5 % of the mean edge) and the target
    is out of reach. The iterate returned is the flattest no farther off than the start
    (here the start itself), not a flatter one five times farther (0.22 m against 0.044 m:
    rp 4.8 %, the old rule's choice)."""
    import pqcad
    from pqcad import topology as topo
    from pqcad.planarize import planarize

    s = pqcad.load(Path(__file__).resolve().parents[1] / "fixtures" / "real" / "neumannkelvin_optiwise_hull.step")
    V, F, _ = topo.iso_grid_layout(s, 1.5, 0)
    d0 = s.closest_point(V).distance.max()
    res = planarize(V, F, 0.01, surface=s)
    assert not res.converged and d0 > res.max_deviation
    assert s.closest_point(res.V).distance.max() <= d0 * (1 + 1e-6)
    assert res.max_planarity <= metrics.relative_planarity(V, F).max() * (1 + 1e-9)


def test_block_inverse_of_a_singular_fixed_vertex_is_zero_not_nan():
    """The solver's vertex-block inverses: a free vertex's block inverted exactly, a fixed
    vertex whose block is singular (no equation of its own) zero, not ``0 * inf`` = NaN
    (which poisoned the preconditioner on the OptiWISE hull at 4 m)."""
    from pqcad.planarize.fast import _free_inv3

    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    K = np.stack([A @ A.T + np.eye(3), np.zeros((3, 3)), A @ A.T + np.eye(3)])
    B = _free_inv3(K, np.array([1.0, 0.0, 0.0]))
    assert np.all(np.isfinite(B))
    assert np.allclose(B[0] @ K[0], np.eye(3), atol=1e-12)
    assert np.all(B[1] == 0.0) and np.all(B[2] == 0.0)
