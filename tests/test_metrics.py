"""Tests of pqcad.mesh.metrics against values derived by hand (closed forms) or computed
independently (least squares) in the test itself."""
import json

import numpy as np
import pytest


from pqcad import mesh
from pqcad.mesh import metrics  # noqa: E402
from pqcad.errors import PqcadError  # noqa: E402

PI = np.pi


def grid(nx, ny, h=1.0, z=None):
    """(nx x ny)-face grid, vertex (i, j) at index j*(nx+1)+i, faces CCW seen from +z."""
    X, Y = np.meshgrid(np.arange(nx + 1) * h, np.arange(ny + 1) * h, indexing="xy")
    Z = np.zeros(X.shape) if z is None else z(*np.meshgrid(np.arange(nx + 1),
                                                           np.arange(ny + 1), indexing="xy"))
    V = np.c_[X.ravel(), Y.ravel(), Z.ravel()].astype(float)
    idx = lambda i, j: j * (nx + 1) + i  # noqa: E731
    F = np.array([[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)]
                  for j in range(ny) for i in range(nx)], dtype=np.int64)
    return V, F


def lstsq_point_plane(p, a, b, c):
    """Distance of p to the plane through a, b, c by least squares (independent method)."""
    A = np.stack([b - a, c - a], axis=1)
    x, *_ = np.linalg.lstsq(A, p - a, rcond=None)
    return np.linalg.norm(A @ x - (p - a))


def lstsq_line_line(p0, d1, p1, d2):
    """Closest distance between lines p0 + s d1 and p1 + t d2 by least squares."""
    A = np.stack([d1, -d2], axis=1)
    x, *_ = np.linalg.lstsq(A, p1 - p0, rcond=None)
    return np.linalg.norm(A @ x - (p1 - p0))


def independent_quad(P):
    """ap, rp, diagonal distance of one quad by least squares."""
    d = np.array([lstsq_point_plane(P[i], P[(i + 1) % 4], P[(i + 2) % 4], P[(i + 3) % 4])
                  for i in range(4)])
    diag = np.array([np.linalg.norm(P[2] - P[0]), np.linalg.norm(P[3] - P[1])] * 2)
    dd = lstsq_line_line(P[0], P[2] - P[0], P[1], P[3] - P[1])
    return d.max(), (d / diag).max(), dd, d


Q1 = np.array([[0, 1, 2, 3]])


# ---------------------------------------------------------------- single faces
def test_planar_square_all_zero():
    V = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0]], float)
    assert metrics.absolute_planarity(V, Q1).tolist() == [0.0]
    assert metrics.relative_planarity(V, Q1).tolist() == [0.0]
    rel, ab = metrics.diagonal_planarity(V, Q1)
    assert rel.tolist() == [0.0] and ab.tolist() == [0.0]
    assert metrics.face_continuity(V, Q1).tolist() == [0.0] * 4
    # four corner vertices: angle 90 deg = ideal (pi/2)/(2-1)
    assert np.allclose(metrics.edge_continuity(V, Q1), 0.0, atol=1e-15)
    assert metrics.face_areas(V, Q1) == pytest.approx([4.0])


