"""Tests of pqcad.mesh.io: OBJ/PLY reading and writing."""
import os
import stat

import numpy as np
import pytest


from pqcad import mesh
from pqcad.mesh import io as meshio  # noqa: E402
from pqcad.errors import MeshError  # noqa: E402


def awkward_mesh():
    """Mixed tri/quad/pentagon mesh with coordinates that need all 17 digits."""
    V = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [1, 2, 0], [0, 1, 0],
                  [0, -1, 0], [2, -1, 0], [3, 0.5, 0]], float)
    V = V + np.array([0.1, 1 / 3, -0.0])
    V[0, 2] = -0.0
    V[1, 2] = 1e-300
    V[2, 2] = 5e-324  # smallest subnormal
    V[3, 2] = 123456789.12345679
    V[4] *= np.pi
    V[7, 2] = -2.0 ** -40
    F = mesh.pad_faces([[0, 1, 2, 3, 4], [5, 6, 1, 0], [1, 7, 2]])
    return V, F


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


# ---------------------------------------------------------------- OBJ
def test_obj_round_trip_exact(tmp_path):
    V, F = awkward_mesh()
    p = tmp_path / "m.obj"
    meshio.write_obj(p, V, F, header="pqcad test\nsecond line")
    text = p.read_text()
    assert text.startswith("# pqcad test\n# second line\n")
    assert "f 1 2 3 4 5\n" in text and "f 2 8 3\n" in text
    V2, F2 = meshio.read_obj(p)
    assert V2.dtype == np.float64 and F2.dtype == np.int64
    assert np.array_equal(bits(V2), bits(V))  # every float bit, including -0.0
    assert np.array_equal(F2, F)
    assert [f for f in os.listdir(tmp_path)] == ["m.obj"]  # no temporary left behind


def test_obj_slash_forms_negative_indices_and_ignored_statements(tmp_path):
    p = write(tmp_path, "slash.obj", """# exported by something
mtllib x.mtl
o thing
v 0 0 0
v 1 0 0 1.0
v 1 1 0
v 0 1 0 0.5 0.5 0.5
vt 0 0
vt 1 0
vn 0 0 1
g group
usemtl red
s off
f 1/1/1 2/2/1 3/1/1 4/2/1
v 2 0 0
v 2 1 0
f -5//1 -2//1 -1//1 -4//1
v 3 0.5 0
f 5/1 \\
  7/2 6/1
l 1 2
""")
    V, F = meshio.read_obj(p)
    assert V.shape == (7, 3)
    assert V[1].tolist() == [1.0, 0.0, 0.0] and V[3].tolist() == [0.0, 1.0, 0.0]
    assert F.tolist() == [[0, 1, 2, 3], [1, 4, 5, 2], [4, 6, 5, -1]]
    mesh.validate(V, F)


@pytest.mark.parametrize("text,words", [
    ("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", ["line 3", "non-finite"]),
    ("v 0 0 0\nv 1 0 0\nv inf 1 0\nf 1 2 3\n", ["line 3", "non-finite"]),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n", ["line 5", "index 4", "out of range"]),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", ["line 4", "index -4", "out of range"]),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", ["line 4", "index 0"]),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x/1\n", ["line 4", "x/1"]),
    ("v 0 0 0\nv 1 0\n", ["line 2", "3 coordinates"]),
    ("v 0 0 0\nv 1 zero 0\n", ["line 2", "bad vertex coordinate"]),
    ("v 0 0 0\nv 1 0 0\nf 1 2\n", ["line 3", "2 vertices"]),
    ("# only a comment\n\n", ["empty"]),
    ("", ["empty"]),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", ["no faces"]),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 0 -1 0\n"
     "f 1 2 3\nf 2 1 5\nf 1 2 4\n", ["non-manifold edge (0, 1)"]),
])
def test_obj_errors_name_file_and_line(tmp_path, text, words):
    p = write(tmp_path, "bad.obj", text)
    with pytest.raises(MeshError) as ei:
        meshio.read_obj(p)
    msg = str(ei.value)
    assert msg.startswith(str(p) + ": ") and "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_obj_missing_file(tmp_path):
    with pytest.raises(MeshError, match="nope.obj: file not found"):
        meshio.read_obj(tmp_path / "nope.obj")
    with pytest.raises(MeshError, match="folder"):
        meshio.read_obj(tmp_path)


