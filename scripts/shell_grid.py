#!/usr/bin/env python
"""A shell of ``n x m`` separate B-spline faces cut from one smooth surface (issue 26), as STEP.

Not written into fixtures/ (a few hundred faces make a big file): the scale test and
``scripts/bench_shell_scale.py`` write it into a temporary folder. Each face is its own
bicubic interpolation of the height field over its sub-rectangle
(:func:`pqcad.geometry.analytic.grid_patches`), as ``scripts/make_fixtures.py`` makes
``dome_patches``; neighbouring faces share their sides exactly. Run from the project root:

    python scripts/shell_grid.py OUT.step [PATCHES] [SURFACE]
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

from pqcad.cad import make
from pqcad.cad.io import make_compound, write_step
from pqcad.geometry import analytic

#: patches -> (n along x, m along y) on the 120 m x 24 m wave roof: patches about 2.5 : 1
SHAPES = {50: (10, 5), 100: (20, 5), 200: (20, 10), 400: (40, 10)}


def grid_shape(patches: int, surface: str = "wave_roof") -> tuple:
    """``(n, m)`` with ``n * m`` about ``patches`` (exact for :data:`SHAPES` on the wave roof),
    cells about 2.5 times as long in ``x`` as in ``y``."""
    if surface == "wave_roof" and patches in SHAPES:
        return SHAPES[patches]
    p = analytic.MONGE_FIXTURES[surface]
    w, h = p.x_range[1] - p.x_range[0], p.y_range[1] - p.y_range[0]
    m = max(1, int(round(math.sqrt(patches * h * 2.5 / w))))
    return max(1, int(round(patches / m))), m


def patch_size(n: int, m: int, surface: str = "wave_roof") -> tuple:
    """The ``(x, y)`` extent of one cell of the ``n x m`` grid (model unit)."""
    p = analytic.MONGE_FIXTURES[surface]
    return (p.x_range[1] - p.x_range[0]) / n, (p.y_range[1] - p.y_range[0]) / m


def write_grid(path, n: int, m: int, surface: str = "wave_roof", poles: tuple = (6, 6), stagger: bool = False,
               jitter: float = 0.0) -> Path:
    """Write the ``n x m`` faces of ``surface`` (a name of
    :data:`pqcad.geometry.analytic.MONGE_FIXTURES`; odd columns shifted by half a cell with
    ``stagger``, each column's cuts moved by up to ``jitter`` of a cell,
    :func:`~pqcad.geometry.analytic.grid_patches`) as one STEP compound; returns ``path``."""
    p = analytic.MONGE_FIXTURES[surface]
    faces = [make.bspline_face(q.bspline()) for q in analytic.grid_patches(p, n, m, poles, stagger, jitter)]
    path = Path(path)
    write_step(path, make_compound(faces), p.unit)
    return path


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        print(__doc__)
        return 2
    count = int(argv[1]) if len(argv) > 1 else 100
    surface = argv[2] if len(argv) > 2 else "wave_roof"
    n, m = grid_shape(count, surface)
    out = write_grid(argv[0], n, m, surface)
    a, b = patch_size(n, m, surface)
    print(f"{out}: {n} x {m} = {n * m} faces of {a:.3g} x {b:.3g} on {surface}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
