"""Step 2 front: the crude mesh for a panel size, by layout (``auto``, ``grid``, ``lpc``).

:func:`~pqcad.topology.registry.crude_mesh` builds one layout of the registry
(:mod:`pqcad.topology.layouts`, whose built-in entries call :func:`lattice_crude` and
:func:`lpc_crude` here);
:func:`auto_topology` (``--layout auto``, the ``auto`` entry's choice) builds the
curvature-aligned lattice (or, on a face with one interior star umbilic, the star sectors of
:mod:`pqcad.topology.star`) and the grid, subdivides both onto the surface and keeps the flatter.
"""
from __future__ import annotations

import numpy as np

from pqcad import topology as topo
from pqcad.errors import InputError
from pqcad.mesh import Mesh, pad_faces
from pqcad.mesh.metrics import relative_planarity
from pqcad.sketch.lpc import network_sketch
from pqcad.sketch.umbilics import find
from pqcad.subdivision import onto_surface
from pqcad.topology import crude_edge_length, has_collapsed_edge, iso_grid_layout
from pqcad.topology.field import _arclength_knots
from pqcad.topology.quadmesh import LayoutError, RingOptions, _simple
from pqcad.topology.registry import crude_mesh  # noqa: F401 (step 2's front door, here as before)
from pqcad.topology.star import _compact, star_layout
from pqcad.topology.structured import structured_layout


def _surface(surface):
    """The surface a layout runs on (a path read by the kernel; a surface as it is)."""
    from pqcad.cad import as_surface  # the kernel's door: loaded when a layout runs, not with the registry

    return as_surface(surface)


def lattice_crude(surface, panel_size: float, levels: int, kind: str = "auto", umbilics="auto", **_) -> Mesh:
    """The ``auto`` and ``grid`` layouts' crude mesh (:func:`_lattice_topology`, ``kind``);
    ``umbilics``: a list, or "auto" / None (auto's star search finds them)."""
    return _lattice_topology(surface, panel_size, levels, kind, {},
                             umbilics=None if isinstance(umbilics, str) else umbilics)


def lpc_crude(surface, panel_size: float, levels: int, umbilics="auto", lines=None, **_) -> Mesh:
    """The ``lpc`` layout's crude mesh (:func:`pqcad.topology.lpc_layout`): ``umbilics``
    "auto" are found here; ``lines``: the evenly spaced network when traced already."""
    if isinstance(umbilics, str) and umbilics == "auto":
        umbilics = find(surface)
    if lines is None:  # the network panelize's step 1 traces for this layout
        lines = network_sketch(surface, crude_edge_length(panel_size, levels), umbilics).lines
    V, F, uv = topo.lpc_layout(surface, panel_size, levels, umbilics=umbilics, lines=lines)
    return Mesh(V, F, uv, {"ran": "lpc", "why": "traced-network layout asked for"})


def _plain_grid_valid(s) -> bool:
    """An untrimmed face without collapsed edges: its iso-parametric grid is valid as it is."""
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


def _corner_angles(P):
    """Corner angles (degrees) of one polygon ``P (k, 3)``."""
    e = np.roll(P, -1, axis=0) - P
    n = np.linalg.norm(e, axis=1)
    c = np.einsum("ki,ki->k", -np.roll(e, 1, axis=0), e) / np.maximum(np.roll(n, 1) * n, 1e-300)
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def _sharpness(P):
    """The smallest corner angle (deg) of ``P (k, 3)``, straight corners (above
    ``_STRAIGHT_DEG``: a vertex on a straight stretch of a ring cell's boundary side) aside:
    a quad with one is planar as it is, its outline a triangle."""
    a = _corner_angles(P)
    a = a[a <= _STRAIGHT_DEG]
    return float(a.min()) if len(a) else 0.0


#: a corner straighter than this is no corner (see :func:`_sharpness`)
_STRAIGHT_DEG = 170.0
#: a cut of a ring polygon keeps its pieces' corners this sharp at least, if it can (the
#: sliver rule)
_CLEAR_DEG = 20.0


def _plane_coords(P):
    """``P (k, 3)`` in the polygon's own plane (Newell normal): ``(k, 2)``."""
    n = np.sum(np.cross(P, np.roll(P, -1, axis=0)), axis=0)
    n = n / max(float(np.linalg.norm(n)), 1e-300)
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    Q = P - P.mean(axis=0)
    return np.column_stack([Q @ e1, Q @ np.cross(n, e1)])


