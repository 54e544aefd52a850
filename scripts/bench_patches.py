#!/usr/bin/env python
"""The patch layout's pieces on every fixture and shipped real file (issue 26): cross-field
singular points (by valence, and how many stand for an umbilic), separatrices, the patches
their motorcycle graph cuts the face into, how many of those are four-sided, and seconds.

Run from the project root:  python scripts/bench_patches.py [PANEL_FRACTION]
(the smoothing length of the field is the face's size times PANEL_FRACTION, default 1/30;
the trace step a quarter of it).
"""
from __future__ import annotations

import sys
import time
from collections import Counter

import pqcad
from pqcad.sketch.umbilics import find
from pqcad.topology import separatrices as sp
from pqcad.topology import singularities as sg

from bench_kernel import FIX, REAL, machine

CASES = [(FIX / f"{n}.step", None) for n in ("monkey_saddle", "elliptic_paraboloid", "half_ellipsoid", "court_roof",
                                              "wave_roof", "trimmed_freeform", "hyperbolic_paraboloid")] + [
    (REAL / "hullmod_rhino_hull.igs", None), (REAL / "neumannkelvin_optiwise_hull.step", 3),
    (REAL / "bladex_blade_upper.iges", None), (REAL / "dealii_DTMB-5415_bulbous_bow.iges", None)]


def row(path, face, frac):
    s = pqcad.load(path, face)
    t = time.perf_counter()
    us = find(s)
    length = s.size * frac
    g, psi, _ = sg.face_cross_field(s, length)
    S = sg.find_singularities(s, g, psi, us)
    lines = sp.motorcycle_graph(s, sp.FieldSampler(g, psi), S, 0.25 * length, 2 * s.size)
    patches = sp.patch_cycles(sp.graph_edges(s, lines))
    four = sum(len(sp.patch_corners(s, c, 0.5 * length)) == 4 for c in patches)
    val = Counter(x.valence for x in S)
    return (f"| {path.name}{'' if face is None else f' face {face}'} | {len(us)} | "
            f"{', '.join(f'{v}: {n}' for v, n in sorted(val.items())) or '-'} | "
            f"{sum(x.umbilic is not None for x in S)} | {len(lines)} | {len(patches)} | {four} | "
            f"{time.perf_counter() - t:.1f} |")


def main(frac=1 / 30):
    print(machine())
    print("| surface | umbilics | singular points by valence | standing for an umbilic | separatrices | patches "
          "| four-sided | s |")
    print("|---|---|---|---|---|---|---|---|")
    for path, face in CASES:
        print(row(path, face, frac), flush=True)


if __name__ == "__main__":
    main(*(float(eval(a)) for a in sys.argv[1:]))
