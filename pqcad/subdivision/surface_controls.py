"""Control objects on the exact CAD geometry (the protocol of :mod:`pqcad.subdivision.controls`).

- :class:`SurfaceControl`: vertices go to their closest point on the (trimmed) design face,
  warm-started from the parameters found the last time (kept in the control's state).
- :class:`BoundaryControl`: vertices go to the closest point of the face's boundary curves.
"""
from __future__ import annotations

import math

import numpy as np

from pqcad.errors import InputError
from pqcad.subdivision.controls import PolylineControl


class SurfaceControl:
    """Project vertices onto a :class:`pqcad.cad.Surface` (thesis: surface constraint)."""

    def __init__(self, surface, range: float = math.inf, weight: float = 1.0, snap: bool = True,
                 applies_to="all"):
        self.surface, self.range, self.weight, self.snap, self.applies_to = surface, range, weight, snap, applies_to
        self.dim = 2  # priority class of pqcad.subdivision.controls: points 0 > curves 1 > surfaces 2

    def closest(self, P, state=None):
        P = np.asarray(P, float).reshape(-1, 3)
        uv0 = state if state is not None and len(state) == len(P) else None
        cp = self.surface.closest_point(P, uv0=uv0)
        return cp.points, cp.distance, cp.uv

    def normals(self, state):
        """Unit surface normals at the parameters kept in the state (from :meth:`closest`)."""
        return self.surface.normals(np.asarray(state, float))  # (N, 2) uv, or (N, 3) of a compound


class BoundaryControl:
    """Slide vertices onto the boundary curves of a face (thesis: curve constraint)."""

    def __init__(self, surface, range: float = math.inf, weight: float = 1.0, snap: bool = True,
                 applies_to="boundary"):
        self.surface, self.range, self.weight, self.snap, self.applies_to = surface, range, weight, snap, applies_to
        self.dim = 1

    def closest(self, P, state=None):
        Q, uv, d = self.surface.closest_boundary_point(np.asarray(P, float).reshape(-1, 3))
        return Q, d, uv


def control_resolver(entry: dict):
    """Build "surface" and "curve" control entries of a controls file from CAD files."""
    from pqcad.cad.curves import edge_polylines
    from pqcad.cad.faces import load_surface
    from pqcad.cad.io import read_cad

    common = {k: entry[k] for k in ("range", "weight", "snap", "applies_to") if k in entry}
    if "file" not in entry:
        raise InputError(f"a {entry.get('type')} control needs a 'file'")
    if entry["type"] == "surface":
        return SurfaceControl(load_surface(entry["file"], entry.get("face")), **common)
    if entry["type"] == "curve":
        lines = edge_polylines(read_cad(entry["file"]).shape)
        if not lines:
            raise InputError("the file holds no edge", entry["file"])
        return PolylineControl(lines, **common)
    raise InputError(f"unknown control type {entry.get('type')!r}")
