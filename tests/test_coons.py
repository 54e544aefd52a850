"""The transfinite (Coons) patch of pqcad.topology.coons: exact where it must be.

A Coons patch reproduces any bilinear patch (its four sides straight, so the blend of the
sides and the correction by the corners is the bilinear map itself) and, in particular, a
planar one; it interpolates its four sides whatever they are.
"""
from __future__ import annotations

import numpy as np

from pqcad.topology.coons import transfinite


def _coons(P, s, t):
    """The Coons patch of the four sides of the map ``P(s, t)`` sampled at ``s`` and ``t``."""
    B = np.array([P(a, 0.0) for a in s])
    T = np.array([P(a, 1.0) for a in s])
    L = np.array([P(0.0, b) for b in t])
    R = np.array([P(1.0, b) for b in t])
    corners = np.array([P(0.0, 0.0), P(1.0, 0.0), P(1.0, 1.0), P(0.0, 1.0)])
    return transfinite(B, T, L, R, s, t, corners)


def test_a_bilinear_patch_is_reproduced_exactly():
    """A skew quad in space (a hyperbolic paraboloid patch): every point of the Coons patch
    is the bilinear point, at uneven coordinates too."""
    c = np.array([[0.0, 0.0, 0.0], [4.0, 0.5, 1.0], [3.5, 3.0, -0.5], [-0.5, 2.5, 2.0]])

    def P(a, b):
        return (1 - a) * (1 - b) * c[0] + a * (1 - b) * c[1] + a * b * c[2] + (1 - a) * b * c[3]

    s = np.array([0.0, 0.1, 0.35, 0.5, 0.9, 1.0])
    t = np.array([0.0, 0.2, 0.45, 0.7, 1.0])
    got = _coons(P, s, t)
    want = np.array([[P(a, b) for b in t] for a in s])
    assert got.shape == (len(s), len(t), 3)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


def test_a_planar_patch_stays_in_its_plane():
    """A convex quad in the plane z = 2 x - y + 1, in 2D and in 3D: the patch lies in the plane
    (to rounding) and keeps the bilinear points."""
    q = np.array([[0.0, 0.0], [5.0, 1.0], [6.0, 4.0], [1.0, 3.0]])

    def P2(a, b):
        return (1 - a) * (1 - b) * q[0] + a * (1 - b) * q[1] + a * b * q[2] + (1 - a) * b * q[3]

    def P3(a, b):
        x, y = P2(a, b)
        return np.array([x, y, 2 * x - y + 1])

    s, t = np.linspace(0, 1, 7), np.linspace(0, 1, 5)
    flat = _coons(P2, s, t)
    np.testing.assert_allclose(flat, [[P2(a, b) for b in t] for a in s], rtol=0, atol=1e-14)
    G = _coons(P3, s, t).reshape(-1, 3)
    assert np.abs(G[:, 2] - (2 * G[:, 0] - G[:, 1] + 1)).max() <= 1e-13


def test_curved_sides_are_interpolated():
    """Curved, unrelated sides meeting at the corners: the patch's border rows and columns
    are those sides exactly."""
    s, t = np.linspace(0, 1, 9), np.linspace(0, 1, 6)
    B = np.column_stack([4 * s, np.sin(np.pi * s), 0 * s])
    T = np.column_stack([4 * s, 3 + 0.5 * np.sin(2 * np.pi * s), s ** 2])
    L = np.column_stack([-0.3 * np.sin(np.pi * t), 3 * t, 0 * t])
    R = np.column_stack([4 + 0.2 * np.sin(np.pi * t), 3 * t, t])
    corners = np.array([B[0], B[-1], T[-1], T[0]])
    assert np.allclose(L[[0, -1]], [B[0], T[0]]) and np.allclose(R[[0, -1]], [B[-1], T[-1]])
    G = transfinite(B, T, L, R, s, t, corners)
    np.testing.assert_allclose(G[:, 0], B, atol=1e-14)
    np.testing.assert_allclose(G[:, -1], T, atol=1e-14)
    np.testing.assert_allclose(G[0], L, atol=1e-14)
    np.testing.assert_allclose(G[-1], R, atol=1e-14)
