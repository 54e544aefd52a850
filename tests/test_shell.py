"""How the faces of a file meet (pqcad.cad.shell): joins, creases, free edges, after sewing.

Checked against geometry made here with a known crease angle (written to STEP and read back)
and on the real multi-face files: the fuselage (8 faces, no shell: sewing closes it) and the
OptiWISE hull (12 faces in one shell).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakePolygon
from OCP.gp import gp_Pnt

from pqcad import cli
from pqcad.cad import make_compound, read_cad, write_step
from pqcad.cad.shell import shell_topology
from conftest import REAL, needs_real  # noqa: E402  (shared test paths)


def _quad(P):
    poly = BRepBuilderAPI_MakePolygon()
    for p in P:
        poly.Add(gp_Pnt(*map(float, p)))
    poly.Close()
    return BRepBuilderAPI_MakeFace(poly.Wire(), True).Face()


def _folded_pair(path, angle_deg):
    """Two 2 x 3 m rectangles sharing the 3 m edge x = 2, the second turned up by ``angle_deg``."""
    a = math.radians(angle_deg)
    A = [(0, 0, 0), (2, 0, 0), (2, 3, 0), (0, 3, 0)]
    B = [(2, 0, 0), (2 + 2 * math.cos(a), 0, 2 * math.sin(a)), (2 + 2 * math.cos(a), 3, 2 * math.sin(a)), (2, 3, 0)]
    write_step(path, make_compound([_quad(A), _quad(B)]), unit="m")
    return read_cad(path)


@pytest.mark.parametrize("angle", [30.0, 3.0])
def test_two_faces_at_a_known_angle(tmp_path, angle):
    cad = _folded_pair(tmp_path / "fold.step", angle)
    st = shell_topology(cad)
    assert [j.faces for j in st.joins] == [(0, 1)]
    j = st.joins[0]
    assert j.length == pytest.approx(3.0, rel=1e-9) and j.gap < 1e-9
    assert j.angle_deg == pytest.approx(angle, abs=1e-6)
    assert j.crease == (angle > 5.0) and len(st.creases) == (1 if angle > 5.0 else 0)
    assert st.free_edges == 6 and st.free_length == pytest.approx(2 * 2 + 2 * 2 + 3 + 3, rel=1e-9)
    assert st.components() == [[0, 1]]
    assert not shell_topology(cad, crease_deg=45.0).creases


def test_faces_apart_are_not_joined(tmp_path):
    A = [(0, 0, 0), (2, 0, 0), (2, 3, 0), (0, 3, 0)]
    B = [(2.5, 0, 0), (4, 0, 0), (4, 3, 0), (2.5, 3, 0)]  # 0.5 m away
    write_step(tmp_path / "apart.step", make_compound([_quad(A), _quad(B)]), unit="m")
    st = shell_topology(read_cad(tmp_path / "apart.step"))
    assert st.joins == [] and st.components() == [[0], [1]] and st.free_edges == 8


@needs_real
def test_fuselage_faces_sew_into_one_closed_shell():
    cad = read_cad(REAL / "occt_bug28366_fuselage.stp")
    assert set(cad.shell_of_face) == {-1}  # no shell in the file: sewing makes it
    st = shell_topology(cad)
    assert len(cad.faces) == 8 and st.components() == [list(range(8))]
    assert st.free_edges == 0  # closed
    size = 200.0  # ft, the fuselage is about 160 ft long
    assert max(j.gap for j in st.joins) < 1e-6 * size
    # every face meets its neighbours smoothly along its long sides
    smooth = [j for j in st.joins if j.length > 10.0]
    assert smooth and max(j.angle_deg for j in smooth) < 0.5


@needs_real
def test_optiwise_hull_lists_its_creases_and_the_cli_prints_them(capsys):
    path = REAL / "neumannkelvin_optiwise_hull.step"
    st = shell_topology(read_cad(path))
    assert st.components() == [list(range(12))]
    assert st.creases and all(j.angle_deg > 5.0 for j in st.creases)
    assert any(not j.crease for j in st.joins)  # the freeform hull faces meet tangentially
    assert cli.main(["info", str(path), "--shell", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)["shell"]
    assert d["creases"] == len(st.creases) and len(d["joins"]) == len(st.joins)
    assert np.isclose(d["free_length"], st.free_length)
