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

Jobs run one at a time, in this process. The last lines say, for ``--layout patches`` and
for ``auto``, on which surfaces each ended worse than the grid (:func:`worse_than`). Besides
the fixtures and the real files, three surfaces of the issue's classes are written on the fly
(:func:`class_surface`: a C-shaped roof, a courtyard round a hole three quarters of its short
side across, an egg crate of 12 umbilics).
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
    ("C roof", None, None, "1.5m"),  # written on the fly: :func:`class_surface`
    ("wide courtyard", None, None, "2m"),
    ("egg crate", None, None, "1.5m"),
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


def _sum_of(parts, k):
    """``(f, fx, fy, fxx, fxy, fyy)`` of a sum of height fields, each a dict of those keys."""
    return lambda x, y: sum(q[k](x, y) for q in parts)


def _bumps(centres, h, s2):
    """Gaussian bumps ``h exp(-r^2 / s2)`` at ``centres`` with their derivatives."""
    def e(x, y, c):
        return h * np.exp(-((x - c[0]) ** 2 + (y - c[1]) ** 2) / s2)

    def d2(x, y, c, kl):
        dx, dy = x - c[0], y - c[1]
        a, b = {"xx": (dx, dx), "yy": (dy, dy), "xy": (dx, dy)}[kl]
        return (4 * a * b / s2 ** 2 - (2 / s2 if kl != "xy" else 0.0)) * e(x, y, c)

    return dict(f=lambda x, y: sum(e(x, y, c) for c in centres),
                fx=lambda x, y: sum(-2 * (x - c[0]) / s2 * e(x, y, c) for c in centres),
                fy=lambda x, y: sum(-2 * (y - c[1]) / s2 * e(x, y, c) for c in centres),
                fxx=lambda x, y: sum(d2(x, y, c, "xx") for c in centres),
                fxy=lambda x, y: sum(d2(x, y, c, "xy") for c in centres),
                fyy=lambda x, y: sum(d2(x, y, c, "yy") for c in centres))


def _waves(h, a, b, lift=0.0):
    """``lift + h sin(x / a) sin(y / b)`` with its derivatives."""
    return dict(f=lambda x, y: lift + h * np.sin(x / a) * np.sin(y / b),
                fx=lambda x, y: h / a * np.cos(x / a) * np.sin(y / b),
                fy=lambda x, y: h / b * np.sin(x / a) * np.cos(y / b),
                fxx=lambda x, y: -h / a ** 2 * np.sin(x / a) * np.sin(y / b),
                fxy=lambda x, y: h / (a * b) * np.cos(x / a) * np.cos(y / b),
                fyy=lambda x, y: -h / b ** 2 * np.sin(x / a) * np.sin(y / b))


def class_surface(name) -> Path:
    """Surfaces of the classes issue 26 names, other than the fixtures, written as STEP into a
    temporary folder (the layouts are built for the class, not for the fixtures):

    * ``C roof``: 72 m x 120 m less the bay ``x > 24, 24 < y < 96`` (24 m legs, two reflex
      corners), waves ``1.5 sin(pi x / 18) sin(pi y / 18)`` and domes at both outer corners
      (about 21 umbilics, stars, monstars and lemons);
    * ``wide courtyard``: 80 m x 64 m sagging to its edges round a hole 48 m across (three
      quarters of the short side), curvature lines circling it, symmetric;
    * ``egg crate``: 60 m x 48 m of ``1.2 sin(x / 6) sin(y / 7)`` on a shallow barrel (12
      umbilics: stars, monstars, a lemon), a convex plan.
    """
    from pqcad.cad import make
    from pqcad.cad.io import write_step
    from pqcad.geometry import analytic

    path = Path(tempfile.mkdtemp(prefix="pqcad-class-")) / (name.replace(" ", "_") + ".step")
    if name == "C roof":
        a = 18.0 / np.pi
        parts = [_waves(1.5, a, a, 6.0), _bumps([(12.0, 12.0), (12.0, 108.0)], 3.0, 150.0)]
        p = analytic.MongePatch("c_roof", (0.0, 72.0), (0.0, 120.0), degree=3, poles=(37, 61), description=name,
                                **{k: _sum_of(parts, k) for k in ("f", "fx", "fy", "fxx", "fxy", "fyy")})
        plan = np.array([[0, 0], [72, 0], [72, 24], [24, 24], [24, 96], [72, 96], [72, 120], [0, 120]], float)
        face = make.polygon_face(make.geom_bspline(p.bspline()), plan / [72.0, 120.0])
    elif name == "wide courtyard":
        A, B, R = 40.0, 32.0, 24.0
        p = analytic.MongePatch("wide_court", (-A, A), (-B, B), degree=3, poles=(25, 21), description=name,
                                **analytic._poly({(0, 0): 12.0, (2, 0): -1 / 300 - 1.0 / A ** 2,
                                                  (0, 2): -1 / 300 - 1.5 / B ** 2, (2, 2): -1.5 / (A * A * B * B)}))
        t = np.linspace(0, 2 * np.pi, 72, endpoint=False)
        hole = np.column_stack([0.5 + R / (2 * A) * np.cos(-t), 0.5 + R / (2 * B) * np.sin(-t)])
        face = make.trimmed_face(make.geom_bspline(p.bspline()), [hole], natural_outer=True)
    elif name == "egg crate":
        barrel = analytic._poly({(0, 0): 8.6, (1, 0): -0.24, (2, 0): 0.004})  # 5 + 0.004 (x - 30)^2
        parts = [_waves(1.2, 6.0, 7.0), barrel]
        p = analytic.MongePatch("egg_crate", (0.0, 60.0), (0.0, 48.0), degree=3, poles=(41, 33), description=name,
                                **{k: _sum_of(parts, k) for k in ("f", "fx", "fy", "fxx", "fxy", "fyy")})
        face = make.bspline_face(p.bspline())
    else:
        raise KeyError(name)
    write_step(path, face, "m")
    return path


