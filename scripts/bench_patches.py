#!/usr/bin/env python
"""The patch layout (issue 26) on every fixture and shipped real file, 2 levels: the
boundary-aligned cross field's singular points (by valence, and how many stand for an
umbilic), separatrices, patches, crude faces, or why it was refused; seconds (the umbilic
search included). Real files at a panel of 1/30 of the face's size.

Run from the scripts folder:  python bench_patches.py
"""
from __future__ import annotations

import time
from collections import Counter

import pqcad
from pqcad.errors import InputError
from pqcad.sketch.umbilics import find
from pqcad.topology.patches import patch_layout
from pqcad.topology.quadmesh import LayoutError

from bench_kernel import FIX, REAL, machine

CASES = [(FIX / f"{n}.step", None, p) for n, p in (
    ("court_roof", 2.0), ("ring_court_roof", 2.0), ("l_roof", 1.5), ("monkey_saddle", 1.5), ("elliptic_paraboloid", 2.0),
    ("half_ellipsoid", 2.0), ("wave_roof", 1.5), ("trimmed_freeform", 1.0), ("hyperbolic_paraboloid", 1.5))] + [
    (REAL / "hullmod_rhino_hull.igs", None, None), (REAL / "neumannkelvin_optiwise_hull.step", 3, None),
    (REAL / "bladex_blade_upper.iges", None, None), (REAL / "dealii_DTMB-5415_bulbous_bow.iges", None, None)]


def row(path, face, panel, levels=2):
    s = pqcad.load(path, face)
    panel = panel or s.size / 30.0
    t = time.perf_counter()
    us = find(s)
    try:
        V, F, uv, info = patch_layout(s, panel, levels, us)
    except (LayoutError, InputError) as e:
        return f"| {path.name}{'' if face is None else f' face {face}'} | {panel:.3g} | {len(us)} | refused: {e} |" \
               f" | | | {time.perf_counter() - t:.1f} |"
    val = Counter(x["valence"] for x in info["singularities"])
    return (f"| {path.name}{'' if face is None else f' face {face}'} | {panel:.3g} | {len(us)} | "
            f"{', '.join(f'{v}: {n}' for v, n in sorted(val.items())) or '-'} | "
            f"{sum(x['umbilic'] is not None for x in info['singularities'])} | {info['separatrices']} ({info['traced_lines']} lines) | "
            f"{info['patches']} | {len(F)} | {time.perf_counter() - t:.1f} |")


def main():
    print(machine())
    print("| surface | panel | umbilics | singular points by valence | standing for an umbilic | separatrices | "
          "patches | crude faces | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for path, face, panel in CASES:
        print(row(path, face, panel), flush=True)


if __name__ == "__main__":
    main()
