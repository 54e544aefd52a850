"""The quad patch layout (pqcad.topology.patches): singular points, separatrices, integer
counts and a grid in every patch, valid by construction or refused."""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

import pqcad
from pqcad.mesh import boundary_edges, validate, valence
from pqcad.mesh.io import read_obj
from pqcad.mesh.metrics import relative_planarity
from pqcad.sketch.umbilics import find
from pqcad.topology import crude_edge_length
from pqcad.topology.auto import crude_mesh
from pqcad.topology.patches import patch_layout
from pqcad.topology.quadmesh import LayoutError
from conftest import FIX  # noqa: E402  (shared test paths)
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)


def _mirror_distance(V, axis):
    W = V.copy()
    W[:, axis] *= -1
    return float(cKDTree(V).query(W)[0].max())


def _on_boundary(s, P, tol):
    """Each point of ``P`` lies within ``tol`` of the face's boundary polylines (their segments)."""
    A = np.vstack(s.boundary_loops)
    B = np.vstack([np.roll(b, -1, axis=0) for b in s.boundary_loops])
    d = B - A
    t = np.clip(np.einsum("pij,ij->pi", P[:, None, :] - A[None], d) / np.einsum("ij,ij->i", d, d), 0, 1)
    return np.linalg.norm(A[None] + t[..., None] * d[None] - P[:, None, :], axis=2).min(axis=1) <= tol


@pytest.fixture(scope="module")
def court():
    s = pqcad.load(FIX / "court_roof.step")
    return s, patch_layout(s, 2.0, 2, find(s))


def test_court_roof_patches_round_the_courtyard(court):
    """The court roof (a hole, the boundary-aligned field): Poincare-Hopf asks for index -1 in
    the face (a rectangle's four corners turn once, the hole not at all), and the field puts it
    as four valence-5 points round the courtyard, symmetric about both axes; every cell a
    quad, the mesh manifold with its boundary edges on the face's outline and hole only."""
    s, (V, F, uv, info) = court
    sing = info["singularities"]
    assert sorted(x["valence"] for x in sing) == [5, 5, 5, 5] and sum(x["index"] for x in sing) == -1.0
    P = np.array([x["position"] for x in sing])
    for axis in (0, 1):
        W = P.copy()
        W[:, axis] *= -1
        assert cKDTree(P).query(W)[0].max() <= 0.1 * 2.0
    assert info["patches"] == 12 and F.shape[1] == 4
    validate(V, F)
    val = valence(F, len(V))
    E = boundary_edges(F)
    on_bd = np.zeros(len(V), bool)
    on_bd[E.ravel()] = True
    interior = ~on_bd
    assert np.count_nonzero(val[interior] == 5) == 4 and set(val[interior].tolist()) <= {4, 5}
    edge = crude_edge_length(2.0, 2)
    assert _on_boundary(s, V[E.ravel()], 1e-6 * s.size).all()
    L = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    assert abs(L.sum() - sum(np.linalg.norm(np.diff(np.vstack([b, b[:1]]), axis=0), axis=1).sum()
                             for b in s.boundary_loops)) <= 0.02 * L.sum()  # the whole outline and hole
    for axis in (0, 1):
        assert _mirror_distance(V, axis) <= 0.1 * 2.0
    assert np.median(L) == pytest.approx(edge, rel=0.3)


def test_l_roof_reflex_corner_lines_cut_the_plan():
    """The L-shaped roof at 1.5 m panels, 2 levels: the reflex corner sends a line along each
    side into the face, cutting the L into three four-sided patches; a valid quad mesh whose
    boundary is the plan's outline."""
    s = pqcad.load(FIX / "l_roof.step")
    V, F, uv, info = patch_layout(s, 1.5, 2, ())
    assert info["traced_lines"] >= 2 and info["patches"] >= 3
    validate(V, F)
    E = boundary_edges(F)
    assert _on_boundary(s, V[E.ravel()], 1e-6 * s.size).all()
    corner = np.array([24.0, 24.0])
    assert np.linalg.norm(V[:, :2] - corner, axis=1).min() <= 1e-6 * s.size  # a vertex at the reflex corner


def test_a_face_the_graph_cannot_tile_is_refused_and_the_grid_laid():
    """The trimmed freeform's separatrices cross without meeting at this scale: the patches do
    not tile the face, the layout is refused (LayoutError), and ``--layout patches`` lays the
    grid, saying why."""
    s = pqcad.load(FIX / "trimmed_freeform.step")
    with pytest.raises(LayoutError):
        patch_layout(s, 2.0, 2, ())
    m = crude_mesh(s, 2.0, 2, layout="patches")
    assert m.info["ran"] != "patches" and m.info["why"].startswith("patch layout: ")


@pytest.mark.slow
def test_ring_court_roof_default_panelize(tmp_path):
    """A courtyard roof whose curvature lines circle a hole 44 m across (over half its 73 m
    short side; four star umbilics, two lemons, symmetric), default panelize at 2 m and 1 %:
    exit 0, at least 1,000 panels, every one valid, max rp <= 1 %, every vertex within
    0.05 m of the surface, the crude layout symmetric within 0.1 panel."""
    out = tmp_path / "o"
    r = pqcad_run("panelize", str(FIX / "ring_court_roof.step"), "-o",
                        str(out), "--panel-size", "2m", "--tolerance", "1%", "-q")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    V, F = read_obj(out / "planar.obj")[:2]
    assert len(F) >= 1000 and rep.get("rejects", {}).get("count", 0) == 0
    assert relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
    s = pqcad.load(FIX / "ring_court_roof.step")
    assert s.closest_point(V).distance.max() <= 0.05
    V0 = read_obj(out / "crude.obj")[0]
    for axis in (0, 1):
        assert _mirror_distance(V0, axis) <= 0.1 * 2.0


