"""Tests of the ``pqcad`` command line (pqcad/cli.py) on real files with real OpenCascade.

Bad input must give exit code 2, one ``pqcad: <file>: <problem>`` line on stderr and no
traceback; happy paths are checked against values computed independently here. The CLI
runs as a subprocess (``python -m pqcad.cli``) where the whole process matters (exit
code, streams, no traceback, OCCT chatter) and in-process through ``pqcad.cli.main``
otherwise (OCP costs ~1.5 s per interpreter). ``capfd`` is used in-process so that output
written by OpenCascade's C++ side to file descriptor 1/2 is seen too.
"""
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pqcad import cli
from pqcad.mesh import io as meshio
from pqcad import mesh as mesh_mod
from conftest import ROOT, FIX, REAL  # noqa: E402  (shared test paths)
FIXTURES = FIX

WAVE_STEP = FIXTURES / "wave_roof.step"


# ----------------------------------------------------------------------------- helpers
def run_cli(*args, cwd=ROOT):
    """``python -m pqcad.cli ARGS`` in a fresh interpreter (without PQCAD_DEBUG)."""
    env = {k: v for k, v in os.environ.items() if k != "PQCAD_DEBUG"}
    return subprocess.run([sys.executable, "-m", "pqcad.cli", *map(str, args)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=120)


def run_main(capfd, *args):
    """``pqcad.cli.main(ARGS)`` in this process: (exit code, stdout, stderr)."""
    os.environ.pop("PQCAD_DEBUG", None)
    code = cli.main([str(a) for a in args])
    out, err = capfd.readouterr()
    return code, out, err


def assert_one_line_error(code, out, err, path, *words, stdout_empty=True):
    """Exit 2, stderr exactly one ``pqcad: `` line naming ``path``, no traceback."""
    assert code == 2, (code, out, err)
    assert "Traceback" not in out and "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one stderr line, got {lines!r}"
    line = lines[0]
    assert line.startswith("pqcad: "), line
    assert str(path) in line, f"{path} not named in {line!r}"
    for w in words:
        assert w.lower() in line.lower(), f"{w!r} not in {line!r}"
    if stdout_empty:
        assert out == "", f"stdout should be empty on an input error, got {out!r}"
    return line


def grid_faces(nu, nv):
    """Quads of an (nu x nv)-vertex grid, vertex (i, j) at index i*nv + j."""
    idx = np.arange(nu * nv).reshape(nu, nv)
    return np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)


def plane_distance_rp(V, F):
    """Independent planarity estimate: distance of every corner to the plane of the other
    three (cross product) over the diagonal through that corner, maximised per quad."""
    P = V[F]
    out = np.zeros(len(F))
    for i in range(4):
        a, b, c = P[:, (i + 1) % 4], P[:, (i + 2) % 4], P[:, (i + 3) % 4]
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        d = np.abs(np.einsum("ij,ij->i", P[:, i] - a, n))
        diag = np.linalg.norm(P[:, i] - P[:, (i + 2) % 4], axis=1)
        out = np.maximum(out, d / diag)
    return out


@pytest.fixture(scope="module")
def box_step(tmp_path_factory):
    """A STEP file holding only a 1 x 2 x 3 solid box (six planes), written by OCP directly."""
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.IFSelect import IFSelect_ReturnStatus
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer

    path = tmp_path_factory.mktemp("box") / "box.step"
    writer = STEPControl_Writer()
    writer.Transfer(BRepPrimAPI_MakeBox(1.0, 2.0, 3.0).Shape(), STEPControl_AsIs)
    assert writer.Write(str(path)) == IFSelect_ReturnStatus.IFSelect_RetDone
    return path


@pytest.fixture(scope="module")
def quad_obj(tmp_path_factory):
    """A valid one-quad OBJ (any mesh would do: the surface/reference is what fails)."""
    path = tmp_path_factory.mktemp("quad") / "mesh.obj"
    meshio.write_obj(path, np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float), [[0, 1, 2, 3]])
    return path


@pytest.fixture(scope="module")
def text_step_run(tmp_path_factory):
    """A plain text file renamed .step, run through ``pqcad info`` once."""
    path = tmp_path_factory.mktemp("text") / "notes.step"
    path.write_text("This is a shopping list, not a STEP file.\nmilk\neggs\n")
    return path, run_cli("info", path)