def _signed_area(Q):
    return 0.5 * float(np.sum(Q[:, 0] * np.roll(Q[:, 1], -1) - np.roll(Q[:, 0], -1) * Q[:, 1]))


def _pieces_ok(Q, pos, pieces) -> bool:
    """Every piece (indices into ``Q (k, 2)``, the polygon in its plane) simple and turning the
    polygon's way (``pos``: its signed area is positive): the cut runs inside the polygon."""
    return all(_simple(Q[p]) and (_signed_area(Q[p]) > 0) == pos for p in pieces)


def _split_polygon(V, f):
    """Quads and triangles of one polygon ``f`` (vertex list): cut off a quad (six corners
    and more; a hexagon gives two quads) or, from a pentagon, a quad and a triangle, along
    the diagonal whose quads are flattest (relative planarity) among those whose pieces keep
    their corners (straight ones aside) at ``_CLEAR_DEG`` or more, or the sharpest there
    are; only cuts that run inside the polygon count."""
    k = len(f)
    if k <= 4:
        return [f]

    Q = _plane_coords(V[f])
    pos = _signed_area(Q) > 0
    where = {v: j for j, v in enumerate(f)}
    cands = []
    for i in range(k):
        g = f[i:] + f[:i]
        pieces = _split_polygon(V, g[:4]) + _split_polygon(V, g[3:] + g[:1])  # a quad, the other k - 2
        if not _pieces_ok(Q, pos, [[where[v] for v in q] for q in pieces]):
            continue  # the cut leaves the polygon (a concave ring cell)
        sharp = min(_sharpness(V[q]) for q in pieces)
        flat = max([float(relative_planarity(V, np.array([q]))[0]) for q in pieces if len(q) == 4] + [0.0])
        cands.append((sharp, flat, pieces))
    if not cands:  # no cut of four consecutive corners stays inside: clip an ear instead
        for i in range(k):
            g = f[i:] + f[:i]
            pieces = [g[:3]] + _split_polygon(V, g[2:] + g[:1])
            if _pieces_ok(Q, pos, [[where[v] for v in q] for q in pieces]):
                return pieces
        return [f]
    # the flattest of the cuts whose pieces' corners are 20 deg or more (or the best there is)
    floor = min(_CLEAR_DEG, max(c[0] for c in cands))
    return min((c for c in cands if c[0] >= floor), key=lambda c: (round(c[1], 12), -c[0]))[2]


def split_ring_polygons(V, F):
    """Quads and triangles only: each pentagon becomes a quad and a triangle, each hexagon
    two quads, a larger polygon quads and at most one triangle, cut along the diagonals
    whose quads are flattest among those without slivers (:func:`_split_polygon`).

    A lattice laid at 0 levels is the panel mesh itself: its boundary ring's pentagons and
    hexagons (quads only after a subdivision) are cut so every panel is a quad or a
    triangle; the lattice's quads are kept as they are.

    Parameters
    ----------
    V : (n, 3), F : (m, k) padded with -1

    Returns
    -------
    F2 : (m2, 4) padded with -1 (triangles end in -1)
    """
    out = []
    for f in F:
        out.extend(_split_polygon(V, [int(x) for x in f if x >= 0]))
    return pad_faces(out)


def panel_cells(V, F, uv):
    """A lattice's cells as panels (0 levels): every polygon cut into quads and triangles
    (:func:`split_ring_polygons`), unused vertices removed.

    Parameters
    ----------
    V : (n, 3), F : (m, k) padded with -1, uv : (n, 2)

    Returns
    -------
    V (n', 3), F (m', 4) padded with -1, uv (n', 2)
    """
    cells = [[int(x) for x in f if x >= 0] for f in F]

    keep, F2 = _compact(np.arange(len(V)), split_ring_polygons(V, pad_faces(cells)))
    return V[keep], F2, np.asarray(uv)[keep]


