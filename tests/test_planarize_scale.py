"""The fast planariser's set-up built once (issue 15): the vectorised topology and the
face-system pattern against direct computations, reuse of a prepared problem, the
options dataclasses and the strategies behind :func:`pqcad.planarize.planarize`."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from pqcad import mesh as _mesh
from pqcad import thesis_meshes as tm
from pqcad.mesh import metrics
from pqcad.planarize import STRATEGIES, SolveSettings, planarize as planarize_any
from pqcad.planarize import fast
from pqcad.planarize.dr import DROptions, relax
from pqcad.planarize.shapeup import ShapeUpOptions, shapeup


def hypar_grid(k, noise=0.02, seed=0):
    x, y = np.meshgrid(np.arange(k + 1, dtype=float), np.arange(k + 1, dtype=float), indexing="ij")
    z = (x - k / 2) ** 2 / (4 * k) - (y - k / 2) ** 2 / (6 * k)
    V = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    V[:, 2] += noise * np.random.default_rng(seed).standard_normal(len(V))
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return V, F


def ring_fairness(F, n, kind):
    """The fairness rows from the one-rings (the definition: opposite neighbours of
    regular interior vertices, the boundary neighbours of regular boundary vertices)."""
    ring = _mesh.vertex_neighbours(F, n)
    s = _mesh.face_sizes(F)
    nq = np.bincount(F[s == 4, :4].ravel(), minlength=n)
    nf = np.bincount(F[F >= 0], minlength=n)
    rows = []
    for v in range(n):
        r = ring[v]
        if kind[v] == 0 and len(r) == 4 and nq[v] == 4 and nf[v] == 4:
            rows += [(r[0], v, r[2]), (r[1], v, r[3])]
        elif kind[v] == 1 and len(r) == 3 and nq[v] == 2 and nf[v] == 2:
            rows.append((r[0], v, r[2]))
    L = np.zeros((len(rows), n))
    for i, (a, b, c) in enumerate(rows):
        L[i, a] += 1.0
        L[i, b] -= 2.0
        L[i, c] += 1.0
    return L


@pytest.mark.parametrize("case", ["grid", "ellipsoid", "hole"])
def test_fairness_operator_matches_the_one_rings(case):
    if case == "grid":
        V, F = hypar_grid(6)
    elif case == "ellipsoid":
        V, F, _ = tm.ellipsoid_drape()
    else:  # a grid with one quad removed: an inner boundary loop
        V, F = hypar_grid(6)
        F = np.delete(F, 14, axis=0)
    pb = fast.prepare(V, F, 1e-3)
    L = ring_fairness(pb.F, pb.n, pb.kindv)
    assert pb.Lf.shape == L.shape
    np.testing.assert_allclose(pb.LtL.toarray(), L.T @ L, atol=0)


def test_boundary_topology_matches_the_mesh_functions():
    V, F = hypar_grid(5)
    F = np.delete(F, 12, axis=0)
    E, kind, (prev, nxt) = fast._boundary_topology(F, len(V))
    np.testing.assert_array_equal(E, _mesh.edges(F))
    b = _mesh.boundary_vertices(F)
    assert set(np.flatnonzero(kind >= 1)) == set(b.tolist())
    for loop in _mesh.boundary_loops(F):
        np.testing.assert_array_equal(nxt[loop], np.roll(loop, -1))
        np.testing.assert_array_equal(prev[loop], np.roll(loop, 1))


def test_face_system_equals_the_assembled_product():
    V, F = hypar_grid(5)
    pb = fast.prepare(V, F, 1e-3)
    rng = np.random.default_rng(3)
    G = rng.standard_normal((len(pb.Fq), 4, 3))
    A = rng.standard_normal((pb.n, 3, 3))
    K = A @ A.transpose(0, 2, 1) + 0.5 * np.eye(3)
    Kinv = fast._inv3(K)
    np.testing.assert_allclose(Kinv, np.linalg.inv(K), rtol=1e-10, atol=1e-12)
    # J: one row per quad, G at the columns of its corners; K^-1 block diagonal
    mq = len(pb.Fq)
    cols = (3 * pb.Fq[:, :, None] + np.arange(3)).reshape(mq, 12)
    J = sp.csr_matrix((G.reshape(mq, 12).ravel(), (np.repeat(np.arange(mq), 12), cols.ravel())),
                      shape=(mq, 3 * pb.n))
    Kb = sp.block_diag(list(Kinv), format="csr")
    want = (sp.identity(mq) + J @ Kb @ J.T).toarray()
    got = pb.pattern.matrix(G, Kinv).toarray()
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_a_prepared_problem_solves_again_bit_for_bit():
    V, F = hypar_grid(20)
    fixed = np.zeros(len(V), bool)
    fixed[[0, 20, len(V) - 1]] = True
    direct = fast.planarize(V, F, 1e-3, kind="diagonal", fixed=fixed)
    pb = fast.prepare(V, F, 1e-3, kind="diagonal", fixed=fixed)
    a = fast.solve(pb)
    b = fast.solve(pb, fast.FastOptions(fairness=1e-3))
    c = fast.solve(pb)
    assert direct.converged and a.converged and b.converged
    assert np.array_equal(direct.V, a.V) and np.array_equal(a.V, c.V)
    assert not np.array_equal(a.V, b.V)  # another fairness, another result
    assert metrics.diagonal_planarity(a.V, F)[0].max() <= 1e-3
    assert np.array_equal(a.V[fixed], V[fixed])
    # the reported values are the metric's
    assert a.max_planarity == pytest.approx(metrics.diagonal_planarity(a.V, F)[0].max(), rel=0, abs=0)


def test_fast_options_by_keyword_or_object():
    V, F = hypar_grid(8)
    a = fast.planarize(V, F, 1e-3, fairness=0.0, max_iter=50)
    b = fast.planarize(V, F, 1e-3, options=fast.FastOptions(fairness=0.0, max_iter=50))
    assert np.array_equal(a.V, b.V)
    with pytest.raises(TypeError, match="fairnes"):
        fast.planarize(V, F, 1e-3, fairnes=0.1)
    with pytest.raises(fast.InputError, match="soft_start"):
        fast.planarize(V, F, 1e-3, soft_start=0.0)


def test_dr_and_shapeup_stop_on_diagonal_planarity():
    V, F = hypar_grid(12)
    start = metrics.diagonal_planarity(V, F)[0].max()
    assert start > 2e-2
    for res in (relax(V, F, 5e-3, kind="diagonal", continuity=False),
                shapeup(V, F, 5e-3, kind="diagonal", continuity=False)):
        got = metrics.diagonal_planarity(res.V, F)[0].max()
        assert res.converged and got <= 5e-3
        assert res.log_rows[-1]["max_dp"] == pytest.approx(got, rel=1e-12)
        assert res.log_rows[-2]["max_dp"] > 5e-3  # it stopped at the first cycle that got there
    # options objects and keywords are the same settings
    a = relax(V, F, 5e-3, options=DROptions(damping=2.0, continuity=False))
    b = relax(V, F, 5e-3, damping=2.0, continuity=False)
    assert np.array_equal(a.V, b.V) and a.iterations == b.iterations
    c = shapeup(V, F, 5e-3, options=ShapeUpOptions(max_iter=3))
    assert c.iterations == 3 and c.reason == "cycles"
    with pytest.raises(TypeError):
        relax(V, F, 5e-3, dampng=2.0)


def test_public_entry_settings_keywords_and_strategies():
    V, F = hypar_grid(10)
    fixed = np.zeros(len(V), bool)
    fixed[:3] = True
    seen = []
    kw = planarize_any(V, F, 1e-3, kind="diagonal", method="fast", surface=None, fixed=fixed, max_iter=40,
                       progress=seen.append)
    pos = planarize_any(V, F, 1e-3, "diagonal", "fast", None, SolveSettings(fixed=fixed, max_iter=40))
    assert np.array_equal(kw.V, pos.V) and kw.converged
    assert seen == list(range(1, kw.iterations + 1))
    with pytest.raises(TypeError, match="both"):
        planarize_any(V, F, 1e-3, "diagonal", "fast", None, SolveSettings(fixed=fixed), fixed=fixed)
    assert set(STRATEGIES) == {"fast", "dr", "shapeup"}
    for method in ("dr", "shapeup"):
        res = planarize_any(V, F, 5e-3, kind="diagonal", method=method, fixed=fixed, continuity=False)
        got = metrics.diagonal_planarity(res.V, F)[0].max()
        assert res.converged and res.method == method and res.max_planarity == pytest.approx(got)
        assert np.array_equal(res.V[fixed], V[fixed])


def test_a_registered_method_is_offered_everywhere():
    """The method registry (issue 28): a method registered once is a ``planarize`` method, a
    ``--method`` choice of the commands (``panelize`` only if it says so) and a valid parameter."""
    from pqcad import cli
    from pqcad.pipeline.params import choice
    from pqcad.planarize import Strategy, method_names, register_method

    class Toy(Strategy):
        name, help, panelize = "toy", "moves nothing", False

        def solve(self, req, options):
            return STRATEGIES["fast"].solve(req, options)

    def choices(argv):
        sub = next(a for a in cli.build_parser(argv)._actions if a.dest == "command").choices[argv[0]]
        return next(a for a in sub._actions if a.dest == "method").choices

    register_method(Toy())
    try:
        with pytest.raises(ValueError):
            register_method(Toy())
        V, F = hypar_grid(6)
        assert planarize_any(V, F, 1e-2, kind="diagonal", method="toy").method == "fast"
        assert "toy" in choices(["planarize"]) and "toy" not in choices(["panelize"])
        assert choice("toy", "method") == "toy" and method_names() == ("fast", "dr", "shapeup", "toy")
    finally:
        STRATEGIES.pop("toy")
    assert method_names(panelize=True) == ("fast", "dr")


def test_reused_factorisation_solves_as_a_fresh_one():
    """The face system's factorisation keeps its ordering from the first step and only
    refactorises numerically after (qdldl's update): on a 10,000-quad mesh the solution of a
    refactorised system equals a fresh factorisation's and SuperLU's to 1e-10."""
    import scipy.sparse.linalg as spl

    V, F = hypar_grid(100)
    pb = fast.prepare(V, F, 1e-3)
    assert len(pb.Fq) == 10000
    rng = np.random.default_rng(7)

    def system(scale):
        G = rng.standard_normal((len(pb.Fq), 4, 3)) * scale
        A = rng.standard_normal((pb.n, 3, 3))
        return G, fast._inv3(A @ A.transpose(0, 2, 1) + 0.5 * np.eye(3))

    pat = pb.pattern
    b = rng.standard_normal(len(pb.Fq))
    first = system(1.0)
    pat.factor.factor(pat.upper_matrix(*first))
    x1 = pat.factor.solve(b)
    second = system(3.0)  # other values, the same pattern: a numeric refactorisation
    pat.factor.factor(pat.upper_matrix(*second))
    x2 = pat.factor.solve(b)
    fresh = fast._Factor()
    fresh.factor(pat.upper_matrix(*second))
    S2 = pat.matrix(*second).tocsc()
    x_lu = spl.splu(S2).solve(b)
    for x in (x2, fresh.solve(b)):
        assert np.linalg.norm(x - x_lu) <= 1e-10 * np.linalg.norm(x_lu)
    assert np.linalg.norm(S2 @ x2 - b) <= 1e-10 * np.linalg.norm(b)
    assert np.linalg.norm(x1 - x2) > 1e-3 * np.linalg.norm(x2)  # it did refactorise
    # in a solve: a large mesh reaches its target through refactorised systems
    V, F = hypar_grid(150)
    res = fast.planarize(V, F, 1e-3, kind="diagonal")
    assert res.converged and metrics.diagonal_planarity(res.V, F)[0].max() <= 1e-3
