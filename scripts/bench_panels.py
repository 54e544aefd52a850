#!/usr/bin/env python
"""Panel fabrication throughput: 2,500 panels with thickness built, written to STEP and
verified on re-read (plus the schedule and the DXF flat patterns).

The mesh is a 50 x 50 grid of 1.5 m panels on the translational paraboloid
z = x^2/150 + y^2/100 (an exact PQ mesh; a 75 m x 75 m roof), every vertex moved by up to 0.5 mm, flattened with
a 2 mm tolerance; 12 mm glass. Run from the project root:
    python scripts/bench_panels.py [--n 50] [--edges square,mitre] [--keep DIR]
Goal (panels issue): build + write + verify < 30 s, STEP file < 30 MB for 2,500 panels.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import machine  # noqa: E402  (one machine description for every benchmark)

from pqcad.fabricate.panels import build_panels, write_schedule  # noqa: E402


def mesh(n, h=1.5, noise=0.0005, seed=1):
    xs = (np.arange(n + 1) - n / 2) * h
    X, Y = np.meshgrid(xs, xs, indexing="ij")
    V = np.stack([X, Y, X ** 2 / 150 + Y ** 2 / 100], -1).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    d = rng.standard_normal(V.shape)
    V = V + noise * rng.uniform(0, 1, (len(V), 1)) * d / np.linalg.norm(d, axis=1, keepdims=True)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    rc = np.stack(np.meshgrid(np.arange(n), np.arange(n), indexing="ij"), -1).reshape(-1, 2)
    return V, F, rc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=50, help="grid size n x n panels (default 50: 2,500)")
    ap.add_argument("--edges", default="square,mitre", help="edge styles to run (comma separated)")
    ap.add_argument("--keep", help="write the outputs to this folder instead of a temporary one")
    args = ap.parse_args(argv)

    t = time.perf_counter()
    from pqcad.cad.panels import verify_step, write_panels_step
    from pqcad.fabricate.flat import write_dxf
    t_import = time.perf_counter() - t

    V, F, rc = mesh(args.n)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.keep or tmp)
        out.mkdir(parents=True, exist_ok=True)
        for style in args.edges.split(","):
            gap = 0.004 if style == "mitre" else 0.0
            t0 = time.perf_counter()
            p = build_panels(V, F, 0.012, edges=style, gap=gap, tolerance=0.002, ids=rc)
            t1 = time.perf_counter()
            path = out / f"panels_{style}.step"
            info = write_panels_step(path, p, "m")
            t2 = time.perf_counter()
            rep = verify_step(path, p, unit="m")
            t3 = time.perf_counter()
            write_schedule(out / f"panels_{style}.csv", out / f"panels_{style}.json", p, "m")
            t4 = time.perf_counter()
            dxf = write_dxf(out / f"panels_{style}.dxf", p, "m")
            t5 = time.perf_counter()
            build = (t1 - t0) + info["build_s"]
            write = info["write_s"]
            verify = t3 - t2
            total = build + write + verify
            rows.append((style, p.count, t1 - t0, build, write, verify, rep["read_s"], total,
                         1e3 * total / p.count, info["bytes"] / 1e6, t4 - t3, t5 - t4, dxf["sheets"],
                         rep["max_face_plane_deviation"], rep["max_volume_rel_error"],
                         p.torsion_summary()["max_angle_deg"]))

    print(f"machine: {machine()}")
    print(f"OCP import {t_import:.2f} s (not counted); mesh {args.n} x {args.n} panels, 12 mm, "
          f"tolerance 2 mm, mitre gap 4 mm")
    head = ("edges", "panels", "numpy s", "build s", "write s", "verify s", "(read s)", "total s",
            "ms/panel", "file MB", "sched s", "dxf s", "sheets")
    print("".join(h.rjust(10) for h in head))
    for r in rows:
        print(f"{r[0]:>10}{r[1]:>10d}{r[2]:>10.3f}{r[3]:>10.2f}{r[4]:>10.2f}{r[5]:>10.2f}{r[6]:>10.2f}"
              f"{r[7]:>10.2f}{r[8]:>10.2f}{r[9]:>10.1f}{r[10]:>10.2f}{r[11]:>10.2f}{r[12]:>10d}")
    for r in rows:
        print(f"{r[0]}: re-read face planarity {r[13]:.2g}, volume rel. error {r[14]:.2g}, "
              f"node torsion up to {r[15]:.3g} deg; goal build+write+verify < 30 s: "
              f"{'met' if r[7] < 30 else 'MISSED'}, file < 30 MB: {'met' if r[9] < 30 else 'MISSED'}")


if __name__ == "__main__":
    main()
