"""Step 3 on a design surface: the subdivision of a crude mesh onto the surface, its
boundary and the user's controls.
"""
from __future__ import annotations

import numpy as np

from pqcad.mesh import Mesh, corner_vertices
from pqcad.subdivision.catmull_clark import subdivide as cc
from pqcad.subdivision.controls import PointControl
from pqcad.subdivision.surface_controls import BoundaryControl, SurfaceControl


def default_controls(surface, boundary: bool = True) -> list:
    """Every vertex onto the design surface, boundary vertices onto its boundary curves."""
    out = [SurfaceControl(surface, snap=True, applies_to="all")]
    if boundary:
        out.append(BoundaryControl(surface, snap=True, applies_to="boundary"))
    return out


def onto_surface(mesh, surface=None, levels: int = 2, smooth=None, naked: str = "fixed", controls=(),
              on_surface: bool = True, on_boundary: bool = True, keep_corners: bool = True,
              callback=None) -> Mesh:
    """Step 3: constrained Catmull-Clark subdivision onto the design surface.

    By default every new vertex is pulled back onto the surface (its closest point, warm
    started from the parents' parameters) and boundary vertices onto the face's boundary
    curves; the crude mesh's corners stay where they are. User ``controls`` (points,
    curves, surfaces; :mod:`pqcad.subdivision.controls`) are applied with them after every iteration.

    Parameters
    ----------
    mesh : Mesh or (V, F)
    surface : Surface or path, optional (without it: plain constrained subdivision)
    levels, smooth, naked : as :func:`pqcad.subdivision.catmull_clark.subdivide` (``smooth`` = smoothing
        steps in the thesis's "Adv" mode)
    """
    V, F = (mesh.V, mesh.F) if isinstance(mesh, Mesh) else mesh
    V = np.asarray(V, float)
    ctrl = list(controls)
    attrs = None
    if surface is not None:
        if hasattr(surface, "closest_point"):  # a Surface, a compound or a kernel-free patch
            s = surface
        else:  # a path or a kernel face: the kernel door
            from pqcad.cad import as_surface

            s = as_surface(surface)
        base = default_controls(s, boundary=on_boundary) if on_surface else []
        ctrl = base + ctrl
        uv0 = mesh.uv if isinstance(mesh, Mesh) and mesh.uv is not None else s.closest_point(V).uv
        attrs = uv0
    corners = corner_vertices(V, F) if keep_corners else []
    if surface is not None and len(corners):
        # the corners are fixed points: higher priority than the curve and surface pulls,
        # so their round-off-level projections cannot move them either
        tiny = 1e-9 * float(np.ptp(V, axis=0).max())
        ctrl.insert(0, PointControl(V[corners], range=tiny, snap=True, unique=True))
    res = cc(V, F, levels, smooth_steps=smooth, naked=naked, controls=ctrl, attrs=attrs,
             corners=corners, callback=callback)
    uv = None
    if surface is not None and on_surface:
        uv = s.closest_point(res.V, uv0=res.attrs).uv
    return Mesh(res.V, res.F, uv, {"levels": levels, "smooth": smooth, "naked": naked,
                                   "kind": res.kind, "fixed": res.fixed})