@pytest.mark.parametrize("h", [0.05, 0.3, 1.0, 2.5])
def test_twisted_quad_closed_form(h):
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, h], [0, 1, 0]], float)
    # By hand: the tetrahedron p0..p3 has volume h/6; distance of corner i to the plane of
    # the others = 3 * volume / area(opposite triangle):
    #   p2 over triangle (p0,p1,p3) of area 1/2               -> h
    #   p0 over (p1,p2,p3), normal (-h,-h,1), area sqrt(1+2h^2)/2 -> h / sqrt(1+2h^2)
    #   p1 over (p0,p2,p3), normal (-h,0,1), area sqrt(1+h^2)/2   -> h / sqrt(1+h^2)
    #   p3 by symmetry with p1                                   -> h / sqrt(1+h^2)
    d = np.array([h / np.sqrt(1 + 2 * h * h), h / np.sqrt(1 + h * h), h,
                  h / np.sqrt(1 + h * h)])
    _, _, _, d_ls = independent_quad(V)
    assert np.allclose(d, d_ls, rtol=1e-12)  # the hand derivation itself
    assert metrics.absolute_planarity(V, Q1)[0] == pytest.approx(h, rel=1e-14)
    # diagonals |p0-p2| = sqrt(2+h^2) (corners 0, 2), |p1-p3| = sqrt(2) (corners 1, 3);
    # corner 2 wins: h / sqrt(2+h^2) >= h / sqrt(2+2h^2)
    rp = h / np.sqrt(2 + h * h)
    assert metrics.relative_planarity(V, Q1)[0] == pytest.approx(rp, rel=1e-14)
    # diagonal lines t(1,1,h) and (1,0,0)+s(-1,1,0): cross (-h,-h,2), offset (1,0,0)
    dd = h / np.sqrt(2 * h * h + 4)
    rel, ab = metrics.diagonal_planarity(V, Q1)
    assert ab[0] == pytest.approx(dd, rel=1e-14)
    assert rel[0] == pytest.approx(dd / ((np.sqrt(2 + h * h) + np.sqrt(2)) / 2), rel=1e-14)


def test_kite_in_tilted_plane_is_planar():
    kite = np.array([[0, -1, 0], [3, 0, 0], [0, 1, 0], [-1, 0, 0]], float)
    rng = np.random.default_rng(7)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    V = kite @ R.T * 1000.0 + np.array([5e3, -2e3, 1e4])
    assert metrics.absolute_planarity(V, Q1)[0] < 1e-9
    assert metrics.relative_planarity(V, Q1)[0] < 1e-12
    assert metrics.diagonal_planarity(V, Q1)[1][0] < 1e-9
    # diagonals of the kite: |p0-p2| = 2, |p1-p3| = 4, scaled by 1000, crossing at (0,0)
    assert metrics.corner_angles(V, Q1)[0, 1] == pytest.approx(2 * np.arctan(1 / 3))
    assert metrics.face_areas(V, Q1)[0] == pytest.approx(0.5 * 2 * 4 * 1e6)


def test_skew_quad_against_least_squares():
    V = np.array([[0, 0, 0], [3, 0, 0.5], [2.5, 2, -0.3], [-0.5, 1.5, 0.8]], float)
    ap, rp, dd, _ = independent_quad(V)
    assert metrics.absolute_planarity(V, Q1)[0] == pytest.approx(ap, rel=1e-12)
    assert metrics.relative_planarity(V, Q1)[0] == pytest.approx(rp, rel=1e-12)
    rel, ab = metrics.diagonal_planarity(V, Q1)
    assert ab[0] == pytest.approx(dd, rel=1e-12)
    mean = 0.5 * (np.linalg.norm(V[2] - V[0]) + np.linalg.norm(V[3] - V[1]))
    assert rel[0] == pytest.approx(dd / mean, rel=1e-12)


def test_random_quads_against_least_squares_and_bound():
    rng = np.random.default_rng(3)
    P = rng.normal(size=(40, 4, 3))
    V = P.reshape(-1, 3)
    F = np.arange(160).reshape(40, 4)
    ap, rp = metrics.absolute_planarity(V, F), metrics.relative_planarity(V, F)
    rel, ab = metrics.diagonal_planarity(V, F)
    for f in range(40):
        a, r, d, _ = independent_quad(P[f])
        assert ap[f] == pytest.approx(a, rel=1e-9)
        assert rp[f] == pytest.approx(r, rel=1e-9)
        assert ab[f] == pytest.approx(d, rel=1e-9)
    # a corner is never further from the plane than from the opposite corner on it
    assert np.all(rp <= 1.0)


