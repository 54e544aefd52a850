"""The four steps as Python functions, with the CLI's parameter names.

>>> import pqcad
>>> s = pqcad.load("fixtures/wave_roof.step")
>>> sketch = pqcad.lpc(s, spacing=3.0)
>>> crude = pqcad.topology(s, panel_size=1.5, levels=2, layout="lpc")
>>> mesh = pqcad.subdivide(crude, s, levels=2)

Each step also works alone from the command line (``pqcad lpc``, ``pqcad topology``,
``pqcad subdivide``, ...). These functions compose the numeric core with the exact surface
(the control objects of :mod:`pqcad.cad.controls`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError


@dataclass
class Mesh:
    """A mesh on a design surface: vertices, faces (padded with -1) and surface parameters."""

    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray | None = None
    info: dict | None = None


def _surface(surface, face=None):
    if isinstance(surface, (str, bytes)) or hasattr(surface, "__fspath__"):
        from .cad import load_surface

        return load_surface(surface, face)
    if hasattr(surface, "closest_point"):
        return surface
    from .cad import Surface

    return Surface(surface)  # a cadquery Face / Workplane or an OCP TopoDS_Face


def lpc(surface, **kw):
    """Step 1: the LPC sketch (:func:`pqcad.lpc.sketch`); ``surface`` may be a path."""
    from .lpc import sketch

    return sketch(_surface(surface), **kw)


def topology(surface, panel_size: float, levels: int, layout: str = "auto", umbilics="auto",
             lines=None) -> Mesh:
    """Step 2: an automatic crude mesh for ``panel_size`` after ``levels`` subdivisions.

    Parameters
    ----------
    layout : "auto" (curvature-aligned lattice, :func:`pqcad.topology.aligned_layout`,
        falling back to the grid where it cannot be made valid, saying why in ``info``),
        "grid" (iso-parametric, :func:`pqcad.topology.grid_layout`) or "lpc" (crossings of
        traced curvature lines, :func:`pqcad.topology.lpc_layout`)
    umbilics : "auto", a list of :class:`pqcad.umbilics.Umbilic`, or None (lpc layout)
    lines : optional evenly spaced curvature lines (spacing = the crude edge) to reuse
    """
    from . import topology as topo
    from .topology.quadmesh import LayoutError

    s = _surface(surface)
    info = {"layout": layout, "panel_size": panel_size, "levels": levels,
            "crude_edge": topo.crude_edge_length(panel_size, levels)}
    if layout in ("auto", "grid"):
        return _lattice_topology(s, panel_size, levels, layout, info)
    if layout == "lpc":
        if isinstance(umbilics, str) and umbilics == "auto":
            from .umbilics import find

            umbilics = find(s)
        V, F, uv = topo.lpc_layout(s, panel_size, levels, umbilics=umbilics, lines=lines)
        info.update(ran="lpc", why="traced-network layout asked for")
    else:
        raise InputError(f"unknown layout {layout!r} (auto, grid or lpc)")
    return Mesh(V, F, uv, info)


def _plain_grid_valid(s) -> bool:
    """An untrimmed face without collapsed edges: its iso-parametric grid is valid as it is."""
    from .topology import has_collapsed_edge

    return not s.trimmed and not has_collapsed_edge(s)


def _cells_ok(V, F, L, min_angle_deg=20.0, min_edge=0.3) -> bool:
    """Every quad of ``F (m, 4)``: corner angles >= ``min_angle_deg``, edges >= ``min_edge * L``."""
    P = V[F]
    e = np.roll(P, -1, axis=1) - P
    ln = np.linalg.norm(e, axis=2)
    cosang = np.einsum("mki,mki->mk", -np.roll(e, 1, axis=1), e) / np.maximum(np.roll(ln, 1, axis=1) * ln, 1e-300)
    return bool(np.degrees(np.arccos(np.clip(cosang, -1, 1))).min() >= min_angle_deg and ln.min() >= min_edge * L)


def _lattice_topology(s, panel_size, levels, layout, info) -> Mesh:
    """The auto / grid layouts.

    ``auto`` tries the curvature-aligned lattice at ``levels``, then (a face too narrow for
    the crude edge) one level finer and so on down to one level (the ring's triangles and
    pentagons become quads at the first subdivision), with one subdivision level less each
    time (``info["levels"]``); then the grid. The grid is the plain iso-parametric grid on an
    untrimmed face without collapsed edges, else the lattice with a boundary ring (at fewer
    levels where the face is too narrow), else the plain grid.
    """
    from . import topology as topo
    from .topology.quadmesh import LayoutError

    reasons = []

    def done(V, F, uv, lev, ran, extra=None):
        info.update(extra or {}, levels=lev, crude_edge=topo.crude_edge_length(panel_size, lev), ran=ran,
                    why="; ".join(reasons + [f"{ran} layout at {lev} level(s)"]))
        return Mesh(V, F, uv, info)

    # a lattice's boundary ring has triangles and pentagons: quads only after one subdivision
    lowest = min(1, levels)
    if layout == "auto":
        for lev in range(levels, lowest - 1, -1):
            try:
                V, F, uv, extra = topo.aligned_layout(s, panel_size, lev)
                return done(V, F, uv, lev, "curvature-aligned", extra)
            except LayoutError as e:
                reasons.append(f"curvature-aligned at {lev} level(s): {e}")
                if e.final:
                    break
    if _plain_grid_valid(s):
        V, F, uv = topo.iso_grid_layout(s, panel_size, levels)
        if _cells_ok(V, F, topo.crude_edge_length(panel_size, levels)):
            return done(V, F, uv, levels, "grid")
        reasons.append("the plain iso-grid has slivers")
    for lev in range(levels, lowest - 1, -1):
        try:
            return done(*topo.grid_layout(s, panel_size, lev), lev, "grid")
        except LayoutError as e:
            reasons.append(f"grid at {lev} level(s): {e}")
    if s.trimmed or topo.has_collapsed_edge(s):
        # still simple polygons (no bow-tie after subdivision), some thin or many-sided ring cells
        from .topology.quadmesh import RingOptions

        relaxed = RingOptions(min_angle_deg=5.0, min_edge=0.05, max_sides=16,
                              box_fit=not topo.has_collapsed_edge(s))
        for lev in range(levels, lowest - 1, -1):
            try:
                return done(*topo.grid_layout(s, panel_size, lev, relaxed), lev, "grid (relaxed ring)")
            except LayoutError as e:
                reasons.append(f"relaxed grid at {lev} level(s): {e}")
    return done(*topo.iso_grid_layout(s, panel_size, levels), levels, "iso-grid")


def auto_topology(surface, panel_size: float, levels: int, callback=None):
    """``--layout auto``: the curvature-aligned layout against the grid, judged after subdivision.

    Both crude meshes are valid by construction; each is subdivided onto the surface and the
    one whose subdivided mesh is flatter (no quad with rp above 1/3, then the 95th
    percentile of the thesis's rp, then the max) is kept: following the curvature lines is the point, and where a lattice cannot follow
    them well (lemons and stars bend it, a narrow face leaves it one level coarse) the grid
    may be the better start. ``info["compared"]`` holds both figures.

    Returns
    -------
    crude : Mesh, mesh : Mesh (the kept crude mesh and its subdivision)
    """
    from .metrics import relative_planarity

    s = _surface(surface)
    cands = [topology(s, panel_size, levels, layout="auto")]
    if cands[0].info.get("ran") == "curvature-aligned":
        cands.append(topology(s, panel_size, levels, layout="grid"))
    scored = []
    for c in cands:
        m = subdivide(c, s, levels=int(c.info.get("levels", levels)), callback=callback)
        rp = relative_planarity(m.V, m.F)
        rp = rp[np.isfinite(rp)]
        scored.append((float(np.percentile(rp, 95)) if len(rp) else 0.0, float(rp.max()) if len(rp) else 0.0, c, m))
    # a quad bent by a third of its diagonal is broken (folded at subdivision): never prefer it
    best = min(scored, key=lambda r: (r[1] > 1 / 3, round(r[0], 6), r[1]))
    crude, mesh = best[2], best[3]
    compared = [{"ran": c.info.get("ran"), "levels": int(c.info.get("levels", levels)), "crude_faces": int(len(c.F)),
                 "p95_rp_subdivided": p95, "max_rp_subdivided": mx} for p95, mx, c, _ in scored]
    crude.info["compared"] = compared
    if len(scored) > 1:
        crude.info["why"] = (crude.info.get("why", "") + f"; kept for its flatter subdivision (rp p95 "
                             f"{100 * best[0]:.3g} % against {100 * max(r[0] for r in scored if r is not best):.3g} %)")
    return crude, mesh


def default_controls(surface, boundary: bool = True) -> list:
    """Every vertex onto the design surface, boundary vertices onto its boundary curves."""
    from .cad.controls import BoundaryControl, SurfaceControl

    out = [SurfaceControl(surface, snap=True, applies_to="all")]
    if boundary:
        out.append(BoundaryControl(surface, snap=True, applies_to="boundary"))
    return out


def subdivide(mesh, surface=None, levels: int = 2, smooth=None, naked: str = "fixed", controls=(),
              on_surface: bool = True, on_boundary: bool = True, keep_corners: bool = True,
              callback=None) -> Mesh:
    """Step 3: constrained Catmull-Clark subdivision onto the design surface.

    By default every new vertex is pulled back onto the surface (its closest point, warm
    started from the parents' parameters) and boundary vertices onto the face's boundary
    curves; the crude mesh's corners stay where they are. User ``controls`` (points,
    curves, surfaces; :mod:`pqcad.controls`) are applied with them after every iteration.

    Parameters
    ----------
    mesh : Mesh or (V, F)
    surface : Surface or path, optional (without it: plain constrained subdivision)
    levels, smooth, naked : as :func:`pqcad.subdivide.subdivide` (``smooth`` = smoothing
        steps in the thesis's "Adv" mode)
    """
    from .mesh import corner_vertices
    from .subdivide import subdivide as cc

    V, F = (mesh.V, mesh.F) if isinstance(mesh, Mesh) else mesh
    V = np.asarray(V, float)
    ctrl = list(controls)
    attrs = None
    if surface is not None:
        s = _surface(surface)
        base = default_controls(s, boundary=on_boundary) if on_surface else []
        ctrl = base + ctrl
        uv0 = mesh.uv if isinstance(mesh, Mesh) and mesh.uv is not None else s.closest_point(V).uv
        attrs = uv0
    corners = corner_vertices(V, F) if keep_corners else []
    if surface is not None and len(corners):
        from .controls import PointControl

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


def planarize(mesh, tolerance, surface=None, kind="relative", method="fast", **kw):
    """Step 4: planarity optimisation (:func:`pqcad.planarize.planarize`).

    ``tolerance`` may be a number (in the measure ``kind``) or a string: ``"1%"`` (thesis
    rp) or a length such as ``"2mm"`` (thesis ap in the model unit).
    """
    from .planarize import planarize as _planarize

    V, F = (mesh.V, mesh.F) if isinstance(mesh, Mesh) else mesh
    s = _surface(surface) if surface is not None else None
    if isinstance(tolerance, str):
        from .units import parse_tolerance

        kind, tolerance = parse_tolerance(tolerance, s.unit if s is not None else "m")
    return _planarize(V, F, tolerance, kind=kind, method=method, surface=s, **kw)


def write_panels(mesh, path, thickness, surface=None, unit=None, schedule=None, dxf=None, **kw):
    """Fabrication output: panel solids in STEP (verified on re-read), schedule, flat DXF.

    ``thickness`` may carry a unit (``"24mm"``). Faces are flattened within ``tolerance``
    (default: the target of a :func:`planarize` result passed as ``mesh``, else exactly
    planar faces only). Faces that cannot become panels are left out and listed in
    ``panels.rejects`` (mesh face index, centre, reason), written to
    ``<stem>.rejects.obj`` beside ``path`` (``panels.rejects_file``). Returns
    ``(panels, step_info, check)``.
    """
    from .workflow import run_panels
    from .units import parse_length

    V, F = (mesh.V, mesh.F) if isinstance(mesh, Mesh) or hasattr(mesh, "F") else mesh
    s = _surface(surface) if surface is not None else None
    unit = unit or (s.unit if s is not None else "m")
    t = parse_length(thickness, unit, "thickness")
    if "tolerance" not in kw and hasattr(mesh, "tolerance") and hasattr(mesh, "kind"):
        kw["tolerance"] = (mesh.kind, mesh.tolerance)  # a planarize result: flatten within its target
    P, info, check, _ = run_panels(None, V, F, path, t, unit, surface=s, schedule=schedule, dxf=dxf, **kw)
    return P, info, check
