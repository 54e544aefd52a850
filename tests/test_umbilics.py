"""Umbilics (pqcad.sketch.umbilics) on the fixtures and on height fields built from the cubic rule:
location against closed forms, refinement to round-off, index / lines / cubic-form type."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pqcad.geometry import analytic
from pqcad.sketch import umbilics
from pqcad.cad import Surface, load_surface, make
from pqcad.errors import InputError

FIX = Path(__file__).resolve().parents[1] / "fixtures"
NAMES = ["half_ellipsoid", "elliptic_paraboloid", "monkey_saddle", "wave_roof", "trimmed_freeform", "torus_patch"]


@pytest.fixture(scope="module")
def surfaces():
    return {name: load_surface(FIX / f"{name}.step") for name in NAMES}


@pytest.fixture(scope="module")
def found(surfaces):
    return {name: umbilics.find(s) for name, s in surfaces.items()}


# ----------------------------------------------------------------------------- test surfaces
R_TEST, S_TEST, H_TEST = 10.0, 0.002, 2.0  # sphere radius, cubic size, half width (m)


def cubic_of(beta_hat, s=S_TEST):
    """Coefficients (c30, c21, c12, c03) of ``s (Re(zeta^3) + 3 beta_hat Re(zeta^2 conj zeta))``
    = ``s ((x^3 - 3 x y^2) + 3 beta_hat x (x^2 + y^2))`` for real ``beta_hat``."""
    return (s * (1 + 3 * beta_hat), 0.0, s * (-3 + 3 * beta_hat), 0.0)


def rule_patch(beta_hat, R=R_TEST, h=H_TEST) -> Surface:
    """Exact Bezier height field ``z = (x^2 + y^2)/2R + cubic`` over ``[-h, h]^2``: an umbilic
    at the origin with ``k = 1/R`` whose cubic invariant is ``beta_hat`` (Berry-Hannay: star
    for ``|beta_hat| < 1``, monstar for ``-3 < beta_hat < -1``, lemon for ``beta_hat < -3``)."""
    c30, _, c12, _ = cubic_of(beta_hat)

    def f(x, y):
        return (x * x + y * y) / (2 * R) + c30 * x ** 3 + c12 * x * y * y

    return Surface(make.bspline_face(analytic.polynomial_patch(f, (-h, h), (-h, h), 3)), "m")


def nearest(points, ref):
    d = np.linalg.norm(np.asarray(points)[:, None, :] - np.asarray(ref)[None, :, :], axis=2)
    return d.min(axis=1)


# ----------------------------------------------------------------------------- fixtures
def test_half_ellipsoid_two_lemons(surfaces, found):
    s, us = surfaces["half_ellipsoid"], found["half_ellipsoid"]
    A = analytic.ELLIPSOID_AXES[0]
    ref = analytic.ellipsoid_umbilics()
    ref = ref[ref[:, 2] > 0]
    assert len(us) == 2
    pts = np.array([u.point for u in us])
    err = nearest(pts, ref)
    assert np.all(err < 1e-4 * A)
    assert np.all(err < 1e-9 * A)  # refined to round-off (reached: ~4e-12 m = 1e-13 A)
    assert nearest(ref, pts).max() < 1e-9 * A  # both of them, not one twice
    for u in us:
        assert (u.kind, u.index, u.n_lines, u.cubic_kind) == ("lemon", 0.5, 1, "lemon")
        assert u.residual < 1e-12
        # common curvature: |k| = 1/sqrt(K) there, closed form
        K, H = analytic.ellipsoid_curvature(u.point[None, :])
        assert abs(abs(u.k) - np.sqrt(K[0])) < 1e-9 * np.sqrt(K[0])
        assert abs(abs(u.k) - H[0]) < 1e-9 * H[0]
        np.testing.assert_allclose(s.points(u.uv[None, :])[0], u.point, atol=1e-12 * A)


def test_elliptic_paraboloid_two_lemons(surfaces, found):
    us = found["elliptic_paraboloid"]
    ref = analytic.paraboloid_umbilics()
    size = surfaces["elliptic_paraboloid"].size
    assert len(us) == 2
    pts = np.array([u.point for u in us])
    assert nearest(pts, ref).max() < 1e-9 * size
    assert nearest(ref, pts).max() < 1e-9 * size
    for u in us:
        assert (u.kind, u.cubic_kind, u.index, u.n_lines) == ("lemon", "lemon", 0.5, 1)


def test_monkey_saddle_flat_star(surfaces, found):
    us = found["monkey_saddle"]
    size = surfaces["monkey_saddle"].size
    assert len(us) == 1
    u = us[0]
    assert np.linalg.norm(u.point) < 1e-9 * size
    assert abs(u.k) < 1e-12  # a flat umbilic: k1 = k2 = 0
    assert (u.kind, u.cubic_kind, u.index, u.n_lines) == ("star", "star", -0.5, 3)


def test_wave_roof_none_and_torus_none(surfaces, found):
    # closed forms: (k1 - k2)/2 stays away from 0 on both (checked on a 2401 x 1201 grid for
    # the roof formula; torus: k1 = 1/r differs from k2 = cos v/(R + r cos v) everywhere)
    for name in ("wave_roof", "torus_patch"):
        s = surfaces[name]
        for u in found[name]:  # whatever is found must be genuine and inside
            assert u.residual < 1e-8 and s.contains(u.uv[None, :])[0]
        assert found[name] == []
    k1, k2 = analytic.torus_curvature(np.linspace(*analytic.TORUS["v"], 1001))
    assert np.min(np.abs(k1 - k2)) > 0.5 / analytic.TORUS["minor"]


def test_trimmed_freeform_flat_monstar_inside(surfaces, found):
    s, us = surfaces["trimmed_freeform"], found["trimmed_freeform"]
    for u in us:
        assert u.residual < 1e-8
        assert s.contains(u.uv[None, :])[0]
    # the formula has one umbilic inside the trim: a flat point on x = 0 where f_xy = 0,
    # sin(y/10) = 0.8 (the fixture interpolates the formula, so agreement is ~1e-3 m)
    assert len(us) == 1
    u = us[0]
    y0 = 10 * np.arcsin(0.8)
    np.testing.assert_allclose(u.point, [0.0, y0, analytic.FREEFORM.f(0.0, y0)], atol=5e-3)
    assert abs(u.k) < 1e-10
    # its cubic in the tangent frame (slope p = f_x): c30 = f_xxx/6 (1+p^2)^-2, c12 = f_xyy/2 (1+p^2)^-1
    p = analytic.FREEFORM.fx(0.0, y0)
    c30 = -2.0 / 512 * 0.6 / 6 / (1 + p * p) ** 2
    c12 = -0.25 / 100 * 0.6 / 2 / (1 + p * p)
    expected = umbilics.classify_cubic((c30, 0.0, c12, 0.0))
    assert expected["kind"] == "monstar"
    jet = umbilics.local_monge(s, u.uv)
    assert abs(jet["beta_hat"] - expected["beta_hat"]) < 0.05
    assert (u.kind, u.cubic_kind) == ("monstar", "monstar")


def test_trims_drop_outside_umbilics(surfaces):
    # the paraboloid trimmed by a uv ellipse with a hole around one of its two umbilics: the
    # trim box holds both, the face only one
    p = analytic.ELLIPTIC_PARABOLOID
    geom = make.geom_bspline(p.bspline())
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    outer = np.column_stack([0.5 + 0.45 * np.cos(t), 0.5 + 0.48 * np.sin(t)])
    hole = np.column_stack([0.5 + 0.08 * np.cos(-t), 0.873 + 0.06 * np.sin(-t)])
    s = Surface(make.trimmed_face(geom, [outer, hole]), "m")
    assert s.bounds[3] > 0.9  # the hidden umbilic (v = 0.873) is inside the uv box
    us = umbilics.find(s)
    assert len(us) == 1
    ref = analytic.paraboloid_umbilics()
    assert np.linalg.norm(us[0].point - ref[1]) < 1e-9 * s.size  # y < 0: uv v = 0.127
    assert us[0].kind == "lemon"


def test_reversed_face_same_points_and_kinds(surfaces, found):
    s = surfaces["half_ellipsoid"]
    r = Surface(s.face.Reversed(), "m")
    assert r.sign == -1.0
    us = umbilics.find(r)
    assert len(us) == 2
    for u, v in zip(us, found["half_ellipsoid"]):
        assert np.linalg.norm(u.point - v.point) < 1e-9 * s.size
        assert u.k == pytest.approx(-v.k, rel=1e-12)
        assert (u.kind, u.cubic_kind) == (v.kind, v.cubic_kind) == ("lemon", "lemon")


@pytest.mark.parametrize("grid,depth", [(3, 2), (7, 4), (48, 8)])
def test_independent_of_the_starting_grid(surfaces, found, grid, depth):
    for name in ("half_ellipsoid", "monkey_saddle", "trimmed_freeform"):
        us = umbilics.find(surfaces[name], grid=grid, depth=depth)
        ref = found[name]
        assert len(us) == len(ref)
        assert nearest([u.point for u in us], [u.point for u in ref]).max() < 1e-9 * surfaces[name].size
        assert [u.kind for u in us] == [u.kind for u in ref]


# ----------------------------------------------------------------------------- the cubic rule
@pytest.mark.parametrize("beta_hat,kind", [(-0.5, "star"), (-2.0, "monstar"), (-4.0, "lemon"),
                                           (0.0, "star"), (0.9, "star"), (2.0, "lemon"),
                                           (-1.5, "monstar"), (-2.9, "monstar"), (-3.1, "lemon")])
def test_classify_cubic_rule(beta_hat, kind):
    c = umbilics.classify_cubic(cubic_of(beta_hat, s=1.0))
    assert c["kind"] == kind
    assert c["index"] == (-0.5 if kind == "star" else 0.5)
    assert c["n_lines"] == (1 if kind == "lemon" else 3)
    # invariant under rotations of the frame: C(x cos t - y sin t, x sin t + y cos t)
    rng = np.random.default_rng(1)
    for t in rng.uniform(0, 2 * np.pi, 3):
        x = np.array([[np.cos(t), np.sin(t)], [-np.sin(t), np.cos(t)]])  # rotated coordinates
        c30, c21, c12, c03 = cubic_of(beta_hat, s=1.0)
        pts = rng.normal(size=(12, 2))
        X, Y = (pts @ x).T
        vals = c30 * X ** 3 + c21 * X ** 2 * Y + c12 * X * Y * Y + c03 * Y ** 3
        A = np.column_stack([pts[:, 0] ** 3, pts[:, 0] ** 2 * pts[:, 1], pts[:, 0] * pts[:, 1] ** 2,
                             pts[:, 1] ** 3])
        rot = np.linalg.lstsq(A, vals, rcond=None)[0]
        cr = umbilics.classify_cubic(rot)
        assert cr["kind"] == kind
        assert abs(cr["beta_hat"] - c["beta_hat"]) < 1e-9
    # reported reduced by the symmetries of the diagram (rotation by 2 pi/3, reflection)
    assert 2 * np.pi / 3 - 1e-12 <= np.angle(c["beta_hat"]) <= np.pi or beta_hat == 0
    assert abs(c["beta_hat"] ** 3 - beta_hat ** 3) < 1e-9


def test_monkey_saddle_cubic_is_pure_harmonic():
    c = umbilics.classify_cubic((1 / 400, 0.0, -3 / 400, 0.0))
    assert c["kind"] == "star" and abs(c["beta"]) < 1e-18 and abs(c["alpha"] - 1 / 400) < 1e-18


@pytest.mark.parametrize("beta_hat,kind", [(-0.5, "star"), (-2.0, "monstar"), (-4.0, "lemon")])
def test_rule_patches_all_three_kinds(beta_hat, kind):
    s = rule_patch(beta_hat)
    us = umbilics.find(s)
    assert len(us) == 1
    u = us[0]
    assert np.linalg.norm(u.point) < 1e-12 * s.size
    assert u.k == pytest.approx(1 / R_TEST, rel=1e-12)
    assert (u.kind, u.cubic_kind) == (kind, kind)
    assert u.index == (-0.5 if kind == "star" else 0.5)
    assert u.n_lines == (1 if kind == "lemon" else 3)
    jet = umbilics.local_monge(s, u.uv)
    assert abs(jet["beta_hat"] - beta_hat) < 1e-6  # the fit recovers the designed cubic
    np.testing.assert_allclose(jet["cubic"], cubic_of(beta_hat), atol=1e-9)
    # classification is stable over two decades of loop radius
    for r in (0.01, 0.1, 0.5):
        assert umbilics.classify(s, u.uv, radius=r) == {"kind": kind, "index": u.index,
                                                          "n_lines": u.n_lines, "cubic_kind": kind}


def test_index_sum_on_a_larger_patch():
    # z = r^2/2R + cubic over [-5, 5]^2 with beta_hat = -2: more umbilics appear (two
    # monstars, one star besides the central monstar); all are genuine and their indices
    # add up to the winding of the field around the patch boundary (+1/2 + 1/2 + 1/2 - 1/2)
    s = rule_patch(-2.0, h=5.0)
    us = umbilics.find(s)
    assert sorted(u.kind for u in us) == ["monstar", "monstar", "monstar", "star"]
    assert all(u.kind == u.cubic_kind for u in us)
    assert all(u.residual < 1e-12 for u in us)
    u0, u1, v0, v1 = s.bounds
    t = np.linspace(0, 1, 4001)
    e = 1e-3
    loop = np.concatenate([np.column_stack([u0 + e + (u1 - u0 - 2 * e) * t, np.full_like(t, v0 + e)]),
                           np.column_stack([np.full_like(t, u1 - e), v0 + e + (v1 - v0 - 2 * e) * t]),
                           np.column_stack([u1 - e - (u1 - u0 - 2 * e) * t, np.full_like(t, v1 - e)]),
                           np.column_stack([np.full_like(t, u0 + e), v1 - e - (v1 - v0 - 2 * e) * t])])
    F, _, _ = umbilics.umbilic_function(s, loop)
    winding = np.sum(np.diff(np.unwrap(np.angle(F)))) / (2 * np.pi)
    assert round(winding) == round(2 * sum(u.index for u in us)) == 2


# ----------------------------------------------------------------------------- degenerate input
def test_sphere_patch_is_umbilic_everywhere():
    s = Surface(make.patch_face(make.sphere(5.0), 0.2, 5.0, -1.2, 1.2), "m")
    with pytest.raises(InputError, match="umbilic everywhere"):
        umbilics.find(s)


def test_non_generic_umbilic_of_a_surface_of_revolution():
    # z = r^2/20: an umbilic of index 1 at the origin (W vanishes to 4th order); found by the
    # minimum test, not classified as one of the three generic kinds
    s = Surface(make.bspline_face(analytic.polynomial_patch(lambda x, y: (x * x + y * y) / 20, (-3, 4), (-5, 2), 2)),
                "m")
    us = umbilics.find(s)
    assert len(us) == 1
    u = us[0]
    assert np.linalg.norm(u.point) < 1e-6  # F vanishes quadratically: only ~sqrt(eps) in position
    assert u.index == 1.0 and u.kind == "unknown" and u.cubic_kind == "unknown"


def test_refine_converges_quadratically_from_afar(surfaces):
    s = surfaces["half_ellipsoid"]
    ref = analytic.ellipsoid_umbilics()[1]  # (-x, 0, z)
    uv_ref = s.closest_point(ref[None, :]).uv[0]
    starts = uv_ref + np.array([[0.05, 0.04], [-0.03, 0.06], [0.0, -0.08]])
    uv, res = umbilics.refine(s, starts)
    assert np.all(res < 1e-13)
    assert np.linalg.norm(s.points(uv) - ref, axis=1).max() < 1e-9 * s.size


def test_to_dict_is_json(found):
    d = found["monkey_saddle"][0].to_dict()
    back = json.loads(json.dumps(d))
    assert set(back) == {"uv", "point", "k", "residual", "kind", "index", "n_lines", "cubic_kind"}
    assert back["kind"] == "star" and back["index"] == -0.5 and back["n_lines"] == 3
    assert all(isinstance(x, float) for x in back["uv"] + back["point"])


# ----------------------------------------------------------------------------- seams and poles
SEAM_AXES = (30.0, 20.0, 12.0)


def test_ellipsoid_lemon_on_the_seam():
    # periodic rational B-spline zone of a stretched unit sphere: latitude 0.2 .. pi/2 (the
    # north pole is a collapsed edge, not an umbilic there); the umbilics (+-x0, 0, z0) lie on
    # the meridians u = 0 (the seam) and u = pi
    s = Surface(make.stretched_sphere_face(SEAM_AXES, 0.2, np.pi / 2), "m")
    assert umbilics.periodic_directions(s) == (True, False)
    assert umbilics.collapsed_edges(s) == [(1, pytest.approx(np.pi / 2))]
    ref = analytic.ellipsoid_umbilics(SEAM_AXES)
    ref = ref[ref[:, 2] > 0]
    us = umbilics.find(s)
    assert [u.kind for u in us] == ["lemon", "lemon"]
    pts = np.array([u.point for u in us])
    assert nearest(pts, ref).max() < 1e-6 * s.size and nearest(ref, pts).max() < 1e-6 * s.size
    u_par = sorted(float(u.uv[0]) for u in us)
    assert min(u_par[0], 2 * np.pi - u_par[-1]) < 1e-9  # one on the seam u = 0 = 2 pi
    assert u_par[1] == pytest.approx(np.pi, abs=1e-9)
    # without the shifted search the seam lemon is missed (what this guards against)
    plain = umbilics._search(s, 32, 8, 1e-9, umbilics.FLAT_TOL, umbilics.SPHERE_TOL, poles=umbilics.collapsed_edges(s))
    assert len(plain["points"]) == 1


def test_pole_of_a_spheroid_is_found_with_index_one():
    # prolate spheroid (12, 12, 30): the pole (0, 0, 30) is the only umbilic of the zone,
    # k = c / a^2 there (surface of revolution: index 1, not one of the generic kinds)
    a, c = 12.0, 30.0
    s = Surface(make.stretched_sphere_face((a, a, c), 0.2, np.pi / 2), "m")
    us = umbilics.find(s)
    assert len(us) == 1
    u = us[0]
    assert np.linalg.norm(u.point - [0, 0, c]) < 1e-6 * s.size
    assert u.index == 1.0 and u.kind == "unknown"
    assert abs(abs(u.k) - c / a ** 2) < 1e-4 * c / a ** 2


# ----------------------------------------------------------------------------- umbilic regions
REAL = Path(__file__).resolve().parents[1] / "fixtures" / "real"


def _real(name, face=None):
    return load_surface(REAL / name, face)


def _area_where(s, keep, n=300):
    """Area of the samples of an n x n midpoint grid where keep(points, normals) holds."""
    u0, u1, v0, v1 = s.bounds
    du, dv = (u1 - u0) / n, (v1 - v0) / n
    U, V = np.meshgrid(u0 + du * (np.arange(n) + 0.5), v0 + dv * (np.arange(n) + 0.5), indexing="ij")
    uv = np.column_stack([U.ravel(), V.ravel()])
    d = s.evaluate(uv, 1)
    N = np.cross(d["Su"], d["Sv"])
    dA = np.linalg.norm(N, axis=1) * du * dv
    m = keep(d["S"], N / np.linalg.norm(N, axis=1, keepdims=True)) & s.contains(uv)
    return float(dA[m].sum())


def test_hullmod_flat_bottom_is_one_region_not_points():
    s = _real("hullmod_rhino_hull.igs")
    r = umbilics.find_all(s)
    z_bottom = float(s.bbox[0, 2])  # the keel plane, -8 m

    def on_bottom(P, n):
        return (P[:, 2] < z_bottom + 0.1) & (np.abs(n[:, 2]) > 0.999)

    bottom = _area_where(s, on_bottom)
    assert bottom > 300.0  # an independent measure of the flat bottom (~458 m^2)
    # no isolated umbilic on the bottom (there were 1,545 candidates on flat parts)
    pts = np.array([u.point for u in r.points]).reshape(-1, 3)
    nrm = s.normals(np.array([u.uv for u in r.points]).reshape(-1, 2)) if r.points else np.zeros((0, 3))
    assert not np.any(on_bottom(pts, nrm))
    assert len(r.points) <= 10
    # one area region on the bottom: centre on it, a sizeable fraction of its area
    flat = [g for g in r.regions if g.shape == "area" and abs(s.normals(g.centre_uv[None, :])[0, 2]) > 0.999]
    assert len(flat) == 1
    g = flat[0]
    assert g.kind == "flat" and abs(g.centre[2] - z_bottom) < 0.05
    assert 0.4 * bottom < g.area < 1.2 * bottom
    assert np.allclose(s.points(g.centre_uv[None, :])[0], g.centre, atol=1e-9 * s.size)
    d = json.loads(json.dumps(r.to_dict()))
    assert len(d["regions"]) == len(r.regions) and d["regions"][0]["kind"] in ("flat", "spherical")


def test_optiwise_face3_a_few_regions_few_points():
    s = _real("neumannkelvin_optiwise_hull.step", 3)
    r = umbilics.find_all(s)
    assert 1 <= len(r.regions) <= 10  # there were 2,613 isolated "umbilics" before
    assert len(r.points) <= 36
    big = r.regions[0]
    assert big.shape == "area" and big.kind == "flat"
    # the flat bottom strip: normal vertical, area against an independent measure
    assert abs(s.normals(big.centre_uv[None, :])[0, 2]) > 0.999

    def flat_bottom(P, n):
        return np.abs(n[:, 2]) > 0.9999

    ref = _area_where(s, flat_bottom, n=200)
    assert 0.5 * ref < big.area < 1.5 * ref


def _partly_flat_face():
    """Cubic x quadratic B-spline over [0, 30] x [0, 10] m, x = 10 u: the first knot span
    (x < 10) depends only on poles of height 0, so it is exactly planar (100 m^2); beyond it
    the surface rises and bends in both directions."""
    from pqcad.geometry.bspline import BSplineSurfaceData

    uk = np.array([0, 0, 0, 0, 1, 2, 3, 3, 3, 3], float)
    vk = np.array([0, 0, 0, 1, 1, 1], float)
    gu = np.array([0, 1 / 3, 1, 2, 8 / 3, 3])  # Greville abscissae: x = 10 u exactly
    gv = np.array([0, 0.5, 1])
    poles = np.zeros((6, 3, 3))
    poles[..., 0] = 10 * gu[:, None]
    poles[..., 1] = 10 * gv[None, :]
    poles[4, :, 2] = [2.0, 3.0, 2.0]
    poles[5, :, 2] = [6.0, 9.0, 6.0]
    return Surface(make.bspline_face(BSplineSurfaceData(3, 2, uk, vk, poles)), "m")


def test_exactly_flat_part_is_one_flat_region():
    s = _partly_flat_face()
    r = umbilics.find_all(s)
    areas = [g for g in r.regions if g.shape == "area"]
    assert len(areas) == 1
    g = areas[0]
    assert g.kind == "flat" and abs(g.k) < 1e-3 * r.kappa
    # the planar span is 100 m^2; the region is made of starting cells (1/32 of the
    # width each) plus the flat samples around them, which may reach just beyond the knot
    assert 95.0 < g.area < 110.0
    assert g.bbox[0, 0] < 1e-9 and 9.0 < g.bbox[1, 0] < 13.0 and g.centre[0] < 10.0
    assert all(u.point[0] > 13.0 for u in r.points)  # no isolated point on the plane
