"""Tests of pqcad.subdivision.catmull_clark: Catmull-Clark rules checked against hand computations."""
import itertools

import numpy as np
import pytest

from pqcad import mesh
from pqcad.subdivision import catmull_clark as sd
from pqcad.subdivision.controls import PlaneControl, PointControl
from pqcad.errors import InputError, MeshError
from conftest import cube, mixed  # noqa: E402,F401  (shared test meshes)


# ----------------------------------------------------------------------------- fixtures
def grid(nx, ny, z=None):
    """(nx x ny)-face unit grid, vertex (i, j) at index j*(nx+1)+i, CCW seen from +z."""
    X, Y = np.meshgrid(np.arange(nx + 1.0), np.arange(ny + 1.0), indexing="xy")
    V = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    if z is not None:
        V[:, 2] = z(V[:, 0], V[:, 1])
    idx = lambda i, j: j * (nx + 1) + i
    F = np.array([[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)]
                  for j in range(ny) for i in range(nx)], dtype=np.int64)
    return V, F




def star(k, seed=0):
    """Disc of k quads around centre vertex 0 (interior vertex of valence k), noisy z."""
    rng = np.random.default_rng(seed)
    ang = 2 * np.pi * np.arange(k) / k
    r = np.c_[np.cos(ang), np.sin(ang), np.zeros(k)]              # spokes 1..k
    s = np.c_[1.6 * np.cos(ang + np.pi / k), 1.6 * np.sin(ang + np.pi / k), np.zeros(k)]
    V = np.vstack([[0, 0, 0], r, s]) + rng.normal(scale=0.1, size=(2 * k + 1, 3))
    F = np.array([[0, 1 + i, 1 + k + i, 1 + (i + 1) % k] for i in range(k)])
    return V, F


def bump_grid(seed=1):
    """4x4 grid with a bump in the middle and a wavy (non-planar) boundary."""
    rng = np.random.default_rng(seed)
    V, F = grid(4, 4)
    V[12, 2] = 1.0                      # centre bump
    b = mesh.boundary_vertices(F)
    V[b, 2] += rng.normal(scale=0.2, size=len(b))
    return V, F


def point_segment_distance(P, A, B):
    D = B - A
    t = np.clip(((P - A) @ D) / (D @ D), 0, 1)
    return np.linalg.norm(P - (A + t * D))


def dist_to_polyline(p, loop_pts):
    q = np.vstack([loop_pts, loop_pts[:1]])
    return min(point_segment_distance(p, q[i], q[i + 1]) for i in range(len(loop_pts)))


def find_vertex(V, p, tol=1e-12):
    d = np.linalg.norm(V - p, axis=1)
    i = int(np.argmin(d))
    assert d[i] < tol, f"no vertex at {p}"
    return i


def signed_area_xy(P):
    q = np.roll(P, -1, axis=0)
    return 0.5 * np.sum(P[:, 0] * q[:, 1] - q[:, 0] * P[:, 1])


# ----------------------------------------------------------------------------- counts
def test_face_counts_quads_times_four_per_level():
    V, F = grid(3, 2)
    for L in range(4):
        r = sd.subdivide(V, F, L)
        assert r.F.shape == (6 * 4 ** L, 4)
        mesh.validate(r.V, r.F)
    # vertex count of one step: n + e + m
    r = sd.catmull_clark(V, F)
    assert len(r.V) == 12 + 17 + 6


def test_face_counts_mixed_polygons():
    V, F = mixed()
    assert mesh.face_sizes(F).sum() == 12
    r1 = sd.catmull_clark(V, F)
    assert r1.F.shape == (12, 4) and mesh.is_quad_mesh(r1.F)
    mesh.validate(r1.V, r1.F)
    r3 = sd.subdivide(V, F, 3)
    assert r3.F.shape == (12 * 16, 4) and mesh.is_quad_mesh(r3.F)
    mesh.validate(r3.V, r3.F)
    # orientation kept: every new face normal points +z like the flat input
    assert np.all(mesh.face_normals(r3.V, r3.F)[:, 2] > 0.99)
    # face_parent refers to the input faces: 5 + 4 + 3 corners, 16 faces each after 3 steps
    assert np.bincount(r3.face_parent).tolist() == [5 * 16, 4 * 16, 3 * 16]


