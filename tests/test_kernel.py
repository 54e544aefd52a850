"""The kernel layer against OpenCascade and closed forms: evaluation, curvature, closest
points, trims, boundaries, STEP/IGES round trips, real public files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
from OCP.BRepExtrema import BRepExtrema_DistShapeShape
from OCP.gp import gp_Pnt, gp_Vec

from pqcad.geometry import analytic
from pqcad.cad import Surface, list_faces, load_surface, read_cad, write_iges, write_step
from pqcad.cad import make
from pqcad.cad.io import surface_type
from conftest import ROOT, FIX, REAL  # noqa: E402  (shared test paths)

FIXTURES = ["elliptic_paraboloid", "hyperbolic_paraboloid", "monkey_saddle", "wave_roof",
            "trimmed_freeform", "half_ellipsoid", "torus_patch"]
REAL_FILES = sorted(p for p in REAL.glob("*") if p.suffix.lower() in {".step", ".stp", ".iges", ".igs"})


@pytest.fixture(scope="module")
def surfaces():
    return {name: load_surface(FIX / f"{name}.step") for name in FIXTURES}


def random_uv(s: Surface, n, rng, margin=0.0, inside=True):
    u0, u1, v0, v1 = s.bounds
    du, dv = (u1 - u0) * margin, (v1 - v0) * margin
    uv = np.column_stack([rng.uniform(u0 + du, u1 - du, 4 * n), rng.uniform(v0 + dv, v1 - dv, 4 * n)])
    if inside:
        uv = uv[s.contains(uv)]
    return uv[:n]


def ocp_d2(s: Surface, uv):
    out = {k: np.empty((len(uv), 3)) for k in ("S", "Su", "Sv", "Suu", "Suv", "Svv")}
    p = gp_Pnt()
    vs = [gp_Vec() for _ in range(5)]
    for i, (u, v) in enumerate(uv):
        s.geom.D2(float(u), float(v), p, *vs)
        out["S"][i] = p.X(), p.Y(), p.Z()
        for k, vec in zip(("Su", "Sv", "Suu", "Svv", "Suv"), vs):
            out[k][i] = vec.X(), vec.Y(), vec.Z()
    return out


def ocp_distance(face, P):
    out = []
    for p in P:
        d = BRepExtrema_DistShapeShape(BRepBuilderAPI_MakeVertex(gp_Pnt(*map(float, p))).Vertex(), face)
        out.append(d.Value())
    return np.array(out)


# ----------------------------------------------------------------------------- evaluation
@pytest.mark.parametrize("name", FIXTURES)
def test_numpy_bspline_matches_ocp(surfaces, name):
    s = surfaces[name]
    uv = random_uv(s, 300, np.random.default_rng(0), inside=False)
    ours, ref = s.evaluate(uv, 2), ocp_d2(s, uv)
    scale = max(np.abs(v).max() for v in ref.values())  # Suv of a paraboloid is exactly 0
    for k in ref:
        assert np.abs(ours[k] - ref[k]).max() <= 1e-12 * scale, k


@pytest.mark.parametrize("path", REAL_FILES, ids=lambda p: p.name)
def test_real_file_loads_and_evaluates(path):
    info = list_faces(path)
    assert info["n_faces"] >= 1 and info["unit"] in {"m", "mm", "ft"}
    for f in info["faces"]:
        assert f["area"] > 0 and "error" not in f
    cad = read_cad(path)
    for i, face in enumerate(cad.faces):
        if surface_type(face) == "plane":
            continue
        s = Surface(face, cad.unit)
        uv = random_uv(s, 100, np.random.default_rng(i), inside=False)
        ours, ref = s.evaluate(uv, 2), ocp_d2(s, uv)
        for k in ("S", "Su", "Sv"):
            assert np.abs(ours[k] - ref[k]).max() <= 1e-10 * max(np.abs(ref[k]).max(), s.size), k
        c, co = s.curvature(uv), s.curvature_ocp(uv)
        kscale = np.abs(co.k1).max() + np.abs(co.k2).max()
        # near-degenerate faces (bug25013 has |k| ~ 3.6e4) lose digits in both computations
        assert np.abs(c.k1 - co.k1).max() <= 1e-7 * kscale
        assert np.abs(c.k2 - co.k2).max() <= 1e-7 * kscale


def test_real_file_units():
    wig_step, wig_iges = read_cad(REAL / "dealii_wigley.step"), read_cad(REAL / "dealii_wigley.iges")
    fus = read_cad(FIX / "fuselage_ft.step")
    assert (wig_step.unit, wig_iges.unit, fus.unit) == ("m", "m", "ft")
    for cad in (wig_step, wig_iges):  # the Wigley hull is 2.5 m long, in metres
        s = load_surface(cad.path)
        assert s.bbox[1, 0] - s.bbox[0, 0] == pytest.approx(2.5, rel=1e-6)
    s = load_surface(fus.path, 0)
    assert s.bbox[1, 0] - s.bbox[0, 0] == pytest.approx(60.0, rel=1e-6)  # half the 120 ft spheroid, in feet


# ----------------------------------------------------------------------------- curvature
def _check_frame(c):
    for v in (c.d1, c.d2, c.normal):
        assert np.allclose(np.linalg.norm(v, axis=1), 1, atol=1e-12)
    assert np.abs(np.einsum("ij,ij->i", c.d1, c.d2)).max() < 1e-10
    assert np.abs(np.einsum("ij,ij->i", c.d1, c.normal)).max() < 1e-10
    assert np.all(c.k1 >= c.k2)


def test_sphere_curvature():
    R = 5.0
    s = Surface(make.patch_face(make.sphere(R), 0.2, 5.0, -1.2, 1.2), "m")
    uv = random_uv(s, 200, np.random.default_rng(1))
    for c in (s.curvature(uv), s.curvature_ocp(uv)):
        # outward normal and OpenCascade's sign convention: k = -1/R
        assert np.allclose(c.k1, -1 / R, rtol=1e-10) and np.allclose(c.k2, -1 / R, rtol=1e-10)
        assert np.allclose(c.K, 1 / R ** 2, rtol=1e-10) and np.allclose(c.H, -1 / R, rtol=1e-10)
        P = s.points(uv)
        assert np.allclose(c.normal, P / R, atol=1e-10)


def test_cylinder_curvature():
    R = 3.0
    s = Surface(make.patch_face(make.cylinder(R), 0.0, 4.0, -2.0, 5.0), "m")
    uv = random_uv(s, 200, np.random.default_rng(2))
    for c in (s.curvature(uv), s.curvature_ocp(uv)):
        _check_frame(c)
        assert np.allclose(c.k1, 0, atol=1e-10) and np.allclose(c.k2, -1 / R, rtol=1e-10)
        assert np.allclose(np.abs(c.d1[:, 2]), 1, atol=1e-9)  # the straight direction is the axis
        assert np.abs(c.d2[:, 2]).max() < 1e-9


def test_torus_curvature_at_equators():
    Rm, r = 20.0, 6.0
    s = Surface(make.patch_face(make.torus(Rm, r), 0.0, 2.0, -2.9, 3.3), "m")
    # the NURBS conversion may shift the periodic parameter range: find the equators by
    # their known 3D points
    ang = np.linspace(0.1, 1.9, 20)
    ring = np.column_stack([np.cos(ang), np.sin(ang), np.zeros(20)])
    cp_out, cp_in = s.closest_point((Rm + r) * ring), s.closest_point((Rm - r) * ring)
    assert max(cp_out.distance.max(), cp_in.distance.max()) < 1e-9 * s.size
    outer, inner = cp_out.uv, cp_in.uv
    for c in (s.curvature(outer), s.curvature_ocp(outer)):
        _check_frame(c)
        assert np.allclose(c.k1, -1 / (Rm + r), rtol=1e-10) and np.allclose(c.k2, -1 / r, rtol=1e-10)
        assert np.abs(c.d1[:, 2]).max() < 1e-9  # ring direction is horizontal
    for c in (s.curvature(inner), s.curvature_ocp(inner)):
        assert np.allclose(c.k1, 1 / (Rm - r), rtol=1e-10) and np.allclose(c.k2, -1 / r, rtol=1e-10)
        assert np.allclose(c.K, -1 / (r * (Rm - r)), rtol=1e-10)


# measured accuracy of the interpolated fixtures against their formulas (k in 1/m)
FIT_TOL = {"wave_roof": (2e-4, 5e-3), "trimmed_freeform": (2e-4, 5e-3)}  # (height m, k rel. to max|k|)


@pytest.mark.parametrize("name", ["elliptic_paraboloid", "hyperbolic_paraboloid", "monkey_saddle",
                                  "wave_roof", "trimmed_freeform"])
def test_monge_fixture_curvature_against_formula(surfaces, name):
    s = surfaces[name]
    p = analytic.MONGE_FIXTURES[name]
    uv = random_uv(s, 500, np.random.default_rng(3))
    P = s.points(uv)
    x, y = P[:, 0], P[:, 1]
    k1, k2, K, H = p.curvature(x, y)
    c = s.curvature(uv)
    kmax = np.abs(np.concatenate([k1, k2])).max()
    ztol, ktol = FIT_TOL.get(name, (1e-12 * s.size, 1e-10))
    assert np.abs(P[:, 2] - p.f(x, y)).max() <= ztol
    assert np.abs(c.k1 - k1).max() <= ktol * kmax
    assert np.abs(c.k2 - k2).max() <= ktol * kmax
    assert np.abs(c.K - K).max() <= 2 * ktol * kmax ** 2
    assert np.all(c.normal[:, 2] > 0)  # upward normals
    _check_frame(c)


def test_half_ellipsoid_curvature_and_umbilics(surfaces):
    s = surfaces["half_ellipsoid"]
    a, b, c_ = analytic.ELLIPSOID_AXES
    uv = random_uv(s, 500, np.random.default_rng(4))
    P = s.points(uv)
    assert np.abs((P / [a, b, c_]) ** 2 @ np.ones(3) - 1).max() < 1e-12
    assert P[:, 2].min() >= -1e-9
    K, H = analytic.ellipsoid_curvature(P)
    cv = s.curvature(uv)
    assert np.allclose(cv.K, K, rtol=1e-9) and np.allclose(np.abs(cv.H), H, rtol=1e-9)
    # the two upper umbilics: k1 = k2 there (closest points give their parameters)
    U = analytic.ellipsoid_umbilics()[:2]
    cp = s.closest_point(U)
    assert cp.distance.max() < 1e-9 * s.size
    cu = s.curvature(cp.uv)
    assert np.abs(cu.k1 - cu.k2).max() < 1e-7 * np.abs(cu.k1).max()
    # ... and clearly not 10 cm away
    far = s.curvature(s.closest_point(U + [0.1, 0.1, 0]).uv)
    assert np.abs(far.k1 - far.k2).min() > 1e-4 * np.abs(cu.k1).max()


def test_torus_fixture_curvature(surfaces):
    s = surfaces["torus_patch"]  # millimetres
    t = analytic.TORUS
    uv = random_uv(s, 300, np.random.default_rng(5))
    P = s.points(uv)
    rho = np.hypot(P[:, 0], P[:, 1])
    v = np.arctan2(P[:, 2], rho - t["major"])
    tube, ring = analytic.torus_curvature(v)
    c = s.curvature(uv)
    assert np.allclose(np.sort(np.abs(np.column_stack([c.k1, c.k2])), axis=1),
                       np.sort(np.abs(np.column_stack([tube, ring])), axis=1), rtol=1e-9, atol=1e-15)
    assert np.allclose(c.K, tube * ring, rtol=1e-8, atol=1e-16)  # K = k_tube k_ring


# ----------------------------------------------------------------------------- closest point
@pytest.mark.parametrize("name", FIXTURES)
def test_closest_point_of_offset_points_is_exact(surfaces, name):
    """P = S(uv) + t n(uv) with |t| well below the radius of curvature: the foot is S(uv)."""
    s = surfaces[name]
    rng = np.random.default_rng(6)
    uv = random_uv(s, 400, rng, margin=0.1)
    c = s.curvature(uv)
    rmin = 1.0 / np.maximum(np.abs(c.k1), np.abs(c.k2)).max()
    t = rng.uniform(-0.3, 0.3, len(uv)) * min(rmin, 0.05 * s.size)
    P = s.points(uv) + t[:, None] * c.normal
    for uv0 in (None, uv + 1e-3 * rng.standard_normal(uv.shape)):
        cp = s.closest_point(P, uv0=uv0)
        assert np.abs(cp.distance - np.abs(t)).max() <= 1e-9 * s.size
        assert np.abs(cp.points - s.points(uv)).max() <= 1e-8 * s.size
        assert not cp.on_boundary.any()


@pytest.mark.parametrize("name", FIXTURES)
def test_closest_point_against_ocp(surfaces, name):
    """Random points near the face (also beyond its edges) against BRepExtrema."""
    s = surfaces[name]
    rng = np.random.default_rng(7)
    uv = random_uv(s, 150, rng, inside=False)
    P = s.points(uv) + s.normals(uv) * rng.uniform(-0.02, 0.02, (len(uv), 1)) * s.size \
        + rng.normal(size=(len(uv), 3)) * 0.02 * s.size
    cp = s.closest_point(P)
    ref = ocp_distance(s.face, P)
    assert np.abs(cp.distance - ref).max() <= 1e-7 * s.size
    assert np.allclose(np.linalg.norm(cp.points - P, axis=1), cp.distance)


@pytest.mark.parametrize("name", ["hullmod_rhino_hull.igs", "dealii_wigley.iges", "bladex_blade_upper.iges"])
def test_closest_point_on_real_faces_is_never_farther_than_a_known_surface_point(name):
    """Points a little off a real face (near its collapsed edges and boundary too): the
    closest point, cold or warm-started, is never farther than the surface point the test
    moved off (hullmod's pole once sent such a foot to the far corner, 147 m off for a point
    0.2 m from the surface) and agrees with OpenCascade's BRepExtrema."""
    s = load_surface(REAL / name)
    rng = np.random.default_rng(11)
    u0, u1, v0, v1 = s.bounds
    a = rng.uniform(0, 0.03, (100, 4)) * [u1 - u0, u1 - u0, v1 - v0, v1 - v0]  # a band along each side
    uu, vv = rng.uniform(u0, u1, (4, 100)), rng.uniform(v0, v1, (4, 100))
    uv = np.vstack([np.column_stack([u0 + a[:, 0], vv[0]]), np.column_stack([u1 - a[:, 1], vv[1]]),
                    np.column_stack([uu[0], v0 + a[:, 2]]), np.column_stack([uu[1], v1 - a[:, 3]]),
                    random_uv(s, 100, rng)])
    Q = s.points(uv)
    P = Q + rng.normal(size=Q.shape) * 2e-3 * s.size
    cold, warm = s.closest_point(P), s.closest_point(P, uv0=uv)  # warm: started at the point moved off
    for cp in (cold, warm):
        assert (cp.distance <= np.linalg.norm(P - Q, axis=1) + 1e-9 * s.size).all()
    assert np.abs(cold.distance - ocp_distance(s.face, P)).max() <= 1e-6 * s.size  # a warm foot may be a local one


