#!/usr/bin/env python
"""Panel fabrication throughput: panels with thickness built, written to STEP and verified
on re-read, at about 1,000, 2,500 and 11,000 panels, each size in its own process (so the
peak memory is that size's own).

The mesh is an n x n grid of 1.5 m panels on the translational paraboloid
z = x^2/150 + y^2/100 (an exact PQ mesh), every vertex moved by up to 0.5 mm, flattened
with a 2 mm tolerance; 12 mm glass. Run from the project root:
    python scripts/bench_panels.py [--n 32,50,105] [--edges square,mitre] [--keep DIR]
Targets (issue 15): panels.step <= 4 KB per square-edged panel; 11,000 panels <= 45 MB,
peak memory <= 2 GB.
"""
from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))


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


def _rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def one(n, style, out):
    """Build, write and verify one grid in this process; returns a dict of figures."""
    from pqcad.cad.panels import verify_step, write_panels_step
    from pqcad.fabricate.panels import PanelOptions, build_panels

    rss0 = _rss_mb()
    V, F, rc = mesh(n)
    gap = 0.004 if style == "mitre" else 0.0
    t0 = time.perf_counter()
    p = build_panels(V, F, 0.012, PanelOptions(edges=style, gap=gap, tolerance=0.002), ids=rc)
    t1 = time.perf_counter()
    path = Path(out) / f"panels_{n}_{style}.step"
    info = write_panels_step(path, p, "m")
    t2 = time.perf_counter()
    rep = verify_step(path, p, unit="m")
    t3 = time.perf_counter()
    return {"edges": style, "panels": p.count, "bytes": info["bytes"],
            "build": (t1 - t0) + info["build_s"], "write": info["write_s"], "verify": t3 - t2,
            "read": rep.get("read_s", float("nan")), "peak_mb": _rss_mb(), "import_mb": rss0,
            "plane_dev": rep["max_face_plane_deviation"], "vol_err": rep["max_volume_rel_error"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", default="32,50,105", help="grid sizes n (n x n panels), comma separated")
    ap.add_argument("--edges", default="square,mitre", help="edge styles to run (comma separated)")
    ap.add_argument("--keep", help="write the outputs to this folder instead of a temporary one")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # "n,style,folder": child process
    args = ap.parse_args(argv)
    if args.one:
        n, style, out = args.one.split(",", 2)
        import pqcad.cad  # noqa: F401  (the OCP import, counted in import_mb)
        print(json.dumps(one(int(n), style, out)))
        return

    from bench_kernel import machine  # one machine description for every benchmark

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.keep or tmp)
        out.mkdir(parents=True, exist_ok=True)
        for style in args.edges.split(","):
            for n in (int(x) for x in args.n.split(",")):
                res = subprocess.run([sys.executable, __file__, "--one", f"{n},{style},{out}"],
                                     capture_output=True, text=True, check=False)
                if res.returncode:
                    print(f"n={n} {style}: failed: {res.stderr.strip().splitlines()[-1:]}")
                    continue
                rows.append(json.loads(res.stdout.strip().splitlines()[-1]))

    print(f"machine: {machine()}")
    print("grid of 1.5 m panels, 12 mm, tolerance 2 mm, mitre gap 4 mm; peak = ru_maxrss of the "
          "process (after OCP import: import MB)")
    head = ("edges", "panels", "file MB", "KB/panel", "build s", "write s", "verify s", "(read s)",
            "total s", "peak MB", "import MB")
    print("".join(h.rjust(10) for h in head))
    for r in rows:
        tot = r["build"] + r["write"] + r["verify"]
        print(f"{r['edges']:>10}{r['panels']:>10d}{r['bytes'] / 1e6:>10.1f}{r['bytes'] / 1e3 / r['panels']:>10.2f}"
              f"{r['build']:>10.2f}{r['write']:>10.2f}{r['verify']:>10.2f}{r['read']:>10.2f}{tot:>10.2f}"
              f"{r['peak_mb']:>10.0f}{r['import_mb']:>10.0f}")
    for r in rows:
        kb = r["bytes"] / 1e3 / r["panels"]
        goal = (f"; <= 4 KB/panel: {'met' if kb <= 4 else 'MISSED'}" if r["edges"] == "square" else "")
        print(f"{r['edges']} {r['panels']}: re-read face planarity {r['plane_dev']:.2g}, volume rel. error "
              f"{r['vol_err']:.2g}{goal}")


if __name__ == "__main__":
    main()
