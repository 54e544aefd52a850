"""Boundary stretches along asymptotic directions (pqcad.sketch.asymptotic): the conjugate angle
against the second fundamental form, the flattest panel along a direction against real quads
on the exact surface, and the stretches of real faces."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import pqcad
from pqcad.mesh.metrics import relative_planarity
from pqcad.sketch.asymptotic import asymptotic_boundary, conjugate_angle, strip_planarity
from conftest import FIX  # noqa: E402  (shared test paths)


def _curvature(H):
    """Principal curvatures and directions (3D, in the xy plane) of the symmetric 2 x 2 second
    fundamental form ``H`` at the apex of ``z = p^T H p / 2``."""
    w, E = np.linalg.eigh(H)
    d1, d2 = np.r_[E[:, 1], 0.0], np.r_[E[:, 0], 0.0]
    return SimpleNamespace(k1=np.array([w[1]]), k2=np.array([w[0]]), d1=d1[None], d2=d2[None])


def test_conjugate_angle_is_the_angle_to_the_null_direction_of_the_second_form():
    """For random saddles, domes and tangents: the angle between ``t`` and the direction ``b``
    with ``II(t, b) = 0`` (``b`` perpendicular to ``H t`` in the plane); 0 along an
    asymptotic direction, 90 degrees along a principal one."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        A, B, C = rng.normal(size=3)
        H = np.array([[A, B], [B, C]])
        c = _curvature(H)
        t2 = rng.normal(size=2)
        t2 /= np.linalg.norm(t2)
        Ht = H @ t2
        b = np.array([-Ht[1], Ht[0]]) / np.linalg.norm(Ht)
        want = np.arccos(min(1.0, abs(float(t2 @ b))))
        got = conjugate_angle(c, np.r_[t2, 0.0][None])[0]
        assert got == pytest.approx(want, abs=1e-9)
    c = _curvature(np.array([[0.0, 0.1], [0.1, 0.0]]))  # z = 0.1 x y: the axes are asymptotic
    assert conjugate_angle(c, np.array([[1.0, 0.0, 0.0]]))[0] == pytest.approx(0.0, abs=1e-12)
    assert np.degrees(conjugate_angle(c, c.d1))[0] == pytest.approx(90.0)


def _rhombus_rp(H, a, beta):
    """The relative planarity of the rhombus of side ``a``, one edge along x, the other at
    ``beta``, its corners on the exact ``z = p^T H p / 2``."""
    p = np.array([[0, 0], [a, 0], [a + a * np.cos(beta), a * np.sin(beta)], [a * np.cos(beta), a * np.sin(beta)]])
    z = 0.5 * np.einsum("ni,ij,nj->n", p, H, p)
    return float(relative_planarity(np.column_stack([p, z]), np.array([[0, 1, 2, 3]]))[0])


@pytest.mark.parametrize("H", [[[0.0, 1 / 12], [1 / 12, 0.0]],  # the hypar: x is a ruling
                               [[0.02, 0.1], [0.1, -0.3]]])  # a saddle, x near its asymptotic direction
def test_strip_planarity_is_the_flattest_rhombus_on_the_surface(H):
    """Along x, the least rp of rhombic panels (side 0.05 m, corners of 30 degrees or more)
    with their corners on the exact quadratic surface, over a fine sweep of the corner angle:
    the estimate agrees within 2 % (it is second order in the panel)."""
    H = np.array(H)
    a = 0.05
    got = strip_planarity(_curvature(H), np.array([[1.0, 0.0, 0.0]]), a)[0]
    betas = np.radians(np.linspace(30.0, 150.0, 1201))
    want = min(_rhombus_rp(H, a, b) for b in betas)
    assert got > 0 and got == pytest.approx(want, rel=0.02)


def test_a_principal_edge_admits_a_planar_panel():
    """Along a principal direction the conjugate is the other one, 90 degrees away: the
    flattest panel is planar (0), and so to second order is the square on the surface."""
    H = np.array([[0.02, 0.1], [0.1, -0.3]])
    c = _curvature(H)
    assert strip_planarity(c, c.d1, 0.05)[0] == 0.0
    R = np.column_stack([c.d1[0, :2], c.d2[0, :2]])  # the square along d1, d2
    p = np.array([[0, 0], [0.05, 0], [0.05, 0.05], [0, 0.05]]) @ R.T
    z = 0.5 * np.einsum("ni,ij,nj->n", p, H, p)
    assert relative_planarity(np.column_stack([p, z]), np.array([[0, 1, 2, 3]]))[0] < 1e-12