@pytest.fixture(scope="module")
def wave_surface():
    from pqcad.cad import load_surface

    return load_surface(WAVE_STEP)


# ----------------------------------------------------------------------------- bad input
def test_missing_file(tmp_path):
    path = tmp_path / "no_such_roof.step"
    p = run_cli("info", path)
    assert_one_line_error(p.returncode, p.stdout, p.stderr, path, "not found")


def test_empty_step_file(tmp_path):
    path = tmp_path / "empty.step"
    path.write_bytes(b"")
    p = run_cli("info", path)
    assert_one_line_error(p.returncode, p.stdout, p.stderr, path, "empty")


def test_text_file_renamed_step(text_step_run):
    path, p = text_step_run
    assert_one_line_error(p.returncode, p.stdout, p.stderr, path, "not a readable STEP")


def test_text_file_renamed_step_keeps_stdout_clean(text_step_run):
    _, p = text_step_run
    assert p.returncode == 2
    assert p.stdout == ""


def test_box_step_info_lists_six_planes(box_step):
    p = run_cli("info", box_step)
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""
    assert "Traceback" not in p.stdout
    assert "unit mm" in p.stdout and "6 face(s)" in p.stdout
    rows = [line.split() for line in p.stdout.splitlines() if re.match(r"^\s+\d+\s+-?\d+\s+\S+\s", line)]
    assert len(rows) == 6, p.stdout
    assert [r[2] for r in rows] == ["plane"] * 6
    # face areas of a 1 x 2 x 3 box, in the table's area column
    assert sorted(float(r[7]) for r in rows) == pytest.approx([2, 2, 3, 3, 6, 6], rel=1e-9)


def test_check_against_box_has_no_freeform_face(box_step, quad_obj):
    p = run_cli("check", quad_obj, "--surface", box_step)
    line = assert_one_line_error(p.returncode, p.stdout, p.stderr, box_step)
    assert re.search(r"no (freeform|curved)", line), line
    assert "plane" in line


def test_obj_face_index_out_of_range(tmp_path):
    path = tmp_path / "bad_index.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 9\n")
    p = run_cli("check", path)
    assert_one_line_error(p.returncode, p.stdout, p.stderr, path, "out of range", "line 5")


def test_obj_nan_coordinate(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3 4\n")
    p = run_cli("check", path)
    line = assert_one_line_error(p.returncode, p.stdout, p.stderr, path, "line 3")
    assert "nan" in line.lower() or "non-finite" in line.lower(), line


def test_unknown_option_is_a_usage_error():
    p = run_cli("info", WAVE_STEP, "--bogus-option")
    assert p.returncode == 2
    assert "Traceback" not in p.stdout + p.stderr
    assert p.stdout == ""
    lines = p.stderr.splitlines()
    pq = [line for line in lines if line.startswith("pqcad: ")]
    assert len(pq) == 1, lines
    assert "--bogus-option" in pq[0] and "unrecognized" in pq[0]
    assert lines[-1] == pq[0]
    assert all(line.startswith(("usage:", " ")) for line in lines[:-1]), lines


def test_no_command_prints_help_exit_2(capfd):
    code, out, err = run_main(capfd)
    assert code == 2
    assert "usage: pqcad" in out and "info" in out and "check" in out


def test_info_face_out_of_range(capfd):
    code, out, err = run_main(capfd, "info", WAVE_STEP, "--face", "3")
    assert_one_line_error(code, out, err, WAVE_STEP, "face 3", "0..0")


def test_check_reference_with_other_vertex_count(tmp_path, capfd):
    V, F = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float), [[0, 1, 2, 3]]
    mesh, ref = tmp_path / "mesh.obj", tmp_path / "ref.obj"
    meshio.write_obj(mesh, V, F)
    meshio.write_obj(ref, np.vstack([V, [[2, 0, 0]]]), mesh_mod.pad_faces([[0, 1, 2, 3], [1, 4, 2]]))
    code, out, err = run_main(capfd, "check", mesh, "--reference", ref)
    assert_one_line_error(code, out, err, ref, "5 vertices", "4")


