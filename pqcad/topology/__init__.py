"""Step 2 of the thesis: the topology (crude) mesh.

The crude mesh fixes the topology of the final PQ mesh; Catmull-Clark subdivision (step 3)
refines it ``levels`` times, so its edges are ``panel_size * 2**levels`` long (thesis eq.
4.10) and it has ``4**-levels`` of the final faces (eq. 4.9).

Layouts:

- :func:`grid_layout`: an iso-parametric grid, spaced by arclength, following the trimmed
  boundary (cells outside the face are dropped, vertices outside it moved onto the boundary);
- :func:`lpc_layout`: vertices at the crossings of an evenly spaced network of max and min
  lines of curvature, edges along them, holes around umbilics filled with the thesis's
  templates;
- :func:`pqcad.topology.structured.structured_layout`: on an untrimmed four-sided face
  (narrow hulls, blades), the grid of fitted curvature coordinates held on the four sides;
- :func:`validate_crude`: a user-sculpted crude mesh checked against the surface.
"""
from __future__ import annotations

import math

import numpy as np

from pqcad.errors import InputError
from pqcad.mesh import validate


def crude_edge_length(panel_size: float, levels: int) -> float:
    """Crude edge length for a target panel edge after ``levels`` subdivisions (eq. 4.10)."""
    if not panel_size > 0:
        raise InputError(f"panel size must be positive, got {panel_size!r}")
    if int(levels) != levels or levels < 0:
        raise InputError(f"levels must be a non-negative integer, got {levels!r}")
    return float(panel_size) * 2.0 ** int(levels)


def _arclength_params(surface, along: int, fixed: float, n_div: int, samples: int = 600):
    """Parameters dividing an iso-line into ``n_div`` pieces of equal 3D length."""
    u0, u1, v0, v1 = surface.bounds
    t = np.linspace(*(surface.bounds[0:2] if along == 0 else surface.bounds[2:4]), samples)
    uv = np.column_stack([t, np.full(samples, fixed)]) if along == 0 else np.column_stack([np.full(samples, fixed), t])
    P = surface.points(uv)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    target = np.linspace(0, s[-1], n_div + 1)
    return np.interp(target, s, t), float(s[-1])


def iso_length(surface, along: int, n_lines: int = 5) -> float:
    u0, u1, v0, v1 = surface.bounds
    lens = []
    for f in np.linspace(0.1, 0.9, n_lines):
        fixed = (v0 + f * (v1 - v0)) if along == 0 else (u0 + f * (u1 - u0))
        lens.append(_arclength_params(surface, along, fixed, 1)[1])
    return float(np.mean(lens))


_iso_length = iso_length  # the name inside the package


def grid_layout(surface, panel_size: float, levels: int, options=None):
    """An iso-parametric crude mesh sized for ``panel_size`` after ``levels`` subdivisions.

    Cells of equal 3D arclength along u and v (the lattice of
    :func:`pqcad.topology.quadmesh.lattice_mesh` on the arclength coordinates), with a
    boundary ring that follows trims, holes and collapsed edges (no cell thinner than
    ``0.3`` crude edges or with an angle below 20 deg). On an untrimmed face it is the
    regular grid. Falls back to :func:`iso_grid_layout` (and says so in the result's
    ``info``) where no valid ring exists.

    Returns
    -------
    V : (n, 3), F : (m, k) padded with -1, uv : (n, 2)
    """
    from pqcad.topology.field import sample_grid
    from pqcad.topology.quadmesh import RingOptions, StMap, lattice_mesh

    from pqcad.topology.field import _arclength_knots, fit_coordinate

    edge = crude_edge_length(panel_size, levels)
    _guard_size(surface, edge)
    g = sample_grid(surface, edge / 3.0)
    nu, nv = g.shape
    if has_collapsed_edge(surface):
        # arclength along the iso-lines would crowd the cells at a pole: metric coordinates
        # along the u lines and across them instead (the lattice then closes round the pole)
        zero, one = np.zeros(len(g.uvc)), np.ones(len(g.uvc))
        st = StMap(g.us, g.vs, fit_coordinate(g, zero, one), fit_coordinate(g, zero + np.pi / 2, one), g.active)
        return lattice_mesh(surface, st, edge, options or RingOptions())
    S, T = np.meshgrid(np.linspace(0.0, 1.0, nu + 1), np.linspace(0.0, 1.0, nv + 1), indexing="ij")
    Lu, Lv = _arclength_knots(surface, 0, 1)[1], _arclength_knots(surface, 1, 1)[1]
    st = StMap(g.us, g.vs, S * Lu, T * Lv, np.ones(g.shape, bool))
    return lattice_mesh(surface, st, edge, options or RingOptions(box_fit=True))


