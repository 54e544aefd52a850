#!/usr/bin/env python
"""Whole shells (issue 14): ``pqcad panelize --face all`` on multi-face files.

One row per file: faces used and left out, joins and creases, panels, max rp, max distance
to the surface (absolute and over the panel size), panel area over the faces' area, status
and seconds. Fixtures of our own (a dome in 2 x 2 patches, a 30 deg crease pair) and the
real multi-face files in fixtures/real. Run from the project root:

    python scripts/bench_shells.py [--only NAME ...] [--tolerance 1%]

Jobs run one at a time, in this process.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import FIX, REAL, machine  # noqa: E402

from pqcad.errors import PqcadError  # noqa: E402
from pqcad.pipeline import panelize_files  # noqa: E402

#: (name, path, panel size)
CASES = [
    ("dome patches", FIX / "dome_patches.step", "1.5m"),
    ("crease pair", FIX / "crease_pair.step", "1m"),
    ("fuselage (generated)", FIX / "fuselage_ft.step", "5ft"),
    ("OptiWISE hull", REAL / "neumannkelvin_optiwise_hull.step", "4m"),
    ("Goteborg hull", REAL / "dealii_goteborg.step", "0.1m"),
]


def run(path, panel, tolerance) -> dict:
    out = Path(tempfile.mkdtemp(prefix="pqcad-shell-"))
    t = time.perf_counter()
    try:
        rep = panelize_files(path, out, panel_size=panel, tolerance=tolerance, face="all", log=lambda *a: None).report
    except PqcadError as e:
        rep = json.loads((out / "report.json").read_text()) if (out / "report.json").exists() else None
        if rep is None:
            shutil.rmtree(out, ignore_errors=True)
            return {"status": f"{type(e).__name__}: {str(e)[:70]}", "secs": time.perf_counter() - t}
    secs = time.perf_counter() - t
    shutil.rmtree(out, ignore_errors=True)
    sh, pl = rep["shell"], rep["planar"]
    p = rep["params"]["panel_size"]
    area = sum(f["panel_area"] for f in sh["per_face"]) / max(sum(f["face_area"] for f in sh["per_face"]), 1e-300)
    return {"status": rep["status"], "secs": secs, "used": len(sh["faces_used"]), "left": len(sh["left_out"]),
            "joins": len(sh["joins"]), "creases": len(sh["creases"]), "panels": rep["panels"]["count"],
            "rp": pl["relative_planarity"]["max"], "dist": pl["surface_distance"]["max"],
            "rel": pl["surface_distance"]["max"] / p, "area": area, "unit": rep["params"]["unit"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--tolerance", default="1%")
    a = ap.parse_args()
    print(machine())
    print("| file | faces used | left out | joins | creases | panels | max rp | max distance | / panel | "
          "panel area / faces | status | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, path, panel in CASES:
        if a.only and name not in a.only:
            continue
        if not path.exists():
            print(f"| {name} | (absent: {path}) |")
            continue
        r = run(path, panel, a.tolerance)
        if "panels" not in r:
            print(f"| {name} | | | | | | | | | | {r['status']} | {r['secs']:.0f} |")
            continue
        print(f"| {name} | {r['used']} | {r['left']} | {r['joins']} | {r['creases']} | {r['panels']} | "
              f"{100 * r['rp']:.3g} % | {r['dist']:.3g} {r['unit']} | {100 * r['rel']:.2g} % | "
              f"{r['area']:.4f} | {r['status']} | {r['secs']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
