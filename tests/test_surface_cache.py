"""The surface cache (pqcad.pipeline.surface_cache) and the kernel-free patch it rebuilds
(pqcad.geometry.patch): the same numbers as the kernel's Surface, real files, and a real
``pqcad planarize`` that reads its surface without importing OpenCascade."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

from conftest import FIX, ROOT, pqcad_run
from pqcad.cad import Surface, load_surface
from pqcad.geometry import bspline
from pqcad.geometry.patch import BSplinePatch, patch_arrays, patch_from_arrays
from pqcad.mesh import metrics
from pqcad.mesh.io import read_obj
from pqcad.pipeline import surface_cache


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """The cache on, in a folder of this test's own."""
    folder = tmp_path / "cache"
    monkeypatch.setenv(surface_cache.ENV, str(folder))
    return folder


def _probe_points(s, n=400, seed=0):
    """Points near and off the surface, some beyond its boundary."""
    rng = np.random.default_rng(seed)
    u0, u1, v0, v1 = s.bounds
    uv = np.column_stack([rng.uniform(u0 - 0.1 * (u1 - u0), u1 + 0.1 * (u1 - u0), n),
                          rng.uniform(v0 - 0.1 * (v1 - v0), v1 + 0.1 * (v1 - v0), n)])
    uv = np.clip(uv, [u0, v0], [u1, v1])
    return s.points(uv) + 0.02 * s.size * rng.standard_normal((n, 3)), uv