def has_collapsed_edge(surface) -> bool:
    """Whether a boundary edge of the face is collapsed to a point (a pole) in 3D."""
    return any(e.degenerated or float(np.linalg.norm(np.diff(e.points, axis=0), axis=1).sum()) < 1e-6 * surface.size
               for e in surface.boundary_edges)


def _guard_size(surface, edge):
    est = surface.area / edge ** 2
    if est > 200_000:
        raise InputError(f"about {est:.3g} crude cells: too fine, raise the panel size or the levels")


def aligned_layout(surface, panel_size: float, levels: int, smoothing=(0.15, 0.25, 0.5, 1.0), scale_weight=0.1,
                   ring=None, net: str = "orthogonal", trust: str = "face"):
    """A crude mesh whose edges follow the lines of principal curvature, valid by construction.

    Two coordinates ``(s, t)`` carry a square lattice of the crude edge; the boundary ring
    of :func:`pqcad.topology.quadmesh.lattice_mesh` closes it on trims, holes and corners.
    The iso-lines of ``t`` follow a smooth field near the principal directions
    (:mod:`pqcad.topology.field`: a smooth cross field continued through flat and spherical
    regions, a vector field taking the nearest branch). Those of ``s`` run square to it
    (``net="orthogonal"``, the thesis's net of curvature lines), or along the directions
    *conjugate* to it (``net="conjugate"``,
    :func:`pqcad.topology.field.conjugate_directions`): where the field is the principal one
    the two are the same, and where smoothing (umbilics, a noisy field) bends it away the
    conjugate net stays conjugate, so its quads stay near planar. Both are integrated by
    least squares (:func:`_fit_net`; the conjugate net follows the directions first,
    ``scale_weight`` of the unit-rate term, each coordinate then scaled to a median rate of
    one). The field is smoothed over ``smoothing`` crude edges, the least that keeps the
    map injective.

    Returns
    -------
    V, F, uv as :func:`grid_layout`, and a dict (``smoothing``; ``alignment_deg``: the
    anisotropy-weighted mean angle between the lattice lines of the field and the principal
    directions, ``grid_alignment_deg``: the same for the parameter lines;
    ``conjugacy`` and ``grid_conjugacy``: :func:`pqcad.topology.field.conjugacy_report`).
    ``ring``: the :class:`pqcad.topology.quadmesh.RingOptions` of the boundary ring (default
    rules). ``trust``: how the principal directions are weighted against smoothness
    (:func:`pqcad.topology.field.principal_directions`): ``"face"``, relative to the face's
    own anisotropy; ``"panel"``, fully where a misaligned panel would bend by about 1 %
    (a final LayoutError where that is the same field, the face's range of curvature being
    narrow).
    """
    from pqcad.topology import field as fd
    from pqcad.topology.quadmesh import LayoutError

    if net not in ("conjugate", "orthogonal"):
        raise InputError(f"net must be 'conjugate' or 'orthogonal', got {net!r}")
    if trust not in ("face", "panel"):
        raise InputError(f"trust must be 'face' or 'panel', got {trust!r}")
    edge = crude_edge_length(panel_size, levels)
    _guard_size(surface, edge)
    g = fd.sample_grid(surface, edge / 3.0)
    curv = surface.curvature(g.uvc)  # once: the directions, the conjugate net and the report
    theta, weight, _ = fd.principal_directions(surface, g, curv=curv)
    if not weight.any():
        raise LayoutError("the face has no curvature direction worth following (flat or spherical)", final=True)
    if trust == "panel":
        w_face, weight = weight, fd.principal_directions(surface, g, curv=curv, panel=panel_size)[1]
        if np.array_equal(w_face, weight):
            raise LayoutError("the panel's trust in the directions is the face's", final=True)
    why = "no smoothing gives an injective map"
    loops_uv = surface.uv_loops
    for lf in smoothing:
        got, narrow = _aligned_try(surface, g, (theta, weight, curv), lf * edge, (scale_weight, net), edge, loops_uv,
                                   ring)
        if isinstance(got, str):
            if narrow is not None:
                raise narrow
            why = got
            continue
        V, F, uv, S, T = got
        info = {"smoothing": lf, "net": net, "trust": trust, **fd.alignment_report(g, T, theta, weight),
                **fd.conjugacy_report(surface, g, S, T, curv=curv)}
        return V, F, uv, info
    raise LayoutError(why)


