#!/usr/bin/env python
"""LPC sketch and umbilic search timings (issues 3, 10, 15), printed as a table.

The thesis's own example (appendix 7.4): seed grid 10, step 0.2 m, step limit 800. Here on
the 120 m x 24 m wave roof fixture, 4 branches per seed; the umbilic search on the
half-ellipsoid, on the shipped real hulls (hullmod: flat bottom and side; OptiWISE face 3:
flat bottom strip), isolated points and umbilic regions; writing lpc.step: the fitted
spline through a few nodes (now) against GeomAPI_PointsToBSpline through every node at
1e-3 of a step (before). Run from the project root:  python scripts/bench_lpc.py
"""
from __future__ import annotations

import cProfile
import io
import pstats
import time
from pathlib import Path

import numpy as np

from pqcad.sketch import lpc
from pqcad.cad import load_surface
from pqcad.sketch.umbilics import find, find_all

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / "fixtures" / "real"


def real_rows():
    """find_all on the shared real hulls (skipped if absent)."""
    rows = []
    for name, face in (("hullmod_rhino_hull.igs", None), ("neumannkelvin_optiwise_hull.step", 3)):
        if not (REAL / name).exists():
            continue
        s = load_surface(REAL / name, face)
        t = time.perf_counter()
        r = find_all(s)
        rows.append((name.split("_")[0] + ("" if face is None else f" f{face}"), "umbilic search (find_all)",
                     f"{len(r.points)} pts, {len(r.regions)} regions", time.perf_counter() - t))
    return rows


def write_rows(sk, label):
    """Writing one sketch's lines: now (few-node cubic) and before (every node)."""
    from pqcad.cad.curves import fit_bspline_curve, line_shape, sketch_tolerance

    tol = sketch_tolerance(sk)
    t = time.perf_counter()
    for ln in sk.lines:
        line_shape(ln.points, tol)
    now = time.perf_counter() - t
    t = time.perf_counter()
    for ln in sk.lines:
        seg = float(np.median(np.linalg.norm(np.diff(ln.points, axis=0), axis=1)))
        fit_bspline_curve(ln.points, max(1e-3 * seg, 1e-9))
    before = time.perf_counter() - t
    nodes = sum(len(ln.points) for ln in sk.lines)
    return [(label, f"lpc.step curves, tol {tol:.3g} (fit_polyline)", f"{nodes} nodes", now),
            (label, "lpc.step curves, before (PointsToBSpline, all nodes)", f"{len(sk.lines)} lines", before)]


def main():
    from bench_kernel import machine  # same folder

    rows = []
    roof = load_surface(ROOT / "fixtures" / "wave_roof.step")
    ell = load_surface(ROOT / "fixtures" / "half_ellipsoid.step")
    t = time.perf_counter()
    umb = find(ell)
    rows.append(("half ellipsoid", "umbilic search (quadtree + refinement)", f"{len(umb)} found",
                 time.perf_counter() - t))
    t = time.perf_counter()
    u2 = find(roof)
    rows.append(("wave roof", "umbilic search", f"{len(u2)} found", time.perf_counter() - t))
    prof = cProfile.Profile()
    t = time.perf_counter()
    prof.enable()
    sk = lpc.sketch(roof, seed_grid_n=10, step=0.2, steps=800, umbilics=u2)
    prof.disable()
    dt = time.perf_counter() - t
    nodes = sum(len(ln.uv) for ln in sk.lines)
    rows.append(("wave roof", "seed grid 10, 4 branches, step 0.2 m, limit 800",
                 f"{len(sk.lines)} lines, {nodes} nodes", dt))
    t = time.perf_counter()
    sk2 = lpc.sketch(roof, spacing=3.0, umbilics=u2)
    rows.append(("wave roof", "evenly spaced network, 3 m", f"{len(sk2.lines)} lines", time.perf_counter() - t))
    t = time.perf_counter()
    sk3 = lpc.sketch(ell, spacing=3.0, umbilics=umb)
    rows.append(("half ellipsoid", "evenly spaced network, 3 m", f"{len(sk3.lines)} lines", time.perf_counter() - t))
    rows += write_rows(sk, "wave roof grid")
    rows += write_rows(sk2, "wave roof 3 m")
    rows += real_rows()
    print(f"machine: {machine()}")
    print(f"{'surface':16s} {'job':50s} {'result':24s} {'seconds':>8s}")
    for r in rows:
        print(f"{r[0]:16s} {r[1]:50s} {r[2]:24s} {r[3]:8.2f}")
    print(f"per node of the seed-grid sketch: {1e6 * dt / max(nodes, 1):.1f} us "
          "(4 Runge-Kutta stages, each a batched exact curvature evaluation)")
    s = io.StringIO()
    pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(6)
    print("where the time goes (seed-grid sketch, top functions by own time):")
    for line in s.getvalue().splitlines():
        if "/" in line and ("pqcad" in line or "numpy" in line):
            print("  " + " ".join(line.split()[:2] + [line.split()[-1].split("/")[-1]]))


if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    main()
