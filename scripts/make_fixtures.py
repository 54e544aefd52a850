#!/usr/bin/env python
"""Write pqcad's bundled fixture surfaces (STEP and IGES) into fixtures/.

Every surface is defined analytically in :mod:`pqcad.geometry.analytic` (closed-form curvature for
the tests). Run from the project root:  python scripts/make_fixtures.py [OUTDIR]
"""
from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from pqcad.geometry import analytic
from pqcad.cad import make
from pqcad.cad.io import make_compound, write_iges, write_step
from pqcad.cad.surface import _bspline_data


def half_ellipsoid_face():
    a, b, c = analytic.ELLIPSOID_AXES
    # unit sphere with its axis along y, so the parametrisation poles sit on the rim (left out)
    sph = make.sphere(1.0, axis=(0, 1, 0), xdir=(1, 0, 0))
    cap = analytic.ELLIPSOID_CAP
    unit_bs = make.to_rational_bspline(sph, np.pi, 2 * np.pi, -np.pi / 2 + cap, np.pi / 2 - cap)
    data = _bspline_data(unit_bs)
    data = replace(data, poles=data.poles * np.array([a, b, c]))  # affine map: exact for NURBS
    return make.bspline_face(data)


def torus_face():
    t = analytic.TORUS
    tor = make.torus(t["major"], t["minor"])
    return make.face_from_geom(make.to_rational_bspline(tor, *t["u"], *t["v"]))


def build_all():
    """name -> (face, unit, description)."""
    out = {}
    for name in ("elliptic_paraboloid", "hyperbolic_paraboloid", "monkey_saddle", "wave_roof"):
        p = analytic.MONGE_FIXTURES[name]
        out[name] = (make.bspline_face(p.bspline()), p.unit, p.description)
    p = analytic.FREEFORM
    geom = make.geom_bspline(p.bspline())
    out[p.name] = (make.trimmed_face(geom, analytic.freeform_loops()), p.unit, p.description)
    p = analytic.COURT_ROOF
    geom = make.geom_bspline(p.bspline())
    out[p.name] = (make.trimmed_face(geom, analytic.court_loops()[1:], natural_outer=True), p.unit, p.description)
    r = analytic.COURT_BIG_HOLE
    p = analytic.L_ROOF
    out[p.name] = (make.polygon_face(make.geom_bspline(p.bspline()), analytic.L_ROOF_PLAN), p.unit, p.description)
    p = analytic.RING_COURT
    out[p.name] = (make.trimmed_face(make.geom_bspline(p.bspline()), analytic.court_loops(96, r)[1:],
                                     natural_outer=True), p.unit, p.description)
    a, b, c = analytic.ELLIPSOID_AXES
    out["half_ellipsoid"] = (half_ellipsoid_face(), "m",
                             f"upper half (z >= 0) of the ellipsoid x^2/{a:g}^2 + y^2/{b:g}^2 + z^2/{c:g}^2 = 1 "
                             f"(exact rational B-spline), without caps of {analytic.ELLIPSOID_CAP} rad "
                             "latitude around the y axis; two lemon umbilics at (+-24.40, 0, 6.98) m")
    out["dome_pole"] = (make.stretched_sphere_face(analytic.DOME_AXES, 0.0, np.pi / 2), "m",
                        "the upper half (z >= 0) of the ellipsoid x^2/10^2 + y^2/7^2 + z^2/5^2 = 1 (20 m x 14 m x 5 m) "
                        "on a periodic rational B-spline surface (seam at y = 0, x > 0) with a pole at its top; two "
                        "lemon umbilics near (+-8.25, 0, 2.83) m")
    t = analytic.TORUS
    out["torus_patch"] = (torus_face(), t["unit"],
                          f"torus R = {t['major']:g} mm, r = {t['minor']:g} mm, ring angle 0..90 deg, tube angle "
                          "-135..135 deg (outer equator synclastic, inner part anticlastic); exact rational B-spline")
    return out


def _affine(data, M, shift=(0.0, 0.0, 0.0)):
    """The B-spline under ``x -> M x + shift`` (exact: poles map, weights stay)."""
    return replace(data, poles=data.poles @ np.asarray(M, float).T + np.asarray(shift, float))