def test_degenerate_quads():
    # three collinear corners: the four points are coplanar
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 1, 0]], float)
    assert metrics.absolute_planarity(V, Q1).tolist() == [0.0]
    # parallel diagonals p0p2 and p1p3 (a folded, planar-in-a-plane quad): distance of the
    # parallel lines, here sqrt(1 + 0.5^2)
    V = np.array([[0, 0, 0], [0, 1, 0.5], [1, 0, 0], [1, 1, 0.5]], float)
    rel, ab = metrics.diagonal_planarity(V, Q1)
    assert ab[0] == pytest.approx(np.sqrt(1.25), rel=1e-14)
    assert rel[0] == pytest.approx(np.sqrt(1.25), rel=1e-14)  # mean diagonal 1
    assert np.all(np.isfinite(metrics.relative_planarity(V, Q1)))
    # all corners at one point: everything 0, nothing NaN
    Z = np.zeros((4, 3))
    assert metrics.relative_planarity(Z, Q1).tolist() == [0.0]
    assert [x.tolist() for x in metrics.diagonal_planarity(Z, Q1)] == [[0.0], [0.0]]


def test_triangles_and_pentagons():
    # a twisted quad, a triangle and a non-planar pentagon in one padded array
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.2], [0, 1, 0],
                  [0, 0, 0], [1, 0, 0], [0.3, 0.9, 0.7],
                  [0, 0, 0], [2, 0, 0], [2.5, 1.5, 0], [1, 2.5, 0.4], [-0.5, 1.5, 0]], float)
    F = mesh.pad_faces([[0, 1, 2, 3], [4, 5, 6], [7, 8, 9, 10, 11]])
    ap = metrics.absolute_planarity(V, F)
    rp = metrics.relative_planarity(V, F)
    rel, ab = metrics.diagonal_planarity(V, F)
    assert ap[1] == 0.0 and rp[1] == 0.0 and ab[1] == 0.0 and rel[1] == 0.0
    assert ap[0] == pytest.approx(0.2)
    # pentagon: total-least-squares plane from the covariance eigenvectors
    P = V[7:12]
    Q = P - P.mean(axis=0)
    w, U = np.linalg.eigh(Q.T @ Q)
    dist = np.abs(Q @ U[:, 0])
    chord = np.linalg.norm(P[:, None] - P[None], axis=-1).max(axis=1)
    assert ap[2] == pytest.approx(dist.max(), rel=1e-12)
    assert rp[2] == pytest.approx((dist / chord).max(), rel=1e-12)
    assert np.isnan(ab[2]) and np.isnan(rel[2])
    # a planar pentagon gives 0
    Vp = V.copy()
    Vp[10, 2] = 0.0
    assert metrics.absolute_planarity(Vp, F)[2] < 1e-15


# ---------------------------------------------------------------- thesis test meshes
@pytest.mark.parametrize("z", [50.0, 340.0, 700.0])
def test_2x2_grid_centre_lifted(z):
    """Thesis 5.3.1: 2 x 2 faces, 700 mm edges, the centre vertex lifted by z."""
    V, F = grid(2, 2, 700.0)
    V[4, 2] = z
    e = 700.0
    # every face is the twisted quad (0,0,0),(e,0,0),(e,e,z),(0,e,0) up to symmetry
    ap = metrics.absolute_planarity(V, F)
    assert np.allclose(ap, z, rtol=1e-13)
    rp = metrics.relative_planarity(V, F)
    assert np.allclose(rp, z / np.sqrt(2 * e * e + z * z), rtol=1e-13)
    hh = z / e
    rel, ab = metrics.diagonal_planarity(V, F)
    assert np.allclose(ab, e * hh / np.sqrt(2 * hh * hh + 4), rtol=1e-13)

    # face continuity: lower-left face normal ~ (-s,-s,t), lower-right ~ (s,-s,t) with the
    # corner-triangle normals (0,0,1), (0,-z,e)/a, (-z,-z,e)/b, (-z,0,e)/a
    a, b = np.sqrt(z * z + e * e), np.sqrt(2 * z * z + e * e)
    s = z / a + z / b
    t = 1 + 2 * e / a + e / b
    theta = np.arccos(t * t / (2 * s * s + t * t))
    fc = metrics.face_continuity(V, F)
    assert fc[4] == pytest.approx(theta, rel=1e-10)  # centre
    assert np.allclose(fc[[1, 3, 5, 7]], theta, rtol=1e-10)  # one interior edge each
    assert fc[[0, 2, 6, 8]].tolist() == [0.0] * 4  # corners: one face

    # edge continuity: centre corner angle between (-e,0,-z) and (0,-e,-z)
    ec = metrics.edge_continuity(V, F)
    assert ec[4] == pytest.approx(abs(np.arccos(z * z / (e * e + z * z)) - PI / 2), rel=1e-12)
    # edge vertices: edges along the boundary and (0, e, z) at 90 deg to both
    assert np.allclose(ec[[1, 3, 5, 7]], 0.0, atol=1e-14)
    assert np.allclose(ec[[0, 2, 6, 8]], 0.0, atol=1e-14)