def test_write_obj_protect_and_atomic(tmp_path):
    V, F = awkward_mesh()
    src = tmp_path / "in.obj"
    meshio.write_obj(src, V, F)
    before = src.read_bytes()
    with pytest.raises(MeshError, match="refusing to overwrite"):
        meshio.write_obj(src, V * 2, F, protect=[src])
    with pytest.raises(MeshError, match="refusing to overwrite"):  # same file, other spelling
        meshio.write_obj(tmp_path / "." / "in.obj", V * 2, F, protect=[str(src)])
    assert src.read_bytes() == before
    out = tmp_path / "out.obj"
    meshio.write_obj(out, V, F, protect=[src])
    meshio.write_obj(out, V * 2, F, protect=[src])  # overwriting a non-protected file is fine
    assert np.array_equal(meshio.read_obj(out)[0], V * 2)
    assert sorted(os.listdir(tmp_path)) == ["in.obj", "out.obj"]
    ref = tmp_path / "ref.txt"
    ref.write_text("x")
    assert stat.S_IMODE(out.stat().st_mode) == stat.S_IMODE(ref.stat().st_mode)
    with pytest.raises(MeshError, match="does not exist"):
        meshio.write_obj(tmp_path / "no" / "x.obj", V, F)


def test_write_obj_refuses_bad_arrays(tmp_path):
    V, F = awkward_mesh()
    Vn = V.copy()
    Vn[3, 1] = np.nan
    with pytest.raises(MeshError, match="non-finite.*vertex 3"):
        meshio.write_obj(tmp_path / "x.obj", Vn, F)
    with pytest.raises(MeshError, match="out of range"):
        meshio.write_obj(tmp_path / "x.obj", V, F + 10)
    assert os.listdir(tmp_path) == []


# ---------------------------------------------------------------- PLY
def test_ply_round_trip_exact_with_colours(tmp_path):
    V, F = awkward_mesh()
    C = np.array([[0, 255, 0], [255, 255, 0], [255, 0, 0]], dtype=np.uint8)
    p = tmp_path / "m.ply"
    meshio.write_ply(p, V, F, face_colors=C, header="planarity")
    text = p.read_text()
    assert text.startswith("ply\nformat ascii 1.0\ncomment planarity\n")
    assert "property uchar red\n" in text and "property double x\n" in text
    assert "\n5 0 1 2 3 4 0 255 0\n" in text
    V2, F2, C2 = meshio.read_ply(p, return_colors=True)
    assert np.array_equal(bits(V2), bits(V))
    assert np.array_equal(F2, F)
    assert C2.dtype == np.uint8 and np.array_equal(C2, C)
    V3, F3 = meshio.read_ply(p)
    assert np.array_equal(F3, F)


def test_ply_without_colours_and_errors(tmp_path):
    V, F = awkward_mesh()
    p = tmp_path / "plain.ply"
    meshio.write_ply(p, V, F)
    assert "red" not in p.read_text()
    assert meshio.read_ply(p, return_colors=True)[2] is None
    with pytest.raises(MeshError, match=r"shape \(3, 3\)"):
        meshio.write_ply(tmp_path / "c.ply", V, F, face_colors=np.zeros((2, 3)))
    with pytest.raises(MeshError, match="0..255"):
        meshio.write_ply(tmp_path / "c.ply", V, F, face_colors=np.full((3, 3), 300))
    b = write(tmp_path, "bin.ply", "ply\nformat binary_little_endian 1.0\nend_header\n")
    with pytest.raises(MeshError, match="bin.ply: only ASCII"):
        meshio.read_ply(b)
    t = write(tmp_path, "short.ply", "ply\nformat ascii 1.0\nelement vertex 3\n"
              "property float x\nproperty float y\nproperty float z\nelement face 1\n"
              "property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n")
    with pytest.raises(MeshError, match="short.ply: file ends early"):
        meshio.read_ply(t)
    with pytest.raises(MeshError, match="refusing"):
        meshio.write_ply(p, V, F, protect=[p])


def test_plain_obj_fast_read_equals_the_line_reader(tmp_path):
    """A plain OBJ (pqcad's own) is read by a few array operations; the same file with one
    line indented goes line by line: both give the same arrays and unit."""
    rng = np.random.default_rng(4)
    k = 30
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    V = rng.standard_normal(((k + 1) ** 2, 3)) * 1e3
    plain = tmp_path / "plain.obj"
    meshio.write_obj(plain, V, F, header="a grid", unit="mm")
    text = plain.read_text()
    assert meshio._read_obj_plain(text, plain) is not None
    indented = tmp_path / "indented.obj"
    indented.write_text(text.replace("\nv ", "\n  v ", 1))
    assert meshio._read_obj_plain(indented.read_text(), indented) is None
    a, b = meshio.read_obj(plain, with_unit=True), meshio.read_obj(indented, with_unit=True)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2] == "mm"
    assert np.array_equal(a[0], V) and np.array_equal(a[1], F)
    # mixed face sizes, slashes, a comment after a statement: line by line, the same meaning
    mixed = tmp_path / "mixed.obj"
    mixed.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nf 1 2 3 4\nf 2/1 5/2 3/3 # tri\n")
    assert meshio._read_obj_plain(mixed.read_text(), mixed) is None
    Vm, Fm = meshio.read_obj(mixed)
    assert Fm.tolist() == [[0, 1, 2, 3], [1, 4, 2, -1]]
