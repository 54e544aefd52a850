"""Warped quads split into triangle pairs (:func:`pqcad.mesh.split_quads`,
:func:`pqcad.planarize.split.split_warped`): the diagonal, the orientation, the budget, and
a real solve that reaches its target only once the quads no flat quad can replace are split."""
import numpy as np
import pytest

from pqcad.mesh import face_normals, face_sizes, split_quads
from pqcad.mesh.metrics import relative_planarity
from pqcad.planarize import planarize
from pqcad.planarize.split import SplitOptions, split_warped


def _min_angles_deg(V, T):
    out = []
    for t in T:
        P = V[t[:3]]
        for i in range(3):
            a, b = P[(i + 1) % 3] - P[i], P[(i + 2) % 3] - P[i]
            out.append(np.degrees(np.arccos(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b))))
    return min(out)


def test_split_quads_cuts_the_rhombus_along_its_short_diagonal_and_keeps_orientation():
    """A rhombus of 30 deg: along the short diagonal the triangles' angles are 30, 75, 75;
    along the long one 15, 15, 150. The pair keeps the quad's normal; the other faces stay
    first, in order, and ``origin`` names the quad for both triangles."""
    a = np.radians(30.0)
    V = np.array([[0, 0, 0], [1, 0, 0], [1 + np.cos(a), np.sin(a), 0], [np.cos(a), np.sin(a), 0],
                  [3, 0, 0], [4, 0, 0], [4, 1, 0], [3, 1, 0.2]], float)
    F = np.array([[4, 5, 6, 7], [0, 1, 2, 3]])
    F2, origin = split_quads(V, F, [1])
    assert F2.shape == (3, 4) and (F2[0] == F[0]).all()
    assert origin.tolist() == [0, 1, 1]
    assert (face_sizes(F2[1:]) == 3).all() and set(F2[1:, :3].ravel()) == {0, 1, 2, 3}
    # the short diagonal joins the obtuse corners 1 and 3
    assert all({1, 3} <= set(t[:3]) for t in F2[1:])
    assert np.isclose(_min_angles_deg(V, F2[1:]), 30.0)
    n = face_normals(V, F2)
    assert np.allclose(n[1:], [0, 0, 1])
    with pytest.raises(ValueError):
        split_quads(V, F2, [1])


def _grid_with_lifted_corners(k=4, lift=(0,)):
    """A flat k x k grid of unit quads with some outer corner vertices lifted by 0.5: each
    lifted corner warps the one quad it belongs to."""
    x = np.arange(k + 1, dtype=float)
    V = np.array([[xi, yi, 0.0] for yi in x for xi in x])
    corners = [0, k, k * (k + 1), (k + 1) ** 2 - 1]
    for c in lift:
        V[corners[c], 2] = 0.5
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    F = np.array([[idx[j, i], idx[j, i + 1], idx[j + 1, i + 1], idx[j + 1, i]] for j in range(k) for i in range(k)])
    return V, F


def _held(V):
    """Every vertex but the middle one (in four flat quads) fixed."""
    return np.setdiff1d(np.arange(len(V)), [len(V) // 2])


def _fixed_solve(V):
    """A real fast solve with the vertices held: only the faces can change the outcome."""
    return lambda F: planarize(V, F, 0.01, fixed=_held(V))


def test_split_warped_within_budget_reaches_the_target_with_every_vertex_held():
    V, F = _grid_with_lifted_corners(4, lift=(0, 3))
    first = planarize(V, F, 0.01, fixed=_held(V))
    assert not first.converged and (relative_planarity(V, F) > 0.01).sum() == 2
    values = lambda W, G: relative_planarity(W, G)  # noqa: E731
    # two warped quads of 16: a 10 % budget allows one, so the split is refused
    assert split_warped(F, first, _fixed_solve(V), values, 0.01, SplitOptions(share=0.10)) is None
    got = split_warped(F, first, _fixed_solve(V), values, 0.01, SplitOptions(share=0.125))
    assert got is not None and got.result.converged
    warped = np.flatnonzero(relative_planarity(V, F) > 0.01)
    assert got.split.tolist() == warped.tolist()
    assert len(got.F) == 18 and (face_sizes(got.F) == 3).sum() == 4
    assert sorted(np.unique(got.origin[face_sizes(got.F) == 3]).tolist()) == warped.tolist()
    assert relative_planarity(got.result.V, got.F).max() <= 0.01


def test_split_warped_never_splits_with_a_zero_share():
    V, F = _grid_with_lifted_corners(4, lift=(1,))
    first = planarize(V, F, 0.01, fixed=_held(V))
    assert split_warped(F, first, _fixed_solve(V), relative_planarity, 0.01, SplitOptions(share=0.0)) is None


def _twisted_grid(c):
    x = np.arange(5, dtype=float)
    V = np.array([[xi, yi, c * (xi - 2) * (yi - 2)] for yi in x for xi in x])
    idx = np.arange(25).reshape(5, 5)
    F = np.array([[idx[j, i], idx[j, i + 1], idx[j + 1, i + 1], idx[j + 1, i]] for j in range(4) for i in range(4)])
    return V, F


def _held_split(V, F, share):
    """A held solve, then :func:`split_warped` from it: its outcome and its logged lines."""
    first = planarize(V, F, 0.01, fixed=_held(V))
    lines = []
    got = split_warped(F, first, _fixed_solve(V), relative_planarity, 0.01, SplitOptions(share=share), log=lines.append)
    return got, lines


def test_split_warped_gives_up_when_a_round_frees_no_other_quad():
    """A grid twisted all over (``z = c x y``: every quad about 4 % out of plane, under five
    times the 1 % target), its vertices held: the first round splits the worst third, the
    others stay as warped as they were, so it stops there though the budget allows more."""
    V, F = _twisted_grid(0.06)
    rp = relative_planarity(V, F)
    assert ((rp > 0.02) & (rp < 0.05)).all()
    got, lines = _held_split(V, F, 0.9)
    assert got is None
    assert len(lines) == 1 and lines[0].startswith("round 1: 5 quads split, 11 still above"), lines


def test_split_warped_leaves_quads_bent_a_little_to_the_solver():
    """Every quad at 1.5 % against a 1 % target (under twice it): none is split, whatever the
    budget (BladeX's tip is far out; a star layout's 1.6 % is not a place no flat quad fits)."""
    V, F = _twisted_grid(0.021)
    rp = relative_planarity(V, F)
    assert ((rp > 0.01) & (rp < 0.02)).all()
    got, lines = _held_split(V, F, 1.0)
    assert got is None and lines == ["round 1: 0 more quads to split, 16 left in the budget"], lines
