#!/usr/bin/env python
"""Repetition (issue 29): unique panels and nodes against the panel count.

Runs ``pqcad panelize`` (defaults, 1 %) on the bundled wave roof (1.5 m) and the court roof
(2 m), each in a temporary folder, then counts the congruent panel types of its panels at
several tolerances (a rigid motion, no mirror, every corner within the tolerance), the node
types (edge stars within 0.5 deg) and the edge-length spread. Run from the project root:

    python scripts/bench_repetition.py [--tolerances 2mm 5mm 10mm]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import FIX, machine  # noqa: E402

from pqcad.pipeline import panelize_files  # noqa: E402
from pqcad.fabricate.types import repetition  # noqa: E402
from pqcad.units import parse_length  # noqa: E402

CASES = [("wave roof", FIX / "wave_roof.step", "1.5m"), ("court roof", FIX / "court_roof.step", "2m")]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tolerances", nargs="+", default=["2mm", "5mm", "10mm"])
    a = ap.parse_args(argv)
    print(machine())
    print()
    print("| surface | panels | tolerance | panel types | types / panels | node types | nodes | distinct edge lengths "
          "| edge std / mean | types s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, path, panel in CASES:
        with tempfile.TemporaryDirectory() as d:
            r = panelize_files(path, Path(d) / "o", panel_size=panel, tolerance="1%")
            P = _panels(Path(d) / "o", r.unit)
        for tol in a.tolerances:
            t = time.perf_counter()
            R = repetition(P, parse_length(tol, r.unit, "tolerance"))
            s = time.perf_counter() - t
            e = R.edges
            print(f"| {name} | {P.count} | {tol} | {len(R.panel_reps)} | {len(R.panel_reps) / P.count:.3f} | "
                  f"{len(R.node_reps)} | {int((R.node_type >= 0).sum())} | {e['distinct']} | {e['cv']:.3f} | {s:.2f} |")


def _panels(out, unit):
    """The job's panels again from its planar mesh (the same build as the job's)."""
    from pqcad.fabricate.panels import PanelOptions, build_panels
    from pqcad.mesh.io import read_obj
    from pqcad.units import parse_length as pl

    V, F = read_obj(out / "planar.obj")[:2]
    return build_panels(V, F, pl("24mm", unit, "thickness"), PanelOptions(tolerance=("relative", 0.01)))


if __name__ == "__main__":
    main()
