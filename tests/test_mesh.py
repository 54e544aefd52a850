"""Tests of pqcad.mesh: face arrays, validation, adjacency, geometry helpers."""

import numpy as np
import pytest


from pqcad import mesh  # noqa: E402
from pqcad.errors import MeshError  # noqa: E402
from conftest import cube, mixed  # noqa: E402,F401  (shared test meshes)


def grid(nx, ny, h=1.0):
    """(nx x ny)-face flat grid in the xy plane, faces CCW seen from +z."""
    X, Y = np.meshgrid(np.arange(nx + 1) * h, np.arange(ny + 1) * h, indexing="xy")
    V = np.c_[X.ravel(), Y.ravel(), np.zeros(X.size)]
    idx = lambda i, j: j * (nx + 1) + i  # noqa: E731
    F = np.array([[idx(i, j), idx(i + 1, j), idx(i + 1, j + 1), idx(i, j + 1)]
                  for j in range(ny) for i in range(nx)], dtype=np.int64)
    return V, F




def signed_area_xy(V, loop):
    p = V[loop, :2]
    q = np.roll(p, -1, axis=0)
    return 0.5 * np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1])


# ---------------------------------------------------------------- face array helpers
def test_pad_faces_and_face_lists_round_trip():
    faces = [[0, 1, 2], [2, 1, 3, 4], [4, 3, 5, 6, 7]]
    F = mesh.pad_faces(faces)
    assert F.dtype == np.int64 and F.shape == (3, 5)
    assert F[0].tolist() == [0, 1, 2, -1, -1]
    assert F[1].tolist() == [2, 1, 3, 4, -1]
    assert mesh.face_sizes(F).tolist() == [3, 4, 5]
    assert mesh.face_lists(F) == faces
    assert mesh.pad_faces([]).shape == (0, 3)


def test_is_quad_mesh():
    _, F = grid(2, 2)
    assert mesh.is_quad_mesh(F)
    assert not mesh.is_quad_mesh(mesh.pad_faces([[0, 1, 2, 3], [3, 2, 4]]))
    assert not mesh.is_quad_mesh(np.array([[0, 1, 2]]))


# ---------------------------------------------------------------- validation
def test_validate_accepts_good_meshes():
    for V, F in (grid(3, 2), cube(), mixed()):
        assert mesh.validate(V, F) is None


@pytest.mark.parametrize("V,F,words", [
    (np.zeros((0, 3)), np.array([[0, 1, 2]]), ["no vertices"]),
    (np.zeros((3, 3)), np.zeros((0, 3), dtype=int), ["no faces"]),
    (np.zeros((4, 2)), np.array([[0, 1, 2]]), ["shape (n, 3)", "(4, 2)"]),
    (np.array([[0, 0, 0], [1, 0, 0], [1, 1, np.nan], [0, 1, np.inf]]),
     np.array([[0, 1, 2, 3]]), ["2 vertices", "non-finite", "vertex 2"]),
    (np.zeros((4, 3)), np.array([[0, 1, 2, 3], [0, 3, 9, -1]]),
     ["face 1", "index 9", "out of range"]),
    (np.zeros((4, 3)), np.array([[0, 1, -5]]), ["face 0", "out of range"]),
    (np.zeros((4, 3)), np.array([[0, -1, 1, 2]]), ["face 0", "padding"]),
    (np.zeros((4, 3)), np.array([[0, 1, 2, 3], [0, 1, -1, -1]]), ["face 1", "2 vertices"]),
    (np.zeros((4, 3)), np.array([[0, 1, 2, 1]]), ["face 0", "repeats vertex 1"]),
    (np.zeros((4, 3)), np.array([[0.5, 1, 2]]), ["integers"]),
])
def test_validate_errors(V, F, words):
    with pytest.raises(MeshError) as ei:
        mesh.validate(V, F, path="in.obj")
    msg = str(ei.value)
    assert msg.startswith("in.obj: ")
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_validate_non_manifold_edge():
    V = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])  # edge (0,1) in three faces
    pattern = r"non-manifold edge \(0, 1\): shared by 3 faces \(0, 1, 2\)"
    with pytest.raises(MeshError, match=pattern):
        mesh.validate(V, F)
    with pytest.raises(MeshError, match="non-manifold"):
        mesh.edge_faces(F)


def test_validate_inconsistent_orientation():
    V, F = grid(2, 1)
    F = F.copy()
    F[1] = F[1][::-1]  # second quad flipped: shared edge (1, 4) now runs the same way twice
    with pytest.raises(MeshError) as ei:
        mesh.validate(V, F, path="m.obj")
    msg = str(ei.value)
    assert "faces 0 and 1" in msg and "same direction" in msg and "orientation" in msg
    assert "edge (4, 1)" in msg or "edge (1, 4)" in msg


def test_require_quads():
    _, F = grid(2, 2)
    mesh.require_quads(F)
    V, Fm = mixed()
    with pytest.raises(MeshError, match=r"x\.obj: .*2 of 3 faces are not quads.*face 0 with 5"):
        mesh.require_quads(Fm, path="x.obj")


