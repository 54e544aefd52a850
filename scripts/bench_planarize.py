#!/usr/bin/env python
"""Planarisation benchmark (issues 5 and 15): pqcad fast, the thesis's DR, the ShapeUp
baseline and libigl side by side.

Table 1 (scale, the default): noisy hyperbolic-paraboloid grids of about 1,000, 10,000
and 100,000 quads (1 m edges, z = x^2/4k - y^2/6k over a k x k grid, 2 cm of normal noise,
the same arrays for every solver; the mesh corners fixed as the pqcad entry does by
default). Each cell is one run of the solver to that diagonal planarity (the libigl /
Evolute measure, :func:`pqcad.mesh.metrics.diagonal_planarity`), timed from the call to
its return (set-up included, imports warmed): seconds and iterations, ``-`` where the
looser target was not reached or the run was stopped at the time budget (``>Ns``). Each
result is checked independently with the metric. DR and ShapeUp run with
``continuity=False`` (no continuity log columns: the fastest they run).

    python scripts/bench_planarize.py [--sizes 1000,10000,100000] [--budget 120] [--thesis]

``--thesis`` adds table 2 (the earlier benchmark): the thesis's five basic tests (section
5.3) and the wave roof with the surface, all three pqcad methods, with max rp, max
diagonal planarity, max distance to the surface and max displacement.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import machine  # noqa: E402

from pqcad.mesh import metrics  # noqa: E402
from pqcad.planarize import planarize  # noqa: E402

TOLERANCES = (1e-2, 1e-3, 1e-4)


def hypar_grid(n_faces, seed=0):
    """A hyperbolic-paraboloid grid of about ``n_faces`` quads (1 m edges, grid along the
    principal directions) with 2 cm of noise in z."""
    k = int(round(np.sqrt(n_faces)))
    x, y = np.meshgrid(np.arange(k + 1, dtype=float), np.arange(k + 1, dtype=float), indexing="ij")
    z = (x - k / 2) ** 2 / (4 * k) - (y - k / 2) ** 2 / (6 * k)
    V = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    V[:, 2] += 0.02 * np.random.default_rng(seed).standard_normal(len(V))
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return V, F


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


# ----------------------------------------------------------------------------- solvers
def _pqcad(method, **extra):
    def run(V, F, tol, budget):
        t0 = time.perf_counter()

        def progress(_it):  # the time budget
            return time.perf_counter() - t0 < budget

        res = planarize(V, F, tol, kind="diagonal", method=method, progress=progress,
                        max_iter=None if method == "fast" else 1_000_000, **extra)
        return res.V, res.iterations
    return run


def _libigl():
    try:
        import igl
    except ImportError:
        return None

    def run(V, F, tol, budget):
        # planarize_quad_mesh stops when the max planarity (same measure) is below threshold
        return igl.planarize_quad_mesh(V, F.astype(np.int64), 100_000, tol), None
    return run


def solvers(names=None):
    """``(label, run)`` of the solvers to compare; ``names`` a subset of fast, dr, shapeup, libigl."""
    out = [("fast", "pqcad fast", _pqcad("fast")), ("dr", "pqcad DR", _pqcad("dr", continuity=False)),
           ("shapeup", "pqcad ShapeUp", _pqcad("shapeup", continuity=False)), ("libigl", "libigl", _libigl())]
    return [(label, run) for key, label, run in out if run is not None and (names is None or key in names)]


def scale_table(sizes, budget, names=None):
    V, F = hypar_grid(100)
    for _, run in solvers(names):  # warm the imports
        run(V, F, 1e-2, budget)
    rows = []
    last = {}  # libigl cannot be stopped: (quads, seconds) of its cells at the last size
    for n in sizes:
        V, F = hypar_grid(n)
        start = float(np.max(metrics.diagonal_planarity(V, F)[0]))
        for name, run in solvers(names):
            cells = []
            for i, tol in enumerate(TOLERANCES):
                if cells and (cells[-1] is None or not cells[-1][2]):
                    cells.append(None)
                    continue
                if name == "libigl" and _too_long(last.get(i), cells, n, budget):
                    cells.append((budget, None, False, math.nan))
                    continue
                t = time.perf_counter()
                W, its = run(V.copy(), F, tol, budget)
                sec = time.perf_counter() - t
                got = float(np.max(metrics.diagonal_planarity(W, F)[0]))
                cells.append((sec, its, got <= tol, got))
                if name == "libigl":
                    last[i] = (len(F), sec)
                print(f"  {len(F):7d} quads {name:14s} {tol:g}: {sec:7.2f} s, {its} iterations, "
                      f"max diagonal planarity {got:.2e}", file=sys.stderr, flush=True)
            rows.append((len(F), start, name, cells))
    return rows


def _too_long(prev_size, cells, n, budget):
    """libigl runs to the end: skip a cell whose estimate (the same target at the last size
    scaled by the size, or ten times the looser target) is over the budget."""
    est = prev_size[1] * n / prev_size[0] if prev_size else 0.0
    if cells:
        est = max(est, 10.0 * cells[-1][0])
    return est > budget


def print_scale(rows, budget):
    print("Seconds (iterations) to max diagonal planarity; one run per cell, set-up included")
    head = f"{'quads':>7s} {'start':>8s} {'solver':14s}" + "".join(f" {f'to {t:g}':>16s}" for t in TOLERANCES)
    print(head)
    for n, start, name, cells in rows:
        txt = []
        for c in cells:
            if c is None:
                txt.append("-")
            elif not c[2]:
                txt.append(f">{budget:.0f}s" + (f" ({c[3]:.1e})" if math.isfinite(c[3]) else "")
                           if c[0] >= budget else f"no ({c[3]:.1e})")
            else:
                txt.append(f"{c[0]:.2f} ({c[1] if c[1] is not None else '?'})")
        print(f"{n:7d} {start:8.2e} {name:14s}" + "".join(f" {t:>16s}" for t in txt))


# ----------------------------------------------------------------------------- table 2
def _row(name, method, V0, F, res, surface=None):
    V = res.V
    rp = metrics.relative_planarity(V, F).max()
    dr, _ = metrics.diagonal_planarity(V, F)
    dist = surface.closest_point(V).distance.max() if surface is not None else float("nan")
    disp = np.linalg.norm(V - V0, axis=1).max() if V.shape == V0.shape else float("nan")
    return (name, len(F), method, res.iterations, res.seconds, rp, float(np.nanmax(dr)), dist, disp,
            "yes" if res.converged else "no")


def thesis_table():
    from pqcad import api, thesis_meshes as tm
    from pqcad.cad import load_surface

    rows = []
    cases = [("2x2", tm.mesh_2x2(), 1e-3), ("5x5", tm.mesh_5x5(), 1e-3), ("twisted cube", tm.twisted_cube(), 1e-3),
             ("paraboloid 529", tm.paraboloid_translation(), 1e-3), ("ellipsoid 22x28", tm.ellipsoid_drape(), 1e-2)]
    for name, (V, F, fixed), tol in cases:
        for method in ("fast", "dr", "shapeup"):
            res = planarize(V, F, tol, method=method, fixed=fixed, max_iter=20000 if method != "fast" else 200)
            rows.append(_row(name, method, V, F, res))
    roof = load_surface(ROOT / "fixtures" / "wave_roof.step")
    crude = api.topology(roof, panel_size=1.0, levels=2, layout="grid")
    mesh = api.subdivide(crude, roof, levels=2)
    # perturb the subdivided roof a little so that there is work at both targets
    V0 = mesh.V + 0.01 * np.random.default_rng(1).standard_normal(mesh.V.shape)
    for tol in (1e-2, 1e-3):
        for method in ("fast", "dr", "shapeup"):
            res = planarize(V0, mesh.F, tol, method=method, surface=roof if method == "fast" else None,
                            max_iter=50000 if method != "fast" else 200)
            rows.append(_row(f"wave roof, rp {100 * tol:g}%", method, V0, mesh.F, res, roof))
    head = ("mesh", "faces", "method", "iter", "seconds", "max rp", "max diag", "max dist", "max disp", "reached")
    print(f"{head[0]:22s} {head[1]:>7s} {head[2]:8s} {head[3]:>6s} {head[4]:>8s} {head[5]:>9s} {head[6]:>9s} "
          f"{head[7]:>9s} {head[8]:>9s} {head[9]:>7s}")
    for r in rows:
        print(f"{r[0]:22s} {r[1]:7d} {r[2]:8s} {r[3]:6d} {r[4]:8.2f} {r[5]:9.2e} {r[6]:9.2e} {r[7]:9.2e} "
              f"{r[8]:9.3g} {r[9]:>7s}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1000,10000,100000", help="quad counts (comma-separated)")
    ap.add_argument("--budget", type=float, default=120.0, help="seconds per run before it is stopped")
    ap.add_argument("--solvers", default="fast,dr,shapeup,libigl", help="subset of fast,dr,shapeup,libigl")
    ap.add_argument("--thesis", action="store_true", help="also the thesis meshes and the wave roof")
    args = ap.parse_args()
    load0 = os.getloadavg()
    rows = scale_table([int(s) for s in args.sizes.split(",")], args.budget, set(args.solvers.split(",")))
    print(f"machine: {machine()}; load average {load0[0]:.2f} at the start, {os.getloadavg()[0]:.2f} at the end")
    print_scale(rows, args.budget)
    if args.thesis:
        print()
        thesis_table()


if __name__ == "__main__":
    main()