def test_face_point_and_new_face_layout_on_pentagon():
    V, F = mixed()
    r = sd.catmull_clark(V, F, naked="fixed")
    n, e = len(V), len(mesh.edges(F))
    E = mesh.edges(F)
    # face point of the pentagon: mean of its five vertices
    assert np.allclose(r.V[n + e + 0], V[[0, 1, 2, 3, 4]].mean(axis=0), atol=1e-15)
    # quad of corner 0 of the pentagon: (v0', e(0,1), f0, e(4,0))
    e01 = int(np.flatnonzero((E[:, 0] == 0) & (E[:, 1] == 1))[0])
    e04 = int(np.flatnonzero((E[:, 0] == 0) & (E[:, 1] == 4))[0])
    assert r.F[0].tolist() == [0, n + e01, n + e, n + e04]
    assert r.parent_kind[n + e01] == 1 and r.parent[n + e01] == e01
    assert r.parent_kind[n + e] == 2 and r.parent[n + e] == 0


# ----------------------------------------------------------------------------- cube
def test_cube_one_level_by_hand():
    V, F = cube()
    r = sd.catmull_clark(V, F)
    assert r.F.shape == (24, 4) and len(r.V) == 8 + 12 + 6
    mesh.validate(r.V, r.F)
    # corner (0,0,0): valence n = 3
    # Q = mean of face points (.5,.5,0), (.5,0,.5), (0,.5,.5) = (1/3, 1/3, 1/3)
    # R = mean of edge midpoints (.5,0,0), (0,.5,0), (0,0,.5) = (1/6, 1/6, 1/6)
    # S = (0,0,0);  v' = (Q + 2R + (n-3) S) / n = (1/3 + 1/3) / 3 = 2/9
    Q = np.full(3, 1 / 3)
    R = np.full(3, 1 / 6)
    S = np.zeros(3)
    n = 3
    assert np.allclose(r.V[0], (Q + 2 * R + (n - 3) * S) / n, atol=1e-15)
    assert np.allclose(r.V[0], [2 / 9] * 3, atol=1e-15)
    assert np.allclose(r.V[6], [7 / 9] * 3, atol=1e-15)
    # edge (0,0,0)-(1,0,0): faces z=0 (centre (.5,.5,0)) and y=0 (centre (.5,0,.5))
    # edge point = (p0 + p1 + c1 + c2) / 4 = (0.5, 0.125, 0.125)
    find_vertex(r.V, [0.5, 0.125, 0.125])
    # face point of the bottom face
    find_vertex(r.V, [0.5, 0.5, 0.0])
    assert np.all(r.kind == 0)  # closed mesh


def test_cube_limit_shape_symmetric():
    V, F = cube()
    r = sd.subdivide(V, F, 4)
    assert r.F.shape == (6 * 4 ** 4, 4)
    from scipy.spatial import cKDTree

    tree = cKDTree(r.V)
    C = r.V - 0.5
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product([1, -1], repeat=3):
            W = C[:, perm] * np.array(signs) + 0.5
            d, _ = tree.query(W)
            assert d.max() < 1e-12
    # shrinks towards the centre: corners at 0.5 +- something < 0.5, stays inside the cube
    assert r.V.min() > 0 and r.V.max() < 1
    assert abs(r.V.mean(axis=0) - 0.5).max() < 1e-12


