#!/usr/bin/env python
"""Flat-pattern nesting (issue 29): MaxRects (rectpack, the default) against next-fit shelves.

Nests the panels with :func:`pqcad.fabricate.flat.nest`, margin 10 mm, on a 3.21 x 6 m and a
2.5 x 5 m sheet, once per method, and prints a markdown table: method, sheets, utilisation
(part area / sheet area used, as flat.dxf's report) and seconds (the best of ``--repeat``).
Two panel sets:

* the 1,280 panels of the bundled default job: ``pqcad panelize`` (the wave roof) run into
  a temporary folder, its planar.obj (metres) made into 24 mm panels with tolerance 1 %
  (``build_panels(V, F, 0.024, PanelOptions(tolerance=("relative", 0.01)))``);
* 320 flat quads of varied sizes (0.35 to 1.85 m by 0.4 to 1.6 m, seeded), where the
  packers differ most.

The wave roof's panels are all about 1.55 x 1.5 m: two by three lie on a 3.21 x 6 m sheet and
one by three on a 2.5 x 5 m one, whichever packer, so both need ceil(1280 / 6) = 214 and
ceil(1280 / 3) = 427 sheets there.

Run from the project root:

    python scripts/bench_nesting.py [--obj planar.obj] [--repeat 3]

``--obj`` nests a planar mesh of your own (metres) instead of running the default job.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import machine  # noqa: E402

from pqcad.fabricate.flat import METHODS, nest  # noqa: E402
from pqcad.fabricate.panels import PanelOptions, build_panels  # noqa: E402
from pqcad.mesh.io import read_obj  # noqa: E402

SHEETS = [(3.21, 6.0), (2.5, 5.0)]
MARGIN = 0.01


def default_job_panels(obj=None):
    """The default job's panels (``pqcad panelize`` into a temporary folder), or ``obj``'s."""
    with tempfile.TemporaryDirectory(prefix="pqcad-nest-") as tmp:
        if obj is None:
            cmd = [sys.executable, "-c", "import sys; from pqcad.cli import main; sys.exit(main())",
                   "panelize", "-o", tmp, "-q"]
            job = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp, timeout=1800)
            if job.returncode:
                raise SystemExit(f"pqcad panelize failed (exit {job.returncode}): {job.stderr.strip()}")
            obj = Path(tmp) / "planar.obj"
        V, F = read_obj(obj)
    return build_panels(V, F, 0.024, PanelOptions(tolerance=("relative", 0.01)))


def varied_panels(nx=20, ny=16, seed=29):
    """``nx * ny`` flat quads: uneven columns and rows, inner vertices moved up to 8 cm."""
    rng = np.random.default_rng(seed)
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(0.35, 1.85, nx))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(0.4, 1.6, ny))])
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    V = np.stack([X, Y, np.zeros_like(X)], -1).reshape(-1, 3)
    inner = (V[:, 0] > 0) & (V[:, 0] < xs[-1]) & (V[:, 1] > 0) & (V[:, 1] < ys[-1])
    V[inner, :2] += rng.uniform(-0.08, 0.08, (int(inner.sum()), 2))
    idx = np.arange(len(xs) * len(ys)).reshape(len(xs), len(ys))
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], -1).reshape(-1, 4)
    return build_panels(V, F, 0.024)


def bench(panels, sheet, method, repeat):
    """Sheets, utilisation and the best seconds of ``repeat`` nestings."""
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        _, W, H, _, n = nest(panels, "m", sheet=sheet, margin=MARGIN, method=method)
        best = min(best, time.perf_counter() - t)
    return n, float(panels.area.sum()) / (n * W * H), best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--obj", type=Path, help="a planar mesh in metres (default: run the default job)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sets = [(f"default job ({'own mesh' if args.obj else 'wave roof'})", default_job_panels(args.obj)),
            ("varied quads (seeded)", varied_panels())]
    print(machine())
    print(f"margin {MARGIN * 1000:g} mm; seconds: the best of {args.repeat}")
    print()
    print("| panels | sheet (m) | method | sheets | utilisation | seconds |")
    print("| --- | --- | --- | ---: | ---: | ---: |")
    for name, p in sets:
        for sheet in SHEETS:
            for method in METHODS:
                n, util, secs = bench(p, sheet, method, args.repeat)
                print(f"| {name}, {p.count} | {sheet[0]:g} x {sheet[1]:g} | {method} | {n} | "
                      f"{100 * util:.1f} % | {secs:.3f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