def test_trimmed_face_sends_outside_points_to_the_boundary(surfaces):
    s = surfaces["trimmed_freeform"]
    assert s.trimmed and len(s.uv_loops) == 2
    # points above the hole and beyond the elliptical outline, in the parameter domain
    hu, hv, r = analytic.FREEFORM_HOLE
    ang = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    in_hole = np.column_stack([hu + 0.4 * r * np.cos(ang), hv + 0.4 * r * np.sin(ang)])
    cu, cv, au, av = analytic.FREEFORM_OUTER
    beyond = np.column_stack([cu + 1.04 * au * np.cos(ang), cv + 1.04 * av * np.sin(ang)])
    for uvq in (in_hole, beyond):
        assert not s.contains(uvq).any()
        P = s.points(uvq) + s.normals(uvq) * 0.3
        cp = s.closest_point(P)
        assert cp.on_boundary.all()
        ref = ocp_distance(s.face, P)
        assert np.abs(cp.distance - ref).max() <= 1e-7 * s.size
        bp, buv, bd = s.closest_boundary_point(P)
        assert np.allclose(bp, cp.points, atol=1e-9 * s.size)
        # the boundary foot is on the surface too
        assert np.abs(s.points(cp.uv) - cp.points).max() < 1e-6 * s.size


def test_closest_point_rejects_nan(surfaces):
    from pqcad.errors import InputError

    with pytest.raises(InputError, match="non-finite"):
        surfaces["wave_roof"].closest_point(np.array([[0.0, np.nan, 1.0]]))