def aligned_panels(s, panel_size, ring=None, net="orthogonal", trust="face"):
    """The curvature-aligned lattice laid at the panel size itself (0 levels): its cells are
    the panels, the boundary ring's pentagons and hexagons cut into quads and triangles
    (:func:`panel_cells`). For a face too small or narrow for a coarser lattice
    (a few crude edges across), where the ring's cells would be most of the mesh after
    subdivision. ``ring``: :class:`pqcad.topology.quadmesh.RingOptions` (default rules);
    ``net``, ``trust``: as :func:`pqcad.topology.aligned_layout`.

    Returns
    -------
    V (n, 3), F (m, 4) padded with -1, uv (n, 2), info dict as
    :func:`pqcad.topology.aligned_layout`
    """
    V, F, uv, extra = topo.aligned_layout(s, panel_size, 0, ring=ring, net=net, trust=trust)
    return (*panel_cells(V, F, uv), extra)


#: the lattice at the panels themselves is tried up to this many panels (area / panel^2):
#: its field is sampled at a third of the panel, and a face too narrow for a coarser
#: lattice at this many panels is narrow in parts only (hullmod at 1.5 m: about 1,700
#: panels, 90 s of tries in vain)
PANEL_LATTICE_MAX = 1000


#: the boundary ring's rules for the lattice at the panels when the default ones leave no
#: ring (a hull's pointed ends): thinner cells, reported (``cell_warning``), are still far
#: flatter than the iso-grid's cut cells, the last resort after it
_RELAXED_PANEL_RING = dict(min_angle_deg=10.0, min_edge=0.15, max_sides=8)


def _aligned_panels_tries(s, panel_size, reasons, net="orthogonal", trust="face"):
    """:func:`aligned_panels` with the default ring rules, then the relaxed ones (its cells
    measured and a ``cell_warning`` added where they break the sliver rules); None when
    neither gives a mesh (the reasons noted)."""
    for ring, label in ((None, ""), (RingOptions(**_RELAXED_PANEL_RING), " (relaxed ring)")):
        try:
            V, F, uv, extra = aligned_panels(s, panel_size, ring, net, trust)
        except LayoutError as e:
            reasons.append(f"curvature-aligned at 0 levels{label}: {e}")
            if e.final:
                break
            continue
        if ring is not None:
            angle, edge = cell_quality_mixed(V, F, panel_size)
            if angle < 20.0 or edge < 0.3:
                extra["cell_warning"] = (f"the curvature-aligned panels' boundary cells break the sliver rules "
                                         f"(smallest angle {angle:.3g} deg, shortest edge {edge:.2g} of the panel; "
                                         f"rules 20 deg, 0.3): the default ring rules left no valid ring")
        return V, F, uv, extra
    return None


def cell_quality_mixed(V, F, L) -> tuple:
    """:func:`cell_quality` over quads and triangles ``F (m, 4)`` padded with -1."""
    k = (F >= 0).sum(axis=1)
    out = [cell_quality(V, F[k == 4][:, :4], L)] if (k == 4).any() else []
    if (k == 3).any():
        out.append(cell_quality(V, F[k == 3][:, :3], L))
    return min(a for a, _ in out), min(e for _, e in out)


def structured_levels(s, panel_size, levels, across: int = 3):
    """Subdivision levels to try for the structured curvature grid, coarsest first: from the
    most that leaves ``across`` crude cells across the face's narrow direction down to 0."""
    narrow = min(_arclength_knots(s, 0, 1)[1], _arclength_knots(s, 1, 1)[1])
    top = int(np.floor(np.log2(max(narrow / (across * panel_size), 1.0))))
    return list(range(min(levels, top), -1, -1))


def _structured(s, panel_size, levels, reasons):
    """The structured curvature grid (:func:`pqcad.topology.structured.structured_layout`) at
    the first of :func:`structured_levels` that gives valid cells, or None (reasons noted)."""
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
    if s.trimmed or not _plain_grid_valid(s):
        return None
    if umbilics is None:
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
    reasons = []

    def done(V, F, uv, lev, ran, extra=None):
        if lev == 0:  # no subdivision to turn a ring's pentagons and hexagons into quads
            V, F, uv = panel_cells(V, F, uv)
        info.update(extra or {}, levels=lev, crude_edge=topo.crude_edge_length(panel_size, lev), ran=ran,
                    why="; ".join(reasons + [f"{ran} layout at {lev} level(s)"]))
        return Mesh(V, F, uv, info)

    # a lattice's boundary ring has triangles and pentagons: quads only after one subdivision
    lowest = min(1, levels)
    if layout == "auto":
        got = _star(s, panel_size, levels, umbilics, reasons)
        if got is not None:
            return done(*got[:3], levels, "star sectors", got[3])
        final = False
        for lev in range(levels, lowest - 1, -1):
            try:
                V, F, uv, extra = topo.aligned_layout(s, panel_size, lev)
                return done(V, F, uv, lev, "curvature-aligned", extra)
            except LayoutError as e:
                reasons.append(f"curvature-aligned at {lev} level(s): {e}")
                if e.final:
                    final = True
                    break
        if levels > 0 and not final and s.area / panel_size ** 2 <= PANEL_LATTICE_MAX:
            got = _aligned_panels_tries(s, panel_size, reasons)
            if got is not None:
                return done(*got[:3], 0, "curvature-aligned", got[3])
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


