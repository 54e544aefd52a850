#!/usr/bin/env python
"""How near a conjugate net each layout's lines are (issue 10): parameter lines, the
orthogonal net and the conjugate net of :func:`pqcad.topology.aligned_layout`.

The measure is ``report.json``'s ``conjugacy``: the median over the face's cells of
``|II(a, b)| / (max |k| |a| |b|)`` for the two line directions (0 on a conjugate net, the
limit of planar quads). One row per surface, with the seconds each lattice took. Run from
the project root:

    python scripts/bench_conjugacy.py

Jobs run one at a time, in this process.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import FIX, REAL, machine  # noqa: E402

import pqcad  # noqa: E402
from pqcad import topology as topo  # noqa: E402
from pqcad.topology.quadmesh import LayoutError  # noqa: E402

#: (name, path, panel, levels)
CASES = [
    ("court roof", FIX / "court_roof.step", 2.0, 2),
    ("wave roof", FIX / "wave_roof.step", 1.5, 2),
    ("half-ellipsoid", FIX / "half_ellipsoid.step", 2.0, 2),
    ("trimmed freeform", FIX / "trimmed_freeform.step", 1.0, 1),
    ("BladeX blade (mm)", REAL / "bladex_blade_upper.iges", 2.0, 2),
]


def main() -> int:
    print(machine())
    print("| surface | panel | parameter lines | orthogonal net | conjugate net | s (orthogonal, conjugate) |")
    print("|---|---|---|---|---|---|")
    for name, path, panel, levels in CASES:
        if not path.exists():
            print(f"| {name} | skipped: {path} is absent | | | | |")
            continue
        s = pqcad.load(path)
        got, secs, grid = {}, [], "-"
        for net in ("orthogonal", "conjugate"):
            t = time.perf_counter()
            try:
                info = topo.aligned_layout(s, panel, levels, net=net)[3]
                got[net], grid = f"{info['conjugacy']:.3f}", f"{info['grid_conjugacy']:.3f}"
            except LayoutError as e:
                got[net] = f"no lattice ({e})"[:60]
            secs.append(f"{time.perf_counter() - t:.1f}")
        print(f"| {name} | {panel:g} x 2^{levels} | {grid} | {got['orthogonal']} | {got['conjugate']} | "
              f"{', '.join(secs)} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