def test_iges_unknown_unit_name_names_the_file(tmp_path, capfd):
    """IGES global parameter 14 = 3 means 'unit named in parameter 15'; an unknown name must
    be reported like every other bad input: one line naming the file."""
    lines = (FIXTURES / "torus_patch.iges").read_text().split("\n")
    g3 = next(i for i, line in enumerate(lines) if line[72:80] == "G0000003")
    body = lines[g3][:72].rstrip()
    assert ",2,2HMM," in body  # flag 2 = millimetres in the fixture
    lines[g3] = body.replace(",2,2HMM,", ",3,5HFURLG,").ljust(72) + lines[g3][72:]
    path = tmp_path / "furlongs.iges"
    path.write_text("\n".join(lines))
    code, out, err = run_main(capfd, "info", path)
    assert_one_line_error(code, out, err, path, "FURLG")


# ----------------------------------------------------------------------------- info
def test_info_wave_roof_text():
    p = run_cli("info", "fixtures/wave_roof.step")
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""
    out = p.stdout
    assert out.startswith("fixtures/wave_roof.step: STEP, unit m, 1 face(s)")
    assert "bounding box [0, -12, 3.74] .. [120, 12, 9.8] m" in out
    row = [line for line in out.splitlines() if re.match(r"^\s+0\s+0\s", line)]
    assert len(row) == 1, out
    f = row[0].split()
    assert f[2:7] == ["bspline", "3x3", "61x15", "no", "no"]


def gauss_area(surface, n=6):
    """Area of an untrimmed B-spline face: composite Gauss-Legendre (n points per knot
    span in u and v) of |Su x Sv|, from pqcad's numpy evaluator of the file's B-spline."""
    x, w = np.polynomial.legendre.leggauss(n)

    def nodes(knots):
        k = np.unique(knots)
        a, b = k[:-1, None], k[1:, None]
        return ((a + b) / 2 + (b - a) / 2 * x).ravel(), ((b - a) / 2 * w).ravel()

    u, wu = nodes(surface.data.uknots)
    v, wv = nodes(surface.data.vknots)
    U, Vv = np.meshgrid(u, v, indexing="ij")
    d = surface.evaluate(np.column_stack([U.ravel(), Vv.ravel()]), 1)
    jac = np.linalg.norm(np.cross(d["Su"], d["Sv"]), axis=1).reshape(U.shape)
    return float(wu @ jac @ wv)


def test_info_wave_roof_json(capfd, wave_surface):
    code, out, err = run_main(capfd, "info", WAVE_STEP, "--json")
    assert code == 0 and err == ""
    info = json.loads(out)
    assert info["format"] == "step" and info["unit"] == "m"
    assert info["n_faces"] == 1 and len(info["faces"]) == 1
    f = info["faces"][0]
    assert f["type"] == "bspline"
    assert f["degree"] == [3, 3] and f["poles"] == [61, 15]
    assert f["rational"] is False and f["trimmed"] is False
    bb = np.array(info["bbox"])
    assert bb[3:] - bb[:3] == pytest.approx([120.0, 24.0, 6.06], abs=0.01)  # metres, not mm
    area = gauss_area(wave_surface)
    assert area > 120 * 24  # an undulating roof is larger than its plan
    assert f["area"] == pytest.approx(area, rel=1e-6)  # brief asks 1e-3; both agree far better
    # a coarse rule differs: the comparison can tell a wrong area from a right one
    assert abs(gauss_area(wave_surface, n=1) - area) > 1e-6 * area


def test_info_trimmed_freeform_json(capfd):
    code, out, err = run_main(capfd, "info", FIXTURES / "trimmed_freeform.step", "--json")
    assert code == 0 and err == ""
    info = json.loads(out)
    assert info["unit"] == "m" and info["n_faces"] == 1
    f = info["faces"][0]
    assert f["type"] == "bspline" and f["trimmed"] is True
    # the trim (ellipse with a hole) leaves much less than the 40 m x 30 m patch
    assert 0 < f["area"] < 0.7 * 40 * 30


