"""Projection sweeps (pqcad.planarize.sweep), the fast planariser's first-order pre-phase."""
import numpy as np

from pqcad.mesh import metrics
from pqcad.planarize.sweep import SweepOptions, diagonal_gaps, presweep, sweep_operator


def _noisy_grid(k=12, seed=1):
    x, y = np.meshgrid(np.arange(k + 1.0), np.arange(k + 1.0), indexing="ij")
    z = 0.02 * np.random.default_rng(seed).standard_normal(x.shape)
    V = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return V, F


def test_gaps_are_the_diagonal_planarity():
    V, F = _noisy_grid()
    s, N, pl = diagonal_gaps(V, F)
    assert np.allclose(pl, metrics.diagonal_planarity(V, F)[0], rtol=1e-12, atol=1e-15)
    assert np.allclose(np.linalg.norm(N, axis=1), 1.0)
    d1, d2 = V[F[:, 2]] - V[F[:, 0]], V[F[:, 3]] - V[F[:, 1]]
    assert np.allclose(np.einsum("ij,ij->i", N, d1), 0) and np.allclose(np.einsum("ij,ij->i", N, d2), 0)


def test_one_sweep_makes_a_lone_quad_planar():
    # each corner moves +-s/2 along the diagonals' normal: both diagonal lines shift by s/2
    # toward each other, their directions unchanged, so the gap closes exactly
    V = np.array([[0.0, 0, 0], [1, 0, 0.3], [1.2, 1.1, -0.1], [0, 1, 0.2]])
    F = np.array([[0, 1, 2, 3]])
    Y, k, hist = presweep(V, F, np.ones(4), 1e-14, SweepOptions(omega=1.0, max_sweeps=1))
    assert k == 1 and hist[0] > 0.1 and hist[-1] < 1e-14
    assert np.allclose(Y.mean(axis=0), V.mean(axis=0))  # the moves cancel


def test_held_vertices_do_not_move_and_the_noise_goes():
    V, F = _noisy_grid()
    free = np.ones(len(V))
    free[[0, 12, 156, 168]] = 0.0
    B = sweep_operator(F, free, len(V))
    assert B.shape == (len(V), len(F)) and not np.any(B[[0, 12, 156, 168]].toarray())
    Y, k, hist = presweep(V, F, free, 5e-3)
    assert np.array_equal(Y[free == 0], V[free == 0])
    assert hist[-1] <= 5e-3 < hist[0] / 5 and k > 1
    assert np.max(metrics.diagonal_planarity(Y, F)[0]) == hist[-1]
    D = Y - V  # moves along the quads' (nearly vertical) normals
    assert np.abs(D[:, :2]).max() < 0.1 * np.abs(D[:, 2]).max()