def _boundary_length(s):
    return sum(float(np.linalg.norm(np.diff(np.vstack([b, b[:1]]), axis=0), axis=1).sum()) for b in s.boundary_loops)


def test_real_faces_boundaries_along_asymptotic_directions():
    """The hypar ``z = x y / 12`` has its four sides on rulings (asymptotic lines): every
    boundary segment is flagged at 1.5 m panels and 1 %, and none at a 20 % tolerance (the
    saddle is flat enough there); the wave roof, whose sides run along its principal
    directions, and the dome (synclastic, round) have none; the totals are the outlines'
    lengths and each stretch lies on the boundary."""
    hyp = pqcad.load(FIX / "hyperbolic_paraboloid.step")
    got = asymptotic_boundary(hyp, 1.5, 0.01)
    total = _boundary_length(hyp)
    assert got.total == pytest.approx(total, rel=1e-9) and got.length == pytest.approx(total, rel=1e-9)
    assert got.share == pytest.approx(1.0) and len(got.segments) == len(np.vstack(hyp.boundary_loops))
    assert asymptotic_boundary(hyp, 1.5, 0.2).length == 0.0
    for name, panel in (("wave_roof", 1.5), ("dome_pole", 1.5)):
        s = pqcad.load(FIX / f"{name}.step")
        got = asymptotic_boundary(s, panel, 0.01)
        assert got.length == 0.0 and got.total == pytest.approx(_boundary_length(s), rel=1e-9)
    mon = pqcad.load(FIX / "monkey_saddle.step")  # a square across a monkey saddle: part of it
    got = asymptotic_boundary(mon, 0.6, 0.01)
    assert 0.0 < got.length < got.total and sum(x["length"] for x in got.stretches) == pytest.approx(got.length)
    ends = np.array([x[k] for x in got.stretches for k in ("start", "end")])
    assert mon.closest_point(ends).distance.max() <= 1e-6 * mon.size
    d = got.to_dict()
    assert d["share"] == pytest.approx(got.length / got.total) and d["count"] == len(got.stretches)


def test_a_shells_free_edges_not_its_joins(tmp_path):
    """The hypar ``z = x y / 12`` as two faces (split at ``x = 0``, one file): its free edges,
    the four straight sides of the union, are rulings, all flagged; the join between the two
    faces is inside the panel mesh and not counted (the total is the union's outline: four
    straight sides ``16 sqrt(1 + (8 / 12)^2)`` m long)."""
    from dataclasses import replace

    from pqcad.cad import make
    from pqcad.cad.faces import load_compound
    from pqcad.cad.io import make_compound, write_step
    from pqcad.geometry import analytic
    from pqcad.sketch.asymptotic import asymptotic_free_edges

    P = analytic.MONGE_FIXTURES["hyperbolic_paraboloid"]
    faces = [make.bspline_face(replace(P, x_range=xr).bspline()) for xr in ((-8.0, 0.0), (0.0, 8.0))]
    path = tmp_path / "hypar_two.step"
    write_step(path, make_compound(faces), "m")
    cs = load_compound(path, "all")
    got = asymptotic_free_edges(cs, 1.5, 0.01)
    outline = 4 * 16.0 * np.sqrt(1 + (8 / 12) ** 2)
    assert got.total == pytest.approx(outline, rel=1e-6) and got.length == pytest.approx(outline, rel=1e-6)
    assert {int(i) for i in np.round(got.segments[:, :, 0].ravel())} >= {-8, 8}  # both faces' sides
    assert asymptotic_free_edges(cs, 1.5, 0.2).length == 0.0


def test_an_absolute_tolerance_is_the_rp_of_a_square_panel_lifted_by_it():
    """``relative_target``: a square panel of side 1.5 m with one corner 30 mm off the plane of
    the other three has an absolute planarity of 30 mm and the relative planarity that an
    absolute tolerance of 30 mm on a 1.5 m panel is read as."""
    from pqcad.mesh.metrics import absolute_planarity
    from pqcad.sketch.asymptotic import relative_target

    V = np.array([[0, 0, 0], [1.5, 0, 0], [1.5, 1.5, 0.03], [0, 1.5, 0]])
    F = np.array([[0, 1, 2, 3]])
    assert absolute_planarity(V, F)[0] == pytest.approx(0.03, rel=1e-3)
    assert relative_target("absolute", 0.03, 1.5) == pytest.approx(relative_planarity(V, F)[0], rel=1e-3)
    assert relative_target("relative", 0.01, 1.5) == 0.01