def test_info_fuselage_in_feet(capfd):
    """The generated fuselage (scripts/make_fixtures.py): 8 rational B-spline faces in feet; its
    length is the spheroid's major axis, 2 x 60 ft, in the file's own unit (not 36,576 mm)."""
    path = FIX / "fuselage_ft.step"
    code, out, err = run_main(capfd, "info", path, "--json")
    assert code == 0 and err == ""
    info = json.loads(out)
    assert info["unit"] == "ft"
    assert info["n_faces"] == 8
    assert [f["type"] for f in info["faces"]] == ["bspline"] * 8
    assert all(f["rational"] is True for f in info["faces"])
    bb = info["bbox"]
    assert bb[3] - bb[0] == pytest.approx(2 * 60.0, rel=1e-3)
    assert bb[4] - bb[1] == pytest.approx(2 * 10.0, rel=1e-3)


def test_info_iges_torus_in_mm(capfd):
    code, out, err = run_main(capfd, "info", FIXTURES / "torus_patch.iges", "--json")
    assert code == 0 and err == ""
    info = json.loads(out)
    assert info["format"] == "iges" and info["unit"] == "mm"
    assert info["n_faces"] == 1 and info["faces"][0]["rational"] is True
    bb = info["bbox"]
    # R + r = 11000 mm ring radius, tube radius 3000 mm
    assert [bb[3], bb[4], bb[2], bb[5]] == pytest.approx([11000, 11000, -3000, 3000], rel=1e-6)


# ----------------------------------------------------------------------------- check
def test_check_planar_grid(tmp_path, capfd):
    n = 10
    X, Y = np.meshgrid(np.arange(n + 1) * 1.5, np.arange(n + 1) * 0.75, indexing="ij")
    V = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, 2.0)])
    F = grid_faces(n + 1, n + 1)
    path = tmp_path / "flat.obj"
    meshio.write_obj(path, V, F)
    code, out, err = run_main(capfd, "check", path, "--json")
    assert code == 0 and err == ""
    rep = json.loads(out)
    assert rep["n_vertices"] == 121 and rep["n_faces"] == 100 and rep["face_sizes"] == {"4": 100}
    assert rep["n_boundary_loops"] == 1
    rp = rep["metrics"]["relative_planarity"]
    assert rp["count"] == 100 and rp["max"] == 0.0
    assert rep["metrics"]["absolute_planarity"]["max"] == 0.0
    assert rep["metrics"]["face_area"]["max"] == pytest.approx(1.5 * 0.75)
    # the text report says the same
    code, out, err = run_main(capfd, "check", path)
    assert code == 0 and err == ""
    assert "121 vertices, 100 faces (100 quads)" in out
    assert "max relative planarity 0% " in out


def test_check_wave_roof_grid_against_its_surface(tmp_path, wave_surface):
    nu, nv = 25, 7
    U, Vv = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv), indexing="ij")
    V = wave_surface.points(np.column_stack([U.ravel(), Vv.ravel()]))
    F = grid_faces(nu, nv)
    path = tmp_path / "wave_grid.obj"
    meshio.write_obj(path, V, F)
    p = run_cli("check", path, "--surface", "fixtures/wave_roof.step", "--json")
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""
    rep = json.loads(p.stdout)
    assert rep["surface"] == "fixtures/wave_roof.step"
    sd = rep["metrics"]["surface_distance"]
    assert sd["count"] == nu * nv
    assert sd["max"] < 1e-6  # metres: the vertices lie on the surface
    rp = rep["metrics"]["relative_planarity"]
    assert rp["count"] == (nu - 1) * (nv - 1)
    expected = plane_distance_rp(V, F).max()
    assert expected > 1e-3  # a doubly curved roof: its grid quads are not planar
    assert rp["max"] == pytest.approx(expected, rel=1e-6)


def test_check_reference_displacement(tmp_path, capfd):
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    mesh, ref = tmp_path / "moved.obj", tmp_path / "ref.obj"
    meshio.write_obj(ref, V, [[0, 1, 2, 3]])
    meshio.write_obj(mesh, V + [[0, 0, 0], [0, 0, 0.3], [0, 0.4, 0], [0, 0, 0]], [[0, 1, 2, 3]])
    code, out, err = run_main(capfd, "check", mesh, "--reference", ref, "--json")
    assert code == 0 and err == ""
    d = json.loads(out)["metrics"]["displacement"]
    assert d["count"] == 4 and d["max"] == pytest.approx(0.4) and d["min"] == 0.0