# ----------------------------------------------------------------------------- valence
@pytest.mark.parametrize("k", [3, 5])
def test_interior_vertex_of_valence_3_and_5(k):
    V, F = star(k, seed=k)
    assert mesh.valence(F)[0] == k
    r = sd.catmull_clark(V, F, naked="fixed")
    fp = [V[f].mean(axis=0) for f in F]                     # face points
    Q = np.mean(fp, axis=0)
    R = np.mean([(V[0] + V[1 + i]) / 2 for i in range(k)], axis=0)
    S = V[0]
    assert np.allclose(r.V[0], (Q + 2 * R + (k - 3) * S) / k, atol=1e-14)
    # interior edge point of spoke (0, 1): faces k-1 and 0
    E = mesh.edges(F)
    e = int(np.flatnonzero((E[:, 0] == 0) & (E[:, 1] == 1))[0])
    ep = (V[0] + V[1] + fp[0] + fp[k - 1]) / 4
    assert np.allclose(r.V[len(V) + e], ep, atol=1e-14)
    assert r.kind[0] == 0 and r.kind[len(V) + e] == 0
    # fixed mode: spoke ends (boundary, valence 3) stay; outer vertices (corners) stay
    assert np.array_equal(r.V[1:len(V)], V[1:])


# ----------------------------------------------------------------------------- naked edges
def test_fixed_keeps_boundary_on_perimeter_and_corners():
    V, F = bump_grid()
    loop = mesh.boundary_loops(F)[0]
    corners = mesh.corner_vertices(V, F)
    r = sd.subdivide(V, F, 2, naked="fixed")
    bl = mesh.boundary_loops(r.F)[0]
    assert len(bl) == 4 * len(loop)
    for p in r.V[bl]:
        assert dist_to_polyline(p, V[loop]) < 1e-12
    assert np.array_equal(r.V[corners], V[corners])            # exactly in place
    assert np.array_equal(r.V[loop], V[loop])                  # all old boundary vertices
    assert set(np.flatnonzero(r.kind == 2)) == set(corners.tolist())
    assert set(np.flatnonzero(r.kind >= 1)) == set(bl.tolist())
    # the bump was smoothed: the centre moved down
    assert r.V[12, 2] < 0.8


def test_loose_shrinks_boundary():
    V, F = grid(4, 4, z=lambda x, y: np.where((x == 2) & (y == 2), 1.0, 0.0))
    loop = mesh.boundary_loops(F)[0]
    r = sd.subdivide(V, F, 2, naked="loose")
    bl = mesh.boundary_loops(r.F)[0]
    a0 = signed_area_xy(V[loop])
    a1 = signed_area_xy(r.V[bl])
    assert a0 == pytest.approx(16.0)
    assert a1 < 0.9 * a0                            # measurably smaller
    per = lambda P: np.linalg.norm(P - np.roll(P, -1, 0), axis=1).sum()
    assert per(r.V[bl]) < per(V[loop]) - 1.0
    # by hand, one step: corner (0,0) (valence 2, one face): Q = (.5,.5), R = mean of
    # midpoints (.5,0), (0,.5) = (.25,.25), v' = (Q + 2R - S) / 2 = (.5, .5)
    r1 = sd.catmull_clark(V, F, naked="loose")
    assert np.allclose(r1.V[0], [0.5, 0.5, 0.0], atol=1e-15)
    # edge vertex (1,0) (valence 3, two faces): Q = (1, .5), R = mean((.5,0),(1.5,0),(1,.5))
    # = (1, 1/6); v' = (Q + 2R + 0 S) / 3 = (1, 5/18)
    assert np.allclose(r1.V[1], [1.0, 5 / 18, 0.0], atol=1e-15)
    # boundary edge (0,0)-(1,0): mean of both ends and the face point (.5,.5) -> (.5, 1/6)
    E = mesh.edges(F)
    e = int(np.flatnonzero((E[:, 0] == 0) & (E[:, 1] == 1))[0])
    assert np.allclose(r1.V[len(V) + e], [0.5, 1 / 6, 0.0], atol=1e-15)
    assert r1.kind[0] == 2  # still classified as a corner, though not fixed


