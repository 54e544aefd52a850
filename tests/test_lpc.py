"""Step 1: lines of principal curvature on real surfaces, checked against the exact field."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pqcad.sketch import lpc
from pqcad.cad import Surface, load_surface, make
from pqcad.cad.curves import curve_deviation
from pqcad.cad.xcaf import read_named_step
from pqcad.errors import InputError
from conftest import ROOT, FIX  # noqa: E402  (shared test paths)



@pytest.fixture(scope="module")
def roof():
    return load_surface(FIX / "wave_roof.step")


@pytest.fixture(scope="module")
def roof_sketch(roof):
    return lpc.sketch(roof, seed_grid_n=4, step=0.4, umbilics=None)


def node_angles_deg(surface, line):
    """Angle at every node between the line's tangent and its family's principal direction.

    Interior nodes: three-point differences of the polyline (second order). End nodes (the
    last step to a boundary is shorter): the end chord against the field at its midpoint.
    """
    P, uv = line.points, line.uv
    T = np.empty_like(P)
    h1 = np.linalg.norm(P[1:-1] - P[:-2], axis=1)[:, None]
    h2 = np.linalg.norm(P[2:] - P[1:-1], axis=1)[:, None]
    # second-order derivative on unequal spacing (the last step to a boundary is short)
    T[1:-1] = (h1 ** 2 * (P[2:] - P[1:-1]) + h2 ** 2 * (P[1:-1] - P[:-2])) / (h1 * h2 * (h1 + h2))
    T[0], T[-1] = P[1] - P[0], P[-1] - P[-2]
    at = uv.copy()
    at[0], at[-1] = 0.5 * (uv[0] + uv[1]), 0.5 * (uv[-1] + uv[-2])
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    c = surface.curvature(at)
    d = c.d1 if line.family == "max" else c.d2
    return np.degrees(np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", T, d)), 0, 1)))


@pytest.mark.parametrize("name", ["wave_roof", "half_ellipsoid", "trimmed_freeform", "monkey_saddle"])
def test_every_node_follows_its_principal_direction(name):
    s = load_surface(FIX / f"{name}.step")
    sk = lpc.sketch(s, seed_grid_n=4)  # umbilics found and avoided
    assert sk.family("max") and sk.family("min")
    U = np.array([u.point for u in sk.umbilics]).reshape(-1, 3)
    for ln in sk.lines:
        if len(ln.points) < 3:
            continue
        ang = node_angles_deg(s, ln)
        # the field itself is singular at an umbilic: judge the nodes a few steps away
        if len(U):
            d = np.min(np.linalg.norm(ln.points[:, None] - U[None], axis=2), axis=1)
            ang = ang[d > 5 * sk.params["step"]]
        assert ang.size == 0 or ang.max() < 0.5, (ln.family, ln.stops, ang.max())


def test_lines_stop_at_umbilics():
    s = load_surface(FIX / "half_ellipsoid.step")
    sk = lpc.sketch(s, seed_grid_n=8)
    U = np.array([u.point for u in sk.umbilics])
    assert len(U) == 2 and {u.kind for u in sk.umbilics} == {"lemon"}
    ends = [ln.points[k] for ln in sk.lines for k, r in zip((0, -1), ln.stops) if r == "umbilic"]
    assert ends
    d = np.min(np.linalg.norm(np.array(ends)[:, None] - U[None], axis=2), axis=1)
    assert d.max() <= sk.params["step"] * 1.0001


def _segment_crossings(a, b):
    """Intersections of two uv polylines: (i, j, t, s) for segments a[i]a[i+1], b[j]b[j+1]."""
    out = []
    A0, A1 = a[:-1], a[1:]
    B0, B1 = b[:-1], b[1:]
    for i in range(len(A0)):
        r = A1[i] - A0[i]
        sdir = B1 - B0
        den = r[0] * sdir[:, 1] - r[1] * sdir[:, 0]
        q = B0 - A0[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (q[:, 0] * sdir[:, 1] - q[:, 1] * sdir[:, 0]) / den
            u = (q[:, 0] * r[1] - q[:, 1] * r[0]) / den
        for j in np.flatnonzero((t >= 0) & (t <= 1) & (u >= 0) & (u <= 1) & (den != 0)):
            out.append((i, j))
    return out


def test_max_and_min_lines_cross_at_right_angles(roof, roof_sketch):
    crossings = 0
    for a in roof_sketch.family("max"):
        for b in roof_sketch.family("min"):
            for i, j in _segment_crossings(a.uv, b.uv):
                ta = a.points[i + 1] - a.points[i]
                tb = b.points[j + 1] - b.points[j]
                ang = math.degrees(math.acos(abs(ta @ tb) / np.linalg.norm(ta) / np.linalg.norm(tb)))
                assert abs(90 - ang) < 1.0
                crossings += 1
    assert crossings > 20


def test_lines_on_a_surface_of_revolution_are_meridians_and_parallels():
    s = load_surface(FIX / "torus_patch.step")  # a torus: revolution about z
    sk = lpc.sketch(s, seed_grid_n=3, umbilics=None)
    for ln in sk.lines:
        P = ln.points
        azimuth = np.unwrap(np.arctan2(P[:, 1], P[:, 0]))
        meridian = np.ptp(azimuth) < 1e-6
        parallel = np.ptp(P[:, 2]) < 1e-6 * s.size and np.ptp(np.hypot(P[:, 0], P[:, 1])) < 1e-6 * s.size
        assert meridian != parallel, (ln.family, np.ptp(azimuth), np.ptp(P[:, 2]))
    # the tube circles (meridians) carry the larger curvature 1/r: the max family here
    # has the outward-normal sign convention, so meridians are the min family (k = -1/r)
    for ln in sk.family("min"):
        assert np.ptp(np.unwrap(np.arctan2(ln.points[:, 1], ln.points[:, 0]))) < 1e-6


def test_lines_stop_at_the_trimmed_boundary():
    s = load_surface(FIX / "trimmed_freeform.step")
    sk = lpc.sketch(s, seed_grid_n=5, umbilics=None)
    ends = []
    for ln in sk.lines:
        assert s.contains(ln.uv).all()
        for k, reason in zip((0, -1), ln.stops):
            if reason == "boundary":
                ends.append(ln.points[k])
    assert len(ends) > 20
    _, _, dist = s.closest_boundary_point(np.array(ends))
    assert dist.max() < 0.02 * sk.params["step"]


def test_closed_lines_close():
    s = load_surface(FIX / "half_ellipsoid.step")
    # a seed between the umbilics: its max line is a closed loop around them? no: on the
    # ellipsoid the closed lines are the ones around each pair of umbilics; find at least one
    sk = lpc.sketch(s, seed_grid_n=6, umbilics=None)
    closed = [ln for ln in sk.lines if ln.closed]
    assert closed
    for ln in closed:
        assert np.linalg.norm(ln.points[0] - ln.points[-1]) < 1e-9 * s.size
        assert ln.length > 10 * sk.params["step"]


def test_seed_growing_spacing(roof):
    base = lpc.trace_lines(roof, np.array([[0.5, 0.5]]), 0, 0.2, 1000, umbilics_uv=None)[0]
    for alpha in (0.0, 5.0):
        h = 4.0
        seeds = lpc.grow_seeds(roof, base, 6, h, alpha)
        assert len(seeds) == 12
        P = roof.points(seeds)
        # consecutive seeds along the line: arclength spacing follows eq. 4.4
        c = roof.curvature(seeds)
        kappa = np.abs(c.k1)
        expected = h / (1 + alpha * np.log10(1 + kappa))
        for side in (slice(0, 6), slice(6, 12)):
            Q = np.vstack([base.points[base.seed_index], P[side]])
            chord = np.linalg.norm(np.diff(Q, axis=0), axis=1)
            # chords are a little shorter than arcs; kappa is taken at the previous seed
            assert np.all(chord <= h + 1e-9)
            assert np.all(chord > 0.95 * np.min(expected[side]))
    sk = lpc.sketch(roof, seed_grid_n=1, grow=3, grow_dir="max", grow_h=5.0, umbilics=None)
    assert len(sk.family("min")) == 1 + 6 and len(sk.family("max")) == 1


def test_evenly_spaced_network(roof):
    D = 4.0
    sk = lpc.sketch(roof, spacing=D, umbilics=None)
    for fam in ("max", "min"):
        lines = sk.family(fam)
        assert len(lines) >= 4
        for i, a in enumerate(lines):
            for b in lines[i + 1:]:
                d = np.linalg.norm(a.points[::5, None, :] - b.points[None, ::5, :], axis=2).min()
                assert d > 0.45 * D
    # coverage: most of the roof is within one spacing of a line of each family
    rng = np.random.default_rng(0)
    uv = rng.uniform(size=(400, 2))
    P = roof.points(uv)
    for fam in ("max", "min"):
        allp = np.concatenate([ln.points for ln in sk.family(fam)])
        d = np.min(np.linalg.norm(P[:, None, :] - allp[None, ::2, :], axis=2), axis=1)
        assert np.mean(d < D) > 0.9


def test_bad_parameters(roof):
    with pytest.raises(InputError, match="step must be a positive"):
        lpc.sketch(roof, step=0.0, umbilics=None)
    with pytest.raises(InputError, match="step limit"):
        lpc.sketch(roof, steps=-5, umbilics=None)
    with pytest.raises(InputError, match="off the surface"):
        lpc.sketch(roof, seeds=np.array([[60.0, 0.0, 50.0]]), umbilics=None)
    with pytest.raises(InputError, match="grow direction"):
        lpc.sketch(roof, grow=2, grow_dir="sideways", umbilics=None)
    with pytest.raises(InputError, match="spacing"):
        lpc.sketch(roof, spacing=-1.0, umbilics=None)


def test_flat_bspline_is_umbilic_everywhere():
    from pqcad.geometry.analytic import polynomial_patch

    flat = Surface(make.bspline_face(polynomial_patch(lambda x, y: 0 * x + 2.0, (0, 10), (0, 5), 2)), "m")
    with pytest.raises(InputError, match="umbilic everywhere"):
        lpc.sketch(flat, umbilics=None)


def test_sketch_step_and_json_round_trip(roof, roof_sketch, tmp_path):
    from pqcad.cad.curves import write_sketch_step

    path = tmp_path / "lpc.step"
    n = write_sketch_step(path, roof_sketch)
    items, unit = read_named_step(path)
    assert unit == "m" and len(items) == n == len(roof_sketch.lines)
    names = [it.name for it in items]
    assert names[0] == "LPC-max-0001" and sum(x.startswith("LPC-min-") for x in names) == len(roof_sketch.family("min"))
    assert {it.layer for it in items} == {"LPC max", "LPC min"}
    for it in items:
        r, g, b = it.color
        assert (r > 0.7 and b < 0.3) if it.name.startswith("LPC-max") else (b > 0.7 and r < 0.3)
    # the fitted curves pass through the traced nodes
    from OCP.BRep import BRep_Tool
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    exp = TopExp_Explorer(items[0].shape, TopAbs_EDGE)
    edge = TopoDS.Edge_s(exp.Current())
    curve = BRep_Tool.Curve_s(edge, 0.0, 1.0)
    ln = roof_sketch.lines[0]
    assert curve_deviation(curve, ln.points[::10]) < 1e-2 * roof_sketch.params["step"]
    d = roof_sketch.to_dict()
    text = json.dumps(d)
    assert json.loads(text)["n_lines"] == {"max": len(roof_sketch.family("max")), "min": len(roof_sketch.family("min"))}


def test_cli_lpc(tmp_path):
    out = tmp_path / "lpc.step"
    png, js = tmp_path / "lpc.png", tmp_path / "lpc.json"
    p = subprocess.run([sys.executable, "-m", "pqcad.cli", "lpc", str(FIX / "wave_roof.step"), "--seed-grid", "3",
                        "--step", "400mm", "--no-umbilics", "-o", str(out), "--png", str(png), "--json", str(js)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert out.stat().st_size > 0 and png.stat().st_size > 10000
    d = json.loads(js.read_text())
    assert d["params"]["step"] == pytest.approx(0.4) and d["unit"] == "m"
    assert "max and" in p.stdout
    bad = subprocess.run([sys.executable, "-m", "pqcad.cli", "lpc", str(FIX / "wave_roof.step"), "--step", "0",
                          "--no-umbilics"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and bad.stderr.startswith("pqcad: ") and "Traceback" not in bad.stderr


def test_cli_umbilics(capsys):
    from pqcad.geometry.analytic import ellipsoid_umbilics
    from pqcad.cli import main

    assert main(["umbilics", str(FIX / "half_ellipsoid.step"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["unit"] == "m" and [u["kind"] for u in d["umbilics"]] == ["lemon", "lemon"]
    assert d["regions"] == []  # a smooth ellipsoid has no flat or spherical area
    got = np.array(sorted(u["point"] for u in d["umbilics"]))
    want = np.array(sorted(ellipsoid_umbilics()[:2].tolist()))
    assert np.abs(got - want).max() < 1e-4 * 30.0
    assert main(["umbilics", str(FIX / "monkey_saddle.step")]) == 0
    assert "star" in capsys.readouterr().out


# ----------------------------------------------------------------------------- writing the sketch
def _helix(n):
    t = np.linspace(0.0, 6 * np.pi, n)
    return np.column_stack([10 * np.cos(t), 10 * np.sin(t), 2.0 * t]), t


def test_fit_polyline_few_nodes_within_tolerance():
    from scipy.interpolate import BSpline

    P, _ = _helix(5000)  # a traced line with thousands of nodes
    tol = 1e-3
    fit = lpc.fit_polyline(P, tol)
    assert len(fit.nodes) < 200 and fit.deviation <= tol
    # independent check: distance of every node to a dense sampling of the spline
    spl = BSpline(fit.knots, fit.poles, fit.degree)
    Q = spl(np.linspace(fit.knots[0], fit.knots[-1], 200001))
    from scipy.spatial import cKDTree

    d, _ = cKDTree(Q).query(P)
    assert d.max() <= tol + 1e-4  # the dense sampling is 1e-4 apart at most
    # a polyline needs more nodes (chord sagitta kappa h^2 / 8: 210 evenly spaced at 1e-2)
    keep = lpc.polyline_nodes(P, 1e-2, max_points=1000)
    from pqcad.geometry.polyline_fit import _chord_deviation

    dev, _ = _chord_deviation(P, keep)
    assert dev.max() <= 1e-2 and 210 <= len(keep) < 2 * 210
    assert len(lpc.polyline_nodes(P, 1e-3, max_points=64)) == 64


def _segments(shape):
    """End points (m, 2, 3) of the straight edges of a shape (a written polyline)."""
    from OCP.BRep import BRep_Tool
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp, TopExp_Explorer
    from OCP.TopoDS import TopoDS

    exp = TopExp_Explorer(shape, TopAbs_EDGE)
    out = []
    while exp.More():
        e = TopoDS.Edge_s(exp.Current())
        a, b = (BRep_Tool.Pnt_s(v) for v in (TopExp.FirstVertex_s(e), TopExp.LastVertex_s(e)))
        out.append([(a.X(), a.Y(), a.Z()), (b.X(), b.Y(), b.Z())])
        exp.Next()
    return np.array(out)


def test_written_sketch_within_tolerance_of_every_node(roof, roof_sketch, tmp_path):
    from OCP.BRep import BRep_Tool
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    from pqcad.cad.curves import sketch_tolerance, write_sketch_step

    tol = sketch_tolerance(roof_sketch)
    assert tol == pytest.approx(1e-3 * 10 * 0.4)
    lines = [ln for ln in roof_sketch.lines if len(ln.points) >= 2]
    path = tmp_path / "lpc.step"
    assert write_sketch_step(path, roof_sketch) == len(lines)
    items, _ = read_named_step(path)
    assert len(items) == len(lines)
    poles = 0
    for it, ln in zip(items, lines):
        edge = TopoDS.Edge_s(TopExp_Explorer(it.shape, TopAbs_EDGE).Current())
        curve = BRep_Tool.Curve_s(edge, 0.0, 1.0)
        assert curve_deviation(curve, ln.points) <= tol
        poles += curve.NbPoles()
    nodes = sum(len(ln.points) for ln in lines)
    assert poles < nodes / 4  # a few dozen poles a line, not one per traced node
    # polylines where asked: every node within tol of its wire
    path2 = tmp_path / "lpc_poly.step"
    assert write_sketch_step(path2, roof_sketch, polylines=True) == len(lines)
    items2, _ = read_named_step(path2)
    assert len(items2) == len(lines)
    for it, ln in zip(items2, lines):
        W = _segments(it.shape)
        assert 1 <= len(W) < len(ln.points)
        A, B = W[:, 0], W[:, 1]
        d = B - A
        t = np.clip(np.einsum("nmk,mk->nm", ln.points[:, None, :] - A[None], d) / np.einsum("mk,mk->m", d, d), 0, 1)
        dist = np.linalg.norm(A[None] + t[..., None] * d[None] - ln.points[:, None, :], axis=2).min(axis=1)
        assert dist.max() <= tol * (1 + 1e-9)


@pytest.mark.parametrize("name,spacing,adaptive", [("wave_roof", 3.0, False), ("court_roof", 8.0, False),
                                                   ("wave_roof", 3.0, True), ("court_roof", 8.0, True),
                                                   ("torus_patch", 4000.0, True)])
def test_spine_sketch_covers_the_face_with_curvature_lines(name, spacing, adaptive):
    """The panelize sketch (spines + grown seeds + gap seeds): every traced segment follows its
    principal direction, and every inside point is within 2.5 spacings of a line of each family
    (the court roof's hole and four stars cut the spines short: the gap seeds fill in)."""
    from scipy.spatial import cKDTree

    from pqcad.sketch.umbilics import find

    s = load_surface(FIX / f"{name}.step")
    if adaptive:  # panelize's: steps of spacing / 4, halved where a line turns
        step, min_step = lpc.sketch_step(s, spacing)
        sk = lpc.spine_sketch(s, spacing, step, find(s), min_step=min_step)
    else:
        sk = lpc.spine_sketch(s, spacing, lpc.network_step(s, spacing), find(s))
    for fam in ("max", "min"):
        lines = sk.family(fam)
        assert lines
        P = np.concatenate([ln.points for ln in lines])
        g = lpc.seed_grid(s, 30)
        d, _ = cKDTree(P).query(s.points(g))
        assert d.max() <= 2.5 * spacing, (fam, d.max())
        for ln in lines[:10]:  # tangents against the principal direction at segment midpoints
            mid = 0.5 * (ln.uv[1:] + ln.uv[:-1])
            tan = np.diff(ln.points, axis=0)
            tan /= np.linalg.norm(tan, axis=1, keepdims=True)
            c = s.curvature(mid)
            d1 = c.d1 if fam == "max" else c.d2
            ok = np.abs(c.k1 - c.k2) > 1e-3 * np.abs(c.k1).max()  # away from umbilics
            cos = np.abs(np.einsum("ij,ij->i", tan, d1))[ok]
            assert cos.size == 0 or np.percentile(cos, 5) > 0.98, (fam, np.percentile(cos, 5))


def test_adaptive_sketch_step_costs_steps_only_where_lines_bend(real_dir):
    """On the BladeX blade (a leading edge of radius ~0.5 mm on a 156 mm blade) the fixed step
    is the size / 2000 floor everywhere; the adaptive one halves only where a line turns. Its
    lines still follow the principal directions and reach at least as far."""
    from pqcad.sketch.umbilics import find

    s = load_surface(real_dir / "bladex_blade_upper.iges")
    spacing = s.size / 7.5
    umb = find(s)
    fixed = lpc.spine_sketch(s, spacing, lpc.network_step(s, spacing, fraction=0.25), umb)
    step, min_step = lpc.sketch_step(s, spacing)
    adaptive = lpc.spine_sketch(s, spacing, step, umb, min_step=min_step)
    nodes = [sum(len(ln.uv) for ln in sk.lines) for sk in (fixed, adaptive)]
    length = [sum(ln.length for ln in sk.lines) for sk in (fixed, adaptive)]
    assert nodes[1] < 0.25 * nodes[0] and length[1] >= 0.9 * length[0], (nodes, length)
    for ln in adaptive.lines:
        a = node_angles_deg(s, ln)[1:-1]
        assert a.size == 0 or np.percentile(a, 90) < 3.0, (ln.family, np.percentile(a, 90))


def test_boundary_crossing_is_the_bisections_on_a_trimmed_face():
    """The tracer's boundary crossing (two rounds of 128 samples, :func:`lpc._crossing`) equals a
    14-step bisection of the chord where the chord leaves the face once (the court roof: an outer
    trim and a round hole); each crossing is inside the face and 2^-14 of the chord before a
    point outside it."""
    s = load_surface(FIX / "court_roof.step")
    u0, u1, v0, v1 = s.bounds
    lo, hi = np.array([u0, v0]), np.array([u1, v1])
    rng = np.random.default_rng(3)
    a = rng.uniform(lo, hi, (400, 2))
    a = a[s.contains(a)][:200]
    ang = rng.uniform(0, 2 * np.pi, len(a))
    b = a + 0.4 * (hi - lo) * np.column_stack([np.cos(ang), np.sin(ang)])

    def inside(p):
        ok = np.all((p >= lo) & (p <= hi), axis=1)
        ok[ok] = s.contains(p[ok])
        return ok

    t = np.linspace(0, 1, 2001)[1:]
    samples = inside((a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, 2)).reshape(len(a), -1)
    keep = ~samples[:, -1] & (np.abs(np.diff(samples.astype(int), axis=1)).sum(axis=1) == 1)  # leaves once, ends out
    a, b = a[keep], b[keep]
    assert len(a) >= 20
    tlo, thi = np.zeros(len(a)), np.ones(len(a))
    for _ in range(14):
        tm = 0.5 * (tlo + thi)
        ins = inside(a + tm[:, None] * (b - a))
        tlo, thi = np.where(ins, tm, tlo), np.where(ins, thi, tm)
    tc = lpc._crossing(s, a, b, lo, hi)
    assert np.array_equal(tc, tlo)
    assert inside(a + tc[:, None] * (b - a)).all() and not inside(a + (tc + 2.0 ** -14)[:, None] * (b - a)).any()