def _panelize_ok(tmp_path, name, panel, within):
    """Default panelize of a fixture at ``panel`` (m) and 1 %: exit 0, no panel rejected, max
    rp <= 1 %, every vertex within ``within`` x panel of the surface; returns the report."""
    out = tmp_path / name
    r = pqcad_run("panelize", str(FIX / f"{name}.step"), "-o", str(out),
                        "--panel-size", f"{panel}m", "--tolerance", "1%", "-q")
    assert r.returncode == 0, r.stderr
    rep = json.loads((out / "report.json").read_text())
    V, F = read_obj(out / "planar.obj")[:2]
    assert rep.get("rejects", {}).get("count", 0) == 0 and len(F) == rep["panels"]["count"]
    assert relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
    assert pqcad.load(FIX / f"{name}.step").closest_point(V).distance.max() <= within * panel
    return rep


@pytest.mark.slow
def test_dome_with_a_pole_default_panelize(tmp_path):
    """Half an ellipsoid (20 x 14 x 5 m) on a periodic surface with a pole at its top and two
    lemons, 1.5 m panels, 1 %: exit 0, every panel valid, within 5 % of the panel; a dome has
    no boundary along asymptotic directions (the report says 0 of its outline)."""
    rep = _panelize_ok(tmp_path, "dome_pole", 1.5, 0.05)
    asym = rep["lpc"]["asymptotic_boundary"]
    assert asym["length"] == 0.0 and asym["total"] > 0 and asym["stretches"] == []


@pytest.mark.slow
def test_l_roof_with_fourteen_umbilics_default_panelize(tmp_path):
    """The L-shaped roof (a reflex corner, waves, a dome; 14 umbilics, stars and lemons), 1.5 m
    panels, 1 %: exit 0, every panel valid, within 5 % of the panel. Its waves run across the
    plan, so stretches of its outline run along asymptotic directions: the report lists them
    (on the outline, their lengths adding up), lpc.png is drawn, and the split quads counted
    near them are among the split ones."""
    rep = _panelize_ok(tmp_path, "l_roof", 1.5, 0.05)
    asym = rep["lpc"]["asymptotic_boundary"]
    s = pqcad.load(FIX / "l_roof.step")
    outline = sum(float(np.linalg.norm(np.diff(np.vstack([b, b[:1]]), axis=0), axis=1).sum())
                  for b in s.boundary_loops)
    assert asym["total"] == pytest.approx(outline, rel=1e-9) and 0 < asym["length"] < asym["total"]
    assert asym["count"] >= len(asym["stretches"]) > 0
    ends = np.array([x[k] for x in asym["stretches"] for k in ("start", "end")])
    assert _on_boundary(s, ends, 1e-6 * s.size).all()
    split = rep["planarize"].get("split")
    if split:
        assert 0 <= split.get("near_asymptotic_boundary", 0) <= split["quads"]
    assert (tmp_path / "l_roof" / "lpc.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_the_report_lists_the_patch_layouts_singular_points_and_lpc_png_draws_its_patches(tmp_path, capfd):
    """``--layout patches`` on the ring court roof: report.json's crude layout lists every
    singular point (position on the surface, valence, the umbilic it stands for) and the
    counts of lines, patches and graph edges; the valences agree with the crude mesh's
    irregular vertices; lpc.png is written."""
    from pqcad import cli

    out = tmp_path / "o"
    code = cli.main(["panelize", str(FIX / "ring_court_roof.step"), "--layout", "patches", "--panel-size", "4m",
                     "-o", str(out), "-q"])
    capfd.readouterr()
    assert code == 0
    rep = json.loads((out / "report.json").read_text())
    lay = rep["crude"]["layout"]
    assert lay["ran"] == "patches"
    sings = lay["singularities"]
    assert len(sings) >= 4 and lay["patches"] >= 4 and lay["graph_edges"] >= lay["patches"]
    s = pqcad.load(FIX / "ring_court_roof.step")
    P = np.array([x["position"] for x in sings])
    assert s.closest_point(P).distance.max() <= 1e-6 * s.size
    umb = json.loads((out / "umbilics.json").read_text())["umbilics"]
    assert all(x["umbilic"] is None or 0 <= x["umbilic"] < len(umb) for x in sings)
    V, F = read_obj(out / "crude.obj")[:2]
    val = valence(F, len(V))
    inner = np.setdiff1d(np.arange(len(V)), boundary_edges(F).ravel())
    irregular = inner[val[inner] != 4]
    near = cKDTree(V[irregular]).query(P)[0] if len(irregular) else np.full(len(P), np.inf)
    for x, d in zip(sings, near):  # every singular point is an irregular vertex of its valence
        k = int(np.argmin(np.linalg.norm(V - x["position"], axis=1)))
        assert d <= 1e-6 * s.size and val[k] == x["valence"]
    assert (out / "lpc.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