def test_tight_is_average_of_loose_and_fixed():
    V, F = bump_grid()
    lo = sd.catmull_clark(V, F, naked="loose", corners=[])
    fx = sd.catmull_clark(V, F, naked="fixed", corners=[])
    ti = sd.catmull_clark(V, F, naked="tight", corners=[])
    # interior points agree in all modes, boundary ones are the average
    assert np.allclose(ti.V, 0.5 * (lo.V + fx.V), atol=1e-14)
    b = ti.kind >= 1
    assert np.abs(lo.V[b] - fx.V[b]).max() > 0.1               # the test is not vacuous
    assert np.allclose(lo.V[~b], fx.V[~b], atol=1e-14)
    # default corners: corners stay exactly, everything else is still the average
    td = sd.catmull_clark(V, F, naked="tight")
    c = mesh.corner_vertices(V, F)
    assert np.array_equal(td.V[c], V[c])
    rest = np.ones(len(td.V), bool)
    rest[c] = False
    assert np.allclose(td.V[rest], 0.5 * (lo.V[rest] + fx.V[rest]), atol=1e-14)
    # smooth() follows the same rule
    s_lo, s_fx, s_ti = (sd.smooth(V, F, naked=m, corners=[]) for m in ("loose", "fixed", "tight"))
    assert np.allclose(s_ti, 0.5 * (s_lo + s_fx), atol=1e-14)


def test_crease_boundary_is_cubic_bspline():
    V, F = bump_grid(seed=3)
    loop = mesh.boundary_loops(F)[0].tolist()
    corners = mesh.corner_vertices(V, F)
    r1 = sd.catmull_clark(V, F, naked="crease")
    assert np.array_equal(r1.V[corners], V[corners])
    # side vertex 2 = (2, 0): boundary neighbours 1 and 3, rule (p1 + 6 p2 + p3) / 8
    assert np.allclose(r1.V[2], (V[1] + 6 * V[2] + V[3]) / 8, atol=1e-15)
    E = mesh.edges(F)
    e = int(np.flatnonzero((E[:, 0] == 1) & (E[:, 1] == 2))[0])
    assert np.allclose(r1.V[len(V) + e], (V[1] + V[2]) / 2, atol=1e-15)

    # after 3 levels the limit point of the vertex from p2 (limit mask (1, 4, 1) / 6 on the
    # fine boundary polygon) is the B-spline point at the knot of p2, and the limit point
    # of the vertex from the edge point of (p2, p3) is the B-spline at mid-span:
    # (p1 + 23 p2 + 23 p3 + p4) / 48; uniform cubic basis at t = 1/2.
    r = sd.subdivide(V, F, 3, naked="crease")
    bl = mesh.boundary_loops(r.F)[0]
    pos = {int(v): i for i, v in enumerate(bl)}

    def limit(v):
        i = pos[v]
        return (r.V[bl[i - 1]] + 4 * r.V[bl[i]] + r.V[bl[(i + 1) % len(bl)]]) / 6

    for c in corners.tolist():                  # the middle vertex of each side
        j = loop.index(c)
        p1, p2, p3 = (V[loop[(j + d) % len(loop)]] for d in (1, 2, 3))
        v2 = loop[(j + 2) % len(loop)]
        assert np.allclose(limit(v2), (p1 + 4 * p2 + p3) / 6, atol=1e-13)
    # (a 4x4 side has no span away from the fixed corners; mid-span: next test)
    assert np.array_equal(r.V[corners], V[corners])
    # boundary stays independent of the interior bump: same boundary with a flat interior
    V2 = V.copy()
    V2[12, 2] = -5.0
    r2 = sd.subdivide(V2, F, 3, naked="crease")
    assert np.allclose(r2.V[bl], r.V[bl], atol=1e-14)


