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