#: a curvature-aligned crude mesh with fewer cells is mostly boundary ring: auto also tries
#: the lattice at the panels themselves (0 levels)
_FEW_CELLS = 64


def _aligned_panels_mesh(s, panel_size, base_info):
    """:func:`aligned_panels` as a Mesh with ``base_info``'s keys (levels 0), or None."""
    try:
        V, F, uv, extra = aligned_panels(s, panel_size)
    except LayoutError:
        return None
    info = {**{k: v for k, v in base_info.items() if k not in ("smoothing", "alignment_deg", "grid_alignment_deg")},
            **extra, "levels": 0, "crude_edge": panel_size, "ran": "curvature-aligned",
            "why": base_info.get("why", "") + "; curvature-aligned at 0 levels (the panels) as well"}
    return Mesh(V, F, uv, info)


def _star_mesh(s, panel_size, levels, base_info, umbilics=None):
    """The star sectors at ``levels`` as a Mesh with ``base_info``'s keys, or None."""
    try:
        V, F, uv, extra = star_layout(s, panel_size, levels, umbilics=umbilics)
    except LayoutError:
        return None
    info = {**base_info, **extra, "levels": levels, "crude_edge": topo.crude_edge_length(panel_size, levels),
            "ran": "star sectors", "why": f"star sectors layout at {levels} level(s)"}
    return Mesh(V, F, uv, info)


def _twin(s, panel_size, crude, net="conjugate", trust="face"):
    """The curvature-aligned ``crude`` mesh laid again at the same levels with another net or
    trust (:func:`pqcad.topology.aligned_layout`), as a Mesh with ``crude``'s keys, or None.

    The conjugate net (the second family conjugate to the field, not square to it): where
    the field bends off the principal directions (umbilics, a noisy field) it is the
    flatter; where the parameter lines are already conjugate (a translation surface) or near
    a boundary, where its oblique cells cut thinner ring cells, the orthogonal net may be.
    The panel's trust: where a small part of the face is far more curved than the rest (a
    blade's tip, a hull's stem) the face's own weighting leaves the rest to smoothness, the
    panel's follows the directions wherever a misaligned panel would bend by 1 %; on a hull
    whose ends are smoothed more gently the face's is the flatter. auto judges them all
    after subdivision."""
    lev = int(crude.info.get("levels", 0))
    if lev > 0:
        try:
            V, F, uv, extra = topo.aligned_layout(s, panel_size, lev, net=net, trust=trust)
        except LayoutError:
            return None
    else:
        got = _aligned_panels_tries(s, panel_size, [], net=net, trust=trust)
        if got is None:
            return None
        V, F, uv, extra = got
    info = {**{k: v for k, v in crude.info.items() if k not in ("cell_warning", "compared")}, **extra}
    info["why"] = crude.info.get("why", "") + "; " + (f"the {net} net" if trust == "face" else
                                                      f"the {net} net with the panel's trust") + " as well"
    return Mesh(V, F, uv, info)


def _twins(s, panel_size, cands) -> list:
    """Every curvature-aligned candidate's twins (:func:`_twin`): the conjugate net, and
    both nets with the panel's trust (none where that is the face's)."""
    out = []
    for c in cands:
        if c.info.get("ran") != "curvature-aligned":
            continue
        out += [_twin(s, panel_size, c, "conjugate"), _twin(s, panel_size, c, "orthogonal", "panel"),
                _twin(s, panel_size, c, "conjugate", "panel")]
    return [t for t in out if t is not None]