def test_crease_mid_span_bspline_point_on_longer_side():
    # 8x1 strip: the bottom side has 9 points, edge (3,4) has the span p2..p5 away from
    # the corners (vertices 0 and 8)
    rng = np.random.default_rng(7)
    V, F = grid(8, 1)
    V[:, 2] = rng.normal(scale=0.3, size=len(V))
    r = sd.subdivide(V, F, 3, naked="crease")
    bl = mesh.boundary_loops(r.F)[0]
    pos = {int(v): i for i, v in enumerate(bl)}
    E = mesh.edges(F)
    e = int(np.flatnonzero((E[:, 0] == 3) & (E[:, 1] == 4))[0])
    # the level-1 edge point of (3, 4) is level-1 vertex n + e and keeps its index
    v = len(V) + e
    i = pos[v]
    lim = (r.V[bl[i - 1]] + 4 * r.V[bl[i]] + r.V[bl[(i + 1) % len(bl)]]) / 6
    assert np.allclose(lim, (V[2] + 23 * V[3] + 23 * V[4] + V[5]) / 48, atol=1e-13)
    i4 = pos[4]
    lim4 = (r.V[bl[i4 - 1]] + 4 * r.V[bl[i4]] + r.V[bl[(i4 + 1) % len(bl)]]) / 6
    assert np.allclose(lim4, (V[3] + 4 * V[4] + V[5]) / 6, atol=1e-13)


def test_corners_option_and_validation():
    V, F = bump_grid()
    # a fixed interior vertex stays in every mode and is reported as kind 2
    for m in sd.NAKED_MODES:
        r = sd.subdivide(V, F, 2, naked=m, corners=[12])
        assert np.array_equal(r.V[12], V[12])
        assert r.kind[12] == 2 and r.fixed[12]
    # loose: no fixed corners by default, a given corner stays
    r = sd.catmull_clark(V, F, naked="loose", corners=np.isin(np.arange(25), [0]))
    assert np.array_equal(r.V[0], V[0]) and not np.allclose(r.V[4], V[4])
    with pytest.raises(InputError, match="out of range"):
        sd.catmull_clark(V, F, corners=[99])
    with pytest.raises(InputError, match="mask"):
        sd.catmull_clark(V, F, corners=np.ones(3, bool))


# ----------------------------------------------------------------------------- attrs
def test_attrs_exact_for_linear_attributes():
    V, F = grid(5, 4)
    M = np.array([[0.2, 0.05], [-0.1, 0.25]])
    c = np.array([0.3, -0.7])
    V[:, :2] = V[:, :2] @ np.array([[1.0, 0.3], [0.2, 0.9]])     # sheared planar grid
    uv = V[:, :2] @ M + c
    r = sd.subdivide(V, F, 2, naked="fixed", attrs=uv)
    assert r.attrs.shape == (len(r.V), 2)
    assert np.allclose(r.attrs, r.V[:, :2] @ M + c, atol=1e-12)
    assert np.allclose(r.P @ uv, r.attrs, atol=1e-15)
    # plain averaging on a mixed mesh: face point attr = mean over the face
    V, F = mixed()
    a = np.arange(len(V), dtype=float)
    r = sd.catmull_clark(V, F, attrs=a)
    n, e = len(V), len(mesh.edges(F))
    assert r.attrs.shape == (len(r.V),)
    assert r.attrs[n + e] == pytest.approx(np.mean([0, 1, 2, 3, 4]))
    assert r.attrs[n + e + 2] == pytest.approx(np.mean([1, 7, 2]))
    assert np.array_equal(r.attrs[:n], a)
    E = mesh.edges(F)
    assert np.allclose(r.attrs[n:n + e], E.mean(axis=1))
    with pytest.raises(InputError, match="attrs"):
        sd.catmull_clark(V, F, attrs=np.zeros((3, 2)))


# ----------------------------------------------------------------------------- smooth
def umbrella(V, F):
    nb = mesh.vertex_neighbours(F, len(V))
    b = set(mesh.boundary_vertices(F).tolist())
    return np.mean([np.linalg.norm(V[i] - V[nb[i]].mean(axis=0))
                    for i in range(len(V)) if i not in b])