# ---------------------------------------------------------------- adjacency
def test_edges_and_half_edges_of_a_strip():
    V, F = grid(2, 1)  # vertices 0 1 2 / 3 4 5
    E = mesh.edges(F)
    assert E.tolist() == [[0, 1], [0, 3], [1, 2], [1, 4], [2, 5], [3, 4], [4, 5]]
    H, face, pos = mesh.half_edges(F)
    assert H.shape == (8, 2)
    assert H[:4].tolist() == [[0, 1], [1, 4], [4, 3], [3, 0]]
    assert face.tolist() == [0] * 4 + [1] * 4 and pos.tolist() == [0, 1, 2, 3] * 2
    EF = mesh.edge_faces(F)
    assert EF[3].tolist() in ([0, 1], [1, 0])  # the shared edge (1, 4)
    assert np.all(EF[[0, 1, 2, 4, 5, 6], 1] == -1)
    FF = mesh.face_adjacency(F)
    assert FF.tolist() == [[-1, 1, -1, -1], [-1, -1, -1, 0]]


def test_half_edges_skip_padding():
    _, F = mixed()
    H, face, _ = mesh.half_edges(F)
    assert len(H) == 5 + 4 + 3
    assert H[face == 2].tolist() == [[1, 7], [7, 2], [2, 1]]


def test_vertex_faces_csr():
    _, F = grid(2, 2)
    VF, NI = mesh.vertex_faces(F)
    assert NI.shape == (10,) and NI[-1] == 16
    assert VF[NI[4]:NI[5]].tolist() == [0, 1, 2, 3]  # centre vertex
    assert VF[NI[0]:NI[1]].tolist() == [0]
    assert VF[NI[7]:NI[8]].tolist() == [2, 3]


def test_valence_of_cube_and_grid():
    V, F = cube()
    assert mesh.valence(F, len(V)).tolist() == [3] * 8
    assert mesh.boundary_edges(F).shape == (0, 2)
    assert mesh.boundary_loops(F) == []
    _, F = grid(2, 2)
    assert mesh.valence(F).tolist() == [2, 3, 2, 3, 4, 3, 2, 3, 2]
    assert mesh.valence(F, 11).tolist()[-2:] == [0, 0]


def test_vertex_neighbours_grid_order():
    V, F = grid(2, 2)  # 0 1 2 / 3 4 5 / 6 7 8
    N = mesh.vertex_neighbours(F)
    ring = N[4].tolist()
    # counter-clockwise around the centre seen from +z: W, S, E, N in cyclic order
    k = ring.index(3)
    assert ring[k:] + ring[:k] == [3, 1, 5, 7]
    assert N[1].tolist() == [2, 4, 0]  # boundary: starts at boundary edge 1 -> 2
    assert N[0].tolist() == [1, 3]
    assert N[3].tolist() == [0, 4, 6]
    assert N[8].tolist() == [7, 5]
    val = mesh.valence(F)
    assert [len(r) for r in N] == val.tolist()


def _check_ring_is_ccw_fan(V, F, N):
    """Consecutive ring neighbours (w, u) of v must be next/prev of v in one face."""
    corners = set()
    for row in mesh.face_lists(F):
        s = len(row)
        for j, v in enumerate(row):
            corners.add((v, row[(j + 1) % s], row[(j - 1) % s]))
    bnd = set(mesh.boundary_vertices(F).tolist())
    for v, ring in enumerate(N):
        r = ring.tolist()
        pairs = zip(r, r[1:] + ([] if v in bnd else r[:1]))
        for w, u in pairs:
            assert (v, w, u) in corners, (v, r)


def test_vertex_neighbours_cube_and_mixed():
    V, F = cube()
    N = mesh.vertex_neighbours(F)
    assert [len(r) for r in N] == [3] * 8
    _check_ring_is_ccw_fan(V, F, N)
    V, F = mixed()
    N = mesh.vertex_neighbours(F)
    assert [len(r) for r in N] == mesh.valence(F).tolist()
    _check_ring_is_ccw_fan(V, F, N)
    assert N[1].tolist() == [7, 2, 0, 6]  # starts at boundary edge 1 -> 7
    V, F = grid(3, 3)
    Fh = np.delete(F, 4, axis=0)
    _check_ring_is_ccw_fan(V, Fh, mesh.vertex_neighbours(Fh))


def test_boundary_loops_grid():
    V, F = grid(3, 2)
    loops = mesh.boundary_loops(F)
    assert len(loops) == 1
    assert loops[0].tolist() == [0, 1, 2, 3, 7, 11, 10, 9, 8, 4]
    assert signed_area_xy(V, loops[0]) == pytest.approx(6.0)  # CCW outer boundary
    assert mesh.boundary_vertices(F).tolist() == [0, 1, 2, 3, 4, 7, 8, 9, 10, 11]
    assert len(mesh.boundary_edges(F)) == 10