@pytest.mark.parametrize("name", ["wave_roof", "dome_pole", "monkey_saddle"])
def test_patch_gives_the_surfaces_numbers(name):
    s = load_surface(FIX / f"{name}.step")
    p = patch_from_arrays(patch_arrays(s))
    assert type(p) is BSplinePatch and not isinstance(p, Surface)
    assert (p.unit, p.name, p.size, p.bounds, p.sign, p.trimmed) == (s.unit, s.name, s.size, s.bounds, s.sign,
                                                                      s.trimmed)
    P, uv = _probe_points(s)
    tol = 1e-12 * s.size
    a, b = s.closest_point(P), p.closest_point(P)
    np.testing.assert_allclose(b.points, a.points, atol=tol)
    np.testing.assert_allclose(b.distance, a.distance, atol=tol)
    warm_a, warm_b = s.closest_point(P, uv0=a.uv), p.closest_point(P, uv0=b.uv)
    np.testing.assert_allclose(warm_b.points, warm_a.points, atol=tol)
    ok = np.isfinite(s.normals(uv)).all(axis=1)  # NaN at a pole
    np.testing.assert_allclose(p.normals(uv)[ok], s.normals(uv)[ok], atol=1e-12)
    np.testing.assert_allclose(p.curvature(uv).k1[ok], s.curvature(uv).k1[ok], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(p.area, s.area, rtol=1e-12)
    for la, lb in zip(s.boundary_loops, p.boundary_loops):
        np.testing.assert_array_equal(la, lb)
    # boundary points: the same, and the nearest points of the edges (every edge of these
    # untrimmed faces a parameter line): never farther than a dense sampling of the B-spline's sides
    q, buv, d = p.closest_boundary_point(P[:50])
    q0, _, d0 = s.closest_boundary_point(P[:50])
    np.testing.assert_allclose(d, d0, atol=tol)
    np.testing.assert_allclose(p.points(buv), q, atol=tol)
    u0, u1, v0, v1 = s.bounds
    t = np.linspace(0.0, 1.0, 20001)
    sides = np.concatenate([s.points(np.column_stack([u0 + (u1 - u0) * t, np.full_like(t, v)])) for v in (v0, v1)]
                           + [s.points(np.column_stack([np.full_like(t, u), v0 + (v1 - v0) * t])) for u in (u0, u1)])
    dense = np.min(np.linalg.norm(P[:50, None, :] - sides[None], axis=2), axis=1)
    assert np.all(d <= dense + tol) and np.all(d >= dense - 1e-6 * s.size)


def test_cache_round_trip_and_keys(cache, tmp_path):
    f = tmp_path / "roof.step"
    shutil.copy(FIX / "wave_roof.step", f)
    first = surface_cache.load_surface(f)
    assert isinstance(first, Surface)  # a miss: the kernel's read, stored
    (entry,) = cache.iterdir()
    assert entry.name == surface_cache.entry_name(f, None) and entry.suffix == ".npz"
    again = surface_cache.load_surface(f)
    assert type(again) is BSplinePatch and again.name == first.name and again.size == first.size
    stamp = entry.stat().st_mtime_ns
    assert surface_cache.remember(f, None, first) and entry.stat().st_mtime_ns == stamp  # not written again
    # the key is the file's content: another surface under the same name is read again
    shutil.copy(FIX / "hyperbolic_paraboloid.step", f)
    other = surface_cache.load_surface(f)
    assert isinstance(other, Surface) and abs(other.size - first.size) > 1.0
    assert len(list(cache.iterdir())) == 2
    # a face asked for by index is its own entry
    surface_cache.load_surface(f, 0)
    assert len(list(cache.iterdir())) == 3


@pytest.mark.parametrize("path, face", [(FIX / "court_roof.step", None), (FIX / "trimmed_freeform.step", None),
                                        (ROOT / "fixtures" / "real" / "neumannkelvin_optiwise_hull.step", 3)])
def test_trimmed_faces_are_kept_with_their_pcurves(cache, path, face):
    s = surface_cache.load_surface(path, face)
    assert s.trimmed and isinstance(s, Surface)
    p = surface_cache.load_surface(path, face)
    assert type(p) is BSplinePatch and p.trimmed and p.exact_edges
    P, _ = _probe_points(s, n=600, seed=3)
    a, b = s.closest_point(P), p.closest_point(P)
    assert a.on_boundary.sum() > 50  # the probe reaches the trims
    # the patch's feet on the boundary lie on its edges' pcurves (S(c(t))), the kernel's on the
    # 3D edges; a file's two can disagree (the OptiWISE hull's by up to 0.34 m): the patch is
    # never farther off than the kernel by more than that, the same inside the trims
    edges = [e for e in p.boundary_edges if not e.degenerated]
    gap = max(float(np.linalg.norm(p.points(e.uv) - e.points, axis=1).max()) for e in edges)
    tol = 1e-6 * s.size
    assert np.all(b.distance <= a.distance + gap + tol)
    inside = ~a.on_boundary & ~b.on_boundary
    np.testing.assert_allclose(b.distance[inside], a.distance[inside], atol=1e-9 * s.size)
    q, quv, d = p.closest_boundary_point(P)
    np.testing.assert_allclose(p.points(quv), q, atol=1e-12 * s.size)  # feet on S(c(t)): uv and point agree
    assert np.all(d <= s.closest_boundary_point(P)[2] + gap + tol)
    # against an independent computation: the nearest of 20,001 points of S(c(t)) per edge
    dense = np.full(len(P), np.inf)
    for e in edges:
        t = np.linspace(min(e.t0, e.t1), max(e.t0, e.t1), 20001)
        S = p.points(bspline.curve_evaluate(e.pcurve_data, t)[0])
        dense = np.minimum(dense, cKDTree(S).query(P)[0])
    assert np.all(d <= dense + 1e-9 * s.size) and np.all(d >= dense - tol)


def test_damaged_entry_is_read_again(cache):
    f = FIX / "wave_roof.step"
    cache.mkdir()
    entry = cache / surface_cache.entry_name(f, None)
    entry.write_bytes(b"not an npz file")
    s = surface_cache.load_surface(f)
    assert isinstance(s, Surface)
    assert type(surface_cache.load_surface(f)) is BSplinePatch  # replaced by a good entry
    assert [p.name for p in cache.iterdir()] == [entry.name]  # no temporary left


def test_unwritable_or_off(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    monkeypatch.setenv(surface_cache.ENV, str(blocker / "cache"))  # a folder under a file: cannot exist
    assert isinstance(surface_cache.load_surface(FIX / "wave_roof.step"), Surface)
    monkeypatch.setenv(surface_cache.ENV, "off")
    assert surface_cache.cache_dir() is None
    assert isinstance(surface_cache.load_surface(FIX / "wave_roof.step"), Surface)
    assert list(tmp_path.iterdir()) == [blocker]


def _mesh(tmp_path):
    """A subdivided grid on the wave roof, made by the CLI (the cache on: subdivide stores it)."""
    crude, sub = tmp_path / "crude.obj", tmp_path / "sub.obj"
    step = FIX / "wave_roof.step"
    for args in (["topology", step, "--panel-size", "6m", "--layout", "grid", "-o", crude],
                 ["subdivide", crude, "--surface", step, "--levels", "1", "-o", sub, "-q"]):
        r = pqcad_run(*args)
        assert r.returncode == 0, r.stderr
    return step, sub


def _in_fresh_python(args, cache):
    """``pqcad ARGS`` in a new interpreter with the cache at ``cache``: (exit code, whether
    any OCP module was imported, stderr)."""
    code = ("import json, sys\nfrom pqcad.cli import main\n"
            f"try:\n    rc = main({json.dumps([str(a) for a in args])})\nexcept SystemExit as exc:\n    rc = exc.code\n"
            "print(json.dumps({'rc': rc, 'ocp': any(m == 'OCP' or m.startswith('OCP.') for m in sys.modules)}))")
    env = dict(os.environ, **{surface_cache.ENV: str(cache)})
    p = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    res = json.loads(p.stdout.strip().splitlines()[-1])
    return res["rc"], res["ocp"], p.stderr + p.stdout


def test_help_lists_the_layouts_without_the_kernel(tmp_path):
    """``--help`` (which lists every layout, method and writer) never imports OpenCascade."""
    for args in (["--help"], ["topology", "--help"], ["panelize", "--help"]):
        rc, ocp, out = _in_fresh_python(args, tmp_path / "cache")
        assert (rc, ocp) == (0, False), out
    assert "patches" in out and "grid" in out  # panelize --help lists the layouts


def test_subdivide_reads_the_cached_surface_without_the_kernel(cache, tmp_path):
    step, crude = FIX / "wave_roof.step", tmp_path / "crude.obj"
    r = pqcad_run("topology", step, "--panel-size", "6m", "--layout", "grid", "-o", crude)  # stores the surface
    assert r.returncode == 0, r.stderr
    args = ["subdivide", crude, "--surface", step, "--levels", "2", "-q"]
    rc, ocp, err = _in_fresh_python(args + ["-o", tmp_path / "cached.obj"], cache)
    assert (rc, ocp) == (0, False), err
    os.environ[surface_cache.ENV] = "off"  # the kernel's run (monkeypatch puts the variable back)
    r = pqcad_run(*args, "-o", tmp_path / "kernel.obj")
    assert r.returncode == 0, r.stderr
    (Va, Fa), (Vb, Fb) = read_obj(tmp_path / "cached.obj")[:2], read_obj(tmp_path / "kernel.obj")[:2]
    s = load_surface(step)
    np.testing.assert_array_equal(Fa, Fb)
    np.testing.assert_allclose(Va, Vb, atol=1e-9 * s.size)
    assert s.closest_point(Va).distance.max() < 1e-8 * s.size  # on the surface (and its boundary)


def test_planarize_reads_the_cached_surface_without_the_kernel(cache, tmp_path):
    step, sub = _mesh(tmp_path)
    assert [p.name for p in cache.iterdir()] == [surface_cache.entry_name(step, None)]
    out_cached, out_kernel = tmp_path / "cached.obj", tmp_path / "kernel.obj"
    args = ["planarize", str(sub), "--surface", str(step), "--tolerance", "1%", "-q"]
    rc, ocp, err = _in_fresh_python(args + ["-o", out_cached], cache)
    assert (rc, ocp) == (0, False), err
    os.environ[surface_cache.ENV] = "off"  # the same command through the kernel (monkeypatch puts it back)
    r = pqcad_run(*args, "-o", out_kernel)
    assert r.returncode == 0, r.stderr
    s = load_surface(step)
    (Va, F), (Vb, _) = read_obj(out_cached)[:2], read_obj(out_kernel)[:2]
    rp_a, rp_b = metrics.relative_planarity(Va, F).max(), metrics.relative_planarity(Vb, F).max()
    assert rp_a <= 0.01 and abs(rp_a - rp_b) < 1e-6
    da, db = s.closest_point(Va).distance.max(), s.closest_point(Vb).distance.max()
    assert abs(da - db) < 1e-6 * s.size
