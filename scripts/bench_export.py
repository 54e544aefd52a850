#!/usr/bin/env python
"""Export seconds and file sizes: STEP panel solids against panels.ifc (issue 29).

For 1,280 and 11,000 panels (exact planar quads of a translational paraboloid, 24 mm,
square and mitred edges), one row per format: the seconds to write, to verify on re-read
as the job does (STEP: :func:`pqcad.cad.panels.verify_step`; IFC: plates, ids, unit and
the volumes from IfcOpenShell's geometry engine), the schema validation of the IFC
(``ifcopenshell.validate``, which the job leaves to the tests), and the bytes. The job checks
the volumes of 256 plates spread over the file (``IFC_SAMPLE``), as the STEP check runs
OpenCascade on 256 solids. Run from the
project root:

    python scripts/bench_export.py [--sizes 1280 11000]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import machine  # noqa: E402

from pqcad.cad.panels import verify_step, write_panels_step  # noqa: E402
from pqcad.fabricate import IFC_SAMPLE  # noqa: E402
from pqcad.fabricate.ifc import verify_ifc, write_ifc  # noqa: E402
from pqcad.fabricate.panels import PanelOptions, build_panels  # noqa: E402
from pqcad.fabricate.types import repetition  # noqa: E402

SHAPES = {1280: (40, 32), 11000: (110, 100)}


def paraboloid_mesh(n, m, h=1.5):
    """``n x m`` planar quads of side about ``h`` on ``z = x^2/400 + y^2/300`` (a translation
    surface: every quad exactly planar), metres."""
    x, y = (np.arange(n + 1) - n / 2) * h, (np.arange(m + 1) - m / 2) * h
    a, b = np.c_[x, 0 * x, x ** 2 / 400], np.c_[0 * y, y, y ** 2 / 300]
    V = (a[:, None] + b[None]).reshape(-1, 3)
    idx = np.arange((n + 1) * (m + 1)).reshape(n + 1, m + 1)
    return V, np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1280, 11000])
    a = ap.parse_args(argv)
    print(machine())
    print()
    print("| panels | edges | format | write s | verify s | schema validation s | total s | MB |")
    print("|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for count in a.sizes:
            n, m = SHAPES.get(count, (int(np.sqrt(count)), int(np.sqrt(count))))
            V, F = paraboloid_mesh(n, m)
            for edges in ("square", "mitre"):
                P = build_panels(V, F, 0.024, PanelOptions(edges=edges))
                P.repetition = repetition(P, 0.002)
                step, ifc = Path(d) / "p.step", Path(d) / "p.ifc"
                _, ws = timed(lambda: write_panels_step(step, P, "m"))
                _, vs = timed(lambda: verify_step(step, P, unit="m"))
                print(f"| {P.count} | {edges} | STEP | {ws:.2f} | {vs:.2f} | - | {ws + vs:.2f} | "
                      f"{step.stat().st_size / 1e6:.1f} |")
                _, wi = timed(lambda: write_ifc(ifc, P, "m", types=P.repetition.names))
                _, vi = timed(lambda: verify_ifc(ifc, P, "m", schema=False, sample=IFC_SAMPLE))
                _, si = timed(lambda: verify_ifc(ifc, P, "m", volumes=False))
                print(f"| {P.count} | {edges} | IFC | {wi:.2f} | {vi:.2f} | {si:.2f} | {wi + vi:.2f} | "
                      f"{ifc.stat().st_size / 1e6:.1f} |")


if __name__ == "__main__":
    main()
