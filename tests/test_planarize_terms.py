"""The fast solver's energy is a sum of named terms (issue 28, :mod:`pqcad.planarize.terms`):
each term's gradient and Gauss-Newton blocks against finite differences of its energy; and
on a real problem (the wave roof's grid on its surface, its boundary curves and a point
control) the solver's right-hand side is half the gradient of the merit a step must
decrease, by finite differences of that merit with an independent planarity residual, and
removing any term from the sum changes the merit."""
from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.sparse as sp

from pqcad.planarize import fast
from pqcad.planarize.methods import SolveSettings, _request
from pqcad.planarize.terms import HingeTerm, LineTerm, PlaneTerm, PointTerm, RowTerm, hinge
from pqcad.subdivision.controls import PointControl
from pqcad.topology import grid_layout



def _unit(A):
    return A / np.linalg.norm(A, axis=1)[:, None]


def _vertex_terms(n=7):
    RNG = np.random.default_rng(11)  # each test its own numbers, whatever the order or worker
    X = RNG.standard_normal((n, 3))
    nu, t = _unit(RNG.standard_normal((n, 3))), _unit(RNG.standard_normal((n, 3)))
    w, q = RNG.uniform(0.5, 2.0, n), RNG.standard_normal((n, 3))
    t[0] = 0.0  # a point target on the line term
    far = q + 3.0 * nu * np.sign(RNG.standard_normal(n))[:, None]  # well outside the hinge's band
    return X, [PlaneTerm("plane", w, nu, q), LineTerm("line", w, t, q), PointTerm("point", w, q),
               HingeTerm("hinge", 1.7, nu, far, 0.5)]


@pytest.mark.parametrize("k", range(4), ids=["plane", "line", "point", "hinge"])
def test_a_vertex_term_s_gradient_and_blocks_are_its_energy_s_derivatives(k):
    """``gradient = (1/2) dE/dX`` and ``blocks = (1/2) d^2E/dX^2`` (vertex by vertex), by central
    differences."""
    X, terms = _vertex_terms()
    t = terms[k]
    g, K = t.gradient(X), t.blocks(X)
    eps = 1e-6
    for i in range(len(X)):
        for a in range(3):
            E = np.zeros_like(X)
            E[i, a] = eps
            fd = (t.energy(X + E) - t.energy(X - E)) / (2 * eps)
            assert fd == pytest.approx(2 * g[i, a], rel=1e-6, abs=1e-8)
            col = (t.gradient(X + E) - t.gradient(X - E))[i] / (2 * eps)
            assert np.allclose(col, K[i, :, a], rtol=1e-6, atol=1e-8)


def test_a_row_term_s_gradient_and_product():
    """Rows ``r + J dX`` and an operator per coordinate (the fairness ``|L X|^2``)."""
    RNG = np.random.default_rng(12)
    n = 6
    X = RNG.standard_normal((n, 3))
    L = sp.random(9, n, density=0.4, random_state=3, format="csr")
    fair = RowTerm("fairness", L, per_coordinate=True)
    Y = RNG.standard_normal((n, 3))
    eps = 1e-6
    fd = (fair.energy(X + eps * Y) - fair.energy(X - eps * Y)) / (2 * eps)
    assert fd == pytest.approx(2 * float(np.sum(fair.gradient(X) * Y)), rel=1e-7)
    assert np.allclose(fair.apply(Y), (fair.gradient(X + Y) - fair.gradient(X)))
    J = sp.random(5, 3 * n, density=0.3, random_state=4, format="csr")
    rows = RowTerm("rows", J, RNG.standard_normal(5))
    assert np.allclose(rows.gradient(X).ravel(), J.T @ rows.r)
    assert np.allclose(rows.apply(Y).ravel(), J.T @ (J @ Y.ravel()))


def _quad_D(X, Fq):
    """The quads' triple products ``(p1 - p0) . ((p2 - p0) x (p3 - p0))``, computed here."""
    p = X[Fq]
    return np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))


