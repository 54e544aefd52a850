#!/usr/bin/env python
"""Grid, auto and the patch layout (issues 10, 26): ``pqcad panelize`` on each surface.

One row per surface and layout: crude faces, the layout that ran, panels written, quads
split into triangle pairs (step 4's last resort, ``--split-quads``), panels rejected, max rp, max distance of the planar mesh to the surface (absolute and over the
panel size), ``panel * max |k|`` (above ~1 a panel spans more than a radian of the
tightest bend: no quad layout keeps it planar near the surface there), status and seconds. Where
auto runs at fewer subdivision levels (a narrow face), a third row runs the grid at those
levels: the same panels. Fixtures at the sizes of the tests, real files at a panel
of 1/30 of the face's size. Run from the project root:

    python scripts/bench_layouts.py [--only NAME ...] [--tolerance 1%] [--divide 30]

Jobs run one at a time, in this process.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_kernel import FIX, REAL, machine  # noqa: E402

from pqcad.errors import PqcadError  # noqa: E402
from pqcad.pipeline import panelize_files  # noqa: E402

DIVIDE = 30.0  # real files: panel = face size / DIVIDE (--divide)
#: (name, path, face, panel size or None for 1/DIVIDE of the face's size)
CASES = [
    ("court roof", FIX / "court_roof.step", None, "2m"),
    ("ring court roof", FIX / "ring_court_roof.step", None, "2m"),
    ("L roof", FIX / "l_roof.step", None, "1.5m"),
    ("dome with a pole", FIX / "dome_pole.step", None, "1.5m"),
    ("wave roof", FIX / "wave_roof.step", None, "1.5m"),
    ("half-ellipsoid", FIX / "half_ellipsoid.step", None, "2m"),
    ("monkey saddle", FIX / "monkey_saddle.step", None, "0.6m"),
    ("monkey saddle 1.5 m", FIX / "monkey_saddle.step", None, "1.5m"),
    ("hypar", FIX / "hyperbolic_paraboloid.step", None, "1.5m"),
    ("off-centre star", None, None, "0.6m"),  # written on the fly: :func:`off_centre_star`
    ("trimmed freeform", FIX / "trimmed_freeform.step", None, "1m"),
    ("trimmed freeform 1.5 m", FIX / "trimmed_freeform.step", None, "1.5m"),
    ("hullmod hull", REAL / "hullmod_rhino_hull.igs", None, None),
    ("OptiWISE face 3", REAL / "neumannkelvin_optiwise_hull.step", 3, None),
    ("BladeX blade", REAL / "bladex_blade_upper.iges", None, None),
    ("Wigley hull", REAL / "dealii_wigley.step", None, None),
]


def off_centre_star() -> Path:
    """The monkey saddle plus ``x^2 / 60 + x y / 100`` on ``[-10, 12] x [-9, 11]`` (a STEP in a
    temporary folder): its star sits off the centre near ``(-1.1, 0.67)``, the separatrices
    bend, no symmetry (as in tests/test_star.py)."""
    from pqcad.cad import make
    from pqcad.cad.io import write_step
    from pqcad.geometry import analytic

    p = analytic.MongePatch("off_centre_star", (-10.0, 12.0), (-9.0, 11.0), degree=3,
                            **analytic._poly({(3, 0): 1 / 400, (1, 2): -3 / 400, (2, 0): 1 / 60, (1, 1): 1 / 100}))
    path = Path(tempfile.mkdtemp(prefix="pqcad-star-")) / "off_centre_star.step"
    write_step(path, make.bspline_face(p.bspline()), "m")
    return path


def curvature_reach(s, panel):
    """``panel * max |k|`` over the face (sampled): a panel much wider than the smallest radius
    of curvature (``> ~1``) cannot stay planar near the surface, whatever its layout."""
    u0, u1, v0, v1 = s.bounds
    U, W = np.meshgrid(np.linspace(u0, u1, 61)[1:-1], np.linspace(v0, v1, 61)[1:-1], indexing="ij")
    uv = np.column_stack([U.ravel(), W.ravel()])
    c = s.curvature(uv[s.contains(uv)])
    return float(panel * np.nanmax(np.maximum(np.abs(c.k1), np.abs(c.k2))))


def run(path, face, panel, layout, tolerance, levels=2):
    from pqcad.cad import load_surface

    s = load_surface(path, face)
    panel = panel or repr(s.size / DIVIDE)
    out = Path(tempfile.mkdtemp(prefix="pqcad-lay-"))
    t = time.perf_counter()
    try:
        rep = panelize_files(path, out, panel_size=panel, tolerance=tolerance, layout=layout, face=face,
                             levels=levels, log=lambda *a: None).report
        status = rep["status"]
    except PqcadError as e:
        rep, status = None, f"{type(e).__name__}: {str(e)[:60]}"
        import json

        if (out / "report.json").exists():
            rep = json.loads((out / "report.json").read_text())
    secs = time.perf_counter() - t
    shutil.rmtree(out, ignore_errors=True)
    from pqcad.units import parse_length

    p = parse_length(panel, s.unit)
    if rep is None:
        return dict(unit=s.unit, panel=p, status=status, secs=secs, reach=curvature_reach(s, p))
    pl = rep.get("planar", {})
    dist = pl.get("surface_distance", {}).get("max")
    return dict(unit=s.unit, panel=p, status=status, secs=secs, crude=rep["crude"]["n_faces"],
                ran=rep["crude"].get("layout", {}).get("ran", layout), panels=rep["panels"]["count"],
                levels=rep["crude"].get("layout", {}).get("levels", levels),
                rejects=rep.get("rejects", {}).get("count", 0),
                split=rep.get("planarize", {}).get("split", {}).get("quads", 0),
                rp=pl.get("relative_planarity", {}).get("max"), dist=dist,
                rel=None if dist is None else dist / p, reach=curvature_reach(s, p))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="case names (substring) to run")
    ap.add_argument("--tolerance", default="1%")
    ap.add_argument("--divide", type=float, default=30.0, help="real files: panel = face size / this")
    args = ap.parse_args()
    global DIVIDE
    DIVIDE = args.divide
    print(machine())
    print("| surface | layout | ran | crude faces | panels | split quads | rejects | max rp | max distance | / panel | "
          "panel max|k| | status | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, path, face, panel in CASES:
        if args.only and not any(o.lower() in name.lower() for o in args.only):
            continue
        path = off_centre_star() if path is None else path
        if not path.exists():
            print(f"| {name} | - | {path} absent |")
            continue
        jobs = [("grid", 2), ("auto", 2), ("patches", 2)]
        while jobs:
            layout, lev = jobs.pop(0)
            r = run(path, face, panel, layout, args.tolerance, lev)
            if layout == "auto" and r.get("levels", 2) != 2:  # a narrow face: the grid at auto's levels too
                jobs.append(("grid", int(r["levels"])))
            if lev != 2:
                layout = f"grid --levels {lev}"
            f = lambda k, fmt: (fmt.format(r[k]) if r.get(k) is not None else "-")  # noqa: E731
            print(f"| {name} | {layout} | {r.get('ran', '-')} | {f('crude', '{}')} | {f('panels', '{}')} | {f('split', '{}')} | "
                  f"{f('rejects', '{}')} | {100 * r['rp']:.3g} % | {r['dist']:.3g} {r['unit']} | "
                  f"{100 * r['rel']:.2g} % | {r['reach']:.2g} | {r['status']} | {r['secs']:.0f} |" if r.get("rp") is not None else
                  f"| {name} | {layout} | - | - | - | - | - | - | - | - | {r['reach']:.2g} | {r['status']} | {r['secs']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