def test_flat_grids_have_zero_continuity():
    for nx, ny in ((2, 2), (5, 5), (4, 3)):
        V, F = grid(nx, ny, 700.0)
        assert np.all(metrics.face_continuity(V, F) == 0.0)
        # interior 4 x 90 deg = 2pi/4, edge 2 x 90 = pi/(3-1), corner 90 = (pi/2)/(2-1)
        assert np.allclose(metrics.edge_continuity(V, F), 0.0, atol=1e-14)
        assert np.all(metrics.absolute_planarity(V, F) == 0.0)


def test_5x5_checkerboard_perturbation():
    """5 x 5 faces, vertex (i, j) moved by c * (-1)^(i+j): every quad twisted the same way."""
    h, c = 700.0, 210.0
    V, F = grid(5, 5, h, z=lambda i, j: c * (-1.0) ** (i + j))
    # quad (0,0,c),(h,0,-c),(h,h,c),(0,h,-c): plane of p0,p1,p3 has normal (2ch,2ch,h^2);
    # p2 - p0 = (h,h,0): distance 4ch^2 / (h sqrt(8c^2+h^2)); all corners alike
    ap = 4 * c * h / np.sqrt(8 * c * c + h * h)
    assert np.allclose(metrics.absolute_planarity(V, F), ap, rtol=1e-13)
    assert np.allclose(metrics.relative_planarity(V, F), ap / (h * np.sqrt(2)), rtol=1e-13)
    rel, ab = metrics.diagonal_planarity(V, F)  # diagonals at z = +c and z = -c
    assert np.allclose(ab, 2 * c, rtol=1e-13)
    assert np.allclose(rel, 2 * c / (h * np.sqrt(2)), rtol=1e-13)
    # corner-triangle normals (+-2ch, +-2ch, h^2) cancel: every face normal is +z
    assert np.allclose(mesh.face_normals(V, F), [0, 0, 1], atol=1e-15)
    assert np.allclose(metrics.face_continuity(V, F), 0.0, atol=1e-7)
    # every edge drops or rises 2c over h: corner angle arccos(4c^2 / (h^2 + 4c^2)) at
    # every corner; ideal is 90 deg for interior (4), edge (3) and corner (2) vertices.
    # At edge vertices the outside angle (between the two boundary edges) must not count:
    # it would deviate by |pi/2 - (pi - 2 atan(h / 2c))| instead.
    inside = abs(np.arccos(4 * c * c / (h * h + 4 * c * c)) - PI / 2)
    outside = abs(PI - 2 * np.arctan(h / (2 * c)) - PI / 2)
    assert abs(outside - inside) > 0.05
    assert np.allclose(metrics.edge_continuity(V, F), inside, rtol=1e-12)


