"""Step 2 front: the crude mesh for a panel size, by layout (``auto``, ``grid``, ``lpc``).

:func:`crude_mesh` builds one layout; :func:`auto_topology` (``--layout auto``) builds the
curvature-aligned lattice (or, on a face with one interior star umbilic, the star sectors of
:mod:`pqcad.topology.star`) and the grid, subdivides both onto the surface and keeps the flatter.
"""
from __future__ import annotations

import numpy as np

from pqcad.errors import InputError
from pqcad.mesh import Mesh


def _surface(surface):
    from pqcad.cad import as_surface

    return as_surface(surface)


def crude_mesh(surface, panel_size: float, levels: int, layout: str = "auto", umbilics="auto",
             lines=None) -> Mesh:
    """Step 2: an automatic crude mesh for ``panel_size`` after ``levels`` subdivisions.

    Parameters
    ----------
    layout : "auto" (curvature-aligned lattice, :func:`pqcad.topology.aligned_layout`,
        falling back to the grid where it cannot be made valid, saying why in ``info``),
        "grid" (iso-parametric, :func:`pqcad.topology.grid_layout`) or "lpc" (crossings of
        traced curvature lines, :func:`pqcad.topology.lpc_layout`)
    umbilics : "auto", a list of :class:`pqcad.sketch.umbilics.Umbilic`, or None (lpc layout)
    lines : optional evenly spaced curvature lines (spacing = the crude edge) to reuse
    """
    from pqcad import topology as topo
    from pqcad.topology.quadmesh import LayoutError

    s = _surface(surface)
    info = {"layout": layout, "panel_size": panel_size, "levels": levels,
            "crude_edge": topo.crude_edge_length(panel_size, levels)}
    if layout in ("auto", "grid"):
        return _lattice_topology(s, panel_size, levels, layout, info,
                                 umbilics=None if isinstance(umbilics, str) else umbilics)
    if layout == "lpc":
        if isinstance(umbilics, str) and umbilics == "auto":
            from pqcad.sketch.umbilics import find

            umbilics = find(s)
        V, F, uv = topo.lpc_layout(s, panel_size, levels, umbilics=umbilics, lines=lines)
        info.update(ran="lpc", why="traced-network layout asked for")
    else:
        raise InputError(f"unknown layout {layout!r} (auto, grid or lpc)")
    return Mesh(V, F, uv, info)


def _plain_grid_valid(s) -> bool:
    """An untrimmed face without collapsed edges: its iso-parametric grid is valid as it is."""
    from pqcad.topology import has_collapsed_edge

    return not s.trimmed and not has_collapsed_edge(s)


def cell_quality(V, F, L) -> tuple:
    """Smallest corner angle (degrees) and shortest edge over ``L`` of the quads ``F (m, 4)``.

    A quad with an edge collapsed at a pole (shorter than 1e-9 L) is measured as the triangle
    (or polygon) of its distinct corners."""
    P = V[F]
    ln = np.linalg.norm(np.roll(P, -1, axis=1) - P, axis=2)
    dead = (ln <= 1e-9 * L).any(axis=1)
    polys = [P[i] for i in np.flatnonzero(~dead)]
    for i in np.flatnonzero(dead):  # the few cells at a pole
        Q = P[i][ln[i] > 1e-9 * L]  # drop each corner that starts a collapsed edge
        if len(Q) >= 3:
            polys.append(Q)
    angle, edge = 180.0, np.inf
    for k in sorted({len(Q) for Q in polys}):
        A = np.array([Q for Q in polys if len(Q) == k])
        e = np.roll(A, -1, axis=1) - A
        n = np.linalg.norm(e, axis=2)
        c = np.einsum("mki,mki->mk", -np.roll(e, 1, axis=1), e) / np.maximum(np.roll(n, 1, axis=1) * n, 1e-300)
        angle = min(angle, float(np.degrees(np.arccos(np.clip(c, -1, 1))).min()))
        edge = min(edge, float(n.min() / L))
    return angle, edge