def _aligned_try(surface, g, field, length, fit, edge, loops_uv, ring=None):
    """One smoothing of :func:`aligned_layout`: the lattice from the field started at the
    parameter directions, else from the combed branches
    (:func:`pqcad.topology.field.comb_branches`; a face whose principal directions run near
    45 deg to its parameter lines). ``field``: ``(theta, weight, curvature)`` per cell of
    ``g``; ``fit``: ``(scale_weight, net)``. Returns ``((V, F, uv, S, T), None)``, or
    ``(why, narrow)`` with ``narrow`` the lattice's narrow-face error of the parameter start,
    if it had one."""
    from pqcad.topology import field as fd
    from pqcad.topology.quadmesh import LayoutError, StMap, lattice_mesh

    why, narrow = "", None
    theta, weight, curv = field
    for start in ("parameter", "combed"):
        phi, mag = fd.aligned_vector_field(g, theta, weight, length, start=start)
        S, T = _fit_net(surface, g, phi, weight * np.clip(mag, 0.0, 1.0), fit, curv)
        ok, _, bad = fd.jacobian_ok(g, S, T)
        if not ok:
            why = f"the curvature-aligned map folds in {int(bad.sum())} cell(s)"
            continue
        stmap = StMap(g.us, g.vs, S, T, g.active)
        if not fd.covers_once(g, S, T, [stmap.to_st(lp) for lp in loops_uv]):
            why = "the curvature-aligned map wraps round (covers part of the face twice)"
            continue
        try:
            V, F, uv = lattice_mesh(surface, stmap, edge, ring)
        except LayoutError as e:
            if e.narrow and start == "parameter":
                narrow = e
            why = str(e)
            continue
        return (V, F, uv, S, T), None
    # narrow (the caller stops) when the parameter start's lattice found the face too narrow:
    # a combed field that cannot fit after a parameter field that folded leaves the next
    # smoothing to try
    return why, narrow


def _fit_net(surface, g, phi, trust, fit, curv=None):
    """The coordinates ``S, T (nu + 1, nv + 1)`` of :func:`aligned_layout` on the grid ``g``.

    ``net="conjugate"``: ``T`` constant along the field ``phi``, ``S`` along its conjugate
    directions; the fit trusts the directions as ``sqrt(trust)`` (linear in the anisotropy)
    against ``scale_weight`` of the unit rate, and each coordinate is scaled to a median rate
    of one. ``"orthogonal"``: ``S`` square to ``T``, the directions trusted as ``trust``
    against a unit-rate weight of 1 (the lattice as the thesis's net: its cells nearer the
    crude edge, its lines farther from the directions where the field bends). ``fit``:
    ``(scale_weight, net)``; ``curv``: the curvature at the cell centres, if evaluated.
    """
    from pqcad.topology import field as fd

    scale_weight, net = fit
    if net == "orthogonal":
        return fd.fit_coordinate(g, phi, trust, 1.0), fd.fit_coordinate(g, phi + np.pi / 2, trust, 1.0)
    trust = np.sqrt(trust)
    # the first family follows the field, the second its conjugate directions: a conjugate
    # net (planar quads in the limit) even where the field bends off the principal ones
    beta = fd.conjugate_directions(surface, g, phi, curv=curv)
    S = fd.unit_rate(g, fd.fit_coordinate(g, beta - np.pi / 2, trust, scale_weight), beta - np.pi / 2)
    T = fd.unit_rate(g, fd.fit_coordinate(g, phi + np.pi / 2, trust, scale_weight), phi + np.pi / 2)
    return S, T