def test_5x5_single_lifted_vertex_is_local():
    V, F = grid(5, 5, 700.0)
    v = 2 * 6 + 3  # interior vertex (3, 2)
    V[v, 2] = 120.0
    ap = metrics.absolute_planarity(V, F)
    touched = np.flatnonzero(np.any(F == v, axis=1))
    assert len(touched) == 4
    assert np.allclose(ap[touched], 120.0)
    assert np.all(np.delete(ap, touched) == 0.0)
    fc = metrics.face_continuity(V, F)
    ring = mesh.vertex_neighbours(F)[v]
    far = np.setdiff1d(np.arange(len(V)), np.r_[v, ring, np.unique(F[touched])])
    assert fc[v] > 0 and np.all(fc[far] == 0.0)


def test_cube_continuity():
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float) * 500.0
    F = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4],
                  [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
    assert np.allclose(metrics.face_continuity(V, F), PI / 2, rtol=1e-14)
    # closed mesh, valence 3: ideal 120 deg, actual 90 deg
    assert np.allclose(metrics.edge_continuity(V, F), PI / 6, rtol=1e-14)
    assert np.all(metrics.absolute_planarity(V, F) == 0.0)
    # twist the top face by 10 deg about the vertical axis: side faces become non-planar
    Vt = V.copy()
    a = np.radians(10.0)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    Vt[4:, :2] = (Vt[4:, :2] - 250.0) @ R.T + 250.0
    ap = metrics.absolute_planarity(Vt, F)
    assert ap[0] == 0.0 and ap[1] < 1e-12 and np.all(ap[2:] > 1.0)


def test_edge_continuity_triangle_fan():
    """Regular hexagon of 6 triangles: centre 6 x 60 deg (ideal 60), rim vertices are edge
    vertices of valence 3 with two 60 deg angles inside (ideal 90): ec = 30 deg."""
    ang = np.arange(6) * PI / 3
    V = np.r_[[[0.0, 0, 0]], np.c_[np.cos(ang), np.sin(ang), np.zeros(6)]]
    F = np.array([[0, 1 + i, 1 + (i + 1) % 6] for i in range(6)])
    ec = metrics.edge_continuity(V, F)
    assert ec[0] == pytest.approx(0.0, abs=1e-14)
    assert np.allclose(ec[1:], PI / 6, rtol=1e-13)
    assert np.all(metrics.face_continuity(V, F) == 0.0)


def test_edge_continuity_matches_ordered_one_ring():
    rng = np.random.default_rng(11)
    V, F = grid(4, 3, 1.0)
    V += rng.normal(scale=0.15, size=V.shape)
    q = F[5].tolist()  # split one quad into two triangles: a mixed tri/quad mesh
    F = mesh.pad_faces(F[:5].tolist() + [q[:3], [q[0], q[2], q[3]]] + F[6:].tolist())
    mesh.validate(V, F)
    ec = metrics.edge_continuity(V, F)
    N = mesh.vertex_neighbours(F)
    bnd = set(mesh.boundary_vertices(F).tolist())
    corners = set(mesh.corner_vertices(V, F).tolist())
    for v, ring in enumerate(N):
        E = V[ring] - V[v]
        pairs = list(zip(E[:-1], E[1:]))
        k = len(ring)
        if v not in bnd:
            pairs.append((E[-1], E[0]))
            ideal = 2 * PI / k
        elif v in corners:
            ideal = PI / 2 / (k - 1)
        else:
            ideal = PI / (k - 1)
        dev = [abs(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))
                   - ideal) for a, b in pairs]
        assert ec[v] == pytest.approx(max(dev), abs=1e-12), v


