"""Steps 2 and 3 on real surfaces: crude meshes and constrained subdivision onto them."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pqcad.api as api
from pqcad.mesh import metrics
from pqcad.cad import load_surface
from pqcad.mesh import boundary_vertices, corner_vertices, edges, face_sizes, validate
from pqcad.mesh.io import read_obj, write_obj
from pqcad.topology import crude_edge_length
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "fixtures"


@pytest.fixture(scope="module")
def roof():
    return load_surface(FIX / "wave_roof.step")


def edge_alignment_deg(surface, V, F, uv, interior_only=True):
    """Angle of each (interior) edge to the nearer principal direction at its midpoint."""
    E = edges(F)
    if interior_only:
        b = np.zeros(len(V), bool)
        b[boundary_vertices(F)] = True
        E = E[~(b[E[:, 0]] & b[E[:, 1]])]
    mid = surface.closest_point(0.5 * (V[E[:, 0]] + V[E[:, 1]]), uv0=0.5 * (uv[E[:, 0]] + uv[E[:, 1]]))
    c = surface.curvature(mid.uv)
    e = V[E[:, 1]] - V[E[:, 0]]
    e -= np.einsum("ij,ij->i", e, c.normal)[:, None] * c.normal
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    cos = np.maximum(np.abs(np.einsum("ij,ij->i", e, c.d1)), np.abs(np.einsum("ij,ij->i", e, c.d2)))
    return np.degrees(np.arccos(np.clip(cos, 0, 1))), mid.points


def test_grid_layout_size_and_counts(roof):
    crude = api.topology(roof, panel_size=1.5, levels=2, layout="grid")
    validate(crude.V, crude.F)
    L = np.linalg.norm(np.diff(crude.V[edges(crude.F)], axis=1)[:, 0], axis=1)
    assert abs(np.median(L) / crude_edge_length(1.5, 2) - 1) < 0.25  # eq. 4.10
    mesh = api.subdivide(crude, roof, levels=2)
    assert len(mesh.F) == 16 * len(crude.F)  # eq. 4.9: x 4^levels
    L2 = np.linalg.norm(np.diff(mesh.V[edges(mesh.F)], axis=1)[:, 0], axis=1)
    assert abs(np.median(L2) / 1.5 - 1) < 0.25


def test_subdivision_stays_on_the_surface_and_its_boundary(roof):
    crude = api.topology(roof, panel_size=2.0, levels=2, layout="grid")
    corners0 = crude.V[corner_vertices(crude.V, crude.F)]
    mesh = api.subdivide(crude, roof, levels=2, naked="loose")
    d = roof.closest_point(mesh.V).distance
    assert d.max() <= 1e-6 * roof.size
    b = boundary_vertices(mesh.F)
    _, _, db = roof.closest_boundary_point(mesh.V[b])
    assert db.max() <= 1e-6 * roof.size
    # the crude corners are exactly where they were
    for c in corners0:
        assert np.min(np.linalg.norm(mesh.V - c, axis=1)) == 0.0


def test_naked_edges_loose_shrinks_fixed_keeps_the_perimeter(roof):
    crude = api.topology(roof, panel_size=3.0, levels=1, layout="grid")
    b0 = boundary_vertices(crude.F)
    loop = crude.V[b0]
    # without the boundary-curve control, as in the thesis's plain subdivision
    loose = api.subdivide(crude, roof, levels=2, naked="loose", on_boundary=False, keep_corners=False)
    fixed = api.subdivide(crude, roof, levels=2, naked="fixed", on_boundary=False)
    area = lambda m: metrics.face_areas(m.V, m.F).sum()  # noqa: E731
    assert area(loose) < 0.97 * area(fixed)
    # fixed: boundary vertices on the crude mesh's polygonal perimeter (before the surface pull,
    # the surface moves them only across it): check with the plain subdivision
    plain = api.subdivide(crude, None, levels=2, naked="fixed")
    from pqcad.subdivision.controls import closest_on_segments
    from pqcad.mesh import boundary_loops

    ring = crude.V[boundary_loops(crude.F)[0]]
    A, B = ring, np.roll(ring, -1, axis=0)
    _, dist, _, _ = closest_on_segments(plain.V[boundary_vertices(plain.F)], A, B)
    assert dist.max() < 1e-9 * roof.size
    assert len(loop) > 4


def test_trimmed_face_grid_follows_the_boundary():
    s = load_surface(FIX / "trimmed_freeform.step")
    crude = api.topology(s, panel_size=1.0, levels=2, layout="grid")
    cp = s.closest_point(crude.V)
    assert cp.distance.max() < 1e-6 * s.size
    mesh = api.subdivide(crude, s, levels=1)
    # every vertex inside the trimmed face or on its trim curves
    _, _, dall = s.closest_boundary_point(mesh.V)
    assert np.all(s.contains(mesh.uv) | (dall < 1e-6 * s.size))
    b = boundary_vertices(mesh.F)
    assert dall[b].max() < 1e-6 * s.size


@pytest.mark.parametrize("name,panel", [("wave_roof", 1.5), ("half_ellipsoid", 1.0)])
def test_lpc_layout_follows_the_principal_directions(name, panel):
    s = load_surface(FIX / f"{name}.step")
    from pqcad.sketch.umbilics import find

    umb = find(s)
    crude = api.topology(s, panel_size=panel, levels=2, layout="lpc", umbilics=umb)
    validate(crude.V, crude.F)
    assert np.mean(face_sizes(crude.F) == 4) > 0.75
    U = np.array([u.point for u in umb]).reshape(-1, 3)
    for V, F, uv in ((crude.V, crude.F, crude.uv),):
        ang, mid = edge_alignment_deg(s, V, F, uv)
        if len(U):
            far = np.min(np.linalg.norm(mid[:, None] - U[None], axis=2), axis=1) > crude_edge_length(panel, 2)
            ang = ang[far]
        assert ang.mean() < 10.0, ang.mean()
    mesh = api.subdivide(crude, s, levels=2)
    ang, mid = edge_alignment_deg(s, mesh.V, mesh.F, mesh.uv)
    if len(U):
        ang = ang[np.min(np.linalg.norm(mid[:, None] - U[None], axis=2), axis=1) > crude_edge_length(panel, 2)]
    assert ang.mean() < 10.0, ang.mean()


def test_lpc_layout_is_more_planar_than_the_iso_grid_on_a_hypar():
    """z = xy/12: its parameter lines are rulings, not curvature lines; an iso-grid of it
    is made of twisted quads, a curvature-line grid is nearly planar."""
    s = load_surface(FIX / "hyperbolic_paraboloid.step")
    res = {}
    for layout in ("grid", "lpc"):
        mesh = api.subdivide(api.topology(s, panel_size=0.5, levels=2, layout=layout), s, levels=2)
        res[layout] = metrics.relative_planarity(mesh.V, mesh.F)
    print(f"hypar rp median: grid {np.median(res['grid']):.4f}, lpc {np.median(res['lpc']):.4f}; "
          f"mean: grid {res['grid'].mean():.4f}, lpc {res['lpc'].mean():.4f}")
    assert np.median(res["lpc"]) < 0.3 * np.median(res["grid"])
    assert res["lpc"].mean() < 0.5 * res["grid"].mean()


def test_crude_mesh_from_a_user_obj(tmp_path, roof):
    from pqcad.topology import validate_crude

    crude = api.topology(roof, panel_size=2.0, levels=2, layout="grid")
    V = crude.V.copy()
    V[0, 2] += 0.2 * roof.size  # one vertex far from the surface
    path = tmp_path / "crude.obj"
    write_obj(path, V, crude.F)
    V2, F2 = read_obj(path)
    rep = validate_crude(V2, F2, roof)
    assert list(rep["far"]) == [0] and rep["max_distance"] > 0.1 * roof.size


@pytest.mark.slow
def test_cli_topology_and_subdivide(tmp_path):
    crude, mesh, png = tmp_path / "crude.obj", tmp_path / "mesh.obj", tmp_path / "crude.png"
    run = pqcad_run
    p = run("topology", FIX / "wave_roof.step", "--panel-size", "2m", "--levels", "2", "-o", crude, "--png", png)
    assert p.returncode == 0, p.stderr
    V, F = read_obj(crude)
    assert len(F) > 10 and png.stat().st_size > 10000
    p = run("subdivide", crude, "--surface", FIX / "wave_roof.step", "--levels", "2", "-o", mesh, "--json")
    assert p.returncode == 0, p.stderr
    V2, F2 = read_obj(mesh)
    assert len(F2) == 16 * len(F)
    info = json.loads(p.stdout)
    assert info["n_faces"] == len(F2) and info["max_surface_distance"] < 1e-6 * 122
    bad = run("subdivide", crude, "--levels", "-1", "-o", tmp_path / "x.obj")
    assert bad.returncode == 2 and bad.stderr.startswith("pqcad: ") and "Traceback" not in bad.stderr
    same = run("subdivide", crude, "--levels", "1", "-o", crude)
    assert same.returncode == 2 and "overwrite" in same.stderr


def test_cell_quality_measures_a_pole_cell_as_its_triangle():
    """The sliver check of the last-resort grid: a quad collapsed at a pole is its triangle
    (no zero-length edge reported), a real short edge still counts."""
    from pqcad.topology.auto import cell_quality

    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 2, 0], [1.1, 0, 0]], float)
    assert cell_quality(V, np.array([[0, 1, 2, 3]]), 1.0) == pytest.approx((90.0, 1.0))
    angle, edge = cell_quality(V, np.array([[3, 2, 4, 4]]), 1.0)  # triangle 3-2-4, edge 4-4 collapsed
    assert edge == pytest.approx(1.0) and angle == pytest.approx(np.degrees(np.arccos(0.6)))  # the apex at 4
    angle, edge = cell_quality(V, np.array([[0, 1, 5, 2]]), 1.0)  # edge 1-5 is 0.1 long
    assert edge == pytest.approx(0.1)