# ----------------------------------------------------------------------------- boundary
def test_boundary_and_corners_of_a_rectangle_patch(surfaces):
    s = surfaces["wave_roof"]
    assert not s.trimmed
    loops = s.boundary_loops
    assert len(loops) == 1
    length = np.linalg.norm(np.diff(np.vstack([loops[0], loops[0][:1]]), axis=0), axis=1).sum()
    assert 2 * (120 + 24) < length < 2 * (120 + 24) * 1.05  # the perimeter, a bit longer for the waves
    cr = s.corners()
    assert len(cr["points"]) == 4
    expected = np.array([[0, -12], [120, -12], [120, 12], [0, 12]], float)
    for e in expected:
        assert np.min(np.linalg.norm(cr["points"][:, :2] - e, axis=1)) < 1e-9
    assert np.all((cr["angle_deg"] > 60) & (cr["angle_deg"] < 120))


def test_boundary_of_trimmed_face(surfaces):
    s = surfaces["trimmed_freeform"]
    assert len(s.corners()["points"]) == 0  # smooth ellipse and circle
    outer, hole = s.uv_loops
    cu, cv, au, av = analytic.FREEFORM_OUTER
    rho = ((outer[:, 0] - cu) / au) ** 2 + ((outer[:, 1] - cv) / av) ** 2
    assert np.abs(rho - 1).max() < 2e-3  # interpolated through 48 points of the ellipse
    for loop3d, loopuv in zip(s.boundary_loops, s.uv_loops):
        assert np.abs(s.points(loopuv) - loop3d).max() < 1e-6 * s.size