@pytest.fixture(scope="module")
def state(wave_roof):
    """A solver state on the wave roof's 2 m grid (moved off the surface and warped), with its
    surface, boundary curves and a point control, the deviation term joined and a fairness
    weight."""
    V, F, _ = grid_layout(wave_roof, 2.0, 0)
    V = V + 0.05 * np.random.default_rng(13).standard_normal(V.shape)
    ctrl = PointControl(V[len(V) // 2] + [0.0, 0.0, 0.4], range=1.0)
    req = _request(V, F, 0.01, "relative", "fast", wave_roof, SolveSettings(controls=(ctrl,), max_deviation=0.02))
    pb = fast.prepare(req.V, req.F, req.tolerance, req.kind, req.surface_term, req.boundary_term, req.fixed,
                      req.controls)
    o = fast.FastOptions(max_deviation=0.02)
    run = fast._Run(pb, o, None, time.perf_counter())
    run.dev_on = True
    run.soft = 0.3
    g = pb.start(o, run.st)
    run._set(pb.X0.copy(), g, pb.planarity_model(pb.X0))
    return pb, run, 0.05


def _merit(pb, run, w_f, X, sc, weights=None):
    """The merit at ``X`` with the terms and the planarity's scale frozen at the state."""
    r = _quad_D(X, pb.Fq) / sc
    parts = fast._merit_parts(X, run.g, r, pb.tau, pb.Lf)
    w = run.weights(w_f) if weights is None else weights
    return fast._weighted(parts, w) + fast._extra_merit(run.rows, run._dev(X, run.g))


def test_the_right_hand_side_is_half_the_merit_s_gradient(state):
    """Every term in the system is in the merit with the same weight, and none is missing:
    ``b . Y = (1/2) d phi(X + e Y) / de`` along random directions (free vertices)."""
    pb, run, w_f = state
    assert run._dev_term(run.g) is not None and np.any(run._dev(run.X, run.g) != 0)
    parts = fast._merit_parts(run.X, run.g, run.r, pb.tau, pb.Lf)
    assert all(parts[k] > 0 for k in ("planarity", "closeness", "boundary", "controls", "fairness")), parts
    D = _quad_D(run.X, pb.Fq)
    sc = D / run.r
    assert np.allclose(D / sc, run.r)
    b = run._system(w_f).b
    eps, RNG = 1e-6, np.random.default_rng(14)
    for _ in range(4):
        Y = RNG.standard_normal(run.X.shape) * pb.freef[:, None]
        fd = (_merit(pb, run, w_f, run.X + eps * Y, sc) - _merit(pb, run, w_f, run.X - eps * Y, sc)) / (2 * eps)
        assert fd == pytest.approx(2 * float(np.sum(b * Y)), rel=1e-4)  # a term left out: off by far more


def test_removing_any_term_changes_the_merit(state):
    pb, run, w_f = state
    D = _quad_D(run.X, pb.Fq)
    sc = D / run.r
    whole = _merit(pb, run, w_f, run.X, sc)
    for name in run.weights(w_f):
        w = dict(run.weights(w_f), **{name: 0.0})
        assert _merit(pb, run, w_f, run.X, sc, w) < whole * (1 - 1e-9), name


def test_the_log_names_each_term_s_energy(wave_roof):
    """A solve's history holds every term's energy at each accepted iterate; the planarity's
    falls from the first entry to the last."""
    V, F, _ = grid_layout(wave_roof, 3.0, 0)
    res = fast.planarize(V, F, 0.01, surface=None)
    rows = [e.energies for e in res.history[1:] if e.energies is not None]
    assert rows and {"planarity", "closeness", "boundary", "controls", "fairness"} <= set(rows[0])
    assert rows[-1]["planarity"] <= rows[0]["planarity"]


def test_hinge_is_zero_inside_its_band():
    r = np.array([-2.0, -0.5, 0.0, 0.3, 1.5])
    assert np.allclose(hinge(r, 1.0), [-1.0, 0.0, 0.0, 0.0, 0.5])