# ---------------------------------------------------------------- simple measures
def test_edge_lengths_corner_angles_areas_displacement():
    V, F = grid(2, 2, 700.0)
    L = metrics.edge_lengths(V, F)
    assert L.shape == (12,) and np.allclose(L, 700.0)
    V = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 2, 0], [0, 1, 0],
                  [0, -1, 0], [2, -1, 0], [3, 0.5, 0]], float)
    F = mesh.pad_faces([[0, 1, 2, 3, 4], [5, 6, 1, 0], [1, 7, 2]])
    A = np.degrees(metrics.corner_angles(V, F))
    assert np.allclose(A[0], [90, 90, 135, 90, 135])  # (0,0),(2,0),(2,1),(1,2),(0,1)
    assert np.allclose(A[1, :4], 90) and np.isnan(A[1, 4])
    # triangle (2,0),(3,0.5),(2,1): atan(2) at the base corners, 2 atan(1/2) at the tip
    assert np.allclose(A[2, :3], np.degrees([np.arctan(2), 2 * np.arctan(0.5), np.arctan(2)]))
    assert np.isnan(A[2, 3:]).all()
    assert metrics.face_areas(V, F) == pytest.approx([3.0, 2.0, 0.5])
    W = V + np.array([3.0, 4.0, 0.0])
    assert np.allclose(metrics.displacement(W, V), 5.0)
    with pytest.raises(PqcadError):
        metrics.displacement(W[:3], V)


def test_summary_values():
    s = metrics.summary([4.0, 1.0, np.nan, 3.0, 2.0], name="x")
    assert s["name"] == "x" and s["count"] == 4
    assert (s["min"], s["max"], s["mean"]) == (1.0, 4.0, 2.5)
    assert s["rms"] == pytest.approx(np.sqrt(7.5))
    assert s["p50"] == pytest.approx(2.5) and s["p90"] == pytest.approx(3.7)
    assert s["p95"] == pytest.approx(3.85) and s["p99"] == pytest.approx(3.97)
    assert all(type(s[k]) is float for k in ("min", "max", "mean", "rms", "p99"))
    e = metrics.summary([])
    assert e["count"] == 0 and e["max"] is None
    json.dumps(e)


def test_mesh_report_and_table():
    V0, F = grid(2, 2, 700.0)
    V = V0.copy()
    V[4, 2] = 340.0
    rep = metrics.mesh_report(V, F, V_ref=V0, surface_distance=np.array([0.0, 1.0, 2.0]))
    text = json.dumps(rep)
    assert json.loads(text) == rep
    assert rep["n_vertices"] == 9 and rep["n_faces"] == 4 and rep["n_edges"] == 12
    assert rep["face_sizes"] == {"4": 4} and rep["n_boundary_loops"] == 1
    M = rep["metrics"]
    assert M["absolute_planarity"]["max"] == pytest.approx(340.0)
    assert M["relative_planarity"]["max"] == pytest.approx(340.0 / np.sqrt(2 * 700.0 ** 2
                                                                          + 340.0 ** 2))
    fc = metrics.face_continuity(V, F)
    assert M["face_continuity_deg"]["max"] == pytest.approx(np.degrees(fc.max()))
    assert M["face_continuity_deg"]["count"] == 5  # centre + 4 edge vertices
    assert M["displacement"]["max"] == pytest.approx(340.0)
    assert M["surface_distance"]["mean"] == pytest.approx(1.0)
    assert M["corner_angle_deg"]["count"] == 16
    table = metrics.summary_table(M)
    lines = table.splitlines()
    assert len(lines) == len(M) + 1 and lines[0].split()[:3] == ["metric", "count", "min"]
    row = next(ln for ln in lines if ln.startswith("absolute_planarity"))
    assert row.split()[1] == "4" and row.split()[-1] == "340"
    assert len({len(ln) for ln in lines}) == 1  # fixed width


def test_planarity_colors():
    C = metrics.planarity_colors([0.0, 0.005, 0.01, 0.5, np.nan, 0.0025], 0.01)
    assert C.dtype == np.uint8 and C.shape == (6, 3)
    assert C[0].tolist() == [0, 255, 0]
    assert C[1].tolist() == [255, 255, 0]
    assert C[2].tolist() == [255, 0, 0] and C[3].tolist() == [255, 0, 0]
    assert C[4].tolist() == [128, 128, 128]
    assert C[5].tolist() == [128, 255, 0]
    with pytest.raises(PqcadError):
        metrics.planarity_colors([0.1], 0.0)