# ----------------------------------------------------------------------------- files
@pytest.mark.parametrize("name", FIXTURES)
def test_step_and_iges_fixtures_agree_and_round_trip(surfaces, name, tmp_path):
    s = surfaces[name]
    s_iges = load_surface(FIX / f"{name}.iges")
    assert s_iges.unit == s.unit
    uv = random_uv(s, 200, np.random.default_rng(8), inside=False)
    assert np.abs(s_iges.points(uv) - s.points(uv)).max() <= 1e-9 * s.size
    assert s_iges.area == pytest.approx(s.area, rel=1e-6)
    for fmt, writer in (("step", write_step), ("iges", write_iges)):
        out = tmp_path / f"again.{fmt}"
        writer(out, s.face, s.unit)
        back = load_surface(out)
        assert back.unit == s.unit and back.trimmed == s.trimmed
        assert np.abs(back.points(uv) - s.points(uv)).max() <= 1e-9 * s.size
        assert back.area == pytest.approx(s.area, rel=1e-6)
    assert [p.name for p in tmp_path.iterdir()] and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_surface_accepts_cadquery_objects():
    import cadquery as cq

    wp = cq.Workplane().sphere(4.0)
    s = Surface(wp, "mm")
    uv = random_uv(s, 50, np.random.default_rng(9), margin=0.1)
    assert np.allclose(np.abs(s.curvature(uv).k1), 0.25, rtol=1e-9)
    s2 = Surface(wp.faces().val(), "mm")
    assert s2.area == pytest.approx(4 * np.pi * 16, rel=1e-12)  # rational, untrimmed: numpy quadrature


