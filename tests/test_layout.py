"""The curvature-aligned layout (``--layout auto``) and the lattice grid: valid by construction.

Every crude cell is checked independently of the code that made it: a simple polygon in
(u, v), smallest 3D angle >= 20 deg, shortest edge >= 0.3 crude edges; the court roof
(a symmetric face with a hole and four star umbilics) end to end.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import pqcad
from pqcad import api
from pqcad.cad.xcaf import read_named_step
from pqcad.meshio import read_obj
from pqcad.metrics import relative_planarity

ROOT = Path(__file__).resolve().parents[1]
FIX = ROOT / "fixtures"
REAL = ROOT / ".." / "shared" / "fixtures-real"


def _segments_cross(a, b, c, d):
    def o(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    return o(a, b, c) * o(a, b, d) < 0 and o(c, d, a) * o(c, d, b) < 0


def cell_report(V, F, uv, L):
    """Smallest 3D corner angle, shortest edge / L and simplicity in uv of every cell."""
    out = []
    for f in F:
        f = f[f >= 0]
        P, Q = V[f], uv[f]
        e = np.roll(P, -1, axis=0) - P
        ln = np.linalg.norm(e, axis=1)
        a, b = -np.roll(e, 1, axis=0), e
        ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b) / (np.roll(ln, 1) * ln), -1, 1)))
        k = len(f)
        simple = not any(_segments_cross(Q[i], Q[(i + 1) % k], Q[j], Q[(j + 1) % k])
                         for i in range(k) for j in range(i + 2, k) if not (i == 0 and j == k - 1))
        area = 0.5 * np.sum(Q[:, 0] * np.roll(Q[:, 1], -1) - np.roll(Q[:, 0], -1) * Q[:, 1])
        out.append((ang.min(), ln.min() / L, simple and abs(area) > 0))
    return np.array(out, dtype=object)


def assert_valid_layout(mesh, panel):
    L = mesh.info["crude_edge"]
    rep = cell_report(mesh.V, mesh.F, mesh.uv, L)
    assert all(rep[:, 2]), "a crude cell is not a simple polygon in (u, v)"
    assert min(rep[:, 0]) >= 20.0 - 1e-9, f"smallest angle {min(rep[:, 0]):.3g} deg"
    assert min(rep[:, 1]) >= 0.3 - 1e-9, f"shortest edge {min(rep[:, 1]):.3g} L"


@pytest.mark.parametrize("name,panel", [("court_roof", 2.0), ("wave_roof", 1.5), ("half_ellipsoid", 2.0),
                                        ("monkey_saddle", 0.6), ("trimmed_freeform", 1.0)])
def test_auto_layout_valid_cells(name, panel):
    s = pqcad.load(FIX / f"{name}.step")
    m = api.topology(s, panel, 2, layout="auto")
    assert m.info["ran"] == "curvature-aligned", m.info["why"]
    assert_valid_layout(m, panel)
    # the lattice lines follow the principal directions better than the parameter lines
    assert m.info["alignment_deg"] < m.info["grid_alignment_deg"]


@pytest.mark.parametrize("name,panel", [("court_roof", 2.0), ("half_ellipsoid", 2.0), ("trimmed_freeform", 1.0)])
def test_grid_layout_valid_on_trims(name, panel):
    s = pqcad.load(FIX / f"{name}.step")
    m = api.topology(s, panel, 2, layout="grid")
    assert m.info["ran"] == "grid", m.info["why"]
    assert_valid_layout(m, panel)


def test_grid_layout_untrimmed_is_the_regular_grid():
    s = pqcad.load(FIX / "wave_roof.step")
    m = api.topology(s, 1.5, 2, layout="grid")
    assert (m.F >= 0).sum(axis=1).min() == 4
    # every interior vertex of a regular grid has four faces
    counts = np.bincount(m.F[m.F >= 0], minlength=len(m.V))
    assert set(np.unique(counts)) <= {1, 2, 4}


def _mirror_distance(V, axis):
    """Largest distance from a vertex's mirror image to the nearest vertex."""
    from scipy.spatial import cKDTree

    W = V.copy()
    W[:, axis] *= -1
    return float(cKDTree(V).query(W)[0].max())


@pytest.mark.parametrize("layout", ["auto", "grid"])
def test_court_roof_layout_symmetric(layout):
    s = pqcad.load(FIX / "court_roof.step")
    m = api.topology(s, 2.0, 2, layout=layout)
    for axis in (0, 1):  # the face is symmetric about x = 0 and y = 0
        assert _mirror_distance(m.V, axis) <= 0.1 * 2.0


def test_court_roof_panelize_default_layout(tmp_path):
    out = tmp_path / "court"
    r = subprocess.run([sys.executable, "-m", "pqcad.cli", "panelize", str(FIX / "court_roof.step"), "-o", str(out),
                        "--panel-size", "2m", "--tolerance", "1%", "-q"], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr + r.stdout
    rep = json.loads((out / "report.json").read_text())
    assert rep["crude"]["layout"]["ran"] == "curvature-aligned"
    V, F = read_obj(out / "planar.obj")
    assert len(F) >= 1000
    assert relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
    s = pqcad.load(FIX / "court_roof.step")
    assert s.closest_point(V).distance.max() <= 0.05
    items, unit = read_named_step(out / "panels.step")
    assert unit == "m" and len(items) == len(F)
    V0, _ = read_obj(out / "crude.obj")
    for axis in (0, 1):
        assert _mirror_distance(V0, axis) <= 0.1 * 2.0


@pytest.mark.skipif(not REAL.is_dir(), reason="../shared/fixtures-real is absent")
@pytest.mark.parametrize("name,face,panel", [("bladex_blade_upper.iges", None, 4.0),
                                             ("occt_trj7_c2-db-214.stp", None, 3.0)])
def test_auto_layout_real_faces_valid(name, face, panel):
    s = pqcad.load(REAL / name, face)
    m = api.topology(s, panel, 2, layout="auto")
    assert m.info["ran"] == "curvature-aligned", m.info["why"]
    assert_valid_layout(m, panel)