def iso_grid_layout(surface, panel_size: float, levels: int):
    """The plain iso-parametric grid (the fallback of :func:`grid_layout`).

    The u and v divisions are placed at equal 3D arclength along the middle iso-lines, and
    their number makes crude edges of about ``panel_size * 2**levels``. On a trimmed face,
    cells whose centre lies outside the face are dropped and the vertices of the kept cells
    that lie outside are moved to the nearest point of the face boundary.

    Returns
    -------
    V : (n, 3), F : (m, 4), uv : (n, 2)
    """
    edge = crude_edge_length(panel_size, levels)
    u0, u1, v0, v1 = surface.bounds
    Lu, Lv = _iso_length(surface, 0), _iso_length(surface, 1)
    nu, nv = max(1, int(round(Lu / edge))), max(1, int(round(Lv / edge)))
    if nu * nv > 200_000:
        raise InputError(f"a {nu} x {nv} crude grid is too fine: raise the panel size or the levels")
    us, _ = _arclength_params(surface, 0, 0.5 * (v0 + v1), nu)
    vs, _ = _arclength_params(surface, 1, 0.5 * (u0 + u1), nv)
    U, Vv = np.meshgrid(us, vs, indexing="ij")
    uv = np.column_stack([U.ravel(), Vv.ravel()])
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
    if surface.sign < 0:  # counter-clockwise about the face normal
        F = F[:, ::-1]
    if surface.trimmed:
        centres = uv[F].mean(axis=1)
        F = F[surface.contains(centres)]
        if len(F) == 0:
            raise InputError("no crude cell lies inside the trimmed face: lower the panel size or levels")
        used = np.unique(F)
        remap = -np.ones(len(uv), int)
        remap[used] = np.arange(len(used))
        uv, F = uv[used], remap[F]
        out = ~surface.contains(uv)
        if out.any():
            _, buv, _ = surface.closest_boundary_point(surface.points(uv[out]))
            uv[out] = buv
    V = surface.points(uv)
    if has_collapsed_edge(surface):
        V, F, uv = weld_poles(V, F, uv, 1e-9 * float(surface.size))
    return V, F, uv


def weld_poles(V, F, uv, tol: float):
    """One vertex for the grid nodes that coincide in 3D (a row collapsed to a pole): the
    cells there lose their repeated corner (a quad with a collapsed edge becomes a
    triangle; cells with fewer than three distinct corners are dropped), so no crude cell,
    and no subdivided one, has a zero-length edge.

    Parameters
    ----------
    V : (n, 3), F : (m, k) padded with -1, uv : (n, 2)
    tol : float: distance under which nodes are one

    Returns
    -------
    V : (n', 3), F : (m', k') padded with -1, uv : (n', 2): the first node of each group kept
    """
    from pqcad.mesh import merge_close_vertices

    W, G, new = merge_close_vertices(V, F, tol)
    first = np.full(len(W), len(V))
    np.minimum.at(first, new, np.arange(len(V)))  # the node each vertex keeps (the group's first)
    return W, G, np.asarray(uv)[first]


def translational_net(surface, panel_size: float):
    """An exactly planar quad mesh near the surface: the translation net of its two middle
    iso-lines, ``P_ij = A_i + B_j - O`` (every quad a parallelogram), at ``panel_size``.

    The start of the thesis's bottom-up method (5.8). On a trimmed face only the cells
    whose centre is inside are kept.

    Returns
    -------
    V : (n, 3), F : (m, 4), uv : (n, 2) (the parameters the net was made from)
    """
    if not panel_size > 0:
        raise InputError(f"panel size must be positive, got {panel_size!r}")
    u0, u1, v0, v1 = surface.bounds
    um, vm = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    nu = max(1, int(round(_iso_length(surface, 0) / panel_size)))
    nv = max(1, int(round(_iso_length(surface, 1) / panel_size)))
    if nu * nv > 2_000_000:
        raise InputError(f"a {nu} x {nv} net is too fine: raise the panel size")
    us, _ = _arclength_params(surface, 0, vm, nu)
    vs, _ = _arclength_params(surface, 1, um, nv)
    A = surface.points(np.column_stack([us, np.full(len(us), vm)]))
    B = surface.points(np.column_stack([np.full(len(vs), um), vs]))
    O = surface.points(np.array([[um, vm]]))[0]
    V = (A[:, None, :] + B[None, :, :] - O).reshape(-1, 3)
    U, W = np.meshgrid(us, vs, indexing="ij")
    uv = np.column_stack([U.ravel(), W.ravel()])
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    F = np.stack([idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]], axis=-1).reshape(-1, 4)
    if surface.sign < 0:
        F = F[:, ::-1]
    if surface.trimmed:
        F = F[surface.contains(uv[F].mean(axis=1))]
        used = np.unique(F)
        remap = -np.ones(len(V), int)
        remap[used] = np.arange(len(used))
        V, uv, F = V[used], uv[used], remap[F]
    return V, F, uv


