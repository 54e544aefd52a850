#!/usr/bin/env python
"""No-fold / max-deviation benchmark of the planarisation solvers (issue 11, item 2).

For each case the default panelize mesh (grid layout, 2 levels) is built and planarised to
the tolerance; the table gives iterations, seconds, max rp, max distance to the surface,
the smallest final/initial edge length ratio and the smallest corner sine. Run from the
project root:

    python scripts/bench_nofold.py [case[:method] ...]   (cases: wave, wave03, wave3m, wigley,
                                                          hullmod; method fast (default) or dr)
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / "fixtures" / "real"

from pqcad import api, mesh as _mesh
from pqcad.mesh import metrics  # noqa: E402
from pqcad.cad import load_surface  # noqa: E402
from pqcad.planarize import planarize  # noqa: E402

CASES = {"wave": (ROOT / "fixtures" / "wave_roof.step", 1.5, 0.01),
         "wave03": (ROOT / "fixtures" / "wave_roof.step", 1.5, 0.003),
         "wave3m": (ROOT / "fixtures" / "wave_roof.step", 3.0, 0.003),
         "wigley": (REAL / "dealii_wigley.step", 0.08, 0.005),
         "hullmod": (REAL / "hullmod_rhino_hull.igs", 5.0, 0.01)}


def min_edge_ratio(V0, V, F):
    E = _mesh.edges(F)
    l0 = np.linalg.norm(V0[E[:, 1]] - V0[E[:, 0]], axis=1)
    l1 = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    ok = l0 > 0
    return float((l1[ok] / l0[ok]).min())


def min_corner_sine(V, F):
    """Smallest signed corner sine of the quads in the plane of their diagonals (< 0: fold)."""
    Fq = F[_mesh.face_sizes(F) == 4, :4]
    P = V[Fq]
    n = np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 1])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    out = []
    for i in range(4):
        u, w = P[:, (i + 1) % 4] - P[:, i], P[:, (i - 1) % 4] - P[:, i]
        c = np.einsum("ij,ij->i", np.cross(u, w), n)
        out.append(c / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1), 1e-300))
    return float(np.min(out))


def run(name, method="fast"):
    path, panel, tol = CASES[name]
    if not path.exists():
        print(f"{name}: {path} absent, skipped")
        return
    s = load_surface(path)
    crude = api.topology(s, panel, 2, layout="grid", umbilics=None)
    m = api.subdivide(crude, s, levels=2)
    t = time.perf_counter()
    res = planarize(m.V, m.F, tol, kind="relative", method=method, surface=s)
    sec = time.perf_counter() - t
    d = s.closest_point(res.V).distance.max()
    rp = metrics.relative_planarity(res.V, res.F).max()
    print(f"{name:8s} {method:5s} {len(m.F):6d} faces  it {res.iterations:4d}  {sec:7.1f} s  max rp {rp:.4f} "
          f" max dist {d:.4g}  min edge ratio {min_edge_ratio(m.V, res.V, res.F):.3f}  min sine "
          f"{min_corner_sine(res.V, res.F):.3f}  conv {res.converged}  {res.reason}", flush=True)


if __name__ == "__main__":
    names = sys.argv[1:] or list(CASES)
    for nm in names:
        meth = "fast"
        if ":" in nm:
            nm, meth = nm.split(":")
        run(nm, meth)
