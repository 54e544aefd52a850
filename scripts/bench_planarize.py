#!/usr/bin/env python
"""Planarisation benchmark (issue 5): the fast solver, the thesis's DR and a ShapeUp baseline.

Rows: the thesis's five basic tests (section 5.3), the wave roof at about 2,300 faces with
the surface control, synthetic noisy meshes of 10,000 and 100,000 faces. Columns: method,
iterations, seconds, max rp, max diagonal planarity, max distance to the surface, max
displacement. Run from the project root:

    python scripts/bench_planarize.py [--quick]   (--quick skips the 100,000-face row and DR on it)
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import machine  # noqa: E402

from pqcad import api, thesis_meshes as tm
from pqcad.mesh import metrics  # noqa: E402
from pqcad.cad import load_surface  # noqa: E402
from pqcad.planarize import planarize  # noqa: E402


def noisy_grid(n_faces, seed=0):
    """A paraboloid grid of about n_faces quads (1 m edges) with 2 cm of normal noise."""
    k = int(round(np.sqrt(n_faces)))
    x, y = np.meshgrid(np.arange(k + 1, dtype=float), np.arange(k + 1, dtype=float), indexing="ij")
    z = (x - k / 2) ** 2 / (4 * k) + (y - k / 2) ** 2 / (6 * k)
    V = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    V[:, 2] += 0.02 * np.random.default_rng(seed).standard_normal(len(V))
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return V, F


def row(name, method, V0, F, res, surface=None, seconds=None):
    V = res.V
    rp = metrics.relative_planarity(V, F).max()
    dr, _ = metrics.diagonal_planarity(V, F)
    dist = surface.closest_point(V).distance.max() if surface is not None else float("nan")
    disp = np.linalg.norm(V - V0, axis=1).max() if V.shape == V0.shape else float("nan")
    return (name, len(F), method, res.iterations, seconds if seconds is not None else res.seconds, rp,
            float(np.nanmax(dr)), dist, disp, "yes" if res.converged else "no")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    rows = []
    cases = [("2x2", tm.mesh_2x2(), 1e-3), ("5x5", tm.mesh_5x5(), 1e-3), ("twisted cube", tm.twisted_cube(), 1e-3),
             ("paraboloid 529", tm.paraboloid_translation(), 1e-3), ("ellipsoid 22x28", tm.ellipsoid_drape(), 1e-2)]
    for name, (V, F, fixed), tol in cases:
        for method in ("fast", "dr", "shapeup"):
            res = planarize(V, F, tol, method=method, fixed=fixed, max_iter=20000 if method != "fast" else 200)
            rows.append(row(name, method, V, F, res))
    roof = load_surface(ROOT / "fixtures" / "wave_roof.step")
    crude = api.topology(roof, panel_size=1.0, levels=2, layout="grid")
    mesh = api.subdivide(crude, roof, levels=2)
    # perturb the subdivided roof a little so that there is work at both targets
    V0 = mesh.V + 0.01 * np.random.default_rng(1).standard_normal(mesh.V.shape)
    for tol in (1e-2, 1e-3):
        for method in ("fast", "dr", "shapeup"):
            res = planarize(V0, mesh.F, tol, method=method, surface=roof if method == "fast" else None,
                            max_iter=50000 if method != "fast" else 200)
            rows.append(row(f"wave roof, rp {100 * tol:g}%", method, V0, mesh.F, res, roof))
    sizes = (10_000,) if args.quick else (10_000, 100_000)
    for n in sizes:
        V, F = noisy_grid(n)
        methods = ("fast", "shapeup") if n > 10_000 else ("fast", "dr", "shapeup")
        for method in methods:
            t = time.perf_counter()
            res = planarize(V, F, 1e-3, kind="diagonal" if method == "fast" else "relative", method=method,
                            max_iter=3000 if method != "fast" else 200)
            rows.append(row(f"noisy grid {n}", method, V, F, res, seconds=time.perf_counter() - t))
    print(f"machine: {machine()}")
    head = ("mesh", "faces", "method", "iter", "seconds", "max rp", "max diag", "max dist", "max disp", "reached")
    print(f"{head[0]:22s} {head[1]:>7s} {head[2]:8s} {head[3]:>6s} {head[4]:>8s} {head[5]:>9s} {head[6]:>9s} "
          f"{head[7]:>9s} {head[8]:>9s} {head[9]:>7s}")
    for r in rows:
        print(f"{r[0]:22s} {r[1]:7d} {r[2]:8s} {r[3]:6d} {r[4]:8.2f} {r[5]:9.2e} {r[6]:9.2e} {r[7]:9.2e} "
              f"{r[8]:9.3g} {r[9]:>7s}")


if __name__ == "__main__":
    main()