#: a patch layout's subdivision ranks as if its 95th percentile of rp were this much higher:
#: kept over a single chart only where clearly flatter (the ring court roof: 0.48 % against
#: 2.0 % max), not for a few percent (the half-ellipsoid at 3 m: p95 4.03 % against 4.26 %,
#: and 3.7 cm off the surface after step 4 where the chart stays within 3 cm)
PATCH_MARGIN = 0.8


def _pole_grids(s, panel_size, levels) -> list:
    """On a face with a pole (a collapsed edge: a dome's top on a periodic surface), the
    iso-parametric grid with the pole's fan welded, at ``levels`` and one level fewer (twice
    the cells across: a fan's wedges bend less), as candidates: the meridians and parallels
    of a surface of revolution are its curvature lines (the half-ellipsoid dome at 1.5 m,
    1 level: rp 3.9 % subdivided, 0.90 % planarised, where the lattice's relaxed ring stays
    at 96 %)."""
    if not has_collapsed_edge(s):
        return []
    out = []
    for lev in sorted({levels, max(levels - 1, 0)}, reverse=True):
        V, F, uv = iso_grid_layout(s, panel_size, lev)
        if lev == 0:
            V, F, uv = panel_cells(V, F, uv)
        out.append(Mesh(V, F, uv, {"layout": "auto", "panel_size": panel_size, "levels": lev,
                                   "crude_edge": crude_edge_length(panel_size, lev), "ran": "iso-grid",
                                   "why": f"a face with a pole: the iso-grid with its fan at {lev} level(s)"}))
    return out


def _patch_candidates(s, panel_size, levels, umbilics) -> list:
    """The quad patch layout (:func:`pqcad.topology.patches.patch_layout`) at each of its
    smoothing lengths as candidates of ``auto``: a Mesh, or the reason it was refused (a
    string), each."""
    # imported here: the patch layout registers itself when imported, after the built-in layouts
    from pqcad.topology.patches import FIELD_LENGTHS, patch_layout

    umbilics = find(s) if umbilics is None else umbilics
    out = []
    for f in FIELD_LENGTHS:
        try:
            V, F, uv, info = patch_layout(s, panel_size, levels, umbilics, field_length=f)
        except (LayoutError, InputError) as e:
            out.append(f"patch layout: {e}")
            continue
        info.update(layout="auto", panel_size=panel_size, levels=levels,
                    crude_edge=crude_edge_length(panel_size, levels), ran="patches",
                    why=f"patch layout: {len(info['singularities'])} singular point(s), {info['patches']} patches")
        out.append(Mesh(V, F, uv, info))
    return out