def curvature_reach(s, panel):
    """``panel * max |k|`` over the face (sampled): a panel much wider than the smallest radius
    of curvature (``> ~1``) cannot stay planar near the surface, whatever its layout."""
    u0, u1, v0, v1 = s.bounds
    U, W = np.meshgrid(np.linspace(u0, u1, 61)[1:-1], np.linspace(v0, v1, 61)[1:-1], indexing="ij")
    uv = np.column_stack([U.ravel(), W.ravel()])
    c = s.curvature(uv[s.contains(uv)])
    return float(panel * np.nanmax(np.maximum(np.abs(c.k1), np.abs(c.k2))))


def asymptotic_share(s, panel, tolerance) -> float:
    """The share of the face's outline along asymptotic directions at this panel size
    (:func:`pqcad.sketch.asymptotic.asymptotic_boundary`): a quad row along it leaves the
    surface or splits, whatever the layout."""
    from pqcad.sketch.asymptotic import asymptotic_boundary, relative_target
    from pqcad.units import Tolerance

    t = Tolerance.parse(tolerance)
    return asymptotic_boundary(s, panel, relative_target(t.kind, t.value(s.unit), panel)).share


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
    asym = asymptotic_share(s, p, tolerance)
    if rep is None:
        return dict(unit=s.unit, panel=p, status=status, secs=secs, reach=curvature_reach(s, p), asym=asym)
    pl = rep.get("planar", {})
    dist = pl.get("surface_distance", {}).get("max")
    return dict(unit=s.unit, panel=p, status=status, secs=secs, crude=rep["crude"]["n_faces"],
                ran=rep["crude"].get("layout", {}).get("ran", layout), panels=rep["panels"]["count"],
                levels=rep["crude"].get("layout", {}).get("levels", levels),
                rejects=rep.get("rejects", {}).get("count", 0),
                split=rep.get("planarize", {}).get("split", {}).get("quads", 0),
                rp=pl.get("relative_planarity", {}).get("max"), dist=dist,
                rel=None if dist is None else dist / p, reach=curvature_reach(s, p), asym=asym)


def worse_than(r, g) -> bool:
    """Whether the run ``r`` ended worse than the grid's ``g`` on the same surface: the grid
    reached the target and ``r`` did not; or both did and ``r`` split more quads; or neither
    did and ``r`` stopped less flat (max rp). Rows without figures are worse when the grid has
    them."""
    if r.get("rp") is None or g.get("rp") is None:
        return r.get("rp") is None and g.get("rp") is not None
    ok_r, ok_g = r["status"] == "ok", g["status"] == "ok"
    if ok_r != ok_g:
        return ok_g
    if ok_r:
        return r.get("split", 0) > g.get("split", 0)
    return r["rp"] > g["rp"] * (1 + 1e-9)


def _row(name, layout, r) -> str:
    f = lambda k, fmt: (fmt.format(r[k]) if r.get(k) is not None else "-")  # noqa: E731
    if r.get("rp") is None:
        return (f"| {name} | {layout} | - | - | - | - | - | - | - | - | {r['reach']:.2g} | {100 * r['asym']:.0f} % | "
                f"{r['status']} | {r['secs']:.0f} |")
    return (f"| {name} | {layout} | {r.get('ran', '-')} | {f('crude', '{}')} | {f('panels', '{}')} | {f('split', '{}')} | "
            f"{f('rejects', '{}')} | {100 * r['rp']:.3g} % | {r['dist']:.3g} {r['unit']} | "
            f"{100 * r['rel']:.2g} % | {r['reach']:.2g} | {100 * r['asym']:.0f} % | {r['status']} | {r['secs']:.0f} |")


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
          "panel max|k| | asymptotic boundary | status | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    verdict = {"patches": [], "auto": []}  # the surfaces where each ended worse than the grid
    for name, path, face, panel in CASES:
        if args.only and not any(o.lower() in name.lower() for o in args.only):
            continue
        if path is None:
            path = off_centre_star() if name == "off-centre star" else class_surface(name)
        if not path.exists():
            print(f"| {name} | - | {path} absent |")
            continue
        jobs = [("grid", 2), ("auto", 2), ("patches", 2)]
        got = {}
        while jobs:
            layout, lev = jobs.pop(0)
            r = run(path, face, panel, layout, args.tolerance, lev)
            if layout == "auto" and r.get("levels", 2) != 2:  # a narrow face: the grid at auto's levels too
                jobs.append(("grid", int(r["levels"])))
            if lev != 2:
                layout = f"grid --levels {lev}"
            got[layout] = r
            print(_row(name, layout, r), flush=True)
        for lay in verdict:
            if worse_than(got[lay], got["grid"]):
                verdict[lay].append(name)
    for lay, names in verdict.items():
        print(f"{lay} never worse than the grid (its status, then split quads, then max rp): "
              + ("yes" if not names else "no, worse on " + ", ".join(names)))


if __name__ == "__main__":
    main()