def build_shells():
    """Several faces in one file (issue: whole shells): name -> (faces, unit, description)."""
    out = {}
    P = analytic.ELLIPTIC_PARABOLOID
    faces = [make.bspline_face(replace(P, x_range=xr, y_range=yr).bspline())
             for xr in ((-15.0, 5.0), (5.0, 15.0)) for yr in ((-12.0, 0.0), (0.0, 12.0))]
    out["dome_patches"] = (faces, "m", "the elliptic paraboloid dome split by its designer into 2 x 2 patches "
                           "(x = 5, y = 0): four faces, tangent-continuous joins, no shell")
    faces = [make.bspline_face(replace(P, x_range=xr, y_range=yr).bspline())
             for xr, yr in (((-15.0, 5.0), (-12.0, 12.0)), ((5.0, 15.0), (-12.0, 3.0)), ((5.0, 15.0), (3.0, 12.0)))]
    out["dome_t_patches"] = (faces, "m", "the elliptic paraboloid dome in three patches: x < 5 whole, x > 5 split at "
                             "y = 3, so the big patch's side x = 5 meets two faces (a T-junction at (5, 3))")
    A = analytic.MongePatch("crease_a", (0.0, 10.0), (0.0, 10.0), degree=2,
                            **analytic._poly({(0, 1): 0.12, (0, 2): -0.012, (2, 0): 0.005})).bspline()
    c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
    B = _affine(A, [[-c, 0, 0], [0, 1, 0], [s, 0, 1]])  # x -> -x cos 30, z -> z + x sin 30: the edge x = 0 kept
    out["crease_pair"] = ([make.bspline_face(A), make.bspline_face(B)], "m",
                          "two 10 m x 10 m anticlastic faces (z = 0.012 y (10 - y) + 0.005 x^2 and its image folded by 30 deg) sharing "
                          "the curved edge x = 0: a 30 deg crease")
    D = _affine(A, [[1, 0, 0], [0, 1e-9, 0], [0, 0, 0]], (0.0, 10.0, 0.0))  # squashed onto a segment
    out["crease_pair_degenerate"] = ([make.bspline_face(A), make.bspline_face(B), make.bspline_face(D)], "m",
                                     "the crease pair and a third face squashed onto a 10 m segment (zero area)")
    out["fuselage_ft"] = (fuselage_faces(), "ft", FUSELAGE_DESCRIPTION)
    return out


#: the fuselage's semi-axes (ft): a prolate spheroid 120 ft long, 20 ft across
FUSELAGE_AXES = (60.0, 10.0, 10.0)
FUSELAGE_DESCRIPTION = ("a prolate spheroid x^2/60^2 + (y^2 + z^2)/10^2 = 1 in feet (120 ft x 20 ft x 20 ft) cut into "
                        "8 faces (4 quarters round the x axis, nose and tail halves), exact rational B-splines, no "
                        "shell: the faces meet along 12 edges and the nose and tail are poles (tip radius 1.67 ft)")


def fuselage_faces():
    """The 8 faces of :data:`FUSELAGE_AXES`'s spheroid: the unit sphere about x, quarters in longitude
    and halves in latitude (poles at the tips), each scaled by the semi-axes (exact for NURBS)."""
    sph = make.sphere(1.0, axis=(1, 0, 0), xdir=(0, 1, 0))
    a, b, c = FUSELAGE_AXES
    faces = []
    for lat in ((-np.pi / 2, 0.0), (0.0, np.pi / 2)):
        for k in range(4):
            bs = make.to_rational_bspline(sph, k * np.pi / 2, (k + 1) * np.pi / 2, *lat)
            faces.append(make.bspline_face(_affine(_bspline_data(bs), np.diag([a, b, c]))))
    return faces


def main(outdir="fixtures"):
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    index = {}
    for name, (face, unit, desc) in build_all().items():
        write_step(outdir / f"{name}.step", face, unit)
        write_iges(outdir / f"{name}.iges", face, unit)
        index[name] = {"unit": unit, "description": desc, "files": [f"{name}.step", f"{name}.iges"]}
        print(f"{name:24s} {unit:3s} {desc[:70]}")
    for name, (faces, unit, desc) in build_shells().items():
        write_step(outdir / f"{name}.step", make_compound(faces), unit)
        index[name] = {"unit": unit, "description": desc, "files": [f"{name}.step"]}
        print(f"{name:24s} {unit:3s} {desc[:70]}")
    (outdir / "fixtures.json").write_text(json.dumps(index, indent=2) + "\n")


if __name__ == "__main__":
    main(*sys.argv[1:])
