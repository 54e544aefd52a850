#!/usr/bin/env python
"""Design study benchmark: the local Dask cluster against the same jobs one after the other.

The jobs (issue 30): the court roof (fixtures/court_roof.step) at six panel sizes from 3 m
to 6 m, 1 % planarity. Sequential: each job's ``pqcad panelize`` subprocess in turn, as a loop over
``pqcad panelize`` would run them (:func:`pqcad.study.run_job`, no Dask). Local cluster:
``pqcad.study.run_study`` on a fresh folder (one worker process per core; the seconds include
starting and closing the cluster and writing study.csv/.json/.png/.html). Prints a markdown
table with the machine line on top.

Run from the project root:  python scripts/bench_study.py [--panel-size 3m,4m,5m,6m] [--tolerance 1%,2%]
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import machine  # noqa: E402

from pqcad.study import plan_study, run_job, run_study  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("surface", nargs="?", default=str(ROOT / "fixtures" / "court_roof.step"))
    ap.add_argument("--panel-size", default="3m,3.5m,4m,4.5m,5m,6m")
    ap.add_argument("--tolerance", default="1%")
    ap.add_argument("--layout", default="auto")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="pqcad-bench-study-"))
    try:
        plan = plan_study(args.surface, args.panel_size, args.tolerance, args.layout, outdir=tmp / "sequential")
        t = time.monotonic()
        seq = {j.name: run_job(j) for j in plan.jobs}
        t_seq = time.monotonic() - t
        t = time.monotonic()
        rows = run_study(args.surface, args.panel_size, args.tolerance, args.layout, outdir=tmp / "cluster")
        t_par = time.monotonic() - t
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    workers = min(len(os.sched_getaffinity(0)), len(rows))
    print(f"{machine()}; load average (1 min) {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end "
          "(the machine is shared)\n")
    print(f"{Path(args.surface).name}, {len(rows)} jobs (panel size {args.panel_size}, tolerance {args.tolerance}, "
          f"layout {args.layout}), local cluster of {workers} worker processes\n")
    print("| job | panels | exit | seconds, alone in turn | seconds, on the cluster |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r.job} | {r.panels} | {r.exit_code} | {seq[r.job]['seconds']:.1f} | {r.seconds:.1f} |")
    print("\n| jobs | seconds sequential | seconds local cluster | speed-up |")
    print("| ---: | ---: | ---: | ---: |")
    print(f"| {len(rows)} | {t_seq:.1f} | {t_par:.1f} | {t_seq / t_par:.2f} |")


if __name__ == "__main__":
    main()