def validate_crude(V, F, surface=None, tol: float | None = None, path=None) -> dict:
    """Check a user's crude mesh; with a surface, report how far its vertices are from it.

    Returns
    -------
    dict with ``max_distance``, ``far`` (indices farther than ``tol``, default 5% of the
    surface size) and ``uv`` of the closest points.
    """
    validate(V, F, path=path)
    if surface is None:
        return {"max_distance": None, "far": np.zeros(0, int), "uv": None}
    cp = surface.closest_point(V)
    tol = 0.05 * surface.size if tol is None else tol
    return {"max_distance": float(cp.distance.max()), "far": np.flatnonzero(cp.distance > tol), "uv": cp.uv}


# ----------------------------------------------------------------------------- LPC layout
def _segment_intersections(A, B):
    """Crossings of polyline A with polyline B in the plane (uv).

    Returns
    -------
    list of (i, t, j, s): segment i of A at fraction t crosses segment j of B at s.
    """
    from scipy.spatial import cKDTree

    a0, a1 = A[:-1], A[1:]
    b0, b1 = B[:-1], B[1:]
    if len(a0) == 0 or len(b0) == 0:
        return []
    if np.any(A.max(0) < B.min(0)) or np.any(B.max(0) < A.min(0)):  # bounding boxes apart
        return []
    mb = 0.5 * (b0 + b1)
    rb = 0.5 * np.linalg.norm(b1 - b0, axis=1).max()
    ra = 0.5 * np.linalg.norm(a1 - a0, axis=1)
    tree = cKDTree(mb)
    ma = 0.5 * (a0 + a1)
    cand = tree.query_ball_point(ma, ra + rb + 1e-15)
    ii = np.repeat(np.arange(len(ma)), [len(c) for c in cand])
    if ii.size == 0:
        return []
    jj = np.concatenate([np.asarray(c, int) for c in cand])
    r = a1[ii] - a0[ii]
    d = b1[jj] - b0[jj]
    q = b0[jj] - a0[ii]
    den = r[:, 0] * d[:, 1] - r[:, 1] * d[:, 0]
    ok = np.abs(den) > 1e-300
    t = np.where(ok, (q[:, 0] * d[:, 1] - q[:, 1] * d[:, 0]) / np.where(ok, den, 1), -1)
    u = np.where(ok, (q[:, 0] * r[:, 1] - q[:, 1] * r[:, 0]) / np.where(ok, den, 1), -1)
    hit = ok & (t >= 0) & (t < 1) & (u >= 0) & (u < 1)
    return list(zip(ii[hit], t[hit], jj[hit], u[hit]))


def _faces_of_planar_graph(nodes_uv, edges, leave_dir):
    """Faces of a planar graph embedded in the plane (half-edge walk).

    Parameters
    ----------
    nodes_uv : (N, 2)
    edges : list of (a, b)
    leave_dir : dict (a, b) -> unit 2D direction of the edge as it leaves a

    Returns
    -------
    list of vertex cycles, each counter-clockwise (left of its half-edges)
    """
    out = {}
    for a, b in edges:
        out.setdefault(a, []).append(b)
        out.setdefault(b, []).append(a)
    order = {}
    for a, nbrs in out.items():
        ang = [math.atan2(leave_dir[(a, b)][1], leave_dir[(a, b)][0]) for b in nbrs]
        order[a] = [nbrs[k] for k in np.argsort(ang)]
    pos = {a: {b: k for k, b in enumerate(nb)} for a, nb in order.items()}
    used = set()
    faces = []
    for a, b in [(a, b) for a, b in edges] + [(b, a) for a, b in edges]:
        if (a, b) in used:
            continue
        cycle = []
        h = (a, b)
        while h not in used and len(cycle) <= len(nodes_uv):
            used.add(h)
            cycle.append(h[0])
            x, y = h
            nb = order[y]
            k = pos[y][x]
            h = (y, nb[(k - 1) % len(nb)])  # the next edge clockwise after the way back
        faces.append(cycle)
    return faces


def _split_pinched(cycle) -> list:
    """A face cycle through the same vertex twice (a pinch) as separate simple cycles."""
    c = [v for i, v in enumerate(cycle) if v != cycle[i - 1]] if len(cycle) > 1 else list(cycle)
    seen = {}
    for i, v in enumerate(c):
        if v in seen:
            j = seen[v]
            return _split_pinched(c[j:i]) + _split_pinched(c[i:] + c[:j])
        seen[v] = i
    return [c] if len(c) >= 3 else []


