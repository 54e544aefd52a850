"""Panel and node types (issue 29): congruence up to a proper rigid motion within a
tolerance, mirror images apart; edge stars; the edge-length spread. Meshes whose panels
repeat by construction give the known number of types; jitter above the tolerance gives
one type per panel."""
from __future__ import annotations

import numpy as np
import pytest

from pqcad.errors import InputError
from pqcad.fabricate.panels import build_panels
from pqcad.fabricate.types import edge_length_spread, node_types, polygon_fit, polygon_types, repetition, type_names


def translation_mesh(a, b):
    """The translation surface ``V[i, j] = a[i] + b[j]`` as quads (every quad a parallelogram:
    an exact planar quad mesh)."""
    n, m = len(a) - 1, len(b) - 1
    V = (a[:, None] + b[None]).reshape(-1, 3)
    idx = np.arange((n + 1) * (m + 1)).reshape(n + 1, m + 1)
    F = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    return V, F


def arc(steps, radius=10.0):
    """Points on a circle in the xz plane, the angle advancing by ``steps`` (radians)."""
    th = np.concatenate([[0.0], np.cumsum(steps)])
    return np.c_[radius * np.sin(th), np.zeros_like(th), radius * np.cos(th)]


def line(n, h):
    return np.c_[np.zeros(n + 1), h * np.arange(n + 1), np.zeros(n + 1)]


def test_a_barrel_vault_of_equal_steps_is_one_panel_type():
    V, F = translation_mesh(arc(np.full(8, 0.15)), line(6, 1.2))
    R = repetition(build_panels(V, F, 0.024), 0.002)
    assert len(R.panel_reps) == 1 and (R.panel_type == 0).all()
    interior = np.bincount(np.asarray(F).ravel(), minlength=len(V)) == 4
    assert len(np.unique(R.node_type[interior])) == 1  # every inner node the same star


@pytest.mark.parametrize("pattern, want", [((0.1, 0.16), 2), ((0.1, 0.13, 0.16), 3)])
def test_alternating_arc_steps_give_one_type_per_step(pattern, want):
    steps = np.resize(np.array(pattern), 9)
    V, F = translation_mesh(arc(steps), line(5, 1.0))
    lab = repetition(build_panels(V, F, 0.0), 0.002).panel_type.reshape(9, 5)
    assert len(np.unique(lab)) == want
    for k in range(want):  # the rows of one step share their type, and only they
        rows = np.arange(k, 9, len(pattern))
        assert len(np.unique(lab[rows])) == 1


def test_jitter_above_the_tolerance_is_one_type_per_panel_and_below_it_one_type():
    rng = np.random.default_rng(7)
    a, b = line(7, 1.0)[:, [1, 0, 2]], line(5, 1.3)
    V, F = translation_mesh(a, b)  # a flat grid of 1 x 1.3 rectangles in z = 0
    tol = 0.002
    big = V + np.c_[rng.uniform(-1, 1, (len(V), 2)) * 20 * tol, np.zeros(len(V))]
    small = V + np.c_[rng.uniform(-1, 1, (len(V), 2)) * 0.2 * tol, np.zeros(len(V))]
    assert len(repetition(build_panels(big, F, 0.0), tol).panel_reps) == len(F)
    R = repetition(build_panels(small, F, 0.0), tol)
    assert len(R.panel_reps) == 1


def test_mirror_images_are_counted_apart():
    Q = np.array([[0.0, 0.0], [2.0, 0.0], [2.6, 1.0], [0.0, 1.2]])  # no mirror symmetry
    M = (Q * [-1.0, 1.0])[::-1]  # its mirror image, counter-clockwise again
    turned = np.roll(Q, 2, axis=0) @ np.array([[0.6, 0.8], [-0.8, 0.6]]) + [5.0, -3.0]
    assert polygon_fit(Q, turned) < 1e-12
    assert polygon_fit(Q, M) > 0.1
    lab, reps = polygon_types(np.stack([Q, M, turned]), np.array([4, 4, 4]), 1e-3)
    assert lab.tolist() == [0, 1, 0] and reps.tolist() == [0, 1]


def test_every_member_lies_within_the_tolerance_of_its_representative():
    rng = np.random.default_rng(3)
    base = np.array([[0.0, 0.0], [1.5, 0.0], [1.6, 1.1], [-0.1, 1.0]])
    Q = np.stack([base + rng.normal(0, 0.0015, base.shape) for _ in range(60)])
    tol = 0.003
    lab, reps = polygon_types(Q, np.full(60, 4), tol)
    assert 1 <= len(reps) < 60
    for i in range(60):
        assert polygon_fit(Q[reps[lab[i]]], Q[i]) <= tol


def test_node_stars_turned_in_space_are_one_type():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0.2], [0, -1, 0]], float)
    F = np.array([[0, 1, 2, -1], [0, 2, 3, -1], [0, 3, 4, -1], [0, 4, 1, -1]])
    c, s = np.cos(0.7), np.sin(0.7)
    Rm = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    W = V @ Rm.T + [4.0, 1.0, -2.0]
    lab, _ = node_types(np.vstack([V, W]), np.vstack([F, np.where(F >= 0, F + 5, -1)]))
    assert lab[0] == lab[5] and lab[0] != lab[1]


def test_edge_length_spread_counts_distinct_lengths():
    V, F = translation_mesh(line(4, 1.0)[:, [1, 0, 2]], line(3, 1.5))
    e = edge_length_spread(V, np.asarray(F), 1e-6)
    assert e["distinct"] == 2 and e["min"] == pytest.approx(1.0) and e["max"] == pytest.approx(1.5)
    assert e["edges"] == 4 * 4 + 5 * 3


def test_type_names_run_like_spreadsheet_columns():
    assert type_names([0, 25, 26, 27, 701, 702]) == ["A", "Z", "AA", "AB", "ZZ", "AAA"]


@pytest.mark.parametrize("tol", [0.0, -1.0, float("nan")])
def test_a_tolerance_of_zero_or_less_is_refused(tol):
    with pytest.raises(InputError, match="tolerance"):
        polygon_types(np.zeros((1, 4, 2)), np.array([4]), tol)
