#!/usr/bin/env python
"""Example: a STEP/IGES surface in, verified STEP panels out, step by step in Python.

    python scripts/example_step_to_panels.py [SURFACE] [OUTDIR]

The same parameter names as the command line (``pqcad panelize --help``).
"""
from __future__ import annotations

import sys
from pathlib import Path

import pqcad
from pqcad import api
from pqcad.mesh import metrics
from pqcad.cad.curves import write_sketch_step
from pqcad.mesh.io import write_obj

ROOT = Path(__file__).resolve().parents[1]


def main(surface=ROOT / "fixtures" / "wave_roof.step", outdir="example-out"):
    out = Path(outdir)
    out.mkdir(exist_ok=True)
    s = pqcad.load(surface)                                    # the design face, in its file's unit
    print(s)
    sketch = api.lpc(s, spacing=6.0)                           # step 1: curvature lines, umbilics
    write_sketch_step(out / "lpc.step", sketch)
    crude = api.topology(s, panel_size=1.5, levels=2)          # step 2: 6 m crude edges
    mesh = api.subdivide(crude, s, levels=2)                   # step 3: 1.5 m faces on the surface
    res = api.planarize(mesh, "0.3%", surface=s)               # step 4: rp <= 0.3 %, staying on it
    write_obj(out / "planar.obj", res.V, res.F, unit=s.unit)
    panels, info, check = api.write_panels(res, out / "panels.step", "24mm", surface=s,
                                           schedule=out / "schedule.csv", dxf=out / "flat.dxf")
    rp = metrics.relative_planarity(res.V, res.F).max()
    print(f"{panels.count} panels ({len(panels.rejects)} faces rejected), max rp {100 * rp:.3g}%, "
          f"max distance to the surface "
          f"{res.max_surface_distance:.3g} {s.unit}, {res.iterations} iterations; verified: {check['ok']}")


if __name__ == "__main__":
    main(*sys.argv[1:])
