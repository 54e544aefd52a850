"""The star sectors (issue 10): the crude star of thesis 4.3.4 on the monkey saddle.

``z = (x^3 - 3 x y^2) / 400`` on ``[-10, 10]^2`` has one star umbilic at the origin; its
principal directions sit at ``-t/2`` (``t`` the polar angle), so the six separatrices are
the rays ``t = 0, 60, ..., 300`` deg, alternating in family. Checked here independently of
the layout code: the crude cells (simple in (u, v), angle >= 20 deg, edge >= 0.3 crude
edges, mirror-symmetric in ``y``), the umbilic vertex (valence 6, at the origin), the
separatrix nodes on those rays, and ``pqcad panelize`` end to end at the default layout.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import pqcad
from pqcad import api
from pqcad.mesh.io import read_obj
from pqcad.mesh.metrics import relative_planarity

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_layout import _faces_simple_in_plane, _mirror_distance, assert_valid_layout  # noqa: E402
from conftest import pqcad_run  # noqa: E402  (pqcad in this process)

ROOT = Path(__file__).resolve().parents[1]
SADDLE = ROOT / "fixtures" / "monkey_saddle.step"
PANEL = 0.6


@pytest.fixture(scope="module")
def layout():
    s = pqcad.load(SADDLE)
    return s, api.topology(s, PANEL, 2, layout="auto")


def test_star_sectors_cells_valid_and_symmetric(layout):
    s, m = layout
    assert m.info["ran"] == "star sectors", m.info["why"]
    # quads, and a triangle where a sector's fourth corner lies on a straight side (the two
    # sectors whose separatrices both end on the side y = +-10)
    tri = (m.F < 0).any(axis=1)
    assert m.F.shape[1] == 4 and tri.sum() == 2 and (m.F[tri, 3] == -1).all() and (m.F[tri, :3] >= 0).all()
    assert_valid_layout(m, PANEL)
    assert _mirror_distance(m.V, 1) <= 0.1 * PANEL  # the face is symmetric about y = 0
    # an edge-manifold: every edge in one or two cells
    E = np.sort(np.array([(f[i], f[(i + 1) % len(f)]) for f in (g[g >= 0] for g in m.F) for i in range(len(f))]),
                axis=1)
    _, n = np.unique(E, axis=0, return_counts=True)
    assert n.max() == 2


def test_star_umbilic_vertex_valence_six(layout):
    s, m = layout
    counts = np.bincount(m.F[m.F >= 0], minlength=len(m.V))
    six = np.flatnonzero(counts == 6)
    assert len(six) == 1
    assert np.linalg.norm(m.V[six[0]] - [0.0, 0.0, 0.0]) <= 1e-6 * s.size
    # its six neighbours lie on the rays t = 0, 60, ..., 300 deg
    cells = [f[f >= 0] for f in m.F if six[0] in f]
    nb = np.unique([f[(list(f).index(six[0]) + d) % len(f)] for f in cells for d in (1, -1)])
    assert len(nb) == 6
    t = np.degrees(np.arctan2(m.V[nb, 1], m.V[nb, 0])) % 60.0
    assert np.all(np.minimum(t, 60.0 - t) < 0.5), t


def test_star_sectors_subdivide_without_fold(layout):
    from pqcad.subdivision import onto_surface

    s, m = layout
    sub = onto_surface(m, s, levels=2)
    assert _faces_simple_in_plane(sub.V, sub.F)
    rp = relative_planarity(sub.V, sub.F)
    assert rp.max() < 1 / 3


@pytest.mark.slow
def test_monkey_saddle_panelize_default_layout(tmp_path):
    """``pqcad panelize`` at the default layout, 0.6 m, 1 %: exit 0, every crude cell
    subdivided (at 2 levels: 16 panels a quad, 12 a triangle), rp <= 1 %, every panel simple in its
    plane, within 5 % of the panel of the surface. Which layout auto keeps is not pinned here
    (the star sectors' own contract is the layout tests above, through ``api.topology``)."""
    out = tmp_path / "saddle"
    r = pqcad_run("panelize", str(SADDLE), "-o", str(out),
                        "--panel-size", "0.6m", "--tolerance", "1%", "-q")
    assert r.returncode == 0, r.stderr + r.stdout
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "ok" and rep.get("rejects", {}).get("count", 0) == 0
    V, F = read_obj(out / "planar.obj")
    _, F0 = read_obj(out / "crude.obj")
    sides = (np.asarray(F0) >= 0).sum(axis=1)
    L = rep["crude"]["layout"]["levels"]  # Catmull-Clark: a quad 4^L panels, a triangle 3 * 4^(L-1)
    n_sub = int(sum(4 ** L if k == 4 else 3 * 4 ** (L - 1) for k in sides)) if L else len(sides)
    split = rep["planarize"].get("split", {}).get("quads", 0)  # a split quad: one more face
    assert len(F) == n_sub + split == rep["subdivided"]["n_faces"] + split
    assert relative_planarity(V, F).max() <= 0.01 * (1 + 1e-9)
    assert _faces_simple_in_plane(V, F)
    s = pqcad.load(SADDLE)
    assert s.closest_point(V).distance.max() <= 0.05 * PANEL


def _tilted_star(path):
    """``z = (x^3 - 3 x y^2) / 400 + x^2 / 60 + x y / 100`` on ``[-10, 12] x [-9, 11]``: the
    quadratic terms move the star off the centre (the trace-free Hessian vanishes near
    ``(-10/9, 2/3)``) and bend its separatrices; no symmetry."""
    from pqcad.cad import make
    from pqcad.cad.io import write_step
    from pqcad.geometry import analytic

    p = analytic.MongePatch("tilted_star", (-10.0, 12.0), (-9.0, 11.0), degree=3,
                            **analytic._poly({(3, 0): 1 / 400, (1, 2): -3 / 400, (2, 0): 1 / 60, (1, 1): 1 / 100}))
    write_step(path, make.bspline_face(p.bspline()), "m")
    return pqcad.load(path)


@pytest.mark.slow
def test_star_sectors_off_centre_star(tmp_path):
    from pqcad.sketch.umbilics import find
    from pqcad.subdivision import onto_surface

    s = _tilted_star(tmp_path / "tilted.step")
    (u,) = find(s)
    assert u.kind == "star"
    assert np.linalg.norm(np.asarray(u.point)[:2] - [-10 / 9, 2 / 3]) < 0.1  # first-order estimate
    m = api.topology(s, PANEL, 2, layout="auto")
    assert m.info["ran"] == "star sectors", m.info["why"]
    assert_valid_layout(m, PANEL)
    counts = np.bincount(m.F[m.F >= 0], minlength=len(m.V))
    six = np.flatnonzero(counts == 6)
    assert len(six) == 1 and np.linalg.norm(m.V[six[0]] - u.point) <= 1e-6 * s.size
    sub = onto_surface(m, s, levels=2)
    assert _faces_simple_in_plane(sub.V, sub.F)
    assert relative_planarity(sub.V, sub.F).max() < 1 / 3