def _cells_ok(V, F, L, min_angle_deg=20.0, min_edge=0.3) -> bool:
    """Every quad of ``F (m, 4)``: corner angles >= ``min_angle_deg``, edges >= ``min_edge * L``."""
    angle, edge = cell_quality(V, F, L)
    return angle >= min_angle_deg and edge >= min_edge


def structured_levels(s, panel_size, levels, across: int = 3):
    """Subdivision levels to try for the structured curvature grid, coarsest first: from the
    most that leaves ``across`` crude cells across the face's narrow direction down to 0."""
    from pqcad.topology.field import _arclength_knots

    narrow = min(_arclength_knots(s, 0, 1)[1], _arclength_knots(s, 1, 1)[1])
    top = int(np.floor(np.log2(max(narrow / (across * panel_size), 1.0))))
    return list(range(min(levels, top), -1, -1))


def _structured(s, panel_size, levels, reasons):
    """The structured curvature grid (:func:`pqcad.topology.structured.structured_layout`) at
    the first of :func:`structured_levels` that gives valid cells, or None (reasons noted)."""
    from pqcad.topology.quadmesh import LayoutError
    from pqcad.topology.structured import structured_layout

    for lev in structured_levels(s, panel_size, levels):
        try:
            V, F, uv, extra = structured_layout(s, panel_size, lev)
            return V, F, uv, lev, extra
        except LayoutError as e:
            reasons.append(f"curvature grid at {lev} level(s): {e}")
            if e.final:
                break
    return None


def _star(s, panel_size, levels, umbilics, reasons):
    """The star sectors (:func:`pqcad.topology.star.star_layout`) on a face with one interior
    star umbilic, or None (the reason noted unless the face simply has no star)."""
    from pqcad.topology.quadmesh import LayoutError
    from pqcad.topology.star import star_layout

    if s.trimmed or not _plain_grid_valid(s):
        return None
    if umbilics is None:
        from pqcad.sketch.umbilics import find

        umbilics = find(s)
    if not any(u.kind == "star" for u in umbilics):
        return None
    try:
        return star_layout(s, panel_size, levels, umbilics=umbilics)
    except LayoutError as e:
        reasons.append(f"star sectors: {e}")
        return None