def auto_topology(surface, panel_size: float, levels: int, callback=None, umbilics=None, alternates=None,
                  tolerance=None):
    """``--layout auto``: the curvature-aligned layout against the grid, judged after subdivision.

    On an untrimmed face with one interior star umbilic the star sectors
    (:func:`pqcad.topology.star.star_layout`) take the curvature-aligned layout's place.
    ``umbilics``: the face's isolated umbilics when already found (step 1), else they are
    searched for here. Both crude meshes are valid by construction; each is subdivided onto the surface and the
    one whose subdivided mesh is flatter (no quad with rp above 1/3, then the 95th
    percentile of the thesis's rp, then the max) is kept: following the curvature lines is the point, and where a lattice cannot follow
    them well (lemons and stars bend it, a narrow face leaves it one level coarse) the grid
    may be the better start. Where the curvature layout ran at fewer levels (a narrow or
    small face) the grid is built at the same level, so both have the same panels. Where
    the curvature-aligned lattice is mostly boundary ring (it dropped a level, or has fewer
    than ``_FEW_CELLS`` cells) the lattice at the panels themselves
    (:func:`aligned_panels`, 0 levels) is a third candidate; it is not subdivided, so the
    broken-quad rule does not apply to it. Star sectors are also tried one level coarser
    (a crude cell twice the size, four times fewer panels per cell). Every curvature-aligned
    candidate (the thesis's orthogonal net) has twins (:func:`_twins`): the conjugate net,
    and on a face far more curved in parts than elsewhere both nets with the panel's trust
    in the directions. ``info["compared"]``
    holds every candidate's figures. ``alternates``: a list that receives the other
    candidates as ``(crude, mesh)`` pairs, best ranked first (``pqcad panelize``
    planarises them in turn when the kept one misses the target). ``tolerance``: the job's
    relative planarity target, if any: a candidate whose subdivided mesh already meets it
    ranks first (no solver move, so the panels stay on the surface; the wave roof's grid at
    0.988 % against the conjugate net's flatter 95th percentile but 1.3 % max).

    Returns
    -------
    crude : Mesh, mesh : Mesh (the kept crude mesh and its subdivision)
    """
    s = _surface(surface)
    cands = [crude_mesh(s, panel_size, levels, layout="auto", umbilics="auto" if umbilics is None else umbilics)]
    ran = cands[0].info.get("ran")
    lev0 = int(cands[0].info.get("levels", levels))
    if (ran == "curvature-aligned" and lev0 > 0 and (lev0 < max(levels, 2) or len(cands[0].F) < _FEW_CELLS)
            and s.area / panel_size ** 2 <= PANEL_LATTICE_MAX):
        # a face a few crude edges across: the lattice at the panels themselves too (its
        # ring's cells, most of the mesh after a subdivision, stay single panels)
        cands.append(_aligned_panels_mesh(s, panel_size, cands[0].info))
    if ran == "star sectors":
        if levels >= 2:
            cands.append(_star_mesh(s, panel_size, levels - 1, cands[0].info, umbilics))
        cands.append(crude_mesh(s, panel_size, levels, layout="grid"))
    elif ran in ("curvature-aligned", "curvature grid"):
        # at the level the curvature layout ran (fewer on a narrow face): the same panels;
        # and at the levels asked for, where the grid may fit when the lattice did not
        cands.append(crude_mesh(s, panel_size, lev0, layout="grid"))
        if lev0 < levels and ran == "curvature-aligned":
            cands.append(crude_mesh(s, panel_size, levels, layout="grid"))
    cands = [c for c in cands if c is not None]
    cands += _twins(s, panel_size, cands)
    cands += [m for m in _patch_candidates(s, panel_size, levels, umbilics) if isinstance(m, Mesh)]
    cands += _pole_grids(s, panel_size, levels)
    scored = []
    for c in cands:
        m = onto_surface(c, s, levels=int(c.info.get("levels", levels)), callback=callback)
        rp = relative_planarity(m.V, m.F)
        rp = rp[np.isfinite(rp)]
        scored.append((float(np.percentile(rp, 95)) if len(rp) else 0.0, float(rp.max()) if len(rp) else 0.0, c, m))
    # a quad bent by a third of its diagonal is broken (folded at subdivision): never prefer
    # it; a lattice at 0 levels is not subdivided, its cells valid by construction
    def rank(r):
        broken = r[1] > 1 / 3 and int(r[2].info.get("levels", levels)) > 0
        # irregular vertices cost fairness and node types: a patch layout must be clearly flatter
        p95 = r[0] / PATCH_MARGIN if r[2].info.get("ran") == "patches" else r[0]
        return broken, tolerance is None or r[1] > tolerance, round(p95, 6), r[1]

    ranked = sorted(scored, key=rank)  # stable: the first of equals, as listed
    best = ranked[0]
    crude, mesh = best[2], best[3]
    if alternates is not None:
        alternates.extend((r[2], r[3]) for r in ranked[1:])
    compared = [{"ran": c.info.get("ran"), **{k: c.info[k] for k in ("net", "trust") if k in c.info},
                 "levels": int(c.info.get("levels", levels)), "crude_faces": int(len(c.F)),
                 "p95_rp_subdivided": p95, "max_rp_subdivided": mx} for p95, mx, c, _ in scored]
    crude.info["compared"] = compared
    if len(scored) > 1 and tolerance is not None and best[1] <= tolerance:
        crude.info["why"] = (crude.info.get("why", "") + f"; kept: its subdivision meets the {100 * tolerance:.3g} % "
                             f"target as it is (max rp {100 * best[1]:.3g} %)")
    elif len(scored) > 1:
        crude.info["why"] = (crude.info.get("why", "") + f"; kept for its flatter subdivision (rp p95 "
                             f"{100 * best[0]:.3g} % against {100 * max(r[0] for r in scored if r is not best):.3g} %)")
    return crude, mesh