class _LineGraph:
    """Nodes (uv) and edges of the crossing graph of :func:`lpc_layout`, with each edge's
    leaving direction at both ends (for the planar face walk)."""

    def __init__(self, node_uv):
        self.node_uv = node_uv
        self.edges = []
        self.leave = {}

    def add(self, a, b, da, db):
        if a == b or (a, b) in self.leave:
            return
        na, nb = np.linalg.norm(da), np.linalg.norm(db)
        if na == 0 or nb == 0:
            return
        self.edges.append((a, b))
        self.leave[(a, b)] = da / na
        self.leave[(b, a)] = db / nb


def _crossing_nodes(maxl, minl, surface):
    """Crossings of the max and min lines, line ends on the boundary and face corners.

    Returns
    -------
    node_uv : (N, 2), on_line : dict line id -> list of (position along the line, node),
    lines_by_id : dict line id -> line, boundary_nodes : list of node numbers,
    n_corners : number of corners (the last nodes)
    """
    node_uv, on_line = [], {}
    lines_by_id = {("max", i): ln for i, ln in enumerate(maxl)}
    lines_by_id.update({("min", j): ln for j, ln in enumerate(minl)})
    for i, a in enumerate(maxl):
        for j, b in enumerate(minl):
            for si, t, sj, u in _segment_intersections(a.uv, b.uv):
                k = len(node_uv)
                node_uv.append(a.uv[si] + t * (a.uv[si + 1] - a.uv[si]))
                on_line.setdefault(("max", i), []).append((si + t, k))
                on_line.setdefault(("min", j), []).append((sj + u, k))
    boundary_nodes = []
    for lid, ln in lines_by_id.items():
        for end, reason in ((0, ln.stops[0]), (len(ln.uv) - 1, ln.stops[1])):
            if reason != "boundary":
                continue
            k = len(node_uv)
            node_uv.append(ln.uv[end])
            on_line.setdefault(lid, []).append((float(end), k))
            boundary_nodes.append(k)
    cr = surface.corners()
    for c_uv in cr["uv"]:
        boundary_nodes.append(len(node_uv))
        node_uv.append(np.asarray(c_uv, float))
    return np.array(node_uv).reshape(-1, 2), on_line, lines_by_id, boundary_nodes, len(cr["uv"])


def _away(P, k, step_fwd, node):
    """Direction from ``node`` to point ``k`` of polyline ``P``, or to ``step_fwd`` if they coincide."""
    d = P[k] - node
    return d if np.linalg.norm(d) > 1e-12 else P[step_fwd] - node


def _line_edges(g: _LineGraph, on_line, lines_by_id):
    """Edges along each line between consecutive nodes on it."""
    node_uv = g.node_uv
    for lid, lst in on_line.items():
        ln = lines_by_id[lid]
        lst = sorted(lst)
        n = len(ln.uv)
        pairs = list(zip(lst[:-1], lst[1:]))
        if ln.closed and len(lst) > 2:  # a closed line also joins its last crossing to its first
            pairs.append((lst[-1], (lst[0][0] + n - 1, lst[0][1])))
        for (p0, n0), (p1, n1) in pairs:
            if p1 - p0 < 1e-9:
                continue
            i0 = min(int(math.floor(p0)), n - 2)
            if p1 > n - 1:  # wrapped around a closed line
                j = int(math.floor(p1 - (n - 1)))
                db = ln.uv[j] - node_uv[n1] if np.linalg.norm(ln.uv[j] - node_uv[n1]) > 1e-12 \
                    else ln.uv[-2] - node_uv[n1]
                g.add(n0, n1, ln.uv[i0 + 1] - node_uv[n0], db)
                continue
            i1 = min(int(math.ceil(p1)) - 1, n - 2)
            g.add(n0, n1, _away(ln.uv, i0 + 1, min(i0 + 2, n - 1), node_uv[n0]),
                  _away(ln.uv, i1, max(i1 - 1, 0), node_uv[n1]))


def _loop_members(loop, node_uv, near3d):
    """Nodes on one boundary loop (snapped onto it), sorted by position along it."""
    closed = np.vstack([loop, loop[:1]])
    seg = closed[1:] - closed[:-1]
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    members = []
    tol = 1e-6 * (np.ptp(loop[:, 0]) + np.ptp(loop[:, 1]))
    for k in range(len(node_uv)):
        p = node_uv[k]
        w = p - closed[:-1]
        t = np.clip(np.einsum("ij,ij->i", w, seg) / np.maximum(np.einsum("ij,ij->i", seg, seg), 1e-300), 0, 1)
        foot = closed[:-1] + t[:, None] * seg
        d = np.linalg.norm(foot - p, axis=1)
        m = int(np.argmin(d))
        if d[m] < tol or near3d[k]:
            node_uv[k] = foot[m]
            members.append((cum[m] + t[m] * np.linalg.norm(seg[m]), k, m))
    members.sort()
    return closed, members