def _lattice_topology(s, panel_size, levels, layout, info, umbilics=None) -> Mesh:
    """The auto / grid layouts.

    ``auto`` first tries the star sectors on an untrimmed face with a single interior star
    umbilic (:func:`pqcad.topology.star.star_layout`, ``ran = "star sectors"``), then the curvature-aligned lattice at ``levels``, then (a face too narrow for
    the crude edge) one level finer and so on down to one level (the ring's triangles and
    pentagons become quads at the first subdivision), with one subdivision level less each
    time (``info["levels"]``); then, on an untrimmed face without collapsed edges (the
    narrow hulls and blades), the structured curvature grid conforming to the four sides
    (:func:`pqcad.topology.structured.structured_layout`, ``ran = "curvature grid"``) at the
    most levels that leave three crude cells across the narrow direction, down to 0 (the
    panels themselves); then the grid. The grid is the plain iso-parametric grid on an
    untrimmed face without collapsed edges, else the lattice with a boundary ring (at fewer
    levels where the face is too narrow), else the plain grid.
    """
    from pqcad import topology as topo
    from pqcad.topology.quadmesh import LayoutError

    reasons = []

    def done(V, F, uv, lev, ran, extra=None):
        info.update(extra or {}, levels=lev, crude_edge=topo.crude_edge_length(panel_size, lev), ran=ran,
                    why="; ".join(reasons + [f"{ran} layout at {lev} level(s)"]))
        return Mesh(V, F, uv, info)

    # a lattice's boundary ring has triangles and pentagons: quads only after one subdivision
    lowest = min(1, levels)
    if layout == "auto":
        got = _star(s, panel_size, levels, umbilics, reasons)
        if got is not None:
            return done(*got[:3], levels, "star sectors", got[3])
        for lev in range(levels, lowest - 1, -1):
            try:
                V, F, uv, extra = topo.aligned_layout(s, panel_size, lev)
                return done(V, F, uv, lev, "curvature-aligned", extra)
            except LayoutError as e:
                reasons.append(f"curvature-aligned at {lev} level(s): {e}")
                if e.final:
                    break
        if _plain_grid_valid(s):
            got = _structured(s, panel_size, levels, reasons)
            if got is not None:
                return done(*got[:3], got[3], "curvature grid", got[4])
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
        from pqcad.topology.quadmesh import RingOptions

        relaxed = RingOptions(min_angle_deg=5.0, min_edge=0.05, max_sides=16,
                              box_fit=not topo.has_collapsed_edge(s))
        for lev in range(levels, lowest - 1, -1):
            try:
                return done(*topo.grid_layout(s, panel_size, lev, relaxed), lev, "grid (relaxed ring)")
            except LayoutError as e:
                reasons.append(f"relaxed grid at {lev} level(s): {e}")
    # the last resort: on a trimmed face its cut cells (vertices snapped onto the trim) fold
    # when subdivided (OptiWISE face 3: 4-5 self-intersecting panels at 1-2 levels, none at
    # 0), so there the iso-grid is laid at the panel size itself
    lev = 0 if s.trimmed else levels
    if s.trimmed:
        reasons.append("a trimmed face: the iso-grid at 0 levels")
    V, F, uv = topo.iso_grid_layout(s, panel_size, lev)
    angle, edge = cell_quality(V, F, topo.crude_edge_length(panel_size, lev))
    extra = {}
    if angle < 20.0 or edge < 0.3:  # the last resort is not valid by construction: say so
        extra["cell_warning"] = (f"the iso-grid's cells break the sliver rules (smallest angle {angle:.3g} deg, "
                                 f"shortest edge {edge:.2g} of the crude edge; rules 20 deg, 0.3)")
    return done(V, F, uv, lev, "iso-grid", extra)


def auto_topology(surface, panel_size: float, levels: int, callback=None, umbilics=None):
    """``--layout auto``: the curvature-aligned layout against the grid, judged after subdivision.

    On an untrimmed face with one interior star umbilic the star sectors
    (:func:`pqcad.topology.star.star_layout`) take the curvature-aligned layout's place.
    ``umbilics``: the face's isolated umbilics when already found (step 1), else they are
    searched for here. Both crude meshes are valid by construction; each is subdivided onto the surface and the
    one whose subdivided mesh is flatter (no quad with rp above 1/3, then the 95th
    percentile of the thesis's rp, then the max) is kept: following the curvature lines is the point, and where a lattice cannot follow
    them well (lemons and stars bend it, a narrow face leaves it one level coarse) the grid
    may be the better start. On a narrow face (the curvature grid ran, at fewer levels) the
    grid is built at the same level, so both have the same panels. ``info["compared"]``
    holds both figures.

    Returns
    -------
    crude : Mesh, mesh : Mesh (the kept crude mesh and its subdivision)
    """
    from pqcad.mesh.metrics import relative_planarity
    from pqcad.subdivision import onto_surface

    s = _surface(surface)
    cands = [crude_mesh(s, panel_size, levels, layout="auto", umbilics="auto" if umbilics is None else umbilics)]
    ran = cands[0].info.get("ran")
    if ran in ("curvature-aligned", "star sectors"):
        cands.append(crude_mesh(s, panel_size, levels, layout="grid"))
    elif ran == "curvature grid":  # a narrow face: the grid at the same level, so the same panels
        cands.append(crude_mesh(s, panel_size, int(cands[0].info["levels"]), layout="grid"))
    scored = []
    for c in cands:
        m = onto_surface(c, s, levels=int(c.info.get("levels", levels)), callback=callback)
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