def test_boundary_loops_grid_with_hole():
    V, F = grid(3, 3)
    F = np.delete(F, 4, axis=0)  # remove the middle face
    mesh.validate(V, F)
    loops = mesh.boundary_loops(F)
    assert [len(lp) for lp in loops] == [12, 4]
    assert sorted(loops[1].tolist()) == [5, 6, 9, 10]
    assert loops[1][0] == 5
    assert signed_area_xy(V, loops[0]) == pytest.approx(9.0)
    assert signed_area_xy(V, loops[1]) == pytest.approx(-1.0)  # hole runs clockwise
    # consecutive loop vertices are boundary edges
    B = {tuple(e) for e in mesh.boundary_edges(F).tolist()}
    for lp in loops:
        r = lp.tolist()
        assert all((a, b) in B for a, b in zip(r, r[1:] + r[:1]))


def test_corner_vertices():
    V, F = grid(3, 2)
    assert mesh.corner_vertices(V, F).tolist() == [0, 3, 8, 11]
    # L-shape: the re-entrant corner has 3 faces, so it is an edge vertex, not a corner
    V, F = grid(2, 2)
    F = F[[0, 1, 2]]  # drop the top-right face: vertices 4 is the re-entrant corner
    assert mesh.corner_vertices(V, F).tolist() == [0, 2, 5, 6, 7]
    assert 4 in mesh.boundary_vertices(F).tolist()


def test_mixed_mesh_sizes_and_triangulation():
    V, F = mixed()
    mesh.validate(V, F)
    assert F.shape == (3, 5)
    assert mesh.face_sizes(F).tolist() == [5, 4, 3]
    T, fi = mesh.triangulate(F, return_index=True)
    assert T.shape == (6, 3) and fi.tolist() == [0, 0, 0, 1, 1, 2]
    assert T[:3].tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4]]
    # orientation kept: all triangles CCW in the xy plane
    a = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])[:, 2]
    assert np.all(a > 0)
    assert np.allclose(mesh.face_normals(V, F), [[0, 0, 1]] * 3)
    loops = mesh.boundary_loops(F)
    assert loops[0].tolist() == [0, 5, 6, 1, 7, 2, 3, 4]
    C = mesh.face_centroids(V, F)
    assert np.allclose(C[0], [1.0, 0.8, 0.0])
    assert np.allclose(C[2], [7 / 3, 0.5, 0.0])


def test_face_normals_twisted_quad_closed_form():
    h = 0.3
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, h], [0, 1, 0]], float)
    F = np.array([[0, 1, 2, 3]])
    # corner-triangle normals derived by hand: (0,0,1), (0,-h,1)/a, (-h,-h,1)/b, (-h,0,1)/a
    a, b = np.sqrt(1 + h * h), np.sqrt(1 + 2 * h * h)
    n = np.array([0, 0, 1]) + np.array([0, -h, 1]) / a + np.array([-h, -h, 1]) / b \
        + np.array([-h, 0, 1]) / a
    n /= np.linalg.norm(n)
    assert np.allclose(mesh.face_normals(V, F)[0], n, atol=1e-15)
    # reversing the face flips the normal
    assert np.allclose(mesh.face_normals(V, F[:, ::-1])[0], -n, atol=1e-15)


def test_face_normals_tilted_plane_and_degenerate():
    rng = np.random.default_rng(1)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    V, F = grid(2, 2)
    Vr = V @ Q.T
    assert np.allclose(mesh.face_normals(Vr, F), Q[:, 2], atol=1e-14)
    Vd = np.zeros((3, 3))
    assert mesh.face_normals(Vd, [[0, 1, 2]]).tolist() == [[0.0, 0.0, 0.0]]


def test_merge_close_vertices():
    # two quads each with its own copy of the shared edge, 1e-9 apart
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0],
                  [1 + 1e-9, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1 - 1e-9, 0]], float)
    F = np.array([[0, 1, 2, 3], [4, 5, 6, 7]])
    V2, F2, I = mesh.merge_close_vertices(V, F, 1e-6)
    assert len(V2) == 6
    assert I.tolist() == [0, 1, 2, 3, 1, 4, 5, 2]
    assert F2.tolist() == [[0, 1, 2, 3], [1, 4, 5, 2]]
    assert np.array_equal(V2[1], V[1])  # representative keeps its exact coordinates
    mesh.validate(V2, F2)
    assert len(mesh.boundary_loops(F2)[0]) == 6
    # a quad with a collapsed edge becomes a triangle
    Vc = np.array([[0, 0, 0], [1, 0, 0], [1, 1e-9, 0], [0, 1, 0]], float)
    V3, F3, _ = mesh.merge_close_vertices(Vc, [[0, 1, 2, 3]], 1e-6)
    assert F3.tolist() == [[0, 1, 2]] and len(V3) == 3
    with pytest.raises(MeshError):
        mesh.merge_close_vertices(V, F, -1.0)