def _boundary_edges(g: _LineGraph, surface, btree, edge):
    """Edges between consecutive boundary nodes on each trim loop.

    Every node on the loop counts: line ends, corners, and crossings of a line that runs
    along the boundary; a crossing within 5 % of a crude edge of the boundary (a line that
    touches it) is snapped onto it, as it would otherwise leave a sliver.
    """
    node_uv = g.node_uv
    for loop in surface.uv_loops:
        near3d = btree.query(surface.points(node_uv))[0] < 0.05 * edge
        closed, members = _loop_members(loop, node_uv, near3d)
        for q in range(len(members)):
            s0, n0, m0 = members[q]
            s1, n1, m1 = members[(q + 1) % len(members)]
            if len(members) < 2 or n0 == n1:
                continue
            da = closed[m0 + 1] - node_uv[n0]
            if np.linalg.norm(da) < 1e-12:
                da = closed[(m0 + 2) % len(closed)] - node_uv[n0]
            db = closed[m1] - node_uv[n1]
            if np.linalg.norm(db) < 1e-12:
                db = closed[m1 - 1] - node_uv[n1]
            g.add(n0, n1, da, db)


def _merge_short_edges(g: _LineGraph, P3, rank, limit):
    """Merge nodes joined by edges shorter than ``limit`` (3D): they would make slivers.

    Higher ``rank`` wins (corners 2, boundary nodes 1); directions of the edges of merged
    nodes become the straight uv chords.
    """
    parent = np.arange(len(g.node_uv))

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b in g.edges:
        if np.linalg.norm(P3[a] - P3[b]) < limit:
            ra, rb = root(a), root(b)
            if ra != rb:
                if rank[rb] > rank[ra]:
                    ra, rb = rb, ra
                parent[rb] = ra
    rep = np.array([root(i) for i in range(len(g.node_uv))])
    if np.all(rep == np.arange(len(g.node_uv))):
        return
    merged, edges, leave = set(), [], {}
    for a, b in g.edges:
        ra, rb = int(rep[a]), int(rep[b])
        if ra == rb or (ra, rb) in merged or (rb, ra) in merged:
            continue
        merged.add((ra, rb))
        d = g.node_uv[rb] - g.node_uv[ra]
        if np.linalg.norm(d) == 0:
            continue
        edges.append((ra, rb))
        straight = (rep[a] != a) or (rep[b] != b)
        leave[(ra, rb)] = g.leave[(a, b)] if not straight else d / np.linalg.norm(d)
        leave[(rb, ra)] = g.leave[(b, a)] if not straight else -d / np.linalg.norm(d)
    g.edges, g.leave = edges, leave


def _drop_dangling(edges, n):
    """Edges left once every edge with an end of degree 1 is removed (repeatedly)."""
    while True:
        deg = np.zeros(n, int)
        for a, b in edges:
            deg[a] += 1
            deg[b] += 1
        keep = [(a, b) for a, b in edges if deg[a] > 1 and deg[b] > 1]
        if len(keep) == len(edges):
            return edges
        edges = keep


def _inner_faces(surface, g: _LineGraph):
    """The bounded faces of the graph (ccw, no outer face, none spanning a hole)."""
    faces = [c for f in _faces_of_planar_graph(g.node_uv, g.edges, g.leave) for c in _split_pinched(f)]
    kept = []
    for cyc in faces:
        P = g.node_uv[cyc]
        area = 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])
        if area <= 0 or len(cyc) < 3:
            continue  # the outer face, or degenerate
        if not surface.contains(P.mean(axis=0, keepdims=True))[0] and len(cyc) > 4:
            continue  # a face spanning a hole of the trimmed face
        kept.append(list(cyc))
    return kept