def test_patch_area_against_closed_forms_and_opencascade(surfaces):
    from scipy.integrate import dblquad
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps
    from pqcad.cad._ocp import static
    from pqcad.geometry.bspline import patch_area

    # z = xy/12 over [-8, 8]^2: |S_x x S_y| = sqrt(1 + (x^2 + y^2)/144)
    s = surfaces["hyperbolic_paraboloid"]
    ref = dblquad(lambda y, x: np.sqrt(1.0 + (x * x + y * y) / 144.0), -8, 8, -8, 8, epsabs=1e-11, epsrel=1e-13)[0]
    assert not s.trimmed and s.area == pytest.approx(ref, rel=1e-11)
    # the monkey saddle, one Bezier span: z = (x^3 - 3xy^2)/400 over [-10, 10]^2
    m = surfaces["monkey_saddle"]
    ref = dblquad(lambda y, x: np.sqrt(1.0 + ((3 * x * x - 3 * y * y) ** 2 + (6 * x * y) ** 2) / 400.0 ** 2),
                  -10, 10, -10, 10, epsabs=1e-11, epsrel=1e-13)[0]
    assert m.area == pytest.approx(ref, rel=1e-11)
    for name in ("wave_roof", "torus_patch", "half_ellipsoid"):  # OpenCascade's adaptive rule at 1e-9
        t = surfaces[name]
        props = GProp_GProps()
        static(BRepGProp, "SurfaceProperties")(t.face, props, 1e-9)
        assert patch_area(t.data, t.bounds) == pytest.approx(props.Mass(), rel=1e-6)
        assert patch_area(t.data, t.bounds) == pytest.approx(patch_area(t.data, t.bounds, n=30), rel=1e-12)
