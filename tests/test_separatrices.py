"""Separatrices and patches: the motorcycle graph of the cross field's singular points."""
from __future__ import annotations

import numpy as np
import pytest

import pqcad
from pqcad.sketch.umbilics import find
from pqcad.topology import separatrices as sp
from pqcad.topology import singularities as sg
from conftest import FIX  # noqa: E402  (shared test paths)


def _graph(name, length=2.0, h=0.25):
    s = pqcad.load(FIX / f"{name}.step")
    g, psi, _ = sg.face_cross_field(s, length)
    S = sg.find_singularities(s, g, psi, find(s))
    fs = sp.FieldSampler(g, psi)
    lines = sp.motorcycle_graph(s, fs, S, h, 2 * s.size)
    edges = sp.graph_edges(s, lines)
    return s, S, lines, edges, [c for c, _ in sp.patch_cycles(edges, s)]


def _separatrices(lines):
    """Separatrices the lines stand for: a line between two singular points is two that met
    head on."""
    return sum(1 + (L.start[0] == "singularity" and L.end[0] == "singularity") for L in lines)


def _euler_ok(edges, patches):
    """A connected planar graph on a disc: nodes - edges + inner faces = 1."""
    nodes = {a for a, _, _ in edges} | {b for _, b, _ in edges}
    return len(nodes) - len(edges) + len(patches) == 1


def test_separatrices_leave_a_singular_point_radially_valence_many():
    """Each singular node of index k/4 has 4 - k separatrix directions, and the cross's arm
    there points along each (the defining property, checked a little way out)."""
    s = pqcad.load(FIX / "monkey_saddle.step")
    g, psi, _ = sg.face_cross_field(s, 2.0)
    fs = sp.FieldSampler(g, psi)
    for x in sg.find_singularities(s, g, psi, find(s)):
        D = sp.separatrix_directions(fs, x.uv, 0.3)
        assert len(D) == x.valence
        c = fs.cell(np.asarray(x.uv)[None])
        uv = np.asarray(x.uv) + sp._uv_step(0.3 * D, np.repeat(g.Su[c], len(D), 0), np.repeat(g.Sv[c], len(D), 0))
        A, _, _ = fs.arms(uv)
        best = np.abs(np.einsum("nkj,nj->nk", A, D)).max(axis=1)
        assert best.min() > np.cos(np.radians(3.0))


def test_ellipsoid_lemons_cut_the_face_into_four_sided_patches():
    """The half-ellipsoid: four valence-3 points (two per lemon), three separatrices each;
    the paired points are joined, the pairs joined across the middle (lines meeting head on
    are one line between the two points), the rest run to the rim: five patches, every one
    with four corners; the graph is planar (Euler)."""
    s, S, lines, edges, patches = _graph("half_ellipsoid")
    assert [x.valence for x in S] == [3, 3, 3, 3] and _separatrices(lines) == 12
    assert all(L.end[0] in ("singularity", "line", "boundary") for L in lines)
    assert len(patches) == 5 and _euler_ok(edges, patches)
    assert [len(sp.patch_corners(s, c, 0.5)) for c in patches] == [4] * 5


def test_monkey_saddle_star_separatrices_meet_and_reach_the_boundary():
    """The monkey saddle: two valence-5 points; the two separatrices between them meet head
    on (one line of the graph joins them); the other eight reach the boundary. Every patch has
    three or four corners, and the graph is planar (Euler)."""
    s, S, lines, edges, patches = _graph("monkey_saddle")
    assert [x.valence for x in S] == [5, 5] and _separatrices(lines) == 10 and len(lines) == 9
    assert sum(L.end[0] == "boundary" for L in lines) == 8
    assert sum(L.end == ("singularity", 1 - L.start[1]) for L in lines) == 1
    assert _euler_ok(edges, patches)
    assert all(3 <= len(sp.patch_corners(s, c, 0.5)) <= 4 for c in patches)


def test_square_plate_with_a_hole_four_sided_patches(tmp_path):
    """A flat 20 m square plate with a round hole 10 m across: no curvature, so the cross
    field is the boundary's alone; Poincare-Hopf (the square's four corners turn once, the
    hole not at all) asks for index -1 inside, four valence-5 points, one on each diagonal
    (the plate's symmetry); their separatrices cut it into 12 patches, every one four-sided
    (the layout is built, not refused), and the mesh is symmetric about both axes."""
    from pqcad.cad import make
    from pqcad.cad.io import write_step
    from pqcad.geometry import analytic
    from pqcad.topology.patches import patch_layout

    P = analytic.MongePatch("plate", (-10.0, 10.0), (-10.0, 10.0), degree=1, **analytic._poly({(0, 0): 0.0}))
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    hole = np.column_stack([0.5 + 0.25 * np.cos(-t), 0.5 + 0.25 * np.sin(-t)])
    write_step(tmp_path / "plate.step", make.trimmed_face(make.geom_bspline(P.bspline()), [hole], natural_outer=True),
               "m")
    s = pqcad.load(tmp_path / "plate.step")
    V, F, uv, info = patch_layout(s, 1.0, 1, ())
    sing = info["singularities"]
    assert [x["valence"] for x in sing] == [5, 5, 5, 5] and info["patches"] == 12
    for x in sing:  # on a diagonal, between the hole (r = 5) and the corner
        px, py = x["position"][:2]
        assert abs(abs(px) - abs(py)) <= 0.5 and 5.0 < np.hypot(px, py) < 10.0 * np.sqrt(2)
    from scipy.spatial import cKDTree

    for axis in (0, 1):
        W = V.copy()
        W[:, axis] *= -1
        assert cKDTree(V).query(W)[0].max() <= 0.1
