"""Cross-field singularities: the index round a node against analytic fields, and on the
fixtures' umbilics (a star is cross-field index -1/2, a lemon +1/2)."""
from __future__ import annotations

import numpy as np
import pytest

import pqcad
from pqcad.sketch.umbilics import find
from pqcad.topology import field as fd
from pqcad.topology import singularities as sg
from conftest import FIX  # noqa: E402  (shared test paths)


def _plane_grid(n=24, half=1.0):
    """A flat ``n x n`` cell grid on ``[-half, half]^2`` in the plane z = 0 (frames along x)."""
    us = np.linspace(-half, half, n + 1)
    UC, VC = np.meshgrid(0.5 * (us[1:] + us[:-1]), 0.5 * (us[1:] + us[:-1]), indexing="ij")
    uvc = np.column_stack([UC.ravel(), VC.ravel()])
    nc = len(uvc)
    ex, ey, ez = (np.tile(v, (nc, 1)).astype(float) for v in ((1, 0, 0), (0, 1, 0), (0, 0, 1)))
    act = np.ones((n, n), bool)
    area = np.full(nc, (2 * half / n) ** 2)
    return fd.DomainGrid(us, us.copy(), act, act, act, uvc, ex, ey, ez, ex, ey, area)


@pytest.mark.parametrize("k", [-2, -1, 1, 2, 3])
def test_index_of_an_analytic_cross_field(k):
    """``psi = (k / 4) atan2(v, u)``: index ``k / 4`` at the centre, every other node regular.
    One node holds at most a turn of just under pi/4 per step (|k| = 1): a higher index spreads
    over the nodes next to the centre, adding up to ``k``."""
    g = _plane_grid()
    u, v = g.uvc.T
    psi = 0.25 * k * np.arctan2(v, u)
    K = sg.node_indices(g, psi)
    assert K.sum() == k
    cell = g.us[1] - g.us[0]
    at = np.argwhere(K)
    assert np.abs(np.column_stack([g.us[at[:, 0] + 1], g.vs[at[:, 1] + 1]])).max() <= 1.5 * cell
    if abs(k) == 1:
        assert len(at) == 1 and (g.us[at[0, 0] + 1], g.vs[at[0, 1] + 1]) == (0.0, 0.0)
    # a frame turned the other way round (normal opposite to Su x Sv): the index flips
    assert sg.node_indices(g, psi, sign=-1.0).sum() == -k


def test_index_is_blind_to_the_frames_but_not_to_the_connection():
    """The same cross in cells whose frames are turned by an arbitrary angle each: the frame
    turn enters psi and the connection alike, and the index stays that of the field."""
    g = _plane_grid()
    u, v = g.uvc.T
    rng = np.random.default_rng(1)
    a = rng.uniform(-np.pi, np.pi, len(u))
    c, s = np.cos(a)[:, None], np.sin(a)[:, None]
    f1 = c * g.f1 + s * g.f2
    f2 = -s * g.f1 + c * g.f2
    g2 = fd.DomainGrid(g.us, g.vs, g.active, g.touch, g.inside, g.uvc, g.Su, g.Sv, g.n, f1, f2, g.area)
    psi = -0.25 * np.arctan2(v, u) - a  # the same cross, in the turned frames
    K = sg.node_indices(g2, psi)
    assert K.sum() == -1 and np.count_nonzero(K) == 1


def test_monkey_saddle_star_is_index_minus_half():
    """The monkey saddle's flat star umbilic at the origin: the smooth cross field's singular
    points near it add up to index -1/2 (one valence-6 node or two valence-5 ones), every one
    standing for that umbilic, and there is no other singular point."""
    s = pqcad.load(FIX / "monkey_saddle.step")
    us = find(s)
    assert [u.kind for u in us] == ["star"]
    g, psi, _ = sg.face_cross_field(s, 2.0)
    S = sg.find_singularities(s, g, psi, us)
    assert S and sum(x.k for x in S) == -2
    assert all(x.umbilic == 0 and x.valence in (5, 6) and x.valence == 4 - x.k for x in S)
    assert max(np.linalg.norm(x.point - np.asarray(us[0].point)) for x in S) < 2.0


def test_ellipsoid_lemons_are_index_plus_half_each():
    """The half-ellipsoid's two lemon umbilics: near each, singular points of index +1/2 in
    all (valence 3 or 2), standing for it; none elsewhere on the face."""
    s = pqcad.load(FIX / "half_ellipsoid.step")
    us = find(s)
    assert sorted(u.kind for u in us) == ["lemon", "lemon"]
    g, psi, _ = sg.face_cross_field(s, 2.0)
    S = sg.find_singularities(s, g, psi, us)
    assert all(x.umbilic is not None and x.k > 0 for x in S)
    for n in range(2):
        assert sum(x.k for x in S if x.umbilic == n) == 2
    d = sg.Singularity(np.zeros(2), np.zeros(3), 1, 3).as_dict()
    assert d["index"] == 0.25 and d["valence"] == 3