def _umbilic_fans(faces, node_uv, umb_uv):
    """A cell (>= 5 sides) holding an umbilic gets it as centre vertex joined to every second
    corner (quads around a vertex of the umbilic's valence: the generic form of the thesis's
    umbilic templates; odd rings close with one triangle). Other large cells stay n-gons.

    Returns
    -------
    faces (list of vertex lists), node_uv with the centre vertices appended
    """
    from matplotlib.path import Path as MplPath

    extra, out = [], []
    for cyc in faces:
        inside = []
        if umb_uv is not None and len(cyc) >= 5:
            inside = [uu for uu in umb_uv if MplPath(node_uv[cyc]).contains_point(uu)]
        if not inside:
            out.append(cyc)
            continue
        k = len(cyc)
        c = len(node_uv) + len(extra)
        extra.append(np.asarray(inside[0], float))
        out.extend([c, cyc[2 * q], cyc[2 * q + 1], cyc[(2 * q + 2) % k]] for q in range(k // 2))
        if k % 2:
            out.append([c, cyc[-1], cyc[0]])
    return out, (np.vstack([node_uv, np.array(extra)]) if extra else node_uv)


def _compact_mesh(surface, faces, node_uv):
    """V, F (padded, ccw about the face normal), uv of the used nodes only."""
    from pqcad.mesh import pad_faces

    used = np.unique(np.concatenate([np.asarray(f) for f in faces]))
    remap = -np.ones(len(node_uv), int)
    remap[used] = np.arange(len(used))
    F = pad_faces([[int(remap[v]) for v in f] for f in faces])
    uv = node_uv[used]
    if surface.sign < 0:
        F = np.array([list(r[r >= 0][::-1]) + [-1] * int((r < 0).sum()) for r in F])
    V = surface.points(uv)
    validate(V, F)
    return V, F, uv


def lpc_layout(surface, panel_size: float, levels: int, umbilics=None, step=None, separation: float = 0.5,
               short_edge: float = 0.3, lines=None):
    """A crude mesh whose edges follow the lines of curvature.

    An evenly spaced network of max and min lines (spacing = the crude edge length,
    :func:`pqcad.sketch.lpc.network`) is intersected; the crossings are the crude vertices, the
    pieces of lines between them the edges, and the line ends on the face boundary plus the
    boundary corners close the mesh along the boundary curve (boundary-conforming). Lines
    that end inside the face (at an umbilic, or by the spacing rule) leave larger cells:
    those become n-gons (valence-n irregular vertices after subdivision), the generic form
    of the thesis's umbilic templates (4.3.3-4.3.5); an umbilic inside such a cell is
    added as its centre vertex, joined to every second vertex of the cell (quads around a
    vertex of the umbilic's valence).

    Crossings joined by an edge shorter than ``short_edge`` crude edges are merged (corners
    and boundary nodes keep their place) so that no sliver faces appear.

    Returns
    -------
    V : (n, 3), F : (m, k) padded with -1, uv : (n, 2)
    """
    from scipy.spatial import cKDTree

    from pqcad.sketch import lpc as lpc_mod

    edge = crude_edge_length(panel_size, levels)
    step = step if step is not None else min(lpc_mod.default_step(surface), edge / 8.0)
    umb_uv = None if not umbilics else np.array([u.uv for u in umbilics]).reshape(-1, 2)
    if lines is None:  # or reuse a network traced with spacing = the crude edge (the LPC sketch)
        lines = lpc_mod.network(surface, edge, step, int(math.ceil(2.0 * surface.size / step)),
                                umbilics_uv=umb_uv, separation=separation)
    # a line running along the face boundary (an iso-line boundary can be a curvature line)
    # would only make slivers against it: the boundary itself plays that line's part
    btree = cKDTree(np.concatenate(surface.boundary_loops))
    lines = [ln for ln in lines if np.median(btree.query(ln.points)[0]) > 0.25 * edge]
    maxl = [ln for ln in lines if ln.family == "max"]
    minl = [ln for ln in lines if ln.family == "min"]
    if not maxl or not minl:
        raise InputError("the curvature network is empty: lower the panel size or the levels")
    node_uv, on_line, lines_by_id, boundary_nodes, n_corners = _crossing_nodes(maxl, minl, surface)
    if len(node_uv) < 4:
        raise InputError("too few crossings of curvature lines for a crude mesh: lower the panel size")
    g = _LineGraph(node_uv)
    _line_edges(g, on_line, lines_by_id)
    _boundary_edges(g, surface, btree, edge)
    rank = np.zeros(len(node_uv), int)
    rank[boundary_nodes] = 1
    rank[len(node_uv) - n_corners:] = 2  # the corners were appended last
    _merge_short_edges(g, surface.points(node_uv), rank, short_edge * edge)
    g.edges = _drop_dangling(g.edges, len(node_uv))
    faces, node_uv = _umbilic_fans(_inner_faces(surface, g), g.node_uv, umb_uv)
    return _compact_mesh(surface, faces, node_uv)