def test_smooth_keeps_topology_and_reduces_roughness():
    rng = np.random.default_rng(5)
    V, F = grid(8, 8)
    V = V + rng.normal(scale=0.15, size=V.shape)
    V2 = sd.smooth(V, F, naked="fixed")
    assert V2.shape == V.shape
    b = mesh.boundary_vertices(F)
    assert np.array_equal(V2[b], V[b])
    assert umbrella(V2, F) < 0.6 * umbrella(V, F)
    # the vertex point formula of an interior vertex (valence 4), by hand
    i = 4 * 9 + 4
    faces = np.flatnonzero((F == i).any(axis=1))
    Q = np.mean([V[F[f]].mean(axis=0) for f in faces], axis=0)
    nb = mesh.vertex_neighbours(F, len(V))[i]
    R = np.mean([(V[i] + V[j]) / 2 for j in nb], axis=0)
    assert np.allclose(V2[i], (Q + 2 * R + V[i]) / 4, atol=1e-14)
    # Adv mode "smoothing only": subdivide(levels=0, smooth_steps=2) = smooth twice
    r = sd.subdivide(V, F, 0, smooth_steps=2)
    assert np.array_equal(r.F, F)
    assert np.allclose(r.V, sd.smooth(V2, F), atol=1e-15)


def test_adv_mode_subdivision_only_is_linear():
    V, F = bump_grid()
    r = sd.subdivide(V, F, 2, smooth_steps=0)
    assert r.F.shape == (16 * 16, 4)
    assert np.allclose(r.V, r.P @ V, atol=1e-14)      # plain averaging, no smoothing
    assert np.array_equal(r.V[:len(V)], V)
    r2 = sd.subdivide(V, F, 2, smooth_steps=1)
    assert np.allclose(r2.V, sd.smooth(r.V, r.F), atol=1e-14)


# ----------------------------------------------------------------------------- subdivide
def test_subdivide_with_plane_control_and_callback():
    V, F = bump_grid()
    n = np.array([0.2, -0.3, 1.0])
    n /= np.linalg.norm(n)
    p0 = np.array([0.0, 0.0, 0.5])
    plane = PlaneControl(p0, n, snap=True)
    seen = []

    def cb(level, res):
        seen.append((level, len(res.F)))
        assert np.abs((res.V - p0) @ n).max() < 1e-12

    r = sd.subdivide(V, F, 3, controls=[plane], callback=cb)
    assert seen == [(1, 64), (2, 256), (3, 1024)]
    assert np.abs((r.V - p0) @ n).max() < 1e-12
    mesh.validate(r.V, r.F)


def test_subdivide_point_control_fixes_vertex_each_level():
    V, F = bump_grid()
    target = V[12].copy()                  # keep the top of the bump in place
    pc = PointControl(target, range=1.0, snap=True, unique=True)
    r = sd.subdivide(V, F, 2, controls=[pc])
    assert np.array_equal(r.V[12], target)
    assert np.sum(np.linalg.norm(r.V - target, axis=1) < 1e-12) == 1
    free = sd.subdivide(V, F, 2)
    assert free.V[12, 2] < target[2] - 0.3          # without the control it sinks


def test_subdivide_input_validation():
    V, F = grid(2, 2)
    for bad in (-1, 1.5, True, "2"):
        with pytest.raises(InputError, match="levels"):
            sd.subdivide(V, F, bad)
    with pytest.raises(InputError, match="smooth_steps"):
        sd.subdivide(V, F, 1, smooth_steps=-2)
    with pytest.raises(InputError, match="naked"):
        sd.subdivide(V, F, 1, naked="sharp")
    with pytest.raises(InputError, match="naked"):
        sd.catmull_clark(V, F, naked=None)
    with pytest.raises(MeshError, match="out of range"):
        sd.subdivide(V, F + 100, 1)
    Vn = V.copy()
    Vn[0, 0] = np.nan
    with pytest.raises(MeshError, match="non-finite"):
        sd.catmull_clark(Vn, F)
    with pytest.raises(MeshError):
        sd.smooth(V, np.array([[0, 1]]))
    r = sd.subdivide(V, F, 0)
    assert np.array_equal(r.V, V) and np.array_equal(r.F, F) and r.steps == 0


def test_unused_vertex_is_copied():
    V, F = grid(1, 1)
    V = np.vstack([V, [[5.0, 5.0, 5.0]]])
    r = sd.catmull_clark(V, F, naked="loose")
    assert np.array_equal(r.V[4], V[4])
    mesh.validate(r.V, r.F)
