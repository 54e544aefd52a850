#!/usr/bin/env python
"""Parameter study: how panel size drives face count, effort, planarity and deviation.

    python scripts/study_panel_sizes.py [SURFACE] [--tolerance 0.3%] [--sizes 3,2,1.5,1]

Prints a table: panel size, faces, iterations, max rp, max deviation from the design
surface, seconds.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import pqcad
from pqcad import api
from pqcad.mesh import metrics

ROOT = Path(__file__).resolve().parents[1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("surface", nargs="?", default=str(ROOT / "fixtures" / "wave_roof.step"))
    ap.add_argument("--tolerance", default="0.3%")
    ap.add_argument("--sizes", default="3,2,1.5,1", help="panel sizes in the model unit")
    ap.add_argument("--levels", type=int, default=2)
    args = ap.parse_args()
    s = pqcad.load(args.surface)
    print(f"{s.name}, unit {s.unit}, tolerance {args.tolerance}")
    print(f"{'panel':>8s} {'faces':>7s} {'iter':>5s} {'max rp':>9s} {'max dev':>9s} {'seconds':>8s}")
    for size in (float(x) for x in args.sizes.split(",")):
        t = time.perf_counter()
        mesh = api.subdivide(api.topology(s, size, args.levels), s, levels=args.levels)
        res = api.planarize(mesh, args.tolerance, surface=s)
        rp = metrics.relative_planarity(res.V, res.F).max()
        print(f"{size:8.3g} {len(res.F):7d} {res.iterations:5d} {rp:9.2e} {res.max_surface_distance:9.2e} "
              f"{time.perf_counter() - t:8.2f}")


if __name__ == "__main__":
    main()
