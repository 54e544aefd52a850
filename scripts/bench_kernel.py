#!/usr/bin/env python
"""Kernel throughput: curvature and closest points on the wave roof fixture (10,000 points).

Prints a table (points per second, seconds per 10,000). Run from the project root:
    python scripts/bench_kernel.py [--n 10000]
Goals (issue 2): warm-started closest points and curvature < 0.1 s per 10,000; a cold start
< 1 s per 10,000 on a 300 x 100-pole surface.
"""
from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np

from pqcad.geometry import analytic
from pqcad.geometry.analytic import interpolated_patch
from pqcad.cad import Surface, load_surface
from pqcad.cad.make import bspline_face

ROOT = Path(__file__).resolve().parents[1]
#: the bundled fixtures and the shipped real files (fixtures/real), for every benchmark script
FIX = ROOT / "fixtures"
REAL = ROOT / "fixtures" / "real"


def timed(fn, repeat=3):
    best = np.inf
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def machine():
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}"


def bench_surface(s: Surface, n: int, rng, label: str, rows: list):
    u0, u1, v0, v1 = s.bounds
    uv = np.column_stack([rng.uniform(u0, u1, n), rng.uniform(v0, v1, n)])
    S = s.points(uv)
    N = s.normals(uv)
    P = S + N * rng.uniform(-0.01, 0.01, (n, 1)) * s.size
    # a vertex that moved a little since its uv was known: warm start from the old uv
    du = (u1 - u0) * 2e-3 * rng.standard_normal((n, 2))
    uv_guess = np.clip(uv + du, [u0, v0], [u1, v1])

    t, _ = timed(lambda: s.curvature(uv))
    rows.append((label, "curvature k1,k2,d1,d2 (numpy)", n, t))
    if n <= 20000:
        t, _ = timed(lambda: s.curvature_ocp(uv), repeat=1)
        rows.append((label, "curvature (GeomLProp_SLProps loop)", n, t))
    t0 = time.perf_counter()
    s._seed_tree  # noqa: B018  (build the cold-start cache once)
    rows.append((label, "cold-start cache (grid + KD-tree, once)", 0, time.perf_counter() - t0))
    t, cp = timed(lambda: s.closest_point(P))
    rows.append((label, "closest point, cold (no guess)", n, t))
    t, cpw = timed(lambda: s.closest_point(P, uv0=uv_guess))
    rows.append((label, "closest point, warm start", n, t))
    t, cpe = timed(lambda: s.closest_point(P, uv0=cp.uv))
    rows.append((label, "closest point, warm start at the answer", n, t))
    err = np.abs(cpw.distance - cp.distance).max() / s.size
    return err


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10000)
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    rows = []
    roof = load_surface(ROOT / "fixtures" / "wave_roof.step")
    e1 = bench_surface(roof, args.n, rng, f"wave roof {roof.n_poles[0]}x{roof.n_poles[1]}", rows)
    big = Surface(bspline_face(interpolated_patch(analytic.WAVE_ROOF.f, (0, 120), (-12, 12), (300, 100))),
                  unit="m", name="wave roof 300x100")
    e2 = bench_surface(big, args.n, rng, "wave roof 300x100", rows)
    print(f"machine: {machine()}")
    print(f"{'surface':20s} {'operation':42s} {'points':>7s} {'seconds':>9s} {'points/s':>11s}")
    for label, op, n, t in rows:
        rate = f"{n / t:11.0f}" if n else " " * 11
        print(f"{label:20s} {op:42s} {n:7d} {t:9.4f} {rate}")
    print(f"warm vs cold distance agreement (relative to model size): {e1:.1e}, {e2:.1e}")


if __name__ == "__main__":
    main()
